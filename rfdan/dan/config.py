"""Training configs: the settings of a DAN training run, in YAML, refusing unknown keys.

Paper section 3.2 and section 4.2 give some settings (dueling Q: yes; double DQN: no; WBCE
weight 0.1; information-gain weight 10); the rest are rfdan's documented defaults, chosen
for learning per CPU minute (``docs/dan.md``). A run saves its resolved config beside its
checkpoint. Shipped presets live in ``configs/`` (one per agent); each names only what
differs from the defaults below.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from rfdan.dan.agents import AGENT_TABLE, agent_of
from rfdan.dan.agents import AGENTS as AGENTS  # re-exported: the CLI's --agent choices
from rfdan.dan.curriculum import Curriculum
from rfdan.errors import ConfigError, brief
from rfdan.shipped import CONFIG_DIR, parse_yaml, parse_yaml_value, shipped_names

REWARDS = ("db_iou", "in_iou")
DEVICES = ("auto", "cpu", "cuda")
PRECISIONS = ("float32", "bf16")  # bf16: autocast in the gradient step (rfdan/dan/learner.py)
SUPERVISION = ("full", "looked")
Q_TARGETS = ("all", "taken")  # rfdan/dan/counterfactual.py, rfdan/dan/dqn.py
INFOGAIN_BANDS = ("all", "unseen")  # the paper's gain over every band; rfdan's, unseen ones
ENGINES = ("sequence", "step")  # as rfdan/dan/networks.py's unroll takes them (no torch here)


@dataclass(frozen=True)
class NetSize:
    """The network settings a training config chooses: its size and its inputs. The rest of
    the network's ``NetConfig`` comes from the agent (body and heads, ``agents.py``) and the
    spec (bands, receiver, classes); ``learner.net_config_for`` joins the three."""
    channels: int = 24
    layers: int = 2
    kernel_size: int = 3
    on_off_ages: bool = False        # two more input channels: steps since each band was
                                     # last seen on and last seen off (rfdan/world/observation.py)


NET_KEYS = tuple(f.name for f in fields(NetSize))  # written flat before 2026-12-24: still read


@dataclass(frozen=True)
class TrainConfig:
    agent: str = "convlstm"          # which DAN (see AGENTS)
    reward: str = "in_iou"           # Q's IoU reward: in_iou or db_iou
    q_targets: str = "taken"         # taken: the paper's one-step DQN; all: every action's
                                     # counterfactual target (rfdan's; default until
                                     # 2026-12-18, docs/dan.md "Which Q rule")
    counterfactual_stride: int = 4   # all-action targets at every n-th step only (saves CPU)
    counterfactual_actions: int = 0  # 0: every action; N: N random actions per such step
    engine: str = "sequence"         # sequence: whole sequences batched (rfdan/dan/networks.py);
                                     # step: one network step at a time, the reference twin
    episodes: int = 40_000           # training episodes of the default budget
    long_episodes: int = 180_000     # ... of --budget long
    batch_episodes: int = 64         # episodes collected per iteration, side by side
    learn_batch: int = 32            # episodes per gradient step (replayed whole)
    updates_per_iteration: int = 1
    replay_episodes: int = 4096      # replay capacity, whole episodes
    lr: float = 0.005                # Adam; 0.005 learned more than 0.002 (docs/dan.md)
    gamma: float = 0.9
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    epsilon_decay_episodes: int = 6000  # episodes over which epsilon decays linearly
    target_update: int = 20          # gradient steps between target-network copies
    grad_clip: float = 10.0
    empty_weight: float = 0.3        # WBCE weight of no-signal positions (paper: 0.1)
    infogain_weight: float = 10.0    # Predictive-DAN's auxiliary reward weight (paper: 10)
    infogain_bands: str = "all"      # all: the paper's gain, the mean over every band; unseen:
                                     # rfdan's, only bands unseen for AGE_CAP steps (rewards.py)
    soft_reward: bool = True         # IoU reward from probabilities instead of thresholded
    block: int = 5                   # db_iou block length
    net: NetSize = NetSize()         # in a file: net: {channels: 24, ...} (or, as before, flat)
    eval_every: int = 10             # evaluation and checkpoint every this many
                                     # iterations' episodes (eval_every * batch_episodes)
    eval_episodes: int = 100
    threads: int = 1                 # torch threads: 1, so a busy machine does not collapse
    device: str = "auto"             # where torch computes: auto (CUDA when present), cpu, cuda
    precision: str = "float32"       # bf16: the gradient step's forward and backward under
                                     # bfloat16 autocast, float32 weights and losses (rfdan's)
    seed: int = 0
    stream: int = 0                  # generator stream: 0 from scratch, parent's + 1 fine-tuning
    parent: str = ""                 # model.pt to start from (fine-tuning); "" = from scratch
    relabel_looks: float = 0.0       # fraction of each learning batch's episodes replayed
                                     # with random looks instead of the taken ones
    supervision: str = "full"        # full: M and Q see the whole state; looked: only the
                                     # bands looked at (field fine-tuning, Table 4 row 6)
    expert_looks: float = 0.0        # share of each collected batch looked at by the expert
                                     # (a behaviour policy; rfdan/dan/learner.py), not the agent
    m_warmup_episodes: int = 0       # first episodes: the expert looks and only M (and P)
                                     # learn, before Q does (a curriculum; rfdan/dan/learner.py)
    m_warmup_batch: int = 0          # episodes per warm-up step (0: learn_batch)
    q_warmup_episodes: int = 0       # then: the expert still looks and the whole DAN
                                     # learns, before Q's own looks (rfdan/dan/learner.py)
    demo_margin: float = 0.0         # M warm-up: Q also learns to rank the expert's look
                                     # first by this margin (DQfD's loss; rfdan/dan/dqn.py)

    def __post_init__(self) -> None:
        if isinstance(self.net, dict):  # TrainConfig(**config.to_dict()), a saved config
            object.__setattr__(self, "net", NetSize(**self.net))

    @classmethod
    def from_saved(cls, data: dict[str, Any]) -> TrainConfig:
        """A config a run saved (checked when it was made): its network keys nested, as
        since 2026-12-24, or flat, as before."""
        flat = {k: data[k] for k in NET_KEYS if k in data}
        rest = {k: v for k, v in data.items() if k not in NET_KEYS}
        net = rest.pop("net", None) or {}
        net = dataclasses.asdict(net) if isinstance(net, NetSize) else net
        return cls(**rest, net=NetSize(**{**net, **flat}))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes``; the network's keys may be named flat (``channels=8``)."""
        data = self.to_dict()
        net = {**data["net"], **(changes.pop("net", None) or {}),
               **{k: changes.pop(k) for k in NET_KEYS if k in changes}}
        return config_from_dict({**data, **changes, "net": net}, "<overrides>")

    def gradient_steps(self) -> int:
        """Gradient steps a run of this config takes from scratch: one iteration per
        batch it collects (``rfdan/dan/curriculum.py`` draws them), ``updates_per_iteration``
        steps each."""
        return Curriculum.of(self).iterations(self.episodes) * self.updates_per_iteration


