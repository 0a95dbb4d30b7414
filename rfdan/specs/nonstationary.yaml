# Section 4.2's "Non-stationary" environment: a narrower range of patterns, but during an
# episode each pair changes its pattern and its location at random times (rfdan/changes.py).
name: nonstationary
bands: 20
steps: 100
number: [1, 2]
width: 2
period: [7, 9]
duty_cycle: [3, 4]
freq: rand
start: 0
changes:
  every: [20, 40]                     # steps between a pair's changes, drawn per change
  redraw: [period, duty_cycle, freq]  # a change redraws these (and the phase)
