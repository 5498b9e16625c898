"""``sanet generate``: a thin subcommand with clear errors."""

import pytest

from sanet.cli.main import main

SMALL = ["--width", "64", "--height", "48", "--frames", "3", "--no-progress"]


@pytest.mark.slow
def test_generate_writes_a_data_set(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["generate", "patrol", "--out", str(out), "--episodes", "1", *SMALL]) == 0
    assert "wrote 1 episodes (3 frames" in capsys.readouterr().out
    assert (out / "episodes" / "ep_00000" / "episode.json").exists()
    # a second run into the same folder is refused and leaves it as it was
    files = sorted(p.relative_to(out) for p in out.rglob("*"))
    assert main(["generate", "patrol", "--out", str(out), "--episodes", "1", *SMALL]) == 2
    assert "--resume" in capsys.readouterr().err
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == files
    assert (
        main(["generate", "patrol", "--out", str(out), "--episodes", "1", "--resume", *SMALL]) == 0
    )
    assert "1 already complete" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--scenario", "fog"], "known scenarios: typical, boxes, human, dim, occlusion"),
        (["--shard", "3/2"], "shard"),
        (["--frames", "1"], "frames"),
        (["--width", "5000"], "image size"),
    ],
)
def test_bad_arguments_are_clear_errors(tmp_path, capsys, extra, message):
    out = tmp_path / "ds"
    assert main(["generate", "patrol", "--out", str(out), *SMALL, *extra]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_unknown_world_is_rejected_by_the_parser():
    assert main(["generate", "moon", "--out", "x"]) == 2
