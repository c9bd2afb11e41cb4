"""Loosely coupled runs (:func:`tightnav.fusion.engine.run_lc`) on simulated data (exact truth).

The 5-minute MEMS drive of ``test_engine.py`` (industrial-MEMS IMU at 100 Hz, 1.2 m lever arm,
1 Hz GPS + Galileo with 3 m pseudorange and 0.1 m/s range-rate noise on the Spirent broadcast
ephemerides, written to RINEX and read back). Asserted:

- LC far better than SPP and close to TC (measured horizontal RMS: TC 0.518 m, LC 0.519 m, SPP
  2.66 m — with 12–14 satellites and white noise the SPP covariance carries nearly all the
  information TC uses);
- LC consistent (NEES of position, velocity, attitude);
- partial outage, 60 s with only 2 satellites: TC keeps updating and stays under 10 m while LC
  (no SPP solution) coasts on the INS (measured maxima in the window: TC 6.2 m, LC 5.1 m: with
  the modelled MEMS errors well estimated after 150 s the INS alone drifts little; the two
  satellites shrink the formal sigma — TC's horizontal σ 10.3 m against LC's 14.1 m at the end).

RTS smoothing of the forward pass (``smoother=True`` of :func:`run_tc` / :func:`run_lc`) on the
same runs:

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

from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from tightnav.errors import DataError
from tightnav.frames import C_e_enu, C_e_n, ecef_to_geodetic
from tightnav.fusion.engine import (
    STATUS_INS,
    STATUS_LC,
    STATUS_PREDICTED,
    STATUS_TC,
    filter_layout,
    initial_state_from_spp,
    lc_spp_options,
    run_lc,
    run_tc,
)
from tightnav.fusion.filter import ErrorStateFilter
from tightnav.gnss.observables import ObservableOptions
from tightnav.gnss.rinex.nav import read_nav
from tightnav.gnss.spp import SppOptions, solve_spp
from tightnav.options import Options
from tightnav.rotation import euler321_to_dcm, log_so3
from tightnav.sim.gnss import Outage
from tightnav.sim.scenario import (
    DRIVE_T0_GPS_S,
    SAMPLE_NAV_PATHS,
    DriveScenario,
    mems_drive,
)

T0 = DRIVE_T0_GPS_S
SYSTEMS = ("G", "E")
OO = ObservableOptions(systems=SYSTEMS)
CHI2_3_999 = 16.266
OUTAGE = (T0 + 150.0, T0 + 209.0)  # tags with only the 2 highest satellites


@cache
def _nav():
    return read_nav(SAMPLE_NAV_PATHS)


@cache
def _drive(outage: bool = False) -> DriveScenario:
    """The 5-minute drive with the errors the 17 states model (biases, noise)."""
    if outage:
        return _drive().with_gnss(outages=(Outage(*OUTAGE, 2),))
    return mems_drive(modelled_errors_only=True, nav=_nav())


def _trajectory():
    return _drive().trajectory


@cache
def _imu():
    return _drive().imu


@cache
def _gnss(outage: bool = False):
    """Simulated RINEX read back: (gobs, spp, sim); SPP with the filter's sigmas."""
    sc = _drive(outage)
    spp = solve_spp(sc.gobs, _nav(), lc_spp_options(_config()))
    return sc.gobs, spp, sc.sim


def _config(method: str = "kf", **kw) -> Options:
    return _drive().filter_options(method, **kw)


@cache
def _run(mode: str, method: str = "kf", outage: bool = False):
    gobs, spp, _ = _gnss(outage)
    if mode == "lc":
        return run_lc(
            gobs, _nav(), _imu(), _config(method), spp=spp, store_covariance=True,
            spp_options=lc_spp_options(_config()),
        )  # fmt: skip
    return run_tc(gobs, _nav(), _imu(), _config(method), store_covariance=True)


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


