"""ROS 2 interfaces of the Nav2 twin (tests/nav2_twin.py), independent of isoplan.

The interface texts below are written from the published definitions (nav2_msgs
``NavigateToPose.action`` of Humble and of Jazzy, ``action_msgs/srv/CancelGoal.srv``, and
``example_interfaces`` ``Fibonacci.action`` / ``AddTwoInts.srv``, whose type hashes
rmw_zenoh's documentation and other clients publish). The types an action or a service
implies are derived here as rosidl derives them (``<Action>_SendGoal_Request`` = ``goal_id``
+ goal, ``..._Response`` = ``accepted`` + ``stamp``, and so on), and registered in a rosbags
typestore of the distribution for CDR.

:func:`rihs01` is a second implementation of the RIHS01 type hash (REP 2011, rosidl's
``rosidl_generator_type_description``): the SHA-256 of the type description - the type and
every type it references, sorted by name, field names and type ids only, no defaults -
serialised as JSON with ``", "`` and ``": "`` separators. A ``.msg`` ``char`` is an IDL
``uint8`` there and ``byte`` an ``octet``; a service is a struct of ``request_message``,
``response_message`` and ``event_message`` (``service_msgs/msg/ServiceEventInfo info``,
request and response as sequences of at most one).

Nothing here imports isoplan.
"""

from __future__ import annotations

import functools
import hashlib
import json
from typing import Any

NAVIGATE_TO_POSE = "nav2_msgs/action/NavigateToPose"
CANCEL_GOAL = "action_msgs/srv/CancelGoal"

_NAV_GOAL = "geometry_msgs/PoseStamped pose\nstring behavior_tree\n"
_NAV_FEEDBACK = (
    "geometry_msgs/PoseStamped current_pose\n"
    "builtin_interfaces/Duration navigation_time\n"
    "builtin_interfaces/Duration estimated_time_remaining\n"
    "int16 number_of_recoveries\n"
    "float32 distance_remaining\n"
)
NAVIGATE_TO_POSE_ACTION = {
    "humble": f"{_NAV_GOAL}---\nstd_msgs/Empty result\n---\n{_NAV_FEEDBACK}",
    "jazzy": (
        f"{_NAV_GOAL}---\n"
        "uint16 NONE=0\nuint16 UNKNOWN=9000\nuint16 FAILED_TO_LOAD_BEHAVIOR_TREE=9001\n"
        "uint16 TIMEOUT=9002\n"
        "uint16 error_code\nstring error_msg\n"
        f"---\n{_NAV_FEEDBACK}"
    ),
}
CANCEL_GOAL_SRV = (
    "action_msgs/GoalInfo goal_info\n---\n"
    "int8 ERROR_NONE=0\nint8 ERROR_REJECTED=1\nint8 ERROR_UNKNOWN_GOAL_ID=2\n"
    "int8 ERROR_GOAL_TERMINATED=3\n"
    "int8 return_code\naction_msgs/GoalInfo[] goals_canceling\n"
)
FIBONACCI_ACTION = "int32 order\n---\nint32[] sequence\n---\nint32[] sequence\n"
ADD_TWO_INTS_SRV = "int64 a\nint64 b\n---\nint64 sum\n"


def _parts(text: str, n: int) -> list[str]:
    parts, current = [], []
    for line in text.splitlines():
        if line.strip() == "---":
            parts.append("\n".join(current) + "\n")
            current = []
        else:
            current.append(line)
    parts.append("\n".join(current) + "\n")
    if len(parts) != n:
        raise ValueError(f"expected {n} parts separated by ---, got {len(parts)}")
    return parts


def service_texts(name: str, text: str, *, events: bool) -> dict[str, str]:
    """Message texts of the service ``name`` (``pkg/srv/Name``) defined by ``.srv`` ``text``:
    request, response and, with ``events`` (Iron and later), its event and service struct."""
    request, response = _parts(text, 2)
    out = {f"{name}_Request": request, f"{name}_Response": response}
    if events:
        out[f"{name}_Event"] = (
            f"service_msgs/ServiceEventInfo info\n{name}_Request[<=1] request\n"
            f"{name}_Response[<=1] response\n"
        )
        out[name] = (
            f"{name}_Request request_message\n{name}_Response response_message\n"
            f"{name}_Event event_message\n"
        )
    return out


def action_texts(name: str, text: str, *, events: bool) -> dict[str, str]:
    """Message texts of the action ``name`` (``pkg/action/Name``) and of the services and
    topics it implies, as rosidl generates them."""
    goal, result, feedback = _parts(text, 3)
    out = {f"{name}_Goal": goal, f"{name}_Result": result, f"{name}_Feedback": feedback}
    out[f"{name}_FeedbackMessage"] = (
        f"unique_identifier_msgs/UUID goal_id\n{name}_Feedback feedback\n"
    )
    send = (
        f"unique_identifier_msgs/UUID goal_id\n{name}_Goal goal\n---\n"
        "bool accepted\nbuiltin_interfaces/Time stamp\n"
    )
    get = f"unique_identifier_msgs/UUID goal_id\n---\nint8 status\n{name}_Result result\n"
    out.update(service_texts(f"{name}_SendGoal", send, events=events))
    out.update(service_texts(f"{name}_GetResult", get, events=events))
    return out


