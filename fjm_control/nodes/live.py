"""``fjm_live``: serves a running graph to the Foxglove app over its WebSocket protocol
(``foxglove-sdk``), with no ROS installation beside it.

* **Channels.** Every graph topic as the middleware delivers it (CDR, with the ``ros2msg`` schema
  of its type: the same paths as in a recorded bag), every message; and the derived channels of
  :mod:`fjm_control.core.live` (angles in degrees with the tip angle and the reference in force,
  the shaped reference, the command latency beside the delay margin in a real-time run), one per
  sample. Log times are the samples' stamps (the schedule's: this node's clock).
* **Outside the loop.** Its readers of samples and commands are best-effort
  (:data:`~fjm_control.ros.qos.LIVE_QOS`; the schedule's is every node's): no writer waits for
  this node's acknowledgements, and a sample it is too slow for is dropped here.
  Each client has its own queue of ``backlog`` messages; one that reads slower, or not at all,
  loses the oldest, and no callback of this node ever waits for a client.
* **Parameters.** The writable parameters of the ``nodes`` it serves appear as
  ``/<node>.<parameter>`` in the app's Parameters panel; a value set there goes to the node's own
  ``set_parameters`` service, so the node's validator (the one ``ros2 param set`` meets) decides,
  and a refusal comes back to the app as a warning with the node's reason.
* **Services.** ``/fjm/reset`` (``std_srvs/Trigger``), which clears a tripped hub latch of the
  plant or driver, callable from the app's Service Call panel (JSON ``{}``).

The server binds ``host`` (127.0.0.1 by default); docs/deployment.md says what another address
exposes.
"""

from __future__ import annotations

import json
import math
import os
import threading
from typing import Any, Callable

try:
    import foxglove
    from foxglove.websocket import Capability, ServerListener, StatusLevel
except ImportError:
    foxglove = None
    ServerListener = object
from rcl_interfaces.msg import Parameter as RosParameter, ParameterDescriptor, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from fjm_control.core.cdr import cdr_header_stamp_ns, decode_joint_state
from fjm_control.core.live import (
    ANGLES, DERIVED, FORWARDED, LATENCY, LOOPBACK, NOT_SERVED, SERVED_NODES, SHAPED, LiveConfig, angles,
    check_host, check_node_names, coerce, is_loopback, LatencyPairs, parameter_name, split_parameter_name,
)
from fjm_control.core.messages import BadMessage, read_joint_state, read_reference, read_schedule
from fjm_control.core.params import declared_names
from fjm_control.core.topics import JOINT_STATES, REFERENCE, REFERENCE_SHAPED, SCHEDULE_TYPE, VOLTAGE_CMD
from fjm_control.io.bag import typestore_of
from fjm_control.ros.messages import BadInputCounter
from fjm_control.ros.parameters import declare_config
from fjm_control.ros.protocol import FjmNode
from fjm_control.ros.qos import LIVE_QOS, SCHEDULE_READER_QOS
from fjm_control.ros.spin import run_node

RESET = "/fjm/reset"
POLL_S = 0.005
"""s between two takes of every reader (:meth:`LiveNode._start_reading`): a reader keeps 0.1 s of
messages (:data:`~fjm_control.ros.qos.LIVE_QOS`), so the thread may fall that far behind and lose
none."""
CALL_TIMEOUT_S = 1.0
"""s the view waits for a node's parameter or reset service to answer a client's request (the
server's callbacks must not block for long: the client's other requests wait meanwhile)."""
RESET_APPEAR_S = 5.0
"""s a reset waits for the plant's or driver's ``/fjm/reset`` to appear (one starting up)."""
_KINDS = {ParameterType.PARAMETER_BOOL: ("bool", "bool_value"),
          ParameterType.PARAMETER_INTEGER: ("integer", "integer_value"),
          ParameterType.PARAMETER_DOUBLE: ("double", "double_value"),
          ParameterType.PARAMETER_STRING: ("string", "string_value")}
