"""``sanet generate WORLD --episodes N --out DIR``: a simulated RGB-D data set.

Defaults (320 x 240, 300 frames at 10 Hz per episode, 8 episodes) make a patrol set of
2,400 frames (about 450 MB: sensor noise makes PNGs large) in about two minutes with
``--workers 2`` on two cores (109 s measured on busy shared cores). The same seed gives the same
bytes whatever the number of workers or shards: run ``--shard i/n`` into one folder (one
after another or at once, on machines sharing a file system) or into separate folders that
``sanet merge`` joins. ``--preset NAME`` names a built-in world file
(:mod:`sanet.sim.presets`, e.g. ``lab_hallway``), ``--world FILE`` a world file of your own
(its room's look, camera and vantage points); ``--set`` changes the result further.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sanet.cli.common import int_at_least, key_value, out_dir, positive_number
from sanet.sim.config import WORLDS, GeneratorConfig, make_world
from sanet.sim.generator import RunOptions, generate, parse_shard
from sanet.sim.presets import PRESETS, preset_overrides, world_file, world_overrides
from sanet.sim.scenarios import SCENARIOS
from sanet.sim.sensor import SensorConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d, s = GeneratorConfig.__dataclass_fields__, SensorConfig()
    parser.add_argument("world", choices=sorted(WORLDS), help="which world to simulate")
    parser.add_argument("--out", type=out_dir, required=True, help="output data set directory")
    parser.add_argument(
        "--episodes",
        type=int_at_least(1),
        default=d["episodes"].default,
        help="number of episodes (default %(default)s)",
    )
    parser.add_argument(
        "--frames",
        type=int_at_least(2),
        default=d["frames"].default,
        help="frames per episode (default %(default)s)",
    )
    parser.add_argument(
        "--fps",
        type=positive_number,
        default=d["fps"].default,
        help="frame rate in Hz (default %(default)s)",
    )
    parser.add_argument(
        "--seed",
        type=int_at_least(0),
        default=d["seed"].default,
        help="base seed (default %(default)s)",
    )
    parser.add_argument(
        "--scenario", default="typical", help=f"one of {', '.join(SCENARIOS)} (default %(default)s)"
    )
    parser.add_argument(
        "--width", type=int, default=s.width, help="image width (default %(default)s)"
    )
    parser.add_argument(
        "--height", type=int, default=s.height, help="image height (default %(default)s)"
    )
    parser.add_argument(
        "--workers", type=int_at_least(1), default=1, help="worker processes (default %(default)s)"
    )
    parser.add_argument(
        "--shard",
        default="0/1",
        help="make only episodes with index %% n == i (default %(default)s)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="complete an interrupted generation in --out"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        help="a named world config (applied before --set): "
        + "; ".join(f"{k}: {p.world}, {p.description}" for k, p in sorted(PRESETS.items())),
    )
    parser.add_argument(
        "--world",
        dest="world_file",
        metavar="FILE",
        help="a world file (TOML: world, description and a [config] table of the world "
        "config's fields, e.g. patrol's vantage_points; sanet.sim.presets), applied after "
        "--preset and before --set",
    )
    parser.add_argument(
        "--robot",
        metavar="FILE|NAME",
        help="patrol: the observed robot, a robot TOML file (its MJCF or URDF body) or a "
        "built-in robot's name (default turtlebot); recorded in meta.json",
    )
    parser.add_argument(
        "--task",
        metavar="FILE|NAME",
        help="patrol: the planar task whose cell map the building follows, a task TOML file "
        "or a built-in task's name (default patrol: the lab hallway)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a world config field (JSON value, or a comma list), e.g. "
        "--set vantages=west_end,east_end; recorded in meta.json",
    )


def parse_overrides(items: list[str]) -> dict:
    """``KEY=VALUE`` pairs to a dict: VALUE as JSON when it parses, else a comma list (each
    item as JSON when it parses, e.g. ``0.6,0.9``) or a string."""
    out = {}
    for item in items:
        key, value = key_value(item, "--set")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = [_json_or_text(v) for v in value.split(",")] if "," in value else value
    return out


def _json_or_text(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def run(args: argparse.Namespace) -> int:
    overrides = preset_overrides(args.preset, args.world) if args.preset else {}
    if args.world_file:
        path = args.world_file
        overrides.update(world_overrides(world_file(path), args.world, str(path)))
        try:
            make_world(args.world, overrides)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{path}: {e}") from None
    overrides.update(parse_overrides(args.set))
    for flag in ("robot", "task"):
        value = getattr(args, flag)
        if value is None:
            continue
        if args.world != "patrol":
            raise ValueError(f"--{flag}: the {args.world} world has its own {flag}")
        overrides[flag] = str(Path(value).resolve()) if value.endswith(".toml") else value
    try:
        make_world(args.world, overrides)
    except ValueError as e:
        raise ValueError(f"--set: {e}") from None
    cfg = GeneratorConfig(
        world=args.world,
        episodes=args.episodes,
        frames=args.frames,
        fps=args.fps,
        seed=args.seed,
        scenario=args.scenario,
        sensor=SensorConfig(width=args.width, height=args.height),
        world_config=overrides,
    )
    opts = RunOptions(
        workers=args.workers,
        shard=parse_shard(args.shard),
        resume=args.resume,
        progress=not args.no_progress,
    )
    summary = generate(args.out, cfg, opts)
    rate = summary["frames"] / max(summary["seconds"], 1e-9)
    print(
        f"wrote {summary['written']} episodes ({summary['frames']} frames, {rate:.1f} frames/s) "
        f"to {summary['out']}; {summary['skipped']} already complete"
    )
    return 0
