"""Trajectories out: ground truth and ``sanet predict`` outputs into JSONL, LeRobot parquet and
imitation-layout NPZ, each read back with its own reader (json, pyarrow, numpy) and compared."""

from __future__ import annotations

import csv
import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from sanet.data.format import Episode, RecordingSet
from sanet.lfo.export import export_files
from sanet.lfo.trajectories import build_trajectories, frames_from_dataset, load_trajectories
from sanet.tasks import PATROL


@pytest.fixture(scope="module")
def gt(synthetic_dataset):
    return load_trajectories(synthetic_dataset)


def _expected(root):
    """(episode, expert) -> (frames, times, states, action labels) straight from labels.csv."""
    out = {}
    for ep in RecordingSet(root).episodes():
        for k in range(ep.num_experts):
            r = ep.rows(k)
            states = np.stack([r[h] for h in PATROL.state_heads], 1)
            out[(ep.name, k)] = (r["frame"], r["time"], states, r["action"])
    return out


def test_ground_truth_trajectories_follow_the_labels(synthetic_dataset, gt):
    task, trajs, source = gt
    assert task.name == "patrol" and source == "ground_truth"
    want = _expected(synthetic_dataset)
    assert len(trajs) == len(want) == 12
    for tr in trajs:
        frames, times, states, acts = want[(tr.episode, tr.expert)]
        np.testing.assert_array_equal(tr.frames, frames)
        np.testing.assert_allclose(tr.times, times)
        np.testing.assert_array_equal(tr.states, states)
        # the action taken in state t is the motion to t + 1, labelled on frame t + 1
        np.testing.assert_array_equal(tr.actions, acts[1:])
        assert tr.terminal and len(tr) == len(frames) - 1


def test_ground_truth_carries_the_labelled_pose_and_velocity(synthetic_dataset, gt):
    from sanet.labeling import velocity_labels

    task, trajs, _ = gt
    for tr in trajs[:3]:
        r = Episode(synthetic_dataset / "episodes" / tr.episode).rows(tr.expert)
        np.testing.assert_allclose(tr.poses, np.stack([r["x"], r["y"], r["yaw"]], 1))
        pose4 = np.stack([r["x"], r["y"], r["z"], r["yaw"]], 1)
        np.testing.assert_allclose(tr.velocities, velocity_labels(task, r["time"], pose4))
    # a robot driving straight at constant speed: v is its speed, omega 0
    t = np.arange(5) / 3.0
    poses = np.stack([0.3 * t, 0 * t, 0 * t, 0 * t], 1)
    np.testing.assert_allclose(velocity_labels(task, t, poses), [[0.3, 0.0]] * 5, atol=1e-12)


def test_gaps_and_off_grid_frames_cut_trajectories(synthetic_dataset):
    _, frames = frames_from_dataset(synthetic_dataset)
    mine = [f for f in frames if f.episode == "ep_00000" and f.expert == 0 and f.frame != 5]
    for f in mine:
        if f.frame == 9:
            f.labels["X"] = -1  # off the grid
    trajs = build_trajectories(PATROL, mine)
    assert [tr.frames.tolist() for tr in trajs] == [[0, 1, 2, 3, 4], [6, 7, 8], [10, 11, 12, 13]]
    assert [tr.terminal for tr in trajs] == [False, False, True]


def test_jsonl_round_trip(gt, tmp_path):
    task, trajs, source = gt
    text = export_files(trajs, task, "jsonl", source)[""].decode()
    lines = [json.loads(x) for x in text.splitlines()]
    assert len(lines) == len(trajs)
    for obj, tr in zip(lines, trajs, strict=True):
        assert obj["schema"] == "sanet.trajectory/1" and obj["task"] == "patrol"
        assert obj["state_heads"] == ["X", "Y", "theta"] and obj["actions"] == list(PATROL.actions)
        assert (obj["episode"], obj["expert"], obj["terminal"]) == (
            tr.episode,
            tr.expert,
            tr.terminal,
        )
        steps = obj["steps"]
        assert [s["frame"] for s in steps] == tr.frames.tolist()
        assert [s["state"] for s in steps] == tr.states.tolist()
        assert [s["action"] for s in steps] == [*tr.actions.tolist(), None]
        np.testing.assert_allclose([s["time"] for s in steps], tr.times, atol=1e-6)
        assert obj["pose_names"] == ["x", "y", "yaw"] and obj["velocity_names"] == ["v", "omega"]
        np.testing.assert_allclose([s["pose"] for s in steps], tr.poses, atol=1e-6)


