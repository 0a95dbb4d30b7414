"""What a default-budget cell of Table 3 and Figures 7-8 costs on each training engine,
side by side in one run: the numbers the experiments' default budgets are set from.

Run: .venv/bin/python benchmarks/cell_cost.py [--episodes 400] [--multiclass-episodes 96]
         [--engines step sequence] [--side-by-side]

Each cell config is built by ``rfdan/experiments/table3.py``'s ``cell_config`` at the
default budget (Figures 7-8's lab and field runs use the same trainer overrides,
``SHORT_BUDGET``, and the ConvLSTM-DAN w/ in_iou config), with the episode budget replaced
and the engine set; it is trained by ``rfdan.dan.train.train`` into a temporary folder,
validation and checkpoints included, as a grid cell is. The engines take turns cell by cell,
1 torch thread. It prints seconds per 1,000 training episodes and the ratio step /
sequence; a budget re-set keeps a cell's time if its episodes grow by that ratio. Run
nothing else beside it.

``--side-by-side`` measures each (cell, engine) as two identical trainings at once in two
spawned one-thread processes (the mean of the two), which is how ``--jobs 2`` grids run
their cells: the two engines' costs differ more on a busy machine than on an idle one
(docs/notebook/engine.md).
"""
from __future__ import annotations

import argparse
import io
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import redirect_stdout
from multiprocessing import get_context

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import torch  # noqa: E402

from rfdan.dan.train import train  # noqa: E402
from rfdan.experiments.table3 import BUDGETS, cell_config  # noqa: E402
from rfdan.world.spec_file import load_spec  # noqa: E402

CELLS = (("ConvLSTM-DAN w/ in_iou", "stationary"),
         ("ConvLSTM-DAN w/ in_iou (paper's DQN)", "stationary"),
         ("Predictive-DAN", "nonstationary"),
         ("InfoMax-DAN", "stationary"),
         ("ConvLSTM-DAN w/ in_iou", "multiclass"))


def seconds(row: str, env: str, episodes: int, engine: str) -> float:
    config = cell_config(BUDGETS["default"], row, env, 0, 1).replace(
        episodes=episodes, engine=engine)
    with tempfile.TemporaryDirectory() as out, redirect_stdout(io.StringIO()):
        start = time.perf_counter()
        train(load_spec(env), config, out)
        return time.perf_counter() - start


def side_by_side(pool: ProcessPoolExecutor, *args) -> float:
    """The mean of two identical trainings run at once."""
    futures = [pool.submit(seconds, *args) for _ in range(2)]
    return sum(f.result() for f in futures) / 2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--multiclass-episodes", type=int, default=96)
    parser.add_argument("--engines", nargs=2, default=["step", "sequence"])
    parser.add_argument("--side-by-side", action="store_true",
                        help="two identical trainings at once, as a --jobs 2 grid runs")
    args = parser.parse_args()
    torch.set_num_threads(1)
    old, new = args.engines
    pool = (ProcessPoolExecutor(2, mp_context=get_context("spawn"))
            if args.side_by_side else None)
    try:
        print(f"seconds per 1,000 training episodes (validation and checkpoints included), "
              f"1 torch thread; {args.episodes} episodes a 20-band cell, "
              f"{args.multiclass_episodes} a multi-class one"
              + ("; two identical trainings at once, their mean" if pool else "; one at a time"))
        print(f"{'cell':>48} {old:>8} {new:>8} {old + ' / ' + new:>16}")
        for row, env in CELLS:
            n = args.multiclass_episodes if env == "multiclass" else args.episodes
            t = {e: (side_by_side(pool, row, env, n, e) if pool else seconds(row, env, n, e))
                 * 1000 / n for e in (old, new)}
            print(f"{row + ' on ' + env:>48} {t[old]:>8.1f} {t[new]:>8.1f} "
                  f"{t[old] / t[new]:>15.2f}x", flush=True)
    finally:
        if pool is not None:
            pool.shutdown()


if __name__ == "__main__":
    main()
