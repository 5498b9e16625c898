"""Robots from files: the built-in bodies, a lab's own file, and one-line errors."""

import pytest

from sanet.robots import TASK_ROBOTS, get_robot, robot_from_file, task_robot


def test_each_built_in_task_has_its_robot_file():
    for task, name in TASK_ROBOTS.items():
        robot = task_robot(task)
        assert robot is not None and robot.name == name == get_robot(name).name
    assert get_robot("turtlebot").extent == "cylinder:0.18,0.41,0.075,0.53"
    assert task_robot("my_task") is None


def test_a_robot_file_is_read_and_a_bad_one_names_its_field(tmp_path):
    good = tmp_path / "jackal.toml"
    (tmp_path / "jackal.urdf").write_text("<robot name='jackal'/>")
    good.write_text(
        'name = "jackal"\nmodel = "jackal.urdf"\nextent = "box:0.51,0.43,0.25"\nheight = 0.25\n'
    )
    robot = get_robot(good)
    assert robot.extent == "box:0.51,0.43,0.25" and robot.model == str(tmp_path / "jackal.urdf")
    assert robot.center_z == 0.125 and robot.forward_speed == (0.2, 0.3)
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nmodel = "builtin:turtlebot"\nextent = "sphere:1"\nheight = 1\n')
    with pytest.raises(ValueError, match=r"bad.toml: .*extent: expected 'cylinder"):
        robot_from_file(bad)
    bad.write_text('name = "x"\n')
    with pytest.raises(ValueError, match=r"bad.toml: RobotSpec: missing model, extent, height"):
        robot_from_file(bad)
    bad.write_text('name = "x"\nmodel = "builtin:turtlebot"\nextent = "box:1,1,1"\nwheels = 4\n')
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['wheels'\]"):
        robot_from_file(bad)
    with pytest.raises(ValueError, match="unknown robot 'pr2'"):
        get_robot("pr2")


def test_a_robots_size_sets_the_cues_that_follow_it(tmp_path):
    from sanet.data.geometry import GeometryConfig
    from sanet.model.config import PlusConfig
    from sanet.training.config import RunConfig

    turtlebot = get_robot("turtlebot")
    default = RunConfig.make(size="quick", arch="sanet+")
    assert RunConfig.make(size="quick", arch="sanet+", robot=turtlebot) == default
    (tmp_path / "tall.urdf").write_text("<robot name='tall'/>")
    (tmp_path / "tall.toml").write_text(
        'name = "tall"\nmodel = "tall.urdf"\nextent = "box:0.6,0.5,1.2"\nheight = 1.2\n'
    )
    tall = get_robot(tmp_path / "tall.toml")
    assert tall.radius == pytest.approx(0.3905, abs=1e-4)
    cfg = RunConfig.make(size="quick", arch="sanet+", robot=tall)
    assert cfg.model.plus.shape_height == PlusConfig.shape_height_for(1.2) == 1.4
    assert cfg.sample.geometry == GeometryConfig(surface_offset=0.195, depth_gate=0.651)
    # a setting given by the user wins over the robot's
    given = RunConfig.make(size="quick", arch="sanet+", robot=tall, plus={"shape_height": 0.9})
    assert given.model.plus.shape_height == 0.9
