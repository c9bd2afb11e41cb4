"""GNSS measurement simulator: simulated RINEX read back and solved by SPP against the exact
truth the simulator made (receiver near Stuttgart, real Spirent broadcast ephemerides, GPS +
Galileo, 2023-01-08 10:00 GPS).

What is asserted and why:
- noise-free: SPP on the RINEX file (printed to 1 mm) is within 1 cm of the truth every epoch,
  clock within 5 mm, inter-system bias as simulated;
- with noise: the per-axis RMS of the SPP error is within 20 % of the value predicted from the
  noise put in and the actual geometry — for each epoch the covariance A Σ Aᵀ of SPP's weighted
  least squares, A = (HᵀWH)⁻¹HᵀW with SPP's own weights W and the simulated noise covariance Σ,
  averaged over the epochs (600 independent epochs: the RMS is known to ≈ 3 %);
- clock jumps of 1 ms appear in the pseudoranges and SPP's clock, not in the Doppler or the
  position; outages leave 0 or the N highest satellites; outliers sit on the chosen satellites.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tightnav.constants import C_MPS
from tightnav.errors import ConfigError
from tightnav.frames import C_e_enu, ecef_to_enu, geodetic_to_ecef
from tightnav.gnss import spp as spp_mod
from tightnav.gnss.observables import ObservableOptions, build_observables
from tightnav.gnss.rinex.nav import read_nav
from tightnav.gnss.rinex.obs import read_obs
from tightnav.gnss.spp import SppOptions, solve_spp
from tightnav.sim.gnss import (
    GnssSimConfig,
    Outage,
    Outlier,
    simulate_clock,
    simulate_gnss,
    write_rinex,
)
from tightnav.time import calendar_to_gps_seconds

SAMPLE = (
    Path(__file__).resolve().parents[2] / "src" / "tightnav" / "data" / "sample" / "spirent_rose"
)
L_B, LAMBDA_B, H_B = np.radians(48.78), np.radians(9.18), 320.0
R0 = np.asarray(geodetic_to_ecef(L_B, LAMBDA_B, H_B), dtype=np.float64)
T0 = float(calendar_to_gps_seconds(2023, 1, 8, 10, 0, 0.0))
N_EP = 600


@pytest.fixture(scope="module")
def nav():
    return read_nav([SAMPLE / "RINEX_GN_Spirent.23N", SAMPLE / "RINEX_EN_Spirent.23L"])


def trajectory(moving: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Static point, or a straight line at 20 m/s towards north-east (constant ECEF velocity)."""
    t = T0 + np.arange(float(N_EP))
    if not moving:
        return t, np.tile(R0, (N_EP, 1)), np.zeros((N_EP, 3))
    C = C_e_enu(L_B, LAMBDA_B)
    v = C.T @ np.array([14.0, 14.0, 0.5])
    return t, R0 + (t - T0)[:, None] * v, np.tile(v, (N_EP, 1))


def spp_from_file(path: Path, nav, systems=("G", "E"), fde=False):
    obs = read_obs(path)
    assert obs.warnings == []
    # mask below the simulator's 10°: SPP uses every simulated satellite
    oo = ObservableOptions(systems=systems, elevation_mask_deg=5.0)
    opt = SppOptions(observables=oo, fde=fde)
    gobs = build_observables(obs, nav, oo)
    return obs, solve_spp(gobs, nav, opt, r_approx_e=obs.header.approx_position_m), opt


def enu(d_e: np.ndarray) -> np.ndarray:
    return ecef_to_enu(d_e, L_B, LAMBDA_B)


