"""Tests of broadcast-ephemeris selection and satellite states (tightnav.gnss.ephemeris)."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from tightnav.constants import (
    C_MPS,
    F_B1I_HZ,
    F_G1_BASE_HZ,
    F_G1_STEP_HZ,
    GLO_A_M,
    GLO_J2,
    GM_GLO_M3PS2,
    OMEGA_E_GLO_RADPS,
)
from tightnav.frames import elevation_azimuth, geodetic_to_ecef
from tightnav.gnss.corrections import (
    iono_frequency_scale,
    klobuchar_gps,
    range_sagnac,
    saastamoinen,
    sagnac_rotation,
)
from tightnav.gnss.ephemeris import (
    MAX_DTOE_S,
    glonass_orbit,
    is_bds_geo,
    kepler_clock,
    kepler_orbit,
    satellite_states,
    satellite_states_from_pseudorange,
    select_ephemeris,
    transmit_time,
)
from tightnav.gnss.rinex.nav import KeplerEphemeris, NavData, read_nav
from tightnav.time import calendar_to_gps_seconds

SPIRENT_RX_E = np.array([-481819.31349724, 5507219.95375401, 3170373.73538364])


# --------------------------------------------------------------------------------------------
# Spirent truth (sat_data_V1A1.csv)
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def spirent(shared_data: Path, spirent_sat_data) -> tuple[NavData, dict[str, np.ndarray]]:
    folder = shared_data / "spirent-static-4h"
    nav = read_nav(sorted(folder.glob("Spirent_RINEX_*")))
    return nav, spirent_sat_data("Iono-none_tropo-none")


def _light_time_states(nav: NavData, sats: np.ndarray, t_rx: np.ndarray, r_rx: np.ndarray):
    """States at the transmit time found by iterating the light time from the true receiver
    position (independent of the file's Range column)."""
    tau = np.full(len(sats), 0.075)
    for _ in range(4):
        st = satellite_states(nav, sats, t_rx - tau)
        rng, _ = range_sagnac(st.r_ej_e, r_rx, tau)
        tau = rng / C_MPS
    return st, tau, rng


def _select(truth: dict, system: str, drop_geo: bool = True) -> np.ndarray:
    k = truth["sat"].astype("<U1") == system
    if system == "C" and drop_geo:
        k &= ~np.asarray(is_bds_geo(truth["sat"]))
    return np.flatnonzero(k)


@pytest.mark.shared
@pytest.mark.parametrize(
    ("system", "tol_pos_m"),
    [("G", 1e-3), ("E", 1e-3), ("J", 1e-3), ("C", 1e-3)],
)
def test_spirent_kepler_positions(spirent, system: str, tol_pos_m: float) -> None:
    """Sat_Pos is the satellite at the transmit time, resolved in the ECEF frame of the
    reception time (Sagnac-rotated): matched to < 0.5 mm for GPS/Galileo/QZSS/BeiDou MEO+IGSO.
    (BeiDou GEO C01–C05 do not follow the ICD GEO model in this simulation: see test below.)"""
    nav, truth = spirent
    k = _select(truth, system)
    st, tau, rng = _light_time_states(nav, truth["sat"][k], truth["t_rx_gps_s"][k], SPIRENT_RX_E)
    assert st.valid.all()
    r_rx_frame = sagnac_rotation(st.r_ej_e, tau)
    err = np.linalg.norm(r_rx_frame - truth["pos"][k], axis=1)
    dv = np.linalg.norm(sagnac_rotation(st.v_ej_e, tau) - truth["vel"][k], axis=1)
    print(
        f"\n[figure] {system} sat position max {err.max() * 1e3:.3f} mm, velocity max "
        f"{dv.max() * 1e3:.3f} mm/s over {k.size} samples"
    )
    assert err.max() < tol_pos_m, f"{system}: max {err.max():.2e} m"
    # the geometric range the simulator reports agrees with ours to the same level
    assert np.abs(rng - truth["range"][k]).max() < tol_pos_m
    # velocity: ECEF velocity at transmit time rotated the same way (file has 1 mm/s digits)
    v = sagnac_rotation(st.v_ej_e, tau)
    assert np.linalg.norm(v - truth["vel"][k], axis=1).max() < 1.5e-3


@pytest.mark.shared
@pytest.mark.parametrize("system", ["G", "E", "J", "C"])
def test_spirent_elevation_azimuth(spirent, system: str) -> None:
    """El/az from the true receiver position within 0.003° (the file rounds to 1e-4 rad =
    0.0029°)."""
    nav, truth = spirent
    k = _select(truth, system)
    st, tau, _ = _light_time_states(nav, truth["sat"][k], truth["t_rx_gps_s"][k], SPIRENT_RX_E)
    el, az = elevation_azimuth(SPIRENT_RX_E, sagnac_rotation(st.r_ej_e, tau))
    d_el = np.degrees(np.abs(el - truth["el"][k]))
    d_az = np.degrees(np.abs(np.angle(np.exp(1j * (az - truth["az"][k])))))
    print(
        f"\n[figure] {system} elevation max {d_el.max():.5f} deg, azimuth max {d_az.max():.5f} deg"
    )
    assert d_el.max() < 0.003
    assert d_az.max() < 0.003


@pytest.mark.shared
@pytest.mark.parametrize("system", ["G", "E", "J", "C"])
def test_spirent_clock_with_group_delay(spirent, system: str) -> None:
    """In the iono/tropo-free scenario P-Range(L1/E1/B1I) − Range = −c·(dt_sv − tgd): checks the
    clock polynomial, the relativistic term and the group delay choice (Galileo: the records'
    data source says F/NAV clock → BGD E5a/E1). GPS/QZSS/BeiDou (GEO included, the clock needs
    no GEO rotation) agree to 0.1 mm; Galileo to 3 cm (the simulator's Galileo clocks do not
    follow each 10-min af polynomial exactly, e.g. E11 with its large af1)."""
    nav, truth = spirent
    k = np.flatnonzero(truth["sat"].astype("<U1") == system)
    tau = truth["range"][k] / C_MPS
    st = satellite_states(nav, truth["sat"][k], truth["t_rx_gps_s"][k] - tau)
    resid = truth["pr_a"][k] - truth["range"][k] + C_MPS * (st.dt_sv_s - st.tgd_s)
    tol = 0.03 if system == "E" else 2e-4
    print(
        f"\n[figure] {system} clock: max |P - range + c(dt_sv - tgd)| {np.abs(resid).max():.2e} m"
    )
    assert np.abs(resid).max() < tol
    if system == "E":
        # the other BGD would be off by up to 0.5 m
        e = nav.kepler["E"]
        wrong = resid - C_MPS * (st.tgd_s - e.tgd2_s[st.eph_index])
        assert np.abs(wrong).max() > 0.3


@pytest.mark.shared
def test_spirent_bds_geo_is_not_icd_consistent(spirent) -> None:
    """Documented limitation of the data, not of the code: the simulator's GEO truth (C01–C05)
    is hundreds of km to thousands of km away from the ICD GEO model evaluated on its own
    broadcast records, while the MEO/IGSO satellites match to 0.5 mm (same ephemeris file, same
    code). INSTINCT's test suite has the same Spirent GEO case disabled ("not working"). The GEO
    model itself is checked against real data in ``test_real_pseudorange_residuals``."""
    nav, truth = spirent
    k = np.flatnonzero(np.asarray(is_bds_geo(truth["sat"])))
    st, tau, _ = _light_time_states(nav, truth["sat"][k], truth["t_rx_gps_s"][k], SPIRENT_RX_E)
    err = np.linalg.norm(sagnac_rotation(st.r_ej_e, tau) - truth["pos"][k], axis=1)
    print(
        f"\n[figure] C GEO vs Spirent: median {np.median(err) / 1e3:.0f} km, max "
        f"{err.max() / 1e3:.0f} km"
    )
    assert np.median(err) > 1e5


@pytest.mark.shared
def test_spirent_glonass(spirent) -> None:
    """GLONASS: at the first epoch (broadcast t_b 15 min earlier) positions agree within 1 m;
    afterwards the simulator's own successive GLONASS records disagree with each other by
    35–140 m at their mid-points (real receiver data: < 2 m, see
    ``test_glonass_consecutive_records_real_data``), and the truth drifts km away from them,
    so only the first epoch is asserted. Unhealthy R25/R26 (health 1) are not selected."""
    nav, truth = spirent
    k = _select(truth, "R")
    first = k[truth["t_rx_gps_s"][k] == truth["t_rx_gps_s"][k].min()]
    st, tau, _ = _light_time_states(
        nav, truth["sat"][first], truth["t_rx_gps_s"][first], SPIRENT_RX_E
    )
    ok = st.valid
    assert set(truth["sat"][first][~ok]) <= {"R25", "R26"}
    err = np.linalg.norm(sagnac_rotation(st.r_ej_e[ok], tau[ok]) - truth["pos"][first][ok], axis=1)
    st_all, tau_all, _ = _light_time_states(
        nav, truth["sat"][k], truth["t_rx_gps_s"][k], SPIRENT_RX_E
    )
    e_all = np.linalg.norm(sagnac_rotation(st_all.r_ej_e, tau_all) - truth["pos"][k], axis=1)
    print(
        f"\n[figure] R first epoch max {err.max():.3f} m; whole 4 h: median "
        f"{np.nanmedian(e_all):.0f} m, max {np.nanmax(e_all):.0f} m"
    )
    assert err.max() < 1.0


# --------------------------------------------------------------------------------------------
# real receiver data: pseudorange residuals validate orbits (incl. BeiDou GEO) and clocks
# --------------------------------------------------------------------------------------------


def _first_epoch(obs: Path) -> tuple[float, list[str], np.ndarray]:
    """Satellites and second-column code pseudoranges (C1C / C2I) of the first epoch of the
    MatRTKLIB rover file (every system lists X1 first and the L1/B1I code second)."""
    lines = obs.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(">"))
    y, mo, d, h, mi = (int(x) for x in lines[i][2:].split()[:5])
    s = float(lines[i][2:].split()[5])
    n = int(lines[i][32:35])
    sats, pr = [], []
    for ln in lines[i + 1 : i + 1 + n]:
        txt = ln[19:33].strip()
        if txt:
            sats.append(ln[:3])
            pr.append(float(txt))
    return float(calendar_to_gps_seconds(y, mo, d, h, mi, s)), sats, np.array(pr)


