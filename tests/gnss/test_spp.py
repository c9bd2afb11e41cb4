"""Single point positioning against exact truth (Spirent simulator), real receivers (with
RTKLIB's figures as the bar) and synthetic faults.

Tests on the shipped sample always run; those on ../shared/data skip when it is absent.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tightnav.frames import ecef_to_enu, ecef_to_geodetic, geodetic_to_ecef
from tightnav.gnss.observables import ObservableOptions, build_observables
from tightnav.gnss.rinex.nav import read_nav
from tightnav.gnss.rinex.obs import read_obs
from tightnav.gnss.spp import SppOptions, run_spp_files, solve_spp, solve_spp_chunked
from tightnav.io.solution import read_truth

SAMPLE = (
    Path(__file__).resolve().parents[2] / "src" / "tightnav" / "data" / "sample" / "spirent_rose"
)
SPIRENT_RX_E = np.array([-481819.31349724, 5507219.95375401, 3170373.73538364])
#: Spirent's BeiDou GEO truth does not follow the ICD GEO model applied to its own broadcast
#: records (thousands of km apart: tests/gnss/test_ephemeris.py), so its GEO pseudoranges
#: cannot be matched by a receiver; E11's simulated clock leaves its broadcast polynomial by
#: 2.6 cm 300 s after toc (the other Galileo satellites agree to 0.1 mm). Both are excluded
#: where mm-level agreement is tested, and said so.
SPIRENT_DATA_DEFECTS = ("C01", "C02", "C03", "C04", "C05", "E11")


def enu_errors(r: np.ndarray, truth_e: np.ndarray) -> np.ndarray:
    L, lam, _ = ecef_to_geodetic(truth_e)
    return ecef_to_enu(r - truth_e, L, lam)


# --------------------------------------------------------------------------------------------
# shipped sample: Spirent rose drive (moving, exact PVA truth), no atmosphere simulated
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rose():
    obs = read_obs(SAMPLE / "rover.obs")
    nav = read_nav([SAMPLE / "RINEX_GN_Spirent.23N", SAMPLE / "RINEX_EN_Spirent.23L"])
    truth = read_truth(SAMPLE / "Rover-dynamic_PVA_Spirent.csv")
    return obs, nav, truth


def _truth_at(truth, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = np.stack([np.interp(t, truth.t_gps_s, truth.r_eb_e[:, i]) for i in range(3)], axis=1)
    v = np.stack([np.interp(t, truth.t_gps_s, truth.v_eb_e[:, i]) for i in range(3)], axis=1)
    return r, v


@pytest.mark.parametrize("systems", [("G",), ("E",), ("G", "E")])
def test_rose_moving_rover_millimetre(rose, systems) -> None:
    """Noise-free simulator ranges of a moving rover: every epoch within 2 mm in 3D (the RINEX
    file prints pseudoranges to 1 mm), velocity from Doppler within 1 cm/s."""
    obs, nav, truth = rose
    opt = ObservableOptions(systems=systems, iono="off", tropo="off")
    gobs = build_observables(obs, nav, opt)
    res = solve_spp(gobs, nav, SppOptions(observables=opt), obs.header.approx_position_m)
    assert res.valid.all()
    r_true, v_true = _truth_at(truth, res.t_gps_s)
    err = np.linalg.norm(res.r_ea_e - r_true, axis=1)
    assert err.max() < 2.5e-3
    verr = np.abs(res.v_ea_e - v_true)
    assert verr.max() < 0.01
    # the simulated receiver clock is exactly zero: offset and drift estimated as such
    assert np.abs(res.clock_m).max() < 3e-3
    assert np.abs(res.clock_drift_mps).max() < 0.01


def test_rose_weightings_agree_on_clean_data(rose) -> None:
    """Weighting changes only the noise mapping: on clean data all three schemes agree."""
    obs, nav, _ = rose
    opt = ObservableOptions(systems=("G", "E"), iono="off", tropo="off")
    gobs = build_observables(obs, nav, opt)
    pos = {
        w: solve_spp(gobs, nav, SppOptions(observables=opt, weighting=w)).r_ea_e
        for w in ("sin2", "seed", "equal")
    }
    assert np.abs(pos["sin2"] - pos["seed"]).max() < 3e-3
    assert np.abs(pos["sin2"] - pos["equal"]).max() < 3e-3


def test_fde_excludes_a_faulty_satellite(rose) -> None:
    """A 60 m error on one satellite for 100 epochs is detected by the chi-square test and
    excluded; the position stays at the clean level."""
    obs, nav, truth = rose
    opt = ObservableOptions(systems=("G", "E"), iono="off", tropo="off")
    gobs = build_observables(obs, nav, opt)
    clean = solve_spp(gobs, nav, SppOptions(observables=opt))
    bad_sat = "G14"
    rows = np.flatnonzero(gobs.sat == bad_sat)[100:200]
    gobs.pseudorange_raw_m[rows] += 60.0
    faulty_epochs = np.searchsorted(gobs.epoch_start, rows, side="right") - 1
    res = solve_spp(gobs, nav, SppOptions(observables=opt))
    assert np.all(res.status[faulty_epochs] == "fde")
    assert all(res.excluded[e] == [bad_sat] for e in faulty_epochs)
    assert np.abs(res.r_ea_e - clean.r_ea_e).max() < 3e-3
    # without FDE the fault is flagged, not silently accepted
    res_nofde = solve_spp(gobs, nav, SppOptions(observables=opt, fde=False))
    assert np.all(res_nofde.status[faulty_epochs] == "chi2")
    assert np.abs(res_nofde.r_ea_e[faulty_epochs] - clean.r_ea_e[faulty_epochs]).max() > 5.0


def test_dops_match_independent_computation(rose) -> None:
    """DOPs from the ENU geometry matrix, recomputed here from the satellite positions."""
    obs, nav, _ = rose
    opt = ObservableOptions(systems=("G",), iono="off", tropo="off")
    gobs = build_observables(obs, nav, opt)
    res = solve_spp(gobs, nav, SppOptions(observables=opt))
    k = 42
    r = res.r_ea_e[k]
    sl = gobs.rows(k)
    d = gobs.r_ej_e[sl] - r
    u = d / np.linalg.norm(d, axis=1)[:, None]
    L, lam, _ = ecef_to_geodetic(r)
    u_enu = ecef_to_enu(u, L, lam)
    el = np.arcsin(u_enu[:, 2])
    u_enu = u_enu[el >= np.radians(10.0)]
    G = np.hstack([-u_enu, np.ones((u_enu.shape[0], 1))])
    Q = np.linalg.inv(G.T @ G)
    assert res.num_sats[k] == u_enu.shape[0]
    assert res.pdop[k] == pytest.approx(np.sqrt(np.trace(Q[:3, :3])), rel=1e-4)
    assert res.hdop[k] == pytest.approx(np.sqrt(Q[0, 0] + Q[1, 1]), rel=1e-4)
    assert res.vdop[k] == pytest.approx(np.sqrt(Q[2, 2]), rel=1e-4)
    assert res.gdop[k] == pytest.approx(np.sqrt(np.trace(Q)), rel=1e-4)


def test_too_few_satellites_reported_not_solved(rose) -> None:
    """An epoch left with three satellites has no solution and says why."""
    obs, nav, _ = rose
    opt = ObservableOptions(systems=("G",), iono="off", tropo="off")
    gobs = build_observables(obs, nav, opt)
    k = 10
    sl = gobs.rows(k)
    gobs.pseudorange_raw_m[sl.start + 3 : sl.stop] = np.nan
    res = solve_spp(gobs, nav, SppOptions(observables=opt))
    assert res.status[k] == "few-sats"
    assert not res.valid[k]
    assert np.isnan(res.r_ea_e[k]).all()
    assert res.valid[k + 1]


def test_missing_ephemeris_is_counted(rose, tmp_path: Path) -> None:
    """A navigation file without the records of some satellites: their observations are
    skipped and counted, the others are used."""
    obs, _, _ = rose
    src = (SAMPLE / "RINEX_GN_Spirent.23N").read_text().splitlines(keepends=True)
    end = next(i for i, ln in enumerate(src) if "END OF HEADER" in ln) + 1
    body = src[end:]
    keep: list[str] = []
    i = 0
    while i < len(body):  # RINEX 3 GPS records: 8 lines each
        rec = body[i : i + 8]
        if not rec[0].startswith(("G05", "G07")):
            keep += rec
        i += 8
    nav_path = tmp_path / "partial.23N"
    nav_path.write_text("".join(src[:end] + keep))
    nav = read_nav(nav_path)
    opt = ObservableOptions(systems=("G",), iono="off", tropo="off")
    gobs = build_observables(obs, nav, opt)
    reason = next(k for k in gobs.skipped if k.startswith("no valid ephemeris"))
    assert "G05" in reason and "G07" in reason
    n_obs_g05_g07 = sum(
        int(np.isfinite(obs.get("G", "C1C")[:, obs.sats["G"].index(s)]).sum())
        for s in ("G05", "G07")
    )
    assert gobs.skipped[reason] == n_obs_g05_g07
    assert not np.isin(gobs.sat, ["G05", "G07"]).any()
    res = solve_spp(gobs, nav, SppOptions(observables=opt))
    assert res.valid.mean() > 0.99


def test_chunked_spp_counts_skips_once(rose, tmp_path: Path) -> None:
    """:func:`solve_spp_chunked` = one call over the file, and what was skipped is counted
    once (every chunk carries the file's counts), also through :func:`run_spp_files`."""
    obs, nav, _ = rose
    opt = ObservableOptions(systems=("G", "E"), iono="off", tropo="off", exclude_sats=("G05",))
    gobs = build_observables(obs, nav, opt)
    assert gobs.skipped
    so = SppOptions(observables=opt)
    full = solve_spp(gobs, nav, so)
    part = solve_spp_chunked(gobs, nav, so, chunk_epochs=37)
    np.testing.assert_array_equal(part.status, full.status)
    np.testing.assert_allclose(part.r_ea_e, full.r_ea_e, atol=1e-6)
    assert part.skipped == full.skipped == gobs.skipped
    run = run_spp_files(SAMPLE / "rover.obs", [SAMPLE / "RINEX_GN_Spirent.23N"], so)
    assert run.observables is not None and run.nav is not None
    assert run.result.skipped == run.observables.skipped


def test_excluded_satellites_option(rose) -> None:
    obs, nav, _ = rose
    opt = ObservableOptions(systems=("G",), iono="off", tropo="off", exclude_sats=("G14",))
    gobs = build_observables(obs, nav, opt)
    assert "G14" not in set(gobs.sat)
    assert any("G14" in k for k in gobs.skipped)


def test_empty_epoch_has_no_solution(tmp_path: Path) -> None:
    """An epoch record with no satellites is kept as an epoch without a solution."""
    lines = (SAMPLE / "rover.obs").read_text().splitlines(keepends=True)
    end = next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln) + 1
    epochs = [i for i in range(end, len(lines)) if lines[i].startswith(">")]
    head = lines[:end] + lines[epochs[0] : epochs[3]]
    empty = "> 2023 01 08 10 00  3.0000000  0  0\n"
    path = tmp_path / "empty_epoch.obs"
    path.write_text("".join(head) + empty + "".join(lines[epochs[4] : epochs[6]]))
    run = run_spp_files(
        path,
        [SAMPLE / "RINEX_GN_Spirent.23N"],
        SppOptions(observables=ObservableOptions(systems=("G",), iono="off", tropo="off")),
    )
    res = run.result
    assert res.status.size == 6
    assert res.status[3] == "few-sats"
    assert res.valid.sum() == 5
    assert "few-sats 1" in run.summary()


