"""Broken: applies the first effort of any command, whatever its joint name or length."""

from fjm_control.core.messages import BadMessage

ARGS = ["-p", "device.profile:=srv02"]
FAILS = {"bad commands ignored"}


def PARSE(msg):
    if not len(msg.effort):
        raise BadMessage("command layout")
    return msg.effort[0]


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
