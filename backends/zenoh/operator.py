"""Operator prompts of the zenoh backend (the lab's person in the loop) and their record.

Under ``isoplan run`` the runner's channel ``BackendOptions.operator`` asks (on the terminal
with the progress display paused, or at once under ``--yes``) and stores each confirmation
with its time. Used outside a run: a ``prompt`` callable in the settings (kept for direct
callers), else ``yes: true`` confirms every step (recorded as auto-confirmed), else the
terminal. A refused step or no terminal aborts the trial (``TrialAborted``): the backend
never goes on without the confirmation it asked for.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping
from typing import Any

from isoplan.spec.errors import TrialAborted

from .link import reply_error

Prompt = Callable[[str], bool]


def offer_trial(session: Any, key: str, trial: Any, wait: float) -> str | None:
    """Offer ``trial`` on the emulated operator channel ``key``; return the simulated robot's
    answer (who set the world up), or None when nothing serves the channel (a real robot).

    A simulated robot builds the trial's world before it answers (seconds on a busy host,
    more after a restart), so the query waits up to ``wait`` s; with no simulated robot on
    the channel it returns at once. A channel whose server never answers
    (:func:`.link.reply_error`) is one nothing serves: the trial then finds out what the
    robot sends. Raises TrialAborted when the robot
    refuses the trial."""
    import json

    payload = json.dumps(trial.to_json()).encode()
    for reply in session.get(key, payload=payload, timeout=wait):
        if reply.ok is not None:
            return reply.ok.payload.to_bytes().decode(errors="replace")
        why = reply_error(reply)
        if why is None:
            return None
        raise TrialAborted(f"{key}: the simulated robot refused trial {trial.trial_id}: {why}")
    return None


def _terminal(text: str) -> bool:
    if not sys.stdin or not sys.stdin.isatty():
        raise TrialAborted(f"operator needed but no terminal to ask: {text}")
    answer = input(f"[isoplan] {text} -- done? [Y/n] ").strip().lower()
    return answer in ("", "y", "yes")


class Operator:
    """Asks for one step at a time and keeps each confirmation as ``(step, how)``."""

    def __init__(self, settings: Mapping[str, Any], channel: Prompt | None = None) -> None:
        self._prompt: Prompt | None = channel if channel is not None else settings.get("prompt")
        yes = settings.get("yes", False)
        self._yes = (
            yes.strip().lower() in ("1", "true", "yes") if isinstance(yes, str) else bool(yes)
        )

    def confirm(self, step: str) -> str:
        """Ask for ``step``; return how it was confirmed (``confirmed``/``auto-confirmed``)."""
        if self._prompt is not None:
            ok, how = bool(self._prompt(step)), "confirmed"
        elif self._yes:
            ok, how = True, "auto-confirmed"
        else:
            ok, how = _terminal(step), "confirmed"
        if not ok:
            raise TrialAborted(f"operator declined: {step}")
        return how
