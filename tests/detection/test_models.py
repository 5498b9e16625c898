import json

import numpy as np
import pytest
import torch

from sanet.data.format import RecordingSet
from sanet.detection.fit import DetectorTrainConfig, split_episodes, train_detector
from sanet.detection.models import (
    TrainedDetectorConfig,
    build_model,
    frame_tensor,
    load_detector,
    save_detector,
)

TINY = DetectorTrainConfig(epochs=1, batch_size=2, max_images=4, max_steps=2, seed=0)


@pytest.fixture(scope="module")
def trained(synthetic_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("det") / "ssd"
    det, metrics = train_detector(
        synthetic_dataset, TrainedDetectorConfig(), TINY, out, log=lambda *_: None
    )
    return det, metrics, out


def raw(det, rgb, depth):
    det.min_score = 0.0  # everything the network returns
    return [(d.box, round(d.score, 6)) for d in det.detect(rgb, depth)]


@pytest.mark.slow
def test_checkpoint_round_trip_gives_identical_outputs(trained, synthetic_dataset):
    det, metrics, out = trained
    assert (out / "model.safetensors").is_file() and (out / "config.json").is_file()
    meta = json.loads((out / "config.json").read_text())
    assert meta["detector"]["arch"] == "ssdlite" and meta["extra"]["seed"] == 0
    assert meta["detector"]["image_size"] == [48, 64]  # taken from the data
    assert set(meta["extra"]["heldout_episodes"]).isdisjoint(meta["extra"]["train_episodes"])
    assert {"ap50", "mean_iou", "ms_per_frame", "train_seconds"} <= set(metrics)
    ep = RecordingSet(synthetic_dataset).episodes()[0]
    rgb, depth = ep.rgb(3), ep.depth_mm(3)
    again = load_detector(out)
    assert raw(det, rgb, depth) == raw(again, rgb, depth)
    assert len(raw(det, rgb, depth)) > 0  # the comparison compared something


@pytest.mark.slow
def test_training_changes_the_weights_and_is_seeded(synthetic_dataset, tmp_path):
    torch.manual_seed(0)
    untrained = build_model(TrainedDetectorConfig(image_size=(48, 64))).state_dict()
    det, _ = train_detector(
        synthetic_dataset, TrainedDetectorConfig(), TINY, None, log=lambda *_: None
    )
    trained_state = det.model.state_dict()
    assert any(not torch.equal(untrained[k], trained_state[k]) for k in untrained)
    twin, _ = train_detector(
        synthetic_dataset, TrainedDetectorConfig(), TINY, None, log=lambda *_: None
    )
    for k, v in twin.model.state_dict().items():
        torch.testing.assert_close(v, trained_state[k])


@pytest.mark.slow
def test_load_rejects_mismatched_or_foreign_checkpoints(trained, tmp_path):
    _, _, out = trained
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "model.safetensors").write_bytes((out / "model.safetensors").read_bytes())
    meta = json.loads((out / "config.json").read_text())
    meta["detector"]["in_chans"] = 4
    (bad / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="do not match"):
        load_detector(bad)
    (bad / "config.json").write_text(json.dumps({"format_version": 1, "task": {}}))
    with pytest.raises(ValueError, match="not a sanet detector"):
        load_detector(bad)
    with pytest.raises(FileNotFoundError):
        load_detector(tmp_path / "missing")


def test_rgbd_input_and_fcos_build_and_run():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    depth = rng.integers(500, 8000, (48, 64)).astype(np.uint16)
    cfg = TrainedDetectorConfig(in_chans=4, image_size=(48, 64))
    x = frame_tensor(rgb, depth, cfg)
    assert x.shape == (4, 48, 64) and float(x.max()) <= 1.0
    for arch in ("ssdlite", "fcos"):
        model = build_model(TrainedDetectorConfig(arch=arch, in_chans=4, image_size=(48, 64)))
        model.eval()
        with torch.no_grad():
            out = model([x])[0]
        assert out["boxes"].shape[1] == 4 and torch.isfinite(out["boxes"]).all()


def test_save_refuses_unserialisable_extra(tmp_path):
    model = build_model(TrainedDetectorConfig(image_size=(48, 64)))
    with pytest.raises(ValueError, match="JSON"):
        save_detector(tmp_path / "x", model, TrainedDetectorConfig(), {"bad": object()})
    assert not (tmp_path / "x" / "config.json").exists()


def test_split_is_by_episode_and_seeded():
    train, held = split_episodes(8, 0.25, seed=3)
    assert len(held) == 2 and sorted(train + held) == list(range(8))
    assert split_episodes(8, 0.25, seed=3) == (train, held)
    assert split_episodes(1, 0.25, seed=0) == ([0], [])


def test_config_validation():
    with pytest.raises(ValueError, match="arch"):
        TrainedDetectorConfig(arch="yolo")
    with pytest.raises(ValueError, match="in_chans"):
        TrainedDetectorConfig(in_chans=2)
    with pytest.raises(ValueError, match="val_fraction"):
        DetectorTrainConfig(val_fraction=1.0)


@pytest.mark.slow
def test_onnx_export_matches_eager(trained, synthetic_dataset, tmp_path):
    from sanet.detection.export import OnnxDetector, compare_outputs, export_onnx

    det, _, _ = trained
    path = export_onnx(det, tmp_path / "det.onnx")  # checks ORT against eager itself
    ort = OnnxDetector(path, det.config, threads=1)
    ep = RecordingSet(synthetic_dataset).episodes()[1]
    rgb, depth = ep.rgb(5), ep.depth_mm(5)  # a real frame, not the export's random one
    x = frame_tensor(rgb, depth, det.config)
    with torch.no_grad():
        out = det.model([x])[0]
    eager = (out["boxes"].numpy(), out["scores"].numpy())
    onnx_out = tuple(ort.session.run(None, {"image": x.numpy()[None]}))
    compared, unmatched = compare_outputs(eager, onnx_out, det.config.max_detections, 0.0)
    assert compared > 0 and unmatched == 0  # a 2-step SSD scores many near-ties: sets, not ranks
    with pytest.raises(ValueError, match="exported for"):
        ort.detect(np.zeros((40, 64, 3), np.uint8), np.zeros((40, 64), np.uint16))
