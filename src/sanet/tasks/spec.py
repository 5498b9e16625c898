"""TaskSpec: the discrete state and action spaces of one LfO task.

A task says how the world is cut into grid cells (2D or 3D), which orientation
classes and which action classes exist, and how relative offsets between the
expert and the observer are classified. Everything downstream (labelling, data
set, network heads, reports) is sized from a TaskSpec, so a new task is a new
TaskSpec, not new code.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from sanet.settings import from_dict
from sanet.tasks.motion import MOTIONS, Motion

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class TaskSpec:
    """Discrete spaces of a task.

    Attributes:
        name: short identifier, e.g. ``"patrol"``.
        grid_shape: number of cells per axis, ``(NX, NY)`` or ``(NX, NY, NZ)``.
        cell_size: metres per cell along each axis.
        origin: world coordinates (m) of the lower corner of cell ``(0, 0[, 0])``.
        orientations: orientation class names, in class-index order.
        orientation_yaws: for ``motion="planar"`` tasks, the heading (radians,
            counter-clockwise from world +x) of each orientation class.
        actions: action class names, in class-index order.
        motion: ``"planar"`` (ground robot: forward/stop/turns, yaw matters) or
            ``"cartesian"`` (end effector: one action per signed axis of motion); its
            strategy object is :attr:`motion_model` (:mod:`sanet.tasks.motion`).
        cell_map: optional byte map of the grid (rows from the highest y to y=0,
            ``'.'`` free, ``'#'`` wall) for 2D tasks; only used for documentation,
            simulation and route planning, never for classification.
        stop_action: name of the "no motion" action, or ``None`` when the task has
            none (then a still frame keeps the last motion's label).
        linear_threshold: speed (m/s) at or above which a frame counts as moving.
        angular_threshold: yaw rate (rad/s) at or above which a frame counts as turning.
    """

    name: str
    grid_shape: tuple[int, ...]
    cell_size: tuple[float, ...]
    origin: tuple[float, ...]
    orientations: tuple[str, ...]
    actions: tuple[str, ...]
    motion: str = "planar"
    orientation_yaws: tuple[float, ...] = ()
    cell_map: tuple[str, ...] = ()
    stop_action: str | None = None
    linear_threshold: float = 0.05
    angular_threshold: float = 0.3
    extra: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self) -> None:
        nd = len(self.grid_shape)
        if nd not in (2, 3):
            raise ValueError(
                f"TaskSpec {self.name!r}: grid_shape must have 2 or 3 axes, got {self.grid_shape}"
            )
        if len(self.cell_size) != nd or len(self.origin) != nd:
            raise ValueError(
                f"TaskSpec {self.name!r}: cell_size {self.cell_size} and origin {self.origin} "
                f"must have {nd} entries like grid_shape {self.grid_shape}"
            )
        if any(n < 1 for n in self.grid_shape) or any(c <= 0 for c in self.cell_size):
            raise ValueError(f"TaskSpec {self.name!r}: grid_shape and cell_size must be positive")
        if len(self.orientations) < 1 or len(self.actions) < 1:
            raise ValueError(
                f"TaskSpec {self.name!r}: needs at least one orientation and one action"
            )
        if len(set(self.actions)) != len(self.actions) or len(set(self.orientations)) != len(
            self.orientations
        ):
            raise ValueError(f"TaskSpec {self.name!r}: class names must be unique")
        if self.motion not in MOTIONS:
            raise ValueError(
                f"TaskSpec {self.name!r}: motion must be one of {', '.join(map(repr, MOTIONS))}, "
                f"got {self.motion!r}"
            )
        self.motion_model.check(self)
        if self.stop_action is not None and self.stop_action not in self.actions:
            raise ValueError(
                f"TaskSpec {self.name!r}: stop_action {self.stop_action!r} is not an action"
            )
        if self.cell_map:
            if nd != 2:
                raise ValueError(f"TaskSpec {self.name!r}: cell_map is only for 2D tasks")
            if len(self.cell_map) != self.grid_shape[1] or any(
                len(r) != self.grid_shape[0] for r in self.cell_map
            ):
                raise ValueError(
                    f"TaskSpec {self.name!r}: cell_map must be {self.grid_shape[1]} rows of "
                    f"{self.grid_shape[0]} characters"
                )

    @property
    def motion_model(self) -> Motion:
        """How the expert moves (:mod:`sanet.tasks.motion`): what every layer asks of it."""
        return MOTIONS[self.motion]

    # -- sizes of the network heads -------------------------------------------------
    @property
    def ndim(self) -> int:
        return len(self.grid_shape)

    @property
    def axes(self) -> tuple[str, ...]:
        return AXES[: self.ndim]

    def head_sizes(self) -> dict[str, int]:
        """Number of classes of every head, keyed like the label columns.

        Coordinates ``X, Y[, Z]`` have one class per cell; relative offsets
        ``dX, dY[, dZ]`` = expert cell minus observer cell have ``2 N - 1``
        classes (offsets ``-(N-1) .. N-1``, class = offset + N - 1).
        """
        sizes: dict[str, int] = {}
        for ax, n in zip(self.axes, self.grid_shape, strict=True):
            sizes[ax.upper()] = n
        sizes["theta"] = len(self.orientations)
        sizes["action"] = len(self.actions)
        for ax, n in zip(self.axes, self.grid_shape, strict=True):
            sizes["d" + ax.upper()] = 2 * n - 1
        return sizes

    @property
    def state_heads(self) -> tuple[str, ...]:
        return tuple(a.upper() for a in self.axes) + ("theta",)

    @property
    def relative_heads(self) -> tuple[str, ...]:
        return tuple("d" + a.upper() for a in self.axes)

    @property
    def heads(self) -> tuple[str, ...]:
        """Every head: the state, the action, then the relative offsets."""
        return self.state_heads + ("action",) + self.relative_heads

    def free_cells(self) -> list[tuple[int, int]]:
        """Free cells ``(ix, iy)`` of a 2D cell map (all cells if there is none)."""
        nx, ny = self.grid_shape[:2]
        if not self.cell_map:
            return [(ix, iy) for iy in range(ny) for ix in range(nx)]
        out = []
        for row_i, row in enumerate(self.cell_map):
            iy = ny - 1 - row_i
            out.extend((ix, iy) for ix, ch in enumerate(row) if ch == ".")
        return sorted(out, key=lambda c: (c[1], c[0]))

    def cell_center(self, cell: tuple[int, ...]) -> tuple[float, ...]:
        return tuple(
            o + (i + 0.5) * c for o, i, c in zip(self.origin, cell, self.cell_size, strict=True)
        )

    # -- (de)serialisation ----------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TaskSpec:
        return from_dict(cls, d)
