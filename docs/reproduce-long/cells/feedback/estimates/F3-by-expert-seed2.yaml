name: F3-by-expert-seed2
description: estimated from 50 deployment episodes of expert
bands: 20
steps: 100
number: [1, 2]
width: [2, 3]
period: [6, 7]
duty_cycle: [3, 4]
freq: rand
start: [2, 4]
phase: rand
receiver_bands: 1
p_miss: 0.0
p_false_alarm: 0.0
