"""A dataset's Rerun recording (``.rrd``, built with ``send_columns``): written to a file, or served to a browser viewer."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from demokit.atomic import atomic_file, check_writable
from demokit.dataset_view import DatasetView
from demokit.errors import BadInput
from demokit.outguard import releases_claims
from demokit.viz.episode_spec import select
from demokit.viz.recording import blueprint, load, log_dataset, recording_id


@dataclasses.dataclass
class VizResult:
    out: Path | None
    episodes: int
    frames: int
    entities: int
    findings: int
    url: str | None = None


@releases_claims
def write_recording(
    path: Path | str,
    out: Path | str,
    episodes: str | None = None,
    force: bool = False,
    with_findings: bool = True,
) -> VizResult:
    """Write ``out`` (.rrd) with the selected episodes of ``path``; nothing opens a window (``demokit viz``'s
    default ``out`` is ``demokit.resolve.viz.recording_out``'s)."""
    import rerun as rr

    rr.set_strict_mode(True)  # a malformed column raises instead of warning and writing a broken file
    out = Path(out)
    if out.suffix != ".rrd":
        raise BadInput(f"`out` {out}: a Rerun recording must end in .rrd")
    check_writable(out, force, [path])
    view, eps, findings = _open(path, episodes, with_findings, load)
    try:
        with atomic_file(out, force=force) as tmp:
            rec = rr.RecordingStream("demokit", recording_id=recording_id(view, [e.episode_id for e in eps]))
            rec.save(tmp, default_blueprint=blueprint(eps))
            tl = log_dataset(rec, eps, findings)
            rec.flush()
            rec.disconnect()
    finally:
        view.close()
    return VizResult(out, len(eps), sum(tl.lengths.values()), _count_entities(eps), len(findings))


def serve(
    path: Path | str,
    episodes: str | None = None,
    web_port: int = 9090,
    grpc_port: int = 9876,
    on_ready: Callable[[VizResult], None] = lambda r: None,
) -> VizResult:
    """Serve the recording to a browser viewer (``http://localhost:<web_port>``) until interrupted;
    ``on_ready`` is told where once it serves."""
    import time

    r = start_server(path, episodes, web_port, grpc_port)
    on_ready(r)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    return r


def start_server(
    path: Path | str, episodes: str | None = None, web_port: int = 9090, grpc_port: int = 9876
) -> VizResult:
    """Start Rerun's gRPC server and web viewer in this process with the recording logged; returns at once."""
    import rerun as rr

    rr.set_strict_mode(True)
    view, eps, findings = _open(path, episodes, True, load)
    try:
        rec = rr.RecordingStream("demokit", recording_id=recording_id(view, [e.episode_id for e in eps]))
        # rerun-sdk 0.26.2: serve_grpc(default_blueprint=...) never returns; send the blueprint afterwards
        uri = rec.serve_grpc(grpc_port=grpc_port)
        rec.send_blueprint(blueprint(eps), make_active=True, make_default=True)
        rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=uri)
        tl = log_dataset(rec, eps, findings)
        rec.flush()
    finally:
        view.close()
    url = f"http://localhost:{web_port}/?url={uri}"
    return VizResult(None, len(eps), sum(tl.lengths.values()), _count_entities(eps), len(findings), url)


def _open(path, episodes, with_findings, load):

    with DatasetView(path) as v:
        ids = select(v.ids, episodes) if episodes else None
    return load(path, ids, with_findings)


def _count_entities(eps) -> int:
    if not eps:
        return 0
    e = eps[0]
    return len(e.actions.names) + sum(len(s.names) for s in e.groups.values())
