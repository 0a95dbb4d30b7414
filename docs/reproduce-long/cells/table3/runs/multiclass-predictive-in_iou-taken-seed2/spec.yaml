name: multiclass
bands: 100
steps: 100
number: [2, 4]
width: [2, 3]
period: [6, 10]
duty_cycle: [2, 5]
freq: rand
start: 0
phase: rand
receiver_bands: 5
p_miss: 0.0
p_false_alarm: 0.0
classes:
  burst:
    number: [2, 5]
    p_on: 0.2
    p_off: 0.3
  hopper:
    number: [1, 2]
    span: [6, 10]
    dwell: [3, 6]
classifier:
  confusion:
  - [0.8, 0.1, 0.1]
  - [0.1, 0.8, 0.1]
  - [0.15, 0.15, 0.7]
  confidence: 0.7
