"""Simulator throughput: episodes per second, numba kernels vs numpy twins.

Spec A (20 bands), the non-stationary spec (its changes kernel) and the 100-band
multi-class spec (target: at least 20,000 episodes/s on one core).

Run: .venv/bin/python benchmarks/sim_throughput.py
Both paths run side by side in one process, after a warm-up call (numba compiles on
first use, and its cache is read then), on one core. It also times the evaluation of
the Random and Scan baselines over 1,000 episodes (target: well under a second).
"""
from __future__ import annotations

import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from rfdan.control.evaluate import evaluate  # noqa: E402
from rfdan.registry import make_controller  # noqa: E402
from rfdan.world.sim import sample_episodes  # noqa: E402
from rfdan.world.spec_file import load_spec  # noqa: E402


def episodes_per_second(spec, backend: str, batch: int, seconds: float = 2.0) -> float:
    rng = np.random.default_rng(0)
    sample_episodes(spec, batch, rng, backend=backend)  # warm-up (compile / cache load)
    done, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        sample_episodes(spec, batch, rng, backend=backend)
        done += batch
    return done / (time.perf_counter() - start)


def main() -> None:
    spec = load_spec("A")
    band_steps = spec.bands * spec.steps
    print(f"spec A: {spec.bands} bands x {spec.steps} steps, batches of 10,000 episodes, one core")
    rates = {b: episodes_per_second(spec, b, 10_000) for b in ("numba", "numpy")}
    for backend, rate in rates.items():
        print(f"  {backend:>5}: {rate:>12,.0f} episodes/s  ({rate * band_steps / 1e6:,.0f} M band-steps/s)")
    print(f"  ratio numba / numpy: {rates['numba'] / rates['numpy']:.1f}x")
    for name, batch, twin_batch in (("nonstationary", 10_000, 200), ("multiclass", 10_000, 2_000)):
        other = load_spec(name)
        print(f"spec {name}: {other.bands} bands x {other.steps} steps, batches of {batch:,} "
              f"episodes (twin: {twin_batch:,}), one core")
        rates = {"numba": episodes_per_second(other, "numba", batch),
                 "numpy": episodes_per_second(other, "numpy", twin_batch)}
        for backend, rate in rates.items():
            print(f"  {backend:>5}: {rate:>12,.0f} episodes/s")
        print(f"  ratio numba / numpy: {rates['numba'] / rates['numpy']:.1f}x")
    for name in ("random", "scan"):
        evaluate(make_controller(name), spec, episodes=100, seed=0)  # warm-up
        start = time.perf_counter()
        evaluate(make_controller(name), spec, episodes=1000, seed=0)
        print(f"  evaluate {name:>6} on 1,000 episodes: {time.perf_counter() - start:.3f} s")


if __name__ == "__main__":
    main()
