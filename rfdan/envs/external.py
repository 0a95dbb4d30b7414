"""Policies from outside rfdan as controllers: any callable from observations to looks,
or a stable-baselines3 model file.

Paper section 3.1 (the act-observe-report loop) seen from the other side of
``rfdan/envs/spectrum_monitor.py``: an agent trained on the Gymnasium environment is scored by
``rfdan eval`` and the tables beside scan, expert and the DANs. The controller builds the
observation the environment gives (``rfdan/world/observation.py``'s per-band input, ``(n, 4 [+ C],
F)`` for ``n`` episodes at once), asks the policy where to look, and reports the
persistent state, as the environment does by default. So an agent scores here what it
scored in the environment with ``report="persistent"``.

``--controller`` takes ``MODEL.zip`` (a stable-baselines3 or sb3-contrib model; extra
``[sb3]``) or ``MODULE:NAME`` (a callable, imported), for example
``rfdan.envs.external:stalest_window``. A model is asked through SB3's
``predict(obs, state, episode_start)`` (:class:`PredictPolicy`), so a recurrent policy
(sb3-contrib's ``RecurrentPPO``) carries its state through each episode, as it did in training.

A model trained on ``VecNormalize``'d observations is asked on observations normalised by the
statistics saved with it (:func:`find_vecnormalize`): a file given by ``--vecnormalize``, else
``vecnormalize.pkl`` beside the model or in rl-zoo3's layout (``RUN/ENV.zip`` with
``RUN/ENV/vecnormalize.pkl``). A model rl-zoo3 trained with ``normalize`` (its
``config.yml`` says so) and no statistics found is refused in one line, never scored on raw
observations.
"""
from __future__ import annotations

import importlib
import json
import pickle
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rfdan.control.controllers import Controller, PersistentState
from rfdan.errors import RfdanError, brief
from rfdan.world.observation import StepEncoder, channels
from rfdan.world.spec import Geometry

Policy = Callable[[np.ndarray], np.ndarray]  # observations (n, 4 [+ C], F) -> looks (n,),
#                                               or flat actions (n, 1 + F): look, then report


