name: boot-current-2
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
  weight: 0.3
- spec:
    name: boot-current-2-F2-seed2
    description: estimated from 50 deployment episodes of predictive (/work/main/results/reproduce-long/feedback/runs/boot-estimated-1-seed2/best.pt)
    bands: 20
    steps: 100
    number: [1, 2]
    width: 2
    period: [8, 9]
    duty_cycle: 7
    freq: rand
    start: [4, 9]
    phase: rand
    receiver_bands: 1
    p_miss: 0.0
    p_false_alarm: 0.0
  weight: 0.7
