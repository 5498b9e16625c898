import json

import numpy as np
import pytest

from sanet.data.format import CameraInfo, RecordingSet
from sanet.detection.base import Detection
from sanet.detection.fit import DetectorTrainConfig
from sanet.detection.models import TrainedDetectorConfig
from sanet.detection.mog2 import MOG2Config
from sanet.detection.pseudo import (
    TeacherConfig,
    VerifiedMOG2,
    label_pool,
    pseudo_label,
    pseudo_label_quality,
    top_height,
    train_student,
)


class Fixed:
    """A stub detector: the same detections in every frame (or per frame from a list)."""

    def __init__(self, dets):
        self.dets, self.t, self.resets = dets, 0, 0

    def reset(self, background=None):
        self.t, self.resets = 0, self.resets + 1

    def detect(self, rgb, depth):
        self.t += 1
        return self.dets(self.t - 1) if callable(self.dets) else list(self.dets)


def test_mog2_boxes_are_kept_only_where_the_detector_agrees():
    robot, person, merged = (10, 10, 30, 40), (50, 0, 70, 80), (100, 10, 160, 40)
    touching = (300, 0, 360, 80)  # a person's blob touching a robot's
    mog2 = Fixed([Detection(*b, 0.9) for b in (robot, person, merged, touching)])
    verifier = Fixed(
        [
            Detection(11, 10, 31, 41, 0.8),  # agrees with the robot's blob
            Detection(52, 20, 68, 60, 0.2),  # on the person, but unsure: not a robot
            Detection(100, 10, 128, 40, 0.9),  # two robots whose blobs touch ...
            Detection(131, 10, 160, 40, 0.6),  # ... split by the verifier
            Detection(200, 50, 220, 80, 0.95),  # sure, and MOG2 missed it (stopped, camouflaged)
            Detection(250, 50, 270, 80, 0.5),  # not sure enough to add
            Detection(300, 40, 320, 80, 0.7),  # the robot in the person's blob: its own box
        ]
    )
    det = VerifiedMOG2(verifier, TeacherConfig(), mog2)
    det.reset(None)
    assert mog2.resets == verifier.resets == 1
    got = sorted(det.detect(None, None), key=lambda d: d.x1)
    assert [d.box for d in got] == [
        robot,
        (100, 10, 128, 40),
        (131, 10, 160, 40),
        (200, 50, 220, 80),
        (300, 40, 320, 80),
    ]
    assert got[0].score == 0.8  # MOG2's box, the verifier's confidence


def test_top_height_tells_a_person_from_a_robot():
    # camera 0.75 m above the floor looking along world +x: x_w = z_c, y_w = -x_c, z_w = -y_c
    T = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0.75], [0, 0, 0, 1]], float)
    cam = CameraInfo(320, 240, 200.0, 200.0, 160, 120, T.tolist(), [0, 0])
    depth = np.zeros((240, 240 + 80), np.uint16)
    depth[150:200, 100:120] = 2000  # a robot at 2 m, its top 30 px below the horizon
    depth[40:200, 200:220] = 2000  # a person, its top 80 px above it
    robot = top_height(Detection(100, 150, 120, 200), depth, cam)
    person = top_height(Detection(200, 40, 220, 200), depth, cam)
    assert robot == pytest.approx(0.75 - 30 / 200 * 2.0)
    assert person == pytest.approx(0.75 + 80 / 200 * 2.0)
    assert top_height(Detection(0, 0, 5, 5), depth, cam) is None  # no depth there


def test_pseudo_labels_keep_tracks_and_drop_flicker(synthetic_dataset):
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    steady = Detection(5, 5, 15, 15, 0.9)

    def frames(t):  # a box in every frame, and a one-frame flicker in frame 3
        return [steady] + ([Detection(40, 30, 50, 40, 0.5)] if t == 3 else [])

    labels = pseudo_label(ep, Fixed(frames), TeacherConfig(max_top_m=None, min_track_hits=3))
    assert len(labels) == ep.num_frames
    assert all([d.box for d in f] == [steady.box] for f in labels)
    keep_all = pseudo_label(ep, Fixed(frames), TeacherConfig(max_top_m=None, min_track_hits=1))
    assert len(keep_all[3]) == 2


def test_mog2_teacher_labels_the_synthetic_robots(synthetic_dataset):
    from sanet.detection.mog2 import BackgroundSubtractionDetector

    eps = RecordingSet(synthetic_dataset).episodes()[:2]
    tc = TeacherConfig(max_top_m=None, mog2=MOG2Config(min_area=20))
    labels = [pseudo_label(ep, BackgroundSubtractionDetector(tc.mog2), tc) for ep in eps]
    q = pseudo_label_quality(eps, labels)
    assert q["ap50"] > 0.9 and q["recall"] > 0.9


@pytest.mark.slow
@pytest.mark.parametrize(("true_labels", "teacher"), [(0, "mog2"), (4, "verified")])
def test_student_trains_on_the_teachers_boxes(synthetic_dataset, tmp_path, true_labels, teacher):
    cfg = TrainedDetectorConfig(arch="centernet", widths=(8, 8, 16, 16, 16), head_channels=8)
    train = DetectorTrainConfig(epochs=2, batch_size=4, max_images=16, seed=0)
    tc = TeacherConfig(max_top_m=None, mog2=MOG2Config(min_area=20))
    out = tmp_path / "student"
    _, metrics = train_student(
        [synthetic_dataset], cfg, train, true_labels, out, tc, teacher, lambda *_: None, 8
    )
    assert metrics["train_images"] == 16
    if teacher == "mog2":  # a verifier from 8 image steps is untrained: it may reject all
        assert metrics["teacher"]["ap50"] > 0.9
    info = json.loads((out / "config.json").read_text())["extra"]["teacher"]
    assert info["true_labels"] == true_labels == len(info["labelled_frames"])
    assert info["kind"] == teacher and ("verifier" in info) == (teacher == "verified")


def test_label_pool_refuses_a_verified_teacher_without_labels(synthetic_dataset):
    with pytest.raises(ValueError, match="needs true labels"):
        label_pool([synthetic_dataset], 0, "verified")
    with pytest.raises(ValueError, match="teacher must be"):
        label_pool([synthetic_dataset], 0, "oracle")


def test_teacher_config_is_validated():
    with pytest.raises(ValueError, match="min_track_hits"):
        TeacherConfig(min_track_hits=0)
    with pytest.raises(ValueError, match="verify_score"):
        TeacherConfig(verify_score=1.5)
