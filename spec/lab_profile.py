"""The lab profile (``--profile FILE`` or the plan's ``zenoh:`` section): topics and frames.

Shared by the zenoh and replay backends so that a lab replays exactly what it recorded.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class LabProfile(BaseModel):
    """How a lab's robot and motion-capture system appear on the wire (docs/zenoh.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    convention: str = Field("ros2dds", description="Key convention: ros2dds or rmw_zenoh.")
