"""The cues sanet+ reads beside the paper's streams: one file each, assembled from a registry.

A cue is an optional part of :class:`~sanet.model.sanet_plus.SANetPlus` that reads the
calibrated inputs for one kind of evidence: the yaw from the expert's shape
(:mod:`~sanet.model.cues.yaw`, ground robots) and the keypoints of an end effector
(:mod:`~sanet.model.cues.keypoint`). Each says, in one :class:`Cue`, which tasks and
configs have it, the modules it adds, the features and motion cues it computes, its
regression outputs, the evidence it adds to the theta and action logits, what it gives
the position correction and the pose uncertainty head, and its loss terms. The model
builds every registered cue that applies, in registration order, and calls each at the
same points of its forward pass and loss; adding a cue is one file that calls
:func:`register` and one import here.
"""

from sanet.model.cues import keypoint, yaw  # noqa: F401  (the built-in cues register)
from sanet.model.cues.base import Cue, CueInputs, applicable, register, registered, unregister

__all__ = ["Cue", "CueInputs", "applicable", "register", "registered", "unregister"]
