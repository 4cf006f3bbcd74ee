"""Where a recording's ground-truth poses come from (lab profile key ``pose_source``).

The replay backend reads the trajectory of the robot's reference point from one of:

- a pose topic (``topics.ground_truth``): ``geometry_msgs/PoseStamped``,
  ``PoseWithCovarianceStamped`` (amcl), ``TransformStamped`` (motion capture) or
  ``nav_msgs/Odometry``, its type taken from the bag;
- a TF chain (``tf``): the transform ``parent`` -> ``child`` (e.g. map -> base_link)
  composed at each sample time from ``/tf`` and ``/tf_static``;
- a TUM or CSV file (``csv``: the column map of a CSV export).

``hold`` says whether the source is event-driven (publishes only when the pose changes, as
amcl does): its last value then holds until the next sample (docs/replay.md, "Gaps").
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Column = str | int
"""A CSV column: its header name (case-insensitive) or its 0-based index."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)


class TfChain(_Strict):
    """The transform of ``child`` in ``parent`` from the TF tree of a bag."""

    parent: str = Field("map", description="Frame the poses are expressed in (e.g. map).")
    child: str = Field("base_link", description="Frame of the robot's reference point.")
    topics: tuple[str, ...] = Field(
        ("/tf", "/tf_static"), description="tf2_msgs/TFMessage topics (dynamic and static)."
    )


class CsvColumns(_Strict):
    """The column map of a CSV trajectory; the heading is ``theta`` or a quaternion."""

    t: Column = Field("t", description="Time column.")
    x: Column = Field("x", description="x column.")
    y: Column = Field("y", description="y column.")
    theta: Column | None = Field(None, description="Heading column (angle_unit).")
    qx: Column | None = Field(None, description="Quaternion x column (optional).")
    qy: Column | None = Field(None, description="Quaternion y column (optional).")
    qz: Column | None = Field(None, description="Quaternion z column.")
    qw: Column | None = Field(None, description="Quaternion w column.")
    time_unit: Literal["s", "ms", "us", "ns"] = Field("s", description="Unit of t.")
    length_unit: Literal["m", "cm", "mm"] = Field("m", description="Unit of x and y.")
    angle_unit: Literal["deg", "rad"] = Field("deg", description="Unit of theta.")
    up_axis: Literal["z", "y"] = Field(
        "z",
        description="Vertical axis of the export: y for Y-up systems (Motive's default); "
        "the floor plane is then x, -z and the quaternion is turned to Z-up.",
    )
    delimiter: str = Field(",", min_length=1, max_length=1, description="Field separator.")
    skip_rows: int = Field(0, ge=0, description="Lines before the header (export preambles).")
    header: bool = Field(True, description="False: no header line, columns are indices.")

    @model_validator(mode="after")
    def _heading(self) -> CsvColumns:
        if self.theta is None and (self.qz is None or self.qw is None):
            raise ValueError("the heading needs a theta column or the qz and qw columns")
        if not self.header and not all(
            isinstance(c, int) for c in (self.t, self.x, self.y, *self.heading_columns())
        ):
            raise ValueError("without a header line every column is a 0-based index")
        return self

    def heading_columns(self) -> tuple[Column, ...]:
        if self.theta is not None:
            return (self.theta,)
        return tuple(c for c in (self.qx, self.qy, self.qz, self.qw) if c is not None)


class PoseSource(_Strict):
    """How the ground truth of a recording is read (docs/replay.md, "Pose sources")."""

    tf: TfChain | None = Field(
        None, description="Compose a TF chain from /tf and /tf_static instead of a topic."
    )
    hold: Literal["auto", "always", "never"] = Field(
        "auto",
        description="Event-driven source (last value holds): auto = PoseWithCovarianceStamped.",
    )
    csv: CsvColumns | None = Field(
        None, description="Column map of CSV files (default: t,x,y,theta_deg or qz,qw)."
    )


def parse_pose_source(text: str) -> dict[str, object]:
    """The ``ground_truth`` command-line setting: a topic, or ``tf:PARENT:CHILD``.

    Returns the lab-profile keys it sets, e.g. ``{"pose_source": {"tf": {...}}}`` or
    ``{"topics": {"ground_truth": "/amcl_pose"}}``; raises ``ValueError`` for a bad text.
    """
    if text.startswith("tf:"):
        parts = text.split(":")
        if len(parts) != 3 or not all(parts[1:]):
            raise ValueError(f"expected tf:PARENT:CHILD (e.g. tf:map:base_link), got {text!r}")
        return {"pose_source": {"tf": {"parent": parts[1], "child": parts[2]}}}
    if not text.strip("/"):
        raise ValueError("ground_truth needs a topic name or tf:PARENT:CHILD")
    return {"topics": {"ground_truth": text}}
