"""Random streams: every draw of a run comes from generators derived from its seed.

Not a paper concept; the house's rule "same seed, same result". A run's seed is combined
with a tag, one per purpose, so that training, validation, deployment and testing draw
from streams that never overlap, whatever the seeds. Numba kernels get their draws passed
in; they never draw themselves.
"""
from __future__ import annotations

import numpy as np

TRAIN_TAG = 0x74726169       # "trai": a DAN's training streams (environment, acting, replay)
VALIDATION_TAG = 0x76616C69  # "vali": validation episodes, a stream of their own
DEPLOY_TAG = 0x6465706C      # "depl": deployment episodes, apart from training and testing
TEST_SEED = 0x74657374       # "test": Table 4's held-out field episodes, one set for all rows


def generators(seed: int | list[int], count: int) -> list[np.random.Generator]:
    """``count`` independent generators derived from one run seed (or entropy list)."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(count)]