@pytest.mark.shared
def test_real_pseudorange_residuals(shared_data: Path) -> None:
    """Septentrio mosaic-X5 (Nagoya), first epoch: after broadcast clock, group delay,
    Klobuchar and Saastamoinen, every satellite above 10° has |residual − system median| < 8 m,
    BeiDou GEO included (with the MEO formula the GEOs would be 90–340 km off)."""
    folder = shared_data / "matrtklib-static"
    nav = read_nav(folder / "base.nav")
    t_rx, sats, pr = _first_epoch(folder / "rover.obs")
    L, lam, h = np.radians(35.13469901), np.radians(136.97757549), 104.8626
    r_rx = geodetic_to_ecef(L, lam, h)
    st, t_tx = satellite_states_from_pseudorange(nav, sats, t_rx, pr)
    tau = t_rx - t_tx
    rng, _ = range_sagnac(st.r_ej_e, r_rx, tau)
    el, az = elevation_azimuth(r_rx, sagnac_rotation(st.r_ej_e, tau))
    iono = klobuchar_gps(nav.iono["GPSA"], nav.iono["GPSB"], L, lam, el, az, t_rx)
    sysl = np.array([s[0] for s in sats])
    iono = np.where(sysl == "C", iono * iono_frequency_scale(F_B1I_HZ), iono)
    glo = sysl == "R"
    k = nav.glonass.freq_num[st.eph_index[glo]]
    iono[glo] *= iono_frequency_scale(F_G1_BASE_HZ + k * F_G1_STEP_HZ)
    resid = pr - rng + C_MPS * (st.dt_sv_s - st.tgd_s) - iono - saastamoinen(L, h, el)
    use = st.valid & (el > np.radians(10.0))
    geo = np.asarray(is_bds_geo(sats))
    assert geo[use].sum() >= 5  # C01–C04, C59, C60 are above 10°
    for s in "GECJR":
        m = use & (sysl == s)
        assert m.sum() >= 2
        ref = np.median(resid[m & ~geo])
        print(
            f"\n[figure] real data {s}: max |residual - median| "
            f"{np.abs(resid[m] - ref).max():.2f} m"
            + (f" (GEO {np.abs(resid[m & geo] - ref).max():.2f} m)" if s == "C" else "")
        )
        assert np.abs(resid[m] - ref).max() < 8.0, s


