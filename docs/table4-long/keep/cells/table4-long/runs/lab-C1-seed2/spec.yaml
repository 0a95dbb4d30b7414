name: lab-C1
episodes:
  store: /work/main/results/table4-long/episodes.sqlite
  collections: [lab-C1]
  spec:
    name: C1
    bands: 20
    steps: 100
    number: [1, 2]
    width: 3
    period: [8, 9]
    duty_cycle: 4
    freq: rand
    start: 0
    phase: rand
    receiver_bands: 1
    p_miss: 0.0
    p_false_alarm: 0.0
