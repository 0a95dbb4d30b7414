name: S
description: 'Table 4''s selection world: drawn from the search space with seed 4
  (rfdan/experiments/table4_settings.py)'
bands: 20
steps: 100
number: 3
width: [2, 3]
period: [10, 12]
duty_cycle: [5, 8]
freq: rand
start: 0
phase: rand
receiver_bands: 1
p_miss: 0.0
p_false_alarm: 0.0
