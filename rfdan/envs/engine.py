"""The task's engine: ``n`` episodes of act, observe, report and score in lockstep.

Paper section 3.1 (the POMDP: the agent acts, observes, reports) and section 3.2.2 (the
``in_iou`` and ``db_iou`` rewards), for a batch of episodes as numpy arrays. Both Gymnasium
environments (``rfdan/envs/spectrum_monitor.py``: one episode, and the batched vector env)
are this engine with an API around it; ``rfdan/envs/spectrum_monitor.py``'s docstring
describes the spaces, the rewards and the episode in Gymnasium's template.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from rfdan.errors import RfdanError, brief
from rfdan.world import metrics
from rfdan.world.multiclass import score_table
from rfdan.world.observation import StepEncoder, channels
from rfdan.world.sources import Source, cover_of
from rfdan.world.window import window_table

REWARDS = ("in_iou", "db_iou")
REPORTS = ("persistent", "agent")
REPORT_ACTIONS = ("flat", "dict")  # report="agent": one MultiDiscrete, or a Dict


class SpectrumMonitor:
    """The task for ``n`` episodes in lockstep: the engine of both environments.

    Every episode of a spec has the same length, so ``n`` single environments and one
    vector environment both end their episodes together; one engine serves both, and the
    single environment is the engine with ``n = 1``.
    """

    def __init__(self, source: Source, reward: str = "in_iou", block: int = 5,
                 report: str = "persistent", report_action: str = "flat"):
        if reward not in REWARDS:
            raise RfdanError(f"reward: must be one of {', '.join(REWARDS)}, got {brief(reward)}")
        if report not in REPORTS:
            raise RfdanError(f"report: must be one of {', '.join(REPORTS)}, got {brief(report)}")
        if report_action not in REPORT_ACTIONS:
            raise RfdanError(f"report_action: must be one of {', '.join(REPORT_ACTIONS)}, got "
                             f"{brief(report_action)}")
        if not isinstance(block, (int, np.integer)) or isinstance(block, bool) or block < 1:
            raise RfdanError(f"block: must be a whole number of steps, at least 1, got {brief(block)}")
        self.spec = cover_of(source)
        self.state: np.ndarray | None = None  # set by start
        self.reward, self.block, self.report = reward, int(block), report
        self.report_action = report_action
        self.classes = self.spec.n_classes
        self.windows = window_table(self.spec.bands, self.spec.receiver_bands)
        if self.classes:
            self.table = score_table(self.spec)

    @property
    def calls(self) -> int:
        """Steps an episode takes: one more when the agent reports (module docstring)."""
        return self.spec.steps + (self.report == "agent")

    def spaces(self) -> tuple[spaces.Space, spaces.Space]:
        """The single environment's observation and action spaces."""
        bands = self.spec.bands
        observation = spaces.Box(0.0, 1.0, (channels(self.classes), bands), np.float32)
        look = spaces.Discrete(self.spec.n_actions)
        if self.report == "persistent":
            return observation, look
        if self.report_action == "flat":  # [look, report of band 0, ..., of band F-1]
            codes = self.classes + 1 if self.classes else 2
            return observation, spaces.MultiDiscrete([self.spec.n_actions] + [codes] * bands)
        report = (spaces.MultiDiscrete([self.classes + 1] * bands) if self.classes
                  else spaces.MultiBinary(bands))
        return observation, spaces.Dict({"look": look, "report": report})

    def split_actions(self, actions: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` episodes' actions of ``report="agent"`` as looks ``(n,)`` and reports
        ``(n, bands)``: a flat action's first entry and the rest, or a Dict's two keys
        (their values are checked by :meth:`step`)."""
        bands = self.spec.bands
        if self.report_action == "dict":
            if not isinstance(actions, Mapping) or set(actions) != {"look", "report"}:
                raise RfdanError(f"action: with report='agent' and report_action='dict' an "
                                 f"action is a dict of look and report, got {brief(actions)}")
            looks, reports = np.asarray(actions["look"]), np.asarray(actions["report"])
            if looks.size != n or reports.size != n * bands:
                raise RfdanError(f"action: report must be {bands} integers per episode and "
                                 f"look one, got shapes {looks.shape} and {reports.shape}")
            return looks.reshape(n), reports.reshape(n, bands)
        flat = None if isinstance(actions, Mapping) else np.asarray(actions)
        if flat is None or flat.shape not in ((1 + bands,), (n, 1 + bands)) or \
                (flat.ndim == 1 and n != 1):
            raise RfdanError(f"action: with report='agent' an action is {1 + bands} whole "
                             f"numbers, the look then each band's report (or pass "
                             f"report_action='dict'), got {brief(actions)}")
        flat = flat.reshape(n, 1 + bands)
        return flat[:, 0], flat[:, 1:]

    def start(self, state: np.ndarray, detections: np.ndarray,
              classes: np.ndarray | None = None, reports: np.ndarray | None = None) -> np.ndarray:
        """Begin ``n`` episodes (arrays ``(n, steps, bands)``); returns the blank observations."""
        n = len(state)
        self.state, self.detections = state, detections
        if self.classes and (classes is None or reports is None):
            raise ValueError("a multi-class world's episodes come with classes and reports")
        # Empty where the world is binary: read only under ``if self.classes``.
        self.class_map = classes if classes is not None else np.zeros((0, 0, 0), np.uint8)
        self.class_reports = reports if reports is not None else np.zeros((0, 0, 0), np.uint8)
        self.k = 0  # calls made in these episodes
        self.encoder = StepEncoder(n, self.spec.bands, self.classes)
        self.inter = np.zeros((n, self.spec.steps))
        self.union = np.zeros((n, self.spec.steps))
        self.obs = self.encoder.blank_features()
        return self.obs

    def step(self, looks: np.ndarray, reports: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, bool, dict[str, np.ndarray]]:
        """One call for every episode: ``looks`` ``(n,)`` (and, ``report="agent"``, the
        reports ``(n, bands)`` of the last step seen) -> observations ``(n, 4 [+ C], F)``,
        rewards ``(n,)``, whether the episodes ended, and the info arrays."""
        if self.state is None:
            raise RfdanError("step: no episode has begun; call reset first")
        n, steps, _ = self.state.shape
        if self.k >= self.calls:
            raise RfdanError("step: the episode has ended; call reset")
        given = np.asarray(looks)
        if given.dtype.kind not in "iu":  # 2.5, True, "3", None: not a band
            raise RfdanError(f"action: looks must be whole numbers (a band index), got "
                             f"{brief(looks)} of type {given.dtype}")
        looks = given.astype(np.int64)
        if looks.shape != (n,) or looks.min() < 0 or looks.max() >= self.spec.n_actions:
            raise RfdanError(f"action: looks must be {n} integers in "
                             f"0..{self.spec.n_actions - 1}, got {brief(looks)}")
        info: dict[str, np.ndarray] = {}
        reward = np.zeros(n)
        if self.report == "agent":
            report = self._agent_report(reports)  # checked at every step, the first too
            if self.k > 0:  # score the report of the step seen last
                reward, info = self._score(self.k - 1, report)
            if self.k < steps:
                self._observe(self.k, looks)
        else:
            self._observe(self.k, looks)
            reward, info = self._score(self.k, self._persistent_report())
        self.k += 1
        return self.obs, reward, self.k == self.calls, info

    def _observe(self, t: int, looks: np.ndarray) -> None:
        sampled = self.windows[looks]                                    # (n, F)
        observed = self.detections[:, t] * sampled
        scores = None
        if self.classes:  # the classifier's score vectors where it looked (0 elsewhere)
            scores = self.table[self.class_reports[:, t] * sampled]      # (n, F, C)
        self.obs = self.encoder.features(sampled, observed, scores)

    def _agent_report(self, reports: np.ndarray | None) -> np.ndarray:
        assert self.state is not None  # after start
        n, _, bands = self.state.shape
        codes = np.asarray(reports)
        top = self.classes if self.classes else 1
        if codes.dtype.kind not in "iub":  # 0.7 is not a report: the env does not round
            raise RfdanError(f"action: report must be {bands} integers in 0..{top} per "
                             f"episode, got values of type {codes.dtype}")
        if codes.shape != (n, bands) or codes.min() < 0 or codes.max() > top:
            raise RfdanError(f"action: report must be {bands} integers in 0..{top} per "
                             f"episode, got shape {codes.shape}")
        return codes.astype(np.uint8)

    def _persistent_report(self) -> np.ndarray:
        """The persistent state as codes: 0/1, or the last reported class where on. The
        encoder already keeps each band's last detection and score vector (section 4.1's
        predictor is its ``last`` channels); an argmax needs no normalising."""
        last = self.encoder.last                                         # (n, F)
        if self.classes:
            return metrics.predicted_codes(last, self.encoder.last_scores).astype(np.uint8)
        return (last >= metrics.THRESHOLD).astype(np.uint8)

    def _score(self, t: int, codes: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reward and info for the report ``codes`` (``(n, F)``) of step ``t``."""
        if self.classes:
            truth = self.class_map[:, t]
            inter, union = metrics.code_intersection_union(truth, codes)
        else:
            assert self.state is not None  # after start
            truth = self.state[:, t]
            inter, union = metrics.intersection_union(truth[:, None], codes[:, None])
            inter, union = inter[:, 0], union[:, 0]
        self.inter[:, t], self.union[:, t] = inter, union
        if self.reward == "in_iou":
            reward = metrics.iou_ratio(inter, union)
        else:  # what step t adds to its block: BIoU(t-block..t) - BIoU(t-block..t-1)
            lo = max(0, t - self.block)
            def block(a: int, b: int) -> np.ndarray:  # the IoU of steps a..b-1
                return metrics.iou_ratio(self.inter[:, a:b].sum(1), self.union[:, a:b].sum(1))
            reward = block(lo, t + 1) - (block(lo, t) if t > 0 else 0.0)
        n = len(codes)
        info = {"step": np.full(n, t), "truth": np.array(truth, np.uint8), "report": codes}
        return reward, info
