"""The PPO experts that ship in demokit/experts/trained/: their folders, their unseen-seed scores, and
`demokit generate --expert ppo:ENV_ID` on a checkout that has nothing else (the card states the score)."""

from __future__ import annotations

import csv
import json

import pytest

from demokit.errors import BadInput
from demokit.evaluation.stats import wilson_interval
from demokit.experts import make_expert
from demokit.experts.shipped import TRAINED_DIR, expert_location, shipped_experts
from demokit.hashing import sha256_file

PUSH_ID = "PushCube-v1"
MAX_FILE_BYTES = 5 * 1024 * 1024  # no Git LFS: every tracked file stays under 5 MB


def test_pushcube_ships():
    assert PUSH_ID in shipped_experts()


@pytest.mark.parametrize("env_id", shipped_experts())
def test_each_shipped_expert_has_its_training_record_and_unseen_scores(env_id):
    folder = TRAINED_DIR / env_id
    m = json.loads((folder / "manifest.json").read_text())
    assert m["kind"] == "expert" and m["parameters"]["env_id"] == env_id
    for out in m["outputs"]:
        assert sha256_file(folder / out["path"]) == out["sha256"], out["path"]
    assert all(p.stat().st_size < MAX_FILE_BYTES for p in folder.iterdir())
    seeds = m["seeds"]
    unseen = set(seeds["unseen_eval"])
    used = set(seeds["train_reset_seeds"]) | set(seeds["curve_eval"]) | set(seeds["final_eval"])
    assert len(unseen) == 100 and not unseen & used
    rows = list(csv.DictReader(open(folder / "unseen_eval.csv")))
    assert sorted(int(r["seed"]) for r in rows) == sorted(unseen)
    ok = sum(r["success"] == "True" for r in rows)
    assert m["results"]["unseen_success"] == round(ok / 100, 4)
    assert m["results"]["unseen_success_ci95"] == [round(x, 4) for x in wilson_interval(ok, 100)]
    assert "/work/" not in (folder / "manifest.json").read_text()


def test_a_path_that_exists_wins_over_a_shipped_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert expert_location(PUSH_ID) == TRAINED_DIR / PUSH_ID
    (tmp_path / PUSH_ID).mkdir()
    assert expert_location(PUSH_ID).resolve() == (tmp_path / PUSH_ID).resolve()


def test_an_unknown_expert_names_the_shipped_ones():
    with pytest.raises(BadInput, match=r"no such PPO checkpoint \(shipped experts, by env id: .*PushCube-v1"):
        make_expert("ppo:StackCube-v1", "StackCube-v1")
    with pytest.raises(BadInput, match="trained for PushCube-v1, not PickCube-v1"):
        make_expert(f"ppo:{PUSH_ID}", "PickCube-v1")


def test_generate_with_the_shipped_expert_records_it_and_the_card_states_its_score(run_cli, tmp_path):
    out = tmp_path / "gen"
    rc, _, err = run_cli(
        "generate", "--env", PUSH_ID, "--expert", f"ppo:{PUSH_ID}", "--n", "2", "--max-attempts", "6",
        "--out", out,
    )  # fmt: skip
    assert rc == 0, err
    m = json.loads((out / "manifest.json").read_text())
    assert m["results"]["successes"] == 2
    shipped = json.loads((TRAINED_DIR / PUSH_ID / "manifest.json").read_text())
    checkpoint = [i for i in m["inputs"] if i["role"] == "expert checkpoint"]
    assert [i["sha256"] for i in checkpoint] == [sha256_file(TRAINED_DIR / PUSH_ID / "model.zip")]
    (parent,) = [p for p in m["parents"] if p["kind"] == "expert"]
    assert parent["results"]["unseen_success"] == shipped["results"]["unseen_success"]
    rc, _, err = run_cli("card", out, "--out", tmp_path / "card.md")
    assert rc == 0, err
    card = (tmp_path / "card.md").read_text()
    assert "### Expert" in card
    assert f"| unseen_success | `{shipped['results']['unseen_success']}` |" in card
    assert str(tmp_path) not in card and str(TRAINED_DIR) not in json.dumps(m)
