"""The ``zenoh`` backend: a real ROS 2 robot over Zenoh (zenoh-bridge-ros2dds or rmw_zenoh).

Importing this package is light: zenoh and rosbags load when a session opens. See
docs/zenoh.md for the lab profile, the key conventions and the fault behaviour.
"""

from __future__ import annotations

from .backend import ZenohBackend

__all__ = ["ZenohBackend"]
