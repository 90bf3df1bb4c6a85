"""Checks of any LeRobot v3.0 dataset folder against itself (a demokit export, or one LeRobot's recorder,
converter or aggregation wrote), from its files only, before anything loads it:

- ``meta/info.json`` against the parquet footers (``info_problem``: frame and episode counts);
- ``meta/episodes`` against the data (``episode_rows_problem``: contiguous episodes of their lengths);
- the data files: every chunk's columns and types the first one's, and the features ``info.json`` declares;
  ``index`` 0..N-1, each episode's rows under its own ``episode_index`` with ``frame_index`` 0..T-1 and
  timestamps 1/fps apart from 0 (LeRobot's own tolerance, 1e-4 s); float values finite;
- the videos: each episode's file there, its span ``length / fps`` long and inside the file's duration;
- ``meta/stats.json``: finite, ``min <= mean <= max``, ``std >= 0``, and the data inside ``[min, max]`` (1%).

``lerobot_problems(root)`` gives one line per problem found (each naming the file), or [].
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

TIMESTAMP_TOLERANCE_S = 1e-4  # LeRobot's check_timestamps_sync default
# Stats need not be this dataset's own to the last bit: demokit's union stats come from the padded tasks' sources,
# and a held final frame (export --hold) is the terminal observation no source frame holds. Stats that do not
# describe the data (a bad aggregation) miss it by far more than 1% of the range.
RANGE_SLACK = 0.01
_NEEDED = ("meta/tasks.parquet", "meta/episodes/**/*.parquet", "data/**/*.parquet")
_EPISODE_COLS = ["episode_index", "dataset_from_index", "dataset_to_index", "length"]
_INDEX_COLS = ["index", "episode_index", "frame_index", "timestamp"]


def missing_parts(root: Path) -> str | None:
    """What a LeRobot v3.0 folder lacks of the files its loader needs, or None. Checked before loading:
    LeRobot asks the Hub for a missing file, which offline reads as "Cannot reach huggingface.co"."""
    for pattern in _NEEDED:
        if not any(root.glob(pattern)):
            return f"{root}: incomplete LeRobot dataset (no {pattern.replace('**/', '')})"
    return None


def read_info(root: Path) -> dict | str:
    """``meta/info.json`` as a dict, or the line saying why it is not one."""
    where = f"{root}: meta/info.json"
    try:
        info = json.loads((root / "meta" / "info.json").read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        return f"{where} is not valid JSON ({type(e).__name__}: {e})"
    return info if isinstance(info, dict) else f"{where} is not a JSON object"


def info_problem(root: Path) -> str | None:
    """What is wrong with ``meta/info.json`` against the parquet files beside it, or None: the counts LeRobot
    trusts (a wrong ``total_frames`` makes its loader ask the Hub, which offline reads as "Cannot reach
    huggingface.co"), of their JSON types. Reads parquet footers only."""
    import pyarrow.parquet as pq

    info, where = read_info(root), f"{root}: meta/info.json"
    if isinstance(info, str):
        return info
    for key in ("total_frames", "total_episodes", "fps"):
        v = info.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if key == "fps" else 0):
            return f"{where}: '{key}' is {v!r}, expected a {'positive' if key == 'fps' else 'whole'} number"
    if not isinstance(info.get("features"), dict):
        return f"{where}: 'features' is missing or not an object"
    try:
        frames = sum(pq.ParquetFile(p).metadata.num_rows for p in _data_files(root))
        episodes = sum(pq.ParquetFile(p).metadata.num_rows for p in _episode_files(root))
    except (OSError, ValueError) as e:  # pyarrow's ArrowInvalid is a ValueError
        return f"{root}: a parquet file is unreadable, truncated or corrupt ({e})"
    problem = episode_rows_problem(root, frames)
    if problem:
        return problem
    if frames != info["total_frames"]:
        return f"{where} says total_frames {info['total_frames']}, the data files hold {frames} frames"
    if episodes != info["total_episodes"]:
        return f"{where} says total_episodes {info['total_episodes']}, meta/episodes lists {episodes}"
    return None


def _data_files(root: Path) -> list[Path]:
    return sorted(root.glob("data/**/*.parquet"))


def _episode_files(root: Path) -> list[Path]:
    return sorted(root.glob("meta/episodes/**/*.parquet"))


def _episodes(root: Path, columns: list[str] | None = None) -> dict[str, list]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.concat_tables([pq.read_table(p, columns=columns) for p in _episode_files(root)])
    return table.sort_by("episode_index").to_pydict()


