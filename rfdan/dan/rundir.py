"""A training run's directory: its files, checkpoints, resume, and the lock that claims it.

Not a paper concept: what keeps a user's runs safe. A run directory holds

- ``config.yaml`` (the resolved training and network config) and ``spec.yaml`` (the spec
  or pool), written when the run starts;
- ``metrics.csv`` (iteration, episodes, epsilon, losses, training IoU, validation IoU)
  and ``timing.csv`` (the same iterations with wall-clock seconds);
- ``model.pt`` (the latest weights + configs + spec), ``best.pt`` (the best validation so
  far) and ``checkpoint.pt`` (everything needed to resume).

Every file is written atomically (``rfdan/atomic.py``), checkpoint last, so a run killed
at any moment leaves files that resume to the result of an uninterrupted run: rows of
the CSVs beyond the checkpoint's iteration are dropped on resume. ``.lock`` is held with
``flock`` while a process trains there, so a second ``rfdan train`` on the same ``--out``
refuses; the operating system releases it when the process dies, however it dies.
"""
from __future__ import annotations

import csv
import fcntl
import io
import os
from pathlib import Path
from typing import Any

import torch
import yaml

from rfdan.atomic import atomic_write_bytes, atomic_write_text, claim_folder
from rfdan.dan.checkpoint import FORMAT, read_checkpoint, save_model
from rfdan.errors import RfdanError

METRIC_FIELDS = ["iteration", "episodes", "epsilon", "loss_m", "loss_q", "loss_p", "loss_c",
                 "train_iou", "eval_cumulative_iou", "eval_block_iou_late"]
TIMING_FIELDS = ["iteration", "episodes", "wall_s", "train_s", "env_steps_per_s",
                 "eval_cumulative_iou", "eval_block_iou_late", "device"]


def _write_csv(path: Path, fieldnames: list[str], rows: list[dict[str, Any]]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fieldnames, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buffer.getvalue())


def _read_csv(path: Path, upto: int) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with path.open() as f:
        return [row for row in csv.DictReader(f) if int(row["iteration"]) <= upto]


class RunDirectory:
    """The files of one run; see the module docstring."""

    def __init__(self, out: str | Path):
        self.out = Path(out)
        self.metrics: list[dict[str, Any]] = []
        self.timing: list[dict[str, Any]] = []
        self.best = -1.0   # best validation cumulative IoU so far (best.pt)
        self.wall_s = 0.0  # seconds of the training loop, evaluation and checkpoints included
        # ... and this process's CPU seconds over the same loop (all its threads); None when
        # resumed from a checkpoint made before rfdan counted them (the total is unknown).
        self.cpu_s: float | None = 0.0
        self._lock: int | None = None

    @property
    def has_run(self) -> bool:
        return (self.out / "checkpoint.pt").exists() or (self.out / "model.pt").exists()

    def claim(self) -> None:
        """Lock the directory for this process, or refuse in one line."""
        claim_folder(self.out, "--out")  # never into a folder of someone else's files
        try:
            fd = os.open(self.out / ".lock", os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise RfdanError(f"--out: {self.out}: cannot use it as a run directory: "
                             f"{exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise RfdanError(f"--out: {self.out} is in use by another rfdan train; wait for "
                             "it or choose another --out") from None
        self._lock = fd

    def release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)  # closing the descriptor releases the flock
            self._lock = None

    def write_run_files(self, config: dict[str, Any], net_config: dict[str, Any],
                        source) -> None:
        resolved = {"train": config, "net": net_config}
        atomic_write_text(self.out / "config.yaml", yaml.safe_dump(resolved, sort_keys=False))
        atomic_write_text(self.out / "spec.yaml", source.to_yaml())

    def save(self, learner, config: dict[str, Any], best: bool = False) -> None:
        """The logs, model.pt, best.pt (when ``best``) and, last, checkpoint.pt."""
        _write_csv(self.out / "metrics.csv", METRIC_FIELDS, self.metrics)
        _write_csv(self.out / "timing.csv", TIMING_FIELDS, self.timing)
        save_model(self.out / "model.pt", learner.net, config, learner.source)
        if best:
            self.best = float(self.metrics[-1]["eval_cumulative_iou"])
            save_model(self.out / "best.pt", learner.net, config, learner.source)
        state = {"format": FORMAT, "train_config": config, "spec": learner.source.to_dict(),
                 "net_config": learner.net.config.to_dict(), **learner.state_dict(),
                 "wall_s": self.wall_s, "cpu_s": self.cpu_s, "best": self.best}
        buffer = io.BytesIO()
        torch.save(state, buffer)
        atomic_write_bytes(self.out / "checkpoint.pt", buffer.getvalue())

    def read_checkpoint(self) -> dict[str, Any]:
        """The last checkpoint; the logs are cut back to its iteration."""
        if not (self.out / "checkpoint.pt").is_file():
            raise RfdanError(f"--resume: {self.out} holds no checkpoint.pt to resume from")
        data = read_checkpoint(self.out / "checkpoint.pt")
        iteration = data["counters"][0]
        self.wall_s, self.best = data["wall_s"], data["best"]
        # Absent from checkpoints made before 2026-12-20: unknown, unless none was spent yet.
        self.cpu_s = data.get("cpu_s", 0.0 if iteration == 0 else None)
        self.metrics = _read_csv(self.out / "metrics.csv", iteration)
        self.timing = _read_csv(self.out / "timing.csv", iteration)
        return data
