"""``zvdd_shaper``: shapes the reference schedule into a per-sample reference (paper eq. 4).

For each ``/fjm/joint_states`` sample it evaluates the schedule on
``/fjm/reference`` at the sample's stamp, passes it through the streaming
shaper and publishes the result on ``/fjm/reference_shaped`` stamped like the
sample. ``shaper`` (any name in the registry), ``wn`` (rad/s) and ``zeta`` can
be changed live: the new impulse train applies from the next sample, keeping
the signal history. Before its first sample the shaper's history is the
schedule's value one period earlier, so a shaper restarted during a run
carries on from the current reference instead of re-shaping the whole step.
Every answer is within the largest |value| of the schedules received times
the sum of |amplitudes|. Defaults: ZVDD at the calibrated design point.
"""

from __future__ import annotations

import dataclasses
import math

from fjm_control.core.calibrated import SHAPER_CALIBRATED
from fjm_control.core.defaults import rate_spec
from fjm_control.core.params import check, declared_names, replace, specs
from fjm_control.core.shapers import ShaperConfig
from fjm_control.core.topics import REFERENCE_SHAPED
from fjm_control.ros.parameters import declare_config, live_retune
from fjm_control.ros.sample_driven import SampleDriven
from fjm_control.ros.spin import run_node


@dataclasses.dataclass(frozen=True)
class ShaperNodeConfig:
    """Wiring of the ``zvdd_shaper`` node (the shaper's own parameters are ShaperConfig)."""

    rate_hz: float = rate_spec("control rate")

    def __post_init__(self) -> None:
        check(self)


def parameter_names(overrides: dict[str, object] | None = None) -> frozenset[str]:
    """Every parameter the node declares."""
    return declared_names(ShaperNodeConfig, SHAPER_CALIBRATED)


class ShaperNode(SampleDriven):
    output_field = "position"

    def __init__(self) -> None:
        super().__init__("zvdd_shaper", REFERENCE_SHAPED)
        self.config = declare_config(self, SHAPER_CALIBRATED)
        self.nominal_dt = 1.0 / declare_config(self, ShaperNodeConfig()).rate_hz
        self.shaper = self.config.streaming(self.nominal_dt)
        self.gain = 0.0
        self.weights_seen()
        live_retune(self, list(specs(ShaperConfig)), self.retune)
        self.subscribe_schedule()

    def weights_seen(self) -> None:
        self.gain = max(self.gain, math.fsum(abs(w) for _, w in self.shaper.taps))

    def retune(self, changes: dict) -> None:
        new = replace(self.config, **changes)
        self.shaper.retune(*new.impulses())
        self.weights_seen()
        self.config = new

    def output_bound(self) -> float:
        """Largest |reference| received times the largest sum of |tap weights| used (rad)."""
        return self.schedule_reach * self.gain * (1.0 + 1e-9)

    def compute(self, stamp: int, state: tuple[float, float, float, float], dt: float) -> float | None:
        """Shaped reference at this sample; samples this node never saw are fed in too, so the
        shaper's delay line keeps the plant's time even when a sample is lost."""
        if self.schedule is None:
            return None
        t = stamp * 1e-9
        if self.answered == 0:
            self.shaper.reset(self.schedule(t - self.nominal_dt))
        missed = min(int(round(dt / self.nominal_dt)) - 1, 10_000)
        for j in range(missed, 0, -1):
            self.shaper(self.schedule(t - j * self.nominal_dt))
        return self.shaper(self.schedule(t))


def main(argv: list[str] | None = None) -> int:
    return run_node(ShaperNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
