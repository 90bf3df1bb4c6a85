"""The import graph of ``demokit/`` has no circle: every import counts, the ones inside functions too.

Each module is parsed with ``ast``: ``import a.b``, ``from a import b`` (``a.b`` where ``b`` is a submodule
of ``a``, else ``a``) and relative imports (resolved against the importing module's package). A package's
``__init__.py`` is the node of the package's own name.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "demokit"


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules(package: Path = PACKAGE) -> dict[str, Path]:
    """Every module of the package by its dotted name."""
    return {module_name(p, package.parent): p for p in sorted(package.rglob("*.py"))}


def _package_of(name: str, path: Path) -> str:
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


def imported(name: str, path: Path, known: set[str]) -> set[str]:
    """The package's modules that module ``name`` (at ``path``) imports anywhere in its code."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = _package_of(name, path).split(".")
                up = pkg[: len(pkg) - (node.level - 1)]
                base = ".".join([*up, *([base] if base else [])])
            subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in known]
            targets = subs if len(subs) == len(node.names) else [base, *subs]
        else:
            continue
        found |= {_nearest(t, known) for t in targets} - {None, name}
    return found


def _nearest(target: str, known: set[str]) -> str | None:
    """``target`` or the closest package above it that is a module of ours (``a.b.c`` -> ``a.b``)."""
    parts = target.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in known:
            return cand
        parts.pop()
    return None


def import_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    mods = modules(package)
    known = set(mods)
    return {name: imported(name, path, known) for name, path in mods.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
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


def _describe(circle: list[str], graph: dict[str, set[str]]) -> str:
    ties = [f"{a} -> {b}" for a in circle for b in sorted(graph[a]) if b in circle]
    return f"{len(circle)} modules: " + "; ".join(ties)


def test_the_import_graph_has_no_circle():
    graph = import_graph()
    found = circles(graph)
    assert not found, "import circles:\n" + "\n".join(_describe(c, graph) for c in found)


def test_the_check_sees_a_circle(tmp_path):
    pkg = tmp_path / "demokit"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from demokit.sub import b\n")
    (pkg / "sub" / "b.py").write_text("from .. import c\n")
    (pkg / "c.py").write_text("import demokit.a\n")
    (pkg / "d.py").write_text("from demokit.sub.b import x\n")
    known = set(modules(pkg))
    assert known == {"demokit", "demokit.sub", "demokit.a", "demokit.sub.b", "demokit.c", "demokit.d"}
    graph = {n: imported(n, p, known) for n, p in modules(pkg).items()}
    assert graph["demokit.a"] == {"demokit.sub.b"}
    assert graph["demokit.sub.b"] == {"demokit.c"}
    assert graph["demokit.d"] == {"demokit.sub.b"}
    assert circles(graph) == [["demokit.a", "demokit.c", "demokit.sub.b"]]