def test_lc_beats_spp_close_to_tc_and_is_consistent() -> None:
    lc, tc = _run("lc"), _run("tc")
    _, spp, sim = _gnss()
    assert np.all(lc.status == STATUS_LC) and lc.n > 290
    ok = spp.valid
    h_spp = _rms(_horizontal(spp.r_ea_e[ok] - sim.r_ea_e[ok]))
    e_pos, e_vel, e_att = _errors(lc)
    h_lc = _rms(_horizontal(e_pos))
    h_tc = _rms(_horizontal(_errors(tc)[0]))
    print(f"horizontal RMS: TC {h_tc:.3f} m, LC {h_lc:.3f} m, SPP {h_spp:.3f} m")
    assert h_lc < 0.4 * h_spp, (h_lc, h_spp)  # measured 0.52 vs 2.66
    assert h_tc < 1.05 * h_lc, (h_tc, h_lc)  # TC at least as good (measured 0.518 vs 0.519)
    skip = slice(30, None)
    for err, blk in ((e_pos, slice(6, 9)), (e_vel, slice(3, 6)), (e_att, slice(0, 3))):
        e = err[skip]
        nees = np.einsum("ni,nij,nj->n", e, np.linalg.inv(lc.P_nav[skip, blk, blk]), e)
        assert 1.0 < nees.mean() < 7.0, (blk, nees.mean())  # measured 1.7, 2.0, 3.6
        assert np.mean(nees > CHI2_3_999) < 0.05
    # satellites used are SPP's; the clock is SPP's at updated epochs
    k = np.searchsorted(spp.t_rx_gps_s, lc.t_rx_gps_s)
    np.testing.assert_array_equal(lc.num_sats, spp.num_sats[k])
    np.testing.assert_allclose(lc.clock_m, spp.clock_m[k], atol=1e-9)
    # the gyro biases are observed through the attitude as in TC (50 deg/h turn-on bias)
    np.testing.assert_allclose(
        np.degrees(lc.gyro_bias_radps[-1]) * 3600.0, [50.0, -50.0, 50.0], atol=15.0
    )


def test_partial_outage_tc_updates_lc_coasts(tmp_path: Path) -> None:
    """60 s with only the 2 highest satellites: TC keeps updating (under 10 m), LC has no SPP
    solution and coasts on the INS; both curves reported (and plotted when matplotlib is
    there)."""
    lc, tc = _run("lc", outage=True), _run("tc", outage=True)
    w_lc = (lc.t_rx_gps_s >= OUTAGE[0]) & (lc.t_rx_gps_s <= OUTAGE[1])
    w_tc = (tc.t_rx_gps_s >= OUTAGE[0]) & (tc.t_rx_gps_s <= OUTAGE[1])
    assert w_lc.sum() == 60 and w_tc.sum() == 60
    assert np.all(lc.status[w_lc] == STATUS_INS) and np.all(lc.num_sats[w_lc] == 0)
    assert np.all(tc.status[w_tc] == STATUS_TC) and np.all(tc.num_sats[w_tc] == 2)
    h_lc = _horizontal(_errors(lc)[0])
    h_tc = _horizontal(_errors(tc)[0])
    print(
        f"outage window: max horizontal error TC {h_tc[w_tc].max():.2f} m, "
        f"LC (INS coasting) {h_lc[w_lc].max():.2f} m"
    )
    assert h_tc[w_tc].max() < 10.0, h_tc[w_tc].max()  # measured 6.2
    # the coasting LC is still bounded by its covariance (3σ horizontally)
    e_lc = (_errors(lc)[0] @ _enu().T)[w_lc, :2]
    assert np.all(np.abs(e_lc) < 3.0 * lc.sd_enu_m[w_lc, :2])
    # the two satellites carry information: TC's horizontal sigma grows less than LC's
    sd_tc = np.hypot(*tc.sd_enu_m[w_tc, :2].T)
    sd_lc = np.hypot(*lc.sd_enu_m[w_lc, :2].T)
    assert sd_tc[-1] < 0.85 * sd_lc[-1], (sd_tc[-1], sd_lc[-1])  # measured 10.3 vs 14.1 m
    # after the outage LC is back to 'lc'
    after = lc.t_rx_gps_s > OUTAGE[1] + 1.0
    assert np.all(lc.status[after] == STATUS_LC)
    assert h_lc[after][10:].max() < 3.0
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(tc.t_rx_gps_s - T0, h_tc, label="TC (2 satellites in the outage)")
    ax.plot(lc.t_rx_gps_s - T0, h_lc, label="LC (INS coasting in the outage)")
    ax.axvspan(OUTAGE[0] - T0, OUTAGE[1] - T0, color="0.9")
    ax.set_xlabel("t − 10:00 (s)")
    ax.set_ylabel("horizontal error (m)")
    ax.legend()
    fig.savefig(tmp_path / "partial_outage.png", dpi=80)
    plt.close(fig)
    assert (tmp_path / "partial_outage.png").stat().st_size > 1000