class PolicyController(Controller):
    """Looks where ``policy`` says, from the environment's observations. ``policy`` is
    called with every episode's observation at once and returns either looks ``(n,)`` (the
    controller then reports the persistent state, as the environment's default report) or
    flat actions ``(n, 1 + F)`` of ``report="agent"``: the look, then its report of the step
    just seen, which the controller reports, so an agent is scored on its own report.

    A looking policy is called once per step; a reporting one once more per episode, as the
    environment calls it: at the blank step (its report ignored) and after each step (the
    next look and that step's report; after the last step only the report is used)."""

    def __init__(self, policy: Policy, name: str = "policy",
                 observation_shape: tuple[int, ...] | None = None):
        self.policy, self.name = policy, name
        self.observation_shape = observation_shape  # what the policy was trained on, if known

    def reset(self, geometry: Geometry, n: int, rng: np.random.Generator) -> None:
        super().reset(geometry, n, rng)
        if hasattr(self.policy, "reset"):  # a stateful policy begins new episodes
            self.policy.reset()
        shape = (channels(geometry.n_classes), geometry.bands)
        if self.observation_shape is not None and tuple(self.observation_shape) != shape:
            raise RfdanError(f"--controller: {self.name} was trained on observations of shape "
                             f"{tuple(self.observation_shape)}, this spec gives {shape}")
        self.encoder = StepEncoder(n, geometry.bands, geometry.n_classes)
        self.persistent = PersistentState(n, geometry.bands, geometry.n_classes)
        self.obs = self.encoder.blank_features()  # (n, 4 [+ C], F)
        self.scores: np.ndarray | None = None
        self.reports: bool | None = None          # known at the first call
        self.next_looks: np.ndarray | None = None  # a reporting policy's look for the next step
        self.codes: np.ndarray | None = None      # its last report, class codes (n, F)

    def _ask(self) -> np.ndarray:
        """The policy's actions for the current observations, checked: looks (n,) or flat
        actions (n, 1 + F) of whole numbers in their ranges."""
        try:
            actions = np.atleast_1d(np.asarray(self.policy(self.obs)))  # a scalar: one look
        except Exception as exc:  # the user's code, not rfdan's: say where, in one line
            raise RfdanError(f"--controller: {self.name} raised {user_error(exc)}") from None
        g, n = self.geometry, self.n
        flat = actions.ndim == 2 and actions.shape == (n, 1 + g.bands)
        if self.reports is None:
            self.reports = flat
        top = g.n_classes if g.n_classes else 1
        looks = actions[:, 0] if flat else actions.reshape(-1)
        if flat != self.reports or looks.shape != (n,) or \
                not np.issubdtype(actions.dtype, np.integer) or looks.min() < 0 or \
                looks.max() >= g.n_actions or (flat and (actions[:, 1:].min() < 0 or
                                                         actions[:, 1:].max() > top)):
            raise RfdanError(f"--controller: {self.name} must return {n} integer looks in "
                             f"0..{g.n_actions - 1}, or {n} flat actions of {1 + g.bands} "
                             f"(a look, then each band's report in 0..{top}), got "
                             f"{brief(actions[:8])}")
        return actions.astype(np.int64)

    def act(self, t: int) -> np.ndarray:
        if self.next_looks is not None:  # a reporting policy chose it with its last report
            return self.next_looks
        actions = self._ask()            # the first step, or every step of a looking policy
        if self.reports:                 # the blank step's report is not scored (the env's rule)
            return actions[:, 0]
        return actions

    def observe_reports(self, t: int, sampled: np.ndarray, scores: np.ndarray) -> None:
        self.scores = scores
        self.persistent.update_scores(sampled, scores)

    def observe(self, t: int, actions: np.ndarray, sampled: np.ndarray,
                observed: np.ndarray) -> np.ndarray:
        self.obs = self.encoder.features(sampled, observed, self.scores)
        persistent = self.persistent.update(sampled, observed)
        if not self.reports:
            return persistent
        answer = self._ask()             # the next look, and the report of step t
        self.next_looks, self.codes = answer[:, 0], answer[:, 1:]
        return (self.codes > 0).astype(np.float32)

    def class_probabilities(self) -> np.ndarray | None:
        if not self.geometry.n_classes:
            return None
        if not self.reports or self.codes is None:
            return self.persistent.class_probabilities()
        # The reported class, certain (where the report says "none" the class is unused).
        classes = self.geometry.n_classes
        return np.eye(classes, dtype=np.float32)[np.maximum(self.codes - 1, 0)]  # (n, F, C)


class PredictPolicy:
    """An object with SB3's ``predict(obs, state, episode_start, deterministic)`` (an SB3 or
    sb3-contrib model, ``rfdan.zoo.load_policy``'s agents) as a policy: the state it returns
    is passed back at the next step, and ``episode_start`` is true at each episode's
    first step only, as SB3's ``evaluate_policy`` does. Stateless models ignore both."""

    def __init__(self, model: Any):
        self.model = model
        self.reset()

    def reset(self) -> None:
        self.state: Any = None
        self.episode_start: np.ndarray | None = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.episode_start is None or len(self.episode_start) != len(obs):
            self.episode_start = np.ones(len(obs), bool)
        looks, self.state = self.model.predict(obs, state=self.state,
                                               episode_start=self.episode_start,
                                               deterministic=True)
        self.episode_start = np.zeros(len(obs), bool)
        return looks


def stalest_window(obs: np.ndarray) -> np.ndarray:
    """A hand-written policy on the environment's observations, as an example: look at the
    window whose bands have gone longest unseen (ties: the lowest). ``(n, C, F) -> (n,)``.
    The window's width is what the last look covered; at the blank step every look is
    equally stale, so it looks at 0."""
    k = int((obs[0, 0] > 0).sum())                               # receiver bands
    if k == 0:
        return np.zeros(len(obs), np.int64)
    age = obs[:, 3].astype(np.float64)                           # (n, F)
    cum = np.concatenate([np.zeros((len(age), 1)), np.cumsum(age, axis=1)], axis=1)
    return (cum[:, k:] - cum[:, :-k]).argmax(axis=1)             # (n,) over the n_actions windows


