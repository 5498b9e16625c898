"""The data fingerprint changes with the content that makes samples, and with nothing else."""

import shutil

from sanet.data.fingerprint import data_fingerprint


def test_fingerprint_follows_content_not_place(synthetic_dataset, tmp_path):
    ds = shutil.copytree(synthetic_dataset, tmp_path / "a", ignore=shutil.ignore_patterns("cache"))
    fp = data_fingerprint(ds)
    assert fp == data_fingerprint(synthetic_dataset)  # a copy elsewhere: the same
    (ds / "cache").mkdir(exist_ok=True)
    (ds / "contact_sheet.png").write_bytes(b"x")  # outputs beside the data: the same
    assert data_fingerprint(ds) == fp
    labels = ds / "episodes" / "ep_00001" / "labels.csv"
    labels.write_text(labels.read_text().replace("1.000000\n", "0.500000\n", 1))
    relabelled = data_fingerprint(ds)
    assert relabelled != fp
    (ds / "episodes" / "ep_00001" / "rgb" / "000013.png").unlink()
    assert data_fingerprint(ds) != relabelled  # a frame fewer
    shutil.rmtree(ds / "episodes" / "ep_00002")
    removed = data_fingerprint(ds)
    assert len({fp, relabelled, removed}) == 3
    (ds / "episodes" / "ep_00009.partial" / "rgb").mkdir(parents=True)  # being generated
    assert data_fingerprint(ds) == removed
