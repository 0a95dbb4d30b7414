"""Drawing one episode as a time x frequency picture, like the paper's Figure 1.

Section 3.1 (Figure 1: a partially observed RF environment); for a trained agent the
PNG adds Q's values, as the paper's Figure 3 (ConvLSTM-DAN) shows them. Three panels
share the time axis (rows, step 0 at the top) and the band axis (columns, band 0 at the
left):

- **signals and looks**: ``#`` signal not sampled, ``@`` sampled and detected,
  ``o`` sampled and nothing detected, ``.`` idle and not sampled;
- **prediction** P(on): ``.`` below 0.1, ``:`` below 0.5, ``+`` below 0.9, ``#`` from 0.9;
- **errors** of the thresholded prediction: ``#`` hit, ``x`` false alarm, ``-`` missed
  signal, ``.`` correctly idle;

and the instantaneous IoU of each step on the right. Controllers that hold beliefs (the
estimating ones) add what they believe at the end, e.g. each track's surviving
hypotheses. ``--out FILE.png`` draws the same as an image
when matplotlib is installed.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from rfdan.atomic import save_png
from rfdan.control.controllers import Controller
from rfdan.control.rollout import Rollout, rollout
from rfdan.errors import RfdanError
from rfdan.world import metrics
from rfdan.world.sim import EpisodeBatch, sample_episodes
from rfdan.world.spec import Spec
from rfdan.world.streams import generators
from rfdan.world.window import window_mask


def _looks_row(truth: np.ndarray, sampled: np.ndarray, detected: np.ndarray) -> str:
    chars = np.where(sampled, np.where(detected == 1, "@", "o"), np.where(truth == 1, "#", "."))
    return "".join(chars)


def _prediction_row(p: np.ndarray) -> str:
    return "".join(np.array(list(".:+#"))[np.digitize(p, [0.1, 0.5, 0.9])])


def _error_row(truth: np.ndarray, p: np.ndarray) -> str:
    on = p >= metrics.THRESHOLD
    chars = np.where(on, np.where(truth == 1, "#", "x"), np.where(truth == 1, "-", "."))
    return "".join(chars)


def episode_text(batch: EpisodeBatch, result: Rollout, e: int = 0) -> str:
    """The three panels of episode ``e`` as text."""
    truth, detections = batch.state[e], batch.detections[e]
    steps, bands = truth.shape
    k = batch.spec.receiver_bands
    iou = metrics.instantaneous_iou(truth[None], result.predictions[e][None])[0]
    pad = max(bands, 10)
    header = (f"{'step':>4}  {'signals, looks':<{pad}}  {'prediction':<{pad}}  "
              f"{'errors':<{pad}}  IoU")
    lines = [header]
    for t in range(steps):
        a = result.actions[e, t]
        sampled = window_mask(a, bands, k)
        lines.append(f"{t:>4}  {_looks_row(truth[t], sampled, detections[t]):<{pad}}  "
                     f"{_prediction_row(result.predictions[e, t]):<{pad}}  "
                     f"{_error_row(truth[t], result.predictions[e, t]):<{pad}}  {iou[t]:.2f}")
    cumulative = metrics.cumulative_iou(truth[None], result.predictions[e][None])[0, -1]
    lines.append(f"cumulative IoU of this episode: {cumulative:.3f}")
    lines.append("signals: # on, @ sampled+detected, o sampled+idle | prediction: . <0.1 "
                 ": <0.5 + <0.9 # >=0.9 | errors: # hit, x false alarm, - missed")
    return "\n".join(lines)


def episode_png(batch: EpisodeBatch, result: Rollout, path: str | Path, e: int = 0,
                title: str = "") -> Path:
    """The same picture as an image (needs matplotlib)."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import MaxNLocator
    except ImportError:
        raise RfdanError("--out: needs matplotlib (pip install 'rfdan[plot]')") from None
    truth = batch.state[e].T                 # (bands, steps): frequency up, time right
    pred = result.predictions[e].T
    steps = truth.shape[1]
    iou = metrics.instantaneous_iou(batch.state[e][None], result.predictions[e][None])[0]
    panels = 4 if result.values is not None else 3
    fig, axes = plt.subplots(panels, 1, figsize=(10, 2.3 * panels), sharex=True,
                             gridspec_kw={"height_ratios": [3] * (panels - 1) + [1]})
    axes[0].imshow(truth, cmap="Greys", origin="lower", aspect="auto", vmin=0, vmax=1)
    k = batch.spec.receiver_bands
    for offset in range(k):
        axes[0].scatter(np.arange(steps), result.actions[e] + offset, s=14, marker="s",
                        facecolors="none", edgecolors="goldenrod", label="sampled" if offset == 0 else None)
    axes[0].set_ylabel("band")
    axes[0].set_title(title or "full state (black) and sampled bands (gold)")
    axes[1].imshow(np.clip(pred / metrics.THRESHOLD, 0, 1), cmap="Greys", origin="lower",
                   aspect="auto", vmin=0, vmax=1)
    t_on, b_on = np.nonzero(batch.state[e])
    axes[1].scatter(t_on, b_on, s=4, color="tab:blue")
    axes[1].set_ylabel("band")
    axes[1].set_title("prediction P(on) (black >= 0.5), true signals (blue)")
    if result.values is not None:  # Q's values, as the paper's Figure 3 shows them
        advantage = result.values[e] - result.values[e].mean(axis=1, keepdims=True)  # per step
        axes[2].imshow(advantage.T, cmap="Greys", origin="lower", aspect="auto")
        axes[2].scatter(np.arange(steps), result.actions[e], s=14, marker="s",
                        facecolors="none", edgecolors="goldenrod")
        axes[2].scatter(t_on, b_on, s=4, color="tab:blue")
        axes[2].set_ylabel("action")
        axes[2].set_title("Q - mean Q of the step (dark = high), action taken (gold), signals (blue)")
    for ax in axes[:-1]:
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    axes[-1].plot(np.arange(steps), iou, color="tab:green")
    axes[-1].set_ylim(0, 1.05)
    axes[-1].set_ylabel("IoU")
    axes[-1].set_xlabel("step")
    return save_png(fig, path)  # atomic, like every result file, and signed as rfdan's


def show_episode(controller: Controller, spec: Spec, seed: int = 0,
                 png: str | Path | None = None) -> str:
    """Run ``controller`` on one episode of ``spec`` and draw it; returns the text."""
    env_rng, ctrl_rng = generators(seed, 2)
    batch = sample_episodes(spec, 1, env_rng)
    result = rollout(controller, batch, ctrl_rng)
    if png is not None:
        episode_png(batch, result, png, title=f"{controller.name} on spec {spec.name}, seed {seed}")
    belief = controller.describe(0)
    return episode_text(batch, result) + (f"\nbeliefs at the end:\n{belief}" if belief else "")