@pytest.mark.shared
def test_glonass_consecutive_records_real_data(shared_data: Path) -> None:
    """Two successive GLONASS records of a real receiver, each integrated 15 min to the midpoint,
    agree within 2 m (checks the equations of motion, the time scale and the units)."""
    nav = read_nav(shared_data / "matrtklib-static" / "base.nav")
    g = nav.glonass
    n = 0
    for s in sorted(set(g.sat.tolist())):
        ii = g.indices_of(s)
        for a, b in zip(ii[:-1], ii[1:], strict=True):
            tm = np.array([0.5 * (g.toc_gps_s[a] + g.toc_gps_s[b])])
            ra, _ = glonass_orbit(g, np.array([a]), tm)
            rb, _ = glonass_orbit(g, np.array([b]), tm)
            assert np.linalg.norm(ra - rb) < 2.0
            n += 1
    assert n >= 8


# --------------------------------------------------------------------------------------------
# internal consistency
# --------------------------------------------------------------------------------------------


def test_velocity_analytic_equals_central_difference(fixtures: Path) -> None:
    nav = read_nav(fixtures / "nav" / "mixed_304_trim.nav")
    for system, k in nav.kepler.items():
        idx = np.arange(len(k))
        t = k.toe_gps_s + 1234.5
        sats = k.sat.tolist()
        a = satellite_states(nav, sats, t, eph_index=idx)
        d = satellite_states(nav, sats, t, eph_index=idx, velocity="difference")
        assert np.abs(a.v_ej_e - d.v_ej_e).max() < 1e-4, system
        np.testing.assert_array_equal(a.r_ej_e, d.r_ej_e)
    # GEO included: C01 is in the fixture
    assert "C01" in nav.kepler["C"].sat.tolist()


