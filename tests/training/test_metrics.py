"""Segment scores of per-frame labels: golden cases small enough to count by hand."""

from __future__ import annotations

import numpy as np
import pytest

from sanet.training.metrics import segment_scores, sequences


def one_track(y, pred, frames=None):
    y, pred = np.asarray(y), np.asarray(pred)
    frames = np.arange(len(y)) if frames is None else np.asarray(frames)
    return segment_scores(y, pred, np.zeros((len(y), 2), int), frames)


def test_a_perfect_prediction_scores_one_everywhere():
    s = one_track([0, 0, 0, 1, 1, 2, 2, 2], [0, 0, 0, 1, 1, 2, 2, 2])
    assert s == {"f1@10": 1.0, "f1@25": 1.0, "f1@50": 1.0, "edit": 1.0, "tolerant": 1.0,
                 "segments": 3.0}  # fmt: skip


def test_changes_decoded_a_frame_late_keep_the_segments_and_are_forgiven_by_the_tolerance():
    # frame accuracy 6/8; true segments [0,3) [3,6) [6,8), predicted [0,4) [4,7) [7,8):
    # IoUs 3/4, 2/4 and 1/2, so every segment is a hit even at 0.50
    s = one_track([0, 0, 0, 1, 1, 1, 0, 0], [0, 0, 0, 0, 1, 1, 1, 0])
    assert s["edit"] == 1.0 and s["tolerant"] == 1.0 and s["f1@50"] == 1.0


def test_a_missed_segment_costs_the_edit_score_and_the_f1():
    # true 0 1 0 (three segments), predicted one segment of 0: edit distance 2 of 3; the
    # predicted segment overlaps each true 0-segment by IoU 2/6: a hit at 0.10 and 0.25
    # (one of three true, one of one predicted: F1 = 2 / 4), none at 0.50
    s = one_track([0, 0, 1, 1, 0, 0], [0] * 6)
    assert s["edit"] == pytest.approx(1 / 3)
    assert s["f1@10"] == s["f1@25"] == 0.5 and s["f1@50"] == 0.0
    assert s["segments"] == 3.0


def test_a_wrong_label_far_from_any_change_is_not_forgiven():
    s = one_track([0, 0, 0, 0, 0], [0, 0, 3, 0, 0])
    assert s["tolerant"] == pytest.approx(4 / 5)
    assert s["edit"] == pytest.approx(1 - 2 / 3)  # 0 3 0 against 0: two insertions


def test_tracks_and_gaps_split_the_runs():
    # two tracks interleaved in the input, and a gap in the first: three runs
    tracks = np.array([[0, 0], [1, 0], [0, 0], [1, 0], [0, 0], [0, 0]])
    frames = np.array([0, 0, 1, 1, 5, 6])
    runs = sequences(tracks, frames)
    assert [list(r) for r in runs] == [[0, 2], [4, 5], [1, 3]]
    y = np.array([0, 1, 0, 1, 2, 2])
    s = segment_scores(y, y.copy(), tracks, frames)
    assert s["segments"] == 3.0 and s["edit"] == 1.0
    # the same labels as one run would be four segments (0 1 0 1 ... read across tracks)
    wrong = np.array([0, 0, 0, 0, 0, 0])
    assert segment_scores(y, wrong, tracks, frames)["edit"] == pytest.approx((1 + 0 + 0) / 3)
