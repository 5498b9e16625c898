"""The patrol world without rendering: routes, motion, observer placement, scene groups."""

import collections
import math

import mujoco
import numpy as np
import pytest

from sanet.labeling import label_track
from sanet.sim.episode import episode_rngs
from sanet.sim.patrol import VANTAGES, PatrolConfig, PatrolWorld
from sanet.sim.patrol_motion import (
    MotionConfig,
    Route,
    loop_route,
    plan_route,
    sample_segments,
    shuttle_route,
)
from sanet.sim.scenarios import get_scenario
from sanet.sim.scene import ATTACHMENT_GROUP, DISTRACTOR_GROUP, compile_model, expert_group
from sanet.sim.sensor import SensorConfig
from sanet.sim.turtlebot import BASE_RADIUS
from sanet.tasks import PATROL

SENSOR = SensorConfig(width=64, height=48)


def plan(index, scenario="typical", frames=300, seed=0, config=None):
    world = PatrolWorld(config)
    return world.plan_episode(
        episode_rngs(seed, index)[0], frames, 10.0, get_scenario(scenario), SENSOR, index=index
    )


def test_cycled_vantages_are_dealt_evenly():
    names = ("west_end", "east_end", "west_corner", "east_corner")
    cfg = PatrolConfig(vantages=names, vantage_order="cycle")
    got = [plan(i, frames=20, config=cfg).info["vantage"] for i in range(12)]
    counts = collections.Counter(got)
    assert set(counts) == set(names) and max(counts.values()) - min(counts.values()) <= 2, counts
    # the same episode in "random" mode draws its own vantage, from the same routes
    rand = plan(5, frames=20, config=PatrolConfig(vantages=names))
    assert rand.info["routes"] == plan(5, frames=20, config=cfg).info["routes"]
    with pytest.raises(ValueError, match="vantage_order"):
        PatrolConfig(vantage_order="round_robin")


def test_routes_turn_one_way():
    ccw = loop_route("a", 1, 4, 1, 3, left=True)
    cw = loop_route("b", 1, 4, 1, 3, left=False)
    assert set(ccw.cells) == set(cw.cells) and ccw.cells[1:] == cw.cells[:0:-1]
    for route, want in ((ccw, {"turn_left"}), (cw, {"turn_right"})):
        segs = plan_route(
            PATROL,
            route,
            np.random.default_rng(0),
            MotionConfig(forward_speed=(0.2, 0.3), turn_time=(1.0, 2.0)),
            120.0,
        )
        turns = {s.action for s in segs if s.action.startswith("turn")}
        assert turns == want
    shuttle = plan_route(
        PATROL,
        shuttle_route("s", 2, 6, 2, left=False),
        np.random.default_rng(1),
        MotionConfig(forward_speed=(0.2, 0.3), turn_time=(1.0, 2.0)),
        120.0,
    )
    assert {s.action for s in shuttle if s.action.startswith("turn")} == {"turn_right"}
    with pytest.raises(ValueError, match="not neighbours"):
        Route("bad", ((0, 0), (2, 0)))


def test_motion_speeds_and_turn_times():
    cfg = MotionConfig(forward_speed=(0.2, 0.3), turn_time=(1.0, 2.0))
    segs = plan_route(
        PATROL, loop_route("a", 1, 16, 1, 3, True), np.random.default_rng(3), cfg, 200.0
    )
    times = np.arange(0.0, 200.0, 0.01)
    pose = sample_segments(segs, times, cfg.accel_time)
    speed = np.linalg.norm(np.diff(pose[:, :2], axis=0), axis=1) / 0.01
    assert speed.max() <= cfg.forward_speed[1] * (1 + cfg.jitter) + 1e-6
    forward = [s for s in segs if s.action == "forward" and s.t0 > 0]
    mean_speeds = [0.5 / (s.t1 - s.t0) for s in forward]
    assert min(mean_speeds) >= 0.15 and max(mean_speeds) <= 0.3
    turns = [s.t1 - s.t0 for s in segs if s.action.startswith("turn")]
    assert turns and 1.0 * (1 - cfg.jitter) <= min(turns) and max(turns) <= 2.0 * (1 + cfg.jitter)
    assert any(s.action == "stop" for s in segs), "dwell stops occur"
    # smooth: no jumps in position or heading between 10 ms samples
    assert np.abs(np.diff(pose[:, :2], axis=0)).max() < 0.01
    dyaw = np.abs((np.diff(pose[:, 2]) + math.pi) % (2 * math.pi) - math.pi)
    assert dyaw.max() < 0.05


