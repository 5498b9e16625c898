import numpy as np
import pytest
import torch

from sanet.data.format import RecordingSet
from sanet.detection.centernet import CenterNet
from sanet.detection.fit import DetectorTrainConfig, train_detector
from sanet.detection.models import TrainedDetectorConfig, build_model, frame_tensor


def small(**kw) -> CenterNet:
    torch.manual_seed(0)
    return CenterNet(widths=(8, 8, 16, 16, 16), head_channels=8, **kw)


@pytest.mark.parametrize(("stride", "chans"), [(4, 3), (8, 4)])
def test_map_shapes_follow_the_stride(stride, chans):
    net = small(out_stride=stride, in_chans=chans).eval()
    for h, w in ((48, 64), (60, 84)):  # 60 x 84 does not divide by 32: the FPN still lines up
        maps = net.forward_maps(torch.rand(2, chans, h, w))
        assert maps.shape == (2, 5, -(-h // stride), -(-w // stride))
        assert torch.isfinite(maps).all()


def test_encode_puts_a_peak_at_each_centre_and_the_box_size():
    net = small()
    t = net.encode(np.array([[8, 4, 24, 36], [40, 20, 48, 28]], np.float32), (12, 16))
    heat, logw, logh, dx, dy, weight = t
    assert heat.max() == 1.0 and (heat == 1.0).sum() == 2
    assert heat[5, 4] == 1.0 and heat[6, 11] == 1.0  # centres (16, 20) and (44, 24) px / 4
    assert np.exp(logw[5, 4]) * 4 == pytest.approx(16) and np.exp(logh[5, 4]) * 4 == pytest.approx(
        32
    )
    assert dx[5, 4] == pytest.approx(0.0) and dy[6, 11] == pytest.approx(0.0)
    assert weight[5, 4] == 1.0 and weight[0, 0] == 0.0  # far from any box: nothing to regress
    assert net.encode(np.zeros((0, 4)), (12, 16)).sum() == 0.0


def test_decoding_perfect_maps_gives_back_the_boxes():
    """encode -> maps whose logits are the targets -> decode recovers the input boxes."""
    net = small().eval()
    boxes = np.array([[8, 4, 24, 36], [41, 21, 50, 31]], np.float32)
    t = torch.from_numpy(net.encode(boxes, (12, 16)))
    maps = torch.cat([torch.logit(t[:1].clamp(1e-6, 1 - 1e-6)), t[1:5]])[None]
    out = net.decode(maps)[0]
    assert len(out["boxes"]) == 2 and (out["scores"] > 0.99).all()
    got = out["boxes"].numpy()[np.argsort(out["boxes"][:, 0].numpy())]
    np.testing.assert_allclose(got, boxes, atol=1e-3)


def test_loss_is_finite_and_reaches_every_parameter():
    net = small().train()
    x = [torch.rand(3, 48, 64) for _ in range(2)]
    targets = [{"boxes": torch.tensor([[10.0, 8.0, 22.0, 30.0]])}, {"boxes": torch.zeros(0, 4)}]
    losses = net(x, targets)
    assert set(losses) == {"heatmap", "size", "offset"}
    sum(losses.values()).backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
    assert any(float(p.grad.abs().sum()) > 0 for p in net.head.parameters())
    with pytest.raises(ValueError, match="targets"):
        net(x)


def test_builds_from_the_detector_config_and_rejects_bad_settings():
    cfg = TrainedDetectorConfig(arch="centernet", image_size=(48, 64), widths=(8, 8, 16, 16, 16))
    net = build_model(cfg).eval()
    with torch.no_grad():
        out = net([torch.rand(3, 48, 64)])[0]
    assert out["boxes"].shape[1] == 4 and len(out["boxes"]) <= cfg.max_detections
    with pytest.raises(ValueError, match="out_stride"):
        TrainedDetectorConfig(arch="centernet", out_stride=2)
    with pytest.raises(ValueError, match="widths"):
        TrainedDetectorConfig(arch="centernet", widths=(8, 8))


def test_a_few_steps_learn_the_synthetic_squares_and_onnx_matches(synthetic_dataset, tmp_path):
    from sanet.detection.export import OnnxDetector, compare_outputs, export_onnx

    cfg = TrainedDetectorConfig(arch="centernet", widths=(8, 16, 16, 32, 32), head_channels=16)
    train = DetectorTrainConfig(epochs=30, batch_size=4, max_images=8, lr=5e-3, seed=0)
    det, metrics = train_detector(
        synthetic_dataset, cfg, train, tmp_path / "cn", log=lambda *_: None
    )
    assert metrics["heatmap"] < 1.5 and metrics["ap50"] > 0.3  # learnt something, held out
    path = export_onnx(det, tmp_path / "cn")
    ort = OnnxDetector(path, det.config, threads=1)
    ep = RecordingSet(synthetic_dataset).episodes()[1]
    x = frame_tensor(ep.rgb(5), ep.depth_mm(5), det.config)
    with torch.no_grad():
        out = det.model([x])[0]
    onnx_out = tuple(ort.session.run(None, {"image": x.numpy()[None]}))
    compared, unmatched = compare_outputs(
        (out["boxes"].numpy(), out["scores"].numpy()), onnx_out, det.config.max_detections, 0.1
    )
    assert compared > 0 and unmatched == 0
