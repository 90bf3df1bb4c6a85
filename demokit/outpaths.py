"""Output path checks of the output guard (demokit.outguard): printable, UTF-8, and apart from the inputs."""

from __future__ import annotations

import os
from collections.abc import Iterable
from itertools import combinations
from pathlib import Path

from demokit.errors import BadInput

PathLike = Path | str


def printable(text: str) -> str:
    """``text`` with every character that is not printable (a newline, a tab, an escape) as its escape."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def shown(path: PathLike) -> str:
    """``path`` as printable text on one line: as it is, or quoted with escapes where it holds a character
    that is not printable (a newline in a folder name must not split a message); bytes that are not UTF-8
    as ``\\xff`` escapes."""
    text = os.fsencode(path).decode("utf-8", "backslashreplace")
    if text.isprintable():
        return text
    return "'" + printable(text).replace("'", "\\'") + "'"


def one_line(text: str, paths: Iterable[PathLike] = ()) -> str:
    """A message on one printable line: each of ``paths`` (and its folders) that holds a character that is
    not printable quoted as ``shown`` does, then every run of white space (library messages sometimes span
    lines) as one space. The CLI prints every error and summary line through it."""
    raw = {str(p) for p in paths if str(p) and not str(p).isprintable()}
    for p in list(raw):
        raw |= {str(q) for q in Path(p).parents if not str(q).isprintable()}
    for p in sorted(raw, key=len, reverse=True):
        text = text.replace(p, shown(p))
    return " ".join(text.split())


def check_path_text(out: PathLike) -> None:
    """Refuse an output path that is not valid UTF-8 (it could not be recorded in a manifest)."""
    try:
        str(out).encode("utf-8")
    except UnicodeEncodeError:
        raise BadInput(f"`out` {shown(out)}: the path is not valid UTF-8; choose a UTF-8 name") from None


def real_path(p: PathLike) -> Path:
    return Path(os.path.realpath(os.fspath(p)))


def _with_companions(inputs: Iterable[PathLike | None]) -> list[Path]:
    """The inputs, with a ManiSkill ``.h5``'s ``.json`` (and the reverse)."""
    found: list[Path] = []
    for i in inputs:
        if i is None or str(i) == "":
            continue
        p = Path(i)
        found.append(p)
        if p.suffix in (".h5", ".json"):
            found.append(p.with_suffix(".json" if p.suffix == ".h5" else ".h5"))
    return found


def _overlap(a: Path, b: Path) -> str | None:
    if a == b:
        return "is"
    if b in a.parents:
        return "lies inside"
    if a in b.parents:
        return "contains"
    return None


def check_disjoint(
    outputs: Iterable[PathLike | None], inputs: Iterable[PathLike | None], allow: Iterable[PathLike] = ()
) -> None:
    """Refuse an output that is, contains or lies inside an input, or overlaps another output.

    ``allow``: outputs that may lie inside an input folder by design (a dataset's own README.md card).
    """
    outs = [Path(o) for o in outputs if o is not None and str(o) != ""]
    allowed = {real_path(a) for a in allow}
    ins = [(i, real_path(i)) for i in _with_companions(inputs)]
    for o in outs:
        ro = real_path(o)
        for i, ri in ins:
            how = _overlap(ro, ri)
            if how and not (how == "lies inside" and ro in allowed):
                raise BadInput(
                    f"`out` {shown(o)}: {how} the input {shown(i)}; choose another output "
                    "(demokit never writes into or over an input, even with `force`)"
                )
    for a, b in combinations(outs, 2):
        how = _overlap(real_path(a), real_path(b))
        if how:
            raise BadInput(f"{shown(a)} {how} {shown(b)}: two outputs of one command must be apart")
