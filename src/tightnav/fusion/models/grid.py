"""The output grid: INS rows on a fixed time grid wherever the GNSS models have no epoch
(through GNSS outages and to the end of the IMU data), :func:`tightnav.fusion.engine.run_tc`'s
``grid_hz``."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..recorder import STATUS_INS
from .base import GridEpochs

__all__ = ["GridModel"]


class GridModel(GridEpochs):
    """Rows on a fixed time grid (every ``step_s`` GPS s) wherever the recording models have
    no epoch within half a step — through GNSS outages and to the end of the IMU data: INS
    rows (status ``ins``), never an update (smoother nodes without correction). Its epochs
    are only those grid points (found :data:`BLOCK` grid points at a time), so that a GNSS
    epoch costs the loop nothing here."""

    name = "grid"
    status = STATUS_INS
    records = True

    #: grid points examined at a time for the wanted ones
    BLOCK = 4096

    def __init__(self, step_s: float, t0_gps_s: float, tags: Sequence[np.ndarray]) -> None:
        super().__init__(step_s, t0_gps_s)
        self._tags = np.sort(np.concatenate([np.asarray(t, dtype=np.float64) for t in tags]))
        self._wanted: list[float] = []  # the tags of the wanted grid points found so far
        self._next = 0  # the first grid index not examined yet

    def epoch_tag(self, k: int) -> float | None:
        """The ``k``-th grid point with no epoch of the recording models within half a step
        (grid point ``j`` is at ``t0 + (j + 1) step``, as :class:`GridEpochs`)."""
        while k >= len(self._wanted):
            self._examine()
        return self._wanted[k]

    def _examine(self) -> None:
        """The wanted points of the next :data:`BLOCK` grid points (past the last tag, all)."""
        j = np.arange(self._next, self._next + self.BLOCK, dtype=np.float64)
        self._next += self.BLOCK
        t = self.t0 + (j + 1.0) * self.step_s
        tags, h = self._tags, 0.5 * self.step_s
        n = tags.size
        if n == 0:
            self._wanted += t.tolist()
            return
        i = np.searchsorted(tags, t)  # the tag at or after each point, and the one before
        after = (i < n) & (tags[np.minimum(i, n - 1)] - t < h)
        before = (i > 0) & (t - tags[np.maximum(i - 1, 0)] < h)
        self._wanted += t[~after & ~before].tolist()

    def rows(self, k: int, t_tag: float, snap: object) -> None:
        return None
