"""fjm_control/core/messages.py: one reader per message, for rclpy and rosbags message objects alike."""

from __future__ import annotations

import math
from types import SimpleNamespace as Msg

import numpy as np
import pytest

from fjm_control.core.messages import (
    MAX_ABS_ANGLE, BadMessage, check_answer_stamp, check_lead, read_command, read_joint_sample,
    read_joint_state, read_reference, read_schedule, read_stamp, schedule_data,
)
from fjm_control.core.reference import StepSchedule


def joints(names, pos, vel, eff=(), array=list):
    return Msg(name=list(names), position=array(pos), velocity=array(vel), effort=array(eff))


@pytest.mark.parametrize("array", [list, lambda v: np.array(v, dtype=np.float64)])
def test_joints_are_read_by_name_in_any_order(array):
    msg = joints(["wrist", "deflection", "hub"], [9.0, 0.2, 1.5], [8.0, -0.3, 2.5], [7.0, 0.0, 4.0], array)
    assert read_joint_state(msg) == (1.5, 0.2, 2.5, -0.3)
    assert read_joint_sample(msg) == (1.5, 0.2, 2.5, -0.3, 4.0, 0.0)
    assert all(type(v) is float for v in read_joint_sample(msg))
    no_effort = read_joint_sample(joints(["hub", "deflection"], [1.0, 2.0], [3.0, 4.0], array=array))
    assert no_effort[:4] == (1.0, 2.0, 3.0, 4.0) and all(math.isnan(v) for v in no_effort[4:])


@pytest.mark.parametrize("msg,kind", [
    (joints(["hub"], [0.0], [0.0]), "joint names"),
    (joints(["hub", "hub", "deflection"], [0.0] * 3, [0.0] * 3), "joint names"),
    (joints(["hub", "deflection"], [0.0], [0.0, 0.0]), "array lengths"),
    (joints(["hub", "deflection"], [math.nan, 0.0], [0.0, 0.0]), "non-finite values"),
    (joints(["hub", "deflection"], [2 * MAX_ABS_ANGLE, 0.0], [0.0, 0.0]), "values out of range"),
    (joints(["hub", "deflection"], [0.0, 0.0], [0.0, 1e5]), "values out of range"),
])
def test_an_unusable_sample_is_refused_with_its_kind(msg, kind):
    with pytest.raises(BadMessage, match=f"^{kind}$"):
        read_joint_state(msg)


def test_commands_and_references_have_one_hub_value():
    assert read_command(Msg(name=["hub"], effort=np.array([3.5]))) == 3.5
    assert read_reference(Msg(name=["hub"], position=[0.25])) == 0.25
    for msg, kind in ((Msg(name=["hub", "x"], effort=[1.0, 2.0]), "command layout"),
                      (Msg(name=["hub"], effort=[math.inf]), "non-finite values"),
                      (Msg(name=["hub"], effort=[2e6]), "values out of range")):
        with pytest.raises(BadMessage, match=f"^{kind}$"):
            read_command(msg)
    with pytest.raises(BadMessage, match="^reference layout$"):
        read_reference(Msg(name=["hub"], position=[]))


def test_a_schedule_survives_its_wire_layout():
    sch = StepSchedule((1.0, 3.0), (0.5, -0.2))
    data = schedule_data(sch)
    assert data == [0.0, 0.0, 1.0, 0.5, 3.0, -0.2]
    got = read_schedule(Msg(data=np.array(data)))
    assert (got.times, got.values, got.initial) == ((0.0, 1.0, 3.0), (0.0, 0.5, -0.2), 0.0)
    assert all(type(t) is float for t in got.times)
    for data, kind in (([], "schedule layout"), ([0.0, 1.0, 0.0], "schedule layout"),
                       ([1.0, 0.0, 0.5, 1.0], "schedule values"), ([0.0, 2e3], "values out of range")):
        with pytest.raises(BadMessage, match=f"^{kind}$"):
            read_schedule(Msg(data=data))


def test_stamps():
    assert read_stamp(Msg(sec=2, nanosec=5)) == 2_000_000_005
    for sec, nsec in ((-1, 0), (0, 1_000_000_000)):
        with pytest.raises(BadMessage, match="^stamp invalid$"):
            read_stamp(Msg(sec=sec, nanosec=nsec))
    check_lead(2_000_000_000, 1_000_000_000)
    with pytest.raises(BadMessage, match="^stamp in the future$"):
        check_lead(2_000_000_001, 1_000_000_000)
    check_answer_stamp(5, 5, 5)
    with pytest.raises(BadMessage, match="^stamp in the future$"):
        check_answer_stamp(5, None, None)
    with pytest.raises(BadMessage, match="^stamp going backwards$"):
        check_answer_stamp(4, 5, 9)
