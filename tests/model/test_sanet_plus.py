"""sanet+: the paper's streams with calibrated inputs; world coordinates; ablation switches."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
import torch

from sanet.model import PlusConfig, SANetPlus, build_model, load_checkpoint, save_checkpoint
from sanet.model.config import ModelConfig
from sanet.model.export import OnnxSANet, export_onnx
from sanet.model.geometry import (
    WorldCoordinates,
    cell_log_likelihood,
    rotation_between,
    shape_moments,
    to_world_heading,
)
from sanet.model.io import CONFIG_NAME
from sanet.tasks import PATROL

from .helpers import ARM, TINY, make_plus_inputs, make_targets

PLUS = dataclasses.replace(TINY, plus=PlusConfig(geo_dim=16))
PLUS_YAW = dataclasses.replace(TINY, plus=PlusConfig(geo_dim=16, yaw_from="crops"))
PLUS_SHAPE = dataclasses.replace(TINY, plus=PlusConfig(geo_dim=16, shape_bands=6))
PLUS_POOL = dataclasses.replace(TINY, plus=PlusConfig(geo_dim=16, frame_pool=2))


def targets(model, batch):
    t = make_targets(model, batch)
    t["position"] = torch.rand(batch, 3) * 4.0
    t["yaw"] = (torch.rand(batch, model.config.seq_len) - 0.5) * 6.28
    t["yaw"][0, 0] = float("nan")  # no labelled pose at that crop's frame
    t["moving"] = torch.arange(batch) % 2
    t["prev_action"] = torch.arange(batch) % len(model.task.actions)
    return t


@pytest.mark.parametrize(
    ("task", "base"),
    [(PATROL, PLUS_YAW), (PATROL, PLUS_SHAPE), (ARM, PLUS_YAW)],
    ids=["patrol2d_yaw_from_crops", "patrol2d_yaw_from_shape", "arm3d"],
)
def test_heads_position_and_every_parameter_learns(task, base):
    torch.manual_seed(0)
    # no stream dropout: on 3 samples it may zero the image streams of all of them
    cfg = dataclasses.replace(base, plus=dataclasses.replace(base.plus, stream_dropout=0.0))
    model = build_model(task, cfg)
    assert isinstance(model, SANetPlus) and cfg.arch == "sanet+"
    inputs = make_plus_inputs(base, task, batch=3)
    out = model(**inputs)
    sizes = task.head_sizes()
    assert out["position"].shape == (3, task.ndim)
    for h in model.heads:
        assert out[h].shape == (3, sizes[h]) and torch.isfinite(out[h]).all(), h
    loss, parts = model.loss(out, targets(model, 3))
    assert "position" in parts and torch.isfinite(loss)
    # the yaw head: planar tasks only, a world heading vector per crop
    assert ("yaw" in out) == (task.motion == "planar") == ("yaw" in parts)
    if "yaw" in out:
        assert out["yaw"].shape == (3, PLUS_YAW.seq_len, 2) and math.isfinite(parts["yaw"])
    loss.backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or p.grad.abs().sum() == 0]
    assert not missing, missing


def test_world_coordinates_back_project_the_depth():
    wc = WorldCoordinates(PATROL, max_depth=8.0)
    depth = torch.full((1, 3, 4), 4.0 / 8.0)  # 4 m everywhere
    depth[0, 0, 0] = 0.0
    K = torch.tensor([[2.0, 2.0, 1.5, 1.0]])
    pose = torch.tensor([[[0.0, 0.0, 1.0, 1.0], [-1.0, 0.0, 0.0, 0.5], [0.0, -1.0, 0.0, 1.0]]])
    xyz = wc(depth, K, pose)  # (1, 3, 3, 4) grid units: 0.5 m cells from the origin
    assert xyz.shape == (1, 3, 3, 4)
    assert torch.allclose(xyz[0, 0, 1, 1], torch.tensor((1.0 + 4.0) / 0.5))  # x = 1 m + 4 m
    assert torch.all(xyz[0, :, 0, 0] == 0)  # no reading: no coordinates


@pytest.mark.parametrize(
    "switch",
    [
        "world_coords",
        "foreground",
        "motion",
        "box_geometry",
        "yaw_head",
        "keypoint_head",
        "moving_head",
        "prev_action",
        "cell_likelihood",
    ],
)
@pytest.mark.parametrize("task", [PATROL, ARM], ids=["patrol2d", "arm3d"])
def test_each_switch_builds_and_runs(switch, task):
    changes = {switch: not getattr(PlusConfig(), switch)}
    if switch == "box_geometry":
        for dependent in (
            "position_head",
            "yaw_head",
            "keypoint_head",
            "moving_head",
            "prev_action",
            "cell_likelihood",
        ):
            changes[dependent] = False
    plus = dataclasses.replace(PlusConfig(geo_dim=8), **changes)
    cfg = dataclasses.replace(TINY, plus=plus)
    model = build_model(task, cfg).eval()
    out = model(**make_plus_inputs(cfg, task))
    assert out["action"].shape == (2, len(task.actions))
    assert ("keypoint" in out) == (task.motion == "cartesian" and plus.keypoint_head)
    with pytest.raises(ValueError, match="needs plus.box_geometry"):
        PlusConfig(box_geometry=False, position_head=True)
    with pytest.raises(ValueError, match="needs plus.box_geometry"):
        PlusConfig(box_geometry=False, position_head=False, keypoint_head=True, yaw_head=False)
    with pytest.raises(ValueError, match="yaw_head needs plus.box_geometry"):
        PlusConfig(box_geometry=False, position_head=False, keypoint_head=False)
    with pytest.raises(ValueError, match="needs plus.position_head"):
        PlusConfig(position_head=False, cell_likelihood=True)


@pytest.mark.parametrize(
    ("config", "task"),
    [(PLUS, PATROL), (PLUS_YAW, PATROL), (PLUS_SHAPE, PATROL), (PLUS, ARM), (PLUS_POOL, PATROL)],
    ids=["default", "yaw_head", "yaw_from_shape", "arm_keypoint", "frame_pool"],
)
def test_save_load_and_onnx_match_eager(tmp_path, config, task):
    torch.manual_seed(1)
    model = build_model(task, config).eval()
    inputs = make_plus_inputs(config, task, batch=2)
    save_checkpoint(tmp_path / "ck", model)
    back, _, cfg, _ = load_checkpoint(tmp_path / "ck")
    assert isinstance(back, SANetPlus) and cfg.plus == config.plus
    with torch.no_grad():
        want = model(**inputs)
        assert all(torch.equal(back(**inputs)[h], want[h]) for h in want)
    path = export_onnx(model, tmp_path / "plus.onnx", inputs)
    runner = OnnxSANet(path, num_threads=1)
    assert set(runner.input_names) == set(model.input_names)
    other = make_plus_inputs(config, task, batch=3, seed=2)
    got = runner(**other)
    with torch.no_grad():
        ref = model(**other)
    assert set(got) == set(ref)
    for h in ref:  # relative too: the arm's pointing is a centimetre between two points
        # ~100 grid units from the origin on these random inputs, and its fp32 cancellation
        # reaches theta's logits at ~1e-3 in either runtime
        torch.testing.assert_close(got[h], ref[h], rtol=1e-3, atol=1e-3, msg=h)


def test_yaw_head_geometry_turns_relative_headings_into_world_rotations():
    # looking north (bearing +y), a robot seen side-on facing the camera's right...
    world = to_world_heading(torch.tensor([[1.0, 0.0]]), torch.tensor([[0.0, 1.0]]))
    assert torch.allclose(world, torch.tensor([[0.0, 1.0]]), atol=1e-6)
    # ... and the rotation between consecutive headings: counter-clockwise = a left turn
    yaw = torch.deg2rad(torch.tensor([[0.0, 20.0, 40.0]]))
    heading = torch.stack([yaw.cos(), yaw.sin()], -1)  # (1, 3, 2)
    rot = rotation_between(heading)  # cross products, then dot products
    assert rot.shape == (1, 4) and (rot[0, :2] > 0.3).all() and (rot[0, 2:] > 0.9).all()
    assert (rotation_between(heading.flip(1))[0, :2] < -0.3).all()


def _robot(yaw: float, bearing: float, n: int = 40) -> tuple[torch.Tensor, torch.Tensor]:
    """World coordinates (1, 1, 3, n, n) of a round robot at (5, 2) facing ``yaw``: a disc of
    pixels up to 0.2 m and a bar 0.3 m up, 0.1 m toward its front; seen along ``bearing``."""
    g = torch.Generator().manual_seed(0)
    r, a = 0.15 * torch.rand(n, n, generator=g).sqrt(), 6.283 * torch.rand(n, n, generator=g)
    x, y = r * a.cos(), r * a.sin()
    z = 0.2 * torch.rand(n, n, generator=g)
    bar = torch.zeros(n, n, dtype=torch.bool)
    bar[: n // 4] = True  # a quarter of the pixels: the bar across the robot's front
    x = torch.where(bar, 0.1 + 0.02 * (torch.rand(n, n, generator=g) - 0.5), x)
    y = torch.where(bar, 0.3 * (torch.rand(n, n, generator=g) - 0.5), y)
    z = torch.where(bar, torch.full((n, n), 0.3), z)
    c, s = math.cos(yaw), math.sin(yaw)
    world = torch.stack([5 + c * x - s * y, 2 + s * x + c * y, z])[None, None]
    ray = torch.tensor([[[math.cos(bearing), math.sin(bearing)]]])
    return world, ray


def test_shape_moments_point_to_the_robots_front_in_the_line_of_sights_frame():
    scale, weight = torch.ones(3), torch.ones(1, 1, 40, 40)
    k = 6  # bands of 0.1 m up to 0.6 m: the bar's pixels (0.3 m) fall in bands 2 and 3
    looking_north = math.pi / 2
    away, _ = _robot(math.pi / 2, looking_north)  # facing away from the camera
    left, ray = _robot(math.pi, looking_north)  # facing west: the camera's left
    m_away = shape_moments(away, weight, ray, scale, k, 0.6)[0, 0]
    m_left = shape_moments(left, weight, ray, scale, k, 0.6)[0, 0]
    share, along, across = m_away[:k], m_away[k : 2 * k], m_away[2 * k :]
    assert share.sum() == pytest.approx(1.0, abs=1e-5) and share[4:].sum() < 1e-6
    assert along[2] > 0.5 and abs(float(across[2])) < 0.1  # ~0.75 dm farther, not sideways
    assert along[0] < 0 and m_left[2 * k + 2] > 0.5 and abs(float(m_left[k + 2])) < 0.1
    # the same look from another vantage point gives the same moments (the frame turns with
    # the line of sight), whatever the pixels' grid units
    turned, east = _robot(0.0, 0.0)
    m = shape_moments(turned, weight, east, scale, k, 0.6)[0, 0]
    torch.testing.assert_close(m, m_away, atol=1e-4, rtol=1e-4)
    halved = turned.clone()
    halved[:, :, :2] = halved[:, :, :2] / 0.5
    half = shape_moments(halved, weight, east, torch.tensor([0.5, 0.5, 1.0]), k, 0.6)
    torch.testing.assert_close(half[0, 0], m_away, atol=1e-4, rtol=1e-4)
    # pixels that are not the expert's do not count
    none = shape_moments(away, torch.zeros_like(weight), ray, scale, k, 0.6)
    assert torch.equal(none, torch.zeros_like(none))


def test_yaw_loss_ignores_unlabelled_crops_and_old_configs_have_no_yaw_head():
    torch.manual_seed(0)
    model = build_model(PATROL, PLUS_YAW)
    out = model(**make_plus_inputs(PLUS_YAW, PATROL, batch=2))
    t = targets(model, 2)
    t["yaw"][:] = float("nan")
    loss, parts = model.loss(out, t)
    assert torch.isfinite(loss) and parts["yaw"] == 0.0
    t["yaw"][:] = 0.0  # every crop facing +x: the loss is the squared error of the vector
    _, parts = model.loss(out, t)
    want = ((out["yaw"] - torch.tensor([1.0, 0.0])) ** 2).sum(-1).mean()
    assert parts["yaw"] == pytest.approx(float(want.detach()), rel=1e-5)
    # a checkpoint's config written before the yaw head existed rebuilds without one
    d = PLUS_YAW.to_dict()
    del d["plus"]["yaw_head"]
    old = ModelConfig.from_dict(d)
    assert old.plus.yaw_head is False and not build_model(PATROL, old).use_yaw
    # one written before the yaw head could read the shape reads the crops, as it did
    d = PLUS_SHAPE.to_dict()
    del d["plus"]["yaw_from"]
    old = ModelConfig.from_dict(d)
    assert old.plus.yaw_from == "crops" and build_model(PATROL, old).yaw_crops
    with pytest.raises(ValueError, match="yaw_from"):
        PlusConfig(yaw_from="lidar")


def test_cell_log_likelihood_is_a_distribution_over_cells_that_the_position_decides():
    p = torch.tensor([0.3, 2.5, 4.96, -1.0, 9.0, 3.0])  # grid units, 5 cells
    ll = cell_log_likelihood(p, 5, 0.1)
    assert ll.shape == (6, 5) and ll.dtype == torch.float32
    assert torch.allclose(ll.exp().sum(1), torch.ones(6), atol=1e-4)
    assert ll.argmax(1).tolist() == [0, 2, 4, 0, 4, 2]  # off the grid: the nearest edge cell
    assert torch.isclose(ll[5, 2], ll[5, 3])  # on a boundary: even between its two cells
    assert ll[1, 2] > math.log(0.99) and ll.min() >= math.log(1e-6) - 1e-4
    wide = cell_log_likelihood(p[1:2], 5, 2.0)
    assert wide[0].exp().max() < 0.5  # a wide error leaves the cell to the head


def test_cell_likelihood_makes_the_regressed_cell_win_for_planar_tasks_only():
    torch.manual_seed(0)
    with_ll = build_model(PATROL, PLUS).eval()
    without = build_model(PATROL, dataclasses.replace(PLUS, plus=dataclasses.replace(
        PLUS.plus, cell_likelihood=False))).eval()  # fmt: skip
    without.load_state_dict(with_ll.state_dict())
    inputs = make_plus_inputs(PLUS, PATROL, batch=4)
    with torch.no_grad():
        a, b = with_ll(**inputs), without(**inputs)
    assert torch.equal(a["position"], b["position"])
    for i, k in enumerate(("X", "Y")):
        want = b[k] + cell_log_likelihood(a["position"][:, i], b[k].shape[1], 0.1)
        assert torch.allclose(a[k], want, atol=1e-5), k
    assert torch.equal(a["theta"], b["theta"])
    assert with_ll.use_cell_likelihood and not build_model(ARM, PLUS).use_cell_likelihood
    d = PLUS.to_dict()
    del d["plus"]["cell_likelihood"]  # written before the switch existed
    assert ModelConfig.from_dict(d).plus.cell_likelihood is False


def test_old_configs_have_no_keypoint_head_and_arm_models_with_one_round_trip(tmp_path):
    d = PLUS.to_dict()
    del d["plus"]["keypoint_head"]  # a checkpoint's config written before the head existed
    old = ModelConfig.from_dict(d)
    assert old.plus.keypoint_head is False and not build_model(ARM, old).use_keypoint
    model = build_model(ARM, PLUS).eval()
    assert model.use_keypoint and not build_model(PATROL, PLUS).use_keypoint  # arms only
    save_checkpoint(tmp_path / "ck", model)
    back, _, cfg, _ = load_checkpoint(tmp_path / "ck")
    assert cfg.plus.keypoint_head and back.use_keypoint
    # written with the keypoint head but before its half-size stem and its conditioning (its
    # config.json has neither key): that layout, whose weights load and give the same outputs
    torch.manual_seed(3)
    old_plus = PlusConfig(geo_dim=16, keypoint_stem="full", keypoint_film=False, moving_head=False)
    full = build_model(ARM, dataclasses.replace(PLUS, plus=old_plus)).eval()
    assert full.keypoint.net[0][0].stride == (1, 1) and model.keypoint.net[0][0].stride == (2, 2)
    config_file = save_checkpoint(tmp_path / "full", full) / CONFIG_NAME
    meta = json.loads(config_file.read_text())
    for key in ("keypoint_stem", "keypoint_film", "moving_head"):
        del meta["model"]["plus"][key]
    config_file.write_text(json.dumps(meta))
    back, _, cfg, _ = load_checkpoint(tmp_path / "full")
    assert cfg.plus.keypoint_stem == "full" and PLUS.plus.keypoint_stem == "half"
    assert cfg.plus.keypoint_film is False and PLUS.plus.keypoint_film  # the legacy entries
    assert cfg.plus.moving_head is False
    inputs = make_plus_inputs(PLUS, ARM, batch=2)
    with torch.no_grad():
        want, got = full(**inputs), back(**inputs)
    assert all(torch.equal(got[k], want[k]) for k in want)
    with pytest.raises(ValueError, match="keypoint_stem"):
        PlusConfig(keypoint_stem="quarter")


def test_a_conditioned_keypoint_head_round_trips_and_its_modulation_moves_the_points(tmp_path):
    off = dataclasses.replace(PLUS, plus=PlusConfig(geo_dim=16, keypoint_film=False))
    assert build_model(ARM, off).keypoint.film is None
    torch.manual_seed(0)
    film_cfg = PLUS  # on by default
    film = build_model(ARM, film_cfg).eval()
    torch.nn.init.normal_(film.keypoint.film.weight)  # a trained, not an identity, modulation
    save_checkpoint(tmp_path / "film", film)
    back, _, cfg, _ = load_checkpoint(tmp_path / "film")
    assert cfg.plus.keypoint_film and back.keypoint.film is not None
    inputs = make_plus_inputs(film_cfg, ARM, batch=2)
    with torch.no_grad():
        want, got = film(**inputs), back(**inputs)
        torch.nn.init.zeros_(back.keypoint.film.weight)  # the identity: the points move
        assert not torch.allclose(back(**inputs)["keypoint"], want["keypoint"])
    assert all(torch.equal(got[k], want[k]) for k in want)


def test_the_keypoint_conditioning_reads_the_orientation_stream_without_training_it():
    torch.manual_seed(0)
    film_cfg = dataclasses.replace(PLUS, plus=PlusConfig(geo_dim=16, keypoint_film=True))
    model = build_model(ARM, film_cfg)
    torch.nn.init.normal_(model.keypoint.film.weight)  # zero-init would hide an attached path
    out = model(**make_plus_inputs(film_cfg, ARM, batch=2))
    out["keypoint"].sum().backward()  # the keypoint's (position) loss alone
    assert model.keypoint.film.weight.grad.abs().sum() > 0  # the modulation learns from it
    pulled = [n for n, p in model.orientation.named_parameters() if p.grad is not None]
    assert not pulled, pulled  # but theta's features are not pulled by it


def test_the_moving_head_is_an_arm_output_trained_where_the_target_is_known(tmp_path):
    torch.manual_seed(0)
    cfg = PLUS  # on by default
    assert build_model(PATROL, cfg).aux_heads == ("prev_action",)  # a stop action says it
    model = build_model(ARM, cfg)
    off = dataclasses.replace(PLUS, plus=PlusConfig(geo_dim=16, moving_head=False))
    assert model.aux_heads == ("moving",) and build_model(ARM, off).aux_heads == ()
    out = model(**make_plus_inputs(cfg, ARM, batch=4))
    assert out["moving"].shape == (4, 2) and "moving" not in model.heads
    t = targets(model, 4)
    t["moving"] = torch.tensor([1, 0, -1, -1])
    loss, parts = model.loss(out, t)
    want = torch.nn.functional.cross_entropy(out["moving"][:2], t["moving"][:2])
    assert parts["moving"] == pytest.approx(want.item(), rel=1e-5)  # the unknown ones ignored
    t["moving"] = torch.full((4,), -1)
    assert model.loss(out, t)[1]["moving"] == 0.0
    model.zero_grad()
    out["moving"].sum().backward()  # its loss trains the head and nothing it reads
    assert all(p.grad is not None for p in model.moving.parameters())
    others = [n for n, p in model.named_parameters() if p.grad is not None]
    assert all(n.startswith("moving.") for n in others), others
    save_checkpoint(tmp_path / "mv", model.eval())
    back, _, back_cfg, _ = load_checkpoint(tmp_path / "mv")
    assert back_cfg.plus.moving_head and back.aux_heads == ("moving",)
    with pytest.raises(ValueError, match="moving_head needs plus.box_geometry"):
        PlusConfig(
            moving_head=True,
            prev_action=False,
            box_geometry=False,
            position_head=False,
            keypoint_head=False,
            yaw_head=False,
        )


def test_the_previous_action_head_reads_the_fused_features_and_is_trained_where_known(tmp_path):
    torch.manual_seed(0)
    off = dataclasses.replace(PLUS, plus=PlusConfig(geo_dim=16, prev_action=False))
    assert build_model(PATROL, off).aux_heads == ()
    cfg = PLUS  # on by default
    model = build_model(PATROL, cfg)
    # for tasks with a stop action only: an arm's still frame carries the last motion's label
    assert model.aux_heads == ("prev_action",) and build_model(ARM, cfg).aux_heads == ("moving",)
    out = model(**make_plus_inputs(cfg, PATROL, batch=4))
    n_act = len(PATROL.actions)
    assert out["prev_action"].shape == (4, n_act) and "prev_action" not in model.heads
    t = targets(model, 4)
    t["prev_action"] = torch.tensor([2, 0, -1, -1])  # -1: no sample of the track at t-1
    loss, parts = model.loss(out, t)
    want = torch.nn.functional.cross_entropy(out["prev_action"][:2], t["prev_action"][:2])
    assert parts["prev_action"] == pytest.approx(want.item(), rel=1e-5)
    without = {k: v for k, v in t.items() if k != "prev_action"}
    assert loss.item() == pytest.approx(model.loss(out, without)[0].item() + want.item(), rel=1e-5)
    model.zero_grad()
    out["prev_action"].sum().backward()  # it trains the action's shared features too
    assert model.action.fc[0].weight.grad.abs().sum() > 0
    assert model.action.head.weight.grad is None  # but not the action's own read-out
    save_checkpoint(tmp_path / "pa", model.eval())
    back, _, back_cfg, _ = load_checkpoint(tmp_path / "pa")
    assert back_cfg.plus.prev_action and back.aux_heads == ("prev_action",)
    inputs = make_plus_inputs(cfg, PATROL, batch=2)
    with torch.no_grad():
        assert torch.equal(back(**inputs)["prev_action"], model(**inputs)["prev_action"])
    # written before the switch existed: read back without the head
    meta = json.loads((tmp_path / "pa" / CONFIG_NAME).read_text())
    del meta["model"]["plus"]["prev_action"]
    assert ModelConfig.from_dict(meta["model"]).plus.prev_action is False
    with pytest.raises(ValueError, match="prev_action needs plus.box_geometry"):
        PlusConfig(
            prev_action=True,
            moving_head=False,
            box_geometry=False,
            position_head=False,
            keypoint_head=False,
            yaw_head=False,
        )


def test_frame_pool_shows_the_coordinate_stream_an_averaged_frame_and_old_configs_keep_it_whole():
    torch.manual_seed(0)
    pooled, whole = build_model(PATROL, PLUS_POOL).eval(), build_model(PATROL, PLUS).eval()
    seen = {}
    for name, m in (("pooled", pooled), ("whole", whole)):
        m.coordinate.convs[0].register_forward_pre_hook(
            lambda mod, args, name=name: seen.update({name: args[0]})
        )
    inputs = make_plus_inputs(PLUS, PATROL, batch=2)
    with torch.no_grad():
        pooled(**inputs)
        whole(**inputs)
    h, w = TINY.frame_size
    assert seen["whole"].shape[-2:] == (h, w) and seen["pooled"].shape[-2:] == (h // 2, w // 2)
    # the same channels, each the mean of a 2 x 2 block of the whole frame's
    want = torch.nn.functional.avg_pool2d(seen["whole"], 2)
    assert torch.allclose(seen["pooled"], want, atol=1e-6)
    # the stream's shapes are those of a model built for the pooled frame
    halved = dataclasses.replace(PLUS, frame_size=(h // 2, w // 2))
    assert PLUS_POOL.feature_shapes()["coordinate"] == halved.feature_shapes()["coordinate"]
    assert PLUS_POOL.feature_shapes()["orientation"] == PLUS.feature_shapes()["orientation"]
    d = PLUS_POOL.to_dict()
    del d["plus"]["frame_pool"]  # a checkpoint's config written before the switch existed
    assert ModelConfig.from_dict(d).plus.frame_pool == 1
    for bad in (0, True, 1.5):
        with pytest.raises(ValueError, match="frame_pool"):
            PlusConfig(frame_pool=bad)
    with pytest.raises(ValueError, match="frame pool|coordinate pool"):
        dataclasses.replace(TINY, plus=PlusConfig(frame_pool=16)).feature_shapes()
