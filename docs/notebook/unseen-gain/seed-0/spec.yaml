name: stationary
bands: 20
steps: 100
number: [1, 3]
width: [2, 3]
period: [6, 12]
duty_cycle: [2, 5]
freq: rand
start: [0, 5]
phase: rand
receiver_bands: 1
p_miss: 0.0
p_false_alarm: 0.0
