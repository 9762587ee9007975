"""Layers import downwards only, and no module imports itself round a circle.

Imports are read with :mod:`ast` from the source files, including the ones inside functions
(a circle hidden behind a function-level import is still a circle); those under
``if TYPE_CHECKING:`` are not imports at run time and are left out. The layers, top to bottom::

    cli -> api -> (video, register, photos) -> io -> (fitting, detectors, appearance)
        -> (body, priors, render) -> (keypoints, camera) -> (errors, util)

``io`` writes a fit's files, so it sits above ``fitting`` (it reads ``FitResult``) and below the
pipelines that call it. ``detectors`` sits beside ``fitting``: both feed on keypoints and neither
imports the other; ``appearance`` (colours from the image, after the fit) sits with them, above
the renderer it draws with. A package may import its own tier and the tiers below it; the package root
``smplify/__init__.py`` is the facade (its exports load on use) and is not ranked.

:data:`KNOWN` lists the arrows and circles that other parts of the code are still being moved
out of; each one is a specific edge, so a new upward arrow or circle fails the test.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"smplify": ROOT / "smplify", "smplify.detectors": ROOT / "detectors", "smplify.priors": ROOT / "priors"}

TIERS = (
    ("cli",),
    ("api",),
    ("video", "register", "photos"),
    ("io",),
    ("fitting", "detectors", "appearance"),
    ("body", "priors", "render"),
    ("keypoints", "camera"),
    ("errors", "util", "_lazy"),
)
RANK = {pkg: i for i, tier in enumerate(TIERS) for pkg in tier}
#: Tier-mates that must not import each other.
APART = {("fitting", "detectors"), ("detectors", "fitting")}

#: (importing module, imported module) edges still to be moved, and by which change.
KNOWN: set[tuple[str, str]] = set()
#: Circles still to be broken, listed edge by edge so that no new circle joins them unseen.
KNOWN_CIRCLE_EDGES: set[tuple[str, str]] = set()


def _modules() -> dict[str, Path]:
    mods = {}
    for prefix, folder in SOURCES.items():
        for f in folder.rglob("*.py"):
            rel = f.relative_to(folder).with_suffix("").parts
            if rel[-1] == "__init__":
                rel = rel[:-1]
            name = ".".join((prefix, *rel))
            if prefix == "smplify" and rel and rel[0] in ("detectors", "priors"):
                continue  # not a folder of smplify/ (those install from detectors/ and priors/)
            mods[name] = f
    return mods


def _runtime_nodes(tree: ast.AST):
    """Every node of ``tree`` except those under ``if TYPE_CHECKING:`` (never imported at run time)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                stack.extend(child.orelse)
                continue
            stack.append(child)


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The smplify modules ``name`` imports anywhere in its file (``from pkg import sub`` -> ``pkg.sub``),
    those under ``if TYPE_CHECKING:`` left out."""
    is_pkg = path.name == "__init__.py"
    out = set()
    for node in _runtime_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = name.split(".")[: len(name.split(".")) - node.level + (1 if is_pkg else 0)]
                base = ".".join(parts + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t.startswith("smplify") and t != name:
                out.add(t)
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {name: _imports(name, path, set(mods)) for name, path in mods.items()}


def _package(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else None


def _upward(graph) -> list[tuple[str, str]]:
    bad = []
    for src, targets in graph.items():
        a = _package(src)
        if a is None:
            continue
        for dst in targets:
            b = _package(dst)
            if b is None or a == b or (src, dst) in KNOWN:
                continue
            if a not in RANK or b not in RANK:
                bad.append((src, dst))  # a new package must be given its tier
            elif RANK[b] < RANK[a] or (a, b) in APART:
                bad.append((src, dst))
    return sorted(bad)


def _circles(graph) -> list[frozenset]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = set()
                    while True:
                        x = stack.pop()
                        on.discard(x)
                        comp.add(x)
                        if x == v:
                            break
                    if len(comp) > 1:
                        out.append(frozenset(comp))
            elif w not in index:
                index[w] = low[w] = counter[0]
                counter[0] += 1
                stack.append(w)
                on.add(w)
                work.append((w, iter(sorted(graph.get(w, ())))))
            elif w in on:
                low[v] = min(low[v], index[w])
    return out


def _without_known(graph) -> dict[str, set[str]]:
    return {k: v - {b for a, b in KNOWN_CIRCLE_EDGES if a == k} for k, v in graph.items()}


def test_layers_point_down():
    bad = _upward(_graph())
    assert not bad, "imports pointing up the layers (see this test's docstring):\n" + "\n".join(
        f"  {a} -> {b}" for a, b in bad)


def test_no_import_circles():
    circles = _circles(_without_known(_graph()))
    assert not circles, "import circles:\n" + "\n".join("  " + " <-> ".join(sorted(c)) for c in circles)


def test_known_exceptions_are_still_there():
    # An exception that has been fixed is removed from the lists, so it cannot come back unseen.
    graph = _graph()
    gone = [e for e in KNOWN if e[1] not in graph.get(e[0], set())]
    assert not gone, f"fixed; remove from KNOWN: {gone}"
    circles = _circles(graph)
    gone_c = [e for e in KNOWN_CIRCLE_EDGES if not any(set(e) <= c for c in circles)]
    assert not gone_c, f"fixed; remove from KNOWN_CIRCLE_EDGES: {gone_c}"


@pytest.mark.parametrize("src, dst, fails", [
    ({"smplify.body.x": {"smplify.io.y"}}, None, True),         # body -> io points up
    ({"smplify.cli.x": {"smplify.body.y"}}, None, False),
    ({"smplify.detectors.x": {"smplify.fitting.y"}}, None, True),  # tier-mates kept apart
    ({"smplify.priors.x": {"smplify.body.y"}}, None, False),
])
def test_the_checks_catch_what_they_guard(src, dst, fails):
    assert bool(_upward(src)) is fails
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [frozenset({"a", "b", "c"})]
