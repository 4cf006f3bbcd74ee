"""isoplan diff on synthetic runs: regressions where a shift was injected, nowhere else."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from isoplan.runner.cli import main
from isoplan.runner.diff.compare import diff_reports, parse_cli_thresholds
from isoplan.runner.diff.render import render_html, render_json, render_terminal
from isoplan.runner.report.data import (
    ClauseSection,
    Configuration,
    MetricRow,
    Provenance,
    ReportData,
)
from isoplan.spec.errors import UsageError
from test_report_synthetic import synthetic_run

METRICS: dict[str, tuple[str, str | None, float, float]] = {
    # name: (unit, better, mean, sd) of the per-trial samples
    "A_p": ("m", "lower", 0.010, 0.002),
    "A_o": ("deg", "lower", 0.3, 0.1),
    "travel_time_mean": ("s", "lower", 6.0, 0.2),
    "clearance_min": ("m", "higher", 0.25, 0.01),
    "R_p": ("m", "lower", 0.004, 0.001),
}
CONFIGS = ("straight/none", "rectangular/none", "composite/none", "straight/rated")


def _provenance(run_id: str, plan_hash: str = "h1", site: str = "hall") -> Provenance:
    return Provenance(run_id, "plan", plan_hash, "0.1.0", "synthetic", "1", "Courier X", "fw",
                      "host", "2026-12-14T10:00:00Z", "2026-12-14T11:00:00Z", "completed", site)  # fmt: skip


def synthetic_report(
    seed: int,
    shifts: dict[tuple[str, str], float] | None = None,
    *,
    n: int = 30,
    spread: dict[tuple[str, str], float] | None = None,
    plan: dict[str, Any] | None = None,
    run_id: str | None = None,
    plan_hash: str = "h1",
    configs: tuple[str, ...] = CONFIGS,
) -> ReportData:
    """A run whose metric samples are drawn around fixed means; ``shifts`` moves some."""
    rng = np.random.default_rng(seed)
    metrics = []
    for config in configs:
        for name, (unit, better, mean, sd) in METRICS.items():
            shift = (shifts or {}).get((config, name), 0.0)
            scale = (spread or {}).get((config, name), 1.0)
            samples = rng.normal(mean + shift, sd * scale, n)
            metrics.append(MetricRow("pose", config, name, float(samples.mean()), unit, n,
                                     better=better, samples=tuple(samples.tolist())))  # fmt: skip
        rate = (rng.random(n) < 0.95).astype(float)
        metrics.append(MetricRow("pose", config, "success_rate", float(rate.mean()), "1", n,
                                 better="higher", samples=tuple(rate.tolist())))  # fmt: skip
    section = ClauseSection(
        "pose", "5", "Pose", (1.0,),
        tuple(Configuration(c, {}, 1.0, n, n) for c in configs), tuple(metrics), (),
    )  # fmt: skip
    return ReportData(_provenance(run_id or f"run{seed}", plan_hash), plan or {}, (section,))


def test_injected_shift_is_a_regression_only_where_injected() -> None:
    a = synthetic_report(1)
    b = synthetic_report(2, {("rectangular/none", "A_p"): 0.004})
    diff = diff_reports(a, b)
    assert [(r.configuration, r.metric) for r in diff.regressions] == [("rectangular/none", "A_p")]
    row = diff.regressions[0]
    assert row.delta == pytest.approx(0.004, abs=0.0015)
    assert row.test == "welch" and row.p_adjusted is not None and row.p_adjusted < 0.05


def test_same_distribution_different_seeds_has_no_regression() -> None:
    for seed in range(5):
        diff = diff_reports(synthetic_report(10 + seed), synthetic_report(20 + seed))
        assert diff.regressions == (), [(r.configuration, r.metric) for r in diff.regressions]


def test_direction_follows_better() -> None:
    a = synthetic_report(1)
    b = synthetic_report(2, {("straight/none", "clearance_min"): -0.02,
                             ("composite/none", "A_p"): -0.004})  # fmt: skip
    marks = {(r.configuration, r.metric): r.mark for r in diff_reports(a, b).rows}
    assert marks[("straight/none", "clearance_min")] == "regression"  # higher is better
    assert marks[("composite/none", "A_p")] == "improvement"


def test_wider_spread_is_a_regression_of_repeatability() -> None:
    a = synthetic_report(1)
    b = synthetic_report(2, {("straight/none", "R_p"): 0.002},
                         spread={("straight/none", "R_p"): 4.0})  # fmt: skip
    rows = {(r.configuration, r.metric): r for r in diff_reports(a, b).rows}
    assert rows[("straight/none", "R_p")].test == "brown_forsythe"
    assert rows[("straight/none", "R_p")].mark == "regression"


def test_rate_drop_is_tested_with_fisher() -> None:
    a = synthetic_report(1)
    b = synthetic_report(2)
    section = b.clauses[0]
    worse = [
        MetricRow("pose", m.configuration, m.name, 0.3, m.unit, 30, better="higher",
                  samples=(1.0,) * 9 + (0.0,) * 21)
        if (m.configuration, m.name) == ("straight/rated", "success_rate") else m
        for m in section.metrics
    ]  # fmt: skip
    b = ReportData(
        b.provenance, b.plan, (ClauseSection(**{**vars(section), "metrics": tuple(worse)}),)
    )
    rows = {(r.configuration, r.metric): r for r in diff_reports(a, b).rows}
    assert rows[("straight/rated", "success_rate")].test == "fisher_exact"
    assert rows[("straight/rated", "success_rate")].mark == "regression"


def test_threshold_from_cli_and_plan() -> None:
    a = synthetic_report(1, plan={"diff": {"thresholds": {"position_accuracy": "10 mm"}}})
    b = synthetic_report(2, {("rectangular/none", "A_p"): 0.004})
    row = next(r for r in diff_reports(a, b).rows if r.configuration == "rectangular/none" and r.metric == "A_p")  # fmt: skip
    assert row.mark == "within_threshold" and row.threshold == pytest.approx(0.010)
    assert row.threshold_source == "plan"
    # the command line overrides the plan; a relative threshold scales with A
    diff = diff_reports(a, b, thresholds=parse_cli_thresholds(["pose.A_p=10%"]))
    row = next(r for r in diff.rows if r.configuration == "rectangular/none" and r.metric == "A_p")
    assert row.mark == "regression" and row.threshold == pytest.approx(0.1 * row.a)


def test_measurement_accuracy_is_the_default_threshold() -> None:
    plan = {"facility": {"measurement": {"position_accuracy": 0.005, "orientation_accuracy": 0.1}}}
    a = synthetic_report(1, plan=plan)
    b = synthetic_report(2, {("rectangular/none", "A_p"): 0.004}, plan=plan)
    row = next(r for r in diff_reports(a, b).rows if r.configuration == "rectangular/none" and r.metric == "A_p")  # fmt: skip
    assert row.mark == "within_threshold" and row.threshold_source == "measurement"


@pytest.mark.parametrize(
    "items, message",
    [(["A_p"], "METRIC=AMOUNT"), (["A_p="], "METRIC=AMOUNT"), (["=2mm"], "METRIC=AMOUNT")],
)
def test_malformed_cli_threshold(items: list[str], message: str) -> None:
    with pytest.raises(UsageError, match=message):
        parse_cli_thresholds(items)


def test_threshold_of_the_wrong_dimension_is_a_usage_error() -> None:
    with pytest.raises(UsageError, match="A_p=2 s"):
        diff_reports(synthetic_report(1), synthetic_report(2), thresholds={"A_p": "2 s"})


def test_different_configurations_are_not_comparable() -> None:
    a = synthetic_report(1)
    b = synthetic_report(2, plan_hash="h2", configs=("straight/none",))
    with pytest.raises(UsageError, match="only in A: pose/composite/none"):
        diff_reports(a, b)


def test_same_configurations_other_plan_warns_on_site_and_conditions() -> None:
    a = synthetic_report(1, plan={"conditions": {"temperature": 22.0}})
    b = synthetic_report(2, plan={"conditions": {"temperature": 27.0}}, plan_hash="h2")
    b = ReportData(_provenance("run2", "h2", site="other hall"), b.plan, b.clauses)
    comp = diff_reports(a, b).comparability
    assert comp.comparable and not comp.same_plan
    text = "\n".join(comp.warnings)
    assert "different plan hash" in text and "different site" in text
    assert "temperature: 22.0 vs 27.0" in text


def test_renderers_show_the_same_rows() -> None:
    diff = diff_reports(synthetic_report(1), synthetic_report(2, {("straight/none", "A_p"): 0.004}))
    doc = json.loads(render_json(diff))
    assert doc["regressions"] == 1 and len(doc["rows"]) == len(diff.rows)
    assert "✗ regression" in render_terminal(diff)
    page = render_html(diff)
    assert page.count('<tr class="regression">') == 1 and "://" not in page


# -- the command line, on stored synthetic runs and on report.json files ----------------------


def test_cli_exit_codes_store_and_report_json(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    base = synthetic_run(db, seed=1)
    same = synthetic_run(db, seed=2)
    shifted = synthetic_run(db, seed=3, pose_shift=0.02, firmware="2.5.0")
    assert main(["diff", base, same, "--store", str(db)]) == 0
    assert (
        main(["diff", base, shifted, "--store", str(db), "--html", str(tmp_path / "d.html")]) == 1
    )
    assert "regression" in (tmp_path / "d.html").read_text(encoding="utf-8")
    # across stores: report.json files
    assert main(["report", base, "--store", str(db), "--out", str(tmp_path / "a")]) == 0
    assert main(["report", shifted, "--store", str(db), "--out", str(tmp_path / "b")]) == 0
    ja, jb = str(tmp_path / "a" / "report.json"), str(tmp_path / "b" / "report.json")
    assert main(["diff", ja, jb, "--store", str(tmp_path / "none.db")]) == 1
    assert main(["diff", ja, ja]) == 0


def test_cli_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "s.db"
    run = synthetic_run(db, seed=1)
    assert main(["diff", run, "nosuchrun", "--store", str(db)]) == 2
    assert "no run nosuchrun" in capsys.readouterr().err
    assert main(["diff", run, run, "--store", str(db), "--threshold", "A_p"]) == 2
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "other"}', encoding="utf-8")
    assert main(["diff", str(bad), run, "--store", str(db)]) == 2
    assert "expected 'isoplan-report'" in capsys.readouterr().err


def _versioned(report: ReportData, version: str, name: str | None = None) -> ReportData:
    """The report with the definition version of every metric (or of one name) set."""
    section = report.clauses[0]
    metrics = tuple(
        MetricRow(**{**vars(m), "version": version}) if name in (None, m.name) else m
        for m in section.metrics
    )
    return ReportData(
        report.provenance, report.plan, (ClauseSection(**{**vars(section), "metrics": metrics}),)
    )


def test_other_metric_definition_is_not_comparable() -> None:
    a = _versioned(synthetic_report(1), "5.2-1")
    b = _versioned(_versioned(synthetic_report(2, {("straight/none", "A_p"): 0.01}), "5.2-1"),
                   "5.2-2", "A_p")  # fmt: skip
    diff = diff_reports(a, b)
    marks = {(r.configuration, r.metric): r.mark for r in diff.rows}
    assert marks[("straight/none", "A_p")] == "not_comparable"
    assert marks[("straight/none", "R_p")] == "unchanged"
    assert diff.regressions == ()
