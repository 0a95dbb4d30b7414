"""The DAN agents: what each ``agent`` name means, decoded once (paper sections 3.2, 3.2.1, 4.2).

A training config names its agent (``agent: predictive``); this table says what that
choice is made of, so that no other module decodes the string:

- ``network``: the body, ``convlstm`` (ConvLSTM-DAN, section 3.2.1) or one of Table 2's
  original dense DANs (``dense-separate``, ``dense-shared``; ``rfdan/dan/networks.py``);
- ``p_head``: a P head that predicts the state *before* the look (Predictive-DAN and
  InfoMax-DAN, section 3.2.1), besides M's prediction after it;
- ``supervised``: Q's objective. ``False``: Q learns from M's IoU reward by RL (and from
  the information gain with a P head, Predictive-DAN). ``True``: InfoMax-DAN, whose Q
  regresses every action's information gain directly, with no RL (no discount, no Q rule
  to choose; ``rfdan/dan/counterfactual.py``);
- ``display``: the name tables and reports print.

Torch-free (the config reader checks names against it).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Agent:
    name: str         # as a config writes it
    network: str      # rfdan/dan/networks.py's kind: convlstm, dense-separate, dense-shared
    p_head: bool      # P, the prediction before the look (Predictive-, InfoMax-DAN)
    supervised: bool  # Q regresses each action's information gain (InfoMax-DAN), no RL
    display: str


AGENT_TABLE: dict[str, Agent] = {a.name: a for a in (
    Agent("convlstm", "convlstm", p_head=False, supervised=False, display="ConvLSTM-DAN"),
    Agent("predictive", "convlstm", p_head=True, supervised=False, display="Predictive-DAN"),
    Agent("infomax", "convlstm", p_head=True, supervised=True, display="InfoMax-DAN"),
    Agent("dense-separate", "dense-separate", p_head=False, supervised=False,
          display="Separate Dense DAN"),
    Agent("dense-shared", "dense-shared", p_head=False, supervised=False,
          display="Shared Dense DAN"),
)}
AGENTS = tuple(AGENT_TABLE)  # the shipped agents (the CLI's --agent choices)


def agent_of(name: str) -> Agent:
    """The agent a config names (a config's ``agent`` is checked against ``AGENTS``)."""
    return AGENT_TABLE[name]
