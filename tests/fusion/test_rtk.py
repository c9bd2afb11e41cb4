"""DGNSS and RTK (fusion.rtk) against the exact truth of the Spirent rose and on the real
MatRTKLIB static pair.

Always run: the shipped rose rover sample with the first 120 s of its base (tests/data/rinex),
cycle slips injected into it (flagged by LLI and unflagged). On ../shared/data (skipped when
absent): the whole 10-minute rose, and the Septentrio static pair against rover_position.txt.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tightnav.frames import C_e_enu, ecef_to_geodetic, geodetic_to_ecef
from tightnav.fusion.rtk import run_rtk, run_rtk_files
from tightnav.gnss.differential import base_residuals, to_epochs
from tightnav.gnss.observables import build_observables, needed_codes
from tightnav.gnss.rinex.nav import read_nav
from tightnav.gnss.rinex.obs import read_obs
from tightnav.io.solution import read_truth
from tightnav.options import Options

SAMPLE = (
    Path(__file__).resolve().parents[2] / "src" / "tightnav" / "data" / "sample" / "spirent_rose"
)
BASE_120 = Path(__file__).resolve().parents[1] / "data" / "rinex" / "spirent_rose_base_120s.obs"
ROSE_BASE_ECEF = (4157177.06580187, 671230.476590636, 4774767.03105544)
NAV = [SAMPLE / "RINEX_GN_Spirent.23N", SAMPLE / "RINEX_EN_Spirent.23L"]


def _options(mode: str = "rtk", **kw: object) -> Options:
    return Options().with_(
        {
            "filter.mode": mode,
            "gnss.systems": ("G", "E"),
            "gnss.iono": "off",
            "gnss.tropo": "off",
            **kw,
        }
    )


def _enu_errors(t: np.ndarray, r: np.ndarray, truth_path: Path) -> np.ndarray:
    tr = read_truth(truth_path)
    i = np.searchsorted(tr.t_gps_s, t)
    assert np.all(np.abs(tr.t_gps_s[i] - t) < 1e-6)
    L, lam, _ = ecef_to_geodetic(tr.r_eb_e[i[0]])
    return (r - tr.r_eb_e[i]) @ C_e_enu(float(L), float(lam)).T


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a**2)))


def test_rtk_on_rose_sample_fixes_every_epoch_at_sub_mm() -> None:
    run = run_rtk_files(SAMPLE / "rover.obs", BASE_120, NAV, _options(), base_ecef_m=ROSE_BASE_ECEF)
    res = run.result
    assert run.n_base_epochs == 120
    fixed = res.mode == "rtk-fix"
    # the rover has 601 epochs; the base covers the first 120 (+ max age 30 s)
    assert int(fixed.sum()) == 120 + 30
    assert np.all(res.mode[150:] == "")
    e = _enu_errors(res.t_gps_s[fixed], res.r_ea_e[fixed], SAMPLE / "Rover-dynamic_PVA_Spirent.csv")
    assert _rms(np.hypot(e[:, 0], e[:, 1])) < 1e-3
    assert _rms(e[:, 2]) < 1e-3
    assert np.all(res.ratio[fixed] >= 3.0)
    # Galileo is used: more satellites than GPS alone has
    g_only = run_rtk_files(
        SAMPLE / "rover.obs",
        BASE_120,
        NAV,
        _options(**{"gnss.systems": ("G",)}),
        base_ecef_m=ROSE_BASE_ECEF,
    )
    assert np.all(res.num_sats[fixed] > g_only.result.num_sats[fixed])
    assert "no base data within rtk.max_age_s" in res.skipped


def test_dgps_on_rose_sample() -> None:
    run = run_rtk_files(
        SAMPLE / "rover.obs", BASE_120, NAV, _options("dgps"), base_ecef_m=ROSE_BASE_ECEF
    )
    res = run.result
    ok = res.mode == "dgps"
    assert int(ok.sum()) == 150
    e = _enu_errors(res.t_gps_s[ok], res.r_ea_e[ok], SAMPLE / "Rover-dynamic_PVA_Spirent.csv")
    # noise-free code: millimetres (the ephemeris and the code model are shared by both)
    assert _rms(np.hypot(e[:, 0], e[:, 1])) < 5e-3
    assert _rms(e[:, 2]) < 5e-3
    assert np.all(np.isnan(res.ratio)) and np.all(res.num_fixed == 0)
    # velocity from the double-differenced Doppler
    tr = read_truth(SAMPLE / "Rover-dynamic_PVA_Spirent.csv")
    i = np.searchsorted(tr.t_gps_s, res.t_gps_s[ok])
    dv = res.v_ea_e[ok] - tr.v_eb_e[i]
    assert _rms(np.linalg.norm(dv, axis=1)) < 2e-3  # noise-free Doppler: 0.3 mm/s


def _prepared(opt: Options):  # noqa: ANN202 - test helper
    nav = read_nav(NAV)
    codes = needed_codes(opt.gnss, phase=True)
    g_r = build_observables(read_obs(SAMPLE / "rover.obs", keep_codes=codes), nav, opt.gnss)
    g_b = build_observables(read_obs(BASE_120, keep_codes=codes), nav, opt.gnss)
    rb = np.array(ROSE_BASE_ECEF)
    base = base_residuals(g_b, nav, rb, opt.gnss, opt.rtk.doppler_slip_cyc, opt.rtk.max_gap_s)
    be, age = to_epochs(base, g_r.t_rx_gps_s, opt.rtk.max_age_s)
    return g_r, nav, be, age, rb


def test_injected_cycle_slips_are_detected_and_the_fix_stays_right() -> None:
    opt = _options()
    g_r, nav, be, age, rb = _prepared(opt)
    ph = g_r.phase_cyc.copy()
    lli = g_r.lli.copy()
    ep = np.repeat(np.arange(g_r.n_epochs), np.diff(g_r.epoch_start))
    flagged = (g_r.sat == "G05") & (ep >= 60)
    ph[flagged] += 7.0
    lli[(g_r.sat == "G05") & (ep == 60)] |= 1
    silent = (g_r.sat == "E24") & (ep >= 80)  # no LLI: the Doppler test must find it
    assert silent.any() and flagged.any()
    ph[silent] -= 3.0
    res = run_rtk(replace(g_r, phase_cyc=ph, lli=lli), nav, be, age, rb, opt)
    assert res.slips == {"G05": 1, "E24": 1}
    assert res.slips_by == {"lli": 1, "doppler": 1}
    fixed = res.mode == "rtk-fix"
    assert int(fixed.sum()) >= 148  # at most the slip epochs themselves float
    e = _enu_errors(res.t_gps_s[fixed], res.r_ea_e[fixed], SAMPLE / "Rover-dynamic_PVA_Spirent.csv")
    assert np.max(np.linalg.norm(e, axis=1)) < 2e-3


def test_unflagged_slip_without_doppler_test_is_caught_by_the_innovation_gate() -> None:
    opt = _options(**{"rtk.doppler_slip_cyc": 0.0})
    g_r, nav, be, age, rb = _prepared(opt)
    ph = g_r.phase_cyc.copy()
    ep = np.repeat(np.arange(g_r.n_epochs), np.diff(g_r.epoch_start))
    ph[(g_r.sat == "G05") & (ep >= 60)] += 5.0
    res = run_rtk(replace(g_r, phase_cyc=ph), nav, be, age, rb, opt)
    assert res.slips.get("G05") == 1 and res.slips_by == {"innovation": 1}
    fixed = res.mode == "rtk-fix"
    e = _enu_errors(res.t_gps_s[fixed], res.r_ea_e[fixed], SAMPLE / "Rover-dynamic_PVA_Spirent.csv")
    assert np.max(np.linalg.norm(e, axis=1)) < 2e-3


def test_static_mode_needs_no_velocity_and_rtk_needs_phase(tmp_path: Path) -> None:
    from tightnav.errors import ConfigError, InputFileError

    with pytest.raises(ConfigError, match="both"):
        run_rtk_files(
            SAMPLE / "rover.obs",
            BASE_120,
            NAV,
            _options(),
            base_llh_deg=(48.0, 9.0, 300.0),
            base_ecef_m=ROSE_BASE_ECEF,
        )
    with pytest.raises(InputFileError, match="second-frequency carrier phase"):
        run_rtk_files(
            SAMPLE / "rover.obs",
            BASE_120,
            NAV,
            _options(**{"rtk.frequencies": "l1+l2"}),
            base_ecef_m=ROSE_BASE_ECEF,
        )
    # a base without carrier phase: a clear error for rtk
    text = BASE_120.read_text().replace("L1C", "X1C")
    nophase = tmp_path / "nophase.obs"
    nophase.write_text(text)
    with pytest.raises(InputFileError, match="carrier phase"):
        run_rtk_files(SAMPLE / "rover.obs", nophase, NAV, _options(), base_ecef_m=ROSE_BASE_ECEF)


# -- ../shared/data ---------------------------------------------------------------------------


@pytest.mark.shared
@pytest.mark.parametrize("frequencies", ["l1", "l1+l2"])
def test_rtk_on_the_whole_rose(shared_data: Path, frequencies: str) -> None:
    d = shared_data / "spirent-rose"
    run = run_rtk_files(
        d / "iono-none_tropo-none" / "Rover-dynamic_MO_Spirent.obs",
        d / "iono-none_tropo-none" / "Base-static_MO_Spirent.obs",
        [d / "RINEX_GN_Spirent.23N", d / "RINEX_EN_Spirent.23L"],
        _options(**{"rtk.frequencies": frequencies}),
        base_ecef_m=ROSE_BASE_ECEF,
    )
    res = run.result
    fixed = res.mode == "rtk-fix"
    assert int(fixed.sum()) == 601  # RTKLIB on these files: 561 of 601
    e = _enu_errors(res.t_gps_s, res.r_ea_e, d / "Rover-dynamic_PVA_Spirent.csv")
    assert _rms(np.hypot(e[:, 0], e[:, 1])) < 1e-3  # RTKLIB: 4.3 mm
    assert _rms(e[:, 2]) < 1e-3  # RTKLIB: 12 mm
    # G13 (the highest, the reference) ends at 10:04:59: the reference changes, the fix holds
    assert res.ref_changes >= 1


@pytest.mark.shared
@pytest.mark.parametrize(
    ("dynamics", "frequencies"), [("kinematic", "l1"), ("static", "l1"), ("kinematic", "l1+l2")]
)
def test_rtk_on_matrtklib_static_pair(shared_data: Path, dynamics: str, frequencies: str) -> None:
    d = shared_data / "matrtklib-static"
    base_llh = [float(v) for v in (d / "base_position.txt").read_text().split()]
    opt = Options().with_(
        {
            "filter.mode": "rtk",
            "gnss.systems": ("G", "E", "C", "J"),
            "gnss.elevation_mask_deg": 15.0,
            "rtk.dynamics": dynamics,
            "rtk.frequencies": frequencies,
        }
    )
    run = run_rtk_files(
        d / "rover.obs", d / "base.obs", [d / "base.nav"], opt, base_llh_deg=base_llh
    )
    res = run.result
    fixed = res.mode == "rtk-fix"
    assert int(fixed.sum()) == 301  # RTKLIB 2.4.3: 301 of 301
    lat, lon, h = (float(v) for v in (d / "rover_position.txt").read_text().split())
    r0 = np.asarray(geodetic_to_ecef(np.radians(lat), np.radians(lon), h)).reshape(3)
    enu = (res.r_ea_e[fixed] - r0) @ C_e_enu(np.radians(lat), np.radians(lon)).T
    dh = np.hypot(enu[:, 0], enu[:, 1])
    assert np.median(dh) < 3e-3  # RTKLIB: 1.0 mm
    assert np.max(np.abs(enu[:, 2])) < 1e-2


@pytest.mark.parametrize("step", [2, 5])
def test_base_at_a_lower_rate_is_interpolated_to_the_rover(step: int) -> None:
    """The base every 2 or 5 s, the rover at 1 Hz: the base O − C interpolated to the rover's
    epochs keeps every epoch fixed at sub-millimetre accuracy."""
    opt = _options()
    g_r, nav, _, _, rb = _prepared(opt)
    codes = needed_codes(opt.gnss, phase=True)
    g_b = build_observables(read_obs(BASE_120, keep_codes=codes), nav, opt.gnss)
    full = base_residuals(g_b, nav, rb, opt.gnss, opt.rtk.doppler_slip_cyc, opt.rtk.max_gap_s)
    sub = replace(
        full,
        **{
            f: getattr(full, f)[::step]
            for f in ("t_gps_s", "code_m", "phase_m", "rate_mps", "slip", "el_rad", "lam_m", "code")
        },
    )
    be, age = to_epochs(sub, g_r.t_rx_gps_s, opt.rtk.max_age_s)
    assert np.nanmax(age[:115]) == step - 1  # the farther of the two base epochs
    res = run_rtk(g_r, nav, be, age, rb, opt)
    fixed = res.mode == "rtk-fix"
    assert int(fixed[:119].sum()) == 119
    e = _enu_errors(res.t_gps_s[fixed], res.r_ea_e[fixed], SAMPLE / "Rover-dynamic_PVA_Spirent.csv")
    assert _rms(np.hypot(e[:, 0], e[:, 1])) < 1e-3 and _rms(e[:, 2]) < 2e-3


def test_fix_and_hold_keeps_the_fix_and_tightens_the_float() -> None:
    runs = {
        hold: run_rtk_files(
            SAMPLE / "rover.obs",
            BASE_120,
            NAV,
            _options(**{"rtk.fix_and_hold": hold}),
            base_ecef_m=ROSE_BASE_ECEF,
        ).result
        for hold in (False, True)
    }
    held = runs[True]
    fixed = held.mode == "rtk-fix"
    assert int(fixed.sum()) == 150
    e = _enu_errors(
        held.t_gps_s[fixed], held.r_ea_e[fixed], SAMPLE / "Rover-dynamic_PVA_Spirent.csv"
    )
    assert _rms(np.hypot(e[:, 0], e[:, 1])) < 1e-3
    # held ambiguities: the float solution is the fixed one, the ratio grows
    assert np.median(held.ratio[fixed]) > 10 * np.median(runs[False].ratio[fixed])


@pytest.mark.shared
def test_rtk_on_geonet_rinex2_pair_agrees_with_rtklib(shared_data: Path) -> None:
    """Two GEONET stations 3.3 km apart, RINEX 2.10 at 30 s with L1/L2 and no Doppler, base at
    its header position: static L1+L2 fixes every epoch, within a centimetre of RTKLIB 2.4.3's
    static L1+L2 fix (``rnx2rtkp`` pos1-posmode=static, frequency l1+l2, elmask 10, broadcast
    iono, Saastamoinen, GPS, continuous AR, base from the RINEX header: last epoch
    -3978242.2787, 3382841.1965, 3649902.6959 m)."""
    d = shared_data / "rtklib-rinex2"
    rtklib = np.array([-3978242.2787, 3382841.1965, 3649902.6959])
    for freq in ("l1+l2", "l1"):
        opt = Options().with_(
            {
                "filter.mode": "rtk",
                "gnss.systems": ("G",),
                "rtk.dynamics": "static",
                "rtk.frequencies": freq,
            }
        )
        run = run_rtk_files(d / "30400920.05o", d / "07590920.05o", [d / "07590920.05n"], opt)
        assert any("APPROX POSITION" in w for w in run.warnings)
        res = run.result
        fixed = res.mode == "rtk-fix"
        assert int(fixed.sum()) >= (120 if freq == "l1+l2" else 110)
        L, lam, _ = ecef_to_geodetic(rtklib)
        enu = (res.r_ea_e[fixed] - rtklib) @ C_e_enu(float(L), float(lam)).T
        assert np.all(np.abs(np.median(enu, axis=0)) < 0.01)


def test_rover_clock_jump_is_no_cycle_slip() -> None:
    """A 1 ms jump of the rover clock in all its code and phase (as receivers that steer
    their clock in steps do) cancels in the double differences and is no slip."""
    opt = _options()
    g_r, nav, be, age, rb = _prepared(opt)
    ep = np.repeat(np.arange(g_r.n_epochs), np.diff(g_r.epoch_start))
    jump_m = 1e-3 * 299792458.0
    after = ep >= 60
    pr = g_r.pseudorange_raw_m + np.where(after, jump_m, 0.0)
    ph = g_r.phase_cyc + np.where(after, jump_m * g_r.freq_hz / 299792458.0, 0.0)
    res = run_rtk(replace(g_r, pseudorange_raw_m=pr, phase_cyc=ph), nav, be, age, rb, opt)
    assert res.slips == {}
    fixed = res.mode == "rtk-fix"
    assert int(fixed.sum()) == 150
    e = _enu_errors(res.t_gps_s[fixed], res.r_ea_e[fixed], SAMPLE / "Rover-dynamic_PVA_Spirent.csv")
    assert np.max(np.linalg.norm(e, axis=1)) < 2e-3


def test_base_and_rover_without_common_time_is_one_clear_error(tmp_path: Path) -> None:
    from tightnav.errors import DataError

    later = tmp_path / "base_an_hour_later.obs"
    later.write_text(BASE_120.read_text().replace("> 2023 01 08 10 ", "> 2023 01 08 11 "))
    with pytest.raises(DataError, match="no epoch within rtk.max_age_s = 30 s of the rover"):
        run_rtk_files(SAMPLE / "rover.obs", later, NAV, _options(), base_ecef_m=ROSE_BASE_ECEF)


def test_rtk_reads_ubx_logs_with_their_own_ephemerides(tmp_path: Path, capsys) -> None:
    """``tightnav rtk`` takes u-blox logs like RINEX: the X20 walk log as rover and as its own
    base (a zero baseline) with no nav file, its RXM-SFRBX ephemerides used: every RTK row
    sits on the given base position, fixed."""
    from tightnav.cli import main
    from tightnav.frames import geodetic_to_ecef
    from tightnav.io.solution import read_solution_csv

    log = Path(__file__).resolve().parents[1] / "data" / "ubx" / "walk_1730_trim.ubx"
    out = tmp_path / "zero.csv"
    base = (40.0967, -105.1471, 1587.0)  # near the walk (its SPP): the satellites' elevations
    argv = ["rtk", str(log), str(log), "--out", str(out), "--systems", "G,E"]
    code = main([*argv, "--base-llh", ",".join(map(str, base))])
    err = capsys.readouterr().err
    assert code == 0, err
    sol = read_solution_csv(out)
    r_b = geodetic_to_ecef(np.radians(base[0]), np.radians(base[1]), base[2])
    d = np.linalg.norm(sol.r_eb_e - r_b, axis=1)
    assert len(sol) == 25 and set(sol.mode) == {"rtk-fix"} and float(d.max()) < 1e-3


@pytest.mark.shared
@pytest.mark.parametrize("mode", ["kinematic", "dgps"])
def test_reported_sigmas_against_the_errors_on_the_real_pair(
    shared_data: Path, tmp_path: Path, capsys, mode: str
) -> None:
    """``tightnav rtk`` then ``tightnav evaluate`` on the MatRTKLIB Septentrio pair: the
    reported sigmas cover the errors against the surveyed point (the 2DRMS share a user reads
    in the evaluate output). The fixed solution's sigmas are pessimistic (NEES < 3): the phase
    sigma of 3 mm is above this receiver's noise."""
    from tightnav.cli import main

    d = shared_data / "matrtklib-static"
    base = ",".join((d / "base_position.txt").read_text().split())
    rover = ",".join((d / "rover_position.txt").read_text().split())
    out = tmp_path / f"{mode}.csv"
    argv = ["rtk", str(d / "rover.obs"), str(d / "base.obs"), str(d / "base.nav"), "--out",
            str(out), "--mode", mode, "--systems", "G,E,C,J", "--elevation-mask", "15",
            "--base-llh", base]  # fmt: skip
    assert main(argv) == 0
    capsys.readouterr()
    assert (
        main(["evaluate", str(out), "--truth-llh", rover, "--json", str(tmp_path / "e.json")]) == 0
    )
    text = capsys.readouterr().out
    line = [ln for ln in text.splitlines() if "inside the reported 2DRMS" in ln]
    print(f"[figure] {mode}: {line[0]}")
    import json

    e = json.loads((tmp_path / "e.json").read_text())
    assert e["n_with_sd"] == 301 and e["share_in_2drms"] >= 0.95
    if mode == "dgps":
        assert 1.0 < e["nees_position"] < 6.0  # honest: measured 2.89
    else:
        assert e["nees_position"] < 3.0  # pessimistic: measured 0.73


