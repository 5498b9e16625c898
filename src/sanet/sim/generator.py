"""The generator core: seeded episodes of any world, rendered, labelled and written to disk.

``generate(out, GeneratorConfig(...), RunOptions(...))`` plans each episode with its
world (:class:`sanet.sim.world.World`), renders RGB, sensor-realistic depth and the
instance mask of every frame plus a background image, labels every expert with
:func:`sanet.labeling.label_track` and writes the episode with
:mod:`sanet.data.format` (atomically: an interrupted episode stays ``.partial``).

Reproducibility: episode ``i`` draws everything from ``SeedSequence([seed, i])``, so
its bytes do not depend on which worker or shard makes it, nor on the order. The run
options (workers, shard, resume, progress) are not part of the recorded config.

Adding a world: write a module with a config dataclass and a class implementing the
World protocol, and add one factory to :data:`WORLDS`.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import multiprocessing as mp
import os
import queue
import shutil
import signal
import sys
import threading
import time
import types
import typing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from tqdm import tqdm

from sanet.data.format import open_for_writing
from sanet.sim.episode import write_episode
from sanet.sim.scenarios import get_scenario
from sanet.sim.sensor import SensorConfig
from sanet.sim.world import World


def dataclass_from_dict(cls: type, values: dict[str, Any]) -> Any:
    """Build config dataclass ``cls`` from a (JSON) dict: nested configs and tuples restored,
    unknown keys rejected with the list of valid ones."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(values) - names
    if unknown:
        raise ValueError(
            f"{cls.__name__}: unknown option(s) {sorted(unknown)}; valid: {sorted(names)}"
        )
    kwargs = {}
    for key, v in values.items():
        hint = hints[key]
        if dataclasses.is_dataclass(hint) and isinstance(v, dict):
            v = dataclass_from_dict(hint, v)
        elif typing.get_origin(hint) is tuple and isinstance(v, (list, tuple)):
            v = tuple(tuple(x) if isinstance(x, list) else x for x in v)
        if not _fits(v, hint):
            raise ValueError(f"{cls.__name__}.{key}: expected {_describe(hint)}, got {v!r}")
        kwargs[key] = v
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        msg = str(e)
        raise ValueError(
            msg if msg.startswith(cls.__name__) else f"{cls.__name__}: {msg}"
        ) from None


_SCALARS = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}


