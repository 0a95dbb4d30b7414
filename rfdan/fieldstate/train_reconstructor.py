"""Training and scoring the reconstructor (paper 3.3.2 step ii, section 4.4).

The model is ``rfdan/fieldstate/reconstructor.py``'s; this file is what is done with it:

- :func:`train_reconstructor` trains it offline on simulated episodes (a fresh batch per
  iteration from the config's training specs), each batch looked at by one of the
  config's controllers in turn. Every draw comes from generators seeded from the config's
  seed; a checkpoint every 50 iterations makes an interrupted run resumable, and the same
  seed gives the same bytes.
- :func:`looked_episodes` deploys a controller on held-out episodes and keeps its records
  *and* the truth, for scoring only.
- :func:`score_reconstruction` scores P(signal) against the truth: IoU of the binarised
  grid (threshold 0.5) over all cells and over the cells never looked at (per episode,
  averaged), and the Brier score on both.
- Two baselines: :func:`persistent_state` (each band keeps its last look; section 4.1's
  predictor) and :func:`elimination_state` (the elimination estimator under the broad
  search space, ``rfdan/control/elimination.py``), both causal, as a deployed controller sees.
"""
from __future__ import annotations

import io
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as tf

from rfdan.atomic import atomic_write_bytes, claim_folder
from rfdan.control.controllers import Controller
from rfdan.control.expert import EliminationBelief
from rfdan.control.rollout import rollout
from rfdan.dan.checkpoint import read_checkpoint
from rfdan.errors import RfdanError
from rfdan.feedback.estimate import SearchSpace
from rfdan.fieldstate.reconstructor import ReconConfig, build_reconstructor, look_grid
from rfdan.limits import check_network_fits
from rfdan.log import logger
from rfdan.world.metrics import THRESHOLD, iou_ratio
from rfdan.world.pool import make_pool
from rfdan.world.sources import Source, cover_of, sample_source
from rfdan.world.spec import Spec
from rfdan.world.spec_file import load_spec
from rfdan.world.streams import generators
from rfdan.world.window import window_bands

LOG = logger("fieldstate")  # rfdan/log.py: a line at a time, through logging

FORMAT = "rfdan-reconstructor-1"
CHECKPOINT_EVERY = 50


def training_source(config: ReconConfig) -> Source:
    """The config's training specs as a pool (``search-space``: the estimator's space in
    the geometry of the first named spec)."""
    named = [load_spec(ref) for ref, _ in config.train_specs if ref != "search-space"]
    if not named:
        raise RfdanError("train_specs: name at least one spec besides search-space")
    g = named[0]
    specs = [SearchSpace().as_spec(g.bands, g.steps, g.receiver_bands) if ref == "search-space"
             else load_spec(ref) for ref, _ in config.train_specs]
    return make_pool(specs, [w for _, w in config.train_specs], "reconstructor-training")


def looked_episodes(controller: Controller, source: Source, n: int, env_rng: np.random.Generator,
                    look_rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``controller`` on ``n`` episodes: ``actions (n, T)``, ``observed (n, T, k)`` and the
    truth ``state (n, T, F)`` (for training and scoring, never for the reconstruction)."""
    batch = sample_source(source, n, env_rng)
    result = rollout(controller, batch, look_rng)
    window = window_bands(result.actions, batch.spec.receiver_bands)
    observed = np.take_along_axis(batch.detections, window, axis=2).astype(np.uint8)
    return result.actions, observed, batch.state.copy()


def train_reconstructor(config: ReconConfig, out: str | Path,
                        make_looks: Callable[[Spec], Sequence[Controller]],
                        log: Callable[[str], None] = LOG) -> Path:
    """Train into ``out/`` (``reconstructor.pt``); resumes from ``out/checkpoint.pt``.

    ``make_looks(geometry)`` builds the controllers that look at the training batches, in
    turn: the config's ``looks``, for the training pool's shape (the CLI and Table 4 build
    them by name, ``rfdan/registry.py``). It is called after the torch seed is set, so a
    trained agent's network draws from the same stream in every run."""
    source = training_source(config)  # a bad spec or weight is refused before --out is made
    geometry = cover_of(source)
    # Sized before anything is allocated: a conv of channels x channels x 3 x 3 at least,
    # and a batch of activations per channel (rfdan/limits.py).
    check_network_fits(lambda: build_reconstructor(config), "the reconstructor",
                       config.batch_episodes * geometry.steps * geometry.bands * config.channels,
                       least_parameters=9.0 * config.channels ** 2)
    out = claim_folder(out, "--out")
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    controllers = list(make_looks(geometry))
    if len(controllers) != len(config.looks):
        raise RfdanError(f"looks: {len(config.looks)} named, {len(controllers)} built")
    net = build_reconstructor(config)
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr)
    env_rng, look_rng = generators(config.seed, 2)
    start, losses = 0, []
    if (out / "checkpoint.pt").is_file():
        state = _read(out / "checkpoint.pt", "reconstructor checkpoint")
        if state["config"] != config.to_dict():
            raise RfdanError(f"--out: {out} holds a reconstructor trained with "
                             f"{state['config']}; choose another --out")
        net.load_state_dict(state["state_dict"])
        optimizer.load_state_dict(state["optimizer"])
        env_rng.bit_generator.state, look_rng.bit_generator.state = state["rngs"]
        torch.set_rng_state(state["torch_rng"])
        start, losses = state["iteration"], state["losses"]
        log(f"resumed at iteration {start}")
    began = time.perf_counter()
    for it in range(start, config.iterations):
        controller = controllers[it % len(controllers)]
        actions, observed, truth = looked_episodes(controller, source, config.batch_episodes,
                                                   env_rng, look_rng)
        grid = torch.from_numpy(look_grid(actions, observed, geometry.bands))  # (B, 2, T, F)
        loss = tf.binary_cross_entropy_with_logits(net(grid), torch.from_numpy(truth).float())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
        done = it + 1
        if done % CHECKPOINT_EVERY == 0 or done == config.iterations:
            _save(out / "checkpoint.pt", {
                "format": FORMAT, "config": config.to_dict(), "state_dict": net.state_dict(),
                "optimizer": optimizer.state_dict(), "iteration": done, "losses": losses,
                "rngs": (env_rng.bit_generator.state, look_rng.bit_generator.state),
                "torch_rng": torch.get_rng_state()})
            log(f"iteration {done}/{config.iterations}: loss {np.mean(losses[-CHECKPOINT_EVERY:]):.4f} "
                f"({time.perf_counter() - began:.0f} s)")
    _save(out / "reconstructor.pt", {"format": FORMAT, "config": config.to_dict(),
                                     "state_dict": net.state_dict(), "losses": losses})
    return out / "reconstructor.pt"