# ------------------------------------------------------------------------------------------------
def test_noise_free_spp_within_1cm(nav, tmp_path: Path) -> None:
    t, r, v = trajectory(moving=True)
    cfg = GnssSimConfig(
        pseudorange_sd_m=0.0,
        doppler_sd_mps=0.0,
        carrier_phase_sd_cycles=0.0,
        cn0_sd_dbhz=0.0,
        isb_m={"E": 3.0},
        clock_bias_s=2e-4,
        clock_drift_sps=1e-7,
    )
    sim = simulate_gnss(nav, t, r, v, cfg)
    path = write_rinex(tmp_path / "clean.obs", sim)
    _, res, _ = spp_from_file(path, nav)
    assert np.all(res.valid) and np.all(res.num_sats == sim.tracked.sum(axis=1))
    err = np.linalg.norm(res.r_ea_e - sim.r_ea_e, axis=1)
    print(
        f"noise-free SPP: 3D error RMS {np.sqrt(np.mean(err**2)) * 1e3:.2f} mm, "
        f"max {err.max() * 1e3:.2f} mm"
    )
    assert err.max() < 0.01
    assert np.sqrt(np.mean(err**2)) < 0.0015
    # the solution time is the true reception time, the clock the simulated one
    np.testing.assert_allclose(res.t_gps_s, sim.t_true_gps_s, rtol=0, atol=2e-11 + 2.4e-7)
    assert np.max(np.abs(res.clock_m - sim.clock_bias_m)) < 0.005
    assert np.max(np.abs(res.isb_m["E"] - 3.0)) < 0.005
    # velocity: the light-time factor in both the simulator and SPP
    verr = np.linalg.norm(res.v_ea_e - sim.v_ea_e, axis=1)
    print(f"noise-free SPP velocity error max {verr.max() * 1e3:.3f} mm/s")
    assert verr.max() < 0.001  # measured 0.27 mm/s (up to 3 mm/s without the factor)
    assert np.max(np.abs(res.clock_drift_mps - sim.clock_drift_mps)) < 0.001


def test_second_frequency_iono_free_spp(nav, tmp_path: Path) -> None:
    """Noise-free GPS + Galileo with a second frequency (L2, E5b) and the Klobuchar ionosphere
    simulated: the receiver's iono-free combination removes it exactly, mm-level positions
    without any ionosphere model (and metres off with neither)."""
    t, r, v = trajectory(moving=True)
    cfg = GnssSimConfig(
        pseudorange_sd_m=0.0,
        doppler_sd_mps=0.0,
        carrier_phase=False,
        cn0_sd_dbhz=0.0,
        second_frequency=True,
    )
    sim = simulate_gnss(nav, t, r, v, cfg)
    assert sim.pseudorange2_m is not None
    path = write_rinex(tmp_path / "dual.obs", sim)
    obs = read_obs(path)
    assert "C2W" in obs.header.obs_types["G"] and "C7Q" in obs.header.obs_types["E"]
    errs = {}
    for iono in ("iono-free", "off"):
        oo = ObservableOptions(systems=("G", "E"), elevation_mask_deg=5.0, iono=iono)
        res = solve_spp(build_observables(obs, nav, oo), nav, SppOptions(observables=oo))
        errs[iono] = np.linalg.norm(res.r_ea_e - sim.r_ea_e, axis=1)
    print(
        f"noise-free iono-free SPP: 3D max {errs['iono-free'].max() * 1e3:.2f} mm "
        f"(no ionosphere correction: {errs['off'].mean():.2f} m)"
    )
    assert errs["iono-free"].max() < 0.01
    assert errs["off"].mean() > 1.0


def _expected_cov_enu(sim, res, opt: SppOptions) -> tuple[np.ndarray, np.ndarray]:
    """Per-epoch ENU position covariance and clock variance predicted for SPP's WLS."""
    systems = spp_mod.clock_systems(tuple(opt.observables.systems))
    C = C_e_enu(L_B, LAMBDA_B)
    cov = np.zeros((sim.n_epochs, 3, 3))
    var_clk = np.zeros(sim.n_epochs)
    sysl = sim.sats.astype("U1")
    for k in range(sim.n_epochs):
        m = sim.tracked[k]
        u = sim.u_as_e[k, m]
        onehot = (sysl[m][:, None] == np.array(systems)[None, :]).astype(float)
        H = np.hstack([-u, onehot])
        # SPP's own variance model (weights), evaluated at the true geometry
        var_w = spp_mod._code_variance(
            sim.el_rad[k, m], sysl[m], sim.iono_m[k, m], np.zeros(m.sum()), opt
        )
        W = np.diag(1.0 / var_w)
        A = np.linalg.solve(H.T @ W @ H, H.T @ W)
        sigma = np.diag(sim.pr_sd_m[k, m] ** 2 + 0.001**2 / 12.0)  # + print rounding
        P = A @ sigma @ A.T
        cov[k] = C @ P[:3, :3] @ C.T
        var_clk[k] = P[3, 3]
    return cov, var_clk


