"""TC on real receiver data: the Septentrio RINEX of ``../shared/data/matrtklib-static`` (static
antenna at a surveyed point, G+E+C+J, triple frequency) with an IMU simulated at rest there
(tactical grade), so the GNSS errors are the real ones — multipath, atmosphere residuals, the
receiver's clock — and the truth is the surveyed point.

Measured (``-s``): with Klobuchar TC and SPP share the ionospheric model's residual (a 2.3 m
north offset: hRMS 2.34 vs 2.35 m; the filter's sigma, 0.22 m, does not contain such a bias);
with the ionosphere-free combination TC halves SPP's error (0.20 vs 0.38 m hRMS).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tightnav.frames import ecef_to_enu, ecef_to_geodetic, geodetic_to_ecef
from tightnav.fusion.engine import STATUS_TC, initial_state_from_spp, run_tc
from tightnav.gnss.observables import ObservableOptions, build_observables
from tightnav.gnss.rinex.nav import read_nav
from tightnav.gnss.rinex.obs import read_obs
from tightnav.gnss.spp import SppOptions, solve_spp
from tightnav.imu.errors import filter_psds, preset
from tightnav.options import Options
from tightnav.sim.imu import simulate_imu
from tightnav.sim.trajectory import Start, Static, build_trajectory

pytestmark = [pytest.mark.shared]

LLH = (35.13469901, 136.97757549, 104.8626)  # rover_position.txt


def _hrms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))


@pytest.mark.parametrize("iono", ["klobuchar", "iono-free"])
def test_tc_on_real_septentrio_rinex(shared_data: Path, iono: str) -> None:
    d = shared_data / "matrtklib-static"
    obs = read_obs(d / "rover.obs")
    nav = read_nav([d / "base.nav"])
    truth = geodetic_to_ecef(np.radians(LLH[0]), np.radians(LLH[1]), LLH[2])
    t0 = float(obs.t_gps_s[0]) - 70.0
    start = Start(*LLH, heading_deg=30.0, speed_mps=0.0, t_gps_s=t0)
    traj = build_trajectory([Static(float(obs.t_gps_s[-1]) - t0 + 5.0)], start, rate_hz=100.0)
    model = preset("tactical")
    imu = simulate_imu(traj, model, seed=5, rate_hz=100.0)
    psd = filter_psds(model)
    systems = ("G", "E", "C", "J")
    oo = ObservableOptions(systems=systems, iono=iono)
    gobs = build_observables(obs, nav, oo)
    spp = solve_spp(gobs, nav, SppOptions(observables=oo), obs.header.approx_position_m)
    cfg = Options(gnss=oo).with_(
        gyro_noise_psd_rad2ps=float(psd["gyro_noise_psd_rad2ps"].max()),
        accel_noise_psd_m2ps3=float(psd["accel_noise_psd_m2ps3"].max()),
        gyro_bias_psd_rad2ps3=float(psd["gyro_bias_psd_rad2ps3"].max()),
        accel_bias_psd_m2ps5=float(psd["accel_bias_psd_m2ps5"].max()),
        init_gyro_bias_sd_radps=2 * np.radians(np.abs(model.gyro_bias_deg_h).max() / 3600),
        init_accel_bias_sd_mps2=2 * np.abs(model.accel_bias_mg).max() * 9.80665e-3,
        init_att_sd_rad=(np.radians(1.0), np.radians(1.0), np.radians(5.0)),
        pseudorange_sd_m=1.0,
        range_rate_sd_mps=0.05,
        elevation_weighting="sin2",
    )
    init = initial_state_from_spp(
        gobs, nav, imu, cfg.with_(alignment="given", attitude_deg=(0.0, 0.0, 30.0)), spp=spp
    )
    sol = run_tc(gobs, nav, imu, cfg, init=init)
    assert sol.n == 300 and np.all(sol.status == STATUS_TC) and not sol.clock_jumps
    L, lam, _ = ecef_to_geodetic(truth)
    e = ecef_to_enu(sol.r_eb_e - truth, L, lam)
    es = ecef_to_enu(spp.r_ea_e[spp.valid] - truth, L, lam)
    h_tc, h_spp = _hrms(e), _hrms(es)
    rr = float(np.sqrt(np.nanmean(sol.innov_rms_rr**2)))
    print(
        f"\n[figure] real Septentrio RINEX, {iono}: TC hRMS {h_tc:.3f} m, SPP {h_spp:.3f} m; "
        f"vRMS {np.sqrt(np.mean(e[:, 2] ** 2)):.3f} / {np.sqrt(np.mean(es[:, 2] ** 2)):.3f} m; "
        f"range-rate innovations RMS {rr:.2f}"
    )
    if iono == "iono-free":
        assert h_tc < 0.7 * h_spp
    else:  # the model residual is common to both
        assert h_tc <= h_spp + 0.05
