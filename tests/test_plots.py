from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tightnav.evaluate import position_errors
from tightnav.frames import geodetic_to_ecef
from tightnav.io.solution import Solution

pytest.importorskip("matplotlib")


def test_plots_write_pngs(tmp_path: Path) -> None:
    from tightnav.plots import plot_errors, plot_satellites, plot_trajectory

    t = 1357639200.0 + np.arange(60.0)
    lat = np.radians(48.78 + 1e-5 * np.arange(60))
    truth = Solution.from_t_gps_s(t, geodetic_to_ecef(lat, np.radians(9.18), 320.0))
    noisy = Solution.from_t_gps_s(
        t,
        truth.r_eb_e + np.random.default_rng(0).normal(0, 2, (60, 3)),
        num_sats=np.arange(60) % 5 + 4,
        mode="spp",
    )
    for p in (
        plot_trajectory(tmp_path / "traj.png", {"truth": truth, "spp": noisy}),
        plot_errors(tmp_path / "err.png", {"spp": position_errors(noisy, truth)}),
        plot_satellites(tmp_path / "sats.png", {"spp": noisy}),
    ):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_innovations_writes_png(tmp_path: Path) -> None:
    """Filter solutions (anything with the innovation summaries) are drawn, gaps and NaN
    epochs (no update) included; an SPP Solution in the mapping is skipped."""
    from types import SimpleNamespace

    from tightnav.plots import plot_innovations

    rng = np.random.default_rng(1)
    t = 1357639200.0 + np.r_[np.arange(100.0), np.arange(130.0, 200.0)]
    pr = np.sqrt(np.mean(rng.normal(0, 1, (t.size, 12)) ** 2, axis=1))
    pr[50] = 12.0  # an outlier epoch
    rr = pr.copy()
    rr[60:70] = np.nan  # no range rates
    tc = SimpleNamespace(t_gps_s=t, innov_rms_pr=pr, innov_rms_rr=rr)
    spp = Solution.from_t_gps_s(t, np.tile(geodetic_to_ecef(0.8, 0.16, 300.0), (t.size, 1)))
    p = plot_innovations(tmp_path / "innov.png", {"spp": spp, "tc-kf": tc})
    data = p.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    # nothing to draw: still a (labelled, empty) figure rather than an error
    assert plot_innovations(tmp_path / "empty.png", {"spp": spp}).read_bytes()[:4] == b"\x89PNG"
