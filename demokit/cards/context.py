"""Everything a data card says, gathered from a dataset's manifest and its ancestors (never from memory).

``card_context(manifest, audit)`` returns plain data (strings, numbers, lists of rows) for the template.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from demokit.cards.raw import raw_limitations
from demokit.layout import GROUPS, Layout
from demokit.lengths import length_summary
from demokit.manifest import Manifest
from demokit.manifest_types import (
    ONE_TASK,
    ExportManifest,
    MergeManifest,
    ReplayManifest,
    SourceManifest,
    SplitManifest,
    T,
    TrainingManifest,
    table_env_ids,
    typed,
)
from demokit.training.presets import horizon_note

_BIG_RESULTS = ("id_map", "episode_table", "layout", "dropped", "per_episode", "ids", "episodes_list")


def id_ranges(ids: list[int] | None, most: int = 40) -> str:
    """``0-24, 30, 32-40`` for a list of ids (in the given order, runs of consecutive ids collapsed)."""
    if not ids:
        return "none"
    parts: list[str] = []
    start = prev = int(ids[0])
    for i in [int(x) for x in ids[1:]] + [None]:
        if i is not None and i == prev + 1:
            prev = i
            continue
        parts.append(str(start) if start == prev else f"{start}-{prev}")
        if i is not None:
            start = prev = i
    shown = ", ".join(parts[:most])
    return shown + (f", … ({len(parts) - most} more runs)" if len(parts) > most else "")


def _compact(v: Any, limit: int = 160) -> str:
    s = json.dumps(v, sort_keys=True, default=str)
    return s if len(s) <= limit else s[: limit - 1] + "…"


def chain(m: Manifest) -> list[Manifest]:
    """The manifest and its ancestors, oldest first (how the data was made, step by step)."""
    return list(reversed([m, *m.ancestors()]))


def _step(m: Manifest) -> dict[str, Any]:
    results = {k: v for k, v in m.results.items() if k not in _BIG_RESULTS}
    return {
        "kind": m.kind,
        "command": m.command,
        "created_at": m.created_at,
        "inputs": [
            {"path": i.get("path", ""), "sha256": i.get("sha256", ""), "role": i.get("role", "")}
            for i in m.inputs
        ],
        "parameters": [(k, _compact(v)) for k, v in m.parameters.items() if k != "maniskill_replay"],
        "seeds": [(k, _compact(v)) for k, v in m.seeds.items()],
        "results": [(k, _compact(v)) for k, v in results.items()],
    }


def _sources(steps: list[Manifest]) -> list[dict[str, str]]:
    """Inputs no step of the chain produced: the original files, with their SHA-256."""
    produced = {o.get("sha256") for m in steps for o in m.outputs}
    seen, out = set(), []
    for m in steps:
        for i in m.inputs:
            key = (i.get("path"), i.get("sha256"))
            if i.get("sha256") in produced or key in seen:
                continue
            seen.add(key)
            out.append(
                {
                    "path": i.get("path", ""),
                    "sha256": i.get("sha256", ""),
                    "role": i.get("role", ""),
                    "step": m.kind,
                }
            )
    return out


def _layout_rows(lay: Layout) -> tuple[list[list[str]], list[list[str]]]:
    """(field rows, padded-dimension rows) of a layout."""
    fields = [[g, r, n, e] for g, r, n, e in lay.table()]
    pads = []
    for e in lay.env_ids:
        for g in GROUPS:
            dims = lay.padded_dims(e, g)
            if dims:
                pads.append([e, g, str(len(dims)), id_ranges(dims)])
    return fields, pads


def _dim_names(lay: Layout) -> dict[str, list[str]]:
    return {g: lay.dim_names(g) for g in GROUPS}


def _length_stats(lengths: list[int]) -> dict[str, Any]:
    s = length_summary(lengths)
    return s.pick("min", "median", "max", "mean", "total", digits=2) if s.count else {}


def card_context(m: Manifest, audit: dict[str, Any] | None = None, name: str = "") -> dict[str, Any]:
    steps = chain(m)
    export = _typed(m.find("export"), ExportManifest)
    replay = _typed(m.find("replay"), ReplayManifest)
    data = _data(m, export)
    layout = Layout.from_dict(data.layout) if data and isinstance(data.layout, dict) else None
    env_ids = table_env_ids(data.episode_table) if data else []
    env_ids = env_ids or (layout.env_ids if layout else _env_ids(steps))
    ctx: dict[str, Any] = {
        "name": name,
        "kind": m.kind,
        "steps": [_step(s) for s in steps],
        "sources": _sources(steps),
        "versions": sorted(m.versions.items()),
        "command": m.command,
        "paths": m.paths or "as recorded",
        "format": (export.format if export else None) or "maniskill",
        "env_ids": env_ids,
        "pad_to": layout.env_ids if layout else [],
        "repo_id": export.repo_id if export else "",
        "h5_name": _h5_name(m),
        "hold": _hold(export),
    }
    ctx.update(_what(data, replay, steps, env_ids))
    ctx["stats"] = _data_stats(data, steps)
    ctx.update(_layout_context(layout))
    ctx["normalization"] = {
        "choice": (export.stats if export else None) or "not applicable (no export)",
        "over": _compact(export.stats_over) if export and export.stats_over else "",
        "inputs": (export.stats_inputs or []) if export else [],
    }
    gen, expert = m.find("generation"), m.find("expert")
    ctx["generation"] = [(k, _compact(v)) for k, v in (gen.results.items() if gen else [])]
    ctx["expert"] = [(k, _compact(v)) for k, v in (expert.results.items() if expert else [])]
    ctx["replay"] = _replay(replay)
    ctx["merges"] = [_step(s) for s in steps if s.kind == "merge"]
    ctx["splits"] = [_split(s) for s in steps if s.kind == "split"]
    ctx["audit"] = _audit(audit)
    ctx["limitations"] = _limitations(ctx, steps, audit)
    return ctx


def _h5_name(m: Manifest) -> str:
    """The trajectory file's name in the dataset's folder (a raw file keeps its own name)."""
    if m.kind == "source":
        names = [Path(i["path"]).name for i in m.inputs if i.get("role") == "trajectory"]
        return names[0] if names else "trajectory.h5"
    return "trajectory.h5"


def _typed(m: Manifest | None, kind: type[T]) -> T | None:
    return kind.from_manifest(m) if m is not None else None


def _data(m: Manifest, export: ExportManifest | None) -> ExportManifest | None:
    """What the data holds: its export's results, or (a raw ManiSkill file) what the file says."""
    if export is not None or m.kind != "source":
        return export
    s = SourceManifest.from_manifest(m)
    return ExportManifest(
        episodes=s.episodes,
        frames=s.frames,
        control_mode=s.file_control_mode,
        obs_modes=s.obs_modes,
        episode_table=s.episode_table,
    )


