"""Tests of tightnav.frames: geodetic <-> ECEF, local frames, elevation/azimuth, radii.

Independent truth: the Spirent scenario's published receiver ECEF position and its per-satellite
elevation/azimuth (``sat_data_V1A1.csv``, 4 decimals in rad), closed-form values at the equator
and the poles, and the closed-form forward transform for the iterative inverse.
"""

from __future__ import annotations

import numpy as np
import pytest

from tightnav import frames as F
from tightnav.constants import WGS84_A_M, WGS84_B_M, WGS84_E2

SPIRENT_R_E = np.array([-481819.31349724, 5507219.95375401, 3170373.73538364])


def test_spirent_point() -> None:
    r = F.geodetic_to_ecef(np.radians(30.0), np.radians(95.0), 0.0)
    assert r.shape == (3,)
    np.testing.assert_allclose(r, SPIRENT_R_E, rtol=0, atol=1e-6)
    L, lam, h = F.ecef_to_geodetic(SPIRENT_R_E)
    assert all(isinstance(x, float) for x in (L, lam, h))
    assert abs(np.degrees(L) - 30.0) < 1e-12
    assert abs(np.degrees(lam) - 95.0) < 1e-12
    assert abs(h) < 1e-6


def test_geodetic_ecef_round_trip_grid() -> None:
    """Poles, equator, date line, h from -1000 m to 20200 km.

    Bound asserted: 1e-12 rad and 1e-7 m (asked for: 1e-9 rad / 1e-6 m). Measured on this
    machine: 2.2e-16 rad and 7.5e-9 m (at 20200 km, i.e. the float64 spacing of |r| = 2.7e7 m).
    """
    lat_deg = np.concatenate([np.linspace(-90, 90, 361), [89.9999999, -89.99999999, 1e-9, -1e-12]])
    lon_deg = np.array([-180.0, -179.9999999, -90.0, 0.0, 1e-10, 45.0, 90.0, 179.9999999, 180.0])
    h = np.array([-1000.0, 0.0, 1.0, 100.0, 1e4, 1e5, 1e6, 1e7, 2.02e7])
    LL, LO, HH = (x.ravel() for x in np.meshgrid(np.radians(lat_deg), np.radians(lon_deg), h))
    r = F.geodetic_to_ecef(LL, LO, HH)
    assert r.shape == (LL.size, 3)
    L2, lam2, h2 = F.ecef_to_geodetic(r)
    assert np.abs(L2 - LL).max() < 1e-12
    assert np.abs(h2 - HH).max() < 1e-7
    not_pole = np.cos(LL) > 1e-9  # longitude is undefined on the axis
    dlon = np.angle(np.exp(1j * (lam2 - LO)))
    assert np.abs(dlon[not_pole]).max() < 1e-12
    np.testing.assert_allclose(F.geodetic_to_ecef(L2, lam2, h2), r, rtol=0, atol=1e-7)
    # longitude comes back in (-pi, pi]
    assert np.all((lam2 > -np.pi - 1e-15) & (lam2 <= np.pi))


def test_ecef_closed_form_points() -> None:
    np.testing.assert_allclose(F.geodetic_to_ecef(0.0, 0.0, 0.0), [WGS84_A_M, 0, 0], atol=1e-9)
    np.testing.assert_allclose(
        F.geodetic_to_ecef(0.0, np.pi / 2, 10.0), [0, WGS84_A_M + 10, 0], atol=1e-9
    )
    np.testing.assert_allclose(
        F.geodetic_to_ecef(np.pi / 2, 1.0, 0.0), [0, 0, WGS84_B_M], atol=1e-9
    )
    np.testing.assert_allclose(
        F.geodetic_to_ecef(-np.pi / 2, 0.0, 5.0), [0, 0, -WGS84_B_M - 5], atol=1e-9
    )
    # on the axis and at the centre
    L, lam, h = F.ecef_to_geodetic(np.array([0.0, 0.0, WGS84_B_M + 100.0]))
    assert (L, lam) == (np.pi / 2, 0.0) and abs(h - 100.0) < 1e-8
    L, lam, h = F.ecef_to_geodetic(np.array([0.0, 0.0, -WGS84_B_M]))
    assert L == -np.pi / 2 and abs(h) < 1e-8
    L, lam, h = F.ecef_to_geodetic(np.array([WGS84_A_M - 1000.0, 0.0, 0.0]))
    assert (L, lam) == (0.0, 0.0) and abs(h + 1000.0) < 1e-8