# --------------------------------------------------------------------------------------------
# Spirent static 4 h (exact truth at 30°N 95°E 0 m)
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def spirent_static(shared_data: Path):
    d = shared_data / "spirent-static-4h"
    nav = read_nav(sorted(d.glob("Spirent_RINEX_*.23?")))
    return d, nav


def _spirent_spp(d: Path, nav, folder: str, systems, **kw):
    obs = read_obs(d / folder / "Spirent_RINEX_MO.obs")
    opt = ObservableOptions(systems=systems, **kw)
    gobs = build_observables(obs, nav, opt)
    res = solve_spp(gobs, nav, SppOptions(observables=opt), obs.header.approx_position_m)
    return res, enu_errors(res.r_ea_e, SPIRENT_RX_E)


@pytest.mark.shared
def test_spirent_static_gps_sub_millimetre(spirent_static) -> None:
    """GPS only, no atmosphere: every epoch within 1 mm horizontally and 1.5 mm vertically
    (RTKLIB and INSTINCT reach < 1 mm). Elevation mask 0° as in RTKLIB's reference run:
    the simulator has no multipath or noise, so low satellites only help the geometry."""
    d, nav = spirent_static
    res, e = _spirent_spp(
        d, nav, "Iono-none_tropo-none", ("G",), iono="off", tropo="off", elevation_mask_deg=0.0
    )
    assert res.valid.all() and res.status.size == 49
    h = np.hypot(e[:, 0], e[:, 1])
    print(
        f"\n[figure] Spirent GPS: max h {h.max() * 1e3:.3f} mm, max v "
        f"{np.abs(e[:, 2]).max() * 1e3:.3f} mm over {h.size} epochs"
    )
    assert h.max() < 1.0e-3
    assert np.abs(e[:, 2]).max() < 1.5e-3


