"""SB3 training throughput through rfdan's SB3 VecEnv (one batched engine) against SB3's own
``DummyVecEnv`` of single environments (what ``make_vec_env`` gives), same run.

Run: .venv/bin/python benchmarks/sb3_vector.py [--n-envs 8] [--steps 20000] [--rounds 3]
For DQN (``examples/sb3_dqn.py``'s settings) and PPO (SB3's defaults, ``n_steps=256``), each
``learn()``s ``--steps`` environment steps on spec A, on one torch thread, with the same
seed through both envs (they give the same episodes, so the same learning); the figure is
env-steps per second of the whole ``learn()``, the algorithm's own time included, since
that is what a user waits for. A raw-stepping figure (random actions, no learning) is
printed too. The two envs take turns for ``--rounds`` rounds; each reports its median.
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import DQN, PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor  # noqa: E402

from rfdan.envs import sb3_vec_env  # noqa: E402
from rfdan.envs.spectrum_monitor import SpectrumMonitorEnv  # noqa: E402


def make_env(kind: str, n_envs: int, seed: int):
    if kind == "rfdan SB3 VecEnv":
        env = sb3_vec_env("A", n_envs=n_envs, seed=seed)
    else:
        env = DummyVecEnv([lambda: SpectrumMonitorEnv("A")] * n_envs)
        env.seed(seed)
    return VecMonitor(env)  # as make_vec_env's Monitor wrappers, episode statistics for both


def dqn(env):
    return DQN("MlpPolicy", env, learning_rate=5e-4, buffer_size=100_000, learning_starts=2_000,
               batch_size=128, gamma=0.9, train_freq=8, gradient_steps=2,
               target_update_interval=2_000, exploration_fraction=0.3,
               exploration_final_eps=0.02, policy_kwargs={"net_arch": [128, 128]}, seed=0,
               device="cpu")


def ppo(env):
    return PPO("MlpPolicy", env, n_steps=256, batch_size=256, seed=0, device="cpu")


def learn_rate(kind: str, algorithm, n_envs: int, steps: int) -> float:
    model = algorithm(make_env(kind, n_envs, 0))
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return model.num_timesteps / (time.perf_counter() - start)


def step_rate(kind: str, n_envs: int, steps: int) -> float:
    env = make_env(kind, n_envs, 0)
    env.reset()
    actions = np.random.default_rng(0).integers(0, env.action_space.n, (steps // n_envs, n_envs))
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    return len(actions) * n_envs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    kinds = ("rfdan SB3 VecEnv", "DummyVecEnv")
    for kind in kinds:  # warm-up: numba compiles or reads its cache
        step_rate(kind, args.n_envs, 2_000)
    jobs = {"env.step only (random actions)": lambda k: step_rate(k, args.n_envs, args.steps),
            "DQN learn()": lambda k: learn_rate(k, dqn, args.n_envs, args.steps),
            "PPO learn()": lambda k: learn_rate(k, ppo, args.n_envs, args.steps)}
    print(f"spec A, {args.n_envs} copies, {args.steps:,} env-steps, one core, "
          f"median of {args.rounds} rounds:")
    for label, job in jobs.items():
        runs = {kind: [] for kind in kinds}
        for _ in range(args.rounds):
            for kind in kinds:
                runs[kind].append(job(kind))
        rates = {kind: float(np.median(r)) for kind, r in runs.items()}
        print(f"  {label}")
        for kind in kinds:
            spread = ", ".join(f"{r:,.0f}" for r in runs[kind])
            print(f"    {kind:>17}: {rates[kind]:>10,.0f} env-steps/s  (rounds: {spread})")
        print(f"    ratio: {rates[kinds[0]] / rates[kinds[1]]:.2f}x")


if __name__ == "__main__":
    main()
