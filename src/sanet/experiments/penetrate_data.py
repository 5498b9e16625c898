"""What the attacker sees: the patrol rendered from its vantage point, and three recognisers.

**Observation sets.** Run ``i`` of a penetration experiment is episode ``i`` of a patrol
data set: the patrol world plans the whole episode (observation *and* game) from the
episode's seed, but only the first ``observe_frames`` frames are rendered and written
(:class:`_ObservedPrefix` wraps the world so :func:`sanet.sim.episode.write_episode` does
exactly that; no change to the simulator). The patrollers' poses over the whole horizon
and their routes are kept beside the episode in ``truth/ep_XXXXX.json``: the game is
scored on them, never shown to the attacker.

**Recognisers** give per-frame labels ``X, Y, theta, action`` for each patroller
(``(F, K)`` class arrays, ``-1`` = not recognised in that frame):

* ``gt``: the episode's labels wherever the patroller is visible (at least
  ``min_visible`` of it, the samples' rule), the upper bound;
* ``centroid``: the colour-marker centroid method of Bogert & Doshi
  (:mod:`sanet.experiments.baselines.centroid`), calibrated on separately generated
  training episodes of the same hallway and vantage, never on the runs;
* ``sanet``: a trained SA-Net checkpoint run frame by frame through the runtime
  streaming runtime (:func:`sanet_runtime` is the one place that makes it).

The observer must tell the two patrollers apart to learn each one's policy. Every
recogniser's detections are assigned to patrollers by their image position against the
patrollers' true boxes of that frame (the centroid scoring's own rule), i.e. identities
are given (as distinct markers would); states and actions are the recogniser's own.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from sanet.data.format import Episode, RecordingSet, atomic_write_json, open_for_writing, read_json
from sanet.sim.world import Animation, EpisodePlan

HEADS = ("X", "Y", "theta", "action")


class _ObservedPrefix:
    """A World that plans ``total_frames`` frames with ``world`` and hands out the first ones.

    ``write_episode`` asks for ``cfg.frames`` (the observation); the plan is made for the
    whole horizon from the same random stream, so the rendered prefix and the scored
    future are one patrol. The full plan is kept in ``last_plan``.
    """

    def __init__(self, world: Any, total_frames: int):
        self.world, self.total_frames = world, total_frames
        self.name, self.task, self.config = world.name, world.task, world.config
        self.last_plan: EpisodePlan | None = None

    def plan_episode(self, rng, frames, fps, scenario, sensor, index=0) -> EpisodePlan:
        plan = self.world.plan_episode(rng, self.total_frames, fps, scenario, sensor, index)
        self.last_plan = plan
        cut = slice(0, frames)
        anim = Animation(
            {k: v[cut] for k, v in plan.animation.positions.items()},
            {k: v[cut] for k, v in plan.animation.quaternions.items()},
            {k: v[cut] for k, v in plan.animation.joints.items()},
        )
        orient = None if plan.expert_orientation is None else plan.expert_orientation[cut]
        return dataclasses.replace(
            plan,
            times=plan.times[cut],
            expert_poses=plan.expert_poses[cut],
            expert_centers=plan.expert_centers[cut],
            animation=anim,
            expert_orientation=orient,
        )


def _write_run(root: str, gen: Any, total_frames: int, index: int) -> int:
    """Render episode ``index``'s observation and store its truth (in a worker process)."""
    import cv2

    from sanet.sim.config import make_world
    from sanet.sim.episode import write_episode

    cv2.setNumThreads(1)
    world = _ObservedPrefix(make_world(gen.world, gen.world_config), total_frames)
    path = write_episode(world, gen, Path(root), index)
    plan = world.last_plan
    truth = {
        "times": plan.times.tolist(),
        "poses": plan.expert_poses[..., [0, 1, 3]].tolist(),  # x, y, yaw per frame and expert
        "routes": plan.info["routes"],
        "route_family": plan.info["route_family"],
        "observe_frames": gen.frames,
    }
    atomic_write_json(Path(root) / "truth" / f"{path.name}.json", truth)
    return index


def render_observations(root: Path, gen: Any, total_frames: int, runs: int, workers: int) -> Path:
    """The observation set of ``runs`` runs in ``root`` (resumable: finished runs are kept)."""
    from sanet.sim.generator import build_meta

    meta = build_meta(gen)
    meta["penetration"] = {"total_frames": total_frames}
    open_for_writing(root, meta, resume=True)
    todo = [
        i
        for i in range(runs)
        if not (root / "episodes" / f"ep_{i:05d}" / "episode.json").exists()
        or not (root / "truth" / f"ep_{i:05d}.json").exists()
    ]
    for i in todo:  # an episode without its truth is redone whole
        done = root / "episodes" / f"ep_{i:05d}"
        if done.exists():
            shutil.rmtree(done)
    if workers <= 1 or len(todo) <= 1:
        for i in todo:
            _write_run(str(root), gen, total_frames, i)
    else:
        with ProcessPoolExecutor(
            min(workers, len(todo)), mp_context=mp.get_context("spawn")
        ) as pool:
            n = len(todo)
            list(pool.map(_write_run, [str(root)] * n, [gen] * n, [total_frames] * n, todo))
    return root


