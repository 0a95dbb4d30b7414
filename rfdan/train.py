"""The DAN trainer: batched episodes, whole-episode replay, a target network.

Paper section 3.2 (DAN: M supervised on the full state, Q rewarded when M predicts well),
3.2.1 (ConvLSTM-, Predictive- and InfoMax-DAN) and 3.2.2 (rewards). One iteration:

1. draw ``batch_episodes`` episodes; the environment does not depend on the actions, so
   they are rendered up front (``rfdan/sim.py``);
2. run the online network over them side by side, epsilon-greedy on Q, through the same
   harness that evaluates every controller (``rfdan/evaluate.py``);
3. store the episodes (full state, detections, actions) in a replay of whole episodes;
4. for each of ``updates_per_iteration`` gradient steps, replay ``learn_batch`` episodes:
   unroll the network over each whole episode (back-propagation through time), and add
   M's weighted BCE on the full state, Predictive-DAN's P loss, and Q's loss: by default
   a regression on every action's counterfactual target (``q_targets: all``,
   ``rfdan/counterfactual.py``; InfoMax-DAN always), or the paper's one-step TD loss on
   the taken action (``q_targets: taken``: rewards recomputed from the current M, targets
   from the target network). Dueling yes, double DQN no, as the paper says.

Every random draw comes from generators seeded from the config's seed; a checkpoint
holds the full training state, so ``--resume`` continues to the same result.
"""
from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F_
import yaml

from rfdan import metrics, rewards
from rfdan.agent import FORMAT, DANController, EpsilonGreedy, load_network, read_checkpoint, save_model
from rfdan.atomic import atomic_write_bytes, atomic_write_text
from rfdan.config import TrainConfig
from rfdan.dan import NetConfig, build_network, unroll
from rfdan.encoding import episode_inputs
from rfdan.evaluate import evaluate
from rfdan.rollout import rollout
from rfdan.counterfactual import counterfactual_losses
from rfdan.pool import Source, cover_of, sample_source, source_from_dict
from rfdan.errors import RfdanError
from rfdan.spec import Spec

TRAIN_TAG, VALIDATION_TAG = 0x74726169, 0x76616C69  # keep training and eval streams apart
METRIC_FIELDS = ["iteration", "episodes", "epsilon", "loss_m", "loss_q", "loss_p", "loss_c",
                 "train_iou", "eval_cumulative_iou", "eval_block_iou_late"]
TIMING_FIELDS = ["iteration", "episodes", "wall_s", "env_steps_per_s",
                 "eval_cumulative_iou", "eval_block_iou_late"]


def net_config_for(config: TrainConfig, spec: Spec) -> NetConfig:
    kind = config.agent if config.agent.startswith("dense") else "convlstm"
    return NetConfig(kind=kind, bands=spec.bands, receiver_bands=spec.receiver_bands,
                     channels=config.channels, layers=config.layers,
                     kernel_size=config.kernel_size,
                     predictive=config.agent in ("predictive", "infomax"),
                     classes=spec.n_classes)