def _fits(v: Any, hint: Any) -> bool:
    """Whether ``v`` (from JSON or a config) has the type a config field declares.

    Checked: the scalar types, tuples of them and ``X | None``; anything else passes (its
    dataclass validates it)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint in _SCALARS:
        if isinstance(v, bool):
            return hint is bool
        return isinstance(v, float | int) if hint is float else isinstance(v, hint)
    if origin is tuple:
        if not isinstance(v, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_fits(x, args[0]) for x in v)
        return len(v) == len(args) and all(_fits(x, a) for x, a in zip(v, args, strict=True))
    if origin in (typing.Union, types.UnionType):
        return any(_fits(v, a) for a in args)
    return not (dataclasses.is_dataclass(hint) and isinstance(v, str | int | float | list))


def _plural(hint: Any) -> str:
    return _describe(hint).removeprefix("an ").removeprefix("a ") + "s"


def _describe(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint in _SCALARS:
        return _SCALARS[hint]
    if hint is type(None):
        return "null"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_plural(args[0])}"
        if len(set(args)) == 1:
            return f"a list of {len(args)} {_plural(args[0])}"
        return f"a list of {len(args)} ({', '.join(_describe(a) for a in args)})"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if dataclasses.is_dataclass(hint):
        return f"an object of {hint.__name__} fields"
    return str(hint)


def _patrol_world(options: dict[str, Any]) -> World:
    from sanet.sim.patrol import PatrolConfig, PatrolWorld

    return PatrolWorld(dataclass_from_dict(PatrolConfig, options))


def _manipulation_world(options: dict[str, Any]) -> World:
    from sanet.sim.manipulation import ManipulationConfig, ManipulationWorld

    return ManipulationWorld(dataclass_from_dict(ManipulationConfig, options))


# world name -> factory(options) ; the one table of worlds
WORLDS: dict[str, Callable[[dict[str, Any]], World]] = {
    "patrol": _patrol_world,
    "manipulation": _manipulation_world,
}


def make_world(name: str, options: dict[str, Any] | None = None) -> World:
    """The world called ``name`` with config overrides ``options``."""
    try:
        factory = WORLDS[name]
    except KeyError:
        raise ValueError(f"unknown world {name!r}; known worlds: {', '.join(WORLDS)}") from None
    return factory(dict(options or {}))


@dataclass
class GeneratorConfig:
    """What to generate. Everything here is recorded in meta.json and fixes the bytes."""

    world: str = "patrol"
    episodes: int = 8
    frames: int = 300
    fps: float = 10.0
    seed: int = 0
    scenario: str = "typical"
    sensor: SensorConfig = field(default_factory=SensorConfig)
    world_config: dict[str, Any] = field(default_factory=dict)  # overrides; stored resolved

    def __post_init__(self) -> None:
        if isinstance(self.sensor, dict):
            self.sensor = dataclass_from_dict(SensorConfig, self.sensor)
        for name, lo, hi in (("episodes", 1, 99_999), ("frames", 2, 999_999)):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or not lo <= v <= hi:
                raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}")
        if (
            not isinstance(self.seed, (int, np.integer))
            or isinstance(self.seed, bool)
            or self.seed < 0
        ):
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not 0.5 <= float(self.fps) <= 120.0:
            raise ValueError(f"fps must be in [0.5, 120], got {self.fps}")
        get_scenario(self.scenario)
        world = make_world(self.world, self.world_config)  # validates the overrides
        self.world_config = asdict(world.config)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def task(self):  # -> TaskSpec
        return make_world(self.world, self.world_config).task


@dataclass(frozen=True)
class RunOptions:
    """How to run a generation; none of it changes the output bytes."""

    workers: int = 1
    shard: tuple[int, int] = (0, 1)  # (i, n): episodes with index % n == i
    resume: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.workers, int) or not 1 <= self.workers <= 64:
            raise ValueError(f"workers must be an integer in [1, 64], got {self.workers!r}")
        i, n = self.shard
        if not (isinstance(i, int) and isinstance(n, int) and n >= 1 and 0 <= i < n):
            raise ValueError(f"shard must be i/n with 0 <= i < n, got {i}/{n}")


def parse_shard(text: str) -> tuple[int, int]:
    """``"i/n"`` -> ``(i, n)``, with a clear error for anything else."""
    try:
        i, n = (int(p) for p in text.split("/"))
    except ValueError:
        raise ValueError(f"shard must look like i/n (e.g. 0/4), got {text!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise ValueError(f"shard must be i/n with 0 <= i < n, got {text!r}")
    return i, n


def versions() -> dict[str, str]:
    import cv2

    import sanet

    return {
        "sanet": sanet.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "opencv": cv2.__version__,
    }


def build_meta(cfg: GeneratorConfig) -> dict[str, Any]:
    """meta.json of a generation (the same for every shard, worker count and resume)."""
    return {
        "task": cfg.task.to_dict(),
        "generator": cfg.to_dict(),
        "seed": cfg.seed,
        "world": cfg.world,
        "scenario": asdict(get_scenario(cfg.scenario)),
        "versions": versions(),
    }


def pending_episodes(root: Path, cfg: GeneratorConfig, shard: tuple[int, int]) -> list[int]:
    """Indices of this shard's episodes that are not complete yet."""
    i, n = shard
    done = {p.parent.name for p in (root / "episodes").glob("ep_*/episode.json")}
    return [e for e in range(i, cfg.episodes, n) if f"ep_{e:05d}" not in done]