def test_lerobot_round_trip_with_pyarrow(gt, tmp_path):
    task, trajs, source = gt
    files = export_files(trajs, task, "lerobot", source)
    for rel, data in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(data)
    info = json.loads((tmp_path / "meta/info.json").read_text())
    table = pq.read_table(tmp_path / info["data_path"].format(chunk_index=0, file_index=0))
    cols = {
        "observation.state",
        "action",
        "timestamp",
        "episode_index",
        "frame_index",
        "index",
        "task_index",
        "next.done",
        "observation.pose",
        "observation.velocity",
        "action.velocity",
    }
    assert set(table.column_names) == cols == set(info["features"])
    state_type = table.schema.field("observation.state").type
    assert pa.types.is_fixed_size_list(state_type) and state_type.list_size == 3
    assert state_type.value_type == pa.float32()
    assert info["total_episodes"] == len(trajs) and info["total_frames"] == table.num_rows == sum(
        map(len, trajs)
    )
    assert info["fps"] == 10 and info["codebase_version"] == "v3.0"
    assert info["features"]["observation.state"]["names"] == ["X", "Y", "theta"]
    assert info["sanet"]["actions"] == list(PATROL.actions)
    d = table.to_pydict()
    episodes = pq.read_table(tmp_path / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    for e, tr in enumerate(trajs):
        ep = episodes[e]
        a, b = ep["dataset_from_index"], ep["dataset_to_index"]
        assert ep["episode_index"] == e and ep["length"] == b - a == len(tr)
        assert (ep["source_episode"], ep["expert"], ep["frames"]) == (
            tr.episode,
            tr.expert,
            tr.frames.tolist(),
        )
        assert d["episode_index"][a:b] == [e] * len(tr) and d["frame_index"][a:b] == list(
            range(len(tr))
        )
        np.testing.assert_array_equal(np.array(d["observation.state"][a:b]), tr.states[:-1])
        np.testing.assert_array_equal(np.array(d["action"][a:b]), tr.actions)
        np.testing.assert_allclose(d["timestamp"][a:b], tr.times[:-1] - tr.times[0], atol=1e-6)
        # the continuous pose and velocity of the step, the velocity of its action's motion
        np.testing.assert_allclose(d["observation.pose"][a:b], tr.poses[:-1], atol=1e-5)
        np.testing.assert_allclose(d["action.velocity"][a:b], tr.velocities[1:], atol=1e-5)
        assert d["next.done"][b - 1] == tr.terminal and not any(d["next.done"][a : b - 1])
    assert d["index"] == list(range(table.num_rows))
    # LeRobot reads shape-[1] features as scalars (a list column fails its cast) and each
    # item's task text as the index of meta/tasks.parquet at the row's task_index
    assert table.schema.field("action").type == pa.float32()
    assert table.schema.field("timestamp").type == pa.float32()
    pd = pytest.importorskip("pandas", reason="pandas reads the tasks as LeRobot does")
    tasks = pd.read_parquet(tmp_path / "meta/tasks.parquet")
    assert tasks.iloc[d["task_index"][0]].name == "observed patrol expert"
    assert tasks["task_index"].tolist() == [0] and tasks.index.name == "task"
    stats = json.loads((tmp_path / "meta/stats.json").read_text())
    assert stats["action"]["count"] == [table.num_rows]


def test_npz_round_trip_in_the_imitation_layout(gt, tmp_path):
    task, trajs, source = gt
    (tmp_path / "t.npz").write_bytes(export_files(trajs, task, "npz", source)[""])
    data = np.load(tmp_path / "t.npz")  # no pickle: every array is plain or a record array
    # imitation.data.serialize.load, old-npz branch: the same splits
    n = len(data["indices"])
    obs = np.split(data["obs"], data["indices"] + np.arange(n) + 1)
    acts = np.split(data["acts"], data["indices"])
    infos = np.split(data["infos"], data["indices"])
    assert len(obs) == len(acts) == len(infos) == len(data["terminal"]) == len(trajs)
    for tr, o, a, inf, term in zip(trajs, obs, acts, infos, data["terminal"], strict=True):
        assert len(o) == len(a) + 1  # imitation's Trajectory invariant
        np.testing.assert_array_equal(o, tr.states)
        np.testing.assert_array_equal(a, tr.actions)
        assert bool(term) == tr.terminal
        assert inf["frame"].tolist() == tr.frames[:-1].tolist()
        assert set(inf["episode"].tolist()) == {tr.episode}
        np.testing.assert_allclose(inf["time"], tr.times[:-1])
    times = np.split(data["times"], data["indices"] + np.arange(n) + 1)  # aligned with obs
    for tr, t in zip(trajs, times, strict=True):
        np.testing.assert_allclose(t, tr.times)
    poses = np.split(data["poses"], data["indices"] + np.arange(n) + 1)  # aligned with obs
    for tr, q in zip(trajs, poses, strict=True):
        np.testing.assert_allclose(q, tr.poses)
    assert data["pose_names"].tolist() == ["x", "y", "yaw"]
    assert data["velocities"].shape == (len(data["obs"]), 2)
    assert data["state_heads"].tolist() == ["X", "Y", "theta"]
    assert data["action_names"].tolist() == list(PATROL.actions)


def _predictions_csv(root, path, extra_column=True):
    """A predictions CSV with write_predictions' columns, predicting the labels themselves."""
    names = {"theta": PATROL.orientations, "action": PATROL.actions}
    heads = [*PATROL.state_heads, "action", *PATROL.relative_heads]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["task", "episode", "frame", "expert", "x1", "y1", "x2", "y2"]
            + [c for h in heads for c in (h, f"p_{h}")]
            + (["X_decoded"] if extra_column else [])
        )
        for ep in RecordingSet(root).episodes():
            lab = ep.labels
            for i in range(len(lab["frame"])):
                row = ["patrol", ep.name, lab["frame"][i], lab["expert"][i], 1, 1, 5, 5]
                for h in heads:
                    v = int(lab[h][i])
                    row += [names[h][v] if h in names else v, 0.9]
                w.writerow(row + (["2.75"] if extra_column else []))