def test_every_orientation_and_action_appears():
    theta, action = collections.Counter(), collections.Counter()
    for i in range(4):
        p = plan(i)
        for k in range(p.num_experts):
            lab = label_track(PATROL, p.times, p.expert_poses[:, k], p.view.observer_cell)
            theta.update(lab["theta"].tolist())
            action.update(lab["action"].tolist())
    assert set(theta) == set(range(len(PATROL.orientations)))
    assert set(action) == set(range(len(PATROL.actions)))
    assert min(action.values()) >= 50


def test_patrollers_stay_on_free_cells_apart_and_off_the_observer():
    free = set(PATROL.free_cells())
    vantages = set()
    for i in range(30):
        p = plan(i, frames=150)
        vantages.add(p.view.vantage)
        assert p.view.observer_cell in free
        route_cells = {tuple(c) for r in p.info["routes"] for c in r["cells"]}
        assert p.view.observer_cell not in route_cells
        for k in range(p.num_experts):
            cells = label_track(PATROL, p.times, p.expert_poses[:, k], p.view.observer_cell)
            assert set(zip(cells["X"].tolist(), cells["Y"].tolist(), strict=True)) <= free
        gap = np.linalg.norm(p.expert_poses[:, 0, :2] - p.expert_poses[:, 1, :2], axis=1).min()
        assert gap >= 2 * BASE_RADIUS + 0.1
        h = p.view.T_world_camera[2, 3]
        assert 0.5 <= h <= 1.0
    assert len(vantages) >= 7, f"vantage points must vary, got {vantages}"


def test_human_yields_to_the_patrollers():
    crossings = 0
    for i in range(6):
        p = plan(i, "human", frames=400)
        xy = p.animation.positions["human"][:, :2]
        for k in range(p.num_experts):
            assert np.linalg.norm(xy - p.expert_poses[:, k, :2], axis=1).min() > BASE_RADIUS + 0.18
        assert xy[:, 1].min() > 0.0 and xy[:, 1].max() < 3.0
        crossings += int(np.any(xy[:, 1] < 0.5) and np.any(xy[:, 1] > 2.0))
        cells = {(int(x // 0.5), int(y // 0.5)) for x, y in xy}
        assert tuple(p.view.observer_cell) not in cells
    assert crossings >= 3


def test_plans_are_deterministic_and_compile_with_the_right_groups():
    a, b = plan(5, "occlusion", frames=20), plan(5, "occlusion", frames=20)
    assert a.xml == b.xml and a.files == b.files
    assert np.array_equal(a.expert_poses, b.expert_poses)
    assert a.xml != plan(6, "occlusion", frames=20).xml
    m = compile_model(a.xml, a.files)
    groups = collections.Counter(m.geom_group.tolist())
    assert groups[expert_group(0)] == groups[expert_group(1)] > 20
    assert groups[ATTACHMENT_GROUP] == 4  # two blob shadows and two covers
    d = mujoco.MjData(m)
    a.animation.bind(m).apply(m, d, 10)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "patroller0")
    assert np.allclose(d.xpos[body][:2], a.expert_poses[10, 0, :2])


def test_scenarios_change_the_scene():
    typical, boxes, human = (
        plan(2, frames=20),
        plan(2, "boxes", frames=20),
        plan(2, "human", frames=20),
    )
    count = {}
    for name, p in (("typical", typical), ("boxes", boxes), ("human", human)):
        m = compile_model(p.xml, p.files)
        count[name] = m.ngeom, collections.Counter(m.geom_group.tolist())[DISTRACTOR_GROUP]
    assert 3 <= count["boxes"][0] - count["typical"][0] <= 6
    assert count["human"][1] >= 8 and count["typical"][1] == 0
    assert len(boxes.info["boxes"]) == count["boxes"][0] - count["typical"][0]


def test_bad_world_config():
    with pytest.raises(ValueError, match="vantages"):
        PatrolConfig(vantages=("roof",))
    with pytest.raises(ValueError, match="camera_height"):
        PatrolConfig(camera_height=(0.2, 0.4))
    with pytest.raises(ValueError, match="forward_speed"):
        MotionConfig(forward_speed=(0.3, 0.2))
    only_side = PatrolConfig(vantages=("north_mouth_w",), route_families=("side_loop",))
    assert set(VANTAGES) > set(only_side.vantages)
    with pytest.raises(ValueError, match="no vantage point"):
        for i in range(20):  # the west side loop takes the only allowed vantage point
            plan(i, frames=10, config=only_side)
