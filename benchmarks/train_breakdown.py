"""Where a DAN training iteration's time goes: collection, targets, forward, backward,
optimiser, replay, and the validation and checkpoint that come every ``eval_every``.

Run: .venv/bin/python benchmarks/train_breakdown.py [--config convlstm] [--spec A]
         [--threads 2] [--iterations 20]

It builds the learner ``rfdan train`` builds, warms it up for 5 iterations, then times the
parts of ``DANLearner.iterate`` and ``DANLearner.learn`` one by one over ``--iterations``
iterations (the same calls, in the same order). "targets" is the target network's part of
the loss (the all-action counterfactual targets, or the taken-action TD bootstrap);
"online forward" the rest of the loss (the online network's unroll and the loss terms).
Validation (``eval_episodes`` episodes) and the checkpoint (``checkpoint.pt`` with its
replay, and ``model.pt``) happen once per ``eval_every`` iterations and are shown per
iteration at that rate.
"""
from __future__ import annotations

import argparse
import io
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import torch  # noqa: E402

from rfdan.dan.agent import DANController  # noqa: E402
from rfdan.control.controllers import EpsilonGreedy
from rfdan.dan.config import resolve_train_config  # noqa: E402
from rfdan.dan.counterfactual import counterfactual_targets, target_steps  # noqa: E402
from rfdan.dan.networks import unroll  # noqa: E402
from rfdan.dan.inputs import episode_inputs  # noqa: E402
from rfdan.control.evaluate import evaluate  # noqa: E402
from rfdan.dan.learner import DANLearner  # noqa: E402
from rfdan.world.sources import load_source, sample_source  # noqa: E402
from rfdan.control.rollout import rollout  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="convlstm")
    parser.add_argument("--spec", default="A")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--iterations", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    source = load_source(args.spec)
    c = resolve_train_config(args.config, None, None, "default", None, 0, args.threads)
    learner = DANLearner(source, c)
    for _ in range(5):
        learner.iterate()
    k = learner.spec.receiver_bands
    parts = dict.fromkeys(("sample episodes", "collect (rollout)", "replay", "targets",
                           "online forward", "backward", "optimiser"), 0.0)
    for _ in range(args.iterations):
        t0 = time.perf_counter()
        batch = sample_source(source, c.batch_episodes, learner.env_rng)
        t1 = time.perf_counter()
        learner.net.eval()
        result = rollout(EpsilonGreedy(DANController(learner.net), learner.epsilon()), batch,
                         learner.act_rng)
        t2 = time.perf_counter()
        learner.replay.add(batch, result.actions)
        index = learner.replay_rng.integers(0, learner.replay.size, size=c.learn_batch)
        t3 = time.perf_counter()
        learner.net.train()
        losses = learner.losses(index)
        t4 = time.perf_counter()
        learner.optimizer.zero_grad()
        sum(losses.values()).backward()
        t5 = time.perf_counter()
        torch.nn.utils.clip_grad_norm_(learner.net.parameters(), c.grad_clip)
        learner.optimizer.step()
        t6 = time.perf_counter()
        # The target network's share of the loss, timed alone on the same episodes.
        replay = learner.replay
        detections = torch.from_numpy(replay.detections[index])
        actions = torch.from_numpy(replay.actions[index])
        inputs = episode_inputs(detections, actions, k)
        t7 = time.perf_counter()
        with torch.no_grad():
            if c.agent == "infomax" or c.q_targets == "all":
                counterfactual_targets(learner.target, inputs, torch.from_numpy(replay.state[index]),
                                       detections, actions, c, k,
                                       target_steps(learner.spec.steps, c.counterfactual_stride, 0),
                                       rng=learner.replay_rng)
            else:
                unroll(learner.target, inputs)
        targets = time.perf_counter() - t7
        for key, value in zip(parts, (t1 - t0, t2 - t1, t3 - t2, targets,
                                      t4 - t3 - targets, t5 - t4, t6 - t5)):
            parts[key] += value / args.iterations
    t0 = time.perf_counter()
    evaluate(DANController(learner.net), source, episodes=c.eval_episodes, seed=0)
    parts["validation (per iteration)"] = (time.perf_counter() - t0) / c.eval_every
    t0 = time.perf_counter()
    torch.save(learner.state_dict(), io.BytesIO())
    torch.save(learner.net.state_dict(), io.BytesIO())
    parts["checkpoint (per iteration)"] = (time.perf_counter() - t0) / c.eval_every
    total = sum(parts.values())
    print(f"{args.config} on {args.spec}, {args.threads} torch threads: one iteration = "
          f"{c.batch_episodes} episodes collected + {c.updates_per_iteration} gradient step(s) "
          f"on {c.learn_batch}; mean of {args.iterations}: {total * 1000:.0f} ms")
    for key, value in parts.items():
        print(f"  {key:>27}: {value * 1000:7.1f} ms  {100 * value / total:5.1f}%")
    rate = c.batch_episodes * learner.spec.steps / total
    print(f"  {rate:,.0f} env-steps/s, {c.updates_per_iteration / total:.2f} gradient steps/s")


if __name__ == "__main__":
    main()
