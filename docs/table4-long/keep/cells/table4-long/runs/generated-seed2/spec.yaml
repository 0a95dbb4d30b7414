name: gen-C2-seed2+lab-C1-first1000
episodes:
  store: /work/main/results/table4-long/episodes.sqlite
  collections: [gen-C2-seed2, lab-C1]
  spec:
    name: C2
    bands: 20
    steps: 100
    number: 2
    width: 2
    period: [6, 9]
    duty_cycle: [2, 5]
    freq: rand
    start: 0
    phase: rand
    receiver_bands: 1
    p_miss: 0.0
    p_false_alarm: 0.0
  first: 1000
