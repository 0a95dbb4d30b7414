"""A training run's live view in TensorBoard (opt-in: ``rfdan train --tensorboard``).

Not a paper concept: a window on the numbers ``metrics.csv`` and ``timing.csv`` already
hold, written as they are made. Each iteration adds, at its episode count (the x axis
every rfdan curve uses):

- ``loss/m``, ``loss/q``, ``loss/p``, ``loss/c``: the losses the iteration's steps made
  (those its agent has; ``rfdan/dan/learner.py``);
- ``train/epsilon`` and ``train/iou``: the exploration rate and the training batch's IoU;
- ``validation/cumulative_iou`` and ``validation/block_iou_late``: at each validation;
- ``speed/env_steps_per_s``: the iteration's environment steps per second.

Once, at the start (and again after a resume), the run's config goes in as text (tag
``config``: every setting, as ``config.yaml`` holds it), so a run seen in TensorBoard says
how it was made.

Files go to ``RUN/tensorboard/`` (``tensorboard --logdir runs`` shows every run beside
the others). They hold wall-clock times, so unlike ``metrics.csv`` they differ between
two runs of the same seed. torch's ``SummaryWriter`` needs the ``tb`` extra
(``pip install -c constraints.txt 'rfdan[tb]'``); without it the option is one line.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from rfdan.errors import RfdanError

# metrics.csv / timing.csv column -> TensorBoard tag
TAGS = {"loss_m": "loss/m", "loss_q": "loss/q", "loss_p": "loss/p", "loss_c": "loss/c",
        "epsilon": "train/epsilon", "train_iou": "train/iou",
        "eval_cumulative_iou": "validation/cumulative_iou",
        "eval_block_iou_late": "validation/block_iou_late",
        "env_steps_per_s": "speed/env_steps_per_s"}


def check_tensorboard() -> None:
    """Refuse, in one line, before any training, where the ``tb`` extra is missing."""
    try:
        import tensorboard  # noqa: F401  (SummaryWriter imports it)
    except ImportError:
        raise RfdanError("--tensorboard: needs the tb extra (pip install -c constraints.txt "
                         "'rfdan[tb]')") from None


class TensorBoardLog:
    """Scalars of each iteration's metrics and timing rows, to ``RUN/tensorboard/``."""

    def __init__(self, run_dir: str | Path, config: dict[str, Any] | None = None,
                 episodes: int = 0):
        check_tensorboard()
        from torch.utils.tensorboard import SummaryWriter
        self.writer = SummaryWriter(log_dir=str(Path(run_dir) / "tensorboard"))
        if config is not None:  # the run's settings, one "key: value" line each
            import yaml
            text = yaml.safe_dump(config, sort_keys=False)
            self.writer.add_text("config", "    " + text.replace("\n", "\n    "), episodes)

    def add(self, episodes: int, *rows: dict[str, Any]) -> None:
        """The rows' known columns at ``episodes``; a column in two rows is written once."""
        merged = {k: v for row in reversed(rows) for k, v in row.items()}
        for key, tag in TAGS.items():
            value = merged.get(key)
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                self.writer.add_scalar(tag, value, episodes)

    def close(self) -> None:
        self.writer.close()
