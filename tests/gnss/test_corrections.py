"""Tests of the ionosphere, troposphere and Sagnac corrections (tightnav.gnss.corrections)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tightnav.constants import (
    C_MPS,
    F_B1I_HZ,
    F_G1_BASE_HZ,
    F_G1_STEP_HZ,
    F_L1_HZ,
    F_L2_HZ,
    OMEGA_IE_RADPS,
)
from tightnav.frames import ecef_to_geodetic
from tightnav.gnss.corrections import (
    BDS_IONO_H_M,
    BDS_IONO_R_M,
    iono_frequency_scale,
    klobuchar_bds,
    klobuchar_gps,
    niell_mapping,
    range_rate_sagnac,
    range_sagnac,
    saastamoinen,
    saastamoinen_zenith,
    sagnac_rotation,
)
from tightnav.gnss.ephemeris import is_bds_geo, satellite_states
from tightnav.gnss.rinex.nav import read_nav

SPIRENT_RX_E = np.array([-481819.31349724, 5507219.95375401, 3170373.73538364])


@pytest.fixture(scope="module")
def klob(shared_data: Path, spirent_sat_data):
    folder = shared_data / "spirent-static-4h"
    nav = read_nav(sorted(folder.glob("Spirent_RINEX_*")))
    truth = spirent_sat_data("Iono-Klob_tropo-Saast")
    L, lam, h = ecef_to_geodetic(SPIRENT_RX_E)
    return nav, truth, (L, lam, h)


# --------------------------------------------------------------------------------------------
# ionosphere
# --------------------------------------------------------------------------------------------


@pytest.mark.shared
@pytest.mark.parametrize("system", ["G", "J", "R", "C"])
def test_klobuchar_against_spirent(klob, system: str) -> None:
    """Iono_delay Group A of the Klobuchar scenario, with the file's own el/az and time:
    GPS and QZSS (the simulator uses the GPS coefficients for QZSS) within 2 mm; GLONASS the same
    model scaled by (f_L1/f_G1,k)² within 2 mm; BeiDou — the simulator evaluates the *GPS*
    algorithm with the BDS coefficients and scales it to B1I — within 3 mm. Galileo uses NeQuick
    in the simulator and is not compared."""
    nav, tr, (L, lam, _) = klob
    k = tr["sat"].astype("<U1") == system
    if system == "C":
        alpha, beta = nav.iono["BDSA"], nav.iono["BDSB"]
        scale = iono_frequency_scale(F_B1I_HZ)
    else:
        alpha, beta = nav.iono["GPSA"], nav.iono["GPSB"]
        scale = 1.0
    if system == "R":  # Sat_PRN holds the GLONASS frequency channel k
        scale = iono_frequency_scale(F_G1_BASE_HZ + tr["prn"][k] * F_G1_STEP_HZ)
    d = klobuchar_gps(alpha, beta, L, lam, tr["el"][k], tr["az"][k], tr["t_rx_gps_s"][k]) * scale
    err = np.abs(d - tr["iono_a_m"][k])
    print(f"\n[figure] Klobuchar {system}: max error {err.max() * 1e3:.2f} mm ({k.sum()} samples)")
    assert tr["iono_a_m"][k].max() > 20.0  # a real test: delays of 5-34 m
    assert err.max() < (3e-3 if system == "C" else 2e-3)


def test_klobuchar_gps_hand_example() -> None:
    """Night-time floor and the day-time cosine, computed by hand from IS-GPS-200."""
    alpha = np.array([1e-8, 0.0, 0.0, 0.0])
    beta = np.array([86400.0, 0.0, 0.0, 0.0])
    el = np.array([math.pi / 2])
    az = np.array([0.0])
    # receiver on the equator at lon 0 and zenith: IPP = receiver, F = 1 + 16 (0.53 − 0.5)^3
    F = 1.0 + 16.0 * (0.53 - 0.5) ** 3
    psi = 0.0137 / (0.5 + 0.11) - 0.022
    assert psi == pytest.approx(0.000459, abs=1e-6)
    night = klobuchar_gps(alpha, beta, 0.0, 0.0, el, az, 2 * 3600.0)
    assert night[0] == pytest.approx(C_MPS * F * 5e-9, rel=1e-12)
    peak = klobuchar_gps(alpha, beta, 0.0, 0.0, el, az, 50400.0)
    assert peak[0] == pytest.approx(C_MPS * F * (5e-9 + 1e-8), rel=1e-12)
    # 3 h after the peak: x = 2π·10800/86400 = π/4 < 1.57
    x = math.pi / 4
    later = klobuchar_gps(alpha, beta, 0.0, 0.0, el, az, 50400.0 + 10800.0)
    assert later[0] == pytest.approx(
        C_MPS * F * (5e-9 + 1e-8 * (1 - x**2 / 2 + x**4 / 24)), rel=1e-12
    )
    assert klobuchar_gps(alpha, beta, 0.0, 0.0, np.array([-0.1]), az, 0.0)[0] == 0.0


def test_klobuchar_bds_hand_example() -> None:
    """BDS-SIS-ICD model at zenith (IPP = receiver) and its obliquity factor."""
    alpha = np.array([2e-8, 0.0, 0.0, 0.0])
    beta = np.array([100000.0, 0.0, 0.0, 0.0])
    zen = np.array([math.pi / 2])
    az = np.array([0.0])
    # BDT 14:00 at lon 0 -> GPS 14:00:14
    peak = klobuchar_bds(alpha, beta, 0.0, 0.0, zen, az, 50400.0 + 14.0)
    assert peak[0] == pytest.approx(C_MPS * (5e-9 + 2e-8), rel=1e-9)
    # |t − 50400| ≥ A4/4 = 25000 s -> night value
    night = klobuchar_bds(alpha, beta, 0.0, 0.0, zen, az, 50400.0 + 14.0 + 25001.0)
    assert night[0] == pytest.approx(C_MPS * 5e-9, rel=1e-12)
    # obliquity factor at 30° elevation, night-time
    el = np.array([math.radians(30.0)])
    k = BDS_IONO_R_M / (BDS_IONO_R_M + BDS_IONO_H_M) * math.cos(el[0])
    slant = klobuchar_bds(alpha, beta, 0.0, 0.0, el, az, 0.0)
    assert slant[0] == pytest.approx(C_MPS * 5e-9 / math.sqrt(1 - k * k), rel=1e-12)
    # 4 h before the peak, receiver at lon 60°E: local time at the IPP (= receiver) is 14:00
    lt = klobuchar_bds(alpha, beta, 0.0, math.radians(60.0), zen, az, 50400.0 + 14.0 - 14400.0)
    assert lt[0] == pytest.approx(peak[0], rel=1e-9)


@pytest.mark.shared
def test_klobuchar_bds_icd_vs_simulator(klob) -> None:
    """The ICD BeiDou model is *not* what the simulator applies (it uses the GPS algorithm with
    BDS coefficients): the two differ by metres. Recorded so the figure in the report is
    reproducible; both give delays of the same size."""
    nav, tr, (L, lam, _) = klob
    k = tr["sat"].astype("<U1") == "C"
    d = klobuchar_bds(
        nav.iono["BDSA"], nav.iono["BDSB"], L, lam, tr["el"][k], tr["az"][k], tr["t_rx_gps_s"][k]
    )
    err = d - tr["iono_a_m"][k]
    print(f"\n[figure] BDS ICD Klobuchar vs simulator: max {np.abs(err).max():.2f} m")
    assert 1.0 < np.abs(err).max() < 8.0
    assert np.corrcoef(d, tr["iono_a_m"][k])[0, 1] > 0.8


def test_frequency_scale() -> None:
    assert iono_frequency_scale(F_L1_HZ) == 1.0
    assert iono_frequency_scale(F_L2_HZ) == pytest.approx((77 / 60) ** 2, rel=1e-12)


# --------------------------------------------------------------------------------------------
# troposphere
# --------------------------------------------------------------------------------------------


def test_saastamoinen_zenith_and_limits() -> None:
    zhd, zwd = saastamoinen_zenith(math.radians(45.0), 0.0, humidity=0.0)
    assert zhd == pytest.approx(0.0022768 * 1013.25, rel=1e-12)  # 2.3070 m at 45°
    assert zwd == 0.0
    zhd, zwd = saastamoinen_zenith(math.radians(30.0), 0.0, humidity=0.7)
    el = np.array([math.pi / 2, math.radians(30.0), 0.0, -0.1])
    d = saastamoinen(math.radians(30.0), 0.0, el)
    assert d[0] == pytest.approx(zhd + zwd, rel=1e-12)
    assert d[1] == pytest.approx(2.0 * (zhd + zwd), rel=1e-12)  # 1/sin(30°)
    assert d[2] == 0.0 and d[3] == 0.0
    assert saastamoinen(0.5, 20000.0, el)[0] == 0.0
    with pytest.raises(ValueError):
        saastamoinen(0.5, 0.0, el, mapping="niell")


def test_niell_at_zenith_is_one() -> None:
    mh, mw = niell_mapping(math.radians(40.0), 0.0, np.array([math.pi / 2]), 100.0)
    assert mh[0] == pytest.approx(1.0, abs=1e-12)
    assert mw[0] == pytest.approx(1.0, abs=1e-12)
    mh5, mw5 = niell_mapping(math.radians(40.0), 0.0, np.array([math.radians(5.0)]), 100.0)
    assert 9.5 < mh5[0] < 10.5 and 10.0 < mw5[0] < 11.5


@pytest.mark.shared
def test_saastamoinen_against_spirent(klob) -> None:
    """Tropo_delay of the Saastamoinen scenario (elevations 4.9–90°). The simulator's numbers are
    Saastamoinen zenith delays mapped with Niell: a least-squares fit of (zhd, zwd) on the Niell
    mapping functions leaves 3 mm above 10° and gives zhd = our standard-atmosphere value within
    1 mm (its wet zenith delay is 0.135 m against our 0.120 m at 70 % humidity). With the default
    humidity: Niell mapping within 0.09 m above 10° (0.18 m at 4.9°); RTKLIB's 1/cos z mapping
    within 0.45 m above 10° (3.3 m at 4.9°)."""
    _, tr, (L, lam, h) = klob
    el, t = tr["el"], tr["t_rx_gps_s"]
    high = el > math.radians(10.0)
    niell = saastamoinen(L, h, el, mapping="niell", t_gps_s=float(t[0]))
    cosz = saastamoinen(L, h, el)
    e_n = np.abs(niell - tr["tropo_m"])
    e_c = np.abs(cosz - tr["tropo_m"])
    mh, mw = niell_mapping(L, h, el, 8.42)
    x, *_ = np.linalg.lstsq(np.c_[mh, mw], tr["tropo_m"], rcond=None)
    fit = np.abs(np.c_[mh, mw] @ x - tr["tropo_m"])
    print(
        f"\n[figure] Saastamoinen+Niell max {e_n.max():.3f} m (el>10: {e_n[high].max():.3f} m); "
        f"1/cos z max {e_c.max():.3f} m (el>10: {e_c[high].max():.3f} m); fitted Niell "
        f"zhd {x[0]:.4f} zwd {x[1]:.4f} m, residual el>10 {fit[high].max() * 1e3:.1f} mm"
    )
    assert e_n[high].max() < 0.09 and e_n.max() < 0.2
    assert e_c[high].max() < 0.45
    assert e_c.max() > 3.0  # the 1/cos z mapping fails near the horizon
    zhd, _ = saastamoinen_zenith(L, h)
    assert x[0] == pytest.approx(zhd, abs=1e-3)
    assert np.abs(np.c_[mh, mw] @ x - tr["tropo_m"])[high].max() < 5e-3


# --------------------------------------------------------------------------------------------
# Sagnac
# --------------------------------------------------------------------------------------------


def test_sagnac_rotation_small_angle_and_norm() -> None:
    r = np.array([[15e6, -10e6, 20e6], [-2e7, 1.5e7, 3e6]])
    tau = np.array([0.07, 0.08])
    out = sagnac_rotation(r, tau)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), np.linalg.norm(r, axis=1), rtol=1e-15)
    for i in range(2):
        a = OMEGA_IE_RADPS * tau[i]
        C = np.array([[1.0, a, 0.0], [-a, 1.0, 0.0], [0.0, 0.0, 1.0]])  # Groves (8.36)
        np.testing.assert_allclose(out[i], C @ r[i], rtol=0, atol=1e-3)  # 2nd order: < 1 mm
    np.testing.assert_array_equal(sagnac_rotation(r, 0.0), r)


def test_range_sagnac_equals_rtklib_formula() -> None:
    """Exact rotation vs the first-order Sagnac term ω(x_s y_r − y_s x_r)/c (RTKLIB geodist)."""
    rs = np.array([[15e6, -10e6, 20e6], [-2e7, 1.5e7, 3e6], [2.6e7, 1e6, -2e6]])
    rr = np.array([-3.8e6, 3.5e6, 3.6e6])
    tau = np.linalg.norm(rs - rr, axis=1) / C_MPS
    rng, u = range_sagnac(rs, rr, tau)
    ref = (
        np.linalg.norm(rs - rr, axis=1)
        + OMEGA_IE_RADPS * (rs[:, 0] * rr[1] - rs[:, 1] * rr[0]) / C_MPS
    )
    np.testing.assert_allclose(rng, ref, rtol=0, atol=2e-3)
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, rtol=1e-15)


@pytest.mark.shared
def test_range_rate_against_numeric_derivative_and_spirent(
    shared_data: Path, spirent_sat_data
) -> None:
    """Range rate of the static Spirent receiver: the light-time-corrected form equals the
    numerical derivative of the exact (light-time, Sagnac) range within 0.2 mm/s; plain Groves
    (8.45) within 2.5 mm/s. The simulator's Range_rate column is within 1 mm/s of both."""
    folder = shared_data / "spirent-static-4h"
    nav = read_nav(sorted(folder.glob("Spirent_RINEX_*")))
    tr = spirent_sat_data("Iono-none_tropo-none")
    k = np.flatnonzero((tr["sat"].astype("<U1") == "G") & ~np.asarray(is_bds_geo(tr["sat"])))

    def exact_range(t_rx: np.ndarray):
        tau = np.full(k.size, 0.075)
        for _ in range(4):
            st = satellite_states(nav, tr["sat"][k], t_rx - tau)
            rng, _ = range_sagnac(st.r_ej_e, SPIRENT_RX_E, tau)
            tau = rng / C_MPS
        return st, tau, rng

    st, tau, _ = exact_range(tr["t_rx_gps_s"][k])
    numeric = exact_range(tr["t_rx_gps_s"][k] + 0.5)[2] - exact_range(tr["t_rx_gps_s"][k] - 0.5)[2]
    zero = np.zeros(3)
    groves = range_rate_sagnac(st.r_ej_e, st.v_ej_e, SPIRENT_RX_E, zero, tau)
    lt = range_rate_sagnac(st.r_ej_e, st.v_ej_e, SPIRENT_RX_E, zero, tau, light_time=True)
    print(
        "\n[figure] range rate vs numeric derivative: light-time "
        f"{np.abs(lt - numeric).max():.2e}, "
        f"Groves 8.45 {np.abs(groves - numeric).max():.2e} m/s; vs Spirent Range_rate "
        f"{np.abs(lt - tr['range_rate'][k]).max():.2e} m/s"
    )
    assert np.abs(lt - numeric).max() < 2e-4
    assert np.abs(groves - numeric).max() < 2.5e-3
    assert np.abs(lt - tr["range_rate"][k]).max() < 1e-3
    # the seed's "ignore Sagnac" rate u·(v_sat − v_rx) is off by ~1 cm/s
    _, u = range_sagnac(st.r_ej_e, SPIRENT_RX_E, tau)
    plain = np.sum(u * st.v_ej_e, axis=1)
    assert np.abs(plain - numeric).max() > 5e-3


