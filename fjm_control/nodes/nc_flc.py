"""``nc_flc``: the non-collocated fuzzy controller on the deflection (Section IV-B) as a node.

Answers each ``/fjm/joint_states`` sample with a voltage on ``/fjm/cmd/nc_flc``
stamped like the sample. Parameters are those of ``NCFLCConfig`` (defaults: the
calibrated configuration; ``config/`` has the literal one); all can be
changed live and apply from the next sample. Every answer is within
``voltage_range`` (the output universe) and ``output_limit`` (V) when that is > 0.
"""

from __future__ import annotations

import dataclasses

from fjm_control.core.calibrated import NC_FLC_CALIBRATED
from fjm_control.core.controllers import NCFLC
from fjm_control.core.defaults import rate_spec
from fjm_control.core.params import check, declared_names, specs
from fjm_control.core.topics import CMD_PREFIX
from fjm_control.ros.parameters import declare_config, live_retune
from fjm_control.ros.sample_driven import SampleDriven
from fjm_control.ros.spin import run_node


@dataclasses.dataclass(frozen=True)
class NCFLCNodeConfig:
    """Wiring of the ``nc_flc`` node (the controller's own parameters are NCFLCConfig)."""

    rate_hz: float = rate_spec("nominal sample rate (dt of the first sample)")

    def __post_init__(self) -> None:
        check(self)


def parameter_names(overrides: dict[str, object] | None = None) -> frozenset[str]:
    """Every parameter the node declares."""
    return declared_names(NCFLCNodeConfig, NC_FLC_CALIBRATED)


class NCFLCNode(SampleDriven):
    def __init__(self) -> None:
        super().__init__("nc_flc", CMD_PREFIX + "nc_flc")
        self.nominal_dt = 1.0 / declare_config(self, NCFLCNodeConfig()).rate_hz
        self.controller = NCFLC(declare_config(self, NC_FLC_CALIBRATED))
        live_retune(self, list(specs(NC_FLC_CALIBRATED)),
                    lambda ch: self.controller.retune(**ch))

    def output_bound(self) -> float:
        """The output universe, ``voltage_range``, or ``output_limit`` if set and smaller (V)."""
        out = self.controller.engine.rulebase.output
        bound = max(abs(out.lo), abs(out.hi))
        lim = self.controller.config.output_limit
        return min(bound, lim) if lim > 0.0 else bound

    def compute(self, stamp: int, state: tuple[float, float, float, float], dt: float) -> float:
        return self.controller(state[1], dt, state[3])


def main(argv: list[str] | None = None) -> int:
    return run_node(NCFLCNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
