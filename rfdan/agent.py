"""A trained DAN as a controller, and its checkpoint file.

Paper section 3.2 ("after training, only Q is used for autonomous control"; M gives the
prediction that is scored). :class:`DANController` drives a network through the shared
controller interface (``rfdan/controllers.py``), so ``rfdan eval`` and ``rfdan show`` treat
a trained agent like any hand-coded one. ``model.pt`` holds the weights, the network and
training configs and the spec it was trained on; it loads with ``weights_only=True``.
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rfdan.atomic import atomic_write_bytes
from rfdan.controllers import Controller
from rfdan.dan import NetConfig, build_network
from rfdan.encoding import StepEncoder
from rfdan.errors import RfdanError
from rfdan.spec import Geometry, Spec

FORMAT = "rfdan-dan-1"


class DANController(Controller):
    """Greedy on Q; predicts with M. One network step per environment step, on the
    network's own device (inputs go there, outputs come back as numpy arrays)."""

    def __init__(self, net: torch.nn.Module, name: str = "dan"):
        self.net = net
        self.name = name
        self.device = next(net.parameters()).device

    def reset(self, geometry: Geometry, n: int, rng: np.random.Generator) -> None:
        super().reset(geometry, n, rng)
        config = self.net.config
        g = geometry
        if ((g.bands, g.receiver_bands, g.n_classes)
                != (config.bands, config.receiver_bands, config.classes)):
            raise RfdanError(f"--spec: the spectrum has {g.bands} bands, receiver_bands "
                             f"{g.receiver_bands} and {g.n_classes} classes; the model "
                             f"was built for {config.bands}, {config.receiver_bands} and "
                             f"{config.classes}")
        self.net.eval()
        self.encoder = StepEncoder(n, g.bands, config.classes, config.on_off_ages)
        self.scores = None
        self.class_logits = None
        with torch.no_grad():
            self.state = self.net.initial_state(n)
            out, self.state = self.net.step(self.encoder.blank().to(self.device), self.state)
        self.q = out.q.cpu().numpy()  # (n, A): values of the first action

    def act(self, t: int) -> np.ndarray:
        return np.argmax(self.q, axis=1).astype(np.int64)

    def observe(self, t: int, actions: np.ndarray, sampled: np.ndarray,
                observed: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            x = self.encoder.step(sampled, observed, self.scores).to(self.device)
            out, self.state = self.net.step(x, self.state)
        self.q = out.q.cpu().numpy()
        self.class_logits = out.c
        return torch.sigmoid(out.m).cpu().numpy()

    def observe_reports(self, t: int, sampled: np.ndarray, scores: np.ndarray) -> None:
        self.scores = scores

    def class_probabilities(self) -> np.ndarray | None:
        if self.class_logits is None:
            return None
        return torch.softmax(self.class_logits, -1).cpu().numpy()

    def action_values(self) -> np.ndarray:
        return self.q

    def describe(self, e: int) -> str:
        q = self.q[e]
        top = np.argsort(q)[::-1][:3]
        return "  Q's next choices: " + ", ".join(f"band {a} ({q[a]:.3f})" for a in top)


class EpsilonGreedy(Controller):
    """Wraps a controller: with probability ``epsilon`` a uniformly random action instead."""

    def __init__(self, inner: Controller, epsilon: float):
        self.inner, self.epsilon, self.name = inner, epsilon, inner.name

    def reset(self, geometry: Geometry, n: int, rng: np.random.Generator) -> None:
        super().reset(geometry, n, rng)
        self.inner.reset(geometry, n, rng)

    def act(self, t: int) -> np.ndarray:
        actions = self.inner.act(t)
        explore = self.rng.random(self.n) < self.epsilon
        random_actions = self.rng.integers(0, self.geometry.n_actions, size=self.n)
        return np.where(explore, random_actions, actions).astype(np.int64)

    def observe(self, t, actions, sampled, observed):
        return self.inner.observe(t, actions, sampled, observed)

    def observe_reports(self, t, sampled, scores):
        self.inner.observe_reports(t, sampled, scores)

    def class_probabilities(self):
        return self.inner.class_probabilities()


def save_model(path: str | Path, net: torch.nn.Module, train_config: dict[str, Any],
               spec: Spec) -> Path:
    """Write ``model.pt`` atomically: weights + network config + training config + spec."""
    buffer = io.BytesIO()
    torch.save({"format": FORMAT, "net_config": net.config.to_dict(),
                "train_config": train_config, "spec": spec.to_dict(),
                "state_dict": {k: v.cpu() for k, v in net.state_dict().items()}}, buffer)
    return atomic_write_bytes(path, buffer.getvalue())


def read_checkpoint(path: str | Path, what: str = "checkpoint",
                    expected: str = FORMAT) -> dict[str, Any]:
    """Load a file written by rfdan (a torch file whose ``format`` is ``expected``); any
    problem is one clear :class:`RfdanError`."""
    path = Path(path)
    if not path.is_file():
        raise RfdanError(f"{path}: no such {what}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged file
        reason = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise RfdanError(f"{path}: not a readable rfdan {what} ({reason})") from None
    if not isinstance(data, dict) or data.get("format") != expected:
        raise RfdanError(f"{path}: not an rfdan {what} (format {expected} expected)")
    return data


def load_network(path: str | Path) -> tuple[torch.nn.Module, dict[str, Any]]:
    """The network of a ``model.pt`` (or ``checkpoint.pt``) and the file's contents."""
    data = read_checkpoint(path, "model")
    try:
        net = build_network(NetConfig(**data["net_config"]))
        net.load_state_dict(data["state_dict"])
    except (KeyError, TypeError, RuntimeError, ValueError) as exc:
        reason = str(exc).splitlines()[0][:120]
        raise RfdanError(f"{path}: model does not match its config ({reason})") from None
    return net, data


def load_agent(path: str | Path) -> DANController:
    """A trained agent from its ``model.pt``, ready for the evaluation harness."""
    net, data = load_network(path)
    return DANController(net, name=f"{data['train_config'].get('agent', 'dan')} ({path})")
