"""precision: bf16 against float32: seconds per gradient step, side by side in one run.

Run: .venv/bin/python benchmarks/precision.py [--config predictive] [--spec stationary]
         [--learn-batches 8 16 32 64] [--steps 20] [--threads 1]

Builds the learner ``rfdan train`` builds (the config with ``learn_batch`` and ``precision``
replaced), collects one iteration's episodes, then times ``--steps`` gradient steps
(``DANLearner.learn``: the forward, the loss, the backward and the optimiser, on replayed
episodes) for each precision in turn at each learn batch, twice over in alternating order
so that both see the same machine, and prints the ratio float32 / bf16 (above 1: bf16 is
faster). It says whether torch reports native bfloat16 arithmetic here
(``torch.backends.cpu.get_cpu_capability()``: AVX512_BF16 or AMX); without it, bfloat16
autocast runs in emulation and is expected to be slower. Run nothing else beside it.
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import torch  # noqa: E402

from rfdan.dan.config import load_config  # noqa: E402
from rfdan.dan.learner import DANLearner  # noqa: E402
from rfdan.world.spec_file import load_spec  # noqa: E402


def seconds_per_step(learner: DANLearner, steps: int) -> float:
    learner.learn()  # warm-up: the first step builds what autocast caches
    start = time.perf_counter()
    for _ in range(steps):
        learner.learn()
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="predictive")
    parser.add_argument("--spec", default="stationary")
    parser.add_argument("--learn-batches", type=int, nargs="+", default=[8, 16, 32, 64])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    spec = load_spec(args.spec)
    native = torch.backends.cpu.get_cpu_capability()
    print(f"{args.config} on {args.spec}, {args.threads} torch thread(s), {args.steps} steps "
          f"each; torch CPU capability: {native} (native bfloat16 needs AVX512_BF16 or AMX; "
          f"torch.cpu._is_avx512_bf16_supported() = "
          f"{getattr(torch.cpu, '_is_avx512_bf16_supported', lambda: 'unknown')()})")
    for batch in args.learn_batches:
        base = load_config(args.config).replace(learn_batch=batch, batch_episodes=max(batch, 16),
                                                threads=args.threads, device="cpu")
        learners = {p: DANLearner(spec, base.replace(precision=p)) for p in ("float32", "bf16")}
        for learner in learners.values():
            learner.iterate()  # fill the replay
        times: dict[str, list[float]] = {p: [] for p in learners}
        for order in (("float32", "bf16"), ("bf16", "float32")):
            for p in order:
                times[p].append(seconds_per_step(learners[p], args.steps))
        exact, half = (min(times[p]) for p in ("float32", "bf16"))
        print(f"  learn batch {batch:>3}: float32 {exact * 1000:7.1f} ms, bf16 "
              f"{half * 1000:7.1f} ms a step; float32 / bf16 = {exact / half:.2f}x")


if __name__ == "__main__":
    main()