def load_truth(root: Path, name: str) -> dict[str, Any]:
    t = read_json(Path(root) / "truth" / f"{name}.json")
    t["times"], t["poses"] = np.asarray(t["times"]), np.asarray(t["poses"], dtype=np.float64)
    return t


# -- recognisers -------------------------------------------------------------------------------
def visible_mask(episode: Episode, min_visible: float) -> np.ndarray:
    """``(F, K)`` True where the patroller is in view (box known, visible >= ``min_visible``)."""
    lab = episode.labels
    vis = np.zeros((episode.num_frames, episode.num_experts), dtype=bool)
    ok = (lab["visible"] >= min_visible) & (lab["x1"] >= 0) & (lab["x2"] > lab["x1"])
    vis[lab["frame"][ok], lab["expert"][ok]] = True
    return vis


def label_table(episode: Episode) -> dict[str, np.ndarray]:
    """The episode's own labels as ``(F, K)`` arrays per head."""
    lab = episode.labels
    out = {}
    for h in HEADS:
        a = np.full((episode.num_frames, episode.num_experts), -1, dtype=np.int64)
        a[lab["frame"], lab["expert"]] = lab[h]
        out[h] = a
    return out


def recognise_gt(episode: Episode, min_visible: float) -> dict[str, np.ndarray]:
    vis = visible_mask(episode, min_visible)
    return {h: np.where(vis, v, -1) for h, v in label_table(episode).items()}


def recognise_centroid(episode: Episode, task: Any, cfg: Any) -> dict[str, np.ndarray]:
    from sanet.experiments.baselines.centroid import predict_episode

    p = predict_episode(episode, task, cfg)
    return {h: np.where(p["detected"], p[h], -1).astype(np.int64) for h in HEADS}


def sanet_runtime(model: str, detector: str) -> Any:
    """The streaming runtime (ONNX Runtime, one thread) a ``sanet`` recogniser runs on: the
    one place this experiment calls :mod:`sanet.runtime`."""
    from sanet.runtime import RuntimeConfig, StreamRuntime

    return StreamRuntime(
        RuntimeConfig(str(model), detector, threads=1, decode="none"), log=lambda *_: None
    )


