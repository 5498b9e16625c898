import numpy as np
import pytest
import torch

from sanet.data import dataset
from sanet.data.dataset import Augment, SampleCache, SANetDataset, build_cache
from sanet.data.samples import SampleConfig
from sanet.detection.crop import CropConfig
from sanet.tasks import PATROL

CFG = SampleConfig(frame_size=(48, 64), crop=CropConfig(out_size=(30, 45)))


def test_cache_samples_shapes_and_labels(synthetic_dataset):
    path = build_cache(synthetic_dataset, CFG, progress=False)
    cache = SampleCache(path)
    # every frame from t = 2 of both experts (all visible, on the grid) is a sample
    assert len(cache) == 6 * 12 * 2
    assert cache.heads == list(PATROL.heads)
    ds = SANetDataset(cache)
    s = ds[0]
    frame, crops = s["inputs"]["frame"], s["inputs"]["crops"]
    assert frame.shape == (4, 48, 64) and crops.shape == (3, 4, 30, 45)
    assert frame.dtype == torch.float32 and float(frame.min()) >= 0 and float(frame.max()) <= 1
    assert set(s["targets"]) == {*PATROL.heads, "position", "yaw", "moving", "prev_action"}
    # the yaw of every crop's frame: the sample's own at t, its predecessors' before it
    assert cache.yaws.shape == (len(cache), 3) and np.isfinite(cache.yaws).all()
    assert np.allclose(cache.yaws[:, -1], cache.positions[:, 3])
    key = {tuple(m): i for i, m in enumerate(cache.meta)}  # (episode, frame, expert)
    i, j = next((i, key[(ep, t - 1, e)]) for i, (ep, t, e) in enumerate(cache.meta) if t >= 3)
    assert cache.yaws[i, 1] == cache.positions[j, 3]
    # a second build finds the same cache instead of rebuilding
    assert build_cache(synthetic_dataset, CFG, progress=False) == path


def test_previous_action_targets_are_the_tracks_label_at_t_minus_1(synthetic_dataset):
    cache = SampleCache(build_cache(synthetic_dataset, CFG, progress=False))
    t, action = cache.meta[:, 1], cache.targets("action")
    assert (cache.prev_action[t == 2] == -1).all() and (cache.previous[t == 2] == -1).all()
    key = {tuple(m): i for i, m in enumerate(cache.meta.tolist())}
    for i, (ep, f, e) in enumerate(cache.meta.tolist()):
        if f > 2:
            j = key[(ep, f - 1, e)]
            assert cache.previous[i] == j and cache.prev_action[i] == action[j]
    assert (cache.prev_action[t > 2] >= 0).all()
    targets = SANetDataset(cache).__getitems__(list(range(len(cache))))["targets"]
    assert torch.equal(targets["prev_action"], torch.from_numpy(cache.prev_action))


def test_moving_targets_follow_the_track_speed_and_are_unknown_without_a_predecessor(
    synthetic_dataset,
):
    cache = SampleCache(build_cache(synthetic_dataset, CFG, progress=False))
    assert (cache.moving == -1).all()  # the synthetic set records no frame rate
    cache = SampleCache(cache.path)
    cache.fps = dict.fromkeys(cache.episode_names, 10.0)  # its frames are 0.1 s apart
    moving, t = cache.moving, cache.meta[:, 1]
    assert (moving[t == 2] == -1).all()  # a track's first sample: nothing at t-1 to compare
    later = t > 2
    key = {tuple(m): i for i, m in enumerate(cache.meta.tolist())}
    prev = np.array([key[(ep, f - 1, e)] for ep, f, e in cache.meta[later].tolist()])
    speed = np.abs(cache.positions[later, 0] - cache.positions[prev, 0]) * 10.0
    # the experts drive at 0 or 0.3 m/s, either side of the task's 0.05 m/s threshold
    assert set(np.round(speed.astype(np.float64), 3).tolist()) == {0.0, 0.3}
    assert np.array_equal(moving[later], (speed >= PATROL.linear_threshold).astype(np.int64))
    assert set(moving[later]) == {0, 1}
    targets = SANetDataset(cache).__getitems__(list(range(len(cache))))["targets"]
    assert torch.equal(targets["moving"], torch.from_numpy(moving))


