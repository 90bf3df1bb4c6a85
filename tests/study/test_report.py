"""studies/report.py on the committed synthetic v2 fixture (tests/data/study_v2_fixture, made by its
make_fixture.py): per-run choices and summaries, and each statistic against a hand computation or scipy."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

REPO = Path(__file__).resolve().parents[2]
FIXTURE = REPO / "tests" / "data" / "study_v2_fixture"
sys.path.insert(0, str(REPO / "studies"))
import report  # noqa: E402
import report_tables  # noqa: E402
import stats  # noqa: E402
from report_data import (  # noqa: E402
    Cell,
    Design,
    Run,
    build_runs,
    choose_checkpoint,
    design_from_config,
    first_reaching,
    infer_design,
    read_episodes,
    run_summary,
)

from demokit.study.episode_csv import EPISODE_COLUMNS  # noqa: E402

SCRATCH, TRANSFER = "scratch PushCube-v1 n25", "transfer PickCube-v1 n25->PushCube-v1 n25"


@pytest.fixture(scope="module")
def data():
    return report.analyze("study_v2_fixture", FIXTURE)


@pytest.fixture(scope="module")
def summaries():
    runs = build_runs(read_episodes(FIXTURE))
    design = infer_design(runs)
    return {(r.condition, r.seed): run_summary(r, design) for r in runs.values()}


def _make_fixture():
    spec = importlib.util.spec_from_file_location("make_fixture", FIXTURE / "make_fixture.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fixture_is_its_generator_output_in_demokit_format():
    mod = _make_fixture()
    files = sorted((FIXTURE / "episodes").glob("*.csv"))
    assert len(files) == 6
    for cond in mod.SPEC:
        for seed in mod.SPEC[cond]:
            rows = mod.run_rows(cond, seed)
            with (FIXTURE / "episodes" / f"{rows[0]['run']}.csv").open(newline="") as fh:
                reader = csv.DictReader(fh)
                assert tuple(reader.fieldnames) == EPISODE_COLUMNS
                assert list(reader) == [{k: str(v) for k, v in r.items()} for r in rows]


def test_bad_header_and_duplicate_episode_refused(tmp_path):
    (tmp_path / "episodes").mkdir()
    f = tmp_path / "episodes" / "x.csv"
    f.write_text(",".join(reversed(EPISODE_COLUMNS)) + "\n")
    with pytest.raises(ValueError, match="columns"):
        read_episodes(tmp_path)
    src = (FIXTURE / "episodes" / "PushCube-v1-n25-400st-ev100-seed0.csv").read_text().splitlines()
    f.write_text("\n".join([*src, src[1]]) + "\n")
    with pytest.raises(ValueError, match="twice"):
        build_runs(read_episodes(tmp_path))


def test_checkpoint_chosen_on_validation_ties_earliest_step0_excluded(summaries):
    assert choose_checkpoint([1, 2, 3], [0.5, 1.0, 1.0]) == 2
    # scratch seed 1: val best at 200 and 300 (tie -> 200), where test is 0.5 (test's best is 0.75 at 400)
    s = summaries[(SCRATCH, 1)]
    assert (s["chosen_step"], s["success_once"]["chosen"], s["success_once"]["best"]) == (200, 0.5, 0.75)
    assert s["success_at_end"]["chosen"] == 0.25  # the same checkpoint for the other metric
    assert summaries[(SCRATCH, 0)]["chosen_step"] == 400
    assert summaries[(SCRATCH, 2)]["chosen_step"] == 300  # tie 300/400
    assert summaries[(TRANSFER, 0)]["chosen_step"] == 100  # val equal everywhere
    # transfer seed 1: val 2/2 at step 0 (zero-shot) is not a candidate; 1/2, 2/2, 2/2, 2/2 after
    assert summaries[(TRANSFER, 1)]["chosen_step"] == 200


def test_final_last3_auc(summaries):
    once = summaries[(SCRATCH, 0)]["success_once"]  # test 1/4, 2/4, 3/4, 4/4 at 100..400
    assert once["final"] == 1.0 and once["last3"] == pytest.approx(0.75)
    assert once["auc"] == pytest.approx(100 * (0.375 + 0.625 + 0.875) / 300)
    end = summaries[(SCRATCH, 0)]["success_at_end"]  # 0, 1/4, 2/4, 3/4
    assert end["auc"] == pytest.approx(0.375) and end["last3"] == pytest.approx(0.5)
    # transfer: step 0 is not part of the AUC (over 100..400 only)
    t = summaries[(TRANSFER, 0)]["success_once"]  # 3/4, 1, 1, 1
    assert t["auc"] == pytest.approx((100 * (0.875 + 1 + 1)) / 300)


def test_condition_means_and_bootstrap(data):
    c = data["conditions"][SCRATCH]["success_once"]["chosen"]
    assert c["values"] == [1.0, 0.5, 0.75] and c["mean"] == pytest.approx(0.75)
    assert 0.5 <= c["ci"][0] < 0.75 < c["ci"][1] <= 1.0
    assert report.analyze("study_v2_fixture", FIXTURE)["conditions"] == data["conditions"]  # seeded
    # exact bootstrap distribution of the mean of (0, 0, 1): 1 has mass 1/27 > 2.5%, 0 has 8/27
    assert stats.bootstrap_mean_ci([0, 0, 1], seed=1) == (0.0, 1.0)
    assert stats.bootstrap_mean_ci([0.4] * 5, seed=1) == pytest.approx((0.4, 0.4))
    # stratified and independent: each mean is 0 or 1 with 1/4, so a difference of -1 or +1 has 1/16 each;
    # resampling both sides with the same indices would give 0 every time
    assert stats.bootstrap_diff_ci([0, 1], [0, 1], seed=2) == (-1.0, 1.0)


def test_welch_by_hand(data):
    a, b = [0.75, 0.75, 1.0], [1.0, 0.5, 0.75]  # transfer / scratch val-chosen success_once
    row = next(r for r in data["comparisons"] if (r["metric"], r["summary"]) == ("success_once", "chosen"))
    assert (row["a"], row["b"]) == (TRANSFER, SCRATCH) and row["diff"] == pytest.approx(1 / 12)
    va, vb = np.var(a, ddof=1) / 3, np.var(b, ddof=1) / 3
    t = (np.mean(a) - np.mean(b)) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / 2 + vb**2 / 2)
    assert row["welch"]["t"] == pytest.approx(t) and t == pytest.approx(0.5)
    assert row["welch"]["df"] == pytest.approx(df)
    assert row["welch"]["p"] == pytest.approx(2 * sps.t.sf(abs(t), df))
    assert row["welch"]["p_holm"] == row["welch"]["p"]  # a family of one
    assert stats.welch([0.5, 0.5], [0.5, 0.5])["p"] is None


def test_exact_permutation():
    r = stats.permutation_test([1, 2, 3], [4, 5, 6])
    assert r == {"p": 0.1, "exact": True, "relabelings": 20}  # only the two extreme labelings
    # [1,2] vs [3,4]: of the 6 splits, mean differences -2, -1, 0, 0, 1, 2
    assert stats.permutation_test([1, 2], [3, 4])["p"] == pytest.approx(2 / 6)
    sampled = stats.permutation_test([1, 2], [3, 4], seed=3, max_exact=1)
    assert not sampled["exact"] and sampled["p"] == pytest.approx(1 / 3, abs=0.02)
    # 5 vs 5 (the study's design): scipy's exact test agrees (symmetric null, so 2 min(one-sided) = |d|)
    rng = np.random.default_rng(4)
    a, b = rng.normal(0.7, 0.1, 5), rng.normal(0.6, 0.1, 5)
    ref = sps.permutation_test(
        (a, b), lambda x, y: np.mean(x) - np.mean(y), permutation_type="independent", n_resamples=np.inf
    )
    ours = stats.permutation_test(a, b)
    assert ours["relabelings"] == 252 and ours["p"] == pytest.approx(ref.pvalue)


def test_holm():
    assert stats.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert stats.holm([0.04, 0.01, 0.02]) == pytest.approx([0.04, 0.03, 0.04])
    adjusted = stats.holm([0.01, None, 0.02])  # a missing p still counts in the family
    assert adjusted[1] is None and adjusted[0] == pytest.approx(0.03) and adjusted[2] == pytest.approx(0.04)
    assert stats.holm([0.5, 0.6]) == [1.0, 1.0]


def test_hedges_g_by_hand():
    a, b = [1, 2, 3], [2, 3, 4, 5]
    sp = math.sqrt((2 * 1.0 + 3 * (5 / 3)) / 5)
    assert stats.hedges_g(a, b) == pytest.approx(-1.5 / sp * (1 - 3 / 19))
    assert stats.hedges_g([1, 1], [1, 1]) is None


def test_wilson(data):
    for k, n in ((3, 4), (0, 12), (12, 12), (8, 12), (37, 50)):
        ref = sps.binomtest(k, n).proportion_ci(method="wilson")
        assert stats.wilson(k, n) == pytest.approx((ref.low, ref.high))
    p = 8 / 12
    z = stats.Z95
    centre = (p + z * z / 24) / (1 + z * z / 12)
    half = z / (1 + z * z / 12) * math.sqrt(p * (1 - p) / 12 + z * z / (4 * 144))
    # transfer, test success_once at step 100 pooled over seeds: 3 + 3 + 2 of 12
    row = next(r for r in data["pooled"][TRANSFER]["test"]["success_once"] if r["step"] == 100)
    assert (row["k"], row["n"], row["runs"]) == (8, 12, 3)
    assert (row["lo"], row["hi"]) == pytest.approx((centre - half, centre + half))


def test_steps_to_threshold_censored(data):
    s = data["threshold"][SCRATCH]  # only seed 0 reaches 0.8 (at 400); the others are censored there
    assert (s["reached"], s["runs"], s["km_median"]) == (1, 3, None)
    assert s["per_run"] == [400, "> 400", "> 400"] and s["censored_at"] == 400
    t = data["threshold"][TRANSFER]  # 200, 300, 200
    assert (t["reached"], t["km_median"], t["per_run"]) == (3, 200.0, [200, 300, 200])
    # Kaplan-Meier by hand: S = 4/5, 3/5, 2/5 at 350, 700, 1050 -> 1050 (not 700, the median of the reached)
    assert stats.km_median([350, 700, 1050, 2100, 2100], [True, True, True, False, False]) == 1050
    # a run censored early leaves the risk set: S = 0.8, 0.8 * 2/3, 0.8 * 2/3 * 1/2 -> 1400
    assert stats.km_median([350, 700, 1050, 1400, 2100], [True, False, True, True, False]) == 1400
    assert stats.km_median([350, 700, 2100, 2100, 2100], [True, True, False, False, False]) is None
    # a source already at the threshold zero-shot needs 0 target steps
    run = Run(TRANSFER, 0, "r", {("curve", "test", 0): Cell(5, 4, 4), ("curve", "test", 100): Cell(5, 5, 5)})
    assert first_reaching(run, Design((100,), 0.8)) == (0, True)
    assert first_reaching(run, Design((100,), 0.9)) == (100, True)


def test_levene_brown_forsythe_and_power():
    groups = [[0.7, 0.8, 0.74, 0.9, 0.6], [0.78, 0.8, 0.79, 0.81, 0.8], [0.5, 0.9, 0.7, 0.95, 0.6]]
    for center, middle in (("median", np.median), ("mean", np.mean)):
        dev = [np.abs(np.asarray(g) - middle(g)) for g in groups]  # Levene = one-way ANOVA on |x - centre|
        ref = sps.f_oneway(*dev)
        r = stats.levene(groups, center)
        assert r["W"] == pytest.approx(ref.statistic) and r["p"] == pytest.approx(ref.pvalue)
        batch = [np.asarray([g, g[::-1]]) for g in groups]  # two data sets at once, the same values
        assert stats.levene_w(batch, center) == pytest.approx([ref.statistic] * 2)
    assert stats.levene([[0.5, 0.5], [0.7, 0.7]]) == {"W": None, "p": None}
    power = {(c, x): stats.levene_power([5, 5, 5], x, c, sims=10_000, seed=5) for c in stats.CENTERS
             for x in (1.0, 2.0, 4.0)}  # fmt: skip
    # Levene near its level under the null; Brown-Forsythe conservative with 5 seeds; power grows with the ratio
    assert 0.03 <= power["mean", 1.0] <= 0.11 and power["median", 1.0] <= 0.05
    for c in stats.CENTERS:
        assert power[c, 1.0] < power[c, 2.0] < power[c, 4.0] < 1


def test_variance_tests_per_mode():
    conds = {}
    for name, vals in (
        ("scratch PushCube-v1 n25", [0.5, 0.9, 0.7]),
        ("scratch PushCube-v1 n50", [0.7, 0.75, 0.8]),
        ("transfer PickCube-v1 n25->PushCube-v1 n25", [0.8, 0.85, 0.9]),
    ):
        d = report.describe(vals, 0)
        conds[name] = {**report_tables.parse_condition(name), "complete_runs": 3}
        conds[name].update({m: {s: d for s in report.SUMMARIES} for m in report.METRICS})
    out = report.variance_tests("t", conds)
    assert {v["mode"] for v in out} == {"scratch"} and len(out) == 8  # transfer has one size only
    v = out[0]
    ref = sps.levene([0.5, 0.9, 0.7], [0.7, 0.75, 0.8], center="median")
    assert v["tests"]["median"]["p"] == pytest.approx(ref.pvalue)
    assert set(v["power"]["mean"]) == {"1.0", "2.0", "4.0"} and v["seeds"] == [3, 3]


def test_comparison_families():
    names = [
        "scratch PushCube-v1 n25",
        "transfer PickCube-v1 n25->PushCube-v1 n25",
        "transfer PickCube-v1 n50->PushCube-v1 n25",
        "transfer PickCube-v1 n100->PushCube-v1 n25",
        "scratch PushCube-v1 n50",
        "transfer PickCube-v1 n50->PushCube-v1 n50",
    ]
    conds = {n: report_tables.parse_condition(n) for n in names}
    pairs = report.comparison_pairs(conds)
    short = [(f, report_tables.short(a), report_tables.short(b)) for f, a, b in pairs]
    assert sorted(p for p in short if p[0] == "transfer vs scratch") == sorted(
        [
            ("transfer vs scratch", "transfer n25->n25", "scratch n25"),
            ("transfer vs scratch", "transfer n50->n25", "scratch n25"),
            ("transfer vs scratch", "transfer n100->n25", "scratch n25"),
            ("transfer vs scratch", "transfer n50->n50", "scratch n50"),
        ]
    )
    assert sorted(p[1:] for p in short if p[0] == "source size") == [
        ("transfer n100->n25", "transfer n25->n25"),
        ("transfer n100->n25", "transfer n50->n25"),
        ("transfer n50->n25", "transfer n25->n25"),
    ]


def test_forgetting_zero_shot_plateau(data):
    f = data["forgetting"][TRANSFER]["success_once"]  # source 4, 3, 4 of 4; after 2, 3, 1 of 4
    assert f["source"]["mean"] == pytest.approx(11 / 12) and f["after"]["mean"] == pytest.approx(0.5)
    assert f["share_kept"] == pytest.approx(6 / 11)
    assert f["share_kept_ci"][0] <= 6 / 11 <= f["share_kept_ci"][1]
    assert SCRATCH not in data["forgetting"] and SCRATCH not in data["zero_shot"]
    z = data["zero_shot"][TRANSFER]
    assert z["test"]["success_once"]["mean"] == pytest.approx(5 / 12)
    assert (z["test"]["success_once"]["pooled"]["k"], z["test"]["success_once"]["pooled"]["n"]) == (5, 12)
    assert z["val"]["success_once"]["mean"] == pytest.approx(4 / 6)
    p = data["plateau"][SCRATCH]  # mean curve 1/6, 5/12, 2/3, 5/6: best 5/6, last 3 23/36
    assert p["best"] == pytest.approx(5 / 6) and p["last3"] == pytest.approx(23 / 36) and not p["within"]
    assert data["plateau"][TRANSFER]["within"]  # 2/3, 11/12, 11/12, 11/12


def test_incomplete_run_left_out(tmp_path):
    shutil.copytree(FIXTURE / "episodes", tmp_path / "episodes")
    f = tmp_path / "episodes" / "PushCube-v1-n25-400st-ev100-seed2.csv"
    lines = f.read_text().splitlines()
    f.write_text("\n".join(x for x in lines if ",val,400," not in x) + "\n")
    out = report.analyze("t", tmp_path, Design((100, 200, 300, 400)))
    assert out["incomplete_runs"] == ["PushCube-v1-n25-400st-ev100-seed2"]
    assert out["conditions"][SCRATCH]["complete_runs"] == 2 and out["conditions"][SCRATCH]["runs"] == 3
    assert out["threshold"][SCRATCH]["runs"] == 2


def test_design_from_study_toml():
    d = design_from_config(REPO / "studies" / "transfer_v2.toml")
    assert d == Design((350, 700, 1050, 1400, 1750, 2100), 0.8)


def test_main_writes_results_and_marker_block(tmp_path, data):
    shutil.copytree(FIXTURE, tmp_path / "study_v2_fixture")
    doc = tmp_path / "STUDY.md"
    doc.write_text(f"# prose\n\n{report.BEGIN}\nold\n{report.END}\n\nmore prose\n")
    report.main(["--results", str(tmp_path), "--configs", str(tmp_path), "--studies", "study_v2_fixture",
                 "--doc", str(doc), "--write"])  # fmt: skip
    text = doc.read_text()
    assert text.startswith(f"# prose\n\n{report.BEGIN}\n### study_v2_fixture\n")
    assert text.endswith(f"{report.END}\n\nmore prose\n") and "old" not in text
    assert f"| {SCRATCH} | 3/3 | 0.75 [" in text
    folder = tmp_path / "study_v2_fixture"
    saved = json.loads((folder / "report.json").read_text())
    assert saved["conditions"][SCRATCH]["success_once"]["chosen"]["mean"] == pytest.approx(0.75)
    assert saved["plots"] == ["report_curves_step.png", "report_curves_total_step.png"]
    for name in saved["plots"]:
        assert (folder / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    full = (folder / "report.md").read_text()
    assert "Per run, test seeds" in full and "Per run, test seeds" not in text  # per-run rows: report.md only
    assert "| success_at_end val-chosen |" in full and "| success_at_end val-chosen |" not in text
    assert "| success_once val-chosen |" in text


def test_v1_studies_keep_their_table():
    table = report_tables.legacy_table(
        "cpu_transfer", REPO / "studies" / "results" / "cpu_transfer" / "study.json"
    )
    assert "| scratch PushCube-v1 n25 | 3 | 5/5/5 | 0.78 ± 0.04 | 900 ± 0 (3/3) | 1200 ± 0 (1/3) |" in table
