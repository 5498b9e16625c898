"""MuJoCo worlds that generate labelled RGB-D data sets (the simulated side of SA-Net).

One generator core (:mod:`sanet.sim.generator`) runs any world that implements the
small :class:`sanet.sim.world.World` protocol; the patrol hallway
(:mod:`sanet.sim.patrol`) is the first such world.

Headless rendering needs ``MUJOCO_GL`` set before MuJoCo is imported, so this package
sets it to ``egl`` unless the caller chose another backend.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