@pytest.mark.parametrize("moving", [False, True], ids=["static", "moving"])
@pytest.mark.parametrize("model", ["sin", "rtklib"])
def test_spp_error_rms_matches_noise_times_dop(nav, tmp_path: Path, moving: bool, model) -> None:
    t, r, v = trajectory(moving)
    cfg = GnssSimConfig(pseudorange_sd_m=0.8, noise_elevation_model=model, seed=7)
    sim = simulate_gnss(nav, t, r, v, cfg)
    path = write_rinex(tmp_path / "noisy.obs", sim)
    _, res, opt = spp_from_file(path, nav)
    # every epoch solved with every simulated satellite (a few may fail SPP's χ² test, whose
    # a-priori variances are not the simulated ones: they are kept, flagged 'chi2')
    assert np.isfinite(res.r_ea_e).all() and np.all(res.num_sats == sim.tracked.sum(axis=1))
    e = enu(res.r_ea_e - sim.r_ea_e)
    rms = np.sqrt(np.mean(e**2, axis=0))
    cov, var_clk = _expected_cov_enu(sim, res, opt)
    expected = np.sqrt(np.mean(np.diagonal(cov, axis1=1, axis2=2), axis=0))
    ratio = rms / expected
    clk_rms = np.sqrt(np.mean((res.clock_m - sim.clock_bias_m) ** 2))
    clk_ratio = clk_rms / np.sqrt(np.mean(var_clk))
    print(
        f"{model} moving={moving}: RMS E/N/U {np.round(rms, 3)} m, expected "
        f"{np.round(expected, 3)} m, ratio {np.round(ratio, 3)}; clock ratio {clk_ratio:.3f}"
    )
    assert np.all((ratio > 0.8) & (ratio < 1.2)), ratio
    assert 0.8 < clk_ratio < 1.2
    # the mean error is noise only (no bias in the model): |mean| < 4 σ/√N
    sd_mean = np.sqrt(np.mean(np.diagonal(cov, axis1=1, axis2=2), axis=0) / N_EP)
    assert np.all(np.abs(e.mean(axis=0)) < 4 * sd_mean)


def test_doppler_velocity_noise(nav, tmp_path: Path) -> None:
    """SPP velocity errors consistent with the Doppler noise put in (same sandwich as above,
    SPP's Doppler weights ∝ 1/(1 + 1/sin² el))."""
    t, r, v = trajectory(True)
    cfg = GnssSimConfig(doppler_sd_mps=0.05, seed=3)
    sim = simulate_gnss(nav, t, r, v, cfg)
    path = write_rinex(tmp_path / "dop.obs", sim)
    _, res, _ = spp_from_file(path, nav)
    C = C_e_enu(L_B, LAMBDA_B)
    var = np.zeros((sim.n_epochs, 3))
    for k in range(sim.n_epochs):
        m = sim.tracked[k]
        H = np.hstack([-sim.u_as_e[k, m], np.ones((m.sum(), 1))])
        s = np.sin(sim.el_rad[k, m])
        W = np.diag(1.0 / (1.0 + 1.0 / s**2))
        A = np.linalg.solve(H.T @ W @ H, H.T @ W)
        sig = (0.05 / s) ** 2 + (0.001 * C_MPS / sim.freq_hz[m]) ** 2 / 12.0
        P = A @ np.diag(sig) @ A.T
        var[k] = np.diag(C @ P[:3, :3] @ C.T)
    rms = np.sqrt(np.mean(enu(res.v_ea_e - sim.v_ea_e) ** 2, axis=0))
    ratio = rms / np.sqrt(var.mean(axis=0))
    print(f"velocity RMS E/N/U {np.round(rms, 4)} m/s, ratio {np.round(ratio, 3)}")
    assert np.all((ratio > 0.8) & (ratio < 1.2)), ratio


