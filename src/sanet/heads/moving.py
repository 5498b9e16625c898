"""``moving``: still or moving between ``t-1`` and ``t`` (tasks without a stop action).

A still frame of such a task keeps the last motion's action label, which no crop shows;
the sequence decoder reads this head to carry it. Built by the model itself
(``PlusConfig.moving_head``); its target is the cache's ``moving``.
"""

from sanet.heads.registry import AuxHead, register

MOVING_CLASSES = ("still", "moving")

register(
    AuxHead(
        name="moving",
        classes=lambda task: MOVING_CLASSES,
        target=lambda cache: cache.moving,
        applies=lambda task: task.stop_action is None,
    )
)
