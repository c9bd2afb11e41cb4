"""Tests of tightnav.earth: normal gravity, Groves' NED and ECEF gravity, Earth rotation.

Independent truth:
- GRS80 (Moritz 1980) published values: the normal-gravity series in sin^2 L, gamma(45 deg);
- WGS84 (NIMA TR8350.2) equatorial and polar normal gravity;
- the gradient (central differences, computed here) of the zonal-harmonic potential
  ``GM/r (1 - sum J_2n (a/r)^2n P_2n(sin phi'))`` plus the centrifugal potential: with the GRS80
  J2..J8 it is the normal field whose gravity Somigliana's formula gives on the ellipsoid; with the
  WGS84 J2 alone it is the model of Groves' Gravity_ECEF.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial import legendre

from tightnav import earth as E
from tightnav import frames as F

# GRS80 defining and derived constants (Moritz, "Geodetic Reference System 1980")
GRS80_GM = 3.986005e14
GRS80_A = 6378137.0
GRS80_OMEGA = 7.292115e-5
GRS80_J = {2: 1.08263e-3, 4: -2.37091222e-6, 6: 6.08347e-9, 8: -1.427e-11}
# WGS84 (NIMA TR8350.2)
WGS84_GM = 3.986004418e14
WGS84_J2 = 1.082627e-3  # the value Groves' Gravity_ECEF uses
WGS84_GAMMA_E = 9.7803253359
WGS84_GAMMA_P = 9.8321849378

LATS = np.radians(np.linspace(-90.0, 90.0, 73))


def seed_listing_literal(lat: np.ndarray, height: float) -> np.ndarray:
    """The seed's normalGravity exactly as printed, including ``m = GAMMA_A^2 / GM ...``."""
    re, fe = 6378137.0, 1.0 / 298.257223563
    be = re * (1.0 - fe)
    ga, gb, omge, gm = 9.7803267715, 9.8321863685, 7.2921151467e-5, 3.986005e14
    m = ((ga * ga) / gm) * omge * omge * be
    c, s = np.cos(lat), np.sin(lat)
    d_gamma = (re * ga * c**2 + be * gb * s**2) / np.sqrt((re * c) ** 2 + (be * s) ** 2)
    k = (2.0 / re) * (1.0 + fe + m - 2.0 * fe * s**2)
    g3 = d_gamma * (1.0 - k * height + 3.0 * (height / re) ** 2)
    return np.stack([-8.08e-9 * height * np.sin(2 * lat), 0 * lat, g3], axis=-1)


def zonal_potential(r: np.ndarray, gm: float, j: dict, omega: float) -> np.ndarray:
    """Gravitational potential of zonal harmonics plus centrifugal potential (m^2/s^2)."""
    rr = np.linalg.norm(r, axis=-1)
    s = r[..., 2] / rr
    v = np.ones_like(rr)
    for n, jn in j.items():
        c = np.zeros(n + 1)
        c[n] = 1.0
        v = v - jn * (GRS80_A / rr) ** n * legendre.legval(s, c)
    return gm / rr * v + 0.5 * omega**2 * (r[..., 0] ** 2 + r[..., 1] ** 2)


def num_grad(f, r: np.ndarray, step: float = 1.0) -> np.ndarray:
    g = np.zeros_like(r)
    for i in range(3):
        d = np.zeros(3)
        d[i] = step
        g[..., i] = (f(r + d) - f(r - d)) / (2.0 * step)
    return g


