"""Nested seeded splits (``subsample``), merges (``merge``), and the group-copy helpers they share."""

from demokit.splits.merge import MergeResult, merge
from demokit.splits.seed_plan import eligible, parse_int_list, parse_val, permutation, plan_seed
from demokit.splits.subsample import SplitGrid, SplitResult, subsample, subsample_many

__all__ = [
    "MergeResult",
    "SplitGrid",
    "SplitResult",
    "eligible",
    "merge",
    "parse_int_list",
    "parse_val",
    "permutation",
    "plan_seed",
    "subsample",
    "subsample_many",
]
