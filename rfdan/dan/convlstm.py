"""The ConvLSTM layer: convolution over frequency, recurrence over time.

Paper section 3.2.1 ("ConvLSTM-DAN", after Shi et al. 2015). An LSTM whose gates are
computed by a 1-D convolution over the band axis instead of a matrix product, so the same
small kernel serves every band: the layer learns frequency-translation-invariant time
patterns, and its parameter count does not grow with the number of bands.

Shapes: ``B`` episodes, ``C`` input channels, ``H`` hidden channels, ``F`` bands,
``T`` steps.
"""
from __future__ import annotations

import torch
from torch import nn

State = tuple[torch.Tensor, torch.Tensor]  # (h, c), each (B, H, F)


class ConvLSTMCell(nn.Module):
    """One ConvLSTM step: a ``Conv1d`` over ``[input, hidden]`` gives the four gates."""

    def __init__(self, in_channels: int, hidden_channels: int, kernel_size: int = 3):
        super().__init__()
        if kernel_size % 2 != 1:
            raise ValueError(f"kernel_size must be odd for 'same' padding, got {kernel_size}")
        self.hidden_channels = hidden_channels
        self.gates = nn.Conv1d(in_channels + hidden_channels, 4 * hidden_channels,
                               kernel_size, padding=kernel_size // 2)
        with torch.no_grad():  # forget-gate bias +1: remember by default early in training
            self.gates.bias[hidden_channels:2 * hidden_channels].fill_(1.0)

    def initial_state(self, batch: int, bands: int) -> State:
        # On the layer's own device, so the state follows the network (--device).
        zeros = torch.zeros(batch, self.hidden_channels, bands, device=self.gates.weight.device)
        return zeros, zeros.clone()

    def forward(self, x: torch.Tensor, state: State) -> State:
        h, c = state                                               # (B, H, F) each
        i, f, g, o = self.gates(torch.cat([x, h], dim=1)).chunk(4, dim=1)  # (B, H, F) each
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        return h, c


class ConvLSTM(nn.Module):
    """A stack of ConvLSTM cells, usable one step at a time or over a whole sequence."""

    def __init__(self, in_channels: int, hidden_channels: int, layers: int = 1,
                 kernel_size: int = 3):
        super().__init__()
        self.cells = nn.ModuleList(
            ConvLSTMCell(in_channels if i == 0 else hidden_channels, hidden_channels, kernel_size)
            for i in range(layers))

    def initial_state(self, batch: int, bands: int) -> list[State]:
        return [cell.initial_state(batch, bands) for cell in self.cells]

    def step(self, x: torch.Tensor, state: list[State]) -> tuple[torch.Tensor, list[State]]:
        """``x`` (B, C, F) -> top layer's ``h`` (B, H, F) and the new state."""
        new_state = []
        for cell, s in zip(self.cells, state):
            s = cell(x, s)
            new_state.append(s)
            x = s[0]
        return x, new_state

    def forward(self, x: torch.Tensor, state: list[State] | None = None
                ) -> tuple[torch.Tensor, list[State]]:
        """``x`` (B, T, C, F) -> outputs (B, T, H, F) and the final state."""
        batch, steps, _, bands = x.shape
        state = self.initial_state(batch, bands) if state is None else state
        outputs = []
        for t in range(steps):
            h, state = self.step(x[:, t], state)
            outputs.append(h)
        return torch.stack(outputs, dim=1), state
