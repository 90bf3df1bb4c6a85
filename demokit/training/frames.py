"""LeRobot's training items, cut from in-memory arrays (``demokit train``'s ``data_path`` ``memory``).

``LeRobotDataset.__getitem__`` (LeRobot 0.4.4) reads a frame's row from Arrow, then, for every key with
``delta_timestamps``, the rows of its window: indices ``index + delta`` clamped to the episode's first and last
frame (``_get_query_indices``), a ``<key>_is_pad`` flag where the unclamped index falls outside the episode,
and the task's name last. On a CPU those per-item queries cost about as much as the gradient step.

For a dataset without cameras or image transforms everything an item holds is in ``hf_dataset``'s columns,
a few MB for a state dataset. ``FrameTable`` reads each column once through LeRobot's own transform
(``hf_transform_to_torch``: the same values and dtypes as a per-item read), computes every row's window indices
and padding flags the way ``_get_query_indices`` does, and builds an item with a few tensor indexings, keys in
LeRobot's order. The sampler, the DataLoader, its collation and the policy's preprocessor (normalization)
stay LeRobot's. A dataset it cannot hold this way keeps LeRobot's path, and the reason is reported.
"""

from __future__ import annotations

from typing import Any

import numpy as np

MEMORY, LEROBOT = "memory", "lerobot"
DATA_PATHS = (MEMORY, LEROBOT)
DATA_PATH_MARK = "demokit: data path"  # the child's line naming the path it took (parsed by the trainer)
ATTR = "_demokit_frames"
CHUNK = 4096  # rows per read while loading the columns


def unsupported(dataset: Any) -> str | None:
    """Why ``dataset`` keeps LeRobot's own item path (None: it can be held in memory)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if not isinstance(dataset, LeRobotDataset):
        return f"{type(dataset).__name__} is not a LeRobotDataset read from disk"
    if dataset.meta.camera_keys:
        return f"the dataset has cameras ({', '.join(dataset.meta.camera_keys)}): frames are decoded per item"
    if dataset.image_transforms is not None:
        return "image transforms are on"
    if dataset.hf_dataset is None or len(dataset.hf_dataset) == 0:
        return "no frames loaded"
    return None


def _read_columns(hf_dataset) -> dict[str, Any]:
    """Every column as LeRobot's transform gives it, stacked into one tensor (strings: a list)."""
    import torch

    parts: dict[str, list] = {}
    for lo in range(0, len(hf_dataset), CHUNK):
        for key, values in hf_dataset[lo : lo + CHUNK].items():
            parts.setdefault(key, []).extend(values)
    columns: dict[str, Any] = {}
    for key, values in parts.items():
        if all(isinstance(v, str) for v in values):
            columns[key] = values
        elif all(isinstance(v, torch.Tensor) for v in values) and len({v.shape for v in values}) == 1:
            columns[key] = torch.stack(values)
        else:
            raise ValueError(f"column {key!r} holds values of several shapes or types")
    return columns


def _names(frame) -> list[str] | None:
    """The index labels of LeRobot's tasks (or subtasks) table, by row: ``table.iloc[i].name``."""
    return None if frame is None else [frame.iloc[i].name for i in range(len(frame))]


