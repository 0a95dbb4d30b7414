"""The paper's Table 4: field state estimation against its alternatives (section 4.4).

Lab spec C1, field spec C2, Predictive-DAN in every row, every row scored on the same
held-out field episodes by block IoU (block 5) over the last 33 steps. The pipeline of
section 3.3.2 / Figure 4, with rfdan's pieces:

1. *Lab only*: Predictive-DAN trained on ``unique`` stored episodes of C1 (the paper's
   "1,000 unique episodes"; ``rfdan/world/episode_set.py``).
2-4. The lab model is deployed in the field (100 episodes, its own looks); the partial
   episodes go to the store (``rfdan/world/store.py``); the reconstructor turns each into
   a full state, binarised at 0.5, also stored; the lab model is retrained on the first
   N = 25 / 50 / 100 reconstructed episodes, each set mixed with the first N stored lab
   episodes. The reconstructor (``RECONSTRUCTOR``, chosen on S by
   ``rfdan/experiments/reconstruction.py``) is the hindsight elimination
   (``rfdan/fieldstate/hindsight.py``: every step from every look, under the lab's search
   space; no training). The learned one (``rfdan/fieldstate/reconstructor.py``, trained
   offline on simulated C1 and search-space episodes looked at by the lab model, scan and
   random in turn, never on the field) made the tables before 2026-12-25.
   Each cell that stores episodes writes a store of its own (``ROOT/stores/``); the client
   alone copies them into ``ROOT/episodes.sqlite`` between stages, which cells only read,
   so no two hosts ever write one SQLite file.
5. *Field, ground truth*: trained on ``unique`` stored episodes of C2 with their truth.
6. *Partial-observation fine-tuning*: the lab model fine-tuned in the field on 100
   episodes with ``supervision: looked`` (M's loss and Q's reward on the band looked at
   only; the taken-action DQN, as those need no truth elsewhere; ``rfdan/dan/learner.py``),
   with at least as many gradient steps as row 4 (``finetune_config``); tested with its
   last weights, since choosing the best validated ones would read the field's truth.
1F, 5F. rfdan's check of the reading of rows 1 and 5's "1,000 unique episodes" as a
   training set's size: the same training on fresh episodes of C1 and C2, side by side.
G. rfdan's extra row, the paper's step (iv): a generator (``rfdan/fieldstate/generator.py``) trained
   on the 100 reconstructed episodes, primed with each for 10 steps, emits ``generated``
   episodes (sampled binarisation); the lab model is retrained on them mixed with as many
   lab episodes.

The reconstructor (``reconstruction.py``), the learned one's architecture, length and
looks and the default budget's learning rate were chosen on a simulated world that is not
C2 (``table4_settings.py``), so rows 2-4 rest on no field truth. Scan and the expert assuming C2 are references. Rows 1-5 and G use rfdan's all-action Q
targets; row 6 the taken-action DQN (the table says so). The reconstruction table scores
the reconstructor on the deployed episodes (the truth used for scoring only) beside the
persistent state and the elimination estimator under the broad search space. Cells run
through the grid runner (``rfdan/grid/runner.py``) and are resumable.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from rfdan.atomic import read_json
from rfdan.dan.config import TrainConfig, load_config
from rfdan.experiments.artefact import Artefact, RunRequest
from rfdan.experiments.budgets import SHORT_BUDGET, Settings, open_experiment
from rfdan.experiments.kept_target import KeptTarget
from rfdan.experiments.report import InvocationClock
from rfdan.experiments.table4_report import (
    EXTRA,
    FRESH,
    LAST,
    PAPER,
    REFERENCES,
    ROWS,
    SLUG,
    kept_table,
    last_steps_readings,
    pick_rows,
    results_table,
    write_table,
)
from rfdan.experiments.workspace import Workspace
from rfdan.grid import Grid
from rfdan.grid.cells import Cell, cell_log, record_output
from rfdan.grid.kept import find_kept_root
from rfdan.log import logger
from rfdan.registry import make_controller, make_controllers
from rfdan.world.episode_set import store_spec_episodes
from rfdan.world.sources import source_from_dict
from rfdan.world.spec_file import load_spec
from rfdan.world.store import EpisodeStore, merge_store
from rfdan.world.streams import DEPLOY_TAG, TEST_SEED, generators

LOG = logger("experiments")  # rfdan/log.py: a line at a time, through logging

LAB, FIELD = "C1", "C2"
# Chosen without C2's truth, on the selection world (rfdan/experiments/table4_settings.py):
# the reconstructor, its iterations at the default budget, its looks, the short budget's lr.
LEARNED_RECONSTRUCTOR, RECON_LOOKS, TABLE4_LR = "birnn", "lab+scan+random", 0.01
# The reconstructor the rows retrain on: the learned one above or the hindsight elimination
# (rfdan/fieldstate/hindsight.py), chosen on S by rfdan/experiments/reconstruction.py.
RECONSTRUCTOR = "hindsight"
HINDSIGHT = {"hindsight": False, "hindsight+undiscovered": True}  # name -> its undiscovered term
# The reconstructor's look sets by name; LAB stands for the seed's deployed lab model.
LOOKS = {"scan+random": ("scan", "random"), "lab+scan+random": ("LAB", "scan", "random")}


def look_names(looks: str, lab_model: Path) -> tuple[str, ...]:
    """The controllers of a look set, the lab model by its path (``rfdan/registry.py``)."""
    return tuple(str(lab_model) if name == "LAB" else name for name in LOOKS[looks])


@dataclass(frozen=True)
class Table4Budget:
    unique: int                    # stored lab / field episodes of rows 1 and 5
    train_episodes: int            # training episodes of rows 1 and 5
    retrain_episodes: int          # fine-tuning episodes of rows 2-4 and G
    finetune_episodes: int         # row 6: partially observed field episodes
    estimated: tuple[int, ...]     # rows 2-4: N reconstructed (+ N lab) episodes
    generated: int                 # row G: generated episodes
    test_episodes: int
    recon_iterations: int
    generator_iterations: int
    seeds: tuple[int, ...]
    config: tuple[tuple[str, Any], ...] = ()

    @property
    def deployed(self) -> int:     # field episodes the lab model is deployed on
        return max(self.estimated)


BUDGETS = {
    "quick": Table4Budget(16, 32, 16, 16, (4, 8, 16), 16, 8, 4, 4, (0,),
                          (("batch_episodes", 8), ("learn_batch", 8), ("replay_episodes", 64),
                           ("channels", 8), ("layers", 1), ("eval_every", 2),
                           ("eval_episodes", 8))),
    # The short budget with lr 0.01 and a 400-iteration reconstructor: chosen on the
    # selection world S, never on C2 (rfdan/experiments/table4_settings.py; docs/field-state.md).
    "default": Table4Budget(1000, 2000, 800, 100, (25, 50, 100), 1000, 100, 400, 600,
                            (0, 1, 2), tuple((key, TABLE4_LR if key == "lr" else value)
                                             for key, value in SHORT_BUDGET)),
    "long": (LONG := Table4Budget(1000, 40_000, 10_000, 100, (25, 50, 100), 1000, 100, 4000,
                                  1500, (0, 1, 2))),
    # rfdan's M warm-up (not the paper's; docs/dan.md) in the training of rows 1 and 5: the
    # expert, assuming the stored episodes' spec (lab C1, field C2, both full-truth
    # settings), looks at the first 9,600 episodes while M alone learns; everything else is
    # the long budget's. Retraining never warms up (docs/notebook/table4.md, "Table 4 at the long budget").
    "long-warmup": replace(LONG, config=(("m_warmup_episodes", 9600),)),
}


def _set(root: str, collections: list[str], spec: str, first: int | None = None):
    body = {"store": str(Path(root) / "episodes.sqlite"), "collections": collections,
            "spec": spec, **({"first": first} if first else {})}
    return source_from_dict({"name": "+".join(collections) + (f"-first{first}" if first else ""),
                             "episodes": body})


def config(b: Table4Budget, seed: int, threads: int) -> TrainConfig:
    # Rows 1-5 and G: rfdan's all-action rule, named (the shipped table was made with it);
    # row 6 replaces it with the paper's (``row_cell``: partial supervision needs it).
    return load_config(None, "predictive").replace(q_targets="all", episodes=b.train_episodes,
                                                   seed=seed, threads=threads, **dict(b.config))


# -- cells --------------------------------------------------------------------------------
def cell_store(root: str, name: str) -> Path:
    """A new, empty store of the cell ``name``'s own (``ROOT/stores/NAME.sqlite``): a cell
    never writes the shared store, which the client alone fills from these (``merge_stores``);
    a rerun after an interrupt starts it afresh."""
    path = Path(root) / "stores" / f"{name}.sqlite"
    path.parent.mkdir(parents=True, exist_ok=True)
    for leftover in (path, path.with_name(path.name + "-journal")):
        leftover.unlink(missing_ok=True)
    return path


def merge_stores(root: Path, results: list[dict[str, Any]]) -> None:
    """The client's step between stages: the cells' own stores into ``episodes.sqlite``
    (each copied once; a cell finished before stores were per cell wrote there itself)."""
    with EpisodeStore(root / "episodes.sqlite", create=True) as shared:
        for result in results:
            if "store" in result:
                merge_store(shared, root / result["store"])


def data_cell(root: str, budget: Table4Budget) -> dict[str, Any]:
    """The stored sets every row shares: lab and field unique episodes, the test episodes."""
    path = cell_store(root, "data")
    for collection, spec, n, seed in (("lab-C1", LAB, budget.unique, 1),
                                      ("field-C2", FIELD, budget.unique, 2),
                                      ("test-C2", FIELD, budget.test_episodes, TEST_SEED)):
        store_spec_episodes(path, collection, load_spec(spec), n, seed)
    record_output(root, path)
    return {"store": path.relative_to(root).as_posix()}


def train_seed_reconstructor(root: str, seed: int, lab_model: Path, budget: Table4Budget,
                             threads: int) -> Path:
    """The reconstructor of one seed, trained offline before its field records are read:
    simulated C1 and search-space episodes looked at, in turn, by the deployed lab model
    (as the field's looks are made), scan and random (for variety); never the field."""
    from rfdan.fieldstate.reconstructor import ReconConfig
    from rfdan.fieldstate.train_reconstructor import train_reconstructor
    recon = ReconConfig(architecture=LEARNED_RECONSTRUCTOR, iterations=budget.recon_iterations,
                        seed=seed, train_specs=((LAB, 0.5), ("search-space", 0.5)),
                        threads=threads, looks=look_names(RECON_LOOKS, lab_model))
    return train_reconstructor(recon, Path(root) / f"reconstructor-seed{seed}",
                               lambda geometry: make_controllers(recon.looks, geometry, "looks"),
                               cell_log)


def lab_cell(root: str, seed: int, budget: Table4Budget, threads: int) -> dict[str, Any]:
    ws = Workspace(root, 0, log=cell_log)
    return {"model": str(ws.train(f"lab-C1-seed{seed}", _set(root, ["lab-C1"], LAB),
                                  config(budget, seed, threads)))}


def field_data_cell(root: str, seed: int, budget: Table4Budget, threads: int) -> dict[str, Any]:
    """Deploy the lab model in the field; store, reconstruct, generate; score the reconstruction."""
    from rfdan.dan.agent import load_agent
    from rfdan.fieldstate.generator import GeneratorConfig, emit, load_generator, train_generator
    from rfdan.fieldstate.hindsight import hindsight_state
    from rfdan.fieldstate.reconstructor import look_grid
    from rfdan.fieldstate.train_reconstructor import (
        elimination_state,
        load_reconstructor,
        looked_episodes,
        persistent_state,
        reconstruct,
        score_reconstruction,
    )
    field, n = load_spec(FIELD), budget.deployed
    lab_model = Path(root) / "runs" / f"lab-C1-seed{seed}" / "best.pt"
    env_rng, look_rng, emit_rng = generators(DEPLOY_TAG + seed, 3)
    actions, observed, truth = looked_episodes(load_agent(lab_model), field, n, env_rng, look_rng)
    if RECONSTRUCTOR in HINDSIGHT:  # no training: the search space is the lab's prior
        p = hindsight_state(actions, observed, field, undiscovered=HINDSIGHT[RECONSTRUCTOR])
        made_by = f"{RECONSTRUCTOR} elimination (search space)"
    else:
        recon_path = train_seed_reconstructor(root, seed, lab_model, budget, threads)
        net, _ = load_reconstructor(recon_path)
        p = reconstruct(net, actions, observed, field.bands)
        made_by = f"{recon_path.parent.name}/{recon_path.name}"
        record_output(root, recon_path)
    path = cell_store(root, f"field-data-seed{seed}")
    with EpisodeStore(path, create=True) as store:
        ids = store.add_partial(f"partial-C2-seed{seed}", actions, observed, field.bands,
                                [{"controller": str(lab_model), "field": FIELD, "seed": seed,
                                  "episode": e} for e in range(n)])
        store.add_states(f"recon-C2-seed{seed}", "reconstructed", (p >= 0.5).astype(np.uint8),
                         [{"partial": i, "reconstructor": made_by, "threshold": 0.5}
                          for i in ids], p)
    gen_dir = Path(root) / f"generator-seed{seed}"
    states = (p >= 0.5).astype(np.uint8)
    record_output(root, train_generator(states, GeneratorConfig(
        iterations=budget.generator_iterations, seed=seed, threads=threads), gen_dir, cell_log))
    primes = states[np.arange(budget.generated) % n]
    generated = emit(load_generator(gen_dir / "generator.pt"), primes, 10, field.steps, emit_rng)
    with EpisodeStore(path) as store:
        store.add_states(f"gen-C2-seed{seed}", "generated", generated,
                         [{"primed_with": ids[e % n], "prime_steps": 10, "rule": "sample",
                           "generator": f"{gen_dir.name}/generator.pt"}
                          for e in range(budget.generated)])
    looked = look_grid(actions, observed, field.bands)[:, 0]
    if seed == budget.seeds[0]:  # the figure's episode: its truth drawn for the picture only
        np.savez_compressed(Path(root) / "example.npz", truth=truth[0], looked=looked[0],
                            detected=look_grid(actions[:1], observed[:1], field.bands)[0, 1],
                            reconstruction=p[0], generated=generated[0])
        record_output(root, Path(root) / "example.npz")
    record_output(root, path)  # the cell's store, last: it was reopened above
    return {"store": path.relative_to(root).as_posix(), "reconstruction": {
        f"reconstructor ({RECONSTRUCTOR})": score_reconstruction(p, truth, looked),
        "persistent state": score_reconstruction(persistent_state(actions, observed, field.bands),
                                                 truth, looked),
        "elimination (search space)": score_reconstruction(
            elimination_state(actions, observed, field), truth, looked)}}


def row_cell(root: str, row: str, seed: int, budget: Table4Budget, threads: int) -> dict[str, Any]:
    """One row of one seed: its training, then its test on the held-out field episodes."""
    from rfdan.dan.agent import load_agent
    from rfdan.dan.checkpoint import read_checkpoint
    ws = Workspace(root, 0, log=cell_log)
    lab_model = Path(root) / "runs" / f"lab-C1-seed{seed}" / "best.pt"
    name = f"{SLUG[row]}-seed{seed}"
    if row == ROWS[0]:
        model = lab_model
    elif row == ROWS[4]:
        model = ws.train(name, _set(root, ["field-C2"], FIELD), config(budget, seed, threads))
    elif row in FRESH:  # rows 1 and 5 on fresh episodes of their spec, not 1,000 stored
        spec = LAB if row == FRESH[0] else FIELD
        model = ws.train(name, load_spec(spec), config(budget, seed, threads))
    elif row == ROWS[5]:
        tune = finetune_config(read_checkpoint(lab_model, "model")["train_config"], lab_model,
                               budget, seed, threads)
        # Its last weights, not the best validated: validation would use the field's truth.
        model = ws.train(name, load_spec(FIELD), tune).parent / "model.pt"
    else:
        if row == EXTRA:
            source = _set(root, [f"gen-C2-seed{seed}", "lab-C1"], FIELD, budget.generated)
        else:
            n = budget.estimated[ROWS.index(row) - 1]
            source = _set(root, [f"recon-C2-seed{seed}", "lab-C1"], FIELD, n)
        model = ws.retrain(name, lab_model, source, budget.retrain_episodes, seed)
    # What was tested, and the gradient steps that trained it (row 1: the lab model's own):
    # from the run's summary, which kept cells carry (a run before it held them only in
    # its checkpoint, which they do not).
    summary = read_json(Path(model).parent / "done.json", "a training run's summary")
    steps = summary["gradient_steps"] if "gradient_steps" in summary else \
        read_checkpoint(Path(model).parent / "checkpoint.pt")["counters"][2]
    return {**_test(ws, root, f"{name}-test", lambda: load_agent(model), row, budget, seed),
            "model": Path(model).resolve().relative_to(Path(root).resolve()).as_posix(),
            "gradient_steps": int(steps)}


def finetune_config(parent_config: dict[str, Any], lab_model: Path, budget: Table4Budget,
                    seed: int, threads: int) -> TrainConfig:
    """Row 6's fine-tuning: the lab model in the field for ``finetune_episodes`` episodes
    with ``supervision: looked`` and the paper's DQN (which that needs), epsilon and
    stream as every fine-tuning (``retrain_config``), and at least as many gradient steps
    as row 4's retraining: its few iterations take ``updates_per_iteration`` =
    ceil(row 4's steps / its iterations) steps each, replaying its field episodes (those
    collected so far) about ``steps * learn_batch / finetune_episodes`` times each."""
    from rfdan.feedback.retrain import retrain_config
    row4 = retrain_config(parent_config, lab_model, budget.retrain_episodes, seed, threads)
    tune = retrain_config(parent_config, lab_model, budget.finetune_episodes, seed,
                          threads).replace(supervision="looked", q_targets="taken",
                                           updates_per_iteration=1)
    return tune.replace(updates_per_iteration=-(-row4.gradient_steps() // tune.gradient_steps()))


def reference_cell(root: str, name: str, budget: Table4Budget) -> dict[str, Any]:
    ws = Workspace(root, 0, log=cell_log)
    return _test(ws, root, f"{name}-test", lambda: make_controller(name, load_spec(FIELD)),
                 name, budget, 0)


def _test(ws: Workspace, root: str, name: str, make: Callable, label: str, budget: Table4Budget,
          seed: int) -> dict[str, Any]:
    result = ws.evaluate(name, make, _set(root, ["test-C2"], FIELD), budget.test_episodes,
                         seed, label, last_block=LAST)
    return {**result, **last_steps_readings(result)}


# -- the table ----------------------------------------------------------------------------
def run_table4(budget: str = "default", out: str | Path | None = None, grid: Grid | None = None,
               log: Callable[[str], None] = LOG, rows: tuple[str, ...] | None = None, settings: Settings = ()) -> Path:
    """Every stage through ``grid``, then the table; returns the path of ``table.md``.

    ``rows`` (numbers ``"1"``..``"6"`` or ``"G"``; default all) runs only those rows and the
    stages they need, and writes the table with those rows: a later run of more rows in the
    same folder reads back what is done."""
    b, grid, root = open_experiment(BUDGETS, budget, out, f"results/table4-{budget}", grid,
                                    log, table=4, settings=settings)
    clock = InvocationClock(grid)
    log(f"Table 4 ({budget} budget) in {root}")
    cells, picked = table_cells(b, grid.threads), pick_rows(rows)
    row_cells = {r: [cells[f"{SLUG[r]}-seed{s}"] for s in b.seeds] for r in picked}
    references = [cells[f"reference-{n}"] for n in REFERENCES]
    # Four stages, each waiting only for what it reads: the stored episodes; then what needs
    # only them (the lab models, row 5, the references); then each lab model's
    # reconstructor (trained on its looks) and field records; then the rows that retrain.
    # Between stages the client alone writes the shared store (rfdan/world/store.py).
    merge_stores(root, [grid.run(root, [cells["data"]])["data"]])
    needs_lab = any(r not in (ROWS[4], *FRESH) for r in picked)
    grid.run(root, [*[cells[f"lab-seed{s}"] for s in b.seeds if needs_lab],
                    *row_cells.get(ROWS[4], []), *references])
    fields = {}
    if any(r in (*ROWS[1:4], EXTRA) for r in picked):
        fields = grid.run(root, [cells[f"field-data-seed{s}"] for s in b.seeds])
        merge_stores(root, [fields[f"field-data-seed{s}"] for s in b.seeds])
    done = grid.run(root, [cell for r in picked for cell in row_cells[r]] + references)
    path = write_table(root, b, budget, picked, done, fields, clock.text())
    log(f"wrote {path}")
    return path


def table_cells(b: Table4Budget, threads: int) -> dict[str, Cell]:
    """Every cell of the whole table by name, as ``run_table4`` runs them (and the kept
    report reads them): the data, then per seed the lab model and its field records, each
    row's seeds, the references."""
    cells = [Cell("data", data_cell, dict(budget=b))]
    cells += [Cell(f"lab-seed{s}", lab_cell, dict(seed=s, budget=b, threads=threads))
              for s in b.seeds]
    cells += [Cell(f"field-data-seed{s}", field_data_cell, dict(seed=s, budget=b, threads=threads))
              for s in b.seeds]
    cells += [Cell(f"{SLUG[r]}-seed{s}", row_cell, dict(row=r, seed=s, budget=b, threads=threads))
              for r in [*ROWS, EXTRA, *FRESH] for s in b.seeds]
    cells += [Cell(f"reference-{n}", reference_cell, dict(name=n, budget=b)) for n in REFERENCES]
    return {cell.name: cell for cell in cells}


def kept_section(keep: Path, budget: str) -> tuple[str, str, KeptTarget] | None:
    """Table 4 from the cells kept under ``keep`` (``rfdan kept-report``), or None where no
    Table 4 run keeps its cells there."""
    root = find_kept_root(keep, "data", data_cell)
    return None if root is None else \
        kept_table(keep, root, list(table_cells(BUDGETS[budget], 1).values()), BUDGETS[budget])


def run_artefact(request: RunRequest) -> list[Path]:
    return [run_table4(request.budget, request.out, request.grid, request.log, settings=request.settings, rows=request.rows)]


ARTEFACT = Artefact(
    name="table4", title="Table 4", section="4.4", budgets=tuple(BUDGETS), run=run_artefact,
    folders=("table4",), paper=PAPER, table="4",
    options=frozenset({"rows"}), kept=kept_section, render=results_table)
