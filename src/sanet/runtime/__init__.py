"""The streaming runtime: frames in, per-expert state-action results out (offline and live).

:class:`StreamRuntime` is the one pipeline every recognition path uses (``sanet
predict`` on frame folders, ``sanet stream``, the ROS 2 node); it runs SA-Net and the
detector on ONNX Runtime by default, never imports Lightning or the training code, and
with the ONNX backend not even torch.
"""

from sanet.runtime.schema import SCHEMA_ID, Decoded, ExpertResult, FrameResult
from sanet.runtime.stream import FrameError, RuntimeConfig, StreamRuntime, TrackDecoder

__all__ = [
    "SCHEMA_ID",
    "Decoded",
    "ExpertResult",
    "FrameError",
    "FrameResult",
    "RuntimeConfig",
    "StreamRuntime",
    "TrackDecoder",
]