# -- the simulated kinematic drive (tightnav.sim.scenario.rtk_drive) ---------------------------


def test_rtk_on_the_simulated_drive_against_the_exact_truth(tmp_path: Path) -> None:
    """5 minutes of the RTK benchmark drive (3 mm phase and 0.3 m code at zenith, 1/sin(el),
    random slips with and without LLI, a 30 s total outage, a base 3.6 km away): fixed at
    ≥ 98 % of the epochs with GNSS, no fix more than 10 cm off, no unflagged slip on a used
    satellite missed, and the fixed positions at the noise level. A double difference holds
    four phases: σ ≈ 2 × 3 mm at zenith (more below), times a horizontal DOP of about 1 and a
    vertical one of about 1.5 with the 10° mask: 10 mm horizontal and 15 mm vertical RMS
    bound what that noise gives (the benchmark measures 6.5 / 10 mm on 10 minutes)."""
    from tightnav.sim.scenario import DRIVE_T0_GPS_S, rtk_drive

    t0 = DRIVE_T0_GPS_S
    given = [("G05", t0 + 60, 3, False), ("E24", t0 + 200, -1, False), ("G13", t0 + 100, 5, True)]
    sc = rtk_drive(300.0, tmp_path, slips=given)
    f = sc.files
    opt = _options(
        **{
            "gnss.iono": "klobuchar", "gnss.tropo": "saastamoinen",
            "filter.elevation_weighting": "sin", "rtk.code_sd_m": 0.3,
            "rtk.phase_sd_m": 0.003, "rtk.doppler_sd_mps": 0.05,
        }
    )  # fmt: skip
    res = run_rtk_files(f["rover"], f["base"], list(f["nav"]), opt, base_ecef_m=sc.base_r_e).result
    sim = sc.sim
    n_gnss = int(sim.tracked.any(axis=1).sum())
    fixed = res.mode == "rtk-fix"
    assert fixed.sum() >= 0.98 * n_gnss
    i = np.searchsorted(sim.t_gps_s, res.t_gps_s)
    L, lam, _ = ecef_to_geodetic(sim.r_ea_e[0])
    e = (res.r_ea_e[fixed] - sim.r_ea_e[i[fixed]]) @ C_e_enu(float(L), float(lam)).T
    assert np.max(np.linalg.norm(e, axis=1)) < 0.10
    assert _rms(np.hypot(e[:, 0], e[:, 1])) < 0.010
    assert _rms(e[:, 2]) < 0.015
    # the first epoch after the outage restarts every ambiguity (LLI): fixed again within 2 s
    dark = np.flatnonzero(~sim.tracked.any(axis=1))
    assert dark.size == 30
    t_back = sim.t_gps_s[dark[-1] + 1]
    assert res.t_gps_s[fixed & (res.t_gps_s >= t_back)][0] - t_back <= 2.0
    # every unflagged slip of a satellite above the mask restarted its ambiguity that epoch
    events = {(t, name.split("_")[0]) for t, name, fr, _ in res.slip_log if fr == 0}
    unflagged = [s for s in sim.slip_log if not s.flagged]
    checked = 0
    assert len(unflagged) >= 2
    for s in unflagged:
        k = int(np.searchsorted(sim.t_gps_s, s.t_gps_s))
        if np.degrees(sim.el_rad[k, sim.sat_index(s.sat)]) >= 10.0:
            assert (sim.t_gps_s[k], s.sat) in events, s
            checked += 1
    assert checked >= 2


