"""A lab's daily workflow through the CLI: results in lab units that fit 80 columns of a pipe,
acceptance verdicts at the end of run and results, selecting and rerunning trials as pytest
does (issue 16 items 1, 2; issue 14 item 7)."""

from __future__ import annotations

import json
import os
import re
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from fakes import small_plan
from isoplan.runner.cli import main
from isoplan.runner.output import display, quantity, scaled, shown_unit
from isoplan.runner.results_layout import wrap
from isoplan.runner.selection import Selection, parse_expression
from isoplan.spec.errors import UsageError
from isoplan.spec.metrics.names import METRICS

ROOT = Path(__file__).resolve().parents[1]
FAKE = "tests.fakes:FakeBackend"


def cli(*args: str, columns: int = 80, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    """``isoplan ARGS`` in a subprocess, stdout a pipe, ``COLUMNS`` as a newcomer's terminal."""
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "COLUMNS": str(columns), "PYTHONPATH": path}  # FAKE from any cwd
    return subprocess.run(
        [sys.executable, "-m", "isoplan.runner.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )


def paragraphs(text: str) -> str:
    """Undo ``wrap``: a continuation line (deeper indent) joins the line before it with a
    space, or with nothing after a comma (a long configuration key broken after a comma)."""
    out: list[str] = []
    prev_indent = -1
    for line in text.splitlines():
        indent = len(line) - len(line.lstrip(" "))
        if out and line.strip() and indent > prev_indent + 2 and prev_indent >= 0:
            out[-1] += ("" if out[-1].endswith(",") else " ") + line.strip()
            continue
        out.append(line)
        prev_indent = indent
    return "\n".join(out)


# --- the one formatting function ------------------------------------------------------


def test_every_result_unit_is_shown_as_documented() -> None:
    """mm, °, s, %; rates, shares and ratios of unit 1 in %, counts as whole numbers."""
    assert display(0.007441, "m", "A_p") == ("7.44", "mm")
    assert display(0.123456, "deg", "A_o") == ("0.123", "°")
    assert display(4.78, "s", "travel_time_mean") == ("4.780", "s")
    assert quantity(1.539, "%", "pair_error_relative") == "1.54 %"  # stored in %, not 0.01539
    assert quantity(0.0, "1", "detection_rate") == "0.0 %"
    assert quantity(0.5, "1", "success_rate") == "50.0 %"
    assert quantity(1.123, "1", "path_length_ratio_mean") == "112.3 %"
    assert quantity(3.0, "1", "contact_count") == "3"
    assert quantity(None, "m", "A_p") == "— mm" and scaled(float("nan"), "m") is None
    for clause in METRICS.values():
        for name, unit in clause.items():
            shown = shown_unit(unit, name)
            assert shown.symbol in {"mm", "°", "s", "%", ""}, (name, unit)
            assert (shown.symbol == "") == (name == "contact_count")


def test_acceptance_messages_use_the_shown_units() -> None:
    from isoplan.runner.report.checks import check_section
    from isoplan.runner.report.data import Acceptance, ClauseSection, Configuration, MetricRow

    rate = MetricRow("obstacle_detection", "object=O1", "detection_rate", 0.0, "1", 2)
    acc = Acceptance("obstacle_detection", "detection_rate", ">=", 1.0, "1", ">= 100 %")
    config = Configuration("object=O1", {}, 1.0, 2, 2)
    section = ClauseSection("obstacle_detection", "6", "Obstacle detection", (1.0,), (config,), (rate,), (), (), (acc,))  # fmt: skip
    (check,) = check_section(section)
    assert not check.passed
    assert check.message == "object=O1: detection_rate = 0.0 %, required >= 100 %"


def test_a_percent_limit_on_a_result_stored_in_percent_is_not_a_unit_mismatch() -> None:
    from isoplan.runner.report.assemble import acceptance_of

    (acc,) = acceptance_of({"tests": {"mapping": {"accept": {"pair_error_relative": "< 2 %"}}}}, "mapping")  # fmt: skip
    assert (acc.unit, acc.limit) == ("%", 2.0) and acc.passes(1.539)
    (rate,) = acceptance_of({"tests": {"narrow_passage": {"accept": {"success_rate": ">= 80 %"}}}}, "narrow_passage")  # fmt: skip
    assert (rate.unit, rate.limit) == ("1", pytest.approx(0.8))


def test_wrap_breaks_at_spaces_and_after_commas_only() -> None:
    key = "object=O5,lateral=right_edge,load=rated,layout=slalom,passage=corridor@P2"
    text = f"detection_rate >= 100 %: NOT MET in 3 of 30 configurations: {key} 0.0 %"
    for width in (40, 60, 80):
        lines = wrap(text, width, "  ")
        assert all(len(line) <= width for line in lines), lines
        assert paragraphs("\n".join(lines)) == "  " + text
    assert wrap("a\u00a0b c", 3) == ["a b", "    c"]  # a kept space is never a break


# --- selection ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("expression", "expected"),
    [
        ("rated", {"a", "c"}),
        ("not rated", {"b"}),
        ("rated and not straight", {"c"}),
        ("straight or (composite and rated)", {"a", "b", "c"}),
        ("RATED and STRAIGHT", {"a"}),
        ("load=none", {"b"}),
        ("path=* and load=r*", {"a", "c"}),
        ("pose and not (load=rated or composite)", {"b"}),
    ],
)
def test_k_expressions_select_as_pytest_does(expression: str, expected: set[str]) -> None:
    names = {
        "a": "pose path=straight,load=rated 1111",
        "b": "pose path=straight,load=none 2222",
        "c": "pose path=composite,direction=ccw,load=rated 3333",
    }
    match = parse_expression(expression)
    assert {k for k, v in names.items() if match(v.lower())} == expected


@pytest.mark.parametrize(
    ("expression", "where"),
    [("rated and", "expected a word at column 10"), ("(rated", "expected ')'"),
     ("rated )", "unexpected ')' at column 7"), ("or rated", "unexpected 'or' at column 1"),
     ("", "empty")],
)  # fmt: skip
def test_bad_k_expressions_are_usage_errors(expression: str, where: str) -> None:
    with pytest.raises(UsageError, match=re.escape(where)):
        Selection.of((), expression or " ", False) if expression else parse_expression("")


def test_clauses_by_name_or_number() -> None:
    sel = Selection.of(("5", "mapping"), None, False)
    assert sel.clauses == ("pose", "mapping")
    with pytest.raises(UsageError, match="no such clause; clauses: pose \\(5\\)"):
        Selection.of(("11",), None, False)


# --- the CLI, end to end --------------------------------------------------------------


def _store_rows(store: Path, sql: str) -> list[tuple]:
    with sqlite3.connect(store) as db:
        return db.execute(sql).fetchall()


def test_a_newcomers_session_on_the_full_plan_fits_80_columns(tmp_path: Path) -> None:
    """validate, run, results, results --full, runs: plain pipe, COLUMNS=80."""
    # in the lab's folder with a short store name, as a newcomer works (a path is one word:
    # a long temporary one could not fit 80 columns)
    store = tmp_path / "lab.db"
    plan = str(ROOT / "plans" / "full.yaml")
    script = json.dumps({"order:3": ["robot"], "order:70": ["abort"] * 3})
    v = cli("validate", plan)
    assert v.returncode == 0 and "0 errors, 0 warnings" in v.stderr
    r = cli("run", plan, "--backend", FAKE, "--store", "lab.db", "--no-bag", "-o", f"script={script}", cwd=tmp_path)  # fmt: skip
    # exit 3: the fake's straight runs cannot give every result (e.g. no detection distance),
    # and the run says which and why before its summary
    assert r.returncode == 3, r.stderr
    assert re.search(r"\n\d+ of 500 scheduled results not computed \(exit 3;", r.stdout)
    results = cli("results", "last", "--store", "lab.db", cwd=tmp_path)
    full = cli("results", "last", "--store", "lab.db", "--full", cwd=tmp_path)
    plain = cli("results", "last", "--store", "lab.db", "--format", "plain", cwd=tmp_path)
    runs = cli("runs", "--store", "lab.db", cwd=tmp_path)
    for proc, code in ((r, 3), (results, 3), (full, 3), (plain, 3), (runs, 0)):
        assert proc.returncode == code, proc.stderr
        too_long = [line for line in proc.stdout.splitlines() if len(line) > 80]
        assert too_long == [], too_long

    # the run ends with a readable summary (one screen), progress in a few lines
    lines = r.stdout.splitlines()
    assert len(lines) < 100, len(lines)  # about 90, 7 of them naming the results not computed
    assert sum(line.startswith("[") for line in lines) <= 10 + 6 + 2 + 2
    assert lines[-1].startswith("run: ") and lines[-2].startswith("every result: isoplan results")
    summary = lines[lines.index(next(x for x in lines if x.startswith("run completed"))) + 1 :]
    assert len(summary) <= 40
    text = paragraphs(r.stdout)
    for number in ("5", "6", "7", "8", "9", "10"):
        assert f"\nclause {number} " in text
    assert re.search(r"position_accuracy < 50 mm: (met|NOT MET) in \d+ of 6 configurations", text)
    assert re.search(r"detection_rate >= 100 %: (met|NOT MET) in \d+ of 30 configurations", text)
    assert re.search(r"\nacceptance: \d of 3 criteria met", text)

    # values in mm, °, % everywhere; never a metre or a fraction with unit 1
    with sqlite3.connect(store) as db:
        a_p = db.execute("SELECT configuration, value FROM metrics WHERE name = 'A_p' ORDER BY value DESC").fetchone()  # fmt: skip
        rate = db.execute("SELECT configuration, value FROM metrics WHERE name = 'success_rate'").fetchone()  # fmt: skip
    assert f"A_p {a_p[1] * 1000:.2f} mm" in text  # the worst A_p of the summary
    table = paragraphs(plain.stdout)
    assert re.search(rf"\n    A_p +{a_p[1] * 1000:.2f} mm +n=", table)
    assert f"success_rate {rate[1] * 100:.1f} %" in table.replace("  ", " ").replace("  ", " ") or re.search(rf"success_rate +{rate[1] * 100:.1f} %", table)  # fmt: skip
    assert " m " not in table and not re.search(r"\s1\s+n=", table)

    # no configuration key or trial reason was broken inside a word
    keys = {k for (k,) in _store_rows(store, "SELECT DISTINCT configuration FROM metrics")}
    for key in keys:
        assert key in table, key
    assert {"detection_rate", "final_orientation_error_mean", "narrowest_width_passed"} <= set(re.findall(r"[a-z_]+", full.stdout))  # fmt: skip

    # json: every result, in the shown units
    data = json.loads(cli("results", "last", "--store", str(store), "--format", "json").stdout)
    assert {d["unit"] for d in data} <= {"mm", "deg", "s", "%", "1"}
    assert len(data) == _store_rows(store, "SELECT COUNT(*) FROM metrics")[0][0]


def test_failed_reruns_exactly_the_failed_trials(tmp_path: Path, capsys) -> None:
    store = tmp_path / "s.db"
    plan = str(small_plan(tmp_path, trials=3))
    script = json.dumps({"order:1": ["robot"], "order:4": ["abort"] * 3})
    assert main(["run", plan, "--backend", FAKE, "--store", str(store), "-o", f"script={script}"]) == 0  # fmt: skip
    capsys.readouterr()
    first = _store_rows(store, "SELECT id FROM runs")[0][0]
    failed = {t for (t,) in _store_rows(store, "SELECT trial_id FROM trials WHERE outcome != 'completed'")}  # fmt: skip
    assert len(failed) == 2

    # results --failed lists them with their reasons
    assert main(["results", first, "--store", str(store), "--failed"]) == 0
    out = capsys.readouterr().out
    assert "2 trials did not complete:" in out
    assert all(t in out for t in failed) and "localisation lost" in out

    # into a new run that references the first
    # exit 3: one trial per configuration gives no repeatability (R_p, R_o: listed, with why)
    assert main(["run", plan, "--backend", FAKE, "--store", str(store), "--failed", "-o", "script={}"]) == 3  # fmt: skip
    out = capsys.readouterr().out
    assert f"selection: trials that did not complete of run {first}" in out
    (second, options), = _store_rows(store, f"SELECT id, options FROM runs WHERE id != '{first}'")  # fmt: skip
    assert json.loads(options)["selection"] == {"clauses": [], "expression": None, "failed": True, "failed_of": first, "trials": 2, "of": 6}  # fmt: skip
    rerun = _store_rows(store, f"SELECT trial_id, outcome FROM trials WHERE run_id = '{second}'")
    assert {t for t, _ in rerun} == failed and {o for _, o in rerun} == {"completed"}

    # nothing left to rerun in the new run (exit 3: its R_p and R_o are still not computed)
    assert main(["results", second, "--store", str(store), "--failed"]) == 3
    assert f"every trial of run {second} completed: nothing failed" in capsys.readouterr().out
    assert main(["run", plan, "--backend", FAKE, "--store", str(store), "--failed", "--from", second]) == 0  # fmt: skip
    assert "nothing to rerun" in capsys.readouterr().out
    assert len(_store_rows(store, "SELECT id FROM runs")) == 2

    # into the same run: only the failed trials execute again; what they were is kept
    calls_before = _store_rows(store, f"SELECT trial_id, started FROM trials WHERE run_id = '{first}'")  # fmt: skip
    assert main(["run", plan, "--backend", FAKE, "--store", str(store), "--failed", "--resume", first, "-o", "script={}"]) == 0  # fmt: skip
    after = dict(_store_rows(store, f"SELECT trial_id, started FROM trials WHERE run_id = '{first}'"))  # fmt: skip
    changed = {t for t, started in calls_before if after[t] != started}
    assert changed == failed
    assert {o for (o,) in _store_rows(store, f"SELECT outcome FROM trials WHERE run_id = '{first}'")} == {"completed"}  # fmt: skip
    ((options,),) = _store_rows(store, f"SELECT options FROM runs WHERE id = '{first}'")
    (rerun_note,) = json.loads(options)["reruns"]
    before = {t["trial_id"]: t["outcome"] for t in rerun_note["trials"]}
    assert set(before) == failed
    assert set(before.values()) == {"failed_by_robot", "infrastructure_error"}
    # again: nothing failed any more, the run stays as it is
    assert main(["run", plan, "--backend", FAKE, "--store", str(store), "--failed", "--resume", first]) == 0  # fmt: skip
    ((options,),) = _store_rows(store, f"SELECT options FROM runs WHERE id = '{first}'")
    assert len(json.loads(options)["reruns"]) == 1


def test_clause_and_k_select_the_trials_of_a_new_run(tmp_path: Path, capsys) -> None:
    store = tmp_path / "s.db"
    tests = {"pose": {"paths": ["straight"], "trials": 2}, "path_deviation": {"paths": ["straight", "rectangular"], "trials": 2}}  # fmt: skip
    plan = str(small_plan(tmp_path, tests=tests))
    assert main(["run", plan, "--backend", FAKE, "--store", str(store), "--accept-deviations", "--allow-missing", "--clause", "8", "-k", "load=rated and not straight"]) == 0  # fmt: skip
    rows = _store_rows(store, "SELECT clause, configuration_key FROM trials")
    assert set(rows) == {("path_deviation", "path=rectangular,direction=ccw,load=rated")}
    assert len(rows) == 2
    ((options,),) = _store_rows(store, "SELECT options FROM runs")
    assert json.loads(options)["selection"]["expression"] == "load=rated and not straight"
    capsys.readouterr()
    assert main(["runs", "--store", str(store)]) == 0
    assert "clause path_deviation; -k 'load=rated and not straight'" in paragraphs(capsys.readouterr().out)  # fmt: skip
    assert main(["report", "last", "--store", str(store), "--out", str(tmp_path / "r")]) == 0
    doc = json.loads((tmp_path / "r" / "report.json").read_text())
    assert doc["provenance"]["plan_name"].endswith("(part: clause path_deviation; -k 'load=rated and not straight')")  # fmt: skip
    capsys.readouterr()

    # matching nothing, or a bad expression, is bad input: nothing recorded
    code = main(["run", plan, "--backend", FAKE, "--store", str(store), "--accept-deviations", "-k", "mapping"])  # fmt: skip
    assert code == 2 and "matches none of the 12 trials" in capsys.readouterr().err
    code = main(["run", plan, "--backend", FAKE, "--store", str(store), "--accept-deviations", "-k", "rated and"])  # fmt: skip
    assert code == 2 and "expected a word" in capsys.readouterr().err
    assert len(_store_rows(store, "SELECT id FROM runs")) == 1


def test_results_and_report_show_the_selected_part(tmp_path: Path, capsys) -> None:
    store = tmp_path / "s.db"
    plan = str(small_plan(tmp_path, trials=3))
    assert main(["run", plan, "--backend", FAKE, "--store", str(store)]) == 0
    capsys.readouterr()
    assert main(["results", "last", "--store", str(store), "-k", "load=rated", "--format", "json"]) == 0  # fmt: skip
    rows = json.loads(capsys.readouterr().out)
    assert rows and {r["configuration"] for r in rows} == {"path=straight,load=rated@P1"}
    out_dir = tmp_path / "rep"
    assert main(["report", "last", "--store", str(store), "-k", "load=none", "--out", str(out_dir)]) == 0  # fmt: skip
    assert "selection: -k 'load=none'" in capsys.readouterr().out
    doc = json.loads((out_dir / "report.json").read_text())
    assert doc["provenance"]["plan_name"].endswith("(part: -k 'load=none')")
    assert "(part: -k &#x27;load=none&#x27;)" in (out_dir / "report.html").read_text()
    assert {c["key"] for s in doc["clauses"] for c in s["configurations"]} == {"path=straight,load=none"}  # fmt: skip
    assert main(["results", "last", "--store", str(store), "--clause", "mapping"]) == 2
    assert "matches nothing" in capsys.readouterr().err


def test_runs_shows_whole_plan_names_that_share_a_long_prefix(tmp_path: Path, capsys) -> None:
    store = tmp_path / "s.db"
    names = [
        "Courier X navigation evaluation, hall A, firmware candidate 2.4.1 — pose only",
        "Courier X navigation evaluation, hall A, firmware candidate 2.4.1 — pose, rated load",
    ]
    for i, name in enumerate(names):
        plan = small_plan(tmp_path, trials=1, name=f"p{i}.yaml")
        data = yaml.safe_load(plan.read_text())
        plan.write_text(yaml.safe_dump({**data, "name": name}, sort_keys=False))
        assert main(["run", str(plan), "--backend", "fakes:FakeBackend", "--store", str(store), "--no-bag", "--accept-deviations", "--allow-missing"]) == 0  # fmt: skip
    capsys.readouterr()
    for width in ("80", "200"):
        assert main(["runs", "--store", str(store), "--width", width]) == 0
        out = capsys.readouterr().out
        assert all(len(line) <= int(width) for line in out.splitlines())
        joined = paragraphs(out)
        for name in names:
            assert name in joined, joined
    assert main(["runs", "--store", str(store), "--json"]) == 0
    assert [r["name"] for r in json.loads(capsys.readouterr().out)] == names


def test_diff_fits_80_columns_without_breaking_words(tmp_path: Path, capsys) -> None:
    store = tmp_path / "s.db"
    plan = str(small_plan(tmp_path, trials=3))
    for script in ("{}", json.dumps({"order:1": ["robot"]})):
        assert main(["run", plan, "--backend", "fakes:FakeBackend", "--store", str(store), "--no-bag", "-o", f"script={script}"]) == 0  # fmt: skip
    a, b = (r for (r,) in _store_rows(store, "SELECT id FROM runs ORDER BY started"))
    capsys.readouterr()
    main(["diff", a, b, "--store", str(store), "--all"])
    out = capsys.readouterr().out
    assert all(len(line) <= 80 for line in out.splitlines()), out
    text = paragraphs(out)
    for key in ("path=straight,load=none@P1 A_p", "path=straight,load=rated@P1 R_o"):
        assert f"pose {key}" in text
    assert re.search(r"unit mm  A \d+\.\d\d  B \d+\.\d\d  Δ -?\d+\.\d\d", text)
