"""The layers of ARCHITECTURE.md, checked: library modules never import the CLI's libraries (click, rich) or
the CLI's helpers; only demokit/commands/, demokit/cli.py and demokit/cli_util.py do. Only the resolve layer
(demokit/resolve/), the workspace module and the CLI find the workspace or read the working folder, and only the
commands and the pipeline call the resolve layer."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "demokit"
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


EXECUTION_MAY_IMPORT = ("demokit.errors", "demokit.envvars", "demokit.pool", "demokit.execution")


def test_the_execution_layer_imports_nothing_of_the_domain():
    """``demokit/execution/`` is on the ground floor: demokit's error types, environment variables and worker
    pool, nothing else."""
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


# --- the resolve layer ----------------------------------------------------------------------------------
# Finding the workspace and reading the working folder is the resolve layer's (and the workspace module's, and
# the CLI's): below it, jobs take explicit paths and values.
MAY_FIND_THE_WORKSPACE = ("resolve/", "commands/", "workspace.py", "cli.py", "cli_util.py", "__main__.py")
# and any ``.cwd()`` (Path.cwd(), pathlib.Path.cwd()); workspace.py's own lookups of the working folder too
LOOKUPS = ("find_workspace", "require_workspace", "working_dir", "getcwd", "getcwdb")
# portable.py re-bases the relative paths of the command line a manifest records: they are the working folder's
EXCEPTIONS = {"portable.py": {"working_dir"}}
MAY_CALL_RESOLVE = ("resolve/", "commands/", "pipeline/", "cli.py", "cli_util.py", "__main__.py")


def _workspace_lookups(path: Path) -> list[tuple[str, str]]:
    """(name, where) of each call of ``find_workspace``, ``Path.cwd()``, ``os.getcwd()`` and the like (however
    imported), and of each import of one by name."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            found += [
                (a.name, f"line {node.lineno}: import {a.name}") for a in node.names if a.name in LOOKUPS
            ]
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
        if name in LOOKUPS or (name == "cwd" and isinstance(f, ast.Attribute)):
            found.append((name, f"line {node.lineno}: {ast.unparse(f)}()"))
    return found


def _allowed(path: Path, prefixes: tuple[str, ...]) -> bool:
    rel = path.relative_to(PACKAGE).as_posix()
    return any(rel.startswith(p) if p.endswith("/") else rel == p for p in prefixes)


def test_only_the_resolve_layer_finds_the_workspace():
    """No library module below the resolve layer calls ``find_workspace``, ``Path.cwd()`` or ``os.getcwd()``."""
    offenders = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).as_posix()
        if not _allowed(path, MAY_FIND_THE_WORKSPACE):
            found = [w for name, w in _workspace_lookups(path) if name not in EXCEPTIONS.get(rel, ())]
            if found:
                offenders[rel] = found
    assert offenders == {}, f"library modules finding the workspace or the working folder: {offenders}"


def test_the_lookup_check_sees_an_offender(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text(
        "import os\nfrom os import getcwd\nfrom pathlib import Path\nfrom demokit import workspace\n"
        "a = workspace.find_workspace(p)\nb = Path.cwd()\nc = os.getcwd()\nd = getcwd()\ne = Path.cwd\n"
    )
    assert [w for _, w in _workspace_lookups(bad)] == [
        "line 2: import getcwd",
        "line 5: workspace.find_workspace()",
        "line 6: Path.cwd()",
        "line 7: os.getcwd()",
        "line 8: getcwd()",
    ]


def _imported_names(path: Path) -> set[str]:
    """``_imports`` plus ``a.b`` for each ``from a import b``."""
    names = _imports(path)
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


def test_only_the_commands_and_the_pipeline_call_the_resolve_layer():
    offenders = {
        path.relative_to(PACKAGE).as_posix(): sorted(
            n for n in _imported_names(path) if n == "demokit.resolve" or n.startswith("demokit.resolve.")
        )
        for path in PACKAGE.rglob("*.py")
        if not _allowed(path, MAY_CALL_RESOLVE)
    }
    offenders = {k: v for k, v in offenders.items() if v}
    assert offenders == {}, f"modules below the resolve layer importing it: {offenders}"


def _demokit_variables(path: Path) -> list[str]:
    """Each string that names a ``DEMOKIT_*`` environment variable (docstrings aside), with its line."""
    tree = ast.parse(path.read_text())
    docs = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
        and node.body and isinstance(node.body[0], ast.Expr) and isinstance(node.body[0].value, ast.Constant)
    }  # fmt: skip
    return [
        f"line {n.lineno}: {n.value}"
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value.startswith("DEMOKIT_")
        and id(n) not in docs
    ]  # fmt: skip


def test_environment_variables_are_read_in_one_module():
    """Every DEMOKIT_* variable is named (read, set or passed on) in demokit/envvars.py only."""
    offenders = {
        path.relative_to(PACKAGE).as_posix(): found
        for path in PACKAGE.rglob("*.py")
        if path.name != "envvars.py" and (found := _demokit_variables(path))
    }
    assert offenders == {}, f"DEMOKIT_* variables named outside demokit/envvars.py: {offenders}"


def test_the_variable_check_sees_an_offender(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text('"""DEMOKIT_CACHE in a docstring is fine."""\nimport os\nx = os.environ.get("DEMOKIT_CACHE")\n')
    assert _demokit_variables(bad) == ["line 3: DEMOKIT_CACHE"]