class FrameTable:
    """A camera-free ``LeRobotDataset``'s columns and windows in memory; ``item(i)`` equals ``dataset[i]``."""

    def __init__(self, dataset: Any):
        import torch

        self.columns = _read_columns(dataset.hf_dataset)
        for need in ("index", "episode_index", "task_index"):
            if not isinstance(self.columns.get(need), torch.Tensor):
                raise ValueError(f"no {need!r} column")
        self.tasks = _names(dataset.meta.tasks)
        has_subtasks = "subtask_index" in dataset.features and dataset.meta.subtasks is not None
        self.subtasks = _names(dataset.meta.subtasks) if has_subtasks else None
        self.windows: dict[str, tuple[Any, Any]] = {}  # key -> (row indices (N, L), is_pad (N, L))
        for key, deltas in (dataset.delta_indices or {}).items():
            if not isinstance(self.columns.get(key), torch.Tensor):
                raise ValueError(f"delta_timestamps key {key!r} is not a numeric column")
            rows, pad = _window(dataset, self.columns, np.asarray(deltas, dtype=np.int64))
            self.windows[key] = (torch.from_numpy(rows), torch.from_numpy(pad))

    def __len__(self) -> int:
        return len(self.columns["index"])

    @property
    def nbytes(self) -> int:
        tensors = [c for c in self.columns.values() if not isinstance(c, list)]
        tensors += [t for pair in self.windows.values() for t in pair]
        return sum(t.numel() * t.element_size() for t in tensors)

    def item(self, idx: int) -> dict[str, Any]:
        """``LeRobotDataset.__getitem__(idx)`` without a read: the row's columns, each window's padding flags
        (appended, as LeRobot merges them), the windows in their columns' places, then the task."""
        row = int(idx)
        item = {key: col[row] for key, col in self.columns.items()}
        for key, (_, pad) in self.windows.items():
            item[f"{key}_is_pad"] = pad[row]
        for key, (rows, _) in self.windows.items():
            item[key] = self.columns[key][rows[row]]
        item["task"] = self.tasks[int(item["task_index"])]
        if self.subtasks is not None:
            item["subtask"] = self.subtasks[int(item["subtask_index"])]
        return item


def _window(dataset: Any, columns: dict[str, Any], deltas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every row's window: hf_dataset rows of ``index + deltas`` clamped to its episode, and is_pad where
    the unclamped index is outside it (``LeRobotDataset._get_query_indices``, vectorized)."""
    eps = dataset.meta.episodes
    ep_from = np.asarray([int(x) for x in eps["dataset_from_index"]], dtype=np.int64)
    ep_to = np.asarray([int(x) for x in eps["dataset_to_index"]], dtype=np.int64)
    episode = columns["episode_index"].numpy()
    start, end = ep_from[episode][:, None], ep_to[episode][:, None]
    pos = columns["index"].numpy()[:, None] + deltas[None, :]
    query = np.maximum(start, np.minimum(end - 1, pos))
    pad = (pos < start) | (pos >= end)
    to_relative = dataset._absolute_to_relative_idx
    if to_relative is None:
        return query, pad
    lookup = np.full(int(query.max()) + 1, -1, dtype=np.int64)
    for absolute, relative in to_relative.items():
        if absolute <= query.max():
            lookup[absolute] = relative
    rows = lookup[query]
    if (rows < 0).any():
        raise ValueError("a window reaches a frame outside the loaded episodes")
    return rows, pad


def attach(dataset: Any) -> tuple[str, str]:
    """Hold ``dataset``'s items in memory when it can be; returns (the path taken, a note on it)."""
    reason = unsupported(dataset)
    if reason is None:
        try:
            table = FrameTable(dataset)
        except ValueError as e:
            reason = str(e)
        else:
            dataset.__dict__[ATTR] = table
            windows = ", ".join(f"{k} {len(v[0][0])}" for k, v in table.windows.items()) or "none"
            return MEMORY, f"{len(table)} frames, {table.nbytes / 2**20:.1f} MiB, windows: {windows}"
    return LEROBOT, reason


def install(dataset_cls: Any) -> None:
    """Route ``dataset_cls.__getitem__`` to the instance's FrameTable where ``attach`` gave it one."""
    read = dataset_cls.__getitem__

    def getitem(self, idx):
        table = self.__dict__.get(ATTR)
        return read(self, idx) if table is None else table.item(idx)

    dataset_cls.__getitem__ = getitem


def wrap_make_dataset(make_dataset: Any, report: Any = print) -> Any:
    """LeRobot's ``make_dataset`` followed by ``attach``; ``report`` gets the line naming the path taken."""

    def make(cfg):
        dataset = make_dataset(cfg)
        path, note = attach(dataset)
        report(f"{DATA_PATH_MARK} {path}: {note}", flush=True)
        return dataset

    return make
