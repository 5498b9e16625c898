"""The on-disk data set format, readable without sanet (PNG, CSV, JSON).

Layout (``DATASET_FORMAT_VERSION = 1``)::

    DIR/
      meta.json                 task spec, generator config, seed, versions, format version
      episodes/
        ep_00000/
          episode.json          written last: its presence marks a complete episode
          camera.json           intrinsics (fx, fy, cx, cy, width, height), T_world_camera (4x4,
                                OpenCV camera axes: x right, y down, z forward), observer cell/pose
          labels.csv            one row per (frame, expert), columns LABEL_COLUMNS: the
                                continuous pose x, y, z (m), yaw (rad; for the arm its base
                                yaw, not its orientation class), the classes X Y Z theta
                                action dX dY dZ (-1 = undefined), the box and the visible
                                fraction of the expert (occluded and out-of-frame parts
                                count as hidden)
          rgb/000000.png        8-bit RGB
          depth/000000.png      16-bit depth in millimetres, 0 = invalid (TUM RGB-D convention)
          mask/000000.png       8-bit instance ids: 0 = background, k + 1 = expert k
          background/rgb.png    the scene without experts (for masking), same conventions; for
          background/depth.png  an imported recording, the temporal median of its frames

Every file is written to a temporary name and renamed into place (with the permissions
the umask gives, like any other file); an episode is built in ``ep_XXXXX.partial/`` and
renamed to ``ep_XXXXX/`` only when complete, so an interrupted run never leaves a half
episode that looks whole, and a resumed run redoes exactly the incomplete episodes.

Reading checks what a bad file would otherwise turn into a crash far from its cause:
frames must have the size camera.json gives, label classes must lie in the task's
ranges (:meth:`Episode.check_labels`), and an all-zero depth image is reported
(:class:`DataWarning`), once per folder.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import struct
import tempfile
import warnings
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

DATASET_FORMAT_VERSION = 1

LABEL_COLUMNS = (
    ("frame", "time", "expert")
    + ("x", "y", "z", "yaw")  # continuous pose (m, rad)
    + ("X", "Y", "Z", "theta", "action", "dX", "dY", "dZ")  # classes, -1 = undefined
    + ("x1", "y1", "x2", "y2", "visible")  # box (px) and visible fraction
)
FLOAT_COLUMNS = ("time", "x", "y", "z", "yaw", "visible")
DEPTH_SCALE = 0.001  # metres per depth unit


class DataFormatError(ValueError):
    """A file of a data set is missing or does not hold what the format says."""


class DataWarning(UserWarning):
    """Data that is readable but probably not what was meant (e.g. depth with no reading)."""


# -- atomic writes ---------------------------------------------------------------------
@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary file beside ``path`` to write (by any library: safetensors, the ONNX
    exporter, a memory map) that becomes ``path`` by one rename when the block ends, and
    is removed if it fails: ``path`` is never half-written. The file gets the permissions
    ``open()`` would give it (so a data set can be shared)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix="." + path.name + ".", suffix=suffix)
    tmp = Path(name)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        os.close(fd)
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    with atomic_file(path) as tmp:
        tmp.write_bytes(data)


def _umask() -> int:
    """The process umask (reading it means setting it: set it straight back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


#: the files of a checkpoint folder (SA-Net's and a detector's): weights, then the config
WEIGHTS_NAME = "model.safetensors"
CONFIG_NAME = "config.json"


def write_checkpoint_folder(path_dir: str | os.PathLike, model: Any, meta: dict[str, Any]) -> Path:
    """A torch module's weights to ``model.safetensors`` (never pickled), then ``meta`` to
    ``config.json``, each atomically: the one checkpoint writer of SA-Net and the detectors.
    ``meta`` must be JSON-serialisable; the check happens before anything is written."""
    from safetensors.torch import save_file

    path = Path(path_dir)
    try:
        text = json.dumps(meta, indent=2, sort_keys=True)
    except TypeError as e:
        raise ValueError(f"checkpoint extra must be JSON-serialisable: {e}") from e
    path.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    with atomic_file(path / WEIGHTS_NAME) as tmp:
        save_file(state, str(tmp), metadata={"format": "pt"})
    atomic_write_text(path / CONFIG_NAME, text + "\n")
    return path


def dumps_json(obj: Any) -> str:
    """Deterministic JSON (sorted keys, fixed indent) so equal content gives equal bytes."""
    return json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n"


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, dumps_json(obj))


