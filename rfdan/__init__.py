"""rfdan: learned sensor control for RF spectrum monitoring.

A reimplementation of "Sensor Control for Information Gain in Dynamic, Sparse and
Partially Observed Environments" (Burns, Sundaresan, Sequeira, Sadhu; SRI International):
Deep Anticipatory Networks (DANs) with ConvLSTM layers that choose which band of a wide
spectrum a band-limited receiver looks at, so that it can report every band's state at
every step. One concept per file, in packages by layer, lowest first: ``world``,
``control``, ``envs``, ``dan``, ``feedback``, ``fieldstate``, ``experiments``, ``cli``
(``docs/index.md`` maps them to the paper's sections and gives the reading order).

The few names a Python user needs are here, loaded on first use, so that ``import rfdan``
stays light (no torch until a DAN is asked for)::

    import rfdan
    spec = rfdan.load_spec("A")
    result = rfdan.evaluate(rfdan.make_controller("scan"), spec, episodes=100, seed=0)
    run = rfdan.train(spec, rfdan.load_config("convlstm").replace(episodes=640), "runs/x")
"""
from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.2.0"  # the one place it is written (setup.cfg reads it; CHANGELOG.md)

# name -> the module that defines it (lowest layer first)
_FACE = {
    "Spec": "rfdan.world.spec",
    "load_spec": "rfdan.world.spec_file",
    "load_source": "rfdan.world.sources",
    "sample_episodes": "rfdan.world.sim",
    "sample_source": "rfdan.world.sources",
    "make_pool": "rfdan.world.pool",
    "Controller": "rfdan.control.controllers",
    "rollout": "rfdan.control.rollout",
    "evaluate": "rfdan.control.evaluate",
    "make_controller": "rfdan.registry",
    "TrainConfig": "rfdan.dan.config",
    "load_config": "rfdan.dan.config",
    "train": "rfdan.dan.train",
    "load_agent": "rfdan.dan.agent",
    "estimate_spec": "rfdan.feedback.estimate",
    "deploy": "rfdan.feedback.deploy",
    "retrain": "rfdan.feedback.retrain",
}
__all__ = ["__version__", *_FACE]


def __getattr__(name: str) -> Any:
    if name not in _FACE:
        raise AttributeError(f"module 'rfdan' has no attribute {name!r}")
    value = getattr(importlib.import_module(_FACE[name]), name)
    globals()[name] = value  # the next access is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_FACE})
