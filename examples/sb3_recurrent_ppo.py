"""Train sb3-contrib's RecurrentPPO (an LSTM policy) on rfdan's environment, then score it with rfdan.

Not a paper method: the natural off-the-shelf agent for a partially observed task (section
3.1), beside scan, SB3's DQN and the zoo's DAN. The agent only chooses where to look; the
environment reports the persistent state and rewards that report's IoU (``in_iou``). Its
LSTM can carry what the observation does not (how long a band has been on), as the DAN's
ConvLSTM does. It trains on rfdan's SB3 vector env (``rfdan.envs.sb3_vec_env``: one batched
engine, the same episodes as SB3's ``DummyVecEnv``, faster), and is evaluated exactly as
``rfdan eval`` evaluates any controller, on 100 fresh episodes, its LSTM state carried
through each one:

    pip install -c constraints.txt -e '.[sb3]'
    python examples/sb3_recurrent_ppo.py --out runs/sb3-rppo-A.zip     # 1,000,000 steps
    rfdan eval --controller runs/sb3-rppo-A.zip --spec A

All randomness is seeded from ``--seed`` (the environments, SB3's own generators, torch),
on one torch thread.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecMonitor

from rfdan.control.evaluate import evaluate
from rfdan.envs import sb3_vec_env
from rfdan.envs.external import PolicyController, PredictPolicy
from rfdan.registry import make_controller
from rfdan.world.sources import cover_of, load_source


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
            policy = PolicyController(PredictPolicy(self.model))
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
    parser.add_argument("--out", type=Path, default=Path("runs/sb3-rppo-A.zip"))
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    parser.add_argument("--eval-every", type=int, default=0,
                        help="print the learning curve every this many steps (0: no curve)")
    parser.add_argument("--compare", nargs="*", default=["scan", "zoo:A-predictive"],
                        help="controllers scored beside it (an SB3 MODEL.zip too)")
    args = parser.parse_args()
    torch.set_num_threads(1)  # one busy core: more threads only contend (docs/dan.md)

    envs = VecMonitor(sb3_vec_env(args.spec, n_envs=args.n_envs, seed=args.seed))
    # A rollout of 128 steps per copy, gamma 0.9 as in the DQN example, an LSTM of 64 units
    # on the flattened (4, 20) observation. lr 1e-3 without an entropy bonus, from two probes
    # on seed 0 (docs/gym.md): lr 3e-4 with ent_coef 0.01 was at 0.058 after 200,000 steps,
    # these at 0.271 (scan: 0.342).
    model = RecurrentPPO("MlpLstmPolicy", envs, n_steps=128, batch_size=256, gamma=0.9,
                         learning_rate=1e-3, ent_coef=0.0, n_epochs=4,
                         policy_kwargs={"lstm_hidden_size": 64, "net_arch": [64]},
                         seed=args.seed, device="cpu", verbose=0)
    source = load_source(args.spec)
    curve = LearningCurve(source, args.eval_every, args.episodes) if args.eval_every else None
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=curve)
    seconds = time.perf_counter() - start
    args.out.parent.mkdir(parents=True, exist_ok=True)
    model.save(args.out)
    print(f"trained RecurrentPPO for {args.timesteps:,} steps "
          f"({args.timesteps // cover_of(source).steps:,} episodes) "
          f"in {seconds:.0f} s; saved {args.out}")

    # Score it as `rfdan eval --controller OUT --spec SPEC` does, beside the others.
    print(f"\n{'controller':<24} cumulative IoU (mean +- s.e., {args.episodes} episodes, seed 0)")
    for name in (str(args.out), *args.compare):
        result = evaluate(make_controller(name, cover_of(source)), source,
                          episodes=args.episodes, seed=0)
        label = "RecurrentPPO" if name == str(args.out) else name
        print(f"{label:<24} {result.cumulative_iou:.3f} +- {result.cumulative_iou_sem:.3f}"
              f"   (late block IoU {result.block_iou_late:.3f})")
    print(f"\nthe same from the command line: rfdan eval --controller {args.out} --spec {args.spec}")


if __name__ == "__main__":
    main()