def read_json(path: str | os.PathLike) -> Any:
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise DataFormatError(f"{path}: file is missing") from None
    except json.JSONDecodeError as e:
        raise DataFormatError(f"{path}: not valid JSON ({e})") from None


# -- images ----------------------------------------------------------------------------
def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 RGB, (H, W) uint8 or (H, W) uint16 image."""
    if image.ndim == 3:
        if image.dtype != np.uint8 or image.shape[2] != 3:
            raise ValueError(
                f"colour images must be (H, W, 3) uint8, got {image.shape} {image.dtype}"
            )
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    elif image.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"single-channel images must be uint8 or uint16, got {image.dtype}")
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    atomic_write_bytes(path, encode_png(image))


def read_png(path: str | os.PathLike, expect: str | None = None) -> np.ndarray:
    """Read a PNG as written by :func:`write_png` (RGB order for colour images).

    ``expect`` is ``"rgb"``, ``"depth"`` or ``"mask"`` and checks the stored type.
    """
    path = Path(path)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataFormatError(f"{path}: missing or not a readable PNG")
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2RGB)
    want = {"rgb": (3, np.uint8), "depth": (2, np.uint16), "mask": (2, np.uint8)}
    if expect is not None:
        nd, dt = want[expect]
        if img.ndim != nd or img.dtype != dt:
            raise DataFormatError(
                f"{path}: expected a {expect} image ({'H x W x 3' if nd == 3 else 'H x W'} {np.dtype(dt).name}), "
                f"got shape {img.shape} {img.dtype}"
            )
        if expect == "depth" and not img.any():
            _warn_zero_depth(path)
    return img


_ZERO_DEPTH_FOLDERS: set[Path] = set()


def _warn_zero_depth(path: Path) -> None:
    """Warn (once per folder) that a depth image holds no valid reading at all."""
    folder = path.resolve().parent
    if folder in _ZERO_DEPTH_FOLDERS:
        return
    _ZERO_DEPTH_FOLDERS.add(folder)
    warnings.warn(
        f"{path}: depth image is all zero (no valid reading); the depth channel carries no "
        f"information (a wrong depth scale or topic?); further such frames in {folder.name}/ "
        "are not reported",
        DataWarning,
        stacklevel=3,
    )


def png_size(path: str | os.PathLike) -> tuple[int, int]:
    """``(width, height)`` of a PNG from its header, without decoding it."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(24)
    except FileNotFoundError:
        raise DataFormatError(f"{path}: file is missing") from None
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        raise DataFormatError(f"{path}: not a PNG file")
    w, h = struct.unpack(">II", head[16:24])
    return int(w), int(h)


def check_frame_sizes(paths: list[Path], what: str = "frames") -> tuple[int, int]:
    """The one ``(width, height)`` of PNG ``paths``; a clear error naming the first that differs."""
    if not paths:
        raise DataFormatError(f"no {what} to check")
    first = png_size(paths[0])
    for p in paths[1:]:
        size = png_size(p)
        if size != first:
            raise DataFormatError(
                f"{p}: {size[0]}x{size[1]} pixels, but {paths[0].name} and the {what} before it "
                f"are {first[0]}x{first[1]}; all {what} of a stream must have one resolution"
            )
    return first


def depth_to_mm(depth_m: np.ndarray) -> np.ndarray:
    """Metric depth (float, 0 or NaN = invalid) to uint16 millimetres (0 = invalid)."""
    d = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0)
    mm = np.atleast_1d(np.rint(d / DEPTH_SCALE))
    mm[(mm < 0) | (mm > 65535)] = 0
    return mm.astype(np.uint16).reshape(d.shape)


