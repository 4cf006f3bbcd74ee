"""Selecting trials as pytest does: ``--clause``, ``-k EXPRESSION``, ``--failed``.

``-k`` (also ``--configuration``) takes an expression of words joined by ``and``, ``or``,
``not`` and parentheses, as ``pytest -k``: a word matches a trial when it occurs, ignoring
case, in ``"<clause> <configuration key> <trial id>"`` (a word with ``*``, ``?`` or ``[`` is
a glob over each of those parts and the key's ``name=value`` items). ``--clause`` takes
clause names or numbers (``pose``, ``5``). ``--failed`` keeps the trials whose last attempt
did not complete (every outcome but ``completed``, pending trials included).

A selection is recorded with the run (``options.selection`` of the run; docs/store.md).
"""

from __future__ import annotations

import fnmatch
import functools
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from isoplan.spec.errors import UsageError
from isoplan.spec.trial import CLAUSE_NUMBERS

_TOKEN = re.compile(r"\s*(\(|\)|[^\s()]+)")
Matcher = Callable[[str], bool]


def parse_expression(text: str) -> Callable[[str], bool]:
    """A predicate over a trial's match text; raises UsageError naming the position."""
    tokens = [(m.group(1), m.start(1)) for m in _TOKEN.finditer(text)]
    if not tokens:
        raise UsageError("-k: the expression is empty")
    pos = 0

    def peek() -> str | None:
        return tokens[pos][0] if pos < len(tokens) else None

    def fail(what: str) -> UsageError:
        at = tokens[pos][1] if pos < len(tokens) else len(text)
        return UsageError(f"-k {text!r}: {what} at column {at + 1}")

    def chain(word: str, operand: Callable[[], Matcher], both: Callable[[bool, bool], bool]) -> Matcher:  # fmt: skip
        """``operand (word operand)*``, left-associative: the and/or levels of the grammar."""
        nonlocal pos
        left = operand()
        while peek() == word:
            pos += 1
            right = operand()
            left = (lambda a, b: lambda s: both(a(s), b(s)))(left, right)
        return left

    def disjunction() -> Matcher:
        return chain("or", conjunction, lambda a, b: a or b)

    def conjunction() -> Matcher:
        return chain("and", negation, lambda a, b: a and b)

    def negation() -> Matcher:
        nonlocal pos
        if peek() == "not":
            pos += 1
            inner = negation()
            return lambda s: not inner(s)
        return atom()

    def atom() -> Matcher:
        nonlocal pos
        tok = peek()
        if tok is None:
            raise fail("expected a word")
        if tok == "(":
            pos += 1
            inner = disjunction()
            if peek() != ")":
                raise fail("expected ')'")
            pos += 1
            return inner
        if tok in (")", "and", "or"):
            raise fail(f"unexpected '{tok}'")
        pos += 1
        return _word(tok)

    matcher = disjunction()
    if pos != len(tokens):
        raise fail(f"unexpected '{tokens[pos][0]}'")
    return matcher


def _word(word: str) -> Matcher:
    needle = word.lower()
    if any(c in word for c in "*?["):

        def glob(s: str) -> bool:
            parts = s.split(" ")
            items = [p for part in parts for p in part.split(",")]
            return any(fnmatch.fnmatchcase(p, needle) for p in [*parts, *items])

        return glob
    return lambda s: needle in s


def clause_name(text: str) -> str:
    """``pose`` or ``5`` -> ``pose``; raises UsageError listing the clauses."""
    by_number = {n: c for c, n in CLAUSE_NUMBERS.items()}
    name = by_number.get(text, text)
    if name not in CLAUSE_NUMBERS:
        allowed = ", ".join(f"{c} ({n})" for c, n in CLAUSE_NUMBERS.items())
        raise UsageError(f"--clause {text!r}: no such clause; clauses: {allowed}")
    return name


