"""The layering of the package (docs/architecture.md), read from the source with ``ast`` so it cannot regress:
geometry/ is the ground floor and imports no other drpose package; the models, the diffusion code, inference,
the preparation tools and the figures use geometry, never the readers and DataModules of drpose.data."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src" / "drpose"
NEVER_DATA = ("models", "diffusion", "inference", "prepare", "vis")


def drpose_imports(path: Path) -> set[str]:
    """Every drpose module ``path`` imports, at the top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "drpose"}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "drpose":
            found |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            raise AssertionError(f"{path}: relative import (drpose uses absolute imports only)")
    return found


def modules(part: str) -> list[Path]:
    where = SRC / part
    return sorted(where.rglob("*.py")) if where.is_dir() else [where.with_suffix(".py")]


def test_drpose_imports_sees_top_level_and_function_imports(tmp_path: Path) -> None:
    f = tmp_path / "m.py"
    f.write_text("import drpose.data\nfrom drpose.geometry import skeleton\ndef g():\n    from drpose.io import digest\n")
    assert drpose_imports(f) == {"drpose.data", "drpose.geometry", "drpose.geometry.skeleton", "drpose.io",
                                 "drpose.io.digest"}


def test_geometry_imports_no_other_drpose_package() -> None:
    files = modules("geometry")
    assert len(files) >= 5
    bad = {str(f.relative_to(SRC)): sorted(m for m in drpose_imports(f) if not m.startswith("drpose.geometry"))
           for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


@pytest.mark.parametrize("part", NEVER_DATA)
def test_lower_layers_never_import_drpose_data(part: str) -> None:
    files = modules(part)
    assert files and all(f.is_file() for f in files)
    bad = {str(f.relative_to(SRC)): sorted(m for m in drpose_imports(f) if m == "drpose.data" or m.startswith("drpose.data."))
           for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


def module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    """drpose module -> the drpose modules it imports (``from pkg import name`` resolved to pkg.name if that is
    a module, else pkg), at the top or inside functions."""
    files = {module_name(f): f for f in SRC.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        targets = set()
        for imported in drpose_imports(path):
            while imported not in files and "." in imported:
                imported = imported.rsplit(".", 1)[0]
            if imported in files and imported != name:
                targets.add(imported)
        graph[name] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected group of more than one module (Tarjan's algorithm)."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_cycle_finder_on_a_hand_made_graph() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"e"}}
    assert cycles(graph) == [["a", "b", "c"]]


def test_no_import_cycles() -> None:
    """No two drpose modules import each other, directly or through others, even inside functions
    (a package's __init__ re-exporting its own modules is not a cycle: it is skipped)."""
    graph = import_graph()
    assert len(graph) > 80
    inits = {module_name(f) for f in SRC.rglob("__init__.py")}
    graph = {k: {t for t in v if t not in inits} for k, v in graph.items() if k not in inits}
    assert cycles(graph) == []


# The orchestration layer (docs/architecture.md#layout): each home may import only what lies below it.
# The modules that are commands (they may import drpose.cli): cli/ itself and the argparse/Hydra mains.
COMMANDS = ("drpose.cli", "drpose.prepare.cli", "drpose.export.cli", "drpose.bench", "drpose.animation.cli",
            "drpose.reporting.sweep_tables", "drpose.reporting.cmu_tables")
FORBIDDEN = {
    "checkpoints": ("drpose.lit", "drpose.evaluation", "drpose.cli", "drpose.reporting", "drpose.vis", "drpose.data"),
    "lit": ("drpose.evaluation", "drpose.cli", "drpose.reporting"),
    "evaluation": ("drpose.cli", "drpose.reporting"),
    # the two table modules are `python -m` commands: the commands' error path (drpose.cli.user_errors) only
    "reporting": ("drpose.lit", "drpose.evaluation", "drpose.cli.train", "drpose.cli.eval", "drpose.cli.predict",
                  "drpose.data", "drpose.models", "drpose.diffusion", "drpose.checkpoints"),
    "vis": ("drpose.lit", "drpose.evaluation", "drpose.cli", "drpose.checkpoints", "drpose.reporting"),
    "metrics": ("drpose.lit", "drpose.evaluation", "drpose.cli", "drpose.checkpoints", "drpose.data", "drpose.models",
                "drpose.diffusion", "drpose.inference"),
    "cli/predict.py": ("drpose.evaluation",),  # predict shares the stored calibration through checkpoints/
}


def _hits(imported: set[str], prefixes: tuple[str, ...]) -> list[str]:
    return sorted(m for m in imported if any(m == p or m.startswith(p + ".") for p in prefixes))


@pytest.mark.parametrize("part", sorted(FORBIDDEN))
def test_each_home_imports_only_what_lies_below_it(part: str) -> None:
    files = modules(part.removesuffix(".py"))
    assert files and all(f.is_file() for f in files)
    bad = {str(f.relative_to(SRC)): _hits(drpose_imports(f), FORBIDDEN[part]) for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


def test_only_commands_import_cli() -> None:
    bad = {}
    for f in SRC.rglob("*.py"):
        name = module_name(f)
        if any(name == c or name.startswith(c + ".") for c in COMMANDS):
            continue
        hits = _hits(drpose_imports(f), ("drpose.cli",))
        if hits:
            bad[name] = hits
    assert bad == {}


def test_at_most_eight_loose_modules_and_none_over_400_lines() -> None:
    loose = sorted(f.name for f in SRC.glob("*.py") if f.name not in ("__init__.py", "__main__.py"))
    assert len(loose) <= 8, loose
    long = {str(f.relative_to(SRC)): n for f in SRC.rglob("*.py") if (n := len(f.read_text().splitlines())) > 400}
    assert long == {}


def test_commands_without_torch_do_not_import_it() -> None:
    """The one error path and the table modules need no torch: the tables' --help and their work start at once
    (torch, Lightning and the config checks cost seconds of imports). Checked in a fresh interpreter."""
    import subprocess
    import sys

    modules = ("drpose.cli.user_errors", "drpose.reporting.sweep_tables", "drpose.reporting.cmu_tables")
    code = (f"import sys; import {', '.join(modules)}; "
            "print(sorted(m for m in ('torch', 'lightning', 'torchmetrics') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
