"""The ConvLSTM layer: convolution over frequency, recurrence over time.

Paper section 3.2.1 ("ConvLSTM-DAN", after Shi et al. 2015). An LSTM whose gates are
computed by a 1-D convolution over the band axis instead of a matrix product, so the same
small kernel serves every band: the layer learns frequency-translation-invariant time
patterns, and its parameter count does not grow with the number of bands.

Two ways to run it, held equal by ``tests/dan/test_sequence_engine.py``:

- :meth:`ConvLSTM.step`, one step at a time (acting, and the reference twin): the gate
  convolution reads ``[input, hidden]`` concatenated;
- :meth:`ConvLSTM.sequence`, a whole sequence layer by layer (training): the gate
  convolution is split into its input half and its hidden half (the same weights: a
  convolution over concatenated channels is the sum of one per part), and the input half
  runs once over every step as one batched call, as cuDNN's LSTM does with its input
  projection. Only the hidden half and the gate arithmetic stay in the time loop.

:meth:`ConvLSTM.step_branches` takes one step from one state for several inputs at once
(the counterfactual actions, ``rfdan/dan/counterfactual.py``): the hidden half is computed
once per state and shared by its branches.

Shapes: ``B`` episodes, ``C`` input channels, ``H`` hidden channels, ``F`` bands,
``T`` steps, ``A`` branches. :meth:`ConvLSTM.sequence` is time-major: (T, B, ...).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F_
from torch import nn

State = tuple[torch.Tensor, torch.Tensor]  # (h, c), each (B, H, F)
# Band-rows (steps x episodes x bands) per call of the input half of the gate convolution,
# the encoder and the heads: one call over a whole long batch runs slower per row on a CPU
# than a few of cache size. 10,240 is 512 rows of 20 bands (256 and 1,024 rows measured
# ahead of one call; 512 lies between); counted in band-rows, not rows, because 512 rows
# of the 100-band world ran slower than the step-by-step engine (docs/notebook/engine.md).
INPUT_CHUNK_BAND_ROWS = 10_240


def steps_per_chunk(batch: int, bands: int) -> int:
    """Time steps per chunked call for ``batch`` episodes of ``bands`` bands (at least 1)."""
    return max(1, INPUT_CHUNK_BAND_ROWS // (batch * bands))


def lstm_update(gates: torch.Tensor, c: torch.Tensor, dim: int = -2) -> State:
    """The LSTM's gate arithmetic: gates (..., 4H, F) in the order i, f, g, o and the cell
    (..., H, F) -> the new (h, c). ``dim``: the gates' axis (-1 for a dense LSTM's (..., 4D))."""
    i, f, g, o = gates.chunk(4, dim=dim)
    c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
    return torch.sigmoid(o) * torch.tanh(c), c


class ConvLSTMCell(nn.Module):
    """One ConvLSTM step: a ``Conv1d`` over ``[input, hidden]`` gives the four gates."""

    def __init__(self, in_channels: int, hidden_channels: int, kernel_size: int = 3):
        super().__init__()
        if kernel_size % 2 != 1:
            raise ValueError(f"kernel_size must be odd for 'same' padding, got {kernel_size}")
        self.in_channels, self.hidden_channels = in_channels, hidden_channels
        self.gates = nn.Conv1d(in_channels + hidden_channels, 4 * hidden_channels,
                               kernel_size, padding=kernel_size // 2)
        with torch.no_grad():  # forget-gate bias +1: remember by default early in training
            self.gates.bias[hidden_channels:2 * hidden_channels].fill_(1.0)  # type: ignore[index]

    def initial_state(self, batch: int, bands: int) -> State:
        # On the layer's own device, so the state follows the network (--device).
        w = self.gates.weight
        zeros = torch.zeros(batch, self.hidden_channels, bands, device=w.device, dtype=w.dtype)
        return zeros, zeros.clone()

    def forward(self, x: torch.Tensor, state: State) -> State:
        h, c = state                                               # (B, H, F) each
        return lstm_update(self.gates(torch.cat([x, h], dim=1)), c)

    def input_gates(self, x: torch.Tensor) -> torch.Tensor:
        """The input half of the gate convolution, with the bias: (N, C, F) -> (N, 4H, F)."""
        w = self.gates.weight[:, :self.in_channels]
        return F_.conv1d(x, w, self.gates.bias, padding=self.gates.padding)

    def hidden_gates(self, h: torch.Tensor) -> torch.Tensor:
        """The hidden half of the gate convolution: (N, H, F) -> (N, 4H, F)."""
        w = self.gates.weight[:, self.in_channels:]
        return F_.conv1d(h, w, padding=self.gates.padding)


class ConvLSTM(nn.Module):
    """A stack of ConvLSTM cells: one step at a time, a whole sequence, or branches."""

    def __init__(self, in_channels: int, hidden_channels: int, layers: int = 1,
                 kernel_size: int = 3):
        super().__init__()
        cells = [ConvLSTMCell(in_channels if i == 0 else hidden_channels, hidden_channels,
                              kernel_size) for i in range(layers)]
        self.cells = nn.ModuleList(cells)
        self.layer_cells = cells  # the same cells, typed

    def initial_state(self, batch: int, bands: int) -> list[State]:
        return [cell.initial_state(batch, bands) for cell in self.layer_cells]

    def step(self, x: torch.Tensor, state: list[State]) -> tuple[torch.Tensor, list[State]]:
        """``x`` (B, C, F) -> top layer's ``h`` (B, H, F) and the new state."""
        new_state = []
        for cell, s in zip(self.layer_cells, state):
            s = cell(x, s)
            new_state.append(s)
            x = s[0]
        return x, new_state

    def sequence(self, x: torch.Tensor, state: list[State] | None = None,
                 keep_states: bool = False):
        """``x`` (T, B, C, F), time-major -> the top layer's outputs (T, B, H, F), the final
        state and, with ``keep_states``, every step's state: per layer (h, c), each
        (T, B, H, F) (else None)."""
        steps, batch, _, bands = x.shape
        state = self.initial_state(batch, bands) if state is None else state
        final, kept = [], []
        for cell, (h, c) in zip(self.layer_cells, state):
            parts = x.split(steps_per_chunk(batch, bands))              # a few steps each
            gates_in = torch.cat([cell.input_gates(part.flatten(0, 1)) for part in parts])
            gates_in = gates_in.view(steps, batch, -1, bands)          # (T, B, 4H, F)
            hs, cs = [], []
            # unbind, not gates_in[t]: the backward of T selections would write T
            # full-size gradients; unbind's is one stack.
            for gates_t in gates_in.unbind(0):        # only this loop is recurrent
                h, c = lstm_update(gates_t + cell.hidden_gates(h), c)
                hs.append(h)
                if keep_states:
                    cs.append(c)
            x = torch.stack(hs)                       # (T, B, H, F): the next layer's input
            final.append((h, c))
            if keep_states:
                kept.append((x, torch.stack(cs)))
        return x, final, kept if keep_states else None

    def step_branches(self, x: torch.Tensor, state: list[State]) -> torch.Tensor:
        """One step from each of N states for A inputs each: ``x`` (N, A, C, F), ``state``
        per layer (h, c) of (N, H, F) -> the top layer's ``h`` (N, A, H, F)."""
        n, branches, _, bands = x.shape
        for cell, (h, c) in zip(self.layer_cells, state):
            gates = cell.input_gates(x.flatten(0, 1)).view(n, branches, -1, bands)
            x, _ = lstm_update(gates + cell.hidden_gates(h)[:, None], c[:, None])
        return x

    def forward(self, x: torch.Tensor, state: list[State] | None = None
                ) -> tuple[torch.Tensor, list[State]]:
        """``x`` (B, T, C, F) -> outputs (B, T, H, F) and the final state, step by step."""
        batch, steps, _, bands = x.shape
        state = self.initial_state(batch, bands) if state is None else state
        outputs = []
        for t in range(steps):
            h, state = self.step(x[:, t], state)
            outputs.append(h)
        return torch.stack(outputs, dim=1), state
