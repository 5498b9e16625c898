import numpy as np
import pytest

from sanet.data.dataset import SampleCache, build_cache, gt_boxes
from sanet.data.format import RecordingSet
from sanet.data.samples import SampleConfig
from sanet.detection.base import Detection, GroundTruthDetector
from sanet.detection.crop import CropConfig
from sanet.detection.source import (
    ExpertStream,
    box_source,
    detector_box_source,
    expert_boxes,
    expert_inputs,
)

CFG = SampleConfig(frame_size=(48, 64), crop=CropConfig(out_size=(30, 45)))


class Dropping:
    """The ground-truth replay with chosen frames missing (all, or one expert's box)."""

    def __init__(self, episode, drop_all=(), drop_expert0=()):
        self.gt = GroundTruthDetector.for_episode(episode)
        self.drop_all, self.drop0 = set(drop_all), set(drop_expert0)

    def reset(self, background=None):
        self.gt.reset()

    def detect(self, rgb, depth):
        t = self.gt.frame
        dets = [d.with_track(None) for d in self.gt.detect(rgb, depth)]  # no cheating on ids
        if t in self.drop_all:
            return []
        if t in self.drop0:
            return dets[1:]
        return dets


def test_box_source_marks_missing_frames_with_minus_one(synthetic_dataset):
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    stats = []
    src = detector_box_source(Dropping(ep, drop_all={4}, drop_expert0={7}), stats=stats)
    boxes, truth = src(ep), gt_boxes(ep)
    assert set(boxes) == {0, 1} and boxes[0].shape == (ep.num_frames, 4)
    assert (boxes[0][4] == -1).all() and (boxes[1][4] == -1).all()
    assert (boxes[0][7] == -1).all() and (boxes[1][7] == truth[1][7]).all()
    keep = [t for t in range(ep.num_frames) if t not in (4, 7)]
    np.testing.assert_array_equal(boxes[0][keep], truth[0][keep])
    assert stats[0]["found"] == pytest.approx(1 - 3 / (2 * ep.num_frames))
    assert stats[0]["track_agreement"] == 1.0


def test_box_source_feeds_build_cache_with_fewer_samples(tmp_path):
    from conftest import write_synthetic_dataset

    root = write_synthetic_dataset(tmp_path / "ds", episodes=2, frames=8)
    full = SampleCache(build_cache(root, CFG, progress=False))

    def src(ep):
        return detector_box_source(Dropping(ep, drop_all={5}))(ep)

    cache = SampleCache(build_cache(root, CFG, src, "dropping", progress=False))
    assert len(cache) == len(full) - 2 * 2  # frame 5 of both experts in both episodes
    assert 5 not in set(cache.meta[:, 1].tolist())


def test_wrong_boxes_are_not_given_to_an_expert():
    # a detection far from every labelled box is nobody's: -1, not a made-up box
    gt = {0: np.array([[10, 10, 20, 20]] * 2), 1: np.array([[-1, -1, -1, -1]] * 2)}
    tracked = [[Detection(40, 40, 50, 50, 0.9, 0)], []]
    boxes, stats = expert_boxes(tracked, gt, 2)
    assert (boxes[0] == -1).all() and (boxes[1] == -1).all() and stats["found"] == 0.0


def test_expert_inputs_mask_the_others_and_empty_frames_are_not_found(synthetic_dataset):
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    frames = [(ep.rgb(t), ep.depth_mm(t)) for t in range(3)]
    gt = GroundTruthDetector.for_episode(ep)
    dets = [gt.detect(*f) for f in frames]
    bg = ep.background()
    inputs = expert_inputs(frames, dets, bg, CFG)
    assert [x.track_id for x in inputs] == [0, 1]
    # expert 0's full frame no longer shows expert 1: its box is background there
    x1, y1, x2, y2 = dets[-1][1].box
    assert (inputs[0].sample["frame_rgb"][y1:y2, x1:x2] == bg[0][y1:y2, x1:x2]).all()
    assert not (inputs[1].sample["frame_rgb"][y1:y2, x1:x2] == bg[0][y1:y2, x1:x2]).all()
    assert inputs[0].sample["crop_rgb"].shape == (3, 30, 45, 3)
    # no expert in the last frame: an empty result, not a crash or a guess
    assert expert_inputs(frames, [dets[0], dets[1], []], bg, CFG) == []


def test_stream_reports_not_found_until_an_expert_is_seen(synthetic_dataset):
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    stream = ExpertStream(Dropping(ep, drop_all={3}), CFG, background=ep.background())
    results = [stream.step(ep.rgb(t), ep.depth_mm(t)) for t in range(6)]
    assert [r.found for r in results] == [False, False, True, False, True, True]
    assert results[3].inputs == [] and results[3].detections == []
    ids = {x.track_id for r in results for x in r.inputs}
    assert len(ids) == 2  # the tracker kept both experts' ids through the empty frame


def test_box_source_specs(synthetic_dataset):
    src, name = box_source("gt")
    assert src is gt_boxes and name == "gt"
    src, name = box_source("mog2")
    assert name.startswith("mog2-")
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    assert set(src(ep)) == {0, 1}
    with pytest.raises(FileNotFoundError):
        box_source("/nonexistent/detector")


def test_stream_without_a_background_learns_one_first(synthetic_dataset):
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    stream = ExpertStream(Dropping(ep), CFG, warmup_frames=5)
    results = [stream.step(ep.rgb(t), ep.depth_mm(t)) for t in range(7)]
    assert [r.found for r in results] == [False] * 4 + [True] * 3  # nothing until it has one
    assert stream.background is not None and len(results[-1].inputs) == 2
    no_mask = SampleConfig(frame_size=(48, 64), crop=CFG.crop, mask_others=False)
    stream = ExpertStream(Dropping(ep), no_mask)  # masking off: no background needed
    assert [stream.step(ep.rgb(t), ep.depth_mm(t)).found for t in range(3)] == [False, False, True]
