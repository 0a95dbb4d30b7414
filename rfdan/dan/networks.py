"""The DAN networks: ConvLSTM-DAN (with the Predictive head) and the original dense DANs.

Paper section 3.2 (Figure 2: DAN; Figure 3: ConvLSTM-DAN; "Predictive DAN") and Table 2
(Separate Dense, Shared Dense and Shared ConvLSTM, with their parameter counts).
Every network reads, at each step, what the receiver did and saw, and produces:

- ``m`` (B, F) logits: M, the probability that each band is on at this step;
- ``q`` (B, A): Q, the value of each action for the *next* step (dueling: V + A - mean A);
- ``p`` (B, F) logits or ``None``: P (Predictive-DAN), the state at the next step.

The input at a step is ``(B, 4, F)``, four channels per band (``rfdan/world/observation.py``): what
was sampled and detected at this step, and the last detection and its age at each band
(``on_off_ages``: two more, the ages of the last detection on and of the last look off).
A sequence starts from a blank input (nothing seen yet), whose Q chooses the first action.

- :class:`ConvLSTMDAN`: one shared trunk, a convolution and ConvLSTM layers over the band
  axis. Its parameter count does not depend on the number of bands.
- :class:`SeparateDenseDAN`: separate M-net and Q-net, each dense layers followed by an
  LSTM (the original DAN, as the paper's Table 2 describes it).
- :class:`SharedDenseDAN`: "a single network with shared initial layers and separate
  outputs": shared dense layers and an LSTM, then a hidden dense layer in each of the M,
  Q (and P) heads, so that it has more layers than the separate one ("Both shared models
  have more layers than Sep.Dense").

Each network runs three ways: ``step`` (one position: acting, and the reference twin),
``sequence`` (a whole episode, everything that is not recurrent batched over its steps:
training, ``engine: sequence``) and ``step_branches`` (one step from each state for
several inputs: the counterfactual actions); ``tests/dan/test_sequence_engine.py`` holds
them equal.

The shipped presets size them to the paper's parameter counts on 20 bands
(``configs/dense-*.yaml``; ``rfdan table 2`` prints ours beside the paper's).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import torch
import torch.nn.functional as F_
from torch import nn

from rfdan.dan.convlstm import ConvLSTM, lstm_update, steps_per_chunk
from rfdan.world.observation import channels
from rfdan.world.window import n_actions

KINDS = ("convlstm", "dense-shared", "dense-separate")


@dataclass(frozen=True)
class NetConfig:
    """Network shape; saved with every checkpoint."""

    kind: str = "convlstm"
    bands: int = 20
    receiver_bands: int = 1
    channels: int = 24      # conv / ConvLSTM channels, or dense units
    layers: int = 2         # ConvLSTM layers (dense nets: dense layers before the LSTM)
    kernel_size: int = 3
    predictive: bool = False
    classes: int = 0        # multi-class world: input and M output gain a channel per class
    on_off_ages: bool = False  # input carries the on and off ages (rfdan/world/observation.py)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class StepOut(NamedTuple):
    m: torch.Tensor           # (B, F) logits of P(band on now)
    q: torch.Tensor           # (B, A) values of the next action
    p: torch.Tensor | None    # (B, F) logits of P(band on next step), Predictive-DAN
    c: torch.Tensor | None = None  # (B, F, C) class logits, multi-class world


def dueling(value: torch.Tensor, advantage: torch.Tensor) -> torch.Tensor:
    """Q = V + A - mean(A): value (B, 1), advantage (B, A) -> (B, A)."""
    return value + advantage - advantage.mean(dim=1, keepdim=True)


class DuelingConvHead(nn.Module):
    """Value and advantage streams split from the last convolutional layer.

    The advantage of window ``a`` is a convolution of width ``receiver_bands`` over the
    bands (no padding, so there are ``bands - receiver_bands + 1`` of them); the value
    pools over bands. Neither grows with the number of bands.
    """

    def __init__(self, channels: int, receiver_bands: int):
        super().__init__()
        self.advantage = nn.Conv1d(channels, 1, receiver_bands)
        self.value_features = nn.Conv1d(channels, channels, 1)
        self.value = nn.Linear(channels, 1)                           # (B, H) -> (B, 1)

    def forward(self, h: torch.Tensor) -> torch.Tensor:              # h (B, H, F)
        advantage = self.advantage(h).squeeze(1)                      # (B, A)
        pooled = torch.relu(self.value_features(h)).mean(dim=2)       # (B, H)
        return dueling(self.value(pooled), advantage)


class DANNetwork(nn.Module):
    """What every DAN network offers (one level of inheritance: the three below): its
    :class:`NetConfig`, a blank recurrent state, one step, a whole sequence, and every
    action's branch of one step (``rfdan/dan/counterfactual.py``)."""
    config: NetConfig

    def initial_state(self, batch: int) -> Any:
        raise NotImplementedError

    def step(self, x: torch.Tensor, state: Any) -> tuple[StepOut, Any]:
        raise NotImplementedError

    def sequence(self, inputs: torch.Tensor, state: Any = None,
                 keep_states: bool = False) -> tuple[StepOut, Any, Any]:
        raise NotImplementedError

    def step_branches(self, x: torch.Tensor, state: Any) -> StepOut:
        raise NotImplementedError


