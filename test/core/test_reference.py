import math

import pytest

from fjm_control.core.reference import StepSchedule


def test_piecewise_constant_with_initial_value():
    s = StepSchedule.from_degrees([0.0, 2.0], [50.0, -10.0], offset=1.0)
    assert s(0.999) == 0.0
    assert s(1.0) == pytest.approx(math.radians(50))
    assert s(2.9) == pytest.approx(math.radians(50))
    assert s(3.0) == pytest.approx(math.radians(-10))
    assert s.shifted(-1.0)(0.0) == pytest.approx(math.radians(50))


@pytest.mark.parametrize("times, values", [([0.0, 0.0], [1.0, 2.0]), ([1.0], []), ([math.nan], [1.0]),
                                           ([0.0], [math.inf])])
def test_bad_schedules(times, values):
    with pytest.raises(ValueError):
        StepSchedule(tuple(times), tuple(values))
