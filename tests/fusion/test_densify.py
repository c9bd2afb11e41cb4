"""Rows between smoothed epochs at the IMU rate (:mod:`tightnav.fusion.densify`) on the
simulated MEMS drive of ``test_engine.py`` (exact truth)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from tightnav.frames import C_e_enu, C_e_n, ecef_to_geodetic
from tightnav.fusion.densify import densify
from tightnav.fusion.engine import STATUS_PREDICTED, run_tc
from tightnav.rotation import euler321_to_dcm, log_so3
from tightnav.sim.scenario import SAMPLE_NAV_PATHS, mems_drive


@cache
def _drive():
    from tightnav.gnss.rinex.nav import read_nav

    return mems_drive(modelled_errors_only=True, nav=read_nav(list(SAMPLE_NAV_PATHS)))


@cache
def _smoothed():
    sc = _drive()
    cfg = sc.filter_options()
    sol = run_tc(sc.gobs, sc.nav, sc.imu, cfg, smoother=True, store_covariance=True)
    return sc, cfg, sol


def _errors(sc, sol):
    rt, vt, _, Ct, _ = sc.trajectory.evaluate(sol.t_gps_s)
    L, lam, _ = ecef_to_geodetic(rt[0])
    e = (sol.r_eb_e - rt) @ C_e_enu(L, lam).T
    Ls, ls, _ = ecef_to_geodetic(sol.r_eb_e)
    C_est = np.swapaxes(C_e_n(Ls, ls), 1, 2) @ euler321_to_dcm(*sol.rpy_rad.T)
    return e, sol.v_eb_e - vt, log_so3(C_est @ np.swapaxes(Ct, 1, 2))


def test_smoothed_rows_at_the_imu_rate() -> None:
    """Every IMU sample between the smoothed epochs; the epochs unchanged; between them as
    accurate as the smoothed epochs (not the forward filter's), within their sigmas."""
    sc, cfg, sol = _smoothed()
    dense = densify(sol, sc.imu, cfg)
    pred = dense.status == STATUS_PREDICTED
    ep = ~pred
    assert np.all(np.diff(dense.t_gps_s) > 0)
    np.testing.assert_array_equal(dense.t_gps_s[ep], sol.t_gps_s)
    np.testing.assert_allclose(dense.r_eb_e[ep], sol.r_eb_e, atol=1e-9)
    span = (sc.imu.t_gps_s > sol.t_gps_s[0]) & (sc.imu.t_gps_s < sol.t_gps_s[-1])
    assert int(span.sum()) - sol.n <= int(pred.sum()) <= int(span.sum())
    e, ev, ea = _errors(sc, dense)
    h = np.hypot(e[:, 0], e[:, 1])
    h_ep, h_pr = float(np.sqrt(np.mean(h[ep] ** 2))), float(np.sqrt(np.mean(h[pred] ** 2)))
    a_ep = float(np.degrees(np.sqrt(np.mean(ea[ep] ** 2))))
    a_pr = float(np.degrees(np.sqrt(np.mean(ea[pred] ** 2))))
    print(
        f"\n[figure] smoothed at the IMU rate: horizontal RMS {h_pr:.3f} m between the epochs, "
        f"{h_ep:.3f} m at them; attitude RMS {a_pr:.4f} / {a_ep:.4f} deg"
    )
    assert h_pr < 1.1 * h_ep + 0.01
    assert a_pr < 1.1 * a_ep + 1e-3
    sd_h = np.hypot(dense.sd_enu_m[:, 0], dense.sd_enu_m[:, 1])
    assert np.mean(h[pred] < 3.0 * sd_h[pred]) > 0.99
    # the rows join the next epoch: no jump at the epochs beyond the motion over one sample
    i = np.flatnonzero(ep)[50]
    step = np.linalg.norm(dense.r_eb_e[i] - dense.r_eb_e[i - 1])
    assert step < 0.01 * 25.0  # at most 25 m/s × 10 ms


def test_blocks_to_a_sink_and_decimation() -> None:
    sc, cfg, sol = _smoothed()
    blocks = []
    out = densify(sol, sc.imu, cfg, every=10, row_sink=blocks.append, block_epochs=50)
    assert out is sol and len(blocks) >= sol.n // 50
    t = np.concatenate([b.t_gps_s for b in blocks])
    assert np.all(np.diff(t) > 0)
    n_pred = sum(int((b.status == STATUS_PREDICTED).sum()) for b in blocks)
    assert 8 * (sol.n - 1) <= n_pred <= 10 * (sol.n - 1)  # 10 Hz from 100 Hz
    with pytest.raises(ValueError, match="store_covariance"):
        run = run_tc(sc.gobs, sc.nav, sc.imu, cfg, smoother=True)
        densify(run, sc.imu, cfg)