def dqn_losses(online, target, inputs, truth, actions, config: TrainConfig,
               classes: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """M's WBCE, Q's one-step TD loss (and P's WBCE for Predictive-DAN; the class loss in
    the multi-class world) on whole episodes."""
    out, _ = unroll(online, inputs)                     # m, q, p: (B, T+1, ...)
    m_logits = out.m[:, 1:]                             # (B, T, F): M after observing step t
    losses = {"loss_m": rewards.wbce(m_logits, truth, config.empty_weight)}
    correct = None
    if out.c is not None:
        losses["loss_c"] = rewards.class_loss(out.c[:, 1:], classes)
        correct = rewards.class_correct(out.c[:, 1:].detach(), classes, config.soft_reward)
    prob = torch.sigmoid(m_logits).detach()
    reward = rewards.step_reward(config.reward, truth, prob, config.block, config.soft_reward,
                                 correct)
    if out.p is not None:
        p_logits = out.p[:, :-1]                        # (B, T, F): P of step t, before seeing it
        losses["loss_p"] = rewards.wbce(p_logits, truth, config.empty_weight)
        reward = reward + config.infogain_weight * rewards.information_gain(
            torch.sigmoid(p_logits).detach(), prob)
    q_taken = out.q[:, :-1].gather(2, actions[..., None]).squeeze(2)   # (B, T)
    with torch.no_grad():
        q_next = unroll(target, inputs)[0].q[:, 1:-1].max(dim=2).values  # (B, T-1)
        td_target = reward.clone()
        td_target[:, :-1] += config.gamma * q_next      # the episode ends after step T-1
    losses["loss_q"] = F_.smooth_l1_loss(q_taken, td_target)
    return losses


@dataclass
class Replay:
    """A ring buffer of whole episodes."""

    state: np.ndarray       # (capacity, T, F) uint8
    detections: np.ndarray  # (capacity, T, F) uint8
    actions: np.ndarray     # (capacity, T) int64
    classes: np.ndarray     # (capacity, T, F) uint8 class codes (multi-class; else (0, T, F))
    reports: np.ndarray     # (capacity, T, F) uint8 classifier reports (likewise)
    size: int = 0
    cursor: int = 0

    @classmethod
    def empty(cls, capacity: int, steps: int, bands: int, multiclass: bool = False) -> "Replay":
        shape = (capacity if multiclass else 0, steps, bands)
        return cls(np.zeros((capacity, steps, bands), np.uint8),
                   np.zeros((capacity, steps, bands), np.uint8),
                   np.zeros((capacity, steps), np.int64),
                   np.zeros(shape, np.uint8), np.zeros(shape, np.uint8))

    def add(self, batch, actions: np.ndarray) -> None:
        capacity = len(self.actions)
        index = (self.cursor + np.arange(len(actions))) % capacity
        self.state[index], self.detections[index] = batch.state, batch.detections
        self.actions[index] = actions
        if len(self.classes):
            self.classes[index], self.reports[index] = batch.classes, batch.reports
        self.cursor = int((self.cursor + len(actions)) % capacity)
        self.size = min(capacity, self.size + len(actions))

    KEYS = ("state", "detections", "actions", "classes", "reports")

    def to_dict(self) -> dict[str, Any]:
        return {**{k: torch.from_numpy(getattr(self, k)) for k in self.KEYS},
                "size": self.size, "cursor": self.cursor}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Replay":
        steps, bands = d["state"].shape[1:]
        empty = torch.zeros((0, steps, bands), dtype=torch.uint8)  # checkpoints before classes
        return cls(*(d.get(k, empty).numpy().copy() for k in cls.KEYS), d["size"], d["cursor"])


def _write_csv(path: Path, fieldnames: list[str], rows: list[dict[str, Any]]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fieldnames, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buffer.getvalue())


def _read_csv(path: Path, upto: int) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with path.open() as f:
        return [row for row in csv.DictReader(f) if int(row["iteration"]) <= upto]


class Trainer:
    """One training run in its run directory; see the module docstring."""

    def __init__(self, source: Source, config: TrainConfig, out: Path):
        self.source, self.config, self.out = source, config, Path(out)
        self.spec = spec = cover_of(source)  # the shape: bands, steps, receiver_bands
        torch.manual_seed(config.seed)
        self.net = build_network(net_config_for(config, spec))
        if config.parent:  # fine-tuning: start from the parent run's weights
            parent, _ = load_network(config.parent)
            if parent.config != self.net.config:
                raise RfdanError(f"{config.parent}: the parent model's network "
                                 f"({parent.config.to_dict()}) differs from this run's "
                                 f"({self.net.config.to_dict()})")
            self.net.load_state_dict(parent.state_dict())
        self.target = build_network(self.net.config)
        self.target.load_state_dict(self.net.state_dict())
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr)
        self.env_rng, self.act_rng, self.replay_rng = (
            np.random.default_rng(s) for s in np.random.SeedSequence([TRAIN_TAG, config.seed]).spawn(3))
        self.replay = Replay.empty(config.replay_episodes, spec.steps, spec.bands,
                                   multiclass=spec.n_classes > 0)
        self.score_table = None
        if spec.n_classes:
            from rfdan.multiclass import score_table
            self.score_table = torch.from_numpy(score_table(spec))  # (C + 1, C)
        self.iteration = self.episodes = self.updates = 0
        self.wall_s = 0.0
        self.best = -1.0  # best evaluation cumulative IoU so far (best.pt)
        self.metrics: list[dict[str, Any]] = []
        self.timing: list[dict[str, Any]] = []

    def epsilon(self) -> float:
        c = self.config
        frac = min(1.0, self.episodes / c.epsilon_decay_episodes)
        return c.epsilon_start + frac * (c.epsilon_end - c.epsilon_start)

    def learn(self) -> dict[str, float]:
        c = self.config
        index = self.replay_rng.integers(0, self.replay.size, size=c.learn_batch)
        truth = torch.from_numpy(self.replay.state[index])
        detections = torch.from_numpy(self.replay.detections[index])
        actions = torch.from_numpy(self.replay.actions[index])
        classes = scores = None
        if self.score_table is not None:
            classes = torch.from_numpy(self.replay.classes[index])
            scores = self.score_table[torch.from_numpy(self.replay.reports[index]).long()]
        inputs = episode_inputs(detections, actions, self.spec.receiver_bands, scores)
        self.net.train()
        if c.agent == "infomax" or c.q_targets == "all":
            offset = int(self.replay_rng.integers(0, c.counterfactual_stride))
            losses = counterfactual_losses(self.net, self.target, inputs, truth, detections,
                                           actions, c, self.spec.receiver_bands, offset,
                                           classes, scores, self.replay_rng)
        else:
            losses = dqn_losses(self.net, self.target, inputs, truth, actions, c, classes)
        self.optimizer.zero_grad()
        sum(losses.values()).backward()
        torch.nn.utils.clip_grad_norm_(self.net.parameters(), c.grad_clip)
        self.optimizer.step()
        self.updates += 1
        if self.updates % c.target_update == 0:
            self.target.load_state_dict(self.net.state_dict())
        return {k: float(v.detach()) for k, v in losses.items()}

    def iterate(self) -> dict[str, Any]:
        """Collect one batch of episodes and learn from the replay."""
        c = self.config
        epsilon = self.epsilon()
        batch = sample_source(self.source, c.batch_episodes, self.env_rng)
        self.net.eval()
        result = rollout(EpsilonGreedy(DANController(self.net), epsilon), batch, self.act_rng)
        self.replay.add(batch, result.actions)
        train_iou = float(metrics.instantaneous_iou(batch.state, result.predictions).mean())
        losses: dict[str, list[float]] = {}
        for _ in range(c.updates_per_iteration):
            for k, v in self.learn().items():
                losses.setdefault(k, []).append(v)
        self.iteration += 1
        self.episodes += c.batch_episodes
        row = {"iteration": self.iteration, "episodes": self.episodes, "epsilon": round(epsilon, 6),
               "train_iou": round(train_iou, 6)}
        row.update({k: round(float(np.mean(v)), 6) for k, v in losses.items()})
        return row

    def evaluate(self) -> tuple[float, float]:
        r = evaluate(DANController(self.net), self.source, episodes=self.config.eval_episodes,
                     seed=VALIDATION_TAG + self.config.seed)
        return round(r.cumulative_iou, 6), round(r.block_iou_late, 6)

    def run(self, progress: Callable[[int, dict[str, Any]], None] | None = None) -> dict[str, Any]:
        c = self.config
        torch.set_num_threads(c.threads)
        self.write_run_files()
        while self.episodes < c.episodes:
            start = time.perf_counter()
            row = self.iterate()
            seconds = time.perf_counter() - start
            self.wall_s += seconds
            timing = {"iteration": self.iteration, "episodes": self.episodes,
                      "wall_s": round(self.wall_s, 3),
                      "env_steps_per_s": round(c.batch_episodes * self.spec.steps / seconds)}
            last = self.episodes >= c.episodes
            if self.iteration % c.eval_every == 0 or last:
                row["eval_cumulative_iou"], row["eval_block_iou_late"] = self.evaluate()
                timing["eval_cumulative_iou"] = row["eval_cumulative_iou"]
                timing["eval_block_iou_late"] = row["eval_block_iou_late"]
            self.metrics.append(row)
            self.timing.append(timing)
            if "eval_cumulative_iou" in row:
                self.save(best=row["eval_cumulative_iou"] > self.best)
            if progress is not None:
                progress(c.batch_episodes, {**row, **timing})
        return {"out": str(self.out), "episodes": self.episodes, "wall_s": self.wall_s,
                **{k: self.metrics[-1].get(k) for k in ("eval_cumulative_iou", "eval_block_iou_late")}}

    # Run directory: config.yaml, spec.yaml, metrics.csv, timing.csv, model.pt, best.pt,
    # checkpoint.pt.
    def write_run_files(self) -> None:
        resolved = {"train": self.config.to_dict(), "net": self.net.config.to_dict()}
        atomic_write_text(self.out / "config.yaml", yaml.safe_dump(resolved, sort_keys=False))
        atomic_write_text(self.out / "spec.yaml", self.source.to_yaml())

    def save(self, best: bool = False) -> None:
        """Write the logs, model.pt (latest), best.pt (best evaluation so far), checkpoint.pt."""
        _write_csv(self.out / "metrics.csv", METRIC_FIELDS, self.metrics)
        _write_csv(self.out / "timing.csv", TIMING_FIELDS, self.timing)
        save_model(self.out / "model.pt", self.net, self.config.to_dict(), self.source)
        if best:
            self.best = float(self.metrics[-1]["eval_cumulative_iou"])
            save_model(self.out / "best.pt", self.net, self.config.to_dict(), self.source)
        state = {"format": FORMAT, "train_config": self.config.to_dict(),
                 "spec": self.source.to_dict(), "net_config": self.net.config.to_dict(),
                 "state_dict": self.net.state_dict(), "target": self.target.state_dict(),
                 "optimizer": self.optimizer.state_dict(), "replay": self.replay.to_dict(),
                 "rngs": [json.dumps(g.bit_generator.state) for g in
                          (self.env_rng, self.act_rng, self.replay_rng)],
                 "counters": [self.iteration, self.episodes, self.updates], "wall_s": self.wall_s,
                 "best": self.best}
        buffer = io.BytesIO()
        torch.save(state, buffer)
        atomic_write_bytes(self.out / "checkpoint.pt", buffer.getvalue())

    @classmethod
    def resume(cls, out: Path) -> "Trainer":
        """The trainer of run directory ``out`` as its last checkpoint left it."""
        data = read_checkpoint(out / "checkpoint.pt")
        config = TrainConfig(**data["train_config"])
        config = config.replace(parent="")  # the checkpoint's weights replace the parent's
        trainer = cls(source_from_dict(data["spec"], str(out / "spec.yaml")), config, out)
        trainer.config = TrainConfig(**data["train_config"])
        trainer.net.load_state_dict(data["state_dict"])
        trainer.target.load_state_dict(data["target"])
        trainer.optimizer.load_state_dict(data["optimizer"])
        trainer.replay = Replay.from_dict(data["replay"])
        for g, s in zip((trainer.env_rng, trainer.act_rng, trainer.replay_rng), data["rngs"]):
            g.bit_generator.state = json.loads(s)
        trainer.iteration, trainer.episodes, trainer.updates = data["counters"]
        trainer.wall_s, trainer.best = data["wall_s"], data["best"]
        trainer.metrics = _read_csv(out / "metrics.csv", trainer.iteration)
        trainer.timing = _read_csv(out / "timing.csv", trainer.iteration)
        return trainer


