"""Trained agents that come with rfdan: a small model zoo, loadable by name.

Not a paper concept (issue 12): the agents of section 3.2 trained once, here, so that a
reader can evaluate and watch a learned controller without training one. Each entry is a
``model.pt`` written by ``rfdan train`` and shipped in ``rfdan/zoo/``, with the run's
``metrics.csv`` beside it (its learning curve) and the exact command that made it. The
command reproduces the weights byte for byte on the CPU (same seed, same thread count;
budgets are in episodes): :func:`weights_digest` is the SHA-256 of the weights' bytes,
recorded in the entry, and ``tests/dan/test_zoo.py`` reruns the first iterations of every
command and checks them against the shipped ``metrics.csv``.

``--controller zoo:NAME`` in ``rfdan eval`` and ``rfdan show`` loads one
(``rfdan/registry.py``), ``rfdan.zoo.load_policy`` gives one as a policy on the Gymnasium
environment; ``rfdan zoo`` lists them with their scores. The scores (``rfdan eval``'s 100
fresh episodes of seed 0, on A and B1 for the spec-A agents and on their own world for
Table 3's) are measured by :func:`measure_scores` and stored in
``rfdan/zoo/scores.json`` beside the weights (``python docs/make_zoo.py`` writes it and
``docs/zoo.md``'s table from it); ``tests/dan/test_zoo.py`` measures them again.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rfdan.dan.agents import agent_of
from rfdan.errors import RfdanError, brief
from rfdan.shipped import ZOO_DIR

PREFIX = "zoo:"
SCORES_PATH = ZOO_DIR / "scores.json"
SCORED_SPECS = ("A", "B1")  # the training spec and Figure 6b's out-of-distribution one
SCORE_EPISODES, SCORE_SEED = 100, 0  # rfdan eval's defaults: episodes never trained on


@dataclass(frozen=True)
class ZooEntry:
    """One shipped agent and the ``rfdan train`` run that made it."""

    name: str       # what ``--controller zoo:NAME`` names
    spec: str       # the spec it was trained on
    config: str     # the shipped config (``rfdan/configs/``)
    episodes: int   # its training budget
    seed: int
    threads: int    # torch threads of the run (the bytes are promised for this count)
    digest: str     # SHA-256 of the weights (weights_digest)
    about: str      # one line for ``rfdan zoo``
    # Named in the command so that it keeps making the same run when the trainer's
    # defaults change: these agents were trained with rfdan's all-action targets on the
    # step-by-step engine, before the sequence engine existed (docs/dan.md).
    q_targets: str = "all"
    engine: str = "step"
    reward: str | None = None  # named in the command where the agent's preset's is not used
    scored: tuple[str, ...] = SCORED_SPECS  # the specs its scores are measured on
    weights: str = "model.pt"  # which of the run's files is shipped (best.pt: Table 3's)
    agent: str | None = None  # named where the config is not the agent's own (multi-class)

    @property
    def path(self) -> Path:
        return ZOO_DIR / f"{self.name}.pt"

    @property
    def metrics_path(self) -> Path:
        return ZOO_DIR / f"{self.name}.metrics.csv"

    def command(self, out: str | None = None) -> str:
        """The ``rfdan train`` command that reproduces this agent."""
        reward = f"--reward {self.reward} " if self.reward else ""
        agent = f"--agent {self.agent} " if self.agent else ""
        return (f"rfdan train --spec {self.spec} --config {self.config} {agent}{reward}"
                f"--q-targets {self.q_targets} --engine {self.engine} "
                f"--episodes {self.episodes} --seed {self.seed} --threads {self.threads} "
                f"--device cpu --out {out or 'runs/zoo-' + self.name}")


TABLE3_WORLDS = {"stationary": "stationary", "nonstationary": "non-stationary",
                 "multiclass": "multi-class"}


def _table3_entry(world: str, agent: str, seed: int, q_targets: str, digest: str,
                  reward: str = "in_iou") -> ZooEntry:
    """A Table 3 agent: a long-grid cell's run (one thread, the sequence engine), scored on
    its own world, its best.pt shipped. Its config is the agent's preset with 40,000
    episodes, or in the multi-class world configs/multiclass.yaml with the agent named and
    10,000 episodes, as the grid's cells (rfdan/experiments/table3.py)."""
    multiclass = world == "multiclass"
    episodes = 10_000 if multiclass else 40_000
    rule = "" if agent_of(agent).supervised else (
        ", the paper's Q rule," if q_targets == "taken" else ", rfdan's all-action Q rule,")
    with_reward = f" w/ {reward}" if agent == "convlstm" else ""
    about = (f"{agent_of(agent).display}{with_reward}{rule} in Table 3's {TABLE3_WORLDS[world]} "
             f"world ({episodes:,} episodes)")
    return ZooEntry(f"{world}-{agent}", world, "multiclass" if multiclass else agent, episodes,
                    seed, 1, digest, about, q_targets=q_targets, engine="sequence",
                    reward=reward, scored=(world,), weights="best.pt",
                    agent=agent if multiclass else None)


