"""The two baselines: centroid method (exact on a clean overhead scene) and two-stream CNN."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from sanet.data.dataset import SampleCache, build_cache
from sanet.data.format import (
    LABEL_COLUMNS,
    CameraInfo,
    Episode,
    EpisodeWriter,
    RecordingSet,
    open_for_writing,
)
from sanet.data.samples import SampleConfig
from sanet.detection.crop import CropConfig
from sanet.experiments.baselines.centroid import (
    CentroidConfig,
    detect_blobs,
    marker_points,
    predict_episode,
    rgb_to_lab,
)
from sanet.experiments.baselines.centroid_eval import (
    CalibrationGrid,
    calibrate,
    evaluate_centroid,
    marker_colors,
    scoring_samples,
)
from sanet.experiments.baselines.flow import FlowConfig, flow_cache, flow_path, sequence_flow
from sanet.experiments.baselines.methods import centroid_cv, two_stream_cv
from sanet.experiments.baselines.two_stream import (
    TwoStreamConfig,
    TwoStreamNet,
    train_two_stream,
)
from sanet.labeling import label_track
from sanet.tasks import PATROL
from sanet.training.cv import episode_strata, fold_plan

MARKER = (220, 30, 30)
W, H, F = 384, 144, 24
FX = 140.0  # 40 px per metre at the marker's depth of 3.5 m
CAM_XY, CAM_Z, MARKER_Z = (4.5, 1.5), 4.0, 0.5

# tiny nets: one torch thread (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def overhead_camera() -> CameraInfo:
    """A camera 4 m above the hallway looking straight down (x right = world +x)."""
    T = [[1, 0, 0, CAM_XY[0]], [0, -1, 0, CAM_XY[1]], [0, 0, -1, CAM_Z], [0, 0, 0, 1]]
    return CameraInfo(
        width=W,
        height=H,
        fx=FX,
        fy=FX,
        cx=(W - 1) / 2,
        cy=(H - 1) / 2,
        T_world_camera=T,
        observer_cell=[0, 0],
        vantage="top",
    )


def write_overhead_dataset(root, episodes=4, seed=0):
    """Two marker-topped robots seen from above, one driving along x, one along y.

    Positions step 0.05 m per frame from x0 = 0.025 (mod 0.05), so every true position is
    >= 0.025 m from a cell boundary while the marker centroid errs by <= 0.0125 m: the
    centroid method must recover every cell exactly. A green square is a distractor.
    """
    rng = np.random.default_rng(seed)
    open_for_writing(
        root,
        {
            "task": PATROL.to_dict(),
            "seed": seed,
            "generator": {"marker_rgb": [c / 255 for c in MARKER]},
        },
        resume=False,
    )
    cam = overhead_camera()
    times = np.arange(F) * 0.1
    for ei in range(episodes):
        w = EpisodeWriter(root, ei)
        bg = np.full((H, W, 3), 90, np.uint8)
        bg[10:22, 300:312] = (30, 200, 40)  # distractor of another colour
        w.write_background(bg, np.full((H, W), 4000, np.uint16))
        sx = rng.choice([-1, 1])
        along_x = np.zeros((F, 4))
        along_x[:, 0] = (4.025 if sx < 0 else 1.525) + sx * 0.05 * np.arange(F)
        along_x[:, 1], along_x[:, 3] = 2.225 + 0.5 * rng.integers(0, 2), 0.0 if sx > 0 else np.pi
        along_y = np.zeros((F, 4))
        along_y[:, 0], along_y[:, 1] = 6.725 + 0.5 * rng.integers(0, 2), 0.275 + 0.05 * np.arange(F)
        along_y[:, 3] = np.pi / 2
        tracks = [along_x, along_y]
        rows = []
        for t in range(F):
            rgb, depth = bg.copy(), np.full((H, W), 4000, np.uint16)
            mask = np.zeros((H, W), np.uint8)
            for k, p in enumerate(tracks):
                uv, _ = cam.project(np.array([[p[t, 0], p[t, 1], MARKER_Z]]))
                u0, v0 = (int(np.floor(c - 2.5 + 0.5)) for c in uv[0])  # centroid within 0.5 px
                rgb[v0 : v0 + 6, u0 : u0 + 6] = MARKER
                depth[v0 : v0 + 6, u0 : u0 + 6] = int((CAM_Z - MARKER_Z) * 1000)
                mask[v0 - 4 : v0 + 10, u0 - 4 : u0 + 10] = k + 1
            w.write_frame(t, rgb, depth, mask)
        for k, p in enumerate(tracks):
            lab = label_track(PATROL, times, p, (0, 0))
            uv, _ = cam.project(np.column_stack([p[:, :2], np.full(F, MARKER_Z)]))
            for t in range(F):
                x1, y1 = int(round(uv[t, 0])) - 7, int(round(uv[t, 1])) - 7
                r = dict.fromkeys(LABEL_COLUMNS, -1)
                r.update(
                    frame=t,
                    time=times[t],
                    expert=k,
                    x=p[t, 0],
                    y=p[t, 1],
                    z=0.0,
                    yaw=p[t, 3],
                    x1=x1,
                    y1=y1,
                    x2=x1 + 14,
                    y2=y1 + 14,
                    visible=1.0,
                )
                r.update({h: int(v[t]) for h, v in lab.items()})
                rows.append(r)
        w.finish(cam, rows, {"frames": F, "scenario": "typical", "seed": seed + ei})
    return root


@pytest.fixture(scope="module")
def overhead(tmp_path_factory):
    return write_overhead_dataset(tmp_path_factory.mktemp("overhead") / "ds")


TINY_GRID = CalibrationGrid(
    tol_l=(60.0,),
    tol_ab=(6.0, 14.0),
    min_area=(4,),
    window=(3,),
    surface_offset=(0.0, 0.06),
    move_factor=(1.0,),
)


# -- centroid method --------------------------------------------------------------------
def test_back_projection_recovers_a_world_point():
    rng = np.random.default_rng(1)
    yaw, pitch = 0.4, -0.5
    cam_axes = np.array([[np.sin(yaw), -np.cos(yaw), 0], [0, 0, -1], [np.cos(yaw), np.sin(yaw), 0]])
    tilt = np.array(
        [[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)], [0, np.sin(pitch), np.cos(pitch)]]
    )
    T = np.eye(4)
    T[:3, :3] = (tilt @ cam_axes).T  # columns: camera axes in world
    T[:3, 3] = (0.3, -0.2, 1.1)
    cam = CameraInfo(
        width=320,
        height=240,
        fx=290.0,
        fy=291.0,
        cx=159.5,
        cy=119.5,
        T_world_camera=T.tolist(),
        observer_cell=[0, 0],
    )
    pts = np.array([2.0, 1.0, 0.4]) + rng.uniform(-0.5, 0.5, (5, 3))
    uv, z = cam.project(pts)
    assert np.all(z > 0)
    np.testing.assert_allclose(marker_points(uv, z, cam), pts, atol=1e-9)
    # the surface offset pushes the point away from the camera, horizontally
    off = marker_points(uv, z, cam, surface_offset=0.06)
    np.testing.assert_allclose(np.linalg.norm(off[:, :2] - pts[:, :2], axis=1), 0.06, atol=1e-9)
    assert np.all(
        np.linalg.norm(off[:, :2] - T[:2, 3], axis=1)
        > np.linalg.norm(pts[:, :2] - T[:2, 3], axis=1)
    )
    np.testing.assert_allclose(off[:, 2], pts[:, 2])


def test_lab_threshold_finds_the_marker_and_rejects_other_colours():
    rgb = np.full((60, 80, 3), 90, np.uint8)
    rgb[10:20, 10:20] = MARKER
    rgb[30:33, 60:63] = (200, 40, 35)  # marker-like but too small after opening
    rgb[40:55, 30:45] = (30, 200, 40)  # green
    rgb[5:15, 50:70] = (40, 40, 220)  # blue
    depth = np.full((60, 80), 3000, np.uint16)
    depth[10:20, 10:20] = 2000
    depth[10, 10:20] = 0  # invalid pixels are left out of the median
    cfg = CentroidConfig(
        lab_centers=(tuple(rgb_to_lab(np.array(MARKER, np.uint8)).tolist()),),
        tol_l=60,
        tol_ab=14,
        min_area=20,
    )
    blobs = detect_blobs(rgb_to_lab(rgb), depth, cfg)
    assert blobs.shape == (1, 4)
    u, v, area, d = blobs[0]
    assert (u, v, area, d) == (14.5, 14.5, 100.0, 2.0)
    # a darker shade of the marker (its side in shadow) is found with the wide L tolerance
    rgb2 = rgb.copy()
    rgb2[10:20, 10:20] = (180, 25, 25)
    assert len(detect_blobs(rgb_to_lab(rgb2), depth, cfg)) == 1
    assert len(detect_blobs(rgb_to_lab(rgb2), depth, cfg.with_(tol_l=10))) == 0


def test_marker_colours_are_read_from_meta():
    assert marker_colors({"generator": {"world": {"marker_rgb": [1.0, 0.0, 0.5]}}}) == [
        (255.0, 0.0, 127.5)
    ]
    assert marker_colors({"generator": {"marker_colors": [[10, 20, 30], [40, 50, 60]]}}) == [
        (10.0, 20.0, 30.0),
        (40.0, 50.0, 60.0),
    ]
    assert marker_colors({"generator": {"synthetic": True}}) == []


def test_centroid_recovers_cells_orientation_and_action_exactly(overhead):
    rs = RecordingSet(overhead)
    ep = rs.episodes()[0]
    lab = tuple(rgb_to_lab(np.array(MARKER, np.uint8)).tolist())
    cfg = CentroidConfig(lab_centers=(lab,), tol_l=60, tol_ab=14, min_area=4, window=3)
    p = predict_episode(ep, PATROL, cfg)
    assert p["detected"].all()
    for e in range(2):
        r = ep.rows(e)
        np.testing.assert_allclose(p["position"][:, e, 0], r["x"], atol=0.0126)
        np.testing.assert_allclose(p["position"][:, e, 1], r["y"], atol=0.0126)
        for h in ("X", "Y", "theta", "action"):
            np.testing.assert_array_equal(p[h][:, e], r[h], err_msg=h)


def test_the_centroid_reference_places_each_expert_where_its_labels_do(overhead, synthetic_dataset):
    from sanet.experiments.baselines import centroid_reference

    name, positions = centroid_reference(overhead, ["ep_00000"], TINY_GRID)
    ep = RecordingSet(overhead).episodes()[1]  # not calibrated on
    p = positions(ep)
    assert name == "centroid" and p.shape == (ep.num_frames, ep.num_experts, 3)
    for e in range(ep.num_experts):
        r = ep.rows(e)
        np.testing.assert_allclose(p[:, e, 0], r["x"], atol=0.0126)
    assert centroid_reference(synthetic_dataset, ["ep_00000"]) is None  # no marker there


def test_calibration_reads_training_episodes_only(overhead, monkeypatch):
    read: set[str] = set()
    orig = Episode.rgb

    def spy(self, i):
        read.add(self.name)
        return orig(self, i)

    monkeypatch.setattr(Episode, "rgb", spy)
    cfg = calibrate(overhead, ["ep_00000", "ep_00002"], TINY_GRID)
    assert read == {"ep_00000", "ep_00002"}
    assert cfg.info["train_episodes"] == ["ep_00000", "ep_00002"]
    # the exact scene is solved: the offset that would move points off their cells is rejected
    assert cfg.surface_offset == 0.0 and cfg.info["train_accuracy"]["X"] == 1.0
    assert np.allclose(cfg.lab_centers[0], rgb_to_lab(np.array(MARKER, np.uint8)), atol=1)


def test_centroid_cv_uses_sanet_folds_and_samples(overhead, tmp_path):
    cfg = SampleConfig(frame_size=(48, 128), crop=CropConfig(out_size=(20, 30)))
    cache = SampleCache(build_cache(overhead, cfg, progress=False))
    res = centroid_cv(overhead, cache, tmp_path, folds=2, seed=0, grid=TINY_GRID)
    samples = scoring_samples(overhead)
    strata = episode_strata(overhead)
    plan = fold_plan(list(samples), strata, {n: len(s) for n, s in samples.items()}, 2, 0, 0.15)
    assert [f["test_episodes"] for f in res.folds] == [test for _, _, test in plan]
    for f, (train, val, test) in zip(res.folds, plan, strict=True):  # calibrated on train + val
        calibrated = json.loads(
            (tmp_path / f"fold{f['fold']}" / "centroid_config.json").read_text()
        )
        assert calibrated["info"]["train_episodes"] == sorted(train + val)
        assert not set(test) & set(train + val)
        assert f["info"]["detection_rate"] == 1.0
    assert sum(f["test_samples"] for f in res.folds) == sum(map(len, samples.values()))
    assert all(v["mean"] == 100.0 for v in res.summary.values())
    assert set(res.summary) == {"X", "Y", "theta", "action"}
    assert json.loads((tmp_path / "cv.json").read_text())["summary"] == res.summary
    # the same samples whether given by the SampleCache or rebuilt from its config
    from_cache = scoring_samples(overhead, cache=cache)
    rebuilt = scoring_samples(overhead, sample=cfg)
    assert all(np.array_equal(from_cache[n], rebuilt[n]) for n in rebuilt)


def test_missing_marker_counts_as_wrong(overhead):
    cfg = calibrate(overhead, ["ep_00001"], TINY_GRID)
    lost = cfg.with_(lab_centers=((255.0, 128.0, 128.0),), tol_l=1, tol_ab=1)  # white: no blob
    r = evaluate_centroid(overhead, lost, ["ep_00003"])
    assert r["detection_rate"] == 0.0 and all(a == 0.0 for a in r["accuracy"].values())
    assert evaluate_centroid(overhead, cfg, ["ep_00003"])["accuracy"]["Y"] == 1.0


# -- two-stream CNN ---------------------------------------------------------------------


def tiny_two_stream(**kw) -> TwoStreamConfig:
    base = {
        "input_size": (32, 48),
        "flow": FlowConfig(size=(32, 48)),
        "fc_dim": 16,
        "epochs": 1,
        "batch_size": 16,
        "width_div": 16,
    }
    return TwoStreamConfig(**{**base, **kw})


def shifted_texture(shift: float, T: int = 3, h: int = 40, w: int = 60) -> np.ndarray:
    rng = np.random.default_rng(0)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (h, w + 20)).astype(np.float32), (0, 0), 2.0)
    frames = []
    for t in range(T):
        M = np.float32([[1, 0, shift * t], [0, 1, 0]])
        g = cv2.warpAffine(tex, M, (w + 20, h), borderMode=cv2.BORDER_REFLECT)[:, 10 : 10 + w]
        frames.append(np.repeat(np.clip(g, 0, 255).astype(np.uint8)[..., None], 3, 2))
    return np.stack(frames)


def test_flow_of_a_translation_has_its_direction_and_scaled_size():
    cfg = FlowConfig(size=(20, 30))
    fl = sequence_flow(shifted_texture(2.0), cfg)
    assert fl.shape == (4, 20, 30) and fl.dtype == np.float32
    inner = fl[:, 4:-4, 4:-4]
    # 2 px to the right in a 60 px wide crop is 1 px at 30 px wide; no vertical motion
    np.testing.assert_allclose(np.median(inner[[0, 2]], axis=(1, 2)), 1.0, atol=0.15)
    np.testing.assert_allclose(np.median(inner[[1, 3]], axis=(1, 2)), 0.0, atol=0.15)
    with pytest.raises(ValueError, match="T >= 2"):
        sequence_flow(shifted_texture(1.0, T=1), cfg)


@pytest.fixture(scope="module")
def synthetic_cache(synthetic_dataset):
    """SA-Net's sample cache of the shared synthetic set (tests/conftest.py)."""
    root = synthetic_dataset
    cfg = SampleConfig(frame_size=(48, 64), crop=CropConfig(out_size=(30, 45)))
    return root, SampleCache(build_cache(root, cfg, progress=False))


