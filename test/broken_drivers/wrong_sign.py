"""Broken: the motor is wired backwards; a positive command moves theta negative (effort says +)."""

from fjm_plant_sim.device import SimulatedDevice

ARGS = ["-p", "device.profile:=srv02"]
FAILS = {"sign: hub", "sign: deflection", "hub limit: latch and reset"}


class DEVICE(SimulatedDevice):
    def write(self, volts: float) -> float:
        return -super().write(-volts)


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
