"""Operator set-up steps before each trial attempt (ISO 18646-2 clause 4: preparations).

A backend without an operator (a simulator) has its steps confirmed automatically; a
backend with one prompts on the terminal unless ``--yes``. Every confirmation is returned
as a ``Confirmation`` with its UTC time, so the store can show who confirmed what when.
"""

from __future__ import annotations

from collections.abc import Callable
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
