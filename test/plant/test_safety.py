"""The safety between a command and the motor, without ROS: hub-angle latch, guard, watchdog
trips and the driver core's per-sample loop."""

import math

import pytest

from fjm_plant_sim.device import SimulatedDevice, SimulatedDeviceConfig
from fjm_plant_sim.model import Plant
from fjm_plant_sim.safety import DriverCore, Guard, HubLimit, hub_trip_message

LIM = math.radians(90.0)


def test_hub_limit_latches_until_reset_then_only_lets_the_hub_come_back():
    h = HubLimit(LIM)
    assert h.gate(1.0, 3.0) == 3.0 and not h.tripped
    assert h.gate(LIM + 1e-6, 3.0) == 0.0 and h.tripped
    assert h.gate(1.0, 3.0) == 0.0 and h.gate(1.0, -3.0) == 0.0
    assert h.gate(LIM + 0.1, -3.0) == 0.0
    ok, msg = h.reset(LIM + 0.1)
    assert ok and "beyond" in msg and h.recovering and not h.tripped
    assert h.gate(LIM + 0.1, 3.0) == 0.0
    assert h.gate(LIM + 0.1, -3.0) == -3.0
    assert h.gate(LIM - 0.01, 3.0) == 3.0 and not h.recovering
    assert h.gate(LIM + 0.01, 3.0) == 0.0 and h.tripped and h.trips == 2
    assert h.reset(LIM - 0.5) == (True, "reset: latch cleared")
    assert h.gate(-LIM - 0.01, -1.0) == 0.0 and h.tripped


def test_hub_limit_trips_on_a_non_finite_angle_and_can_be_off():
    h = HubLimit(LIM)
    assert h.gate(math.nan, 1.0) == 0.0 and h.tripped
    off = HubLimit(None)
    assert off.gate(100.0, 2.0) == 2.0 and off.reset(100.0) == (True, "no hub limit configured")
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="hub limit"):
            HubLimit(bad)


def test_guard_clamps_times_out_and_latches():
    g = Guard(10.0, 0.005, LIM)
    assert g.output(0.0, 25.0, 0.001) == 10.0
    assert g.output(0.0, -25.0, 0.001) == -10.0
    assert g.output(0.0, math.nan, 0.001) == 0.0
    assert g.output(0.0, 4.0, 0.0051) == 0.0
    assert g.output(0.0, None, 0.0) == 0.0
    assert g.output(2.0, 4.0, 0.001) == 0.0 and g.hub.tripped
    assert Guard(None, 0.005, None).output(5.0, 500.0, 0.0) == 500.0
    for kw in (dict(voltage_limit=0.0), dict(command_timeout=0.0), dict(command_timeout=math.inf)):
        args = dict(voltage_limit=10.0, command_timeout=0.005, hub_limit=None) | kw
        with pytest.raises(ValueError, match=next(iter(kw))):
            Guard(**args)


def test_driver_core_reports_the_voltage_held_over_the_period_that_ended():
    dev = SimulatedDevice(SimulatedDeviceConfig("srv02"), 1e-3)
    dev.open()
    core = DriverCore(dev, Guard(10.0, 0.005, LIM))
    plant = Plant("srv02", 1e-3)
    x = (0.0, 0.0, 0.0, 0.0)
    volts = [0.0, 3.0, 12.0, -4.0, 0.0]
    for k, v in enumerate(volts):
        state, held = core.sample()
        assert state == pytest.approx(dev.sensor(x) if not dev.sensor.exact else x, abs=1e-12)
        assert held == (0.0 if k == 0 else max(-10.0, min(10.0, volts[k - 1])))
        core.command(v, k * 1e-3)
        core.actuate(k * 1e-3 + 1e-4)
        x = plant.step(x, v)
    core.stop()
    assert dev.volts == 0.0 and dev.plant is None
    core.stop()


