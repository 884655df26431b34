"""Not broken: the simulated device, logging open/write/close to ``$FJM_TRACE`` for the tests.

``FJM_FAIL_AFTER=n``: the n-th read after the first write of a voltage other than 0 raises
DeviceError; ``FJM_CRASH_AFTER=n``: it raises RuntimeError (a bug in the driver). Counted from
that write, the fault follows the driving by n periods however long the start took.
``FJM_HARDWARE=1``: the device says it is real hardware.
"""

import os

from fjm_plant_sim.device import DeviceError, SimulatedDevice

ARGS = ["-p", "device.profile:=srv02"]


class DEVICE(SimulatedDevice):
    simulated = os.environ.get("FJM_HARDWARE") != "1"

    def __init__(self, config, period):
        super().__init__(config, period)
        self.trace = open(os.environ["FJM_TRACE"], "a", buffering=1)
        self.reads = 0
        self.driven = False
        self.fail_after = int(os.environ.get("FJM_FAIL_AFTER", "0"))
        self.crash_after = int(os.environ.get("FJM_CRASH_AFTER", "0"))

    def open(self):
        self.trace.write("open\n")
        super().open()

    def read(self):
        if self.driven:
            self.reads += 1
        if self.fail_after and self.reads == self.fail_after:
            raise DeviceError("encoder cable unplugged (test)")
        if self.crash_after and self.reads == self.crash_after:
            raise RuntimeError("a bug in the driver (test)")
        return super().read()

    def write(self, volts):
        applied = super().write(volts)
        self.driven = self.driven or applied != 0.0
        self.trace.write(f"write {applied!r}\n")
        return applied

    def close(self):
        self.trace.write("close\n")
        super().close()


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
