"""The generator: more full-state episodes from stored ones (paper 3.3.2 step iv).

"Sample stored sequences to initialise an RNN-based generator that emits extended
sequences." The generator is a causal ConvLSTM over time (``rfdan/dan/convlstm.py``,
convolving over bands, so one small kernel serves every band) trained by next-step
prediction on stored full-state sequences (reconstructed ones, ``rfdan/world/store.py``): from
the states of steps ``0..t`` it gives P(signal) at every band of step ``t + 1``.

To emit, it is *primed* with the first ``prime`` steps of a stored sequence (teacher
forcing: those steps are copied as they are) and then runs on its own output. Each new
step is binarised by a stated rule, ``sample`` (default: a band is on where a uniform
draw is below its probability, so the emitted episodes vary) or ``threshold`` (on where
P >= 0.5, deterministic). The uniform draws come from a numpy generator passed in, never
from inside the network. An emission may be longer than the stored episodes.

Shapes: ``B`` sequences, ``T`` steps, ``F`` bands, ``H`` hidden channels.
"""
from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as tf

from rfdan.atomic import atomic_write_bytes
from rfdan.dan.checkpoint import read_checkpoint
from rfdan.dan.convlstm import ConvLSTM
from rfdan.errors import ConfigError, RfdanError
from rfdan.log import logger
from rfdan.world.streams import generators

LOG = logger("fieldstate")  # rfdan/log.py: a line at a time, through logging

FORMAT = "rfdan-generator-1"
RULES = ("sample", "threshold")


class StateGenerator(nn.Module):
    """A causal ConvLSTM: the states of steps ``0..t`` -> logits of step ``t + 1``."""

    def __init__(self, channels: int = 16, layers: int = 1):
        super().__init__()
        self.lstm = ConvLSTM(1, channels, layers)
        self.head = nn.Conv1d(channels, 1, 1)

    def forward(self, states: torch.Tensor, memory=None):
        """``states (B, T, F)`` -> next-step logits ``(B, T, F)`` and the LSTM state."""
        hidden, memory = self.lstm(states[:, :, None].float(), memory)   # (B, T, H, F)
        b, t, h, f = hidden.shape
        return self.head(hidden.reshape(b * t, h, f)).view(b, t, f), memory


@dataclass(frozen=True)
class GeneratorConfig:
    channels: int = 16
    iterations: int = 300
    batch_episodes: int = 32
    lr: float = 3e-3
    seed: int = 0
    threads: int = 1

    def __post_init__(self) -> None:
        for key, value in asdict(self).items():
            if key != "lr" and key != "seed" and value < 1:
                raise ConfigError(f"{key}: must be at least 1, got {value}")


def train_generator(states: np.ndarray, config: GeneratorConfig, out: str | Path,
                    log: Callable[[str], None] = LOG) -> Path:
    """Train on stored ``states (n, T, F)`` by next-step prediction; writes ``generator.pt``."""
    if states.ndim != 3 or len(states) < 1:
        raise RfdanError(f"generator: needs (episodes, steps, bands) states, got {states.shape}")
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    (rng,) = generators(config.seed, 1)
    net = StateGenerator(config.channels)
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr)
    data = torch.from_numpy(np.ascontiguousarray(states, np.float32))
    losses = []
    for it in range(config.iterations):
        rows = torch.from_numpy(rng.integers(0, len(data), config.batch_episodes))
        batch = data[rows]                                   # (B, T, F)
        logits, _ = net(batch[:, :-1])
        loss = tf.binary_cross_entropy_with_logits(logits, batch[:, 1:])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
        if (it + 1) % 50 == 0 or it + 1 == config.iterations:
            log(f"iteration {it + 1}/{config.iterations}: loss {np.mean(losses[-50:]):.4f}")
    buffer = io.BytesIO()
    torch.save({"format": FORMAT, "config": asdict(config), "state_dict": net.state_dict(),
                "losses": losses}, buffer)
    return atomic_write_bytes(Path(out) / "generator.pt", buffer.getvalue())


def load_generator(path: str | Path) -> StateGenerator:
    data = read_checkpoint(path, "generator", FORMAT)
    net = StateGenerator(GeneratorConfig(**data["config"]).channels)
    net.load_state_dict(data["state_dict"])
    return net.eval()


@torch.no_grad()
def emit(net: StateGenerator, primes: np.ndarray, prime: int, steps: int,
         rng: np.random.Generator, rule: str = "sample") -> np.ndarray:
    """Episodes ``(B, steps, F)`` uint8: the first ``prime`` steps of ``primes (B, >=prime,
    F)`` copied, the rest emitted one step at a time and binarised by ``rule``."""
    if rule not in RULES:
        raise RfdanError(f"--rule: unknown rule {rule!r} (choose from {', '.join(RULES)})")
    if not 1 <= prime <= min(steps, primes.shape[1]):
        raise RfdanError(f"--prime: must lie in 1..{min(steps, primes.shape[1])}, got {prime}")
    b, _, bands = primes.shape
    out = np.zeros((b, steps, bands), np.uint8)
    out[:, :prime] = primes[:, :prime]
    logits, memory = net(torch.from_numpy(out[:, :prime].astype(np.float32)))
    p = torch.sigmoid(logits[:, -1]).numpy()                 # P(step `prime`)
    for t in range(prime, steps):
        u = rng.random((b, bands))
        out[:, t] = (u < p) if rule == "sample" else (p >= 0.5)
        logits, memory = net(torch.from_numpy(out[:, t:t + 1].astype(np.float32)), memory)
        p = torch.sigmoid(logits[:, -1]).numpy()
    return out
