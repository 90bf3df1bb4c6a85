"""The layers of ARCHITECTURE.md, checked: library modules never import the CLI's libraries (click, rich) or
the CLI's helpers; only demokit/commands/, demokit/cli.py and demokit/cli_util.py do."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "demokit"
CLI_ONLY = ("click", "rich", "demokit.cli_util", "demokit.commands", "demokit.cli")


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _is_cli(path: Path) -> bool:
    rel = path.relative_to(PACKAGE).as_posix()
    return rel.startswith("commands/") or rel in ("cli.py", "cli_util.py", "__main__.py")


def test_library_modules_do_not_import_the_cli():
    offenders = {
        path.relative_to(PACKAGE).as_posix(): sorted(
            n for n in _imports(path) if any(n == c or n.startswith(c + ".") for c in CLI_ONLY)
        )
        for path in PACKAGE.rglob("*.py")
        if not _is_cli(path)
    }
    offenders = {k: v for k, v in offenders.items() if v}
    assert offenders == {}, f"library modules importing CLI code: {offenders}"


def test_the_check_sees_an_offender(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("def f():\n    import click\n    from demokit.cli_util import summary\n")
    assert _imports(bad) == {"click", "demokit.cli_util"}


EXECUTION_MAY_IMPORT = ("demokit.errors", "demokit.pool", "demokit.execution")


def test_the_execution_layer_imports_nothing_of_the_domain():
    """``demokit/execution/`` is on the ground floor: demokit's error types and worker pool, nothing else."""
    offenders = {
        path.name: sorted(
            n
            for n in _imports(path)
            if n.startswith("demokit")
            and not any(n == m or n.startswith(m + ".") for m in EXECUTION_MAY_IMPORT)
        )
        for path in (PACKAGE / "execution").glob("*.py")
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def _logic_in_init(path: Path) -> list[str]:
    """What an ``__init__.py`` holds beyond its docstring, imports, ``__all__`` and ``__version__``."""
    out = []
    for i, node in enumerate(ast.parse(path.read_text()).body):
        if isinstance(node, ast.Import | ast.ImportFrom):
            continue
        if i == 0 and isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            continue  # the docstring
        targets = node.targets if isinstance(node, ast.Assign) else []
        if [getattr(t, "id", None) for t in targets] in (["__all__"], ["__version__"]):
            continue
        out.append(f"line {node.lineno}: {type(node).__name__}")
    return out


def test_package_inits_only_hand_names_on():
    """A package's ``__init__.py`` hands names on (at most 60 lines); its logic lives in named modules."""
    offenders = {}
    for path in PACKAGE.rglob("__init__.py"):
        lines = len(path.read_text().splitlines())
        found = _logic_in_init(path) + ([f"{lines} lines"] if lines > 60 else [])
        if found:
            offenders[path.relative_to(PACKAGE).as_posix()] = found
    assert offenders == {}, f"__init__.py files holding logic: {offenders}"


def test_every_subpackage_has_its_test_folder():
    """tests/ mirrors the package: each subpackage of demokit/ has tests/<subpackage>/ holding tests."""
    tests = PACKAGE.parent / "tests"
    subpackages = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
    lacking = [name for name in subpackages if not list((tests / name).glob("test_*.py"))]
    assert subpackages and lacking == [], f"no tests/<name>/test_*.py for: {lacking}"