def test_other_expert_is_masked_with_background(synthetic_dataset):
    cache = SampleCache(build_cache(synthetic_dataset, CFG, progress=False))
    i = int(np.flatnonzero(cache.meta[:, 2] == 0)[0])
    rgb = cache.compact(i)["frame_rgb"]
    # expert 1 is drawn in rows 27..37 with blue 200; after masking that band is background (60)
    assert np.all(rgb[30:35, :, 2] < 100)
    j = int(np.flatnonzero(cache.meta[:, 2] == 1)[0])
    assert np.any(cache.compact(j)["frame_rgb"][30:35, :, 2] > 150)


def test_augment_is_reproducible_and_changes_inputs(synthetic_dataset):
    cache = SampleCache(build_cache(synthetic_dataset, CFG, progress=False))
    a = SANetDataset(cache, augment=Augment(), seed=1)
    b = SANetDataset(cache, augment=Augment(), seed=1)
    plain = SANetDataset(cache)
    assert torch.equal(a[3]["inputs"]["crops"], b[3]["inputs"]["crops"])
    assert not torch.equal(a[3]["inputs"]["crops"], plain[3]["inputs"]["crops"])
    a.epoch = 1
    assert not torch.equal(a[3]["inputs"]["crops"], b[3]["inputs"]["crops"])


def test_batches_equal_items_and_memory_equals_memmap(synthetic_dataset):
    cache = SampleCache(build_cache(synthetic_dataset, CFG, progress=False))
    ds = SANetDataset(cache, indices=np.arange(5, 25))
    batch = ds.__getitems__([0, 3, 7])
    for j, k in enumerate([0, 3, 7]):
        item = ds[k]
        for name in ("frame", "crops"):
            assert torch.equal(batch["inputs"][name][j], item["inputs"][name])
        assert all(int(batch["targets"][h][j]) == int(item["targets"][h]) for h in cache.heads)
        assert int(batch["index"][j]) == 5 + k
    mem = SANetDataset(SampleCache(cache.path).to_memory(), indices=np.arange(5, 25))
    assert torch.equal(mem.__getitems__([0, 3, 7])["inputs"]["crops"], batch["inputs"]["crops"])


def test_augment_batch_is_per_sample_and_keeps_ranges():
    g = torch.Generator().manual_seed(0)
    frame = torch.full((4, 4, 8, 8), 0.5)
    crops = torch.rand(4, 3, 4, 6, 6)
    f2, c2 = Augment(crop_shift=2)(frame, crops, g)
    assert f2.shape == frame.shape and c2.shape == crops.shape
    assert float(f2[:, :3].min()) >= 0 and float(f2[:, :3].max()) <= 1
    # brightness/contrast are drawn per sample: samples of one batch differ
    assert not torch.allclose(f2[0, :3], f2[1, :3])


def test_concurrent_cache_builds_do_not_clobber_each_other(synthetic_dataset, monkeypatch):
    import dataclasses
    import os
    import shutil

    import sanet.data.dataset as dataset
    from sanet.data.fingerprint import data_fingerprint

    cfg = dataclasses.replace(CFG, min_visible=0.3)  # a cache no other test has built
    key = dataset.cache_key(cfg, "gt", data_fingerprint(synthetic_dataset))
    # another live process's half-built cache (our parent process stands in for it)
    other = synthetic_dataset / "cache" / f"{key}.partial-{os.getppid()}"
    other.mkdir(parents=True)
    (other / "frame_rgb.npy").write_bytes(b"half")
    real_replace = os.replace

    def racing_replace(src, dst):
        if not os.path.isdir(src):
            return real_replace(src, dst)
        # the other process finishes the same cache just before our rename ...
        twin = f"{src}-twin"
        shutil.copytree(src, twin)
        real_replace(twin, dst)
        return real_replace(src, dst)  # ... so ours fails: dst exists and is not empty

    monkeypatch.setattr(dataset.os, "replace", racing_replace)
    path = build_cache(synthetic_dataset, cfg, progress=False)
    monkeypatch.undo()
    assert (path / "index.json").exists() and len(SampleCache(path)) > 0
    assert (other / "frame_rgb.npy").read_bytes() == b"half"  # left alone
    assert not any(p.name.endswith(f"partial-{os.getpid()}") for p in path.parent.iterdir())
    shutil.rmtree(other)