def _checked_values(data: dict[str, Any], defaults: Any, source: str,
                    prefix: str = "") -> dict[str, Any]:
    """Each value of ``data`` checked against the type of ``defaults``' field of its name."""
    types = [f.name for f in fields(defaults)]
    values = {}
    for key, value in data.items():
        if key not in types:
            allowed = ", ".join(types + ([] if prefix else list(NET_KEYS)))
            raise ConfigError(f"{source}: {prefix}{key}: unknown key (allowed: {allowed})")
        kind = type(getattr(defaults, key))
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ConfigError(f"{source}: {prefix}{key}: must be {kind.__name__}, got "
                              f"{brief(value)}")
        if kind is float and not math.isfinite(value):
            raise ConfigError(f"{source}: {prefix}{key}: must be a finite number, got {value}")
        values[key] = value
    return values


def _net_of(data: dict[str, Any], source: str) -> dict[str, Any]:
    """The ``net`` block, with the network keys a config wrote flat (as every config did
    before 2026-12-24) moved into it; a key written both ways is ambiguous."""
    net = data.get("net", {})
    if isinstance(net, NetSize):
        net = dataclasses.asdict(net)
    if not isinstance(net, dict):
        raise ConfigError(f"{source}: net: must be a mapping of the network's keys "
                          f"({', '.join(NET_KEYS)}), got {brief(net)}")
    flat = {k: data[k] for k in NET_KEYS if k in data}
    both = sorted(set(flat) & set(net))
    if both:
        raise ConfigError(f"{source}: {both[0]}: written twice, as net.{both[0]} and as the "
                          f"flat {both[0]} of older configs; keep one")
    return {**net, **flat}


