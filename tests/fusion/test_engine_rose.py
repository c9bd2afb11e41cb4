"""TC on the Spirent "rose" rover (../shared/data/spirent-rose): the simulator's real RINEX 3
(GPS + Galileo, no atmosphere), 3 m of white noise added to the pseudoranges and 0.1 m/s to the
range rates, and an IMU simulated from the 10 Hz PVA truth (tactical and industrial-MEMS
presets with all their errors). Asserted: TC horizontal RMS far below SPP's on the same noisy
data (measured 0.48–0.54 m vs 3.97 m), roll/pitch within a fraction of a degree and yaw within
a few degrees of the truth file after the first minute (2–5 m/s: yaw is weakly observable)."""

from __future__ import annotations

import numpy as np
import pytest

from tightnav.frames import C_e_enu, C_e_n, ecef_to_geodetic
from tightnav.fusion.engine import STATUS_TC, initial_state_from_spp, run_tc
from tightnav.gnss.observables import ObservableOptions, build_observables
from tightnav.gnss.rinex.nav import read_nav
from tightnav.gnss.rinex.obs import read_obs
from tightnav.gnss.spp import SppOptions, solve_spp
from tightnav.imu.errors import filter_psds, preset
from tightnav.options import Options
from tightnav.rotation import dcm_to_euler321
from tightnav.sim.imu import simulate_imu
from tightnav.sim.trajectory import trajectory_from_file

pytestmark = [pytest.mark.shared, pytest.mark.slow]

OO = ObservableOptions(systems=("G", "E"), iono="off", tropo="off")


@pytest.fixture(scope="module")
def rose(shared_data):
    d = shared_data / "spirent-rose"
    traj = trajectory_from_file(d / "Rover-dynamic_PVA_Spirent.csv")
    nav = read_nav([d / "RINEX_GN_Spirent.23N", d / "RINEX_EN_Spirent.23L"])
    obs = read_obs(d / "iono-none_tropo-none" / "Rover-dynamic_MO_Spirent.obs")
    gobs = build_observables(obs, nav, OO)
    rng = np.random.default_rng(7)
    gobs.pseudorange_raw_m = gobs.pseudorange_raw_m + 3.0 * rng.standard_normal(
        gobs.pseudorange_raw_m.shape
    )
    lam = 299_792_458.0 / gobs.freq_hz
    gobs.doppler_hz = gobs.doppler_hz + 0.1 / lam * rng.standard_normal(gobs.doppler_hz.shape)
    spp = solve_spp(gobs, nav, SppOptions(observables=OO, weighting="equal"))
    return traj, nav, gobs, spp


@pytest.mark.parametrize("grade", ["tactical", "industrial-mems"])
def test_tc_on_spirent_rose(rose, grade: str) -> None:
    traj, nav, gobs, spp = rose
    model = preset(grade)
    imu = simulate_imu(traj, model, seed=1, rate_hz=100.0)
    psd = filter_psds(model)
    cfg = Options(gnss=OO).with_(
        gyro_noise_psd_rad2ps=float(psd["gyro_noise_psd_rad2ps"][0]),
        accel_noise_psd_m2ps3=float(psd["accel_noise_psd_m2ps3"][0]),
        gyro_bias_psd_rad2ps3=float(psd["gyro_bias_psd_rad2ps3"][0]),
        accel_bias_psd_m2ps5=float(psd["accel_bias_psd_m2ps5"][0]),
        init_gyro_bias_sd_radps=2 * np.radians(np.abs(model.gyro_bias_deg_h).max() / 3600.0),
        init_accel_bias_sd_mps2=2 * np.abs(model.accel_bias_mg).max() * 9.80665e-3,
        init_att_sd_rad=(np.radians(2.0), np.radians(2.0), np.radians(5.0)),
        clock_phase_psd_m2ps=0.1,
        clock_freq_psd_m2ps3=0.1,
        pseudorange_sd_m=3.0,
        range_rate_sd_mps=0.1,
        elevation_weighting="equal",
    )
    init = initial_state_from_spp(gobs, nav, imu, cfg.with_(alignment="moving"), spp=spp)
    sol = run_tc(gobs, nav, imu, cfg, init=init)
    assert sol.n > 590 and np.all(sol.status == STATUS_TC)
    rt, _, _, Ct, _ = traj.evaluate(sol.t_gps_s)
    L, lam, _ = ecef_to_geodetic(rt[0])
    Ce = C_e_enu(L, lam)
    e = (sol.r_eb_e - rt) @ Ce.T
    h_tc = np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))
    ok = spp.valid
    es = (spp.r_ea_e[ok] - traj.evaluate(spp.t_gps_s[ok])[0]) @ Ce.T
    h_spp = np.sqrt(np.mean(es[:, 0] ** 2 + es[:, 1] ** 2))
    print(f"\n[figure] rose {grade}: TC horizontal RMS {h_tc:.3f} m, SPP {h_spp:.3f} m")
    assert h_tc < 0.3 * h_spp, (h_tc, h_spp)
    # attitude against the truth file (Euler angles w.r.t. NED at the true position)
    Lt, lt, _ = ecef_to_geodetic(rt)
    rpy_t = np.stack(dcm_to_euler321(C_e_n(Lt, lt) @ Ct), axis=1)
    d = np.degrees(np.mod(sol.rpy_rad - rpy_t + np.pi, 2 * np.pi) - np.pi)[60:]
    print(
        f"[figure] rose {grade}: roll/pitch/yaw error RMS "
        f"{np.round(np.sqrt(np.mean(d**2, axis=0)), 3)} deg"
    )
    assert np.abs(d[:, :2]).max() < 0.3, np.abs(d[:, :2]).max(axis=0)
    assert np.sqrt(np.mean(d[:, 2] ** 2)) < 1.5 and np.abs(d[:, 2]).max() < 4.0
