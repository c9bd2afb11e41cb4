"""The filter on starts and events a real log has: a static start with MEMS gyros (heading
unknown until the GNSS course gives it), ZUPT/ZARU while still, a poor start that the robust
weights alone cannot recover from (integrity reset), GNSS outages on the output grid, and
scale-factor states with one satellite while turning. Simulated drives with exact truth."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from tightnav.frames import C_e_enu, C_e_n, ecef_to_geodetic
from tightnav.fusion.engine import initial_state_from_spp, run_tc
from tightnav.fusion.initial import UNKNOWN_HEADING_SD_RAD
from tightnav.gnss.rinex.nav import read_nav
from tightnav.imu.errors import preset
from tightnav.rotation import euler321_to_dcm, log_so3
from tightnav.sim.gnss import Outage
from tightnav.sim.scenario import DRIVE_T0_GPS_S, SAMPLE_NAV_PATHS, mems_drive
from tightnav.sim.trajectory import Accelerate, Start, Static, Straight, Turn

T0 = DRIVE_T0_GPS_S


@cache
def _nav():
    return read_nav(SAMPLE_NAV_PATHS)


@cache
def _rest_start(outage: bool = False):
    """40 s at rest (MEMS gyros: no gyrocompassing), then a drive with turns."""
    segs = [Static(40), Accelerate(10, 15.0), Straight(30), Turn(20, 90), Straight(40),
            Turn(20, -90), Straight(30), Accelerate(10, -15.0), Static(20)]  # fmt: skip
    outages = (Outage(T0 + 100.0, T0 + 130.0, 0),) if outage else ()
    return mems_drive(
        segs,
        Start(48.78, 9.18, 320.0, heading_deg=120.0, speed_mps=0.0, t_gps_s=T0),
        modelled_errors_only=True,
        nav=_nav(),
        outages=outages,
    )


def _errors(sc, sol):
    """Horizontal error (m), velocity error norm (m/s) and heading error (deg) per row."""
    rt, vt, _, Ct, _ = sc.trajectory.evaluate(sol.t_gps_s)
    L, lam, _ = ecef_to_geodetic(rt[0])
    e = (sol.r_eb_e - rt) @ C_e_enu(float(L), float(lam)).T
    Ls, ls, _ = ecef_to_geodetic(sol.r_eb_e)
    C = np.swapaxes(C_e_n(Ls, ls), 1, 2) @ euler321_to_dcm(*sol.rpy_rad.T)
    e_att = log_so3(C @ np.swapaxes(Ct, 1, 2)) @ C_e_n(float(L), float(lam)).T
    return (
        np.hypot(e[:, 0], e[:, 1]),
        np.linalg.norm(sol.v_eb_e - vt, axis=1),
        np.degrees(e_att[:, 2]),
    )


def test_static_start_heading_unknown_then_from_the_course() -> None:
    """alignment "auto" on a static start: levelled at once (no waiting), the heading unknown
    (sigma 180°, said so), set from the GNSS course once moving; the run covers the static
    part too and ends within a metre."""
    sc = _rest_start()
    o = sc.filter_options()
    init = initial_state_from_spp(sc.gobs, _nav(), sc.imu, o, spp=sc.spp)
    assert init.t_gps_s < T0 + 3.5  # the first epoch: no waiting for motion
    assert not init.heading_known and init.att_sd_rad[2] == UNKNOWN_HEADING_SD_RAD
    assert "heading unknown" in init.how and "static levelling" in init.how
    sol = run_tc(sc.gobs, _nav(), sc.imu, o, spp=sc.spp, init=init)
    (t_h, what), *rest = sol.events
    # two moving epochs with consistent courses after the start at 40 s
    assert "heading set from the GNSS course" in what and T0 + 40.0 < t_h < T0 + 44.0
    assert not any("reset" in e for _, e in rest)
    h, ev, eyaw = _errors(sc, sol)
    moving = sol.t_gps_s > t_h + 5.0
    print(f"\n[figure] static start: heading set at {t_h - T0:.1f} s; then hRMS "
          f"{np.sqrt(np.mean(h[moving] ** 2)):.2f} m, heading RMS "
          f"{np.sqrt(np.mean(eyaw[moving] ** 2)):.2f} deg")  # fmt: skip
    assert np.sqrt(np.mean(h[moving] ** 2)) < 1.0
    assert np.sqrt(np.mean(eyaw[moving] ** 2)) < 1.0
    # the reported heading sigma is honest: 180° at first, and while the filter narrows it
    # down at rest (it does: the error shrinks with it) the error stays within 3σ
    sd_yaw = np.degrees(sol.sd_rpy_rad[:, 2])
    k39 = int(np.searchsorted(sol.t_gps_s, T0 + 39.0))
    print(f"[figure] static start at rest: heading error {eyaw[0]:+.1f} deg (sigma "
          f"{sd_yaw[0]:.0f}) at the first row, {eyaw[k39]:+.1f} deg (sigma {sd_yaw[k39]:.1f}) "
          "at 39 s")  # fmt: skip
    assert sd_yaw[0] > 90.0 and sd_yaw[moving].max() < 3.0
    assert np.all(np.abs(eyaw) <= 3.0 * sd_yaw + 0.5)


def test_zupt_and_zaru_while_still() -> None:
    """ZUPT/ZARU during the 40 s at rest: velocity held at zero and the gyro biases learnt
    before the car moves (the ZARU rows' innovations are consistent)."""
    sc = _rest_start()
    still = sc.trajectory.t_gps_s
    runs = {}
    for zupt in (False, True):
        o = sc.filter_options(**{"zupt.enabled": zupt})
        runs[zupt] = run_tc(sc.gobs, _nav(), sc.imu, o, spp=sc.spp)
    del still
    for zupt, sol in runs.items():
        _, ev, _ = _errors(sc, sol)
        rest = (sol.t_gps_s > T0 + 5.0) & (sol.t_gps_s < T0 + 39.0)
        b = np.degrees(sol.gyro_bias_radps[rest][-1]) * 3600.0
        print(f"\n[figure] zupt {zupt}: velocity RMS at rest {np.sqrt(np.mean(ev[rest] ** 2)):.4f} "
              f"m/s, gyro bias at 39 s {np.round(b, 1)} deg/h (truth ±50)")  # fmt: skip
    on, off = runs[True], runs[False]
    rep = on.report
    assert rep.n["zupt"] > 100 and rep.n["zaru"] > 100
    assert 0.3 < rep.rms("zaru") < 2.0 and rep.rms("zupt") < 2.0
    rest = (on.t_gps_s > T0 + 5.0) & (on.t_gps_s < T0 + 39.0)
    _, ev_on, _ = _errors(sc, on)
    _, ev_off, _ = _errors(sc, off)
    assert np.sqrt(np.mean(ev_on[rest] ** 2)) < 0.5 * np.sqrt(np.mean(ev_off[rest] ** 2))
    # ZARU observes the biases: the gyro z bias (truth +50 deg/h) is known before moving
    bz_on = np.degrees(on.gyro_bias_radps[rest][-1, 2]) * 3600.0
    sd_on = np.degrees(on.sd_rpy_rad[rest][-1, 2])
    assert abs(bz_on - 50.0) < 20.0
    assert sd_on > 0.0
    # no ZUPT while moving at constant velocity: the filter's own speed gates it
    moving = (on.t_gps_s > T0 + 60.0) & (on.t_gps_s < T0 + 80.0)
    h, _, _ = _errors(sc, on)
    assert np.sqrt(np.mean(h[moving] ** 2)) < 1.5


def test_output_grid_through_an_outage_to_the_end_of_the_imu_data() -> None:
    """grid_hz: rows every second through a 30 s full outage (INS, with growing sigmas) and
    after the last GNSS epoch to the end of the IMU data; with the smoother they are smoothed
    (the outage bridged better than forward)."""
    sc = _rest_start(outage=True)
    o = sc.filter_options()
    sol = run_tc(sc.gobs, _nav(), sc.imu, o, spp=sc.spp, grid_hz=1.0)
    t = sol.t_gps_s
    gap = (t > T0 + 100.5) & (t < T0 + 129.5)
    assert np.count_nonzero(gap) >= 28 and np.all(sol.status[gap] == "ins")
    assert np.all(np.diff(t) > 0.5) and np.all(np.diff(t) < 1.5)
    assert sc.gobs.t_rx_gps_s[-1] < sc.imu.t_gps_s[-1] - 0.9
    assert t[-1] > sc.imu.t_gps_s[-1] - 1.0  # to the end of the IMU data
    sd = np.hypot(sol.sd_enu_m[gap, 0], sol.sd_enu_m[gap, 1])
    assert np.all(np.diff(sd) > 0)  # INS only: the sigmas grow
    h, _, _ = _errors(sc, sol)
    assert np.mean(h[gap] <= 2.0 * sd) > 0.9
    sm = run_tc(sc.gobs, _nav(), sc.imu, o, spp=sc.spp, grid_hz=1.0, smoother=True)
    np.testing.assert_array_equal(sm.t_gps_s, t)
    h_s, _, _ = _errors(sc, sm)
    print(f"\n[figure] 30 s outage on the grid: forward max {h[gap].max():.2f} m, smoothed "
          f"{h_s[gap].max():.2f} m")  # fmt: skip
    assert h_s[gap].max() < 0.5 * h[gap].max()


def test_poor_start_recovered_by_the_integrity_reset() -> None:
    """A start with the heading 100° wrong (as a bad given attitude): IAE starves (it rejects
    the very measurements that could pull it back) and without integrity the run is lost;
    with the starved-weight fallback and the integrity monitor it recovers and says so."""
    sc = mems_drive(modelled_errors_only=True, nav=_nav())
    o = sc.filter_options("iae")
    init = initial_state_from_spp(sc.gobs, _nav(), sc.imu, o, spp=sc.spp)
    L, lam, _ = ecef_to_geodetic(init.r_eb_e)
    Cen = C_e_n(float(L), float(lam))
    yaw_off = euler321_to_dcm(0.0, 0.0, np.radians(100.0))
    bad = replace(init, C_b_e=Cen.T @ yaw_off @ Cen @ init.C_b_e)
    off = o.with_(**{"integrity.enabled": False})
    lost = run_tc(sc.gobs, _nav(), sc.imu, off, spp=sc.spp, init=bad)
    kept = run_tc(sc.gobs, _nav(), sc.imu, o, spp=sc.spp, init=bad)
    kf = run_tc(sc.gobs, _nav(), sc.imu, sc.filter_options("kf"), spp=sc.spp, init=bad)
    h_lost, _, _ = _errors(sc, lost)
    h_kept, _, _ = _errors(sc, kept)
    h_kf, _, _ = _errors(sc, kf)
    late = kept.t_gps_s > T0 + 100.0
    rms = np.sqrt(np.mean(h_kept[late] ** 2))
    print(f"\n[figure] poor start (heading 100° off): IAE without integrity max "
          f"{h_lost.max():.0f} m; with the starved fallback max {h_kept.max():.1f} m "
          f"({kept.n_starved} starved epochs), hRMS after 100 s {rms:.2f} m; KF "
          f"{np.sqrt(np.mean(h_kf[late] ** 2)):.2f} m")  # fmt: skip
    assert h_lost.max() > 1000.0
    assert kept.n_starved > 0 and h_kept.max() < 50.0 and rms < 3.0
    # the reset itself (a lower NIS threshold makes the monitor act on this run)
    reset = run_tc(
        sc.gobs, _nav(), sc.imu, o.with_(**{"integrity.max_nis": 4.0}), spp=sc.spp, init=bad
    )
    texts = [e for _, e in reset.events]
    assert any(e.startswith("reset from the GNSS fix") for e in texts), texts
    assert int((reset.event == "reset").sum()) == sum(e.startswith("reset") for e in texts)
    h_r, _, _ = _errors(sc, reset)
    assert np.sqrt(np.mean(h_r[late] ** 2)) < 3.0


@pytest.mark.slow
def test_scale_factor_states_with_one_satellite_while_turning() -> None:
    """Industrial MEMS with 1000 ppm gyro and accelerometer scale factors, a drive of
    turns, then 60 s of turning with a single satellite: the 21(+clock)-state filter learns
    the scale factors from the turns and halves the error the 15-state one reaches."""
    model = replace(
        preset("industrial-mems"),
        gyro_scale_ppm=np.array([1000.0, -1000.0, 1000.0]),
        accel_scale_ppm=np.array([1000.0, 1000.0, -1000.0]),
        gyro_misalignment_rad=0.0,
        accel_misalignment_rad=0.0,
    )
    segs = [Straight(30), Turn(20, 180), Straight(20), Turn(20, -180), Straight(20),
            Turn(30, 360), Straight(20), Turn(30, -360), Straight(30), Turn(60, 720, bank_deg=5),
            Straight(30), Turn(20, 90), Straight(30)]  # fmt: skip
    t_out = 220.0
    sc = mems_drive(
        segs, imu_model=model, nav=_nav(), outages=((T0 + t_out, T0 + t_out + 60.0, 1),)
    )
    res = {}
    for sf in (False, True):
        sol = run_tc(sc.gobs, _nav(), sc.imu, sc.filter_options(**{"imu.scale_factors": sf}))
        h, _, eyaw = _errors(sc, sol)
        res[sf] = (h.max(), np.sqrt(np.mean(eyaw[30:] ** 2)), sol)
        print(f"\n[figure] 1000 ppm scale factors, 60 s with one satellite while turning: "
              f"scale-factor states {sf}: max horizontal {h.max():.2f} m, heading RMS "
              f"{res[sf][1]:.3f} deg")  # fmt: skip
    assert res[True][0] < 0.6 * res[False][0]
    assert res[True][1] < res[False][1]
    g = res[True][2].gyro_scale
    i = np.searchsorted(res[True][2].t_gps_s, T0 + t_out)
    print(f"[figure] gyro scale factors learnt before the outage {np.round(g[i] * 1e6)} ppm "
          "(truth 1000, -1000, 1000)")  # fmt: skip
    assert 300.0 < g[i, 2] * 1e6 < 1500.0  # gyro z: truth 1000 ppm, learnt from the turns
