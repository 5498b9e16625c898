"""Continuous poses to discrete state/action labels, shared by simulated and real recordings."""

from sanet.labeling.discretize import (
    action_labels,
    cell_of,
    label_track,
    orientation_class,
    relative_offset_class,
    velocity_labels,
    wrap_angle,
)

__all__ = [
    "action_labels",
    "cell_of",
    "label_track",
    "orientation_class",
    "relative_offset_class",
    "velocity_labels",
    "wrap_angle",
]
