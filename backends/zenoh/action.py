"""Nav2's navigation actions on the wire: types, keys and the status codes (docs/zenoh.md).

A ROS 2 action is three services and two topics under ``<action>/_action/``:
``send_goal`` (request ``goal_id`` + goal, response ``accepted``, ``stamp``), ``get_result``
(request ``goal_id``, response ``status`` + result; held open until the goal ends),
``cancel_goal`` (``action_msgs/srv/CancelGoal``), ``status``
(``action_msgs/msg/GoalStatusArray``) and ``feedback`` (``goal_id`` + feedback).

The action-derived types are registered in rosbags' typestore from their message text
(``get_types_from_msg``): ``nav2_msgs/action/NavigateToPose`` (goal ``PoseStamped pose,
string behavior_tree``) and ``NavigateThroughPoses`` (goal ``PoseStamped[] poses``), with
the result of the distribution: ``std_msgs/Empty result`` on Humble, ``uint16 error_code,
string error_msg`` on Jazzy and later. The RIHS01 hash of a service (rmw_zenoh keys) is the
hash of a struct of ``request_message``, ``response_message`` and ``event_message``, the
event being ``service_msgs/ServiceEventInfo info, Request[<=1] request, Response[<=1]
response``, which is how rosidl describes a service type.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

NAVIGATE_TO_POSE = "nav2_msgs/action/NavigateToPose"
NAVIGATE_THROUGH_POSES = "nav2_msgs/action/NavigateThroughPoses"
CANCEL_GOAL = "action_msgs/srv/CancelGoal"
GOAL_STATUS_ARRAY = "action_msgs/msg/GoalStatusArray"

UNKNOWN, ACCEPTED, EXECUTING, CANCELING, SUCCEEDED, CANCELED, ABORTED = range(7)
"""``action_msgs/msg/GoalStatus`` codes."""
STATUS_NAMES = ("UNKNOWN", "ACCEPTED", "EXECUTING", "CANCELING", "SUCCEEDED", "CANCELED", "ABORTED")  # fmt: skip
TERMINAL = frozenset({SUCCEEDED, CANCELED, ABORTED})

# Jazzy error codes of the navigators' results (nav2_msgs ComputePathToPose / NavigateToPose)
ERROR_NONE = 0
ERROR_GOAL_OCCUPIED = 206
ERROR_NO_VALID_PATH = 208
ERROR_UNKNOWN = 9000

_FEEDBACK = """geometry_msgs/PoseStamped current_pose
builtin_interfaces/Duration navigation_time
builtin_interfaces/Duration estimated_time_remaining
int16 number_of_recoveries
float32 distance_remaining
"""
_GOALS = {
    NAVIGATE_TO_POSE: ("geometry_msgs/PoseStamped pose\nstring behavior_tree\n", _FEEDBACK),
    NAVIGATE_THROUGH_POSES: (
        "geometry_msgs/PoseStamped[] poses\nstring behavior_tree\n",
        _FEEDBACK + "int16 number_of_poses_remaining\n",
    ),
}
_RESULT = {"humble": "std_msgs/Empty result\n", "jazzy": "uint16 error_code\nstring error_msg\n"}


def result_flavour(distro: str) -> str:
    """``humble`` (Empty result) or ``jazzy`` (error_code, error_msg; Jazzy and later)."""
    return "humble" if distro.lower() in ("humble", "iron") else "jazzy"


def _service(name: str, request: str, response: str) -> dict[str, str]:
    """Message texts of a service's request, response, event and service struct."""
    return {
        f"{name}_Request": request,
        f"{name}_Response": response,
        f"{name}_Event": (
            f"service_msgs/ServiceEventInfo info\n{name}_Request[<=1] request\n"
            f"{name}_Response[<=1] response\n"
        ),
        name: (
            f"{name}_Request request_message\n{name}_Response response_message\n"
            f"{name}_Event event_message\n"
        ),
    }


def _texts(distro: str) -> dict[str, str]:
    texts: dict[str, str] = {}
    texts.update(
        _service(
            CANCEL_GOAL,
            "action_msgs/GoalInfo goal_info\n",
            "int8 return_code\naction_msgs/GoalInfo[] goals_canceling\n",
        )
    )
    for action, (goal, feedback) in _GOALS.items():
        texts[f"{action}_Goal"] = goal
        texts[f"{action}_Result"] = _RESULT[result_flavour(distro)]
        texts[f"{action}_Feedback"] = feedback
        texts[f"{action}_FeedbackMessage"] = (
            f"unique_identifier_msgs/UUID goal_id\n{action}_Feedback feedback\n"
        )
        texts.update(
            _service(
                f"{action}_SendGoal",
                f"unique_identifier_msgs/UUID goal_id\n{action}_Goal goal\n",
                "bool accepted\nbuiltin_interfaces/Time stamp\n",
            )
        )
        texts.update(
            _service(
                f"{action}_GetResult",
                "unique_identifier_msgs/UUID goal_id\n",
                f"int8 status\n{action}_Result result\n",
            )
        )
    return texts


