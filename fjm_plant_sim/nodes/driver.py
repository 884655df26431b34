"""``fjm_driver``: the template of a hardware driver, a managed (lifecycle) node around one device.

It meets the contract of docs/hardware.md with any :class:`fjm_plant_sim.device.Device`
(``device: sim`` is the plant model), its loop and safety being
:class:`fjm_plant_sim.safety.DriverCore`. Lifecycle:

* configure: check the parameters against the device (a real device must have a
  clamp and a hub limit), open the device (0 V);
* activate: start the loop at ``rate_hz``: read, publish ``/fjm/joint_states``,
  write the guarded newest command (clamp, ``command_timeout`` watchdog,
  hub-angle latch);
* deactivate: 0 V, loop stopped, device open; cleanup, shutdown, error: 0 V, device closed.

``autostart`` (default) configures and activates at start-up; without it a
lifecycle manager drives ``/fjm_driver/change_state``. A device failure, a
non-finite reading or any exception in the loop sets 0 V and leaves the node unconfigured. SIGINT, SIGTERM
and an exception in the loop all end at 0 V; a killed process cannot, which is
what the DAQ's own watchdog is for (docs/hardware.md).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from fjm_control.core.cdr import JointStateData
from fjm_control.core.messages import read_command
from fjm_control.core.topics import JOINT_STATES, VOLTAGE_CMD
from fjm_control.ros.messages import BadInputCounter, fill_sample, sample_message
from fjm_control.ros.parameters import declare_config
from fjm_control.ros.qos import PUBLISH_QOS, loop_reader
from fjm_control.ros.spin import run_node
from fjm_control.ros.protocol import FjmNode
from fjm_control.core.params import check, declared_names, spec

from fjm_plant_sim.device import Device, DeviceError, State, device_classes, device_names
from fjm_plant_sim.rig import CommandIntake, RigConfig, SampleGrid, readers_ready
from fjm_plant_sim.safety import RESET, DriverCore, Guard, hub_trip_message
from fjm_plant_sim.stats import SentSamples

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


@dataclasses.dataclass(frozen=True)
class DriverConfig(RigConfig):
    """Parameters of ``fjm_driver``: the loop's (:class:`fjm_plant_sim.rig.RigConfig`), with the
    clamp of the SRV02's DAQ (10 V) as its default, and the driver's; structural, so read-only.
    The device's own are ``device.*``."""

    voltage_limit: float = spec(10.0, 0.0, 1e6, unit="V", read_only=True,
                                doc="clamp on the applied voltage; 0 = none (simulated devices only)")
    device: str = spec("sim", choices=device_names(), read_only=True,
                       doc="device class: DEVICES or the fjm.devices entry points")
    autostart: bool = spec(True, choices=(False, True), read_only=True,
                           doc="configure and activate at start-up")

    def __post_init__(self) -> None:
        check(self)


def parameter_names(overrides: dict[str, object] | None = None) -> frozenset[str]:
    """Every parameter the node declares: its own and the ``device.*`` of the device that
    ``overrides`` name (``device``; default ``sim``); ``device.*`` for a device not installed
    here (its parameters are its own host's to judge)."""
    name = str((overrides if overrides is not None else {}).get("device", DriverConfig.device))
    cls = device_classes().get(name)
    device = declared_names(cls.Config, prefix="device.") if cls is not None else frozenset({"device.*"})
    return declared_names(DriverConfig) | device


