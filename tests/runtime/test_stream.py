"""The streaming runtime: ONNX vs eager, batched experts, the decoder hook, bad frames."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sanet.data.format import Episode
from sanet.runtime import Decoded, FrameError, RuntimeConfig, StreamRuntime
from sanet.tasks import PATROL


def run_episode(rt: StreamRuntime, ep: Episode, frames=None):
    rt.start(ep.name, ep.camera, ep.background())
    return [rt.process(ep.rgb(t), ep.depth_mm(t), float(t)) for t in frames or range(ep.num_frames)]


def test_onnx_matches_eager_frame_by_frame(tiny_model, episode):
    ep = Episode(episode)
    onnx = run_episode(StreamRuntime(RuntimeConfig(str(tiny_model))), ep)
    eager = run_episode(StreamRuntime(RuntimeConfig(str(tiny_model), backend="eager")), ep)
    assert [r.found for r in onnx] == [False, False] + [True] * (ep.num_frames - 2)
    assert [r.reason for r in onnx[:2]] == ["history", "history"]
    for a, b in zip(onnx, eager, strict=True):
        assert [e.track_id for e in a.experts] == [e.track_id for e in b.experts]
        for ea, eb in zip(a.experts, b.experts, strict=True):
            assert ea.box == eb.box and ea.labels == eb.labels
            for h in ea.probs:
                np.testing.assert_allclose(ea.probs[h], eb.probs[h], atol=1e-5)
                assert abs(ea.probs[h].sum() - 1) < 1e-5
    # both experts of the synthetic episode are found and masked apart
    assert {len(r.experts) for r in onnx[2:]} == {2}


def test_experts_of_a_frame_are_one_batched_call(tiny_model, episode):
    rt = StreamRuntime(RuntimeConfig(str(tiny_model)))
    calls = []
    engine = rt.engine

    def spy(inputs):
        calls.append({k: v.shape for k, v in inputs.items()})
        return engine(inputs)

    spy_type = {"heads": engine.heads, "regressions": engine.regressions}
    rt.engine = type("Spy", (), {**spy_type, "__call__": lambda self, x: spy(x)})()
    results = run_episode(rt, Episode(episode), range(5))
    assert len(calls) == 3 and all(c["frame"][0] == 2 and c["crops"][0] == 2 for c in calls)
    assert sum(len(r.experts) for r in results) == 6


class CountingDecoder:
    """A stand-in sequence decoder: labels the track's frame with its running argmax count."""

    closed: list = []

    def __init__(self, track_id):
        self.track_id, self.n = track_id, 0

    def update(self, frame, stamp, probs):
        assert set(probs) >= {"X", "theta", "action"} and probs["action"].ndim == 1
        self.n, self.last = self.n + 1, frame
        return [Decoded(frame - 1, {"action": int(probs["action"].argmax()), "n": self.n})]

    def close(self):
        CountingDecoder.closed.append(self.track_id)
        return [Decoded(self.last, {"n": self.n})]  # the frame it held back


def test_decoder_hook_gets_each_tracks_probabilities(tiny_model, episode):
    from sanet.runtime.schema import jsonl_records

    rt = StreamRuntime(RuntimeConfig(str(tiny_model)), decoder=CountingDecoder)
    results = run_episode(rt, Episode(episode), range(6))
    last = results[-1].experts
    assert [e.decoded.labels["n"] for e in last] == [4, 4] and last[0].decoded.frame == 4
    rec = jsonl_records(rt.task, results[-1])[0]
    assert rec["decoded"] == {"frame": 4, "labels": last[0].decoded.labels}
    end = rt.finish()  # the stream's end closes every track's decoder: its held frames out
    assert sorted(CountingDecoder.closed) == [0, 1] and end.reason == "end_of_stream"
    assert sorted((x.track_id, x.decoded.frame) for x in end.released) == [(0, 5), (1, 5)]
    (line,) = jsonl_records(rt.task, end)
    assert line["frame"] == 5 and not line["found"] and len(line["released"]) == 2
    plain = StreamRuntime(RuntimeConfig(str(tiny_model)))
    assert run_episode(plain, Episode(episode), range(3))[-1].experts[0].decoded is None


