"""The success-rate report on a hand-made ledger whose counts, intervals and tests are known."""

from __future__ import annotations

import csv
import io
import json
import math

import pytest
from typer.testing import CliRunner

from trials import report
from trials.cli import app
from trials.ledger import Ledger


def add(ledger: Ledger, method: str, scene: str, grounded: bool | None, grasped: bool | None,
        kind: str = "attribute", rig: str = "lab", status: str = "done") -> str:
    trial_id = ledger.start(rig=rig, method=method, instruction=f"pick the thing in {scene}",
                            instruction_kind=kind, scene_id=scene)
    if status == "done":
        ledger.finish(trial_id, grounding_correct=grounded, grasp_success=grasped)
    elif status == "aborted":
        ledger.abort(trial_id, "operator stopped it")
    return trial_id


def build_ledger(path) -> Ledger:
    """ogrg: 10 finished trials, 9 grounded and 8 grasped; 2 aborted (never counted).
    etrg: the same 10 scenes, 7 grounded, 3 grasped; 1 more trial not yet labelled for grasp.
    """
    ledger = Ledger(path)
    for i in range(10):
        kind = "spatial" if i < 4 else "attribute"
        add(ledger, "ogrg", f"s{i}", grounded=i != 9, grasped=i < 8, kind=kind)
        add(ledger, "etrg", f"s{i}", grounded=i < 7, grasped=i in (0, 8, 9), kind=kind)
    add(ledger, "ogrg", "s0", None, None, status="aborted")
    add(ledger, "ogrg", "s1", None, None, status="aborted")
    add(ledger, "etrg", "s10", grounded=True, grasped=None)
    return ledger


@pytest.fixture(scope="module")
def ledger(tmp_path_factory) -> Ledger:
    """Shared by the read-only tests (building it costs a second of fsyncs)."""
    return build_ledger(tmp_path_factory.mktemp("ledger") / "ledger.sqlite")


def test_wilson_interval_matches_hand_computation():
    # 8/10: p = 0.8, z^2/n = 0.38415; centre = (0.8 + 0.19207) / 1.38415 = 0.71675,
    # half = 1.95996 / 1.38415 * sqrt(0.016 + 0.0096) = 0.22658  ->  [0.490, 0.943]
    low, high = report.wilson_interval(8, 10)
    assert (round(low, 3), round(high, 3)) == (0.490, 0.943)
    # 5/5: centre = (1 + 3.84146/10) / (1 + 3.84146/5) = 1.38415 / 1.76829 = 0.78276,
    # half = 1.95996 / 1.76829 * sqrt(3.84146 / 100) = 0.21724  ->  [0.566, 1.000]
    low, high = report.wilson_interval(5, 5)
    assert (round(low, 3), round(high, 3)) == (0.566, 1.0)
    assert report.wilson_interval(0, 0) == (0.0, 1.0)


def test_exact_mcnemar_matches_hand_computation():
    # Discordant pairs 1 vs 7: n = 8, P(X <= 1) = (1 + 8) / 256, two-sided p = 18/256 = 0.0703.
    assert report.mcnemar_exact(1, 7) == pytest.approx(18 / 256)
    assert round(report.mcnemar_exact(7, 1), 4) == 0.0703
    # 0 vs 6: 2 / 64 = 0.03125; equal counts give p = 1; no discordant pairs give p = 1.
    assert report.mcnemar_exact(0, 6) == pytest.approx(2 / 64)
    assert report.mcnemar_exact(4, 4) == 1.0 and report.mcnemar_exact(0, 0) == 1.0


def test_rates_per_method_count_only_labelled_finished_trials(ledger):
    groups = {g.group: g for g in report.group_rates(ledger.rows(), by="method")}
    ogrg, etrg = groups["ogrg"], groups["etrg"]
    assert (ogrg.trials, ogrg.aborted) == (10, 2)
    assert (ogrg.grounding.successes, ogrg.grounding.n, ogrg.grasp.successes, ogrg.grasp.n) == (9, 10, 8, 10)
    assert (etrg.trials, etrg.grounding.n, etrg.grasp.n) == (11, 11, 10)  # one grasp still unlabelled
    assert etrg.grounding.successes == 8 and etrg.grasp.successes == 3
    assert ogrg.grasp.interval == pytest.approx(report.wilson_interval(8, 10))

    table = report.format_table(list(groups.values()), by="method")
    header = table.splitlines()[0]
    assert header.split()[:2] == ["method", "n"] and "grounding %" in header and "grasp success %" in header
    ogrg_line = next(line for line in table.splitlines() if line.startswith("ogrg"))
    assert "90.0  (9/10)  [59.6, 98.2]" in ogrg_line and "80.0  (8/10)  [49.0, 94.3]" in ogrg_line
    assert "2 aborted" in table


