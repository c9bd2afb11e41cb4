"""End-to-end tightly coupled runs on simulated data (exact truth).

A 5-minute drive (turns, bank, speed changes, 15–20 m/s) near Stuttgart on the real Spirent
broadcast ephemerides (GPS + Galileo, 2023-01-08 10:00 GPS), an industrial-MEMS IMU at 100 Hz
(:func:`tightnav.sim.imu.simulate_imu`), a 1.2 m lever arm, 1 Hz GNSS with 3 m pseudorange and
0.1 m/s range-rate noise written to RINEX and read back. Asserted:

- TC horizontal RMS well below SPP's on the same data (measured 0.52 m vs 3.39 m);
- consistency where the filter models the IMU errors (biases and noise; the preset's scale
  factors and misalignments removed): NEES of position, velocity and attitude near their 3
  degrees of freedom and rarely above χ²₃(0.999);
- 5 % outliers of 20–100 m: IAE and M-LS halve the classic KF's maximum error and stay within
  20 % of the clean RMS;
- 1 ms receiver clock jumps: detected, repaired, no visible jump in the trajectory;
- 60 s with only 2 satellites: the TC solution keeps updating and stays within 10 m.
"""

from __future__ import annotations

import io
import sys
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from tightnav.constants import C_MPS
from tightnav.errors import ConfigError
from tightnav.frames import C_e_enu, C_e_n, ecef_to_geodetic
from tightnav.fusion.engine import (
    ROWS_BLOCK,
    STATUS_INS,
    STATUS_PREDICTED,
    STATUS_TC,
    initial_state_from_spp,
    run_tc,
)
from tightnav.fusion.layout import ATT
from tightnav.gnss.observables import ObservableOptions
from tightnav.gnss.rinex.nav import read_nav
from tightnav.imu.buffer import ImuBuffer
from tightnav.options import FilterOptions, Options
from tightnav.rotation import euler321_to_dcm, log_so3
from tightnav.sim.gnss import Outage
from tightnav.sim.scenario import (
    DRIVE_BLOCK,
    DRIVE_LEVER_ARM_M,
    DRIVE_T0_GPS_S,
    SAMPLE_NAV_PATHS,
    DriveScenario,
    mems_drive,
)
from tightnav.sim.trajectory import Accelerate, Start, Static, Straight, Turn

T0 = DRIVE_T0_GPS_S
LEVER = np.array(DRIVE_LEVER_ARM_M)
SYSTEMS = ("G", "E")
OO = ObservableOptions(systems=SYSTEMS)
CHI2_3_999 = 16.266
CLOCK_JUMPS = ((T0 + 100.0, 1e-3), (T0 + 200.5, -1e-3))
OUTAGES = (Outage(T0 + 150.0, T0 + 209.0, 2), Outage(T0 + 240.0, T0 + 249.0, 0))


@cache
def _nav():
    return read_nav(SAMPLE_NAV_PATHS)


@cache
def _drive(full: bool = False) -> DriveScenario:
    """The 5-minute drive; ``full``: with the preset's scale factors and misalignments."""
    return mems_drive(modelled_errors_only=not full, nav=_nav())


def _trajectory():
    return _drive().trajectory


def _imu(full: bool):
    return _drive(full).imu


@cache
def _scenario(
    outliers: float = 0.0, jumps: bool = False, outage: bool = False, isb: float = 0.0
) -> DriveScenario:
    """The drive with the GNSS simulated again with outliers, clock jumps, outages, an ISB."""
    return _drive().with_gnss(
        outlier_fraction=outliers,
        clock_jumps=CLOCK_JUMPS if jumps else (),
        outages=OUTAGES if outage else (),
        isb_m={"E": isb} if isb else {},
    )


def _gnss(**kw):
    """Simulated RINEX read back: (gobs, spp, sim)."""
    sc = _scenario(**kw)
    return sc.gobs, sc.spp, sc.sim


def _config(method: str = "kf", **kw) -> Options:
    return _drive().filter_options(method, **kw)


@cache
def _run(method: str = "kf", full: bool = False, **gnss_kw):
    gobs, _, _ = _gnss(**gnss_kw)
    return run_tc(gobs, _nav(), _imu(full), _config(method), store_covariance=True)


def _enu():
    r0 = _trajectory().r_eb_e[0]
    L, lam, _ = ecef_to_geodetic(r0)
    return C_e_enu(L, lam)


def _errors(sol):
    """ECEF position, velocity, attitude errors (estimate − truth) at the solution times."""
    rt, vt, _, Ct, _ = _trajectory().evaluate(sol.t_gps_s)
    L, lam, _ = ecef_to_geodetic(sol.r_eb_e)
    C_est = np.swapaxes(C_e_n(L, lam), 1, 2) @ euler321_to_dcm(*sol.rpy_rad.T)
    e_att = log_so3(C_est @ np.swapaxes(Ct, 1, 2))
    return sol.r_eb_e - rt, sol.v_eb_e - vt, e_att


def _horizontal(e_pos):
    e = e_pos @ _enu().T
    return np.hypot(e[:, 0], e[:, 1])


