"""Training a DAN agent: the loop that drives the learner, validates it and keeps its files.

Paper section 3.2 and section 4.2 (training runs of the DAN variants). The learning
algorithm is ``rfdan/dan/learner.py`` (with its Q rules in ``rfdan/dan/dqn.py`` and
``rfdan/dan/counterfactual.py``); the files are ``rfdan/dan/rundir.py``. This loop only decides
*when*: every ``eval_every`` iterations' worth of episodes (``eval_every *
batch_episodes``, so a warm-up's shorter iterations do not validate more often) it
validates the online network on
``eval_episodes`` episodes of their own stream (never the training episodes, never the
test episodes of ``rfdan eval``; on an episode set, which has no others, up to all of its
own, ``rfdan/world/episode_set.py``) and saves; at the end it saves and validates once more.

Budgets are in episodes, so a run is deterministic. ``wall_s`` in ``timing.csv`` counts
the whole loop, validation and checkpoints included; ``train_s`` the iteration alone. The
summary (a workspace's ``done.json``) adds ``cpu_s``, the process's CPU seconds over the
same loop, carried across resumes like ``wall_s``.
Ctrl-C or SIGTERM stops at the end of the iteration in progress and saves a resumable
checkpoint (a second Ctrl-C stops at once; the last checkpoint, at worst the one written
when the run started, still resumes). A finished run draws its learning curve to
``curve.png`` where matplotlib is installed (``rfdan/dan/curves.py``).
"""
from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import torch

from rfdan.control.evaluate import evaluate
from rfdan.dan.agent import DANController
from rfdan.dan.checkpoint import save_model
from rfdan.dan.config import TrainConfig
from rfdan.dan.curves import have_matplotlib, plot_runs
from rfdan.dan.learner import DANLearner, IterationAbandoned, resolve_device
from rfdan.dan.rundir import RunDirectory
from rfdan.dan.tensorboard import TensorBoardLog, check_tensorboard
from rfdan.errors import Interrupted, RfdanError
from rfdan.limits import check_threads
from rfdan.stop import stop_requested
from rfdan.world.episode_set import EpisodeSet
from rfdan.world.sources import Source, source_from_dict
from rfdan.world.streams import VALIDATION_TAG

COLLAPSE = 3.0  # throughput under a third of the run's best: say that the cores are busy


def validate(learner: DANLearner) -> tuple[float, float]:
    """Cumulative and late block IoU of the online network on the validation episodes."""
    c = learner.config
    # An episode set has no episodes apart from its own: validate on (up to) all of them.
    source = learner.source
    episodes = (min(c.eval_episodes, source.n) if isinstance(source, EpisodeSet)
                else c.eval_episodes)
    def give_up_if_stopped(done: int) -> None:  # a stop is honoured between chunks too
        if learner.abandon():
            raise IterationAbandoned(learner.iteration)

    r = evaluate(DANController(learner.net), learner.source, episodes=episodes,
                 seed=VALIDATION_TAG + c.seed, progress=give_up_if_stopped)
    return round(r.cumulative_iou, 6), round(r.block_iou_late, 6)


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[dict[str, int | None]]:
    """SIGINT and SIGTERM set a flag the loop reads between iterations (main thread only);
    a second SIGINT raises at once."""
    flag: dict[str, int | None] = {"signal": None}
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        if flag["signal"] is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        flag["signal"] = signum
    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, h in old.items():
            signal.signal(s, h)


STOP_GRACE = 10.0  # seconds a stop waits for the iteration's end before it gives it up


def _abandon_after(grace: float, stopping: Callable[[], bool]) -> Callable[[], bool]:
    """True once a stop has been asked for more than ``grace`` seconds: an iteration of a
    second finishes and is saved; one of a billion gradient steps is given up."""
    seen: list[float] = []

    def abandon() -> bool:
        if not stopping():
            return False
        if not seen:
            seen.append(time.monotonic())
        return time.monotonic() - seen[0] > grace
    return abandon


def _abandoned_line(learner: DANLearner, run: RunDirectory, iteration: int,
                    where_in: str = "gradient steps") -> str:
    saved = run.out / "checkpoint.pt"
    where = (f"{run.out} resumes from its last checkpoint (rfdan train --resume --out "
             f"{run.out})" if saved.exists() else f"nothing was saved yet in {run.out}")
    size = (f"{learner.config.updates_per_iteration:,} an iteration" if where_in ==
            "gradient steps" else f"{learner.config.eval_episodes:,} episodes")
    return (f"interrupted in iteration {iteration}'s {where_in} ({size}), more than "
            f"{STOP_GRACE:.0f} s after the stop; that iteration is given up, and {where}")