def _what(
    data: ExportManifest | None, replay: ReplayManifest | None, steps: list[Manifest], env_ids: list[str]
) -> dict[str, Any]:
    """Control and observation modes, tasks, fps, cameras, rewards and time padding."""
    tp = data.time_padding if data else ""
    return {
        "control_mode": (data.control_mode if data else None)
        or (replay.control_mode if replay else None)
        or _control_mode(steps)
        or "unknown",
        "obs_mode": ", ".join(data.obs_modes if data else [])
        or (replay.obs_mode if replay else None)
        or "unknown",
        "tasks": sorted((e, t) for e, t in ((data.tasks if data else None) or {}).items() if e in env_ids),
        "fps": data.fps if data else None,
        "cameras": sorted(((data.cameras if data else None) or {}).items()),
        "camera_stats": "; ".join(n for n in (data.camera_storage, data.camera_stats) if n) if data else "",
        "reward": data.reward if data else "",
        "time_padding": sorted(tp.items()) if isinstance(tp, dict) else ([("rule", str(tp))] if tp else []),
    }


def _hold(export: ExportManifest | None) -> str:
    """The card's line on held frames (``export --hold N``), empty when the export holds none."""
    if not export or not export.hold:
        return ""
    return f"each episode ends with {export.hold} added frames (`--hold {export.hold}`): {export.hold_rule}"