def episode_rows_problem(root: Path, frames: int) -> str | None:
    """``meta/episodes`` rows that cut the data into contiguous episodes of their stated lengths."""
    try:
        rows = _episodes(root, _EPISODE_COLS)
    except (OSError, ValueError, KeyError) as e:
        return f"{root}: meta/episodes lacks {', '.join(_EPISODE_COLS)} or is unreadable ({type(e).__name__}: {e})"
    where, start = f"{root}: meta/episodes", 0
    for k, (e, a, b, n) in enumerate(zip(*(rows[c] for c in _EPISODE_COLS), strict=True)):
        if e != k or a != start or b - a != n or n < 1:
            return f"{where}: episode {e} spans rows {a}-{b} with length {n}; expected episode {k} from row {start}"
        start = b
    if start != frames:
        return f"{where} covers {start} frames, the data files hold {frames}"
    return None


def lerobot_problems(root: Path) -> list[str]:
    """Every check above, in order; the counts first (the other checks trust them)."""
    first = missing_parts(root) or info_problem(root)
    if first:
        return [first]
    info = read_info(root)
    assert isinstance(info, dict)  # info_problem read it
    problems = data_problems(root, info)
    if problems:  # the checks below read the data through the same columns
        return problems
    return video_problems(root, info) + stats_problems(root, info)


def _schema_problems(root: Path, info: dict) -> list[str]:
    """Every data file's columns and types those of the first, and holding every non-video feature."""
    import pyarrow.parquet as pq

    files = _data_files(root)
    first = pq.read_schema(files[0]).remove_metadata()
    problems = []
    for p in files[1:]:
        schema = pq.read_schema(p).remove_metadata()
        if not schema.equals(first):
            diff = sorted({str(f) for f in schema} ^ {str(f) for f in first})
            problems.append(f"{p}: columns differ from {files[0].relative_to(root)} ({'; '.join(diff[:3])})")
    wanted = {
        k for k, f in info["features"].items() if not (isinstance(f, dict) and f.get("dtype") == "video")
    }
    missing = sorted(wanted - set(first.names))
    if missing:
        problems.append(f"{files[0]}: lacks the features meta/info.json declares: {', '.join(missing)}")
    return problems


def data_problems(root: Path, info: dict) -> list[str]:
    """The data files' columns, their index columns against the episode table and fps, finite floats."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    problems = _schema_problems(root, info)
    if problems:
        return problems
    cols = pa.concat_tables([pq.read_table(p, columns=_INDEX_COLS) for p in _data_files(root)])
    problems += _index_problems(root, {c: cols[c].to_numpy() for c in _INDEX_COLS}, float(info["fps"]))
    start = 0  # the data files' first frame (index) each
    for p in _data_files(root):
        for name in _float_columns(p):
            values = _values(pq.read_table(p, columns=[name])[name])
            if not np.isfinite(values).all():
                rows = np.flatnonzero((~np.isfinite(values)).any(axis=1))[:5] + start
                problems.append(f"{p}: {name} has NaN/Inf at frames {', '.join(map(str, rows))}")
        start += pq.ParquetFile(p).metadata.num_rows
    return problems


def _float_columns(path: Path) -> list[str]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    def floating(t: pa.DataType) -> bool:
        while pa.types.is_list(t) or pa.types.is_fixed_size_list(t) or pa.types.is_large_list(t):
            t = t.value_type
        return pa.types.is_floating(t)

    return [f.name for f in pq.read_schema(path) if floating(f.type)]


def _values(column) -> np.ndarray:
    """A (possibly list-valued) parquet column as one float array of shape (rows, values per row)."""
    import pyarrow as pa

    chunks = column.combine_chunks()
    while pa.types.is_list(chunks.type) or pa.types.is_fixed_size_list(chunks.type):
        chunks = chunks.flatten()
    return chunks.to_numpy(zero_copy_only=False).astype(np.float64).reshape(len(column), -1)


def _index_problems(root: Path, cols: dict[str, np.ndarray], fps: float) -> list[str]:
    """``index`` 0..N-1; each episode of the table holding rows under its own index, frames 0..T-1, 1/fps."""
    where, n = f"{root}: data", len(cols["index"])
    if not np.array_equal(cols["index"], np.arange(n)):
        row = int(np.argmax(cols["index"] != np.arange(n)))
        return [
            f"{where}: column index is not 0..{n - 1} in file order (row {row} holds {cols['index'][row]})"
        ]
    eps = _episodes(root, _EPISODE_COLS)
    for e, a, b in zip(eps["episode_index"], eps["dataset_from_index"], eps["dataset_to_index"], strict=True):
        span = slice(a, b)
        if (cols["episode_index"][span] != e).any():
            return [f"{where}: rows {a}-{b} are episode {e} in meta/episodes, column episode_index disagrees"]
        if not np.array_equal(cols["frame_index"][span], np.arange(b - a)):
            return [f"{where}: episode {e}'s frame_index is not 0..{b - a - 1}"]
        ts = cols["timestamp"][span].astype(np.float64)
        off = np.abs(ts - np.arange(b - a) / fps)
        if (off > TIMESTAMP_TOLERANCE_S).any():
            k = int(np.argmax(off))
            return [f"{where}: episode {e} frame {k} has timestamp {ts[k]:.6f}, {k / fps:.6f} at {fps:g} fps"]
    return []


def video_problems(root: Path, info: dict) -> list[str]:
    """Each video feature's file for each episode: there, and the episode's span inside its duration."""
    keys = [k for k, f in info["features"].items() if isinstance(f, dict) and f.get("dtype") == "video"]
    if not keys:
        return []
    eps, fps, problems = _episodes(root), float(info["fps"]), []
    durations: dict[Path, float | None] = {}
    for key in keys:
        for i, e in enumerate(eps["episode_index"]):
            ci, fi = eps[f"videos/{key}/chunk_index"][i], eps[f"videos/{key}/file_index"][i]
            path = root / str(info.get("video_path")).format(video_key=key, chunk_index=ci, file_index=fi)
            a, b = eps[f"videos/{key}/from_timestamp"][i], eps[f"videos/{key}/to_timestamp"][i]
            problem = _span_problem(path, durations, a, b, eps["length"][i], fps)
            if problem:
                problems.append(f"{path}: episode {e} of {key}: {problem}")
                break
    return problems


def _span_problem(path: Path, durations: dict, a: float, b: float, length: int, fps: float) -> str | None:
    if path not in durations:
        durations[path] = _duration(path) if path.is_file() else None
    duration = durations[path]
    if duration is None:
        return "the video file is missing or unreadable"
    if abs((b - a) - length / fps) > 1 / fps:
        return f"spans {a:.3f}-{b:.3f} s, {b - a:.3f} s for {length} frames at {fps:g} fps"
    if a < -TIMESTAMP_TOLERANCE_S or b > duration + 1 / fps:
        return f"spans {a:.3f}-{b:.3f} s, the file lasts {duration:.3f} s"
    return None


def _duration(path: Path) -> float | None:
    """A video file's duration in seconds from its container (no frame decoded), or None if unreadable."""
    import av

    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            if stream.duration is not None and stream.time_base is not None:
                return float(stream.duration * stream.time_base)
            return None if container.duration is None else container.duration / 1e6
    except (av.FFmpegError, IndexError, OSError):
        return None


