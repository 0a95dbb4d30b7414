"""Controller throughput: episodes per second of each hand-coded controller on spec A.

Run: .venv/bin/python benchmarks/controller_throughput.py
For each of random, scan, scan-and-dwell and expert it times a full evaluation (sample,
run, score) through the numba path and through the plain twins (numpy simulator and,
for the estimating controllers, the numpy elimination kernels): the same episodes, the
same number of repetitions (best of 3, after a warm-up), side by side in one process on
one core. Separately, the target: the expert evaluates 1,000 episodes of A in under 5 s
(numba path, best of 3).
"""
from __future__ import annotations

import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from rfdan.control.evaluate import evaluate  # noqa: E402
from rfdan.registry import make_controller  # noqa: E402
from rfdan.world.spec_file import load_spec  # noqa: E402

EPISODES, REPEATS = 200, 3  # both paths: the twins are too slow for more


def seconds(name: str, backend: str, episodes: int, repeats: int = REPEATS) -> float:
    """Best of ``repeats`` timed evaluations of ``episodes`` episodes, after a warm-up."""
    spec = load_spec("A")
    make = lambda: make_controller(name, spec, backend=backend)  # noqa: E731
    evaluate(make(), spec, episodes=8, seed=1, backend=backend)  # warm-up
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        evaluate(make(), spec, episodes=episodes, seed=0, backend=backend)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    print(f"spec A, one core; episodes/s of a full evaluation (sample, run, score); both paths "
          f"on the same {EPISODES} episodes, best of {REPEATS}")
    print(f"{'controller':>15}  {'numba':>10}  {'twin':>10}  {'ratio':>6}")
    for name in ("random", "scan", "scan-and-dwell", "expert"):
        fast, slow = seconds(name, "numba", EPISODES), seconds(name, "numpy", EPISODES)
        print(f"{name:>15}  {EPISODES / fast:>10,.0f}  {EPISODES / slow:>10,.0f}  "
              f"{slow / fast:>5.1f}x")
    expert = seconds("expert", "numba", 1000)
    print(f"expert, 1,000 episodes (numba, best of {REPEATS}): {expert:.3f} s (target: under 5 s)")


if __name__ == "__main__":
    main()