class ConvLSTMDAN(DANNetwork):
    """Shared ConvLSTM trunk with M, dueling Q and (optionally) P heads.

    The heads read the trunk's output and, through a skip connection, the step's input, so
    that "what was just seen" reaches M without crossing the recurrent layers.
    """

    def __init__(self, config: NetConfig):
        super().__init__()
        c, k, x = config.channels, config.kernel_size, channels(config.classes, config.on_off_ages)
        self.config = config
        self.encoder = nn.Conv1d(x, c, k, padding=k // 2)
        self.trunk = ConvLSTM(c, c, config.layers, k)
        self.m_head = nn.Conv1d(c + x, 1 + config.classes, 1)  # objectness (+ class logits)
        self.p_head = nn.Conv1d(c + x, 1, 1) if config.predictive else None
        self.q_head = DuelingConvHead(c + x, config.receiver_bands)

    def initial_state(self, batch: int) -> Any:
        return self.trunk.initial_state(batch, self.config.bands)

    def heads(self, h: torch.Tensor) -> StepOut:
        """The heads on the trunk's output and the input, (N, H + X, F) -> StepOut of (N, ...)."""
        p = self.p_head(h).squeeze(1) if self.p_head is not None else None
        m = self.m_head(h)                                               # (N, 1 + C, F)
        c = m[:, 1:].transpose(1, 2) if self.config.classes else None    # (N, F, C)
        return StepOut(m[:, 0], self.q_head(h), p, c)

    def step(self, x: torch.Tensor, state: Any) -> tuple[StepOut, Any]:
        h, state = self.trunk.step(torch.relu(self.encoder(x)), state)  # (B, H, F)
        return self.heads(torch.cat([h, x], dim=1)), state              # (B, H + X, F)

    def sequence(self, inputs: torch.Tensor, state: Any = None, keep_states: bool = False):
        """A whole sequence: ``inputs`` (B, T, X, F) -> StepOut of (B, T, ...), the final
        state and (``keep_states``) every step's state, time-major (see :func:`unroll`)."""
        x = inputs.transpose(0, 1)                                       # (T, B, X, F)
        steps, batch, _, bands = x.shape
        e = in_chunks(lambda part: torch.relu(self.encoder(part)), x)   # (T*B, H, F)
        h, final, kept = self.trunk.sequence(e.view(steps, batch, -1, bands), state,
                                             keep_states)                # (T, B, H, F)
        out = in_chunks(self.heads, torch.cat([h, x], dim=2))           # (T*B, ...)
        return batch_major(out, steps, batch), final, kept

    def step_branches(self, x: torch.Tensor, state: Any) -> StepOut:
        """One step from each of N states for A inputs: ``x`` (N, A, X, F) -> StepOut of
        (N*A, ...), row ``n * A + a``."""
        n, branches, _, bands = x.shape
        e = torch.relu(self.encoder(x.flatten(0, 1))).view(n, branches, -1, bands)
        h = self.trunk.step_branches(e, state)                           # (N, A, H, F)
        return self.heads(torch.cat([h, x], dim=2).flatten(0, 1))


class DenseLSTM(nn.Module):
    """Dense layers over the flattened input, then an LSTM cell: (B, 4, F) -> (B, D)."""

    def __init__(self, bands: int, units: int, layers: int, on_off: bool = False):
        super().__init__()
        sizes = [channels(0, on_off) * bands] + [units] * layers
        self.dense = nn.Sequential(*(m for a, b in zip(sizes, sizes[1:])
                                     for m in (nn.Linear(a, b), nn.ReLU())))
        self.lstm = nn.LSTMCell(units, units)
        self.units = units

    def initial_state(self, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        w = self.lstm.weight_ih
        zeros = torch.zeros(batch, self.units, device=w.device, dtype=w.dtype)
        return zeros, zeros.clone()

    def forward(self, x: torch.Tensor, state):
        h, c = self.lstm(self.dense(x.flatten(1)), state)
        return h, (h, c)

    def sequence(self, x: torch.Tensor, state=None, keep_states: bool = False):
        """``x`` (T, B, C, F) -> h (T, B, D), the final state and (``keep_states``) every
        step's (h, c), each (T, B, D). The dense layers and the LSTM's input projection run
        once over every step; only the hidden projection and the gates loop."""
        h, c = self.initial_state(x.shape[1]) if state is None else state
        lstm = self.lstm
        gates_in = F_.linear(self.dense(x.flatten(2)), lstm.weight_ih, lstm.bias_ih)  # (T, B, 4D)
        hs, cs = [], []
        for gates_t in gates_in.unbind(0):  # unbind: see ConvLSTM.sequence
            h, c = lstm_update(gates_t + F_.linear(h, lstm.weight_hh, lstm.bias_hh), c, -1)
            hs.append(h)
            if keep_states:
                cs.append(c)
        out = torch.stack(hs)
        return out, (h, c), (out, torch.stack(cs)) if keep_states else None

    def step_branches(self, x: torch.Tensor, state) -> torch.Tensor:
        """One step from each of N states for A inputs: ``x`` (N, A, C, F) -> h (N, A, D)."""
        h, c = state
        lstm = self.lstm
        gates = F_.linear(self.dense(x.flatten(2)), lstm.weight_ih, lstm.bias_ih)  # (N, A, 4D)
        hidden = F_.linear(h, lstm.weight_hh, lstm.bias_hh)[:, None]             # (N, 1, 4D)
        return lstm_update(gates + hidden, c[:, None], -1)[0]


class DuelingDenseHead(nn.Module):
    def __init__(self, units: int, actions: int):
        super().__init__()
        self.value, self.advantage = nn.Linear(units, 1), nn.Linear(units, actions)

    def forward(self, h: torch.Tensor) -> torch.Tensor:               # (B, D) -> (B, A)
        return dueling(self.value(h), self.advantage(h))


class HiddenHead(nn.Module):
    """One hidden dense layer, then a head: (B, D) -> what ``head`` gives."""

    def __init__(self, units: int, head: nn.Module):
        super().__init__()
        self.hidden, self.head = nn.Linear(units, units), head

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return self.head(torch.relu(self.hidden(h)))


class SharedDenseDAN(DANNetwork):
    """The original DAN, shared: a dense+LSTM trunk, then M, dueling Q (and P) heads, each
    with a hidden layer of its own."""

    def __init__(self, config: NetConfig):
        super().__init__()
        d, bands = config.channels, config.bands
        self.config = config
        self.trunk = DenseLSTM(bands, d, config.layers, config.on_off_ages)
        self.m_head = HiddenHead(d, nn.Linear(d, bands))
        self.p_head = HiddenHead(d, nn.Linear(d, bands)) if config.predictive else None
        self.q_head = HiddenHead(d, DuelingDenseHead(d, n_actions(bands, config.receiver_bands)))

    def initial_state(self, batch: int) -> Any:
        return self.trunk.initial_state(batch)

    def heads(self, h: torch.Tensor) -> StepOut:                      # h (N, D)
        p = self.p_head(h) if self.p_head is not None else None
        return StepOut(self.m_head(h), self.q_head(h), p)

    def step(self, x: torch.Tensor, state: Any) -> tuple[StepOut, Any]:
        h, state = self.trunk(x, state)                                # (B, D)
        return self.heads(h), state

    def sequence(self, inputs: torch.Tensor, state: Any = None, keep_states: bool = False):
        batch, steps = inputs.shape[:2]
        h, final, kept = self.trunk.sequence(inputs.transpose(0, 1), state, keep_states)
        return batch_major(self.heads(h.flatten(0, 1)), steps, batch), final, kept

    def step_branches(self, x: torch.Tensor, state: Any) -> StepOut:
        return self.heads(self.trunk.step_branches(x, state).flatten(0, 1))


class SeparateDenseDAN(DANNetwork):
    """The original DAN, separate: an M-net (with P) and a Q-net, each dense + LSTM."""

    def __init__(self, config: NetConfig):
        super().__init__()
        d, bands = config.channels, config.bands
        self.config = config
        self.m_trunk = DenseLSTM(bands, d, config.layers, config.on_off_ages)
        self.q_trunk = DenseLSTM(bands, d, config.layers, config.on_off_ages)
        self.m_head = nn.Linear(d, bands)
        self.p_head = nn.Linear(d, bands) if config.predictive else None
        self.q_head = DuelingDenseHead(d, n_actions(bands, config.receiver_bands))

    def initial_state(self, batch: int) -> Any:
        return self.m_trunk.initial_state(batch), self.q_trunk.initial_state(batch)

    def heads(self, hm: torch.Tensor, hq: torch.Tensor) -> StepOut:   # (N, D) each
        p = self.p_head(hm) if self.p_head is not None else None
        return StepOut(self.m_head(hm), self.q_head(hq), p)

    def step(self, x: torch.Tensor, state: Any) -> tuple[StepOut, Any]:
        hm, m_state = self.m_trunk(x, state[0])
        hq, q_state = self.q_trunk(x, state[1])
        return self.heads(hm, hq), (m_state, q_state)

    def sequence(self, inputs: torch.Tensor, state: Any = None, keep_states: bool = False):
        batch, steps = inputs.shape[:2]
        x = inputs.transpose(0, 1)
        state = (None, None) if state is None else state
        hm, m_final, m_kept = self.m_trunk.sequence(x, state[0], keep_states)
        hq, q_final, q_kept = self.q_trunk.sequence(x, state[1], keep_states)
        out = batch_major(self.heads(hm.flatten(0, 1), hq.flatten(0, 1)), steps, batch)
        return out, (m_final, q_final), (m_kept, q_kept) if keep_states else None

    def step_branches(self, x: torch.Tensor, state: Any) -> StepOut:
        hm = self.m_trunk.step_branches(x, state[0]).flatten(0, 1)
        hq = self.q_trunk.step_branches(x, state[1]).flatten(0, 1)
        return self.heads(hm, hq)


def build_network(config: NetConfig) -> DANNetwork:
    """The network a config describes."""
    classes: dict[str, type[DANNetwork]] = {"convlstm": ConvLSTMDAN,
                                            "dense-shared": SharedDenseDAN,
                                            "dense-separate": SeparateDenseDAN}
    if config.kind not in classes:
        raise ValueError(f"network kind must be one of {', '.join(KINDS)}, got {config.kind!r}")
    if config.classes and config.kind != "convlstm":
        raise ValueError("the multi-class world needs the convlstm network")
    return classes[config.kind](config)


def parameter_count(net: nn.Module) -> int:
    return sum(p.numel() for p in net.parameters())


def in_chunks(fn, x: torch.Tensor):
    """``fn`` over time-major ``x`` (T, B, ..., F) flattened to rows (T*B, ..., F), a few
    steps per call (``steps_per_chunk``, ``rfdan/dan/convlstm.py``); the results joined."""
    steps = steps_per_chunk(x.shape[1], x.shape[-1])
    parts = [fn(part.flatten(0, 1)) for part in x.split(steps)]
    if isinstance(parts[0], torch.Tensor):
        return torch.cat(parts)
    return type(parts[0])(*(None if f[0] is None else torch.cat(f) for f in zip(*parts)))


def batch_major(out: StepOut, steps: int, batch: int) -> StepOut:
    """Time-major rows (T*B, ...) -> views (B, T, ...)."""
    def each(x):
        return None if x is None else x.view(steps, batch, *x.shape[1:]).transpose(0, 1)
    return StepOut(*(each(x) for x in out))


ENGINES = ("sequence", "step")


def unroll(net: DANNetwork, inputs: torch.Tensor, state: Any = None,
           engine: str = "sequence") -> tuple[StepOut, Any]:
    """Run ``net`` over a sequence: ``inputs`` (B, T, X, F) -> StepOut of (B, T, ...) and
    the final state. ``engine``: ``sequence`` (the network's batched :meth:`sequence`) or
    ``step`` (one :meth:`step` per position, the reference twin :func:`unroll_steps`)."""
    if engine == "step":
        return unroll_steps(net, inputs, state)
    if engine != "sequence":
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    out, state, _ = net.sequence(inputs, state)
    return out, state


def unroll_steps(net: DANNetwork, inputs: torch.Tensor, state: Any = None) -> tuple[StepOut, Any]:
    """The step-by-step twin of :func:`unroll`: one ``net.step`` per position."""
    state = net.initial_state(inputs.shape[0]) if state is None else state
    outs = []
    for t in range(inputs.shape[1]):
        out, state = net.step(inputs[:, t], state)
        outs.append(out)
    # Every step has a P (and class logits) or none does.
    p = torch.stack([o.p for o in outs if o.p is not None], 1) if outs and outs[0].p is not None else None
    c = torch.stack([o.c for o in outs if o.c is not None], 1) if outs and outs[0].c is not None else None
    return StepOut(torch.stack([o.m for o in outs], 1), torch.stack([o.q for o in outs], 1),
                   p, c), state
