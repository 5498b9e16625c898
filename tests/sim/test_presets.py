"""Named world configs (``sanet generate --preset``): valid, and a shorthand for ``--set``."""

import json

import pytest

from sanet.cli.generate import parse_overrides
from sanet.cli.main import main
from sanet.sim.config import GeneratorConfig, make_world
from sanet.sim.presets import PRESETS, preset_overrides

# The lab hallway as scripts/main.sh spelt it in seven --set flags before the preset existed.
MAIN_SH_SETS = [
    "vantages=west_end,east_end,west_corner,east_corner",
    "appearance_seed=0",
    "vantage_order=cycle",
    "camera_height=[0.7,0.8]",
    "yaw_jitter_deg=2",
    "tilt_jitter_deg=1",
    "camera_jitter=0.02",
]
SMALL = ["--width", "64", "--height", "48", "--frames", "3", "--episodes", "2", "--no-progress"]


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_builds_its_world_and_changes_it(name):
    p = PRESETS[name]
    cfg = make_world(p.world, p.overrides).config
    default = make_world(p.world).config
    assert all(getattr(cfg, k) != getattr(default, k) for k in p.overrides), name


def test_lab_hallway_is_the_main_jobs_seven_flags():
    preset = GeneratorConfig(world_config=preset_overrides("lab_hallway", "patrol"))
    flags = GeneratorConfig(world_config=parse_overrides(MAIN_SH_SETS))
    assert preset.world_config == flags.world_config


def test_preset_errors_name_the_preset():
    with pytest.raises(ValueError, match="known presets: lab_hallway"):
        preset_overrides("lab", "patrol")
    with pytest.raises(ValueError, match="'lab_hallway' is a patrol world, not manipulation"):
        preset_overrides("lab_hallway", "manipulation")
    copy = preset_overrides("lab_hallway", "patrol")
    copy["vantages"].append("x")
    assert "x" not in PRESETS["lab_hallway"].overrides["vantages"]


@pytest.mark.slow
def test_generate_with_a_preset_writes_what_the_flags_write(tmp_path, capsys):
    a, b = tmp_path / "preset", tmp_path / "flags"
    args = ["generate", "patrol", *SMALL, "--set", "camera_jitter=0.01"]
    assert main([*args[:2], "--out", str(a), "--preset", "lab_hallway", *args[2:]]) == 0
    sets = [x for s in MAIN_SH_SETS for x in ("--set", s)]
    assert main([*args[:2], "--out", str(b), *sets, *args[2:]]) == 0  # --set: the last wins
    meta = json.loads((a / "meta.json").read_text())
    world = meta["generator"]["world_config"]
    assert world["vantage_order"] == "cycle" and world["camera_jitter"] == 0.01
    assert "preset" not in json.dumps(meta)  # the values are recorded, not the name
    # the same bytes, but for meta.json spelling main.sh's integers 2 and 1 as 2.0 and 1.0
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for f in files:
        if f.name == "meta.json":
            assert json.loads((a / f).read_text()) == json.loads((b / f).read_text())
        else:
            assert (a / f).read_bytes() == (b / f).read_bytes(), f
    out = tmp_path / "arm"
    assert main(["generate", "manipulation", "--out", str(out), "--preset", "lab_hallway"]) == 2
    assert "is a patrol world, not manipulation" in capsys.readouterr().err
    assert not out.exists()
