name: boot-truth-3
pool:
- spec:
    name: A
    bands: 20
    steps: 100
    number: 2
    width: 2
    period: [8, 9]
    duty_cycle: 4
    freq: rand
    start: 0
    phase: rand
    receiver_bands: 1
    p_miss: 0.0
    p_false_alarm: 0.0
  weight: 0.30000000000000004
- spec:
    name: F1
    bands: 20
    steps: 100
    number: 1
    width: 3
    period: [8, 9]
    duty_cycle: 4
    freq: rand
    start: 0
    phase: rand
    receiver_bands: 1
    p_miss: 0.0
    p_false_alarm: 0.0
  weight: 0.23333333333333334
- spec:
    name: F2
    bands: 20
    steps: 100
    number: 2
    width: 2
    period: [8, 9]
    duty_cycle: 7
    freq: rand
    start: [5, 10]
    phase: rand
    receiver_bands: 1
    p_miss: 0.0
    p_false_alarm: 0.0
  weight: 0.23333333333333334
- spec:
    name: F3
    bands: 20
    steps: 100
    number: [1, 2]
    width: [2, 3]
    period: [6, 7]
    duty_cycle: [3, 4]
    freq: rand
    start: [0, 5]
    phase: rand
    receiver_bands: 1
    p_miss: 0.0
    p_false_alarm: 0.0
  weight: 0.23333333333333334