def _spp_horizontal(**gnss_kw):
    _, spp, sim = _gnss(**gnss_kw)
    ok = spp.valid
    return _horizontal(spp.r_ea_e[ok] - sim.r_ea_e[ok])


def _rms(x):
    return float(np.sqrt(np.mean(x**2)))


def test_initial_state_from_spp_moving_alignment() -> None:
    gobs, spp, _ = _gnss()
    init = initial_state_from_spp(gobs, _nav(), _imu(False), _config(), spp=spp)
    rt, vt, _, Ct, _ = _trajectory().evaluate(init.t_gps_s)
    assert np.linalg.norm(init.r_eb_e - rt[0]) < 15.0
    assert np.linalg.norm(init.v_eb_e - vt[0]) < 1.0
    # moving alignment: heading from the GNSS track, tilt from the accelerometers
    assert np.degrees(np.linalg.norm(log_so3(init.C_b_e @ Ct[0].T))) < 3.0
    assert init.clock_m == pytest.approx(float(spp.clock_m[0]))


def test_default_clock_psds_fit_the_simulated_clock() -> None:
    """The filter's default receiver-clock PSDs (Groves' TCXO, as the simulated clock) give
    standardised range-rate innovations near 1; the former default (1, 1) gave far less."""
    gobs, _, _ = _gnss()
    rms = {}
    for name, kw in (
        ("default", {}),
        ("former", {"clock_phase_psd_m2ps": 1.0, "clock_freq_psd_m2ps3": 1.0}),
    ):
        defaults = {
            k: getattr(FilterOptions(), k) for k in ("clock_phase_psd_m2ps", "clock_freq_psd_m2ps3")
        }
        sol = run_tc(gobs, _nav(), _imu(False), _config(**{**defaults, **kw}))
        rms[name] = float(np.sqrt(np.nanmean(sol.innov_rms_rr**2)))
    print(f"\n[figure] range-rate innovations RMS: default clock PSDs {rms['default']:.3f}, "
          f"former (1, 1) {rms['former']:.3f}")  # fmt: skip
    assert 0.9 < rms["default"] < 1.1 and rms["former"] < 0.4


def test_tc_beats_spp_and_is_consistent() -> None:
    sol = _run("kf")
    assert np.all(sol.status == STATUS_TC) and sol.n > 290
    e_pos, e_vel, e_att = _errors(sol)
    h_tc = _rms(_horizontal(e_pos))
    h_spp = _rms(_spp_horizontal())
    print(f"\n[figure] TC-KF horizontal RMS {h_tc:.3f} m, SPP {h_spp:.3f} m")
    assert h_tc < 0.4 * h_spp, (h_tc, h_spp)  # measured 0.52 m vs 2.66 m
    # NEES after the first 30 s (attitude converging)
    skip = slice(30, None)
    for err, blk in ((e_pos, slice(6, 9)), (e_vel, slice(3, 6)), (e_att, slice(0, 3))):
        P = sol.P_nav[skip, blk, blk]
        e = err[skip]
        nees = np.einsum("ni,nij,nj->n", e, np.linalg.inv(P), e)
        print(f"[figure] NEES mean states {blk.start}:{blk.stop} {nees.mean():.2f}")
        assert 1.0 < nees.mean() < 7.0, (blk, nees.mean())  # measured 2.5, 3.1, 5.0
        assert np.mean(nees > CHI2_3_999) < 0.05
    # stated sigmas: horizontal position errors within 3σ almost always
    e = e_pos @ _enu().T
    assert np.mean(np.abs(e[:, :2]) < 3 * sol.sd_enu_m[:, :2]) > 0.95
    # gyro biases estimated to well within the 50 deg/h turn-on bias
    b_deg_h = np.degrees(sol.gyro_bias_radps[-1]) * 3600.0
    np.testing.assert_allclose(b_deg_h, [50.0, -50.0, 50.0], atol=15.0)


