"""The layers of imubench (docs/architecture.md): imports go strictly down, no two units import
each other. Every module under imubench/ is parsed with ``ast``; imports inside functions count.

A *unit* is a subpackage (``imubench/runner/``) or a top-level module (``imubench/transforms.py``).
The package root (``imubench/__init__.py``, the Python API facade) is above every unit; any
unit may read the root's ``__version__`` (``from .. import __version__``).
"""
from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

#: the layer table of docs/architecture.md: a unit may import only units of lower layers
LAYERS: dict[str, int] = {
    "core": 0,
    "datasets": 1, "estimators": 1, "transforms": 1,
    "runner": 2,
    "report": 3,
    "sweep": 4, "tuning": 4, "training": 4,
    "cli": 5,
}
ROOT_ATTRIBUTES = {"__version__"}  # what a unit may take from imubench/__init__.py
PACKAGE = Path(__file__).resolve().parents[1] / "imubench"


def _module_name(path: Path, package_dir: Path) -> list[str]:
    parts = ["imubench", *path.relative_to(package_dir).with_suffix("").parts]
    return parts[:-1] if parts[-1] == "__init__" else parts


def unit_imports(package_dir: Path) -> dict[tuple[str, str], list[str]]:
    """{(importing unit, imported unit): ["file:line", ...]} over every module of the package,
    with ``"(root)"`` for the package root; imports of a unit's own modules are left out."""
    units = {p.stem if p.is_file() else p.name for p in package_dir.iterdir()
             if (p.is_dir() and (p / "__init__.py").is_file()) or (p.suffix == ".py" and p.stem != "__init__")}
    edges: dict[tuple[str, str], list[str]] = defaultdict(list)
    for path in sorted(package_dir.rglob("*.py")):
        name = _module_name(path, package_dir)
        is_pkg = path.name == "__init__.py"
        src = name[1] if len(name) > 1 else "(root)"
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[list[str]] = []
            if isinstance(node, ast.Import):
                targets = [a.name.split(".") for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name if is_pkg else name[:-1]
                    base = base[:len(base) - (node.level - 1)]
                else:
                    base = []
                mod = base + (node.module.split(".") if node.module else [])
                # ``from X import y``: y may be a module of X (``from .. import transforms``)
                targets = [mod + [a.name] for a in node.names]
            for t in targets:
                if t[0] != "imubench":
                    continue
                if len(t) == 1 or t[1] not in units:
                    dst = "(root)"
                    if src != "(root)" and t[1:] and set(t[1:2]) <= ROOT_ATTRIBUTES:
                        continue
                else:
                    dst = t[1]
                if dst != src:
                    edges[(src, dst)].append(f"{path.relative_to(package_dir.parent)}:{node.lineno}")
    return dict(edges)


def violations(package_dir: Path) -> list[str]:
    """Every import that breaks the layer table, and every pair of units importing each other."""
    edges = unit_imports(package_dir)
    out = []
    for (src, dst), where in sorted(edges.items()):
        if (dst, src) in edges and src < dst:
            out.append(f"cycle: {src} <-> {dst} ({', '.join(where)}; {', '.join(edges[(dst, src)])})")
        if src == "(root)":
            continue
        if dst == "(root)":
            out.append(f"{src} imports the package root beyond {sorted(ROOT_ATTRIBUTES)} ({', '.join(where)})")
        elif src not in LAYERS or dst not in LAYERS:
            out.append(f"{src if src not in LAYERS else dst}: not in the layer table (tests/test_architecture.py, "
                       f"docs/architecture.md)")
        elif LAYERS[dst] >= LAYERS[src]:
            out.append(f"{src} (layer {LAYERS[src]}) imports {dst} (layer {LAYERS[dst]}): {', '.join(where)}")
    return out


def test_imports_go_strictly_down_the_layers_and_never_in_a_cycle():
    assert violations(PACKAGE) == []


def test_every_unit_is_in_the_layer_table():
    units = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
             if (p.is_dir() and (p / "__init__.py").is_file()) or (p.suffix == ".py" and p.stem != "__init__")}
    assert units == set(LAYERS)


def test_the_layer_table_is_the_one_in_the_docs():
    text = (PACKAGE.parent / "docs" / "architecture.md").read_text()
    for unit, layer in LAYERS.items():
        assert f"| {layer} |" in text and f"`{unit}`" in text, unit
    documented = defaultdict(set)
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 2 and cells[0].isdigit():
            documented[int(cells[0])] |= {u.strip("` /") for u in cells[1].split(",")}
    assert {u: layer for layer, us in documented.items() for u in us} == LAYERS


def _write(root: Path, rel: str, text: str) -> None:
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_the_checker_sees_function_level_relative_and_absolute_imports(tmp_path):
    pkg = tmp_path / "imubench"
    for unit in LAYERS:
        _write(pkg, f"{unit}/__init__.py" if unit != "transforms" else "transforms.py", "")
    _write(pkg, "__init__.py", "__version__ = '0'\n")
    _write(pkg, "runner/api.py", "from .. import __version__\nfrom ..transforms import x\nfrom ..core import quat\n")
    assert violations(pkg) == []
    _write(pkg, "runner/api.py", "def f():\n    from ..sweep import transforms\n")   # up, inside a function
    _write(pkg, "sweep/sweep.py", "import imubench.runner.api\n")                      # down, absolute
    found = violations(pkg)
    assert any(v.startswith("cycle: runner <-> sweep") for v in found)
    assert any(v.startswith("runner (layer 2) imports sweep (layer 4): imubench/runner/api.py:2") for v in found)
    _write(pkg, "runner/api.py", "")
    _write(pkg, "datasets/x.py", "from imubench import estimators\n")                  # a peer of the same layer
    assert violations(pkg) == ["datasets (layer 1) imports estimators (layer 1): imubench/datasets/x.py:1"]
    _write(pkg, "datasets/x.py", "from .. import run\n")                                # the facade, not metadata
    assert violations(pkg) == ["datasets imports the package root beyond ['__version__'] (imubench/datasets/x.py:1)"]
    _write(pkg, "datasets/x.py", "")
    _write(pkg, "newpkg/__init__.py", "from ..core import quat\n")
    assert violations(pkg) == ["newpkg: not in the layer table (tests/test_architecture.py, docs/architecture.md)"]

