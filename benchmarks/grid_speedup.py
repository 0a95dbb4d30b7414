"""The grid runner on 1 worker against 2, both backends, in one run (docs/reproduce.md).

Runs the same quick grid (``rfdan reproduce table2 table3 fig6 --budget quick`` by
default) four times in fresh folders: local with 1 job (in this process), local with a
2-process pool, Dask LocalCluster with 1 worker and with 2. Prints each wall time and the
2-against-1 ratio of each backend. Run it on an idle machine; every run pays its own
start-up (spawned workers import torch and numba).

    python benchmarks/grid_speedup.py [--budget quick] [--targets table2 table3 fig6]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from rfdan.grid import Grid
from rfdan.experiments.reproduce import reproduce


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", default="quick")
    parser.add_argument("--targets", nargs="+", default=["table2", "table3", "fig6"])
    args = parser.parse_args()
    seconds = {}
    for backend in ("local", "dask"):
        for jobs in (1, 2):
            with tempfile.TemporaryDirectory() as tmp:
                start = time.perf_counter()
                with Grid(backend=backend, jobs=jobs, log=lambda line: None) as grid:
                    reproduce(args.targets, args.budget, Path(tmp) / "out", grid,
                              log=lambda line: None)
                seconds[backend, jobs] = time.perf_counter() - start
            print(f"{backend:5s} {jobs} job(s): {seconds[backend, jobs]:6.1f} s", flush=True)
    print(f"\n{' '.join(args.targets)} ({args.budget} budget), wall seconds:")
    print("| backend | 1 worker | 2 workers | speed-up |\n|---|---|---|---|")
    for backend in ("local", "dask"):
        one, two = seconds[backend, 1], seconds[backend, 2]
        print(f"| {backend} | {one:.1f} | {two:.1f} | {one / two:.2f}x |")


if __name__ == "__main__":
    main()