def test_each_loss_of_the_command_stream_is_logged_once_with_its_ages():
    dev = SimulatedDevice(SimulatedDeviceConfig("srv02"), 1e-3)
    dev.open()
    core = DriverCore(dev, Guard(10.0, 0.003, None))
    applied = []
    for k in range(12):
        t = k * 1e-3
        if k in (1, 2, 9):
            core.command(2.0, t - 2e-4)
        core.sample()
        core.published(t + 1e-5)
        applied.append(core.actuate(t + 5e-5, report_stamp_ns=k + 1))
    assert applied == [0.0] + [2.0] * 4 + [0.0] * 4 + [2.0] * 3
    assert core.trips.count == 1 and core.stats["watchdog_zero"] == 5
    assert core.trips.message() == "watchdog: no command for 3.2 ms, 0 V applied (1 times so far)"
    ((stamp, zero, reported),) = core.trips.log
    assert stamp == 6
    assert zero == pytest.approx(5e-3 + 5e-5 - (2e-3 - 2e-4))
    assert reported == pytest.approx(6e-3 + 1e-5 - (2e-3 - 2e-4))
    assert core.trips.summary() == {"trips": 1, "zero_ms_max": pytest.approx(zero * 1e3),
                                    "reported_ms_max": pytest.approx(reported * 1e3)}
    core.stop()


def test_a_lock_step_hold_clamps_and_latches_but_has_no_watchdog():
    dev = SimulatedDevice(SimulatedDeviceConfig("srv02"), 1e-3)
    dev.open()
    core = DriverCore(dev, Guard(10.0, 0.003, LIM))
    core.sample()
    assert core.hold(25.0) == 10.0 and core.applied is None and core.stats["watchdog_zero"] == 0
    core.sample()
    core.theta = LIM + 0.1
    assert core.hold(-3.0) == 0.0 and core.hub_latched and core.guard.hub.tripped
    assert core.hold(-3.0) == 0.0 and not core.hub_latched
    assert core.reset()[0] and core.hold(-3.0) == -3.0 and core.hold(3.0) == 0.0
    assert core.stats["hub_zero"] == 2


def test_each_decision_says_which_command_it_applied_and_whether_it_latched_the_hub():
    dev = SimulatedDevice(SimulatedDeviceConfig("paper"), 1e-3)
    dev.open()
    core = DriverCore(dev, Guard(None, 0.003, LIM))
    core.sample()
    core.actuate(0.0)
    assert core.applied is None and not core.watchdog_tripped and core.newest is None
    core.command(500.0, 1e-3, stamp_ns=7)
    assert core.newest == (500.0, 1e-3, 7)
    assert core.actuate(2e-3) == 500.0 and core.applied == (500.0, 1e-3, 7) and not core.hub_latched
    core.theta = -LIM - 0.1
    assert core.actuate(2e-3) == 0.0 and core.hub_latched and core.applied == (500.0, 1e-3, 7)
    assert core.actuate(5e-3) == 0.0 and core.watchdog_tripped and core.applied is None
    core.idle()
    assert core.newest is None and core.held == 0.0


def test_the_hub_trip_message_names_the_angle_the_limit_and_the_reset_service():
    assert hub_trip_message(math.radians(91.25), 90.0) == \
        "hub at 91.2 deg beyond the 90 deg limit: 0 V until /fjm/reset is called"


def test_the_command_stream_is_quiet_once_no_command_is_fresh_and_a_sample_reported_0v():
    dev = SimulatedDevice(SimulatedDeviceConfig("srv02"), 1e-3)
    dev.open()
    core = DriverCore(dev, Guard(10.0, 0.003, LIM))
    assert core.commands_quiet(0.0)
    core.command(2.0, 10.0, 5)
    core.actuate(10.001)
    core.sample()
    assert core.reported == 2.0
    assert not core.commands_quiet(10.002) and not core.commands_quiet(10.004)
    core.actuate(10.004)
    assert not core.commands_quiet(10.004)
    core.sample()
    assert core.reported == 0.0 and core.commands_quiet(10.004)
    core.command(1.0, 10.005, 6)
    assert not core.commands_quiet(10.006)
