"""Zenoh key expressions of ROS 2 topics in the two conventions isoplan speaks.

- ``ros2dds`` (zenoh-bridge-ros2dds): the key is the topic name without its leading slash,
  prefixed by the bridge namespace when one is set; the payload is plain CDR.
- ``rmw_zenoh`` (ROS 2 natively on Zenoh):
  ``<domain>/<namespace/topic>/<pkg>::msg::dds_::<Type>_/<type hash>`` where the hash is the
  RIHS01 hash of the type (``TypeHashNotSupported`` on Humble); every sample carries the
  33-byte rmw attachment (int64 sequence number, int64 source time stamp in ns, a length
  byte 16 and the 16-byte publisher GID, little endian), without which ROS drops it.

Subscriptions in the rmw_zenoh convention match any hash (``*``) so that a Humble and a
Jazzy robot are both heard; publications use the hash of the profile's ``ros_distro``.
The emulated operator channel (``isoplan/trial``) lives under the namespace in both
conventions (docs/zenoh.md).
"""

from __future__ import annotations

import os
import struct
import threading
from dataclasses import dataclass

from isoplan.spec.errors import BackendProtocolError
from isoplan.spec.lab_profile import LabProfile

HUMBLE_HASH = "TypeHashNotSupported"
"""The type-hash segment rmw_zenoh uses on ROS 2 Humble (no type hashes there)."""

ATTACHMENT_SIZE = 33
_ATTACHMENT = struct.Struct("<qqB16s")
LABELLED_SIZE = 77
"""The labelled attachment of rmw_zenoh before #601 (Jazzy 0.2.0-0.2.3, Humble 0.1.0-0.1.1,
Rolling 0.3-0.5): ``sequence_number`` int64, ``source_timestamp`` int64, ``source_gid``
16 bytes, each preceded by its length-prefixed label."""
_LABELS = (b"sequence_number", b"source_timestamp", b"source_gid")
STYLES = ("compact", "labelled")

TRIAL_CHANNEL = "isoplan/trial"
"""Key (under the namespace) of the emulated operator channel: a query carrying a Trial's JSON."""
EVENT_CHANNEL = "isoplan/events"
"""Key (under the namespace) of the lab's observer: ``std_msgs/String`` JSON events (contacts)."""
FAULT_CHANNEL = "isoplan/sim/fault"
"""Key (under the namespace) on which tests inject faults into ``isoplan sim-robot``."""


def strip_slashes(name: str) -> str:
    """A topic or namespace without leading/trailing slashes (``/a/b/`` -> ``a/b``)."""
    return "/".join(part for part in name.split("/") if part)


def dds_type_name(msgtype: str) -> str:
    """The DDS name of a ROS type: ``geometry_msgs/msg/PoseStamped`` ->
    ``geometry_msgs::msg::dds_::PoseStamped_``."""
    parts = msgtype.split("/")
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"not a ROS 2 message type name (pkg/msg/Type): {msgtype!r}")
    pkg, sub, name = parts
    return f"{pkg}::{sub}::dds_::{name}_"


def type_hash(msgtype: str, distro: str) -> str:
    """The type-hash key segment rmw_zenoh uses for ``msgtype`` on ``distro``."""
    if distro.lower() == "humble":
        return HUMBLE_HASH
    from .action import rihs01

    return rihs01(msgtype, distro)


def encode_attachment(sequence: int, source_ns: int, gid: bytes) -> bytes:
    """The 33-byte rmw_zenoh attachment of one sample."""
    if len(gid) != 16:
        raise ValueError(f"an rmw_zenoh GID has 16 bytes, got {len(gid)}")
    return _ATTACHMENT.pack(int(sequence), int(source_ns), 16, gid)


def encode_labelled_attachment(sequence: int, source_ns: int, gid: bytes) -> bytes:
    """The 77-byte labelled attachment of the older rmw_zenoh releases."""
    if len(gid) != 16:
        raise ValueError(f"an rmw_zenoh GID has 16 bytes, got {len(gid)}")
    seq, stamp = struct.pack("<q", int(sequence)), struct.pack("<q", int(source_ns))
    values = (seq, stamp, bytes([len(gid)]) + gid)
    return b"".join(
        bytes([len(label)]) + label + value for label, value in zip(_LABELS, values, strict=True)
    )


def attachment_style(data: bytes) -> str | None:
    """``compact`` (33 bytes), ``labelled`` (77 bytes, older releases) or None."""
    if len(data) == ATTACHMENT_SIZE and data[16] == 16:
        return "compact"
    if len(data) == LABELLED_SIZE and data[1 : 1 + len(_LABELS[0])] == _LABELS[0]:
        return "labelled"
    return None


def decode_attachment(data: bytes, *, key: str) -> tuple[int, int, bytes]:
    """``(sequence, source_ns, gid)`` of an rmw_zenoh attachment, compact or labelled;
    raises ``BackendProtocolError`` on anything else."""
    style = attachment_style(data)
    if style == "compact":
        seq, stamp, _, gid = _ATTACHMENT.unpack(data)
        return seq, stamp, gid
    if style == "labelled":
        at, values = 0, []
        for label in _LABELS:
            n = data[at]
            if data[at + 1 : at + 1 + n] != label:
                break
            at += 1 + n
            if label == b"source_gid":
                values.append(bytes(data[at + 1 : at + 1 + data[at]]))
            else:
                values.append(struct.unpack_from("<q", data, at)[0])
                at += 8
        else:
            return values[0], values[1], values[2]
    raise BackendProtocolError(
        f"key {key}: rmw_zenoh attachment must be {ATTACHMENT_SIZE} bytes (seq, time stamp, "
        f"16-byte GID) or the labelled {LABELLED_SIZE} bytes of older releases, got {len(data)}"
    )


