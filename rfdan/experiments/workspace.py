"""The experiment runner: cached, resumable steps under one results folder.

Not a paper concept but the machinery behind every figure and table command (``rfdan
feedback experiment ...``, ``rfdan table 2``, ``rfdan table 3``, ``rfdan reproduce``).
The grid runner (``rfdan/grid/runner.py``) runs an experiment's independent cells; each cell is a
plain function that asks a :class:`Workspace` for what it needs -- a trained model, an
evaluation, a deployment's estimated spec -- by name. Each answer is a file under the workspace root:

- ``runs/NAME/`` a training run (``rfdan/dan/train.py``); ``done.json`` marks it finished. An
  unfinished one resumes from its checkpoint, so an interrupted experiment continues
  where it stopped and, for the same seed, reaches the same result.
- ``evals/NAME.json`` an evaluation (``rfdan/control/evaluate.py``).
- ``estimates/NAME.yaml`` (+ ``NAME.records.npz``, ``NAME.json``) a deployment and the
  spec estimated from it (``rfdan/feedback/deploy.py``).

A step whose file exists is read back, not redone; the files are written atomically.
Every step logs one line when it starts and one when it ends, with the time it took; a
training run also logs one at each validation (episodes, validation IoU, its time).
"""
from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rfdan.atomic import atomic_write_json, atomic_write_text, read_json
from rfdan.control.controllers import Controller
from rfdan.control.evaluate import evaluate
from rfdan.dan.curves import read_curve  # noqa: F401  (the runners read their cells' curves)
from rfdan.errors import file_name
from rfdan.feedback.estimate import field_estimate
from rfdan.grid.cells import record_output, tensorboard_wanted
from rfdan.log import logger
from rfdan.world.sources import Source

LOG = logger("experiments")  # rfdan/log.py: a line at a time, through logging

Log = Callable[[str], None]


class Workspace:
    """Named, cached steps of an experiment under ``root``; see the module docstring."""

    def __init__(self, root: str | Path, total_steps: int, log: Log = LOG,
                 threads: int | None = None, tensorboard: bool = False):
        self.root = Path(root)
        self.total, self.done, self.log, self.threads = total_steps, 0, log, threads
        self.tensorboard = tensorboard  # or the grid's --tensorboard, in a cell
        self.started = time.perf_counter()

    def _step(self, what: str) -> float:
        self.done += 1
        elapsed = time.perf_counter() - self.started
        count = f"[{self.done}/{self.total}] " if self.total else ""
        self.log(f"{count}{what} ({elapsed:.0f} s into this invocation)")
        return time.perf_counter()

    def _finished(self, what: str, start: float, detail: str = "") -> None:
        self.log(f"      done: {what} in {time.perf_counter() - start:.1f} s{detail}")

    def _progress(self, name: str, episodes: int, row: dict[str, Any]) -> None:
        """A training run's line at each validation (a grid's cell or the demo)."""
        if "eval_cumulative_iou" in row:
            self.log(f"      {name}: {row['episodes']}/{episodes} episodes, validation "
                     f"cumulative IoU {row['eval_cumulative_iou']:.3f} "
                     f"({row['wall_s']:.0f} s, {row['env_steps_per_s']} env-steps/s)")

    # -- training ---------------------------------------------------------------------
    def train(self, name: str, source: Source, config: Any) -> Path:
        """A model trained on ``source`` with ``config`` (best.pt of ``runs/NAME``)."""
        from rfdan.dan.train import train
        out = self.root / "runs" / file_name(name, "a workspace step")
        if (out / "done.json").is_file():
            self.done += 1
            record_output(self.root, out)
            return out / "best.pt"
        if self.threads:
            config = config.replace(threads=self.threads)
        resume = (out / "checkpoint.pt").is_file()
        if not resume and (out / "model.pt").is_file():
            # Stopped inside its first save (model.pt is written before checkpoint.pt):
            # nothing was learned yet, and this folder is the workspace's own.
            shutil.rmtree(out)
        start = self._step(f"{'resume' if resume else 'train'} {name}: {config.episodes} episodes"
                           + (f" from {Path(config.parent).parent.name}" if config.parent else ""))
        summary = train(source, config, out, resume=resume,
                        progress=lambda n, row: self._progress(name, config.episodes, row),
                        tensorboard=self.tensorboard or tensorboard_wanted())
        atomic_write_json(out / "done.json", summary)
        record_output(self.root, out)
        self._finished(name, start, f", eval cumulative IoU {summary['eval_cumulative_iou']}")
        return out / "best.pt"

    def retrain(self, name: str, parent: Path, source: Source, episodes: int, seed: int) -> Path:
        """``parent`` fine-tuned on ``source`` (``rfdan/feedback/deploy.py``)."""
        from rfdan.dan.checkpoint import read_checkpoint
        from rfdan.feedback.retrain import retrain_config
        out = self.root / "runs" / file_name(name, "a workspace step")
        if (out / "done.json").is_file():
            self.done += 1
            record_output(self.root, out)
            return out / "best.pt"
        config = retrain_config(read_checkpoint(parent, "model")["train_config"], parent,
                                episodes, seed)
        return self.train(name, source, config)

    # -- evaluation -------------------------------------------------------------------
    def evaluate(self, name: str, make: Callable[[], Controller], source: Source,
                 episodes: int, seed: int, label: str, last_block: int = 0) -> dict[str, Any]:
        """Evaluation ``name`` of the controller ``make()`` builds (cached JSON);
        ``last_block`` as ``rfdan/control/evaluate.py`` takes it."""
        path = self.root / "evals" / f"{file_name(name, 'a workspace step')}.json"
        if path.is_file():
            self.done += 1
            record_output(self.root, path)
            return read_json(path, "a stored evaluation")
        start = self._step(f"evaluate {name}")
        result = evaluate(make(), source, episodes=episodes, seed=seed, label=label,
                          last_block=last_block).to_json()
        atomic_write_json(path, result)
        record_output(self.root, path)
        self._finished(name, start, f", cumulative IoU {result['cumulative_iou']:.3f}")
        return result

    # -- deployment and estimation ----------------------------------------------------
    def estimate(self, name: str, make: Callable[[], Controller], field: Source,
                 episodes: int, seed: int) -> Path:
        """Deploy ``make()`` on ``field``, estimate a spec from the records alone."""
        path = self.root / "estimates" / f"{file_name(name, 'a workspace step')}.yaml"
        if path.is_file():
            self.done += 1
            self._record_estimate(name)
            return path
        start = self._step(f"deploy and estimate {name}: {episodes} field episodes")
        # An experiment goes on past a deployment that saw nothing (its estimate is then
        # the search space, and its report says so); ``rfdan feedback estimate`` refuses.
        estimate, records, accuracy = field_estimate(
            make(), field, episodes, seed, name, self.root / "estimates" / f"{name}.records.npz",
            if_nothing="prior")
        report: dict[str, Any] = {"pairs_found": estimate.tracks, "counts": estimate.counts,
                                  "notes": estimate.notes, "controller": records.controller}
        if accuracy is not None:  # the truth, for the report only
            report["accuracy"] = accuracy
        atomic_write_json(self.root / "estimates" / f"{name}.json", report)
        atomic_write_text(path, estimate.spec.to_yaml())
        self._record_estimate(name)
        self._finished(name, start, "".join(f"; {note}" for note in estimate.notes))
        return path

    def _record_estimate(self, name: str) -> None:
        for suffix in (".yaml", ".json", ".records.npz"):
            if (self.root / "estimates" / f"{name}{suffix}").is_file():
                record_output(self.root, self.root / "estimates" / f"{name}{suffix}")