def test_consistency_over_an_ensemble_of_seeds() -> None:
    """Monte Carlo: 12 realisations of IMU and GNSS errors on the same drive; the average NEES
    over runs and epochs (ANEES) of position, velocity and attitude within the two-sided 99 %
    bounds of a χ² with 3 dof per epoch — the realisation of the other tests (seeds 3/4) is a
    1 % tail in heading (its attitude NEES 5.0; over 100 seeds 2.58, heading z² 0.78 ± 0.12,
    measured while investigating it). And the covariance's honesty as a user reads it: the
    share of epochs whose horizontal error is inside the reported 2DRMS."""
    nav = _nav()
    settings = _drive().filter_options()
    anees = []
    inside = []
    for k in range(12):
        sc = mems_drive(modelled_errors_only=True, nav=nav, imu_seed=100 + k, gnss_seed=200 + k)
        sol = run_tc(
            sc.gobs,
            nav,
            sc.imu,
            settings,
            store_covariance=True,
        )
        rt, vt, _, Ct, _ = sc.trajectory.evaluate(sol.t_gps_s)
        L, lam, _ = ecef_to_geodetic(sol.r_eb_e)
        C_est = np.swapaxes(C_e_n(L, lam), 1, 2) @ euler321_to_dcm(*sol.rpy_rad.T)
        errs = (sol.r_eb_e - rt, sol.v_eb_e - vt, log_so3(C_est @ np.swapaxes(Ct, 1, 2)))
        row = []
        for e, blk in zip(errs, (slice(6, 9), slice(3, 6), slice(0, 3)), strict=True):
            P = sol.P_nav[30:, blk, blk]
            row.append(np.einsum("ni,nij,nj->n", e[30:], np.linalg.inv(P), e[30:]).mean())
        anees.append(row)
        e_h = errs[0][30:] @ _enu().T
        sd = np.hypot(sol.sd_enu_m[30:, 0], sol.sd_enu_m[30:, 1])
        inside.append(np.mean(np.hypot(e_h[:, 0], e_h[:, 1]) <= 2.0 * sd))
    a = np.mean(anees, axis=0)
    share = float(np.mean(inside))
    print(f"\n[figure] ANEES over 12 seeds (pos, vel, att; 3 = consistent): {np.round(a, 2)}")
    print(f"[figure] horizontal error inside the reported 2DRMS: {share:.1%} of the epochs "
          f"(seeds {min(inside):.0%}–{max(inside):.0%})")  # fmt: skip
    # a consistent Gaussian filter: P(|e_h| <= 2 sqrt(sd_e² + sd_n²)) is 95–98 %
    assert 0.90 <= share <= 0.99
    # epochs are correlated in time: the bound counts each run's time average as one χ²₃
    # sample (wider than independent epochs): χ²₃₆/12 at 0.5 % and 99.5 %
    lo, hi = 1.49, 5.13
    assert np.all((lo < a) & (a < hi)), a


def _attitude_nees(sol) -> float:
    e_att = _errors(sol)[2][30:]
    return float(
        np.einsum("ni,nij,nj->n", e_att, np.linalg.inv(sol.P_nav[30:, :3, :3]), e_att).mean()
    )


def test_tc_with_full_mems_error_model() -> None:
    """Scale factors and misalignments unmodelled: still far better than SPP; the attitude is
    inconsistent with its sigma because of the misalignments, and a calibration restores it.

    The preset's misalignment (1 mrad, antisymmetric: a rotation of each triad against the
    body frame) is a mounting error the filter cannot tell from attitude — its attitude is the
    sensors' — so the error against the body truth keeps ~1 mrad per axis while the sigma
    shrinks. Measured mean attitude NEES (3 dof): modelled errors only 5.1, with the scale
    factors (500 ppm) 5.2, with the misalignments 26.6, both 27.6; the record corrected with
    the model's ``(K (I + S))⁻¹`` (what ``tightnav calibrate`` estimates) 5.0.
    """
    sol = _run("kf", full=True)
    e_pos, _, e_att = _errors(sol)
    assert _rms(_horizontal(e_pos)) < 0.4 * _rms(_spp_horizontal())
    assert np.degrees(np.abs(e_att[30:]).max()) < 1.5
    nees_full, nees_ref = _attitude_nees(sol), _attitude_nees(_run("kf"))
    m = _drive(True).model
    Mg, Ma = np.linalg.inv(m.gyro_matrix()), np.linalg.inv(m.accel_matrix())
    calibrated = ImuBuffer(_imu(True), correct=lambda w, f: (w @ Mg.T, f @ Ma.T))
    gobs, _, _ = _gnss()
    sol_c = run_tc(gobs, _nav(), calibrated, _config(), store_covariance=True)
    nees_cal = _attitude_nees(sol_c)
    # one error kind at a time: the scale factors alone, the misalignments alone
    alone = {}
    for kind, drop in (
        ("scale", {"gyro_misalignment_rad": 0.0, "accel_misalignment_rad": 0.0}),
        ("misalignment", {"gyro_scale_ppm": 0.0, "accel_scale_ppm": 0.0}),
    ):
        sc = mems_drive(imu_model=replace(m, **drop), nav=_nav())
        alone[kind] = _attitude_nees(run_tc(gobs, _nav(), sc.imu, _config(), store_covariance=True))
    print(
        f"\n[figure] attitude NEES: modelled {nees_ref:.1f}, scale factors only "
        f"{alone['scale']:.1f}, misalignments only {alone['misalignment']:.1f}, full MEMS "
        f"{nees_full:.1f}, full MEMS calibrated {nees_cal:.1f}"
    )
    assert nees_full > 3.0 * nees_ref
    assert nees_cal < 1.2 * nees_ref
    assert alone["scale"] < 1.2 * nees_ref and alone["misalignment"] > 3.0 * nees_ref


