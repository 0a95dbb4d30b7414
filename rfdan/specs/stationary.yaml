# Section 4.2's "Stationary" environment: a wide range of patterns (period, duty cycle)
# and 1 to 3 signal pairs, stationary within each episode.
name: stationary
bands: 20
steps: 100
number: [1, 3]
width: [2, 3]
period: [6, 12]
duty_cycle: [2, 5]
freq: rand
start: [0, 5]
