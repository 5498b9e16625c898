"""The keypoint head: a soft-argmax over the expert's pixels, read in world coordinates."""

from __future__ import annotations

import pytest
import torch

from sanet.model.keypoint import KeypointHead


def ramp_world(b: int, t: int, h: int, w: int) -> torch.Tensor:
    """World coordinates that tell every pixel apart: x = column, y = row, z = 1."""
    v, u = torch.meshgrid(torch.arange(h).float(), torch.arange(w).float(), indexing="ij")
    return torch.stack([u, v, torch.ones_like(u)]).expand(b, t, 3, h, w).clone()


def test_flat_heat_gives_the_mean_expert_point_and_other_pixels_never_count():
    torch.manual_seed(0)
    head = KeypointHead(in_chans=5, width=4, points=2).eval()
    torch.nn.init.zeros_(head.net[-1].weight)  # exactly flat heat
    b, t, h, w = 2, 3, 12, 16
    crops = torch.rand(b, t, 5, h, w)
    world = ramp_world(b, t, h, w)
    weight = torch.zeros(b, t, h, w)
    weight[:, :, 2:5, 3:7] = 1.0  # the expert's pixels with depth
    weight[1, 2] = 0.0  # no expert pixel in that crop
    world[:, :, :, 8:, :] = 1e6  # pixels off the expert: must not count
    point, valid = head(crops, world, weight)
    assert point.shape == (b, t, 2, 3) and valid.shape == (b, t)
    assert valid[1, 2] == 0 and valid[0].all() and torch.isfinite(point).all()
    want = torch.tensor([4.5, 3.0, 1.0])  # columns 3-6, rows 2-4
    assert torch.allclose(point[0, 0], want.expand(2, 3), atol=1e-4)
    assert torch.allclose(point[1, 1], want.expand(2, 3), atol=1e-4)


def test_learns_to_find_a_marked_pixel_without_keypoint_labels():
    """Only the regression of the world point trains the heat (as in sanet+)."""
    torch.manual_seed(0)
    b, t, h, w = 16, 1, 12, 16
    head = KeypointHead(in_chans=2, width=8)
    opt = torch.optim.Adam(head.parameters(), lr=1e-2)
    world = ramp_world(b, t, h, w)
    weight = torch.ones(b, t, h, w)

    def batch():
        crops = torch.zeros(b, t, 2, h, w)
        crops[:, :, 1] = 0.5  # a flat "arm"
        rows, cols = torch.randint(1, h - 1, (b,)), torch.randint(1, w - 1, (b,))
        crops[torch.arange(b), 0, 0, rows, cols] = 1.0  # the marked "fingertip"
        return crops, torch.stack([cols.float(), rows.float()], 1)

    def error() -> float:
        crops, target = batch()
        with torch.no_grad():
            point, _ = head.eval()(crops, world, weight)
        head.train()
        return float((point[:, 0, 0, :2] - target).norm(dim=1).mean())

    before = error()
    for _ in range(60):
        crops, target = batch()
        point, _ = head(crops, world, weight)
        loss = torch.nn.functional.smooth_l1_loss(point[:, 0, 0, :2], target)
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = error()
    assert before > 3.0  # the flat start: the crop's centre, pixels from the mark
    assert after < 0.5 * before, (before, after)


def test_half_stem_halves_the_crop_at_once_and_both_stems_make_half_size_heat():
    torch.manual_seed(0)
    b, t, h, w = 2, 3, 12, 17
    crops, world = torch.rand(b, t, 5, h, w), ramp_world(b, t, h, w)
    weight = torch.ones(b, t, h, w)
    heads = {
        stem: KeypointHead(5, width=4, points=2, stem=stem).eval() for stem in KeypointHead.STEMS
    }
    for stem, head in heads.items():
        seen: dict[str, torch.Tensor] = {}
        head.net[-1].register_forward_hook(lambda m, a, out, seen=seen: seen.update(heat=out))
        point, valid = head(crops, world, weight)
        assert point.shape == (b, t, 2, 3) and valid.all(), stem
        assert seen["heat"].shape == (b * t, 2, 6, 9), stem  # half the crop, rounded up
    assert heads["half"].net[0][0].stride == (2, 2) and heads["full"].net[0][0].stride == (1, 1)
    assert heads["half"].net[-1].in_channels == 4 and heads["full"].net[-1].in_channels == 8
    n = {s: sum(p.numel() for p in m.parameters()) for s, m in heads.items()}
    assert n["half"] < n["full"] / 2, n
    with pytest.raises(ValueError, match="keypoint stem"):
        KeypointHead(5, stem="quarter")


def test_conditioning_picks_which_end_of_the_expert_the_point_follows():
    """The same bar, its top wanted under one context and its bottom under the other (an
    arm's fingertips pointing up or down): only the modulated head can learn both."""

    def train(cond_dim: int) -> float:
        torch.manual_seed(0)
        b, t, h, w = 16, 1, 12, 16
        head = KeypointHead(in_chans=2, width=8, cond_dim=cond_dim)
        opt = torch.optim.Adam(head.parameters(), lr=1e-2)
        world = ramp_world(b, t, h, w)
        gen = torch.Generator().manual_seed(1)

        def batch():
            cols = torch.randint(2, w - 2, (b,), generator=gen)
            top = torch.randint(1, 4, (b,), generator=gen)
            up = torch.randint(0, 2, (b,), generator=gen).float()  # the context
            crops, weight = torch.zeros(b, t, 2, h, w), torch.zeros(b, t, h, w)
            for i in range(b):  # a bar of 7 pixels
                crops[i, 0, 1, top[i] : top[i] + 7, cols[i]] = 1.0
                weight[i, 0, top[i] : top[i] + 7, cols[i]] = 1.0
            row = torch.where(up > 0, top, top + 6).float()
            cond = torch.stack([up, 1 - up], 1) if cond_dim else None
            return crops, weight, cond, torch.stack([cols.float(), row], 1)

        for _ in range(80):
            crops, weight, cond, target = batch()
            point, _ = head(crops, world, weight, cond)
            loss = torch.nn.functional.smooth_l1_loss(point[:, 0, 0, :2], target)
            opt.zero_grad()
            loss.backward()
            opt.step()
        crops, weight, cond, target = batch()
        with torch.no_grad():
            point, _ = head.eval()(crops, world, weight, cond)
        return float((point[:, 0, 0, 1] - target[:, 1]).abs().mean())  # rows off

    assert train(0) > 2.0  # without the context: about the bar's middle, 3 rows from either end
    assert train(2) < 1.0
    crops, world, weight = (
        torch.zeros(1, 1, 2, 4, 4),
        torch.zeros(1, 1, 3, 4, 4),
        torch.ones(1, 1, 4, 4),
    )
    with pytest.raises(ValueError, match="cond"):  # a context the head has no use for
        KeypointHead(2, width=4)(crops, world, weight, torch.zeros(1, 2))
    with pytest.raises(ValueError, match="cond"):  # or none where it needs one
        KeypointHead(2, width=4, cond_dim=2)(crops, world, weight)
