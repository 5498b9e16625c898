"""Live sequence decoding: the runtime's per-track decoder hook on the fixed-lag HMM decoder.

Each tracked expert gets an :class:`OnlineTrackDecoder` over the transition model saved
beside the checkpoint (``decoder.json``, counted on the training labels). It steps once
per *processed* frame (the model's rate: with ``--every 10`` a 30 Hz source steps every
10th frame), so the chain's transitions are the ones it was counted at, and returns the
labels of the frame ``lag`` steps back (bounded latency: ``lag`` frames at the model's
rate). Torch-free: it runs on the ONNX Runtime path.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from sanet.decoding import OnlineDecoder, TransitionModel, load_decoder
from sanet.layout import AUX_HEADS
from sanet.runtime.schema import Decoded
from sanet.tasks.spec import TaskSpec


class OnlineTrackDecoder:
    """One track's fixed-lag decoder (see module docstring)."""

    def __init__(self, model: TransitionModel, lag: int = 2) -> None:
        self.online = OnlineDecoder(model, lag)
        task: TaskSpec = model.spec
        self.heads = (*(a.upper() for a in task.axes), "theta", "action")
        self.names = {"theta": task.orientations, "action": task.actions}
        self.steps = 0
        self.frames: dict[int, int] = {}  # decoder step -> the source's frame index

    def update(self, frame: int, stamp: float, probs: dict[str, np.ndarray]) -> Decoded | None:
        step = self.steps
        self.steps += 1
        self.frames[step] = frame
        p = {h: np.asarray(probs[h]) for h in self.heads}
        for aux in AUX_HEADS:  # (a model's moving / previous-action heads: decoder input)
            if aux in probs:
                p[aux] = np.asarray(probs[aux])
        released = self.online.push(step, p)
        if not released:
            return None
        k, labels = released[-1]  # more than one only after a flush; the newest is what counts
        for old in [s for s in self.frames if s <= k]:
            frame_of = self.frames.pop(old)
            if old == k:
                out_frame = frame_of
        named = {h: self.names[h][c] if h in self.names else int(c) for h, c in labels.items()}
        return Decoded(out_frame, named)

    def close(self) -> None:
        self.online.reset()
        self.frames.clear()


def decoder_factory(
    model_dir: str | os.PathLike, lag: int = 2
) -> Callable[[int | None], OnlineTrackDecoder] | None:
    """A factory of per-track decoders for a checkpoint, or None when it has no decoder."""
    model = load_decoder(model_dir)
    if model is None:
        return None
    return lambda track_id: OnlineTrackDecoder(model, lag)
