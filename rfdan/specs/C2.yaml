# Spec C2 of the paper's Table 1. Field spec of the field-state experiment.
# A scalar is fixed; [a, b] is uniform on the integers a..b inclusive.
name: C2
bands: 20          # spectrum size (not in Table 1; 20 as in the paper's figures)
steps: 100         # episode length
number: 2          # signal pairs per episode
width: 2           # bands spanned by a pair (2: adjacent, 3: one band between)
period: [6, 9]     # steps per cycle of the pair's interaction
duty_cycle: [2, 5] # steps the lower member transmits each cycle
freq: rand         # lowest band of each pair, uniform over valid placements
start: 0           # first active step of each pair
