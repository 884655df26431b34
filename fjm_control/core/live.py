"""The live view's content, computed from the graph's messages: pure data and arithmetic, no rclpy,
no message type, no server (the node is :mod:`fjm_control.nodes.live`).

The view forwards every graph topic as the middleware delivers it (CDR with its ``ros2msg``
schema, the paths a recorded bag has) and adds :data:`DERIVED` channels, one message per sample:
the angles in degrees with the tip angle and the reference in force, and the command latency beside
the scheme's delay margin. The controllers' parameters are named as ``foxglove_bridge`` names them,
``<node's full name>.<parameter>``.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import math
import re
from typing import Any

from fjm_control.core.params import check, spec
from fjm_control.core.topics import TOPIC_TYPES

ANGLES = "/fjm/live/angles"
SHAPED = "/fjm/live/shaped_reference"
LATENCY = "/fjm/live/latency"
FORWARDED: dict[str, str] = dict(TOPIC_TYPES)
"""Topic -> ROS type of every topic the view forwards as it comes (the recorder's default set)."""

_NUMBER = {"type": "number"}
DERIVED: dict[str, dict[str, Any]] = {
    ANGLES: {"title": "fjm angles (deg), one per sample", "type": "object",
             "properties": {"hub_deg": _NUMBER, "deflection_deg": _NUMBER, "tip_deg": _NUMBER,
                            "reference_deg": _NUMBER}},
    SHAPED: {"title": "the shaped reference (deg), one per sample", "type": "object",
             "properties": {"shaped_reference_deg": _NUMBER}},
    LATENCY: {"title": "command latency (ms) beside the scheme's delay margin (ms), one per answered sample",
              "type": "object", "properties": {"latency_ms": _NUMBER, "delay_margin_ms": _NUMBER}},
}
"""Channel -> JSON schema of what the view computes; the message's log time is its sample's stamp."""

PLOTS: tuple[tuple[str, str, tuple[tuple[str, str], ...]], ...] = (
    ("Step response (deg)", "deg", ((ANGLES + ".reference_deg", "reference"),
                                    (SHAPED + ".shaped_reference_deg", "shaped reference"),
                                    (ANGLES + ".hub_deg", "hub"), (ANGLES + ".tip_deg", "tip"))),
    ("Deflection (deg)", "deg", ((ANGLES + ".deflection_deg", "deflection"),)),
    ("Voltages (V)", "V", (("/fjm/cmd/pd_flc.effort[0]", "PD-FLC"), ("/fjm/cmd/nc_flc.effort[0]", "nc-FLC"),
                           ("/fjm/voltage_cmd.effort[0]", "applied"))),
    ("Command latency (ms)", "ms", ((LATENCY + ".latency_ms", "latency"),
                                    (LATENCY + ".delay_margin_ms", "delay margin"))),
    ("Joint states (rad, as recorded)", "rad", (("/fjm/joint_states.position[0]", "hub"),
                                                ("/fjm/joint_states.position[1]", "deflection"))),
)
"""The plots of the live view's layout (config/fjm_live_layout.json): title, y unit, and each
series' path and label. The last reads the graph's own topic, as a recorded bag holds it."""

LOOPBACK = "127.0.0.1"
DEFAULT_PORT = 8765
"""Foxglove's default WebSocket port."""
SERVED_NODES = ("pd_flc", "nc_flc", "zvdd_shaper", "mixer")
"""The nodes whose writable parameters the view serves, by default."""
NOT_SERVED = frozenset({"use_sim_time"})
"""Writable parameters of every node that are no controller setting."""


@dataclasses.dataclass(frozen=True)
class LiveConfig:
    """Parameters of ``fjm_live`` (all structural, so read-only)."""

    port: int = spec(DEFAULT_PORT, 0, 65535, read_only=True,
                     doc="TCP port of the Foxglove WebSocket server; 0 = any free port (logged)")
    delay_margin_ms: float = spec(0.0, 0.0, 1e4, unit="ms", read_only=True,
                                  doc="the scheme's delay margin, sent beside each latency (fjm run sets "
                                      "it); 0 = not known")
    niceness: int = spec(10, 0, 19, read_only=True,
                         doc="every thread of the process runs this much nicer than it was started: the "
                             "view yields the CPU to the loop's nodes and drops what it cannot keep up with")
    backlog: int = spec(1024, 16, 100000, read_only=True,
                        doc="messages queued per client; a client that reads slower loses the oldest")

    def __post_init__(self) -> None:
        check(self)


def check_host(host: str) -> str:
    """``host`` as an IP address literal the server binds; ValueError naming the parameter."""
    try:
        return str(ipaddress.ip_address(host))
    except ValueError:
        raise ValueError(f"fjm_live.host = {host!r} is not an IP address (e.g. {LOOPBACK}, the default, "
                         f"or 0.0.0.0 for every interface)") from None


NODE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def check_node_names(names: list[str]) -> list[str]:
    """``names`` of the nodes to serve, each a plain ROS node name (no namespace); ValueError
    naming the first that is not."""
    for name in names:
        if not isinstance(name, str) or not NODE_NAME.fullmatch(name):
            raise ValueError(f"fjm_live.nodes: {name!r} is not a node name (letters, digits and _, "
                             f"not starting with a digit; the nodes are looked up in fjm_live's namespace)")
    return names


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an IP literal) reaches this machine only."""
    return ipaddress.ip_address(host).is_loopback


def angles(hub: float, deflection: float, reference: float | None) -> dict[str, float]:
    """One :data:`ANGLES` message from a sample's hub and deflection angles and the reference in
    force (rad; None: no schedule yet, and the message has no ``reference_deg``)."""
    out = {"hub_deg": math.degrees(hub), "deflection_deg": math.degrees(deflection),
           "tip_deg": math.degrees(hub + deflection)}
    if reference is not None:
        out["reference_deg"] = math.degrees(reference)
    return out


class LatencyPairs:
    """The command latency per sample from the publication times of a sample and of the applied
    command stamped like it (ns, the middleware's source timestamps, one clock where plant and
    mixer share a host): the plant's own measure (receipt minus stamp) less the sample's
    publication delay and the last hop. The newest ``keep`` samples are held; a sample's first
    command counts."""

    def __init__(self, margin_ms: float, keep: int = 4096) -> None:
        self.margin_ms = margin_ms
        self.keep = keep
        self._sent: dict[int, int] = {}

    def sample(self, stamp_ns: int, sent_ns: int) -> None:
        """Sample ``stamp_ns`` was published at ``sent_ns``."""
        self._sent[stamp_ns] = sent_ns
        if len(self._sent) > self.keep:
            del self._sent[next(iter(self._sent))]

    def answer(self, stamp_ns: int, sent_ns: int) -> dict[str, float] | None:
        """The :data:`LATENCY` message of the command for sample ``stamp_ns`` published at
        ``sent_ns``; None when that sample was not seen or was answered already."""
        published = self._sent.pop(stamp_ns, None)
        if published is None:
            return None
        return {"latency_ms": (sent_ns - published) * 1e-6, "delay_margin_ms": self.margin_ms}


def parameter_name(node: str, name: str) -> str:
    """The view's name of parameter ``name`` of the node whose full name is ``node``."""
    return f"{node}.{name}"


def split_parameter_name(full: str) -> tuple[str, str]:
    """``(node's full name, parameter)`` of a view parameter name; ValueError for another form."""
    node, dot, name = full.partition(".")
    if not (dot and node.startswith("/") and len(node) > 1 and name):
        raise ValueError(f"{full!r} is no parameter of the live view (its names are /<node>.<parameter>)")
    return node, name


PARAMETER_TYPES = ("bool", "integer", "double", "string")
"""The parameter types the view sets, by name."""


def coerce(full: str, value: Any, kind: str) -> Any:
    """``value`` as a client sent it, as the declared ``kind`` (:data:`PARAMETER_TYPES`) of
    parameter ``full`` takes it: a whole number for a double is a double (a client may send 1.0 as
    1), a bool is never a number; ValueError naming the parameter and the type."""
    if kind == "double" and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if kind == "integer" and isinstance(value, int) and not isinstance(value, bool):
        return value
    if kind == "bool" and isinstance(value, bool):
        return value
    if kind == "string" and isinstance(value, str):
        return value
    raise ValueError(f"{full} = {value!r}: the parameter takes a {kind}")
