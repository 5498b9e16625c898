"""The registry of auxiliary heads (see :mod:`sanet.heads`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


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


_REGISTRY: dict[str, AuxHead] = {}


def register(head: AuxHead) -> AuxHead:
    """Add a head to the registry (a second head of the same name is an error)."""
    if head.name in _REGISTRY and _REGISTRY[head.name] is not head:
        raise ValueError(f"an auxiliary head {head.name!r} is registered already")
    _REGISTRY[head.name] = head
    return head


def unregister(name: str) -> None:
    """Take a head out of the registry (a test's own head, when the test ends)."""
    _REGISTRY.pop(name, None)


def get(name: str) -> AuxHead:
    if name not in _REGISTRY:
        raise ValueError(f"unknown auxiliary head {name!r}; known: {', '.join(_REGISTRY)}")
    return _REGISTRY[name]


def names() -> tuple[str, ...]:
    """Every registered head's name, in registration order."""
    return tuple(_REGISTRY)


def small_mlp(n_in: int, n_classes: int):
    """The module a registered head usually builds: normalised cues, one hidden layer."""
    from torch import nn

    return nn.Sequential(
        nn.BatchNorm1d(n_in), nn.Linear(n_in, 32), nn.ReLU(), nn.Linear(32, n_classes)
    )