# ------------------------------------------------------------------------------------------------
def test_clock_jumps(nav, tmp_path: Path) -> None:
    t, r, v = trajectory(True)
    tj1, tj2 = T0 + 200.0, T0 + 401.0
    cfg = GnssSimConfig(pseudorange_sd_m=0.3, clock_jumps=((tj1, 1e-3), (tj2, -1e-3)), seed=5)
    sim = simulate_gnss(nav, t, r, v, cfg)
    path = write_rinex(tmp_path / "jumps.obs", sim)
    obs, res, _ = spp_from_file(path, nav)
    k1, k2 = int(np.searchsorted(t, tj1)), int(np.searchsorted(t, tj2))
    jump_m = C_MPS * 1e-3
    # in the RINEX pseudoranges: the epoch difference minus the geometric one is ±c·1 ms
    for k, sign in ((k1, 1.0), (k2, -1.0)):
        for s, sats in obs.sats.items():
            pr = obs.get(s, "C1C")
            dop = obs.get(s, "D1C")
            for j, sat in enumerate(sats):
                i = sim.sat_index(sat)
                if not (sim.tracked[k, i] and sim.tracked[k - 1, i]):
                    continue
                dp = pr[k, j] - pr[k - 1, j]
                dgeo = sim.range_m[k, i] - sim.range_m[k - 1, i]
                dclk = C_MPS * sim.clock_drift_sps[k - 1]
                assert abs(dp - dgeo - dclk - sign * jump_m) < 3.0, (sat, dp - dgeo)
    # Doppler: no jump — read back it is the jump-free model plus the noise put in (to 1 mHz)
    for s, sats in obs.sats.items():
        dop = obs.get(s, "D1C")
        for j, sat in enumerate(sats):
            i = sim.sat_index(sat)
            m = sim.tracked[:, i]
            model = -(
                sim.range_rate_mps[m, i]
                + C_MPS * (sim.clock_drift_sps[m] - sim.ddt_sv_sps[m, i])
                + sim.doppler_noise_mps[m, i]
            ) * (sim.freq_hz[i] / C_MPS)
            np.testing.assert_allclose(dop[m, j], model, rtol=0, atol=0.00051)
    # in SPP's clock, by c·1 ms on top of the drift (± noise), and not in its position
    dclk = np.diff(res.clock_m)
    drift_m = C_MPS * sim.clock_drift_sps[:-1] * np.diff(t)
    assert abs(dclk[k1 - 1] - drift_m[k1 - 1] - jump_m) < 5.0
    assert abs(dclk[k2 - 1] - drift_m[k2 - 1] + jump_m) < 5.0
    others = np.delete(np.abs(dclk - drift_m), [k1 - 1, k2 - 1])
    assert others.max() < 10.0
    np.testing.assert_allclose(res.clock_m, sim.clock_bias_m, rtol=0, atol=6.0)
    err = np.linalg.norm(res.r_ea_e - sim.r_ea_e, axis=1)
    assert err[[k1 - 1, k1, k2 - 1, k2]].max() < 4.0 * np.sqrt(np.mean(err**2))


def test_automatic_clock_steering() -> None:
    """A fast-drifting clock (1e-6 s/s) steered back by 1 ms whenever |bias| > 0.5 ms."""
    t = T0 + np.arange(3600.0)
    cfg = GnssSimConfig(
        clock_bias_s=0.0,
        clock_drift_sps=1e-6,
        clock_jump_threshold_s=5e-4,
        clock_phase_psd_m2ps=0.0,
        clock_freq_psd_m2ps3=0.0,
    )
    bias, drift, jumps = simulate_clock(t, cfg, np.random.default_rng(0))
    assert np.max(np.abs(bias)) <= 5e-4
    steps = np.diff(jumps)
    assert np.all(np.isin(np.round(steps / 1e-3), [0.0, -1.0]))
    n = int(np.count_nonzero(steps))
    assert n in (3, 4)  # 3.6 ms of drift in an hour, starting at 0 with a 0.5 ms threshold
    np.testing.assert_allclose(bias - jumps, 1e-6 * (t - T0), rtol=0, atol=2e-7)


def test_clock_process_statistics() -> None:
    """Increments of the two-state clock have the discrete covariance of the PSDs."""
    t = T0 + np.arange(200_001.0) * 0.5
    cfg = GnssSimConfig(clock_phase_psd_m2ps=0.01, clock_freq_psd_m2ps3=0.04, clock_drift_sps=0.0)
    bias, drift, _ = simulate_clock(t, cfg, np.random.default_rng(11))
    tau = 0.5
    wd = np.diff(drift) * C_MPS
    wb = (np.diff(bias) - drift[:-1] * tau) * C_MPS
    q22 = 0.04 * tau
    q11 = 0.01 * tau + 0.04 * tau**3 / 3
    q12 = 0.04 * tau**2 / 2
    n = wd.size
    assert np.var(wd) == pytest.approx(q22, rel=4 * np.sqrt(2 / n))
    assert np.var(wb) == pytest.approx(q11, rel=4 * np.sqrt(2 / n))
    assert np.mean(wb * wd) == pytest.approx(q12, abs=4 * np.sqrt(q11 * q22 / n))


