"""The manipulation world: arm kinematics, sorting behaviour, labels, scene and rendered data."""

import collections
import hashlib
import math

import numpy as np
import pytest

from sanet.cli.main import main
from sanet.data.format import RecordingSet
from sanet.labeling import cell_of, label_track
from sanet.sim.arm import (
    JOINTS,
    ArmGeometry,
    Unreachable,
    arm_xml,
    forward,
    hand_rotation,
    inverse,
    pointing,
    pointing_class,
)
from sanet.sim.arm_motion import DOWN, ArmMotionConfig
from sanet.sim.episode import episode_rngs
from sanet.sim.generator import GeneratorConfig, RunOptions, generate
from sanet.sim.manipulation import VANTAGES, ManipulationConfig, ManipulationWorld, observer_cell
from sanet.sim.scenarios import get_scenario
from sanet.sim.scene import (
    ATTACHMENT_GROUP,
    DISTRACTOR_GROUP,
    STATIC_GROUP,
    compile_model,
    el,
    expert_group,
)
from sanet.sim.sensor import SensorConfig
from sanet.sim.sorting import Item, SortingConfig, SortingPlanner
from sanet.sim.workcell import BIN_HALF
from sanet.tasks import MANIPULATION, get_task

SENSOR = SensorConfig(width=64, height=48)
HAND_RADIUS = 0.055  # m from the hand's centre (the wrist-roll servo's) to its servos' far faces
BASE = np.array([0.0, 0.0, MANIPULATION.origin[2]])


def plan(index, scenario="typical", frames=300, seed=0, config=None):
    world = ManipulationWorld(config)
    return world.plan_episode(
        episode_rngs(seed, index)[0], frames, 10.0, get_scenario(scenario), SENSOR
    )


def labels(p):
    return label_track(
        MANIPULATION,
        p.times,
        p.expert_poses[:, 0],
        p.view.observer_cell,
        p.expert_orientation[:, 0],
    )


def test_task_spec():
    assert get_task("manipulation") is MANIPULATION
    assert MANIPULATION.head_sizes() == {
        "X": 5,
        "Y": 5,
        "Z": 4,
        "theta": 6,
        "action": 6,
        "dX": 9,
        "dY": 9,
        "dZ": 7,
    }
    # the grid is centred on the arm's base and starts at the table top
    assert np.allclose(MANIPULATION.cell_center((2, 2, 0)), BASE + [0, 0, 0.025])


def test_kinematics_round_trip_and_match_mujoco():
    import mujoco  # after sanet.sim, which picks the headless GL backend

    geo = ArmGeometry()
    rng = np.random.default_rng(0)
    q = np.column_stack(
        [
            rng.uniform(-3, 3, 50),
            rng.uniform(0.3, 2.0, 50),
            rng.uniform(-2.5, -0.3, 50),
            rng.uniform(-1.5, 1.5, 50),
            rng.uniform(-2, 2, 50),
        ]
    )
    phi = q[:, 1] + q[:, 2] + q[:, 3]
    # the tool in front of the base axis (behind it, the same pose has another yaw)
    reach = (
        geo.upper * np.cos(q[:, 1])
        + geo.fore * np.cos(q[:, 1] + q[:, 2])
        + geo.wrist_to_tcp * np.cos(phi)
    )
    q, phi = q[reach > 0.05], phi[reach > 0.05]
    tcp, rot = forward(geo, q, BASE)
    loose = ArmGeometry(reach_margin=1.0, max_fold=math.radians(179))  # any elbow-up pose
    back = inverse(loose, tcp, phi, q[:, 4], BASE)
    wrap = np.remainder(back - q + np.pi, 2 * np.pi) - np.pi
    assert len(q) > 10 and np.abs(wrap).max() < 1e-9
    assert np.allclose(rot[:, :, 0], pointing(q[:, 0], phi), atol=1e-9)
    xml = el("mujoco", [el("worldbody", [arm_xml(geo, expert_group(0), BASE, rng)])])
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "arm_tcp")
    hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "arm_hand")
    for i in range(0, len(q), 5):
        for j, name in enumerate(JOINTS):
            d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]] = q[i, j]
        mujoco.mj_kinematics(m, d)
        assert np.allclose(d.site_xpos[site], tcp[i], atol=1e-9)
        assert np.allclose(d.xmat[hand].reshape(3, 3), rot[i], atol=1e-9)
    with pytest.raises(Unreachable, match="pose 0: .* wrist distance"):
        inverse(geo, BASE + [0.5, 0, 0.1], 0.0, 0.0, BASE)


def test_pointing_classes():
    dirs = np.array(
        [[1, 0.2, 0.1], [-1, 0.5, 0], [0.1, 0.9, -0.3], [0, -1, 0], [0.3, 0, 0.8], [0, 0.2, -1]]
    )
    assert pointing_class(dirs).tolist() == [0, 1, 2, 3, 4, 5]
    assert [MANIPULATION.orientations[c] for c in pointing_class(dirs)] == [
        "point+x",
        "point-x",
        "point+y",
        "point-y",
        "point+z",
        "point-z",
    ]