# Trained with commit d534dda's code (the trainer's default lr 0.005), three runs side by
# side on this project's 2-core machine, beside other jobs; figures: docs/notebook/zoo.md.
ENTRIES: tuple[ZooEntry, ...] = (
    ZooEntry("A-convlstm", "A", "convlstm", 40_000, 0, 1,
             "70a934c9bd8c9294cbbc13662e2abe2549cb26b2695b85560861150f4bb80c26",
             "ConvLSTM-DAN on spec A, the trainer's default budget (40,000 episodes)"),
    ZooEntry("A-predictive", "A", "predictive", 40_000, 0, 1,
             "7ffadfc6cf4dd7db31327f72055e6e43d415402f0c7e050f65b25ea7c67a0a51",
             "Predictive-DAN on spec A, the trainer's default budget (40,000 episodes)"),
    ZooEntry("A-infomax", "A", "infomax", 40_000, 0, 1,
             "508db0c1df67084163f5cc47f9f3024a50350af4196a3a687da406b7d9331473",
             "InfoMax-DAN on spec A, the trainer's default budget (40,000 episodes)"),
    # Table 3's long grid (issue 34), one agent per world and agent: of the world's cells of
    # that agent (both rewards, both Q rules, seeds 0-2), the run whose best validation IoU
    # was highest; shipped is its best.pt, which Table 3 tested (docs/zoo.md).
    *(_table3_entry(world, agent, seed, rule, digest) for world, agent, seed, rule, digest in (
        ("stationary", "convlstm", 0, "all",
         "397aee0154f8e4690002264c2864d3bdeb71871e7869719e4f80958e71f65b78"),
        ("stationary", "predictive", 0, "taken",
         "0fb7ab9b71c79f2260cdca4a282d14fd5ef8dcd0b77102460d3a1946aa2702a5"),
        ("stationary", "infomax", 2, "all",
         "f9e347c1614c227a497e8cb1f2c6f48ffd2fbdce9d1545ca63b8614d6b9c9643"),
        ("nonstationary", "convlstm", 0, "taken",
         "db6a2b612b293b8f9cd81b34c276c774d50cf3526c3c37fe40e6832ad67420af"),
        ("nonstationary", "predictive", 0, "all",
         "6f3778d4fa538e8041d1291ed89598e8221545f1abfb5207f071c1f33af2321c"),
        ("nonstationary", "infomax", 0, "all",
         "1d9487a4c115f93e071d5eefb9b3609d60a0c5e903bfdda2f4c84c3aacf17b2f"),
        ("multiclass", "convlstm", 1, "taken",
         "efb44494ef66222c0249ae7e0205dc0863fa5277af165368c681518ec3fdab71"),
        ("multiclass", "predictive", 0, "taken",
         "08339e49f5839611ec0e824dcbdd7ca0808191f089206d611c71fd3eacf03c99"),
        ("multiclass", "infomax", 1, "all",
         "32e3afc05f36a7f8281c931140ad22d89d90dd7d9a973abde143d2b038b058b1"),
    )),
)


