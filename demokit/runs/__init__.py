"""One training run and its evaluations, as every orchestrator sees it (``run_spec``)."""

from demokit.runs.train_evaluate import LAST, RunEval, RunSpec, StageOutcome

__all__ = ["LAST", "RunEval", "RunSpec", "StageOutcome"]
