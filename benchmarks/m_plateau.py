"""M's own plateau: how many gradient steps M alone takes to leave it, under variants.

Paper section 3.2 (M, supervised on the full state); a diagnostic of issue 12.

Run: .venv/bin/python benchmarks/m_plateau.py [--seed 0] [--spec A] [--steps 500]
         [--batch 8] [--lr 0.005] [--beta2 0.999] [--channels 24] [--layers 2]
         [--kernel 3] [--empty-weight 0.3] [--no-skip] [--every 25] [--tag NAME]

Context: docs/results.md, "Diagnostic: what moves M's own plateau?".
M alone learns, supervised by its weighted BCE (``rfdan/dan/rewards.py``), on ``--batch`` fresh
episodes of ``--spec`` a step, each looked at by the expert (``rfdan/control/expert.py``, assuming it):
the M warm-up of ``rfdan/dan/learner.py`` without its replay, so that nothing but M's own
learning is measured. Every ``--every`` steps it scores M's thresholded prediction on the
same 100 expert-looked episodes (cumulative IoU), and at the end prints the first step at
which it reached 0.5 / 0.6 / 0.7. At the plateau (about 0.45) M reports both members of
every pair it has found: it knows where the pairs are, not their phase.

The measure is in *steps*, not seconds, so runs may go side by side (one torch thread
each, ``xargs -P 2``); the seconds printed are for orientation only. Variants beyond the
config's keys: ``--beta2`` (Adam's second-moment decay) and ``--no-skip`` (M's head reads
the recurrent trunk only; its weights from the step's input, the skip connection of
``rfdan/dan/networks.py``, are held at zero).
"""
from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from rfdan.world import metrics  # noqa: E402

from rfdan.dan import rewards  # noqa: E402
from rfdan.dan.networks import NetConfig, build_network, unroll  # noqa: E402
from rfdan.dan.inputs import episode_inputs  # noqa: E402
from rfdan.control.expert import ExpertController  # noqa: E402
from rfdan.world.sources import cover_of, load_source, sample_source  # noqa: E402
from rfdan.control.rollout import rollout  # noqa: E402

LEVELS = (0.5, 0.6, 0.7)
TEST_SEED = 12345  # the 100 scoring episodes and their looks; the training streams differ


def expert_inputs(source, expert: ExpertController, n: int, env_rng: np.random.Generator,
                  look_rng: np.random.Generator):
    """``n`` episodes looked at by the expert: (batch, inputs (B, T+1, 4, F))."""
    batch = sample_source(source, n, env_rng)
    looks = rollout(expert, batch, look_rng)
    k = cover_of(source).receiver_bands
    return batch, episode_inputs(torch.from_numpy(batch.detections.copy()),
                                 torch.from_numpy(looks.actions), k)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--spec", default="A")
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--lr", type=float, default=0.005)
    parser.add_argument("--beta2", type=float, default=0.999)
    parser.add_argument("--channels", type=int, default=24)
    parser.add_argument("--layers", type=int, default=2)
    parser.add_argument("--kernel", type=int, default=3)
    parser.add_argument("--empty-weight", type=float, default=0.3)
    parser.add_argument("--no-skip", action="store_true", help="M reads the trunk only")
    parser.add_argument("--every", type=int, default=25)
    parser.add_argument("--tag", default="base")
    args = parser.parse_args()
    torch.set_num_threads(1)
    source = load_source(args.spec)
    spec = cover_of(source)
    torch.manual_seed(args.seed)
    net = build_network(NetConfig(bands=spec.bands, receiver_bands=spec.receiver_bands,
                                  channels=args.channels, layers=args.layers,
                                  kernel_size=args.kernel))
    if args.no_skip:  # zero M's weights from the input and keep them there
        c = args.channels
        with torch.no_grad():
            net.m_head.weight[:, c:] = 0
        net.m_head.weight.register_hook(
            lambda g: torch.cat([g[:, :c], torch.zeros_like(g[:, c:])], 1))
    optimizer = torch.optim.Adam(net.parameters(), lr=args.lr, betas=(0.9, args.beta2))
    expert = ExpertController(spec)
    env_rng, look_rng = np.random.default_rng([7, args.seed]), np.random.default_rng([8, args.seed])
    test_rng = np.random.default_rng(TEST_SEED)
    test, test_inputs = expert_inputs(source, expert, 100, test_rng, test_rng)

    def score() -> float:
        net.eval()
        with torch.no_grad():
            out, _ = unroll(net, test_inputs)
        prediction = (out.m[:, 1:] > 0).numpy().astype(np.uint8)       # (B, T, F)
        return float(metrics.cumulative_iou(test.state, prediction)[:, -1].mean())

    start, rows = time.perf_counter(), []
    for step in range(args.steps + 1):
        if step % args.every == 0:
            rows.append((step, round(time.perf_counter() - start, 1), round(score(), 4)))
            print(args.tag, args.seed, *rows[-1], flush=True)
        if step == args.steps:
            break
        batch, inputs = expert_inputs(source, expert, args.batch, env_rng, look_rng)
        net.train()
        out, _ = unroll(net, inputs)
        loss = rewards.wbce(out.m[:, 1:], torch.from_numpy(batch.state.copy()),
                             args.empty_weight)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)  # the trainer's grad_clip
        optimizer.step()
    first = {level: next((s for s, _, iou in rows if iou >= level), None) for level in LEVELS}
    print("RESULT", args.tag, args.seed, json.dumps(first), "final", rows[-1][2], flush=True)


if __name__ == "__main__":
    main()