def instance_box(mask: np.ndarray, expert: int) -> tuple[tuple[int, int, int, int], int]:
    """The box ``(x1, y1, x2, y2)`` (x2, y2 exclusive) of expert ``expert``'s pixels in an
    instance mask (id ``expert + 1``) and their count; ``(-1, -1, -1, -1), 0`` if it has none.

    The box of a labels.csv row, shared by the simulator and the recording importer.
    """
    own = (mask == expert + 1).view(np.uint8)
    n = cv2.countNonZero(own)
    if n == 0:
        return (-1, -1, -1, -1), 0
    x, y, w, h = cv2.boundingRect(own)
    return (x, y, x + w, y + h), n


# -- camera ----------------------------------------------------------------------------
@dataclass
class CameraInfo:
    """Pinhole intrinsics and pose of the observer's RGB-D camera for one episode."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    T_world_camera: list[list[float]]  # 4x4, camera axes x right, y down, z forward
    observer_cell: list[int]
    observer_pose: list[float] = field(default_factory=list)  # x, y, z, yaw of the observer robot
    vantage: str = ""
    depth_scale: float = DEPTH_SCALE
    depth_range: tuple[float, float] = (0.5, 8.0)

    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates ``(N, 2)`` and camera depth ``(N,)`` of world points ``(N, 3)``."""
        T = np.linalg.inv(np.asarray(self.T_world_camera, dtype=np.float64))
        p = np.asarray(points_world, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
        uv = p[:, :2] / p[:, 2:3] * [self.fx, self.fy] + [self.cx, self.cy]
        return uv, p[:, 2]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "camera.json") -> CameraInfo:
        try:
            cam = cls(**d)
        except TypeError as e:
            raise DataFormatError(f"{source}: {e}") from None
        if np.asarray(cam.T_world_camera).shape != (4, 4):
            raise DataFormatError(f"{source}: T_world_camera must be 4x4")
        return cam


