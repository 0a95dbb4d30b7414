"""Learning per CPU minute: DAN learning curves against training wall time, over seeds,
for two configs side by side in one run.

Run: .venv/bin/python benchmarks/learning_curve.py [--config convlstm] [--against CONFIG]
         [--engines step sequence] [--spec A] [--seeds 0 1 2] [--threads 2]
         [--episodes N] [--max-seconds S] [--episode-marks N ...] [--looks CONTROLLER]
         [--jobs 2] [--clock wall|cpu] [--stream test|validation] [--set KEY=VALUE ...]
         [--out curves.json]

``--engines step sequence`` runs the one config once per training engine instead
(``engine`` in ``rfdan/dan/config.py``): the step-by-step twin against the sequence engine,
side by side, seed by seed.

Each (config, seed) trains with ``rfdan/dan/learner.py`` exactly as ``rfdan train`` does (same
config, same generators; budgets in episodes, so a run is deterministic) and is evaluated on
the same 100 fresh episodes of ``rfdan eval``'s seed 0, which no training or validation
stream draws from. Evaluations happen when the run's *training* time (collection and
gradient steps; evaluation excluded) first passes each mark of ``--marks`` seconds
(default 60, 120, 180, 300, 600) and at the end; the IoU printed at a mark is the model's
after the iteration that crossed it, at the training time printed beside it. A run stops at
its episode budget (the config's, or ``--episodes``) or, with ``--max-seconds``, at the
first iteration past that much training time.

It prints every curve, then per config and mark the median and the worst seed, and the
training time at which each seed first reached 0.5 / 0.62 / 0.8 cumulative IoU and the
median of those times. ``--episode-marks`` adds evaluations when a run's episodes first
reach each mark, and a table by episodes (learning per episode, whatever the speed). Runs are
sequential (the two configs take turns, seed by seed), so both see the same machine; do not
run anything else beside it. ``--jobs 2`` runs two (config, seed) runs at a time in spawned
processes instead, in the same order (the configs still take turns, so the two running side
by side are most often one of each and share the machine alike): each run is the same as
alone, but its times are those of a busy machine. ``--out`` writes every curve as JSON.

``--clock cpu`` measures training time as the process's CPU time (``time.process_time``)
instead of wall time: with one torch thread and one numba thread a run's CPU time is what
"N seconds of one thread" means, and it is less disturbed by other work on the machine
(caches and memory bandwidth are still shared, so still run nothing heavy beside it).

``--stream validation`` evaluates on each run's own validation episodes (the stream
``rfdan train`` validates on, ``VALIDATION_TAG + seed``) instead of the test stream: for
choosing settings, so that the test episodes judge the choice afterwards. ``--set KEY=VALUE``
changes both configs alike (``rfdan train --set``), for example a larger ``episodes`` so that
``--max-seconds`` is what stops a run.

``--looks expert`` (a diagnostic, like ``rfdan eval --looks``) evaluates each model's M on
another controller's looks instead of its own Q's: with a config whose
``m_warmup_episodes`` covers the whole budget it measures how fast M alone learns to read
the expert's looks.
"""
from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from rfdan.atomic import atomic_write_json  # noqa: E402
from rfdan.control.controllers import BorrowedLooks  # noqa: E402
from rfdan.control.evaluate import evaluate  # noqa: E402
from rfdan.dan.agent import DANController  # noqa: E402
from rfdan.dan.config import resolve_train_config  # noqa: E402
from rfdan.dan.learner import DANLearner  # noqa: E402
from rfdan.registry import make_controller  # noqa: E402
from rfdan.world.sources import cover_of, load_source  # noqa: E402
from rfdan.world.streams import VALIDATION_TAG  # noqa: E402

LEVELS = (0.5, 0.62, 0.8)


def curve(config_ref: str, source, seed: int, threads: int, episodes: int | None,
          max_seconds: float | None, marks: list[float], test_episodes: int,
          looks: str | None = None, engine: str | None = None,
          episode_marks: list[int] = (), clock: str = "wall", stream: str = "test",
          settings: tuple[str, ...] = ()) -> list[dict]:
    """Evaluation points of one training run: train_s, episodes, gradient steps,
    cumulative and late IoU."""
    config = resolve_train_config(config_ref, None, None, "default", episodes, seed, threads,
                                  settings=settings)
    now = time.process_time if clock == "cpu" else time.perf_counter
    eval_seed = VALIDATION_TAG + seed if stream == "validation" else 0
    if engine is not None:
        config = config.replace(engine=engine)
    label = Path(config_ref).stem + (f" [{engine}]" if engine else "")
    torch.set_num_threads(threads)
    learner = DANLearner(source, config)
    pending = sorted(marks)
    pending_episodes = sorted(episode_marks)
    points, train_s = [], 0.0
    controller = DANController(learner.net)  # reads the live weights at every evaluation
    if looks is not None:  # M predicts from another controller's looks
        controller = BorrowedLooks(make_controller(looks, cover_of(source)), controller)

    def point() -> None:
        r = evaluate(controller, source, episodes=test_episodes, seed=eval_seed)
        points.append({"train_s": train_s, "episodes": learner.episodes,
                       "updates": learner.updates,
                       "cum": r.cumulative_iou, "late": r.block_iou_late})
        print(f"  {label:>14} seed {seed}: {train_s:>7.0f} s {learner.episodes:>7,} eps "
              f"{learner.updates:>6,} steps  cum {r.cumulative_iou:.3f}  late "
              f"{r.block_iou_late:.3f}", flush=True)

    while learner.episodes < config.episodes:
        start = now()
        learner.iterate(learner.next_batch(config.episodes - learner.episodes))
        train_s += now() - start
        crossed = False
        while pending and train_s >= pending[0]:
            pending.pop(0)
            crossed = True
        while pending_episodes and learner.episodes >= pending_episodes[0]:
            pending_episodes.pop(0)
            crossed = True
        stop = max_seconds is not None and train_s >= max_seconds
        if crossed and not stop and learner.episodes < config.episodes:
            point()
        if stop:
            break
    point()  # the end of the budget
    return points