def test_predictions_with_unknown_columns_give_the_ground_truth_trajectories(
    synthetic_dataset, gt, tmp_path
):
    _predictions_csv(synthetic_dataset, tmp_path / "p.csv")
    task, trajs, source = load_trajectories(tmp_path / "p.csv", data=synthetic_dataset)
    assert source == "predictions" and task.name == "patrol"
    ref = gt[1]
    assert len(trajs) == len(ref)
    for a, b in zip(trajs, ref, strict=True):
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_allclose(a.times, b.times)
        assert set(a.confidence) == {"X", "Y", "theta", "action"}
    # without --data: the task from its column, times from --fps
    _, by_fps, _ = load_trajectories(tmp_path / "p.csv", fps=10.0)
    np.testing.assert_allclose(by_fps[0].times, ref[0].frames / 10.0)
    with pytest.raises(ValueError, match="carry no timestamps"):
        load_trajectories(tmp_path / "p.csv")


def test_bad_predictions_name_file_line_and_column(synthetic_dataset, tmp_path):
    _predictions_csv(synthetic_dataset, tmp_path / "p.csv", extra_column=False)
    text = (tmp_path / "p.csv").read_text().splitlines()
    cells = text[3].split(",")
    cells[12] = "NE"  # theta
    (tmp_path / "bad.csv").write_text("\n".join([*text[:3], ",".join(cells), *text[4:]]) + "\n")
    with pytest.raises(
        ValueError, match=r"bad.csv:4: column 'theta' holds 'NE', expected one of \['N'"
    ):
        load_trajectories(tmp_path / "bad.csv", task="patrol", fps=3.0)
    (tmp_path / "short.jsonl").write_text(
        json.dumps({"episode": "e", "frame": 0, "expert": 0, "X": 1}) + "\n"
    )
    with pytest.raises(
        ValueError,
        match=r"short.jsonl:1: predictions lack the column\(s\) \['Y', 'theta', 'action'\]",
    ):
        load_trajectories(tmp_path / "short.jsonl", task="patrol", fps=3.0)