@pytest.mark.shared
def test_spirent_static_multi_gnss_millimetre(spirent_static) -> None:
    """GPS + Galileo + BeiDou + QZSS (simulator defects excluded, see SPIRENT_DATA_DEFECTS):
    every epoch within 5 mm in each axis."""
    d, nav = spirent_static
    res, e = _spirent_spp(
        d,
        nav,
        "Iono-none_tropo-none",
        ("G", "E", "C", "J"),
        iono="off",
        tropo="off",
        elevation_mask_deg=0.0,
        exclude_sats=SPIRENT_DATA_DEFECTS,
    )
    assert res.valid.all()
    assert set(res.isb_m) == {"E", "C"}  # QZSS shares the GPS clock
    h = np.hypot(e[:, 0], e[:, 1])
    print(
        f"\n[figure] Spirent GECJ: max h {h.max() * 1e3:.3f} mm, max v "
        f"{np.abs(e[:, 2]).max() * 1e3:.3f} mm"
    )
    assert h.max() < 5e-3
    assert np.abs(e[:, 2]).max() < 5e-3


@pytest.mark.shared
def test_spirent_static_klobuchar_saastamoinen(spirent_static) -> None:
    """Klobuchar and Saastamoinen simulated and corrected: GPS within 0.3 m at every epoch
    (the simulator maps its Saastamoinen delays with Niell's functions, our default)."""
    d, nav = spirent_static
    res, e = _spirent_spp(d, nav, "Iono-Klob_tropo-Saast", ("G",))
    assert res.valid.all()
    err3d = np.linalg.norm(e, axis=1)
    print(f"\n[figure] Spirent Klobuchar+Saastamoinen GPS: max 3D {err3d.max():.3f} m")
    assert err3d.max() < 0.3
    # and the corrections matter: without them the error is metres
    _, e_raw = _spirent_spp(d, nav, "Iono-Klob_tropo-Saast", ("G",), iono="off", tropo="off")
    assert np.linalg.norm(e_raw, axis=1).max() > 3.0


