"""SANet: output heads and shapes, gradients, ablation switches, input checks."""

from __future__ import annotations

import pytest
import torch

from sanet.model import SANet, multitask_loss
from sanet.tasks import PATROL

from .helpers import ARM, TINY, make_inputs, make_targets, tiny


def test_heads_and_shapes(model):
    task = model.task
    frame, crops = make_inputs(TINY, batch=3)
    out = model(frame, crops)
    assert list(out) == list(task.heads)  # e.g. X, Y[, Z], theta, action, dX, dY[, dZ]
    sizes = task.head_sizes()
    for head, logits in out.items():
        assert logits.shape == (3, sizes[head]), head
        assert torch.isfinite(logits).all(), head


def test_expected_head_names_per_task():
    assert SANet(PATROL, TINY).heads == ("X", "Y", "theta", "action", "dX", "dY")
    assert SANet(ARM, TINY).heads == ("X", "Y", "Z", "theta", "action", "dX", "dY", "dZ")


def test_feature_shapes_match_config(model):
    frame, crops = make_inputs(TINY, batch=2)
    feats = model.forward_features(frame, crops)
    c, h, w = TINY.feature_shapes()["action"]
    assert feats["coordinate"].shape == (2, TINY.fc_dim)
    assert feats["orientation"].shape == (2, TINY.fc_dim)
    assert feats["motion"].shape == (2, c * h * w)
    enc = model.encoder(model.prepare(crops))
    assert enc.shape == (2, 3, *TINY.feature_shapes()["crop_encoder"])
    coord_map = model.coordinate.convs(model.prepare(frame))
    assert coord_map.shape == (2, *TINY.feature_shapes()["coordinate"])


def test_no_nans_without_any_depth(model):
    frame, crops = make_inputs(TINY)
    frame[:, 3] = 0.0
    crops[:, :, 3] = 0.0
    model.eval()
    assert all(torch.isfinite(v).all() for v in model(frame, crops).values())


def test_every_parameter_gets_a_gradient(model):
    model.train()
    frame, crops = make_inputs(TINY, batch=4)
    loss, _ = multitask_loss(model(frame, crops), make_targets(model, 4))
    loss.backward()
    for name, p in model.named_parameters():
        assert p.grad is not None, name
        assert p.grad.abs().sum() > 0, name


def test_eval_is_deterministic(model):
    model.eval()
    frame, crops = make_inputs(TINY)
    a, b = model(frame, crops), model(frame, crops)
    for head in a:
        torch.testing.assert_close(a[head], b[head], rtol=0, atol=0)


# -- ablation switches ----------------------------------------------------------------
def outputs(cfg, frame, crops, task=PATROL):
    torch.manual_seed(0)
    return SANet(task, cfg).eval()(frame, crops)


def changed(a: dict, b: dict, heads) -> bool:
    return any(not torch.allclose(a[h], b[h]) for h in heads)


def test_without_relative_heads():
    cfg = tiny(use_relative=False)
    model = SANet(ARM, cfg)
    assert model.heads == ("X", "Y", "Z", "theta", "action")
    assert model.coordinate.fuse[0].in_features == cfg.fc_dim  # no logits concatenated
    out = model(*make_inputs(cfg))
    assert list(out) == list(model.heads)
    with_rel = SANet(ARM, TINY).coordinate.fuse[0].in_features
    assert with_rel == TINY.fc_dim + sum(ARM.head_sizes()[h] for h in ARM.relative_heads)


def test_without_temporal_only_frame_t_matters():
    frame, crops = make_inputs(TINY)
    other = crops.clone()
    other[:, :2] = torch.rand_like(other[:, :2])  # new t-2 and t-1, same t
    heads = ("theta", "action")
    assert changed(outputs(TINY, frame, crops), outputs(TINY, frame, other), heads)
    cfg = tiny(use_temporal=False)
    a, b = outputs(cfg, frame, crops), outputs(cfg, frame, other)
    assert not changed(a, b, a)
    torch.testing.assert_close(outputs(cfg, frame, crops[:, -1:])["action"], a["action"])  # T=1 ok
    model = SANet(PATROL, cfg)
    assert model.orientation.fc[0].in_features == 1 * (8 * 2 * 3)  # T=1 x C x h x w