def test_clock_drift_and_relativistic_term(fixtures: Path) -> None:
    """ddt_sv_sps is the time derivative of dt_sv_s, and the relativistic part of dt_sv_s equals
    −2 r·v/c² within 2e-10 s (equal for the unperturbed orbit; the harmonic corrections make up
    the difference)."""
    nav = read_nav(fixtures / "nav" / "mixed_304_trim.nav")
    for system, k in nav.kepler.items():
        idx = np.arange(len(k))
        t = k.toe_gps_s + 1000.0
        r, v, E, Ed = kepler_orbit(k, idx, t, system)
        dt, ddt = kepler_clock(k, idx, t, system, E, Ed)
        tk = t - k.toc_gps_s
        poly = k.af0 + k.af1 * tk + k.af2 * tk**2
        rel = dt - poly
        np.testing.assert_allclose(rel, -2.0 * np.sum(r * v, axis=1) / C_MPS**2, rtol=0, atol=2e-10)
        rp, vp, Ep, Edp = kepler_orbit(k, idx, t + 0.5, system)
        rm, vm, Em, Edm = kepler_orbit(k, idx, t - 0.5, system)
        dp, _ = kepler_clock(k, idx, t + 0.5, system, Ep, Edp)
        dm, _ = kepler_clock(k, idx, t - 0.5, system, Em, Edm)
        np.testing.assert_allclose(ddt, dp - dm, rtol=0, atol=1e-18)


def test_glonass_rk4_against_dop853(fixtures: Path) -> None:
    """RK4 with ≤ 60 s steps vs an independent high-order integration of the ICD equations."""
    from scipy.integrate import solve_ivp

    nav = read_nav(fixtures / "nav" / "mixed_304_trim.nav")
    g = nav.glonass
    mu, a_e, we = GM_GLO_M3PS2, GLO_A_M, OMEGA_E_GLO_RADPS

    def rhs(_t: float, x: np.ndarray, acc: np.ndarray) -> np.ndarray:
        r, v = x[:3], x[3:]
        rn = np.linalg.norm(r)
        z2 = (r[2] / rn) ** 2
        k = -1.5 * GLO_J2 * mu * a_e**2 / rn**5
        ax = -mu / rn**3 * r[0] + k * r[0] * (1 - 5 * z2) + we**2 * r[0] + 2 * we * v[1]
        ay = -mu / rn**3 * r[1] + k * r[1] * (1 - 5 * z2) + we**2 * r[1] - 2 * we * v[0]
        az = -mu / rn**3 * r[2] + k * r[2] * (3 - 5 * z2)
        return np.r_[v, np.array([ax, ay, az]) + acc]

    for i in range(len(g)):
        for dt in (-900.0, 900.0, 1800.0):
            sol = solve_ivp(
                rhs,
                (0.0, dt),
                np.r_[g.pos_m[i], g.vel_mps[i]],
                args=(g.acc_mps2[i],),
                method="DOP853",
                rtol=1e-12,
                atol=1e-6,
            )
            r, v = glonass_orbit(g, np.array([i]), np.array([g.toc_gps_s[i] + dt]))
            assert np.linalg.norm(r[0] - sol.y[:3, -1]) < 2e-3
            assert np.linalg.norm(v[0] - sol.y[3:, -1]) < 1e-6