def stats_problems(root: Path, info: dict) -> list[str]:
    """``meta/stats.json``: finite, ordered, and holding the data of each numeric feature in its range."""
    import pyarrow.parquet as pq

    path = root / "meta" / "stats.json"
    if not path.is_file():
        return []  # LeRobot computes stats when they are missing
    try:
        stats = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        return [f"{path}: not valid JSON ({type(e).__name__}: {e})"]
    data_cols = set(pq.read_schema(_data_files(root)[0]).names)
    problems = []
    for name, s in stats.items() if isinstance(stats, dict) else []:
        problem = _stat_problem(s) or (
            _range_problem(root, name, s) if name in data_cols and name in info["features"] else None
        )
        if problem:
            problems.append(f"{path}: {name}: {problem}")
    return problems


def _stat_problem(s) -> str | None:
    if not isinstance(s, dict) or not {"min", "max", "mean", "std"} <= set(s):
        return "lacks min, max, mean or std"
    try:
        lo, hi, mean, std = (np.asarray(s[k], dtype=np.float64) for k in ("min", "max", "mean", "std"))
    except (TypeError, ValueError):
        return "a value is not a number"
    if not all(np.isfinite(v).all() for v in (lo, hi, mean, std)):
        return "a value is not finite"
    slack = 1e-6 * np.maximum(1.0, np.abs(hi - lo))
    if (lo > hi).any() or (mean < lo - slack).any() or (mean > hi + slack).any() or (std < 0).any():
        return "min <= mean <= max and std >= 0 do not hold"
    return None


def _range_problem(root: Path, name: str, s: dict) -> str | None:
    """The column's values inside the stats' [min, max], give or take ``RANGE_SLACK`` of the range."""
    import pyarrow.parquet as pq

    lo = np.asarray(s["min"], dtype=np.float64).reshape(-1)
    hi = np.asarray(s["max"], dtype=np.float64).reshape(-1)
    slack = RANGE_SLACK * np.maximum(1e-3, hi - lo)
    for p in _data_files(root):
        values = _values(pq.read_table(p, columns=[name])[name])
        if values.size == 0:
            continue
        if values.shape[1] != lo.size:
            return f"{lo.size} values per frame, the data in {p.relative_to(root)} has {values.shape[1]}"
        if (values.min(axis=0) < lo - slack).any() or (values.max(axis=0) > hi + slack).any():
            return f"the data in {p.relative_to(root)} lies outside [min, max]"
    return None
