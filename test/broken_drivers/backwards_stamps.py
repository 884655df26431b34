"""Broken: every 200th sample is stamped 3 periods in the past."""

ARGS = ["-p", "device.profile:=srv02"]
FAILS = {"monotonic stamps"}


def CORRUPT(k, ns, name, position, velocity, effort):
    return (ns - 3_000_000 if k % 200 == 199 else ns), name, position, velocity, effort


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
