"""The single-point fast paths of frames, rotation, observables and the TC model give the
numbers of the vectorised (many-point) forms and of independent textbook formulas."""

from __future__ import annotations

import math

import numpy as np

from tightnav.constants import C_MPS, OMEGA_IE_RADPS, WGS84_A_M, WGS84_E2
from tightnav.frames import (
    C_e_enu,
    C_e_n,
    ecef_to_geodetic,
    elevation_azimuth,
    geodetic_to_ecef,
)
from tightnav.fusion.models.base import antenna_state
from tightnav.gnss.observables import (
    GnssObservables,
    ObservableOptions,
    correct_epoch,
    elevation_azimuth_from_los,
    line_of_sight,
    range_rate,
)
from tightnav.rotation import skew

RNG = np.random.default_rng(7)


def test_ecef_to_geodetic_point_equals_batch_and_closed_form() -> None:
    L = np.radians(np.array([48.78, -33.9, 89.9, 0.0, -70.0]))
    lam = np.radians(np.array([9.18, 151.2, -120.0, 0.0, 179.9]))
    h = np.array([320.0, -20.0, 2500.0, 0.0, 20_200e3])
    r = geodetic_to_ecef(L, lam, h)
    Lb, lb, hb = ecef_to_geodetic(r)
    for i in range(r.shape[0]):
        Lp, lp, hp = ecef_to_geodetic(r[i])
        assert isinstance(Lp, float) and isinstance(hp, float)
        assert abs(Lp - Lb[i]) < 1e-15 and abs(lp - lb[i]) < 1e-15 and abs(hp - hb[i]) < 1e-8
        assert abs(Lp - L[i]) < 1e-12 and abs(lp - lam[i]) < 1e-12 and abs(hp - h[i]) < 1e-6
    # the Earth's centre and a pole
    assert ecef_to_geodetic(np.zeros(3)) == (0.0, 0.0, -WGS84_A_M)
    b = WGS84_A_M * math.sqrt(1.0 - WGS84_E2)
    Lp, _, hp = ecef_to_geodetic(np.array([0.0, 0.0, b + 100.0]))
    assert abs(Lp - math.pi / 2) < 1e-15 and abs(hp - 100.0) < 1e-6


def test_C_e_n_and_C_e_enu_float_inputs_equal_array_inputs() -> None:
    for L, lam in [(0.85, 0.16), (-1.2, 3.0), (0.0, -2.5)]:
        Cn = C_e_n(L, lam)
        Cn_arr = C_e_n(np.array([L]), np.array([lam]))[0]
        assert Cn.shape == (3, 3) and np.allclose(Cn, Cn_arr, atol=1e-15, rtol=0)
        Ce = C_e_enu(L, lam)
        assert np.allclose(Ce, C_e_enu(np.array([L]), np.array([lam]))[0], atol=1e-15, rtol=0)
        # ENU rows are north-east-down rows reordered; the up row is the ellipsoid normal
        up = np.array([math.cos(L) * math.cos(lam), math.cos(L) * math.sin(lam), math.sin(L)])
        assert np.allclose(Ce[2], up, atol=1e-15) and np.allclose(Ce @ Ce.T, np.eye(3))
        assert np.allclose(Ce[0], Cn[1]) and np.allclose(Ce[1], Cn[0])


def test_skew_of_one_vector_is_the_cross_product() -> None:
    a, b = RNG.normal(size=3), RNG.normal(size=3)
    S = skew(a)
    assert S.shape == (3, 3) and np.array_equal(S, skew(a[None, :])[0])
    assert np.allclose(S @ b, np.cross(a, b), atol=1e-15) and np.array_equal(S, -S.T)


