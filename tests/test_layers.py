"""The layer diagram of the README, checked on every import of the library.

Every module of ``src/sanet`` is parsed with :mod:`ast` (nothing is imported), and every
``import x`` / ``from x import y`` in it, at the top of the module, inside a function or
under ``if TYPE_CHECKING``, relative or absolute, is resolved to the module it names. An
import is allowed when it stays in its own entry of :data:`LAYERS` (``sanet.detection.crop``
-> ``sanet.detection.base``) or goes to a strictly lower layer. Two entries on the same
layer are independent: neither may import the other (``data`` and ``sim`` both write the
data set format, neither needs the other).

The one exception list is :data:`ALLOWED`, each entry with the reason and who removes it;
an entry that no longer matches an import fails the test, so the list only shrinks.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

# module prefix -> layer (0 = bottom). The longest matching prefix decides; the README's
# "Library layout" diagram is this table, drawn top-down.
LAYERS: dict[str, int] = {
    "sanet": 0,  # the package root: __version__ only (matches the root module alone)
    "sanet.tasks": 1,  # TaskSpec: grids, orientations, actions
    "sanet.paper": 1,  # the paper's published numbers, data only
    "sanet.layout": 1,  # array layouts shared by data and model (imports nothing)
    "sanet.settings": 0,  # the one typed from_dict of the config dataclasses
    "sanet.registry": 0,  # the named registry of plug-ins (heads, cues)
    "sanet.heads": 1,  # the auxiliary heads' one definition each
    "sanet.robots": 1,  # observed robots from files
    "sanet.labeling": 2,  # continuous poses -> discrete classes
    "sanet.data.format": 2,  # the on-disk data set format, CameraInfo, atomic writers
    "sanet.model": 3,  # SA-Net and its streams, checkpoints, ONNX
    "sanet.decoding": 3,  # HMM decoding of per-frame class probabilities
    "sanet.lfo": 3,  # trajectories out for LfO/IRL tools
    "sanet.detection": 3,  # detectors, buffered crop, masking, tracking
    "sanet.data": 5,  # samples, sample cache + Dataset, box sources, inspect, recordings
    "sanet.sim": 5,  # MuJoCo worlds writing the data set format
    "sanet.runtime": 6,  # inference: frames -> detect -> crop/mask -> SA-Net (no training code)
    "sanet.training": 7,  # Lightning module, fit, cross-validation, reports
    "sanet.experiments": 8,  # the paper's tables, baselines
    "sanet.cli": 9,  # thin subcommands
}

# (importing module, imported module) -> why it is still allowed. Each is an open item.
ALLOWED: dict[tuple[str, str], str] = {}


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def library_modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted((SRC / "sanet").rglob("*.py"))}


def layer_key(module: str) -> str | None:
    """The entry of :data:`LAYERS` that ``module`` belongs to (longest prefix)."""
    if module == "sanet":
        return "sanet"
    keys = [k for k in LAYERS if k != "sanet" and (module == k or module.startswith(k + "."))]
    return max(keys, key=len) if keys else None


def imported_modules(path: Path, module: str, known: set[str]) -> list[tuple[int, str]]:
    """``(line, module)`` of every ``sanet`` import in a file, wherever it stands."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:  # `from sanet.data import boxes` imports sanet.data.boxes
                sub = f"{target}.{a.name}"
                out.append((node.lineno, sub if sub in known else target))
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            out.append((node.lineno, node.args[0].value))
    found = [(line, m) for line, m in out if m == "sanet" or m.startswith("sanet.")]
    return sorted(set(found))


def upward_imports() -> list[tuple[str, int, str]]:
    """``(module, line, imported)`` of every import that breaks the diagram."""
    modules = library_modules()
    known = set(modules)
    bad = []
    for mod, path in modules.items():
        src = layer_key(mod)
        for line, target in imported_modules(path, mod, known):
            dst = layer_key(target)
            if src is None or dst is None or dst == src:
                continue
            if LAYERS[dst] >= LAYERS[src]:
                bad.append((mod, line, target))
    return bad


