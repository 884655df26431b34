"""The device interface and the simulated device, without ROS."""

import pytest

from fjm_plant_sim.device import Device, DeviceError, SimulatedDevice, SimulatedDeviceConfig, device_classes


def test_simulated_device_needs_open_and_saturates_at_its_range():
    dev = SimulatedDevice(SimulatedDeviceConfig("srv02"), 1e-3)
    with pytest.raises(DeviceError):
        dev.read()
    dev.open()
    assert dev.write(30.0) == 10.0 and dev.output_limit == 10.0
    assert SimulatedDevice(SimulatedDeviceConfig("paper"), 1e-3).output_limit is None
    assert device_classes()["sim"] is SimulatedDevice and issubclass(SimulatedDevice, Device)
    with pytest.raises(ValueError, match="profile"):
        SimulatedDeviceConfig("moon")


def test_a_simulated_device_may_saturate_at_another_limit_than_its_profile():
    dev = SimulatedDevice(SimulatedDeviceConfig("srv02"), 1e-3, voltage_limit=20.0)
    dev.open()
    assert dev.output_limit == 20.0 and dev.write(30.0) == 20.0 and dev.plant.voltage_limit == 20.0
    paper = SimulatedDevice(SimulatedDeviceConfig("paper"), 1e-3, voltage_limit=None)
    paper.open()
    assert paper.write(500.0) == 500.0


def test_each_read_after_the_first_advances_one_period_with_the_voltage_written():
    from fjm_plant_sim.model import Plant

    dev = SimulatedDevice(SimulatedDeviceConfig("paper"), 1e-3)
    dev.open()
    plant = Plant("paper", 1e-3)
    assert dev.read() == (0.0, 0.0, 0.0, 0.0)
    dev.write(2.0)
    assert dev.read() == plant.step((0.0, 0.0, 0.0, 0.0), 2.0)
