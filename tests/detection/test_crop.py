import numpy as np
import pytest

from sanet.detection.crop import (
    CropConfig,
    buffered_box,
    crop_sequence,
    mask_others,
    median_background,
    resize_depth,
)


def test_buffered_box_formula_in_the_middle():
    # 40 x 20 box -> 1.1 * 40 + 10 = 54 wide, 1.1 * 20 + 10 = 32 tall, same centre (100, 60)
    assert buffered_box((80, 50, 120, 70), (240, 320)) == (73, 44, 127, 76)


def test_buffered_box_clamped_at_border():
    x1, y1, x2, y2 = buffered_box((0, 0, 30, 30), (240, 320))
    assert (x1, y1) == (0, 0) and x2 == int(np.ceil(15 + (1.1 * 30 + 10) / 2))
    x1, y1, x2, y2 = buffered_box((300, 220, 320, 240), (240, 320))
    assert (x2, y2) == (320, 240) and x1 < 300 and y1 < 220


def test_buffered_box_tiny_box_gets_minimum_margin():
    x1, y1, x2, y2 = buffered_box((100, 100, 101, 101), (240, 320))
    assert x2 - x1 >= 11 and y2 - y1 >= 11


def test_buffered_box_rejects_empty():
    with pytest.raises(ValueError, match="empty box"):
        buffered_box((10, 10, 10, 20), (240, 320))


def test_crop_config_validation():
    with pytest.raises(ValueError, match="r must be"):
        CropConfig(r=0.9)


def test_resize_depth_does_not_blend_with_invalid():
    d = np.zeros((8, 8), np.float32)
    d[:, :4] = 2000.0  # left half valid at 2 m, right half invalid
    out = resize_depth(d, (4, 4))
    assert np.all(out[:, :2] == 2000.0) and np.all(out[:, 2:] == 0.0)
    assert set(np.unique(out)) <= {0.0, 2000.0}


def test_crop_sequence_same_box_all_frames():
    rng = np.random.default_rng(0)
    frames = [
        (
            rng.integers(0, 255, (60, 80, 3), dtype=np.uint8),
            np.full((60, 80), 1000 * (i + 1), np.uint16),
        )
        for i in range(3)
    ]
    rgb, depth = crop_sequence(frames, (10, 10, 30, 40), CropConfig(out_size=(20, 30)))
    assert rgb.shape == (3, 20, 30, 3) and depth.shape == (3, 20, 30)
    assert [float(d.mean()) for d in depth] == [1000.0, 2000.0, 3000.0]


def test_mask_others_takes_background_pixels():
    rgb = np.full((20, 20, 3), 200, np.uint8)
    depth = np.full((20, 20), 1500, np.uint16)
    bg = (np.full((20, 20, 3), 7, np.uint8), np.full((20, 20), 4000, np.uint16))
    r, d = mask_others(rgb, depth, [(5, 5, 10, 12), (-3, 15, 4, 30)], bg)
    assert np.all(r[5:12, 5:10] == 7) and np.all(d[5:12, 5:10] == 4000)
    assert np.all(r[15:, :4] == 7)
    assert r[0, 0, 0] == 200 and rgb[6, 6, 0] == 200  # untouched elsewhere, input not modified


