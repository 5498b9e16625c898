"""Reward features of the patrol MDP: what a patroller may be rewarded for.

The reward is linear, ``r(s, a) = theta . phi(s, a)``. Which features is a modelling
choice; two sets are offered, and ``"lanes"`` is the default because it generalises to
states the observer never saw (occlusion is the normal case: the attacker watches part
of the hallway):

* ``"lanes"`` (default, 96 features on PATROL): driving ``forward`` along a **row** in a
  heading (rows x headings: "the lower lane is driven eastwards") and along a **column**
  in a heading (columns x headings: "turn around / go up at x = 15", the *turn-around at
  the ends* features of the patrol IRL literature, Bogert & Doshi 2014, here one per
  column so the learner finds where the ends are), plus one indicator each for ``stop``,
  ``turn_left``, ``turn_right`` (how often it dwells, which way it turns at corners and
  reversals: the patrol world's routes turn one way only) and ``bump`` (driving into a
  wall, which no patroller does). A cyclic loop or shuttle is a sparse combination of
  these, and the weight of a lane learnt where it was seen carries to its unseen cells.
* ``"cells"`` (214 on PATROL): an indicator per (cell, heading) for driving ``forward``
  plus the same four. Tabular: it can express any preference, but says nothing about
  a state that was never observed except through the dynamics (its value).

Features of ``forward`` depend on the state it starts from; a blocked ``forward`` has only
``bump``. Everything here is a dense ``(S, A, D)`` float array with named columns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sanet.lfo.mdp import PatrolMDP

FEATURE_SETS = ("lanes", "cells")


@dataclass(frozen=True)
class Features:
    """A feature matrix ``phi`` of shape ``(S, A, D)`` and the name of every column."""

    phi: np.ndarray
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.phi.ndim != 3 or self.phi.shape[2] != len(self.names):
            raise ValueError(
                f"features must be (S, A, D) with D = {len(self.names)} names, got {self.phi.shape}"
            )

    @property
    def dim(self) -> int:
        return len(self.names)

    def reward(self, theta: np.ndarray) -> np.ndarray:
        """``(S, A)`` reward of weights ``theta`` ``(D,)``."""
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != (self.dim,):
            raise ValueError(f"theta must have shape ({self.dim},), got {theta.shape}")
        return self.phi @ theta

    def weight(self, theta: np.ndarray, name: str) -> float:
        return float(theta[self.names.index(name)])


def patrol_features(mdp: PatrolMDP, kind: str = "lanes") -> Features:
    """The feature set ``kind`` (one of :data:`FEATURE_SETS`) of ``mdp``."""
    if kind not in FEATURE_SETS:
        raise ValueError(f"unknown feature set {kind!r}; known: {', '.join(FEATURE_SETS)}")
    S, A, H = mdp.num_states, mdp.num_actions, mdp.num_headings
    cells = mdp.cell_of_state(np.arange(S))
    heading = mdp.heading_of_state(np.arange(S))
    moves = ~mdp.blocked
    names: list[str] = []
    blocks: list[np.ndarray] = []

    def forward_block(groups: np.ndarray, n: int, label) -> None:
        """One column per (group, heading) pair: forward from a state of that group."""
        f = np.zeros((S, A, n * H))
        s = np.flatnonzero(moves)
        f[s, mdp.forward, groups[s] * H + heading[s]] = 1.0
        blocks.append(f)
        names.extend(f"{label(g)}_{mdp.headings[h]}" for g in range(n) for h in range(H))

    nx, ny = mdp.task.grid_shape
    if kind == "lanes":
        forward_block(cells[:, 1], ny, lambda y: f"row{y}")
        forward_block(cells[:, 0], nx, lambda x: f"col{x}")
    else:
        cell_idx = np.arange(S) // H
        forward_block(
            cell_idx, len(mdp.cells), lambda i: f"cell{mdp.cells[i][0]}_{mdp.cells[i][1]}"
        )
    extra = np.zeros((S, A, 4))
    extra[:, mdp.stop, 0] = 1.0
    extra[:, mdp.turn_left, 1] = 1.0
    extra[:, mdp.turn_right, 2] = 1.0
    extra[mdp.blocked, mdp.forward, 3] = 1.0
    blocks.append(extra)
    names.extend(["stop", "turn_left", "turn_right", "bump"])
    phi = np.concatenate(blocks, axis=2)
    keep = phi.reshape(S * A, -1).any(0)  # drop lanes no state drives (e.g. walls' rows)
    return Features(phi[:, :, keep], tuple(n for n, k in zip(names, keep, strict=True) if k))
