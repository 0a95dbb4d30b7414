"""The look window: which bands one look covers (paper section 3.1).

A receiver of ``receiver_bands`` bands (k) looks at one contiguous window of a spectrum of
``bands`` bands (F) per step; an action is the window's lowest band, so there are
``F - k + 1`` actions (:func:`n_actions`) and action ``a`` covers bands ``a .. a+k-1``
(:func:`window_bands`, :func:`window_mask`). This is the one home of that arithmetic: the
simulator, the controllers, the Gymnasium env, deployment, the reconstructor's training and
the DANs all ask here (the DANs' torch twin, ``rfdan/dan/inputs.window_mask``, is held equal
to :func:`window_mask` by a test). numpy only.
"""
from __future__ import annotations

import numpy as np


def n_actions(bands: int, receiver_bands: int) -> int:
    """How many windows there are: the lowest band of each, ``0 .. bands-receiver_bands``."""
    return bands - receiver_bands + 1


def window_bands(actions: np.ndarray, receiver_bands: int) -> np.ndarray:
    """The bands each action's window covers: actions ``(...)`` int -> ``(..., k)``, in
    order (an index into the band axis)."""
    return actions[..., None] + np.arange(receiver_bands)


def window_mask(actions: np.ndarray, bands: int, receiver_bands: int) -> np.ndarray:
    """Whether each band is in each action's window: actions ``(...)`` -> ``(..., F)`` bool."""
    band = np.arange(bands)
    start = np.asarray(actions)[..., None]
    return (band >= start) & (band < start + receiver_bands)


def window_table(bands: int, receiver_bands: int) -> np.ndarray:
    """``(actions, bands)`` bool: the bands each look covers, every action in order."""
    return window_mask(np.arange(n_actions(bands, receiver_bands)), bands, receiver_bands)
