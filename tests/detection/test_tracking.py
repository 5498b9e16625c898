import numpy as np
import pytest

from sanet.detection.base import Detection
from sanet.detection.tracking import IoUTracker, TrackerConfig, track_episode


def box(x, y, w=20, h=20):
    return Detection(int(x), int(y), int(x) + w, int(y) + h)


def crossing(frames=30, speed=4, merge=False, gap=(), dy=2):
    """Expert A moves right, B left, ``dy`` px apart vertically; they overlap mid-way.

    Returns per frame the detections and, for each detection, which expert it is
    (or "AB" for a merged box). ``merge``: overlapping boxes come as one union box.
    ``gap``: frames in which nothing is detected.
    """
    dets, who = [], []
    for t in range(frames):
        a, b = box(10 + speed * t, 50), box(130 - speed * t, 50 + dy)
        if t in gap:
            d, w = [], []
        elif merge and a.x2 > b.x1 and b.x2 > a.x1:
            d = [Detection(min(a.x1, b.x1), a.y1, max(a.x2, b.x2), b.y2)]
            w = ["AB"]
        else:
            d, w = ([b, a], ["B", "A"]) if t % 2 else ([a, b], ["A", "B"])  # order must not matter
        dets.append(d)
        who.append(w)
    return dets, who


def ids_of(tracked, who, expert):
    return [
        d.track_id
        for ds, ws in zip(tracked, who, strict=True)
        for d, w in zip(ds, ws, strict=True)
        if w == expert
    ]


@pytest.mark.parametrize("merge", [False, True])
def test_ids_survive_a_crossing(merge):
    dets, who = crossing(merge=merge)
    tracked = track_episode(dets)
    a, b = ids_of(tracked, who, "A"), ids_of(tracked, who, "B")
    assert len(set(a)) == 1 and len(set(b)) == 1 and a[0] != b[0]
    # frames before and after the crossing both present
    assert len(a) >= 20 if merge else len(a) == 30


def test_plain_iou_tracking_swaps_ids_in_the_merged_crossing():
    # the control for the test above: without the motion model the merged crossing is
    # lost (two separate boxes of equal size are matched right by the Hungarian step alone)
    dets, who = crossing(merge=True)
    tracked = track_episode(dets, TrackerConfig(constant_velocity=False))
    a, b = ids_of(tracked, who, "A"), ids_of(tracked, who, "B")
    assert len(set(a)) > 1 or len(set(b)) > 1 or a[0] == b[-1]


def test_fast_crossing_with_merged_boxes():
    dets, who = crossing(speed=10, frames=14, merge=True)
    tracked = track_episode(dets)
    assert len(set(ids_of(tracked, who, "A"))) == 1 and len(set(ids_of(tracked, who, "B"))) == 1


def test_ids_survive_a_short_gap_and_die_after_a_long_one():
    dets, who = crossing(frames=12, gap=(3, 4, 5))
    tracked = track_episode(dets, TrackerConfig(max_missed=3))
    assert len(set(ids_of(tracked, who, "A"))) == 1
    tracked = track_episode(dets, TrackerConfig(max_missed=2))
    a = ids_of(tracked, who, "A")
    assert len(set(a)) == 2  # died in the gap, reborn after it


def test_birth_of_a_new_expert_and_empty_frames():
    tr = IoUTracker()
    assert tr.update([]) == []
    first = tr.update([box(0, 0)])
    second = tr.update([box(1, 0), box(100, 100)])
    assert first[0].track_id == second[0].track_id == 0 and second[1].track_id == 1


def test_config_validation():
    with pytest.raises(ValueError, match="iou_threshold"):
        TrackerConfig(iou_threshold=0.0)
    with pytest.raises(ValueError, match="max_missed"):
        TrackerConfig(max_missed=-1)


def test_crossing_is_hard_for_plain_iou():
    # sanity check of the fixture: at the crossing, each box overlaps the other's
    # previous position more than 0.2 IoU, so the test above can fail
    from sanet.detection.base import box_iou

    dets, _ = crossing()
    t = next(t for t, d in enumerate(dets) if box_iou([d[0].box], [d[1].box])[0, 0] > 0.5)
    prev = np.array([x.box for x in dets[t - 1]])
    assert (box_iou(prev, np.array([x.box for x in dets[t]])) > 0.2).all()


def test_a_confirmed_track_is_reported_at_its_prediction_for_coast_frames():
    # A moves right 4 px a frame; its detector misses frames 5, 6 and 7
    dets, who = crossing(frames=10, gap=(5, 6, 7))
    dets = [
        [d for d, w in zip(ds, ws, strict=True) if w == "A"]
        for ds, ws in zip(dets, who, strict=True)
    ]
    tracked = track_episode(dets, TrackerConfig(coast_frames=2), image_size=(200, 200))
    for t in (5, 6):  # carried at the constant-velocity prediction, flagged
        (p,) = tracked[t]
        assert p.predicted and p.track_id == tracked[4][0].track_id
        assert p.box == (10 + 4 * t, 50, 30 + 4 * t, 70)
    assert tracked[7] == []  # coast_frames over
    assert not tracked[8][0].predicted and tracked[8][0].track_id == tracked[4][0].track_id
    # detections only without an image size (the detector's metrics, the teacher's labels)
    assert [len(d) for d in track_episode(dets, TrackerConfig(coast_frames=2))][5:8] == [0, 0, 0]