def test_receiver_position_may_be_per_satellite_arrays() -> None:
    """Latitude/longitude/height may be arrays (one per satellite, e.g. several receivers or
    epochs in one call); the result equals the scalar calls."""
    alpha = np.array([2.4214e-08, 7.4506e-09, -1.1921e-07, 5.9605e-08])
    beta = np.array([1.4746e05, -1.9661e05, 0.0, 2.6214e05])
    L = np.radians([30.0, -45.0, 60.0])
    lam = np.radians([95.0, -10.0, 170.0])
    h = np.array([0.0, 500.0, 50000.0])
    el = np.radians([10.0, 45.0, 80.0])
    az = np.radians([30.0, 200.0, 310.0])
    t = 1357207200.0 + np.array([0.0, 3600.0, 7200.0])
    for fn in (klobuchar_gps, klobuchar_bds):
        vec = fn(alpha, beta, L, lam, el, az, t)
        ref = [
            fn(alpha, beta, L[i], lam[i], el[i : i + 1], az[i : i + 1], t[i])[0] for i in range(3)
        ]
        np.testing.assert_allclose(vec, ref, rtol=1e-14)
    for mapping in ("cosz", "niell"):
        vec = saastamoinen(L, h, el, mapping=mapping, t_gps_s=float(t[0]))
        ref = [
            saastamoinen(L[i], h[i], el[i : i + 1], mapping=mapping, t_gps_s=float(t[0]))[0]
            for i in range(3)
        ]
        np.testing.assert_allclose(vec, ref, rtol=1e-14)
        assert vec[2] == 0.0  # 50 km is outside the model
