"""The registry of auxiliary heads (see :mod:`sanet.heads`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sanet.registry import Registry


@dataclass(frozen=True)
class AuxHead:
    """One auxiliary head.

    Attributes:
        name: the output's name (in the model's outputs, the ONNX graph, the results).
        classes: task -> the class names, in index order.
        target: sample cache -> ``(N,)`` int64 class of every sample, ``-1`` where unknown.
        applies: task -> whether a model of that task can have the head.
        build: ``(n_in, n_classes)`` -> the torch module that reads the motion cues (the
            model's ``activity`` features, detached: the head trains no feature it reads);
            None for a head the model builds itself (``moving``, ``prev_action``).
    """

    name: str
    classes: Callable[[Any], tuple[str, ...]]
    target: Callable[[Any], Any]
    applies: Callable[[Any], bool] = lambda task: True
    build: Callable[[int, int], Any] | None = None


HEADS: Registry[AuxHead] = Registry("auxiliary head")
register, unregister, get, names = HEADS.register, HEADS.unregister, HEADS.get, HEADS.names


def small_mlp(n_in: int, n_classes: int):
    """The module a registered head usually builds: normalised cues, one hidden layer."""
    from torch import nn

    return nn.Sequential(
        nn.BatchNorm1d(n_in), nn.Linear(n_in, 32), nn.ReLU(), nn.Linear(32, n_classes)
    )