def _save(path: Path, data: dict[str, Any]) -> None:
    buffer = io.BytesIO()
    torch.save(data, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def _read(path: Path, what: str) -> dict[str, Any]:
    return read_checkpoint(path, what, FORMAT)


def load_reconstructor(path: str | Path) -> tuple[torch.nn.Module, ReconConfig]:
    path = Path(path)
    data = _read(path, "reconstructor")
    config = ReconConfig.from_dict(data["config"], str(path))
    net = build_reconstructor(config)
    net.load_state_dict(data["state_dict"])
    return net.eval(), config


@torch.no_grad()
def reconstruct(net: torch.nn.Module, actions: np.ndarray, observed: np.ndarray, bands: int,
                chunk: int = 64) -> np.ndarray:
    """P(signal) ``(n, T, F)`` float32 from the records."""
    parts = []
    for lo in range(0, len(actions), chunk):
        grid = torch.from_numpy(look_grid(actions[lo:lo + chunk], observed[lo:lo + chunk], bands))
        parts.append(torch.sigmoid(net(grid)).numpy())
    return np.concatenate(parts).astype(np.float32)


def persistent_state(actions: np.ndarray, observed: np.ndarray, bands: int) -> np.ndarray:
    """Each band keeps its last looked-at value (0 before its first look): ``(n, T, F)``."""
    grid = look_grid(actions, observed, bands)             # (n, 2, T, F)
    looked, detected = grid[:, 0], grid[:, 1]
    out = np.zeros_like(detected)
    memory = np.zeros_like(detected[:, 0])
    for t in range(detected.shape[1]):
        memory = np.where(looked[:, t] == 1, detected[:, t], memory)
        out[:, t] = memory
    return out


def elimination_state(actions: np.ndarray, observed: np.ndarray, geometry: Spec,
                      assumed: Spec | None = None) -> np.ndarray:
    """The elimination estimator's P(signal) under the broad search space (or ``assumed``),
    step by step: each step from the looks up to it, as a deployed controller knows it."""
    space = assumed or SearchSpace().as_spec(geometry.bands, geometry.steps,
                                             geometry.receiver_bands)
    n, steps = actions.shape
    belief = EliminationBelief(space, geometry.geometry, n, "numba")
    grid = look_grid(actions, observed, geometry.bands)
    out = np.zeros((n, steps, geometry.bands), np.float32)
    for t in range(steps):
        sampled = grid[:, 0, t].astype(bool)
        seen = grid[:, 1, t].astype(np.uint8)
        out[:, t] = belief.observe(t, actions[:, t], sampled, seen)
    return out


def score_reconstruction(p: np.ndarray, truth: np.ndarray, looked: np.ndarray) -> dict[str, float]:
    """IoU of ``p >= 0.5`` and the Brier score, over all cells and over unlooked cells;
    each an average over episodes (an episode with an empty union scores IoU 1)."""
    on, truth = p >= THRESHOLD, truth.astype(bool)
    unlooked = looked == 0
    result = {}
    for part, mask in (("all", np.ones_like(unlooked)), ("unobserved", unlooked)):
        inter = (on & truth & mask).sum(axis=(1, 2))
        union = ((on | truth) & mask).sum(axis=(1, 2))
        result[f"iou_{part}"] = float(iou_ratio(inter, union).mean())
        err = (p - truth) ** 2
        result[f"brier_{part}"] = float((err * mask).sum() / max(1, mask.sum()))
    return result


def score_against_baselines(model: str | Path, field: Source, looks: Controller, episodes: int,
                            seed: int) -> dict[str, dict[str, float]]:
    """The reconstructor of ``model`` beside the persistent state, the elimination
    estimator and the hindsight reconstructor (``rfdan/fieldstate/hindsight.py``), on
    ``episodes`` held-out episodes of ``field`` looked at by ``looks``."""
    from rfdan.fieldstate.hindsight import hindsight_state
    net, _ = load_reconstructor(model)
    geometry = cover_of(field)
    env_rng, look_rng = generators(seed, 2)
    actions, observed, truth = looked_episodes(looks, field, episodes,
                                               env_rng, look_rng)
    looked = look_grid(actions, observed, geometry.bands)[:, 0]
    estimates = {"reconstructor": reconstruct(net, actions, observed, geometry.bands),
                 "persistent state": persistent_state(actions, observed, geometry.bands),
                 "elimination (search space)": elimination_state(actions, observed, geometry),
                 "hindsight (search space)": hindsight_state(actions, observed, geometry)}
    return {name: score_reconstruction(p, truth, looked) for name, p in estimates.items()}