# -- workers --------------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent: int, stop: Any) -> None:
    """End this worker when the generating process ends, however it ends.

    The parent's own clean-up (Ctrl-C, SIGTERM, an error) sets ``stop``; a parent killed
    with SIGKILL cannot clean up, so on Linux the kernel kills the worker with it
    (``prctl(PR_SET_PDEATHSIG, SIGKILL)``, through ctypes: the standard library has no
    wrapper). Everywhere, a watchdog thread also exits when ``stop`` is set or the parent
    is gone (``getppid()`` changes when the worker is re-parented). A worker killed
    mid-episode leaves only ``ep_XXXXX.partial/``, which readers ignore and a resumed
    run redoes from scratch.
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while not stop.wait(0.2):
            if os.getppid() != parent:
                os._exit(1)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def _init_worker(progress: Any, stop: Any, parent: int) -> None:
    import cv2

    # Ctrl-C reaches the whole process group: the parent alone decides what happens
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent, stop)
    cv2.setNumThreads(1)
    _WORKER["progress"] = progress


def _worker_episode(root: str, cfg: GeneratorConfig, index: int) -> int:
    key = ("world", cfg.world, repr(cfg.world_config))
    if _WORKER.get("key") != key:
        _WORKER["key"], _WORKER["world"] = key, make_world(cfg.world, cfg.world_config)
    q = _WORKER["progress"]
    write_episode(_WORKER["world"], cfg, Path(root), index, on_frame=lambda: q.put(1))
    return index


def generate(
    out: str | Path, cfg: GeneratorConfig, run: RunOptions | None = None
) -> dict[str, Any]:
    """Generate (or, with ``run.resume``, complete) the data set in ``out``.

    Returns a summary: episodes written and skipped, frames written, seconds.
    An existing non-empty ``out`` without ``resume`` is an error that leaves it intact.
    An interruption (an exception, ``KeyboardInterrupt``) stops the workers and removes
    the half-made episodes of this call; complete episodes stay, and ``resume`` makes
    the rest, byte-identical to an uninterrupted run.
    """
    run = run or RunOptions()
    root = open_for_writing(out, build_meta(cfg), resume=run.resume, shared=run.shard[1] > 1)
    todo = pending_episodes(root, cfg, run.shard)
    shard_total = len(range(run.shard[0], cfg.episodes, run.shard[1]))
    start = time.perf_counter()
    bar = tqdm(
        total=len(todo) * cfg.frames,
        unit="frame",
        desc=f"generate {cfg.world}",
        disable=not run.progress,
        dynamic_ncols=True,
    )
    try:
        if run.workers == 1 or len(todo) <= 1:
            world = make_world(cfg.world, cfg.world_config)
            for index in todo:
                write_episode(world, cfg, root, index, on_frame=lambda: bar.update(1))
        else:
            _run_pool(root, cfg, todo, min(run.workers, len(todo)), bar)
    except BaseException:
        remove_partial_episodes(root, todo)
        raise
    finally:
        bar.close()
    seconds = time.perf_counter() - start
    return {
        "out": str(root),
        "written": len(todo),
        "skipped": shard_total - len(todo),
        "frames": len(todo) * cfg.frames,
        "seconds": seconds,
    }


def remove_partial_episodes(root: Path, indices: list[int]) -> None:
    """Remove the ``.partial`` folders of these episodes (after their writers stopped)."""
    for i in indices:
        p = root / "episodes" / f"ep_{i:05d}.partial"
        if p.exists():
            shutil.rmtree(p, ignore_errors=True)


def _run_pool(root: Path, cfg: GeneratorConfig, todo: list[int], workers: int, bar: tqdm) -> None:
    """Episodes in spawned worker processes (each makes its own renderers).

    A process pool executor rather than ``multiprocessing.Pool``: a worker that dies
    (killed, out of memory, failing to start) breaks the pool with an error instead of
    being replaced silently while the caller waits forever. On any exit but success
    the workers are stopped (not waited for: an episode can take minutes) before the
    caller removes what they left half-made; see :func:`die_with_parent` for a parent
    that is killed outright.
    """
    ctx = mp.get_context("spawn")
    progress = ctx.Queue()
    stop = ctx.Event()

    def drain(timeout: float | None) -> None:
        with contextlib.suppress(queue.Empty):
            bar.update(progress.get(timeout=timeout) if timeout else progress.get_nowait())
            while True:
                bar.update(progress.get_nowait())

    pool = ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_init_worker, initargs=(progress, stop, os.getpid())
    )
    try:
        futures = [pool.submit(_worker_episode, str(root), cfg, i) for i in todo]
        while not all(f.done() for f in futures):
            drain(0.2)
            failed = next((f for f in futures if f.done() and f.exception() is not None), None)
            if failed is not None:
                raise failed.exception()
        drain(None)
    except BaseException:
        stop.set()  # every worker exits within 0.2 s, wherever it is
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
