"""Shared test helpers."""
from __future__ import annotations

import os
from dataclasses import dataclass

# Under pytest-xdist (`make test-all` runs one worker per core) every worker, and each
# process it starts, gets one torch thread: two 2-thread workers on two cores run ~10x slower.
if "PYTEST_XDIST_WORKER" in os.environ:
    os.environ["OMP_NUM_THREADS"] = os.environ["MKL_NUM_THREADS"] = "1"
    import torch
    torch.set_num_threads(1)

import pytest

from rfdan.cli import main


@dataclass
class CliResult:
    code: int
    out: str
    err: str


@pytest.fixture
def run_cli(capsys):
    """Run ``rfdan ARGS...`` in-process; returns exit code, stdout and stderr."""
    def run(*args: str) -> CliResult:
        capsys.readouterr()
        with pytest.raises(SystemExit) as exit_info:
            main([str(a) for a in args])
        captured = capsys.readouterr()
        return CliResult(exit_info.value.code, captured.out, captured.err)
    return run


def pytest_collection_modifyitems(config, items):
    """The slow tests first (a stable sort keeps each group's order): under pytest-xdist
    the long ones then run beside the many short ones instead of finishing last, alone."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
