"""The house rules of DESIGN.md on imports, checked on the source: `dsp/` imports numpy/scipy/cv2, the
standard library and the package's leaf modules (`checks`, `limits`: standard library only) only; `sources/`
never imports `dsp/`, nor LeRobot but through `errors.py`; nothing below `cli/` imports it; no import cycle
among the package's modules, lazy imports (inside functions) included, since a lazy import that closes a cycle
only hides it. And the numerics import on their own: no LeRobot,
torch, camera or source comes with `spectrobot_lerobot.dsp`."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "spectrobot_lerobot"
PACKAGE = SRC.name
DSP_MAY_IMPORT = {"numpy", "scipy", "cv2"}
#: the package's leaf modules, standard library only, that every layer may import (dsp/ included)
LEAVES = {f"{PACKAGE}.checks", f"{PACKAGE}.limits"}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def imports(name: str) -> list[tuple[str, int]]:
    """(imported module, line) for every import statement of module `name`, at any depth; a name imported
    from a package resolves to its submodule where it is one."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                found.append((sub if sub in MODULES else module, node.lineno))
    return found


def internal(target: str) -> str | None:
    """The package module an import names (a name inside a module resolves to that module), or None."""
    while target and target not in MODULES:
        if not target.startswith(PACKAGE + "."):
            return None
        target = target.rpartition(".")[0]
    return target or None


def violations(rule) -> list[str]:
    return [f"{MODULES[name].relative_to(SRC.parent)}:{line} imports {target}"
            for name in MODULES for target, line in imports(name) if rule(name, target)]


def top(target: str) -> str:
    return target.partition(".")[0]


def test_the_rules_see_every_module_and_its_imports():
    # guards the checks below against passing on nothing
    assert {"spectrobot_lerobot.dsp.spectrogram", "spectrobot_lerobot.sources.teensy",
            "spectrobot_lerobot.camera", "spectrobot_lerobot.cli.view"} <= set(MODULES)
    assert "numpy" in {top(t) for t, _ in imports("spectrobot_lerobot.dsp.spectrogram")}
    assert "spectrobot_lerobot.dsp.streaming" in {internal(t) for t, _ in imports("spectrobot_lerobot.frames")}


def test_dsp_imports_numpy_scipy_cv2_and_the_standard_library_only():
    def bad(name: str, target: str) -> bool:
        if ".dsp" not in name:
            return False
        if target.startswith(PACKAGE):
            return not target.startswith(f"{PACKAGE}.dsp") and internal(target) not in LEAVES
        return top(target) not in DSP_MAY_IMPORT and top(target) not in sys.stdlib_module_names
    assert violations(bad) == []


def test_the_leaf_modules_import_the_standard_library_only():
    def bad(name: str, target: str) -> bool:
        return name in LEAVES and top(target) not in sys.stdlib_module_names | {"__future__"}
    assert set(MODULES) >= LEAVES
    assert violations(bad) == []


def test_sources_import_neither_dsp_nor_lerobot():
    def bad(name: str, target: str) -> bool:
        return ".sources" in name and (target.startswith(f"{PACKAGE}.dsp") or top(target) == "lerobot")
    assert violations(bad) == []


def test_nothing_below_cli_imports_it():
    def bad(name: str, target: str) -> bool:
        return ".cli" not in name and target.startswith(f"{PACKAGE}.cli")
    assert violations(bad) == []


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each a cycle or several."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while (w := stack.pop()) != v:
                component.append(w)
            if component:
                found.append(sorted([v, *component]))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle_lazy_imports_included():
    graph = {name: {t for t in (internal(target) for target, _ in imports(name)) if t not in (None, name)}
             for name in MODULES}
    assert cycles(graph) == []
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]  # the check can fail


@pytest.mark.parametrize("module", ["spectrobot_lerobot.dsp", *sorted(LEAVES)])
def test_the_leaf_layers_import_on_their_own(module):
    heavy = ["lerobot", "torch", "spectrobot_lerobot.camera", "spectrobot_lerobot.config",
             "spectrobot_lerobot.sources.base", "spectrobot_lerobot.sim"]
    code = f"import sys, {module}; print([m for m in {heavy!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout
