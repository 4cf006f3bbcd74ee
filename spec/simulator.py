"""The ``simulator:`` plan section: parameters of the embedded Drake simulation backend.

Owned by the drake backend; lives in spec/ because it is part of the plan language. Every
value is SI (the unit is in each field's description); a length, speed, duration or
frequency may also be written with a unit (``150 mm``, ``10 Hz``), converted by
``isoplan.spec.units``. Hardware and environment parameters sit at the top level; what the
robot's firmware decides (localisation, controller, goal tolerances) sits in a named
``profiles`` entry selected by ``profile`` so that two firmware versions can be compared
(``isoplan diff``). docs/simulator.md explains every parameter and its default.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from isoplan.spec import units
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator


def _si(dim: units.Dimension) -> Any:
    """A float in SI that also accepts a unit string of ``dim`` (``"150 mm"``)."""

    def validate(value: Any) -> Any:
        if isinstance(value, str):
            return units.convert(value, dim)
        return value

    return Annotated[float, BeforeValidator(validate)]


Metres = _si(units.LENGTH)
MetresPerSecond = _si(units.SPEED)
Seconds = _si(units.DURATION)
Hertz = _si(units.FREQUENCY)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)


class RobotProfile(_Strict):
    """Firmware behaviour of the simulated robot: localisation, controller, goal handling."""

    description: str = Field("", description="What this profile stands for (report text).")
    landmark_fusion: bool = Field(
        True,
        description="Fuse the facility's landmarks into the pose estimate (EKF) when the "
        "plan declares landmarks; false = wheel-inertial odometry only.",
    )
    landmark_range_noise: float = Field(
        0.006, ge=0, description="m, 1-sigma range noise of a landmark observation."
    )
    landmark_bearing_noise: float = Field(
        0.25, ge=0, description="deg, 1-sigma bearing noise of a landmark observation."
    )
    landmark_bias: float = Field(
        0.0,
        description="m, systematic range bias of landmark observations (a mis-calibrated "
        "sensor offset in the firmware).",
    )
    landmark_noise_model: float = Field(
        1.0,
        gt=0,
        description="ratio of the observation noise the firmware's EKF assumes to the real "
        "one (< 1: the filter over-trusts landmark matches and the estimate jitters).",
    )
    landmark_rate: Hertz = Field(
        5.0, gt=0, description="Hz, landmark updates of the estimate (at most the LiDAR rate)."
    )
    odometry_scale_error: float = Field(
        0.0,
        description="relative, error of the wheel radius the firmware uses for odometry "
        "(0.002 = 0.2 % too large).",
    )
    goal_tolerance_xy: Metres = Field(
        0.008, gt=0, description="m, the estimated position error at which a stop goal is reached."
    )
    goal_tolerance_yaw: float = Field(
        0.5, gt=0, description="deg, the estimated heading error at which a stop goal is reached."
    )
    lookahead: Metres = Field(0.4, gt=0, description="m, pure-pursuit look-ahead distance.")
    lookahead_time: Seconds = Field(
        0.8,
        ge=0,
        description="s; the look-ahead is at least this times the current speed.",
    )
    heading_gain: float = Field(
        2.5, gt=0, description="1/s, proportional gain of in-place rotation and final approach."
    )
    approach_gain: float = Field(
        1.2, gt=0, description="1/s, proportional gain of the speed on the final approach."
    )
    creep_speed: MetresPerSecond = Field(
        0.02, gt=0, description="m/s, the lowest speed commanded while a goal is not reached."
    )
    brake_fraction: float = Field(
        0.7,
        gt=0,
        le=1,
        description="share of the acceleration limit the planner of the speed profile uses.",
    )


def _default_profiles() -> dict[str, RobotProfile]:
    return {
        "nominal": RobotProfile(description="Reference firmware: landmark fusion, tight goals."),
        "fw-regressed": RobotProfile(
            description="A firmware regression: noisier landmark matching with a range bias, "
            "an over-confident EKF, odometry scale off by 0.4 %, looser goal tolerances.",
            landmark_range_noise=0.015,
            landmark_bearing_noise=0.6,
            landmark_bias=0.012,
            landmark_noise_model=0.25,
            landmark_rate=2.0,
            odometry_scale_error=0.004,
            goal_tolerance_xy=0.03,
            goal_tolerance_yaw=2.0,
            heading_gain=1.5,
        ),
        "odometry-only": RobotProfile(
            description="Firmware without landmark localisation (wheel-inertial odometry).",
            landmark_fusion=False,
        ),
    }


class LidarSettings(_Strict):
    """The robot's planar 2-D LiDAR (ray cast analytically against the facility solids)."""

    mount_height: Metres = Field(
        0.15,
        ge=0,
        description="m above the floor of the scan plane; an object is seen only when its "
        "[z_min, z_max] contains this height.",
    )
    range: Metres = Field(12.0, gt=0, description="m, maximum range.")
    min_range: Metres = Field(0.05, ge=0, description="m, minimum range.")
    beams: int = Field(360, ge=8, le=4096, description="beams per scan.")
    field_of_view: float = Field(360.0, gt=0, le=360, description="deg, centred on the front.")
    rate: Hertz = Field(10.0, gt=0, description="Hz, scans per second.")
    range_noise: float = Field(0.01, ge=0, description="m, 1-sigma range noise.")
    min_reflectivity: float = Field(
        0.02,
        ge=0,
        le=1,
        description="surfaces darker than this return nothing (0..1 reflectivity of Solid).",
    )


