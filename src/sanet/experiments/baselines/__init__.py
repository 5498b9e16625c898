"""The paper's two baselines, scored on SA-Net's samples and folds.

* :mod:`.centroid` / :mod:`.centroid_eval`: the colour-marker centroid method of
  Bogert & Doshi (paper Tables 4 and 5), calibrated on training episodes only.
* :mod:`.two_stream` / :mod:`.flow`: the two-stream (RGB + optical flow) VGG-style CNN
  of Rezazadegan et al. (paper Table 2), action only.
"""

from sanet.experiments.baselines.centroid import CentroidConfig, predict_episode
from sanet.experiments.baselines.centroid_eval import (
    CalibrationGrid,
    calibrate,
    centroid_reference,
    evaluate_centroid,
    scoring_samples,
)
from sanet.experiments.baselines.methods import (
    CentroidMethod,
    TwoStreamMethod,
    centroid_cv,
    two_stream_cv,
)

__all__ = [
    "CalibrationGrid",
    "CentroidConfig",
    "calibrate",
    "centroid_reference",
    "evaluate_centroid",
    "CentroidMethod",
    "TwoStreamMethod",
    "centroid_cv",
    "two_stream_cv",
    "predict_episode",
    "scoring_samples",
]
