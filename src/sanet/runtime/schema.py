"""The runtime's result schema (versioned): what ``sanet stream`` writes and the ROS 2 node publishes.

Schema ``sanet.result/1``. ``sanet stream --out FILE.jsonl`` writes **one JSON line per
frame and expert** (a frame where no expert was recognised gets one line with
``found: false``); the ROS 2 node publishes **one message per processed frame**
(std_msgs/String) whose ``experts`` list holds the same expert records. Field by field:

Frame fields (on every JSONL line, and at the top of a ROS message):

``schema``         ``"sanet.result/1"``; a reader should check the part before the slash
                   and refuse a major version it does not know.
``task``           the name of the model's task (its grid, headings and actions).
``source``         the stream's name (episode name, folder name, ROS colour topic).
``frame``          index of the frame in its source (folder/episode frame number; for ROS,
                   the count of colour/depth pairs received).
``stamp``          seconds: the recording's time of the frame, or the ROS header stamp.
``found``          whether any expert was recognised in the frame.
``reason``         when ``found`` is false: ``"history"`` (fewer than T frames seen),
                   ``"background"`` (still learning the empty scene), ``"no_expert"``, or
                   ``"end_of_stream"`` (no frame: the stream's closing record, with the
                   last frame's ``frame`` and ``stamp``, that carries ``released``).
``released``       (only where there are any) decoded labels settled in this frame for
                   frames of tracks that ended: ``[{"track_id": t, "frame": f, "labels":
                   {head: label}}, ...]``. A track that leaves the view (or a gap that
                   restarts the tracks) releases the frames its decoder still held; the
                   last line of a stream, with ``reason`` ``"end_of_stream"``, releases
                   every track's. JSONL: on the first line of its frame. Every decoded
                   frame of a track appears exactly once, in an expert's ``decoded`` or
                   in a ``released`` entry.
``latency_ms``     time from the frame entering the runtime to its results (detection,
                   tracking, crops/masks, SA-Net); ROS messages add ``age_ms``, the time
                   from the header stamp to publishing, and ``dropped``, the frames
                   skipped so far because recognition was busy.

Expert fields (JSONL: on the same line; ROS: each entry of ``experts``):

``track_id``       the tracker's id for this expert (stable while it stays in view).
``box``            ``[x1, y1, x2, y2]`` pixels of the frame (x2, y2 exclusive).
``detection_score`` the detector's confidence in [0, 1] (for a predicted box: that of the
                   track's last detection).
``predicted``      true when the detector missed the expert in this frame and ``box`` is
                   its track's predicted box (for at most the tracker's ``coast_frames``
                   frames); false for a detection.
``heads``          per head (``X``, ``Y``[, ``Z``], ``theta``, ``action``, ``dX``...):
                   ``{"label": L, "index": i, "p": p, "probs": [...]}``. ``index`` is the
                   class index, ``p`` its probability, ``probs`` every class's probability
                   (6 decimals); ``label`` is the class name for ``theta`` and ``action``,
                   the grid cell for ``X``/``Y``/``Z`` and the signed cell offset
                   (expert minus observer) for ``dX``/``dY``/``dZ``. A model with a moving
                   head (arm tasks) adds ``moving``: ``still`` or ``moving`` since the
                   previous processed frame, which the decoder reads.
``pose``           (sanet+ models) the track's pose at this frame, in metres in the
                   calibration's world frame, from a Kalman filter over the track's
                   ``measured`` poses so far (:mod:`sanet.decoding.pose`): ground robots
                   ``{"x", "y", "yaw", "sigma_xy", "sigma_yaw"}`` (yaw in radians,
                   counter-clockwise from world +x; sigma: standard deviations, sigma_xy
                   the root mean square of x's and y's), end effectors ``{"x", "y", "z",
                   "sigma_xyz"}``. Absent for a model without a position output.
``velocity``       (with ``pose``) the track's velocity from the same filter: ground robots
                   ``{"v", "omega", "sigma_v", "sigma_omega"}`` (m/s along the heading,
                   rad/s counter-clockwise, their standard deviations), end effectors
                   ``{"vx", "vy", "vz", "sigma_v"}`` (m/s, world frame).
``measured``       (with ``pose``) this frame's own regression, before the filter: the same
                   keys as ``pose``, the sigmas where the model predicts them (a model
                   trained with ``pose_sigma``); the heading turned round where it points
                   more than 90 degrees from the most probable ``theta`` class's.
``decoded``        the sequence decoder's labels for this track, or ``null`` when no decoder
                   runs: ``{"frame": f, "labels": {head: label}}``, where ``frame`` may lag
                   behind the current one (a bounded-lag decoder settles older frames).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sanet import heads as aux_heads
from sanet.decoding.pose import PoseMeasurement, wrap
from sanet.tasks.spec import TaskSpec

SCHEMA = "sanet.result"
SCHEMA_VERSION = 1
SCHEMA_ID = f"{SCHEMA}/{SCHEMA_VERSION}"
REASONS = ("history", "background", "no_expert", "end_of_stream")


@dataclass
class Decoded:
    """A sequence decoder's output for one track: labels of ``frame`` (which may lag)."""

    frame: int
    labels: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"frame": int(self.frame), "labels": dict(self.labels)}


