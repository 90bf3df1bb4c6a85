"""RunSpec, the one train-then-evaluate of the main job and the study: what is done, what is trained (in
order, under the caller's lock), which evaluations are scored and in what order, and which checkpoint each
one scores. Real trainings and evaluations through it: tests/study/test_study.py and
tests/pipeline/test_pipeline.py."""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest

from demokit.errors import DemokitError
from demokit.evaluation.evaluate import EvalConfig
from demokit.names import MANIFEST_FILE
from demokit.runs import LAST, RunEval, RunSpec, train_evaluate
from demokit.training.checkpoint import CHECKPOINTS_DIR, LEROBOT_DIR, PRETRAINED_DIR
from demokit.training.trainer import TrainConfig, TrainResult


def _stage(tmp: Path, name: str, init: Path | None = None) -> TrainConfig:
    return TrainConfig(dataset=tmp / "data", out=tmp / "stages" / name, steps=10, init_from=init)


def _eval(tmp: Path, stage: Path, name: str, checkpoint=None, shared=None) -> RunEval:
    return RunEval(
        EvalConfig(policy=stage, env_id="PushCube-v1"), tmp / "evals" / f"{name}.json", checkpoint, shared
    )


def _finish(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("{}")


def _two_stage_run(tmp: Path) -> RunSpec:
    source = _stage(tmp, "source")
    target = _stage(tmp, "target", init=source.out)
    evals = (
        _eval(tmp, target.out, "step10", checkpoint=10),
        _eval(tmp, source.out, "source-on-target", checkpoint=LAST, shared="source"),
        _eval(tmp, target.out, "step20", checkpoint=20),
    )
    return RunSpec("target", (source, target), evals)


@pytest.fixture
def trainings(monkeypatch):
    """train_policy replaced by one that records the order and writes the run folder's manifest."""
    done: list[str] = []

    def fake_train(cfg: TrainConfig) -> TrainResult:
        done.append(cfg.out.name)
        _finish(cfg.out / MANIFEST_FILE)
        return TrainResult(cfg.out, cfg.steps or 0, [], 0.0, None)

    monkeypatch.setattr(train_evaluate, "train_policy", fake_train)
    return done


def test_stages_train_in_order_and_done_ones_are_reused(tmp_path, trainings):
    run = _two_stage_run(tmp_path)
    _finish(run.stages[0].out / MANIFEST_FILE)  # the source trained by another run
    log: list[str] = []
    outcomes = run.train(log=log.append)
    assert trainings == ["target"] and log == ["train target"]
    assert [o.result is None for o in outcomes] == [True, False]
    assert run.is_trained() and not run.is_done()  # trained, not evaluated
    assert [o.result is None for o in run.train()] == [True, True]  # nothing left to train
    run.train(redo=True)
    assert trainings == ["target", "source", "target"]


def test_train_upto_and_the_lock_names_each_stage_folder(tmp_path, trainings):
    run = _two_stage_run(tmp_path)
    held: list[str] = []

    @contextlib.contextmanager
    def lock(name: str):
        held.append(name)
        yield

    run.train(lock=lock, upto=-1)
    assert trainings == ["source"] and held == [str(run.stages[0].out)]


def test_shared_evaluations_go_first_under_their_lock(tmp_path):
    run = _two_stage_run(tmp_path)
    calls: list[tuple[str, list[str]]] = []
    state = {"lock": ""}

    @contextlib.contextmanager
    def lock(name: str):
        state["lock"] = name
        yield
        state["lock"] = ""

    def score(evals: list[RunEval]) -> None:
        calls.append((state["lock"], [e.out.stem for e in evals]))
        for e in evals:
            _finish(e.out)

    handed = run.evaluate(score, lock=lock)
    assert calls == [("evaluate source", ["source-on-target"]), ("", ["step10", "step20"])]
    assert [e.out.stem for e in handed] == ["source-on-target", "step10", "step20"]
    assert run.is_done() and run.evaluate(score) == []  # all there: nothing handed on
    assert [e.out.stem for e in run.evaluate(score, redo=True, shared_only=True)] == ["source-on-target"]


def test_train_and_evaluate_does_nothing_for_a_done_run(tmp_path, trainings):
    run = _two_stage_run(tmp_path)
    for e in run.evals:
        _finish(e.out)
    assert run.train_and_evaluate(lambda evals: pytest.fail("scored a done run")) is None
    assert trainings == []  # every evaluation there: no stage trained, even with no checkpoints


def test_train_and_evaluate_trains_then_scores(tmp_path, trainings):
    run = _two_stage_run(tmp_path)
    scored: list[str] = []
    outcomes = run.train_and_evaluate(lambda evals: scored.extend(e.out.stem for e in evals))
    assert trainings == ["source", "target"] and [o.config.out.name for o in outcomes] == trainings
    assert scored == ["source-on-target", "step10", "step20"]
    assert run.train_and_evaluate(lambda evals: None, evaluate=False) is not None  # reports not written


def _checkpoint(stage: Path, step: int) -> Path:
    d = stage / LEROBOT_DIR / CHECKPOINTS_DIR / f"{step:06d}" / PRETRAINED_DIR
    _finish(d / "config.json")
    return d


def test_an_evaluation_scores_the_checkpoint_it_names(tmp_path):
    stage = tmp_path / "stages" / "target"
    first, last = _checkpoint(stage, 10), _checkpoint(stage, 20)
    assert _eval(tmp_path, stage, "a", checkpoint=10).config().policy == first
    assert _eval(tmp_path, stage, "b", checkpoint=LAST).config().policy == last
    assert _eval(tmp_path, stage, "c").config().policy == stage  # the run folder, as it is
    with pytest.raises(DemokitError, match="no checkpoint at step 30"):
        _eval(tmp_path, stage, "d", checkpoint=30).config()
    with pytest.raises(DemokitError, match="no checkpoint at step last"):
        _eval(tmp_path, tmp_path / "stages" / "empty", "e", checkpoint=LAST).config()


def test_a_run_without_evaluations_is_done_when_trained(tmp_path, trainings):
    run = RunSpec("only", (_stage(tmp_path, "only"),))
    assert not run.is_done()
    run.train()
    assert run.is_done() and run.folder == tmp_path / "stages" / "only"
