"""The manipulation task: a 5-DOF arm's end effector on a 3D grid (paper Section 4.1).

A PhantomX/WidowX-like arm stands on a table at the centre of a 5 x 5 x 4 grid and
sorts objects of two types into two bins. The state is the end effector's cell
``(X, Y, Z)`` plus one of 6 orientations; the 6 actions are the end effector's motion
along the signed world axes. The arm's base is at world ``(0, 0, TABLE_Z)`` and the
grid is centred on it, so the end effector reaches every side of the base (this is
what lets all four horizontal orientations occur, see below).

Grid: cells of 8 x 8 cm in ``x, y`` (a 40 x 40 cm workspace around the base, what a
WidowX-class arm reaches) and 5 cm in ``z`` (levels 0-3 span the table top to 20 cm
above it). The xy cells are larger than the 4-5 cm of a PhantomX Pincher because a
5-DOF arm can only point its gripper horizontally along its radial direction when the
end effector is at least ~16 cm from the base axis: with 8 cm cells the outer ring is
that far out, with 5 cm cells it would not be.

Orientation (``theta``): the gripper's pointing direction (from the wrist to the
fingertips) quantised to the nearest signed world axis, ``point+x`` ... ``point-z``.
It is visible in the images (the gripper's silhouette) and is not the action: the arm
points down to grasp and to drop into a bin from above, up to inspect a grasped
object, sideways (``±y``) to drop into the bin on that side, and forward or back
(``±x``) in its ready poses over the two work areas. A 5-DOF arm points within the
vertical plane through its base axis, so a horizontal pointing is always radial.

Actions: ``+x, -x, +y, -y, +z, -z`` = the signed axis of the end effector's largest
displacement between frames ``t-1`` and ``t``; the arm moves one axis at a time, and
frames where it stands still (grasping, releasing, turning its wrist in place) keep
the label of the last motion (``stop_action=None``).
"""

from __future__ import annotations

from sanet.tasks.files import builtin_task

# the task's fields are in manipulation.toml
MANIPULATION = builtin_task("manipulation")
TABLE_Z = MANIPULATION.origin[2]  # m, height of the table top (the grid's z origin)
