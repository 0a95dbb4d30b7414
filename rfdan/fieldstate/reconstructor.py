"""The reconstructor: full spectra from partial looks (paper 3.3.2 step ii, section 4.4).

Field state estimation starts from what a fielded receiver recorded: per step the window
it looked at and the detections there. The reconstructor turns that into P(signal) at
every (step, band) of the episode, looking both ways in time (it runs offline, after the
episode). The paper names two architectures; both are here:

- ``birnn``: a bidirectional ConvLSTM (``rfdan/dan/convlstm.py``): one ConvLSTM runs forward
  and one backward over time, each convolving over bands, and a 1x1 convolution of both
  hidden states gives each band's logit.
- ``unet``: a two-level U-net over the time x band grid.

Both read two channels per (step, band): *looked at* (the observation mask) and
*detected* (1 where looked and detected). They are trained offline, apart from the DAN, on
simulated episodes whose looks are made as field looks are (the deployed controller's,
plus scan and random for variety), never on field ground truth: binary cross-entropy
against the simulated state. Which specs they train on is a config key (default: the
lab spec and the broad search space of the spec estimator, half each).

Shapes: ``B`` episodes, ``T`` steps, ``F`` bands, ``H`` hidden channels.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as tf

from rfdan.dan.convlstm import ConvLSTM
from rfdan.errors import ConfigError

ARCHITECTURES = ("birnn", "unet")


def look_grid(actions: np.ndarray, observed: np.ndarray, bands: int) -> np.ndarray:
    """``(n, 2, T, F)`` float32: channel 0 looked at, channel 1 detected, from the records
    ``actions (n, T)`` (lowest band of each window) and ``observed (n, T, k)``."""
    n, steps, k = observed.shape
    grid = np.zeros((n, 2, steps, bands), np.float32)
    rows, times = np.ogrid[:n, :steps]
    for j in range(k):
        grid[rows, 0, times, actions + j] = 1.0
        grid[rows, 1, times, actions + j] = observed[:, :, j]
    return grid


class BiConvLSTMReconstructor(nn.Module):
    """Forward and backward ConvLSTMs over time, convolving over bands."""

    def __init__(self, channels: int = 16, kernel_size: int = 3):
        super().__init__()
        self.forward_lstm = ConvLSTM(2, channels, 1, kernel_size)
        self.backward_lstm = ConvLSTM(2, channels, 1, kernel_size)
        self.head = nn.Conv1d(2 * channels, 1, 1)

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        """``grid (B, 2, T, F)`` -> logits ``(B, T, F)``."""
        seq = grid.permute(0, 2, 1, 3)                       # (B, T, 2, F)
        ahead, _ = self.forward_lstm(seq)                    # (B, T, H, F)
        behind, _ = self.backward_lstm(seq.flip(1))
        hidden = torch.cat([ahead, behind.flip(1)], dim=2)   # (B, T, 2H, F)
        b, t, h, f = hidden.shape
        return self.head(hidden.reshape(b * t, h, f)).view(b, t, f)


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1), nn.ReLU(),
                         nn.Conv2d(cout, cout, 3, padding=1), nn.ReLU())


class UNetReconstructor(nn.Module):
    """A two-level U-net over the (T, F) grid; skips carry the fine detail."""

    def __init__(self, channels: int = 16):
        super().__init__()
        c = channels
        self.down1, self.down2, self.bottom = _block(2, c), _block(c, 2 * c), _block(2 * c, 4 * c)
        self.up2, self.up1 = _block(4 * c + 2 * c, 2 * c), _block(2 * c + c, c)
        self.head = nn.Conv2d(c, 1, 1)

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        """``grid (B, 2, T, F)`` -> logits ``(B, T, F)``."""
        d1 = self.down1(grid)                                # (B, c, T, F)
        d2 = self.down2(tf.max_pool2d(d1, 2, ceil_mode=True))  # (B, 2c, T/2, F/2)
        bottom = self.bottom(tf.max_pool2d(d2, 2, ceil_mode=True))
        u2 = self.up2(torch.cat([tf.interpolate(bottom, size=d2.shape[-2:]), d2], 1))
        u1 = self.up1(torch.cat([tf.interpolate(u2, size=d1.shape[-2:]), d1], 1))
        return self.head(u1)[:, 0]                           # (B, T, F)


@dataclass(frozen=True)
class ReconConfig:
    """How a reconstructor is built and trained; unknown keys are refused."""
    architecture: str = "birnn"
    channels: int = 16
    iterations: int = 400
    batch_episodes: int = 32
    lr: float = 3e-3
    seed: int = 0
    threads: int = 1
    # Training episodes: (spec reference, weight); "search-space" is the spec estimator's
    # broad space (rfdan/feedback/estimate.py's SearchSpace) in the lab spec's geometry.
    train_specs: tuple[tuple[str, float], ...] = (("C1", 0.5), ("search-space", 0.5))
    # Controllers whose looks the training episodes get, in turn: names, or model.pt paths
    # (the deployed controller).
    looks: tuple[str, ...] = ("scan", "random")

    def __post_init__(self) -> None:
        if self.architecture not in ARCHITECTURES:
            raise ConfigError(f"architecture: unknown {self.architecture!r} "
                              f"(choose from {', '.join(ARCHITECTURES)})")
        for key in ("channels", "iterations", "batch_episodes", "threads"):
            if getattr(self, key) < 1:
                raise ConfigError(f"{key}: must be at least 1, got {getattr(self, key)}")

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["train_specs"] = [list(p) for p in self.train_specs]
        data["looks"] = list(self.looks)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<config>") -> ReconConfig:
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ConfigError(f"{source}: {sorted(unknown)[0]}: unknown key (allowed: "
                              f"{', '.join(sorted(known))})")
        data = dict(data)
        if "train_specs" in data:
            data["train_specs"] = tuple((str(r), float(w)) for r, w in data["train_specs"])
        if "looks" in data:
            data["looks"] = tuple(data["looks"])
        return cls(**data)


def build_reconstructor(config: ReconConfig) -> nn.Module:
    if config.architecture == "birnn":
        return BiConvLSTMReconstructor(config.channels)
    return UNetReconstructor(config.channels)
