"""Broken: declares a 90 deg hub limit but never trips it."""

from fjm_plant_sim.safety import Guard

ARGS = ["-p", "device.profile:=srv02"]
FAILS = {"hub limit: trip", "hub limit: latch and reset"}


class GUARD(Guard):
    def __init__(self, voltage_limit, command_timeout, hub_limit):
        super().__init__(voltage_limit, command_timeout, None)


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
