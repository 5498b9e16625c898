"""SA-Net network: three streams (coordinate, orientation, action), loss, checkpoints, ONNX."""

from sanet.model.config import ModelConfig
from sanet.model.convlstm import ConvLSTM
from sanet.model.io import load_checkpoint, save_checkpoint
from sanet.model.loss import multitask_loss
from sanet.model.sanet import SANet

__all__ = [
    "ConvLSTM",
    "ModelConfig",
    "SANet",
    "load_checkpoint",
    "multitask_loss",
    "save_checkpoint",
]
