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
