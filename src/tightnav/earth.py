"""Earth models: Somigliana normal gravity, ECEF gravity (J2, Groves), Earth rotation.

Three gravity functions, each the model its name says (they differ by a few 1e-6 m/s^2):

- :func:`normal_gravity` — the seed's ``normalGravity(lat, height)`` (section 2): Somigliana's
  closed formula with the GRS80 values of equatorial and polar gravity, propagated in height by
  the second-order free-air series; NED vector.
- :func:`gravity_ned` — Groves' ``Gravity_NED`` (book eqs. 2.134, 2.139, 2.140): the same form with
  WGS84 equatorial gravity and Groves' constants.
- :func:`gravity_ecef` — Groves' ``Gravity_ECEF`` (eqs. 2.133 and 2.142): J2 gravitation plus the
  centrifugal term, as used by the ECEF mechanization (seed section 4). Valid at any position.

All inputs and outputs are SI: latitude in rad, height and positions in m, gravity in m/s^2.
"""

from __future__ import annotations

import numpy as np

from .constants import (
    GAMMA_A_MPS2,
    GAMMA_B_MPS2,
    GM_NORMAL_GRAVITY_M3PS2,
    OMEGA_IE_RADPS,
    WGS84_A_M,
    WGS84_B_M,
    WGS84_E2,
    WGS84_F,
    WGS84_GM_M3PS2,
    WGS84_J2,
)

__all__ = [
    "OMEGA_IE_E",
    "OMEGA_IE_SKEW",
    "gravitation_ecef",
    "gravity_ecef",
    "gravity_ned",
    "normal_gravity",
    "normal_gravity_magnitude",
    "omega_ie_e",
]

#: Earth rotation vector omega_ie^e (rad/s) resolved in ECEF axes (read-only).
OMEGA_IE_E = np.array([0.0, 0.0, OMEGA_IE_RADPS])
OMEGA_IE_E.flags.writeable = False
#: Skew-symmetric matrix Omega_ie^e = [omega_ie^e x] (rad/s) (read-only).
OMEGA_IE_SKEW = np.array([[0.0, -OMEGA_IE_RADPS, 0.0], [OMEGA_IE_RADPS, 0.0, 0.0], [0.0, 0.0, 0.0]])
OMEGA_IE_SKEW.flags.writeable = False

#: Groves (2.134): WGS84 equatorial surface gravity (m/s^2) and Somigliana's constant k.
_G0_EQUATOR_WGS84_MPS2 = 9.7803253359
_SOMIGLIANA_K_WGS84 = 0.001931853
#: m = omega^2 a^2 b / GM of the seed's normal-gravity formula (GRS80 value 0.00344978600308).
_M_NORMAL = OMEGA_IE_RADPS**2 * WGS84_A_M**2 * WGS84_B_M / GM_NORMAL_GRAVITY_M3PS2
#: m = omega^2 a^2 b / mu of Groves' Gravity_NED.
_M_GROVES = OMEGA_IE_RADPS**2 * WGS84_A_M**2 * WGS84_B_M / WGS84_GM_M3PS2


def omega_ie_e() -> np.ndarray:
    """Earth rotation vector ``omega_ie^e = [0, 0, 7.2921151467e-5]`` rad/s (a fresh array)."""
    return np.array([0.0, 0.0, OMEGA_IE_RADPS])


def _ned_vector(g_n: np.ndarray, g_d: np.ndarray) -> np.ndarray:
    g_n, g_d = np.broadcast_arrays(g_n, g_d)
    return np.stack([g_n, np.zeros_like(g_n), g_d], axis=-1)


def normal_gravity(L_b: np.ndarray | float, h_b: np.ndarray | float) -> np.ndarray:
    """Seed's ``normalGravity(lat, height)``: normal gravity vector in NED (m/s^2).

    Surface gravity by Somigliana, ``gamma_0 = (a gamma_a cos^2 L + b gamma_b sin^2 L) /
    sqrt(a^2 cos^2 L + b^2 sin^2 L)`` with GRS80 ``gamma_a = 9.7803267715``,
    ``gamma_b = 9.8321863685``, then
    ``g_D = gamma_0 (1 - 2/a (1 + f + m - 2 f sin^2 L) h + 3 h^2 / a^2)``,
    ``g_N = -8.08e-9 h sin 2L``, ``g_E = 0``.

    ``m = omega_ie^2 a^2 b / GM`` (= 0.003449786). The seed's listing writes
    ``GAMMA_A^2`` where ``a^2`` belongs (which makes m ~ 1e-14 and is not dimensionless); the
    correct m changes ``g_D`` by -1.07e-8 m/s^2 per metre of height (1.1e-5 at 1 km) and not at all
    on the ellipsoid.

    ``L_b``: geodetic latitude (rad), ``h_b``: ellipsoidal height (m); arrays broadcast.
    Returns (3,) or (..., 3).
    """
    L = np.asarray(L_b, dtype=np.float64)
    h = np.asarray(h_b, dtype=np.float64)
    s2 = np.sin(L) ** 2
    c2 = np.cos(L) ** 2
    a, b = WGS84_A_M, WGS84_B_M
    gamma0 = (a * GAMMA_A_MPS2 * c2 + b * GAMMA_B_MPS2 * s2) / np.sqrt(a * a * c2 + b * b * s2)
    g_d = gamma0 * (
        1.0 - (2.0 / a) * (1.0 + WGS84_F + _M_NORMAL - 2.0 * WGS84_F * s2) * h + 3.0 * (h / a) ** 2
    )
    g_n = -8.08e-9 * h * np.sin(2.0 * L)
    return _ned_vector(g_n, g_d)


