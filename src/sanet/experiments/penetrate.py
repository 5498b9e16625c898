"""The paper's downstream experiment (Section 4.6): learn the patrol by IRL, then penetrate it.

One run (:func:`play_run`): the attacker watches the two patrollers from its vantage point
for ``observe_seconds``; a recogniser turns the rendered RGB-D frames into per-frame
state-action labels; for each patroller the first ``count`` trajectories of ``length``
primitives (the paper's 10 x 5) are fed one by one to online MCE IRL
(:class:`sanet.lfo.irl.OnlineIRL`); the learnt policies predict where the patrollers will
be after the attacker last saw them, and the attacker starts at the time its predictions
give the best chance to reach the goal unseen (:mod:`sanet.lfo.game`). Success = unseen
at the goal, scored on the patrollers' true continuous poses.

:func:`run_penetration` runs ``runs`` runs (``sets`` sets of ``runs / sets``) for each
recogniser on the same episodes (a paired comparison: same patrols, same seeds), plus the
random-start attacker (the lower bound: the share of start times in the window that are
safe) and the share of runs where some start time is safe at all (the ceiling of any
start-time choice). Rendering, calibration and recognitions are stored under ``out``
and reused, so recognisers can be added by later calls with the same configuration;
``results.json``, ``report.md`` and ``penetration.png`` always cover every recogniser run
so far.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sanet.data.format import Episode, RecordingSet, atomic_write_json, read_json
from sanet.experiments.penetrate_report import (
    aggregate_runs,
    load_results,
    summarize_sets,
    write_report,
)
from sanet.lfo.features import FEATURE_SETS, patrol_features
from sanet.lfo.game import (
    Durations,
    GameConfig,
    attacker_path,
    interpolate_poses,
    path_track,
    plan_success,
    predict_states,
    true_safety,
    visibility_table,
)
from sanet.lfo.irl import IRLConfig, OnlineIRL, fit_irl, pair_counts, policy_agreement
from sanet.lfo.mdp import MDPConfig, PatrolMDP, route_policy
from sanet.lfo.primitives import ObserveConfig, observe
from sanet.runtime.checkpoint import read_model_info

RECOGNIZERS = ("gt", "centroid", "sanet")

# The lab-like hallway of the main job and the reproduction (one building, an observer
# parked at a marked spot); the vantage and the route families are set per experiment.
GAME_HALLWAY: dict[str, Any] = {
    "appearance_seed": 0,
    "camera_height": [0.7, 0.8],
    "yaw_jitter_deg": 2.0,
    "tilt_jitter_deg": 1.0,
    "camera_jitter": 0.02,
}


@dataclass
class PenetrationConfig:
    """Everything that fixes a penetration experiment's results (saved in ``config.json``).

    ``world`` holds patrol-world options (the hallway's look and camera); ``vantage`` is the
    attacker's start and viewpoint (a :data:`sanet.sim.patrol.VANTAGES` name: a model must
    have been trained on it), and ``route_families`` exclude the side-corridor loop, which
    would drive through the attacker's goal corridor. ``planner_replays``: extra rollout
    seeds each run's decision is also made with (scored, not played: the run's result is
    its first decision).
    """

    runs: int = 30
    sets: int = 3
    seed: int = 0
    vantage: str = "west_end"
    observe_seconds: float = 150.0
    fps: float = 3.0
    width: int = 320
    height: int = 240
    world: dict[str, Any] = field(default_factory=lambda: dict(GAME_HALLWAY))
    route_families: tuple[str, ...] = ("nested", "tandem")
    calibration_episodes: int = 6
    calibration_frames: int = 40
    min_visible: float = 0.25
    features: str = "lanes"
    online: bool = True
    planner_replays: int = 3
    detector: str = "mog2"
    mdp: MDPConfig = field(default_factory=MDPConfig)
    observe: ObserveConfig = field(default_factory=ObserveConfig)
    irl: IRLConfig = field(default_factory=IRLConfig)
    game: GameConfig = field(default_factory=GameConfig)

    def __post_init__(self) -> None:
        from sanet.sim.patrol import VANTAGES

        if self.runs < 1 or self.sets < 1 or self.runs % self.sets:
            raise ValueError(
                f"runs ({self.runs}) must be a positive multiple of sets ({self.sets})"
            )
        if self.vantage not in VANTAGES:
            raise ValueError(f"unknown vantage {self.vantage!r}; known: {', '.join(VANTAGES)}")
        if tuple(self.game.start) != tuple(VANTAGES[self.vantage].cell):
            raise ValueError(
                f"the attacker starts where it watches: game.start {tuple(self.game.start)} "
                f"must be vantage {self.vantage!r}'s cell {VANTAGES[self.vantage].cell}"
            )
        if self.observe_seconds * self.fps < 10:
            raise ValueError("observe_seconds x fps must give at least 10 frames")
        if self.features not in FEATURE_SETS:
            raise ValueError(f"features must be one of {FEATURE_SETS}, got {self.features!r}")
        if self.planner_replays < 0:
            raise ValueError(f"planner_replays must be >= 0, got {self.planner_replays}")
        if self.calibration_episodes < 1 or self.calibration_frames < 10:
            raise ValueError("the centroid calibration needs >= 1 episode of >= 10 frames")

    @property
    def observe_frames(self) -> int:
        return int(round(self.observe_seconds * self.fps))

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))


class Experiment:
    """The MDP, features, attacker path and planner tables of one configuration."""

    def __init__(self, cfg: PenetrationConfig, task: Any):
        self.cfg, self.task = cfg, task
        self.mdp = PatrolMDP(task, cfg.mdp)
        self.features = patrol_features(self.mdp, cfg.features)
        g = cfg.game
        self.path = attacker_path(task, g.start, g.goal)
        self.track = path_track(task, self.path, g.speed, g.step)
        self.vis = visibility_table(self.mdp, self.track, g)
        self.fine_steps = (g.candidates - 1) * g.substeps + len(self.track)

    def total_frames(self) -> int:
        """Frames the patrol is planned for: observation, waiting window, the run, margin."""
        horizon = self.fine_steps * self.cfg.game.step
        return self.cfg.observe_frames + int(math.ceil(horizon * self.cfg.fps)) + 3

    def game_times(self) -> np.ndarray:
        t0 = self.cfg.observe_frames / self.cfg.fps  # the first frame not observed
        return t0 + np.arange(self.fine_steps) * self.cfg.game.step

    def learn(self, obs: Any) -> np.ndarray:
        """The patroller's policy from its trajectories: online (one update each) or batch."""
        if self.cfg.online:
            learner = OnlineIRL(self.mdp, self.features, self.cfg.irl)
            for s, a in obs.trajectories:
                learner.update(s, a)
            return learner.policy
        s = np.concatenate([t[0] for t in obs.trajectories]) if obs.trajectories else []
        a = np.concatenate([t[1] for t in obs.trajectories]) if obs.trajectories else []
        r = fit_irl(self.mdp, self.features, pair_counts(self.mdp, s, a), self.cfg.irl)
        return r.policy


