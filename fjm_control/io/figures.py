"""What the project's PSD figures share: the range that carries information, modes marked.

A deflection PSD spans some 300 dB from its DC bin to its highest peak; plotted as it is, the
curves share the top fifth of the axes. These helpers draw from ``FMIN_HZ`` to ``FMAX_HZ`` and
from the highest peak down :data:`RANGE_DB`, mark each curve's modes, and the paper's mode
frequencies where they apply.
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np

FMIN_HZ = 0.3
"""Hz: below this the PSD holds the step's DC content, not a mode."""
FMAX_HZ = 25.0
"""Hz: above the third mode of either profile."""
RANGE_DB = 70.0
"""dB shown below the highest peak."""
HEADROOM_DB = 8.0
"""dB above the highest peak, for the mode labels."""


def plot_psd(ax: Any, f: np.ndarray, p_db: np.ndarray, label: str, modes: Sequence[dict] = ()) -> Any:
    """Plot one PSD (``f`` Hz, ``p_db`` dB) between :data:`FMIN_HZ` and :data:`FMAX_HZ` with its
    ``modes`` (``{"freq_hz", "magnitude_db"}``) marked, their frequencies in the legend entry (on
    the axes, labels of several curves would overlap); returns the line."""
    found = [m for m in modes if m.get("freq_hz") is not None and m.get("magnitude_db") is not None]
    names = ", ".join(f"{m['freq_hz']:.2f}" for m in found)
    sel = (f >= FMIN_HZ) & (f <= FMAX_HZ)
    line, = ax.plot(f[sel], p_db[sel], lw=1.2, label=f"{label}: modes {names} Hz" if found else label)
    for m in found:
        ax.plot(m["freq_hz"], m["magnitude_db"], "v", color=line.get_color(), ms=7)
    return line


def mark_frequencies(ax: Any, freqs_hz: Iterable[float], label: str) -> None:
    """Dotted vertical lines at ``freqs_hz`` (Hz), one legend entry ``label``."""
    for i, fr in enumerate(f for f in freqs_hz if f is not None):
        ax.axvline(fr, color="0.35", ls=":", lw=1.0, label=label if i == 0 else None)


def finish_psd(ax: Any, curves_db: Iterable[np.ndarray], title: str) -> None:
    """Axis range from the highest of ``curves_db`` (dB, as plotted) down :data:`RANGE_DB`,
    labels with units, grid."""
    top = max(float(np.max(c)) for c in curves_db if len(c))
    ax.set(xlim=(0.0, FMAX_HZ), ylim=(top - RANGE_DB, top + HEADROOM_DB), xlabel="frequency (Hz)",
           ylabel="PSD of α (dB re 1 deg²/Hz)", title=title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")


def shown(f: np.ndarray, p_db: np.ndarray) -> np.ndarray:
    """The part of ``p_db`` that :func:`plot_psd` draws."""
    return p_db[(f >= FMIN_HZ) & (f <= FMAX_HZ)]
