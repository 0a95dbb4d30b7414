"""Train stable-baselines3's PPO to look *and report* on rfdan's Gymnasium environment.

Not a paper method: an off-the-shelf agent on the paper's whole task (section 3.1), the
agent's own report included. With ``report="agent"`` the environment's action is one flat
``MultiDiscrete`` (the look, then each band's report: ``docs/gym.md``), which PPO's
``MlpPolicy`` takes as it is, and the reward is the IoU of the agent's own report: the
metric ``rfdan eval`` scores every controller by, DANs included. It is then scored so, on
``rfdan eval``'s 100 fresh episodes of seed 0, beside scan:

    pip install -c constraints.txt -e '.[sb3]'
    python examples/sb3_ppo_report.py --out runs/sb3-ppo-report-A.zip
    rfdan eval --controller runs/sb3-ppo-report-A.zip --spec A

All randomness is seeded from ``--seed`` (the environments, SB3's own generators, torch),
on one torch thread.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecMonitor

from rfdan.control.evaluate import evaluate
from rfdan.envs import sb3_vec_env
from rfdan.envs.external import PolicyController
from rfdan.registry import make_controller
from rfdan.world.sources import cover_of, load_source


class LearningCurve(BaseCallback):
    """At the start and every ``every`` steps, the cumulative IoU of the agent's own report
    on the same fresh episodes (``rfdan eval``'s seed 0: a stream no training copy draws
    from). Asking the model deterministically draws nothing from its generators."""

    def __init__(self, source, every: int, episodes: int):
        super().__init__()
        self.source, self.every, self.episodes = source, every, episodes
        self.next_mark, self.start = 0, time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_mark:
            self.next_mark += self.every
            policy = PolicyController(lambda obs: self.model.predict(obs, deterministic=True)[0])
            iou = evaluate(policy, self.source, episodes=self.episodes, seed=0).cumulative_iou
            print(f"{self.num_timesteps:>10,} steps {time.perf_counter() - self.start:>6.0f} s"
                  f"   cumulative IoU of its report {iou:.3f}", flush=True)
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", default="A", help="a shipped spec name or a spec file")
    parser.add_argument("--timesteps", type=int, default=1_000_000, help="environment steps")
    parser.add_argument("--n-envs", type=int, default=8, help="copies stepped together")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/sb3-ppo-report-A.zip"))
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    parser.add_argument("--eval-every", type=int, default=0,
                        help="print the learning curve every this many steps (0: no curve)")
    args = parser.parse_args()
    torch.set_num_threads(1)  # one busy core: more threads only contend (docs/dan.md)

    envs = VecMonitor(sb3_vec_env(args.spec, n_envs=args.n_envs, seed=args.seed,
                                  report="agent"))
    # SB3's defaults but a longer rollout per copy (an episode is 101 calls) and gamma 0.9,
    # as the DQN example; untuned otherwise.
    model = PPO("MlpPolicy", envs, n_steps=256, batch_size=256, gamma=0.9,
                policy_kwargs={"net_arch": [128, 128]}, seed=args.seed, device="cpu",
                verbose=0)
    source = load_source(args.spec)
    curve = LearningCurve(source, args.eval_every, args.episodes) if args.eval_every else None
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=curve)
    seconds = time.perf_counter() - start
    args.out.parent.mkdir(parents=True, exist_ok=True)
    model.save(args.out)
    print(f"trained PPO (look and report) for {args.timesteps:,} steps in {seconds:.0f} s; "
          f"saved {args.out}")
    print(f"\n{'controller':<24} cumulative IoU (mean +- s.e., {args.episodes} episodes, seed 0)")
    for name in (str(args.out), "scan", "random"):
        result = evaluate(make_controller(name, cover_of(source)), source,
                          episodes=args.episodes, seed=0)
        label = "sb3 PPO, own report" if name == str(args.out) else name
        print(f"{label:<24} {result.cumulative_iou:.3f} +- {result.cumulative_iou_sem:.3f}"
              f"   (late block IoU {result.block_iou_late:.3f})")
    print(f"\nthe same from the command line: rfdan eval --controller {args.out} --spec {args.spec}")


if __name__ == "__main__":
    main()