# --------------------------------------------------------------------------------------------
# real receivers
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def matrtklib(shared_data: Path):
    d = shared_data / "matrtklib-static"
    obs = read_obs(d / "rover.obs")
    nav = read_nav([d / "base.nav"])
    truth = geodetic_to_ecef(np.radians(35.13469901), np.radians(136.97757549), 104.8626)
    return obs, nav, truth


def _rms(e: np.ndarray) -> tuple[float, float]:
    return float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))), float(
        np.sqrt(np.mean(e[:, 2] ** 2))
    )


@pytest.mark.shared
@pytest.mark.parametrize(
    ("systems", "h_max", "v_max"),
    [
        # RTKLIB 2.4.3 with the same models and mask: 3.22/2.60 (G), 2.72/1.64 (GE),
        # 2.51/0.70 (GECJ); the bar for G+E+C+J: 2.5 and 0.7
        (("G",), 3.30, 2.65),
        (("G", "E"), 2.72, 1.64),
        (("G", "E", "C", "J"), 2.50, 0.70),
        # GLONASS added (inter-frequency biases not modelled): still sub-RTKLIB-GPS level
        (("G", "E", "C", "J", "R"), 2.60, 1.10),
    ],
)
def test_matrtklib_real_receiver(matrtklib, systems, h_max, v_max) -> None:
    obs, nav, truth = matrtklib
    opt = ObservableOptions(systems=systems)
    gobs = build_observables(obs, nav, opt)
    res = solve_spp(gobs, nav, SppOptions(observables=opt), obs.header.approx_position_m)
    assert res.valid.all() and res.status.size == 301
    h, v = _rms(enu_errors(res.r_ea_e, truth))
    vel = np.sqrt(np.mean(res.v_ea_e**2, axis=0))
    print(
        f"\n[figure] matrtklib {''.join(systems)}: hRMS {h:.3f} m, vRMS {v:.3f} m, "
        f"velocity RMS {np.round(vel, 4)} m/s"
    )
    assert h <= h_max
    assert v <= v_max
    assert np.all(vel <= 0.05)  # static receiver: truth is zero


