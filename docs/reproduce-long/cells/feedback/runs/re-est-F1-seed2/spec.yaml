name: F1-by-lab-seed2
description: estimated from 50 deployment episodes of predictive (/work/main/results/reproduce-long/feedback/runs/lab-A-seed2/best.pt)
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