@pytest.mark.parametrize(("systems", "code_sd_m"), [(("G", "E"), 0.3), (("G",), 3.0)])
def test_wide_lane_first_against_the_joint_search(
    tmp_path: Path, systems: tuple[str, ...], code_sd_m: float
) -> None:
    """``rtk.frequencies = "l1+l2"`` on the simulated drive with L2/E5b (5 minutes, the
    benchmark's phase noise, slips and outage; code 0.3 m with GPS + Galileo, and 3 m with GPS
    alone, where the first fix takes a few epochs): the wide-lane-first route fixes at least
    the epochs of the joint search (``rtk.wide_lane = false``), as early, after the outage as
    early, never more than 10 cm off, with at least as many ambiguities fixed on average."""
    from tightnav.sim.scenario import rtk_drive

    sc = rtk_drive(
        300.0, tmp_path, second_frequency=True, pseudorange_sd_m=code_sd_m, systems=systems
    )
    f, sim = sc.files, sc.sim
    L, lam, _ = ecef_to_geodetic(sim.r_ea_e[0])
    C = C_e_enu(float(L), float(lam))
    t_back = sim.t_gps_s[np.flatnonzero(~sim.tracked.any(axis=1))[-1] + 1]
    out = {}
    for wide_lane in (False, True):
        opt = _options(
            **{
                "gnss.systems": systems, "gnss.iono": "klobuchar", "gnss.tropo": "saastamoinen",
                "filter.elevation_weighting": "sin", "rtk.code_sd_m": code_sd_m,
                "rtk.phase_sd_m": 0.003, "rtk.doppler_sd_mps": 0.05,
                "rtk.frequencies": "l1+l2", "rtk.wide_lane": wide_lane,
            }
        )  # fmt: skip
        res = run_rtk_files(f["rover"], f["base"], list(f["nav"]), opt, base_ecef_m=sc.base_r_e)
        r = res.result
        fixed = r.mode == "rtk-fix"
        i = np.searchsorted(sim.t_gps_s, r.t_gps_s)
        err = np.linalg.norm((r.r_ea_e - sim.r_ea_e[i]) @ C.T, axis=1)
        out[wide_lane] = {
            "fixed": fixed,
            "first": r.t_gps_s[fixed][0],
            "refix": r.t_gps_s[fixed & (r.t_gps_s >= t_back)][0],
            "wrong": int(np.sum(err[fixed] > 0.10)),
            "n_fixed": float(r.num_fixed[fixed].mean()),
        }
    wl, joint = out[True], out[False]
    assert np.all(wl["fixed"] >= joint["fixed"])  # every epoch the joint search fixes
    assert wl["first"] <= joint["first"] and wl["refix"] <= joint["refix"]
    assert wl["wrong"] == 0 and joint["wrong"] == 0
    assert wl["n_fixed"] >= joint["n_fixed"]
    assert wl["fixed"].sum() >= 0.95 * sim.tracked.any(axis=1).sum()