"""The ROS parameter types the view serves: its kind name and the ``ParameterValue`` field."""
_TRIGGER_REQUEST = {"type": "object", "properties": {}}
_TRIGGER_RESPONSE = {"type": "object", "properties": {"success": {"type": "boolean"},
                                                      "message": {"type": "string"}}}


def _unused(message: Any) -> None:
    """The callback of a reader no executor spins (its messages are taken by a thread)."""


def parameter_names(overrides: dict[str, object] | None = None) -> frozenset[str]:
    """Every parameter the node declares."""
    return declared_names(LiveConfig) | {"host", "nodes", "stats_file"}


def _call(client: Any, request: Any, timeout: float = CALL_TIMEOUT_S, appear: float = 0.0) -> Any:
    """``client``'s answer to ``request``, waited for from a thread the executor does not run
    (the server's): the service may take ``appear`` s to appear and ``timeout`` s to answer;
    TimeoutError when it does not."""
    if not (client.service_is_ready() or (appear > 0.0 and client.wait_for_service(timeout_sec=appear))):
        raise TimeoutError(f"{client.srv_name} is not on the graph")
    done = threading.Event()
    future = client.call_async(request)
    future.add_done_callback(lambda f: done.set())
    if not done.wait(timeout):
        client.remove_pending_request(future)
        raise TimeoutError(f"{client.srv_name} did not answer within {timeout:g} s")
    return future.result()


class _Remote:
    """The parameter services of one served node, and what the view knows of its parameters."""

    def __init__(self, node: Node, target: str) -> None:
        self.target = target
        self.list = node.create_client(ListParameters, f"{target}/list_parameters")
        self.describe = node.create_client(DescribeParameters, f"{target}/describe_parameters")
        self.get = node.create_client(GetParameters, f"{target}/get_parameters")
        self.set = node.create_client(SetParameters, f"{target}/set_parameters")
        self.kinds: dict[str, str] | None = None
        """Writable parameter -> kind, once read."""

    def writable(self) -> dict[str, str]:
        """The node's writable parameters of a served type, and their kinds (read once, when the
        node is on the graph)."""
        if self.kinds is None:
            names = list(_call(self.list, ListParameters.Request()).result.names)
            described = _call(self.describe, DescribeParameters.Request(names=names)).descriptors
            self.kinds = {d.name: _KINDS[d.type][0] for d in described
                          if d.type in _KINDS and not d.read_only and d.name not in NOT_SERVED}
        return self.kinds

    def values(self, names: list[str]) -> dict[str, Any]:
        """The current values of ``names``."""
        if not names:
            return {}
        got = _call(self.get, GetParameters.Request(names=names)).values
        return {n: getattr(v, _KINDS[v.type][1]) for n, v in zip(names, got) if v.type in _KINDS}

    def set_one(self, name: str, value: Any, kind: str) -> str | None:
        """Set ``name`` to ``value``; None when the node took it, else its reason."""
        ptype = next(t for t, (k, _) in _KINDS.items() if k == kind)
        pv = ParameterValue(type=ptype)
        setattr(pv, _KINDS[ptype][1], value)
        result = _call(self.set, SetParameters.Request(parameters=[RosParameter(name=name, value=pv)])).results[0]
        return None if result.successful else (result.reason or "refused")


class _Listener(ServerListener):
    """The server's calls for parameters, answered through the served nodes' services (each call
    at most :data:`CALL_TIMEOUT_S` per service; a node not on the graph is not waited for)."""

    def __init__(self, view: "LiveNode") -> None:
        self.view = view

    def on_get_parameters(self, client: Any, param_names: list[str], request_id: str | None = None) -> list:
        return self.view.get_parameters(param_names)

    def on_set_parameters(self, client: Any, parameters: list, request_id: str | None = None) -> list:
        return self.view.set_parameters([(p.name, p.get_value()) for p in parameters])