def _data_stats(data: ExportManifest | None, steps: list[Manifest]) -> dict[str, Any]:

    table = (data.episode_table if data else None) or []
    lengths = [int(r.get("length", 0)) for r in table]
    succ = [r.get("success") for r in table if r.get("success") is not None]
    seeds = {int(r["episode_seed"]) for r in table if isinstance(r.get("episode_seed"), int)}
    return {
        "episodes": data.episodes if data else (len(table) or _episodes(steps)),
        "distinct_episodes": data.distinct_episodes if data else None,
        "frames": data.frames if data else (sum(lengths) if lengths else None),
        "lengths": _length_stats(lengths),
        "horizon_note": horizon_note(lengths),
        "success_rate": (f"{sum(map(bool, succ)) / len(succ):.1%}" if succ else "unknown"),
        "seeds": id_ranges(sorted(seeds)),
        "ids": id_ranges([int(r["episode_id"]) for r in table if "episode_id" in r], most=10_000),
    }


def _layout_context(layout: Layout | None) -> dict[str, Any]:
    if layout is None:
        return dict(
            layout_fields=[], layout_pads=[], layout_sizes=[], layout_align="", action_dims=[], dim_names=[]
        ) | {"n_padded": 0}
    fields, pads = _layout_rows(layout)
    return {
        "layout_fields": fields,
        "layout_pads": pads,
        "layout_sizes": [(g, layout.sizes[g]) for g in GROUPS],
        "layout_align": layout.align,
        "action_dims": sorted(layout.action_dims.items()),
        "dim_names": [(g, ", ".join(n)) for g, n in _dim_names(layout).items()],
        "n_padded": sum(int(r[2]) for r in pads),
    }


def _replay(replay: ReplayManifest | None) -> dict[str, Any] | None:
    if replay is None:
        return None
    dropped = replay.dropped
    return {
        "from": f"{replay.source_control_mode or '?'} / {replay.source_obs_mode or '?'}",
        "to": f"{replay.control_mode or '?'} / {replay.obs_mode or '?'}",
        "episodes_in": replay.episodes_in,
        "converted": replay.converted,
        "dropped": len(dropped or []) if isinstance(dropped, list) else dropped,
        "dropped_reasons": _reasons(dropped),
        "lengths_before": _compact(replay.lengths_before or {}),
        "lengths_after": _compact(replay.lengths_after or {}),
        "lengthened": replay.lengthened,
        "shortened": replay.shortened,
        "tool": (replay.maniskill_replay or {}).get("entry", ""),
    }


def _env_ids(steps: list[Manifest]) -> list[str]:
    """The tasks the steps name (oldest first): each step's env, a training run's, an export's layout."""
    ids: list[str] = []
    for t in map(typed, steps):
        if isinstance(t, ONE_TASK):
            named = [t.env_id] if t.env_id else []
        elif isinstance(t, TrainingManifest | ExportManifest):
            named = t.env_ids if isinstance(t, TrainingManifest) else t.pad_to
        else:
            named = []
        ids.extend(e for e in named or [] if e not in ids)
    return ids


def _control_mode(steps: list[Manifest]) -> str | None:
    """The control mode of the nearest step that ran one (a generation, replay, run or evaluation)."""
    for t in map(typed, reversed(steps)):
        if isinstance(t, (*ONE_TASK, TrainingManifest)) and t.control_mode:
            return t.control_mode
    return None


def _episodes(steps: list[Manifest]) -> int | None:
    """The episode count of the nearest step that wrote episodes (a split, merge, export or file)."""
    for t in map(typed, reversed(steps)):
        if isinstance(t, SplitManifest | MergeManifest | ExportManifest | SourceManifest):
            return t.episodes
    return None


