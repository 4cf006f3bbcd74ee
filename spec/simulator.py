"""The ``simulator:`` plan section: parameters of the embedded Drake simulation backend.

Owned by the drake backend; lives in spec/ because it is part of the plan language.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class SimulatorSettings(BaseModel):
    """Simulation parameters with documented defaults (see docs/simulator.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    profile: str = Field("nominal", description="Named robot profile (firmware behaviour).")
