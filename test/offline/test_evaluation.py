from __future__ import annotations

import math

from fjm_control.offline.closed_loop import simulate
from fjm_control.offline.evaluation import reference_metrics, reference_modes, scheme_metrics


def test_reference_metrics_are_the_offline_pd_flc_run():
    r = simulate("pd_flc", dt=2e-3, duration=2.0, delay=1)
    assert reference_metrics(2e-3, 2.0, 1) == scheme_metrics(r.t, r.theta, r.alpha)


def test_reference_modes_are_the_reference_frequencies_with_nan_for_none():
    want = [m["freq_hz"] if m["freq_hz"] is not None else math.nan for m in reference_metrics()["modes"]]
    assert reference_modes() == want
    assert len(want) == 3


def test_reference_metrics_hands_out_copies():
    a = reference_metrics()
    a["modes"].clear()
    assert len(reference_metrics()["modes"]) == 3