def _reasons(dropped: Any) -> str:
    if not isinstance(dropped, list) or not dropped:
        return ""
    counts: dict[str, int] = {}
    for d in dropped:
        k = str(d.get("reason_code") or d.get("reason") or "unknown") if isinstance(d, dict) else str(d)
        counts[k] = counts.get(k, 0) + 1
    return ", ".join(f"{k}: {v}" for k, v in sorted(counts.items()))


def _split(s: Manifest) -> dict[str, Any]:
    ids = SplitManifest.from_manifest(s).ids
    return {
        "parameters": [(k, _compact(v)) for k, v in s.parameters.items()],
        "seeds": [(k, _compact(v)) for k, v in s.seeds.items()],
        "results": [(k, _compact(v)) for k, v in s.results.items() if k not in ("ids", "episode_ids")],
        "ids": id_ranges(ids if isinstance(ids, list) else [], most=10_000),
        "n": len(ids) if isinstance(ids, list) else None,
        "command": s.command,
    }


def _audit(report: dict[str, Any] | None) -> dict[str, Any] | None:
    """Counts per severity and per check, and one line per check that found something."""
    if not report:
        return None
    findings = report.get("findings", [])
    lines = []
    for check in dict.fromkeys(f.get("check") for f in findings):
        found = [f for f in findings if f.get("check") == check]
        eps = sorted({int(e) for f in found for e in f.get("episodes", [])})
        sev = ", ".join(dict.fromkeys(f.get("severity", "") for f in found))
        lines.append(
            f"{check} ({sev}): {len(found)} finding(s), episodes {id_ranges(eps, most=12)}; "
            f"e.g. {found[0].get('message', '')}"
        )
    return {
        "counts": [(k, (report.get("counts") or {}).get(k, 0)) for k in ("error", "warning", "info")],
        "by_check": [(k, v) for k, v in (report.get("by_check") or {}).items()],
        "lines": lines,
        "more": 0,
        "episodes": report.get("episodes"),
        "checks": ", ".join(report.get("checks", [])),
    }


def _limitations(ctx: dict[str, Any], steps: list[Manifest], audit: dict[str, Any] | None) -> list[str]:
    out = ["Simulated data (ManiSkill3, CPU PhysX); no real-robot transfer is claimed."]
    lengths = ctx["stats"]["lengths"]
    limit = (audit or {}).get("step_limit")
    over = ((audit or {}).get("by_check") or {}).get("step_limit", 0)
    if lengths and limit and over:
        out.append(
            f"{over} episodes run longer than the env's step limit of {limit} (up to {lengths['max']} steps): "
            "evaluation with that limit truncates behaviour seen in training."
        )
    elif lengths and not audit:
        out.append(
            f"Episodes run up to {lengths['max']} steps: compare with the step limit you evaluate with "
            "(`demokit audit` reports episodes past the env's limit)."
        )
    if ctx["stats"]["horizon_note"]:
        out.append(ctx["stats"]["horizon_note"][0].upper() + ctx["stats"]["horizon_note"][1:] + ".")
    if ctx["n_padded"]:
        out.append(
            f"{ctx['n_padded']} state dimensions are zero padding for some task (see the layout): "
            "a policy must be evaluated with the same layout."
        )
    if ctx["reward"] and "sparse" in str(ctx["reward"]):
        out.append(f"Rewards: {ctx['reward']}.")
    if ctx["replay"] and ctx["replay"].get("dropped"):
        out.append(
            f"{ctx['replay']['dropped']} source episodes did not survive conversion to "
            f"{ctx['replay']['to']} ({ctx['replay']['dropped_reasons']})."
        )
    if audit:
        c = dict(audit.get("counts") or {})
        if c.get("error"):
            out.append(f"The audit reports {c['error']} error-level findings (see the audit summary).")
    if not ctx["cameras"]:
        out.append("No camera observations: state-based policies only.")
    if steps and steps[-1].kind == "source":
        out.extend(raw_limitations(steps[-1]))
    return out
