"""A trained DAN as a controller.

Paper section 3.2 ("after training, only Q is used for autonomous control"; M gives the
prediction that is scored). :class:`DANController` drives a network through the shared
controller interface (``rfdan/control/controllers.py``), so ``rfdan eval`` and ``rfdan show`` treat
a trained agent like any hand-coded one. :func:`load_agent` reads one from its ``model.pt``
(the format: ``rfdan/dan/checkpoint.py``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from rfdan.control.controllers import Controller
from rfdan.dan.checkpoint import load_network
from rfdan.dan.networks import DANNetwork
from rfdan.errors import RfdanError
from rfdan.world.observation import StepEncoder
from rfdan.world.spec import Geometry


class DANController(Controller):
    """Greedy on Q; predicts with M. One network step per environment step, on the
    network's own device (inputs go there, outputs come back as numpy arrays)."""

    def __init__(self, net: DANNetwork, name: str = "dan"):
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
        self.scores: np.ndarray | None = None
        self.class_logits: torch.Tensor | None = None
        with torch.inference_mode():  # acting records no graph and no version counters
            self.state = self.net.initial_state(n)
            out, self.state = self.net.step(torch.from_numpy(self.encoder.blank_features()).to(self.device), self.state)
        self.q = out.q.cpu().numpy()  # (n, A): values of the first action

    def act(self, t: int) -> np.ndarray:
        return np.argmax(self.q, axis=1).astype(np.int64)

    def observe(self, t: int, actions: np.ndarray, sampled: np.ndarray,
                observed: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            x = torch.from_numpy(self.encoder.features(sampled, observed, self.scores)).to(self.device)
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


def load_agent(path: str | Path) -> DANController:
    """A trained agent from its ``model.pt``, ready for the evaluation harness."""
    net, data = load_network(path)
    return DANController(net, name=f"{data['train_config'].get('agent', 'dan')} ({path})")