# -- labels ----------------------------------------------------------------------------
def labels_to_csv(rows: list[dict[str, Any]]) -> str:
    """CSV text of label rows (dicts keyed by LABEL_COLUMNS); floats with 6 decimals."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(LABEL_COLUMNS)
    for r in rows:
        missing = [c for c in LABEL_COLUMNS if c not in r]
        if missing:
            raise ValueError(f"label row is missing columns {missing}")
        w.writerow(
            [f"{float(r[c]):.6f}" if c in FLOAT_COLUMNS else int(r[c]) for c in LABEL_COLUMNS]
        )
    return buf.getvalue()


def read_labels(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Columns of a labels.csv as numpy arrays (float64 or int64)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise DataFormatError(f"{path}: file is missing") from None
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None or tuple(header) != LABEL_COLUMNS:
        raise DataFormatError(f"{path}: header must be {','.join(LABEL_COLUMNS)}, got {header}")
    rows = list(reader)
    cols: dict[str, np.ndarray] = {}
    for j, c in enumerate(LABEL_COLUMNS):
        try:
            vals = [r[j] for r in rows]
            cols[c] = np.asarray(vals, dtype=np.float64 if c in FLOAT_COLUMNS else np.int64)
        except (IndexError, ValueError) as e:
            raise DataFormatError(
                f"{path}: column {c!r} is not {'numeric' if c in FLOAT_COLUMNS else 'integer'} ({e})"
            ) from None
    return cols


# -- writing a data set ----------------------------------------------------------------
def episode_name(index: int) -> str:
    return f"ep_{index:05d}"


def frame_name(index: int) -> str:
    return f"{index:06d}.png"


class EpisodeWriter:
    """Builds one episode in ``ep_XXXXX.partial/`` and renames it into place on :meth:`finish`."""

    def __init__(self, root: str | os.PathLike, index: int):
        self.final = Path(root) / "episodes" / episode_name(index)
        self.tmp = self.final.with_name(self.final.name + ".partial")
        if self.final.exists():
            raise FileExistsError(f"{self.final}: episode already complete")
        if self.tmp.exists():  # left over from an interrupted run: redo it from scratch
            shutil.rmtree(self.tmp)
        for sub in ("rgb", "depth", "mask", "background"):
            (self.tmp / sub).mkdir(parents=True)

    def write_frame(self, i: int, rgb: np.ndarray, depth_mm: np.ndarray, mask: np.ndarray) -> None:
        if depth_mm.dtype != np.uint16:
            raise ValueError(f"depth must be uint16 millimetres, got {depth_mm.dtype}")
        write_png(self.tmp / "rgb" / frame_name(i), rgb)
        write_png(self.tmp / "depth" / frame_name(i), depth_mm)
        write_png(self.tmp / "mask" / frame_name(i), mask.astype(np.uint8))

    def write_background(self, rgb: np.ndarray, depth_mm: np.ndarray) -> None:
        write_png(self.tmp / "background" / "rgb.png", rgb)
        write_png(self.tmp / "background" / "depth.png", depth_mm)

    def finish(self, camera: CameraInfo, rows: list[dict[str, Any]], info: dict[str, Any]) -> Path:
        atomic_write_json(self.tmp / "camera.json", camera.to_dict())
        atomic_write_text(self.tmp / "labels.csv", labels_to_csv(rows))
        atomic_write_json(self.tmp / "episode.json", info)
        os.replace(self.tmp, self.final)
        return self.final


def open_for_writing(
    root: str | os.PathLike,
    meta: dict[str, Any],
    resume: bool,
    shared: bool = False,
    restore: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
) -> Path:
    """Create (or, with ``resume``, reopen) a data set folder and write its meta.json.

    A folder that already holds files is never overwritten: without ``resume`` or
    ``shared`` it is an error; otherwise its meta.json must describe the same generation
    (task, config, seed), so that a resumed run cannot mix two different data sets.
    ``shared``: the folder is one several shards of a generation write into (one after
    another or at once): another shard's files are expected, and a shard that finds the
    folder before its meta.json writes the same meta.json. ``restore``: how the writer reads
    an existing meta.json written by an earlier version (its config with today's defaults
    for the fields it lacks) before the comparison; the file itself is kept.
    """
    root = Path(root)
    meta = {**meta, "format_version": DATASET_FORMAT_VERSION}
    meta_path = root / "meta.json"
    if root.exists() and any(root.iterdir()):
        if not (resume or shared):
            raise FileExistsError(
                f"{root}: output directory exists and is not empty; pass --resume to continue "
                "an interrupted generation, or choose another directory"
            )
        if shared and not meta_path.exists():  # another shard is starting beside this one
            atomic_write_json(meta_path, meta)
        old = read_json(meta_path)
        check_same_generation(restore(old) if restore else old, meta, meta_path, "resume")
        return root
    root.mkdir(parents=True, exist_ok=True)
    atomic_write_json(meta_path, meta)
    return root


def check_same_generation(old: dict[str, Any], new: dict[str, Any], where, what: str) -> None:
    """Raise ValueError unless two meta.json describe the same generation."""
    keys = ("task", "generator", "seed", "format_version")
    diff = [
        k for k in keys if json.loads(dumps_json(old.get(k))) != json.loads(dumps_json(new.get(k)))
    ]
    if diff:
        raise ValueError(f"{where}: cannot {what}, the existing data set differs in {diff}")


# -- reading a data set ----------------------------------------------------------------
class Episode:
    """One recorded episode: frames, labels and camera, read lazily."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not (self.path / "episode.json").exists():
            raise DataFormatError(f"{self.path}: not a complete episode (episode.json is missing)")
        self.info = read_json(self.path / "episode.json")
        self.camera = CameraInfo.from_dict(
            read_json(self.path / "camera.json"), str(self.path / "camera.json")
        )
        self.labels = read_labels(self.path / "labels.csv")
        # an episode without label rows (a recording imported without poses) counts its frames
        # from episode.json
        n = int(self.labels["frame"].max()) + 1 if len(self.labels["frame"]) else 0
        self.num_frames = n or int(self.info.get("frames", 0))
        self.num_experts = int(self.labels["expert"].max()) + 1 if len(self.labels["expert"]) else 0

    @property
    def name(self) -> str:
        return self.path.name

    def _image(self, path: Path, expect: str) -> np.ndarray:
        img = read_png(path, expect)
        want = (self.camera.height, self.camera.width)
        if img.shape[:2] != want:
            raise DataFormatError(
                f"{path}: {img.shape[1]}x{img.shape[0]} pixels, but {self.path / 'camera.json'} "
                f"gives {want[1]}x{want[0]}; every image of an episode must have the camera's size"
            )
        return img

    def rgb(self, i: int) -> np.ndarray:
        return self._image(self.path / "rgb" / frame_name(i), "rgb")

    def depth_mm(self, i: int) -> np.ndarray:
        return self._image(self.path / "depth" / frame_name(i), "depth")

    def mask(self, i: int) -> np.ndarray:
        return self._image(self.path / "mask" / frame_name(i), "mask")

    def background(self) -> tuple[np.ndarray, np.ndarray] | None:
        p = self.path / "background"
        if not (p / "rgb.png").exists():
            return None
        return self._image(p / "rgb.png", "rgb"), self._image(p / "depth.png", "depth")

    def check_labels(self, head_sizes: dict[str, int]) -> None:
        """Every class column lies in ``0 .. size - 1`` or is ``-1`` (undefined): a clear error
        naming the file, column and row otherwise (rather than an index error in training)."""
        path = self.path / "labels.csv"
        for head, size in head_sizes.items():
            v = self.labels.get(head)
            if v is None:
                continue
            bad = np.flatnonzero((v < -1) | (v >= size))
            if len(bad):
                i = int(bad[0])
                raise DataFormatError(
                    f"{path}: column {head!r} holds {int(v[i])} in row {i + 2} (frame "
                    f"{int(self.labels['frame'][i])}, expert {int(self.labels['expert'][i])}); "
                    f"expected a class 0..{size - 1} or -1 (undefined)"
                    + (f", and {len(bad) - 1} more such rows" if len(bad) > 1 else "")
                )
        frames, experts = self.labels["frame"], self.labels["expert"]
        if len(frames) and (frames.min() < 0 or experts.min() < 0):
            raise DataFormatError(f"{path}: columns 'frame' and 'expert' must be >= 0")

    def rows(self, expert: int) -> dict[str, np.ndarray]:
        """The label columns of one expert, ordered by frame."""
        sel = self.labels["expert"] == expert
        order = np.argsort(self.labels["frame"][sel], kind="stable")
        return {k: v[sel][order] for k, v in self.labels.items()}