def test_robust_methods_cut_outliers() -> None:
    clean = {m: _rms(_horizontal(_errors(_run(m))[0])) for m in ("kf", "iae", "mls")}
    h = {m: _horizontal(_errors(_run(m, outliers=0.05))[0]) for m in ("kf", "iae", "mls")}
    _, _, sim = _gnss(outliers=0.05)
    assert np.count_nonzero(sim.outlier_m) > 100
    for m in ("kf", "iae", "mls"):
        print(
            f"\n[figure] 5 % outliers, {m}: horizontal max {h[m].max():.2f} m, RMS "
            f"{_rms(h[m]):.3f} m (clean RMS {clean[m]:.3f} m)"
        )
    for m in ("iae", "mls"):
        assert h[m].max() < 0.5 * h["kf"].max(), (m, h[m].max(), h["kf"].max())
        assert _rms(h[m]) < 1.2 * clean["kf"], (m, _rms(h[m]), clean)
    # the rejected rows are counted
    assert _run("iae", outliers=0.05).num_rejected.sum() > 100


def test_chi2_gate_rejects_outliers_in_classic_kf() -> None:
    gobs, _, _ = _gnss(outliers=0.05)
    sol = run_tc(gobs, _nav(), _imu(False), _config("kf", chi2_gate=16.0))
    h = _horizontal(_errors(sol)[0])
    h_kf = _horizontal(_errors(_run("kf", outliers=0.05))[0])
    assert h.max() < 0.6 * h_kf.max()
    assert sol.num_rejected.sum() > 100


def test_clock_jumps_are_repaired() -> None:
    sol = _run("kf", jumps=True)
    ref = _run("kf")
    assert len(sol.clock_jumps) == 2
    np.testing.assert_allclose(
        [s for _, s in sol.clock_jumps], [C_MPS * 1e-3, -C_MPS * 1e-3], rtol=0, atol=1e-6
    )
    # the trajectory does not see the jumps: same as the run without them
    d = _horizontal(sol.r_eb_e - ref.r_eb_e)
    print(
        f"\n[figure] clock jumps {[round(x, 3) for _, x in sol.clock_jumps]} m repaired; "
        f"trajectory within {d.max() * 100:.1f} cm of the run without jumps"
    )
    assert d.max() < 0.05, d.max()
    # and the clock estimate follows the simulated clock (1 ms steps included)
    _, _, sim = _gnss(jumps=True)
    k = np.searchsorted(sim.t_gps_s, sol.t_rx_gps_s)
    assert np.abs(sol.clock_m - sim.clock_bias_m[k]).max() < 20.0


def test_two_satellites_keep_updating() -> None:
    sol = _run("kf", outage=True)
    w = (sol.t_rx_gps_s >= T0 + 150.0) & (sol.t_rx_gps_s <= T0 + 209.0)
    assert np.all(sol.num_sats[w] == 2) and np.all(sol.status[w] == STATUS_TC)
    h = _horizontal(_errors(sol)[0])
    print(f"\n[figure] 2 satellites for 60 s: TC horizontal max {h[w].max():.2f} m")
    assert h[w].max() < 10.0, h[w].max()
    # 10 s without any satellite: INS only, still output
    w0 = (sol.t_rx_gps_s >= T0 + 240.0) & (sol.t_rx_gps_s <= T0 + 249.0)
    assert np.all(sol.status[w0] == STATUS_INS) and np.all(sol.num_sats[w0] == 0)
    assert h[w0].max() < 10.0, h[w0].max()


def test_inter_system_bias_is_estimated() -> None:
    sol = _run("kf", isb=25.0)
    assert sol.clock_systems == ("G", "E") and sol.isb_m.shape == (sol.n, 1)
    # the simulated ISB (+ the Galileo/GPS broadcast clock offset difference, ~0)
    assert abs(float(np.median(sol.isb_m[60:, 0])) - 25.0) < 1.5
    assert _rms(_horizontal(_errors(sol)[0])) < 1.0


def test_solution_table_and_csv(tmp_path: Path) -> None:
    from tightnav.io.solution import read_solution_csv, write_solution_csv

    sol = _run("kf")
    s = sol.to_solution()
    assert len(s) == sol.n and set(s.mode) == {"tc"}
    # near-level body: yaw sigma = the down component of the attitude-error sigma
    np.testing.assert_allclose(sol.sd_rpy_rad[:, 2], sol.sd_att_ned_rad[:, 2], rtol=0.02)
    path = tmp_path / "tc.csv"
    write_solution_csv(path, s)
    back = read_solution_csv(path)
    np.testing.assert_allclose(back.r_eb_e, sol.r_eb_e, atol=1e-3)
    np.testing.assert_allclose(back.extra["clock_m"], sol.clock_m, atol=1e-3)
    ant = sol.to_solution("antenna")
    np.testing.assert_allclose(
        np.linalg.norm(ant.r_eb_e - s.r_eb_e, axis=1), np.linalg.norm(LEVER), atol=1e-6
    )


@cache
def _rest_start() -> DriveScenario:
    """A drive that starts with 20 s at rest, then accelerates at 1.5 m/s²."""
    segs = [Static(20), Accelerate(10, 15.0), Straight(30), Turn(20, 90, bank_deg=5), Straight(40)]
    return mems_drive(
        segs,
        Start(48.78, 9.18, 320.0, heading_deg=-30.0, t_gps_s=T0),
        modelled_errors_only=True,
        noise_elevation_model="sin",
        carrier_phase=True,
        imu_seed=8,
        gnss_seed=9,
        nav=_nav(),
    )


