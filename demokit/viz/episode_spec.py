"""``--episodes SPEC``: ids and ranges, e.g. ``0-9,12,20-24``."""

from __future__ import annotations

from demokit.errors import BadInput


def parse_episodes(spec: str) -> list[int]:
    """Episode ids named by ``spec`` in the order given (duplicates dropped)."""
    out: list[int] = []
    for part in (p.strip() for p in spec.split(",")):
        if not part:
            continue
        try:
            if "-" in part[1:]:
                a, b = part.split("-", 1) if not part.startswith("-") else (part, "")
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise BadInput(f"`spec` {spec!r}: {part!r} is not an id or a range like 0-9") from None
    if not out:
        raise BadInput(f"`spec` {spec!r}: names no episode")
    return list(dict.fromkeys(out))


def select(available: list[int], spec: str | None) -> list[int]:
    """The ids of ``spec`` that exist (BadInput naming the first one that does not)."""
    if spec is None:
        return list(available)
    want = parse_episodes(spec)
    have = set(available)
    missing = [i for i in want if i not in have]
    if missing:
        raise BadInput(f"`spec`: no episode {missing[0]} in this dataset ({len(available)} episodes)")
    return want
