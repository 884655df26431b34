"""``plant_sim``: the simulated rotary flexible joint as a ROS node (the seat of a hardware driver).

Publishes one ``sensor_msgs/JointState`` per sample on ``/fjm/joint_states``
(names ``hub``, ``deflection``; position rad, velocity rad/s; ``effort[0]`` =
the voltage held on the motor during the sample period that ended at this
sample's stamp) and consumes ``/fjm/voltage_cmd``.

* Real-time mode (default): a wall-clock timer at ``rate_hz``. At each tick the
  state is advanced with the voltage held since the last tick, the sample is
  published, and the newest command becomes the voltage for the next period
  if it arrived within ``command_timeout``, else 0 V (watchdog). A command thus
  acts one sample after the one it answers: the offline loop with ``delay=1``.
* Hub-angle limit (both modes): a sample with ``|theta| > hub_limit_deg`` latches
  0 V until ``/fjm/reset`` (``std_srvs/Trigger``) is called; after a reset with
  the hub still beyond the limit only voltages toward 0 apply
  (:class:`fjm_plant_sim.model.HubLimit`).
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
import threading
import time
from collections import deque

import numpy as np

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from fjm_control.core.messages import BadMessage, check_answer_stamp, read_command, read_stamp
from fjm_control.core.topics import JOINT_NAMES, JOINT_STATES, VOLTAGE_CMD
from fjm_control.ros.messages import BadInputCounter, set_stamp_ns
from fjm_control.ros.parameters import declare_config
from fjm_control.ros.qos import LOOP_QOS, PUBLISH_QOS
from fjm_control.ros.spin import run_node
from fjm_control.core.params import check, spec, specs

from fjm_plant_sim.clock import SampleClock
from fjm_plant_sim.device import WatchdogTrips
from fjm_plant_sim.model import PROFILES, HubLimit, Plant, Sensor, profile

RESET = "/fjm/reset"


STATS_WINDOW = 600_000
"""Latency and jitter are reported over the last this many samples (10 min at 1 kHz), so a
long run on hardware keeps bounded memory."""


@dataclasses.dataclass(frozen=True)
class PlantSimConfig:
    """Parameters of ``plant_sim``; all structural, so read-only."""

    profile: str = spec("paper", choices=tuple(PROFILES), read_only=True, doc="plant profile")
    rate_hz: float = spec(1000.0, 1.0, 20000.0, unit="Hz", read_only=True, doc="sample rate")
    voltage_limit: float = spec(0.0, 0.0, 1e6, unit="V", read_only=True,
                                doc="clamp on the applied voltage; default and 0: the profile's "
                                    "(10 V srv02, none paper)")
    command_timeout: float = spec(0.003, 1e-4, 10.0, unit="s", read_only=True,
                                  doc="real-time watchdog: older commands apply 0 V")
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
    sample_clock: str = spec("thread", choices=("thread", "timer"), read_only=True,
                             doc="real-time sample clock: its own thread on absolute deadlines, "
                                 "or an rclpy timer on the executor")
    wait_for_subscribers: int = spec(0, 0, 1000, read_only=True,
                                     doc="hold sample 0 until this many readers (and a command "
                                         "source) are matched")
    hub_limit_deg: float = spec(90.0, 0.0, 1e6, unit="deg", read_only=True,
                                doc="|hub angle| beyond this latches 0 V until /fjm/reset; 0 = off")

    def __post_init__(self) -> None:
        check(self)


class PlantSimNode(Node):
    """Integrates the plant and publishes its samples; see the module docstring."""

    def __init__(self) -> None:
        super().__init__("plant_sim")
        c = declare_config(self, PlantSimConfig(), skip=("voltage_limit",))
        prof = profile(c.profile)
        c = declare_config(self, dataclasses.replace(c, voltage_limit=prof.voltage_limit or 0.0),
                           skip=tuple(n for n in specs(c) if n != "voltage_limit"))
        self.config = c
        self.dt = 1.0 / c.rate_hz
        self.dt_ns = int(round(1e9 / c.rate_hz))
        self.plant = Plant(prof, self.dt, voltage_limit=c.voltage_limit if c.voltage_limit > 0 else None)
        self.sensor = Sensor(prof.sensor)
        self.hub = HubLimit(math.radians(c.hub_limit_deg) if c.hub_limit_deg > 0 else None)
        self._theta = 0.0
        self.x: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self.k = 0
        self.v_hold = 0.0
        self.finished = False
        self.n_samples = int(round(c.duration * c.rate_hz)) if c.duration > 0 else None
        self.bad = BadInputCounter(self)
        self.stats = {"samples": 0, "watchdog_zero": 0, "stale_in_control": 0, "late": 0,
                      "lockstep_timeouts": 0, "hub_trips": 0}
        self._stale_pending = 0
        self._had_command = False
        self.trips = WatchdogTrips()
        self._newest_ns: int | None = None
        self._lock = threading.Lock()
        self.clock: SampleClock | None = None
        self.stats_file = str(self.declare_parameter("stats_file", "").value)
        self._published: dict[int, float] = {}
        self.latency_s: deque[float] = deque(maxlen=STATS_WINDOW)
        self.tick_s: deque[float] = deque(maxlen=STATS_WINDOW + 1)
        self._cmd: tuple[int, float, float] | None = None
        self._msg = JointState()
        self._msg.name = list(JOINT_NAMES)
        self.pub = self.create_publisher(JointState, JOINT_STATES, PUBLISH_QOS)
        self.cmd_sub = self.create_subscription(JointState, VOLTAGE_CMD, self.on_command, LOOP_QOS)
        self.create_service(Trigger, RESET, self.on_reset)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if c.lockstep:
            self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10)
            self.t0_ns = 0
            self._sent_at = -math.inf
            self._wait_from = time.monotonic()
            self.create_timer(0.005, self.lockstep_watch, clock=steady)
            self._started = False
        else:
            self.t0_ns = None
            if c.sample_clock == "thread":
                self._starter = self.create_timer(0.01, self.start_clock, clock=steady)
            else:
                self.create_timer(self.dt, self.tick, clock=steady)
        self.get_logger().info(
            f"plant_sim: profile {c.profile}, {c.rate_hz:g} Hz, "
            f"{'lock-step' if c.lockstep else 'real-time'}, limit {self.plant.voltage_limit} V, "
            f"hub limit {c.hub_limit_deg:g} deg"
        )

    def readers_ready(self) -> bool:
        """``wait_for_subscribers`` readers matched and, when waiting at all, a command source."""
        n = self.config.wait_for_subscribers
        return n == 0 or (self.pub.get_subscription_count() >= n and self.cmd_sub.get_publisher_count() >= 1)

    def stamp_ns(self, k: int) -> int:
        return self.t0_ns + k * self.dt_ns

    def publish_sample(self) -> None:
        th, al, thd, ald = self.x if self.sensor.exact else self.sensor(self.x)
        self._theta = th
        msg = self._msg
        ns = self.stamp_ns(self.k)
        set_stamp_ns(msg.header.stamp, ns)
        msg.position = [th, al]
        msg.velocity = [thd, ald]
        msg.effort = [self.v_hold, 0.0]
        if self.config.lockstep:
            clk = ClockMsg()
            set_stamp_ns(clk.clock, ns)
            self.clock_pub.publish(clk)
            self._sent_at = time.monotonic()
        with self._lock:
            self._published[ns] = time.monotonic()
            if len(self._published) > 256:
                del self._published[next(iter(self._published))]
            self._newest_ns = ns
        self.trips.published(time.monotonic())
        self.pub.publish(msg)
        self.stats["samples"] += 1

    def on_command(self, msg: JointState) -> None:
        try:
            v = read_command(msg)
            ns = read_stamp(msg.header.stamp)
            if not self.config.lockstep:
                check_answer_stamp(ns, self._cmd[0] if self._cmd is not None else self.t0_ns, self._newest_ns)
        except BadMessage as exc:
            self.bad(str(exc))
            return
        if self.config.lockstep:
            if self._started and ns == self.stamp_ns(self.k) and not self.finished:
                self.advance(v)
            return
        now = time.monotonic()
        with self._lock:
            sent = self._published.pop(ns, None)
        if sent is not None:
            self.latency_s.append(now - sent)
        self._cmd = (ns, v, now)

    def advance(self, volts: float) -> None:
        """Hold ``volts`` (clamped) over one period, then publish the next sample."""
        self.x = self.plant.step(self.x, self.gate(volts))
        self.v_hold = self.plant.last_applied
        self.k += 1
        self.publish_sample()
        self._wait_from = time.monotonic()
        if self.n_samples is not None and self.k >= self.n_samples:
            self.finished = True

    def lockstep_watch(self) -> None:
        if self.finished:
            return
        now = time.monotonic()
        if not self._started:
            if not self.readers_ready():
                self._wait_from = now
                return
            self._started = True
            self.publish_sample()
            return
        limit = self.config.startup_timeout if self.k == 0 else self.config.lockstep_timeout
        if now - self._wait_from > limit:
            self.stats["lockstep_timeouts"] += 1
            self.get_logger().warning(f"no command for sample {self.k} within {limit:g} s: applying 0 V")
            self.advance(0.0)
        elif now - self._sent_at > self.config.resend_period:
            self.publish_sample()

    def tick(self) -> None:
        if self.finished:
            return
        if self.t0_ns is None:
            if not self.readers_ready():
                return
            self.t0_ns = self.get_clock().now().nanoseconds
        self.tick_s.append(time.monotonic())
        if self.k > 0:
            self.x = self.plant.step(self.x, self.v_hold)
            self.v_hold = self.plant.last_applied
        self.publish_sample()
        cmd = self._cmd
        now = time.monotonic()
        received = cmd[2] if cmd is not None else -math.inf
        age = now - received
        fresh = age <= self.config.command_timeout
        if self.trips.update(fresh, now, received, self.stamp_ns(self.k + 1)):
            self.get_logger().warning(self.trips.message(), throttle_duration_sec=1.0)
        if fresh:
            if cmd[0] != self.stamp_ns(self.k - 1):
                self.stats["late"] += 1
            self.v_hold = self.plant.saturate(cmd[1])
            self._had_command = True
            self.stats["stale_in_control"] += self._stale_pending
            self._stale_pending = 0
        else:
            self.stats["watchdog_zero"] += 1
            self._stale_pending += self._had_command
            self.v_hold = 0.0
        self.v_hold = self.gate(self.v_hold)
        self.k += 1
        if self.n_samples is not None and self.k >= self.n_samples:
            self.finished = True

    def start_clock(self) -> None:
        """Start the sample-clock thread from the executor, so that it inherits the scheduling
        policy and priority the process was given after construction (``FJM_REALTIME``)."""
        self._starter.cancel()
        if self.clock is None and not self.finished:
            self.clock = SampleClock(self.clocked_tick, self.dt).start()

    def clocked_tick(self) -> None:
        """:meth:`tick` on the sample-clock thread; an error there ends the node, logged."""
        try:
            self.tick()
        except Exception as exc:
            self.get_logger().error(f"sample clock stopped: {type(exc).__name__}: {exc}")
            self.finished = True
            raise

    def gate(self, volts: float) -> float:
        """``volts`` through the hub-angle latch, for the newest published hub angle."""
        was = self.hub.tripped
        v = self.hub.gate(self._theta, volts)
        if self.hub.tripped and not was:
            self.stats["hub_trips"] += 1
            self.get_logger().error(
                f"hub at {math.degrees(self._theta):.1f} deg beyond the {self.config.hub_limit_deg:g} deg "
                f"limit: 0 V until {RESET} is called")
        return v

    def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self.hub.reset(self._theta)
        self.get_logger().warning(response.message)
        return response

    def summary(self) -> dict:
        """Counters and loop timing over the last :data:`STATS_WINDOW` samples: latency (sample
        published -> its command received) and period jitter (|tick interval - period|), in µs."""
        out: dict = {**self.stats, "bad_input": dict(self.bad.counts), "watchdog": self.trips.summary()}
        if len(self.tick_s) > 2:
            ticks = np.asarray(self.tick_s)
            out["rate_hz"] = (len(ticks) - 1) / (ticks[-1] - ticks[0])
            out["jitter_us"] = _percentiles(np.abs(np.diff(ticks) - self.dt) * 1e6)
        if self.latency_s:
            out["latency_us"] = _percentiles(np.asarray(self.latency_s) * 1e6)
        return out

    def on_exit(self) -> None:
        self.finished = True
        if self.clock is not None:
            self.clock.stop()
        summary = self.summary()
        self.get_logger().info(f"plant_sim stopping: {summary}")
        if self.stats_file:
            with open(self.stats_file, "w") as f:
                json.dump({**summary, "watchdog_trips": list(self.trips.log)}, f)


def _percentiles(v: np.ndarray) -> dict[str, float]:
    return {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)), "max": float(v.max())}


def main(argv: list[str] | None = None) -> int:
    return run_node(PlantSimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