@functools.cache
def typestore(distro: str = "jazzy") -> Any:
    """rosbags' ROS 2 Jazzy typestore with the action types of ``distro`` registered (the
    Humble store differs only in the navigators' result)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for name, text in _texts(distro).items():
        types.update(get_types_from_msg(text, name))
    store.register(_srv_names(types))
    return store


@functools.cache
def _hash_view(flavour: str) -> Any:
    """The fields of ``typestore(flavour)`` as rosidl describes them for the type hash: a
    ``.msg`` ``char`` is an IDL ``uint8`` there (rosbags hashes it as ``char``, which changes
    every service hash: ``service_msgs/ServiceEventInfo.client_gid`` is a ``char[16]``)."""
    from types import SimpleNamespace

    def uint8(desc: Any) -> Any:
        if desc == ("char", 0):
            return ("uint8", 0)
        return tuple(uint8(v) for v in desc) if isinstance(desc, tuple) else desc

    store = typestore(flavour)
    return SimpleNamespace(
        fielddefs={
            name: (consts, [(f, uint8(d)) for f, d in fields])
            for name, (consts, fields) in store.fielddefs.items()
        }
    )


@functools.lru_cache(maxsize=256)
def rihs01(msgtype: str, distro: str = "jazzy") -> str:
    """The RIHS01 type hash (REP 2011) of a message or service type of ``distro``, as
    rmw_zenoh puts it in its keys: rosbags' algorithm over rosidl's type description.
    Checked against published hashes in tests/test_zenoh_keys.py."""
    from rosbags.typesys.store import Typestore

    return str(Typestore.hash_rihs01(_hash_view(result_flavour(distro)), msgtype))


def _srv_names(tree: Any) -> Any:
    """rosbags files every parsed type under ``pkg/msg/`` (``action_msgs/srv/CancelGoal``
    becomes ``action_msgs/srv/msg/CancelGoal``); give services back their own name, which
    the RIHS01 hash covers."""
    if isinstance(tree, str):
        return tree.replace("/srv/msg/", "/srv/")
    if isinstance(tree, dict):
        return {_srv_names(k): _srv_names(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return type(tree)(_srv_names(v) for v in tree)
    return tree


@dataclass(frozen=True)
class Codec:
    """Builds and reads the action messages of one distribution."""

    distro: str = "jazzy"

    @property
    def store(self) -> Any:
        return typestore(result_flavour(self.distro))

    def new(self, name: str, **fields: Any) -> Any:
        return self.store.types[name](**fields)

    def encode(self, msg: Any) -> bytes:
        return bytes(self.store.serialize_cdr(msg, msg.__msgtype__))

    def decode(self, raw: bytes, name: str) -> Any:
        from isoplan.spec.errors import BackendProtocolError

        try:
            return self.store.deserialize_cdr(bytes(raw), name)
        except Exception as exc:  # rosbags raises assorted errors on malformed CDR
            raise BackendProtocolError(
                f"cannot decode {len(raw)} bytes as {name} ({self.distro} types): {exc}"
            ) from exc

    def uuid(self, goal_id: bytes) -> Any:
        import numpy as np

        return self.new("unique_identifier_msgs/msg/UUID", uuid=np.frombuffer(goal_id, np.uint8))

    def time(self, t_ns: int) -> Any:
        return self.new(
            "builtin_interfaces/msg/Time", sec=int(t_ns) // 1_000_000_000, nanosec=int(t_ns) % 1_000_000_000
        )  # fmt: skip

    def goal_info(self, goal_id: bytes, t_ns: int = 0) -> Any:
        return self.new(
            "action_msgs/msg/GoalInfo", goal_id=self.uuid(goal_id), stamp=self.time(t_ns)
        )

    def result(self, action: str, error_code: int = 0, error_msg: str = "") -> Any:
        """The navigator's result; Humble's carries no error (``std_msgs/Empty``)."""
        if result_flavour(self.distro) == "humble":
            return self.new(f"{action}_Result", result=self.new("std_msgs/msg/Empty"))
        return self.new(f"{action}_Result", error_code=int(error_code), error_msg=error_msg)


def result_error(result: Any) -> tuple[int | None, str]:
    """``(error_code, error_msg)`` of a navigator's result; ``(None, "")`` on Humble."""
    code = getattr(result, "error_code", None)
    return (int(code) if code is not None else None), str(getattr(result, "error_msg", ""))


def goal_id_of(uuid_msg: Any) -> bytes:
    return bytes(bytearray(uuid_msg.uuid))