def test_spp_covariance_scaling_rule() -> None:
    """R from SPP's ENU sigmas scaled by k = σ_filter/σ_spp: declaring the SPP sigmas halved
    is the same as doubling the filter's (k = 2 either way); SppOptions()'s defaults (0.3 m +
    0.3 m code bias, 0.1 m/s) give k_ρ = 3/0.42; without options the filter's sigmas
    (:func:`lc_spp_options`) are assumed."""
    gobs, spp, _ = _gnss()
    base = lc_spp_options(_config())
    ref = _run("lc")
    # run_lc solves its own SPP with lc_spp_options when none is given (k = 1)
    own = run_lc(gobs, _nav(), _imu(), _config())
    np.testing.assert_allclose(own.r_eb_e, ref.r_eb_e, atol=1e-9)
    half = replace(base, pseudorange_sd_m=1.5, doppler_sd_mps=0.05)
    a = run_lc(gobs, _nav(), _imu(), _config(), spp=spp, spp_options=half)
    cfg2 = _config(pseudorange_sd_m=6.0, range_rate_sd_mps=0.2)
    b = run_lc(gobs, _nav(), _imu(), cfg2, spp=spp, spp_options=base)
    np.testing.assert_allclose(a.r_eb_e, b.r_eb_e, atol=1e-9)
    assert np.abs(a.r_eb_e - ref.r_eb_e).max() > 0.01
    assert np.all(a.sd_enu_m[30:] > ref.sd_enu_m[30:])
    # without options the SPP is taken as solved with the filter's sigmas (lc_spp_options)
    c = run_lc(gobs, _nav(), _imu(), _config(), spp=spp)
    np.testing.assert_allclose(c.r_eb_e, ref.r_eb_e, atol=1e-9)
    # SppOptions() defaults (0.3 m + 0.3 m code bias, 0.1 m/s) declared: k_ρ = 3/0.42
    k_r = 3.0 / np.hypot(0.3, 0.3)
    cfg3 = _config(pseudorange_sd_m=3.0 * k_r)  # k_ρ̇ = 0.1/0.1 = 1 either way
    d = run_lc(gobs, _nav(), _imu(), _config(), spp=spp, spp_options=SppOptions())
    e = run_lc(gobs, _nav(), _imu(), cfg3, spp=spp, spp_options=base)
    np.testing.assert_allclose(d.r_eb_e, e.r_eb_e, atol=1e-9)


def test_lc_robust_methods_and_solution_table() -> None:
    for method in ("iae", "mls"):
        sol = _run("lc", method)
        assert np.all(sol.status == STATUS_LC)
        assert _rms(_horizontal(_errors(sol)[0])) < 0.7  # measured 0.49 (mls)
    s = _run("lc", outage=True).to_solution()
    assert set(s.mode) == {"lc", "ins"}


def test_lc_output_between_epochs() -> None:
    """LC with ``output_rate_hz=10``: predicted rows on the 0.1 s grid between the LC epochs,
    as close to the truth as the epochs (the INS bridges 1 s), the epochs as without them."""
    gobs, spp, _ = _gnss()
    opt = lc_spp_options(_config())
    sol = run_lc(gobs, _nav(), _imu(), _config(), spp=spp, spp_options=opt, output_rate_hz=10.0)
    ref = _run("lc")
    pred = sol.status == STATUS_PREDICTED
    assert np.array_equal(sol.status[~pred], ref.status)
    assert np.abs(sol.r_eb_e[~pred] - ref.r_eb_e).max() < 0.01
    t_p = sol.t_gps_s[pred]
    assert t_p.size >= 8 * ref.n
    assert np.abs(t_p - np.round(t_p * 10.0) / 10.0).max() < 1e-6
    h = _horizontal(_errors(sol)[0])
    assert _rms(h[pred]) < 1.2 * _rms(h[~pred]) + 0.05


def test_lc_rejects_mismatched_spp() -> None:
    gobs, spp, _ = _gnss()
    short = replace(spp, t_rx_gps_s=spp.t_rx_gps_s[:-1])
    with pytest.raises(ValueError, match="epochs"):
        run_lc(gobs, _nav(), _imu(), _config(), spp=short)


