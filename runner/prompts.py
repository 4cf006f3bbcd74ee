"""Operator set-up steps before each trial attempt (ISO 18646-2 clause 4: preparations).

A backend without an operator (a simulator) has its steps confirmed automatically; a
backend with one prompts on the terminal unless ``--yes``. Every confirmation is returned
as a ``Confirmation`` with its UTC time, so the store can show who confirmed what when.
The same channel serves the backend's own questions mid-trial (``OperatorLine``, handed to
it as ``BackendOptions.operator``): asked the same way, recorded the same way.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Protocol, TextIO

from isoplan.runner.outcomes import Confirmation
from isoplan.runner.store import now
from isoplan.spec.trial import Trial


class SkipTrial(Exception):
    """The operator chose to skip this trial (recorded as ``skipped``)."""


class StopRun(Exception):
    """The operator chose to stop the run (everything done stays stored)."""


class Confirmer(Protocol):
    """Called before every attempt of a trial; returns the confirmations of its steps."""

    def __call__(self, trial: Trial, attempt: int) -> list[Confirmation]: ...


class Asker(Protocol):
    """Asks the operator one thing a backend needs; returns who confirmed it, None if declined."""

    def __call__(self, text: str) -> str | None: ...


def auto_asker(by: str) -> Asker:
    """Confirm every backend request at once, recording ``by`` (``auto`` or ``yes``)."""

    def ask(text: str) -> str | None:
        return by

    return ask


def auto_confirmer(by: str) -> Confirmer:
    """Confirm every step at once, recording ``by`` (``auto`` for simulators, ``yes`` for --yes)."""

    def confirm(trial: Trial, attempt: int) -> list[Confirmation]:
        return [
            Confirmation(i, step, now(), by, attempt) for i, step in enumerate(trial.setup_steps)
        ]

    return confirm


class TerminalConfirmer:
    """Ask the operator to confirm each set-up step: Enter = done, ``s`` = skip, ``q`` = stop.

    ``pause`` is a context-manager factory that suspends the live progress display while
    the prompt is shown; ``read`` reads one answer line (``input`` by default).
    """

    def __init__(
        self,
        out: TextIO,
        pause: Callable[[], object] | None = None,
        read: Callable[[str], str] = input,
    ) -> None:
        self.out = out
        self.pause = pause
        self.read = read

    def __call__(self, trial: Trial, attempt: int) -> list[Confirmation]:
        if not trial.setup_steps:
            return []
        if self.pause is None:
            return self._ask(trial, attempt)
        with self.pause():  # type: ignore[attr-defined]
            return self._ask(trial, attempt)

    def ask(self, text: str) -> str | None:
        """A backend's request mid-trial: Enter = done (``operator``), ``n`` = declined (None)."""
        if self.pause is None:
            return self._ask_one(text)
        with self.pause():  # type: ignore[attr-defined]
            return self._ask_one(text)

    def _ask_one(self, text: str) -> str | None:
        while True:
            answer = self.read(f"operator: {text}  [Enter=done, n=not possible] ").strip().lower()
            if answer in ("", "y", "yes", "done"):
                return "operator"
            if answer in ("n", "no"):
                return None
            print("  please answer Enter or n", file=self.out, flush=True)

    def _ask(self, trial: Trial, attempt: int) -> list[Confirmation]:
        again = f" (attempt {attempt})" if attempt > 1 else ""
        print(
            f"set-up for trial {trial.trial_id} [{trial.clause} {trial.configuration_key} "
            f"#{trial.repetition}]{again}:",
            file=self.out,
            flush=True,
        )
        done: list[Confirmation] = []
        for i, step in enumerate(trial.setup_steps):
            while True:
                answer = self.read(f"  {i + 1}. {step}  [Enter=done, s=skip trial, q=stop run] ")
                answer = answer.strip().lower()
                if answer in ("", "y", "yes", "done"):
                    done.append(Confirmation(i, step, now(), "operator", attempt))
                    break
                if answer in ("s", "skip"):
                    raise SkipTrial(f"skipped by the operator at step {i + 1}: {step}")
                if answer in ("q", "quit", "stop"):
                    raise StopRun("stopped by the operator")
                print("  please answer Enter, s or q", file=self.out, flush=True)
        return done


class OperatorLine:
    """``BackendOptions.operator`` of a run: asks through ``ask`` and records each confirmation.

    The runner opens one ``attempt(trial, number)`` block around ``prepare`` + ``execute``;
    requests confirmed inside it become ``Confirmation`` rows of that attempt, numbered on
    after the trial's set-up steps (``step_index >= len(trial.setup_steps)``). A request
    outside any attempt (e.g. from ``open``) is asked but has no trial to be recorded with.
    """

    def __init__(self, ask: Asker) -> None:
        self._ask = ask
        self._trial: Trial | None = None
        self._attempt = 0
        self._log: list[Confirmation] = []

    @contextmanager
    def attempt(self, trial: Trial, number: int) -> Iterator[list[Confirmation]]:
        """Record the requests of one attempt into the yielded list."""
        self._trial, self._attempt, self._log = trial, number, []
        try:
            yield self._log
        finally:
            self._trial = None

    def __call__(self, text: str) -> bool:
        by = self._ask(text)
        if by is not None and self._trial is not None:
            index = len(self._trial.setup_steps) + len(self._log)
            self._log.append(Confirmation(index, text, now(), by, self._attempt))
        return by is not None
