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