def config_from_dict(data: Any, source: str) -> TrainConfig:
    """Validate a config mapping: unknown keys, wrong types and bad values are refused. The
    network's keys are read from ``net:`` or, as older configs wrote them, flat."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a config must be a mapping of keys to values")
    net = NetSize(**_checked_values(_net_of(data, source), NetSize(), source, "net."))
    rest = {k: v for k, v in data.items() if k != "net" and k not in NET_KEYS}
    values = _checked_values(rest, TrainConfig(), source)
    config = TrainConfig(**values, net=net)
    checks = [
        ("agent", config.agent in AGENT_TABLE, f"must be one of {', '.join(AGENT_TABLE)}"),
        ("reward", config.reward in REWARDS, f"must be one of {', '.join(REWARDS)}"),
        ("q_targets", config.q_targets in Q_TARGETS, f"must be one of {', '.join(Q_TARGETS)}"),
        ("engine", config.engine in ENGINES, f"must be one of {', '.join(ENGINES)}"),
        ("supervision", config.supervision in SUPERVISION, f"must be one of {', '.join(SUPERVISION)}"),
        ("supervision", config.supervision == "full" or (
            config.q_targets == "taken" and not (config.agent in AGENT_TABLE
                                                 and agent_of(config.agent).supervised)),
         "looked needs q_targets: taken and an RL agent (the all-action targets and "
         "InfoMax need the state in bands not looked at)"),
        ("relabel_looks", 0 <= config.relabel_looks <= 1, "must be in [0, 1]"),
        ("relabel_looks", config.relabel_looks == 0 or config.supervision == "full",
         "needs supervision: full (a field record holds detections only where it looked)"),
        ("expert_looks", 0 <= config.expert_looks < 1, "must be in [0, 1)"),
        ("m_warmup_episodes", config.m_warmup_episodes >= 0, "must be at least 0"),
        ("m_warmup_episodes", config.m_warmup_episodes == 0 or config.supervision == "full",
         "needs supervision: full (M learns from the whole state)"),
        ("q_warmup_episodes", config.q_warmup_episodes >= 0, "must be at least 0"),
        ("q_warmup_episodes", config.q_warmup_episodes == 0 or config.supervision == "full",
         "needs supervision: full (Q's targets need the whole state)"),
        ("demo_margin", config.demo_margin >= 0, "must be at least 0"),
        ("demo_margin", config.demo_margin == 0 or config.m_warmup_episodes > 0,
         "needs m_warmup_episodes (Q imitates the expert's looks of the M warm-up)"),
        ("m_warmup_batch", 0 <= config.m_warmup_batch <= config.replay_episodes,
         "must be in [0, replay_episodes]"),
        ("device", config.device in DEVICES, f"must be one of {', '.join(DEVICES)}"),
        ("precision", config.precision in PRECISIONS, f"must be one of {', '.join(PRECISIONS)}"),
        ("gamma", 0 <= config.gamma < 1, "must be in [0, 1)"),
        ("epsilon_start", 0 <= config.epsilon_start <= 1, "must be in [0, 1]"),
        ("epsilon_end", 0 <= config.epsilon_end <= config.epsilon_start,
         "must be in [0, epsilon_start]"),
        ("grad_clip", config.grad_clip > 0, "must be above 0 (the largest gradient norm a "
         "step takes; 0 would learn nothing)"),
        ("empty_weight", config.empty_weight >= 0, "must be at least 0"),
        ("infogain_weight", config.infogain_weight >= 0, "must be at least 0"),
        ("infogain_bands", config.infogain_bands in INFOGAIN_BANDS,
         f"must be one of {', '.join(INFOGAIN_BANDS)}"),
        ("lr", 0 < config.lr <= 1, "must be in (0, 1]"),
        ("net.kernel_size", net.kernel_size >= 1 and net.kernel_size % 2 == 1,
         "must be odd and at least 1"),
        ("learn_batch", config.learn_batch <= config.replay_episodes,
         "must not exceed replay_episodes"),
        ("counterfactual_actions", config.counterfactual_actions >= 0, "must be at least 0"),
        ("seed", 0 <= config.seed < 2**63, "must be in 0..2**63-1"),
        ("stream", 0 <= config.stream < 2**63, "must be in 0..2**63-1"),
    ]
    for key in ("episodes", "long_episodes", "batch_episodes", "learn_batch",
                "updates_per_iteration", "replay_episodes", "counterfactual_stride",
                "epsilon_decay_episodes", "target_update", "block",
                "eval_every", "eval_episodes", "threads"):
        checks.append((key, getattr(config, key) >= 1, "must be at least 1"))
    for key in ("channels", "layers"):
        checks.append((f"net.{key}", getattr(net, key) >= 1, "must be at least 1"))
    for key, ok, problem in checks:
        if not ok:
            value = getattr(net, key[4:]) if key.startswith("net.") else getattr(config, key)
            raise ConfigError(f"{source}: {key}: {problem}, got {brief(value)}")
    return config


def load_config(ref: str | Path | None = None, agent: str | None = None) -> TrainConfig:
    """A config file (path or shipped name); by default the shipped preset of ``agent``."""
    if ref is None:
        ref = agent or "convlstm"
    path = Path(ref)
    if not path.is_file():
        shipped = CONFIG_DIR / f"{path.stem}.yaml"
        if path.parent != Path(".") or not shipped.is_file():
            names = ", ".join(shipped_names(CONFIG_DIR))
            raise ConfigError(f"{ref}: no such config file, and no shipped config of that "
                              f"name (shipped: {names})")
        path = shipped
    data = parse_yaml(path, ConfigError)
    if data is None:  # an empty file is a mistake, not "every default" (write {} for that)
        raise ConfigError(f"{path}: the file is empty (a config of every default is {{}})")
    return config_from_dict(data, str(path))


def parse_settings(settings: tuple[str, ...] | list[str],
                   option: str = "--set") -> dict[str, Any]:
    """``KEY=VALUE`` settings (``lr=0.002``, ``net.channels=8``) as a config's changes:
    each VALUE read as YAML reads a value (``0.002`` a float, ``true`` a bool, ``taken`` a
    string), so it is checked exactly as the same key in a file (:func:`config_from_dict`).
    A key set twice is ambiguous, and refused."""
    import yaml
    changes: dict[str, Any] = {}
    for setting in settings:
        key, equals, text = setting.partition("=")
        key = key.strip()
        if not equals or not key:
            raise ConfigError(f"{option}: {setting!r}: must be KEY=VALUE (for example lr=0.002 "
                              "or net.channels=8)")
        try:
            value = parse_yaml_value(text) if text.strip() else None
        except yaml.YAMLError:
            raise ConfigError(f"{option}: {key}: {text!r} is not a value") from None
        if value is None or isinstance(value, (dict, list)):
            raise ConfigError(f"{option}: {key}: needs one value (a number, true/false or a "
                              f"name), got {text!r}")
        name = key[4:] if key.startswith("net.") else key
        if key.startswith("net.") and name not in NET_KEYS:
            raise ConfigError(f"{option}: {key}: unknown key (net's keys: {', '.join(NET_KEYS)})")
        if key in changes or (name in NET_KEYS and name in changes):
            raise ConfigError(f"{option}: {key}: set twice; keep one")
        changes[name] = value
    return changes


def apply_settings(config: TrainConfig, changes: dict[str, Any],
                  option: str = "--set") -> TrainConfig:
    """``config`` with ``changes`` (:func:`parse_settings`'s), checked as a config file is;
    a refusal names ``option`` where a file's would name the file."""
    try:
        return config.replace(**changes)
    except ConfigError as exc:  # "<overrides>: lr: ..." -> "--set: lr: ..."
        raise ConfigError(str(exc).replace("<overrides>", option, 1)) from None


def resolve_train_config(ref: str | Path | None, agent: str | None, reward: str | None,
                         budget: str = "default", episodes: int | None = None,
                         seed: int | None = None, threads: int | None = None,
                         device: str | None = None, *, q_targets: str | None = None,
                         engine: str | None = None,
                         settings: tuple[str, ...] | list[str] = ()) -> TrainConfig:
    """A config with the CLI's overrides applied (``None`` leaves a setting alone):
    ``settings`` (``--set KEY=VALUE``) first, then the named options; a key given both
    ways is ambiguous, and refused."""
    config = load_config(ref, agent)
    overrides = parse_settings(settings)
    named = {"agent": agent, "reward": reward, "episodes": episodes, "seed": seed,
             "threads": threads, "device": device, "q_targets": q_targets, "engine": engine}
    both = [key for key, value in named.items() if value is not None and key in overrides]
    if both:
        raise ConfigError(f"--set: {both[0]}: also given as --{both[0].replace('_', '-')}; "
                          "keep one")
    if overrides:
        config = apply_settings(config, overrides)
    changes: dict[str, Any] = {}
    if agent is not None:
        changes["agent"] = agent
    if reward is not None:
        changes["reward"] = reward
    if budget == "long" and "episodes" not in overrides:
        changes["episodes"] = config.long_episodes
    if episodes is not None:
        if episodes < 1:
            raise ConfigError(f"--episodes: must be at least 1, got {episodes}")
        changes["episodes"] = episodes
    if seed is not None:
        if seed < 0:
            raise ConfigError(f"--seed: must be at least 0, got {seed}")
        changes["seed"] = seed
    if threads is not None:
        changes["threads"] = threads
    if device is not None:
        changes["device"] = device
    for key, value in (("q_targets", q_targets), ("engine", engine)):
        if value is not None:
            changes[key] = value
    return config.replace(**changes) if changes else config
