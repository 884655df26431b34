"""``plant_sim``: the simulated rotary flexible joint as a ROS node (the seat of a hardware driver).

Publishes one ``sensor_msgs/JointState`` per sample on ``/fjm/joint_states``
(names ``hub``, ``deflection``; position rad, velocity rad/s; ``effort[0]`` =
the voltage held on the motor during the sample period that ended at this
sample's stamp) and consumes ``/fjm/voltage_cmd``.

The loop and its safety are :class:`fjm_plant_sim.safety.DriverCore` over a
:class:`fjm_plant_sim.device.SimulatedDevice`, the code a hardware driver runs.

* Real-time mode (default): a wall-clock timer at ``rate_hz``. At each tick the
  state is advanced with the voltage held since the last tick, the sample is
  published, and the newest command becomes the voltage for the next period
  if it arrived within ``command_timeout``, else 0 V (watchdog). A command thus
  acts one sample after the one it answers: the offline loop with ``delay=1``.
  Time does not wait for the computer: a tick that comes a whole period or more
  late advances the model over every period since the last sample, with the
  voltage held, and stamps the sample on the grid point it is at, as a rig's
  driver would; the periods without a sample are counted (``skipped_periods``).
  So the stamps stay within one period of the wall clock however loaded the
  machine (with one sample per tick they fell behind it: at 327 ticks a second,
  by 0.67 s every second).
* Hub-angle limit (both modes): a sample with ``|theta| > hub_limit_deg`` latches
  0 V until ``/fjm/reset`` (``std_srvs/Trigger``) is called; after a reset with
  the hub still beyond the limit only voltages toward 0 apply
  (:class:`fjm_plant_sim.safety.HubLimit`).
* Lock-step mode: the node publishes ``/clock``; after each sample it waits
  for the command stamped with that sample, then advances one period with it
  (the offline loop with ``delay=0``). Without a command within
  ``lockstep_timeout`` it logs and applies 0 V; the sample is re-sent every
  ``resend_period`` meanwhile, so a node that joins late still gets it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from fjm_control.core.cdr import pack_sample
from fjm_control.core.messages import BadMessage
from fjm_control.core.topics import JOINT_STATES, VOLTAGE_CMD
from fjm_control.ros.instrument import marks_for
from fjm_control.ros.messages import BadInputCounter, set_stamp_ns
from fjm_control.ros.parameters import declare_config
from fjm_control.ros.qos import PUBLISH_QOS, loop_reader
from fjm_control.ros.spin import run_node
from fjm_control.ros.protocol import FjmNode
from fjm_control.core.defaults import PROFILE
from fjm_control.core.params import check, declared_names, spec, specs

from fjm_plant_sim.clock import SampleClock
from fjm_plant_sim.device import SimulatedDevice, SimulatedDeviceConfig, State
from fjm_plant_sim.model import PROFILES, profile as plant_profile
from fjm_plant_sim.rig import CommandIntake, RigConfig, SampleGrid, readers_ready
from fjm_plant_sim.safety import RESET, DriverCore, Guard, hub_trip_message
from fjm_plant_sim.stats import LoopStats, write_series


@dataclasses.dataclass(frozen=True)
class PlantSimConfig(RigConfig):
    """Parameters of ``plant_sim``: the loop's (:class:`fjm_plant_sim.rig.RigConfig`) and the
    simulator's; all structural, so read-only."""

    profile: str = spec(PROFILE, choices=tuple(PROFILES), read_only=True, doc="plant profile")
    lockstep: bool = spec(False, read_only=True, choices=(False, True),
                          doc="advance only on the command of each sample")
    lockstep_timeout: float = spec(1.0, 1e-3, 600.0, unit="s", read_only=True,
                                   doc="lock-step: wall time to wait for a command before applying 0 V")
    startup_timeout: float = spec(60.0, 1e-3, 3600.0, unit="s", read_only=True,
                                  doc="lock-step: wall time to wait for the first command")
    resend_period: float = spec(0.05, 1e-3, 10.0, unit="s", read_only=True,
                                doc="lock-step: re-send the waiting sample this often")
    duration: float = spec(0.0, 0.0, 1e7, unit="s", read_only=True,
                           doc="stop after this much simulated time; 0 = run until stopped")
    exit_ack_timeout: float = spec(2.0, 0.0, 3600.0, unit="s", read_only=True,
                                   doc="at exit, wait up to this long for the reliable readers (a "
                                       "recorder) to acknowledge every sample")
    sample_clock: str = spec("thread", choices=("thread", "timer"), read_only=True,
                             doc="real-time sample clock: its own thread on absolute deadlines, "
                                 "or an rclpy timer on the executor")

    def __post_init__(self) -> None:
        check(self)