def test_without_depth_the_depth_channel_is_ignored():
    frame, crops = make_inputs(TINY)
    f2, c2 = frame.clone(), crops.clone()
    f2[:, 3] = torch.rand_like(f2[:, 3])
    c2[:, :, 3] = torch.rand_like(c2[:, :, 3])
    all_heads = SANet(PATROL, TINY).heads
    assert changed(outputs(TINY, frame, crops), outputs(TINY, f2, c2), all_heads)
    cfg = tiny(use_depth=False)
    a, b = outputs(cfg, frame, crops), outputs(cfg, f2, c2)
    assert not changed(a, b, a)
    model = SANet(PATROL, cfg)
    assert model.coordinate.convs[0][0].in_channels == 3
    assert model.encoder.layers[0].module[0].in_channels == 3
    rgb_only = tiny(in_chans=3, use_depth=False)  # an RGB-only pipeline works too
    out = outputs(rgb_only, frame[:, :3], crops[:, :, :3])
    assert not changed(a, out, a)


def test_depth_mask_channel():
    model = SANet(PATROL, TINY)
    frame, _ = make_inputs(TINY)
    x = model.prepare(frame)
    assert x.shape[1] == 5
    torch.testing.assert_close(x[:, 4], (frame[:, 3] > 0).float())
    assert SANet(PATROL, tiny(depth_mask=False)).coordinate.convs[0][0].in_channels == 4


def test_without_detection_the_network_is_unchanged():
    a, b = SANet(PATROL, TINY), SANet(PATROL, tiny(use_detection=False))
    assert a.heads == b.heads
    assert [p.shape for p in a.parameters()] == [p.shape for p in b.parameters()]
    assert b(*make_inputs(b.config))["action"].shape == (2, 4)


@pytest.mark.parametrize(
    ("frame_shape", "crops_shape"),
    [
        ((2, 4, 60, 81), (2, 3, 4, 50, 75)),  # wrong frame width
        ((2, 3, 60, 80), (2, 3, 4, 50, 75)),  # frame without depth
        ((2, 4, 60, 80), (2, 2, 4, 50, 75)),  # two crops instead of three
        ((2, 4, 60, 80), (3, 3, 4, 50, 75)),  # batch mismatch
        ((2, 4, 60, 80), (2, 4, 50, 75)),  # crops without a time axis
    ],
)
def test_wrong_input_shapes_raise(frame_shape, crops_shape):
    model = SANet(PATROL, TINY)
    with pytest.raises(ValueError):
        model(torch.rand(frame_shape), torch.rand(crops_shape))


@pytest.mark.parametrize("kernel, stride", [((4, 3), (4, 3)), (4, 3), (2, 2)])
def test_pool_then_relu_is_exactly_the_papers_relu_then_pool(kernel, stride):
    # the streams compute conv -> BN -> max-pool -> ReLU, the paper's conv -> BN -> ReLU ->
    # max-pool in the cheaper order: identical outputs and gradients
    from sanet.model.coordinate import pool_relu

    x = torch.randn(2, 3, 24, 30, generator=torch.Generator().manual_seed(0)) - 2.0
    a, b = x.clone().requires_grad_(True), x.clone().requires_grad_(True)
    ya = pool_relu(kernel, stride)(a)
    yb = torch.nn.functional.max_pool2d(torch.relu(b), kernel, stride)
    assert torch.equal(ya, yb) and (ya == 0).any() and (ya > 0).any()
    g = torch.randn(ya.shape, generator=torch.Generator().manual_seed(1))
    ya.backward(g)
    yb.backward(g)
    assert torch.equal(a.grad, b.grad)
