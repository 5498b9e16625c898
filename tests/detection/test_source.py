import numpy as np

from sanet.data.samples import SampleConfig
from sanet.detection.base import Detection
from sanet.detection.crop import CropConfig
from sanet.detection.source import expert_boxes

CFG = SampleConfig(frame_size=(48, 64), crop=CropConfig(out_size=(30, 45)))


def test_wrong_boxes_are_not_given_to_an_expert():
    # a detection far from every labelled box is nobody's: -1, not a made-up box
    gt = {0: np.array([[10, 10, 20, 20]] * 2), 1: np.array([[-1, -1, -1, -1]] * 2)}
    tracked = [[Detection(40, 40, 50, 50, 0.9, 0)], []]
    boxes, stats = expert_boxes(tracked, gt, 2)
    assert (boxes[0] == -1).all() and (boxes[1] == -1).all() and stats["found"] == 0.0
