"""The embedded Drake simulation backend (ISO 18646-2 clauses 5-10); see docs/simulator.md.

Light on purpose: pydrake and OMPL are imported only when a trial runs.
"""

from isoplan.backends.drake.backend import DrakeBackend

__all__ = ["DrakeBackend"]