class AttachmentStyle:
    """Which rmw_zenoh attachment isoplan emits: ``compact``, ``labelled``, or ``auto`` -
    compact until the robot's first sample shows the labelled one."""

    def __init__(self, setting: str = "auto") -> None:
        if setting not in ("auto", *STYLES):
            raise ValueError(f"attachment style must be auto, compact or labelled: {setting!r}")
        self.setting = setting
        self.seen: str | None = None

    @property
    def emit(self) -> str:
        return self.setting if self.setting != "auto" else (self.seen or "compact")

    def saw(self, data: bytes) -> None:
        if self.seen is None:
            self.seen = attachment_style(data)


@dataclass(frozen=True)
class KeyScheme:
    """Key expressions for one lab profile (convention, namespace, domain, distro)."""

    convention: str
    namespace: str = ""
    domain_id: int = 0
    ros_distro: str = "jazzy"

    def __post_init__(self) -> None:
        if self.convention not in ("ros2dds", "rmw_zenoh"):
            raise ValueError(f"unknown key convention {self.convention!r}")
        object.__setattr__(self, "namespace", strip_slashes(self.namespace))

    @classmethod
    def from_profile(cls, profile: LabProfile) -> KeyScheme:
        return cls(
            convention=profile.convention,
            namespace=profile.namespace,
            domain_id=profile.domain_id,
            ros_distro=profile.ros_distro,
        )

    @property
    def attached(self) -> bool:
        """True when every sample must carry the rmw attachment."""
        return self.convention == "rmw_zenoh"

    def _topic(self, topic: str) -> str:
        name = strip_slashes(topic)
        if not name:
            raise ValueError(f"empty topic name {topic!r}")
        return f"{self.namespace}/{name}" if self.namespace else name

    def publish_key(self, topic: str, msgtype: str) -> str:
        """The key a publisher of ``topic`` (type ``msgtype``) puts on."""
        if self.convention == "ros2dds":
            return self._topic(topic)
        hash_ = type_hash(msgtype, self.ros_distro)
        return f"{self.domain_id}/{self._topic(topic)}/{dds_type_name(msgtype)}/{hash_}"

    def subscribe_key(self, topic: str, msgtype: str) -> str:
        """The key expression a subscriber of ``topic`` listens on (any type hash)."""
        if self.convention == "ros2dds":
            return self._topic(topic)
        return f"{self.domain_id}/{self._topic(topic)}/{dds_type_name(msgtype)}/*"

    def action_key(
        self,
        action: str,
        part: str,
        action_type: str,
        *,
        any_hash: bool = False,
        query: bool = False,
    ) -> str:
        """Key of one part of an action server (``send_goal``, ``get_result``,
        ``cancel_goal``, ``status``, ``feedback``) named ``action`` (``navigate_to_pose``)
        of type ``action_type`` (``nav2_msgs/action/NavigateToPose``).

        ``any_hash``: any type hash (subscriptions). ``query``: the key expression a
        client queries a service part on; in the rmw_zenoh convention any type name and
        hash (``*/*``): releases differ in the type name (``..._SendGoal_`` or, earlier,
        ``..._SendGoal_Request_``) and a robot built from other interface versions in the
        hash, while the action's name alone identifies the server.
        """
        from .action import CANCEL_GOAL, GOAL_STATUS_ARRAY

        types = {
            "send_goal": f"{action_type}_SendGoal",
            "get_result": f"{action_type}_GetResult",
            "cancel_goal": CANCEL_GOAL,
            "status": GOAL_STATUS_ARRAY,
            "feedback": f"{action_type}_FeedbackMessage",
        }
        topic = f"{strip_slashes(action)}/_action/{part}"
        if query and self.convention == "rmw_zenoh":
            return f"{self.domain_id}/{self._topic(topic)}/*/*"
        if any_hash:
            return self.subscribe_key(topic, types[part])
        return self.publish_key(topic, types[part])

    def isoplan_key(self, channel: str) -> str:
        """An isoplan channel (``TRIAL_CHANNEL``, ``FAULT_CHANNEL``) under the namespace."""
        return f"{self.namespace}/{channel}" if self.namespace else channel


class Attacher:
    """Sequence numbers and a GID for one rmw_zenoh publisher (thread-safe), in the
    ``style``'s attachment (compact by default)."""

    def __init__(self, gid: bytes | None = None, style: AttachmentStyle | None = None) -> None:
        self.gid = gid if gid is not None else os.urandom(16)
        self.style = style
        self._seq = 0
        self._lock = threading.Lock()

    def next(self, source_ns: int) -> bytes:
        with self._lock:
            self._seq += 1
            seq = self._seq
        return self.encode(seq, source_ns, self.gid)

    def encode(self, seq: int, source_ns: int, gid: bytes) -> bytes:
        if self.style is not None and self.style.emit == "labelled":
            return encode_labelled_attachment(seq, source_ns, gid)
        return encode_attachment(seq, source_ns, gid)