def _check_finite(row: dict[str, Any], learner: DANLearner, run: RunDirectory) -> None:
    """A loss that is no longer a number means the weights are not either: stop with one
    line, before it is saved; the checkpoint on disk is the last good one."""
    bad = [k for k, v in row.items() if k.startswith("loss") and isinstance(v, float)
           and not math.isfinite(v)]
    if bad:
        raise RfdanError(f"training diverged at iteration {learner.iteration}: {bad[0]} is "
                         f"{row[bad[0]]} (lr {learner.config.lr} is too high?); {run.out} keeps "
                         "its last checkpoint, from before")


def _loop(learner: DANLearner, run: RunDirectory,
          progress: Callable[[int, dict[str, Any]], None] | None,
          board: Any = None) -> dict[str, Any]:
    c = learner.config
    torch.set_num_threads(c.threads)
    peak = 0.0
    saved = True
    period = c.eval_every * c.batch_episodes  # episodes between validations
    with deferred_interrupts() as stop:
        learner.abandon = _abandon_after(STOP_GRACE, lambda: stop["signal"] is not None
                                         or stop_requested() is not None)
        while learner.episodes < c.episodes:
            start, cpu_start, before = time.perf_counter(), time.process_time(), learner.episodes
            n = learner.next_batch(c.episodes - learner.episodes)  # train what was asked
            try:
                row = learner.iterate(n)
            except IterationAbandoned as abandoned:
                raise Interrupted(_abandoned_line(learner, run, abandoned.args[0])) from None
            _check_finite(row, learner, run)
            train_s = time.perf_counter() - start
            rate = n * learner.spec.steps / train_s
            timing = {"iteration": learner.iteration, "episodes": learner.episodes,
                      "train_s": round(train_s, 3), "env_steps_per_s": round(rate),
                      "device": learner.device.type}
            evaluated = learner.episodes // period > before // period
            if evaluated:
                try:
                    row["eval_cumulative_iou"], row["eval_block_iou_late"] = validate(learner)
                except IterationAbandoned as abandoned:
                    raise Interrupted(_abandoned_line(learner, run, abandoned.args[0],
                                                      "validation")) from None
                timing["eval_cumulative_iou"] = row["eval_cumulative_iou"]
                timing["eval_block_iou_late"] = row["eval_block_iou_late"]
            timing["wall_s"] = round(run.wall_s + time.perf_counter() - start, 3)
            run.metrics.append(row)
            run.timing.append(timing)
            if board is not None:  # rfdan/dan/tensorboard.py: the same numbers, live
                board.add(learner.episodes, row, timing)
            # A signal (main thread) or a stop request (rfdan/stop.py: a Dask worker asked to go).
            stopping = stop["signal"] is not None or stop_requested() is not None
            if evaluated or stopping:
                run.save(learner, c.to_dict(),
                         best=evaluated and row["eval_cumulative_iou"] > run.best)
            saved = evaluated
            run.wall_s += time.perf_counter() - start
            if run.cpu_s is not None:
                run.cpu_s += time.process_time() - cpu_start
            if stopping:
                why = "" if stop["signal"] is not None else f" ({stop_requested()})"
                raise Interrupted(f"interrupted{why} after {learner.episodes} of {c.episodes} "
                                  f"episodes; saved a resumable checkpoint (continue with: "
                                  f"rfdan train --resume --out {run.out})")
            peak = max(peak, rate) if learner.iteration > 2 else peak
            if progress is not None:
                slow = peak > 0 and rate * COLLAPSE < peak
                progress(n, {**row, **timing, "collapsed": slow, "peak_env_steps_per_s": round(peak)})
    if not saved:
        run.save(learner, c.to_dict())
    if not (run.out / "best.pt").exists():  # too short for a scheduled validation
        save_model(run.out / "best.pt", learner.net, c.to_dict(), learner.source)
    final = validate(learner)  # the final model, on the schedule or not (not in metrics.csv)
    if have_matplotlib():  # the run's own picture ([plot] extra); rfdan plot draws several
        plot_runs([run.out], run.out / "curve.png",
                  title=f"{run.out.name}: {c.agent} on {getattr(learner.source, 'name', '')}")
    return {"out": str(run.out), "episodes": learner.episodes, "wall_s": run.wall_s,
            "cpu_s": run.cpu_s, "device": learner.device.type, "gradient_steps": learner.updates,
            "eval_cumulative_iou": final[0], "eval_block_iou_late": final[1]}


