"""The rendering and appearance packages import downwards only and hold no import circle.

Every import is counted, also those inside functions (an import moved into a function hides a
circle from Python, not from this test). ``from package import name`` counts as importing the
submodule ``package.name`` when there is one, else the package itself.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import smplify

ROOT = Path(smplify.__file__).resolve().parent
# What each package may import from smplify: the layers below it (and itself).
ALLOWED = {
    "smplify.render": ("smplify.render", "smplify.camera", "smplify.errors", "smplify.keypoints", "smplify._lazy",
                       "smplify.util"),
    "smplify.appearance": ("smplify.appearance", "smplify.render", "smplify.body", "smplify.camera", "smplify._lazy",
                           "smplify.errors", "smplify.util"),
}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_module(name: str) -> bool:
    p = ROOT.parent.joinpath(*name.split("."))
    return p.with_suffix(".py").exists() or (p / "__init__.py").exists()


def imports_in(source: str, package: str) -> set[str]:
    """The smplify modules that ``source`` (a module of ``package``) imports anywhere in its body."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:
                out.add(f"{base}.{a.name}" if _is_module(f"{base}.{a.name}") else base)
    return {m for m in out if m == "smplify" or m.startswith("smplify.")}


def imports_of(path: Path) -> set[str]:
    me = module_name(path)
    return imports_in(path.read_text(encoding="utf-8"), me if path.name == "__init__.py" else me.rpartition(".")[0])


def graph(package: str) -> dict[str, set[str]]:
    folder = ROOT.parent.joinpath(*package.split("."))
    return {module_name(p): imports_of(p) for p in sorted(folder.rglob("*.py"))}


def find_cycle(g: dict[str, set[str]]) -> list[str] | None:
    """One import circle among the modules of ``g`` (as a path), or ``None``."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(g.get(m, ())):
            if n not in g:
                continue
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state and (c := visit(n)):
                return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(g):
        if m not in state and (c := visit(m)):
            return c
    return None


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_no_import_circle(package):
    g = graph(package)
    assert g, f"no modules found for {package}"
    assert find_cycle(g) is None, f"import circle: {' -> '.join(find_cycle(g))}"


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_imports_point_down(package):
    up = sorted(f"{m} -> {n}" for m, deps in graph(package).items() for n in deps
                if not any(n == a or n.startswith(a + ".") for a in ALLOWED[package]))
    assert up == [], "imports up the layers: " + "; ".join(up)


def test_the_checker_sees_circles_and_imports_inside_functions():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None
    hidden = "def f():\n    from smplify.io.options import OutputOptions\n    from . import scene\n"
    assert imports_in(hidden, "smplify.render") == {"smplify.io.options", "smplify.render.scene"}
    assert imports_in("from smplify.render import get_renderer\n", "x") == {"smplify.render"}
