"""Fault injection against the real CLI on tiny data: bad input is one clear line and exit 2.

Every case runs a real ``sanet`` command on a tiny synthetic data set (or a tiny
generation) and asserts two things: the message (one line naming the file, field or flag;
exit 2; a traceback and exit 1 only for a bug), and that every file that existed before
is unchanged. Interruptions kill real processes (``sanet generate --workers 2``,
``sanet train``) with SIGKILL, SIGTERM and SIGINT, and check that no process is left,
nothing half-written stays, and ``--resume`` gives the same bytes or the full log.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sanet.cli.main import main
from sanet.data.format import write_png

TINY = ((48, 64), (30, 45))  # frame and crop (H, W) of the "quick" size in these tests
TRAIN = ("--size", "quick", "--epochs", "1", "--no-progress", "--threads", "1")


def digest(root: Path) -> dict[str, str]:
    """Relative path -> SHA-256 of every file under ``root`` (empty if it does not exist)."""
    root = Path(root)
    if not root.exists():
        return {}
    if root.is_file():
        return {root.name: hashlib.sha256(root.read_bytes()).hexdigest()}
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def data_files(root: Path) -> dict[str, str]:
    """:func:`digest` of a data set without its sample caches (which commands may add)."""
    return {k: v for k, v in digest(root).items() if not k.startswith("cache/")}


def cli(capsys, *argv) -> tuple[int, str, str]:
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def error_line(err: str) -> str:
    """The one message line of an expected failure (argparse prints its usage above it)."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines and lines[-1].startswith("sanet ") and ": error: " in lines[-1], err
    return lines[-1]


def expect_error(capsys, words: list[str], *argv) -> str:
    rc, _, err = cli(capsys, *argv)
    line = error_line(err)
    assert rc == 2, err
    for w in words:
        assert w in line, (w, line)
    return line


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A tiny data set (4 episodes x 8 frames, 48 samples) and a model trained on it."""
    import sanet.cli.common as common
    from conftest import write_synthetic_dataset

    root = tmp_path_factory.mktemp("faults")
    ds = write_synthetic_dataset(root / "ds", episodes=4, frames=8)
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(common.SIZES, "quick", TINY)
        assert main(["train", str(ds), "--out", str(root / "run"), *TRAIN]) == 0
    shutil.rmtree(ds / "cache")
    return ds, root / "run"


@pytest.fixture
def tiny(monkeypatch):
    import sanet.cli.common as common

    monkeypatch.setitem(common.SIZES, "quick", TINY)


@pytest.fixture
def ds(base, tmp_path):
    """A fresh copy of the tiny data set, to break."""
    return Path(shutil.copytree(base[0], tmp_path / "ds"))


@pytest.fixture
def run(base, tmp_path):
    """A fresh copy of the trained run folder."""
    return Path(shutil.copytree(base[1], tmp_path / "run"))


# -- bad data: one line naming the file, nothing written, no half-built cache ----------------
def _corrupt_png(ds):
    (ds / "episodes/ep_00001/rgb/000004.png").write_bytes(b"not a png")


def _depth_8bit(ds):
    write_png(ds / "episodes/ep_00001/depth/000004.png", np.full((48, 64), 9, np.uint8))


def _other_resolution(ds):
    write_png(ds / "episodes/ep_00002/rgb/000003.png", np.zeros((30, 40, 3), np.uint8))


def _class_out_of_range(ds):
    path = ds / "episodes/ep_00002/labels.csv"
    rows = list(csv.reader(path.open()))
    rows[5][rows[0].index("theta")] = "7"
    path.write_text("\n".join(",".join(r) for r in rows) + "\n")


def _bad_header(ds):
    path = ds / "episodes/ep_00000/labels.csv"
    path.write_text(path.read_text().replace("theta", "heading", 1))


BAD_DATA = {
    "corrupt png": (_corrupt_png, ["ep_00001/rgb/000004.png", "not a readable PNG"]),
    "8-bit depth": (_depth_8bit, ["000004.png", "expected a depth image", "uint16"]),
    "mixed resolution": (_other_resolution, ["ep_00002/rgb/000003.png", "40x30", "64x48"]),
    "class out of range": (
        _class_out_of_range,
        ["ep_00002/labels.csv", "'theta'", "holds 7", "row 6", "0..3"],
    ),
    "labels header": (_bad_header, ["ep_00000/labels.csv", "header must be"]),
    "missing camera.json": (
        lambda ds: (ds / "episodes/ep_00003/camera.json").unlink(),
        ["ep_00003/camera.json", "missing"],
    ),
    "invalid meta.json": (
        lambda ds: (ds / "meta.json").write_text("{ not json"),
        ["meta.json", "not valid JSON"],
    ),
}


@pytest.mark.parametrize("case", list(BAD_DATA))
def test_bad_data_is_one_line_and_leaves_everything_as_it_was(case, ds, base, tmp_path, capsys):
    breaker, words = BAD_DATA[case]
    breaker(ds)
    before, run_before = data_files(ds), digest(base[1])
    expect_error(capsys, words, "evaluate", base[1] / "model", ds)
    expect_error(capsys, words, "train", ds, "--out", tmp_path / "new", *TRAIN)
    assert data_files(ds) == before and digest(base[1]) == run_before
    assert not (tmp_path / "new").exists()  # a failed run gives its claim on --out back
    assert not list(ds.glob("cache/*.partial-*"))  # failed cache builds clean up


def test_frame_folder_with_mixed_resolutions_names_the_file(base, tmp_path, capsys):
    folder = tmp_path / "frames"
    for sub in ("rgb", "depth"):
        shutil.copytree(base[0] / "episodes" / "ep_00000" / sub, folder / sub)
    write_png(folder / "depth" / "000005.png", np.zeros((30, 40), np.uint16))
    before = digest(folder)
    words = ["depth/000005.png", "40x30", "64x48", "one resolution"]
    expect_error(capsys, words, "predict", base[1] / "model", folder, "--out", tmp_path / "p.csv")
    assert digest(folder) == before and not (tmp_path / "p.csv").exists()


def test_out_of_range_class_in_inspect_names_the_row(ds, capsys):
    _class_out_of_range(ds)
    before = digest(ds)
    expect_error(capsys, ["labels.csv", "'theta'", "holds 7"], "inspect", ds)
    assert digest(ds) == before


def test_checkpoint_faults_are_one_line(run, ds, capsys):
    model = run / "model"
    cfg = json.loads((model / "config.json").read_text())
    cfg["model"]["fc_dim"] = 7  # the config no longer describes the weights
    (model / "config.json").write_text(json.dumps(cfg))
    before = digest(run)
    line = expect_error(capsys, ["do not match", "config.json"], "evaluate", model, ds)
    assert len(line) < 900  # torch's list of every mismatching tensor is cut
    weights = model / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:1000])  # truncated
    before = digest(run)
    expect_error(capsys, ["model.safetensors"], "evaluate", model, ds)
    assert digest(run) == before


def test_task_mismatch_is_found_before_the_cache_is_built(ds, base, capsys):
    from sanet.tasks import MANIPULATION

    meta = json.loads((ds / "meta.json").read_text())
    meta["task"] = MANIPULATION.to_dict()
    (ds / "meta.json").write_text(json.dumps(meta))
    expect_error(capsys, ["task 'manipulation'", "'patrol'"], "evaluate", base[1] / "model", ds)
    assert not (ds / "cache").exists()


def test_all_zero_depth_warns_once_per_folder(ds, capsys):
    from sanet.cli.main import _format_warning
    from sanet.data.format import DataWarning

    for p in (ds / "episodes/ep_00000/depth").glob("*.png"):
        write_png(p, np.zeros((48, 64), np.uint16))
    with pytest.warns(DataWarning) as record:
        rc, _, err = cli(capsys, "inspect", ds, "--frames", "8", "--sheet", ds.parent / "s.png")
    assert rc == 0, err
    zero = [w for w in record if "all zero" in str(w.message)]
    assert len(zero) == 1 and "ep_00000/depth/" in str(zero[0].message)
    line = _format_warning(zero[0].message, DataWarning, "x.py", 1)
    assert line.startswith("sanet: warning: ") and line.count("\n") == 1


# -- the sample cache follows the data ------------------------------------------------------
def test_cache_follows_deleted_relabelled_and_added_episodes(ds, base, capsys):
    model = base[1] / "model"

    def samples() -> int:
        rc, out, err = cli(capsys, "evaluate", model, ds)
        assert rc == 0, err
        return int(out.split()[0])

    assert samples() == 48
    shutil.rmtree(ds / "episodes" / "ep_00003")
    assert samples() == 36  # the stale cache had 48
    path = ds / "episodes/ep_00002/labels.csv"
    rows = list(csv.reader(path.open()))
    col = {c: i for i, c in enumerate(rows[0])}
    for r in rows[1:]:  # relabel: expert 0 is hidden in frames 2-4
        if r[col["expert"]] == "0" and r[col["frame"]] in ("2", "3", "4"):
            r[col["visible"]] = "0.000000"
    path.write_text("\n".join(",".join(r) for r in rows) + "\n")
    assert samples() == 33
    shutil.copytree(ds / "episodes" / "ep_00000", ds / "episodes" / "ep_00007")  # a new shard
    assert samples() == 45
    caches = [p for p in (ds / "cache").iterdir()]
    assert len(caches) == 1  # the superseded caches were removed


def test_stale_partial_caches_of_dead_processes_are_removed(ds, base, capsys):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = ds / "cache" / f"0123456789ab.partial-{dead.pid}"
    live = ds / "cache" / f"0123456789ab.partial-{os.getppid()}"  # a running process's build
    for p in (stale, live):
        p.mkdir(parents=True)
        (p / "frame_rgb.npy").write_bytes(b"half")
    rc, _, err = cli(capsys, "evaluate", base[1] / "model", ds)
    assert rc == 0, err
    assert not stale.exists() and (live / "frame_rgb.npy").read_bytes() == b"half"


# -- output folders: nothing already written is replaced ------------------------------------
def test_train_refuses_its_earlier_run_without_resume_or_force(run, base, capsys, tiny):
    before = digest(run)
    expect_error(
        capsys, ["earlier train run", "--resume", "--force"], "train", base[0], "--out", run, *TRAIN
    )
    assert digest(run) == before


@pytest.mark.slow
def test_train_refuses_a_foreign_folder_and_force_keeps_foreign_files(base, tmp_path, capsys, tiny):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    expect_error(
        capsys,
        ["not empty", "no sanet train run", "--force"],
        "train",
        base[0],
        "--out",
        out,
        *TRAIN,
    )
    assert digest(out) == {"notes.txt": hashlib.sha256(b"mine").hexdigest()}
    rc, _, err = cli(capsys, "train", base[0], "--out", out, "--force", *TRAIN)
    assert rc == 0, err
    assert (out / "notes.txt").read_text() == "mine" and (out / "model" / "config.json").exists()


@pytest.mark.parametrize(
    "extra, words",
    [
        (
            ["--size", "paper"],
            ["model.frame_size", "[48, 64] in the run", "[240, 320] given", "--size"],
        ),
        (["--epochs", "3"], ["train.epochs: 1 in the run, 3 given", "schedule"]),
        (["--seed", "5"], ["train.seed: 0 in the run, 5 given"]),
    ],
)
def test_resume_with_other_settings_names_what_differs(extra, words, run, base, capsys, tiny):
    before = digest(run)
    argv = ["train", base[0], "--out", run, "--resume", *TRAIN, *extra]
    expect_error(capsys, ["cannot continue", *words], *argv)
    assert digest(run) == before


def test_resume_on_changed_data_is_refused(run, ds, capsys, tiny):
    shutil.rmtree(ds / "episodes" / "ep_00001")
    before = digest(run)
    argv = ["train", ds, "--out", run, "--resume", *TRAIN]
    expect_error(capsys, ["data set changed", "episodes added, removed or relabelled"], *argv)
    assert digest(run) == before


@pytest.mark.slow
def test_resume_runtime_settings_may_change(run, base, capsys, tiny):
    argv = ["train", base[0], "--out", run, "--resume", *TRAIN, "--accelerator", "cpu"]
    rc, out, err = cli(capsys, *argv)
    assert rc == 0 and "trained 1 epochs" in out, err


@pytest.fixture(scope="module")
def cv_run(base):
    """A 2-fold CV of the tiny set with only fold 0 run (1 epoch)."""
    import sanet.cli.common as common

    out = base[1].parent / "cv"
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(common.SIZES, "quick", TINY)
        argv = ["cv", base[0], "--out", out, "--folds", "2", "--only-folds", "0", *TRAIN]
        assert main([str(a) for a in argv]) == 0
    return out


@pytest.mark.slow
@pytest.mark.parametrize(
    "extra, words",
    [
        (["--only-folds", "5"], ["--only-folds 5", "numbered 0..1", "--folds 2"]),  # the typo
        (["--only-folds", "0"], ["fold(s) 0 already finished", "--force"]),
        ([], ["earlier cv run", "--resume", "--only-folds", "--force"]),
        (["--resume", "--folds", "3"], ["--folds 3 given, the run has 2 folds"]),
    ],
)
def test_cv_never_replaces_finished_results(extra, words, cv_run, base, tmp_path, capsys, tiny):
    out = Path(shutil.copytree(cv_run, tmp_path / "cv"))
    before = digest(out)
    folds = [] if "--folds" in extra else ["--folds", "2"]
    expect_error(capsys, words, "cv", base[0], "--out", out, *folds, *TRAIN, *extra)
    assert digest(out) == before


@pytest.mark.slow
def test_cv_refuses_a_train_run_and_resume_runs_only_missing_folds(
    cv_run, run, base, tmp_path, capsys, tiny
):
    before = digest(run)
    expect_error(
        capsys,
        ["holds a sanet train run", "not a cv run"],
        "cv",
        base[0],
        "--out",
        run,
        "--folds",
        "2",
        "--resume",
        *TRAIN,
    )
    assert digest(run) == before
    out = Path(shutil.copytree(cv_run, tmp_path / "cv"))
    fold0 = digest(out / "fold0")
    rc, stdout, err = cli(capsys, "cv", base[0], "--out", out, "--folds", "2", "--resume", *TRAIN)
    assert rc == 0, err
    assert "folds 0 finished, running [1]" in stdout
    assert digest(out / "fold0") == fold0 and (out / "fold1" / "result.json").exists()


# -- arguments: refused while parsing, naming the flag; nothing created ---------------------
@pytest.mark.parametrize(
    "argv, words",
    [
        (["train", "DS", "--out", "NEW", "--threads", "-2"], ["--threads", "integer >= 0", "'-2'"]),
        (["inspect", "DS", "--frames", "0"], ["--frames", "integer >= 1"]),
        (["cv", "DS", "--out", "NEW", "--folds", "1"], ["--folds", "integer >= 2"]),
        (["train", "DS", "--out", "NEW", "--val-fraction", "1.5"], ["--val-fraction", "[0, 1)"]),
        (["train", "DS", "--out", "NEW", "--lr", "abc"], ["--lr", "expected a number", "'abc'"]),
        (["train", "DS", "--out", "NEW", "--logit-adjust", "X,X"], ["--logit-adjust", "twice"]),
        (["generate", "patrol", "--out", "NEW", "--workers", "0"], ["--workers", "integer >= 1"]),
        (["train", "DS", "--out", "FILE"], ["--out", "FILE", "not a directory"]),
        (["generate", "patrol", "--out", "FILE"], ["--out", "not a directory"]),
        (["inspect", "DS", "--sheet", "DIR"], ["--sheet", "is a directory"]),
        (["predict", "MODEL", "DS", "--out", "DIR"], ["--out", "is a directory"]),
        (
            ["generate", "patrol", "--out", "NEW", "--set", "camera_height=abc"],
            ["--set", "PatrolConfig.camera_height", "a list of 2 numbers", "'abc'"],
        ),
        (
            ["generate", "patrol", "--out", "NEW", "--set", "camera_jitter=abc"],
            ["--set", "PatrolConfig.camera_jitter", "expected a number"],
        ),
    ],
)
def test_bad_arguments_name_the_flag(argv, words, base, tmp_path, capsys):
    (tmp_path / "FILE").write_text("keep")
    (tmp_path / "DIR").mkdir()
    names = {"DS": base[0], "MODEL": base[1] / "model"}
    argv = [str(names.get(a, tmp_path / a if a in ("NEW", "FILE", "DIR") else a)) for a in argv]
    words = [str(tmp_path / w) if w == "FILE" else w for w in words]
    before = digest(tmp_path)
    expect_error(capsys, words, *argv)
    assert digest(tmp_path) == before and not (tmp_path / "NEW").exists()


def test_an_unexpected_exception_is_reported_as_a_bug(base, capsys, monkeypatch):
    import sanet.data.inspect

    def broken(root):
        raise RuntimeError("boom")

    monkeypatch.setattr(sanet.data.inspect, "summarize", broken)
    rc, _, err = cli(capsys, "inspect", base[0])
    assert rc == 1
    assert "Traceback" in err and "RuntimeError: boom" in err and "bug in sanet" in err


# -- interruption: real processes, killed ---------------------------------------------------
GEN = [
    "generate",
    "patrol",
    "--episodes",
    "6",
    "--frames",
    "12",
    "--fps",
    "3",
    "--width",
    "64",
    "--height",
    "48",
    "--no-progress",
]
# the real CLI in a child process, with the tiny training sizes of these tests
BOOT = (
    "import sys, sanet.cli.common as c; c.SIZES['quick'] = ((48, 64), (30, 45)); "
    "from sanet.cli.main import main; sys.exit(main(sys.argv[1:]))"
)
linux_only = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")


class Proc:
    """The real CLI in a child process (own session), its output in files: a worker that
    outlives it cannot hold a pipe open, and is killed when the test ends."""

    def __init__(self, argv: list, log: Path):
        env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        self.out, self.err = log.with_suffix(".out"), log.with_suffix(".err")
        with self.out.open("w") as o, self.err.open("w") as e:
            self.p = subprocess.Popen(
                [sys.executable, "-c", BOOT, *map(str, argv)],
                env=env,
                stdout=o,
                stderr=e,
                start_new_session=True,
            )
        self.pid = self.p.pid
        self.workers: list[int] = []

    def wait(self, timeout: float) -> int:
        return self.p.wait(timeout=timeout)

    def stdout(self) -> str:
        return self.out.read_text()

    def stderr(self) -> str:
        return self.err.read_text()

    def cleanup(self) -> None:
        """Kill what is left: the CLI process, and its workers if still theirs (not a reused
        PID: the command line must be a multiprocessing worker's)."""
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait(timeout=30)
        for pid in self.workers:
            with contextlib.suppress(OSError):
                if running(pid) and b"multiprocessing" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    os.kill(pid, signal.SIGKILL)


@pytest.fixture
def procs(tmp_path):
    started: list[Proc] = []

    def start(argv: list) -> Proc:
        proc = Proc(argv, tmp_path / f"proc{len(started)}.log")
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.cleanup()


def children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    kids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                kids.append(int(d.name))
    return kids


def running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_for(cond, timeout: float, what: str) -> None:
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The bytes of an uninterrupted tiny generation (one process)."""
    out = tmp_path_factory.mktemp("gen") / "ref"
    p = Proc([*GEN, "--out", out], out.with_suffix(".log"))
    try:
        assert p.wait(timeout=300) == 0, p.stderr()
    finally:
        p.cleanup()
    return digest(out)


def one_interrupted_line(err: str, sig: signal.Signals) -> None:
    """Ctrl-C and SIGTERM print one line (no traceback), last, and it names ``--resume``."""
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    lines = [line for line in err.splitlines() if "interrupt" in line.lower()]
    assert len(lines) == 1 and f"interrupted ({sig.name})" in lines[0], err
    assert "--resume" in lines[0] and err.strip().splitlines()[-1] == lines[0], err


@linux_only
@pytest.mark.slow
@pytest.mark.parametrize("how", ["SIGKILL", "SIGTERM", "SIGINT to the group"])
def test_interrupted_generation_leaves_no_workers_and_resumes_identically(
    how, reference, tmp_path, procs
):
    out, eps = tmp_path / "ds", tmp_path / "ds" / "episodes"
    p = procs([*GEN, "--out", out, "--workers", "2"])

    def complete_and_partial() -> bool:
        names = [q.name for q in eps.iterdir()] if eps.exists() else []
        done = [
            n for n in names if not n.endswith(".partial") and (eps / n / "episode.json").exists()
        ]
        return bool(done) and any(n.endswith(".partial") for n in names)

    wait_for(complete_and_partial, 120, "a complete and a half-made episode")
    p.workers = children(p.pid)
    assert len(p.workers) >= 2
    if how == "SIGINT to the group":  # what Ctrl-C in a terminal does
        os.killpg(p.pid, signal.SIGINT)
    else:
        os.kill(p.pid, getattr(signal, how))
    rc = p.wait(timeout=180)
    wait_for(lambda: not any(running(w) for w in p.workers), 10, "the workers to exit")
    if how == "SIGKILL":
        assert rc == -signal.SIGKILL
    else:
        sig = signal.SIGTERM if how == "SIGTERM" else signal.SIGINT
        assert rc == 128 + sig
        one_interrupted_line(p.stderr(), sig)
        assert not list(eps.glob("*.partial"))  # nothing half-written
    done = digest(out)
    r = procs([*GEN, "--out", out, "--workers", "2", "--resume"])  # at once
    assert r.wait(timeout=300) == 0, r.stderr()
    assert digest(out) == reference
    assert all(done[k] == reference[k] for k in done if ".partial" not in k)


def _epochs_logged(run: Path) -> list[dict[str, str]]:
    path = run / "logs" / "metrics.csv"
    rows = list(csv.DictReader(path.open())) if path.exists() else []
    return [r for r in rows if r.get("train/loss")]


TRAIN_LONG = ["--size", "quick", "--patience", "0", "--no-progress", "--threads", "1"]


@pytest.mark.slow
def test_killed_training_resumes_with_its_full_log(base, tmp_path, procs):
    run = tmp_path / "run"
    argv = ["train", base[0], "--out", run, "--epochs", "6", *TRAIN_LONG]
    p = procs(argv)
    wait_for(lambda: len(_epochs_logged(run)) >= 2 or p.p.poll() is not None, 300, "2 epochs")
    os.kill(p.pid, signal.SIGKILL)
    assert p.wait(timeout=180) == -signal.SIGKILL, "training ended before it could be killed"
    before = _epochs_logged(run)
    r = procs([*argv, "--resume"])
    assert r.wait(timeout=600) == 0, r.stderr()
    rows = _epochs_logged(run)
    assert [int(row["epoch"]) for row in rows] == list(range(6))  # every epoch, once
    # the epochs logged before the kill are kept (the last may be re-run: the kill can fall
    # between its log row and its checkpoint)
    assert rows[: len(before) - 1] == before[: len(before) - 1]
    assert "trained 6 epochs" in r.stdout()


@linux_only
@pytest.mark.slow
def test_ctrl_c_in_training_is_one_line(base, tmp_path, procs):
    run = tmp_path / "run"
    p = procs(["train", base[0], "--out", run, "--epochs", "30", *TRAIN_LONG])
    last = run / "checkpoints" / "last.ckpt"
    wait_for(lambda: last.exists() or p.p.poll() is not None, 300, "last.ckpt")
    os.killpg(p.pid, signal.SIGINT)
    assert p.wait(timeout=120) == 128 + signal.SIGINT, p.stderr()
    one_interrupted_line(p.stderr(), signal.SIGINT)
    assert last.exists()
