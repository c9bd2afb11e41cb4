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
    rows (status ``ins``), never an update (smoother nodes without correction)."""

    name = "grid"
    status = STATUS_INS
    records = True

    def __init__(self, step_s: float, t0_gps_s: float, tags: Sequence[np.ndarray]) -> None:
        super().__init__(step_s, t0_gps_s)
        self._tags = np.sort(np.concatenate([np.asarray(t, dtype=np.float64) for t in tags]))

    def wants(self, k: int, t_tag: float) -> bool:
        """No epoch of the recording models within half a step of ``t_tag``."""
        i = int(np.searchsorted(self._tags, t_tag))
        h = 0.5 * self.step_s
        near = (i < self._tags.size and self._tags[i] - t_tag < h) or (
            i > 0 and t_tag - self._tags[i - 1] < h
        )
        return not near

    def rows(self, k: int, t_tag: float, snap: object) -> None:
        return None
