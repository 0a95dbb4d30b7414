"""How much of the multi-class world any controller could report: an upper bound by class.

A diagnostic of issue 48 (item 4), paper section 4.2 (iii). In rfdan's multi-class world
(``specs/multiclass.yaml``) the periodic pairs are predictable once found, but a burst (a
Markov on/off band, on 40% of the time in the long run) or a hopper's next band can only be
known by looking: a band not looked at is best reported off (P(on) < 0.5). A receiver sees
one window of ``receiver_bands`` contiguous bands a step, so per step it can report at most
the burst and hopper cells of the best window at that step. Hence, per episode, with ``P``
pair cells, ``O`` other active cells and ``W_t`` the most other active cells any window
holds at step ``t``:

    cumulative IoU <= (P + sum_t W_t) / (P + O)

reached only by an oracle that knows every pair exactly and where the other activity is at
every step, with every class right; the classifier's confusion and not knowing where to
look lower the real ceiling further (a bound, not an estimate). It prints the share of active cells by class and the bound (mean over episodes).

Run: .venv/bin/python docs/notebook/scripts/multiclass_headroom.py [--episodes 1000] [--seed 0]
"""
from __future__ import annotations

import argparse

import numpy as np

from rfdan.world.sources import sample_source
from rfdan.world.spec import CLASS_NAMES
from rfdan.world.spec_file import load_spec
from rfdan.world.streams import generators


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", default="multiclass")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    spec = load_spec(args.spec)
    batch = sample_source(spec, args.episodes, generators(args.seed, 2)[0])
    codes = batch.classes                                       # (n, T, F): 0 none, 1.. class
    assert codes is not None, f"{args.spec} has no signal classes"
    per_class = np.stack([(codes == c + 1).sum(axis=(1, 2)) for c in range(len(CLASS_NAMES))],
                         axis=1)                                # (n, C) active cells
    total = per_class.sum(axis=1)
    pairs, others = per_class[:, 0], total - per_class[:, 0]
    k = spec.receiver_bands
    other = ((codes > 1).astype(np.int32)).cumsum(axis=2)       # (n, T, F) running count
    other = np.concatenate([np.zeros_like(other[..., :1]), other], axis=2)
    best_window = (other[..., k:] - other[..., :-k]).max(axis=2)  # (n, T): W_t
    seen = best_window.sum(axis=1)                              # (n,)
    bound = np.where(total > 0, (pairs + seen) / np.maximum(total, 1), 1.0)
    pairs_only = np.where(total > 0, pairs / np.maximum(total, 1), 1.0)
    print(f"{args.spec}: {args.episodes} episodes (seed {args.seed}), {spec.steps} steps x "
          f"{spec.bands} bands, {spec.receiver_bands} bands a look")
    shares = per_class.sum(axis=0) / per_class.sum()
    print("active cells by class: " + ", ".join(f"{name} {share:.1%}"
                                                for name, share in zip(CLASS_NAMES, shares)))
    print(f"active cells an episode: {total.mean():.0f} (pairs {pairs.mean():.0f}, others "
          f"{others.mean():.0f}); other active cells in the best window of each step: "
          f"{seen.mean():.0f}")
    print(f"bound on cumulative IoU (pairs known exactly, the best window of other activity "
          f"every step): {bound.mean():.3f}; pairs alone (the rest reported off): "
          f"{pairs_only.mean():.3f}")


if __name__ == "__main__":
    main()