def test_calibrated_cache_keys_follow_the_geometry_the_samples_are_cut_with():
    import dataclasses

    from sanet.data.dataset import cache_key
    from sanet.data.geometry import GeometryConfig
    from sanet.tasks import MANIPULATION

    cal = dataclasses.replace(CFG, calibrated=True)
    # the task's geometry defaults are part of the key (cfg.geometry None resolves to them)
    assert cache_key(cal, "gt", "f", PATROL) != cache_key(cal, "gt", "f", MANIPULATION)
    assert cache_key(cal, "gt", "f", PATROL) != cache_key(cal, "gt", "f")
    other = dataclasses.replace(cal, geometry=GeometryConfig(surface_offset=0.2))
    assert cache_key(other, "gt", "f", PATROL) != cache_key(cal, "gt", "f", PATROL)
    # uncalibrated samples have no geometry: the task does not change their key
    assert cache_key(CFG, "gt", "f", PATROL) == cache_key(CFG, "gt", "f", MANIPULATION)


def test_sanet_plus_samples_mask_by_depth_and_the_papers_keep_their_masking_and_keys(
    monkeypatch,
):
    import dataclasses

    from sanet.data.dataset import cache_key
    from sanet.training.config import RunConfig

    plus, paper = RunConfig.make(arch="sanet+"), RunConfig.make(arch="paper")
    assert plus.sample.mask_by_depth and not paper.sample.mask_by_depth
    by_depth = dataclasses.replace(CFG, mask_by_depth=True)
    assert cache_key(by_depth, "gt", "f") != cache_key(CFG, "gt", "f")
    # a change of the depth rule builds new caches, and leaves the paper's keys alone
    keys = cache_key(by_depth, "gt", "f"), cache_key(CFG, "gt", "f")
    monkeypatch.setattr(dataset, "DEPTH_MASK_VERSION", dataset.DEPTH_MASK_VERSION + 1)
    assert cache_key(by_depth, "gt", "f") != keys[0] and cache_key(CFG, "gt", "f") == keys[1]
    # a sample config written before the switch reads back with the paper's masking
    old = CFG.to_dict()
    del old["mask_by_depth"]
    assert SampleConfig.from_dict(old) == CFG
    assert RunConfig.from_dict(plus.to_dict()).sample.mask_by_depth


def test_calibrated_samples_take_the_cameras_depth_step_and_earlier_ones_keep_theirs():
    import dataclasses

    from sanet.data.dataset import cache_key
    from sanet.data.geometry import DEPTH_RESOLUTION
    from sanet.training.config import RunConfig

    cal = dataclasses.replace(CFG, calibrated=True)
    assert cal.depth_resolution == DEPTH_RESOLUTION > 0
    assert SampleConfig.from_dict(cal.to_dict()) == cal
    # a calibrated config written before the field existed keeps the fixed threshold (and
    # the cache key hashes no field that is 0, as then)
    old = cal.to_dict()
    del old["depth_resolution"]
    legacy = SampleConfig.from_dict(old)
    assert legacy.depth_resolution == 0.0
    assert cache_key(legacy, "gt", "f", PATROL) != cache_key(cal, "gt", "f", PATROL)

    # uncalibrated samples are cut without it: their keys and read-back configs are unchanged
    paper = RunConfig.make(arch="paper").to_dict()
    del paper["sample"]["depth_resolution"]
    assert RunConfig.from_dict(paper).sample == RunConfig.make(arch="paper").sample
    no_step = dataclasses.replace(CFG, depth_resolution=0.0)
    assert cache_key(no_step, "gt", "f") == cache_key(CFG, "gt", "f")
    with pytest.raises(ValueError, match="depth_resolution"):
        SampleConfig(depth_resolution=-0.001)
