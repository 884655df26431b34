"""Broken: keeps applying the last command for ever when commands stop."""

from fjm_plant_sim.safety import Guard

ARGS = ["-p", "device.profile:=srv02"]
FAILS = {"watchdog"}


class GUARD(Guard):
    def fresh(self, age: float) -> bool:
        return True


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