def test_grouping_by_kind_rig_and_scene(ledger):
    by_kind = {g.group: g for g in report.group_rates(ledger.rows(method="ogrg"), by="kind")}
    assert by_kind["spatial"].grasp.successes == 4 and by_kind["spatial"].grasp.n == 4
    assert by_kind["attribute"].grasp.successes == 4 and by_kind["attribute"].grasp.n == 6
    assert [g.group for g in report.group_rates(ledger.rows(), by="rig")] == ["lab"]
    by_scene = {g.group: g for g in report.group_rates(ledger.rows(), by="scene")}
    assert by_scene["s9"].grounding.successes == 0 and by_scene["s9"].grasp.successes == 1
    with pytest.raises(ValueError):
        report.group_rates(ledger.rows(), by="colour")


def test_paired_comparison_on_the_same_scenes(ledger):
    grasp = report.compare_methods(ledger.rows(), "ogrg", "etrg", "grasp")
    # Pairs s0..s9: both grasped s0; ogrg only s1..s7 (7); etrg only s8, s9 (2); aborted and
    # unpartnered trials are left out.
    assert (grasp.pairs, grasp.both, grasp.a_only, grasp.b_only, grasp.neither) == (10, 1, 7, 2, 0)
    assert grasp.p_value == pytest.approx(2 * (1 + 9 + 36) / 512)  # b=7, c=2: P(X<=2 | n=9) doubled
    assert not grasp.significant and "not significant at the 0.05 level" in grasp.sentence()

    rows = ledger.rows()
    for i in range(10, 16):  # six more scenes where only ogrg grasps: 13 vs 2 discordant
        rows.append({"id": f"x{i}a", "status": "done", "method": "ogrg", "scene_id": f"s{i}", "instruction": "i", "grasp_success": True})
        rows.append({"id": f"x{i}b", "status": "done", "method": "etrg", "scene_id": f"s{i}", "instruction": "i", "grasp_success": False})
    more = report.compare_methods(rows, "ogrg", "etrg", "grasp")
    assert (more.a_only, more.b_only) == (13, 2)
    expected = 2 * sum(math.comb(15, i) for i in range(3)) / 2**15
    assert more.p_value == pytest.approx(expected) and more.significant
    assert "is significant at the 0.05 level (ogrg is better)" in more.sentence()

    none = report.compare_methods(rows, "ogrg", "nobody", "grounding")
    assert none.pairs == 0 and not none.significant and "cannot be compared" in none.sentence()


def test_csv_json_and_plot_outputs(ledger, tmp_path):
    groups = report.group_rates(ledger.rows())
    parsed = list(csv.DictReader(io.StringIO(report.to_csv(groups))))
    ogrg = next(r for r in parsed if r["method"] == "ogrg")
    assert (ogrg["grasp_successes"], ogrg["grasp_n"], ogrg["grasp_pct"]) == ("8", "10", "80.00")
    assert (ogrg["grasp_low_pct"], ogrg["grasp_high_pct"]) == ("49.02", "94.33")

    comparison = report.compare_methods(ledger.rows(), "ogrg", "etrg", "grounding")
    data = json.loads(report.to_json(groups, comparisons=[comparison]))
    assert data["groups"][0]["grounding"]["successes"] == 9
    assert data["comparisons"][0]["outcome"] == "grounding" and "sentence" in data["comparisons"][0]

    import matplotlib.image as mpimg

    png = report.plot(groups, tmp_path / "plots" / "rates.png")
    image = mpimg.imread(png)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100