@dataclass
class Released:
    """Decoded labels of a frame of a track that has ended (see ``released`` above)."""

    track_id: int | None
    decoded: Decoded

    def to_dict(self) -> dict[str, Any]:
        return {"track_id": self.track_id, **self.decoded.to_dict()}


@dataclass
class ExpertResult:
    """One recognised expert in one frame."""

    track_id: int | None
    box: tuple[int, int, int, int]
    detection_score: float
    probs: dict[str, np.ndarray]  # head -> class probabilities
    decoded: Decoded | None = None
    predicted: bool = False  # box from the track's prediction (see the module docstring)
    pose: dict[str, float] | None = None  # the track's filtered pose, see ``pose`` above
    velocity: dict[str, float] | None = None  # see ``velocity`` above
    measured: PoseMeasurement | None = None  # this frame's regression, see ``measured``

    @property
    def labels(self) -> dict[str, int]:
        """Head -> class index of the most probable class."""
        return {h: int(p.argmax()) for h, p in self.probs.items()}


@dataclass
class FrameResult:
    """Everything the runtime says about one frame."""

    source: str
    frame: int
    stamp: float
    experts: list[ExpertResult] = field(default_factory=list)
    reason: str | None = None  # why nothing was found (see REASONS)
    released: list[Released] = field(default_factory=list)  # ended tracks' settled frames
    latency_ms: float = 0.0
    timings_ms: dict[str, float] = field(default_factory=dict)  # per stage, not serialised

    @property
    def found(self) -> bool:
        return bool(self.experts)


def pose_of(
    task: TaskSpec, regressions: dict[str, np.ndarray], probs: dict[str, np.ndarray] | None = None
) -> PoseMeasurement | None:
    """One expert's regressed pose (see ``measured`` above) from a sanet+ model's outputs:
    ``position`` (ndim,) in grid units -> metres (``origin + position * cell_size``), the
    last crop's ``yaw`` (cos, sin) -> radians, ``pose_logstd`` -> standard deviations in
    metres and radians; None without a position output. With the heads' class ``probs``, a
    yaw more than 90 degrees from the most probable ``theta`` class's heading is turned
    round (the class also reads the motion, which knows the front), and ``turning`` is the
    action head's probability of ``turn_left`` or ``turn_right``."""
    if "position" not in regressions:
        return None
    nd, cell = task.ndim, np.asarray(task.cell_size, np.float64)[: task.ndim]
    p = np.asarray(regressions["position"], np.float64)[:nd]
    z = PoseMeasurement(np.asarray(task.origin, np.float64)[:nd] + p * cell)
    if "yaw" in regressions and task.motion_model.heading:
        c, s = np.asarray(regressions["yaw"], np.float64).reshape(-1, 2)[-1]
        z.yaw = float(np.arctan2(s, c))
        if probs is not None and "theta" in probs:
            head = task.orientation_yaws[int(np.argmax(probs["theta"]))]
            if abs(wrap(z.yaw - head)) > np.pi / 2:
                z.yaw = float(wrap(z.yaw + np.pi))
    turns = list(task.motion_model.turn_actions(task))
    if turns and probs is not None and "action" in probs:
        z.turning = float(np.asarray(probs["action"])[turns].sum())
    if "pose_logstd" in regressions:
        ls = np.asarray(regressions["pose_logstd"], np.float64)
        z.position_sigma = np.exp(ls[:nd]) * cell
        if z.yaw is not None and len(ls) > nd:
            z.yaw_sigma = float(np.exp(ls[nd]))
    return z


def class_label(task: TaskSpec, head: str, index: int) -> Any:
    """The human reading of a class: a name (theta, action), a cell or a signed offset."""
    if head == "theta":
        return task.orientations[index]
    if head == "action":
        return task.actions[index]
    if head in aux_heads.names():
        return aux_heads.get(head).classes(task)[index]
    if head.startswith("d") and head in task.relative_heads:
        n = task.grid_shape[task.relative_heads.index(head)]
        return index - (n - 1)
    return index