@pytest.mark.shared
def test_real_receiver_clock_drift_below_the_default_psd(matrtklib) -> None:
    """The SPP clock drift of the Septentrio receiver changes over 60 s by a variance per
    second (an upper bound of its frequency random-walk PSD: SPP noise included) well below
    the filter's default ``clock_freq_psd_m2ps3`` (0.04 m²/s³)."""
    from tightnav.options import FilterOptions

    obs, nav, _ = matrtklib
    opt = ObservableOptions(systems=("G", "E", "C", "J"))
    res = solve_spp(build_observables(obs, nav, opt), nav, SppOptions(observables=opt))
    ok = res.valid & np.isfinite(res.clock_drift_mps)
    drift = res.clock_drift_mps[ok]
    q = {tau: float(np.var(np.diff(drift[::tau])) / tau) for tau in (1, 10, 60)}
    print(f"\n[figure] Septentrio clock drift change variance per s (m²/s³) by lag: {q}")
    assert q[60] < 5e-4 < 0.1 * FilterOptions().clock_freq_psd_m2ps3


@pytest.mark.shared
@pytest.mark.parametrize(
    ("systems", "h_max", "v_max"),
    [
        # RTKLIB 2.4.3 rnx2rtkp, single, l1+l2, ionoopt=dual-freq, saas, 10°: G 1.12/0.89 m,
        # G+E+C+J 0.61/2.71 m (measured 2026-12-14); Klobuchar single frequency: 3.24/2.51,
        # 2.35/0.48 (test above)
        (("G",), 1.35, 1.00),
        (("G", "E"), 1.00, 0.75),
        (("G", "E", "C", "J"), 0.45, 1.10),
    ],
)
def test_matrtklib_iono_free(matrtklib, systems, h_max, v_max) -> None:
    """Dual-frequency ionosphere-free SPP on the Septentrio data (L1/L2, E1/E5a, B1I/B2I,
    L1/L2 QZSS): the combination row by row, and the position against the known point."""
    obs, nav, truth = matrtklib
    opt = ObservableOptions(systems=systems, iono="iono-free")
    gobs = build_observables(obs, nav, opt)
    assert gobs.code2 is not None and gobs.code2.shape == gobs.sat.shape
    # the combination of the first GPS row by hand: (f1² P1 − f2² P2)/(f1² − f2²)
    i = int(np.flatnonzero(gobs.system == "G")[0])
    k = int(
        np.searchsorted(
            obs.t_gps_s, gobs.t_rx_gps_s[np.searchsorted(gobs.epoch_start, i, "right") - 1]
        )
    )
    j = obs.sats["G"].index(str(gobs.sat[i]))
    p1 = obs.get("G", str(gobs.code[i]))[k, j]
    p2 = obs.get("G", str(gobs.code2[i]))[k, j]
    f1, f2 = 1575.42e6, 1227.60e6 if gobs.code2[i][1] == "2" else 1176.45e6
    assert gobs.pseudorange_raw_m[i] == pytest.approx((f1**2 * p1 - f2**2 * p2) / (f1**2 - f2**2))
    res = solve_spp(gobs, nav, SppOptions(observables=opt), obs.header.approx_position_m)
    assert res.valid.all()
    h, v = _rms(enu_errors(res.r_ea_e, truth))
    print(f"\n[figure] matrtklib iono-free {''.join(systems)}: hRMS {h:.3f} m, vRMS {v:.3f} m")
    assert h <= h_max and v <= v_max


