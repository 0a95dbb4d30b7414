# Section 4.2's "Multi-class wide spectrum" environment: 100 bands; periodic pairs plus
# bursty on/off emitters and frequency hoppers (rfdan/multiclass.py). The receiver sees
# objectness and a class score vector from a simulated classifier.
name: multiclass
bands: 100
steps: 100
number: [2, 4]          # periodic pairs (class 1)
width: [2, 3]
period: [6, 10]
duty_cycle: [2, 5]
freq: rand
start: 0
receiver_bands: 5       # 5 of 100 bands per step: the same 1/20 of the spectrum as the 20-band specs
classes:
  burst: {number: [2, 5], p_on: 0.2, p_off: 0.3}     # class 2: Markov on/off, one band
  hopper: {number: [1, 2], span: [6, 10], dwell: [3, 6]}  # class 3: hops within its span
classifier:
  confusion:            # rows: true pair, burst, hopper; columns: reported class
    - [0.80, 0.10, 0.10]
    - [0.10, 0.80, 0.10]
    - [0.15, 0.15, 0.70]
  confidence: 0.7       # the reported class's share of the score vector
