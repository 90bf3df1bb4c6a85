"""The warm evaluator: its reports are the cold ``evaluate_policy``'s (all but ``seconds``), from one env pool
started once and one policy whose weights are swapped per checkpoint."""

from __future__ import annotations

from demokit.evaluation import EvalConfig, evaluate_policy
from demokit.evaluation.warm import WarmEvaluator
from demokit.formats.maniskill.validate import validate
from demokit.hashing import sha256_file
from demokit.training import checkpoint_dirs


def _cfg(policy, **kw) -> EvalConfig:
    base = {"episodes": 3, "seed": 100, "max_episode_steps": 6, "envs": 2}
    return EvalConfig(policy, "PickCube-v1", **{**base, **kw})


def _fields(report: dict) -> dict:
    return {k: v for k, v in report.items() if k != "seconds"}


def test_warm_evaluations_equal_cold_ones_with_one_pool(run, tmp_path):
    """Two checkpoints of one run (the second recorded), then the first again with one env and 2 actions a
    chunk: each report equals its cold evaluation's, the recording byte for byte, and the pool's workers
    are started once and kept (the same processes throughout)."""
    first, second = (p for _, p in checkpoint_dirs(run))
    evals = [
        (first, {}),
        (second, {"record": "rec"}),
        (first, {"envs": 1, "action_steps": 2}),
    ]
    cold, warm_reports = [], []
    for policy, kw in evals:
        rec = {"record": tmp_path / f"cold-{kw['record']}"} if "record" in kw else {}
        cold.append(evaluate_policy(_cfg(policy, **{**kw, **rec})))
    with WarmEvaluator() as warm:
        pids = None
        for policy, kw in evals:
            rec = {"record": tmp_path / f"warm-{kw['record']}"} if "record" in kw else {}
            warm_reports.append(warm.evaluate(_cfg(policy, **{**kw, **rec})))
            now = [p.pid for p in warm.pool.procs]
            assert pids is None or now == pids
            pids = now
        counts, startup = dict(warm.counts), dict(warm.startup)
    assert warm.pool is None  # closed
    assert counts == {"evaluations": 3, "pool_starts": 1, "policy_loads": 1, "weight_loads": 2}
    assert set(startup) == {"policy_load", "envs_ready"}
    for c, w in zip(cold, warm_reports, strict=True):
        assert _fields(w) == _fields(c)
    assert [c["envs"] for c in cold] == [2, 2, 1]
    returns = [[r["return"] for r in c["per_seed"]] for c in cold]
    assert returns[0] != returns[1] and returns[0] != returns[2]  # the checkpoints and options really differ
    assert validate(tmp_path / "warm-rec" / "trajectory.h5") == []
    assert sha256_file(tmp_path / "warm-rec" / "trajectory.h5") == sha256_file(
        tmp_path / "cold-rec" / "trajectory.h5"
    )


def test_a_study_eval_spec_is_scored_by_one_warm_evaluator(run, tmp_path, monkeypatch):
    """The study's eval child (``run_spec``): every entry through one pool, closed after the last report."""
    import json

    import demokit.evaluation.warm as warm
    from demokit.study.eval_child import run_spec, spec_entry

    pools: list[str] = []

    class CountedPool(warm.LockstepEnvs):
        def __init__(self, *args, **kwargs):
            pools.append("started")
            super().__init__(*args, **kwargs)

        def close(self):
            if self.procs:
                pools.append("closed")
            super().close()

    monkeypatch.setattr(warm, "LockstepEnvs", CountedPool)
    entries = [
        spec_entry(_cfg(p, episodes=1, envs=1, max_episode_steps=3), tmp_path / f"step_{s}.json")
        for s, p in checkpoint_dirs(run)
    ]
    run_spec(json.loads(json.dumps(entries)))
    assert pools == ["started", "closed"]
    reports = [json.loads((tmp_path / f"step_{s}.json").read_text()) for s, _ in checkpoint_dirs(run)]
    assert [r["checkpoint_step"] for r in reports] == [1, 2]