class LiveNode(Node, FjmNode):
    """Serves the graph it is on (see the module)."""

    def __init__(self) -> None:
        if foxglove is None:
            raise ValueError("fjm_live needs the foxglove-sdk package (pip install foxglove-sdk, the version "
                             "in requirements.txt)")
        super().__init__("fjm_live")
        self.config = c = declare_config(self, LiveConfig())
        host = check_host(str(self.declare_parameter("host", LOOPBACK, ParameterDescriptor(
            description="address the server binds: 127.0.0.1 reaches this machine only; any other "
                        "address lets whoever reaches it watch and retune the run (docs/deployment.md)",
            read_only=True)).value))
        served = check_node_names(list(self.declare_parameter("nodes", list(SERVED_NODES), ParameterDescriptor(
            description="the nodes whose writable parameters the app may read and set (names in this "
                        "node's namespace)", read_only=True)).value))
        self.stats_file = str(self.declare_parameter("stats_file", "", ParameterDescriptor(
            description="write each channel's message count and first and last log time there as JSON "
                        "on exit (fjm run sets it)", read_only=True)).value)
        self.bad = BadInputCounter(self)
        self.sent: dict[str, list[int]] = {}
        """Channel -> [messages, first log time, last log time] (ns)."""
        self.timed = not bool(self.get_parameter("use_sim_time").value)
        """Stamps in wall time (a real-time run): commands have a latency."""
        self.schedule = None
        self._lock = threading.Lock()
        ns = self.get_namespace().rstrip("/")
        self.remotes = {f"{ns}/{name}": _Remote(self, f"{ns}/{name}") for name in served}
        self.reset_client = self.create_client(Trigger, RESET)
        # Every channel exists before the server starts: a client that connects while one is being
        # added can be advertised it and have its subscription refused ("Unknown channel ID").
        store = typestore_of("kilted")
        self.channels = {}
        for topic, msgtype in FORWARDED.items():
            text, _ = store.generate_msgdef(msgtype, ros_version=2)
            self.channels[topic] = foxglove.Channel(
                topic, message_encoding="cdr",
                schema=foxglove.Schema(name=msgtype, encoding="ros2msg", data=text.encode()),
                metadata={"rate": "every message the graph delivered to fjm_live"})
        for topic, schema in DERIVED.items():
            self.channels[topic] = foxglove.Channel(topic, schema=schema, metadata={"rate": "one per sample"})
        try:
            self.server = foxglove.start_server(
                name="fjm", host=host, port=c.port, capabilities=[Capability.Parameters, Capability.Services],
                server_listener=_Listener(self), supported_encodings=["json"], services=[self._reset_service()],
                message_backlog_size=c.backlog)
        except Exception as exc:
            raise ValueError(f"fjm_live: cannot serve on {host}:{c.port}: {exc}") from None
        self.port = self.server.port
        self._reading = None
        self.latency = LatencyPairs(c.delay_margin_ms)
        self._start_reading()
        where = "this machine only" if is_loopback(host) else "every host that reaches this address"
        self.get_logger().info(f"fjm_live: serving ws://{host}:{self.port} to {where}; Foxglove: Open connection, "
                               f"Foxglove WebSocket; layout config/fjm_live_layout.json")

    def _reset_service(self) -> Any:
        def schema(name: str, body: dict) -> Any:
            return foxglove.MessageSchema(encoding="json", schema=foxglove.Schema(
                name=name, encoding="jsonschema", data=json.dumps(body).encode()))

        return foxglove.Service(RESET, schema=foxglove.ServiceSchema(
            "std_srvs/srv/Trigger", request=schema("std_srvs/srv/Trigger_Request", _TRIGGER_REQUEST),
            response=schema("std_srvs/srv/Trigger_Response", _TRIGGER_RESPONSE)), handler=self.on_reset)

    def _reader(self, topic: str) -> Callable[..., None]:
        """The handler of ``topic``'s messages with their message info: samples and the shaped
        reference are read as the controllers read them (a refused one is counted, not sent),
        commands go as they come; in a real-time run the samples' and the applied commands'
        publication times (the source timestamps) give each command's latency, which no delay of
        this node changes."""
        log = self._log
        pairs = self.latency
        samples = topic == JOINT_STATES
        shaped = topic == REFERENCE_SHAPED
        applied = topic == VOLTAGE_CMD
        timed = self.timed

        def cb(data: bytes, info: dict) -> None:
            stamp = cdr_header_stamp_ns(data)
            if stamp is None:
                self.bad("message layout", topic)
                return
            if samples or shaped:
                try:
                    msg = decode_joint_state(data)
                    value = read_joint_state(msg) if samples else read_reference(msg)
                except BadMessage as exc:
                    self.bad(str(exc), topic)
                    return
            log(topic, data, stamp)
            if samples:
                ref = self.schedule(stamp * 1e-9) if self.schedule is not None else None
                log(ANGLES, angles(value[0], value[1], ref), stamp)
                if timed:
                    pairs.sample(stamp, info["source_timestamp"])
            elif shaped:
                log(SHAPED, {"shaped_reference_deg": math.degrees(value)}, stamp)
            elif applied and timed:
                m = pairs.answer(stamp, info["source_timestamp"])
                if m is not None:
                    log(LATENCY, m, stamp)
        return cb

    def _start_reading(self) -> None:
        """Read every graph topic on a node of its own that no executor spins: a thread takes what
        each reader holds every :data:`POLL_S` s, each message with the middleware's message
        info (an EventsExecutor's callbacks get none), in a few takes per wake-up."""
        self._reading = Node("fjm_live_reader", namespace=self.get_namespace(), context=self.context,
                             start_parameter_services=False, enable_rosout=False)
        readers = []
        for topic, msgtype in FORWARDED.items():
            if msgtype == SCHEDULE_TYPE:
                sub = self._reading.create_subscription(Float64MultiArray, topic, _unused, SCHEDULE_READER_QOS,
                                                        raw=True)
                readers.append((sub, topic, self.on_schedule))
            else:
                sub = self._reading.create_subscription(JointState, topic, _unused, LIVE_QOS, raw=True)
                readers.append((sub, topic, self._reader(topic)))
        self._reading_stop = threading.Event()

        def poll() -> None:
            while not self._reading_stop.wait(POLL_S):
                for sub, topic, handle in readers:
                    while not self._reading_stop.is_set():
                        try:
                            with sub.handle:
                                got = sub.handle.take_message(sub.msg_type, True)
                        except InvalidHandle:
                            return
                        if got is None:
                            break
                        try:
                            handle(*got)
                        except Exception as exc:
                            self.bad(f"unreadable ({type(exc).__name__})", f"{topic}: {exc}")

        self._reading_thread = threading.Thread(target=poll, name="fjm_live_reader", daemon=True)
        self._reading_thread.start()

    def _stop_reading(self) -> None:
        """Stop the reading thread (the internal node goes with :meth:`destroy_node`)."""
        if self._reading is not None:
            self._reading_stop.set()
            self._reading_thread.join(timeout=2.0)

    def _log(self, topic: str, message: Any, log_time: int) -> None:
        """Send ``message`` on ``topic``'s channel at ``log_time`` (ns) and count it."""
        self.channels[topic].log(message, log_time=log_time)
        seen = self.sent.get(topic)
        if seen is None:
            self.sent[topic] = [1, log_time, log_time]
        else:
            seen[0] += 1
            seen[2] = log_time

    def on_schedule(self, data: bytes, info: dict) -> None:
        try:
            self.schedule = read_schedule(deserialize_message(data, Float64MultiArray))
        except (BadMessage, ValueError) as exc:
            self.bad(str(exc), REFERENCE)
            return
        self._log(REFERENCE, data, self.get_clock().now().nanoseconds)

    def get_parameters(self, names: list[str]) -> list:
        """The served parameters named (all when ``names`` is empty) with their current values;
        a node not on the graph, or that does not answer, is left out (not waited for)."""
        wanted: dict[str, list[str]] = {}
        for full in names:
            try:
                node, name = split_parameter_name(full)
            except ValueError:
                continue
            wanted.setdefault(node, []).append(name)
        out = []
        for target, remote in self.remotes.items():
            if names and target not in wanted:
                continue
            try:
                kinds = remote.writable()
                asked = [n for n in (wanted[target] if names else kinds) if n in kinds]
                values = remote.values(asked)
            except TimeoutError:
                continue
            out += [foxglove.Parameter(parameter_name(target, n), value=v,
                                       type=foxglove.ParameterType.Float64 if kinds[n] == "double" else None)
                    for n, v in values.items()]
        return out

    def set_parameters(self, changes: list[tuple[str, Any]]) -> list:
        """Set each ``(view name, value)`` through its node; a refused one is reported to the
        clients with the node's reason. Returns every named parameter's value afterwards."""
        with self._lock:
            for full, value in changes:
                try:
                    target, name = split_parameter_name(full)
                    remote = self.remotes.get(target)
                    if remote is None:
                        raise ValueError(f"{full}: {target} is not served here (nodes: {', '.join(self.remotes)})")
                    kinds = remote.writable()
                    if name not in kinds:
                        raise ValueError(f"{full}: no writable parameter {name} of {target} "
                                         f"(it has {', '.join(sorted(kinds))})")
                    reason = remote.set_one(name, coerce(full, value, kinds[name]), kinds[name])
                    if reason is not None:
                        raise ValueError(f"{full} = {value!r} refused by {target}: {reason}")
                    self.server.remove_status([f"refused {full}"])
                except (ValueError, TimeoutError) as exc:
                    self.get_logger().warning(f"fjm_live: {exc}")
                    self.server.publish_status(str(exc), StatusLevel.Warning, id=f"refused {full}")
            return self.get_parameters([full for full, _ in changes])

    def on_reset(self, request: Any) -> bytes:
        """The app's call of ``/fjm/reset``: the plant's or driver's answer, as JSON."""
        try:
            answer = _call(self.reset_client, Trigger.Request(), appear=RESET_APPEAR_S)
        except TimeoutError as exc:
            raise RuntimeError(f"{exc} (plant_sim or a driver offers it)") from None
        return json.dumps({"success": bool(answer.success), "message": str(answer.message)}).encode()

    def statistics(self) -> dict[str, Any]:
        """The port served and, per channel, the messages sent and their first and last log times (ns)."""
        return {"port": self.port, "channels": {t: {"messages": n, "first_ns": a, "last_ns": b}
                                                for t, (n, a, b) in sorted(self.sent.items())},
                "bad_input": dict(self.bad.counts)}

    def destroy_node(self) -> None:
        self._stop_reading()
        self.server.stop()
        if self._reading is not None and not self._reading_thread.is_alive():
            self._reading.destroy_node()
        self._reading = None
        super().destroy_node()

    def on_exit(self) -> None:
        self._stop_reading()
        self.server.stop()
        stats = self.statistics()
        if self.stats_file:
            try:
                with open(self.stats_file, "w") as f:
                    json.dump(stats, f)
            except OSError as exc:
                self.get_logger().warning(f"fjm_live: could not write {self.stats_file}: {exc}")
        self.get_logger().info("fjm_live: stopped; messages sent " +
                               ", ".join(f"{t} {c['messages']}" for t, c in stats["channels"].items()))


def nice_threads(increment: int) -> None:
    """Every thread of this process ``increment`` nicer (Linux nices a thread at a time; threads
    started later inherit their creator's)."""
    for tid in map(int, os.listdir("/proc/self/task")):
        try:
            os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + increment))
        except OSError:
            pass


def own_process() -> LiveNode:
    """A live view with its process to itself (``fjm_live``'s entry point), every thread niced by
    ``niceness``."""
    node = LiveNode()
    if node.config.niceness > 0:
        nice_threads(node.config.niceness)
    return node


def main(argv: list[str] | None = None) -> int:
    return run_node(own_process, argv)


if __name__ == "__main__":
    raise SystemExit(main())
