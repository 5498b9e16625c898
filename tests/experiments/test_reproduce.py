import json

import pytest

from sanet.experiments.reproduce import ReproduceConfig, Reproduction

TINY = ReproduceConfig(patrol_episodes=3, frames=24, width=96, height=72, robust_episodes=1, manipulation_episodes=0,
                       folds=3, epochs=1, ablation_folds=1, two_stream_epochs=1, ablations=("no_temporal",))  # fmt: skip


@pytest.mark.slow
def test_reproduce_end_to_end_and_resume(tmp_path):
    out = tmp_path / "rep"
    report = Reproduction(out, TINY).run_all(jobs=2).read_text()  # two steps at a time
    for title in (
        "Table 2",
        "Table 3",
        "Table 4",
        "Table 5",
        "orderings",
        "Two-stream CNN (paper)",
        "87.53",
    ):
        assert title in report
    results = json.loads((out / "results.json").read_text())
    assert set(results["robustness"]["sanet"]) == {"boxes", "human", "dim", "occlusion"}
    assert results["sanet_patrol"]["num_episodes"] == 3
    # the ablation ran on fold 0 only, and is compared with SA-Net on that fold
    assert set(results["ablations"]["no_temporal"]["per_fold"]) == {"0"}
    assert set(results["sanet_patrol"]["per_fold"]) == {"0", "1", "2"}
    assert "SA-Net full (ours, folds 0)" in report
    for png in ("typical.png", "ablations.png", "robustness.png", "cv/patrol_full/confusion.png"):
        assert (out / png).stat().st_size > 1000 and f"]({png})" in report
    # a second run finds every step done and recomputes nothing
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "steps").iterdir()}
    Reproduction(out, TINY).run_all()
    assert {p.name: p.stat().st_mtime_ns for p in (out / "steps").iterdir()} == stamps
    # another configuration in the same folder is refused, and the folder is left as it was
    with pytest.raises(ValueError, match="another configuration"):
        Reproduction(out, ReproduceConfig.quick())


def test_config_validation():
    with pytest.raises(ValueError, match="must be >= folds"):
        ReproduceConfig(patrol_episodes=2, folds=3)
    with pytest.raises(ValueError, match="ablation_folds"):
        ReproduceConfig(folds=3, ablation_folds=4)
    with pytest.raises(ValueError, match="unknown ablations"):
        ReproduceConfig(ablations=("no_wheels",))
