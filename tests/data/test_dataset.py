import numpy as np
import torch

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
    assert s["frame"].shape == (4, 48, 64) and s["crops"].shape == (3, 4, 30, 45)
    assert (
        s["frame"].dtype == torch.float32
        and float(s["frame"].min()) >= 0
        and float(s["frame"].max()) <= 1
    )
    assert set(s["targets"]) == set(PATROL.heads)
    # a second build finds the same cache instead of rebuilding
    assert build_cache(synthetic_dataset, CFG, progress=False) == path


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
    assert torch.equal(a[3]["crops"], b[3]["crops"])
    assert not torch.equal(a[3]["crops"], plain[3]["crops"])
    a.epoch = 1
    assert not torch.equal(a[3]["crops"], b[3]["crops"])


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