def test_start_at_rest_waits_for_motion() -> None:
    """alignment="moving" on a drive that starts at rest: the filter starts at the first epoch
    faster than init.moving_speed_mps (0.5 m/s; 2 m/s asked too), heading within 3σ of the
    truth (the course at low speed is noisier: its sigma says so), and beats SPP."""
    sc = _rest_start()
    traj, imu, gobs, sim = sc.trajectory, sc.imu, sc.gobs, sc.sim
    for v_min, t_lo, t_hi in ((0.5, 20.5, 22.0), (2.0, 21.0, 23.5)):
        init = initial_state_from_spp(
            gobs, _nav(), imu, _config(alignment="moving", moving_speed_mps=v_min)
        )
        assert T0 + t_lo < init.t_gps_s < T0 + t_hi, v_min  # first epoch above v_min
        _, _, _, Ct, _ = traj.evaluate(init.t_gps_s)
        err = log_so3(init.C_b_e @ Ct[0].T)
        assert np.linalg.norm(err) < 3.0 * init.att_sd_rad[2], v_min
        assert init.heading_known and "moving alignment" in init.how
    init = initial_state_from_spp(gobs, _nav(), imu, _config(alignment="moving"))
    sol = run_tc(gobs, _nav(), imu, _config(), init=init)
    rt = traj.evaluate(sol.t_gps_s)[0]
    spp = sc.spp  # equal weighting
    ok = spp.valid
    assert _rms(_horizontal(sol.r_eb_e - rt)) < 0.5 * _rms(
        _horizontal(spp.r_ea_e[ok] - sim.r_ea_e[ok])
    )
    with pytest.raises(ConfigError, match="alignment"):
        initial_state_from_spp(gobs, _nav(), imu, _config(alignment="wrong"))


def test_imu_gap_is_bridged_and_reported() -> None:
    imu = _imu(False)
    t = imu.t_gps_s
    keep = ~((t > T0 + 100.0) & (t <= T0 + 100.5))  # 50 samples lost
    gap_imu = imu.slice(keep)
    gobs, _, _ = _gnss()
    sol = run_tc(gobs, _nav(), gap_imu, _config())
    assert len(sol.imu_gaps) == 1
    a, b = sol.imu_gaps[0]
    assert a == pytest.approx(T0 + 100.0, abs=1e-6) and b == pytest.approx(T0 + 100.51, abs=1e-6)
    h = _horizontal(_errors(sol)[0])
    h_ref = _horizontal(_errors(_run("kf"))[0])
    assert h.max() < h_ref.max() + 1.0


def _chunks(imu, n: int):
    for i in range(0, imu.n, n):
        yield imu.slice(slice(i, i + n))


def test_streamed_imu_gives_the_whole_record_result() -> None:
    """IMU chunks through an ImuBuffer (start state searched on its head): the same solution
    as the whole record, bit for bit, holding only a fraction of the samples at once."""
    gobs, _, _ = _gnss()
    imu = _imu(False)
    ref = _run("kf")
    buf = ImuBuffer(_chunks(imu, 997))
    sol = run_tc(gobs, _nav(), buf, _config(), store_covariance=True)
    assert sol.n == ref.n
    for name in ("t_gps_s", "r_eb_e", "v_eb_e", "rpy_rad", "P_nav", "clock_m"):
        assert np.array_equal(getattr(sol, name), getattr(ref, name)), name
    # read up to the last epoch (the GNSS ends before the IMU), no further than one chunk
    n_used = int(np.searchsorted(imu.t_gps_s, sol.t_gps_s[-1]))
    assert n_used <= buf.n_seen <= n_used + 997
    # the 60 s head of the start search plus about two chunks, not the 30 000 samples
    assert buf.max_held < 6000 + 3 * 997


def test_imu_gap_at_a_chunk_boundary_is_bridged_like_the_whole_record() -> None:
    imu = _imu(False)
    t = imu.t_gps_s
    keep = ~((t > T0 + 100.0) & (t <= T0 + 100.5))
    gap_imu = imu.slice(keep)
    k = int(np.searchsorted(gap_imu.t_gps_s, T0 + 100.0, side="right"))  # first after the gap
    gobs, _, _ = _gnss()
    ref = run_tc(gobs, _nav(), gap_imu, _config())
    parts = [gap_imu.slice(slice(0, k)), gap_imu.slice(slice(k, None))]
    sol = run_tc(gobs, _nav(), ImuBuffer(parts), _config())
    assert sol.imu_gaps == ref.imu_gaps and len(sol.imu_gaps) == 1
    assert np.array_equal(sol.r_eb_e, ref.r_eb_e)