def test_chunked_spp_and_start_state_equal_the_whole_file_ones() -> None:
    """SPP solved in chunks of epochs (bounded memory) gives the per-epoch solutions of one
    call over the file, and the start state found chunk by chunk is the one from the full
    SPP result."""
    from tightnav.fusion.engine import initial_state_from_spp
    from tightnav.gnss.spp import solve_spp_chunked

    gobs, _, _ = _gnss()
    opt = SppOptions(observables=OO)
    full = solve_spp(gobs, _nav(), opt)
    chunked = solve_spp_chunked(gobs, _nav(), opt, chunk_epochs=37)
    np.testing.assert_array_equal(chunked.status, full.status)
    np.testing.assert_array_equal(chunked.t_rx_gps_s, full.t_rx_gps_s)
    np.testing.assert_allclose(chunked.r_ea_e, full.r_ea_e, atol=1e-6)
    np.testing.assert_allclose(chunked.v_ea_e, full.v_ea_e, atol=1e-9)
    np.testing.assert_allclose(chunked.isb_m["E"], full.isb_m["E"], atol=1e-6)
    assert len(chunked.excluded) == gobs.n_epochs
    part = gobs.epochs(10, 20)
    assert part.n_epochs == 10 and part.epoch_start[0] == 0
    np.testing.assert_array_equal(part.sat, gobs.sat[gobs.epoch_start[10] : gobs.epoch_start[20]])
    # start state: moving alignment needs the neighbouring epochs (GNSS acceleration)
    for alignment in ("moving", "auto"):
        a = initial_state_from_spp(gobs, _nav(), _imu(), _config(alignment=alignment))
        b = initial_state_from_spp(gobs, _nav(), _imu(), _config(alignment=alignment), spp=full)
        assert a.t_rx_gps_s == b.t_rx_gps_s
        np.testing.assert_allclose(a.r_eb_e, b.r_eb_e, atol=1e-6)
        np.testing.assert_allclose(a.C_b_e, b.C_b_e, atol=1e-12)
    # an IMU record that starts late: the search goes on chunk by chunk
    late = _imu().slice(_imu().t_gps_s > T0 + 200.0)
    c = initial_state_from_spp(gobs, _nav(), late, _config())
    assert T0 + 200.5 < c.t_gps_s < T0 + 203.5  # starts 0.5 s into the IMU data
    with pytest.raises(DataError, match="no epoch with a valid SPP"):
        initial_state_from_spp(gobs, _nav(), _imu().slice(_imu().t_gps_s > T0 + 297.5), _config())


# --------------------------------------------------------------------------------------------
# RTS smoother
# --------------------------------------------------------------------------------------------
@cache
def _pair(mode: str, outage: bool = False):
    """(forward, smoothed) solutions of one run."""
    gobs, spp, _ = _gnss(outage)
    run = run_tc if mode == "tc" else run_lc
    kw = {"spp": spp, "spp_options": lc_spp_options(_config())} if mode == "lc" else {}
    fw = run(gobs, _nav(), _imu(), _config(), store_covariance=True, **kw)
    sm = run(gobs, _nav(), _imu(), _config(), store_covariance=True, smoother=True, **kw)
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
    init = initial_state_from_spp(gobs, _nav(), _imu(), cfg, spp=spp)
    flt = ErrorStateFilter(cfg, filter_layout(cfg), init, _imu())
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
        np.testing.assert_allclose(np.diag(Q)[0:3], cfg.imu.gyro_noise_psd_rad2ps, rtol=0.05)
        # velocity: S_a τ plus the attitude noise through the specific force (|f|² S_g τ³/3)
        q_v = np.diag(Q)[3:6]
        S_a, S_g = cfg.imu.accel_noise_psd_m2ps3, cfg.imu.gyro_noise_psd_rad2ps
        assert np.all(q_v > S_a) and np.all(q_v < S_a + 1.2 * 9.81**2 * S_g / 3.0), q_v
        # position: only the integrated noise; a Φ missing the 1 s of velocity would leave
        # the velocity variance (~P0[VEL]) here
        assert np.all(np.diag(Q)[6:9] < 1e-3 * np.diag(P0)[3:6])
        # Φ is not the identity: it carries the 1 s of velocity into position
        np.testing.assert_allclose(np.diag(flt.Phi[6:9, 3:6]), 1.0, atol=0.02)