def test_flow_cache_is_written_once_beside_the_sample_cache(synthetic_cache, monkeypatch):
    _, cache = synthetic_cache
    cfg = FlowConfig(size=(32, 48))
    fl = flow_cache(cache, cfg)
    assert fl.shape == (len(cache), 4, 32, 48) and fl.dtype == np.float16
    assert flow_path(cache, cfg).parent == cache.path.parent and flow_path(cache, cfg).exists()
    np.testing.assert_allclose(fl[3], sequence_flow(cache.arrays["crop_rgb"][3], cfg), atol=1e-2)

    def boom(*a, **k):
        raise AssertionError("flow recomputed")

    monkeypatch.setattr("sanet.experiments.baselines.flow.sequence_flow", boom)
    np.testing.assert_array_equal(flow_cache(cache, cfg), fl)


def test_two_stream_shapes_and_gradients():
    torch.manual_seed(0)
    net = TwoStreamNet(4, tiny_two_stream(fusion="learned"))
    out = net(torch.randn(2, 3, 32, 48), torch.randn(2, 4, 32, 48))
    assert {k: tuple(v.shape) for k, v in out.items()} == {
        k: (2, 4) for k in ("spatial", "temporal", "fused")
    }
    loss, parts = net.loss(out, torch.tensor([0, 3]))
    assert torch.isfinite(loss) and set(parts) == {"spatial", "temporal", "fused"}
    loss.backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in net.parameters())
    # average fusion: the fused probabilities are the mean of the streams' softmax
    avg = TwoStreamNet(4, tiny_two_stream()).eval()
    o = avg(torch.randn(3, 3, 32, 48), torch.randn(3, 4, 32, 48))
    mean = (o["spatial"].softmax(1) + o["temporal"].softmax(1)) / 2
    torch.testing.assert_close(o["fused"].exp(), mean, atol=1e-6, rtol=1e-5)
    with pytest.raises(ValueError, match="fusion"):
        tiny_two_stream(fusion="max")
    with pytest.raises(ValueError, match="flow size"):
        TwoStreamConfig(input_size=(32, 48))