@pytest.mark.shared
@pytest.mark.parametrize("station", ["0759", "3040"])
def test_rinex2_geonet(shared_data: Path, station: str) -> None:
    """RINEX 2.10 GEONET files: SPP mean within 5 m of the header position (no Doppler in the
    files, so no velocity)."""
    d = shared_data / "rtklib-rinex2"
    run = run_spp_files(
        d / f"{station}0920.05o",
        [d / f"{station}0920.05n"],
        SppOptions(observables=ObservableOptions(systems=("G",))),
    )
    res = run.result
    obs = read_obs(d / f"{station}0920.05o")
    assert res.valid.mean() > 0.95
    mean = np.nanmean(res.r_ea_e[res.valid], axis=0)
    off = np.linalg.norm(mean - obs.header.approx_position_m)
    print(f"\n[figure] RINEX 2 {station}: mean {off:.2f} m from header position")
    assert off < 5.0
    assert np.isnan(res.v_ea_e).all()


def test_fde_keeps_a_degree_of_freedom(rose) -> None:
    """An epoch left with as many satellites as unknowns cannot be checked: status
    ``unchecked`` (a position, still valid). With five satellites and a 60 m fault, excluding
    one would leave no redundancy: the epoch stays flagged ``chi2`` instead of passing an
    empty test as ``fde``; with six, the fault is excluded and one degree of freedom is left."""
    obs, nav, _ = rose
    opt = ObservableOptions(systems=("G",), iono="off", tropo="off")
    gobs = build_observables(obs, nav, opt)
    clean = solve_spp(gobs, nav, SppOptions(observables=opt))
    k4, k5, k6 = 10, 20, 30
    first = {}
    for k, n in ((k4, 4), (k5, 5), (k6, 6)):
        # keep the n highest satellites (well above the elevation mask), drop the others
        sl = gobs.rows(k)
        r = clean.r_ea_e[k]
        u = gobs.r_ej_e[sl] - r
        L, lam, _ = ecef_to_geodetic(r)
        up = ecef_to_enu(u / np.linalg.norm(u, axis=1)[:, None], L, lam)[:, 2]
        order = np.argsort(-up)
        assert order.size > n and np.arcsin(up[order[n - 1]]) > np.radians(15.0)
        gobs.pseudorange_raw_m[sl.start + order[n:]] = np.nan
        first[k] = sl.start + order[0]
    for k in (k5, k6):
        gobs.pseudorange_raw_m[first[k]] += 60.0
    res = solve_spp(gobs, nav, SppOptions(observables=opt))
    assert res.status[k4] == "unchecked" and res.valid[k4] and res.num_sats[k4] == 4
    assert np.abs(res.r_ea_e[k4] - clean.r_ea_e[k4]).max() < 0.05
    assert res.status[k5] == "chi2" and not res.valid[k5] and res.excluded[k5] == []
    assert res.status[k6] == "fde" and res.valid[k6] and res.num_sats[k6] == 5
    assert res.excluded[k6] == [str(gobs.sat[first[k6]])]
    assert res.status[k4 + 1] == "ok"


@pytest.mark.shared
def test_rinex2_declared_glo_time_is_not_accepted_silently(shared_data: Path, tmp_path) -> None:
    """GEONET 0759 (GPS-only) with its TIME OF FIRST OBS saying GLO: the tags are read as UTC
    as declared (13 s off) and the reader says so; FDE may no longer exclude down to four
    satellites (no redundancy), so the km-off epochs are flagged chi2 instead of passing as
    fde (100 of 120 did before)."""
    d = shared_data / "rtklib-rinex2"
    text = (d / "07590920.05o").read_text()
    first = "  2005     4     2     0     0    0.0000000     GPS         TIME OF FIRST OBS"
    assert first in text
    glo = tmp_path / "0759_glo.05o"
    glo.write_text(text.replace(first, first.replace("GPS ", "GLO ")))
    opt = SppOptions(observables=ObservableOptions(systems=("G",)))
    run = run_spp_files(glo, [d / "07590920.05n"], opt)
    res = run.result
    assert (
        "TIME OF FIRST OBS declares GLO (UTC) time tags in a GPS-only file: read as UTC (13 s "
        "added for GPS time)" in run.summary()
    )
    st, n = np.unique(res.status, return_counts=True)
    assert dict(zip(st.tolist(), n.tolist(), strict=True)) == {"chi2": 118, "diverged": 1, "fde": 1}
    assert res.num_sats[res.status == "fde"].min() >= 5  # one degree of freedom left at least
    ref = run_spp_files(d / "07590920.05o", [d / "07590920.05n"], opt).result
    assert np.all(ref.status == "ok")


