"""A lab's own robot and room from files: an MJCF and a URDF body written here, a task file of
another grid, generated, checked against the data-set format's own rules and trained."""

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from sanet.cli.main import main
from sanet.data.format import CameraInfo, read_labels
from sanet.labeling import label_track
from sanet.robots import robot_from_file
from sanet.sim.bodies import load_body
from sanet.sim.config import make_world
from sanet.sim.patrol import robot_of_episode
from sanet.sim.scenarios import get_scenario
from sanet.sim.scene import compile_model, expert_group
from sanet.sim.sensor import SensorConfig
from sanet.tasks import task_from_file

ROOM = """name = "open_lab"
grid_shape = [9, 6]
cell_size = [0.6, 0.6]
origin = [-1.0, 0.5]
orientations = ["N", "E", "S", "W"]
orientation_yaws = [1.5707963267948966, 0.0, -1.5707963267948966, 3.141592653589793]
actions = ["forward", "stop", "turn_left", "turn_right"]
motion = "planar"
stop_action = "stop"
cell_map = [
    ".........",
    ".........",
    "....#....",
    ".........",
    ".........",
    ".........",
]
"""

# a box-shaped base with a mast toward its back and a yellow sensor at its front; its model's
# front is +y, so the robot file turns it
MJCF = """<mujoco model="boxbot">
  <worldbody>
    <body name="base">
      <geom type="box" size="0.15 0.2 0.1" pos="0 0 0.1" rgba="0.2 0.3 0.8 1"/>
      <geom type="cylinder" size="0.02 0.15" pos="0 -0.1 0.35" rgba="0.7 0.7 0.7 1"/>
      <geom type="sphere" size="0.05" pos="0 0.15 0.22" rgba="0.9 0.9 0.1 1"/>
      <geom type="box" size="0.3 0.3 0.3" group="3" rgba="1 0 0 1"/>
    </body>
  </worldbody>
</mujoco>
"""

