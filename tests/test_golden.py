"""Golden files: today's code reads what an earlier version wrote, and computes the same.

The artifacts in ``tests/artifacts/`` and their recipe are described in ``tests/golden.py``.
A failure here means a file format, a checkpoint's network, the data fingerprint or the
sample cache key changed. If the change is deliberate, bump the format version it concerns
where old files can no longer be read, run ``scripts/make_test_artifacts.py`` and commit the
new artifacts with the change; otherwise it is a bug (old checkpoints or caches would break).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from golden import (
    BOX_SOURCE,
    DATASET_DIR,
    DETECTOR_CONFIG,
    DETECTOR_DIR,
    EPISODE,
    EXPECTED,
    FINGERPRINT,
    GENERATED,
    SAMPLE_CONFIG,
    SANET_CONFIG,
    SANET_DIR,
    dataset_rows,
    detector_head_outputs,
    fixed_tensor,
    sanet_logits,
    write_artifacts,
)
from sanet.data.dataset import cache_key
from sanet.data.fingerprint import data_fingerprint
from sanet.data.format import DATASET_FORMAT_VERSION, RecordingSet, labels_to_csv, read_labels
from sanet.detection import models
from sanet.detection.models import load_detector
from sanet.model import io
from sanet.model.io import load_checkpoint, save_checkpoint
from sanet.tasks import PATROL

TOL = 1e-4


@pytest.fixture(scope="module")
def expected() -> dict:
    return json.loads(EXPECTED.read_text())


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_format_versions_are_the_golden_ones(expected):
    assert expected["dataset_format_version"] == DATASET_FORMAT_VERSION
    assert json.loads((DATASET_DIR / "meta.json").read_text())["format_version"] == (
        DATASET_FORMAT_VERSION
    )
    assert expected["checkpoint_format_version"] == io.FORMAT_VERSION
    assert json.loads((SANET_DIR / "config.json").read_text())["format_version"] == (
        io.FORMAT_VERSION
    )
    assert expected["detector_format_version"] == models.FORMAT_VERSION
    assert json.loads((DETECTOR_DIR / "config.json").read_text())["format_version"] == (
        models.FORMAT_VERSION
    )


def test_labels_csv_reads_as_it_was_written(expected):
    path = DATASET_DIR / EPISODE / "labels.csv"
    labels = read_labels(path)
    assert sorted(labels) == sorted(expected["labels"])  # expected.json sorts its keys
    for col, values in expected["labels"].items():
        assert labels[col].tolist() == values, col
    ep = RecordingSet(DATASET_DIR).episodes()[0]
    assert (ep.num_frames, ep.num_experts) == (4, 2)
    assert ep.camera.to_dict() == json.loads(json.dumps(dataset_rows()[1].to_dict()))
    # and the writer still writes these bytes
    assert labels_to_csv(dataset_rows()[0]) == path.read_text()


def test_cache_keys_and_fingerprint_are_the_golden_ones(expected):
    assert cache_key(SAMPLE_CONFIG, BOX_SOURCE, FINGERPRINT) == expected["cache_key"]
    fingerprint = data_fingerprint(DATASET_DIR)
    assert fingerprint == expected["data_fingerprint"]
    assert cache_key(SAMPLE_CONFIG, BOX_SOURCE, fingerprint) == expected["dataset_cache_key"]


def test_sanet_checkpoint_loads_and_gives_the_golden_logits(expected, tmp_path):
    model, task, config, extra = load_checkpoint(SANET_DIR)
    assert (task, config, extra["seed"]) == (PATROL, SANET_CONFIG, 0)
    assert config.arch == "paper" and model.input_names == ("frame", "crops")
    logits = sanet_logits(model)
    assert sorted(logits) == sorted(expected["sanet_logits"]) == sorted(model.heads)
    for head, want in expected["sanet_logits"].items():
        np.testing.assert_allclose(logits[head], want, rtol=0, atol=TOL, err_msg=head)
    # saving the loaded model writes the same bytes: the writer's format is unchanged
    save_checkpoint(tmp_path / "again", model, extra=extra)
    assert _files(tmp_path / "again") == _files(SANET_DIR)


def test_detector_checkpoint_loads_and_gives_the_golden_outputs(expected, tmp_path):
    det = load_detector(DETECTOR_DIR)
    assert det.config == DETECTOR_CONFIG and det.extra["seed"] == 0
    out = detector_head_outputs(det.model, det.config)
    assert sorted(out) == sorted(expected["detector_head"])
    for key, want in expected["detector_head"].items():
        np.testing.assert_allclose(out[key], want, rtol=0, atol=TOL, err_msg=key)
    h, w = DETECTOR_CONFIG.image_size
    rgb = (fixed_tensor((h, w, 3)).numpy() * 255).astype(np.uint8)
    assert isinstance(det.detect(rgb, np.full((h, w), 2000, np.uint16)), list)
    det.save(tmp_path / "again")
    assert _files(tmp_path / "again") == _files(DETECTOR_DIR)


def test_the_script_writes_the_committed_artifacts(tmp_path, one_torch_thread):
    """scripts/make_test_artifacts.py is deterministic and the committed files are its output."""
    write_artifacts(tmp_path / "a")
    committed = DATASET_DIR.parent
    for name in GENERATED:
        if name == "expected.json":  # floats: equal within the tolerance on another CPU
            got = json.loads((tmp_path / "a" / name).read_text())
            want = json.loads((committed / name).read_text())
            for k in ("sanet_logits", "detector_head"):
                for h in want[k]:
                    np.testing.assert_allclose(got[k][h], want[k][h], rtol=0, atol=TOL)
                got.pop(k), want.pop(k)
            assert got == want
        else:
            assert _files(tmp_path / "a" / name) == _files(committed / name), name