def play_run(
    exp: Experiment,
    rec: dict[str, np.ndarray],
    obs_times: np.ndarray,
    truth: dict[str, Any],
    safe: np.ndarray,
    seed: tuple[int, ...],
) -> dict[str, Any]:
    """Observe, learn and go for one run with one recogniser's labels ``rec`` (``(F, K)``).

    The learnt model is deterministic; the plan depends on the rollouts' seed. Besides the
    run's own decision (``success``), ``replays`` holds the outcomes of the decisions made
    with ``cfg.planner_replays`` other rollout seeds: the same learner, less luck.
    """
    cfg, mdp = exp.cfg, exp.mdp
    at = exp.game_times()
    learnt, agree, n_traj, pairs = [], [], [], []
    for k in range(rec["X"].shape[1]):
        cells = np.stack([rec["X"][:, k], rec["Y"][:, k]], 1)
        obs = observe(mdp, obs_times, cells, rec["theta"][:, k], rec["action"][:, k], cfg.observe)
        policy = exp.learn(obs)
        learnt.append((policy, Durations.from_observed(mdp, obs.durations), obs))
        route = truth["routes"][k]
        expert = route_policy(
            mdp, [tuple(c) for c in route["cells"]], 1 if route["turn"] == "left" else -1
        )
        agree.append(policy_agreement(policy, expert))
        n_traj.append(len(obs.trajectories))
        pairs.append(int(sum(len(t[0]) for t in obs.trajectories)))

    def decide(seeds: tuple[int, ...]) -> tuple[int, float]:
        preds = []
        for k, (policy, dur, obs) in enumerate(learnt):
            rng = np.random.default_rng(np.random.SeedSequence([*seeds, k]))
            preds.append(
                predict_states(
                    mdp, policy, dur, obs.last_state, obs.last_time, at, cfg.game.rollouts, rng
                )
            )
        p = plan_success(exp.vis, preds, cfg.game)
        return int(np.argmax(p)), float(p.max())

    best, p_best = decide(seed)
    replays = [bool(safe[decide((*seed, 1000 + j))[0]]) for j in range(cfg.planner_replays)]
    return {
        "success": bool(safe[best]),
        "start_s": best * cfg.game.dt,
        "predicted_success": p_best,
        "replays": replays,
        "policy_agreement": float(np.mean(agree)),
        "trajectories": n_traj,
        "pairs": pairs,
    }


