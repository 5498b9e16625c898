"""The runtime with a calibrated sanet+ model and its sequence decoder."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sanet.data.format import Episode, RecordingSet
from sanet.decoding import DECODER_NAME, TransitionModel
from sanet.layout import NUM_GEOMETRY
from sanet.runtime import RuntimeConfig, StreamRuntime
from sanet.runtime.checkpoint import read_model_info
from sanet.runtime.engines import make_engine
from sanet.runtime.schema import class_label
from sanet.tasks import MANIPULATION, PATROL

from .helpers import make_model


@pytest.fixture(scope="module")
def plus_model(tmp_path_factory, synthetic_dataset):
    """A random sanet+ checkpoint with a decoder counted on the synthetic labels."""
    path = make_model(tmp_path_factory.mktemp("plus") / "model", arch="sanet+")
    seqs = []
    for ep in RecordingSet(synthetic_dataset).episodes():
        for e in range(ep.num_experts):
            r = ep.rows(e)
            seqs.append({h: r[h] for h in ("frame", "X", "Y", "theta", "action")})
    model = TransitionModel.fit(RecordingSet(synthetic_dataset).task, seqs, fps=10.0)
    (path / DECODER_NAME).write_text(json.dumps(model.to_dict()))
    return path


def test_sanet_plus_onnx_matches_eager_and_decodes_online(plus_model, episode):
    ep = Episode(episode)
    runs = {}
    for backend in ("onnx", "eager"):
        rt = StreamRuntime(RuntimeConfig(str(plus_model), backend=backend, lag=1))
        rt.start(ep.name, ep.camera, ep.background())
        runs[backend] = [rt.process(ep.rgb(t), ep.depth_mm(t), float(t)) for t in range(6)]
    for a, b in zip(runs["onnx"], runs["eager"], strict=True):
        for ea, eb in zip(a.experts, b.experts, strict=True):
            for h in ea.probs:
                np.testing.assert_allclose(ea.probs[h], eb.probs[h], atol=1e-4)
    last = runs["onnx"][-1].experts
    assert len(last) == 2
    # the patrol model's second look at the previous frame's action comes out of both engines
    n_act = len(PATROL.actions)
    assert all(e.probs["prev_action"].shape == (n_act,) for e in last)
    # lag 1: frame 5's call settles frame 4 of each track, with class names for the heading
    assert all(e.decoded is not None and e.decoded.frame == 4 for e in last)
    assert set(last[0].decoded.labels) == {"X", "Y", "theta", "action"}
    assert last[0].decoded.labels["action"] in ("forward", "stop", "turn_left", "turn_right")


def test_sanet_plus_results_carry_the_pose_velocity_and_measurement(plus_model, episode):
    from sanet.runtime.schema import check_record, jsonl_records, pose_of

    ep = Episode(episode)
    runs = {}
    for backend in ("onnx", "eager"):
        rt = StreamRuntime(RuntimeConfig(str(plus_model), backend=backend, decode="none"))
        rt.start(ep.name, ep.camera, ep.background())
        runs[backend] = [rt.process(ep.rgb(t), ep.depth_mm(t), float(t)) for t in range(4)]
    last = {b: r[-1].experts for b, r in runs.items()}
    e = last["onnx"][0]
    assert len(last["onnx"]) == 2
    assert set(e.pose) == {"x", "y", "yaw", "sigma_xy", "sigma_yaw"}
    assert set(e.velocity) == {"v", "omega", "sigma_v", "sigma_omega"}
    assert set(e.measured.pose()) == {"x", "y", "yaw", "sigma_xy", "sigma_yaw"}
    for a, b in zip(last["onnx"], last["eager"], strict=True):
        for k in a.pose:
            assert abs(a.pose[k] - b.pose[k]) < 1e-3, (k, a.pose, b.pose)
    # the filter starts at the first measurement and gets surer with each frame of its track
    first = runs["onnx"][2].experts[0]
    assert first.pose["x"] == first.measured.pose()["x"] and first.velocity["v"] == 0.0
    assert e.pose["sigma_xy"] < first.pose["sigma_xy"]
    # the conversion: grid units -> metres by the task's origin and cell size; (cos, sin) ->
    # rad; log std -> metres and radians; a heading against the theta class turned round
    got = pose_of(
        PATROL,
        {
            "position": np.array([2.0, 1.5]),
            "yaw": np.array([[1.0, 0.0], [0.0, -1.0]]),
            "pose_logstd": np.log([0.1, 0.1, 0.2]),
        },
    )
    assert got.pose() == pytest.approx(
        {"x": 1.0, "y": 0.75, "yaw": -np.pi / 2, "sigma_xy": 0.05, "sigma_yaw": 0.2}
    )
    north = np.eye(len(PATROL.orientations))[PATROL.orientation_yaws.index(np.pi / 2)]
    assert pose_of(
        PATROL, {"position": np.zeros(2), "yaw": np.array([0.0, -1.0])}, {"theta": north}
    ).yaw == pytest.approx(np.pi / 2)
    assert pose_of(PATROL, {}) is None
    line = jsonl_records(rt.task, runs["eager"][-1])[0]
    check_record(line)
    assert set(line["pose"]) == set(e.pose) and set(line["velocity"]) == set(e.velocity)
    assert line["pose"]["x"] == round(last["eager"][0].pose["x"], 4)
    assert line["measured"]["x"] == round(last["eager"][0].measured.position[0], 4)


def test_sanet_plus_needs_the_calibration(plus_model, episode):
    rt = StreamRuntime(RuntimeConfig(str(plus_model), decode="none"))
    ep = Episode(episode)
    rt.start("folder without camera.json", None, ep.background())
    with pytest.raises(ValueError, match="needs the camera calibration"):
        rt.process(ep.rgb(0), ep.depth_mm(0), 0.0)


def test_an_arm_model_s_moving_head_comes_out_of_both_engines_as_probabilities(tmp_path):
    path = make_model(
        tmp_path / "arm", arch="sanet+", task=MANIPULATION, plus={"moving_head": True}
    )
    info = read_model_info(path)
    onnx, eager = make_engine(info, "onnx"), make_engine(info, "eager")
    assert onnx.heads == eager.heads == (*info.heads, "moving")
    rng = np.random.default_rng(0)
    (h, w), (ch, cw) = info.sample.frame_size, info.sample.crop.out_size
    K = np.array([[40.0, 40.0, (w - 1) / 2, (h - 1) / 2]] * 2, np.float32)
    pose = np.array([[[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 1]]] * 2, np.float32)
    geometry = rng.random((2, 3, NUM_GEOMETRY), dtype=np.float32)
    geometry[..., 0] += 1.0
    inputs = {
        "frame": rng.random((2, 5, h, w), dtype=np.float32),
        "crops": rng.random((2, 3, 5, ch, cw), dtype=np.float32),
        "geometry": geometry,
        "frame_K": K,
        "crop_K": K * 0.9,
        "pose": pose,
    }
    got, want = onnx(inputs), eager(inputs)
    for head in onnx.heads:  # (random pixels: flat keypoint heat maps, float32 sums differ)
        np.testing.assert_allclose(got[head], want[head], atol=1e-3)
    assert got["moving"].shape == (2, 2) and np.allclose(got["moving"].sum(1), 1.0)
    assert [class_label(MANIPULATION, "moving", i) for i in (0, 1)] == ["still", "moving"]
    assert class_label(MANIPULATION, "prev_action", 0) == MANIPULATION.actions[0]


@pytest.mark.slow
def test_stream_lines_carry_a_pose_and_velocity_that_follow_the_labels(tmp_path):
    """`sanet stream` with a sanet+ model on a simulated episode: every expert line has the
    track's pose and velocity, and the pose is where labels.csv puts a robot then (the
    position head starts at the calibrated geometry's estimate, so an untrained model
    already places the robots)."""
    from sanet.cli.main import main
    from sanet.runtime.schema import check_record
    from sanet.sim.generator import GeneratorConfig, RunOptions, generate
    from sanet.sim.sensor import SensorConfig

    sensor = SensorConfig(width=160, height=120)
    cfg = GeneratorConfig(episodes=1, frames=12, fps=3.0, seed=3, sensor=sensor)
    generate(tmp_path / "sim", cfg, RunOptions(progress=False))
    episode = tmp_path / "sim" / "episodes" / "ep_00000"
    model = make_model(tmp_path / "model", arch="sanet+")
    out = tmp_path / "s.jsonl"
    assert main(["stream", str(model), str(episode), "--out", str(out)]) == 0
    ep = Episode(episode)
    rows = [ep.rows(k) for k in range(ep.num_experts)]
    errors = []
    for line in out.read_text().splitlines():
        r = json.loads(line)
        check_record(r)
        if not r["found"]:
            continue
        assert set(r["pose"]) == {"x", "y", "yaw", "sigma_xy", "sigma_yaw"}
        assert set(r["velocity"]) == {"v", "omega", "sigma_v", "sigma_omega"}
        at = [(rw, np.flatnonzero(rw["frame"] == r["frame"])) for rw in rows]
        errors.append(
            min(
                np.hypot(r["pose"]["x"] - rw["x"][i[0]], r["pose"]["y"] - rw["y"][i[0]])
                for rw, i in at
                if len(i)
            )
        )
    assert len(errors) >= 8 and np.median(errors) < 0.25  # metres
