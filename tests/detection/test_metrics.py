import numpy as np
import pytest

from sanet.detection.base import Detection, GroundTruthDetector, box_iou
from sanet.detection.metrics import FrameTruth, average_precision, match_frame, operating_point


def truth(boxes, ignore=None):
    b = np.array(boxes, float).reshape(-1, 4)
    return FrameTruth(b, np.zeros(len(b), bool) if ignore is None else np.array(ignore))


def test_box_iou_known_values():
    a = np.array([[0, 0, 10, 10]])
    b = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30]])
    np.testing.assert_allclose(box_iou(a, b), [[1.0, 50 / 150, 0.0]])
    assert box_iou(np.zeros((0, 4)), b).shape == (0, 3)


def test_ap_of_hand_made_ranking():
    # two objects; ranked TP (0.9), FP (0.8), TP (0.7):
    # precision 1, 1/2, 2/3 at recall 1/2, 1/2, 1 -> AP = 0.5 * 1 + 0.5 * 2/3
    gt = truth([[0, 0, 10, 10], [50, 50, 60, 60]])
    pred = np.array([[0, 0, 10, 10], [100, 100, 110, 110], [51, 50, 61, 60]], float)
    scores = np.array([0.9, 0.8, 0.7])
    assert average_precision([(pred, scores)], [gt]) == pytest.approx(0.5 + 0.5 * 2 / 3)


def test_ap_duplicates_are_false_positives_and_order_matters():
    gt = truth([[0, 0, 10, 10]])
    pred = np.array([[0, 0, 10, 10], [0, 0, 10, 10]], float)
    # the duplicate ranks below the hit: AP 1; above it (an FP first): AP 1/2
    assert average_precision([(pred, np.array([0.9, 0.5]))], [gt]) == pytest.approx(1.0)
    far = np.array([[30, 30, 40, 40], [0, 0, 10, 10]], float)
    assert average_precision([(far, np.array([0.9, 0.5]))], [gt]) == pytest.approx(0.5)


def test_ap_over_frames_and_misses():
    # frame 1: hit at 0.6; frame 2: object missed entirely -> recall tops at 1/2
    f1, f2 = truth([[0, 0, 10, 10]]), truth([[0, 0, 10, 10]])
    preds = [(np.array([[0, 0, 10, 10]], float), np.array([0.6])), (np.zeros((0, 4)), np.zeros(0))]
    assert average_precision(preds, [f1, f2]) == pytest.approx(0.5)


def test_ignored_boxes_neither_reward_nor_punish():
    gt = truth([[0, 0, 10, 10], [50, 50, 60, 60]], ignore=[False, True])
    pred = np.array([[50, 50, 60, 60], [0, 0, 10, 10]], float)
    outcome, _ = match_frame(pred, np.array([0.9, 0.8]), gt)
    assert outcome.tolist() == [-1, 1]
    assert average_precision([(pred, np.array([0.9, 0.8]))], [gt]) == pytest.approx(1.0)
    assert np.isnan(average_precision([(pred, np.ones(2))], [truth([])]))


def test_operating_point_iou_and_threshold():
    gt = truth([[0, 0, 10, 10], [50, 50, 60, 60]])
    pred = np.array([[0, 0, 10, 10], [55, 50, 65, 60], [80, 80, 90, 90]], float)
    op = operating_point([(pred, np.array([0.9, 0.3, 0.8]))], [gt], score_threshold=0.5)
    assert op == {"precision": 0.5, "recall": 0.5, "mean_iou": 1.0}
    op = operating_point([(pred, np.array([0.9, 0.9, 0.1]))], [gt], score_threshold=0.5)
    assert op["recall"] == 0.5 and op["precision"] == 0.5  # IoU 1/3 < 0.5: no match


def test_ground_truth_detector_replays_and_rewinds():
    boxes = {0: np.array([[1, 2, 5, 6], [-1, -1, -1, -1]]), 1: np.array([[7, 7, 9, 9]] * 2)}
    det = GroundTruthDetector(boxes, {0: np.array([1.0, 0]), 1: np.array([0.1, 1.0])}, 0.25)
    assert det.detect(None, None) == [Detection(1, 2, 5, 6, 1.0, 0)]
    assert det.detect(None, None) == [Detection(7, 7, 9, 9, 1.0, 1)]
    assert det.detect(None, None) == []  # past the end
    det.reset()
    assert len(det.detect(None, None)) == 1


def test_detection_rejects_empty_box():
    with pytest.raises(ValueError, match="empty"):
        Detection(5, 5, 5, 9)
    assert Detection.from_box((1.2, 2.7, 3.1, 3.0)).box == (1, 2, 4, 3)


