"""A bag as the graph would record it, from an offline run (test/io/test_bag.py, test/tools)."""

from __future__ import annotations

import pathlib

from fjm_control.core.messages import schedule_data
from fjm_control.core.reference import StepSchedule
from fjm_control.core.topics import CMD_PREFIX, JOINT_STATES, REFERENCE, REFERENCE_SHAPED, VOLTAGE_CMD
from fjm_control.io.bag import BagWriter, LATCHED_QOS_SPEC, LOOP_QOS_SPEC

MALFORMED_KINDS = 5
"""Malformed messages :func:`write_run` adds at each ``malformed_every``: a JointState named
``x`` on each of four JointState topics, an odd-length schedule."""
T0_NS = 1_765_000_000_123_456_789
"""An epoch-like start stamp, so float seconds in the schedule carry real-time magnitudes."""


def write_run(path: pathlib.Path, run, t0_ns: int = T0_NS, storage: str = "mcap",
              schedule: StepSchedule | None = None, skip: set[int] = frozenset(), commanded: int | None = None,
              custom: dict[str, str] | None = None, malformed_every: int | None = None) -> StepSchedule:
    """An offline closed-loop run written as the graph would publish it; returns the schedule used.
    ``commanded``: commands only for the first this many samples (the rest: control ended);
    ``custom``: the bag's custom_data; ``malformed_every``: every that many samples, one malformed
    message on each topic (:data:`MALFORMED_KINDS`), as another participant's would be recorded."""
    n = len(run.t)
    sch = schedule if schedule is not None else StepSchedule((t0_ns * 1e-9,), (run.reference[0],))
    w = BagWriter(path, storage)
    for k, v in (custom or {}).items():
        w.set_custom(k, v)
    w.add_topic(REFERENCE, "std_msgs/msg/Float64MultiArray", [LATCHED_QOS_SPEC])
    for topic in (JOINT_STATES, CMD_PREFIX + "pd_flc", CMD_PREFIX + "nc_flc", VOLTAGE_CMD, REFERENCE_SHAPED):
        w.add_topic(topic, "sensor_msgs/msg/JointState", [LOOP_QOS_SPEC])
    w.write(REFERENCE, t0_ns - 1000, w.multi_array(schedule_data(sch), [("step", 1, 2), ("pair", 2, 2)]))
    for k in range(n):
        if k in skip:
            continue
        ns = t0_ns + k * 1_000_000
        x = run.x[k]
        applied = run.u_applied[k - 1] if k else 0.0
        w.write(JOINT_STATES, ns + 50_000, w.joint_state(ns, ["hub", "deflection"], x[:2], x[2:], [applied, 0.0]))
        w.write(REFERENCE_SHAPED, ns + 90_000, w.joint_state(ns, ["hub"], [run.shaped_reference[k]], [], []))
        if commanded is not None and k >= commanded:
            continue
        w.write(CMD_PREFIX + "pd_flc", ns + 100_000, w.joint_state(ns, ["hub"], [], [], [run.u_pd[k]]))
        w.write(CMD_PREFIX + "nc_flc", ns + 110_000, w.joint_state(ns, ["hub"], [], [], [run.u_nc[k]]))
        w.write(VOLTAGE_CMD, ns + 200_000, w.joint_state(ns, ["hub"], [], [], [run.u_pd[k] + run.u_nc[k]]))
        if malformed_every is not None and k % malformed_every == 0:
            for topic in (JOINT_STATES, CMD_PREFIX + "pd_flc", VOLTAGE_CMD, REFERENCE_SHAPED):
                w.write(topic, ns + 300_000, w.joint_state(ns, ["x"], [0.1], [], [0.1]))
            w.write(REFERENCE, ns + 300_000, w.multi_array([0.0, 0.0, 1.0]))
        if k % 500 == 0:
            w.flush()
    w.close()
    return sch
