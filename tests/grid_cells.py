"""Cells for the grid runner's tests (a module, so spawned workers can import them)."""
from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path


def square(root: str, x: int, pause: float = 0.0) -> dict:
    time.sleep(pause)
    (Path(root) / "made").mkdir(parents=True, exist_ok=True)
    (Path(root) / "made" / f"{x}.txt").write_text(str(x * x))
    return {"x": x, "square": x * x, "pid": os.getpid()}


def fails(root: str) -> dict:
    raise ValueError("this cell is broken")


def killed_once(root: str, name: str, steps: int = 6, kill_at: int = 2,
                wait_for: str | None = None) -> dict:
    """Counts to ``steps`` with a checkpoint after each; on its first run its worker is
    killed (SIGKILL) at step ``kill_at`` (once the file ``wait_for``, when given, exists:
    a test orders the death after something the grid did); a later run resumes from the
    checkpoint."""
    Path(root).mkdir(parents=True, exist_ok=True)
    checkpoint = Path(root) / f"{name}.checkpoint.json"
    state = json.loads(checkpoint.read_text()) if checkpoint.is_file() else {"step": 0, "runs": 0}
    state["runs"] += 1
    resumed_at = state["step"]
    while state["step"] < steps:
        state["step"] += 1
        checkpoint.write_text(json.dumps(state))
        if state["runs"] == 1 and state["step"] == kill_at:
            deadline = time.monotonic() + 60
            while wait_for and not Path(wait_for).exists() and time.monotonic() < deadline:
                time.sleep(0.02)
            os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(0.05)
    return {"name": name, "runs": state["runs"], "resumed_at": resumed_at}


def always_killed(root: str) -> dict:
    os.kill(os.getpid(), signal.SIGKILL)
    return {}


def interrupted_once(root: str, name: str) -> dict:
    """Stopped on its first run as a training step is by SIGTERM (checkpoint saved and
    ``Interrupted`` raised); a later run resumes."""
    from rfdan.errors import Interrupted
    Path(root).mkdir(parents=True, exist_ok=True)
    marker = Path(root) / f"{name}.checkpoint"
    if not marker.is_file():
        marker.write_text("half")
        raise Interrupted("interrupted after 1 of 2 steps; saved a resumable checkpoint")
    return {"name": name, "resumed_from": marker.read_text()}


def compiles(root: str) -> dict:
    """Compiles a numba function in the worker (uncached), as a fresh checkout does for
    every kernel: numba re-reads its NUMBA_* settings then, and refuses a thread count
    that changed after its threads started."""
    import numba

    @numba.njit
    def twice(x):
        return 2 * x

    return {"twice": int(twice(21))}


def stores_episodes(root: str, name: str, seed: int) -> dict:
    """Writes episodes of spec A into a store of the cell's own, as Table 4's cells do."""
    from rfdan.experiments.table4 import cell_store
    from rfdan.world.episode_set import store_spec_episodes
    from rfdan.world.spec_file import load_spec
    path = cell_store(root, name)
    store_spec_episodes(path, f"episodes-{name}", load_spec("A"), 20, seed)
    return {"store": path.relative_to(root).as_posix(), "pid": os.getpid()}


def stops_when_asked(root: str, name: str) -> dict:
    """Runs until this process is asked to stop (rfdan/stop.py), then saves where it got to
    and raises ``Interrupted``, as a training run does; a later run resumes from that."""
    from rfdan.errors import Interrupted
    from rfdan.stop import stop_requested
    checkpoint = Path(root) / f"{name}.checkpoint.json"
    if checkpoint.is_file():
        saved = json.loads(checkpoint.read_text())
        return {"resumed": saved, "pid": os.getpid(), "started": time.time()}
    (Path(root) / f"{name}.started").write_text(str(os.getpid()))
    ticks = 0
    while stop_requested() is None:
        ticks += 1
        time.sleep(0.05)
    time.sleep(1.0)  # a slow save: a second run must not start before it is done
    checkpoint.write_text(json.dumps({"ticks": ticks, "why": stop_requested(),
                                      "pid": os.getpid(), "saved": time.time()}))
    raise Interrupted(f"interrupted ({stop_requested()}); saved a checkpoint")


def makes_a_file(root: str, x: int, budget: dict | None = None) -> dict:
    """Writes ``made/x.txt`` and records it as the cell's output (what kept cells carry)."""
    from rfdan.grid.cells import record_output
    path = Path(root) / "made" / f"{x}.txt"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(str(x * x))
    record_output(root, path)
    return {"x": x, "cumulative_iou": x / 10}


def trains_a_tiny_run(root: str, seed: int) -> dict:
    """A workspace training run on TINY (what a grid's training cells do)."""
    from rfdan.experiments.workspace import Workspace
    from rfdan.world.spec_file import spec_from_dict
    from tiny import TINY, quick
    model = Workspace(root, 0).train(f"tiny-seed{seed}", spec_from_dict(TINY),
                                     quick(episodes=32, seed=seed))
    return {"model": str(model)}
