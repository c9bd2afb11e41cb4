"""RTS smoothing of the forward pass (``smoother=True`` of :func:`run_tc` / :func:`run_lc`).

The simulated 5-minute MEMS drive of ``test_engine_lc.py`` (helpers copied). Asserted:

- smoothed TC horizontal RMS well below the forward TC on the same run (measured 0.28 m
  against 0.52 m; LC 0.29 m against 0.52 m), smoothed sigmas never above the forward ones, and
  the smoothed errors consistent with them (NEES of position, velocity, attitude: measured means
  2.2, 2.7, 5.9 for 3 degrees of freedom);
- the smoother bridges a 60 s partial outage (maximum horizontal error in it: forward TC 6.2 m,
  smoothed 0.39 m; the coasting LC 5.1 m → 0.45 m);
- the smoothed gyro biases at the first epoch are the converged ones (forward: still 0);
- the stored epoch transition Φ (product of the sub-step Φs) is the one of the covariance
  propagation: ``P⁻ − Φ P⁺ Φᵀ`` is the accumulated process noise.
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np

from tightnav.frames import C_e_enu, C_e_n, ecef_to_geodetic
from tightnav.fusion.engine import TcFilter, initial_state_from_spp, lc_spp_options, run_lc, run_tc
from tightnav.fusion.states import FilterConfig
from tightnav.gnss.observables import ObservableOptions, build_observables
from tightnav.gnss.rinex.nav import read_nav
from tightnav.gnss.rinex.obs import read_obs
from tightnav.gnss.spp import solve_spp
from tightnav.imu.errors import filter_psds, preset
from tightnav.rotation import euler321_to_dcm, log_so3
from tightnav.sim.gnss import GnssSimConfig, Outage, simulate_gnss, write_rinex
from tightnav.sim.imu import simulate_imu
from tightnav.sim.trajectory import Accelerate, Start, Straight, Turn, build_trajectory
from tightnav.time import calendar_to_gps_seconds

SAMPLE = (
    Path(__file__).resolve().parents[2] / "src" / "tightnav" / "data" / "sample" / "spirent_rose"
)
T0 = float(calendar_to_gps_seconds(2023, 1, 8, 10, 0, 0.0))
LEVER = np.array([0.5, 0.2, -1.0])
SYSTEMS = ("G", "E")
OO = ObservableOptions(systems=SYSTEMS)
CHI2_3_999 = 16.266
OUTAGE = (T0 + 150.0, T0 + 209.0)  # tags with only the 2 highest satellites


@cache
def _nav():
    return read_nav([SAMPLE / "RINEX_GN_Spirent.23N", SAMPLE / "RINEX_EN_Spirent.23L"])


@cache
def _trajectory():
    segs = [
        Straight(40),
        Turn(20, 90, bank_deg=5),
        Straight(40),
        Accelerate(10, 5),
        Turn(30, -180, bank_deg=-5),
        Straight(60),
        Turn(20, 90),
        Straight(40),
        Accelerate(10, -5),
        Straight(30),
    ]
    start = Start(48.78, 9.18, 320.0, heading_deg=45.0, speed_mps=15.0, t_gps_s=T0)
    return build_trajectory(segs, start, rate_hz=100.0)


def _model():
    """Industrial MEMS with the errors the 17 states model (biases, noise)."""
    return replace(
        preset("industrial-mems"),
        gyro_scale_ppm=0.0,
        accel_scale_ppm=0.0,
        gyro_misalignment_rad=0.0,
        accel_misalignment_rad=0.0,
    )


@cache
def _imu():
    return simulate_imu(_trajectory(), _model(), seed=3, rate_hz=100.0)


@cache
def _gnss(outage: bool = False):
    """Simulated RINEX read back: (gobs, spp, sim)."""
    traj = _trajectory()
    tg = T0 + np.arange(2.0, traj.duration_s - 1.0)
    r, v, _, C, w = traj.evaluate(tg)
    r_a = r + np.einsum("nij,j->ni", C, LEVER)
    v_a = v + np.einsum("nij,nj->ni", C, np.cross(w, LEVER))
    cfg = GnssSimConfig(
        systems=SYSTEMS,
        pseudorange_sd_m=3.0,
        doppler_sd_mps=0.1,
        noise_elevation_model="none",
        carrier_phase=False,
        outages=(Outage(*OUTAGE, 2),) if outage else (),
        seed=4,
    )
    sim = simulate_gnss(_nav(), tg, r_a, v_a, cfg)
    with tempfile.TemporaryDirectory() as d:
        obs = read_obs(write_rinex(Path(d) / "sim.obs", sim))
    gobs = build_observables(obs, _nav(), OO)
    spp = solve_spp(gobs, _nav(), lc_spp_options(_config(), OO))
    return gobs, spp, sim


def _config(method: str = "kf", **kw) -> FilterConfig:
    psd = filter_psds(_model())
    base = dict(
        gyro_noise_psd_rad2ps=float(psd["gyro_noise_psd_rad2ps"][0]),
        accel_noise_psd_m2ps3=float(psd["accel_noise_psd_m2ps3"][0]),
        gyro_bias_psd_rad2ps3=float(psd["gyro_bias_psd_rad2ps3"][0]),
        accel_bias_psd_m2ps5=float(psd["accel_bias_psd_m2ps5"][0]),
        init_gyro_bias_sd_radps=np.radians(100.0 / 3600.0),
        init_accel_bias_sd_mps2=5e-3 * 9.80665,
        init_att_sd_rad=(np.radians(1.0), np.radians(1.0), np.radians(2.0)),
        init_pos_sd_m=5.0,
        init_vel_sd_mps=0.2,
        clock_phase_psd_m2ps=0.1,
        clock_freq_psd_m2ps3=0.1,
        pseudorange_sd_m=3.0,
        range_rate_sd_mps=0.1,
        elevation_weighting="equal",
        lever_arm_m=tuple(LEVER),
        systems=SYSTEMS,
        method=method,
    )
    base.update(kw)
    return FilterConfig(**base)


@cache
def _run(mode: str, method: str = "kf", outage: bool = False):
    gobs, spp, _ = _gnss(outage)
    if mode == "lc":
        return run_lc(
            gobs, _nav(), _imu(), _config(method), options=OO, spp=spp, store_covariance=True,
            spp_options=lc_spp_options(_config(), OO),
        )  # fmt: skip
    return run_tc(gobs, _nav(), _imu(), _config(method), options=OO, store_covariance=True)


def _enu():
    L, lam, _ = ecef_to_geodetic(_trajectory().r_eb_e[0])
    return C_e_enu(L, lam)


def _errors(sol):
    """ECEF position, velocity, attitude errors (estimate − truth) at the solution times."""
    rt, vt, _, Ct, _ = _trajectory().evaluate(sol.t_gps_s)
    L, lam, _ = ecef_to_geodetic(sol.r_eb_e)
    C_est = np.swapaxes(C_e_n(L, lam), 1, 2) @ euler321_to_dcm(*sol.rpy_rad.T)
    return sol.r_eb_e - rt, sol.v_eb_e - vt, log_so3(C_est @ np.swapaxes(Ct, 1, 2))


def _horizontal(e_pos):
    e = e_pos @ _enu().T
    return np.hypot(e[:, 0], e[:, 1])


def _rms(x):
    return float(np.sqrt(np.mean(x**2)))


@cache
def _pair(mode: str, outage: bool = False):
    """(forward, smoothed) solutions of one run."""
    gobs, spp, _ = _gnss(outage)
    run = run_tc if mode == "tc" else run_lc
    kw = {"spp": spp, "spp_options": lc_spp_options(_config(), OO)} if mode == "lc" else {}
    fw = run(gobs, _nav(), _imu(), _config(), options=OO, store_covariance=True, **kw)
    sm = run(
        gobs, _nav(), _imu(), _config(), options=OO, store_covariance=True, smoother=True, **kw
    )
    return fw, sm


def _nees(err, P):
    return np.einsum("ni,nij,nj->n", err, np.linalg.inv(P), err)


def test_smoothed_tc_beats_forward_and_is_consistent() -> None:
    fw, sm = _pair("tc")
    assert sm.smoothed and not fw.smoothed
    assert sm.n == fw.n and np.array_equal(sm.status, fw.status)
    np.testing.assert_array_equal(sm.t_gps_s, fw.t_gps_s)
    h_fw = _rms(_horizontal(_errors(fw)[0]))
    h_sm = _rms(_horizontal(_errors(sm)[0]))
    print(f"horizontal RMS: forward TC {h_fw:.3f} m, smoothed {h_sm:.3f} m")
    assert h_sm < 0.7 * h_fw, (h_sm, h_fw)  # measured 0.28 vs 0.52
    # P^s ≤ P⁺: no smoothed sigma above the forward one; the last epoch is the forward one
    assert np.all(sm.sd_enu_m <= fw.sd_enu_m + 1e-9)
    assert np.all(sm.sd_rpy_rad <= fw.sd_rpy_rad + 1e-12)
    np.testing.assert_allclose(sm.r_eb_e[-1], fw.r_eb_e[-1], atol=1e-9)
    np.testing.assert_allclose(sm.sd_enu_m[-1], fw.sd_enu_m[-1], rtol=1e-9)
    # the early epochs gain most: sigma at the start much smaller than the forward one
    assert np.all(sm.sd_enu_m[0] < 0.3 * fw.sd_enu_m[0])
    e_pos, e_vel, e_att = _errors(sm)
    skip = slice(30, None)
    for err, blk in ((e_pos, slice(6, 9)), (e_vel, slice(3, 6)), (e_att, slice(0, 3))):
        nees = _nees(err[skip], sm.P_nav[skip, blk, blk])
        assert 1.0 < nees.mean() < 7.0, (blk, nees.mean())  # measured 2.2, 2.7, 5.9
        assert np.mean(nees > CHI2_3_999) < 0.05
    # stated sigmas: horizontal errors within 3σ almost always
    e = e_pos @ _enu().T
    assert np.mean(np.abs(e[:, :2]) < 3 * sm.sd_enu_m[:, :2]) > 0.95


def test_smoothed_lc() -> None:
    fw, sm = _pair("lc")
    h_fw = _rms(_horizontal(_errors(fw)[0]))
    h_sm = _rms(_horizontal(_errors(sm)[0]))
    assert h_sm < 0.7 * h_fw, (h_sm, h_fw)  # measured 0.29 vs 0.52
    e_pos = _errors(sm)[0]
    nees = _nees(e_pos[30:], sm.P_nav[30:, 6:9, 6:9])
    assert 0.5 < nees.mean() < 7.0  # measured 1.8
    # the clock is not a measurement in LC: it stays SPP's
    np.testing.assert_allclose(sm.clock_m, fw.clock_m, atol=1e-6)


def test_smoother_bridges_the_partial_outage() -> None:
    for mode in ("tc", "lc"):
        fw, sm = _pair(mode, outage=True)
        w = (fw.t_rx_gps_s >= OUTAGE[0]) & (fw.t_rx_gps_s <= OUTAGE[1])
        assert w.sum() == 60
        h_fw = _horizontal(_errors(fw)[0])[w].max()
        h_sm = _horizontal(_errors(sm)[0])[w].max()
        print(f"{mode}: max horizontal error in the outage: forward {h_fw:.2f} m, smoothed "
              f"{h_sm:.2f} m")  # fmt: skip
        assert h_sm < 1.5 and h_sm < 0.3 * h_fw, (mode, h_sm, h_fw)  # measured 0.5 vs 6.2/5.1
        # the smoothed sigma in the middle of the outage is far below the forward one
        mid = np.flatnonzero(w)[30]
        assert np.hypot(*sm.sd_enu_m[mid, :2]) < 0.5 * np.hypot(*fw.sd_enu_m[mid, :2])


def test_smoothed_biases_at_the_start() -> None:
    """The forward filter starts with zero bias estimates; the smoothed first epoch already
    has the converged gyro biases (the simulated turn-on bias is ±50 deg/h)."""
    fw, sm = _pair("tc")
    b0_fw = np.degrees(fw.gyro_bias_radps[0]) * 3600.0
    b0_sm = np.degrees(sm.gyro_bias_radps[0]) * 3600.0
    assert np.all(np.abs(b0_fw) < 5.0)
    np.testing.assert_allclose(b0_sm, [50.0, -50.0, 50.0], atol=15.0)  # measured 54, -57, 61
    np.testing.assert_allclose(sm.gyro_bias_radps[-1], fw.gyro_bias_radps[-1], atol=1e-12)


def test_epoch_transition_is_the_covariance_propagation() -> None:
    """``P⁻ − Φ P⁺ Φᵀ`` over one GNSS interval is the accumulated process noise: symmetric,
    non-negative, with the white-noise diagonal ``S τ`` on attitude and velocity."""
    gobs, spp, _ = _gnss()
    cfg = _config()
    init = initial_state_from_spp(gobs, _nav(), _imu(), cfg, OO, spp=spp)
    flt = TcFilter(cfg, init, _imu())
    flt.track_transition = True
    t = init.t_gps_s
    for step in range(3):  # a few intervals, with covariance built up by the propagation
        P0 = flt.P.copy()
        flt.reset_transition()
        assert flt.predict_to(t + 1.0 * (step + 1))
        Q = flt.P - flt.Phi @ P0 @ flt.Phi.T
        np.testing.assert_allclose(Q, Q.T, atol=1e-12 * np.abs(flt.P).max())
        # non-negative up to the second-order terms the sub-step form leaves out
        d = np.sqrt(np.abs(np.diag(flt.P)))
        assert np.linalg.eigvalsh(Q / np.outer(d, d)).min() > -1e-6
        np.testing.assert_allclose(np.diag(Q)[0:3], cfg.gyro_noise_psd_rad2ps, rtol=0.05)
        # velocity: S_a τ plus the attitude noise through the specific force (|f|² S_g τ³/3)
        q_v = np.diag(Q)[3:6]
        S_a, S_g = cfg.accel_noise_psd_m2ps3, cfg.gyro_noise_psd_rad2ps
        assert np.all(q_v > S_a) and np.all(q_v < S_a + 1.2 * 9.81**2 * S_g / 3.0), q_v
        # position: only the integrated noise; a Φ missing the 1 s of velocity would leave
        # the velocity variance (~P0[VEL]) here
        assert np.all(np.diag(Q)[6:9] < 1e-3 * np.diag(P0)[3:6])
        # Φ is not the identity: it carries the 1 s of velocity into position
        np.testing.assert_allclose(np.diag(flt.Phi[6:9, 3:6]), 1.0, atol=0.02)


def test_compiled_transition_equals_the_reference() -> None:
    """The smoother's compiled Φ (engine._transition_nb) is states.transition_matrix."""
    from tightnav.constants import OMEGA_IE_RADPS
    from tightnav.fusion.engine import _transition_nb
    from tightnav.fusion.states import gravity_gradient_terms, transition_matrix

    rng = np.random.default_rng(5)
    r = np.array([4157161.1, 671329.2, 4774767.0])
    grav = gravity_gradient_terms(r)
    for n in (17, 18, 19):
        C = euler321_to_dcm(*rng.uniform(-1.0, 1.0, 3))
        f = rng.normal(0.0, 5.0, 3) + np.array([0.0, 0.0, -9.81])
        tau = float(rng.uniform(0.01, 0.2))
        ref = transition_matrix(tau, C, f, r, n, grav)
        got = _transition_nb(n, tau, C, f, r, grav[0], grav[1], OMEGA_IE_RADPS)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)


