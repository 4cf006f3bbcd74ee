"""isoplan in the ROS graph of rmw_zenoh: liveliness tokens for its node and its entities.

rmw_zenoh learns the graph (``ros2 node list``, ``ros2 topic info``; a publisher that only
sends while it has subscribers) from liveliness tokens::

    @ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node>
        [/<topic>/<DDS type>/<type hash>/<QoS>]

with ``/`` written ``%`` inside a name (``/`` alone: ``%``), kinds ``NN`` (node), ``MP``
(publisher), ``MS`` (subscription), ``SC`` (service client), ``SS`` (service server) and the QoS as rmw_zenoh
writes it: ``::,10:,:,:,,`` for the default (reliable, volatile, keep last 10),
``:1:,1:,:,:,,`` for transient local, depth 1 (Nav2's map).
"""

from __future__ import annotations

from dataclasses import dataclass

from .keys import KeyScheme, dds_type_name, strip_slashes, type_hash

NODE_NAME = "isoplan"
DEFAULT_QOS = "::,10:,:,:,,"
LATCHED_QOS = ":1:,1:,:,:,,"
KINDS = ("NN", "MP", "MS", "SC", "SS")


def mangle(name: str) -> str:
    """A ROS name in a token: ``/robot1/odom`` -> ``%robot1%odom``; ``""`` or ``/`` -> ``%``."""
    return "%" + strip_slashes(name).replace("/", "%") if strip_slashes(name) else "%"


@dataclass(frozen=True)
class Entity:
    """One publisher, subscription or service client of isoplan's node."""

    kind: str
    topic: str
    """Topic or service name relative to the namespace (``odom``,
    ``navigate_to_pose/_action/send_goal``)."""
    msgtype: str
    """ROS type (message, or service for ``SC``)."""
    latched: bool = False


def action_entities(action: str, action_type: str, *, server: bool) -> list[Entity]:
    """The five entities of a navigation action ``action`` (``navigate_to_pose``) of type
    ``action_type`` on its client's side (service clients ``SC``, subscriptions ``MS``) or
    its server's (``SS``, publishers ``MP``)."""
    from .action import CANCEL_GOAL, GOAL_STATUS_ARRAY

    service, topic = ("SS", "MP") if server else ("SC", "MS")
    base = f"{strip_slashes(action)}/_action"
    return [
        Entity(service, f"{base}/send_goal", f"{action_type}_SendGoal"),
        Entity(service, f"{base}/get_result", f"{action_type}_GetResult"),
        Entity(service, f"{base}/cancel_goal", CANCEL_GOAL),
        Entity(topic, f"{base}/status", GOAL_STATUS_ARRAY),
        Entity(topic, f"{base}/feedback", f"{action_type}_FeedbackMessage"),
    ]


def tokens(keys: KeyScheme, zid: str, entities: list[Entity], node: str = NODE_NAME) -> list[str]:
    """The token key expressions of isoplan's node (id 0) and ``entities`` (ids 1...)."""
    ns = mangle(keys.namespace)
    head = f"@ros2_lv/{keys.domain_id}/{zid}/0"
    out = [f"{head}/0/NN/%/{ns}/{node}"]
    for eid, e in enumerate(entities, start=1):
        if e.kind not in KINDS[1:]:
            raise ValueError(f"unknown entity kind {e.kind!r} (one of {', '.join(KINDS[1:])})")
        full = f"{keys.namespace}/{strip_slashes(e.topic)}"
        qos = LATCHED_QOS if e.latched else DEFAULT_QOS
        out.append(
            f"{head}/{eid}/{e.kind}/%/{ns}/{node}/{mangle(full)}/{dds_type_name(e.msgtype)}/"
            f"{type_hash(e.msgtype, keys.ros_distro)}/{qos}"
        )
    return out