def normal_gravity_magnitude(
    L_b: np.ndarray | float, h_b: np.ndarray | float
) -> np.ndarray | float:
    """Magnitude ``|normal_gravity(L_b, h_b)|`` (m/s^2); float for scalar input."""
    out = np.linalg.norm(normal_gravity(L_b, h_b), axis=-1)
    return float(out) if np.ndim(out) == 0 else out


def gravity_ned(L_b: np.ndarray | float, h_b: np.ndarray | float) -> np.ndarray:
    """Groves' ``Gravity_NED``: gravity (gravitation + centrifugal) in NED (m/s^2).

    ``g_0 = 9.7803253359 (1 + 0.001931853 sin^2 L) / sqrt(1 - e^2 sin^2 L)`` (2.134),
    ``g_N = -8.08e-9 h sin 2L`` (2.140), ``g_E = 0``,
    ``g_D = g_0 (1 - 2/R_0 (1 + f (1 - 2 sin^2 L) + omega^2 R_0^2 R_P / mu) h + 3 h^2/R_0^2)``
    (2.139). ``L_b`` (rad), ``h_b`` (m); arrays broadcast; returns (3,) or (..., 3).
    """
    L = np.asarray(L_b, dtype=np.float64)
    h = np.asarray(h_b, dtype=np.float64)
    s2 = np.sin(L) ** 2
    g0 = _G0_EQUATOR_WGS84_MPS2 * (1.0 + _SOMIGLIANA_K_WGS84 * s2) / np.sqrt(1.0 - WGS84_E2 * s2)
    R0 = WGS84_A_M
    g_d = g0 * (
        1.0 - (2.0 / R0) * (1.0 + WGS84_F * (1.0 - 2.0 * s2) + _M_GROVES) * h + 3.0 * h * h / R0**2
    )
    g_n = -8.08e-9 * h * np.sin(2.0 * L)
    return _ned_vector(g_n, g_d)


def gravitation_ecef(r_eb_e: np.ndarray) -> np.ndarray:
    """Gravitational acceleration ``gamma_ib^e`` (m/s^2) of the J2 model, ECEF axes, Groves (2.142).

    ``gamma = -mu/r^3 (r + 3/2 J2 (R_0/r)^2 [(1 - 5 z^2/r^2) x, (1 - 5 z^2/r^2) y,
    (3 - 5 z^2/r^2) z])`` with WGS84 ``mu``, ``J2``, ``R_0``. No centrifugal term. Returns zero
    at the Earth's centre (``|r| = 0``), as Groves' code does. ``r_eb_e``: (3,) or (..., 3) m.
    """
    r = np.asarray(r_eb_e, dtype=np.float64)
    if r.shape[-1:] != (3,):
        raise ValueError(f"expected shape (..., 3), got {r.shape}")
    mag2 = np.einsum("...i,...i->...", r, r)
    zero = mag2 == 0.0
    mag2_safe = np.where(zero, 1.0, mag2)
    mag = np.sqrt(mag2_safe)
    z_scale = 5.0 * r[..., 2] ** 2 / mag2_safe
    k = 1.5 * WGS84_J2 * WGS84_A_M**2 / mag2_safe
    corr = np.stack(
        [(1.0 - z_scale) * r[..., 0], (1.0 - z_scale) * r[..., 1], (3.0 - z_scale) * r[..., 2]],
        axis=-1,
    )
    gamma = (-WGS84_GM_M3PS2 / (mag2_safe * mag))[..., None] * (r + k[..., None] * corr)
    return np.where(zero[..., None], 0.0, gamma)


def gravity_ecef(r_eb_e: np.ndarray) -> np.ndarray:
    """Groves' ``Gravity_ECEF``: gravity ``g_b^e`` (m/s^2) at ECEF position(s) ``r_eb_e`` (m).

    ``g = gamma_ib^e - Omega_ie Omega_ie r`` (2.133): J2 gravitation (:func:`gravitation_ecef`)
    plus the centrifugal acceleration ``omega_ie^2 [x, y, 0]``. Zero at ``|r| = 0``.
    ``r_eb_e``: (3,) or (..., 3); returns the same shape.
    """
    r = np.asarray(r_eb_e, dtype=np.float64)
    g = gravitation_ecef(r)
    w2 = OMEGA_IE_RADPS**2
    cent = np.stack([w2 * r[..., 0], w2 * r[..., 1], np.zeros_like(r[..., 2])], axis=-1)
    return g + cent
