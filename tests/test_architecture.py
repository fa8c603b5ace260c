"""The architecture's rules, checked on the source (issue 13): packages import only downward, only
the campaigns, the CLI and the demo import ``gxprob.sim``, no module over 500 lines and no function
over 80 lines of code (docstrings not counted).

Run alone with ``python -m pytest tests/test_architecture.py``; a failure names the import, the
module or the function that breaks the rule.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "gxprob"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "_lazy", "_validate", "_compat", "_threads", "constants"),
    ("geometry", "urdf"),
    ("hand", "grasp", "grasp_io"),
    ("attributes",),
    ("inference",),
    ("distributions",),
    ("models",),
    ("planning",),
    ("decomposition",),
    ("sim",),
    ("knowledge",),
    ("evaluation",),
    ("viz",),
    (
        "cli",
        "cli_common",
        "cli_evaluate",
        "cli_json",
        "cli_learning",
        "cli_observe",
        "cli_planning",
        "cli_queries",
        "cli_sim",
        "cli_studio",
        "demo",
        "demo_figures",
        "cli_serve",
        "service",
        "studio",
    ),
)
"""The layers, bottom first: a unit (a top-level module or subpackage of gxprob) imports units of
its own layer or below only. ``gxprob/__init__.py`` is the facade and may name anything lazily."""

SIM_IMPORTERS = (
    "gxprob.decomposition.campaign",
    "gxprob.knowledge.practice",
    "gxprob.evaluation",
    "gxprob.cli",
    "gxprob.demo",
    "gxprob.studio",
)
"""Module prefixes allowed to import gxprob.sim, besides sim itself: the campaigns (the
decomposition's training and Table 2, the knowledge base's practice, the evaluation harness), the
CLI, the demo and the studio (its trials)."""

MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80


def _layer_of(unit: str) -> int:
    for i, names in enumerate(LAYERS):
        if unit in names:
            return i
    raise AssertionError(f"gxprob.{unit} is in no layer of tests/test_architecture.py: add it")


def _modules() -> Iterator[tuple[str, Path]]:
    for path in sorted(PACKAGE.rglob("*.py")):
        if "_kb" in path.relative_to(PACKAGE).parts:
            continue
        parts = path.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        yield name, path


def _imports(name: str, path: Path) -> Iterator[tuple[str, int]]:
    """Every gxprob module that ``name`` imports (at any depth: in functions, under
    TYPE_CHECKING) with the line."""
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base if is_pkg else base[:-1]
                base = base[: len(base) - node.level + 1]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            yield module, node.lineno
            for alias in node.names:  # "from gxprob import sim" imports the subpackage
                if _is_module(f"{module}.{alias.name}"):
                    yield f"{module}.{alias.name}", node.lineno


def _is_module(module: str) -> bool:
    path = ROOT.joinpath(*module.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _unit(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "gxprob" or len(parts) < 2:
        return None
    return parts[1]


def _units() -> set[str]:
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    packages = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    return (modules | packages) - {"__init__", "_kb"}


def test_every_unit_has_a_layer() -> None:
    for unit in _units():
        if not unit.startswith("__"):
            _layer_of(unit)


def test_packages_import_only_downward() -> None:
    known = _units()
    bad = []
    for name, path in _modules():
        src = _unit(name)
        if src is None:  # the facade gxprob/__init__.py
            continue
        for module, line in _imports(name, path):
            dst = _unit(module)
            if dst is None or dst == src or dst not in known:
                continue
            if dst == "sim" and name.startswith(SIM_IMPORTERS):
                continue  # the campaigns sit above the simulator
            if _layer_of(dst) > _layer_of(src):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {module} (a layer above)")
    assert not bad, "\n".join(bad)


def test_only_campaigns_cli_and_demo_import_sim() -> None:
    bad = []
    for name, path in _modules():
        if name.startswith("gxprob.sim") or name.startswith(SIM_IMPORTERS):
            continue
        for module, line in _imports(name, path):
            if module == "gxprob.sim" or module.startswith("gxprob.sim."):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
    assert not bad, "\n".join(bad)


def _code_lines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    n = node.end_lineno - node.lineno + 1  # type: ignore[operator]
    first = node.body[0]
    is_doc = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
    if is_doc and isinstance(first.value.value, str):  # type: ignore[attr-defined]
        n -= first.end_lineno - first.lineno + 1  # type: ignore[operator]
    return n


def test_modules_and_functions_are_small() -> None:
    bad = []
    for _, path in _modules():
        text = path.read_text()
        lines = text.count("\n")
        if lines > MAX_MODULE_LINES:
            bad.append(f"{path.relative_to(ROOT)}: {lines} lines (> {MAX_MODULE_LINES})")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = _code_lines(node)
                if n > MAX_FUNCTION_LINES:
                    bad.append(
                        f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: {n} lines of code "
                        f"(> {MAX_FUNCTION_LINES})"
                    )
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize(
    "source",
    [
        "from gxprob.sim import scene\n",
        "import gxprob.knowledge.base\n",
        "from ..knowledge import base\n",
    ],
)
def test_the_walker_sees_upward_imports(source: str, tmp_path: Path) -> None:
    # the rule's own check: an upward import written in a planning module is found
    path = tmp_path / "planner.py"
    path.write_text(source)
    found = {m for m, _ in _imports("gxprob.planning.planner", path)}
    units = {_unit(m) for m in found}
    assert units & {"sim", "knowledge"}, found
    assert max(_layer_of(u) for u in units if u) > _layer_of("planning")


def test_no_import_circle_between_units() -> None:
    # within a layer too: a unit never reaches itself through the imports of other units
    edges: dict[str, set[str]] = {}
    for name, path in _modules():
        src = _unit(name)
        if src is None:
            continue
        for module, _ in _imports(name, path):
            dst = _unit(module)
            if dst is not None and dst != src:
                edges.setdefault(src, set()).add(dst)

    def reaches(a: str, b: str, seen: set[str]) -> bool:
        for c in edges.get(a, ()):
            if c == b or (c not in seen and (seen.add(c) or reaches(c, b, seen))):
                return True
        return False

    circles = sorted(u for u in edges if reaches(u, u, set()))
    assert not circles, f"units on an import circle: {circles}"