def assign_to_experts(boxes: list, truth_boxes: np.ndarray, min_iou: float = 0.1) -> np.ndarray:
    """Detection index for each patroller (``-1``: none): Hungarian on IoU with true boxes."""
    out = np.full(len(truth_boxes), -1, dtype=np.int64)
    valid = np.flatnonzero(truth_boxes[:, 0] >= 0)
    if not boxes or not len(valid):
        return out
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    t = truth_boxes[valid].astype(np.float64)
    lo, hi = np.maximum(t[:, None, :2], b[None, :, :2]), np.minimum(t[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(hi - lo, 0, None), axis=2)
    iou = inter / np.maximum(_area(t)[:, None] + _area(b)[None, :] - inter, 1e-9)
    for r, c in zip(*linear_sum_assignment(-iou), strict=True):
        if iou[r, c] >= min_iou:
            out[valid[r]] = c
    return out


def _area(boxes: np.ndarray) -> np.ndarray:
    return np.prod(np.clip(boxes[..., 2:] - boxes[..., :2], 0, None), axis=-1)


def recognise_sanet(episode: Episode, runtime: Any, model: str) -> dict[str, np.ndarray]:
    """The recogniser on the observed frames: per frame the runtime's per-head
    probabilities for each detection, given to the patroller whose true box it overlaps
    (identities as distinct markers would give them); then each patroller's track is
    sequence-decoded offline (Viterbi, the checkpoint's ``decoder.json``), as
    ``sanet predict`` does; a model without a decoder gives its raw labels."""
    from sanet.decoding import decode_samples, load_decoder
    from sanet.experiments.baselines.centroid import episode_boxes

    F, K = episode.num_frames, episode.num_experts
    out = {h: np.full((F, K), -1, dtype=np.int64) for h in HEADS}
    boxes = episode_boxes(episode)
    fps = float(episode.info.get("fps", 3.0))
    runtime.start(episode.name, episode.camera, episode.background())
    seen: list[tuple[int, int, dict[str, np.ndarray]]] = []  # frame, patroller, probs
    for f in range(F):
        res = runtime.process(episode.rgb(f), episode.depth_mm(f), f / fps, frame=f)
        match = assign_to_experts([e.box for e in res.experts], boxes[f])
        for k in np.flatnonzero(match >= 0):
            seen.append((f, int(k), res.experts[match[k]].probs))
    if not seen:
        return out
    frames = np.array([f for f, _, _ in seen])
    experts = np.array([k for _, k, _ in seen])
    probs = {h: np.stack([p[h] for _, _, p in seen]) for h in HEADS}
    decoder = load_decoder(model)
    if decoder is None:
        labels = {h: v.argmax(1) for h, v in probs.items()}
    else:
        labels = decode_samples(decoder, probs, experts, frames, "viterbi")
    for h in HEADS:
        out[h][frames, experts] = labels[h]
    return out


def cached_recognition(
    path: Path, tag: dict[str, Any] | None, make
) -> tuple[dict[str, np.ndarray], float]:
    """A recognition stored at ``path`` for the recogniser described by ``tag`` (``None``:
    any), else made by ``make()`` and stored; with the seconds it took to make."""
    if path.exists():
        stored = read_json(path)
        if tag is not None and stored.get("tag") != json.loads(json.dumps(tag)):
            raise ValueError(
                f"{path}: recognised by {stored.get('tag')}, not {tag}; use another --out"
            )
        return {h: np.asarray(stored[h], dtype=np.int64) for h in HEADS}, stored.get("seconds", 0.0)
    t0 = time.time()
    rec = make()
    seconds = time.time() - t0
    atomic_write_json(path, {"tag": tag, "seconds": seconds, **{h: rec[h].tolist() for h in HEADS}})
    return rec, seconds


def recognition_accuracy(
    rec: dict[str, np.ndarray], episode: Episode, min_visible: float, actions: tuple[str, ...]
) -> dict[str, Any]:
    """Per head and joint accuracy on the frames where each patroller is in view, the
    recognition rate (share of those frames recognised at all) and the recall of every
    action (``recall_<action>``: its frames recognised as it; NaN if it never occurred)."""
    vis = visible_mask(episode, min_visible)
    truth = label_table(episode)
    n = int(vis.sum())
    if n == 0:
        return {"frames": 0}
    hit = {h: (rec[h] == truth[h]) & vis for h in HEADS}
    joint = np.logical_and.reduce([hit[h] for h in HEADS])
    out: dict[str, Any] = {h: float(hit[h].sum() / n) for h in HEADS}
    out["state_action"] = float(joint.sum() / n)
    out["recognised"] = float(((rec["X"] >= 0) & vis).sum() / n)
    out["frames"] = n
    for a, name in enumerate(actions):
        sel = vis & (truth["action"] == a)
        out[f"recall_{name}"] = float(hit["action"][sel].mean()) if sel.any() else float("nan")
    return out


def recognizer_tag(name: str, model: str | None, detector: str) -> dict[str, Any]:
    """What identifies a recogniser in the stored recognitions."""
    tag: dict[str, Any] = {"recognizer": name}
    if name == "sanet":
        tag.update(model=str(Path(model).resolve()), detector=detector)
    return tag


def calibrate_centroid(out: Path, calibration: Any, workers: int, progress: bool) -> float | None:
    """Calibrate the centroid method once, on the training episodes ``calibration`` (a
    GeneratorConfig) generated into ``out/data/calibration``, into
    ``out/centroid_config.json``; the seconds it took, ``None`` if it was there already."""
    from sanet.experiments.baselines.centroid_eval import calibrate
    from sanet.sim.generator import RunOptions, generate

    path = out / "centroid_config.json"
    if path.exists():
        return None
    t0 = time.time()
    root = out / "data" / "calibration"
    generate(root, calibration, RunOptions(workers=workers, resume=True, progress=progress))
    ccfg = calibrate(root, [p.name for p in RecordingSet(root).episode_paths])
    atomic_write_json(path, ccfg.to_dict())
    return time.time() - t0


def make_recognizer(name: str, model: str | None, out: Path, cfg: Any):
    """``recognise(episode) -> {head: (F, K) classes}`` for recogniser ``name`` (the centroid
    method reads its calibration from ``out``: :func:`calibrate_centroid` first)."""
    from sanet.tasks import PATROL

    if name == "gt":
        return lambda ep: recognise_gt(ep, cfg.min_visible)
    if name == "sanet":
        runtime = sanet_runtime(model, cfg.detector)
        return lambda ep: recognise_sanet(ep, runtime, model)
    from sanet.experiments.baselines.centroid import CentroidConfig

    ccfg = CentroidConfig.from_dict(read_json(out / "centroid_config.json"))
    return lambda ep: recognise_centroid(ep, PATROL, ccfg)


def recognise_episodes(name: str, model: str | None, out: str, cfg: Any, names: list[str]) -> None:
    """Recognise and store episodes ``names`` of ``out``'s observation set (in a worker
    process: one torch and one OpenCV thread)."""
    import cv2
    import torch

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    out_p = Path(out)
    make = make_recognizer(name, model, out_p, cfg)
    tag = recognizer_tag(name, model, cfg.detector)
    for n in names:
        ep = Episode(out_p / "data" / "observe" / "episodes" / n)
        cached_recognition(out_p / "recognitions" / name / f"{n}.json", tag, lambda ep=ep: make(ep))


def in_processes(fn: Any, jobs: list[tuple], workers: int) -> list[Any]:
    """``[fn(*job) for job in jobs]``, in ``workers`` spawned processes when that helps."""
    if workers <= 1 or len(jobs) <= 1:
        return [fn(*job) for job in jobs]
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=mp.get_context("spawn")) as pool:
        return list(pool.map(fn, *zip(*jobs, strict=True)))
