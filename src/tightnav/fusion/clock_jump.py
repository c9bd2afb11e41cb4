"""Receiver clock-jump repair (the seed's ``Clock_Reset_Flag``), for the rows of any model.

A receiver that steers its clock in 1 ms steps shifts every pseudorange (and carrier phase) of
an epoch by the same c·1 ms ≈ 300 km. The rows of the kinds registered with
``clock_common=True`` (:class:`tightnav.fusion.models.base.Kind`) are tested together: when
the median innovation is larger than ``clock_jump_threshold_m`` and 6σ of its prediction, and
the innovations agree with it (median absolute deviation below a quarter of the threshold),
the clock jumped; with a single such row only a jump within the threshold of whole
milliseconds is accepted. The clock state is then shifted by the median (rounded to a whole
number of c·1 ms when within the threshold of one) and keeps its covariance (the seed: "the
residual clock error that has not been repaired is 0"); the engine re-linearises the epoch.
The jump never reaches the position states.
"""

from __future__ import annotations

import math

import numpy as np

from ..constants import C_MPS
from .kernels import masked_max_abs_nb
from .models.base import MeasurementSet, kinds_with

__all__ = ["MS_M", "clock_jump"]

#: One millisecond of receiver clock, in metres.
MS_M = C_MPS * 1e-3


def clock_jump(ms: MeasurementSet, var_clock_m2: float, threshold_m: float) -> float:
    """The receiver clock jump (m) seen in the clock-common rows of ``ms``, 0 when none.

    ``var_clock_m2``: the predicted variance of the clock state (m²); ``threshold_m``: the
    smallest common innovation taken for a jump (module docstring).
    """
    table = kinds_with(clock_common=True)
    mx = masked_max_abs_nb(ms.dz, ms.kind, table)
    if mx < 0.0:  # no such row
        return 0.0
    if mx <= threshold_m:
        return 0.0  # |median| ≤ max |dz|: no candidate (the test below would fail)
    rows = table[ms.kind]
    dz = ms.dz[rows]
    common = float(np.median(dz))
    sig = math.sqrt(var_clock_m2 + float(np.median(np.diag(ms.R)[rows])))
    if abs(common) <= max(threshold_m, 6.0 * sig):
        return 0.0
    n_ms = round(common / MS_M)
    near_ms = n_ms != 0 and abs(common - n_ms * MS_M) < threshold_m
    if dz.size == 1:
        # one row cannot confirm a common offset: accept whole milliseconds only
        if not near_ms:
            return 0.0
    elif float(np.median(np.abs(dz - common))) > 0.25 * threshold_m:
        return 0.0
    return n_ms * MS_M if near_ms else common
