"""A training run's live view in TensorBoard (opt-in: ``--tensorboard`` on ``rfdan train``
and on every grid command that trains: ``rfdan table``, ``reproduce``, ``feedback
experiment``, ``feedback bootstrap``, ``demo``).

Not a paper concept: a window on the numbers ``metrics.csv`` and ``timing.csv`` already
hold, written as they are made. The x axis is the run's environment steps (episodes x
steps per episode): SB3's ``num_timesteps``, so an SB3 run's curves overlay these in one
TensorBoard. Each iteration adds:

- rfdan's own tags: ``loss/m``, ``loss/q``, ``loss/p``, ``loss/c`` (those its agent has;
  ``rfdan/dan/learner.py``), ``train/epsilon``, ``train/iou`` (the training batch's IoU),
  ``validation/cumulative_iou`` and ``validation/block_iou_late`` (at each validation),
  ``speed/env_steps_per_s``;
- the same numbers under the tags SB3's DQN writes, where the meaning is the same:
  ``rollout/exploration_rate`` (epsilon), ``train/loss`` (Q's loss), ``time/fps``
  (environment steps per second) and ``time/episodes``.

Once, at the start (and again after a resume), the run's config goes in as text (tag
``config``: every setting, as ``config.yaml`` holds it) and as TensorBoard hyperparameters
(its scalar settings; the metric ``validation/cumulative_iou``), so runs of a grid are
compared in the HParams tab.

Files go to ``RUN/tensorboard/`` (``tensorboard --logdir runs`` shows every run beside
the others; a grid's runs are under ``OUT/runs``). They hold wall-clock times, so unlike
``metrics.csv`` they differ between two runs of the same seed, and kept cells do not
carry them. torch's ``SummaryWriter`` needs the ``tb`` extra (``pip install -c
constraints.txt 'rfdan[tb]'``); without it the option is one line.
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
# ... and the tags SB3's DQN logs the same numbers under (its logger's keys)
SB3_TAGS = {"epsilon": "rollout/exploration_rate", "loss_q": "train/loss",
            "env_steps_per_s": "time/fps", "episodes": "time/episodes"}
HPARAM_METRIC = "validation/cumulative_iou"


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
                 episodes: int = 0, steps: int = 1):
        check_tensorboard()
        from torch.utils.tensorboard import SummaryWriter
        self.steps = steps                       # environment steps per episode
        self.writer = SummaryWriter(log_dir=str(Path(run_dir) / "tensorboard"))
        if config is not None:  # the run's settings, one "key: value" line each
            import yaml
            text = yaml.safe_dump(config, sort_keys=False)
            self.writer.add_text("config", "    " + text.replace("\n", "\n    "),
                                 episodes * steps)
            self._hparams(config)

    def _hparams(self, config: dict[str, Any]) -> None:
        """The config's scalar settings as hyperparameters, in this run's own event file
        (``SummaryWriter.add_hparams`` would open a folder of its own)."""
        from torch.utils.tensorboard.summary import hparams
        values = {k: v for k, v in config.items()
                  if isinstance(v, (bool, int, float, str)) and v is not None}
        file_writer = self.writer.file_writer   # the run's own event file, made in __init__
        assert file_writer is not None
        for summary in hparams(values, {HPARAM_METRIC: 0.0}):
            file_writer.add_summary(summary)

    def add(self, episodes: int, *rows: dict[str, Any]) -> None:
        """The rows' known columns at ``episodes`` (written at its environment steps); a
        column in two rows is written once."""
        merged = {k: v for row in reversed(rows) for k, v in row.items()}
        merged["episodes"] = episodes
        x = episodes * self.steps
        for tags in (TAGS, SB3_TAGS):
            for key, tag in tags.items():
                value = merged.get(key)
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    self.writer.add_scalar(tag, value, x)

    def close(self) -> None:
        self.writer.close()