def test_grasp_roll_closes_the_fingers_across_a_box():
    rng = np.random.default_rng(1)
    planner = SortingPlanner(
        ArmGeometry(), SortingConfig(), rng, BASE, 0.08, (0.745, 0.795, 0.845, 0.895)
    )
    for _ in range(30):
        yaw_box = rng.uniform(0, math.pi / 2)
        pos = BASE + [rng.uniform(-0.2, 0.2), rng.uniform(0.08, 0.2), 0.018]
        roll = planner.grasp_roll(Item(0, "box", (0.018,) * 3, pos, yaw_box))
        assert abs(roll) <= math.pi / 4 + 1e-9
        fingers = hand_rotation(math.atan2(pos[1], pos[0]), DOWN, roll)[:, 1]  # the closing axis
        normal = np.array([math.cos(yaw_box), math.sin(yaw_box), 0.0])
        assert abs(abs(fingers @ normal) - 1) < 1e-9 or abs(fingers @ normal) < 1e-9


def test_motion_is_smooth_and_moves_one_axis_at_a_time():
    cfg = ArmMotionConfig()
    for i in range(3):
        p = plan(i, frames=300)
        world = ManipulationWorld()
        # resample the same episode's behaviour at 100 Hz
        rng = episode_rngs(0, i)[0]
        dense = world.plan_episode(rng, 2991, 100.0, get_scenario("typical"), SENSOR)
        assert np.allclose(dense.expert_poses[::10], p.expert_poses, atol=1e-9)
        step = np.diff(dense.expert_poses[:, 0, :3], axis=0)
        moving_axes = (np.abs(step) > 1e-4).sum(axis=1)  # 1e-4 m in 10 ms: 1 cm/s
        assert moving_axes.max() == 1, "the tool moves along one world axis at a time"
        assert np.abs(step).max() <= cfg.speed[1] * (1 + cfg.jitter) / 100 * 1.01
        q = np.column_stack([dense.animation.joints[n] for n in JOINTS])
        assert np.abs(np.diff(q, axis=0)).max() < 0.08, "joints move smoothly (< 8 rad/s)"
        assert np.abs(np.diff(dense.expert_orientation[:, 0])).sum() > 0


def test_all_classes_and_levels_occur_in_a_default_size_set():
    counts = {h: collections.Counter() for h in MANIPULATION.heads}
    vantages = set()
    for i in range(16):
        p = plan(i)
        vantages.add(p.view.vantage)
        for h, v in labels(p).items():
            counts[h].update(v.tolist())
    total = sum(counts["theta"].values())
    for head, n in (("theta", 6), ("action", 6), ("X", 5), ("Y", 5), ("Z", 4)):
        assert set(counts[head]) == set(range(n)), head
        assert min(counts[head].values()) >= 0.04 * total, (head, counts[head])
    assert max(counts["theta"].values()) <= 0.45 * total
    for head in MANIPULATION.relative_heads:
        assert min(counts[head]) >= 0 and max(counts[head]) < MANIPULATION.head_sizes()[head]
    assert len(vantages) >= 6


def test_each_vantage_has_one_observer_cell_and_sees_the_grid():
    world = ManipulationWorld()
    cells = {}
    for name in VANTAGES:
        for s in range(10):
            view = world._observer(name, np.random.default_rng(s))
            pos = view.T_world_camera[:3, 3]
            assert view.observer_cell == observer_cell(MANIPULATION, pos)
            cells.setdefault(name, set()).add(view.observer_cell)
            # the camera looks at the grid: its centre projects near the image centre
            p = np.linalg.inv(view.T_world_camera) @ np.array([0, 0, BASE[2] + 0.1, 1])
            assert p[2] > 0.7 and abs(p[0] / p[2]) < 0.15 and abs(p[1] / p[2]) < 0.15
    assert all(len(c) == 1 for c in cells.values()), cells
    assert len({c.pop() for c in cells.values()}) == len(VANTAGES)


def test_items_follow_the_gripper_and_land_in_their_bins():
    for i in range(4):
        p = plan(i)
        kinds = {b: k for b, k in p.info["bins"].items()}
        tcp = p.expert_poses[:, 0, :3]
        moved = 0
        for n, item in enumerate(p.info["items"]):
            pos = p.animation.positions[f"item{n}"]
            held = np.linalg.norm(pos - tcp, axis=1) < 1e-6
            if not held.any():
                continue
            moved += 1
            assert np.all(np.diff(np.flatnonzero(held)) == 1), "grasped once, held until released"
            last = pos[-1]
            if not held[-1] and np.linalg.norm(last - pos[0]) > 0.05:
                side = "left" if last[1] > 0 else "right"
                assert kinds[side] == item["kind"], "dropped into its type's bin"
                assert abs(abs(last[1]) - 0.165) < BIN_HALF[1] and abs(last[0]) < BIN_HALF[0]
        assert moved >= 1


