"""The live front end: per-expert inputs, masking, not-found frames, a learnt background."""

from conftest import DroppingDetector as Dropping
from sanet.data.format import RecordingSet
from sanet.data.samples import SampleConfig
from sanet.detection.base import GroundTruthDetector
from sanet.detection.crop import CropConfig
from sanet.detection.tracking import TrackerConfig
from sanet.runtime.front import ExpertStream, expert_inputs

CFG = SampleConfig(frame_size=(48, 64), crop=CropConfig(out_size=(30, 45)))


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
    no_coast = TrackerConfig(coast_frames=0)
    stream = ExpertStream(Dropping(ep, drop_all={3}), CFG, ep.background(), no_coast)
    results = [stream.step(ep.rgb(t), ep.depth_mm(t)) for t in range(6)]
    assert [r.found for r in results] == [False, False, True, False, True, True]
    assert results[3].inputs == [] and results[3].detections == []
    ids = {x.track_id for r in results for x in r.inputs}
    assert len(ids) == 2  # the tracker kept both experts' ids through the empty frame


def test_a_missed_frame_of_confirmed_tracks_is_recognised_at_their_predictions(synthetic_dataset):
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    stream = ExpertStream(Dropping(ep, drop_all={3}), CFG, background=ep.background())
    results = [stream.step(ep.rgb(t), ep.depth_mm(t)) for t in range(6)]
    assert [r.found for r in results] == [False, False, True, True, True, True]
    assert [x.predicted for x in results[3].inputs] == [True, True]
    assert not any(x.predicted for r in results[4:] for x in r.inputs)
    assert {x.track_id for x in results[3].inputs} == {x.track_id for x in results[2].inputs}
    # never more experts than the observed-robot count: detections first
    one = ExpertStream(Dropping(ep, drop_expert0={3}), CFG, ep.background(), max_experts=1)
    results = [one.step(ep.rgb(t), ep.depth_mm(t)) for t in range(4)]
    assert [x.predicted for x in results[3].inputs] == [False]


def test_stream_without_a_background_learns_one_first(synthetic_dataset):
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    stream = ExpertStream(Dropping(ep), CFG, warmup_frames=5)
    results = [stream.step(ep.rgb(t), ep.depth_mm(t)) for t in range(7)]
    assert [r.found for r in results] == [False] * 4 + [True] * 3  # nothing until it has one
    assert stream.background is not None and len(results[-1].inputs) == 2
    no_mask = SampleConfig(frame_size=(48, 64), crop=CFG.crop, mask_others=False)
    stream = ExpertStream(Dropping(ep), no_mask)  # masking off: no background needed
    assert [stream.step(ep.rgb(t), ep.depth_mm(t)).found for t in range(3)] == [False, False, True]
