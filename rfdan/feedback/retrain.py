"""Retraining: a trained DAN continued on the estimated field spec's pool (paper section
3.3.1, steps (iii)-(v): "add the resulting estimated field spec to a pool of training
specs", "train from the spec pool").

:func:`retrain` continues a trained model on a spec or pool as a new run that names its
parent (``rfdan/dan/train.py``, ``config.parent``); :func:`retrain_config` is the rule for
the child's settings, shared with Table 4's fine-tuning.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from rfdan.dan.checkpoint import read_checkpoint
from rfdan.dan.config import NET_KEYS, TrainConfig
from rfdan.dan.train import train
from rfdan.world.sources import Source


def retrain_config(parent_config: dict[str, Any], parent: str | Path, episodes: int,
                   seed: int, threads: int | None = None) -> TrainConfig:
    """The config of a fine-tuning run: the parent's, continued from its weights with a
    short exploration phase (epsilon 0.3 -> end over a fifth of the episodes), on the
    generator stream after the parent's, so it does not draw its parent's episodes again.
    The warm-ups are the parent's past: a fine-tuning run does not repeat them (and the
    field's partial supervision admits none)."""
    known = {f.name for f in dataclasses.fields(TrainConfig)} | set(NET_KEYS)
    base = TrainConfig.from_saved({k: v for k, v in parent_config.items() if k in known})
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
    data = read_checkpoint(parent, "model")
    config = retrain_config(data["train_config"], parent, episodes, seed, threads)
    return train(source, config, out, resume=resume, progress=progress)
