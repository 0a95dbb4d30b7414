"""What Predictive-DAN's information-gain reward pays for: tracking a pair or searching.

A diagnostic of issue 48 (item 2), paper section 3.2.1: Q's reward is
``IoU(M_t) + 10 * mean_bands |P_t - M_t|``, P_t the prediction of step t before its look,
M_t the belief after it. On a trained agent's own episodes, at every step, every look the
receiver could have taken is scored counterfactually (``rfdan/dan/counterfactual.py``'s
``every_action``: the environment does not depend on the looks) and put in one of three kinds:

- **tracks**: its window covers a band of a pair already found (detected at an earlier step);
- **searches**: it covers no found pair and at least one band not looked at yet this episode;
- **revisits**: the rest (bands already looked at, no found pair there).

It prints, per kind and over the steps from ``--from-step`` on: the share of the looks
available, the mean IoU reward and the mean information-gain term (already times the weight),
how often the best look by each reward (IoU alone, the gain alone, their sum) is of that kind,
and how often the agent's own look is.

A variant of the gain is scored beside it (added 2026-12-25, not a reward rfdan trains
with): the **unseen gain**, the same belief change counted only on the bands not looked at
before step t this episode, ``weight * sum_{b unseen} |P_t - M_t| / F`` (the same scale as
the mean over all bands), and how often the best look by IoU plus it is of each kind.

Run: .venv/bin/python docs/notebook/scripts/infogain_by_look.py MODEL.pt [--spec stationary]
         [--episodes 200] [--seed 0] [--from-step 20] [--weight 10]
"""
from __future__ import annotations

import argparse

import numpy as np
import torch

from rfdan.control.rollout import rollout
from rfdan.control.search import first_detections
from rfdan.dan import rewards
from rfdan.dan.agent import DANController
from rfdan.dan.checkpoint import load_network
from rfdan.dan.counterfactual import every_action
from rfdan.dan.inputs import episode_inputs
from rfdan.world.sources import load_source, sample_source
from rfdan.world.streams import generators

KINDS = ("tracks", "searches", "revisits")


def look_kinds(batch, actions: np.ndarray, t: int,
               n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, A) int: the kind (index in KINDS) of every look at step ``t``; and (n, F) bool:
    the bands looked at before ``t``."""
    n, steps, bands = batch.state.shape
    k = batch.spec.receiver_bands
    band = np.arange(bands)
    windows = (band[None, :] >= np.arange(n_actions)[:, None]) & (
        band[None, :] < np.arange(n_actions)[:, None] + k)                  # (A, F)
    looked = np.zeros((n, bands), bool)
    for s in range(t):
        looked |= (band >= actions[:, s, None]) & (band < actions[:, s, None] + k)
    first = first_detections(batch, actions)                                # (n, P)
    p = batch.params
    found = (first >= 0) & (first < t)                                      # (n, P)
    found_bands = ((band >= p.freq[:, :, None]) & (band < (p.freq + p.width)[:, :, None])
                   & found[:, :, None]).any(axis=1)                         # (n, F)
    tracks = (windows[None] & found_bands[:, None]).any(-1)                 # (n, A)
    searches = ~tracks & (windows[None] & ~looked[:, None]).any(-1)
    return np.where(tracks, 0, np.where(searches, 1, 2)), looked


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model")
    parser.add_argument("--spec", default="stationary")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--from-step", type=int, default=20)
    parser.add_argument("--weight", type=float, default=10.0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    net, _ = load_network(args.model)
    net.eval()
    source = load_source(args.spec)
    env_rng, ctrl_rng = generators(args.seed, 2)
    batch = sample_source(source, args.episodes, env_rng)
    played = rollout(DANController(net), batch, ctrl_rng)
    actions = played.actions                                                # (n, T)
    k, (n, steps, bands) = batch.spec.receiver_bands, batch.state.shape
    n_actions = bands - k + 1
    detections = torch.from_numpy(batch.detections.copy())
    truth = torch.from_numpy(batch.state.copy()).float()
    inputs = episode_inputs(detections, torch.from_numpy(actions).long(), k,
                            on_off=net.config.on_off_ages)                 # (n, T+1, X, F)
    sums = {kind: np.zeros(4) for kind in KINDS}  # looks, IoU reward, gain, unseen gain
    best = {name: np.zeros(3) for name in ("IoU", "gain", "IoU + gain", "IoU + unseen gain",
                                           "agent's look")}
    state = net.initial_state(n)
    with torch.no_grad():
        out, state = net.step(inputs[:, 0], state)
        for t in range(steps):
            m_after = every_action(net, state, detections[:, t], inputs[:, t], k)[0]  # (n, A, F)
            iou = rewards.instantaneous_iou(truth[:, t, None], m_after, soft=True)   # (n, A)
            gain = torch.zeros_like(iou)  # a network with no P head (not Predictive-DAN)
            unseen_gain = torch.zeros_like(iou)
            if t >= args.from_step:
                kinds, looked = look_kinds(batch, actions, t, n_actions)    # (n, A), (n, F)
            if out.p is not None:
                p_before = torch.sigmoid(out.p)                             # (n, F): P_t
                gain = args.weight * rewards.information_gain(p_before[:, None], m_after)
                if t >= args.from_step:
                    unseen = torch.from_numpy(~looked).float()[:, None]     # (n, 1, F)
                    unseen_gain = args.weight * ((p_before[:, None] - m_after).abs()
                                                 * unseen).sum(-1) / bands  # (n, A)
            if t >= args.from_step:
                for i, kind in enumerate(KINDS):
                    mask = kinds == i
                    sums[kind] += [mask.sum(), iou.numpy()[mask].sum(), gain.numpy()[mask].sum(),
                                   unseen_gain.numpy()[mask].sum()]
                rows = np.arange(n)
                for name, score in (("IoU", iou), ("gain", gain), ("IoU + gain", iou + gain),
                                    ("IoU + unseen gain", iou + unseen_gain)):
                    choice = score.numpy().argmax(1)
                    best[name] += np.bincount(kinds[rows, choice], minlength=3)
                best["agent's look"] += np.bincount(kinds[rows, actions[:, t]], minlength=3)
            out, state = net.step(inputs[:, t + 1], state)
    total = sum(s[0] for s in sums.values())
    print(f"{args.model}: {n} episodes of {args.spec} (seed {args.seed}), steps "
          f"{args.from_step}..{steps - 1}, gain weight {args.weight}"
          + ("" if net.config.predictive else " (no P head: no gain)")
          + f"; {int(total):,} looks scored")
    print(f"{'kind':>9} {'share':>6} {'IoU reward':>10} {'gain term':>9} {'unseen gain':>11}"
          "   best by: " + "  ".join(f"{name:>17}" for name in best))
    for i, kind in enumerate(KINDS):
        looks, iou_sum, gain_sum, unseen_sum = sums[kind]
        shares = "  ".join(f"{b[i] / b.sum():>17.1%}" for b in best.values())
        print(f"{kind:>9} {looks / total:>6.1%} {iou_sum / max(looks, 1):>10.3f} "
              f"{gain_sum / max(looks, 1):>9.3f} {unseen_sum / max(looks, 1):>11.3f}"
              f"             {shares}")


if __name__ == "__main__":
    main()
