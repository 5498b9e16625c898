"""Live sequence decoding: the runtime's per-track decoder hook on the fixed-lag HMM decoder.

Each tracked expert gets an :class:`OnlineTrackDecoder` over the transition model saved
beside the checkpoint (``decoder.json``, counted on the training labels). It steps once
per *processed* frame (the model's rate: with ``--every 10`` a 30 Hz source steps every
10th frame), so the chain's transitions are the ones it was counted at, and returns the
labels of the frame ``lag`` steps back (bounded latency: ``lag`` frames at the model's
rate). When the track ends (the tracker drops it, or the stream ends) :meth:`close
<OnlineTrackDecoder.close>` settles the frames it still holds, so every frame of a track
gets its decoded labels once. Torch-free: it runs on the ONNX Runtime path.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from sanet import heads as aux_heads
from sanet.decoding import OnlineDecoder, TransitionModel, load_decoder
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

    def update(self, frame: int, stamp: float, probs: dict[str, np.ndarray]) -> list[Decoded]:
        """Step with one frame's head probabilities; returns the frames it settles, oldest
        first (one once the lag is full; more after a gap the chain does not bridge)."""
        step = self.steps
        self.steps += 1
        self.frames[step] = frame
        p = {h: np.asarray(probs[h]) for h in self.heads}
        for aux in aux_heads.names():  # (the model's auxiliary heads: decoder input)
            if aux in probs:
                p[aux] = np.asarray(probs[aux])
        return self._named(self.online.push(step, p))

    def close(self) -> list[Decoded]:
        """The track has ended: its frames still held, settled with everything seen."""
        out = self._named(self.online.flush())
        self.online.reset()
        self.frames.clear()
        return out

    def _named(self, released: list[tuple[int, dict[str, int]]]) -> list[Decoded]:
        out = []
        for step, labels in released:
            named = {h: self.names[h][c] if h in self.names else int(c) for h, c in labels.items()}
            out.append(Decoded(self.frames.pop(step), named))
        return out


def decoder_factory(
    model_dir: str | os.PathLike, lag: int = 2
) -> Callable[[int | None], OnlineTrackDecoder] | None:
    """A factory of per-track decoders for a checkpoint, or None when it has no decoder."""
    model = load_decoder(model_dir)
    if model is None:
        return None
    return lambda track_id: OnlineTrackDecoder(model, lag)
