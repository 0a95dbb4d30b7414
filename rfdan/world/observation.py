"""The networks' input: what the receiver did and saw, per band and step.

Paper section 3.2 (the history ``h_t = (a_0, z_1, ..., a_{t-1}, z_t)`` that Q and M read).
Each step gives every band four channels, ``(B, 4, F)``:

0. ``sampled``: 1 where the receiver looked at this step;
1. ``observed``: the detection there (0 elsewhere);
2. ``last``: the last detection ever made at the band (0 if never looked at);
3. ``age``: steps since the band was last looked at, ``min(age, AGE_CAP) / AGE_CAP``
   (1 if never).

In the multi-class world (``rfdan/world/multiclass.py``) ``C`` more channels follow, ``4..4+C-1``:
the last class score vector the classifier reported at the band (0 if none yet), the
class counterpart of ``last``; the input is then ``(B, 4 + C, F)``.

With ``on_off`` (the ``on_off_ages`` config key) two more channels close the input,
``(B, 4 [+ C] + 2, F)``:

- ``on_age``: steps since the band was last *detected* on, capped and scaled like ``age``
  (1 if never);
- ``off_age``: steps since the band was last looked at and found *off* (1 if never).

One of them is always ``age``; the other says how long the band had been in its current
state when it was last looked at, which bounds the phase of its last change: what M needs
to say when a duty cycle will switch. A recurrent network can count that itself, but slowly
(``docs/dan.md``, "the plateau").

Channels 0 and 1 are the paper's action and observation. Channels 2 and 3 are functions of
the history that a recurrent network could learn to keep itself; handing them over lets M
start from the persistent-state predictor instead of from nothing, which is where most of
the CPU minutes went otherwise (``docs/dan.md``). A sequence starts with a blank step
(nothing seen, every age 1), whose Q chooses the first action.

The same encoding is built two ways: one step at a time while acting (:class:`StepEncoder`,
numpy: the DAN controller and the Gymnasium environment use it) and for whole replayed
episodes at once (``rfdan/dan/inputs.py``, torch: the learner uses it); the tests hold them
equal.
"""
from __future__ import annotations

import numpy as np

CHANNELS = 4
AGE = 3  # the age channel's index
ON_OFF_CHANNELS = 2
AGE_CAP = 32


def channels(classes: int = 0, on_off: bool = False) -> int:
    """Input channels per band: 4, plus one per class in the multi-class world, plus 2
    with the on/off ages."""
    return CHANNELS + classes + (ON_OFF_CHANNELS if on_off else 0)


class StepEncoder:
    """The same encoding, built one step at a time for ``n`` episodes."""

    def __init__(self, n: int, bands: int, classes: int = 0, on_off: bool = False):
        self.t = 0
        self.on_off = on_off
        self.last = np.zeros((n, bands), np.float32)
        self.last_step = np.full((n, bands), -1, np.int64)
        self.last_on_step = np.full((n, bands), -1, np.int64)
        self.last_off_step = np.full((n, bands), -1, np.int64)
        self.last_scores = np.zeros((n, bands, classes), np.float32)

    def _channels(self) -> int:
        return channels(self.last_scores.shape[2], self.on_off)

    def _ages(self, last_step: np.ndarray) -> np.ndarray:
        return np.where(last_step >= 0, np.minimum(self.t - last_step, AGE_CAP) / AGE_CAP, 1.0)

    def blank_features(self) -> np.ndarray:
        """The blank step's input, (n, 4 [+ C], F) float32."""
        n, bands = self.last.shape
        x = np.zeros((n, self._channels(), bands), np.float32)
        x[:, 3] = 1.0
        if self.on_off:
            x[:, -ON_OFF_CHANNELS:] = 1.0
        return x

    def features(self, sampled: np.ndarray, observed: np.ndarray,
                 scores: np.ndarray | None = None) -> np.ndarray:
        """(n, F) bool and (n, F) detections of step ``t`` (and, multi-class, the score
        vectors (n, F, C)) -> the input of step ``t``, (n, 4 [+ C], F) float32."""
        self.last[sampled] = observed[sampled]
        self.last_step[sampled] = self.t
        if self.on_off:  # kept only when asked for: this runs at every collected step
            on = sampled & (observed > 0)
            self.last_on_step[on] = self.t
            self.last_off_step[sampled & ~on] = self.t
        n, bands = self.last.shape
        x = np.empty((n, self._channels(), bands), np.float32)
        x[:, 0], x[:, 1], x[:, 2] = sampled, observed * sampled, self.last
        x[:, 3] = self._ages(self.last_step)
        classes = self.last_scores.shape[2]
        if classes:
            assert scores is not None  # the multi-class world reports every step's scores
            np.copyto(self.last_scores, scores, where=sampled[..., None])
            x[:, CHANNELS:CHANNELS + classes] = self.last_scores.transpose(0, 2, 1)
        if self.on_off:
            x[:, -2], x[:, -1] = self._ages(self.last_on_step), self._ages(self.last_off_step)
        self.t += 1
        return x
