"""Experience feedback by field spec estimation: deploy, record, estimate, retrain.

Paper section 3.3 ("Field Spec Estimation": (i) deploy a controller in the field, (ii) use
an expert system to estimate the field parameters from the resulting samples, (iii) add
the estimated field spec to a pool of training specs, (iv) train from the pool, (v)
deploy the result) and section 4.3.

- :func:`deploy` runs any controller on field episodes and keeps only what a real
  receiver has: its actions, the detector's reports in its window and its own
  predictions (:class:`DeploymentRecords`). The field spec simulates the field and goes
  no further.
- :func:`estimate_spec` replays those records through the elimination estimator
  (``rfdan/elimination.py``) under a broad :class:`SearchSpace`. Each pair it found leaves a
  set of surviving values per parameter; across episodes, each parameter's range is the
  maximum-likelihood uniform range for those (interval-censored) values, and the number
  of pairs is the range of the per-episode track counts. The result is a valid spec.
- :func:`retrain` continues a trained model on a spec or pool as a new run that names
  its parent (``rfdan/train.py``, ``config.parent``).

The estimator's only input is the records (and the search space, which is the lab's
prior knowledge, not the field's): :func:`estimate_spec` has no way to see the field spec.
"""
from __future__ import annotations

import dataclasses
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rfdan.atomic import atomic_write_bytes
from rfdan.controllers import Controller
from rfdan.elimination import EliminationEstimator
from rfdan.rollout import rollout
from rfdan.pool import Source, cover_of, sample_source
from rfdan.sim import generators
from rfdan.errors import RfdanError
from rfdan.spec import IntRange, Spec
from rfdan.spec_file import load_spec, spec_from_dict

RECORD_KEYS = ("actions", "observed", "predictions")


@dataclass(frozen=True)
class DeploymentRecords:
    """What a fielded receiver keeps: no full state, no field parameters."""

    actions: np.ndarray      # (n, steps) int64: lowest band of the window looked at
    observed: np.ndarray     # (n, steps, receiver_bands) uint8: the detector's reports there
    predictions: np.ndarray  # (n, steps, bands) float32: the controller's own predictions
    bands: int
    controller: str = ""

    @property
    def n(self) -> int:
        return self.actions.shape[0]

    @property
    def steps(self) -> int:
        return self.actions.shape[1]

    @property
    def receiver_bands(self) -> int:
        return self.observed.shape[2]

    def observed_bands(self, t: int, rows: slice = slice(None)) -> np.ndarray:
        """``(n, bands)`` uint8: step ``t``'s reports at their bands, 0 elsewhere (for the
        episodes ``rows``)."""
        actions, observed = self.actions[rows, t], self.observed[rows, t]
        full = np.zeros((len(actions), self.bands), np.uint8)
        window = actions[:, None] + np.arange(self.receiver_bands)
        full[np.arange(len(actions))[:, None], window] = observed
        return full

    def save(self, path: str | Path) -> Path:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, bands=self.bands, controller=self.controller,
                            **{k: getattr(self, k) for k in RECORD_KEYS})
        return atomic_write_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> "DeploymentRecords":
        try:
            with np.load(path) as data:
                return cls(*(data[k] for k in RECORD_KEYS), bands=int(data["bands"]),
                           controller=str(data["controller"]))
        except (OSError, KeyError, ValueError) as exc:
            raise RfdanError(f"{path}: not readable deployment records ({exc})") from None


CHUNK = 64  # episodes deployed (and replayed through the estimator) at once: the
# estimator's hypothesis sets under the broad search space take about 1.3 MB an episode


def deploy(controller: Controller, field: Source, episodes: int, seed: int) -> DeploymentRecords:
    """Run ``controller`` on ``episodes`` field episodes, ``CHUNK`` at a time; keep what a
    receiver keeps."""
    if episodes < 1:
        raise RfdanError(f"--episodes: must be at least 1, got {episodes}")
    env_rng, ctrl_rng = generators(seed, 2)
    shape = cover_of(field)
    parts = []
    for lo in range(0, episodes, CHUNK):
        batch = sample_source(field, min(CHUNK, episodes - lo), env_rng)
        result = rollout(controller, batch, ctrl_rng)
        window = result.actions[:, :, None] + np.arange(shape.receiver_bands)  # (n, T, k)
        observed = np.take_along_axis(batch.detections, window, axis=2)  # (n, T, k)
        parts.append((result.actions, observed.astype(np.uint8), result.predictions))
    actions, observed, predictions = (np.concatenate(a) for a in zip(*parts))
    return DeploymentRecords(actions, observed, predictions, bands=shape.bands,
                             controller=controller.name)


