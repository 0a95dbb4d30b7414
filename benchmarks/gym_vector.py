"""Gymnasium vector environment throughput: rfdan's batched vector env against a
``SyncVectorEnv`` of the single environment (target: at least 10x), same run.

Run: .venv/bin/python benchmarks/gym_vector.py [--num-envs 256] [--seconds 2] [--rounds 3]
Both step ``num_envs`` copies of ``rfdan/SpectrumMonitor-v0`` with the same pre-drawn
random actions, on one core, after a warm-up episode (numba compiles or reads its cache
on first use). Steps counted are environment steps (calls times copies), resets included.
The two take turns for ``--rounds`` rounds and each reports its median, so a drift in the
machine's speed (this VM's varies by tens of percent) falls on both alike.
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from rfdan.envs.spectrum_monitor import ENV_ID  # noqa: E402


def steps_per_second(envs, actions: np.ndarray, seconds: float) -> float:
    envs.reset(seed=0)
    for a in actions[:110]:  # warm-up: one episode and its autoreset
        envs.step(a)
    done, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions:
            envs.step(a)
        done += len(actions) * envs.num_envs
    return done / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    for spec in ("A", "multiclass"):
        kinds = {"rfdan vector env": {}, "SyncVectorEnv": {"vectorization_mode": "sync"}}
        envs = {label: gym.make_vec(ENV_ID, num_envs=args.num_envs, spec=spec, **how)
                for label, how in kinds.items()}
        actions = np.random.default_rng(0).integers(
            0, envs["SyncVectorEnv"].single_action_space.n, size=(202, args.num_envs))
        runs = {label: [] for label in kinds}
        for _ in range(args.rounds):
            for label, e in envs.items():
                runs[label].append(steps_per_second(e, actions, args.seconds))
        rates = {label: float(np.median(r)) for label, r in runs.items()}
        print(f"spec {spec}, {args.num_envs} copies, one core, median of {args.rounds} rounds:")
        for label, rate in rates.items():
            spread = ", ".join(f"{r:,.0f}" for r in runs[label])
            print(f"  {label:>16}: {rate:>12,.0f} env-steps/s  (rounds: {spread})")
        print(f"  ratio: {rates['rfdan vector env'] / rates['SyncVectorEnv']:.1f}x")


if __name__ == "__main__":
    main()
