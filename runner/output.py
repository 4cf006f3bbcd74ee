"""Writing a command's output to ``-o FILE``: one place that turns OS errors into bad input."""

from __future__ import annotations

from pathlib import Path

from isoplan.spec.errors import UsageError


def write_output(path: str, text: str) -> None:
    """Write ``text`` to ``path`` (UTF-8); an unwritable path is a ``UsageError`` (exit 2)."""
    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