@dataclass(frozen=True)
class SearchSpace:
    """The pair parameters the estimator considers: the lab's prior knowledge.

    Duty cycles run over 1..period-1 for each period, phases over 0..period-1, and the
    lowest band over every placement.
    """

    max_pairs: int = 3
    width: tuple[int, int] = (2, 3)
    period: tuple[int, int] = (4, 12)
    start: tuple[int, int] = (0, 15)

    def as_spec(self, bands: int, steps: int, receiver_bands: int) -> Spec:
        """The space as an (unsampled) spec the elimination estimator can enumerate."""
        return Spec(name="search-space", number=IntRange(0, self.max_pairs),
                    width=IntRange(*self.width), period=IntRange(*self.period),
                    duty_cycle=IntRange(1, self.period[1] - 1), freq=None,
                    start=IntRange(self.start[0], min(self.start[1], steps - 1)), phase=None,
                    bands=bands, steps=steps, receiver_bands=receiver_bands)


def ml_range(value_sets: list[np.ndarray], lo: int, hi: int) -> tuple[int, int]:
    """Maximum-likelihood uniform range ``[a, b]`` (within ``lo..hi``) for censored values.

    Each set holds the values one observed pair may have; its likelihood under ``[a, b]``
    is the share of ``a..b`` it covers, ``|S & [a, b]| / (b - a + 1)``. With exact values
    this is ``[min, max]``. Ties go to the *widest* range: when every pair is ambiguous
    between 2 and 3, ``[2, 2]``, ``[3, 3]`` and ``[2, 3]`` explain the data equally well,
    and only ``[2, 3]`` does not claim more than the data shows.
    """
    best, best_ll = (lo, lo), -np.inf
    for a in range(lo, hi + 1):
        for b in range(a, hi + 1):
            ll = 0.0
            for s in value_sets:
                hits = int(np.count_nonzero((s >= a) & (s <= b)))
                if hits == 0:
                    ll = -np.inf
                    break
                ll += np.log(hits / (b - a + 1))
            tie = abs(ll - best_ll) <= 1e-9
            if ll > best_ll + 1e-9 or (tie and b - a > best[1] - best[0]):
                best, best_ll = (a, b), ll  # a tie goes to the wider range, then the lower
    return best


@dataclass(frozen=True)
class Estimate:
    """An estimated spec and the evidence behind it."""

    spec: Spec
    tracks: int                    # pairs found, over all episodes
    counts: list[int]              # pairs found per episode
    notes: list[str]

    def report(self) -> str:
        lines = [f"estimated from {len(self.counts)} episodes, {self.tracks} pairs found",
                 self.spec.describe(), *[f"  note: {n}" for n in self.notes]]
        return "\n".join(lines)


def estimate_spec(records: DeploymentRecords, space: SearchSpace = SearchSpace(),
                  name: str = "estimated") -> Estimate:
    """Estimate a field spec from deployment records alone; see the module docstring."""
    space_spec = space.as_spec(records.bands, records.steps, records.receiver_bands)
    estimator = EliminationEstimator(space_spec)
    hyp = estimator.hyp
    evidence: dict[str, list[np.ndarray]] = {k: [] for k in ("width", "period", "duty_cycle", "start")}
    counts = []
    for lo in range(0, records.n, CHUNK):  # episodes are independent: replay them in chunks
        rows = slice(lo, min(records.n, lo + CHUNK))
        estimator.reset(rows.stop - lo)
        for t in range(records.steps):
            estimator.update(t, records.actions[rows, t], records.observed_bands(t, rows))
        for e in range(rows.stop - lo):
            tracks = estimator.tracks(e)
            counts.append(len(tracks))
            for alive in tracks:
                for key in evidence:
                    evidence[key].append(np.unique(getattr(hyp, key)[alive]))
    notes = []
    if not any(counts):
        raise RfdanError("the deployment found no signal pair in any episode; "
                         "nothing to estimate a spec from (deploy longer or another controller)")
    ranges = {"number": (min(counts), max(counts))}
    for key, sets in evidence.items():
        r = getattr(space_spec, key)
        ranges[key] = ml_range(sets, r.lo, r.hi)
    duty, period = ranges["duty_cycle"], ranges["period"]
    if duty[1] >= period[0]:  # a spec range needs every duty below every period
        notes.append(f"duty_cycle range {list(duty)} clipped below period {period[0]}")
        ranges["duty_cycle"] = (min(duty[0], period[0] - 1), period[0] - 1)
    data: dict[str, Any] = {"name": name, "description": f"estimated from {records.n} "
                            f"deployment episodes of {records.controller or 'a controller'}",
                            "bands": records.bands, "steps": records.steps,
                            "receiver_bands": records.receiver_bands, "freq": "rand",
                            "phase": "rand"}
    for key, (a, b) in ranges.items():
        data[key] = a if a == b else [a, b]
    return Estimate(spec_from_dict(data, source=f"<estimate {name}>"), int(sum(counts)),
                    counts, notes)


