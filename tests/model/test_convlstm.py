"""ConvLSTM: shapes, strided state size, and the gate arithmetic against a reference."""

from __future__ import annotations

import torch

from sanet.model import ConvLSTM


def test_shapes_with_stride_and_sequences():
    x = torch.randn(2, 3, 5, 9, 14)  # (B, T, C, H, W)
    assert ConvLSTM(5, 6, 3, stride=2)(x).shape == (2, 6, 5, 7)  # ceil(9/2), ceil(14/2)
    assert ConvLSTM(5, 6, 3, stride=2, return_sequence=True)(x).shape == (2, 3, 6, 5, 7)
    assert ConvLSTM(5, 6, 3, stride=1)(x).shape == (2, 6, 9, 14)


def reference_convlstm(layer: ConvLSTM, x: torch.Tensor) -> torch.Tensor:
    """Textbook ConvLSTM at stride 1: one conv over concat(x_t, h_{t-1})."""
    hid = layer.hidden
    weight = torch.cat([layer.conv_x.weight, layer.cell.conv_h.weight], dim=1)
    b, _, _, hgt, wid = x.shape
    h = c = torch.zeros(b, hid, hgt, wid)
    for t in range(x.shape[1]):
        z = torch.nn.functional.conv2d(
            torch.cat([x[:, t], h], 1), weight, layer.conv_x.bias, padding=1
        )
        i, f, o, g = z.split(hid, dim=1)
        c = f.sigmoid() * c + i.sigmoid() * g.tanh()
        h = o.sigmoid() * c.tanh()
    return h


def test_matches_one_conv_over_concat_at_stride_1():
    torch.manual_seed(0)
    layer = ConvLSTM(4, 5, 3, stride=1)
    x = torch.randn(2, 3, 4, 6, 7)
    torch.testing.assert_close(layer(x), reference_convlstm(layer, x))


def test_is_recurrent_and_batch_independent():
    torch.manual_seed(0)
    layer = ConvLSTM(4, 5, 3, stride=2)
    x = torch.randn(3, 3, 4, 8, 8)
    out = layer(x)
    assert not torch.allclose(out, layer(x.flip(1)), atol=1e-4)  # order of time steps matters
    torch.testing.assert_close(layer(x[1:2]), out[1:2])  # zero state per sample
    assert torch.all(layer.conv_x.bias[5:10] == 1.0)  # forget-gate bias starts at 1
