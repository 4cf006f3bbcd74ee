"""The condition topics of a lab (ISO 18646-2 clause 4: temperature, humidity, illumination,
battery state recorded per trial) as ``sensor_msgs`` messages.

Each entry maps a lab-profile topic key to its ROS type, the ``TrialRecord.conditions`` key
and the conversion (``RelativeHumidity`` and ``BatteryState`` carry fractions 0..1; isoplan
records percent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from isoplan.backends import rosio


@dataclass(frozen=True)
class Sensor:
    profile_key: str
    msgtype: str
    condition: str
    field: str
    scale: float

    def read(self, msg: Any) -> float:
        value = float(getattr(msg, self.field)) * self.scale
        return value

    def build(self, value: float, t_ns: int, frame_id: str = "lab") -> Any:
        """A message carrying ``value`` (in the condition's unit) at ``t_ns``."""
        types = rosio.typestore().types
        header = types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](
                sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000
            ),
            frame_id=frame_id,
        )
        if self.msgtype == "sensor_msgs/msg/BatteryState":
            return _battery(types, header, value / self.scale)
        return types[self.msgtype](header=header, variance=0.0, **{self.field: value / self.scale})


def _battery(types: Any, header: Any, fraction: float) -> Any:
    import numpy as np

    nan = math.nan
    return types["sensor_msgs/msg/BatteryState"](
        header=header,
        voltage=nan,
        temperature=nan,
        current=nan,
        charge=nan,
        capacity=nan,
        design_capacity=nan,
        percentage=fraction,
        power_supply_status=0,
        power_supply_health=0,
        power_supply_technology=0,
        present=True,
        cell_voltage=np.zeros(0, dtype=np.float32),
        cell_temperature=np.zeros(0, dtype=np.float32),
        location="",
        serial_number="",
    )


SENSORS: tuple[Sensor, ...] = (
    Sensor("temperature", "sensor_msgs/msg/Temperature", "temperature_degC", "temperature", 1.0),
    Sensor(
        "humidity", "sensor_msgs/msg/RelativeHumidity", "humidity_pct", "relative_humidity", 100.0
    ),
    Sensor("illuminance", "sensor_msgs/msg/Illuminance", "illuminance_lx", "illuminance", 1.0),
    Sensor("battery", "sensor_msgs/msg/BatteryState", "battery_pct", "percentage", 100.0),
)