def test_cli_exports_and_never_overwrites(synthetic_dataset, tmp_path, capsys):
    from sanet.cli.main import main

    for fmt, out in (("jsonl", "t.jsonl"), ("npz", "t.npz"), ("lerobot", "lr")):
        assert (
            main(["export", str(synthetic_dataset), "--format", fmt, "--out", str(tmp_path / out)])
            == 0
        )
        assert (
            "wrote 12 trajectories (156 state-action steps, task patrol, ground_truth)"
            in capsys.readouterr().out
        )
    assert (tmp_path / "lr" / "meta" / "info.json").exists()
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]
    before = (tmp_path / "t.npz").read_bytes()
    assert (
        main(
            ["export", str(synthetic_dataset), "--format", "npz", "--out", str(tmp_path / "t.npz")]
        )
        == 2
    )
    assert (
        "never overwrites" in capsys.readouterr().err
        and (tmp_path / "t.npz").read_bytes() == before
    )


@pytest.mark.slow
def test_real_predict_outputs_export(
    synthetic_dataset, trained_tiny_model, lab_frames, tmp_path, capsys
):
    """sanet predict on a data set (CSV) and on a frame folder (JSONL, --every 2), then export."""
    import shutil

    from sanet.cli.main import main

    assert (
        main(
            [
                "predict",
                str(trained_tiny_model),
                str(synthetic_dataset),
                "--out",
                str(tmp_path / "p.csv"),
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "export",
                str(tmp_path / "p.csv"),
                "--data",
                str(synthetic_dataset),
                "--format",
                "npz",
                "--out",
                str(tmp_path / "p.npz"),
            ]
        )
        == 0
    )
    data = np.load(tmp_path / "p.npz", allow_pickle=True)
    assert data["obs"].shape[1] == 3 and len(data["acts"]) > 0
    assert set(np.unique(data["acts"])) <= set(range(len(PATROL.actions)))
    folder = lab_frames  # with its camera.json: the default model is calibrated
    shutil.copy(synthetic_dataset / "episodes" / "ep_00000" / "camera.json", folder)
    out = tmp_path / "f.jsonl"
    argv = ["predict", str(trained_tiny_model), str(folder), "--out", str(out), "--every", "2"]
    assert main(argv) == 0
    capsys.readouterr()
    assert (
        main(
            [
                "export",
                str(out),
                "--fps",
                "10",
                "--format",
                "jsonl",
                "--out",
                str(tmp_path / "f_t.jsonl"),
            ]
        )
        == 0
    )
    msg = capsys.readouterr().out
    lines = [json.loads(x) for x in (tmp_path / "f_t.jsonl").read_text().splitlines()]
    assert lines and msg.startswith(f"wrote {len(lines)} trajectories")
    for obj in lines:  # frames 4, 6, 8, ... : the folder's numbering at a step of 2
        frames = [s["frame"] for s in obj["steps"]]
        assert frames == list(range(frames[0], frames[-1] + 1, 2)) and obj["episode"] == "f"
        assert obj["steps"][0]["time"] == pytest.approx(frames[0] / 10.0)
