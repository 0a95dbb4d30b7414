"""Training throughput: env-steps per second trained, batched learner vs two episodes at a time.

Run: .venv/bin/python benchmarks/train_throughput.py
ConvLSTM-DAN with the default config on spec A. "Batched" is the learner as configured:
``batch_episodes`` (64) episodes collected side by side and ``learn_batch`` (32) replayed
per gradient step; "small" collects 2 and replays 1 per step, the same share of replayed
to collected episodes (0.5), so both do the same learning per env-step. Each is timed
over whole iterations (collect + learn) after a warm-up iteration, side by side in one
process, with 1 torch thread (the default) and with 2. Last, the default ConvLSTM-DAN
(24 channels) against Table 2's paper-sized one (``convlstm-39k``, 28 channels), batched,
1 thread, in the same run. Targets: at least 20,000 env-steps/s batched, at least 10x the
small loop.
"""
from __future__ import annotations

import time

import torch

from rfdan.dan.config import load_config
from rfdan.dan.learner import DANLearner
from rfdan.world.spec_file import load_spec


def env_steps_per_second(batch_episodes: int, learn_batch: int, seconds: float,
                         preset: str = "convlstm") -> float:
    spec = load_spec("A")
    config = load_config(preset).replace(batch_episodes=batch_episodes, learn_batch=learn_batch)
    learner = DANLearner(spec, config)
    learner.iterate()  # warm-up
    done, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        learner.iterate()
        done += batch_episodes * spec.steps
    return done / (time.perf_counter() - start)


def main() -> None:
    config = load_config(agent="convlstm")
    print(f"ConvLSTM-DAN on spec A (counterfactual_stride {config.counterfactual_stride}); "
          f"batched: {config.batch_episodes} collected / {config.learn_batch} replayed per "
          f"iteration; small: 2 / 1")
    for threads in (1, 2):
        torch.set_num_threads(threads)
        batched = env_steps_per_second(config.batch_episodes, config.learn_batch, 20.0)
        small = env_steps_per_second(2, 1, 20.0)
        print(f"  {threads} thread(s): batched {batched:>8,.0f} env-steps/s, small "
              f"{small:>6,.0f}, ratio {batched / small:.1f}x")
    torch.set_num_threads(1)
    rates = {p: env_steps_per_second(config.batch_episodes, config.learn_batch, 20.0, p)
             for p in ("convlstm", "convlstm-39k")}
    print(f"  1 thread, batched: convlstm (24 channels) {rates['convlstm']:,.0f}, convlstm-39k "
          f"(28 channels) {rates['convlstm-39k']:,.0f} env-steps/s; "
          f"ratio {rates['convlstm'] / rates['convlstm-39k']:.2f}x")


if __name__ == "__main__":
    main()