def surface_points(h: float, lon_deg: float = -120.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lon = np.full_like(LATS, np.radians(lon_deg))
    return LATS, lon, F.geodetic_to_ecef(LATS, lon, np.full_like(LATS, h))


# --- normal_gravity (seed) ------------------------------------------------------------------------


def test_normal_gravity_issue_point() -> None:
    """The issue's point: ECEF [-3961909.5034, 3348998.9979, 3698217.0898] m -> about 9.7977."""
    r = np.array([-3961909.5034, 3348998.9979, 3698217.0898])
    L, lam, h = F.ecef_to_geodetic(r)
    g = E.normal_gravity(L, h)
    assert g.shape == (3,)
    assert abs(E.normal_gravity_magnitude(L, h) - 9.7977) < 5e-5
    # h is 68 m here: the listing's m typo moves g by only 7e-7 m/s^2
    np.testing.assert_allclose(g, seed_listing_literal(np.array([L]), h)[0], atol=1e-6)
    assert g[1] == 0.0
    np.testing.assert_allclose(g[0], -8.08e-9 * h * np.sin(2 * L), rtol=1e-15)
    # the J2 ECEF model at the same point agrees to its truncation (see the surface test)
    assert abs(np.linalg.norm(E.gravity_ecef(r)) - 9.7977) < 1.5e-4


def test_normal_gravity_grs80_published_values() -> None:
    s2 = np.sin(LATS) ** 2
    series = 9.7803267715 * (
        1 + 0.0052790414 * s2 + 0.0000232718 * s2**2 + 0.0000001262 * s2**3 + 7e-10 * s2**4
    )
    g = E.normal_gravity(LATS, 0.0)
    assert g.shape == (LATS.size, 3)
    np.testing.assert_allclose(g[:, 2], series, atol=3e-10)  # the series is given to ~1e-10
    np.testing.assert_array_equal(g[:, :2], 0.0)  # no north component on the ellipsoid
    assert abs(E.normal_gravity(np.radians(45.0), 0.0)[2] - 9.806199203) < 1e-9
    assert E.normal_gravity(0.0, 0.0)[2] == pytest.approx(9.7803267715, abs=1e-12)
    assert E.normal_gravity(np.pi / 2, 0.0)[2] == pytest.approx(9.8321863685, abs=1e-12)


@pytest.mark.parametrize(
    ("h", "tol"), [(0.0, 3e-8), (-1000.0, 3e-7), (1000.0, 3e-7), (1e4, 1.5e-6)]
)
def test_normal_gravity_vs_normal_potential(h: float, tol: float) -> None:
    """Against the gradient of the GRS80 normal potential (J2..J8 + centrifugal).

    On the ellipsoid both are exact (the bound is the finite-difference noise); off it, the
    seed's second-order height series differs by ~1e-7 per km. With the seed listing's
    ``m = GAMMA_A^2 ...`` typo the down component would be off by 1.07e-8 m/s^2 per metre.
    """
    L, lam, r = surface_points(h)
    g_e = num_grad(lambda x: zonal_potential(x, GRS80_GM, GRS80_J, GRS80_OMEGA), r)
    g_n = F.ecef_to_ned(g_e, L, lam)
    ng = E.normal_gravity(L, h)
    np.testing.assert_allclose(ng, g_n, atol=tol)
    if abs(h) >= 1000.0:  # the seed listing taken literally is visibly off the normal field
        assert np.abs(seed_listing_literal(L, h)[:, 2] - g_n[:, 2]).min() > 1e-5 * abs(h) / 1000


def test_normal_gravity_broadcast_and_magnitude() -> None:
    h = np.array([0.0, 100.0, 5000.0])
    g = E.normal_gravity(0.7, h)
    assert g.shape == (3, 3)
    for k in range(3):
        np.testing.assert_array_equal(g[k], E.normal_gravity(0.7, h[k]))
    mag = E.normal_gravity_magnitude(0.7, h)
    np.testing.assert_allclose(mag, np.linalg.norm(g, axis=1), rtol=1e-15)
    assert isinstance(E.normal_gravity_magnitude(0.7, 1.0), float)
    # free-air gradient about -3.086e-6 s^-2
    assert -3.10e-6 < (mag[2] - mag[0]) / 5000.0 < -3.07e-6


# --- gravity_ned (Groves) -------------------------------------------------------------------------


def test_gravity_ned_wgs84_values() -> None:
    assert E.gravity_ned(0.0, 0.0)[2] == pytest.approx(WGS84_GAMMA_E, abs=1e-12)
    # Groves rounds Somigliana's k to 0.001931853: 3.5e-9 m/s^2 at the pole
    assert abs(E.gravity_ned(np.pi / 2, 0.0)[2] - WGS84_GAMMA_P) < 5e-9
    assert abs(E.gravity_ned(-np.pi / 2, 0.0)[2] - WGS84_GAMMA_P) < 5e-9
    # WGS84 vs GRS80 surface gravity differ by the 1.4356e-6 m/s^2 of gamma_e
    d = E.normal_gravity(LATS, 0.0)[:, 2] - E.gravity_ned(LATS, 0.0)[:, 2]
    assert np.all((d > 1.40e-6) & (d < 1.45e-6))
    g = E.gravity_ned(LATS, 2000.0)
    assert g.shape == (LATS.size, 3)
    np.testing.assert_array_equal(g[:, 1], 0.0)
    np.testing.assert_allclose(g[:, 0], -8.08e-9 * 2000.0 * np.sin(2 * LATS), rtol=1e-15)


def test_gravity_ned_vs_gravity_ecef() -> None:
    """Two different models: they agree to the J2 truncation (< 1.3e-4 m/s^2), at 0-10 km."""
    for h in (0.0, 1000.0, 10000.0):
        L, lam, r = surface_points(h, lon_deg=37.0)
        g_n = F.ecef_to_ned(E.gravity_ecef(r), L, lam)
        diff = np.abs(g_n - E.gravity_ned(L, h))
        assert diff[:, 0].max() < 7e-5
        assert diff[:, 1].max() < 1e-12  # both have no east component
        assert diff[:, 2].max() < 1.3e-4


# --- gravitation / gravity in ECEF (Groves) -------------------------------------------------------


def test_gravitation_ecef_is_gradient_of_j2_potential() -> None:
    pts = [surface_points(h)[2] for h in (0.0, 1e4, 2.02e7)]
    r = np.concatenate(pts)
    truth = num_grad(lambda x: zonal_potential(x, WGS84_GM, {2: WGS84_J2}, 0.0), r)
    np.testing.assert_allclose(E.gravitation_ecef(r), truth, atol=2e-8)
    truth_g = num_grad(lambda x: zonal_potential(x, WGS84_GM, {2: WGS84_J2}, E.OMEGA_IE_E[2]), r)
    np.testing.assert_allclose(E.gravity_ecef(r), truth_g, atol=2e-8)


def test_gravity_ecef_surface_magnitude_vs_normal_gravity() -> None:
    """|g| of the J2 model vs Somigliana on the ellipsoid: within 1.3e-4 m/s^2.

    The bound is physical, not numerical: Gravity_ECEF stops at J2 while the normal field has
    J4 = -2.37e-6, worth ~1.2e-4 m/s^2 at the poles. Adding the GRS80 J4..J8 terms (test-side)
    closes the gap to 2e-6 m/s^2 (the rest is the GM and J2 difference between GRS80 and WGS84).
    """
    L, lam, r = surface_points(0.0)
    mag = np.linalg.norm(E.gravity_ecef(r), axis=1)
    ng = E.normal_gravity_magnitude(L, 0.0)
    assert np.abs(mag - ng).max() < 1.3e-4
    higher = {n: j for n, j in GRS80_J.items() if n > 2}
    extra = num_grad(lambda x: zonal_potential(x, GRS80_GM, higher, 0.0), r)
    extra -= num_grad(lambda x: zonal_potential(x, GRS80_GM, {}, 0.0), r)
    mag_full = np.linalg.norm(E.gravity_ecef(r) + extra, axis=1)
    assert np.abs(mag_full - ng).max() < 2e-6


def test_gravity_ecef_direction_vs_ellipsoid_normal() -> None:
    """Deflection of the J2 gravity from the ellipsoid normal < 1e-5 rad (max ~6.3e-6 at 66 deg)."""
    L, lam, r = surface_points(0.0, lon_deg=11.0)
    g_n = F.ecef_to_ned(E.gravity_ecef(r), L, lam)
    defl = np.arctan2(np.hypot(g_n[:, 0], g_n[:, 1]), g_n[:, 2])
    assert defl.max() < 1e-5
    assert defl.max() > 1e-6  # the model is not the normal field: a real, small deflection
    # equator and poles: exactly along the normal by symmetry
    for lat in (0.0, np.pi / 2, -np.pi / 2):
        rr = F.geodetic_to_ecef(lat, 0.3, 0.0)
        gg = F.ecef_to_ned(E.gravity_ecef(rr), lat, 0.3)
        assert np.hypot(gg[0], gg[1]) < 1e-12 * gg[2]


def test_gravity_ecef_equator_and_pole_closed_form() -> None:
    a, mu, j2, w = 6378137.0, WGS84_GM, WGS84_J2, E.OMEGA_IE_E[2]
    g = E.gravity_ecef(np.array([a, 0.0, 0.0]))
    np.testing.assert_allclose(g, [-mu / a**2 * (1 + 1.5 * j2) + w**2 * a, 0.0, 0.0], rtol=1e-15)
    b = F.geodetic_to_ecef(np.pi / 2, 0.0, 0.0)[2]
    g = E.gravity_ecef(np.array([0.0, 0.0, b]))
    expected = -mu / b**2 * (1 - 3.0 * j2 * (a / b) ** 2)
    np.testing.assert_allclose(g, [0.0, 0.0, expected], rtol=1e-15, atol=1e-15)


def test_gravity_ecef_vectorised_zero_and_centrifugal() -> None:
    g = np.random.default_rng(3)
    r = g.normal(size=(20, 3)) * 7e6
    r[4] = 0.0
    out = E.gravity_ecef(r)
    assert out.shape == (20, 3)
    for i in range(20):
        np.testing.assert_array_equal(out[i], E.gravity_ecef(r[i]))
    np.testing.assert_array_equal(out[4], 0.0)
    np.testing.assert_array_equal(E.gravity_ecef(np.zeros(3)), 0.0)
    np.testing.assert_array_equal(E.gravitation_ecef(np.zeros(3)), 0.0)
    assert np.all(np.isfinite(out))
    cent = out - E.gravitation_ecef(r)
    expected = -np.einsum("ij,nj->ni", E.OMEGA_IE_SKEW @ E.OMEGA_IE_SKEW, r)
    np.testing.assert_allclose(cent, expected, rtol=1e-12, atol=1e-18)
    with pytest.raises(ValueError):
        E.gravity_ecef(np.zeros(2))


def test_earth_rotation() -> None:
    np.testing.assert_array_equal(E.omega_ie_e(), [0.0, 0.0, 7.2921151467e-5])
    w = E.omega_ie_e()
    w[2] = 0.0  # a fresh array each call
    assert E.omega_ie_e()[2] == 7.2921151467e-5
    v = np.array([1.0, -2.0, 3.0])
    np.testing.assert_allclose(E.OMEGA_IE_SKEW @ v, np.cross(E.OMEGA_IE_E, v), rtol=1e-15)
    with pytest.raises(ValueError):
        E.OMEGA_IE_SKEW[0, 1] = 1.0
    # one stellar day (86164.098903691 s, IERS) of rotation is 2 pi
    assert abs(E.OMEGA_IE_E[2] * 86164.098903691 - 2 * np.pi) < 1e-9