class DriverNode(LifecycleNode, FjmNode):
    """The driver template; ``device_cls``/``guard_cls`` replace the configured device and guard."""

    def __init__(self, device_cls: type[Device] | None = None, guard_cls: type[Guard] = Guard) -> None:
        super().__init__("fjm_driver")
        self.config = c = declare_config(self, DriverConfig())
        self.device_cls = device_cls if device_cls is not None else device_classes()[c.device]
        self.device_config = declare_config(self, self.device_cls.Config(), prefix="device.")
        self.guard_cls = guard_cls
        self.period = 1.0 / c.rate_hz
        self.core: DriverCore | None = None
        self.bad = BadInputCounter(self)
        self.sent = SentSamples(c.latency_warning, max_age=c.max_command_age)
        self._msg = sample_message()
        self.grid = SampleGrid(int(round(1e9 / c.rate_hz)))
        self.intake: CommandIntake | None = None
        self._last_ns: int | None = None
        """The newest stamp published: after a reactivation the grid starts past it."""
        self.pub = self.create_lifecycle_publisher(JointState, JOINT_STATES, PUBLISH_QOS)
        self.cmd_sub = loop_reader(self, JointState, VOLTAGE_CMD, self.on_command, raw=True)
        self.create_service(Trigger, RESET, self.on_reset)
        self.timer = self.create_timer(self.period, self.tick)
        self.timer.cancel()

    def make_guard(self, device: Device) -> Guard:
        """The guard for ``device``; ValueError naming the parameter if the set-up is unsafe."""
        c = self.config
        if not device.simulated:
            if c.voltage_limit <= 0.0:
                raise ValueError("voltage_limit = 0 (no clamp) is refused for a hardware device")
            if c.hub_limit_deg <= 0.0:
                raise ValueError("hub_limit_deg = 0 (no hub limit) is refused for a hardware device")
        lim = device.output_limit
        if lim is not None and c.voltage_limit > lim:
            self.get_logger().warning(f"voltage_limit {c.voltage_limit:g} V exceeds the device's "
                                      f"{lim:g} V: the device saturates first")
        return self.guard_cls(c.voltage_limit if c.voltage_limit > 0 else None, c.command_timeout,
                              math.radians(c.hub_limit_deg) if c.hub_limit_deg > 0 else None)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        device = self.device_cls(self.device_config, self.period)
        try:
            guard = self.make_guard(device)
            device.open()
        except (ValueError, DeviceError) as exc:
            self.get_logger().error(f"configure failed: {exc}")
            try:
                device.close()
            except Exception:
                pass
            return FAILURE
        self.core = DriverCore(device, guard)
        self.intake = CommandIntake(self.core, self.sent, parse=self.parse_command)
        c = self.config
        self.get_logger().info(
            f"configured: device {type(device).__name__}, {c.rate_hz:g} Hz, clamp {c.voltage_limit:g} V, "
            f"watchdog {c.command_timeout * 1e3:g} ms, hub limit {c.hub_limit_deg:g} deg")
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.core.idle()
        self.grid = SampleGrid(self.grid.dt_ns)
        self.timer.reset()
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.timer.cancel()
        if self.core is not None:
            self.core.idle()
            try:
                self.core.device.write(0.0)
            except Exception as exc:
                self.get_logger().error(f"writing 0 V on deactivate failed: {exc}")
        return super().on_deactivate(state)

    def release(self) -> None:
        """0 V and close the device, whatever state the node is in (even half-built)."""
        timer = getattr(self, "timer", None)
        if timer is not None:
            timer.cancel()
        core = getattr(self, "core", None)
        if core is not None:
            core.stop()
            self.core = None
        self.intake = None

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return SUCCESS

    def parse_command(self, msg: JointStateData) -> float:
        """The voltage of a command (decoded, with the fields of a JointState); BadMessage if unusable."""
        return read_command(msg)

    def on_command(self, data: bytes) -> None:
        """A command, as its serialised bytes, through the intake plant_sim's commands pass."""
        intake = self.intake
        if intake is None:
            return
        taken = intake.take(data, time.monotonic())
        if taken.late is not None:
            self.get_logger().warning(taken.late, throttle_duration_sec=1.0)
        if taken.refused is not None:
            self.bad(*taken.refused)

    def sources_quiet(self) -> bool:
        """No command newer than ``command_timeout`` (or no device): the watchdog applies 0 V
        (the graph's stop when the launcher is gone, :func:`fjm_control.ros.spin.spin_nodes`)."""
        return self.core is None or self.core.commands_quiet(time.monotonic())

    def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.core is None:
            response.success, response.message = False, "not configured"
        else:
            response.success, response.message = self.core.reset()
        self.get_logger().warning(response.message)
        return response

    def make_message(self, ns: int, state: State, held: float) -> JointState:
        """The sample message: names [hub, deflection], effort = [held V, 0]."""
        return fill_sample(self._msg, ns, state, held)

    def tick(self) -> None:
        core = self.core
        if core is None:
            return
        try:
            if not self.grid.started:
                if not readers_ready(self.config.wait_for_subscribers, self.pub.get_subscription_count(),
                                     self.cmd_sub.get_publisher_count()):
                    return
                start = self.get_clock().now().nanoseconds
                if self._last_ns is not None:
                    start = max(start, self._last_ns + self.grid.dt_ns)
                self.grid.start(start, time.monotonic())
            k, skipped = self.grid.take(time.monotonic())
            if skipped:
                core.device.elapse(skipped)
            ns = self.grid.stamp(k)
            self._last_ns = ns
            state, held = core.sample()
            msg = self.make_message(ns, state, held)
            now = time.monotonic()
            core.published(now, ns)
            self.sent.published(ns, now)
            self.pub.publish(msg)
            core.actuate(time.monotonic(), self.grid.stamp(k + 1))
            if core.watchdog_tripped:
                self.get_logger().warning(core.trips.message(), throttle_duration_sec=1.0)
        except Exception as exc:
            self.fault(exc)
            return
        if core.hub_latched:
            self.get_logger().error(hub_trip_message(core.theta, self.config.hub_limit_deg))

    def fault(self, exc: Exception) -> None:
        """A failure in the loop (device or bug): 0 V, close, end unconfigured."""
        self.get_logger().error(f"loop failure: {type(exc).__name__}: {exc}; 0 V, device closed, "
                                "unconfigured")
        self.release()
        self.trigger_deactivate()
        self.trigger_cleanup()

    def lifecycle_state(self) -> str:
        return self._state_machine.current_state[1]

    def on_exit(self) -> None:
        stats = ({**self.core.stats, "watchdog": self.core.trips.summary(), "latency_warnings": self.sent.over}
                 if self.core is not None else {})
        if self.lifecycle_state() != "finalized":
            self.trigger_shutdown()
        self.get_logger().info(f"fjm_driver stopping at 0 V: {stats}, bad input {self.bad.counts}")

    def destroy_node(self) -> Any:
        self.release()
        return super().destroy_node()


def main(argv: list[str] | None = None, *, device_cls: type[Device] | None = None,
         guard_cls: type[Guard] = Guard, node_cls: type[DriverNode] = DriverNode) -> int:
    """Run the driver (or ``node_cls``) until SIGINT/SIGTERM; exit 2 if start-up fails."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

    def factory() -> DriverNode:
        node = node_cls(device_cls=device_cls, guard_cls=guard_cls)
        if node.config.autostart:
            if node.trigger_configure() != SUCCESS or node.trigger_activate() != SUCCESS:
                node.destroy_node()
                raise ValueError("configure or activate failed (see the log above)")
        else:
            node.get_logger().info("unconfigured (autostart false): waiting for the lifecycle's "
                                   "configure and activate")
        return node

    return run_node(factory, argv)


if __name__ == "__main__":
    raise SystemExit(main())
