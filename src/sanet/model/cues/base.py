"""The cue interface and its registry (see :mod:`sanet.model.cues`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from torch import Tensor

from sanet.registry import Registry


@dataclass
class CueInputs:
    """What a cue's features read: the crops ``(B, T, 5, h, w)`` (RGB-D + foreground), the
    stream's input channels of them, their world coordinates (grid units; None unless a
    cue :meth:`~Cue.needs_world`), the orientation stream's per-step maps and the box
    geometry ``(B, T, G)``."""

    crops: Tensor
    crops_in: Tensor
    world: Tensor | None
    steps: Tensor
    geometry: Tensor


class Cue:
    """One cue. Its modules are attributes of the model it is built into (their names are
    the checkpoint's keys); the cue itself holds no state. Every hook but :meth:`applies`
    and :meth:`build` has a default that adds nothing."""

    name: ClassVar[str]

    def applies(self, task: Any, plus: Any) -> bool:
        """Whether a model of ``task`` with ``plus`` (a PlusConfig) has this cue."""
        raise NotImplementedError

    def build(self, model: Any) -> None:
        """Add the cue's modules and buffers to ``model``."""
        raise NotImplementedError

    def needs_world(self, model: Any) -> bool:
        """Whether its features read the crops' world coordinates."""
        return False

    def activity_width(self, model: Any) -> int:
        """How many motion cues it appends to the model's ``activity`` features."""
        return 0

    def position_width(self, model: Any) -> int:
        """How many features it gives the position correction (:meth:`position_inputs`)."""
        return 0

    def sigma_width(self, model: Any) -> int:
        """How many features it gives the pose uncertainty head (:meth:`sigma_inputs`)."""
        return 0

    def features(
        self, model: Any, feats: dict[str, Tensor], x: CueInputs, activity: list[Tensor]
    ) -> None:
        """Add its features to ``feats`` and its motion cues to ``activity``."""

    def position_inputs(self, model: Any, feats: dict[str, Tensor]) -> list[Tensor]:
        return []

    def sigma_inputs(self, model: Any, feats: dict[str, Tensor]) -> list[Tensor]:
        return []

    def outputs(self, model: Any, feats: dict[str, Tensor], out: dict[str, Tensor]) -> None:
        """Add its regression outputs to the model's ``out``."""

    def theta(self, model: Any, feats: dict[str, Tensor], logits: Tensor) -> Tensor:
        """The theta logits with its evidence added."""
        return logits

    def action(self, model: Any, feats: dict[str, Tensor], logits: Tensor) -> Tensor:
        """The action logits with its evidence added."""
        return logits

    def loss(
        self, model: Any, outputs: dict[str, Tensor], targets: dict[str, Tensor]
    ) -> dict[str, Tensor]:
        """Its loss terms by name (added to the total, logged under the name)."""
        return {}


CUES: Registry[Cue] = Registry("cue")  # in registration order: the order the model builds
register, unregister, registered = CUES.register, CUES.unregister, CUES.entries


def applicable(task: Any, plus: Any) -> tuple[Cue, ...]:
    """The registered cues a model of ``task`` with ``plus`` has, in registration order."""
    return tuple(c for c in CUES.entries() if c.applies(task, plus))
