import numpy as np
import pytest

from sanet.data.format import RecordingSet
from sanet.detection.base import box_iou
from sanet.detection.metrics import evaluate_detector
from sanet.detection.mog2 import BackgroundSubtractionDetector, MOG2Config


def scene(t, rng, h=60, w=80, objects=((5, 10, 2, 1500, (200, 40, 40)),)):
    """A noisy static background with square objects (x0, y, speed px/frame, depth mm, colour)."""
    rgb = np.clip(rng.normal(90, 2, (h, w, 3)), 0, 255).astype(np.uint8)
    depth = np.full((h, w), 5000, np.uint16)
    boxes = []
    for x0, y, v, d, colour in sorted(objects, key=lambda o: -o[3]):  # far ones first
        x = x0 + v * t
        rgb[y : y + 14, x : x + 14] = colour
        depth[y : y + 14, x : x + 14] = d
        boxes.append((x, y, x + 14, y + 14))
    return rgb, depth, boxes


def test_finds_the_moving_squares_of_the_synthetic_set(synthetic_dataset):
    eps = RecordingSet(synthetic_dataset).episodes()[:3]
    m = evaluate_detector(BackgroundSubtractionDetector(MOG2Config(min_area=20)), eps, 0.0)
    assert m["ap50"] > 0.95 and m["recall"] > 0.95 and m["mean_iou"] > 0.9


def test_warm_up_without_background_then_detects():
    rng = np.random.default_rng(0)
    det = BackgroundSubtractionDetector(MOG2Config(warmup_frames=10, min_area=30, use_depth=False))
    det.reset()  # no stored background: learn it from the first frames
    found = []
    for t in range(14):  # the square moves 4 px a frame: each pixel mostly free in warm-up
        rgb, depth, boxes = scene(t, rng, objects=((2, 10, 4, 1500, (200, 40, 40)),))
        found.append((det.detect(rgb, depth), boxes))
    assert all(d == [] for d, _ in found[:10])  # warm-up frames give nothing, not noise
    for dets, boxes in found[12:]:
        assert len(dets) == 1
        assert max(abs(a - b) for a, b in zip(dets[0].box, boxes[0], strict=True)) <= 2


@pytest.mark.parametrize("rate", [None, 0.1])
def test_seeded_background_keeps_a_stopped_expert(rate):
    rng = np.random.default_rng(1)
    bg_rgb = np.clip(rng.normal(90, 2, (60, 80, 3)), 0, 255).astype(np.uint8)
    det = BackgroundSubtractionDetector(
        MOG2Config(min_area=30, use_depth=False, learning_rate=rate)
    )
    det.reset((bg_rgb, np.full((60, 80), 5000, np.uint16)))
    for _ in range(40):  # the expert never moves
        rgb, depth, _ = scene(0, rng, objects=((30, 20, 0, 1500, (200, 40, 40)),))
        dets = det.detect(rgb, depth)
    if rate is None:  # frozen background (the default once seeded)
        assert len(dets) == 1 and box_iou([dets[0].box], [(30, 20, 44, 34)])[0, 0] > 0.85
    else:  # a learning background absorbs it: the reason for freezing
        assert dets == []


@pytest.mark.parametrize("use_depth", [True, False])
def test_depth_splits_touching_experts_at_different_distances(use_depth):
    rng = np.random.default_rng(2)
    objs = ((20, 20, 0, 1500, (200, 40, 40)), (30, 24, 0, 3000, (40, 200, 40)))
    bg = scene(0, rng, objects=())
    det = BackgroundSubtractionDetector(MOG2Config(min_area=20, use_depth=use_depth))
    det.reset(bg[:2])
    rgb, depth, boxes = scene(0, rng, objects=objs)
    dets = det.detect(rgb, depth)
    if use_depth:
        assert len(dets) == 2  # the far one partly hidden; closing may add a pixel
        iou = box_iou(
            np.array([d.box for d in dets]), np.array([(20, 20, 34, 34), (30, 24, 44, 38)])
        )
        assert iou[0, 0] > 0.85 and iou[1, 1] > 0.85
    else:
        assert len(dets) == 1  # colour alone merges the two blobs


def test_depth_difference_finds_a_colour_camouflaged_expert():
    rng = np.random.default_rng(3)
    bg = scene(0, rng, objects=())
    det = BackgroundSubtractionDetector(MOG2Config(min_area=20))
    det.reset(bg[:2])
    rgb, depth, _ = scene(0, rng, objects=((30, 20, 0, 2000, (90, 90, 90)),))  # background colour
    assert [d.box for d in det.detect(rgb, depth)] == [(30, 20, 44, 34)]


