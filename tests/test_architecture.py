"""The code's own rules, checked on its source: which package may import which, no import
cycles inside a package, no private names borrowed across modules.

The arrows (README, "What is in the box"): skills imports nothing of ours; robots and mpm may
import skills; perception may import skills and mpm (Real2Sim fills an mpm scene, Sim2Real
renders one); hw_bridge may import skills and robots (a plan becomes joint targets);
repeat_feeding may import everything; nothing imports repeat_feeding. Imports inside functions
count as much as those at the top of a module.
"""
from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

ALLOWED: dict[str, frozenset[str]] = {
    "skills": frozenset(),
    "robots": frozenset({"skills"}),
    "mpm": frozenset({"skills"}),
    "perception": frozenset({"skills", "mpm"}),
    "hw_bridge": frozenset({"skills", "robots"}),
    "repeat_feeding": frozenset({"skills", "robots", "mpm", "perception", "hw_bridge"}),
}
PACKAGES = tuple(ALLOWED)


@dataclass(frozen=True)
class Edge:
    """One import: module ``src`` (file ``path``, line ``line``) imports module ``dst``, and
    ``names`` from it."""

    src: str
    dst: str
    path: str
    line: int
    names: tuple[str, ...]


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = f.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The project module a dotted import name lands in (a package, a module, or None)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _edges() -> list[Edge]:
    edges = []
    for mod, path in MODULES.items():
        package_path = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
        rel = str(path.relative_to(ROOT))
        for node in ast.walk(ast.parse(path.read_text(), filename=rel)):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if (dst := _resolve(a.name)) is not None:
                        edges.append(Edge(mod, dst, rel, node.lineno, ()))
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package_path[: len(package_path) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                for a in node.names:
                    # "from pkg import module" imports the module; "from module import name" a name.
                    sub = _resolve(f"{target}.{a.name}")
                    if sub is not None and sub == f"{target}.{a.name}":
                        edges.append(Edge(mod, sub, rel, node.lineno, ()))
                    elif (dst := _resolve(target)) is not None:
                        edges.append(Edge(mod, dst, rel, node.lineno, (a.name,)))
    return edges


EDGES = _edges()


def test_the_scan_sees_the_code():
    assert {"skills.plan", "robots.validate", "mpm.scene", "perception.segment", "hw_bridge.streamer",
            "repeat_feeding.pipeline"} <= set(MODULES)
    assert any(e.src == "repeat_feeding.pipeline" and e.dst.startswith("perception") for e in EDGES)


def test_packages_import_only_downward():
    bad = [e for e in EDGES
           if (a := e.src.split(".")[0]) != (b := e.dst.split(".")[0]) and b not in ALLOWED[a]]
    assert not bad, "imports against the arrows:\n" + "\n".join(
        f"  {e.path}:{e.line}: {e.src} imports {e.dst} ({e.src.split('.')[0]} may import: "
        f"{', '.join(sorted(ALLOWED[e.src.split('.')[0]])) or 'nothing of ours'})" for e in bad)


def test_no_import_cycles_inside_a_package():
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for e in EDGES:
        same_package = e.src.split(".")[0] == e.dst.split(".")[0]
        # A module importing its own package's __init__ (for a re-exported name) is not a cycle
        # between modules.
        if same_package and e.src != e.dst and not e.src.startswith(e.dst + "."):
            graph[e.src].add(e.dst)
    cycles = _cycles(graph)
    assert not cycles, "modules that import each other in a circle:\n" + "\n".join(
        "  " + " -> ".join(c + [c[0]]) for c in cycles)


def test_no_private_names_across_modules():
    bad = [e for e in EDGES for n in e.names
           if n.startswith("_") and not n.startswith("__") and e.src != e.dst]
    assert not bad, "private names imported from another module (make them public or move them):\n" + "\n".join(
        f"  {e.path}:{e.line}: {e.src} imports {[n for n in e.names if n.startswith('_')]} from {e.dst}" for e in bad)


def test_the_checks_catch_what_they_should():
    # Fed a made-up graph, the cycle finder reports the circle and nothing else.
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each as a sorted list."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found