def curve_by_name(config_ref: str, spec: str, seed: int, *args) -> list[dict]:
    """:func:`curve` in a spawned worker, which loads the spec itself."""
    return curve(config_ref, load_source(spec), seed, *args)


def first_reaching(points: list[dict], level: float) -> float | None:
    return next((p["train_s"] for p in points if p["cum"] >= level), None)


def summary(label: str, runs: dict[int, list[dict]], marks: list[float],
            episode_marks: list[int] = ()) -> None:
    print(f"\n{label}: cumulative IoU at training-time marks (median / worst of "
          f"{len(runs)} seeds)")
    for mark in [*marks, None]:
        # A seed's value at a mark: its evaluation at the first iteration past the mark.
        values = [next((p["cum"] for p in points if p["train_s"] >= mark), None)
                  if mark is not None else points[-1]["cum"] for points in runs.values()]
        if all(v is not None for v in values):
            name = "end" if mark is None else f"{mark:.0f} s"
            print(f"  {name:>7}: {np.median(values):.3f} / {min(values):.3f}   "
                  f"({', '.join(f'{v:.3f}' for v in values)})")
    if episode_marks:
        print("  by episodes (median / worst, each seed's evaluation at the first iteration "
              "past the mark):")
    for mark in episode_marks:
        values = [next((p["cum"] for p in points if p["episodes"] >= mark), None)
                  for points in runs.values()]
        if all(v is not None for v in values):
            print(f"  {mark:>7,} eps: {np.median(values):.3f} / {min(values):.3f}   "
                  f"({', '.join(f'{v:.3f}' for v in values)})")
    for level in LEVELS:
        times = [first_reaching(p, level) for p in runs.values()]
        shown = ", ".join("never" if t is None else f"{t:.0f} s" for t in times)
        median = np.median([np.inf if t is None else t for t in times])
        print(f"  first at >= {level}: {shown}   (median "
              f"{'never' if np.isinf(median) else f'{median:.0f} s'})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="convlstm", help="a config file or preset")
    parser.add_argument("--against", default=None, help="a second config, run side by side")
    parser.add_argument("--engines", nargs="+", default=None,
                        help="run --config once per engine (step, sequence) instead")
    parser.add_argument("--episode-marks", type=int, nargs="+", default=[])
    parser.add_argument("--spec", default="A")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=None, help="episode budget override")
    parser.add_argument("--max-seconds", type=float, default=None)
    parser.add_argument("--marks", type=float, nargs="+", default=[60, 120, 180, 300, 600])
    parser.add_argument("--test-episodes", type=int, default=100)
    parser.add_argument("--jobs", type=int, default=1,
                        help="runs at a time, each in its own process (default 1)")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="training time as wall time (default) or the process's CPU time")
    parser.add_argument("--stream", choices=("test", "validation"), default="test",
                        help="evaluate on the test episodes (default) or each run's "
                             "validation episodes (for choosing settings)")
    parser.add_argument("--set", dest="settings", action="append", default=[],
                        metavar="KEY=VALUE", help="a config change for both configs")
    parser.add_argument("--out", default=None, help="write every curve to this JSON file")
    parser.add_argument("--looks", default=None,
                        help="diagnostic: evaluate M on this controller's looks")
    args = parser.parse_args()
    source = load_source(args.spec)
    if args.engines:  # (label, config, engine): one config, each engine
        configs = [(f"{Path(args.config).stem} [{e}]", args.config, e) for e in args.engines]
    else:
        configs = [(Path(c).stem, c, None)
                   for c in [args.config] + ([args.against] if args.against else [])]
    stream = ("each run's validation episodes" if args.stream == "validation"
              else "test episodes (rfdan eval seed 0)")
    print(f"spec {args.spec}, seeds {args.seeds}, {args.threads} torch threads, "
          f"{args.test_episodes} {stream}, {args.clock} clock"
          + (f", M on {args.looks}'s looks" if args.looks else ""))
    runs: dict[str, dict[int, list[dict]]] = {label: {} for label, _, _ in configs}
    order = [(seed, label, c, engine) for seed in args.seeds for label, c, engine in configs]
    rest = (args.threads, args.episodes, args.max_seconds, args.marks, args.test_episodes,
            args.looks)
    more = (args.clock, args.stream, tuple(args.settings))
    if args.jobs == 1:
        for seed, label, c, engine in order:
            runs[label][seed] = curve(c, source, seed, *rest, engine, args.episode_marks,
                                      *more)
    else:
        with ProcessPoolExecutor(args.jobs, mp_context=get_context("spawn")) as pool:
            futures = [(label, seed, pool.submit(curve_by_name, c, args.spec, seed, *rest,
                                                 engine, args.episode_marks, *more))
                       for seed, label, c, engine in order]
            for label, seed, future in futures:
                runs[label][seed] = future.result()
    if args.out:
        atomic_write_json(Path(args.out), {"spec": args.spec, "threads": args.threads,
                                           "jobs": args.jobs, "seeds": args.seeds,
                                           "clock": args.clock, "stream": args.stream,
                                           "settings": args.settings,
                                           "test_episodes": args.test_episodes, "runs": runs})
    for label, _, _ in configs:
        summary(label, runs[label], args.marks, args.episode_marks)


if __name__ == "__main__":
    main()
