"""The generator core end to end at 160 x 120: geometry, format, determinism, errors, resume."""

import hashlib
import json
import shutil

import numpy as np
import pytest
from PIL import Image

from sanet.data.format import LABEL_COLUMNS, CameraInfo, read_labels
from sanet.sim.generator import (
    GeneratorConfig,
    RunOptions,
    generate,
    parse_shard,
    pending_episodes,
)
from sanet.sim.sensor import SensorConfig
from sanet.sim.turtlebot import BASE_RADIUS, CENTER_Z

SMALL = SensorConfig(width=160, height=120)


def config(**kw):
    base = {"episodes": 2, "frames": 8, "fps": 2.0, "seed": 0, "sensor": SMALL}
    return GeneratorConfig(**{**base, **kw})


def make(out, cfg=None, **run):
    return generate(out, cfg or config(), RunOptions(progress=False, **run))


def digest(root):
    """Relative path -> sha256 of every file under ``root``."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen") / "ds"
    summary = make(out)
    assert summary["written"] == 2 and summary["frames"] == 16
    return out


def episodes(root):
    return sorted(p for p in (root / "episodes").iterdir())


@pytest.mark.slow
def test_format_reads_back_with_plain_tools(dataset):
    meta = json.loads((dataset / "meta.json").read_text())
    assert meta["task"]["name"] == "patrol" and meta["seed"] == 0
    assert set(meta["versions"]) >= {"sanet", "mujoco", "numpy", "opencv"}
    assert meta["generator"]["sensor"]["width"] == 160 and "workers" not in meta["generator"]
    assert meta["generator"]["world_config"]["robot"] == "turtlebot"
    assert meta["robot"]["name"] == "turtlebot" and meta["robot"]["forward_speed"] == [0.2, 0.3]
    assert [p.name for p in episodes(dataset)] == ["ep_00000", "ep_00001"]
    for ep in episodes(dataset):
        rgb = Image.open(ep / "rgb" / "000003.png")
        depth = np.asarray(Image.open(ep / "depth" / "000003.png"))
        mask = np.asarray(Image.open(ep / "mask" / "000003.png"))
        assert rgb.mode == "RGB" and rgb.size == (160, 120)
        assert depth.dtype == np.uint16 and depth.shape == (120, 160)
        valid = depth[depth > 0]
        assert len(valid) / depth.size > 0.3 and valid.min() >= 500 and valid.max() <= 8000
        assert mask.dtype == np.uint8 and set(np.unique(mask)) <= {0, 1, 2}
        assert Image.open(ep / "background" / "rgb.png").size == (160, 120)
        assert np.asarray(Image.open(ep / "background" / "depth.png")).dtype == np.uint16
        header = (ep / "labels.csv").read_text().splitlines()[0]
        assert tuple(header.split(",")) == LABEL_COLUMNS
        info = json.loads((ep / "episode.json").read_text())
        assert info["frames"] == 8 and info["num_experts"] == 2 and info["vantage"]
        cam = json.loads((ep / "camera.json").read_text())
        assert cam["observer_cell"] and cam["vantage"] == info["vantage"]


@pytest.mark.slow
def test_labels_match_masks_and_geometry(dataset):
    checked = 0
    for ep in episodes(dataset):
        lab = read_labels(ep / "labels.csv")
        cam = CameraInfo.from_dict(json.loads((ep / "camera.json").read_text()))
        assert len(lab["frame"]) == 8 * 2
        assert np.all(lab["Z"] == -1) and np.all(lab["dZ"] == -1)
        assert np.all((lab["visible"] >= 0) & (lab["visible"] <= 1))
        for r in range(len(lab["frame"])):
            f, k = int(lab["frame"][r]), int(lab["expert"][r])
            mask = np.asarray(Image.open(ep / "mask" / f"{f:06d}.png")) == k + 1
            box = [int(lab[c][r]) for c in ("x1", "y1", "x2", "y2")]
            if not mask.any():
                assert box == [-1, -1, -1, -1] and lab["visible"][r] == 0
                continue
            ys, xs = np.nonzero(mask)
            assert box == [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
            if lab["visible"][r] < 0.5 or box[0] == 0 or box[2] == 160 or box[3] == 120:
                continue  # the centre may be hidden or outside the image
            centre = np.array([[lab["x"][r], lab["y"][r], CENTER_Z]])
            uv, z = cam.project(centre)
            x1, y1, x2, y2 = box
            assert x1 - 0.5 <= uv[0, 0] < x2 - 0.5 and y1 - 0.5 <= uv[0, 1] < y2 - 0.5
            depth = np.asarray(Image.open(ep / "depth" / f"{f:06d}.png")).astype(float) / 1000
            d = depth[mask & (depth > 0)]
            if len(d) >= 10:
                tol = BASE_RADIUS + 0.05 + 0.03 * z[0] ** 2
                assert abs(np.median(d) - z[0]) < tol, (ep.name, f, k)
                checked += 1
    assert checked >= 3, "too few visible experts to check the geometry"


@pytest.mark.slow
def test_background_is_the_scene_without_experts(dataset):
    ep = episodes(dataset)[0]
    bg = np.asarray(Image.open(ep / "background" / "rgb.png")).astype(float)
    for f in (0, 7):
        rgb = np.asarray(Image.open(ep / "rgb" / f"{f:06d}.png")).astype(float)
        mask = np.asarray(Image.open(ep / "mask" / f"{f:06d}.png"))
        grown = np.asarray(Image.fromarray((mask > 0).astype(np.uint8) * 255).resize((40, 30)))
        far = np.asarray(Image.fromarray(grown).resize((160, 120))) == 0
        assert np.abs(rgb - bg).mean(-1)[far & (mask == 0)].mean() < 8


@pytest.mark.slow
def test_shards_into_one_folder_or_merged_are_one_runs_bytes(dataset, tmp_path):
    from sanet.data.merge import merge_shards

    one = tmp_path / "one"  # one after another into the same folder, the second shard first
    assert make(one, shard=(1, 2))["written"] == 1
    assert make(one, shard=(0, 2))["written"] == 1
    assert digest(one) == digest(dataset)
    assert make(one, shard=(0, 2))["written"] == 0  # a shard run again finds its episodes
    parts = [tmp_path / "s0", tmp_path / "s1"]
    for i, part in enumerate(parts):
        make(part, shard=(i, 2))
    merged = tmp_path / "merged"
    assert merge_shards(merged, parts) == {"copied": 2, "already_there": 0}
    assert digest(merged) == digest(dataset)
    assert merge_shards(merged, parts) == {"copied": 0, "already_there": 2}
    from sanet.cli.main import main

    assert main(["merge", str(tmp_path / "cli"), *map(str, parts)]) == 0
    assert digest(tmp_path / "cli") == digest(dataset)
    other = tmp_path / "other"
    make(other, config(seed=1), shard=(0, 2))
    with pytest.raises(ValueError, match=r"cannot merge it with .* differs in .*'seed'"):
        merge_shards(tmp_path / "m2", [parts[0], other])


@pytest.mark.slow
def test_two_shards_at_once_into_one_folder_give_one_runs_bytes(tmp_path):
    import subprocess
    import sys

    args = ["patrol", "--episodes", "2", "--frames", "4", "--fps", "2", "--seed", "0"]
    args += ["--width", "160", "--height", "120", "--no-progress"]

    def cmd(out, *extra):
        return [
            sys.executable,
            "-m",
            "sanet.cli.main",
            "generate",
            *args,
            "--out",
            str(out),
            *extra,
        ]

    procs = [subprocess.Popen(cmd(tmp_path / "shared", "--shard", f"{i}/2")) for i in range(2)]
    assert [p.wait(300) for p in procs] == [0, 0]
    assert subprocess.run(cmd(tmp_path / "single"), timeout=300).returncode == 0
    assert digest(tmp_path / "shared") == digest(tmp_path / "single")


@pytest.mark.slow
def test_same_seed_same_bytes_with_workers_and_shards(dataset, tmp_path):
    two = tmp_path / "two"
    make(two, workers=2)
    assert digest(two) == digest(dataset)
    shard = tmp_path / "shard"
    s = make(shard, shard=(1, 2))
    assert s["written"] == 1
    assert digest(shard) == {k: v for k, v in digest(dataset).items() if "ep_00000" not in k}
    other = tmp_path / "other"
    make(other, config(seed=1, episodes=1, frames=2))
    assert (
        digest(other)["episodes/ep_00000/rgb/000000.png"]
        != digest(dataset)["episodes/ep_00000/rgb/000000.png"]
    )


@pytest.mark.slow
def test_resume_completes_an_interrupted_set_identically(dataset, tmp_path):
    out = tmp_path / "ds"
    shutil.copytree(dataset, out)
    shutil.move(out / "episodes" / "ep_00001", out / "episodes" / "ep_00001.partial")
    (out / "episodes" / "ep_00001.partial" / "rgb" / "000005.png").write_bytes(b"truncated")
    assert pending_episodes(out, config(), (0, 1)) == [1]
    s = make(out, resume=True)
    assert (s["written"], s["skipped"]) == (1, 1)
    assert digest(out) == digest(dataset)
    # a resume with another config is refused and changes nothing
    before = digest(out)
    with pytest.raises(ValueError, match="cannot resume"):
        make(out, config(seed=3), resume=True)
    assert digest(out) == before


def test_a_set_begun_by_an_earlier_version_resumes_with_the_same_settings(dataset, tmp_path):
    """meta.json written before a world config field existed (here ``vantage_points``, at
    its default): the resume fills it with today's default, completes the set byte for
    byte and keeps the old meta.json; a setting that differs is still refused."""
    out = tmp_path / "ds"
    shutil.copytree(dataset, out)
    shutil.rmtree(out / "episodes" / "ep_00001")
    meta = json.loads((out / "meta.json").read_text())
    del meta["generator"]["world_config"]["vantage_points"]
    (out / "meta.json").write_text(json.dumps(meta, indent=2))
    old_meta = (out / "meta.json").read_bytes()
    assert make(out, resume=True)["written"] == 1
    assert (out / "meta.json").read_bytes() == old_meta
    assert {k: v for k, v in digest(out).items() if k != "meta.json"} == {
        k: v for k, v in digest(dataset).items() if k != "meta.json"
    }
    meta["generator"]["world_config"]["wall_height"] = 3.0
    (out / "meta.json").write_text(json.dumps(meta, indent=2))
    with pytest.raises(ValueError, match="cannot resume"):
        make(out, resume=True)


@pytest.mark.slow
def test_existing_output_without_resume_is_left_intact(dataset, tmp_path):
    out = tmp_path / "ds"
    shutil.copytree(dataset, out)
    before = digest(out)
    with pytest.raises(FileExistsError, match="--resume"):
        make(out)
    assert digest(out) == before


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"frames": 1}, "frames"),
        ({"episodes": 0}, "episodes"),
        ({"fps": 0.0}, "fps"),
        ({"seed": -1}, "seed"),
        ({"scenario": "fog"}, "known scenarios: typical, boxes"),
        ({"world": "moon"}, "known worlds: patrol"),
        ({"world_config": {"speed": 3}}, "unknown option"),
        ({"world_config": {"camera_height": [0.1, 0.2]}}, "camera_height"),
    ],
)
def test_bad_config_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        config(**kwargs)


def test_bad_run_options():
    with pytest.raises(ValueError, match="shard"):
        RunOptions(shard=(2, 2))
    with pytest.raises(ValueError, match="workers"):
        RunOptions(workers=0)
    with pytest.raises(ValueError, match="i/n"):
        parse_shard("1-2")
    assert parse_shard("1/4") == (1, 4)


@pytest.mark.slow
def test_occlusion_hides_about_half_and_dim_is_darker(tmp_path):
    occ, dim, typ = tmp_path / "occ", tmp_path / "dim", tmp_path / "typ"
    make(occ, config(scenario="occlusion", episodes=2, frames=10, fps=1.0, seed=4))
    visible = []
    for ep in episodes(occ):
        lab = read_labels(ep / "labels.csv")
        inside = (lab["x1"] > 0) & (lab["x2"] < 160) & (lab["y2"] < 120) & (lab["visible"] > 0.05)
        visible += lab["visible"][inside].tolist()
    assert len(visible) >= 8 and 0.3 < np.median(visible) < 0.7
    make(dim, config(scenario="dim", episodes=1, frames=2))
    make(typ, config(episodes=1, frames=2))
    mean = {
        d: np.asarray(Image.open(d / "episodes/ep_00000/rgb/000000.png")).mean() for d in (dim, typ)
    }
    assert mean[dim] < 0.7 * mean[typ]