def parameter_names(overrides: dict[str, object] | None = None) -> frozenset[str]:
    """Every parameter the node declares."""
    return declared_names(PlantSimConfig) | {"stats_file"}


class PlantSimNode(Node, FjmNode):
    """The simulated plant behind the driver's loop; see the module docstring."""

    def __init__(self) -> None:
        super().__init__("plant_sim")
        c = declare_config(self, PlantSimConfig(), skip=("voltage_limit",))
        c = declare_config(self, dataclasses.replace(c, voltage_limit=plant_profile(c.profile).voltage_limit or 0.0),
                           skip=tuple(n for n in specs(c) if n != "voltage_limit"))
        self.config = c
        self.dt = 1.0 / c.rate_hz
        self.dt_ns = int(round(1e9 / c.rate_hz))
        device = SimulatedDevice(SimulatedDeviceConfig(c.profile), self.dt,
                                 voltage_limit=c.voltage_limit if c.voltage_limit > 0 else None)
        device.open()
        self.core = DriverCore(device, Guard(device.output_limit, c.command_timeout,
                                             math.radians(c.hub_limit_deg) if c.hub_limit_deg > 0 else None))
        self.ack_wait_s = c.exit_ack_timeout
        self.stats = LoopStats(self.dt, c.latency_warning, 0.0 if c.lockstep else c.max_command_age)
        self.bad = BadInputCounter(self)
        self.stats_file = str(self.declare_parameter("stats_file", "").value)
        self.trace = marks_for("plant_sim")
        self._marks = tuple(self.trace.kind(k) for k in ("in", "pub", "sent"))
        self.pub = self.create_publisher(JointState, JOINT_STATES, PUBLISH_QOS)
        self.intake = CommandIntake(self.core, self.stats.sent, self.stats.answered, start_ns=lambda: self.loop.t0_ns)
        self.cmd_sub = loop_reader(self, JointState, VOLTAGE_CMD, self.on_command, raw=True)
        self.create_service(Trigger, RESET, self.on_reset)
        self.loop: RealTimeLoop | LockStepLoop = (LockStepLoop if c.lockstep else RealTimeLoop)(self)
        self.get_logger().info(
            f"plant_sim: profile {c.profile}, {c.rate_hz:g} Hz, "
            f"{'lock-step' if c.lockstep else 'real-time'}, limit {device.plant.voltage_limit} V, "
            f"hub limit {c.hub_limit_deg:g} deg"
        )

    @property
    def finished(self) -> bool:
        """The run is over: ``duration`` reached, the sample clock failed, or stopping."""
        return self.loop.finished

    def sources_quiet(self) -> bool:
        """No command newer than ``command_timeout``: the watchdog applies 0 V (the graph's stop
        when the launcher is gone, :func:`fjm_control.ros.spin.spin_nodes`)."""
        return self.core.commands_quiet(time.monotonic())

    def readers_ready(self) -> bool:
        """``wait_for_subscribers`` readers matched and, when waiting at all, a command source."""
        return readers_ready(self.config.wait_for_subscribers, self.pub.get_subscription_count(),
                             self.cmd_sub.get_publisher_count())

    def publish(self, ns: int, state: State, held: float) -> None:
        """Send the sample stamped ``ns`` (ns): ``state`` (rad, rad/s), ``held`` (V) in ``effort[0]``."""
        msg = pack_sample(ns, state, held)
        self.stats.published(ns, time.monotonic())
        self.core.published(time.monotonic(), ns)
        self.trace.mark(self._marks[1], ns)
        self.pub.publish(msg)
        self.trace.mark(self._marks[2], ns)
        self.stats.counts["samples"] += 1

    def log_decision(self) -> None:
        """The warning of a watchdog trip and the error of a hub latch, for the newest decision."""
        core = self.core
        if core.watchdog_tripped:
            self.get_logger().warning(core.trips.message(), throttle_duration_sec=1.0)
        if core.hub_latched:
            self.get_logger().error(hub_trip_message(core.theta, self.config.hub_limit_deg))

    def on_command(self, data: bytes) -> None:
        """A command, as its serialised bytes."""
        t_in = self.trace.now()
        ns = self.loop.on_command(data)
        if ns is not None:
            self.trace.mark_at(self._marks[0], ns, t_in)

    def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self.core.reset()
        self.get_logger().warning(response.message)
        return response

    def summary(self) -> dict:
        """Counters and loop timing (:meth:`fjm_plant_sim.stats.LoopStats.timing`, in µs)."""
        n, core = self.stats.counts, self.core
        return {"samples": n["samples"], "watchdog_zero": core.stats["watchdog_zero"],
                "stale_in_control": n["stale_in_control"], "late": n["late"],
                "lockstep_timeouts": n["lockstep_timeouts"], "skipped_periods": n["skipped_periods"],
                "hub_trips": core.guard.hub.trips,
                "bad_input": dict(self.bad.counts), "watchdog": core.trips.summary(),
                "latency_warnings": self.stats.sent.over, **self.stats.timing()}

    def on_exit(self) -> None:
        self.loop.stop()
        summary = self.summary()
        self.get_logger().info(f"plant_sim stopping: {summary}")
        if self.stats_file:
            with open(self.stats_file, "w") as f:
                json.dump({**summary, "watchdog_trips": list(self.core.trips.log),
                           "tick_gaps": self.stats.tick_gaps(), "command_gaps": list(self.stats.command_gaps)}, f)
            write_series(self.stats_file, self.stats)
        self.trace.save()


