import numpy as np
import pytest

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


def test_one_grammar_names_every_detector(tmp_path):
    from sanet.detection.base import DetectorSpec

    (tmp_path / "det").mkdir()
    det = str(tmp_path / "det")
    assert DetectorSpec.parse("gt") == DetectorSpec("gt")
    assert DetectorSpec.parse("mog2").short == "mog2"
    spec = DetectorSpec.parse(det)
    assert (spec.kind, spec.path, str(spec), spec.short) == (
        "checkpoint",
        tmp_path / "det",
        det,
        "det",
    )
    spec = DetectorSpec.parse("mog2+" + det)
    assert (spec.kind, str(spec), spec.short) == ("verified", "mog2+" + det, "mog2+det")
    with pytest.raises(FileNotFoundError, match="not 'gt', 'mog2', 'mog2\\+FOLDER'"):
        DetectorSpec.parse(str(tmp_path / "missing"))
    assert DetectorSpec.parse("mog2+gone", check=False).short == "mog2+gone"