def register(store: Any, texts: dict[str, str]) -> None:
    """Parse ``texts`` (name -> message text) into ``store`` under exactly those names."""
    from rosbags.typesys import get_types_from_msg

    types: dict[str, Any] = {}
    for name, text in texts.items():
        ((_, (consts, fields)),) = get_types_from_msg(text, name).items()
        types[name] = (consts, [(f, _full_names(d)) for f, d in fields])
    store.register(types)


def _full_names(desc: Any) -> Any:
    """rosbags reads a nested ``pkg/srv/Name_Request`` as ``pkg/srv/msg/Name_Request``
    (it puts every nested name under ``msg/``): give services and actions their names."""
    if isinstance(desc, str):
        return desc.replace("/srv/msg/", "/srv/").replace("/action/msg/", "/action/")
    if isinstance(desc, tuple):
        return tuple(_full_names(v) for v in desc)
    return desc


@functools.cache
def typestore(distro: str) -> Any:
    """A rosbags typestore of ``distro`` (``humble`` or ``jazzy``) with NavigateToPose,
    CancelGoal and the two example_interfaces types registered."""
    from rosbags.typesys import Stores, get_typestore

    events = distro != "humble"
    store = get_typestore(Stores.ROS2_HUMBLE if distro == "humble" else Stores.ROS2_JAZZY)
    texts = action_texts(NAVIGATE_TO_POSE, NAVIGATE_TO_POSE_ACTION[distro], events=events)
    texts.update(service_texts(CANCEL_GOAL, CANCEL_GOAL_SRV, events=events))
    texts.update(action_texts("example_interfaces/action/Fibonacci", FIBONACCI_ACTION, events=events))  # fmt: skip
    texts.update(service_texts("example_interfaces/srv/AddTwoInts", ADD_TWO_INTS_SRV, events=events))  # fmt: skip
    register(store, texts)
    return store


# --- RIHS01 ------------------------------------------------------------------------------

_TYPE_IDS = {
    "int8": 2, "uint8": 3, "int16": 4, "uint16": 5, "int32": 6, "uint32": 7, "int64": 8,
    "uint64": 9, "float32": 10, "float64": 11, "float128": 12, "char": 3, "bool": 15,
    "byte": 16, "string": 17,
}  # fmt: skip
"""type_description_interfaces/FieldType ids; ``.msg`` ``char`` is IDL ``uint8``."""
_NESTED, _BOUNDED_STRING = 1, 21
_ARRAY, _BOUNDED_SEQUENCE, _SEQUENCE = 48, 96, 144


def _field(name: str, desc: Any, refer: Any) -> dict[str, Any]:
    kind, detail = desc  # rosbags Nodetype: 1 base, 2 name, 3 array, 4 sequence
    offset, capacity = 0, 0
    if int(kind) == 3:
        offset, capacity = _ARRAY, detail[1]
        kind, detail = detail[0]
    elif int(kind) == 4:
        offset, capacity = (_BOUNDED_SEQUENCE, detail[1]) if detail[1] else (_SEQUENCE, 0)
        kind, detail = detail[0]
    nested, string_capacity = "", 0
    if int(kind) == 2:
        type_id, nested = offset + _NESTED, detail
        refer(detail)
    elif detail[0] == "string" and detail[1]:
        type_id, string_capacity = offset + _BOUNDED_STRING, detail[1]
    else:
        type_id = offset + _TYPE_IDS[detail[0]]
    return {
        "name": name,
        "type": {
            "type_id": type_id,
            "capacity": capacity,
            "string_capacity": string_capacity,
            "nested_type_name": nested,
        },
    }


def rihs01(store: Any, name: str) -> str:
    """``RIHS01_<sha256>`` of the type ``name`` registered in ``store``."""
    seen: dict[str, dict[str, Any]] = {}

    def describe(typename: str) -> None:
        if typename in seen:
            return
        seen[typename] = {}  # placeholder against cycles
        fields = store.fielddefs[typename][1] or [
            ("structure_needs_at_least_one_member", (1, ("uint8", 0)))
        ]
        seen[typename] = {
            "type_name": typename,
            "fields": [_field(f, d, describe) for f, d in fields],
        }

    describe(name)
    description = {
        "type_description": seen[name],
        "referenced_type_descriptions": [seen[k] for k in sorted(seen) if k != name],
    }
    text = json.dumps(description, separators=(", ", ": "), ensure_ascii=True)
    return "RIHS01_" + hashlib.sha256(text.encode()).hexdigest()
