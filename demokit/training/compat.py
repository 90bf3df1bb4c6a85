"""Can a checkpoint be fine-tuned on (or evaluated with) a dataset? Same layout, same shapes, or a refusal
that names the export options that would make them match."""

from __future__ import annotations

from demokit.errors import BadInput
from demokit.layout import GROUPS, Layout
from demokit.training.checkpoint import Checkpoint
from demokit.training.dataset import DatasetFacts


def _layout_desc(layout: Layout | None) -> str:
    if layout is None:
        return "unknown layout"
    return f"layout of {', '.join(layout.env_ids)} (align {layout.align})"


def _fix_hint(ck: Layout | None, ds: Layout | None, ds_envs: list[str]) -> str:
    envs = list(dict.fromkeys([*(ck.env_ids if ck else []), *(ds.env_ids if ds else ds_envs)]))
    align = ck.align if ck else (ds.align if ds else "fields")
    return (
        f"export both tasks' data with `demokit export --pad-to {','.join(envs)} --align {align}` "
        "(one shared layout), train the source checkpoint on that export, then fine-tune"
    )


def check_init_compatible(ckpt: Checkpoint, data: DatasetFacts) -> None:
    """Raise BadInput unless the checkpoint's layout and feature shapes equal the dataset's."""
    ck_shapes, ds_shapes = ckpt.shapes(), data.shapes()
    hint = _fix_hint(ckpt.layout, data.layout, data.env_ids)
    diffs = [
        f"{k}: checkpoint {ck_shapes.get(k)} vs dataset {ds_shapes.get(k)}"
        for k in sorted(set(ck_shapes) | set(ds_shapes))
        if ck_shapes.get(k) != ds_shapes.get(k)
    ]
    if diffs:
        raise BadInput(
            f"`init_from` {ckpt.pretrained}: shapes differ ({'; '.join(diffs)}); checkpoint has the "
            f"{_layout_desc(ckpt.layout)}, the dataset the {_layout_desc(data.layout)}: {hint}"
        )
    if ckpt.layout is not None and data.layout is not None:
        mismatched = [g for g in GROUPS if ckpt.layout.dim_names(g) != data.layout.dim_names(g)] + (
            ["align"] if ckpt.layout.align != data.layout.align else []
        )
        if mismatched:
            raise BadInput(
                f"`init_from` {ckpt.pretrained}: same shapes but the dimensions mean different things "
                f"({', '.join(mismatched)} differ: checkpoint {_layout_desc(ckpt.layout)}, dataset "
                f"{_layout_desc(data.layout)}): {hint}"
            )
