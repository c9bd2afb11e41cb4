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
