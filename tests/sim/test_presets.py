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


BEND_WORLD = """
world = "patrol"
description = "the bend watched from its ends and its bay"
[config]
task = "lab_bend"
camera_height = [0.7, 0.8]
[[config.vantage_points]]
name = "west_end"
cell = [0, 1]
position = [0.12, 0.75]
yaw_deg = 0
[[config.vantage_points]]
name = "bay"
cell = [4, 3]
position = [2.25, 1.9]
yaw_deg = -60
[[config.vantage_points]]
name = "north_end"
cell = [11, 9]
position = [5.75, 4.88]
yaw_deg = -90
look = 2.5
"""


def test_a_world_file_places_the_observer_at_its_own_vantage_points(tmp_path):
    (tmp_path / "bend.toml").write_text(BEND_WORLD)
    out = tmp_path / "data"
    argv = ["generate", "patrol", "--world", str(tmp_path / "bend.toml"), "--out", str(out)]
    assert main([*argv, *SMALL, "--seed", "4"]) == 0
    meta = json.loads((out / "meta.json").read_text())
    points = {p["name"]: p for p in meta["generator"]["world_config"]["vantage_points"]}
    assert set(points) == {"west_end", "bay", "north_end"}
    assert meta["task"]["name"] == "lab_bend"
    for ep in sorted((out / "episodes").iterdir()):
        info = json.loads((ep / "episode.json").read_text())
        camera = json.loads((ep / "camera.json").read_text())
        p = points[info["vantage"]]
        x, y, z = (row[3] for row in camera["T_world_camera"][:3])
        assert abs(x - p["position"][0]) <= 0.05 and abs(y - p["position"][1]) <= 0.05
        assert 0.65 <= z <= 0.85


@pytest.mark.parametrize(
    "change, message",
    [
        (('world = "patrol"', 'world = "manipulation"'), "is a manipulation world, not patrol"),
        (("[config]", "colour = 1\n[config]"), "unknown key 'colour'"),
        (("cell = [11, 9]", "cell = [5, 9]"), "'north_end': cell \\[5, 9\\] is not a free cell"),
        (("[0.12, 0.75]", "[0.9, 0.75]"), "'west_end': position \\[0.9, 0.75\\] m is not inside"),
        (("yaw_deg = 0", 'yaw_deg = "east"'), "yaw_deg"),
        (("camera_height", "camera_heights"), "camera_heights"),
    ],
)
def test_bad_world_files_name_the_file_and_the_key(tmp_path, capsys, change, message):
    path = tmp_path / "bend.toml"
    path.write_text(BEND_WORLD.replace(*change))
    argv = ["generate", "patrol", "--world", str(path), "--out", str(tmp_path / "d"), *SMALL]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert str(path) in err and __import__("re").search(message, err), err
    assert not (tmp_path / "d").exists()


def test_files_a_world_file_names_are_found_beside_it(tmp_path):
    from sanet.sim.presets import world_file

    (tmp_path / "w").mkdir()
    path = tmp_path / "w" / "world.toml"
    path.write_text(
        'world = "patrol"\n[config]\ntask = "room.toml"\nrobot = ["a.toml", "pioneer"]\n'
    )
    cfg = world_file(path).overrides
    assert cfg["task"] == str(tmp_path / "w" / "room.toml")
    assert cfg["robot"] == [str(tmp_path / "w" / "a.toml"), "pioneer"]
