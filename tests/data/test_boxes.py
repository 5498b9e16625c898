import numpy as np
import pytest

from conftest import DroppingDetector as Dropping
from sanet.data.boxes import box_source, detector_box_source
from sanet.data.dataset import SampleCache, build_cache, gt_boxes
from sanet.data.format import RecordingSet
from sanet.data.samples import SampleConfig
from sanet.detection.crop import CropConfig
from sanet.detection.tracking import TrackerConfig

CFG = SampleConfig(frame_size=(48, 64), crop=CropConfig(out_size=(30, 45)))


def test_box_source_marks_missing_frames_with_minus_one(synthetic_dataset):
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    stats = []
    det = Dropping(ep, drop_all={4}, drop_expert0={7})
    src = detector_box_source(det, TrackerConfig(coast_frames=0), stats=stats)
    boxes, truth = src(ep), gt_boxes(ep)
    assert set(boxes) == {0, 1} and boxes[0].shape == (ep.num_frames, 4)
    assert (boxes[0][4] == -1).all() and (boxes[1][4] == -1).all()
    assert (boxes[0][7] == -1).all() and (boxes[1][7] == truth[1][7]).all()
    keep = [t for t in range(ep.num_frames) if t not in (4, 7)]
    np.testing.assert_array_equal(boxes[0][keep], truth[0][keep])
    assert stats[0]["found"] == pytest.approx(1 - 3 / (2 * ep.num_frames))
    assert stats[0]["track_agreement"] == 1.0 and stats[0]["predicted"] == 0.0


def test_box_source_carries_a_missed_expert_at_its_tracks_prediction(synthetic_dataset):
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    stats = []
    src = detector_box_source(Dropping(ep, drop_all={4}, drop_expert0={7}), stats=stats)
    boxes, truth = src(ep), gt_boxes(ep)
    for e, t in ((0, 4), (1, 4), (0, 7)):  # predicted from the track's motion, near the truth
        assert (boxes[e][t] >= 0).all()
        assert np.abs(boxes[e][t] - truth[e][t]).max() <= 3
    assert stats[0]["found"] == 1.0
    assert stats[0]["predicted"] == pytest.approx(3 / (2 * ep.num_frames))


def test_box_source_feeds_build_cache_with_fewer_samples(tmp_path):
    from conftest import write_synthetic_dataset

    root = write_synthetic_dataset(tmp_path / "ds", episodes=2, frames=8)
    full = SampleCache(build_cache(root, CFG, progress=False))

    def src(ep):
        return detector_box_source(Dropping(ep, drop_all={5}), TrackerConfig(coast_frames=0))(ep)

    cache = SampleCache(build_cache(root, CFG, src, "dropping", progress=False))
    assert len(cache) == len(full) - 2 * 2  # frame 5 of both experts in both episodes
    assert 5 not in set(cache.meta[:, 1].tolist())

    def coasting(ep):  # the default tracker carries both experts through frame 5
        return detector_box_source(Dropping(ep, drop_all={5}))(ep)

    cache = SampleCache(build_cache(root, CFG, coasting, "dropping-coast", progress=False))
    assert len(cache) == len(full)


def test_box_source_specs(synthetic_dataset):
    src, name = box_source("gt")
    assert src is gt_boxes and name == "gt"
    src, name = box_source("mog2")
    assert name.startswith("mog2-")
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    assert set(src(ep)) == {0, 1}
    with pytest.raises(FileNotFoundError):
        box_source("/nonexistent/detector")
