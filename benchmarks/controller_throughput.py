"""Controller throughput: episodes per second of each hand-coded controller on spec A.

Run: .venv/bin/python benchmarks/controller_throughput.py
For each of random, scan, scan-and-dwell and expert it times a full evaluation (sample,
run, score) through the numba path and through the plain twins (numpy simulator and,
for the estimating controllers, the numpy elimination kernels), side by side in one
process after a warm-up, on one core (best of 3 runs each). Target: the expert evaluates 1,000 episodes of A in
under 5 s.
"""
from __future__ import annotations

import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from rfdan.evaluate import evaluate  # noqa: E402
from rfdan.registry import ESTIMATING, make_controller  # noqa: E402
from rfdan.spec import load_spec  # noqa: E402


def build(name: str, backend: str):
    return ESTIMATING[name](None, backend) if name in ESTIMATING else make_controller(name)


def seconds(name: str, backend: str, episodes: int, repeats: int = 3) -> float:
    """Best of ``repeats`` timed evaluations, after a warm-up."""
    spec = load_spec("A")
    evaluate(build(name, backend), spec, episodes=8, seed=1, backend=backend)  # warm-up
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        evaluate(build(name, backend), spec, episodes=episodes, seed=0, backend=backend)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    print("spec A, one core; episodes/s of a full evaluation (sample, run, score)")
    print(f"{'controller':>15}  {'numba':>10}  {'twin':>10}  {'ratio':>6}  1,000 episodes (numba)")
    for name in ("random", "scan", "scan-and-dwell", "expert"):
        fast = seconds(name, "numba", 1000)
        twin_episodes = 1000 if name in ("random", "scan") else 100
        slow = seconds(name, "numpy", twin_episodes, repeats=1 if name in ESTIMATING else 3)
        rate_fast, rate_slow = 1000 / fast, twin_episodes / slow
        print(f"{name:>15}  {rate_fast:>10,.0f}  {rate_slow:>10,.0f}  {rate_fast / rate_slow:>5.1f}x"
              f"  {fast:.3f} s")


if __name__ == "__main__":
    main()
