"""Clock-jump detection on hand-made innovations: common ms offsets are found (also with a
single satellite), a single large outlier among consistent satellites is not; rows of kinds
that are not clock-common never count."""

from __future__ import annotations

import numpy as np

from tightnav.fusion.clock_jump import MS_M, clock_jump
from tightnav.fusion.models.base import MeasurementSet
from tightnav.fusion.models.pseudorange import KIND_PSEUDORANGE, KIND_RANGE_RATE

THR = 1000.0


def _mset(dz, kind=KIND_PSEUDORANGE):
    m = len(dz)
    return MeasurementSet(
        np.asarray(dz, float),
        np.zeros((m, 17)),
        np.eye(m) * 9.0,
        np.full(m, kind),
        np.array([f"G{i:02d}" for i in range(m)]),
    )


def test_clock_jumps_on_hand_made_innovations() -> None:
    var = 4.0
    assert clock_jump(_mset(MS_M + np.array([3.0, -2.0, 1.0, 5.0])), var, THR) == MS_M
    assert clock_jump(_mset([-2 * MS_M + 40.0]), var, THR) == -2 * MS_M  # one satellite
    assert clock_jump(_mset([5e4]), var, THR) == 0.0  # one satellite, not whole ms
    assert clock_jump(_mset([1.0, -3.0, 2.0, MS_M]), var, THR) == 0.0  # one outlier
    # a common offset that is not whole ms (clock reset to an arbitrary value)
    assert clock_jump(_mset(np.array([1.0, 2.0, 3.0]) + 12345.0), var, THR) == 12347.0
    # within 6σ of the predicted clock: not a jump
    assert clock_jump(_mset(np.full(4, 1500.0)), 300.0**2, THR) == 0.0


def test_only_clock_common_rows_count() -> None:
    ms = _mset(MS_M + np.zeros(4), kind=KIND_RANGE_RATE)
    assert clock_jump(ms, 4.0, THR) == 0.0
    both = _mset(np.r_[MS_M + np.zeros(4), np.zeros(4)])
    both.kind[4:] = KIND_RANGE_RATE
    assert clock_jump(both, 4.0, THR) == MS_M
