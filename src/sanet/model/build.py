"""The one place that maps a model config to its network class."""

from __future__ import annotations

from sanet.model.config import ModelConfig
from sanet.model.sanet import SANet
from sanet.model.sanet_plus import SANetPlus
from sanet.tasks.spec import TaskSpec


def build_model(task: TaskSpec, config: ModelConfig) -> SANet:
    """:class:`SANet` for ``arch == "paper"``, :class:`SANetPlus` for ``"sanet+"``."""
    return SANet(task, config) if config.plus is None else SANetPlus(task, config)