def test_fde_wtest_pick_matches_one_trial_per_satellite(monkeypatch) -> None:
    """FDE picks each epoch's exclusion by the w-test on the full solution's residuals and
    re-solves once; on a drive with 20 % outlier pseudoranges (several exclusions per epoch)
    that gives the same statuses, exclusions and positions, bit for bit, as one re-solve per
    candidate satellite (the w-test disabled, so every epoch takes the trial path)."""
    from tightnav.gnss import spp
    from tightnav.sim.scenario import DRIVE_BLOCK, mems_drive

    sc = mems_drive(DRIVE_BLOCK, modelled_errors_only=True).with_gnss(outlier_fraction=0.2)
    fast = solve_spp(sc.gobs, sc.nav, sc.spp_options)
    monkeypatch.setattr(
        spp, "_wtest_candidate", lambda sol, epochs, sys_idx: np.full(epochs.size, -1)
    )
    slow = solve_spp(sc.gobs, sc.nav, sc.spp_options)
    n_ex = sum(len(e) for e in fast.excluded)
    assert n_ex > 300 and max(len(e) for e in fast.excluded) == 3
    np.testing.assert_array_equal(fast.status, slow.status)
    assert fast.excluded == slow.excluded
    np.testing.assert_array_equal(fast.r_ea_e, slow.r_ea_e)
    np.testing.assert_array_equal(fast.chi2, slow.chi2)


@pytest.mark.shared
def test_spp_of_a_file_read_in_chunks_is_that_of_the_whole_file(
    shared_data: Path, tmp_path: Path, monkeypatch
) -> None:
    """run_spp_files on a file read in chunks (a small chunk size forced; the epochs solved
    in the same groups of 120 from the first one) gives the solutions, the skipped counts,
    the summary and the observables of the file read whole (the MatRTKLIB rover followed by
    a copy 6 h later, whose epochs have no valid ephemeris)."""
    from dataclasses import fields

    from tightnav.gnss.rinex import obs as obs_mod

    d = shared_data / "matrtklib-static"
    text = (d / "rover.obs").read_text()
    eoh = text.index("\n", text.index("END OF HEADER")) + 1
    later = "".join(
        ln[:13] + f"{int(ln[13:15]) + 6:2d}" + ln[15:] if ln.startswith(">") else ln
        for ln in text[eoh:].splitlines(keepends=True)
    )
    path = tmp_path / "rover_twice.obs"
    path.write_text(text + later)
    opt = SppOptions()
    whole = run_spp_files(path, [d / "base.nav"], opt)
    with monkeypatch.context() as m:
        m.setattr(obs_mod, "STREAM_CHUNK_BYTES", 100_000)
        part = run_spp_files(path, [d / "base.nav"], opt)
        lean = run_spp_files(path, [d / "base.nav"], opt, keep_observables=False)
    assert whole.result.valid.sum() > 250 and whole.result.skipped
    assert part.summary() == whole.summary() == lean.summary()
    assert lean.observables is None
    for f in fields(whole.result):
        a, b = getattr(part.result, f.name), getattr(whole.result, f.name)
        if isinstance(b, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
            np.testing.assert_array_equal(getattr(lean.result, f.name), b, err_msg=f.name)
        elif f.name == "isb_m":
            assert a.keys() == b.keys()
            for k in a:
                np.testing.assert_array_equal(a[k], b[k])
        else:
            assert a == b, f.name
    for f in fields(whole.observables):
        a, b = getattr(part.observables, f.name), getattr(whole.observables, f.name)
        if isinstance(b, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            assert a == b, f.name