def _check_resume(expect: dict[str, Any], config: TrainConfig, spec_data: dict, out: Path) -> None:
    """Options given with ``--resume`` must agree with the run's own, or be left out."""
    for key, value in expect.items():
        saved = spec_data if key == "spec" else getattr(config, key)
        given = value.to_dict() if key == "spec" else value
        if given != saved:
            shown = spec_data.get("name") if key == "spec" else saved
            flag = "--" + key.replace("_", "-")
            raise RfdanError(f"{flag}: {out} was trained with {key} {shown}; --resume "
                             f"continues it with its own (leave {flag} out, or choose "
                             "another --out)")


def _debug_config(learner: DANLearner) -> None:
    """What ``-v`` adds: the settings the run uses that are not the defaults, and where."""
    import logging
    defaults, used = TrainConfig().to_dict(), learner.config.to_dict()
    changed = {k: v for k, v in used.items() if defaults.get(k) != v}
    logging.getLogger("rfdan.dan").debug(
        f"config (beside the defaults): {changed}; "
        f"{sum(p.numel() for p in learner.net.parameters())} parameters on {learner.device}")


def train(spec: Source, config: TrainConfig, out: str | Path, resume: bool = False,
          progress: Callable[[int, dict[str, Any]], None] | None = None,
          extend_to: int | None = None, expect: dict[str, Any] | None = None,
          threads: int | None = None, device: str | None = None,
          tensorboard: bool = False) -> dict[str, Any]:
    """Train a DAN agent into run directory ``out``.

    ``spec`` may be a spec or a pool (``rfdan/world/pool.py``); with ``config.parent`` set, the
    run starts from that model's weights (fine-tuning) and its config.yaml names it.
    With ``resume``, continue the run there from its checkpoint, with the config and spec
    it saved; ``expect`` holds the options the user gave (``spec``, ``agent``, ``reward``,
    ``seed``), refused where they differ from the run's. ``extend_to`` raises its episode
    budget, so a finished run trains on as if given the larger budget from the start
    (exactly so when its old budget was a whole number of ``batch_episodes``: otherwise
    its last iteration was a short batch, which a run given the larger budget never has);
    ``threads`` and ``device`` set the resumed run's torch threads and device (how it
    computes, not what; ``timing.csv`` records each iteration's device). ``tensorboard``
    also writes each iteration's numbers to ``out/tensorboard/`` (``rfdan/dan/tensorboard.py``).
    """
    resolve_device(device or config.device)  # refuse a missing CUDA before touching --out
    # Beyond the cores only thrashes (or crashes OpenMP): refused before --out is touched.
    check_threads(threads or config.threads, "threads (the config's, or --threads)")
    if tensorboard:
        check_tensorboard()  # a missing extra is one line before --out is touched
    run = RunDirectory(out)
    run.claim()
    try:
        if resume:
            data = run.read_checkpoint()
            saved = TrainConfig.from_saved(data["train_config"])
            _check_resume(expect or {}, saved, data["spec"], run.out)
            # The checkpoint's weights replace the parent's.
            how = {k: v for k, v in (("threads", threads), ("device", device)) if v}
            saved = saved.replace(**how) if how else saved
            learner = DANLearner(source_from_dict(data["spec"], str(run.out / "spec.yaml")),
                                 saved.replace(parent=""))
            learner.config = saved
            learner.load_state_dict(data)
            if extend_to is not None:
                if extend_to < learner.episodes:
                    raise RfdanError(f"--episodes: {run.out} has already trained "
                                     f"{learner.episodes} episodes; cannot extend it to {extend_to}")
                learner.config = learner.config.replace(episodes=extend_to)
                run.write_run_files(learner.config.to_dict(), learner.net.config.to_dict(),
                                    learner.source)
        else:
            if run.has_run:
                if not (run.out / "checkpoint.pt").exists():
                    # A finished run whose checkpoint was removed (kept cells do not copy
                    # it), or one stopped inside its first save: nothing to resume from.
                    raise RfdanError(f"--out: {run.out} holds a model.pt but no checkpoint.pt, "
                                     "so it cannot be resumed; choose another --out, or delete "
                                     "the folder to train afresh")
                raise RfdanError(f"--out: {run.out} already holds a run; pass --resume to "
                                 "continue it or choose another --out")
            learner = DANLearner(spec, config)
            run.write_run_files(config.to_dict(), learner.net.config.to_dict(), spec)
            run.save(learner, config.to_dict())  # iteration 0: resumable from the start
        _debug_config(learner)
        board = (TensorBoardLog(run.out, learner.config.to_dict(), learner.episodes,
                                learner.spec.steps) if tensorboard else None)
        try:
            return _loop(learner, run, progress, board)
        finally:
            if board is not None:
                board.close()
    finally:
        run.release()
