"""The backend settings of a command line: ``--connect``, ``--log``, ``--profile`` and every
``-o KEY=VALUE`` (light: ``check`` and ``segments`` use it without the run machinery)."""

from __future__ import annotations

from typing import Any

from isoplan.spec.errors import UsageError


def backend_settings(connect: str | None, log: str | None, profile: str | None, options: tuple[str, ...]) -> dict[str, Any]:  # fmt: skip
    """The settings a backend is opened with; raises UsageError on an option without ``=``."""
    settings: dict[str, Any] = {}
    for name, value in (("connect", connect), ("log", log), ("profile", profile)):
        if value is not None:
            settings[name] = value
    for item in options:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--option expects KEY=VALUE, got '{item}'")
        settings[key.strip()] = value
    return settings