def test_output_at_the_imu_rate() -> None:
    """``output_rate_hz="imu"``: a predicted row at every IMU sample between the epochs, on the
    truth within the propagated sigmas; the epoch rows as in the epoch-only run."""
    gobs, _, _ = _gnss()
    imu = _imu(False)
    ref = _run("kf")
    sol = run_tc(gobs, _nav(), imu, _config(), output_rate_hz="imu")
    pred = sol.status == STATUS_PREDICTED
    ep = ~pred
    assert np.array_equal(sol.t_rx_gps_s[ep], ref.t_rx_gps_s)
    assert np.array_equal(sol.status[ep], ref.status)
    # the covariance is propagated per sample here (per 0.1 s block otherwise): nearly equal
    assert np.abs(sol.r_eb_e[ep] - ref.r_eb_e).max() < 0.01
    assert np.allclose(sol.sd_enu_m[ep], ref.sd_enu_m, rtol=0.02)
    # every IMU tag between the first and last epoch, except those within half a sample of an
    # epoch's state time
    t_p = sol.t_gps_s[pred]
    assert np.all(np.isin(t_p, imu.t_gps_s))
    span = (imu.t_gps_s > sol.t_gps_s[0]) & (imu.t_gps_s < sol.t_gps_s[-1])
    assert int(span.sum()) - ref.n <= t_p.size <= int(span.sum())
    assert np.all(np.diff(sol.t_gps_s) > 0.0)
    # consistent between the updates: horizontal errors within the propagated sigmas
    h = _horizontal(_errors(sol)[0])
    sd_h = np.hypot(sol.sd_enu_m[:, 0], sol.sd_enu_m[:, 1])
    assert _rms(h[pred]) < 1.2 * _rms(h[ep]) + 0.05
    assert np.mean(h[pred] < 3.0 * sd_h[pred]) > 0.99
    # the sigma grows between two updates
    i = np.flatnonzero(ep)[100]
    assert sol.sd_enu_m[i + 50, 2] > sol.sd_enu_m[i + 1, 2]
    assert sol.to_solution().mode[i + 1] == "ins"


def test_tc_with_iono_free_pseudoranges() -> None:
    """Dual-frequency simulation (L1+L2, E1+E5b, Klobuchar ionosphere in the data) read as
    the ionosphere-free combination: TC without any ionosphere model, its ~3× code noise in R
    (standardised pseudorange innovations ≈ 1), horizontal RMS still well below SPP's."""
    sc = _drive().with_gnss(
        second_frequency=True, options=ObservableOptions(systems=SYSTEMS, iono="iono-free")
    )
    assert sc.gobs.code2 is not None
    sol = run_tc(sc.gobs, _nav(), _imu(False), sc.filter_options())
    h = _rms(_horizontal(_errors(sol)[0]))
    rms_innov = float(np.sqrt(np.nanmean(sol.innov_rms_pr**2)))
    ok = sc.spp.valid
    h_spp = _rms(_horizontal(sc.spp.r_ea_e[ok] - sc.sim.r_ea_e[ok]))
    print(
        f"\n[figure] iono-free TC horizontal RMS {h:.3f} m (SPP {h_spp:.3f} m), standardised "
        f"pseudorange innovations RMS {rms_innov:.2f}"
    )
    assert h < 0.4 * h_spp
    assert 0.85 < rms_innov < 1.15


def test_rows_to_a_sink_block_by_block() -> None:
    """``row_sink``: every row handed over in blocks, in time order, equal to the rows kept in
    memory without it; the returned solution holds the epoch rows only."""
    gobs, _, _ = _gnss()
    imu = _imu(False)
    ref = run_tc(gobs, _nav(), imu, _config(), output_rate_hz="imu")
    blocks = []
    sol = run_tc(gobs, _nav(), imu, _config(), output_rate_hz="imu", row_sink=blocks.append)
    assert len(blocks) > 5 and max(b.n for b in blocks) == ROWS_BLOCK
    t = np.concatenate([b.t_gps_s for b in blocks])
    np.testing.assert_array_equal(t, ref.t_gps_s)
    np.testing.assert_array_equal(np.concatenate([b.r_eb_e for b in blocks]), ref.r_eb_e)
    np.testing.assert_array_equal(np.concatenate([b.sd_enu_m for b in blocks]), ref.sd_enu_m)
    ep = ref.status != STATUS_PREDICTED
    np.testing.assert_array_equal(sol.t_gps_s, ref.t_gps_s[ep])
    np.testing.assert_array_equal(sol.rpy_rad, ref.rpy_rad[ep])
    with pytest.raises(ValueError, match="smooth"):
        run_tc(gobs, _nav(), imu, _config(), smoother=True, row_sink=blocks.append)


def test_output_on_a_rate_grid() -> None:
    gobs, _, _ = _gnss()
    sol = run_tc(gobs, _nav(), _imu(False), _config(), output_rate_hz=10.0)
    t_p = sol.t_gps_s[sol.status == STATUS_PREDICTED]
    assert np.abs(t_p - np.round(t_p * 10.0) / 10.0).max() < 1e-6  # float64 near 1.4e9 s
    assert np.all(np.diff(sol.t_gps_s) > 0.0)
    n_ep = int((sol.status != STATUS_PREDICTED).sum())
    assert 8 * n_ep <= t_p.size <= 9 * n_ep + 9  # 9 per second, less those next to an epoch
    with pytest.raises(ValueError, match="smoothed"):
        run_tc(gobs, _nav(), _imu(False), _config(), output_rate_hz=10.0, smoother=True)
    with pytest.raises(ValueError, match="output_rate_hz"):
        run_tc(gobs, _nav(), _imu(False), _config(), output_rate_hz="fast")


