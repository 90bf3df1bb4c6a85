"""Build a Rerun recording of a dataset with Rerun's columnar API (``send_columns``): one call per series.

Entities (one recording for all selected episodes, laid end to end on the ``frame`` timeline; ``step`` is
the frame inside its episode, ``episode`` its id):

- ``/action/<name>``                          one scalar series per action dimension (``ee.dx`` ...)
- ``/observation.state/<field>.<i>``          per-dimension state, named by the Layout (pads left out)
- ``/observation.environment_state/...``      per-dimension task state, named by the Layout
- ``/env_states/<actor>/<p.x ...>``           ManiSkill env states, when stored
- ``/reward``, ``/success``
- ``/world/ee_path/<episode>``                the end-effector (TCP) path, a 3D line strip per episode
- ``/world/ee``, ``/world/<object>``          end-effector, object and goal positions (3D points per frame)
- ``/camera/<name>``                          camera frames, when stored
- ``/findings``                               audit findings, text logs on the frames they concern
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from demokit.audit.findings import Finding
from demokit.audit.report import audit_views
from demokit.dataset_view import ACTION, ENV_STATES, DatasetView, EpisodeView
from demokit.progress import progress
from demokit.viz.kinematics import tcp_positions

FRAME, STEP, EPISODE = "frame", "step", "episode"
_LEVEL = {"error": "ERROR", "warning": "WARN", "info": "INFO"}
_ROOTS = {ACTION: "/action", ENV_STATES: "/env_states"}


@dataclasses.dataclass
class Timeline:
    """Where each episode's frames sit on the recording's ``frame`` timeline."""

    ids: list[int]
    offsets: dict[int, int]
    lengths: dict[int, int]  # states per episode (T + 1, or T for exports)

    @classmethod
    def of(cls, eps: list[EpisodeView]) -> Timeline:
        offsets, lengths, at = {}, {}, 0
        for e in eps:
            offsets[e.episode_id], lengths[e.episode_id] = at, e.num_states
            at += e.num_states
        return cls([e.episode_id for e in eps], offsets, lengths)

    def frame(self, episode_id: int, step: int) -> int:
        return self.offsets[episode_id] + step


def _indexes(tl: Timeline, eps: list[EpisodeView], n_of) -> list:
    import rerun as rr

    frames, steps, epi = [], [], []
    for e in eps:
        n = n_of(e)
        off = tl.offsets[e.episode_id]
        frames.append(np.arange(off, off + n))
        steps.append(np.arange(n))
        epi.append(np.full(n, e.episode_id))
    cat = lambda xs: np.concatenate(xs) if xs else np.zeros(0, dtype=np.int64)  # noqa: E731
    return [
        rr.TimeColumn(FRAME, sequence=cat(frames)),
        rr.TimeColumn(STEP, sequence=cat(steps)),
        rr.TimeColumn(EPISODE, sequence=cat(epi)),
    ]


def entity(root: str, name: str) -> str:
    """Entity path of one dimension: ``agent/qpos.3`` under ``/observation.state``."""
    return f"{root}/{name}"


def _send_series(rec, root: str, names: list[str], blocks: list[np.ndarray], indexes: list) -> int:
    import rerun as rr

    values = np.concatenate(blocks).astype(np.float64) if blocks else np.zeros((0, len(names)))
    for j, name in enumerate(names):
        rr.send_columns(
            entity(root, name),
            indexes=indexes,
            columns=rr.Scalars.columns(scalars=values[:, j]),
            recording=rec,
        )
    return len(names)


def group_root(group: str) -> str:
    return _ROOTS.get(group, f"/{group}")


def log_dataset(rec, eps: list[EpisodeView], findings: list[Finding]) -> Timeline:
    """Send every series of ``eps`` to ``rec`` (a RecordingStream); returns the frame timeline."""
    import rerun as rr

    tl = Timeline.of(eps)
    if not eps:
        return tl
    act_idx = _indexes(tl, eps, lambda e: e.num_steps)
    _send_series(rec, "/action", eps[0].actions.names, [e.actions.values for e in eps], act_idx)
    for g, s in eps[0].groups.items():
        same = [e for e in eps if g in e.groups and e.groups[g].names == s.names]
        if len(same) != len(eps):
            continue
        idx = _indexes(tl, eps, lambda e, g=g: _n_states(e, e.groups[g].values))
        blocks = [e.groups[g].values[: _n_states(e, e.groups[g].values)] for e in eps]
        _send_series(rec, group_root(g), s.names, blocks, idx)
    if all(e.rewards is not None for e in eps):
        vals = np.concatenate([e.rewards[: e.num_steps] for e in eps]).astype(np.float64)
        rr.send_columns("/reward", indexes=act_idx, columns=rr.Scalars.columns(scalars=vals), recording=rec)
    if all(e.success is not None for e in eps):
        vals = np.concatenate([e.success[: e.num_steps] for e in eps]).astype(np.float64)
        rr.send_columns("/success", indexes=act_idx, columns=rr.Scalars.columns(scalars=vals), recording=rec)
    _log_world(rec, tl, eps)
    _log_cameras(rec, tl, eps)
    _log_findings(rec, tl, findings)
    return tl


def _n_states(e: EpisodeView, values: np.ndarray) -> int:
    """States to show: T+1 from ManiSkill files, T from exports (their terminal observation is dropped)."""
    return min(len(values), e.num_steps + 1)


def _points(rec, tl: Timeline, eps: list[EpisodeView], path: str, get) -> None:
    import rerun as rr

    idx = _indexes(tl, eps, lambda e: _n_states(e, get(e)))
    pos = np.concatenate([get(e)[: _n_states(e, get(e))] for e in eps])
    rr.send_columns(path, indexes=idx, columns=rr.Points3D.columns(positions=pos), recording=rec)


def _log_world(rec, tl: Timeline, eps: list[EpisodeView]) -> None:
    import rerun as rr

    rr.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, recording=rec)
    if all(e.ee is not None for e in eps):
        for e in eps:
            rr.log(
                f"/world/ee_path/{e.episode_id}",
                rr.LineStrips3D([e.ee[: _n_states(e, e.ee)]], radii=0.002),
                static=True,
                recording=rec,
            )
        _points(rec, tl, eps, "/world/ee", lambda e: e.ee)
    names = [n for n in eps[0].objects if all(n in e.objects for e in eps)]
    for n in names:
        _points(rec, tl, eps, f"/world/{n}", lambda e, n=n: e.objects[n])


def _log_cameras(rec, tl: Timeline, eps: list[EpisodeView]) -> None:
    import rerun as rr

    for cam, first in eps[0].images.items():
        shape = first.shape[1:]
        if not all(cam in e.images and e.images[cam].shape[1:] == shape for e in eps):
            continue
        h, w, c = shape
        model = {1: "L", 3: "RGB", 4: "RGBA"}[c]
        path = f"/camera/{cam.replace('/', '_')}"
        fmt = rr.components.ImageFormat(width=w, height=h, color_model=model, channel_datatype="U8")
        rr.log(path, rr.Image.from_fields(format=fmt), static=True, recording=rec)
        idx = _indexes(tl, eps, lambda e, cam=cam: len(e.images[cam]))
        buf = np.concatenate([e.images[cam].reshape(len(e.images[cam]), -1) for e in eps]).astype(np.uint8)
        rr.send_columns(path, indexes=idx, columns=rr.Image.columns(buffer=buf), recording=rec)


def finding_frame(tl: Timeline, f: Finding) -> tuple[int, int, int]:
    """(frame, step, episode) a finding is shown at: its first frame in its first episode."""
    known = [e for e in f.episodes if e in tl.offsets]
    ep = known[0] if known else tl.ids[0]
    step = min(f.start or 0, tl.lengths[ep] - 1)
    return tl.frame(ep, step), step, ep


def _log_findings(rec, tl: Timeline, findings: list[Finding]) -> None:
    import rerun as rr

    shown = [f for f in findings if any(e in tl.offsets for e in f.episodes)]
    if not shown:
        return
    where = [finding_frame(tl, f) for f in shown]
    order = np.argsort([w[0] for w in where], kind="stable")
    shown, where = [shown[i] for i in order], [where[i] for i in order]
    idx = [
        rr.TimeColumn(FRAME, sequence=[w[0] for w in where]),
        rr.TimeColumn(STEP, sequence=[w[1] for w in where]),
        rr.TimeColumn(EPISODE, sequence=[w[2] for w in where]),
    ]
    cols = rr.TextLog.columns(text=[f.line() for f in shown], level=[_LEVEL[f.severity] for f in shown])
    rr.send_columns("/findings", indexes=idx, columns=cols, recording=rec)


def blueprint(eps: list[EpisodeView]):
    """Default layout: time series on the left, the 3D scene, cameras and findings on the right."""
    import rerun.blueprint as rrb

    if not eps:
        return rrb.Blueprint(rrb.TextLogView(origin="/findings", name="findings"))
    left = [rrb.TimeSeriesView(origin="/action", name="actions")]
    for g in eps[0].groups:
        left.append(rrb.TimeSeriesView(origin=group_root(g), name=g))
    rs = [
        p
        for p, ok in (("/reward", eps[0].rewards is not None), ("/success", eps[0].success is not None))
        if ok
    ]
    if rs:
        left.append(rrb.TimeSeriesView(origin="/", contents=[f"+ {p}" for p in rs], name="reward & success"))
    right = [rrb.Spatial3DView(origin="/world", name="end effector, objects and goal")]
    right += [rrb.Spatial2DView(origin=f"/camera/{c.replace('/', '_')}", name=c) for c in eps[0].images]
    right.append(rrb.TextLogView(origin="/findings", name="audit findings"))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*left), rrb.Vertical(*right), column_shares=[3, 2]),
        rrb.TimePanel(timeline=FRAME),
        collapse_panels=False,
    )


def recording_id(view: DatasetView, ids: list[int]) -> str:
    import hashlib

    h = hashlib.sha256(f"{view.sha256() or view.path}:{ids}".encode()).hexdigest()
    return f"demokit-{h[:16]}"


def add_tcp_paths(eps: list[EpisodeView]) -> None:
    """Fill ``ee`` by forward kinematics for episodes that store joint positions but no TCP pose."""

    for e in eps:
        if e.ee is None and e.robot_qpos is not None and e.robot_root is not None:
            e.ee = tcp_positions(e.env_id, e.robot_qpos, e.robot_root)


def load(path: Path | str, ids: list[int] | None = None, with_findings: bool = True):
    """(view, episodes, findings) of ``path``; findings from the audit checks over the same episodes."""

    view = DatasetView(path)
    try:
        eps = list(progress(view.episodes(ids), total=len(ids or view.ids), desc="read"))
        add_tcp_paths(eps)
        findings = audit_views(view, eps).findings if with_findings else []
    except BaseException:
        view.close()
        raise
    return view, eps, findings
