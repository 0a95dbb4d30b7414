"""rfdan's warm-ups: who looks while a DAN learns, and how many episodes each iteration
collects (not the paper's; opt-in, every one off by default).

The paper's loop (section 3.2) has the agent look from the start, epsilon-greedy on Q.
rfdan can open a run with a curriculum, one value of five settings:

- ``m_warmup_episodes``: the first episodes are all looked at by the expert
  (``rfdan/control/expert.py``), ``m_warmup_batch`` of them an iteration (0:
  ``learn_batch``), and only M (and P) learn from them, so that M reads informative looks
  before Q chases M's rewards; with ``demo_margin`` Q learns there too, to rank the
  expert's look first (DQfD's large-margin loss, ``rfdan/dan/dqn.py``);
- ``q_warmup_episodes``: then the expert goes on looking for that many episodes more,
  ``batch_episodes`` an iteration, while the whole DAN learns from them (both Q rules'
  targets are off-policy);
- ``expert_looks``: after the warm-ups, that share of every collected batch is still
  looked at by the expert (a behaviour policy).

Epsilon's schedule starts when the warm-ups end. :meth:`Curriculum.next_batch` is the one
place that says how many episodes an iteration collects: the learner draws its batches by
it, and :meth:`Curriculum.gradient_steps` counts a run's steps by the same rule.
Torch-free.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Any


class Phase(Enum):
    M_WARMUP = "m_warmup"  # the expert looks; M (and P) alone learn
    Q_WARMUP = "q_warmup"  # the expert looks; the whole DAN learns
    AGENT = "agent"        # the paper's loop: the agent looks, epsilon-greedy on Q


@dataclass(frozen=True)
class Curriculum:
    m_warmup_episodes: int = 0
    m_warmup_batch: int = 0      # episodes per M warm-up step (0: learn_batch)
    q_warmup_episodes: int = 0
    expert_looks: float = 0.0    # after the warm-ups: the expert's share of each batch
    demo_margin: float = 0.0     # M warm-up: Q's large-margin loss on the expert's looks
    batch_episodes: int = 64     # the config's, for the batch sizes
    learn_batch: int = 32

    @classmethod
    def of(cls, config: Any) -> Curriculum:
        """The curriculum of a training config (``rfdan/dan/config.py``)."""
        return cls(config.m_warmup_episodes, config.m_warmup_batch, config.q_warmup_episodes,
                   config.expert_looks, config.demo_margin, config.batch_episodes,
                   config.learn_batch)

    @property
    def uses_expert(self) -> bool:
        return self.expert_looks > 0 or self.m_warmup_episodes > 0 or self.q_warmup_episodes > 0

    @property
    def warm_up_end(self) -> int:
        """Episodes before the agent's own looks: the M and then the Q warm-up."""
        return self.m_warmup_episodes + self.q_warmup_episodes

    @property
    def warm_up_batch(self) -> int:
        """Episodes per M warm-up step: ``m_warmup_batch``, or ``learn_batch`` if 0."""
        return self.m_warmup_batch or self.learn_batch

    def phase(self, episodes: int) -> Phase:
        """Who looks after ``episodes`` episodes, and who learns."""
        if episodes < self.m_warmup_episodes:
            return Phase.M_WARMUP
        if episodes < self.warm_up_end:
            return Phase.Q_WARMUP
        return Phase.AGENT

    def next_batch(self, episodes: int, limit: int) -> int:
        """How many episodes the iteration after ``episodes`` collects, at most ``limit``:
        an M warm-up iteration one warm-up step's worth, ending on the warm-up's last
        episode; a Q warm-up one ``batch_episodes``, ending on its last; the others
        ``batch_episodes``."""
        phase = self.phase(episodes)
        if phase is Phase.M_WARMUP:
            return min(limit, self.warm_up_batch, self.m_warmup_episodes - episodes)
        if phase is Phase.Q_WARMUP:
            return min(limit, self.batch_episodes, self.warm_up_end - episodes)
        return min(limit, self.batch_episodes)

    def iterations(self, episodes: int) -> int:
        """Iterations of a run of ``episodes`` episodes from scratch: the batches
        :meth:`next_batch` draws, counted phase by phase (a test holds the count equal to
        drawing them one by one)."""
        count = done = 0
        for end, size in ((self.m_warmup_episodes, self.warm_up_batch),
                          (self.warm_up_end, self.batch_episodes),
                          (episodes, self.batch_episodes)):
            end = min(end, episodes)
            if end > done:
                count += -(-(end - done) // size)  # ceiling division
                done = end
        return count