# ------------------------------------------------------------------------------------------------
def test_outages(nav, tmp_path: Path) -> None:
    t, r, v = trajectory(False)
    cfg = GnssSimConfig(outages=(Outage(T0 + 100, T0 + 119, 0), (T0 + 300, T0 + 329, 4)), seed=2)
    sim = simulate_gnss(nav, t, r, v, cfg)
    path = write_rinex(tmp_path / "outage.obs", sim)
    obs = read_obs(path)
    assert obs.n_epochs == N_EP  # epochs without satellites are still written
    n_read = sum(np.isfinite(obs.get(s, "C1C")).sum(axis=1) for s in obs.sats)
    w0 = (t >= T0 + 100) & (t <= T0 + 119)
    w4 = (t >= T0 + 300) & (t <= T0 + 329)
    assert np.all(n_read[w0] == 0) and w0.sum() == 20
    assert np.all(n_read[w4] == 4) and w4.sum() == 30
    assert np.all(n_read[~(w0 | w4)] == sim.above_mask[~(w0 | w4)].sum(axis=1))
    assert n_read[~(w0 | w4)].min() >= 10
    # the 4 kept are the 4 highest
    for k in np.flatnonzero(w4):
        el = np.where(sim.above_mask[k], sim.el_rad[k], -np.inf)
        top = set(np.argsort(-el)[:4].tolist())
        assert set(np.flatnonzero(sim.tracked[k]).tolist()) == top
    # carrier phase restarts after the full outage with the loss-of-lock flag
    k_after = int(np.flatnonzero(w0)[-1]) + 1
    for s in obs.sats:
        j = obs.header.obs_types[s].index("L1C")
        lli = obs.lli[s][k_after, :, j]
        has = np.isfinite(obs.values[s][k_after, :, j])
        assert np.all(lli[has] & 1)
    # SPP: no solution in the full outage, and 4 satellites of one system are enough for GPS
    _, res, _ = spp_from_file(path, nav)
    assert not res.valid[w0].any()
    assert res.valid[~(w0 | w4)].all()


def test_outliers_on_chosen_satellites(nav, tmp_path: Path) -> None:
    t, r, v = trajectory(False)
    a, b = T0 + 50.0, T0 + 80.0
    cfg = GnssSimConfig(
        pseudorange_sd_m=0.3,
        outliers=(Outlier("G13", a, b, 80.0), ("E05", T0 + 400, T0 + 409, -60.0)),
        seed=4,
    )
    sim = simulate_gnss(nav, t, r, v, cfg)
    path = write_rinex(tmp_path / "outliers.obs", sim)
    obs = read_obs(path)
    # read-back pseudorange minus the error-free model: exactly noise + outlier (to the 1 mm print)
    for s in obs.sats:
        pr = obs.get(s, "C1C")
        for j, sat in enumerate(obs.sats[s]):
            i = sim.sat_index(sat)
            m = sim.tracked[:, i]
            model = (
                sim.range_m[m, i]
                + sim.clock_bias_m[m]
                - C_MPS * sim.dt_sv_s[m, i]
                + sim.iono_m[m, i]
                + sim.tropo_m[m, i]
            )
            resid = pr[m, j] - model
            np.testing.assert_allclose(
                resid, sim.pr_noise_m[m, i] + sim.outlier_m[m, i], rtol=0, atol=0.0006
            )
    i13, i05 = sim.sat_index("G13"), sim.sat_index("E05")
    win = (t >= a) & (t <= b)
    assert np.all(sim.outlier_m[win, i13] == 80.0) and sim.outlier_m[~win, i13].sum() == 0
    assert np.count_nonzero(sim.outlier_m) == win.sum() + 10
    assert np.all(sim.outlier_m[(t >= T0 + 400) & (t <= T0 + 409), i05] == -60.0)
    # SPP's fault detection finds them
    _, res, _ = spp_from_file(path, nav, fde=True)
    excl = [("G13" in res.excluded[k]) for k in np.flatnonzero(win)]
    assert np.mean(excl) > 0.95
    err = np.linalg.norm(res.r_ea_e - sim.r_ea_e, axis=1)
    assert err[win].max() < 5.0


def test_random_outlier_fraction(nav) -> None:
    t, r, v = trajectory(False)
    cfg = GnssSimConfig(outlier_fraction=0.02, outlier_range_m=(20.0, 100.0), seed=9)
    sim = simulate_gnss(nav, t, r, v, cfg)
    n = int(sim.tracked.sum())
    hit = sim.outlier_m != 0
    assert not (hit & ~sim.tracked).any()
    frac = hit.sum() / n
    assert abs(frac - 0.02) < 4 * np.sqrt(0.02 * 0.98 / n)
    mag = np.abs(sim.outlier_m[hit])
    assert mag.min() >= 20.0 and mag.max() <= 100.0
    assert 0.4 < np.mean(sim.outlier_m[hit] > 0) < 0.6