def field_estimate(controller: Controller, field: Source, episodes: int, seed: int, name: str,
                   records_path: str | Path | None = None
                   ) -> tuple[Estimate, DeploymentRecords, dict[str, Any] | None]:
    """Deploy, keep the records (optionally on disk), estimate from them alone; then,
    for the report only, compare with the field spec (``None`` for a pool)."""
    records = deploy(controller, field, episodes, seed)
    if records_path is not None:
        records.save(records_path)
    estimate = estimate_spec(records, name=name)  # the records alone: no field spec
    accuracy = compare_specs(estimate.spec, field) if isinstance(field, Spec) else None
    return estimate, records, accuracy


def deploy_and_estimate(controller: str, field_ref: str, assume_ref: str | None,
                        episodes: int, seed: int, out: str | Path,
                        records_path: str | Path | None = None, force: bool = False) -> str:
    """``rfdan feedback estimate``: deploy, estimate from the records, write the spec file,
    and report the estimate beside the (hidden) truth. ``out`` and ``records_path`` are
    checked first: an existing file is replaced only with ``force``."""
    from rfdan.atomic import atomic_write_text, check_writable
    for option, path in (("--out", out), ("--records", records_path)):
        if path is None:
            continue
        if Path(path).exists() and not force:
            raise RfdanError(f"{option}: {path} exists; pass --force to replace it")
        check_writable(path, option)
    from rfdan.registry import make_controller
    from rfdan.pool import load_source
    field = load_source(field_ref)
    geometry = cover_of(field)
    assume = (load_spec(assume_ref) if assume_ref else
              SearchSpace().as_spec(geometry.bands, geometry.steps, geometry.receiver_bands))
    estimate, _, accuracy = field_estimate(make_controller(controller, assume), field, episodes,
                                           seed, Path(out).stem, records_path)
    atomic_write_text(out, estimate.spec.to_yaml())
    lines = [estimate.report()]
    if accuracy is not None:
        lines.append(f"against the hidden field spec {field.name} (used for this report only):")
        for key, row in accuracy.items():
            lines.append(f"  {key:<10} estimated {str(row['estimated']):<8} truth "
                         f"{str(row['truth']):<8} overlap {row['overlap']:.2f}")
    lines.append(f"wrote {out}")
    return "\n".join(lines)


def range_overlap(a: IntRange | None, b: IntRange | None) -> float:
    """Jaccard overlap of two integer ranges (1 = equal); ``None`` (rand) matches only rand."""
    if a is None or b is None:
        return float(a is None and b is None)
    inter = max(0, min(a.hi, b.hi) - max(a.lo, b.lo) + 1)
    return inter / (max(a.hi, b.hi) - min(a.lo, b.lo) + 1)


def compare_specs(estimated: Spec, truth: Spec) -> dict[str, dict[str, Any]]:
    """Per parameter: the estimate, the truth and their overlap (for reports only)."""
    out = {}
    for key in ("number", "width", "period", "duty_cycle", "start"):
        e, t = getattr(estimated, key), getattr(truth, key)
        out[key] = {"estimated": e.to_yaml(), "truth": t.to_yaml(), "overlap": range_overlap(e, t)}
    return out


def retrain_config(parent_config: dict[str, Any], parent: str | Path, episodes: int,
                   seed: int, threads: int | None = None) -> "Any":
    """The config of a fine-tuning run: the parent's, continued from its weights with a
    short exploration phase (epsilon 0.3 -> end over a fifth of the episodes), on the
    generator stream after the parent's, so it does not draw its parent's episodes again.
    The warm-ups are the parent's past: a fine-tuning run does not repeat them (and the
    field's partial supervision admits none)."""
    from rfdan.config import TrainConfig  # torch-free, but keep feedback's import light
    base = TrainConfig(**{k: v for k, v in parent_config.items()
                          if k in {f.name for f in dataclasses.fields(TrainConfig)}})
    return base.replace(parent=str(parent), episodes=episodes, seed=seed,
                        stream=base.stream + 1,
                        epsilon_start=max(base.epsilon_end, 0.3),
                        epsilon_decay_episodes=max(1, episodes // 5),
                        m_warmup_episodes=0, q_warmup_episodes=0, demo_margin=0.0,
                        **({"threads": threads} if threads else {}))


def retrain(parent: str | Path, source: Source, out: str | Path, episodes: int,
            seed: int = 0, threads: int | None = None, resume: bool = False,
            progress: Any = None) -> dict[str, Any]:
    """Fine-tune the model at ``parent`` on a spec or pool, as a new run in ``out``."""
    from rfdan.agent import read_checkpoint
    from rfdan.train import train
    data = read_checkpoint(parent, "model")
    config = retrain_config(data["train_config"], parent, episodes, seed, threads)
    return train(source, config, out, resume=resume, progress=progress)
