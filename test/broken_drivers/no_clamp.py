"""Broken: declares a 5 V clamp but passes any finite command through."""

from fjm_plant_sim.safety import Guard

ARGS = ["-p", "device.profile:=paper", "-p", "voltage_limit:=5.0"]
FAILS = {"clamp"}


class GUARD(Guard):
    def clamp(self, volts: float) -> float:
        return float(volts) if abs(volts) < float("inf") else 0.0


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