def test_carrier_phase_code_minus_carrier(nav) -> None:
    """Noise-free: λΦ − P + 2I is constant on every arc (the ionosphere diverges code and phase)."""
    t, r, v = trajectory(True)
    cfg = GnssSimConfig(
        pseudorange_sd_m=0,
        doppler_sd_mps=0,
        carrier_phase_sd_cycles=0,
        cn0_sd_dbhz=0,
        clock_phase_psd_m2ps=0.0,  # a clock with white phase noise has no Doppler counterpart
        clock_freq_psd_m2ps3=0.0,
    )
    sim = simulate_gnss(nav, t, r, v, cfg)
    lam = C_MPS / sim.freq_hz
    cmc = lam * sim.carrier_phase_cycles - sim.pseudorange_m + 2 * sim.iono_m
    spread = np.nanmax(cmc, axis=0) - np.nanmin(cmc, axis=0)
    assert spread.max() < 1e-5
    assert sim.iono_m[sim.tracked].min() > 0.5  # Klobuchar on: the test is not empty
    # Doppler is the rate of the phase: −D ≈ dΦ/dt (to the change of rate over 1 s)
    dphi = np.diff(sim.carrier_phase_cycles, axis=0)
    dmean = -(sim.doppler_hz[1:] + sim.doppler_hz[:-1]) / 2
    assert np.nanmax(np.abs(dphi - dmean)) < 0.05


def test_config_errors() -> None:
    with pytest.raises(ConfigError, match="systems"):
        GnssSimConfig(systems=("X",))
    with pytest.raises(ConfigError, match="noise_elevation_model"):
        GnssSimConfig(noise_elevation_model="cos")
    with pytest.raises(ConfigError, match="outage"):
        GnssSimConfig(outages=((10.0, 5.0, 0),))
    with pytest.raises(ConfigError, match="outlier_fraction"):
        GnssSimConfig(outlier_fraction=2.0)


def test_clock_offset_in_epoch_lines(nav, tmp_path: Path) -> None:
    t, r, v = trajectory(False)
    sim = simulate_gnss(nav, t[:20], r[:20], v[:20], GnssSimConfig(seed=1))
    obs = read_obs(write_rinex(tmp_path / "clk.obs", sim, clock_offset=True))
    np.testing.assert_allclose(obs.clock_offset_s, sim.clock_bias_s, rtol=0, atol=5.1e-13)
    obs = read_obs(write_rinex(tmp_path / "noclk.obs", sim))
    assert np.isnan(obs.clock_offset_s).all()


# ------------------------------------------------------------------------------------------------
@pytest.mark.shared
@pytest.mark.parametrize(
    "systems", [("G", "E", "C", "J", "R"), ("C",), ("R",), ("G", "J")], ids="".join
)
def test_multi_gnss_noise_free(shared_data: Path, tmp_path: Path, systems) -> None:
    """All five systems of a real mixed navigation file (MatRTKLIB, Nagoya, 2024-06-24):
    BeiDou GEO/IGSO/MEO with B1I codes, GLONASS FDMA channels, QZSS on the GPS clock —
    noise-free SPP on the written RINEX within 1 cm, clock within 5 mm."""
    nav_m = read_nav(shared_data / "matrtklib-static" / "base.nav")
    L, lam = np.radians(35.13469901), np.radians(136.97757549)
    r0 = np.asarray(geodetic_to_ecef(L, lam, 104.8626))
    t = float(calendar_to_gps_seconds(2024, 6, 24, 8, 30, 0.0)) + np.arange(300.0)
    cfg = GnssSimConfig(
        systems=systems,
        pseudorange_sd_m=0.0,
        doppler_sd_mps=0.0,
        carrier_phase_sd_cycles=0.0,
        cn0_sd_dbhz=0.0,
    )
    sim = simulate_gnss(nav_m, t, r0, None, cfg)
    path = write_rinex(tmp_path / "multi.obs", sim)
    obs = read_obs(path)
    if "C" in systems:
        assert obs.header.obs_types["C"] == ["C2I", "L2I", "D2I", "S2I"]
    if "R" in systems:
        assert set(obs.header.glonass_slots) == set(obs.sats["R"])
    oo = ObservableOptions(systems=systems, elevation_mask_deg=5.0)
    gobs = build_observables(obs, nav_m, oo)
    assert gobs.skipped == {}
    res = solve_spp(
        gobs, nav_m, SppOptions(observables=oo, fde=False), obs.header.approx_position_m
    )
    assert np.all(res.valid) and np.all(res.num_sats == sim.tracked.sum(axis=1))
    err = np.linalg.norm(res.r_ea_e - sim.r_ea_e, axis=1)
    assert err.max() < 0.01
    assert np.max(np.abs(res.clock_m - sim.clock_bias_m)) < 0.005