def _play_runs(out: str, cfg: PenetrationConfig, name: str, runs: list[tuple[int, str]]) -> list:
    """Play runs ``[(index, episode name)]`` with recogniser ``name``'s stored labels (in a
    worker process); each result carries the recognition accuracy on the observed frames."""
    from sanet.experiments.penetrate_data import (
        cached_recognition,
        load_truth,
        recognition_accuracy,
    )
    from sanet.tasks import PATROL

    root = Path(out) / "data" / "observe"
    exp = Experiment(cfg, PATROL)
    at = exp.game_times()
    results = []
    for i, n in runs:
        ep, truth = Episode(root / "episodes" / n), load_truth(root, n)
        rec, _ = cached_recognition(Path(out) / "recognitions" / name / f"{n}.json", None, None)
        poses = interpolate_poses(truth["times"], truth["poses"], at)
        safe = true_safety(PATROL, poses, exp.track, cfg.game)
        obs_times = np.arange(ep.num_frames) / cfg.fps
        t0 = time.time()
        r = play_run(exp, rec, obs_times, truth, safe, (cfg.seed, i))
        acc = recognition_accuracy(rec, ep, cfg.min_visible, PATROL.actions)
        r.update(run=i, episode=n, accuracy=acc, seconds=time.time() - t0)
        results.append(r)
    return results


def _check_recognizers(recognizers: list[tuple[str, str | None]]) -> None:
    for name, model in recognizers:
        if name not in RECOGNIZERS:
            raise ValueError(f"unknown recognizer {name!r}; known: {', '.join(RECOGNIZERS)}")
        if (name == "sanet") != (model is not None):
            raise ValueError("the sanet recognizer needs a model folder, the others none")
        if model is not None and not Path(model).is_dir():
            raise FileNotFoundError(f"{model}: no such SA-Net model folder")


def _generator(cfg: PenetrationConfig, episodes: int, frames: int, seed: int) -> Any:
    """The patrol generator of this experiment's hallway, seen from the attacker's vantage."""
    from sanet.sim.generator import GeneratorConfig
    from sanet.sim.sensor import SensorConfig

    world = {
        **cfg.world,
        "vantages": [cfg.vantage],
        "route_families": list(cfg.route_families),
        "vantage_order": "random",
    }
    return GeneratorConfig(
        world="patrol",
        episodes=episodes,
        frames=frames,
        fps=cfg.fps,
        seed=seed,
        sensor=SensorConfig(width=cfg.width, height=cfg.height),
        world_config=world,
    )


