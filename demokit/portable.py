"""Paths in what demokit writes (manifests, cards), made portable: no absolute path of the building machine.

A path inside the workspace is written relative to the workspace root; outside a workspace, relative to the
folder that holds the dataset. A path that shares no folder but ``/`` with that base (a shared fixtures
folder, another disk) keeps only its last components after ``…/``: a file's identity is its SHA-256, which
the manifest records beside it. Paths inside an output's temporary sibling (``.NAME.tmp-PID``, see
demokit.atomic) are written as the final ``NAME``.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shlex
from pathlib import Path
from typing import Any

from demokit.manifest import Manifest, dumps_readable
from demokit.workspace import enclosing_workspace, working_dir

WORKSPACE_BASE = "relative to the workspace root"
DATASET_BASE = "relative to the folder that holds the dataset"
KEPT_PARTS = 3  # of a path outside the base: PushCube-v1/motionplanning/trajectory.h5

_TMP_PART = re.compile(r"^\.(?P<name>.+)\.(?:tmp|old)-\d+$")
# an absolute path inside a text: "/" not preceded by a word, a dot, a slash, a colon (URLs) or "~"
_ABS_IN_TEXT = re.compile(r"(?<![\w.~/:\\-])(?:/[\w.+@%,=-]+)+/?")


def _final(path: Path) -> Path:
    """``path`` with every temporary-sibling component replaced by the name it is renamed to."""
    parts = [m.group("name") if (m := _TMP_PART.match(p)) else p for p in path.parts]
    return Path(*parts) if parts else path


@dataclasses.dataclass(frozen=True)
class PathBase:
    """The folder that paths are written relative to, and what it is."""

    root: Path
    kind: str  # WORKSPACE_BASE or DATASET_BASE
    cwd: Path

    def rel(self, path: str | Path) -> str:
        """``path`` (absolute, or relative to the working directory) as written in a portable file."""
        q = Path(os.path.normpath(self.cwd / _final(Path(path))))
        for cand in dict.fromkeys((q, _final(Path(os.path.realpath(q))))):
            for root in dict.fromkeys((self.root, Path(os.path.realpath(self.root)))):
                if cand == root or root in cand.parents:
                    return cand.relative_to(root).as_posix() or "."
        if os.path.commonpath([q, self.root]) != "/":
            return os.path.relpath(q, self.root)
        home = Path.home()
        if home != Path("/") and home in q.parents:
            return "~/" + q.relative_to(home).as_posix()
        return "…/" + "/".join(q.parts[-KEPT_PARTS:])

    def text(self, s: str) -> str:
        """``s`` with each absolute path of this machine in it made portable."""
        if "/" not in s:
            return s
        return _ABS_IN_TEXT.sub(lambda m: self._maybe(m.group(0)), s)

    def _maybe(self, found: str) -> str:
        first = found.split("/")[1]
        if not first or not os.path.exists("/" + first):
            return found  # not a path of this machine ("/s" in "frames/s" is not matched anyway)
        return self.rel(found.rstrip("/")) + ("/" if found.endswith("/") and len(found) > 1 else "")

    def command(self, cmd: str, typed_here: bool = False) -> str:
        """A recorded command line with its path arguments relative to the base (retyped from there).

        ``typed_here``: the command ran in this process, so its relative paths are relative to the working
        directory and are re-based too (a parent's recorded command is already portable)."""
        try:
            tokens = shlex.split(cmd)
        except ValueError:
            return self.text(cmd)
        if not tokens:
            return cmd
        out, prev = [tokens[0]], tokens[0]  # the program (``demokit``) is a name, never a path to re-base
        for tok in tokens[1:]:
            opt, eq, val = tok.partition("=") if tok.startswith("--") else ("", "", tok)
            out.append(opt + eq + self._arg(val, prev if not eq else opt, typed_here))
            prev = tok
        return shlex.join(out)

    def _arg(self, val: str, option: str, typed_here: bool) -> str:
        if os.path.isabs(val):
            return self.rel(val)
        if not typed_here or self.cwd == self.root or not val or val.startswith("-"):
            return val
        if option == "--out" or os.path.exists(self.cwd / val):
            return self.rel(val)
        return val

    def tree(self, obj: Any, key: str = "") -> Any:
        """A copy of a JSON-like tree with every path made portable (``command`` values as commands)."""
        if isinstance(obj, str):
            return self.command(obj) if key == "command" else self.text(obj)
        if isinstance(obj, dict):
            return {self.text(str(k)): self.tree(v, str(k)) for k, v in obj.items()}
        if isinstance(obj, list | tuple):
            return [self.tree(v) for v in obj]
        if isinstance(obj, Path):
            return self.text(str(obj))
        return obj


def base_for(dataset: Path | str) -> PathBase:
    """The base of the files written in ``dataset`` (a folder, possibly still a temporary sibling)."""
    cwd = working_dir()
    final = _final(Path(os.path.normpath(cwd / Path(dataset))))
    start = final.parent
    while not start.exists() and start != start.parent:
        start = start.parent
    ws = enclosing_workspace(start)
    if ws is not None:
        return PathBase(Path(ws.root), WORKSPACE_BASE, cwd)
    return PathBase(final.parent, DATASET_BASE, cwd)


def write_manifest(manifest: Manifest, path: Path | str) -> Path:
    """Write ``manifest`` to ``path`` with its paths portable (relative to the workspace, or to the folder
    holding the dataset ``path`` is written in; SHA-256 stays the inputs' identity). Its command is the one
    that started the job writing it, in this process's working folder (its relative paths are re-based);
    its parents' commands are portable already."""
    path = Path(path)
    base = base_for(path.parent)
    data = base.tree(manifest.as_parent())
    data["command"] = base.command(manifest.command, typed_here=True)
    data["paths"] = base.kind
    path.write_text(dumps_readable(data) + "\n")
    return path