class _Loop:
    """Sample ``k`` of a run on ``node``, stamped ``t0_ns + k dt_ns``, until ``duration``."""

    def __init__(self, node: PlantSimNode, t0_ns: int | None) -> None:
        c = node.config
        self.node = node
        self.core = node.core
        self.t0_ns = t0_ns
        self.k = 0
        self.finished = False
        self.n_samples = int(round(c.duration * c.rate_hz)) if c.duration > 0 else None
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)

    def stamp_ns(self, k: int) -> int:
        return self.t0_ns + k * self.node.dt_ns

    def count(self) -> None:
        """One period more; finished after ``duration``."""
        self.k += 1
        if self.n_samples is not None and self.k >= self.n_samples:
            self.finished = True

    def stop(self) -> None:
        self.finished = True


class RealTimeLoop(_Loop):
    """At each tick: read (advancing one period), publish, then decide the next period's voltage
    from the newest command (the watchdog's 0 V if it is older than ``command_timeout``)."""

    def __init__(self, node: PlantSimNode) -> None:
        super().__init__(node, None)
        self.grid = SampleGrid(node.dt_ns)
        self.clock: SampleClock | None = None
        if node.config.sample_clock == "thread":
            self._starter = node.create_timer(0.01, self.start_clock, clock=self.steady)
        else:
            node.create_timer(node.dt, self.tick, clock=self.steady)

    def on_command(self, data: bytes) -> int | None:
        """A command's serialised bytes, through the intake; its stamp (ns, None: unreadable)."""
        node = self.node
        taken = node.intake.take(data, time.monotonic())
        if taken.late is not None:
            node.get_logger().warning(taken.late, throttle_duration_sec=1.0)
        if taken.refused is not None:
            node.bad(*taken.refused)
        return taken.stamp_ns

    def tick(self) -> None:
        if self.finished:
            return
        node, core, grid = self.node, self.core, self.grid
        now = time.monotonic()
        if not grid.started:
            if not node.readers_ready():
                return
            grid.start(node.get_clock().now().nanoseconds, now)
            self.t0_ns = grid.t0_ns
        on_time = self.stamp_ns(self.k - 1)
        k, skipped = grid.take(now, self.n_samples - 1 if self.n_samples is not None else None)
        if skipped:
            core.device.elapse(skipped)
            node.stats.counts["skipped_periods"] += skipped
        ns = self.stamp_ns(k)
        node.stats.ticked(now, ns)
        state, held = core.sample()
        node.publish(ns, state, held)
        core.actuate(time.monotonic(), self.stamp_ns(k + 1))
        applied = core.applied
        node.stats.decided(applied[2] if applied is not None else None, on_time)
        node.log_decision()
        self.k = k
        self.count()

    def start_clock(self) -> None:
        """Start the sample-clock thread from the executor, so that it inherits the scheduling
        policy and priority the process was given after construction (``FJM_REALTIME``)."""
        self._starter.cancel()
        if self.clock is None and not self.finished:
            self.clock = SampleClock(self.clocked_tick, self.node.dt).start()

    def clocked_tick(self) -> None:
        """:meth:`tick` on the sample-clock thread; an error there ends the node, logged."""
        try:
            self.tick()
        except Exception as exc:
            self.node.get_logger().error(f"sample clock stopped: {type(exc).__name__}: {exc}")
            self.finished = True
            raise

    def stop(self) -> None:
        super().stop()
        if self.clock is not None:
            self.clock.stop()


