"""Broken: every 100th sample carries a NaN deflection rate (a glitching encoder filter)."""

ARGS = ["-p", "device.profile:=srv02"]
FAILS = {"finite values"}


def CORRUPT(k, ns, name, position, velocity, effort):
    if k % 100 == 99:
        velocity = [velocity[0], float("nan")]
    return ns, name, position, velocity, effort


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