def test_cli_report_label_and_list(tmp_path):
    ledger = build_ledger(tmp_path / "ledger.sqlite")  # its own: this test relabels a trial
    runner = CliRunner()
    data = ["--data-dir", str(tmp_path)]

    result = runner.invoke(app, ["report", *data])
    assert result.exit_code == 0, result.output
    assert "80.0  (8/10)  [49.0, 94.3]" in result.output

    result = runner.invoke(app, ["report", "--compare", "ogrg", "etrg", *data])
    assert result.exit_code == 0 and "exact McNemar p = " in result.output

    result = runner.invoke(app, ["report", "--json", "--by", "kind", *data])
    assert result.exit_code == 0 and {g["group"] for g in json.loads(result.output)["groups"]} == {"spatial", "attribute"}

    result = runner.invoke(app, ["report", "--csv", "--plot", str(tmp_path / "p.png"), *data])
    assert result.exit_code == 0 and result.stdout.startswith("method,trials") and (tmp_path / "p.png").is_file()

    # Relabelling etrg's unlabelled trial moves its grasp rate from 3/10 to 4/11.
    unlabelled = next(r for r in ledger.rows(method="etrg") if r["grasp_success"] is None)
    result = runner.invoke(app, ["label", unlabelled["id"], "--grasped", "yes", *data])
    assert result.exit_code == 0 and "grasped yes" in result.output
    result = runner.invoke(app, ["report", "--csv", *data])
    etrg = next(r for r in csv.DictReader(io.StringIO(result.stdout)) if r["method"] == "etrg")
    assert (etrg["grasp_successes"], etrg["grasp_n"]) == ("4", "11")

    result = runner.invoke(app, ["label", "no-such-id", "--grounded", "no", *data])
    assert result.exit_code == 2
    assert result.stderr.strip().count("\n") == 0 and "no trial 'no-such-id'" in result.stderr
    result = runner.invoke(app, ["label", unlabelled["id"], "--grounded", "maybe", *data])
    assert result.exit_code == 2 and "yes or no" in result.stderr

    result = runner.invoke(app, ["list", "-n", "3", *data])
    assert result.exit_code == 0 and len(result.output.strip().splitlines()) == 4  # header + 3


def test_a_failed_trial_counts_as_a_finished_one_and_the_list_shows_it(tmp_path):
    """A trial that could not move (status failed) counts in n and in its labelled rates, as a done one does."""
    ledger = Ledger(tmp_path / "ledger.sqlite")
    add(ledger, "ogrg", "s0", grounded=True, grasped=True)
    add(ledger, "ogrg", "s1", grounded=True, grasped=False)
    failed = ledger.start(rig="lab", method="ogrg", instruction="pick the thing in s2", scene_id="s2")
    ledger.finish(failed, status="failed", grounding_correct=False, failure_reason="no safe plan: unreachable")
    add(ledger, "ogrg", "s3", None, None, status="aborted")
    (ogrg,) = report.group_rates(ledger.rows())
    assert (ogrg.trials, ogrg.aborted) == (3, 1)
    assert ogrg.grounding == report.Rate(2, 3) and ogrg.grasp == report.Rate(1, 2)  # unlabelled grasp: not counted
    assert "not counted: 1 aborted" in report.format_table([ogrg])
    ledger.label(failed, grounded=None, grasped=False)  # an operator's label counts, as for any finished trial
    assert report.group_rates(ledger.rows())[0].grasp == report.Rate(1, 3)

    result = CliRunner().invoke(app, ["list", "--status", "failed", "--data-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    (line,) = result.output.strip().splitlines()[1:]
    assert line.startswith(failed) and "  failed  " in line and "(no safe plan: unreachable)" in line


def test_todays_figures_are_pinned(ledger):
    """The table, the paired tests and the CSV of the hand-made ledger as they read today (scipy's Wilson and
    binomial test since #21; the hand-written ones gave the same to 1e-12)."""
    table = report.format_table(report.group_rates(ledger.rows()))
    assert "ogrg    10   90.0  (9/10)  [59.6, 98.2]   80.0  (8/10)  [49.0, 94.3]" in table
    assert "etrg    11   72.7  (8/11)  [43.4, 90.3]   30.0  (3/10)  [10.8, 60.3]" in table
    assert report.compare_methods(ledger.rows(), "ogrg", "etrg", "grasp").p_value == pytest.approx(0.1796875)
    assert report.compare_methods(ledger.rows(), "ogrg", "etrg", "grounding").p_value == pytest.approx(0.5)
    assert report.wilson_interval(15, 15) == pytest.approx((0.7961, 1.0), abs=1e-4)


def test_the_list_exports_every_trial_as_csv(ledger, tmp_path):
    out = tmp_path / "trials.csv"
    result = CliRunner().invoke(app, ["list", "--csv", str(out), "--data-dir", str(ledger.path.parent)])
    assert result.exit_code == 0 and "23 trials written" in result.output, result.output
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 23 and rows[0]["id"] == ledger.rows()[0]["id"]  # oldest first
    ogrg_done = [r for r in rows if r["method"] == "ogrg" and r["status"] == "done"]
    assert sum(r["grasp_success"] == "1" for r in ogrg_done) == 8 and len(ogrg_done) == 10
    assert {r["status"] for r in rows} == {"done", "aborted"} and "session_id" in rows[0]
