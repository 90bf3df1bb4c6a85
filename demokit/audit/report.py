"""Run every check over a dataset and collect an audit report (JSON-ready dict)."""

from __future__ import annotations

import dataclasses
from collections import Counter
from pathlib import Path
from typing import Any

import demokit.audit.checks as C
from demokit.action_spec import ActionSpec
from demokit.audit.demonstrators import DemonstratorStats, demonstrator_stats
from demokit.audit.findings import SEVERITIES, Finding
from demokit.dataset_view import DatasetView, EpisodeView
from demokit.errors import BadInput
from demokit.integrity import manifest_problems
from demokit.manifest import Manifest
from demokit.progress import progress

REPORT_KIND = "demokit-audit"


@dataclasses.dataclass
class AuditReport:
    path: str
    format: str
    env_id: str
    control_mode: str
    episodes: int
    step_limit: int | None
    config: dict[str, Any]
    findings: list[Finding]
    checks: list[str]
    replay: dict[str, Any] | None = None
    manifest: dict[str, Any] | None = None
    demonstrator: DemonstratorStats | None = None  # what ``merge`` and ``export`` compare between sources

    def counts(self) -> dict[str, int]:
        c = Counter(f.severity for f in self.findings)
        return {s: c.get(s, 0) for s in SEVERITIES}

    def by_check(self) -> dict[str, int]:
        c = Counter(f.check for f in self.findings)
        return {k: c.get(k, 0) for k in self.checks}

    @property
    def has_errors(self) -> bool:
        return any(f.severity == "error" for f in self.findings)

    def of(self, check: str) -> list[Finding]:
        return [f for f in self.findings if f.check == check]

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": REPORT_KIND,
            "path": self.path,
            "format": self.format,
            "env_id": self.env_id,
            "control_mode": self.control_mode,
            "episodes": self.episodes,
            "step_limit": self.step_limit,
            "checks": self.checks,
            "config": self.config,
            "counts": self.counts(),
            "by_check": self.by_check(),
            "findings": [f.to_dict() for f in self.findings],
            "replay": self.replay,
            "manifest": self.manifest,
            "demonstrator": self.demonstrator.to_dict() if self.demonstrator is not None else None,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> AuditReport:
        if d.get("kind") != REPORT_KIND:
            raise BadInput("not a demokit audit report")
        return cls(
            path=d["path"],
            format=d.get("format", ""),
            env_id=d.get("env_id", ""),
            control_mode=d.get("control_mode", ""),
            episodes=int(d.get("episodes", 0)),
            step_limit=d.get("step_limit"),
            config=d.get("config", {}),
            findings=[Finding.from_dict(f) for f in d.get("findings", [])],
            checks=list(d.get("checks", [])),
            replay=d.get("replay"),
            manifest=d.get("manifest"),
            demonstrator=DemonstratorStats.from_dict(d["demonstrator"]) if d.get("demonstrator") else None,
        )


def _light(ep: EpisodeView) -> EpisodeView:
    """Keep what the dataset-level checks need; drop camera frames."""
    ep.images = {}
    return ep


def audit_views(
    view: DatasetView,
    eps: list[EpisodeView],
    config: C.AuditConfig | None = None,
    replay: bool = False,
    step_limit: int | None = None,
) -> AuditReport:
    """Every check over episodes already read from ``view`` (viz reuses them for its finding logs)."""
    cfg = config or C.AuditConfig()
    limit = step_limit if step_limit is not None else view.max_episode_steps
    spec = _spec(view, eps)
    findings: list[Finding] = []
    thresh = C.jump_thresholds(eps, spec, cfg)
    for e in eps:
        findings += C.check_nan(e)
        findings += C.check_step_limit(e, limit)
        findings += C.check_short(e, cfg.horizon)
        findings += C.check_success(e)
        findings += C.check_idle(e, spec, cfg)
        findings += C.check_saturated(e, spec, cfg)
        findings += C.check_action_jump(e, spec, thresh)
        findings += C.check_gripper_chatter(e, spec, cfg)
    findings += C.check_median_short(eps, cfg.horizon)
    findings += C.check_length_outliers(eps, cfg)
    findings += C.check_constant_dims(eps)
    findings += C.check_duplicate_seeds(eps)
    findings += C.check_duplicate_data(eps)
    names = [c for c in C.CHECKS if c != "replay_drift"]
    replay_summary = None
    if replay:
        drift_findings, replay_summary = _replay_check(view, eps, cfg)
        findings += drift_findings
        names.append("replay_drift")
    order = {c: i for i, c in enumerate(C.CHECKS)}
    findings.sort(key=lambda f: (order[f.check], f.episodes, f.start if f.start is not None else -1))
    return AuditReport(
        path=str(view.path),
        format=view.format,
        env_id=view.env_id,
        control_mode=view.control_mode,
        episodes=len(eps),
        step_limit=limit,
        config=cfg.to_dict(),
        findings=findings,
        checks=names,
        replay=replay_summary,
        manifest=view.manifest.to_dict() if view.manifest is not None else None,
        demonstrator=demonstrator_stats(
            str(view.path), view.env_id, [e.actions.values for e in eps if not e.copy], spec
        ),
    )


def _spec(view: DatasetView, eps: list[EpisodeView]) -> ActionSpec | None:
    """The action spec of the view's env and control mode, None where unknown or of another width."""
    try:
        spec = view.action_spec() if view.control_mode else None
    except BadInput:
        return None
    if spec is not None and eps and spec.dim != eps[0].actions.values.shape[1]:
        return None
    return spec


def _replay_check(view: DatasetView, eps: list[EpisodeView], cfg: C.AuditConfig):
    """``--replay``: a replay output's ledger when it has one its manifest vouches for, else a re-simulation."""
    from demokit.audit.drift import check_replay, ledger_replay
    from demokit.replay.ledger import ledger_beside, read_ledger

    where = ledger_beside(view.path)
    if where is None:
        return check_replay(view, eps, cfg)
    problems, manifest = manifest_problems(view.path)
    listed = manifest is not None and any(e.get("role") == "ledger" for e in Manifest.read(manifest).outputs)
    if not listed or problems:  # a ledger no manifest vouches for may describe other bytes
        found, summary = check_replay(view, eps, cfg)
        why = problems[0].line() if problems else "its manifest does not list it"
        return found, {**summary, "note": f"{where} not read ({why}); simulated again"}
    return ledger_replay(read_ledger(where), str(where), eps)


def audit_dataset(
    path: Path | str,
    replay: bool = False,
    config: C.AuditConfig | None = None,
    ids: list[int] | None = None,
    step_limit: int | None = None,
) -> AuditReport:
    """Every check over ``path`` (any source demokit reads); ``replay`` also re-simulates the actions."""

    with DatasetView(path) as view:
        eps = [_light(e) for e in progress(view.episodes(ids), total=len(ids or view.ids), desc="audit")]
        return audit_views(view, eps, config, replay=replay, step_limit=step_limit)