def test_compiled_interval_increments() -> None:
    """engine._interval_nb (the prediction's increments over (t_a, t_b]) against a plain
    overlap computation: every sample's share of the interval, bias-corrected."""
    from tightnav.fusion.engine import _block_bounds_nb, _interval_nb

    rng = np.random.default_rng(11)
    n = 50
    dt = rng.uniform(0.008, 0.012, n)
    t = 100.0 + np.cumsum(dt)
    A = rng.normal(0.0, 1e-3, (n, 3))
    U = rng.normal(0.0, 1e-1, (n, 3))
    b_g, b_a = np.array([1e-4, -2e-4, 3e-4]), np.array([0.01, -0.02, 0.03])
    cases = [(100.0, 100.3), (t[3] - 0.002, t[3] - 0.001), (t[5], t[9]), (t[40], 200.0)]
    cases += [tuple(np.sort(rng.uniform(99.9, t[-1] + 0.1, 2))) for _ in range(20)]
    for t_a, t_b in cases:
        a, u, d, end = _interval_nb(t, dt, A, U, b_g, b_a, t_a, t_b)
        lo = np.maximum(t - dt, t_a)
        hi = np.minimum(t, t_b)
        share = np.clip(hi - lo, 0.0, None)
        k = share > 1e-12  # (t − dt of a sample is its predecessor's t only to rounding)
        frac = share[k] / dt[k]
        np.testing.assert_allclose(d, share[k], atol=1e-12)
        np.testing.assert_allclose(end, hi[k], atol=1e-12)
        np.testing.assert_allclose(a, (A[k] - b_g * dt[k, None]) * frac[:, None], atol=1e-15)
        np.testing.assert_allclose(u, (U[k] - b_a * dt[k, None]) * frac[:, None], atol=1e-15)
        if d.size:
            for step in (0.1, 0.05, 1.0):
                bounds = _block_bounds_nb(end, t_a, step)
                # the NumPy form the filter used before: blocks of about ``step`` s
                n_blk = max(1, round((end[-1] - t_a) / step))
                edges = np.searchsorted(end - t_a, step * np.arange(1, n_blk) - 1e-9) + 1
                ref = np.unique(np.concatenate([[0], np.clip(edges, 1, d.size), [d.size]]))
                np.testing.assert_array_equal(bounds, ref)