class SimulatedSensor(_Strict):
    """One environment quantity of the simulated test hall and the sensor that reads it.

    The true value at session time s (seconds since the first trial) is
    ``value + drift × s / 3600``; the sensor reads it at the end of each trial with Gaussian
    noise ``noise`` (1 σ) and rounds to ``resolution``. Session time is the trial's ``order``
    × ``SimulatedEnvironment.trial_interval`` plus its duration, so a reading depends only on
    the trial (``--jobs N`` and ``--resume`` give the same readings).
    """

    value: float = Field(description="True value at the start of the session (sensor unit).")
    drift: float = Field(0.0, description="Change of the true value per hour (sensor unit/h).")
    noise: float = Field(0.0, ge=0, description="1-sigma sensor noise (sensor unit).")
    resolution: float = Field(0.0, ge=0, description="Sensor resolution; 0 = unrounded.")


class SimulatedEnvironment(_Strict):
    """The clause-4 environment of the simulated hall: only what is declared here is
    measured and recorded; an absent quantity is recorded as not measured."""

    temperature: SimulatedSensor | None = Field(
        None, description="Ambient temperature, degC (ISO 18646-2 4.2: 10-30 degC)."
    )
    humidity: SimulatedSensor | None = Field(
        None, description="Relative humidity, % (4.2: 0-80 %)."
    )
    illuminance: SimulatedSensor | None = Field(
        None, description="Illuminance at the test area, lx (4.2: 100-1000 lx)."
    )
    trial_interval: Seconds = Field(
        60.0, gt=0, description="s of session time between the starts of consecutive trials."
    )


