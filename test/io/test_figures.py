"""fjm_control/io/figures.py: a PSD figure shows its peaks, not its DC bin."""

from __future__ import annotations

import numpy as np

from fjm_control.io.figures import FMAX_HZ, FMIN_HZ, RANGE_DB, finish_psd, mark_frequencies, plot_psd, shown


def test_the_axis_runs_from_the_highest_peak_down_and_modes_are_named():
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    f = np.linspace(0.0, 50.0, 501)
    p = -20.0 * np.log10(1.0 + (f - 3.0) ** 2)
    p[0] = -300.0
    ax = Figure().add_subplot()
    plot_psd(ax, f, p, "PD-FLC", [{"freq_hz": 3.0, "magnitude_db": 0.0}, {"freq_hz": None, "magnitude_db": None}])
    mark_frequencies(ax, [2.94, None, 14.52], "paper")
    finish_psd(ax, [shown(f, p)], "t")
    lo, hi = ax.get_ylim()
    assert hi > 0.0 and lo == -RANGE_DB, (lo, hi)
    assert ax.get_xlim() == (0.0, FMAX_HZ)
    drawn = ax.lines[0].get_xdata()
    assert drawn.min() >= FMIN_HZ and drawn.max() <= FMAX_HZ
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["PD-FLC: modes 3.00 Hz", "paper"]
    assert "Hz" in ax.get_xlabel() and "dB" in ax.get_ylabel()