def user_error(exc: BaseException) -> str:
    """``ValueError: boom (at mypolicy.py:12)``: an exception raised in a user's module,
    with the last line of it that ran (the user's file, not rfdan's)."""
    import traceback
    frames = traceback.extract_tb(exc.__traceback__)
    package = str(Path(__file__).parents[1])
    theirs = [f for f in frames if not f.filename.startswith(package)]
    where = f" (at {Path(theirs[-1].filename).name}:{theirs[-1].lineno})" if theirs else ""
    if isinstance(exc, SyntaxError) and exc.filename:
        where = f" (at {Path(exc.filename).name}:{exc.lineno})"
    return f"{type(exc).__name__}: {brief(str(exc).splitlines()[0] if str(exc) else '', 120)}{where}"


def load_callable(reference: str, option: str = "--controller") -> PolicyController:
    """``MODULE:NAME`` -> a controller around the callable it names."""
    module_name, _, attr = reference.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise RfdanError(f"{option}: {reference}: cannot import {module_name} ({e})") from None
    except Exception as exc:  # the module itself raised while it was imported
        raise RfdanError(f"{option}: {reference}: importing {module_name} raised "
                         f"{user_error(exc)}") from None
    policy = getattr(module, attr, None)
    if not callable(policy):
        raise RfdanError(f"{option}: {reference}: {module_name} has no callable {attr!r}")
    return PolicyController(policy, name=reference)


# sb3-contrib's policy modules that are not named after their algorithm
CONTRIB_POLICIES = {"common.recurrent": "RecurrentPPO", "common.maskable": "MaskablePPO",
                    "qrdqn": "QRDQN", "ars": "ARS", "tqc": "TQC", "crossq": "CrossQ"}


def sb3_algorithm(path: Path) -> tuple[str, str]:
    """The package and algorithm class (``stable_baselines3``/``DQN``, ``sb3_contrib``/
    ``RecurrentPPO``, ...) a model file was saved by. SB3 records the policy's class, not
    the algorithm's: DQN's policies live in ``stable_baselines3.dqn.policies``, but PPO, A2C
    and sb3-contrib's TRPO share ``stable_baselines3.common.policies``, and are told apart by
    the settings saved beside it (only PPO has ``clip_range``, only TRPO ``cg_max_steps``)."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        module = data["policy_class"]["__module__"]              # stable_baselines3.dqn.policies
    except (zipfile.BadZipFile, KeyError, ValueError, TypeError):
        raise RfdanError(f"--controller: {path}: not a stable-baselines3 model file") from None
    parts = module.split(".")
    if len(parts) < 2 or parts[0] not in ("stable_baselines3", "sb3_contrib"):
        raise RfdanError(f"--controller: {path}: not a stable-baselines3 model ({module})")
    if parts[0] == "sb3_contrib":
        name = CONTRIB_POLICIES.get(".".join(parts[1:3]), CONTRIB_POLICIES.get(parts[1]))
        if name is None:
            raise RfdanError(f"--controller: {path}: an sb3-contrib model rfdan does not know "
                             f"({module})")
        return "sb3_contrib", name
    if parts[1] == "common":
        if "cg_max_steps" in data:
            return "sb3_contrib", "TRPO"
        return "stable_baselines3", "PPO" if "clip_range" in data else "A2C"
    return "stable_baselines3", parts[1].upper()


class NormalizedPolicy:
    """A policy asked on observations normalised as in training (SB3's ``VecNormalize``
    statistics, frozen: evaluation never updates them)."""

    def __init__(self, policy: PredictPolicy, normalize: Any):
        self.policy, self.normalize = policy, normalize

    def reset(self) -> None:
        self.policy.reset()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.policy(self.normalize.normalize_obs(obs))


def _trained_normalised(folder: Path) -> Path | None:
    """rl-zoo3's ``config.yml`` in ``folder`` when it says the run normalised (``normalize``
    true, or a dict / string of VecNormalize's settings); ``None`` otherwise."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    # rl-zoo3 dumps an OrderedDict: a list of [key, value] pairs under a Python tag
    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
                           lambda loader, node: dict(loader.construct_sequence(node.value[0],
                                                                               deep=True)))
    config = folder / "config.yml"
    try:
        data = yaml.load(config.read_text(), Loader=Loader)
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, ValueError, AttributeError,
            IndexError):
        return None
    normalize = data.get("normalize", False) if isinstance(data, dict) else False
    return config if normalize not in (False, None, "False", "false") else None