def test_config_validation():
    with pytest.raises(ValueError, match="learning_rate"):
        MOG2Config(learning_rate=2.0)
    with pytest.raises(ValueError, match="var_threshold"):
        MOG2Config(var_threshold=0)


def test_with_a_calibration_the_floor_is_never_an_expert():
    """A camera 5 m up looking straight down: every pixel's height is 5 m - depth. A patch
    0.3 m above the floor is floor at floor_height 0.5; one 1 m up is an expert; so is the
    first without the calibration."""
    from sanet.data.format import CameraInfo

    rng = np.random.default_rng(4)
    T = [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 5.0], [0, 0, 0, 1]]
    cam = CameraInfo(80, 60, 50.0, 50.0, 39.5, 29.5, T, [0, 0])
    bg = scene(0, rng, objects=())
    objs = ((10, 20, 0, 4700, (200, 40, 40)), (50, 20, 0, 4000, (40, 200, 40)))
    rgb, depth, _ = scene(0, rng, objects=objs)
    det = BackgroundSubtractionDetector(MOG2Config(min_area=20, floor_height=0.5))
    det.reset(bg[:2])
    assert len(det.detect(rgb, depth)) == 2
    det.set_camera(cam)
    assert [d.box for d in det.detect(rgb, depth)] == [(50, 20, 64, 34)]
    det.set_camera(None)
    assert len(det.detect(rgb, depth)) == 2


def test_colour_without_depth_counts_only_beside_depth_backed_foreground():
    """A colour change where the frame has no depth reading (a shadow on a far wall, beyond
    the sensor's range) is no expert; an expert's own dropout pixels stay part of it."""
    rng = np.random.default_rng(5)
    bg = scene(0, rng, objects=())
    rgb, depth, _ = scene(0, rng, objects=((10, 20, 0, 2000, (200, 40, 40)),))
    rgb[20:34, 50:64] = (150, 110, 60)  # a lighting change, no depth there
    depth[20:34, 50:64] = 0
    holes = rng.random((14, 14)) < 0.4  # the expert loses 40 % of its depth readings
    depth[20:34, 10:24][holes] = 0
    det = BackgroundSubtractionDetector(MOG2Config(min_area=20))
    det.reset(bg[:2])
    assert [d.box for d in det.detect(rgb, depth)] == [(10, 20, 24, 34)]
    plain = BackgroundSubtractionDetector(MOG2Config(min_area=20, colour_reach=0))
    plain.reset(bg[:2])
    assert len(plain.detect(rgb, depth)) == 2


def test_with_a_calibration_a_floating_part_joins_the_robot_beneath_it():
    """A camera 1 m up looking along the floor. Robot A: a base on the floor and, 9 px above
    it (more than the image rule's gap), its camera head 0.9-1.2 m up on a mast the
    morphology removed: one expert with the calibration, two without. A floating part 3 m
    nearer than the base beneath it in the image (floor positions 3 m apart) stays apart."""
    from sanet.data.format import CameraInfo

    rng = np.random.default_rng(6)
    T = [[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 1.0], [0, 0, 0, 1]]
    cam = CameraInfo(80, 60, 50.0, 50.0, 39.5, 29.5, T, [0, 0])
    bg_rgb = np.clip(rng.normal(90, 2, (60, 80, 3)), 0, 255).astype(np.uint8)
    bg_depth = np.full((60, 80), 8000, np.uint16)
    rgb, depth = bg_rgb.copy(), bg_depth.copy()
    parts = (  # rows, cols, depth mm, colour
        ((41, 46), (20, 36), 3000, (200, 40, 40)),  # A's base, 0.07-0.31 m up
        ((26, 32), (24, 30), 3100, (60, 60, 200)),  # A's head, 0.9-1.2 m up
        ((34, 38), (58, 72), 6000, (40, 200, 40)),  # B's base, far, 0.1-0.46 m up
        ((20, 25), (61, 67), 3000, (200, 200, 40)),  # something floating 3 m nearer
    )
    for (r0, r1), (c0, c1), d, colour in parts:
        rgb[r0:r1, c0:c1], depth[r0:r1, c0:c1] = colour, d
    det = BackgroundSubtractionDetector(MOG2Config(min_area=20, min_part_area=8))
    det.reset((bg_rgb, bg_depth))
    assert len(det.detect(rgb, depth)) == 4
    det.set_camera(cam)
    boxes = sorted(d.box for d in det.detect(rgb, depth))
    assert boxes == [(20, 26, 36, 46), (58, 34, 72, 38), (61, 20, 67, 25)]
    det = BackgroundSubtractionDetector(MOG2Config(min_area=20, group_reach=0.05))
    det.reset((bg_rgb, bg_depth))
    det.set_camera(cam)
    assert len(det.detect(rgb, depth)) == 4  # A's head 0.13 m from its base: beyond reach
