"""Evaluation in the ManiSkill simulator (``demokit eval``)."""

from demokit.evaluation.evaluate import EvalConfig, eval_plan, evaluate_policy, report_rows
from demokit.evaluation.observation import ObservationBuilder, layout_for_env
from demokit.evaluation.stats import wilson_interval

__all__ = [
    "EvalConfig",
    "ObservationBuilder",
    "eval_plan",
    "evaluate_policy",
    "layout_for_env",
    "report_rows",
    "wilson_interval",
]
