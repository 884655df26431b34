"""Steps of a recorded reference: the samples at which it changes."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fjm_control.offline.numbers import finite_array


def step_times(t: ArrayLike, reference: ArrayLike, *, tol: float = 1e-9) -> NDArray[np.float64]:
    """Times (s) of the samples at which ``reference`` (rad) changes by more than ``tol``."""
    tt = finite_array("t", t, None)
    rf = finite_array("reference", reference, tt.size)
    return tt[1:][np.abs(np.diff(rf)) > tol]