def expert_record(task: TaskSpec, e: ExpertResult) -> dict[str, Any]:
    heads = {}
    for h, p in e.probs.items():
        i = int(p.argmax())
        heads[h] = {
            "label": class_label(task, h, i),
            "index": i,
            "p": round(float(p[i]), 6),
            "probs": [round(float(v), 6) for v in p],
        }
    return {
        "track_id": e.track_id,
        "box": [int(v) for v in e.box],
        "detection_score": round(float(e.detection_score), 6),
        "predicted": bool(e.predicted),
        "heads": heads,
        "decoded": e.decoded.to_dict() if e.decoded is not None else None,
        **({"pose": _rounded(e.pose)} if e.pose else {}),
        **({"velocity": _rounded(e.velocity)} if e.velocity else {}),
        **({"measured": _rounded(e.measured.pose())} if e.measured is not None else {}),
    }


def _rounded(d: dict[str, float]) -> dict[str, float]:
    return {k: round(float(v), 4) for k, v in d.items()}


def _frame_fields(task: TaskSpec, r: FrameResult) -> dict[str, Any]:
    d: dict[str, Any] = {
        "schema": SCHEMA_ID,
        "task": task.name,
        "source": r.source,
        "frame": int(r.frame),
        "stamp": round(float(r.stamp), 6),
        "found": r.found,
    }
    if not r.found:
        d["reason"] = r.reason or "no_expert"
    if r.released:
        d["released"] = [x.to_dict() for x in r.released]
    d["latency_ms"] = round(float(r.latency_ms), 3)
    return d


def jsonl_records(task: TaskSpec, r: FrameResult) -> list[dict[str, Any]]:
    """The JSONL lines of a frame: one per expert, or one ``found: false`` line
    (``released``, if any, on the first)."""
    base = _frame_fields(task, r)
    if not r.found:
        return [base]
    rest = {k: v for k, v in base.items() if k != "released"}
    return [{**(rest if i else base), **expert_record(task, e)} for i, e in enumerate(r.experts)]


def frame_message(task: TaskSpec, r: FrameResult, **extra: Any) -> dict[str, Any]:
    """The ROS message of a frame: frame fields, ``extra`` (age_ms, dropped) and ``experts``."""
    return {
        **_frame_fields(task, r),
        **extra,
        "experts": [expert_record(task, e) for e in r.experts],
    }


def check_record(d: dict[str, Any]) -> None:
    """Raise ValueError naming the field if ``d`` is not a valid ``sanet.result/1`` line or message."""
    schema = d.get("schema")
    if not isinstance(schema, str) or schema.split("/")[0] != SCHEMA:
        raise ValueError(f"schema: expected {SCHEMA_ID!r}, got {schema!r}")
    if schema != SCHEMA_ID:
        raise ValueError(f"schema: version {schema!r} is not {SCHEMA_ID!r}")
    for k, t in (("source", str), ("frame", int), ("stamp", (int, float)), ("found", bool)):
        if not isinstance(d.get(k), t):
            raise ValueError(f"{k}: expected {t}, got {d.get(k)!r}")
    experts = d["experts"] if "experts" in d else ([d] if d["found"] else [])
    if not d["found"] and d.get("reason") not in REASONS:
        raise ValueError(f"reason: expected one of {REASONS}, got {d.get('reason')!r}")
    for x in d.get("released", []):
        if not (isinstance(x.get("frame"), int) and isinstance(x.get("labels"), dict)):
            raise ValueError(f"released: expected {{track_id, frame, labels}} entries, got {x!r}")
    for e in experts:
        box = e.get("box")
        if not (isinstance(box, list) and len(box) == 4 and box[2] > box[0] and box[3] > box[1]):
            raise ValueError(f"box: expected [x1, y1, x2, y2] with x2 > x1, y2 > y1, got {box!r}")
        heads = e.get("heads")
        if not isinstance(heads, dict) or not heads:
            raise ValueError("heads: expected a non-empty object")
        for h, v in heads.items():
            probs = v.get("probs", [])
            if not probs or abs(sum(probs) - 1.0) > 1e-3 or v.get("index") != int(np.argmax(probs)):
                raise ValueError(f"heads.{h}: probs must sum to 1 and index be their argmax")
        if "decoded" not in e:
            raise ValueError("decoded: missing (null when no decoder runs)")
        for key in ("pose", "velocity", "measured"):
            v = e.get(key)
            if v is not None and not (
                isinstance(v, dict) and all(isinstance(x, int | float) for x in v.values())
            ):
                raise ValueError(f"{key}: expected an object of numbers, got {v!r}")
        if "pose" in e and not {"x", "y"} <= set(e["pose"]):
            raise ValueError(f"pose: expected at least x and y, got {e['pose']!r}")
