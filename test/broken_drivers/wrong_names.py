"""Broken: names the joints theta and alpha instead of hub and deflection."""

ARGS = ["-p", "device.profile:=srv02"]
FAILS = {"names and lengths"}


def CORRUPT(k, ns, name, position, velocity, effort):
    return ns, ["theta", "alpha"], position, velocity, effort


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
