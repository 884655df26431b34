"""Broken: the deflection encoder counts the other way (alpha and its rate negated)."""

ARGS = ["-p", "device.profile:=srv02"]
FAILS = {"sign: deflection"}


def CORRUPT(k, ns, name, position, velocity, effort):
    return ns, name, [position[0], -position[1]], [velocity[0], -velocity[1]], effort


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