def test_glonass_clock(fixtures: Path) -> None:
    nav = read_nav(fixtures / "nav" / "mixed_304_trim.nav")
    g = nav.glonass
    i = int(g.indices_of("R01")[0])
    t = g.toc_gps_s[i] + 600.0
    st = satellite_states(nav, ["R01"], t, eph_index=np.array([i]))
    # RINEX: -TauN = 8.934084326029E-05, GammaN = 9.094947017729E-13
    assert st.dt_sv_s[0] == pytest.approx(
        8.934084326029e-05 + 9.094947017729e-13 * 600.0, abs=1e-18
    )
    assert st.ddt_sv_sps[0] == 9.094947017729e-13
    assert st.tgd_s[0] == 0.0


def test_transmit_time_and_sagnac_consistency(fixtures: Path) -> None:
    assert transmit_time(1000.0, C_MPS * 0.07, 1e-4) == pytest.approx(
        1000.0 - 0.07 - 1e-4, abs=1e-12
    )
    nav = read_nav(fixtures / "nav" / "mixed_304_trim.nav")
    r_rx = geodetic_to_ecef(np.radians(35.13), np.radians(136.98), 100.0)
    t_rx = nav.kepler["G"].toe_gps_s[0] + 300.0
    sats = ["G05", "G07"]
    # simulate exact pseudoranges (receiver clock 0): P = rho + c·(−dt_sv)
    st0, tau0, rng0 = _light_time_states(nav, np.array(sats), np.full(2, t_rx), r_rx)
    pr = rng0 - C_MPS * st0.dt_sv_s
    st, t_tx = satellite_states_from_pseudorange(nav, sats, t_rx, pr)
    # one clock iteration reproduces the true transmit time to the nanosecond
    np.testing.assert_allclose(t_tx, t_rx - tau0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(st.r_ej_e, st0.r_ej_e, rtol=0, atol=1e-5)


# --------------------------------------------------------------------------------------------
# selection
# --------------------------------------------------------------------------------------------


def _synthetic(system: str, sats: list[str], toe: list[float], **cols: list) -> NavData:
    n = len(sats)
    base = {f.name: [0.0] * n for f in fields(KeplerEphemeris)}
    base.update(
        sat=sats,
        toe_gps_s=toe,
        toc_gps_s=toe,
        ttm_gps_s=[t - 60.0 for t in toe],
        sqrt_a=[5153.6] * n,
        week=[2320] * n,
        iode=list(range(n)),
        health=[0] * n,
        iodc=[0] * n,
        data_source=[0] * n,
        toe_sow=toe,
    )
    base.update(cols)
    return NavData(kepler={system: KeplerEphemeris.from_columns(base)})


def test_select_closest_tie_latest_and_validity() -> None:
    nav = _synthetic("G", ["G01", "G01", "G01", "G02"], [0.0, 7200.0, 14400.0, 0.0])
    assert select_ephemeris(nav, ["G01"], 1000.0).tolist() == [0]
    assert select_ephemeris(nav, ["G01"], 3600.0).tolist() == [1]  # tie 0 / 7200 -> later
    assert select_ephemeris(nav, ["G01"], 11000.0).tolist() == [2]
    assert select_ephemeris(nav, ["G02"], 7201.0).tolist() == [3]  # MAXDTOE + 1 s margin
    assert select_ephemeris(nav, ["G02"], 7202.0).tolist() == [-1]
    assert select_ephemeris(nav, ["G09", "R01", "X01"], 0.0).tolist() == [-1, -1, -1]
    # per-satellite times and the iode constraint
    idx = select_ephemeris(nav, ["G01", "G01"], np.array([100.0, 100.0]), iode={"G01": 1})
    assert idx.tolist() == [1, 1]
    assert MAX_DTOE_S == {"G": 7200.0, "J": 7200.0, "E": 14400.0, "C": 21600.0, "R": 1800.0}


def test_select_skips_unhealthy() -> None:
    nav = _synthetic("G", ["G01", "G01"], [0.0, 7200.0], health=[0, 1])
    assert select_ephemeris(nav, ["G01"], 7000.0).tolist() == [0]
    qzs = _synthetic("J", ["J02", "J02"], [0.0, 7200.0], health=[1, 2])
    # QZSS health bit 0 (L1C/B) is ignored, as in RTKLIB; bit 1 is not
    assert select_ephemeris(qzs, ["J02"], 7000.0).tolist() == [0]


def test_select_galileo_preference_and_health_bits() -> None:
    nav = _synthetic("E", ["E01", "E01"], [0.0, 600.0], data_source=[517, 258])
    assert select_ephemeris(nav, ["E01"], 600.0).tolist() == [0]  # I/NAV preferred for E1
    assert select_ephemeris(nav, ["E01"], 600.0, galileo_nav="fnav").tolist() == [1]
    assert select_ephemeris(nav, ["E01"], 600.0, galileo_nav="any").tolist() == [1]
    # I/NAV E1-B signal health bits set -> falls back to the F/NAV record
    sick = _synthetic("E", ["E01", "E01"], [0.0, 600.0], data_source=[517, 258], health=[2, 0])
    assert select_ephemeris(sick, ["E01"], 0.0).tolist() == [1]
    # an E5a health flag on the F/NAV record does not affect the I/NAV one
    e5a = _synthetic("E", ["E01", "E01"], [0.0, 600.0], data_source=[517, 258], health=[0x30, 0x30])
    assert select_ephemeris(e5a, ["E01"], 600.0, galileo_nav="fnav").tolist() == [0]
    with pytest.raises(ValueError):
        select_ephemeris(nav, ["E01"], 0.0, galileo_nav="e1")


def test_galileo_group_delay_follows_clock_source(fixtures: Path) -> None:
    nav = read_nav(fixtures / "nav" / "mixed_304_trim.nav")
    e = nav.kepler["E"]
    inav = int(np.flatnonzero(e.data_source == 517)[0])
    fnav = int(np.flatnonzero(e.data_source == 258)[0])
    t = e.toe_gps_s[inav] + 60.0
    st = satellite_states(nav, ["E12", "E12"], t, eph_index=np.array([inav, fnav]))
    assert st.tgd_s.tolist() == [e.tgd2_s[inav], e.tgd_s[fnav]]  # BGD E5b/E1, BGD E5a/E1


def test_is_bds_geo() -> None:
    assert is_bds_geo("C01") and is_bds_geo("C05") and is_bds_geo("C59") and is_bds_geo("C63")
    assert not is_bds_geo("C06") and not is_bds_geo("C58") and not is_bds_geo("G01")
    assert is_bds_geo(["C02", "C30", "E01"]).tolist() == [True, False, False]


def test_invalid_rows_are_nan(fixtures: Path) -> None:
    nav = read_nav(fixtures / "nav" / "mixed_304_trim.nav")
    t = nav.kepler["G"].toe_gps_s[0]
    st = satellite_states(nav, ["G05", "G31", "R02"], t)
    assert st.valid.tolist() == [True, False, False]  # G31 absent; no R02 record within 30 min
    assert np.isnan(st.r_ej_e[1:]).all() and np.isnan(st.dt_sv_s[1:]).all()
    assert st.eph_index.tolist()[1:] == [-1, -1]


def test_bad_eph_index_is_rejected(fixtures: Path) -> None:
    nav = read_nav(fixtures / "nav" / "mixed_304_trim.nav")
    with pytest.raises(ValueError, match="out of range"):
        satellite_states(nav, ["G05"], 0.0, eph_index=np.array([99]))
    with pytest.raises(ValueError, match="shape"):
        satellite_states(nav, ["G05", "G07"], 0.0, eph_index=np.array([0]))
