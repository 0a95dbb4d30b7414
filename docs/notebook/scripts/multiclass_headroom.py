"""How much of the multi-class world a controller without memory of bursts could report.

A diagnostic of issue 48 (item 4), paper section 4.2 (iii). In rfdan's multi-class world
(``specs/multiclass.yaml``) the periodic pairs are predictable once found; a burst (a
Markov on/off band, on 40% of the time in the long run) or a hopper's band is, in its
long-run law, best reported off where not looked at (P(on) < 0.5). A receiver sees one
window of ``receiver_bands`` contiguous bands a step. Per episode, with ``P`` pair cells,
``O`` other active cells and ``W_t`` the most other active cells any window holds at step
``t``, the figure is

    (P + sum_t W_t) / (P + O)

reached by an oracle that knows every pair exactly and where the other activity is at
every step, with every class right, and remembers nothing of the bursts and hoppers it saw.
Not a bound on every controller (corrected 2026-12-25): a burst seen on is on a step later
with probability 1 - p_off = 0.7, and a hopper stays on its band for its dwell, so a
controller with memory can report some of them without looking again.

Hence a second figure, the ceiling estimate (added 2026-12-25): an oracle that has seen
*every* band at every earlier step (the issue's "M with every band seen") and looks at the
best window now. Besides the pairs, exact, it reports a burst on where it was on a step
before (P = 0.7; off otherwise, P = p_on = 0.2) and a hopper on where it stays on its band
(its dwell is fixed, so the past tells when it jumps, not where to). The window it looks at
each step is the one holding the most cells this rule gets wrong, which it then gets right.
No controller knows more than this oracle, so its cumulative IoU is a ceiling in all but
the ratio's fine print (the per-cell rule maximises right cells, not the ratio exactly).

It prints the share of active cells by class and both figures (mean over episodes).

Run: .venv/bin/python docs/notebook/scripts/multiclass_headroom.py [--episodes 1000] [--seed 0]
"""
from __future__ import annotations

import argparse

import numpy as np

from rfdan.world.sources import sample_source
from rfdan.world.spec import CLASS_NAMES
from rfdan.world.spec_file import load_spec
from rfdan.world.streams import generators


def full_past_ceiling(codes: np.ndarray, k: int) -> np.ndarray:
    """Cumulative IoU ``(n,)`` of the oracle of the docstring's second figure; ``codes``
    ``(n, T, F)`` class codes (0 none, 1 pair, 2 burst, 3 hopper), ``k`` bands a look."""
    burst, hopper = codes == 2, codes == 3
    was_burst, was_hopper = np.zeros_like(burst), np.zeros_like(hopper)
    was_burst[:, 1:], was_hopper[:, 1:] = burst[:, :-1], hopper[:, :-1]
    right = (burst & was_burst) | (hopper & was_hopper)        # (n, T, F) without a look
    missed = (burst | hopper) & ~right                         # active, reported off
    false = was_burst & ~burst                                 # a burst that went off
    wrong = np.concatenate([np.zeros_like(missed[..., :1], np.int32),
                            (missed | false).cumsum(axis=2, dtype=np.int32)], axis=2)
    window = (wrong[..., k:] - wrong[..., :-k]).argmax(axis=2)  # (n, T) best lowest band
    bands = np.arange(codes.shape[2])
    looked = (bands >= window[..., None]) & (bands < window[..., None] + k)  # (n, T, F)
    pairs = (codes == 1).sum(axis=(1, 2))
    hits = pairs + (right | (missed & looked)).sum(axis=(1, 2))
    union = pairs + (burst | hopper).sum(axis=(1, 2)) + (false & ~looked).sum(axis=(1, 2))
    return np.where(union > 0, hits / np.maximum(union, 1), 1.0)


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
    print(f"cumulative IoU with pairs known exactly and the best window of other activity "
          f"every step (not a bound): {bound.mean():.3f}; pairs alone (the rest reported off): "
          f"{pairs_only.mean():.3f}")
    print(f"ceiling estimate (every band seen at every earlier step, the best window now): "
          f"{full_past_ceiling(codes, k).mean():.3f}")


if __name__ == "__main__":
    main()
