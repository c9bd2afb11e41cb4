"""The output grid's epochs (:class:`tightnav.fusion.models.grid.GridModel`)."""

from __future__ import annotations

import numpy as np

from tightnav.fusion.models.base import GridEpochs
from tightnav.fusion.models.grid import GridModel


def _wanted_by_definition(step: float, t0: float, tags: np.ndarray, n: int) -> list[float]:
    """The first ``n`` points of the grid (:class:`GridEpochs`) with no tag within half a
    step, one point at a time."""
    grid, out, k, h = GridEpochs(step, t0), [], 0, 0.5 * step
    while len(out) < n:
        t = grid.epoch_tag(k)
        k += 1
        i = int(np.searchsorted(tags, t))
        near = (i < tags.size and tags[i] - t < h) or (i > 0 and t - tags[i - 1] < h)
        if not near:
            out.append(t)
    return out


def test_grid_epochs_are_the_points_away_from_the_tags() -> None:
    """Outages of every length, tags on and off the grid, steps above and below the epoch
    interval, more wanted points than a block holds: the same tags, bit for bit, as the grid
    point by point; after the last tag every point; no tag at all: every point."""
    rng = np.random.default_rng(3)
    for trial in range(12):
        step = (0.1, 0.25, 1.0, 0.2)[trial % 4]
        t0 = 1.3e9 + rng.uniform(0.0, 100.0)
        tags = np.sort(t0 + np.cumsum(rng.choice([0.1, 0.1, 1.0, 0.05, 30.0], 3000)))
        model = GridModel(step, t0, [tags[::2], tags[1::2]])
        n = GridModel.BLOCK + 500 if trial == 0 else 600
        got = [model.epoch_tag(k) for k in range(n)]
        assert got == _wanted_by_definition(step, t0, tags, n)
    empty = GridModel(0.5, 1.3e9, [np.zeros(0)])
    assert [empty.epoch_tag(k) for k in range(3)] == [
        GridEpochs(0.5, 1.3e9).epoch_tag(k) for k in range(3)
    ]
