name: nonstationary
bands: 20
steps: 100
number: [1, 2]
width: 2
period: [7, 9]
duty_cycle: [3, 4]
freq: rand
start: 0
phase: rand
receiver_bands: 1
p_miss: 0.0
p_false_alarm: 0.0
changes:
  every: [20, 40]
  redraw: [period, duty_cycle, freq]