def test_every_frame_of_every_track_is_decoded_once_with_the_trained_decoder(
    tiny_model, episode, tmp_path
):
    """The online decoder's held frames come out when a track ends and when the stream
    does: each tracked frame has one decoded label, as offline decoding of the same
    probabilities at the same lag gives it."""
    import shutil

    from sanet.decoding import DECODER_NAME, TransitionModel, decode_samples, label_sequences

    model = tmp_path / "model"
    shutil.copytree(tiny_model, model)
    ep = Episode(episode)
    labels = {h: ep.labels[h] for h in ("X", "Y", "theta", "action")}
    seqs = label_sequences(labels, np.c_[ep.labels["expert"]], ep.labels["frame"])
    fitted = TransitionModel.fit(PATROL, seqs, 10.0)
    (model / DECODER_NAME).write_text(json.dumps(fitted.to_dict()))
    rt = StreamRuntime(RuntimeConfig(str(model), lag=2))
    results = run_episode(rt, ep)
    results.append(rt.finish())
    got: dict[tuple[int, int], dict] = {}
    probs: dict[int, list] = {}
    for r in results:
        settled = [(e.track_id, e.decoded) for e in r.experts if e.decoded is not None]
        for tid, d in settled + [(x.track_id, x.decoded) for x in r.released]:
            assert (tid, d.frame) not in got, "a frame decoded twice"
            got[tid, d.frame] = d.labels
        for e in r.experts:
            probs.setdefault(e.track_id, []).append((r.frame, e.probs))
    assert set(got) == {(t, f) for t, fs in probs.items() for f, _ in fs}
    for tid, rows in probs.items():  # the same labels as the offline fixed-lag decoding
        frames = np.array([f for f, _ in rows])
        p = {h: np.stack([q[h] for _, q in rows]) for h in rows[0][1]}
        want = decode_samples(fitted, p, np.zeros(len(frames)), frames, "online", 2)
        for i, f in enumerate(frames):
            assert got[tid, f]["action"] == rt.task.actions[want["action"][i]]
            assert got[tid, f]["X"] == want["X"][i]


def test_bad_frames_are_refused_and_the_stream_goes_on(tiny_model, episode):
    ep = Episode(episode)
    rt = StreamRuntime(RuntimeConfig(str(tiny_model)))
    rt.start(ep.name, ep.camera, ep.background())
    good = [(ep.rgb(t), ep.depth_mm(t)) for t in range(4)]
    rt.process(*good[0], 0.0)
    rgb, depth = good[1]
    nan = np.full(depth.shape, np.nan, np.float32)
    bad = {
        "colour image must be .H, W, 3. uint8": (rgb.astype(np.float32), depth),
        "depth is 32x24, colour 64x48": (rgb, depth[::2, ::2]),
        "frame is 32x24, this stream's frames are 64x48": (rgb[::2, ::2], depth[::2, ::2]),
        "no valid reading": (rgb, nan),
        "uint16 mm or float metres": (rgb, depth.astype(np.int32)),
    }
    for message, frame in bad.items():
        with pytest.raises(FrameError, match=message):
            rt.process(*frame, 0.5)
    # float metres with NaN holes are a valid depth (REP 118): NaN = no reading
    metres = depth.astype(np.float32) / 1000
    metres[:5] = np.nan
    rt.process(rgb, metres, 1.0)
    assert rt.process(*good[2], 2.0).found  # the refused frames left no trace


def test_max_experts_keeps_the_best_detections_and_gaps_restart_tracks(tiny_model, episode):
    ep = Episode(episode)
    rt = StreamRuntime(RuntimeConfig(str(tiny_model), max_experts=1, max_gap_s=1.0), log=print)
    rt.start(ep.name, ep.camera, ep.background())
    r = [rt.process(ep.rgb(t), ep.depth_mm(t), float(t) * 0.1) for t in range(4)]
    assert [len(x.experts) for x in r] == [0, 0, 1, 1]
    after_gap = rt.process(ep.rgb(4), ep.depth_mm(4), 5.0)  # 4.7 s later: history restarts
    assert not after_gap.found and after_gap.reason == "history"


def test_camera_and_detector_must_agree(tiny_model, episode, tmp_path):
    from dataclasses import replace

    from sanet.detection.models import TrainedDetectorConfig, build_model, save_detector

    ep = Episode(episode)
    det_cfg = TrainedDetectorConfig(image_size=(96, 128), width_mult=0.25)
    det = save_detector(tmp_path / "det", build_model(det_cfg), det_cfg)
    rt = StreamRuntime(RuntimeConfig(str(tiny_model), str(det), backend="eager"))
    with pytest.raises(ValueError, match="frames are 64x48 but detector .* trained on 128x96"):
        rt.start(ep.name, ep.camera)
    rt.start(ep.name, replace(ep.camera, width=128, height=96))
    with pytest.raises(FrameError, match="frame is 64x48, this stream's frames are 128x96"):
        rt.process(ep.rgb(0), ep.depth_mm(0), 0.0)
    with pytest.raises(ValueError, match="is a detector checkpoint, not a SA-Net model"):
        StreamRuntime(RuntimeConfig(str(det)))
    with pytest.raises(ValueError, match="not a detector checkpoint"):
        StreamRuntime(RuntimeConfig(str(tiny_model), str(tiny_model)))


def test_the_runtime_refuses_detectors_that_need_labels(tiny_model):
    for spec in ("gt", "mog2+" + str(tiny_model)):
        with pytest.raises(ValueError, match="the runtime runs 'mog2' or a trained detector"):
            StreamRuntime(RuntimeConfig(str(tiny_model), detector=spec))
