"""Fixtures for the SA-Net model tests: both a 2D and a 3D task, a tiny seeded model."""

from __future__ import annotations

import pytest
import torch

from sanet.model import SANet
from sanet.tasks import PATROL, TaskSpec

from .helpers import ARM, TINY


@pytest.fixture(params=[PATROL, ARM], ids=["patrol2d", "arm3d"])
def task(request) -> TaskSpec:
    return request.param


@pytest.fixture
def model(task: TaskSpec) -> SANet:
    torch.manual_seed(0)
    return SANet(task, TINY)