def run_penetration(
    out_dir: str | Path,
    recognizers: list[tuple[str, str | None]],
    cfg: PenetrationConfig | None = None,
    workers: int = 2,
    progress: bool = False,
) -> dict[str, Any]:
    """Run the experiment for ``recognizers`` (``("gt", None)``, ``("centroid", None)``,
    ``("sanet", MODEL_DIR)``) into ``out_dir``; returns the merged ``results.json``.

    Re-running with the same configuration reuses the rendered episodes, the centroid
    calibration and the recognitions stored in ``out_dir``; another configuration is an
    error (a results folder never mixes two).
    """
    from sanet.experiments.penetrate_data import (
        cached_recognition,
        calibrate_centroid,
        in_processes,
        load_truth,
        recognise_episodes,
        recognizer_tag,
        render_observations,
    )
    from sanet.tasks import PATROL

    cfg = cfg or PenetrationConfig()
    _check_recognizers(recognizers)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg_path = out / "config.json"
    if cfg_path.exists() and read_json(cfg_path) != cfg.to_dict():
        raise ValueError(
            f"{cfg_path}: {out} holds a run with another configuration; use another --out"
        )
    atomic_write_json(cfg_path, cfg.to_dict())
    t_start = time.time()
    results = load_results(out, cfg.to_dict())
    timings = results["timings"]

    exp = Experiment(cfg, PATROL)
    t0 = time.time()
    gen = _generator(cfg, cfg.runs, cfg.observe_frames, cfg.seed)
    root = render_observations(out / "data" / "observe", gen, exp.total_frames(), cfg.runs, workers)
    timings["render_s"] = timings.get("render_s", 0.0) + time.time() - t0
    names = [p.name for p in RecordingSet(root).episode_paths][: cfg.runs]
    truths = {n: load_truth(root, n) for n in names}
    at = exp.game_times()
    safe = {
        n: true_safety(
            PATROL,
            interpolate_poses(truths[n]["times"], truths[n]["poses"], at),
            exp.track,
            cfg.game,
        )
        for n in names
    }

    calibration = _generator(cfg, cfg.calibration_episodes, cfg.calibration_frames, cfg.seed + 7919)
    for name, model in recognizers:
        t0 = time.time()
        if name == "centroid":
            setup = calibrate_centroid(out, calibration, workers, progress)
            if setup is not None:
                timings["centroid_calibration_s"] = setup
        tag = recognizer_tag(name, model, cfg.detector)
        paths = {n: out / "recognitions" / name / f"{n}.json" for n in names}
        for n in names:  # stored ones must be this recogniser's (another model: another --out)
            if paths[n].exists():
                cached_recognition(paths[n], tag, None)
        todo = [n for n in names if not paths[n].exists()]
        jobs = 1 if name == "gt" else workers  # the labels need no second process
        shares = [todo[i::jobs] for i in range(jobs) if todo[i::jobs]]
        in_processes(recognise_episodes, [(name, model, str(out), cfg, sh) for sh in shares], jobs)
        seconds = sum(cached_recognition(paths[n], tag, None)[1] for n in names)
        rec_wall = time.time() - t0
        t0 = time.time()
        runs = list(enumerate(names))
        shares = [runs[i::workers] for i in range(workers) if runs[i::workers]]
        parts = in_processes(_play_runs, [(str(out), cfg, name, sh) for sh in shares], workers)
        per_run = sorted((r for part in parts for r in part), key=lambda r: r["run"])
        agg = aggregate_runs(per_run, cfg.sets, tag, seconds, time.time() - t0)
        agg["recognition_wall_s"] = rec_wall
        if model is not None:  # which network the report names
            agg["arch"] = read_model_info(model).arch
        results["recognizers"][name] = agg
    results["random"] = {
        "success": summarize_sets([float(np.mean(safe[n])) for n in names], cfg.sets)
    }
    results["feasible"] = {
        "success": summarize_sets([float(np.any(safe[n])) for n in names], cfg.sets)
    }
    timings["last_invocation_s"] = time.time() - t_start
    results["game"] = {
        "path": [list(c) for c in exp.path],
        "run_seconds": len(exp.track) * cfg.game.step,
        "candidates": cfg.game.candidates,
    }
    atomic_write_json(out / "results.json", results)
    write_report(results, out)
    return results
