import numpy as np

from sanet.data.dataset import gt_boxes
from sanet.data.format import RecordingSet
from sanet.detection.base import GroundTruthDetector, label_boxes


def test_label_boxes_are_the_ground_truth_box_source(synthetic_dataset):
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    boxes, truth = label_boxes(ep), gt_boxes(ep)
    assert set(boxes) == set(truth) == {0, 1}
    for e in boxes:
        assert boxes[e].dtype == np.int64 and boxes[e].shape == (ep.num_frames, 4)
        np.testing.assert_array_equal(boxes[e], truth[e])


def test_ground_truth_replay_gives_the_label_boxes_with_expert_ids(synthetic_dataset):
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    det, boxes = GroundTruthDetector.for_episode(ep), label_boxes(ep)
    for t in range(ep.num_frames):
        dets = det.detect(ep.rgb(t), ep.depth_mm(t))
        assert [d.track_id for d in dets] == [e for e in sorted(boxes) if boxes[e][t, 0] >= 0]
        for d in dets:
            assert d.box == tuple(int(v) for v in boxes[d.track_id][t])
    det.reset()
    assert det.frame == 0