def test_line_of_sight_and_range_rate_against_groves_formulas() -> None:
    r_a = geodetic_to_ecef(0.85, 0.16, 300.0)
    v_a = np.array([12.0, -7.0, 3.0])
    r_j = RNG.normal(size=(6, 3)) * 1.5e7 + 2.0 * r_a
    v_j = RNG.normal(size=(6, 3)) * 2.5e3
    los = line_of_sight(r_a, r_j, v_j)
    for i in range(6):
        tau = np.linalg.norm(r_j[i] - r_a) / C_MPS
        th = OMEGA_IE_RADPS * tau
        Ci = np.array(
            [[math.cos(th), math.sin(th), 0], [-math.sin(th), math.cos(th), 0], [0, 0, 1]]
        )
        Om = OMEGA_IE_RADPS * np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
        d = Ci @ r_j[i] - r_a
        assert abs(los.range_m[i] - np.linalg.norm(d)) < 1e-6
        assert np.allclose(los.u_as_e[i], d / np.linalg.norm(d), atol=1e-15)
        vj = Ci @ (v_j[i] + Om @ r_j[i])
        assert np.allclose(los.v_ej_rx_e[i], vj, atol=1e-9)
        u = d / np.linalg.norm(d)
        rr = u @ (vj - (v_a + Om @ r_a)) / (1.0 + u @ vj / C_MPS)  # light-time factor
        assert abs(range_rate(los, r_a, v_a)[i] - rr) < 1e-9
    # elevation/azimuth of the line of sight: those of the Sagnac-rotated satellite positions
    el, az, L, lam, h = elevation_azimuth_from_los(r_a, los.u_as_e)
    el_ref, az_ref = elevation_azimuth(r_a, los.r_ej_rx_e)
    assert np.allclose(el, el_ref, atol=1e-12) and np.allclose(az, az_ref, atol=1e-12)
    assert abs(float(L) - 0.85) < 1e-12 and abs(float(h) - 300.0) < 1e-6
    el_b, az_b, *_ = elevation_azimuth_from_los(r_a[None, :], los.u_as_e[None])
    assert np.allclose(el_b[0], el, atol=1e-15) and np.allclose(az_b[0], az, atol=1e-15)
    # one receiver given as (3,) or as a batch of one: the same numbers
    los_b = line_of_sight(r_a[None, None, :], r_j[None], v_j[None])
    assert np.allclose(los_b.range_m[0], los.range_m, atol=1e-9, rtol=0)
    rr_b = range_rate(los_b, r_a[None, None, :], v_a[None, None, :])[0]
    assert np.allclose(rr_b, range_rate(los, r_a, v_a), atol=1e-12, rtol=0)


def test_antenna_state_matches_the_lever_arm_formula() -> None:
    C = np.linalg.qr(RNG.normal(size=(3, 3)))[0]
    r, v, w, lev = (RNG.normal(size=3) for _ in range(4))
    r_a, v_a = antenna_state(r, v, C, w, lev)
    Om = OMEGA_IE_RADPS * np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert np.allclose(r_a, r + C @ lev, atol=1e-15)
    assert np.allclose(v_a, v + C @ np.cross(w, lev) - Om @ C @ lev, atol=1e-15)


def test_correct_epoch_range_rate_is_the_epochs_rows() -> None:
    m = 5
    r_a = geodetic_to_ecef(0.85, 0.16, 300.0)
    up = r_a / np.linalg.norm(r_a)
    r_j = r_a + 2.2e7 * (up + 0.3 * RNG.normal(size=(2 * m, 3)))
    gobs = GnssObservables(
        t_rx_gps_s=np.array([1e9, 1e9 + 1.0]),
        epoch_start=np.array([0, m, 2 * m]),
        sat=np.array([f"G{i:02d}" for i in range(1, 2 * m + 1)]),
        system=np.full(2 * m, "G"),
        code=np.full(2 * m, "C1C"),
        freq_hz=np.full(2 * m, 1575.42e6),
        pseudorange_raw_m=np.full(2 * m, 2.2e7),
        doppler_hz=RNG.normal(size=2 * m) * 3e3,
        cn0_dbhz=np.full(2 * m, 45.0),
        t_tx_gps_s=np.full(2 * m, 1e9 - 0.07),
        r_ej_e=r_j,
        v_ej_e=RNG.normal(size=(2 * m, 3)) * 2e3,
        dt_sv_s=RNG.normal(size=2 * m) * 1e-4,
        ddt_sv_sps=RNG.normal(size=2 * m) * 1e-11,
        sv_var_m2=np.ones(2 * m),
    )
    opt = ObservableOptions(systems=("G",), iono="off", tropo="off", elevation_mask_deg=-90.0)
    meas = correct_epoch(gobs, 1, None, r_a, opt)  # type: ignore[arg-type]
    expect = -gobs.doppler_hz[m:] * C_MPS / 1575.42e6 + C_MPS * gobs.ddt_sv_sps[m:]
    assert meas.n == m and np.allclose(meas.range_rate_mps, expect, atol=1e-9, rtol=0)
    assert np.array_equal(meas.range_rate_mps, gobs.range_rate_mps[m:])