def test_no_prediction_for_an_unconfirmed_track_or_one_leaving_the_image():
    tr = IoUTracker(TrackerConfig(min_hits=3))
    tr.update([box(0, 0)], (100, 100))
    assert tr.update([], (100, 100)) == []  # one hit: not confirmed
    tr = IoUTracker()
    for x in (60, 70, 80):  # moving right 10 px a frame toward the right edge at 100
        tr.update([box(x, 0)], (100, 100))
    (p,) = tr.update([], (100, 100))
    assert p.predicted and p.box == (90, 0, 100, 20)  # clipped: half inside
    assert tr.update([], (100, 100)) == []  # 100..120: outside


def test_coast_frames_validation():
    with pytest.raises(ValueError, match="coast_frames"):
        TrackerConfig(coast_frames=-1)
    with pytest.raises(ValueError, match="occluded_cover"):
        TrackerConfig(occluded_cover=0.0)
    with pytest.raises(ValueError, match="min_hits"):
        TrackerConfig(min_hits=0)


def test_an_expert_hidden_behind_another_is_carried_while_it_is_covered():
    # a far, small, still robot (A); a near, large one (B) drives left in front of it, and
    # from frame 3 the detector sees only B, whose box then holds A's prediction
    a = box(100, 50, w=16, h=22)
    bx = [115, 110, 105, 100, 95, 90, 90, 90, 90]
    dets = [
        [a, box(x, 45, w=40, h=50)] if t < 3 else [box(x, 45, w=40, h=50)] for t, x in enumerate(bx)
    ]
    tracked = track_episode(dets, TrackerConfig(coast_frames=2), image_size=(200, 200))
    hidden = [[d for d in ds if d.predicted] for ds in tracked[3:]]
    assert all(len(h) == 1 and h[0].box == a.box for h in hidden)
    assert {h[0].track_id for h in hidden} == {tracked[0][0].track_id}
    # B elsewhere: A is not covered, only coast_frames are reported
    far = [[a, box(10, 10, w=40, h=50)] if t < 3 else [box(10, 10, w=40, h=50)] for t in range(9)]
    tracked = track_episode(far, TrackerConfig(coast_frames=2), image_size=(200, 200))
    assert [sum(d.predicted for d in ds) for ds in tracked[3:]] == [1, 1, 0, 0, 0, 0]


def test_no_predicted_box_where_a_new_track_overlaps_it():
    # the expert is found again, under a new track (a jump its track could not follow):
    # it is reported once, as the detection
    dets = [[box(10, 10)]] * 3 + [[box(24, 10)]]
    tracked = track_episode(dets, TrackerConfig(iou_threshold=0.5), image_size=(100, 100))
    assert [d.predicted for d in tracked[3]] == [False]
    assert tracked[3][0].track_id != tracked[0][0].track_id


def test_a_low_scored_candidate_continues_a_confirmed_track_but_never_starts_one():
    tr = IoUTracker()
    weak = Detection(12, 10, 32, 30, score=0.3)
    assert tr.update([], (100, 100), [weak]) == []  # no track to continue: dropped
    ids = [tr.update([box(10 + 2 * t, 10)], (100, 100))[0].track_id for t in range(3)]
    (d,) = tr.update([], (100, 100), [Detection(16, 10, 36, 30, score=0.3)])
    assert d.track_id == ids[0] and not d.predicted and d.score == 0.3
    assert tr.tracks[0].missed == 0  # an observation, not a coast


def test_candidates_from_a_trained_detectors_operating_point():
    from types import SimpleNamespace

    from sanet.detection.tracking import enable_candidates, split_candidates

    det = SimpleNamespace(config=SimpleNamespace(score_threshold=0.6), min_score=0.6)
    assert enable_candidates(det, TrackerConfig()) == 0.6 and det.min_score == 0.3
    high, low = split_candidates([box(0, 0), Detection(0, 0, 5, 5, score=0.4)], 0.6)
    assert [d.score for d in high] == [1.0] and [d.score for d in low] == [0.4]
    mog2 = SimpleNamespace(config=SimpleNamespace(min_score=0.2))  # no operating point
    assert enable_candidates(mog2, TrackerConfig()) is None
    assert split_candidates([box(0, 0)], None) == ([box(0, 0)], [])
    off = SimpleNamespace(config=SimpleNamespace(score_threshold=0.6), min_score=0.6)
    assert enable_candidates(off, TrackerConfig(candidate_fraction=0.0)) is None
    assert off.min_score == 0.6