def test_isb_columns_of_the_configured_systems() -> None:
    """The layout of a configuration's systems: QZSS on the GPS clock, own clock otherwise."""
    from tightnav.fusion.engine import filter_layout
    from tightnav.fusion.models.pseudorange import isb_columns

    for systems, n, expect in (
        (("G", "E", "J"), 18, {"G": -1, "E": 17, "J": -1}),  # QZSS on the GPS clock
        (("E", "G", "J"), 18, {"E": -1, "G": 17, "J": 17}),
        (("E", "J"), 18, {"E": -1, "J": 17}),  # no GPS: QZSS has its own clock
        (("G", "E", "C"), 19, {"G": -1, "E": 17, "C": 18}),
    ):
        lay = filter_layout(_config(systems=systems))
        assert lay.n == n
        sys = np.array(list(expect))
        np.testing.assert_array_equal(isb_columns(lay, sys), list(expect.values()))


def test_clock_jump_repair_can_be_switched_off() -> None:
    sc = _scenario(jumps=True)
    sol = run_tc(sc.gobs, _nav(), _imu(False), _config(clock_jump_repair=False))
    assert sol.clock_jumps == []


def test_output_stops_at_the_end_of_the_imu_data() -> None:
    imu = _imu(False)
    gobs, spp, _ = _gnss()
    short = imu.slice(imu.t_gps_s <= T0 + 60.0)
    sol = run_tc(gobs, _nav(), short, _config())
    assert sol.n > 50 and sol.t_gps_s[-1] <= T0 + 60.0
    assert np.all(np.isfinite(sol.sd_rpy_rad)) and sol.P_nav is None
    # start state at the very end: nothing to process, an empty but well-formed solution
    init = initial_state_from_spp(gobs, _nav(), short, _config(), spp=spp)
    init.t_rx_gps_s = float(gobs.t_rx_gps_s[-1])
    empty = run_tc(gobs, _nav(), short, _config(), init=init)
    assert empty.n == 0 and empty.rpy_rad.shape == (0, 3) and len(empty.to_solution()) == 0


def test_gps_only_filter_ignores_galileo_rows() -> None:
    gobs, _, _ = _gnss()
    cfg = _config(systems=("G",))
    sol = run_tc(gobs, _nav(), _imu(False), cfg)
    assert sol.isb_m.shape == (sol.n, 0)
    n_gps = np.array([np.sum(gobs.system[gobs.rows(k)] == "G") for k in range(gobs.n_epochs)])
    assert sol.num_sats.max() <= n_gps.max() < 13
    assert _rms(_horizontal(_errors(sol)[0])) < 1.0


@pytest.mark.slow
def test_thirty_minute_drive() -> None:
    """The issue's 30-minute check: six repetitions of the drive's manoeuvres, same GNSS and
    IMU settings. TC horizontal RMS at most 0.6 × SPP's (measured 0.42 m vs 2.88 m = 0.145);
    NEES of position, velocity and attitude consistent over the run (measured means 2.5, 2.6,
    3.4 for 3 degrees of freedom, no epoch above χ²₃(0.999)). The IMU errors are those the
    filter models (biases and noise; with the preset's scale factors and misalignments, which
    the 17 states do not model, the attitude NEES rises to ~47)."""
    sc = mems_drive(DRIVE_BLOCK * 6, modelled_errors_only=True, nav=_nav())
    traj, imu, gobs, spp, sim = sc.trajectory, sc.imu, sc.gobs, sc.spp, sc.sim
    assert traj.duration_s == 1800.0
    sol = run_tc(gobs, _nav(), imu, _config(), store_covariance=True)
    assert sol.n > 1790

    rt, vt, _, Ct, _ = traj.evaluate(sol.t_gps_s)
    ok = spp.valid
    h_tc = _rms(_horizontal(sol.r_eb_e - rt))
    h_spp = _rms(_horizontal(spp.r_ea_e[ok] - sim.r_ea_e[ok]))
    print(f"\n[figure] 30 min: TC horizontal RMS {h_tc:.3f} m, SPP {h_spp:.3f} m")
    assert h_tc <= 0.6 * h_spp, (h_tc, h_spp)
    assert h_tc < 0.25 * h_spp

    L, lam, _ = ecef_to_geodetic(sol.r_eb_e)
    C_est = np.swapaxes(C_e_n(L, lam), 1, 2) @ euler321_to_dcm(*sol.rpy_rad.T)
    e_att = log_so3(C_est @ np.swapaxes(Ct, 1, 2))
    for err, blk in ((sol.r_eb_e - rt, slice(6, 9)), (sol.v_eb_e - vt, slice(3, 6)), (e_att, ATT)):
        P = sol.P_nav[30:, blk, blk]
        ee = err[30:]
        nees = np.einsum("ni,nij,nj->n", ee, np.linalg.inv(P), ee)
        print(f"[figure] 30 min NEES mean states {blk.start}:{blk.stop} {nees.mean():.2f}")
        assert 1.5 < nees.mean() < 6.0, (blk, nees.mean())
        assert np.mean(nees > CHI2_3_999) < 0.01