def test_ap_per_size_bucket_on_hand_made_boxes():
    from sanet.detection.metrics import SIZE_BUCKETS

    # a far robot 20 px tall (found), a middle one 40 px (missed), a near one 80 px (found)
    gt = truth([[0, 0, 10, 20], [50, 0, 70, 40], [100, 0, 140, 80]])
    pred = np.array([[0, 0, 10, 20], [100, 0, 140, 80], [200, 0, 210, 18]], float)
    scores = np.array([0.9, 0.8, 0.95])  # the best-scored box is a 18 px false positive
    ap = {n: average_precision([(pred, scores)], [gt], 0.5, (lo, hi)) for n, lo, hi in SIZE_BUCKETS}
    # under 30: FP (0.95) then TP (0.9): precision 1/2 at recall 1 -> AP 0.5
    assert ap["under30"] == pytest.approx(0.5)
    assert ap["30to60"] == 0.0  # its one robot missed; the 80 px hit is ignored there
    assert ap["over60"] == pytest.approx(1.0)  # the small FP is outside this bucket: ignored
    # overall: FP, TP, TP of 3: precision 1/2, 2/3 at recall 1/3, 2/3; the envelope takes
    # 2/3 for both steps -> AP 4/9
    assert average_precision([(pred, scores)], [gt]) == pytest.approx(4 / 9)
    assert np.isnan(average_precision([(pred, scores)], [truth([[0, 0, 5, 5]])], 0.5, (60, 1e9)))


def test_false_positives_per_frame_and_on_distractors():
    from sanet.detection.metrics import false_positives

    gt = [truth([[0, 0, 10, 20]]), truth([[0, 0, 10, 20], [50, 50, 60, 60]], ignore=[False, True])]
    person = [np.array([[100, 0, 120, 60]], float), np.zeros((0, 4))]
    # frame 1: a hit, a box on the person, a box elsewhere, one under the operating threshold;
    # frame 2: a box on the ignored (barely visible) expert, which is no false positive
    boxes = np.array([[0, 0, 10, 20], [102, 5, 118, 40], [200, 200, 210, 210], [300, 0, 310, 9]])
    preds = [
        (boxes, np.array([0.9, 0.8, 0.7, 0.2])),
        (np.array([[50, 50, 60, 60]], float), np.array([0.9])),
    ]
    fp = false_positives(preds, gt, 0.5, person)
    assert fp == {"fp_per_frame": 1.0, "fp_distractor_per_frame": 0.5}
    assert false_positives(preds, gt, 0.75) == {"fp_per_frame": 0.5}


def test_distractor_boxes_find_what_moves_and_is_no_expert(tmp_path):
    from sanet.data.format import CameraInfo, EpisodeWriter, RecordingSet, open_for_writing
    from sanet.detection.metrics import distractor_boxes
    from sanet.tasks import PATROL

    open_for_writing(tmp_path / "ds", {"task": PATROL.to_dict(), "seed": 0}, resume=False)
    w = EpisodeWriter(tmp_path / "ds", 0)
    bg_rgb, bg_depth = np.full((48, 64, 3), 60, np.uint8), np.full((48, 64), 5000, np.uint16)
    w.write_background(bg_rgb, bg_depth)
    depth, mask = bg_depth.copy(), np.zeros((48, 64), np.uint8)
    depth[10:30, 5:15] = 2000  # an expert
    mask[10:30, 5:15] = 1
    depth[2:40, 40:50] = 1500  # a person: nearer than the background, in no expert's mask
    depth[45, 30] = 1000  # one noisy pixel
    w.write_frame(0, bg_rgb, depth, mask)
    eye = np.eye(4).tolist()
    cam = CameraInfo(64, 48, 50.0, 50.0, 32, 24, T_world_camera=eye, observer_cell=[0, 0])
    w.finish(cam, [], {"frames": 1})
    ep = RecordingSet(tmp_path / "ds").episodes()[0]
    np.testing.assert_array_equal(distractor_boxes(ep, 0), [[40, 2, 50, 40]])


def test_static_distractor_boxes_project_the_recorded_cells():
    from types import SimpleNamespace

    from sanet.data.format import CameraInfo
    from sanet.detection.metrics import static_distractor_boxes
    from sanet.tasks import PATROL

    cx, cy = PATROL.cell_center((6, 2))
    # 0.75 m above the floor, 2 m before the cell's centre, looking along world +x
    T = np.array([[0, 0, 1, cx - 2.0], [-1, 0, 0, cy], [0, -1, 0, 0.75], [0, 0, 0, 1]], float)
    cam = CameraInfo(320, 240, 200.0, 200.0, 160, 120, T.tolist(), [0, 0])
    boxes = [{"cell": [6, 2], "size": [0.2, 0.2, 0.3]}, {"cell": [0, 2], "size": [0.2, 0.2, 0.3]}]
    ep = SimpleNamespace(camera=cam, info={"boxes": boxes})
    (region,) = static_distractor_boxes(ep, PATROL)  # the second box is behind the camera
    x1, y1, x2, y2 = region
    assert (x1 + x2) / 2 == pytest.approx(160)  # centred: the cell is on the optical axis
    assert y2 == pytest.approx(120 + 200 * 0.75 / (2.0 - 0.25))  # the floor at the near edge
    assert y1 == pytest.approx(120 + 200 * (0.75 - 0.3) / (2.0 + 0.25))  # its top, far edge
    assert static_distractor_boxes(SimpleNamespace(camera=cam, info={}), PATROL).shape == (0, 4)