def find_vecnormalize(model: Path, given: Path | None = None) -> Path | None:
    """The ``VecNormalize`` statistics of ``model``: ``given`` (``--vecnormalize``), else
    ``vecnormalize.pkl`` beside it, in ``STEM/`` beside it (rl-zoo3's final model), or in the
    one folder beside it that has one (rl-zoo3's ``best_model.zip``). ``None`` when there
    are none, unless rl-zoo3's config says the model was trained normalised: refused."""
    if given is not None:
        if not given.is_file():
            raise RfdanError(f"--vecnormalize: {given}: no such file")
        return given
    folder = model.parent
    for candidate in (folder / "vecnormalize.pkl", folder / model.stem / "vecnormalize.pkl"):
        if candidate.is_file():
            return candidate
    found = sorted(folder.glob("*/vecnormalize.pkl"))
    if len(found) > 1:
        raise RfdanError(f"--controller: {model}: several VecNormalize files beside it "
                         f"({found[0]}, {found[1]}); name one with --vecnormalize")
    if found:
        return found[0]
    for config in [folder / model.stem, *sorted(p.parent for p in folder.glob("*/config.yml"))]:
        said = _trained_normalised(config)
        if said is not None:
            raise RfdanError(f"--controller: {model} was trained on normalised observations "
                             f"({said} says normalize) but no vecnormalize.pkl was found; "
                             "name it with --vecnormalize")
    return None


def load_vecnormalize(path: Path, shape: tuple[int, ...]) -> Any:
    """SB3's ``VecNormalize`` statistics from ``path`` (a pickle, as SB3 saves them: load only
    files you trust, as SB3's own ``VecNormalize.load``), frozen for evaluation."""
    from stable_baselines3.common.vec_env import VecNormalize
    try:
        with open(path, "rb") as file:
            normalize = pickle.load(file)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError,
            ValueError, TypeError) as exc:
        raise RfdanError(f"--vecnormalize: {path}: not a VecNormalize file "
                         f"({type(exc).__name__})") from None
    if not isinstance(normalize, VecNormalize):
        raise RfdanError(f"--vecnormalize: {path}: holds a {type(normalize).__name__}, not "
                         "SB3's VecNormalize")
    stats: Any = normalize.obs_rms  # a RunningMeanStd (a dict of them for Dict spaces)
    saved = tuple(np.shape(getattr(stats, "mean", ())))
    if normalize.norm_obs and saved != tuple(shape):
        raise RfdanError(f"--vecnormalize: {path}: statistics of observations of shape "
                         f"{saved}, the model takes {tuple(shape)}")
    normalize.training, normalize.norm_reward = False, False
    return normalize


def load_sb3(path: str | Path, vecnormalize: str | Path | None = None) -> PolicyController:
    """A stable-baselines3 or sb3-contrib model file as a controller (deterministic
    actions, CPU; a recurrent policy's state carried through each episode; observations
    normalised as in training when VecNormalize statistics are found)."""
    path = Path(path)
    if not path.is_file():
        raise RfdanError(f"--controller: {path}: no such model file")
    package, algorithm = sb3_algorithm(path)
    try:
        library = importlib.import_module(package)
    except ImportError:
        raise RfdanError(f"--controller: {path} is a {package} model; install the extra: "
                         "pip install -c constraints.txt -e '.[sb3]'") from None
    if not hasattr(library, algorithm):
        raise RfdanError(f"--controller: {path}: {package} has no {algorithm}")
    stats = find_vecnormalize(path, None if vecnormalize is None else Path(vecnormalize))
    model = getattr(library, algorithm).load(path, device="cpu")
    shape = model.observation_space.shape
    policy: Policy = PredictPolicy(model)
    if stats is not None:
        policy = NormalizedPolicy(PredictPolicy(model), load_vecnormalize(stats, shape))
    return PolicyController(policy, name=path.name, observation_shape=shape)