def test_radii_of_curvature() -> None:
    R_N, R_E = F.radii_of_curvature(0.0)
    assert R_N == pytest.approx(WGS84_A_M * (1 - WGS84_E2), rel=1e-15)
    assert R_E == pytest.approx(WGS84_A_M, rel=1e-15)
    R_N, R_E = F.radii_of_curvature(np.pi / 2)
    assert R_N == pytest.approx(WGS84_A_M**2 / WGS84_B_M, rel=1e-14)
    assert R_E == pytest.approx(WGS84_A_M**2 / WGS84_B_M, rel=1e-14)
    # R_E is the distance from the surface point to the polar axis along the normal;
    # R_N from the curvature of the meridian ellipse: check numerically
    L = np.radians(np.linspace(-80, 80, 17))
    R_N, R_E = F.radii_of_curvature(L)
    r = F.geodetic_to_ecef(L, 0.0 * L, 0.0 * L)
    np.testing.assert_allclose(R_E * np.cos(L), r[:, 0], rtol=1e-14)
    dL = 1e-5
    r_p = F.geodetic_to_ecef(L + dL, 0.0 * L, 0.0 * L)
    r_m = F.geodetic_to_ecef(L - dL, 0.0 * L, 0.0 * L)
    arc = np.linalg.norm(r_p - r_m, axis=1) / (2 * dL)  # ds/dL = R_N
    np.testing.assert_allclose(arc, R_N, rtol=1e-9)


def test_geocentric_radius() -> None:
    assert F.geocentric_radius(0.0) == pytest.approx(WGS84_A_M, rel=1e-15)
    assert F.geocentric_radius(np.pi / 2) == pytest.approx(WGS84_B_M, rel=1e-15)
    L = np.radians(np.linspace(-90, 90, 37))
    r = F.geodetic_to_ecef(L, 0.4 + 0 * L, 0 * L)
    np.testing.assert_allclose(F.geocentric_radius(L), np.linalg.norm(r, axis=1), rtol=1e-15)


# --- local frames ---------------------------------------------------------------------------------


def _assert_rotation(C: np.ndarray) -> None:
    eye = np.broadcast_to(np.eye(3), C.shape)
    np.testing.assert_allclose(np.swapaxes(C, -1, -2) @ C, eye, atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(C), 1.0, atol=1e-15)