class RecordingSet:
    """A data set folder: its meta.json and its complete episodes."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        if not self.root.is_dir():
            raise DataFormatError(f"{self.root}: no such data set directory")
        self.meta = read_json(self.root / "meta.json")
        version = self.meta.get("format_version")
        if version != DATASET_FORMAT_VERSION:
            raise DataFormatError(
                f"{self.root / 'meta.json'}: format_version {version}, expected {DATASET_FORMAT_VERSION}"
            )
        eps = self.root / "episodes"
        self.episode_paths = sorted(
            p for p in eps.glob("ep_*") if p.is_dir() and not p.name.endswith(".partial")
        )

    @property
    def task(self):  # -> TaskSpec (imported lazily to keep this module free of sanet imports)
        from sanet.tasks.spec import TaskSpec

        return TaskSpec.from_dict(self.meta["task"])

    @property
    def robot(self):  # -> RobotSpec | None
        """The observed robot: the one meta.json records (a generation, or an import given
        ``--robot``), else a built-in task's robot, else None."""
        from sanet.robots import RobotSpec, task_robot
        from sanet.settings import from_dict

        if "robot" in self.meta:
            try:
                return from_dict(RobotSpec, self.meta["robot"])
            except ValueError as e:
                raise DataFormatError(f"{self.root / 'meta.json'}: robot: {e}") from None
        return task_robot(self.meta["task"]["name"])

    def episodes(self) -> list[Episode]:
        """The complete episodes, their label classes checked against the task's ranges."""
        sizes = self.task.head_sizes()
        eps = [Episode(p) for p in self.episode_paths]
        for ep in eps:
            ep.check_labels(sizes)
        return eps

    def __len__(self) -> int:
        return len(self.episode_paths)