class LockStepLoop(_Loop):
    """Publish sample k (and ``/clock``), wait for the command stamped with it, hold it over one
    period; 0 V after ``lockstep_timeout``; re-send the waiting sample every ``resend_period``."""

    def __init__(self, node: PlantSimNode) -> None:
        super().__init__(node, 0)
        self.clock_pub = node.create_publisher(ClockMsg, "/clock", 10)
        self._sent_at = -math.inf
        self._wait_from = time.monotonic()
        self._started = False
        self._sample: tuple[State, float] | None = None
        node.create_timer(0.005, self.watch, clock=self.steady)

    def publish(self) -> None:
        """Send the waiting sample k, first on ``/clock``."""
        ns = self.stamp_ns(self.k)
        clk = ClockMsg()
        set_stamp_ns(clk.clock, ns)
        self.clock_pub.publish(clk)
        self._sent_at = time.monotonic()
        self.node.publish(ns, *self._sample)

    def read(self) -> None:
        """Read sample k (advancing one period after the first) and send it."""
        self._sample = self.core.sample()
        self.publish()

    def on_command(self, data: bytes) -> int | None:
        """A command's serialised bytes: the one answering the waiting sample advances the plant
        (in lock-step every command is on time); its stamp (ns, None: unreadable)."""
        try:
            volts, ns = self.node.intake.decode(data)
        except BadMessage as exc:
            self.node.bad(str(exc))
            return None
        if self._started and ns == self.stamp_ns(self.k) and not self.finished:
            self.advance(volts)
        return ns

    def advance(self, volts: float) -> None:
        """Hold ``volts`` (guarded) over one period, then publish the next sample."""
        self.core.hold(volts)
        self.node.log_decision()
        self.count()
        self.read()
        self._wait_from = time.monotonic()

    def watch(self) -> None:
        if self.finished:
            return
        now = time.monotonic()
        if not self._started:
            if not self.node.readers_ready():
                self._wait_from = now
                return
            self._started = True
            self.read()
            return
        c = self.node.config
        limit = c.startup_timeout if self.k == 0 else c.lockstep_timeout
        if now - self._wait_from > limit:
            self.node.stats.counts["lockstep_timeouts"] += 1
            self.node.get_logger().warning(f"no command for sample {self.k} within {limit:g} s: applying 0 V")
            self.advance(0.0)
        elif now - self._sent_at > c.resend_period:
            self.publish()


def main(argv: list[str] | None = None) -> int:
    return run_node(PlantSimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