def test_mask_others_by_depth_keeps_the_experts_own_pixels_in_an_overlapping_box():
    """A far expert (depth 5 m, box x 4-14) half hidden behind a near one (2 m, box x 8-20):
    the paper's masking erases the far expert's pixels inside the near box; with its own
    box given, those pixels (at its depth) stay and the near expert's are painted. For the
    near expert, the far box's pixels at 2 m are its own and stay."""
    bg = (np.full((20, 24, 3), 7, np.uint8), np.full((20, 24), 8000, np.uint16))
    rgb, depth = bg[0].copy(), bg[1].copy()
    rgb[4:16, 4:14], depth[4:16, 4:14] = 100, 5000  # far expert
    rgb[6:18, 10:20], depth[6:18, 10:20] = 200, 2000  # near expert, in front
    far, near = (4, 4, 14, 16), (8, 6, 20, 18)  # its box is wider than its pixels
    r, d = mask_others(rgb, depth, [near], bg)
    assert np.all(d[6:16, 8:14] != 5000)  # the paper's masking: the far expert's pixels gone
    r, d = mask_others(rgb, depth, [near], bg, own_box=far)
    assert np.all(d[6:16, 8:10] == 5000) and np.all(r[6:16, 8:10] == 100)  # own pixels kept
    assert np.all(d[6:18, 10:20] == 8000) and np.all(r[6:18, 10:20] == 7)  # the other's gone
    r, d = mask_others(rgb, depth, [far], bg, own_box=near)
    assert np.all(d[6:16, 10:14] == 2000)  # the near expert's own pixels in the far box
    assert np.all(d[4:16, 4:10] == 8000)  # the far expert's painted
    # foreground at the near expert's depth but outside its box cannot be its own: painted
    depth[4:6, 4:6] = 2100
    r, d = mask_others(rgb, depth, [far], bg, own_box=near)
    assert np.all(d[4:6, 4:6] == 8000) and np.all(d[6:16, 10:14] == 2000)
    # boxes that do not overlap: the other's painted whole, as in the paper
    r, d = mask_others(rgb, depth, [(0, 0, 6, 6)], bg, own_box=near)
    assert np.all(d[0:6, 0:6] == 8000)
    # a box inside the own one: its depth from its pixels apart from the own expert's (the
    # far expert's, at 5 m, painted; the near expert's own pixels at 2 m stay)
    inside = (9, 7, 13, 11)
    r, d = mask_others(rgb, depth, [inside], bg, own_box=near)
    assert np.all(d[7:11, 9] == 8000) and np.all(d[7:11, 10:13] == 2000)
    # ... and without such pixels (only the own expert's depth in it), painted whole
    r, d = mask_others(rgb, depth, [(11, 7, 15, 11)], bg, own_box=near)
    assert np.all(d[7:11, 11:15] == 8000)


def test_mask_others_keeps_a_far_expert_seen_inside_a_near_experts_box():
    """A far robot (5 m) seen through the background between a near robot's base and its
    camera head (2 m), its box wholly inside the near one's: its own pixels stay (with no
    part of its box outside the other's, its depth comes from its pixels away from the
    other's depth), the near robot's are painted."""
    bg = (np.full((30, 30, 3), 7, np.uint8), np.full((30, 30), 8000, np.uint16))
    rgb, depth = bg[0].copy(), bg[1].copy()
    rgb[2:6, 8:22], depth[2:6, 8:22] = 200, 2000  # the near robot's head ...
    rgb[20:28, 4:26], depth[20:28, 4:26] = 200, 2000  # ... and base
    rgb[9:17, 11:19], depth[9:17, 11:19] = 100, 5000  # the far robot, between them
    near, far = (4, 2, 26, 28), (10, 8, 20, 18)
    r, d = mask_others(rgb, depth, [near], bg, own_box=far)
    assert np.all(d[9:17, 11:19] == 5000) and np.all(r[9:17, 11:19] == 100)
    assert np.all(d[2:6, 8:22] == 8000) and np.all(d[20:28, 4:26] == 8000)
    # the near robot's own input: the far one inside its box is painted, its own pixels stay
    r, d = mask_others(rgb, depth, [far], bg, own_box=near)
    assert np.all(d[9:17, 11:19] == 8000) and np.all(d[20:28, 4:26] == 2000)


def test_median_background_ignores_passing_object_and_dropouts():
    frames = []
    for i in range(5):
        rgb = np.full((4, 4, 3), 50, np.uint8)
        d = np.full((4, 4), 3000, np.uint16)
        if i < 2:
            rgb[1, 1] = 250
            d[1, 1] = 1000
        d[2, 2] = 0 if i != 4 else 3000
        frames.append((rgb, d))
    rgb, d = median_background(frames)
    assert rgb[1, 1, 0] == 50 and d[1, 1] == 3000 and d[2, 2] == 3000
