"""TC on real receiver data: the Septentrio RINEX of ``../shared/data/matrtklib-static`` (static
antenna at a surveyed point, G+E+C+J, triple frequency) with an IMU simulated at rest there
(tactical grade), so the GNSS errors are the real ones — multipath, atmosphere residuals, the
receiver's clock — and the truth is the surveyed point.

The same on the base receiver (``base.obs``, about 1 m away, truth ``base_position.txt``). The
figures (errors, mean error, reported sigmas, share inside 2DRMS, NEES) print with ``-s``.
"""

from __future__ import annotations

import functools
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


def _station_llh(d: Path, station: str) -> tuple[float, float, float]:
    """The surveyed point of ``station``: ``rover_position.txt`` / ``base_position.txt``
    (lat deg, lon deg, h m)."""
    lat, lon, h = (float(x) for x in (d / f"{station}_position.txt").read_text().split()[:3])
    return lat, lon, h


def _hrms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))


@functools.cache
def _tc_on_station(d: Path, station: str, iono: str, iono_factor: float = 0.0) -> dict[str, float]:
    """TC on the real RINEX of ``station`` with an IMU simulated at rest at its surveyed point;
    the errors against that point and the reported sigmas (printed). ``iono_factor``:
    ``filter.iono_residual_sd_factor`` (the broadcast ionosphere's error as states)."""
    llh = _station_llh(d, station)
    if station == "rover":
        assert llh == LLH
    obs = read_obs(d / f"{station}.obs")
    nav = read_nav([d / "base.nav"])
    truth = geodetic_to_ecef(np.radians(llh[0]), np.radians(llh[1]), llh[2])
    t0 = float(obs.t_gps_s[0]) - 70.0
    start = Start(*llh, heading_deg=30.0, speed_mps=0.0, t_gps_s=t0)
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
        iono_residual_sd_factor=iono_factor,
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
    pr = float(np.sqrt(np.nanmean(sol.innov_rms_pr**2)))
    # the reported sigmas against the actual errors (the surveyed point)
    sd = sol.sd_enu_m
    inside = float(np.mean(np.hypot(e[:, 0], e[:, 1]) <= 2.0 * np.hypot(sd[:, 0], sd[:, 1])))
    nees = float(np.mean(np.sum((e / sd) ** 2, axis=1)))
    mean_e = e.mean(axis=0)
    print(
        f"\n[figure] real Septentrio RINEX, {station}, {iono} (iono states {iono_factor}): "
        f"TC hRMS {h_tc:.3f} m, SPP "
        f"{h_spp:.3f} m; vRMS {np.sqrt(np.mean(e[:, 2] ** 2)):.3f} / "
        f"{np.sqrt(np.mean(es[:, 2] ** 2)):.3f} m; mean error E/N/U {mean_e[0]:+.2f} "
        f"{mean_e[1]:+.2f} {mean_e[2]:+.2f} m; reported sd E/N/U (median) "
        f"{' '.join(f'{x:.2f}' for x in np.median(sd, axis=0))} m; inside 2DRMS "
        f"{inside:.1%}; position NEES {nees:.1f} (3); innovations RMS pr {pr:.2f} rr {rr:.2f}"
    )
    return {"h_tc": h_tc, "h_spp": h_spp, "inside": inside, "nees": nees}


@pytest.mark.parametrize("station", ["rover", "base"])
@pytest.mark.parametrize("iono", ["klobuchar", "iono-free"])
def test_tc_on_real_septentrio_rinex(shared_data: Path, iono: str, station: str) -> None:
    """TC is never worse than SPP (the errors common to both — the broadcast ionosphere's
    residual, the base's 0.65 m east offset in the iono-free combination, site multipath —
    stay); where SPP's error is noise (the rover, iono-free) TC removes most of it; with the
    ionosphere-free combination the reported sigmas contain the error (≥ 95 % inside 2DRMS)."""
    f = _tc_on_station(shared_data / "matrtklib-static", station, iono)
    assert f["h_tc"] <= f["h_spp"] + 0.05
    if iono == "iono-free":
        assert f["inside"] >= 0.95
        if station == "rover":
            assert f["h_tc"] < 0.7 * f["h_spp"]


@pytest.mark.parametrize("station", ["rover", "base"])
def test_tc_sigma_covers_the_klobuchar_residual_with_iono_states(
    shared_data: Path, station: str
) -> None:
    """With Klobuchar the TC's R alone treats the broadcast ionosphere's residual (a 2.3 m north
    offset over these 5 minutes) as white noise: the sigma shrinks to 0.2 m around a biased
    position (0 % inside 2DRMS, NEES above 200). With the residual as one Gauss-Markov state per
    satellite (``filter.iono_residual_sd_factor = 0.5``, RTKLIB's broadcast-iono error) the
    sigmas cover the error (inside 2DRMS, NEES near 3) and the position stays SPP's."""
    d = shared_data / "matrtklib-static"
    white = _tc_on_station(d, station, "klobuchar")
    assert white["inside"] < 0.1 and white["nees"] > 50.0  # the gap the states close
    f = _tc_on_station(d, station, "klobuchar", 0.5)
    assert f["inside"] >= 0.95 and 1.0 < f["nees"] < 6.0
    assert f["h_tc"] <= f["h_spp"] + 0.1