def _outlier_epochs(sol, sim) -> np.ndarray:
    """Solution epochs whose simulated pseudoranges carry an injected outlier."""
    bad_t = sim.t_gps_s[np.any(sim.outlier_m != 0.0, axis=1)]
    d = np.abs(sol.t_rx_gps_s[:, None] - bad_t[None, :]).min(axis=1)
    return d < 0.5


def test_standardised_innovations_are_consistent_and_flag_outliers() -> None:
    """Per-epoch innovation summaries: the standardised pseudorange innovation RMS is ~1 over a
    clean run, and several times larger at the epochs with injected 20–100 m outliers (KF)."""
    clean = _run("kf")
    assert clean.innov_rms_pr.shape == (clean.n,)
    assert np.all(np.isfinite(clean.innov_rms_pr))  # every epoch updated
    rms_pr = _rms(clean.innov_rms_pr)
    assert 0.8 < rms_pr < 1.2, rms_pr  # measured 0.98
    # range rates (R = the simulated 0.1 m/s): below 1, measured 0.68
    rms_rr = _rms(clean.innov_rms_rr)
    assert 0.4 < rms_rr < 1.2, rms_rr
    assert np.all(clean.innov_max_abs >= clean.innov_rms_pr - 1e-12)
    assert np.nanmax(clean.innov_max_abs) < 6.0  # measured 3.9 (~4400 rows of N(0, 1))
    assert clean.num_downweighted.sum() == 0 and clean.num_rejected.sum() == 0  # plain KF

    sol = _run("kf", outliers=0.05)
    _, _, sim = _gnss(outliers=0.05)
    bad = _outlier_epochs(sol, sim)
    assert 50 < bad.sum() < sol.n - 50  # measured 137 of 296
    med_bad = float(np.median(sol.innov_rms_pr[bad]))
    med_ok = float(np.median(sol.innov_rms_pr[~bad]))
    assert med_bad > 3.0 * med_ok, (med_bad, med_ok)  # measured 7.2 vs 1.08
    assert med_ok < 1.5
    # a 20 m outlier with σ = 3 m stands out by more than 4σ at every outlier epoch
    assert sol.innov_max_abs[bad].min() > 4.0  # measured 5.8
    # M-LS down-weights (and rejects) rows; the innovations are those before weighting
    mls = _run("mls", outliers=0.05)
    assert mls.num_downweighted.sum() > 100 and mls.num_rejected.sum() > 50
    assert float(np.median(mls.innov_rms_pr[bad])) > 3.0 * med_ok


class _FakeTty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_only_on_a_terminal(capfd, monkeypatch) -> None:
    """``progress=True``: nothing when stderr is not a terminal (as under pytest); on a
    terminal a one-line bar redrawn at most ~100 times, ending at 100 %."""
    gobs, _, _ = _gnss()
    sol = run_tc(gobs, _nav(), _imu(False), _config("kf"), progress=True)
    out = capfd.readouterr()
    assert out.err == "" and out.out == ""
    for tqdm_available in (False, True):
        if not tqdm_available:
            monkeypatch.setitem(sys.modules, "tqdm", None)  # the built-in bar
        else:
            monkeypatch.delitem(sys.modules, "tqdm", raising=False)
            pytest.importorskip("tqdm")
        fake = _FakeTty()
        monkeypatch.setattr(sys, "stderr", fake)
        sol2 = run_tc(gobs, _nav(), _imu(False), _config("kf"), progress=True)
        monkeypatch.undo()
        text = fake.getvalue()
        assert text.endswith("\n") and text.count("\n") == 1, text
        last = text.rstrip("\n").split("\r")[-1]
        assert "100%" in last and f"{sol2.n}/{sol2.n}" in last, last
        if not tqdm_available:  # redrawn every 1 % of the 296 epochs (+ start and end)
            assert 50 <= text.count("\r") <= 103, text.count("\r")
    np.testing.assert_array_equal(sol.r_eb_e, sol2.r_eb_e)  # the bar changes nothing


def test_lc_standardised_innovations_near_one() -> None:
    """LC on the clean drive: the standardised SPP position / velocity innovations (in the
    scaled SPP covariance) have an RMS near 1 over the run (measured 0.88 and 0.79)."""
    from tightnav.fusion.engine import run_lc

    gobs, _, _ = _gnss()
    sol = run_lc(gobs, _nav(), _imu(False), _config("kf"))
    assert np.isfinite(sol.innov_rms_pr).mean() > 0.95
    assert 0.7 < _rms(sol.innov_rms_pr[np.isfinite(sol.innov_rms_pr)]) < 1.2
    assert 0.6 < _rms(sol.innov_rms_rr[np.isfinite(sol.innov_rms_rr)]) < 1.2