@pytest.mark.slow
def test_training_steps_reduce_the_loss_on_a_tiny_batch():
    torch.manual_seed(0)
    net = TwoStreamNet(4, tiny_two_stream(dropout=0.0))
    rgb, flow, y = torch.randn(8, 3, 32, 48), torch.randn(8, 4, 32, 48), torch.arange(8) % 4
    opt = torch.optim.AdamW(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(5):
        loss, _ = net.loss(net(rgb, flow), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < losses[0]


@pytest.mark.slow
def test_two_stream_cv_runs_on_sanet_folds(synthetic_cache, tmp_path):
    root, cache = synthetic_cache
    res = two_stream_cv(root, cache, tmp_path, folds=2, seed=0, cfg=tiny_two_stream())
    strata = episode_strata(root)
    sizes = {n: int(np.sum(cache.meta[:, 0] == i)) for i, n in enumerate(cache.episode_names)}
    plan = fold_plan(cache.episode_names, strata, sizes, 2, 0, tiny_two_stream().val_fraction)
    assert [(f["val_episodes"], f["test_episodes"]) for f in res.folds] == [p[1:] for p in plan]
    assert all(f["val_episodes"] and f["train_samples"] for f in res.folds)
    assert sum(f["test_samples"] for f in res.folds) == len(cache)
    assert set(res.summary) == {"action"} and 0 <= res.summary["action"]["mean"] <= 100
    saved = json.loads((tmp_path / "cv.json").read_text())
    assert saved["summary"] == res.summary and saved["config"]["two_stream"]["seed"] == 0
    assert (tmp_path / "fold0" / "two_stream.safetensors").exists()


@pytest.mark.slow
def test_two_stream_training_is_seeded():
    rgb, flow, y = torch.randn(20, 3, 32, 48), torch.randn(20, 4, 32, 48), torch.arange(20) % 4
    cfg = tiny_two_stream(epochs=2, batch_size=8)
    (m1, h1), (m2, h2) = (train_two_stream(rgb, flow, y, 4, cfg, (rgb, flow, y)) for _ in range(2))
    assert h1[-1]["train_loss"] == h2[-1]["train_loss"] and "val_acc" in h1[-1]
    assert all(
        torch.equal(a, b)
        for a, b in zip(m1.state_dict().values(), m2.state_dict().values(), strict=True)
    )
