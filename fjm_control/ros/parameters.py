"""ROS parameters from the core's specs: descriptors with ranges, declaration, live re-tuning.

Validation is :mod:`fjm_control.core.params` alone; this module only maps specs
onto ``ParameterDescriptor`` and routes ``ros2 param set`` through it.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node

from fjm_control.core.params import Spec, check_value, specs


def _descriptor(name: str, s: Spec) -> ParameterDescriptor:
    d = ParameterDescriptor(name=name, description=f"{s.doc} ({s.describe()})".strip(),
                            read_only=s.read_only)
    if s.choices is None and s.lo is not None and s.hi is not None:
        if isinstance(s.lo, int) and isinstance(s.hi, int) and not isinstance(s.lo, bool):
            d.integer_range = [IntegerRange(from_value=int(s.lo), to_value=int(s.hi), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(s.lo), to_value=float(s.hi),
                                                         step=0.0)]
    return d


def declare_config(node: Node, config: Any, prefix: str = "", skip: Sequence[str] = ()) -> Any:
    """Declare every spec'd field of ``config`` as a parameter; return the config read back.

    Nullable fields and those in ``skip`` are not exposed. Raises ``ValueError``
    naming the parameter and its range when a start-up value is refused.
    """
    values = {}
    for name, s in specs(config).items():
        if s.nullable or name in skip:
            continue
        full = prefix + name
        default = getattr(config, name)
        if isinstance(default, int) and not isinstance(default, bool) and s.choices is None \
                and not (isinstance(s.lo, int) and isinstance(s.hi, int)):
            default = float(default)
        try:
            value = node.declare_parameter(full, default, _descriptor(full, s)).value
        except Exception as exc:
            raise ValueError(f"parameter {full}: {exc} (allowed {s.describe()})") from None
        check_value("", full, s, value)
        values[name] = value
    return dataclasses.replace(config, **values)


def live_retune(node: Node, fields: Sequence[str], apply: Callable[[dict[str, Any]], None]) -> None:
    """Route changes of ``fields`` (``ros2 param set``) through ``apply``, the one validator.

    ``apply({field: value})`` raises ``ValueError`` to refuse the whole change
    (its message, naming the parameter and its range, goes back to the caller)
    or applies it, in effect from the next sample.
    """
    names = set(fields)

    def cb(params: list) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in names}
        if changes:
            try:
                apply(changes)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(cb)


def unknown_overrides(node: Node) -> list[str]:
    """The parameter overrides given to ``node`` (``-p``, ``--params-file``) that name none of the
    parameters it declared, sorted: typos that would otherwise go unnoticed."""
    overrides = getattr(node, "_parameter_overrides", {})
    return sorted(name for name in overrides if not node.has_parameter(name))


def log_unknown_overrides(node: Node) -> None:
    """Log an error naming :func:`unknown_overrides` and the parameters ``node`` has (``fjm run``
    and the launch files refuse such a name before anything starts; a node started by hand goes
    on without it)."""
    unknown = unknown_overrides(node)
    if unknown:
        known = sorted(node._parameters)
        node.get_logger().error(
            f"{', '.join(unknown)}: no such parameter of {node.get_name()} (a typo in a name or a "
            f"parameter file?), ignored; its parameters: {', '.join(known)}")
