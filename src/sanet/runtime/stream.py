"""The streaming runtime: RGB-D frames in, per-expert state-action results out, one frame at a time.

Every path that recognises experts on frames goes through :class:`StreamRuntime`:
``sanet predict FRAMES``, ``sanet stream`` (folders, data set episodes, recordings) and
the ROS 2 node. Per frame it runs::

    check frame -> detect (MOG2 | trained detector) -> track -> crops + masks   (ExpertStream)
                -> named inputs (to_arrays) -> SA-Net, all experts in one batch -> probabilities
                -> per-track decoder hook -> FrameResult

The front end is the detection layer's :class:`~sanet.detection.source.ExpertStream`
and inputs are built only by the data layer (``build_sample``, ``to_arrays``), so a
model variant that needs more inputs changes those, not this file. Each stream carries
its :class:`~sanet.data.format.CameraInfo` (intrinsics + ``T_world_camera``), handed to
:meth:`StreamRuntime.model_inputs`: the paper's SA-Net does not read it, sanet+ does (its
world coordinates and calibrated geometry).

Sequence decoding is a per-track hook: give ``decoder=`` a factory ``track_id ->
TrackDecoder``; each frame's head probabilities of that track go to its ``update``,
whose newest :class:`~sanet.runtime.schema.Decoded` becomes the expert's ``decoded``
field (``None`` without a decoder). A decoder is closed when the tracker drops its track,
a gap restarts the tracks or the stream ends (:meth:`StreamRuntime.finish`); the frames
it settles then go to the result's ``released`` list, so no track loses its last frames.

A sanet+ model's regressed pose (each expert's ``measured``) goes, per track, through a
:class:`~sanet.decoding.pose.PoseFilter` (a Kalman filter: causal, one update per frame;
a coasted box is predicted only), which gives the expert's ``pose`` and ``velocity``.

With ``backend="onnx"`` (the default) nothing here imports torch.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sanet.data.format import CameraInfo, depth_to_mm
from sanet.data.samples import to_arrays
from sanet.decoding.pose import PoseFilter, PoseFilterConfig
from sanet.detection.base import Detection, Detector, Frame, set_detector_camera
from sanet.runtime.checkpoint import read_model_info
from sanet.runtime.engines import BACKENDS, detector_frame_size, make_detector, make_engine
from sanet.runtime.front import ExpertInput, ExpertStream
from sanet.runtime.schema import Decoded, ExpertResult, FrameResult, Released, pose_of


class FrameError(ValueError):
    """A frame the runtime cannot use (wrong type or size, no valid depth)."""


@dataclass(frozen=True)
class RuntimeConfig:
    """What a runtime runs and how.

    Attributes:
        model: SA-Net checkpoint folder (``RUN/model`` of ``sanet train``).
        detector: ``"mog2"`` or a trained detector's checkpoint folder.
        backend: ``"onnx"`` (ONNX Runtime, exported on first use) or ``"eager"`` (PyTorch).
        threads: intra-op threads of ONNX Runtime / torch (0: the library default).
        max_experts: keep at most this many detections per frame, the highest scored
            (the number of observed robots; 0: no limit).
        max_gap_s: restart tracks and frame history when consecutive frames are more
            than this many seconds apart, or time runs backwards (0: never).
        warmup_frames: frames whose median becomes the background when none is given.
        decode: ``"online"``: fixed-lag sequence decoding per track with the checkpoint's
            ``decoder.json`` (see :mod:`sanet.runtime.decode`); ``"none"``: raw labels only.
        lag: frames (at the model's rate) the online decoder waits before it settles one.
        pose_filter: the noise levels of the per-track pose filter (sanet+ models).
    """

    model: str
    detector: str = "mog2"
    backend: str = "onnx"
    threads: int = 1
    max_experts: int = 0
    max_gap_s: float = 0.0
    warmup_frames: int = 30
    decode: str = "online"
    lag: int = 2
    pose_filter: PoseFilterConfig = PoseFilterConfig()

    def __post_init__(self) -> None:
        if self.decode not in ("online", "none"):
            raise ValueError(f"decode must be 'online' or 'none', got {self.decode!r}")
        if self.lag < 0:
            raise ValueError(f"lag must be >= 0, got {self.lag}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.threads < 0 or self.max_experts < 0 or self.max_gap_s < 0:
            raise ValueError("threads, max_experts and max_gap_s must be >= 0")
        if self.warmup_frames < 1:
            raise ValueError(f"warmup_frames must be >= 1, got {self.warmup_frames}")


class TrackDecoder(Protocol):
    """A sequence decoder for one track (e.g. fixed-lag smoothing): ``update`` returns the
    frames a new one settles (oldest first), ``close`` those still held when the track ends."""

    def update(self, frame: int, stamp: float, probs: dict[str, np.ndarray]) -> list[Decoded]: ...

    def close(self) -> list[Decoded]: ...


DecoderFactory = Callable[[int | None], TrackDecoder]


class _FrontDetector:
    """The stream's detector, timed (the front end caps detections at ``max_experts``)."""

    def __init__(self, detector: Detector):
        self.detector, self.last_ms = detector, 0.0
        self.config = getattr(detector, "config", None)  # the tracker reads its operating point

    @property
    def min_score(self) -> float:
        return self.detector.min_score

    @min_score.setter
    def min_score(self, value: float) -> None:
        self.detector.min_score = value

    def reset(self, background: Frame | None = None) -> None:
        self.detector.reset(background)

    def set_camera(self, camera) -> None:
        set_detector_camera(self.detector, camera)

    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> list[Detection]:
        t0 = time.perf_counter()
        dets = self.detector.detect(rgb, depth)
        self.last_ms = (time.perf_counter() - t0) * 1e3
        return dets


def check_frame(
    rgb: np.ndarray, depth: np.ndarray, size: tuple[int, int] | None, where: str = "frame"
) -> tuple[np.ndarray, np.ndarray]:
    """Validate one frame; returns (rgb uint8, depth uint16 mm).

    ``depth`` is uint16 millimetres or float metres (NaN/inf/0 = no reading, as REP 118
    has it). Raises :class:`FrameError` naming ``where`` and what was expected.
    """
    if (
        not isinstance(rgb, np.ndarray)
        or rgb.dtype != np.uint8
        or rgb.ndim != 3
        or rgb.shape[2] != 3
    ):
        got = f"{rgb.shape} {rgb.dtype}" if isinstance(rgb, np.ndarray) else type(rgb).__name__
        raise FrameError(f"{where}: colour image must be (H, W, 3) uint8, got {got}")
    if not isinstance(depth, np.ndarray) or depth.ndim != 2:
        got = depth.shape if isinstance(depth, np.ndarray) else type(depth).__name__
        raise FrameError(f"{where}: depth image must be (H, W), got {got}")
    if depth.shape != rgb.shape[:2]:
        raise FrameError(
            f"{where}: depth is {depth.shape[1]}x{depth.shape[0]}, colour {rgb.shape[1]}x{rgb.shape[0]}"
        )
    if size is not None and tuple(rgb.shape[:2]) != tuple(size):
        raise FrameError(
            f"{where}: frame is {rgb.shape[1]}x{rgb.shape[0]}, this stream's frames are "
            f"{size[1]}x{size[0]} (W x H)"
        )
    if depth.dtype.kind == "f":
        depth = depth_to_mm(np.where(np.isfinite(depth), depth, 0.0))
    elif depth.dtype != np.uint16:
        raise FrameError(f"{where}: depth must be uint16 mm or float metres, got {depth.dtype}")
    if not depth.any():
        raise FrameError(f"{where}: depth has no valid reading (every pixel is 0, NaN or inf)")
    return rgb, depth


class StreamRuntime:
    """Frames in, :class:`~sanet.runtime.schema.FrameResult` out (see the module docstring)."""

    def __init__(
        self, config: RuntimeConfig, decoder: DecoderFactory | None = None, log=print
    ) -> None:
        self.config, self.decoder, self.log = config, decoder, log
        self.info = read_model_info(config.model)
        if decoder is None and config.decode == "online":
            from sanet.runtime.decode import decoder_factory

            self.decoder = decoder_factory(config.model, config.lag)
        self.task = self.info.task
        self.engine = make_engine(self.info, config.backend, config.threads, log)
        det = make_detector(config.detector, config.backend, config.threads, log)
        self.detector_size = detector_frame_size(det)
        self._det = _FrontDetector(det)
        self.stream = ExpertStream(
            self._det,
            self.info.sample,
            None,
            warmup_frames=config.warmup_frames,
            max_experts=config.max_experts,
        )
        self._decoders: dict[int | None, TrackDecoder] = {}
        self._poses: dict[int | None, PoseFilter] = {}
        self.start()

    # -- streams -------------------------------------------------------------------------
    def start(
        self, source: str = "", camera: CameraInfo | None = None, background: Frame | None = None
    ) -> None:
        """Begin a new stream: forget tracks, history and the previous stream's background."""
        size = None
        if camera is not None:
            size = (int(camera.height), int(camera.width))
        if self.detector_size is not None:
            if size is not None and size != self.detector_size:
                raise ValueError(
                    f"{source or 'stream'}: frames are {size[1]}x{size[0]} but detector "
                    f"{self.config.detector} was trained on {self.detector_size[1]}x"
                    f"{self.detector_size[0]} frames"
                )
            size = self.detector_size
        if background is not None:
            background = check_frame(*background, size, f"{source}: background")
        self.source, self.size = source, size
        self.set_camera(camera)
        self.stream.task = self.task
        self.stream.background = None  # reset(None) would keep the last stream's
        self.stream.reset(background)
        self._close_decoders()  # (a caller that wants a stream's last frames calls finish)
        self._last_stamp: float | None = None
        self._last_frame: int | None = None
        self._count = 0

    def set_camera(self, camera: CameraInfo | None) -> None:
        """The stream's calibration (intrinsics + ``T_world_camera``) from now on; a live
        source hands it over when its camera_info arrives."""
        self.camera = camera
        self.stream.set_camera(camera)

    def restart_tracks(self) -> list[Released]:
        """Forget tracks and frame history but keep the background (a gap in the stream);
        returns the frames the closed tracks' decoders settle."""
        self.stream.reset()
        return self._close_decoders()

    def finish(self) -> FrameResult:
        """End the stream: close every track's decoder. The returned result (reason
        ``end_of_stream``, the last frame's index and stamp) carries the frames they settle."""
        frame = self._last_frame if self._last_frame is not None else -1
        result = FrameResult(self.source, frame, self._last_stamp or 0.0, reason="end_of_stream")
        result.released = self._close_decoders()
        self.stream.reset()
        return result

    def _close_decoders(self, keep: set | None = None) -> list[Released]:
        """Close the decoders and pose filters of the tracks not in ``keep`` (None: all)."""
        for tid in list(self._poses):
            if keep is None or tid not in keep:
                del self._poses[tid]
        released = []
        for tid in list(self._decoders):
            if keep is None or tid not in keep:
                released += [Released(tid, d) for d in self._decoders.pop(tid).close()]
        return released

    # -- frames --------------------------------------------------------------------------
    def model_inputs(
        self, inputs: list[ExpertInput], camera: CameraInfo | None
    ) -> dict[str, np.ndarray]:
        """The batched named inputs of one frame's experts (built by the data layer; the
        calibrated ones of a sanet+ model from ``camera``, which the front end was given in
        :meth:`start`)."""
        samples = [x.sample for x in inputs]
        batch = {k: np.stack([s[k] for s in samples]) for k in samples[0]}
        return to_arrays(batch, self.info.sample.max_depth)

    def process(
        self, rgb: np.ndarray, depth: np.ndarray, stamp: float, frame: int | None = None
    ) -> FrameResult:
        """Recognise the experts of one frame (``depth``: uint16 mm or float metres).

        Raises :class:`FrameError` for a frame it cannot use; the runtime's state is then
        unchanged, so a live caller can go on with the next frame.
        """
        if self.info.sample.calibrated and self.camera is None:
            raise ValueError(
                f"{self.source or 'stream'}: model {self.config.model} is a calibrated (sanet+) "
                "model: it needs the camera calibration (camera.json or --calibration: "
                "intrinsics and T_world_camera)"
            )
        t0 = time.perf_counter()
        index = self._count if frame is None else frame
        rgb, depth = check_frame(rgb, depth, self.size, f"{self.source} frame {index}")
        if self.size is None:
            self.size = rgb.shape[:2]
        gap = self.config.max_gap_s
        released: list[Released] = []
        if self._last_stamp is not None and gap and not 0 <= stamp - self._last_stamp <= gap:
            dt = stamp - self._last_stamp
            self.log(f"{self.source}: {dt:+.2f} s since the last frame; restarting tracks")
            released = self.restart_tracks()
        self._last_stamp, self._last_frame, self._count = stamp, index, self._count + 1
        front = self.stream.step(rgb, depth)
        t1 = time.perf_counter()
        result = FrameResult(self.source, index, stamp, released=released)
        model_ms = 0.0
        if not front.found:
            if self.stream.needs_background:
                result.reason = "background"
            elif len(self.stream.history) < self.info.sample.num_frames:
                result.reason = "history"
            else:
                result.reason = "no_expert"
        else:
            probs = self.engine(self.model_inputs(front.inputs, self.camera))
            model_ms = (time.perf_counter() - t1) * 1e3
            for i, x in enumerate(front.inputs):
                p = {h: probs[h][i] for h in self.engine.heads}
                reg = {r: probs[r][i] for r in self.engine.regressions}
                z = pose_of(self.task, reg, p)
                result.experts.append(
                    ExpertResult(x.track_id, x.box, x.score, p, predicted=x.predicted, measured=z)
                )
        self._filter_poses(result)
        self._decode(result)
        result.latency_ms = (time.perf_counter() - t0) * 1e3
        front_ms = (t1 - t0) * 1e3
        result.timings_ms = {
            "detect": self._det.last_ms,
            "track_crop": front_ms - self._det.last_ms,
            "model": model_ms,
        }
        return result

    def _filter_poses(self, result: FrameResult) -> None:
        """Each measured expert's track filter: its ``pose`` and ``velocity`` at this frame
        (a coasted box's measurement is not used)."""
        for e in result.experts:
            if e.measured is None:
                continue
            f = self._poses.get(e.track_id)
            if f is None:
                heading = self.task.motion_model.heading
                f = PoseFilter(heading, self.task.ndim, self.config.pose_filter)
                self._poses[e.track_id] = f
            est = f.update(result.stamp, None if e.predicted else e.measured)
            if est is not None:
                e.pose, e.velocity = est.pose(), est.velocity()

    def _decode(self, result: FrameResult) -> None:
        if self.decoder is None:
            result.released += self._close_decoders(
                {t.track_id for t in self.stream.tracker.tracks}
            )
            return
        for e in result.experts:
            if e.track_id not in self._decoders:
                self._decoders[e.track_id] = self.decoder(e.track_id)
            settled = self._decoders[e.track_id].update(result.frame, result.stamp, e.probs)
            if settled:  # more than one after a gap the chain does not bridge
                e.decoded = settled[-1]
                result.released += [Released(e.track_id, d) for d in settled[:-1]]
        result.released += self._close_decoders({t.track_id for t in self.stream.tracker.tracks})
