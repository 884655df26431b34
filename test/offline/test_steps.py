from __future__ import annotations

import numpy as np
import pytest

from fjm_control.core.reference import StepSchedule
from fjm_control.offline.steps import Step, change_indices, first_step_time, schedule_steps, step_times


def test_change_indices_compare_each_value_with_the_one_before():
    assert change_indices([0.0, 0.0, 1.0, 1.0, 0.5]).tolist() == [2, 4]
    assert change_indices([1.0, 1.0, 2.0], initial=0.0).tolist() == [0, 2]
    assert change_indices([0.0, 1.0], initial=0.0).tolist() == [1]
    assert change_indices([0.0, 1e-12, 1.0], tol=1e-9).tolist() == [2]


def test_step_times_are_the_samples_where_the_reference_changes():
    t = np.arange(6) * 0.1
    assert step_times(t, [0, 0, 1, 1, 1, 2]).tolist() == [t[2], t[5]]
    with pytest.raises(ValueError, match="reference and t must have the same length"):
        step_times(t, [0, 1])


def test_schedule_steps_start_at_the_first_sample_that_reached_them_and_end_at_the_next():
    st = np.arange(10, dtype=np.int64) * 100_000_000 + 1_000_000_000
    sch = StepSchedule((1.0, 1.25, 1.5, 5.0), (1.0, 1.0, 2.0, 3.0))
    assert schedule_steps(sch, st) == [Step(1_000_000_000, 0.0, 1.0, 1_500_000_000),
                                       Step(1_500_000_000, 1.0, 2.0, 1_900_000_001)]
    early = StepSchedule((1.0 - 2e-6,), (1.0,))
    assert schedule_steps(early, st) == []
    assert schedule_steps(StepSchedule((1.0 - 5e-7,), (1.0,)), st)[0].stamp_ns == 1_000_000_000


def test_the_run_record_starts_at_the_first_change_or_the_first_time_after_0():
    assert first_step_time(StepSchedule((0.0, 1.0), (0.0, 1.0))) == 1.0
    assert first_step_time(StepSchedule((0.0, 1.0), (0.5, 1.0))) == 0.0
    assert first_step_time(StepSchedule((2.0, 3.0), (0.0, 1.0))) == 2.0
    assert first_step_time(StepSchedule((-1.0, 0.0), (0.0, 0.0))) == -1.0
    assert first_step_time(StepSchedule((), ())) == 0.0
