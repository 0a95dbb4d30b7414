"""Where a DAN training iteration's time goes, for the step-by-step engine and the
sequence engine side by side in one run: collection, targets, forward, backward, optimiser,
replay, and the validation and checkpoint that come every ``eval_every``.

Run: .venv/bin/python benchmarks/train_breakdown.py [--config convlstm] [--spec A]
         [--threads 1] [--iterations 10] [--learn-batches 8 16 32 64]
         [--engines step sequence]

For each learn batch and engine it builds the learner ``rfdan train`` builds (the config
with ``learn_batch`` and ``engine`` replaced), warms it up for 3 iterations, then times the
parts of ``DANLearner.iterate`` and ``DANLearner.learn`` one by one over ``--iterations``
iterations (the same calls, in the same order). "targets" is the target network's part of
the loss (the all-action counterfactual targets, or the taken-action TD bootstrap), timed
alone on the same episodes; "online forward" the rest of the loss (the online network's
unroll and the loss terms). Validation (``eval_episodes`` episodes) and the checkpoint
happen once per ``eval_every`` iterations and are shown per iteration at that rate. The
engines take turns at each batch size, so both see the same machine; the last lines give
the ratios step / sequence. Run nothing else beside it.
"""
from __future__ import annotations

import argparse
import io
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import torch  # noqa: E402

from rfdan.control.controllers import EpsilonGreedy  # noqa: E402
from rfdan.control.evaluate import evaluate  # noqa: E402
from rfdan.control.rollout import rollout  # noqa: E402
from rfdan.dan.agent import DANController  # noqa: E402
from rfdan.dan.config import resolve_train_config  # noqa: E402
from rfdan.dan.counterfactual import (counterfactual_targets,  # noqa: E402
                                      counterfactual_targets_stepwise, target_steps)
from rfdan.dan.inputs import episode_inputs  # noqa: E402
from rfdan.dan.learner import DANLearner  # noqa: E402
from rfdan.dan.networks import unroll  # noqa: E402
from rfdan.world.sources import load_source, sample_source  # noqa: E402

PARTS = ("sample episodes", "collect (rollout)", "replay", "targets", "online forward",
         "backward", "optimiser")


def breakdown(source, c, iterations: int) -> dict[str, float]:
    """Seconds per iteration of each part, for config ``c``."""
    learner = DANLearner(source, c)
    for _ in range(3):
        learner.iterate()
    k = learner.spec.receiver_bands
    walk = counterfactual_targets if c.engine == "sequence" else counterfactual_targets_stepwise
    parts = dict.fromkeys(PARTS, 0.0)
    for _ in range(iterations):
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
        classes = scores = None
        if learner.score_table is not None:  # the multi-class world, as DANLearner.losses
            classes = torch.from_numpy(replay.classes[index])
            scores = learner.score_table[torch.from_numpy(replay.reports[index]).long()]
        inputs = episode_inputs(detections, actions, k, scores, c.net.on_off_ages)
        t7 = time.perf_counter()
        with torch.no_grad():
            if c.agent == "infomax" or c.q_targets == "all":
                walk(learner.target, inputs, torch.from_numpy(replay.state[index]), detections,
                     actions, c, k, target_steps(learner.spec.steps, c.counterfactual_stride, 0),
                     classes, scores, rng=learner.replay_rng)
            else:
                unroll(learner.target, inputs, engine=c.engine)
        targets = time.perf_counter() - t7
        for key, value in zip(PARTS, (t1 - t0, t2 - t1, t3 - t2, targets, t4 - t3 - targets,
                                      t5 - t4, t6 - t5)):
            parts[key] += value / iterations
    t0 = time.perf_counter()
    evaluate(DANController(learner.net), source, episodes=c.eval_episodes, seed=0)
    parts["validation (per iteration)"] = (time.perf_counter() - t0) / c.eval_every
    t0 = time.perf_counter()
    torch.save(learner.state_dict(), io.BytesIO())
    torch.save(learner.net.state_dict(), io.BytesIO())
    parts["checkpoint (per iteration)"] = (time.perf_counter() - t0) / c.eval_every
    return parts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="convlstm")
    parser.add_argument("--spec", default="A")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--learn-batches", type=int, nargs="+", default=[8, 16, 32, 64])
    parser.add_argument("--engines", nargs="+", default=["step", "sequence"])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    source = load_source(args.spec)
    base = resolve_train_config(args.config, None, None, "default", None, 0, args.threads)
    summary = []
    for learn_batch in args.learn_batches:
        results = {}
        for engine in args.engines:
            c = base.replace(learn_batch=learn_batch, engine=engine)
            parts = results[engine] = breakdown(source, c, args.iterations)
            total = sum(parts.values())
            print(f"{args.config} on {args.spec}, engine {engine}, {args.threads} torch "
                  f"thread(s): one iteration = {c.batch_episodes} episodes collected + "
                  f"{c.updates_per_iteration} gradient step(s) on {learn_batch}; mean of "
                  f"{args.iterations}: {total * 1000:.0f} ms")
            for key, value in parts.items():
                print(f"  {key:>27}: {value * 1000:7.1f} ms  {100 * value / total:5.1f}%")
        if len(args.engines) == 2:
            old, new = (results[e] for e in args.engines)
            fb = [p["targets"] + p["online forward"] + p["backward"] for p in (old, new)]
            summary.append(f"  learn batch {learn_batch:>2}: forward + backward (targets, "
                           f"loss, backward) {fb[0] / fb[1]:.2f}x, targets "
                           f"{old['targets'] / new['targets']:.2f}x, collection "
                           f"{old['collect (rollout)'] / new['collect (rollout)']:.2f}x, "
                           f"iteration {sum(old.values()) / sum(new.values()):.2f}x")
    if summary:
        print(f"ratios {args.engines[0]} / {args.engines[1]} (above 1: "
              f"{args.engines[1]} is faster):")
        print("\n".join(summary))


if __name__ == "__main__":
    main()
