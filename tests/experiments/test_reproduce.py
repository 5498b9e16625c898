import json

import pytest

from sanet.experiments.reproduce import ReproduceConfig, Reproduction

TINY = ReproduceConfig(
    patrol_episodes=4,
    frames=24,
    width=96,
    height=72,
    robust_episodes=1,
    appearance_episodes=1,
    manipulation_episodes=0,
    folds=2,
    epochs=1,
    plus_epochs=1,
    budget_min=None,
    ablation_folds=1,
    two_stream_epochs=1,
    ablations=("no_temporal",),
    plus_ablations=("no_motion",),
    penetration_runs=1,
    penetration_sets=1,
)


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
        "leave one vantage",
        "Two-stream CNN (paper)",
        "87.53",
        "frame split",
        "sanet+, episode split",
        "decoded (posterior)",
        "decoded (viterbi)",
        "Frame split vs episode split",
        "where its validation",
        "sanet+ at most 1 epochs, no validation share, the last epoch kept, loss weights `none`",
    ):
        assert title in report, title
    results = json.loads((out / "results.json").read_text())
    steps = results["steps"]
    rob = steps["robustness"]
    assert set(rob["sanet"]) == {
        "patrol_boxes",
        "patrol_human",
        "patrol_dim",
        "patrol_occlusion",
        "patrol_new_hallway",
    }
    assert set(rob["sanet_plus_decoded"]) == set(rob["sanet"])
    assert steps["cv_patrol_paper_episode"]["num_episodes"] == 4
    assert steps["cv_patrol_paper_frame"]["split"] == "frame"
    # the ablations ran on fold 0 only, and are compared with the full model on that fold
    assert set(steps["cv_patrol_paper_episode_no_temporal"]["per_fold"]) == {"0"}
    assert set(steps["cv_patrol_plus_episode_no_motion"]["per_fold"]) == {"0"}
    assert set(steps["cv_patrol_paper_episode"]["per_fold"]) == {"0", "1"}
    assert steps["cv_patrol_plus_vantage"]["split"] == "vantage"
    assert steps["cv_patrol_plus_episode"]["summary_decoded"]["posterior"]
    for png in ("typical.png", "robustness.png"):
        assert (out / png).stat().st_size > 1000 and f"]({png})" in report
    assert (out / "cv" / "patrol_plus_episode" / "curves.png").exists()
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
    with pytest.raises(ValueError, match="unknown plus_ablations"):
        ReproduceConfig(plus_ablations=("no_wheels",))


def test_each_network_trains_with_its_own_recipe(tmp_path):
    # the paper's network as the committed reproduction trained it; sanet+ as the recogniser
    # users train (sanet cv --arch sanet+ at the main job's epochs), so its rows are theirs
    rep = Reproduction(tmp_path / "rep", ReproduceConfig())
    paper, plus = rep.run_config("paper").train, rep.run_config("sanet+").train
    assert (paper.epochs, paper.val_fraction, paper.class_weights) == (40, 0.15, "inverse")
    assert (plus.epochs, plus.val_fraction, plus.class_weights) == (14, 0.0, "none")
    assert paper.budget_min == plus.budget_min == 3.5
    ablated = rep.run_config("sanet+", plus={"motion": False}).train
    assert (ablated.epochs, ablated.val_fraction) == (14, 0.0)
