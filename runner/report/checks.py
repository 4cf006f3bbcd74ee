"""Acceptance checks: the plan's ``tests.<clause>.accept`` thresholds against the results.

One :class:`Check` per (configuration, declared threshold); shared by the HTML report and
junit.xml, so both always agree on what passed.
"""

from __future__ import annotations

from dataclasses import dataclass

from isoplan.runner.report.data import Acceptance, ClauseSection, MetricRow
from isoplan.runner.report.names import canonical


def base_configuration(metric_configuration: str) -> str:
    """The test configuration a metric belongs to: clause-5 metrics are ``<key>@<pose>``."""
    return metric_configuration.split("@", 1)[0]


@dataclass(frozen=True)
class Check:
    """One acceptance threshold applied to the matching metrics of one configuration."""

    configuration: str
    acceptance: Acceptance
    metrics: tuple[MetricRow, ...]
    passed: bool
    message: str


def check_configuration(section: ClauseSection, configuration: str) -> list[Check]:
    """Every declared threshold of the clause, applied to one configuration's metrics."""
    checks = []
    for acc in section.acceptance:
        rows = tuple(
            m
            for m in section.metrics
            if m.name == canonical(acc.metric)
            and base_configuration(m.configuration) == configuration
        )
        if not rows:
            checks.append(Check(configuration, acc, rows, False, f"{acc.metric} was not computed"))
            continue
        bad = [m for m in rows if m.unit != acc.unit or not acc.passes(m.value)]
        wrong_unit = [m for m in bad if m.unit != acc.unit]
        if wrong_unit:
            msg = f"{acc.metric} is in {wrong_unit[0].unit}, the limit {acc.text!r} in {acc.unit}"
        elif bad:
            msg = "; ".join(
                f"{m.configuration}: {m.name} = {_fmt(m.value)} {m.unit}, required {acc.text}"
                for m in bad
            )
        else:
            msg = f"{acc.metric} {acc.text}: met"
        checks.append(Check(configuration, acc, rows, not bad, msg))
    return checks


def _fmt(value: float | None) -> str:
    return "undefined" if value is None else f"{value:.6g}"