class SimulatorSettings(_Strict):
    """Simulation parameters with documented defaults (see docs/simulator.md)."""

    profile: str = Field("nominal", description="Name of the robot profile (firmware) to use.")
    profiles: dict[str, RobotProfile] = Field(
        default_factory=_default_profiles,
        description="Named firmware profiles; entries given here are added to (or replace) "
        "the built-in nominal, fw-regressed and odometry-only.",
    )
    plant_rate: Hertz = Field(100.0, gt=0, description="Hz, plant and encoder update rate.")
    controller_rate: Hertz = Field(20.0, gt=0, description="Hz, path-following controller rate.")
    contact_rate: Hertz = Field(
        50.0, gt=0, description="Hz, SceneGraph contact and clearance queries."
    )
    wheel_radius: Metres = Field(0.08, gt=0, description="m, nominal drive-wheel radius.")
    track: Metres | None = Field(
        None, gt=0, description="m, wheel separation; default 0.85 x robot width."
    )
    wheel_radius_error_left: float = Field(
        0.0015, description="relative, true left radius vs nominal (0.0015 = +0.15 %)."
    )
    wheel_radius_error_right: float = Field(
        -0.001, description="relative, true right radius vs nominal."
    )
    track_error: float = Field(0.003, description="relative, true track vs nominal.")
    wheel_error_spread: float = Field(
        0.0003, ge=0, description="relative, 1-sigma per-trial variation of the wheel radii."
    )
    tyre_deflection: float = Field(
        0.004,
        ge=0,
        description="relative loss of effective wheel radius at rated load (linear in load).",
    )
    slip: float = Field(0.002, ge=0, description="relative longitudinal wheel slip at rest.")
    slip_per_accel: float = Field(
        0.004, ge=0, description="s^2/m, extra slip per m/s^2 of acceleration."
    )
    slip_noise: float = Field(0.001, ge=0, description="relative, 1-sigma slip noise per step.")
    encoder_ticks: int = Field(4096, ge=16, description="encoder ticks per wheel revolution.")
    encoder_noise: float = Field(0.5, ge=0, description="ticks, 1-sigma encoder read noise.")
    gyro_noise: float = Field(
        0.02, ge=0, description="deg/s, 1-sigma gyro rate noise (per plant step)."
    )
    gyro_bias: float = Field(0.01, description="deg/s, gyro rate bias.")
    motor_lag: Seconds = Field(
        0.08, gt=0, description="s, wheel-speed time constant of the unloaded robot."
    )
    max_accel: float = Field(
        1.0, gt=0, description="m/s^2, acceleration limit of the unloaded robot (scales 1/mass)."
    )
    max_angular_speed: float = Field(90.0, gt=0, description="deg/s, yaw rate limit.")
    default_mass: float = Field(60.0, gt=0, description="kg, robot mass when the plan has none.")
    inflation: Metres = Field(
        0.04,
        ge=0,
        description="m, safety margin around the footprint the planner keeps to obstacles.",
    )
    planner_clearance: Metres = Field(
        0.15,
        ge=0,
        description="m of extra clearance the planner prefers around obstacles (for path "
        "tracking); dropped when only the bare inflation margin fits (narrow passages).",
    )
    slow_zone: Metres = Field(
        0.5,
        ge=0,
        description="m between the footprint and a remembered obstacle below which the robot "
        "slows to slow_speed (clauses 7 and 9).",
    )
    slow_speed: MetresPerSecond = Field(
        0.35, gt=0, description="m/s, speed limit inside the slow zone."
    )
    shadow_depth: Metres = Field(
        0.3,
        ge=0,
        description="m behind every LiDAR return that the planner treats as occupied "
        "(unseen parts of an obstacle).",
    )
    detection_margin: Metres = Field(
        0.05,
        ge=0,
        description="m, lateral margin of the path envelope watched for obstacles (clause 6).",
    )
    safety_distance: Metres = Field(
        0.25,
        ge=0,
        description="m, free distance ahead of the braking distance that the obstacle watch "
        "keeps (clause 6: the robot stops when an object enters the envelope this far ahead).",
    )
    planner: Literal["RRTConnect", "RRT", "PRM", "BITstar", "KPIECE1"] = Field(
        "RRTConnect", description="OMPL planner used for (re)planning (SE2)."
    )
    planner_time: Seconds = Field(1.0, gt=0, description="s of wall time per planning request.")
    planner_resolution: Metres = Field(
        0.01, gt=0, description="m, spacing of the dense validity re-check of planned paths."
    )
    map_resolution: Metres = Field(0.05, gt=0, description="m per cell of the occupancy grid.")
    settle_time: Seconds = Field(
        2.5,
        ge=0,
        description="s the robot stays at rest at a stop goal before moving on (covers the "
        "clause-5 standstill and averaging time).",
    )
    placement_error: Metres = Field(
        0.002,
        ge=0,
        description="m, 1-sigma error with which the robot is placed at P0 (it believes it "
        "stands exactly there).",
    )
    placement_yaw_error: float = Field(
        0.1, ge=0, description="deg, 1-sigma heading error of the placement at P0."
    )
    battery_start: float = Field(100.0, ge=0, le=100, description="%, battery at trial start.")
    battery_drain: float = Field(0.01, ge=0, description="%, battery used per simulated second.")
    lidar: LidarSettings = Field(default_factory=LidarSettings, description="2-D LiDAR.")
    environment: SimulatedEnvironment = Field(
        default_factory=SimulatedEnvironment,
        description="Temperature, humidity and illuminance of the simulated hall and their "
        "sensors; none by default (the conditions are then recorded as not measured).",
    )

    @model_validator(mode="before")
    @classmethod
    def _merge_profiles(cls, data: Any) -> Any:
        if isinstance(data, dict) and "profiles" in data and isinstance(data["profiles"], dict):
            merged: dict[str, Any] = dict(_default_profiles())
            merged.update(data["profiles"])
            data = {**data, "profiles": merged}
        return data

    @model_validator(mode="after")
    def _profile_exists(self) -> SimulatorSettings:
        if self.profile not in self.profiles:
            known = ", ".join(sorted(self.profiles))
            raise ValueError(f"unknown simulator profile '{self.profile}' (known: {known})")
        return self

    def robot_profile(self) -> RobotProfile:
        """The selected firmware profile."""
        return self.profiles[self.profile]
