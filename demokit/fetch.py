"""``demokit fetch ENV``: ManiSkill's official demos of ENV, downloaded by ManiSkill's own ``download_demo``.

The archive named in ``mani_skill.utils.download_demo.DATASET_SOURCES`` is downloaded with that module's
``download_file`` into a temporary sibling of ``<root>/<ENV>`` and unpacked there; the folder is renamed into
place when complete (demokit.atomic), so a failed download leaves nothing behind. ``root`` defaults to
ManiSkill's demo folder (``$MS_ASSET_DIR/demos`` or ``~/.maniskill/demos``), where ``demokit init --source
maniskill`` and the main job look. Without a network the download fails within ``TIMEOUT_S`` with one line
(Unavailable).
"""

from __future__ import annotations

import contextlib
import dataclasses
import http.client
import io
import shutil
import socket
import sys
import time
import zipfile
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlparse

from demokit.atomic import atomic_dir
from demokit.errors import BadInput, Unavailable
from demokit.formats.maniskill.demo_folder import find_demos, maniskill_demo_root
from demokit.outguard import releases_claims

TIMEOUT_S = 30.0  # per network operation (connect, each read)
_DOWNLOAD = ".download"  # inside the temporary folder: the archive and its unpacked tree


@dataclasses.dataclass(frozen=True)
class FetchResult:
    env_id: str
    out: Path  # <root>/<env_id>
    url: str
    files: list[Path]  # the raw trajectory.h5 files now there, by kind
    seconds: float

    def line(self) -> str:
        kinds = ", ".join(f.parent.name for f in self.files) or "no trajectory.h5"
        return f"fetched {self.env_id}'s ManiSkill demos ({kinds}) in {self.seconds:.0f}s -> {self.out}"


def available() -> list[str]:
    """The env ids ManiSkill has demos to download for."""
    from mani_skill.utils import download_demo

    return sorted(download_demo.DATASET_SOURCES)


@contextlib.contextmanager
def _socket_timeout(seconds: float) -> Iterator[None]:
    before = socket.getdefaulttimeout()
    socket.setdefaulttimeout(seconds)
    try:
        yield
    finally:
        socket.setdefaulttimeout(before)


def _download(url: str, folder: Path, env_id: str, quiet: bool) -> Path:
    """The archive at ``url`` in ``folder``, by download_demo's ``download_file``; Unavailable offline."""
    from mani_skill.utils import download_demo

    muted = contextlib.redirect_stderr(io.StringIO()) if quiet else contextlib.nullcontext()
    try:
        with _socket_timeout(TIMEOUT_S), muted:
            return Path(download_demo.download_file(str(folder), url))
    except (OSError, http.client.HTTPException) as e:
        reason = getattr(e, "reason", None) or e.__class__.__name__ + (f": {e}" if str(e) else "")
        host = urlparse(url).hostname or url
        raise Unavailable(
            f"{env_id}: cannot download ManiSkill's demos from {host} ({reason}); no network here? "
            "Without them the main job generates its demos with demokit's scripted experts"
        ) from None


def _unpack(archive: Path, scratch: Path, env_id: str, dest: Path) -> None:
    """Unpack into ``scratch`` and move the env's folder (``<env_id>/`` in the archive, or its top) to ``dest``."""
    try:
        with zipfile.ZipFile(archive) as z:
            z.extractall(scratch / "unpacked")
    except zipfile.BadZipFile as e:
        raise Unavailable(f"{env_id}: the downloaded archive is not a zip file ({e})") from None
    top = scratch / "unpacked"
    env_dir = top / env_id if (top / env_id).is_dir() else top
    for item in sorted(env_dir.iterdir()):
        shutil.move(str(item), str(dest / item.name))


@releases_claims
def fetch(
    env_id: str, root: Path | str | None = None, force: bool = False, quiet: bool | None = None
) -> FetchResult:
    """Download and unpack ENV's demos to ``<root>/<env_id>`` (default root: ManiSkill's demo folder)."""
    from mani_skill.utils import download_demo

    sources = download_demo.DATASET_SOURCES
    if env_id not in sources:
        raise BadInput(
            f"{env_id}: ManiSkill has no demos to download for it; it has {', '.join(available())}"
        )
    url = sources[env_id].raw_dataset_url
    out = Path(root).expanduser() / env_id if root is not None else maniskill_demo_root() / env_id
    quiet = not sys.stderr.isatty() if quiet is None else quiet
    t0 = time.perf_counter()
    with atomic_dir(out, force=force) as tmp:
        scratch = tmp / _DOWNLOAD
        archive = _download(url, scratch, env_id, quiet)
        _unpack(archive, scratch, env_id, tmp)
        shutil.rmtree(scratch)
        if not find_demos(tmp.parent, [tmp.name]):
            raise Unavailable(f"{env_id}: the downloaded archive holds no <kind>/trajectory.h5 and .json")
    files = [d.path for d in find_demos(out.parent, [env_id])]
    return FetchResult(env_id, out, url, files, time.perf_counter() - t0)
