"""Broken: declares max_command_age but applies every answer, however old its sample."""

ARGS = ["-p", "device.profile:=srv02"]
FAILS = {"stale answers ignored"}
ENFORCE_MAX_AGE = False


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