def train(spec: Source, config: TrainConfig, out: str | Path, resume: bool = False,
          progress: Callable[[int, dict[str, Any]], None] | None = None,
          extend_to: int | None = None) -> dict[str, Any]:
    """Train a DAN agent into run directory ``out``.

    ``spec`` may be a spec or a pool (``rfdan/pool.py``); with ``config.parent`` set, the
    run starts from that model's weights (fine-tuning) and its config.yaml names it.
    With ``resume``, continue the run there from its checkpoint, with the config and spec
    it saved (``spec`` and ``config`` are then not used); ``extend_to`` then raises its
    episode budget, so a finished run trains on as if it had been given the larger
    budget from the start (the epsilon schedule is the saved one).
    """
    out = Path(out)
    if resume:
        if not (out / "checkpoint.pt").is_file():
            raise RfdanError(f"--resume: {out} holds no checkpoint.pt to resume from")
        trainer = Trainer.resume(out)
        if extend_to is not None:
            if extend_to < trainer.episodes:
                raise RfdanError(f"--episodes: {out} has already trained {trainer.episodes} "
                                 f"episodes; cannot extend it to {extend_to}")
            trainer.config = trainer.config.replace(episodes=extend_to)
    else:
        if (out / "checkpoint.pt").exists() or (out / "model.pt").exists():
            raise RfdanError(f"--out: {out} already holds a run; pass --resume to continue it "
                             "or choose another --out")
        trainer = Trainer(spec, config, out)
    return trainer.run(progress)
