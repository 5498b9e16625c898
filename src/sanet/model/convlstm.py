"""A small convolutional LSTM (Shi et al., 2015), written here because PyTorch has none.

SA-Net's action stream stacks two ConvLSTM layers of 32 kernels 3x3 with stride 2; the
original was most likely Keras' ``ConvLSTM2D``, whose stride applies to the
input-to-state convolution while the state-to-state convolution keeps stride 1, so the
hidden state lives at the downsampled size. This module follows that form: the gates are
``conv_x(x_t) + conv_h(h_{t-1})``, which at stride 1 is exactly one conv over
``concat(x_t, h_{t-1})``. The input convolution of all time steps runs as one batched
conv; only the cheap recurrent part loops over T, so the graph unrolls cleanly for ONNX.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class ConvLSTMCell(nn.Module):
    """One ConvLSTM step on an already projected input (see ``ConvLSTM``).

    Holds the state-to-state conv only; ``forward`` takes the input's gate
    pre-activations ``xg`` (B, 4*hidden, H, W) and the previous (h, c), or ``None`` for
    the zero initial state (then the recurrent conv contributes nothing and is skipped:
    no zero tensors whose shape an exporter could freeze to the example batch size).
    """

    def __init__(self, hidden: int, kernel_size: int = 3) -> None:
        super().__init__()
        self.hidden = hidden
        self.conv_h = nn.Conv2d(
            hidden, 4 * hidden, kernel_size, padding=kernel_size // 2, bias=False
        )

    def forward(
        self, xg: Tensor, state: tuple[Tensor, Tensor] | None = None
    ) -> tuple[Tensor, Tensor]:
        if state is None:  # h = c = 0
            i, _, o, g = xg.chunk(4, dim=1)
            c = torch.sigmoid(i) * torch.tanh(g)
        else:
            h, c = state
            i, f, o, g = (xg + self.conv_h(h)).chunk(4, dim=1)
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        return h, c


class ConvLSTM(nn.Module):
    """A ConvLSTM layer over a sequence ``(B, T, C, H, W)``, starting from zero state.

    Args:
        in_chans: input channels C.
        hidden: hidden (and cell) state channels.
        kernel_size: odd kernel of both convs ('same' padding).
        stride: stride of the input-to-state conv; the state has size ceil(H / stride).
        return_sequence: return every hidden state ``(B, T, hidden, H', W')`` instead of
            only the last one ``(B, hidden, H', W')`` (needed to stack layers).
    """

    def __init__(
        self,
        in_chans: int,
        hidden: int,
        kernel_size: int = 3,
        stride: int = 1,
        return_sequence: bool = False,
    ) -> None:
        super().__init__()
        if kernel_size % 2 == 0:
            raise ValueError(f"ConvLSTM kernel_size must be odd, got {kernel_size}")
        self.hidden = hidden
        self.return_sequence = return_sequence
        self.conv_x = nn.Conv2d(in_chans, 4 * hidden, kernel_size, stride, kernel_size // 2)
        self.cell = ConvLSTMCell(hidden, kernel_size)
        with torch.no_grad():  # forget-gate bias 1 (Keras' unit_forget_bias): remember by default
            self.conv_x.bias.zero_()
            self.conv_x.bias[hidden : 2 * hidden] = 1.0

    def forward(self, x: Tensor) -> Tensor:
        t_len = x.shape[1]
        xg = self.conv_x(x.flatten(0, 1)).unflatten(0, (-1, t_len))  # (B, T, 4*hid, H', W')
        state: tuple[Tensor, Tensor] | None = None  # zero initial state
        outs = []
        for t in range(t_len):  # T is small and fixed (3): an unrolled loop exports to ONNX
            state = self.cell(xg[:, t], state)  # (h, c), each (B, hid, H', W')
            outs.append(state[0])
        return torch.stack(outs, dim=1) if self.return_sequence else outs[-1]
