"""The ROS graph as Zenoh liveliness tokens, in both conventions: read (pre-flight) and
declared by ``isoplan sim-robot`` as the real robot's software does.

- rmw_zenoh: ``@ros2_lv/<domain>/<zid>/<nid>/<eid>/<kind>/<enclave>/<ns>/<node>[/<topic>/
  <DDS type>/<type hash>/<QoS>]``, ``/`` written ``%`` inside a name (``graph.py`` builds
  them), kinds ``NN`` node, ``MP`` publisher, ``MS`` subscription, ``SS`` service server,
  ``SC`` service client.
- zenoh-bridge-ros2dds: ``@ros2_lv/<zid>`` for the bridge itself, then
  ``@ros2_lv/<zid>/<kind>/<key>/<ROS type>[/<QoS>]`` with ``/`` written ``§`` in the key and
  the type (``geometry_msgs§msg§PoseStamped``), kinds ``MP``, ``MS`` (with the QoS
  ``<keyless>:<reliability>:<durability>:<history>,<depth>``), ``SS``, ``SC``, ``AS``
  (action server), ``AC`` (action client).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from .keys import KeyScheme, strip_slashes

BRIDGE_KINDS = ("MP", "MS", "SS", "SC", "AS", "AC")
BRIDGE_QOS = ":::"
"""The bridge's QoS segment for the DDS defaults; ``::1:`` is transient local (a latched map)."""


def ros_type_name(dds: str) -> str | None:
    """``geometry_msgs::msg::dds_::PoseStamped_`` -> ``geometry_msgs/msg/PoseStamped``."""
    parts = dds.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        return None
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"


@dataclass(frozen=True)
class GraphEntity:
    """One entity of the ROS graph, from a liveliness token."""

    kind: str
    """``MP``, ``MS``, ``SS``, ``SC``, ``AS``, ``AC``, ``NN`` (rmw_zenoh node) or ``bridge``."""
    name: str
    """Topic, service or action name without leading slash (namespace included)."""
    msgtype: str | None
    type_hash: str | None
    source: str
    """``rmw_zenoh`` or ``bridge``."""
    node: str = ""
    domain: int | None = None
    """The ROS domain (rmw_zenoh tokens)."""


def parse_token(key: str) -> GraphEntity | None:
    """The entity of one liveliness token of either convention; None for anything else."""
    parts = key.split("/")
    if len(parts) < 2 or parts[0] != "@ros2_lv":
        return None
    if len(parts) == 2:
        return GraphEntity("bridge", "", None, None, "bridge", parts[1])
    if parts[2] in BRIDGE_KINDS and len(parts) >= 5:
        name, msgtype = (strip_slashes(p.replace("§", "/")) for p in parts[3:5])
        return GraphEntity(parts[2], name, msgtype, None, "bridge", parts[1])
    if len(parts) >= 9 and parts[1].isdigit():
        kind = parts[5]
        ns = strip_slashes(parts[7].replace("%", "/"))
        node = f"{ns}/{parts[8]}" if ns else parts[8]
        domain = int(parts[1])
        if len(parts) < 13:
            return GraphEntity(kind, "", None, None, "rmw_zenoh", node, domain)
        name = strip_slashes(parts[9].replace("%", "/"))
        return GraphEntity(
            kind, name, ros_type_name(parts[10]), parts[11], "rmw_zenoh", node, domain
        )
    return None


def bridge_tokens(zid: str, entities: Iterable[tuple[str, str, str, bool]]) -> list[str]:
    """The tokens zenoh-bridge-ros2dds declares for itself and ``entities`` ``(kind, key,
    ROS type, latched)`` it routes (``kind`` one of :data:`BRIDGE_KINDS`)."""
    out = [f"@ros2_lv/{zid}"]
    for kind, key, msgtype, latched in entities:
        if kind not in BRIDGE_KINDS:
            raise ValueError(f"unknown entity kind {kind!r} (one of {', '.join(BRIDGE_KINDS)})")
        token = f"@ros2_lv/{zid}/{kind}/{key.replace('/', '§')}/{msgtype.replace('/', '§')}"
        if kind in ("MP", "MS"):
            token += "/" + ("::1:" if latched else BRIDGE_QOS)
        out.append(token)
    return out


def declare_robot_graph(
    session: object,
    keys: KeyScheme,
    publishers: Iterable[tuple[str, str, bool]],
    subscriptions: Iterable[tuple[str, str]],
    actions: Iterable[tuple[str, str]],
    node: str = "sim_robot",
) -> list[object]:
    """Declare the graph of a robot: ``publishers`` ``(topic, type, latched)``,
    ``subscriptions`` ``(topic, type)`` and navigation ``actions`` ``(name, action type)``,
    as rmw_zenoh (one node) or zenoh-bridge-ros2dds shows them; returns the tokens."""
    zid = str(session.info.zid())  # type: ignore[attr-defined]
    publishers, subscriptions, actions = list(publishers), list(subscriptions), list(actions)
    if keys.attached:
        from .graph import Entity, action_entities, tokens

        entities = [Entity("MP", t, m, latched=latched) for t, m, latched in publishers]
        entities += [Entity("MS", t, m) for t, m in subscriptions]
        for name, kind in actions:
            entities += action_entities(name, kind, server=True)
        keys_ = tokens(keys, zid, entities, node=node)
    else:
        bridged = [("MP", keys.publish_key(t, m), m, latched) for t, m, latched in publishers]
        bridged += [("MS", keys.publish_key(t, m), m, False) for t, m in subscriptions]
        bridged += [("AS", keys.publish_key(name, kind), kind, False) for name, kind in actions]
        keys_ = bridge_tokens(zid, bridged)
    liveliness = session.liveliness()  # type: ignore[attr-defined]
    return [liveliness.declare_token(k) for k in keys_]
