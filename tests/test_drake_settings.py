"""The ``simulator:`` plan section (spec/simulator.py)."""

from __future__ import annotations

import pytest
from isoplan.spec.simulator import SimulatorSettings
from pydantic import ValidationError


def test_defaults_and_builtin_profiles() -> None:
    s = SimulatorSettings()
    assert s.profile == "nominal"
    assert {"nominal", "fw-regressed", "odometry-only"} <= set(s.profiles)
    assert s.lidar.mount_height == pytest.approx(0.15)
    regressed = s.profiles["fw-regressed"]
    assert regressed.landmark_range_noise > s.robot_profile().landmark_range_noise


def test_units_and_custom_profiles_merge() -> None:
    s = SimulatorSettings(
        profile="lab",
        profiles={"lab": {"goal_tolerance_xy": "5 mm"}},
        lidar={"mount_height": "200 mm", "rate": "15 Hz"},
    )
    assert s.robot_profile().goal_tolerance_xy == pytest.approx(0.005)
    assert s.lidar.mount_height == pytest.approx(0.2) and s.lidar.rate == 15.0
    assert "nominal" in s.profiles


def test_errors_are_specific() -> None:
    with pytest.raises(ValidationError, match="unknown simulator profile 'nope'"):
        SimulatorSettings(profile="nope")
    with pytest.raises(ValidationError, match="extra"):
        SimulatorSettings(wheel_size=3)
    with pytest.raises(ValidationError, match="length"):
        SimulatorSettings(inflation="3 s")
