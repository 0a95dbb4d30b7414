"""Experience feedback by field state estimation (paper section 3.3.2, Table 4): a
reconstructor that fills in the bands a field episode did not look at, its training on
simulated looks, and a generator of more full-state episodes from the reconstructed ones.
"""
