"""``prev_action``: the action of frame ``t-1`` (the motion between the first two crops).

The sequence decoder reads it as a second look at the previous frame's action. Built by
the model itself (``PlusConfig.prev_action``); its target is the cache's ``prev_action``.
"""

from sanet.heads.registry import AuxHead, register

register(
    AuxHead(
        name="prev_action",
        classes=lambda task: tuple(task.actions),
        target=lambda cache: cache.prev_action,
        applies=lambda task: task.stop_action is not None,
    )
)