def test_without_carrier_phase(nav, tmp_path: Path) -> None:
    t, r, v = trajectory(False)
    sim = simulate_gnss(nav, t[:10], r[:10], v[:10], GnssSimConfig(carrier_phase=False))
    obs = read_obs(write_rinex(tmp_path / "nophase.obs", sim))
    assert obs.header.obs_types == {"G": ["C1C", "D1C", "S1C"], "E": ["C1C", "D1C", "S1C"]}
    # signal strength indicator from C/N0 (RINEX: 6 dB steps, 9 from 54 dB-Hz)
    cn0 = obs.get("G", "S1C")
    j = obs.header.obs_types["G"].index("S1C")
    ok = np.isfinite(cn0)
    np.testing.assert_array_equal(obs.ssi["G"][:, :, j][ok], np.clip(cn0[ok] // 6, 1, 9))


# -- carrier phase of a static pair, two frequencies, cycle slips ---------------------------------
def _static_pair(nav, **kw):
    """A receiver at R0 and one 3.6 km away (own clock and seed), the same epochs."""
    t = T0 + np.arange(300.0)
    r_b = R0 + C_e_enu(L_B, LAMBDA_B).T @ np.array([-2000.0, 3000.0, 15.0])
    cfg = GnssSimConfig(second_frequency=True, **kw)
    rover = simulate_gnss(nav, t, R0, None, cfg)
    base_cfg = GnssSimConfig(
        second_frequency=True, clock_bias_s=-2.5e-4, clock_drift_sps=-3e-8,
        **{**kw, "seed": 11, "slips": (), "slip_rate_per_s": 0.0},
    )  # fmt: skip
    return rover, simulate_gnss(nav, t, r_b, None, base_cfg)


def _dd(rover, base, f):  # noqa: ANN001, ANN202 - test helper
    """Double differences (E, S-1) of f(sim, columns) over the GPS satellites common to both,
    against the first; and the wavelengths."""
    common = [s for s in rover.sats if s in set(base.sats) and s.startswith("G")]
    ia = [rover.sat_index(s) for s in common]
    ib = [base.sat_index(s) for s in common]
    sd = f(rover, ia) - f(base, ib)
    return sd[:, 1:] - sd[:, :1]


@pytest.mark.parametrize("noise", [False, True])
def test_static_pair_dd_phase_is_dd_range_plus_integer(nav, noise: bool) -> None:
    """Without atmosphere, the double-differenced carrier phase of two static receivers is the
    double-differenced geometric range over λ plus the integer double-differenced ambiguity:
    to 1e-4 cycle noise-free (the satellite clocks at the two transmit times, µs apart, leave
    µm), with noise a residual of σ·√4 (four phases per double difference, sin(el) model)."""
    sd = 0.0158 if noise else 0.0
    rover, base = _static_pair(
        nav, iono="off", tropo="off", carrier_phase_sd_cycles=sd, noise_elevation_model="none"
    )
    for band in (1, 2):
        freq = "freq_hz" if band == 1 else "freq2_hz"
        phase = "carrier_phase_cycles" if band == 1 else "carrier_phase2_cycles"
        amb = "ambiguity_cycles" if band == 1 else "ambiguity2_cycles"

        def resid(s, c, phase=phase, freq=freq, amb=amb):  # noqa: ANN001, ANN202
            lam = C_MPS / getattr(s, freq)[c]
            return getattr(s, phase)[:, c] - s.range_m[:, c] / lam - getattr(s, amb)[:, c]

        res = _dd(rover, base, resid)
        ok = np.isfinite(res)
        assert ok.sum() > 1000
        dd_amb = _dd(rover, base, lambda s, c, amb=amb: getattr(s, amb)[:, c])
        assert np.all(dd_amb[ok] == np.round(dd_amb[ok]))  # integers
        if noise:
            assert np.std(res[ok]) == pytest.approx(2 * sd, rel=0.1)
        else:
            assert np.max(np.abs(res[ok])) < 1e-4


def test_second_frequency_phase_ionosphere_sign_and_scaling(nav) -> None:
    """Noise-free with Klobuchar: the geometry-free phase λ₁(Φ₁−N₁) − λ₂(Φ₂−N₂) is (γ−1)·I
    (the phase is advanced by I on L1 and by γI on L2, γ = (f₁/f₂)²) and the geometry-free
    code P₂ − P₁ is (γ−1)·(I + c·TGD) (the group delay of the broadcast clock)."""
    rover, _ = _static_pair(nav, carrier_phase_sd_cycles=0.0, pseudorange_sd_m=0.0)
    lam1, lam2 = C_MPS / rover.freq_hz, C_MPS / rover.freq2_hz
    gamma = (rover.freq_hz / rover.freq2_hz) ** 2
    gf = lam1 * (rover.carrier_phase_cycles - rover.ambiguity_cycles) - lam2 * (
        rover.carrier_phase2_cycles - rover.ambiguity2_cycles
    )
    ok = np.isfinite(gf)
    assert ok.sum() > 1000 and rover.iono_m[ok].min() > 0.5
    np.testing.assert_allclose(gf[ok], ((gamma - 1) * rover.iono_m)[ok], atol=1e-5)
    # the receivers' Galileo second frequency is E5b, GPS's L2
    assert {round(f / 1e6, 3) for f in rover.freq2_hz} == {1227.6, 1207.14}


def test_cycle_slips_flagged_and_unflagged(nav, tmp_path: Path) -> None:
    """Given slips jump the phase by their cycles from the first epoch at or after their time,
    LLI bit 0 only where flagged; random slips at their rate, about half flagged; all of them
    in ``slip_log`` and ``ambiguity_cycles``; the RINEX file carries the LLI."""
    t0 = T0 + 100.0
    slips = [("G05", t0, 7, False), ("G13", t0 + 50, -3, True), ("G05", t0 + 20, 4, True, 2)]
    kw = dict(carrier_phase_sd_cycles=0.0, slips=slips)
    rover, _ = _static_pair(nav, **kw)
    clean, _ = _static_pair(nav, carrier_phase_sd_cycles=0.0)
    j5, j13 = rover.sat_index("G05"), rover.sat_index("G13")
    k = int(np.searchsorted(rover.t_gps_s, t0))
    d1 = rover.carrier_phase_cycles - clean.carrier_phase_cycles
    d2 = rover.carrier_phase2_cycles - clean.carrier_phase2_cycles
    np.testing.assert_array_equal(d1[:k, j5], 0.0)
    np.testing.assert_allclose(d1[k:, j5], 7.0, atol=1e-6)
    np.testing.assert_allclose(d1[k + 50 :, j13], -3.0, atol=1e-6)
    np.testing.assert_allclose(d2[k + 20 :, j5], 4.0, atol=1e-6)
    np.testing.assert_allclose(d2[: k + 20, j5], 0.0, atol=1e-6)
    assert rover.lli[k, j5] == 0 and rover.lli[k + 50, j13] == 1 and rover.lli2[k + 20, j5] == 1
    assert rover.lli2[k, j5] == 0 and rover.lli[k + 20, j5] == 0
    np.testing.assert_allclose(rover.ambiguity_cycles - clean.ambiguity_cycles, d1, atol=1e-6)
    assert [(s.sat, s.cycles, s.flagged, s.band) for s in rover.slip_log] == [
        ("G05", 7, False, 1), ("G05", 4, True, 2), ("G13", -3, True, 1),
    ]  # fmt: skip
    obs = read_obs(write_rinex(tmp_path / "slips.obs", rover))
    types, sats = list(obs.header.obs_types["G"]), list(obs.sats["G"])
    assert obs.lli["G"][k + 50, sats.index("G13"), types.index("L1C")] & 1
    assert obs.lli["G"][k + 20, sats.index("G05"), types.index("L2W")] & 1
    assert obs.lli["G"][k, sats.index("G05"), types.index("L1C")] == 0
    # random slips: Poisson count of rate × tracked satellite-seconds on each frequency
    rate = 1.0 / 300.0
    rnd, _ = _static_pair(nav, carrier_phase_sd_cycles=0.0, slip_rate_per_s=rate, seed=3)
    expect = rate * 2 * (rnd.tracked.sum() - rnd.tracked.shape[1])
    n = len(rnd.slip_log)
    assert abs(n - expect) < 4 * np.sqrt(expect)
    flagged = sum(s.flagged for s in rnd.slip_log)
    assert 0.2 * n < flagged < 0.8 * n
    assert all(1 <= abs(s.cycles) <= 10 for s in rnd.slip_log)
    with pytest.raises(ConfigError, match="band 2"):
        GnssSimConfig(slips=[("G05", t0, 1, True, 2)])
