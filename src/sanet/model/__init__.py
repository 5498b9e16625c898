"""SA-Net network: three streams (coordinate, orientation, action), loss, checkpoints, ONNX.

Two architectures share the streams: ``paper`` (:class:`SANet`, exactly as the paper
describes it) and ``sanet+`` (:class:`SANetPlus`, the same streams with calibrated
geometry, foreground and motion inputs). :func:`build_model` picks by the config.
"""

from sanet.model.build import build_model
from sanet.model.config import ModelConfig, PlusConfig
from sanet.model.convlstm import ConvLSTM
from sanet.model.io import load_checkpoint, save_checkpoint
from sanet.model.loss import multitask_loss
from sanet.model.sanet import SANet
from sanet.model.sanet_plus import SANetPlus

__all__ = [
    "ConvLSTM",
    "ModelConfig",
    "PlusConfig",
    "SANet",
    "SANetPlus",
    "build_model",
    "load_checkpoint",
    "multitask_loss",
    "save_checkpoint",
]
