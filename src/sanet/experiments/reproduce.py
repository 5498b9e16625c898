"""``sanet reproduce``: the paper's evaluation (Tables 2-5) on the simulated worlds, one command.

Steps (each writes its JSON under ``OUT/`` and is skipped when that JSON exists, so an
interrupted run resumes where it stopped):

1. data: a typical patrol set, four held-out robustness sets (``boxes``, ``human``,
   ``dim``: the paper's noise test; ``occlusion``: its 50% occlusion test) with other
   seeds, and a manipulation set;
2. Table 2: SA-Net k-fold CV on patrol and on manipulation; the two-stream CNN on the
   same patrol folds (action only);
3. Table 3: the four ablations, each a k-fold CV of the same model with one switch off;
4. Table 4: the centroid method on the same folds (calibrated on the training folds);
5. Table 5: SA-Net trained on all typical episodes and the centroid method calibrated
   on them, both scored on every robustness episode (mean ± std over episodes);
6. ``report.md`` + ``results.json``: every table with the paper's numbers beside ours,
   the orderings the paper claims checked one by one, data sizes and wall times.
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sanet.data.format import RecordingSet, atomic_write_json, atomic_write_text
from sanet.training.config import ABLATIONS, RunConfig

ROBUSTNESS = ("boxes", "human", "dim", "occlusion")

# The lab-like hallway the main job uses: one building (appearance seed), four vantage
# points looking along the corridor, an observer parked at marked spots (little jitter).
LAB_HALLWAY: dict[str, Any] = {
    "vantages": ["west_end", "east_end", "west_corner", "east_corner"],
    "appearance_seed": 0,
    "camera_height": [0.7, 0.8],
    "yaw_jitter_deg": 2.0,
    "tilt_jitter_deg": 1.0,
    "camera_jitter": 0.02,
    "vantage_order": "cycle",  # each vantage gets its share of episodes (and of every fold)
}


@dataclass
class ReproduceConfig:
    """Sizes of a reproduction run. ``quick()`` is small enough for CI."""

    seed: int = 0
    patrol_episodes: int = 40
    frames: int = 50
    # 3 Hz: the observer keeps every 10th frame of a 30 Hz Kinect; at 10 Hz the patrollers
    # (0.3 m/s) move 3 cm between t-2, t-1 and t, too little for orientation and action
    fps: float = 3.0
    width: int = 320
    height: int = 240
    robust_episodes: int = 5  # per robustness scenario, as the paper's 5 runs each
    manipulation_episodes: int = 20
    folds: int = 5
    size: str = "quick"
    epochs: int = 6
    # the ablations run on the first ``ablation_folds`` folds of the same split (the paper ran
    # them "on a smaller data set") and are compared with SA-Net on those same folds
    ablation_folds: int | None = 2
    two_stream_epochs: int = 6
    workers: int = 2
    ablations: tuple[str, ...] = tuple(ABLATIONS)
    patrol_world: dict[str, Any] = field(
        default_factory=lambda: dict(LAB_HALLWAY)
    )  # every patrol set

    def __post_init__(self) -> None:
        if self.patrol_episodes < self.folds:
            raise ValueError(
                f"patrol_episodes ({self.patrol_episodes}) must be >= folds ({self.folds})"
            )
        if self.ablation_folds is not None and not 1 <= self.ablation_folds <= self.folds:
            raise ValueError(
                f"ablation_folds must be 1..folds ({self.folds}), got {self.ablation_folds}"
            )
        if self.fps <= 0:
            raise ValueError(f"fps must be positive, got {self.fps}")
        if 0 < self.manipulation_episodes < self.folds:
            raise ValueError(f"manipulation_episodes must be 0 or >= folds ({self.folds})")
        unknown = set(self.ablations) - set(ABLATIONS)
        if unknown:
            raise ValueError(f"unknown ablations {sorted(unknown)}; known: {', '.join(ABLATIONS)}")

    @classmethod
    def quick(cls, seed: int = 0) -> ReproduceConfig:
        return cls(seed=seed, patrol_episodes=6, frames=40, width=160, height=120, robust_episodes=1,
                   manipulation_episodes=3, folds=3, epochs=1, ablation_folds=2, two_stream_epochs=1)  # fmt: skip


class Reproduction:
    """Runs the steps of a reproduction into ``out`` (resumable) and writes the report."""

    def __init__(
        self,
        out: str | os.PathLike,
        cfg: ReproduceConfig,
        progress: bool = False,
        threads: int = 0,
    ):
        """``threads``: torch threads per training (0 = torch's default); results do not
        depend on it, so it is not part of the configuration."""
        self.out, self.cfg, self.progress, self.threads = Path(out), cfg, progress, threads
        self.out.mkdir(parents=True, exist_ok=True)
        cfg_path = self.out / "reproduce_config.json"
        if cfg_path.exists():
            old = json.loads(cfg_path.read_text())
            if old != json.loads(json.dumps(asdict(cfg))):
                raise ValueError(
                    f"{cfg_path}: {self.out} holds a run with another configuration; use another --out"
                )
        atomic_write_json(cfg_path, asdict(cfg))
        self.timings: dict[str, float] = {}

    # -- helpers ------------------------------------------------------------------------
    def _step(self, name: str, fn) -> dict[str, Any]:
        path = self.out / "steps" / f"{name}.json"
        if path.exists():
            return json.loads(path.read_text())
        t0 = time.time()
        result = fn()
        result["seconds"] = time.time() - t0
        atomic_write_json(path, result)
        return result

    def run_config(self, ablation: str | None = None) -> RunConfig:
        return RunConfig.make(size=self.cfg.size, ablation=ablation, epochs=self.cfg.epochs,
                              seed=self.cfg.seed, threads=self.threads)  # fmt: skip

    def data(self, name: str) -> Path:
        return self.out / "data" / name

    # -- steps --------------------------------------------------------------------------
    def generate(self) -> dict[str, Any]:
        from sanet.sim.generator import GeneratorConfig, RunOptions, generate
        from sanet.sim.sensor import SensorConfig

        c = self.cfg
        sets = [("patrol", "patrol", "typical", c.patrol_episodes, c.seed)]
        sets += [
            (f"patrol_{s}", "patrol", s, c.robust_episodes, c.seed + 1000 * (i + 1))
            for i, s in enumerate(ROBUSTNESS)
        ]
        if c.manipulation_episodes:
            sets.append(
                ("manipulation", "manipulation", "typical", c.manipulation_episodes, c.seed)
            )
        out = {}
        for name, world, scenario, episodes, seed in sets:
            g = GeneratorConfig(world=world, episodes=episodes, frames=c.frames, fps=c.fps, seed=seed, scenario=scenario,
                                sensor=SensorConfig(width=c.width, height=c.height),
                                world_config=dict(c.patrol_world) if world == "patrol" else {})  # fmt: skip
            out[name] = generate(
                self.data(name),
                g,
                RunOptions(workers=c.workers, resume=True, progress=self.progress),
            )
        return out

    def sanet_cv(self, dataset: str, ablation: str | None = None) -> dict[str, Any]:
        from sanet.training.cv import cross_validate
        from sanet.training.report import write_cv_outputs

        tag = f"{dataset}_{ablation or 'full'}"
        out = self.out / "cv" / tag

        only = None
        if ablation is not None and self.cfg.ablation_folds is not None:
            only = list(range(self.cfg.ablation_folds))

        def run():
            cross_validate(self.data(dataset), self.run_config(ablation), out, folds=self.cfg.folds,
                           progress=self.progress, label=f"SA-Net {ablation or ''}".strip(),
                           only_folds=only)  # fmt: skip
            cv = json.loads((out / "cv.json").read_text())
            write_cv_outputs(cv, RecordingSet(self.data(dataset)).task, out)
            res = {k: cv[k] for k in ("summary", "num_samples", "num_episodes", "seconds")}
            res["per_fold"] = {str(f["fold"]): f["accuracy"] for f in cv["folds"]}
            return res

        return self._step(f"cv_{tag}", run)

    def two_stream(self) -> dict[str, Any]:
        from sanet.data.dataset import SampleCache, build_cache
        from sanet.experiments.baselines.methods import two_stream_cv
        from sanet.experiments.baselines.two_stream import TwoStreamConfig

        def run():
            run_cfg = self.run_config()
            cache = SampleCache(
                build_cache(self.data("patrol"), run_cfg.sample, progress=self.progress)
            )
            cfg = TwoStreamConfig(epochs=self.cfg.two_stream_epochs, seed=self.cfg.seed)
            r = two_stream_cv(self.data("patrol"), cache, self.out / "two_stream", self.cfg.folds,
                              self.cfg.seed, cfg)  # fmt: skip
            return {"summary": r.summary}

        return self._step("two_stream_patrol", run)

    def centroid_cv(self) -> dict[str, Any]:
        from sanet.data.dataset import SampleCache, build_cache
        from sanet.experiments.baselines.methods import centroid_cv

        def run():
            cache = SampleCache(build_cache(self.data("patrol"), self.run_config().sample,
                                            progress=self.progress))  # fmt: skip
            r = centroid_cv(self.data("patrol"), cache, self.out / "centroid", self.cfg.folds,
                            self.cfg.seed)  # fmt: skip
            rates = [f["info"]["detection_rate"] for f in r.folds]
            return {"summary": r.summary, "summary_balanced": r.summary_balanced,
                    "detection": {"detection": {"mean": 100 * float(np.mean(rates)),
                                                "std": 100 * float(np.std(rates))}}}  # fmt: skip

        return self._step("centroid_patrol", run)

    def robustness(self) -> dict[str, Any]:
        def run():
            from sanet.experiments.baselines import calibrate, evaluate_centroid, scoring_samples
            from sanet.training.api import predict_dataset, train_dataset

            run_cfg = self.run_config()
            model = train_dataset(
                self.data("patrol"), run_cfg, self.out / "robust_model", progress=self.progress
            )
            names = [p.name for p in RecordingSet(self.data("patrol")).episode_paths]
            centroid_cfg = calibrate(self.data("patrol"), names, None, scoring_samples(self.data("patrol"),
                                                                                       sample=run_cfg.sample))  # fmt: skip
            out: dict[str, Any] = {"sanet": {}, "centroid": {}}
            for s in ROBUSTNESS:
                root = self.data(f"patrol_{s}")
                cache, idx, probs = predict_dataset(model.model_dir, root, progress=self.progress)
                out["sanet"][s] = per_episode_accuracy(cache, idx, probs)
                samples = scoring_samples(root, sample=run_cfg.sample)
                out["centroid"][s] = {ep: evaluate_centroid(root, centroid_cfg, [ep], samples)["accuracy"]
                                      for ep in sorted(samples)}  # fmt: skip
            return out

        return self._step("robustness", run)

    def step_names(self) -> list[str]:
        """Every step after ``generate``, longest first (the order parallel jobs take them)."""
        names = ["cv_patrol_full", *(f"cv_patrol_{a}" for a in self.cfg.ablations)]
        names += ["robustness", "two_stream_patrol"]
        if self.cfg.manipulation_episodes:
            names.append("cv_manipulation_full")
        return [*names, "centroid_patrol"]

    def run_step(self, name: str) -> dict[str, Any]:
        """Run (or load) one step by name."""
        if name.startswith("cv_"):
            dataset, _, tag = name[3:].partition("_")
            return self.sanet_cv(dataset, None if tag == "full" else tag)
        steps = {"robustness": self.robustness, "two_stream_patrol": self.two_stream,
                 "centroid_patrol": self.centroid_cv}  # fmt: skip
        if name not in steps:
            raise ValueError(f"unknown reproduction step {name!r}; known: {self.step_names()}")
        return steps[name]()

    def _build_caches(self) -> None:
        """Build every sample cache the steps share, before parallel jobs read them."""
        from sanet.data.dataset import build_cache

        for a in (None, *self.cfg.ablations):
            build_cache(self.data("patrol"), self.run_config(a).sample, progress=self.progress)
        if self.cfg.manipulation_episodes:
            build_cache(self.data("manipulation"), self.run_config().sample, progress=self.progress)

    def run_all(self, jobs: int = 1) -> Path:
        """Every step, then the report. ``jobs`` > 1 runs that many steps at once in
        separate processes (one torch thread each); each step's result is the same."""
        t0 = time.time()
        gen = self._step("generate", self.generate)
        todo = [n for n in self.step_names() if not (self.out / "steps" / f"{n}.json").exists()]
        if jobs > 1 and len(todo) > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self._build_caches()
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
                futures = [pool.submit(_pool_step, str(self.out), self.cfg, n) for n in todo]
                for fut in futures:
                    fut.result()  # re-raises a failed step's error here
        steps = {n: self.run_step(n) for n in self.step_names()}  # loads what the jobs wrote
        results: dict[str, Any] = {"generate": gen, "sanet_patrol": steps["cv_patrol_full"]}
        if self.cfg.manipulation_episodes:
            results["sanet_manipulation"] = steps["cv_manipulation_full"]
        results["two_stream_patrol"] = steps["two_stream_patrol"]
        results["centroid_patrol"] = steps["centroid_patrol"]
        results["ablations"] = {a: steps[f"cv_patrol_{a}"] for a in self.cfg.ablations}
        results["robustness"] = steps["robustness"]
        results["config"] = asdict(self.cfg)
        results["machine"] = {"platform": platform.platform(), "cpus": os.cpu_count(), "jobs": jobs}
        results["wall_seconds_this_invocation"] = time.time() - t0
        results["step_seconds"] = {
            k: v.get("seconds")
            for k, v in results.items()
            if isinstance(v, dict) and "seconds" in v
        }
        atomic_write_json(self.out / "results.json", results)
        from sanet.experiments.report import render_report, write_report_plots

        write_report_plots(results, self.out)
        atomic_write_text(self.out / "report.md", render_report(results, self.out))
        return self.out / "report.md"


def _pool_step(out: str, cfg: ReproduceConfig, name: str) -> str:
    """One step in a worker process of :meth:`Reproduction.run_all` (one thread each)."""
    import cv2
    import torch

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    Reproduction(out, cfg, threads=1).run_step(name)
    return name


def per_episode_accuracy(
    cache, idx: np.ndarray, probs: dict[str, np.ndarray]
) -> dict[str, dict[str, float]]:
    """Accuracy per head of every episode of a cache: episode -> head -> accuracy."""
    out: dict[str, dict[str, float]] = {}
    eps = cache.meta[idx, 0]
    for e in np.unique(eps):
        sel = eps == e
        out[cache.episode_names[int(e)]] = {
            h: float(np.mean(p[sel].argmax(1) == cache.targets(h)[idx][sel]))
            for h, p in probs.items()
        }
    return out
