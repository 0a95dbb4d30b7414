"""Had a training run flattened, and what budget would flatten it?

Not a paper concept: how the long grid of issue 34 says whether its numbers are a plateau
or a snapshot of a curve still rising (the paper does not say whether its runs had
converged). Two rules, both on a run's validation curve (``metrics.csv``'s
``eval_cumulative_iou`` against ``episodes``):

- :func:`flattening`, the measurement: the median validation IoU over the last fifth of
  the budget minus the median over the fifth before. Under 0.02 in size: flat.
- :func:`proposed_budget`, an extrapolation, not a measurement: fit a saturating curve
  ``a - b * exp(-n / tau)`` to the validations after the first fifth (the first fifth
  holds the all-off plateau and the first climb), then find the smallest budget whose
  last fifth would move the fitted curve by less than 0.02. For a monotone curve the
  median over a window of evenly spaced validations is the curve at the middle
  validation (about the window's middle), so the rule becomes ``|f(0.9 E) - f(0.7 E)| <
  0.02``. Where the best fit has no bend in sight (``tau`` at the top of the searched
  range, a curve still rising in a straight line) no budget is proposed: the data do not
  say.
"""
from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

import numpy as np

FLAT_FRACTION = 0.2    # the last fifth of the budget ...
FLAT_TOLERANCE = 0.02  # ... moved the median validation IoU by less than this: flat
FIT_AFTER = 0.2        # fit the validations after this fraction of the budget
TAU_RANGE = (0.01, 10.0)  # the time constants searched, as fractions of the budget
PROPOSAL_STEP = 0.05   # proposed budgets are multiples of this fraction of the budget ...
PROPOSAL_CAP = 10.0    # ... up to this many budgets


def flattening(curve: list[dict[str, float]], episodes: int,
               fraction: float = FLAT_FRACTION) -> float | None:
    """How much the last ``fraction`` of a run's ``episodes`` moved its validation IoU: the
    median over validations in (1 - f, 1] of the budget minus the median over (1 - 2f,
    1 - f]. Positive: still rising. None when a window holds no validation."""
    def window(low: float, high: float) -> list[float]:
        return [p["eval_cumulative_iou"] for p in curve
                if low * episodes < p["episodes"] <= high * episodes]
    last, before = window(1 - fraction, 1.0), window(1 - 2 * fraction, 1 - fraction)
    if not last or not before:
        return None
    return statistics.median(last) - statistics.median(before)


def is_flat(change: float | None) -> bool:
    return change is not None and abs(change) < FLAT_TOLERANCE


@dataclass(frozen=True)
class SaturationFit:
    """``iou(n) = plateau - rise * exp(-n / tau)``, ``n`` and ``tau`` in episodes."""

    plateau: float
    rise: float
    tau: float
    bend_seen: bool  # False when tau is at the top of the searched range

    def __call__(self, n: float) -> float:
        return self.plateau - self.rise * math.exp(-n / self.tau)


def _least_squares(n: np.ndarray, iou: np.ndarray, tau: float) -> tuple[float, float, float]:
    """For a fixed tau the curve is linear in (plateau, rise): solve it; return the SSE."""
    design = np.stack([np.ones_like(n), -np.exp(-n / tau)], axis=1)  # (P, 2)
    (plateau, rise), *_ = np.linalg.lstsq(design, iou, rcond=None)
    return float(((design @ (plateau, rise) - iou) ** 2).sum()), float(plateau), float(rise)


def fit_saturation(episodes: list[float], iou: list[float], budget: int) -> SaturationFit:
    """The least-squares saturating curve through the points ``(episodes, iou)``: a log grid
    over tau (``TAU_RANGE`` budgets), then a golden-section search beside the best point."""
    n, y = np.asarray(episodes, dtype=float), np.asarray(iou, dtype=float)
    if len(n) < 3:
        raise ValueError("a saturating fit needs at least 3 validations")
    grid = np.geomspace(TAU_RANGE[0] * budget, TAU_RANGE[1] * budget, 121)
    errors = [_least_squares(n, y, tau)[0] for tau in grid]
    best = int(np.argmin(errors))
    if best == len(grid) - 1:  # the error still falls as the curve straightens: no bend
        _, plateau, rise = _least_squares(n, y, grid[-1])
        return SaturationFit(plateau, rise, float(grid[-1]), bend_seen=False)
    low, high = math.log(grid[max(best - 1, 0)]), math.log(grid[best + 1])
    ratio = (math.sqrt(5) - 1) / 2
    for _ in range(60):  # golden-section on log tau; the bracket shrinks to ~1e-13
        a, b = high - ratio * (high - low), low + ratio * (high - low)
        if _least_squares(n, y, math.exp(a))[0] <= _least_squares(n, y, math.exp(b))[0]:
            high = b
        else:
            low = a
    tau = math.exp((low + high) / 2)
    _, plateau, rise = _least_squares(n, y, tau)
    return SaturationFit(plateau, rise, tau, bend_seen=True)


def fitted_change(fit: SaturationFit, budget: float) -> float:
    """What the rule of :func:`flattening` would measure on the fitted curve at ``budget``:
    the curve at the last fifth's middle minus at the fifth before's middle."""
    return fit((1 - FLAT_FRACTION / 2) * budget) - fit((1 - 1.5 * FLAT_FRACTION) * budget)


def proposed_budget(fit: SaturationFit, budget: int) -> int | None:
    """The smallest multiple of ``PROPOSAL_STEP * budget`` episodes, from ``budget`` on, at
    which the fitted curve's last fifth moves less than the tolerance; None when the fit
    saw no bend or no multiple up to ``PROPOSAL_CAP`` budgets does."""
    if not fit.bend_seen:
        return None
    step = PROPOSAL_STEP * budget
    for k in range(round(1 / PROPOSAL_STEP), round(PROPOSAL_CAP / PROPOSAL_STEP) + 1):
        if abs(fitted_change(fit, k * step)) < FLAT_TOLERANCE:
            return round(k * step)
    return None


def pooled_curve(curves: list[list[dict[str, float]]], budget: int,
                 after: float = FIT_AFTER) -> tuple[list[float], list[float]]:
    """The seeds' mean validation IoU at each validation all of them made after ``after``
    of the budget (the seeds of one cell validate at the same episodes)."""
    by_run = [{p["episodes"]: p["eval_cumulative_iou"] for p in curve
               if p["episodes"] > after * budget}
              for curve in curves]
    common = sorted(set.intersection(*(set(r) for r in by_run))) if by_run else []
    return common, [statistics.fmean(r[e] for r in by_run) for e in common]
