"""The ``replay`` backend: recompute results from recorded logs (docs/replay.md)."""

from isoplan.backends.replay.backend import ReplayBackend

__all__ = ["ReplayBackend"]