@dataclass(frozen=True)
class Selection:
    """Which trials of a schedule or run a command works on (empty: all of them)."""

    clauses: tuple[str, ...] = ()
    expression: str | None = None
    failed: bool = False

    @classmethod
    def of(cls, clauses: Iterable[str], expression: str | None, failed: bool) -> Selection:
        """From the command-line options (checked: known clauses, a valid expression)."""
        sel = cls(tuple(clause_name(c) for c in clauses), expression or None, failed)
        sel._matcher  # noqa: B018 - parse now: a bad expression is bad input before anything runs
        return sel

    def __bool__(self) -> bool:
        return bool(self.clauses or self.expression or self.failed)

    @functools.cached_property
    def _matcher(self) -> Matcher | None:
        """The parsed ``-k`` expression, parsed once (``matches`` runs for every trial)."""
        return parse_expression(self.expression) if self.expression else None

    def matches(self, clause: str, configuration: str, trial_id: str = "") -> bool:
        """Whether a trial (or a result of a configuration) is selected by clause and -k."""
        if self.clauses and clause not in self.clauses:
            return False
        matcher = self._matcher
        return matcher is None or matcher(f"{clause} {configuration} {trial_id}".lower())

    def keeps(self, trial: Any, outcome: str | None = None) -> bool:
        """Whether a trial (``clause``, ``configuration_key``, ``trial_id``) is selected,
        ``outcome`` being its stored outcome for ``--failed``."""
        if self.failed and outcome == "completed":
            return False
        return self.matches(trial.clause, trial.configuration_key, trial.trial_id)

    def to_json(self) -> dict[str, Any]:
        return {"clauses": list(self.clauses), "expression": self.expression, "failed": self.failed}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Selection:
        """The selection ``to_json`` recorded (``options.selection`` of a run)."""
        return cls(tuple(data.get("clauses") or ()), data.get("expression"), bool(data.get("failed")))  # fmt: skip

    def describe(self) -> str:
        """``clause pose, -k 'load=rated', failed trials`` (what the run summary prints)."""
        parts = []
        if self.clauses:
            parts.append("clause " + ", ".join(self.clauses))
        if self.expression:
            parts.append(f"-k {self.expression!r}")
        if self.failed:
            parts.append("trials that did not complete")
        return "; ".join(parts) or "every trial"


def recorded(options: Mapping[str, Any]) -> str | None:
    """The selection recorded in a run's options, described; None for a whole plan."""
    sel = options.get("selection")
    if not sel:
        return None
    text = Selection.from_json(sel).describe()
    of = sel.get("failed_of")
    return f"{text} of run {of}" if of else text


def select_report(report: Any, selection: Selection) -> Any:
    """The part of a :class:`~isoplan.runner.report.data.ReportData` that ``selection``
    keeps: its clauses and configurations (with ``failed``: the configurations with a trial
    that did not complete), their results, trials and figures; the plan name says which part
    (the report's title and report.json). Raises UsageError when nothing is left."""
    from dataclasses import replace

    from isoplan.runner.report.checks import base_configuration

    sections = []
    for s in report.clauses:
        failed = {t.configuration_key for t in s.trials if t.outcome != "completed"}

        def keep(key: str, s: Any = s, failed: set[str] = failed) -> bool:
            return selection.matches(s.clause, key) and (not selection.failed or key in failed)

        metrics = tuple(m for m in s.metrics if keep(base_configuration(m.configuration)))
        configurations = tuple(c for c in s.configurations if keep(c.key))
        if not (metrics or configurations):
            continue
        sections.append(
            replace(
                s,
                configurations=configurations,
                metrics=metrics,
                trials=tuple(t for t in s.trials if keep(t.configuration_key)),
                figures=tuple(f for f in s.figures if not f.configuration or keep(f.configuration)),
            )
        )
    if not sections:
        raise UsageError(
            f"{selection.describe()} matches nothing in run {report.provenance.run_id}"
        )
    name = report.provenance.plan_name
    provenance = replace(report.provenance, plan_name=f"{name} (part: {selection.describe()})")
    return replace(report, provenance=provenance, clauses=tuple(sections))


def selection_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """``--clause``, ``-k/--configuration`` and ``--failed`` for results and report."""
    import click

    for option in reversed(
        (
            click.option(
                "--clause",
                "clauses",
                multiple=True,
                metavar="CLAUSE",
                help="Only this clause (name or number; repeatable).",
            ),  # fmt: skip
            click.option(
                "-k",
                "--configuration",
                "expression",
                metavar="EXPRESSION",
                help="Only the configurations matching this pytest -k style expression, e.g. 'load=rated and not straight'.",
            ),  # fmt: skip
            click.option(
                "--failed",
                is_flag=True,
                help="Only the configurations with a trial that did not complete.",
            ),  # fmt: skip
        )
    ):
        command = option(command)
    return command
