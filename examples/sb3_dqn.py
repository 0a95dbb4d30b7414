"""Train stable-baselines3's DQN on rfdan's Gymnasium environment, then score it with rfdan.

Not a paper method: an off-the-shelf agent on the paper's task (section 3.1), to show the
environment (``rfdan/envs/spectrum_monitor.py``, ``docs/gym.md``) working with a third-party library, through
rfdan's SB3 vector env (``rfdan.envs.sb3_vec_env``). The
agent only chooses where to look; the environment reports the persistent state and
rewards the instantaneous IoU of that report (``in_iou``), so DQN learns to look where
the report goes stale. It is then evaluated exactly as ``rfdan eval`` evaluates any
controller, on 100 fresh episodes, beside scan:

    pip install -c constraints.txt -e '.[sb3]'
    python examples/sb3_dqn.py --out runs/sb3-dqn-A.zip      # 1,000,000 steps
    rfdan eval --controller runs/sb3-dqn-A.zip --spec A

All randomness is seeded from ``--seed`` (the environments, SB3's own generators, torch),
on one torch thread.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecMonitor

from rfdan.control.evaluate import evaluate
from rfdan.envs import sb3_vec_env
from rfdan.world.sources import cover_of, load_source
from rfdan.envs.external import PolicyController
from rfdan.registry import make_controller


class LearningCurve(BaseCallback):
    """Every ``every`` steps, the cumulative IoU on the same fresh evaluation episodes
    (``rfdan eval``'s seed 0: a stream no training environment draws from)."""

    def __init__(self, source, every: int, episodes: int):
        super().__init__()
        self.source, self.every, self.episodes = source, every, episodes
        self.next_mark, self.start = every, time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_mark:
            self.next_mark += self.every
            policy = PolicyController(lambda obs: self.model.predict(obs, deterministic=True)[0])
            iou = evaluate(policy, self.source, episodes=self.episodes, seed=0).cumulative_iou
            print(f"{self.num_timesteps:>10,} steps {time.perf_counter() - self.start:>6.0f} s"
                  f"   cumulative IoU {iou:.3f}", flush=True)
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", default="A", help="a shipped spec name or a spec file")
    parser.add_argument("--timesteps", type=int, default=1_000_000, help="environment steps")
    parser.add_argument("--n-envs", type=int, default=8, help="copies stepped together")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/sb3-dqn-A.zip"))
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    parser.add_argument("--eval-every", type=int, default=0,
                        help="print the learning curve every this many steps (0: no curve)")
    args = parser.parse_args()
    torch.set_num_threads(1)  # one busy core: more threads only contend (docs/dan.md)

    # rfdan's SB3 vector env: the episodes make_vec_env's DummyVecEnv gives, on one batched
    # engine (tests/envs/test_sb3_vector.py holds them equal; benchmarks/sb3_vector.py: faster)
    envs = VecMonitor(sb3_vec_env(args.spec, n_envs=args.n_envs, seed=args.seed))
    model = DQN("MlpPolicy", envs, learning_rate=5e-4, buffer_size=100_000,
                learning_starts=2_000, batch_size=128, gamma=0.9, train_freq=8,
                gradient_steps=2, target_update_interval=2_000, exploration_fraction=0.3,
                exploration_final_eps=0.02, policy_kwargs={"net_arch": [128, 128]},
                seed=args.seed, device="cpu", verbose=0)
    source = load_source(args.spec)
    curve = LearningCurve(source, args.eval_every, args.episodes) if args.eval_every else None
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=curve)
    seconds = time.perf_counter() - start
    args.out.parent.mkdir(parents=True, exist_ok=True)
    model.save(args.out)
    print(f"trained DQN for {args.timesteps:,} steps "
          f"({args.timesteps // cover_of(source).steps:,} episodes) "
          f"in {seconds:.0f} s; saved {args.out}")

    # Score it as `rfdan eval --controller OUT --spec SPEC` does, beside scan.
    print(f"\n{'controller':<24} cumulative IoU (mean +- s.e., {args.episodes} episodes, seed 0)")
    for name in (str(args.out), "scan", "random"):
        result = evaluate(make_controller(name, cover_of(source)), source,
                          episodes=args.episodes, seed=0)
        label = "sb3 DQN" if name == str(args.out) else name
        print(f"{label:<24} {result.cumulative_iou:.3f} +- {result.cumulative_iou_sem:.3f}"
              f"   (late block IoU {result.block_iou_late:.3f})")
    print(f"\nthe same from the command line: rfdan eval --controller {args.out} --spec {args.spec}")


if __name__ == "__main__":
    main()