def _whole_and_chunked(monkeypatch, rover: Path, base: Path, nav: list, opt: Options) -> None:
    """``run_rtk_files`` with the files read in one chunk each and in chunks of 40 kB: the
    same solution, slips and warnings, bit for bit."""
    import tightnav.gnss.rinex.obs as obs_mod

    def once():  # noqa: ANN202
        r = run_rtk_files(rover, base, nav, opt, base_ecef_m=ROSE_BASE_ECEF)
        return r.result, r.warnings, r.n_rover_epochs, r.n_base_epochs

    whole = once()
    with monkeypatch.context() as m:
        m.setattr(obs_mod, "STREAM_CHUNK_BYTES", 40_000)
        chunked = once()
    a, b = whole[0], chunked[0]
    assert whole[1:] == chunked[1:]
    np.testing.assert_array_equal(a.r_ea_e, b.r_ea_e)
    np.testing.assert_array_equal(a.mode, b.mode)
    np.testing.assert_array_equal(a.ratio, b.ratio)
    assert a.slips == b.slips and a.slips_by == b.slips_by
    assert (a.mode == "rtk-fix").sum() >= 0.95 * (a.mode != "").sum() > 100


def test_rover_and_base_read_in_chunks_give_the_same_run(monkeypatch) -> None:
    """The shipped rover (810 kB: about 20 chunks of 40 kB) and the 120 s base (4 chunks)."""
    _whole_and_chunked(monkeypatch, SAMPLE / "rover.obs", BASE_120, NAV, _options())


@pytest.mark.shared
def test_dual_frequency_rtk_read_in_chunks_gives_the_same_run(shared_data, monkeypatch) -> None:
    """The whole rose with L1+L2: the second-frequency signals built chunk by chunk too."""
    d = shared_data / "spirent-rose"
    _whole_and_chunked(
        monkeypatch,
        d / "iono-none_tropo-none" / "Rover-dynamic_MO_Spirent.obs",
        d / "iono-none_tropo-none" / "Base-static_MO_Spirent.obs",
        [d / "RINEX_GN_Spirent.23N", d / "RINEX_EN_Spirent.23L"],
        _options(**{"rtk.frequencies": "l1+l2"}),
    )
