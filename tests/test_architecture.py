"""The house's shape, checked: no import cycle anywhere (function-level imports included),
and the layers of DESIGN section 1 (rangescale <- scenes.camera only; reports <- results
only; harness -> everything)."""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

ROOT = Path(__file__).parents[1]
PACKAGES = ("rangescale", "scenes", "harness", "reports")


def _module(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Project modules that ``path`` imports, at any depth of the file."""
    here = _module(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1]
                                + ([base] if base else []))
            # `from pkg import mod` imports the module pkg.mod when it is one.
            names = [f"{base}.{a.name}" if (ROOT / base.replace(".", "/") / f"{a.name}.py")
                     .exists() else base for a in node.names]
        else:
            continue
        out |= {n for n in names if n.split(".")[0] in PACKAGES}
    return out - {here}


def _graph() -> dict[str, set[str]]:
    return {_module(p): _imports(p) for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def test_there_is_no_import_cycle():
    graph = _graph()
    try:
        list(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        raise AssertionError(f"import cycle: {' -> '.join(exc.args[1])}") from None


def test_the_layers_point_one_way():
    graph = _graph()
    for mod, deps in graph.items():
        top = mod.split(".")[0]
        tops = {d.split(".")[0] for d in deps}
        if top == "rangescale":
            assert tops <= {"rangescale"}, (mod, deps)
        if top == "scenes":
            assert all(d.split(".")[0] == "scenes" or d == "rangescale.camera"
                       for d in deps), (mod, deps)
        if top == "reports":
            assert tops <= {"reports"}, (mod, deps)


def test_the_checker_sees_function_level_imports(tmp_path, monkeypatch):
    # A cycle hidden inside a function must still count (it once hid one in scenes/).
    (tmp_path / "harness").mkdir()
    (tmp_path / "harness" / "a.py").write_text("def f():\n    import harness.b\n")
    (tmp_path / "harness" / "b.py").write_text("from harness import a\n")
    monkeypatch.setattr(__import__(__name__), "ROOT", tmp_path)
    g = {_module(p): _imports(p) for p in (tmp_path / "harness").glob("*.py")}
    assert g == {"harness.a": {"harness.b"}, "harness.b": {"harness.a"}}