def test_scene_groups_and_scenarios():
    typ, occ, hum, box = (plan(2, s, frames=20) for s in ("typical", "occlusion", "human", "boxes"))
    groups = {}
    for name, p in (("typical", typ), ("occlusion", occ), ("human", hum), ("boxes", box)):
        m = compile_model(p.xml, p.files)
        groups[name] = collections.Counter(m.geom_group.tolist())
        assert groups[name][expert_group(0)] > 20
    n_items = len(typ.info["items"])
    assert groups["typical"][ATTACHMENT_GROUP] == n_items
    assert groups["occlusion"][ATTACHMENT_GROUP] == n_items + 2  # two sleeves
    assert groups["human"][DISTRACTOR_GROUP] >= 8 and groups["typical"][DISTRACTOR_GROUP] == 0
    assert (
        groups["boxes"][STATIC_GROUP] - groups["typical"][STATIC_GROUP]
        == len(box.info["boxes"])
        >= 3
    )
    a, b = plan(5, "occlusion", frames=20), plan(5, "occlusion", frames=20)
    assert a.xml == b.xml and np.array_equal(a.expert_poses, b.expert_poses)
    with pytest.raises(ValueError, match="vantages"):
        ManipulationConfig(vantages=("ceiling",))
    with pytest.raises(ValueError, match="objects"):
        SortingConfig(objects=(0, 3))
    with pytest.raises(ValueError, match="speed"):
        ArmMotionConfig(speed=(0.2, 0.1))


# -- rendered data ------------------------------------------------------------------------------
def small_config(**kw):
    base = {
        "world": "manipulation",
        "episodes": 2,
        "frames": 10,
        "fps": 2.0,
        "seed": 0,
        "sensor": SensorConfig(width=160, height=120, realism=False),
    }
    return GeneratorConfig(**{**base, **kw})


def digest(root):
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("manip") / "ds"
    generate(out, small_config(), RunOptions(progress=False))
    return out


@pytest.mark.slow
def test_end_effector_projects_into_its_box_with_matching_depth(dataset):
    cfg = small_config()
    world = ManipulationWorld()
    rs = RecordingSet(dataset)
    checked = 0
    for ep in rs.episodes():
        p = world.plan_episode(
            episode_rngs(0, ep.info["index"])[0],
            cfg.frames,
            cfg.fps,
            get_scenario("typical"),
            cfg.sensor,
        )
        r = ep.rows(0)
        assert np.allclose(
            np.column_stack([r["x"], r["y"], r["z"]]), p.expert_poses[:, 0, :3], atol=1e-6
        )
        assert np.array_equal(
            cell_of(MANIPULATION, p.expert_poses[:, 0, :3]),
            np.column_stack([r["X"], r["Y"], r["Z"]]),
        )
        uv, z = ep.camera.project(p.expert_centers[:, 0])
        rows, cols = np.mgrid[: ep.camera.height, : ep.camera.width]
        for f in range(ep.num_frames):
            x1, y1, x2, y2 = r["x1"][f], r["y1"][f], r["x2"][f], r["y2"][f]
            assert x1 - 0.5 <= uv[f, 0] < x2 - 0.5 and y1 - 0.5 <= uv[f, 1] < y2 - 0.5, (ep.name, f)
            if r["visible"][f] < 0.9:
                continue
            # the arm's pixels within the hand's projected radius: the hand's visible surface,
            # which lies in front of its centre by at most the hand's radius
            near = np.hypot(cols - uv[f, 0], rows - uv[f, 1]) <= ep.camera.fx * HAND_RADIUS / z[f]
            depth = ep.depth_mm(f)[near & (ep.mask(f) == 1)] / 1000.0
            assert len(depth) >= 5, (ep.name, f)
            assert -HAND_RADIUS <= np.median(depth) - z[f] <= 0.0, (
                ep.name,
                f,
                np.median(depth),
                z[f],
            )
            checked += 1
    assert checked >= 15


@pytest.mark.slow
def test_same_seed_same_bytes(dataset, tmp_path):
    again = tmp_path / "again"
    generate(again, small_config(), RunOptions(progress=False))
    assert digest(again) == digest(dataset)
    other = tmp_path / "other"
    generate(other, small_config(seed=1, episodes=1, frames=2), RunOptions(progress=False))
    assert (
        digest(other)["episodes/ep_00000/rgb/000000.png"]
        != digest(dataset)["episodes/ep_00000/rgb/000000.png"]
    )


@pytest.mark.slow
def test_generate_command(tmp_path, capsys):
    out = tmp_path / "ds"
    args = [
        "generate",
        "manipulation",
        "--out",
        str(out),
        "--episodes",
        "1",
        "--frames",
        "3",
        "--width",
        "64",
        "--height",
        "48",
        "--no-progress",
        "--scenario",
        "occlusion",
    ]
    assert main(args) == 0
    assert "wrote 1 episodes (3 frames" in capsys.readouterr().out
    rs = RecordingSet(out)
    assert rs.task == MANIPULATION and rs.meta["world"] == "manipulation"
    assert rs.episodes()[0].labels["Z"].min() >= 0
