"""Seeds in one process: K seeds' gradient steps as one vmapped network against K
separate ones, on one thread, side by side in one run.

Run: .venv/bin/python benchmarks/seeds_in_one_process.py [--config convlstm] [--spec A]
         [--seeds-per-group 2 3 4] [--learn-batches 8 16 32] [--steps 6]
         [--rules taken all]

The question (issue 31, item 5): small-batch runs pay a fixed per-step cost (Python,
dispatch, small tensors) that does not grow with the batch; K seeds stacked into one network
(``torch.func.stack_module_state`` + ``vmap``, which runs each convolution as one grouped
convolution) would share it. Each seed keeps its own weights, replay and generators: for
each K it builds K learners (seeds 0..K-1) as ``rfdan train`` does, collects two batches
each, then times the learning step (loss, backward, gradient clipping, Adam) of

- **separate**: ``DANLearner.learn`` of each seed in turn (what K one-thread processes
  do per core), and
- **stacked**: one vmapped ``torch.func.grad`` of the same loss function
  (``rfdan/dan/dqn.py`` or ``counterfactual.py``) over the K seeds' stacked weights and
  their own replayed episodes, per-seed clipping, and one Adam over the stacked weights
  (elementwise, so it is K Adams).

Both sides are the same arithmetic: the first step's gradients are compared (max
difference printed). Collection is not timed (acting would need the same treatment; the
learning step is the larger part at these batch sizes, benchmarks/train_breakdown.py).
Per-core throughput is what decides: on two cores, K one-thread processes run K/2 seeds'
steps per core one after another, a stacked group runs them at once. The last column is
separate / stacked time per step (above 1: stacked is faster). Run nothing else beside it.
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import torch  # noqa: E402
from torch import nn  # noqa: E402
from torch.func import functional_call, grad, stack_module_state, vmap  # noqa: E402

from rfdan.dan.config import resolve_train_config  # noqa: E402
from rfdan.dan.counterfactual import counterfactual_losses  # noqa: E402
from rfdan.dan.dqn import dqn_losses  # noqa: E402
from rfdan.dan.inputs import episode_inputs  # noqa: E402
from rfdan.dan.learner import DANLearner  # noqa: E402
from rfdan.world.sources import load_source  # noqa: E402


class PairLoss(nn.Module):
    """The online and target networks as one module, so that ``functional_call`` can swap
    both sets of weights; ``forward`` is the config's loss, summed."""

    def __init__(self, online: nn.Module, target: nn.Module, config, k: int):
        super().__init__()
        self.online, self.target, self.config, self.k = online, target, config, k

    def forward(self, detections, actions, truth):                    # (B, T, F), (B, T), (B, T, F)
        c = self.config
        inputs = episode_inputs(detections, actions, self.k, on_off=c.net.on_off_ages)
        if c.q_targets == "all":
            losses = counterfactual_losses(self.online, self.target, inputs, truth,
                                           detections, actions, c, self.k)
        else:
            losses = dqn_losses(self.online, self.target, inputs, truth, actions, c)
        return sum(losses.values())


def stacked_step(pair: PairLoss, params, targets, optimizer, batches, clip: float):
    """One vmapped gradient step of K seeds; returns the gradients (for the check)."""
    def loss(p, t, detections, actions, truth):
        return functional_call(pair, {**{f"online.{k}": v for k, v in p.items()},
                                      **{f"target.{k}": v for k, v in t.items()}},
                               (detections, actions, truth))
    grads = vmap(grad(loss))(params, targets, *batches)               # each (K, ...)
    norms = torch.stack([g.flatten(1).pow(2).sum(1) for g in grads.values()]).sum(0).sqrt()
    scale = (clip / (norms + 1e-6)).clamp(max=1.0)                   # (K,) as clip_grad_norm_
    for name, value in params.items():
        value.grad = grads[name] * scale.view(-1, *[1] * (value.dim() - 1))
    optimizer.step()
    return grads


def run(source, config_ref: str, rule: str, seeds: int, learn_batch: int, steps: int):
    learners = []
    for seed in range(seeds):
        c = resolve_train_config(config_ref, None, None, "default", None, seed, 1)
        c = c.replace(learn_batch=learn_batch, q_targets=rule, counterfactual_actions=0)
        learner = DANLearner(source, c)
        for _ in range(2):
            learner.iterate()
        learners.append(learner)
    c, k = learners[0].config, learners[0].spec.receiver_bands
    # The stacked copy starts from the learners' weights after their collection.
    params, _ = stack_module_state([lr.net for lr in learners])
    targets, _ = stack_module_state([lr.target for lr in learners])
    # Plain tensors: torch.func.grad needs no requires_grad, and with it the outer autograd
    # would record the whole step as well.
    params = {n: v.detach().clone() for n, v in params.items()}
    targets = {n: v.detach().clone() for n, v in targets.items()}
    optimizer = torch.optim.Adam(params.values(), lr=c.lr)
    pair = PairLoss(learners[0].net, learners[0].target, c, k)

    def batches():
        index = [lr.replay_rng.integers(0, lr.replay.size, size=learn_batch) for lr in learners]
        return [torch.stack([torch.from_numpy(getattr(lr.replay, name)[i])
                             for lr, i in zip(learners, index)])
                for name in ("detections", "actions", "state")]

    # The check: the first stacked gradients against each learner's own backward.
    first = batches()
    grads = stacked_step(pair, params, targets, optimizer, first, c.grad_clip)
    worst = 0.0
    for s, lr in enumerate(learners):
        lr.net.zero_grad()
        loss = PairLoss(lr.net, lr.target, c, k)(*(b[s] for b in first))
        loss.backward()
        for name, p in lr.net.named_parameters():
            worst = max(worst, float((p.grad - grads[name][s]).abs().max()))
    times = {}
    for side in ("separate", "stacked", "separate", "stacked"):      # turns, twice each
        start = time.perf_counter()
        for _ in range(steps):
            if side == "separate":
                for lr in learners:
                    lr.learn()
            else:
                stacked_step(pair, params, targets, optimizer, batches(), c.grad_clip)
        per_step = (time.perf_counter() - start) / steps
        times[side] = min(times.get(side, float("inf")), per_step)
    return times, worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="convlstm")
    parser.add_argument("--spec", default="A")
    parser.add_argument("--seeds-per-group", type=int, nargs="+", default=[2, 3, 4])
    parser.add_argument("--learn-batches", type=int, nargs="+", default=[8, 16, 32])
    parser.add_argument("--rules", nargs="+", default=["taken", "all"])
    parser.add_argument("--steps", type=int, default=6)
    args = parser.parse_args()
    torch.set_num_threads(1)
    source = load_source(args.spec)
    print(f"spec {args.spec}, config {args.config}, 1 torch thread; seconds per step of all "
          f"K seeds (best of 2 turns of {args.steps} steps)")
    print(f"{'rule':>6} {'batch':>5} {'K':>2} {'separate':>9} {'stacked':>8} "
          f"{'max grad diff':>13} {'separate/stacked':>16}")
    for rule in args.rules:
        for batch in args.learn_batches:
            for seeds in args.seeds_per_group:
                times, worst = run(source, args.config, rule, seeds, batch, args.steps)
                print(f"{rule:>6} {batch:>5} {seeds:>2} {times['separate']:>9.3f} "
                      f"{times['stacked']:>8.3f} {worst:>13.1e} "
                      f"{times['separate'] / times['stacked']:>15.2f}x", flush=True)


if __name__ == "__main__":
    main()
