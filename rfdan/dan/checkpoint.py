"""The checkpoint format: a trained DAN's ``model.pt`` (and a run's ``checkpoint.pt``).

Paper section 3.2 ("after training, only Q is used for autonomous control"): what a run
keeps of a DAN. ``model.pt`` holds the weights, the network and training configs and the
spec it was trained on, in the format ``FORMAT``; it loads with ``weights_only=True``, and
any problem with a file is one :class:`~rfdan.errors.RfdanError` line.
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import torch

from rfdan.atomic import atomic_write_bytes
from rfdan.dan.networks import DANNetwork, NetConfig, build_network
from rfdan.errors import RfdanError
from rfdan.world.sources import Source

FORMAT = "rfdan-dan-1"


def save_model(path: str | Path, net: DANNetwork, train_config: dict[str, Any],
               spec: Source) -> Path:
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


def load_network(path: str | Path) -> tuple[DANNetwork, dict[str, Any]]:
    """The network of a ``model.pt`` (or ``checkpoint.pt``) and the file's contents."""
    data = read_checkpoint(path, "model")
    try:
        net = build_network(NetConfig(**data["net_config"]))
        net.load_state_dict(data["state_dict"])
    except (KeyError, TypeError, RuntimeError, ValueError) as exc:
        reason = str(exc).splitlines()[0][:120]
        raise RfdanError(f"{path}: model does not match its config ({reason})") from None
    # A run that diverged saves no such model, but a file may hold one: it would predict
    # NaN everywhere (an IoU of 0 with no word) or, as a parent, diverge at once.
    bad = [name for name, value in net.state_dict().items()
           if value.is_floating_point() and not bool(value.isfinite().all())]
    if bad:
        raise RfdanError(f"{path}: the model's weights hold NaN or infinity ({bad[0]}"
                         f"{f' and {len(bad) - 1} more' if len(bad) > 1 else ''}); it "
                         "cannot predict")
    return net, data
