"""Layering, docstrings and packaging checks that keep the codebase honest."""

from __future__ import annotations

import ast
import inspect
import os
import re
from pathlib import Path

import pytest

import cueing
import kinematics
import yterm_gen

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {m.__name__: Path(m.__file__).resolve().parent for m in (kinematics, cueing, yterm_gen)}
ALLOWED = {"kinematics": set(), "cueing": {"kinematics"}, "yterm_gen": {"cueing", "kinematics"}}


def imported_top_levels(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize("pkg", sorted(ALLOWED))
def test_layering(pkg: str) -> None:
    files = list(PACKAGES[pkg].rglob("*.py"))
    assert files
    for path in files:
        for top in imported_top_levels(path):
            assert top not in ALLOWED or top == pkg or top in ALLOWED[pkg], (path, top)


def _modules_imported(path: Path) -> set[str]:
    """Every ytgen module a file imports, at its top or inside a function."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("yterm_gen"):
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("yterm_gen")}
    return out


def test_no_import_circles_inside_yterm_gen() -> None:
    """No module reaches, by any chain of imports (lazy ones included), back to itself; the servo
    models (the platform's load among them) sit below the emulator that uses them."""
    base = PACKAGES["yterm_gen"]
    graph: dict[str, set[str]] = {}
    for path in base.rglob("*.py"):
        rel = path.relative_to(base.parent).with_suffix("")
        name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        graph[name] = {m for m in _modules_imported(path) if m != name}

    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for nxt in graph.get(todo.pop(), ()):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen

    for name in ("yterm_gen.emulator.interpreter", "yterm_gen.emulator.model", "yterm_gen.servo.load",
                 "yterm_gen.servo.platform_sim", "yterm_gen.dmc.lint", "yterm_gen.dmc.ranges"):
        assert name not in reach(name), name
    for name in graph:
        if name.startswith("yterm_gen.servo"):
            assert not any(m.startswith("yterm_gen.emulator") for m in reach(name)), name
    # The cueing run sits below the commands that need one: compile, score and tune-cueing never
    # borrow the simulate command's module.
    for name in graph:
        if name.startswith(("yterm_gen.compiler", "yterm_gen.cueing_run", "yterm_gen.cueing_tune", "yterm_gen.score")):
            assert "yterm_gen.simulate" not in reach(name), name


@pytest.mark.parametrize("pkg", ["kinematics", "cueing"])
def test_pure_libraries_do_no_io(pkg: str) -> None:
    banned = re.compile(r"\b(open\(|print\(|read_text|write_text|serial|click|tomllib)")
    for path in PACKAGES[pkg].rglob("*.py"):
        assert not banned.search(path.read_text()), path


def _public_functions() -> list[tuple[str, object]]:
    import importlib
    import pkgutil

    out = []
    for pkg in (kinematics, cueing):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            mod = importlib.import_module(info.name)
            for name, obj in vars(mod).items():
                if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                    continue
                if inspect.isfunction(obj):
                    out.append((f"{mod.__name__}.{name}", obj))
    return out


@pytest.mark.parametrize(("name", "func"), _public_functions())
def test_library_functions_document_every_parameter(name: str, func: object) -> None:
    doc = inspect.getdoc(func) or ""
    assert doc, f"{name} has no docstring"
    params = [p for p in inspect.signature(func).parameters if p not in ("self", "cls")]  # type: ignore[arg-type]
    if params:
        assert "Parameters\n----------" in doc, name
        for p in params:
            assert re.search(rf"^{re.escape(p)}\b.*:", doc, re.MULTILINE) or re.search(rf"\b{re.escape(p)}\b.*:", doc), (name, p)
    assert "Returns\n-------" in doc or inspect.signature(func).return_annotation in ("None", None), name  # type: ignore[arg-type]


def test_imported_from_install_when_asked() -> None:
    if os.environ.get("YTGEN_TEST_INSTALLED"):
        assert "site-packages" in yterm_gen.__file__
        from yterm_gen.resources import resource_dir

        assert "site-packages" in str(resource_dir("data"))
        assert (resource_dir("templates")).is_dir()


def test_no_conftest_at_root_and_no_tests_init() -> None:
    assert not (ROOT / "conftest.py").exists()
    assert not (ROOT / "tests" / "__init__.py").exists()


def test_ci_runs_exactly_the_readme_commands() -> None:
    readme, ci = ROOT / "README.md", ROOT / ".ci" / "run"
    if not (readme.exists() and ci.exists()):
        pytest.skip("not in a checkout (the installed-wheel run)")
    blocks = re.findall(r"```sh\n(.*?)\n```", readme.read_text(), re.DOTALL)[:2]
    assert len(blocks) == 2 and all("python3 -m venv .venv" in b for b in blocks)
    lines = ci.read_text().splitlines()
    for b in blocks:
        assert b in lines, b