def test_every_module_has_a_layer():
    missing = [m for m in library_modules() if layer_key(m) is None]
    assert not missing, f"add these modules' packages to LAYERS (and the README): {missing}"


def test_imports_point_down_the_layer_diagram():
    found = upward_imports()
    bad = [
        f"{mod}:{line} imports {target} (layer {LAYERS[layer_key(mod)]} -> "
        f"{LAYERS[layer_key(target)]})"
        for mod, line, target in found
        if (mod, target) not in ALLOWED
    ]
    assert not bad, "imports that point up (or sideways) the layer diagram:\n" + "\n".join(bad)


def test_allowed_exceptions_are_still_needed():
    used = {(mod, target) for mod, _, target in upward_imports()}
    stale = sorted(set(ALLOWED) - used)
    assert not stale, f"remove these fixed entries from ALLOWED: {stale}"


def test_split_packages_import_nothing_in_their_init():
    """Importing ``sanet.data.format`` runs ``sanet/data/__init__.py`` first: a package whose
    modules sit on different layers must keep its ``__init__`` free of sanet imports, or the
    lower module would pull the higher ones in at run time."""
    modules = library_modules()
    split = {k for k in LAYERS if any(o.startswith(k + ".") for o in LAYERS) and k != "sanet"}
    bad = {
        pkg: [m for _, m in imported_modules(modules[pkg], pkg, set(modules))]
        for pkg in split
        if imported_modules(modules[pkg], pkg, set(modules))
    }
    assert not bad, f"these package __init__ files import sanet modules: {bad}"


@pytest.mark.slow
def test_inference_imports_neither_lightning_nor_training():
    """What the layering is for: running a model loads no training code (in a fresh process)."""
    code = (
        "import sys, sanet.runtime.pipeline\n"
        "bad = sorted({m.split('.')[0] if m.startswith('lightning') else m for m in sys.modules\n"
        "              if m.startswith(('lightning', 'pytorch_lightning', 'sanet.training'))})\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"inference imported {r.stdout.strip()} {r.stderr[-2000:]}"


def test_the_checker_sees_every_kind_of_import(tmp_path):
    """Top-level, function-level, relative, ``from package import module`` and
    ``importlib.import_module`` imports are all found, so the tests above can fail."""
    path = tmp_path / "x.py"
    path.write_text(
        "import sanet.cli.main\n"
        "from ..data import dataset\n"
        "from . import y, not_a_module\n"
        "def f():\n"
        "    from sanet.training.api import fit\n"
        "    import importlib\n"
        "    importlib.import_module('sanet.runtime.pipeline')\n"
    )
    known = {"sanet.data.dataset", "sanet.detection.y"}
    found = sorted(m for _, m in imported_modules(path, "sanet.detection.x", known))
    assert found == [
        "sanet.cli.main",
        "sanet.data.dataset",
        "sanet.detection",
        "sanet.detection.y",
        "sanet.runtime.pipeline",
        "sanet.training.api",
    ]
    up = [m for m in found if layer_key(m) != "sanet.detection"]
    assert all(LAYERS[layer_key(m)] > LAYERS["sanet.detection"] for m in up)


def import_cycles() -> list[list[str]]:
    """Cycles of imports among the modules of one :data:`LAYERS` entry (any import,
    wherever it stands), each as the list of its modules, smallest first."""
    modules = library_modules()
    known = set(modules)
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        for _, target in imported_modules(path, mod, known):
            if target in known and target != mod and layer_key(target) == layer_key(mod):
                graph[mod].add(target)
    # Tarjan's strongly connected components: a component of more than one module is a cycle
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(cycles)


def test_no_import_cycles_inside_a_package():
    cycles = import_cycles()
    assert not cycles, "modules that import each other, directly or round a loop:\n" + "\n".join(
        " <-> ".join(c) for c in cycles
    )
