"""``pd_flc``: the collocated PD-type fuzzy controller (paper Section IV-A) as a node.

Answers each ``/fjm/joint_states`` sample with a voltage on ``/fjm/cmd/pd_flc``
stamped like the sample. The reference is the schedule on ``/fjm/reference``
or, with ``use_shaped_reference``, the per-sample output of ``zvdd_shaper``:
its value for the same sample when it is there, else the newest older one
(the shaper's hop stays off the critical path, and a lagging controller never
uses a value from the future); ``wait_for_shaped`` waits for the sample's own
value instead, as lock-step runs do. ``k1``, ``k2``,
``k3``, ``rate`` and ``output_limit`` can be changed live; they apply from the next sample.
A shaped value stamped before the newest one held, or ahead of the node's
clock, is refused; every answer is within ``|k3|`` times the output universe and within
``output_limit`` (V) when that is > 0.
"""

from __future__ import annotations

import dataclasses

from sensor_msgs.msg import JointState

from fjm_control.core.cdr import decode_joint_state
from fjm_control.core.defaults import rate_spec
from fjm_control.core.controllers import PDFLC, PDFLCConfig
from fjm_control.core.params import check, declared_names, spec, specs
from fjm_control.core.messages import BadMessage, check_lead, read_reference, read_stamp
from fjm_control.core.topics import CMD_PREFIX, REFERENCE_SHAPED
from fjm_control.ros.parameters import declare_config, live_retune
from fjm_control.ros.qos import loop_reader
from fjm_control.ros.sample_driven import SampleDriven
from fjm_control.ros.spin import run_node


@dataclasses.dataclass(frozen=True)
class PDFLCNodeConfig:
    """Wiring of the ``pd_flc`` node (the controller's own parameters are PDFLCConfig)."""

    use_shaped_reference: bool = spec(False, choices=(False, True), read_only=True,
                                      doc="follow /fjm/reference_shaped instead of /fjm/reference")
    rate_hz: float = rate_spec("nominal sample rate (dt of the first sample)")
    wait_for_shaped: bool = spec(False, choices=(False, True), read_only=True,
                                 doc="shaped reference: wait for each sample's own value (lock-step) "
                                     "instead of using the newest one")

    def __post_init__(self) -> None:
        check(self)


def parameter_names(overrides: dict[str, object] | None = None) -> frozenset[str]:
    """Every parameter the node declares."""
    return declared_names(PDFLCNodeConfig, PDFLCConfig)


class PDFLCNode(SampleDriven):
    def __init__(self) -> None:
        super().__init__("pd_flc", CMD_PREFIX + "pd_flc")
        wiring = declare_config(self, PDFLCNodeConfig())
        self.nominal_dt = 1.0 / wiring.rate_hz
        self.controller = PDFLC(declare_config(self, PDFLCConfig()))
        out = self.controller.engine.rulebase.output
        self.universe = max(abs(out.lo), abs(out.hi))
        live_retune(self, list(specs(PDFLCConfig)),
                    lambda ch: self.controller.retune(**ch))
        self.schedule = None
        self.shaped: dict[int, float] = {}
        self.shaped_mode = wiring.use_shaped_reference
        self.wait_for_shaped = wiring.wait_for_shaped
        if self.shaped_mode:
            loop_reader(self, JointState, REFERENCE_SHAPED, self.on_shaped, raw=True)
        else:
            self.subscribe_schedule()

    def output_bound(self) -> float:
        """|k3| times the normalised output universe, or ``output_limit`` if set and smaller (V)."""
        c = self.controller.config
        bound = abs(c.k3) * self.universe
        return min(bound, c.output_limit) if c.output_limit > 0.0 else bound

    def waiting_for(self) -> str:
        return f"the shaped reference on {REFERENCE_SHAPED}" if self.shaped_mode else super().waiting_for()

    def on_shaped(self, data: bytes) -> None:
        """A shaped reference, as its serialised bytes."""
        try:
            msg = decode_joint_state(data)
            value = read_reference(msg)
            ns = read_stamp(msg.header.stamp)
            check_lead(ns, self.now_ns())
            if self.shaped and ns < max(self.shaped):
                raise BadMessage("stamp going backwards")
        except BadMessage as exc:
            self.bad(str(exc))
            return
        self.shaped[ns] = value
        while len(self.shaped) > 64:
            del self.shaped[min(self.shaped)]
        self.retry_pending()

    def reference_at(self, stamp: int) -> float | None:
        if not self.shaped_mode:
            return self.schedule(stamp * 1e-9) if self.schedule is not None else None
        if stamp in self.shaped:
            return self.shaped[stamp]
        older = [s for s in self.shaped if s < stamp]
        if older and (not self.wait_for_shaped or any(s > stamp for s in self.shaped)):
            return self.shaped[max(older)]
        return None

    def compute(self, stamp: int, state: tuple[float, float, float, float], dt: float) -> float | None:
        r = self.reference_at(stamp)
        if r is None:
            return None
        return self.controller(r, state[0], dt, state[2])


def main(argv: list[str] | None = None) -> int:
    return run_node(PDFLCNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
