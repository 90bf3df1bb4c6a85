"""Studies: grids of train/eval runs with the reference work's metrics and plots (``demokit study``)."""

from demokit.study.config import Condition, Stage, StudyConfig, load_study
from demokit.study.metrics import condition_metrics, saturation, steps_to_threshold
from demokit.study.runner import StudyOptions, StudyResult, plan_study, run_study

__all__ = [
    "Condition",
    "Stage",
    "StudyConfig",
    "StudyOptions",
    "StudyResult",
    "condition_metrics",
    "load_study",
    "plan_study",
    "run_study",
    "saturation",
    "steps_to_threshold",
]