def entry(name: str) -> ZooEntry:
    """The zoo entry ``name`` (with or without the ``zoo:`` prefix)."""
    if not isinstance(name, str):
        raise RfdanError(f"--controller: a zoo agent is named by a string such as "
                         f"'{PREFIX}A-predictive', got {brief(name)}")
    bare = name[len(PREFIX):] if name.startswith(PREFIX) else name
    for e in ENTRIES:
        if e.name == bare:
            return e
    known = ", ".join(PREFIX + e.name for e in ENTRIES) or "none shipped"
    raise RfdanError(f"--controller: no agent {name!r} in rfdan's zoo (shipped: {known})")


def zoo_path(name: str) -> Path:
    """The shipped ``model.pt`` of ``zoo:NAME``; a missing file is one clear error."""
    e = entry(name)
    if not e.path.is_file():
        raise RfdanError(f"{e.path}: the zoo's file for {PREFIX}{e.name} is missing from this "
                         f"installation (recreate it with: {e.command()})")
    return e.path


def weights_digest(path: str | Path) -> str:
    """SHA-256 over a ``model.pt``'s weights (names, shapes, dtypes and bytes, in name
    order): equal for two runs that learned the same weights, whatever else the files
    hold (torch.save's archives differ between saves)."""
    from rfdan.dan.checkpoint import read_checkpoint
    state = read_checkpoint(path, "model")["state_dict"]
    h = hashlib.sha256()
    for key in sorted(state):
        tensor = state[key].contiguous()
        h.update(f"{key}:{tuple(tensor.shape)}:{tensor.dtype}\n".encode())
        h.update(tensor.numpy().tobytes())
    return h.hexdigest()


def measure_scores(name: str) -> dict[str, dict[str, float]]:
    """``zoo:NAME``'s scores as ``rfdan eval --controller zoo:NAME --spec S`` measures them,
    for each spec it is scored on: cumulative IoU, its standard error, late block IoU."""
    from rfdan.control.evaluate import evaluate
    from rfdan.dan.agent import load_agent
    from rfdan.world.sources import load_source
    scores = {}
    for spec in entry(name).scored:
        result = evaluate(load_agent(zoo_path(name)), load_source(spec),
                          episodes=SCORE_EPISODES, seed=SCORE_SEED)
        scores[spec] = {"cumulative_iou": round(result.cumulative_iou, 6),
                        "cumulative_iou_sem": round(result.cumulative_iou_sem, 6),
                        "block_iou_late": round(result.block_iou_late, 6)}
    return scores


def cpu_capability() -> str:
    """The SIMD kernels torch runs on this CPU (``AVX512``, ``AVX2``, ...): scores measured
    under one are equal to the digit only under the same (``scores.json`` records it)."""
    import torch
    return str(torch.backends.cpu.get_cpu_capability())


def stored_scores() -> dict[str, Any]:
    """``rfdan/zoo/scores.json``: ``{"episodes", "seed", "agents": {NAME: {SPEC: {...}}}}``
    ({} when the file is missing)."""
    try:
        return json.loads(SCORES_PATH.read_text())
    except FileNotFoundError:
        return {}
    except ValueError:
        raise RfdanError(f"{SCORES_PATH}: not valid JSON; rewrite it with "
                         "python docs/make_zoo.py") from None


def listing() -> list[dict[str, Any]]:
    """What ``rfdan zoo`` prints: one row per entry, with its stored scores ({} if none)."""
    agents = stored_scores().get("agents", {})
    return [{"name": PREFIX + e.name, "about": e.about, "command": e.command(),
             "present": e.path.is_file(), "weights": e.weights,
             "scores": agents.get(e.name, {})} for e in ENTRIES]
