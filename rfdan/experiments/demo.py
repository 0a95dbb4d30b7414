"""The demo: a ConvLSTM-DAN trained on spec A beside random, scan and the expert (paper 4.1-4.2, Figure 6a).

``rfdan demo`` (and ``make demo``) trains a ConvLSTM-DAN on A for a budget of minutes, by
default with the preset ``configs/convlstm-warmup.yaml`` (the opt-in M warm-up, not the
paper's: the expert looks at its first 9,600 episodes while M alone learns; the DAN that
learned most in minutes here, docs/results.md); ``--config convlstm`` trains the paper's
DAN (rfdan's Q targets) instead. It then tests it and the three hand-coded controllers
on the same 100 fresh episodes of A (``rfdan eval``'s seed 0, a stream no training or
validation draws from).
It prints one table (cumulative IoU and the late block IoU, steps 40-99) and writes
``figure6a.png``: block IoU (block 5) against time for all four, the paper's Figure 6a.
The expert is tuned to A, so it is the ceiling here; scan is the floor a learned agent
must clear. A fifth row tests the ConvLSTM-DAN shipped with rfdan (``zoo:A-convlstm``,
``rfdan/dan/zoo.py``), trained for the trainer's default budget: what more minutes buy.

The run folder is a :class:`~rfdan.experiments.workspace.Workspace`: run it again and it reads back
what finished (an interrupted training resumes from its checkpoint). The demo runs alone,
so its training takes two torch threads by default. ``docs/results.md`` gives its measured
time and figures; at this budget the DAN is short of the trainer's default (40,000
episodes; the fifth row shows what those buy).
"""
from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from rfdan.atomic import atomic_write_json, atomic_write_text
from rfdan.dan.config import TrainConfig, load_config
from rfdan.errors import RfdanError
from rfdan.experiments.budgets import Settings, claim_workspace
from rfdan.experiments.report import markdown_table, plot_curves
from rfdan.experiments.workspace import Workspace, read_curve
from rfdan.log import logger
from rfdan.world.spec_file import load_spec

LOG = logger("experiments")  # rfdan/log.py: a line at a time, through logging

SPEC = "A"
BASELINES = ("random", "scan", "expert")
DAN = "ConvLSTM-DAN"
SHIPPED = "zoo:A-convlstm"
CONFIG = "convlstm-warmup"
EPISODES = 14_400       # 9,600 warm-up episodes, then 4,800 of the DAN: ~3.3 minutes here
TEST_EPISODES = 100


def run_demo(out: str | Path = "results/demo", episodes: int = EPISODES, threads: int = 2,
             test_episodes: int = TEST_EPISODES, log: Callable[[str], None] = LOG,
             config_ref: str = CONFIG, settings: Settings = (), tensorboard: bool = False) -> Path:
    """Train the DAN (``config_ref``: a shipped preset or a config file, with
    ``settings``, ``--set``'s overrides; ``tensorboard``: its run writes TensorBoard
    files), test it beside the baselines, write ``table.md``,
    ``results.json`` and ``figure6a.png`` under ``out``; returns the path of ``table.md``."""
    from rfdan.dan.agent import load_agent
    from rfdan.registry import make_controller
    root = Path(out)
    config = load_config(config_ref).replace(**dict(settings), episodes=episodes, seed=0)
    if config.agent != "convlstm":
        raise RfdanError(f"--config: {config_ref}: the demo trains a ConvLSTM-DAN "
                         f"(agent: convlstm), this config's agent is {config.agent}")
    # what is trained, not how: another --threads reads the same folder back
    claim_workspace(root, {"demo": 1, "episodes": episodes, "test_episodes": test_episodes,
                           "config": config.to_dict()})
    config = config.replace(threads=threads)
    spec = load_spec(SPEC)
    if tensorboard:  # a missing extra is one line before anything runs
        from rfdan.dan.tensorboard import check_tensorboard
        check_tensorboard()
    ws = Workspace(root, 3 + len(BASELINES), log=log, tensorboard=tensorboard)
    start = time.perf_counter()
    model = ws.train(f"{DAN}-{SPEC}", spec, config)
    trained = time.perf_counter() - start
    results: dict[str, dict[str, Any]] = {}
    for name in BASELINES:
        results[name] = ws.evaluate(name, partial(make_controller, name, spec), spec,
                                    test_episodes, 0, name)
    results[DAN] = ws.evaluate(DAN, lambda: load_agent(model), spec, test_episodes, 0, DAN)
    shipped = shipped_label()
    results[shipped] = ws.evaluate("shipped", lambda: make_controller(SHIPPED, spec), spec,
                                   test_episodes, 0, shipped)
    return write_demo(root, results, episodes, trained, time.perf_counter() - start, log,
                      config_ref, config)


def shipped_label() -> str:
    from rfdan.dan.zoo import entry
    return f"{DAN}, shipped ({SHIPPED}, {entry(SHIPPED).episodes:,} episodes)"


def write_demo(root: Path, results: dict[str, dict[str, Any]], episodes: int,
               trained: float, seconds: float, log: Callable[[str], None],
               config_ref: str, config: TrainConfig) -> Path:
    scan = results["scan"]["block_iou_late"]
    which = Path(config_ref).stem
    rows = [[name + (f" ({which}, {episodes} training episodes)" if name == DAN else ""),
             f"{r['cumulative_iou']:.3f}", f"{r['block_iou_late']:.3f}",
             f"{r['block_iou_late'] / scan:.2f}x" if scan > 0 else "-"]
            for name, r in results.items()]
    table = markdown_table(["controller", "cumulative IoU", "late block IoU",
                            "late block IoU / scan's"], rows)
    png = root / "figure6a.png"
    plotted = plot_curves(png, f"Figure 6a: spec A, {len(results)} controllers",
                          {name: r["block_iou"] for name, r in results.items()},
                          "block IoU (block 5)")
    curve = read_curve(root / "runs" / f"{DAN}-{SPEC}")
    text = (f"# rfdan demo: ConvLSTM-DAN on spec A beside random, scan and expert\n\n"
            f"The DAN: config {config_ref} ("
            + ("the paper's taken-action DQN" if config.q_targets == "taken"
               else "rfdan's all-action Q targets")
            + (", and the M warm-up, not the paper's: the expert looks at the first "
               f"{config.m_warmup_episodes:,} episodes" if config.m_warmup_episodes else "")
            + f"), {episodes} training episodes of A; the shipped one ({SHIPPED}: "
            f"configs/convlstm.yaml with rfdan's all-action Q targets, no warm-up, 40,000 "
            f"episodes) was trained by the command `rfdan zoo` prints. "
            f"Every controller tested on the same "
            f"{results[DAN]['episodes']} fresh episodes of A (seed 0); late = steps 40-99. "
            f"This invocation took {seconds:.0f} s ({trained:.0f} s of it training; "
            f"steps already finished are read back).\n\n" + table
            + (f"\n![Figure 6a]({png.name})\n" if plotted else ""))
    atomic_write_text(root / "table.md", text)
    atomic_write_json(root / "results.json", {"episodes": episodes, "rows": results,
                                              "learning_curve": curve})
    log(f"wrote {root / 'table.md'}" + (f" and {png}" if plotted else ""))
    return root / "table.md"