URDF = """<robot name="mastbot">
  <material name="grey"><color rgba="0.4 0.4 0.45 1"/></material>
  <link name="base">
    <visual><origin xyz="0 0 0.08"/><geometry><cylinder radius="0.2" length="0.16"/></geometry>
      <material name="grey"/></visual>
    <collision><geometry><box size="0.4 0.4 0.2"/></geometry></collision>
  </link>
  <link name="mast"><visual><origin xyz="0 0 0.3"/><geometry><box size="0.05 0.05 0.6"/>
    </geometry></visual></link>
  <link name="head"><visual><geometry><mesh filename="package://mastbot/meshes/head.stl"/>
    </geometry></visual></link>
  <joint name="fixed" type="fixed"><parent link="base"/><child link="mast"/>
    <origin xyz="-0.1 0 0.16"/></joint>
  <joint name="pan" type="revolute"><parent link="mast"/><child link="head"/>
    <origin xyz="0 0 0.6"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def write_stl(path: Path) -> None:
    """A 20 cm tetrahedron as binary STL."""
    v = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.2]], float)
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    data = bytearray(80) + struct.pack("<I", len(faces))
    for f in faces:
        data += struct.pack("<3f", 0, 0, 0)
        for i in f:
            data += struct.pack("<3f", *v[i])
        data += b"\0\0"
    path.write_bytes(bytes(data))


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    root = tmp_path_factory.mktemp("lab")
    (root / "open_lab.toml").write_text(ROOM)
    (root / "boxbot.xml").write_text(MJCF)
    (root / "boxbot.toml").write_text(
        'name = "boxbot"\nmodel = "boxbot.xml"\nextent = "box:0.4,0.4,0.5"\nheight = 0.5\n'
        "front_yaw_deg = 90\nforward_speed = [0.3, 0.4]\nturn_time = [1.0, 1.5]\n"
    )
    pkg = root / "mastbot"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "meshes").mkdir()
    write_stl(pkg / "meshes" / "head.stl")
    (pkg / "urdf" / "mastbot.urdf").write_text(URDF)
    (root / "mastbot.toml").write_text(
        'name = "mastbot"\nmodel = "mastbot/urdf/mastbot.urdf"\n'
        'extent = "cylinder:0.2,0.16,0.12,0.96"\nheight = 0.96\nmarker = true\n'
    )
    return root


def test_bodies_from_mjcf_and_urdf_keep_what_mujoco_draws(lab):
    mjcf = load_body(str(lab / "boxbot.xml"))
    assert [g.type for g in mjcf.geoms] == ["box", "cylinder", "sphere"]  # group 3 left out
    urdf = load_body(str((lab / "mastbot/urdf/mastbot.urdf").resolve()))
    # the visuals only (not the collision box), the mast posed by its fixed joint, the
    # package:// mesh found beside the urdf/ folder and carried as STL
    assert [g.type for g in urdf.geoms] == ["cylinder", "box", "mesh"]
    assert np.allclose(urdf.geoms[1].pos, (-0.1, 0, 0.46), atol=1e-6)
    assert len(urdf.meshes) == 1 and urdf.meshes[0][80:84] == struct.pack("<I", 4)
    assert np.allclose(urdf.geoms[0].rgba, (0.4, 0.4, 0.45, 1), atol=1e-6)


def test_a_file_robot_on_another_grid_compiles_in_its_groups(lab):
    for robot in ("boxbot", "mastbot"):
        world = make_world(
            "patrol", {"robot": str(lab / f"{robot}.toml"), "task": str(lab / "open_lab.toml")}
        )
        assert world.task.name == "open_lab" and world.robot.name == robot
        assert world.motion.forward_speed == world.robot.forward_speed
        plan = world.plan_episode(
            np.random.default_rng(3), 12, 3.0, get_scenario("occlusion"), SensorConfig(), 0
        )
        model = compile_model(plan.xml, plan.files)
        assert plan.expert_poses.shape[1] == 2 and plan.info["vantage"].startswith("cell_")
        groups = set(model.geom_group.tolist())
        assert {expert_group(0), expert_group(1)} <= groups
        assert np.allclose(plan.expert_centers[..., 2], world.robot.center_z)
        free = set(world.task.free_cells())
        for k in range(2):
            cells = label_track(world.task, plan.times, plan.expert_poses[:, k], (0, 0))
            assert {(int(x), int(y)) for x, y in zip(cells["X"], cells["Y"], strict=True)} <= free


def test_bad_robot_files_name_the_field(lab, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "r"\nmodel = "nothing.xml"\nextent = "box:1,1,1"\nheight = 0.5\n')
    with pytest.raises(ValueError, match=r"bad.toml: model: no such file"):
        robot_from_file(bad)
    bad.write_text('name = "r"\nmodel = "r.obj"\nextent = "box:1,1,1"\nheight = 0.5\n')
    with pytest.raises(ValueError, match=r"model: expected an MJCF \(.xml\) or URDF"):
        robot_from_file(bad)
    urdf = tmp_path / "r.urdf"
    urdf.write_text(URDF)  # its package:// mesh is nowhere near
    with pytest.raises(ValueError, match=r"r.urdf: mesh 'package://mastbot/meshes/head.stl'"):
        load_body(str(urdf))
    with pytest.raises(ValueError, match="robot: .* is not a ground robot"):
        make_world("patrol", {"robot": "arm_effector"})


@pytest.mark.slow
def test_generate_check_and_train_a_file_robot_in_a_file_room(lab, tmp_path, monkeypatch):
    import sanet.cli.common as common

    task = task_from_file(lab / "open_lab.toml")
    for robot in ("boxbot", "mastbot"):
        out = tmp_path / robot
        argv = ["generate", "patrol", "--robot", str(lab / f"{robot}.toml")]
        argv += ["--task", str(lab / "open_lab.toml"), "--episodes", "2", "--frames", "6"]
        argv += ["--fps", "3", "--width", "160", "--height", "120", "--seed", "1"]
        assert main([*argv, "--out", str(out), "--no-progress"]) == 0
        meta = json.loads((out / "meta.json").read_text())
        assert meta["task"]["name"] == "open_lab" and meta["robot"]["name"] == robot
        seen = 0
        for ep in sorted((out / "episodes").iterdir()):
            lab_ = read_labels(ep / "labels.csv")
            cam = CameraInfo.from_dict(json.loads((ep / "camera.json").read_text()))
            for k in range(2):
                rows = lab_["expert"] == k
                poses = np.column_stack(
                    [lab_["x"][rows], lab_["y"][rows], lab_["z"][rows], lab_["yaw"][rows]]
                )
                again = label_track(task, lab_["time"][rows], poses, tuple(cam.observer_cell))
                for head in ("X", "Y", "theta", "action", "dX", "dY"):
                    assert np.array_equal(again[head], lab_[head][rows]), (robot, ep.name, head)
            for r in np.flatnonzero(lab_["visible"] > 0):
                f, k = int(lab_["frame"][r]), int(lab_["expert"][r])
                mask = np.asarray(Image.open(ep / "mask" / f"{f:06d}.png")) == k + 1
                ys, xs = np.nonzero(mask)
                box = [int(lab_[c][r]) for c in ("x1", "y1", "x2", "y2")]
                assert box == [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
                seen += 1
        assert seen >= 4, f"{robot}: too few visible robot-frames to learn from"
    run = tmp_path / "run"
    monkeypatch.setitem(common.SIZES, "quick", ((48, 64), (30, 45)))
    argv = ["train", str(tmp_path / "mastbot"), "--out", str(run), "--size", "quick"]
    assert main([*argv, "--epochs", "1", "--no-progress"]) == 0
    assert (run / "model" / "config.json").exists()


def test_a_list_of_robots_is_dealt_to_the_episodes(lab):
    world = make_world("patrol", {"robot": ["turtlebot", str(lab / "mastbot.toml")]})
    assert [r.name for r in world.robots] == ["turtlebot", "mastbot"]
    assert world.robot.name == "mastbot"  # the tallest: what training sizes for
    sensor = SensorConfig()
    shown = []
    for i in range(4):
        plan = world.plan_episode(
            np.random.default_rng(i), 6, 3.0, get_scenario("typical"), sensor, i
        )
        k = robot_of_episode(i, 2)
        assert plan.info["robot"] == ("turtlebot", "mastbot")[k]
        assert np.allclose(plan.expert_centers[..., 2], world.robots[k].center_z)
        shown.append(k)
    assert sorted(shown[:2]) == sorted(shown[2:]) == [0, 1]  # each once in every round
    # over 40 episodes dealt with a 4-vantage cycle, each body meets each vantage
    assert len({(robot_of_episode(i, 2), i % 4) for i in range(40)}) == 8