def test_local_frames_orthonormal_and_axes() -> None:
    g = np.random.default_rng(2)
    L = g.uniform(-np.pi / 2, np.pi / 2, 200)
    lam = g.uniform(-np.pi, np.pi, 200)
    Cn = F.C_e_n(L, lam)
    Cu = F.C_e_enu(L, lam)
    assert Cn.shape == Cu.shape == (200, 3, 3)
    _assert_rotation(Cn)
    _assert_rotation(Cu)
    # ENU rows are (E, N, U) = (NED row 1, NED row 0, -NED row 2)
    np.testing.assert_array_equal(Cu[:, 0], Cn[:, 1])
    np.testing.assert_array_equal(Cu[:, 1], Cn[:, 0])
    np.testing.assert_array_equal(Cu[:, 2], -Cn[:, 2])
    # up = ellipsoid normal (gradient of x^2/a^2 + y^2/a^2 + z^2/b^2 at the surface point)
    r = F.geodetic_to_ecef(L, lam, 0 * L)
    n = r / np.array([WGS84_A_M**2, WGS84_A_M**2, WGS84_B_M**2])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(Cu[:, 2], n, atol=1e-15)
    # north points along increasing latitude, east along increasing longitude
    dn = F.geodetic_to_ecef(L + 1e-7, lam, 0 * L) - r
    de = F.geodetic_to_ecef(L, lam + 1e-7, 0 * L) - r
    assert np.all(np.einsum("ni,ni->n", Cn[:, 0], dn) > 0.99 * np.linalg.norm(dn, axis=1))
    ok = np.cos(L) > 1e-3
    assert np.all(np.einsum("ni,ni->n", Cn[ok, 1], de[ok]) > 0.99 * np.linalg.norm(de[ok], axis=1))
    # at L = 0, lambda = 0: N = z, E = y, D = -x
    np.testing.assert_allclose(F.C_e_n(0.0, 0.0), [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-16)


def test_local_vector_transforms() -> None:
    g = np.random.default_rng(4)
    d = g.normal(size=(30, 3))
    L, lam = 0.6, -2.0
    enu = F.ecef_to_enu(d, L, lam)
    np.testing.assert_allclose(enu, d @ F.C_e_enu(L, lam).T, atol=1e-15)
    np.testing.assert_allclose(F.enu_to_ecef(enu, L, lam), d, atol=1e-15)
    ned = F.ecef_to_ned(d, L, lam)
    np.testing.assert_allclose(ned[:, [1, 0]], enu[:, :2], atol=1e-15)
    np.testing.assert_allclose(ned[:, 2], -enu[:, 2], atol=1e-15)
    np.testing.assert_allclose(F.ned_to_ecef(ned, L, lam), d, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(ned, axis=1), np.linalg.norm(d, axis=1), rtol=1e-14)
    # one latitude/longitude per vector
    Ls = g.uniform(-1.5, 1.5, 30)
    lams = g.uniform(-3, 3, 30)
    per = F.ecef_to_ned(d, Ls, lams)
    for k in (0, 13, 29):
        np.testing.assert_allclose(per[k], F.C_e_n(Ls[k], lams[k]) @ d[k], atol=1e-15)
    np.testing.assert_allclose(F.ned_to_ecef(per, Ls, lams), d, atol=1e-15)
    np.testing.assert_allclose(F.enu_to_ecef(F.ecef_to_enu(d, Ls, lams), Ls, lams), d, atol=1e-15)
    # a single vector
    assert F.ecef_to_enu(d[0], L, lam).shape == (3,)


# --- elevation / azimuth --------------------------------------------------------------------------


def test_elevation_azimuth_cardinal_directions() -> None:
    L, lam = np.radians(30.0), np.radians(95.0)
    r = F.geodetic_to_ecef(L, lam, 0.0)
    C = F.C_e_enu(L, lam)
    e, n, u = C[0], C[1], C[2]
    pts = np.array([r + 2e7 * u, r + 1e5 * n, r + 1e5 * e, r - 1e5 * n, r - 1e5 * e])
    el, az = F.elevation_azimuth(r, pts)
    assert abs(el[0] - np.pi / 2) < 1e-12
    np.testing.assert_allclose(el[1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(az[1:], np.radians([0.0, 90.0, 180.0, 270.0]), atol=1e-12)
    # 45 deg up, towards north-east
    el, az = F.elevation_azimuth(r, (r + 1e3 * (n + e) / np.sqrt(2) + 1e3 * u)[None, :])
    np.testing.assert_allclose(np.degrees([el[0], az[0]]), [45.0, 45.0], atol=1e-9)
    # azimuth just west of north stays in [0, 2 pi)
    el, az = F.elevation_azimuth(r, (r + 1e5 * n - 1.0 * e)[None, :])
    assert 2 * np.pi - 1e-4 < az[0] < 2 * np.pi


def test_elevation_azimuth_spirent_truth(spirent_sat_data) -> None:
    """Against the simulator's elevation/azimuth for every satellite of the static scenario."""
    tr = spirent_sat_data("Iono-none_tropo-none")
    assert len(tr["sat"]) > 2000
    el, az = F.elevation_azimuth(SPIRENT_R_E, tr["pos"])
    # the file gives 4 decimals (rounding <= 5e-5 rad); measured max difference 5.0e-5 rad
    tol = 6e-5
    assert np.abs(el - tr["el"]).max() < tol
    assert np.abs(np.angle(np.exp(1j * (az - tr["az"])))).max() < tol
