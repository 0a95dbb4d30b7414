"""Training throughput: env-steps per second trained, batched trainer vs one episode at a time.

Run: .venv/bin/python benchmarks/train_throughput.py
ConvLSTM-DAN with the default config on spec A, 2 torch threads. "Batched" is the trainer
as configured (``batch_episodes`` episodes collected side by side, ``learn_batch`` replayed
per gradient step); "one episode" is the same network and trainer with one episode
collected and one replayed per iteration. Each is timed over whole iterations (collect +
learn) after a warm-up iteration, side by side in one process. Targets: at least 20,000
env-steps/s batched, at least 10x the one-episode loop.
"""
from __future__ import annotations

import time

import torch

from rfdan.config import load_config
from rfdan.spec import load_spec
from rfdan.learner import DANLearner


def env_steps_per_second(batch_episodes: int, learn_batch: int, seconds: float) -> float:
    spec = load_spec("A")
    config = load_config(agent="convlstm").replace(batch_episodes=batch_episodes,
                                                    learn_batch=learn_batch)
    trainer = DANLearner(spec, config)
    trainer.iterate()  # warm-up
    done, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        trainer.iterate()
        done += batch_episodes * spec.steps
    return done / (time.perf_counter() - start)


def main() -> None:
    torch.set_num_threads(2)
    config = load_config(agent="convlstm")
    batched = env_steps_per_second(config.batch_episodes, config.learn_batch, 20.0)
    single = env_steps_per_second(1, 1, 20.0)
    print(f"ConvLSTM-DAN on spec A, 2 threads (batch_episodes {config.batch_episodes}, "
          f"learn_batch {config.learn_batch}, counterfactual_stride {config.counterfactual_stride})")
    print(f"  batched:     {batched:>9,.0f} env-steps/s trained")
    print(f"  one episode: {single:>9,.0f} env-steps/s trained")
    print(f"  ratio: {batched / single:.1f}x")


if __name__ == "__main__":
    main()
