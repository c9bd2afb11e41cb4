"""Coordinate frames: geodetic (WGS84) <-> ECEF, ECEF <-> local ENU / NED, radii of curvature.

Angles in radians unless the name says ``_deg``. Functions accept a single point (shape (3,))
or many (shape (N, 3)) where noted.
"""

from __future__ import annotations

import math

import numpy as np

from .constants import WGS84_A_M, WGS84_E2


def radii_of_curvature(L_b: np.ndarray | float) -> tuple[np.ndarray | float, np.ndarray | float]:
    """Meridian (R_N) and transverse (R_E) radii of curvature (m) at geodetic latitude ``L_b``.

    Groves (2.105)/(2.106): R_N = R_0 (1 − e²) / (1 − e² sin²L)^{3/2},
    R_E = R_0 / sqrt(1 − e² sin²L).
    """
    s2 = np.sin(L_b) ** 2
    den = 1.0 - WGS84_E2 * s2
    R_N = WGS84_A_M * (1.0 - WGS84_E2) / den**1.5
    R_E = WGS84_A_M / np.sqrt(den)
    return R_N, R_E


def geocentric_radius(L_b: np.ndarray | float) -> np.ndarray | float:
    """Geocentric radius of the ellipsoid surface at geodetic latitude ``L_b`` (Groves 2.137)."""
    _, R_E = radii_of_curvature(L_b)
    return R_E * np.sqrt(np.cos(L_b) ** 2 + (1.0 - WGS84_E2) ** 2 * np.sin(L_b) ** 2)


def geodetic_to_ecef(
    L_b: np.ndarray | float, lambda_b: np.ndarray | float, h_b: np.ndarray | float
) -> np.ndarray:
    """ECEF position r_eb_e (m) from latitude, longitude (rad) and ellipsoidal height (m).

    Returns shape (3,) for scalars or (N, 3) for arrays.
    """
    L_b = np.asarray(L_b, dtype=np.float64)
    lambda_b = np.asarray(lambda_b, dtype=np.float64)
    h_b = np.asarray(h_b, dtype=np.float64)
    _, R_E = radii_of_curvature(L_b)
    cl = np.cos(L_b)
    x = (R_E + h_b) * cl * np.cos(lambda_b)
    y = (R_E + h_b) * cl * np.sin(lambda_b)
    z = ((1.0 - WGS84_E2) * R_E + h_b) * np.sin(L_b)
    return np.stack([x, y, z], axis=-1)


def ecef_to_geodetic(
    r_eb_e: np.ndarray,
) -> tuple[np.ndarray | float, np.ndarray | float, np.ndarray | float]:
    """Latitude, longitude (rad) and ellipsoidal height (m) from ECEF position(s).

    Accurate to well below a micrometre from the Earth's surface to GNSS orbit, poles included.
    """
    r = np.asarray(r_eb_e, dtype=np.float64)
    if r.shape == (3,):
        return _ecef_to_geodetic_point(float(r[0]), float(r[1]), float(r[2]))
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    # fixed-point iteration on the z-component (RTKLIB ecef2pos); contracts by ~e² per step
    e2 = WGS84_E2
    zk = np.array(z, dtype=np.float64, copy=True)
    for _ in range(8):
        rho = np.sqrt(p * p + zk * zk)
        sinp = np.divide(zk, rho, out=np.zeros_like(rho), where=rho > 0.0)
        v = WGS84_A_M / np.sqrt(1.0 - e2 * sinp * sinp)
        zk = z + v * e2 * sinp
    lat = np.arctan2(zk, p)
    sinl = np.sin(lat)
    v = WGS84_A_M / np.sqrt(1.0 - e2 * sinl * sinl)
    h = np.sqrt(p * p + zk * zk) - v
    if np.ndim(lat) == 0:
        return float(lat), float(lon), float(h)
    return lat, lon, h


def _ecef_to_geodetic_point(x: float, y: float, z: float) -> tuple[float, float, float]:
    """:func:`ecef_to_geodetic` of one point in plain floats (the same iteration)."""
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    e2 = WGS84_E2
    zk = z
    for _ in range(8):
        rho = math.sqrt(p * p + zk * zk)
        sinp = zk / rho if rho > 0.0 else 0.0
        v = WGS84_A_M / math.sqrt(1.0 - e2 * sinp * sinp)
        zk = z + v * e2 * sinp
    lat = math.atan2(zk, p)
    sinl = math.sin(lat)
    v = WGS84_A_M / math.sqrt(1.0 - e2 * sinl * sinl)
    h = math.sqrt(p * p + zk * zk) - v
    return lat, lon, h


def C_e_n(L_b: np.ndarray | float, lambda_b: np.ndarray | float) -> np.ndarray:
    """ECEF-to-NED rotation matrix C_e^n at latitude/longitude (rad); (3, 3) or (N, 3, 3)."""
    if isinstance(L_b, float) and isinstance(lambda_b, float):  # one point: plain floats
        sL, cL = math.sin(L_b), math.cos(L_b)
        sl, cl = math.sin(lambda_b), math.cos(lambda_b)
        return np.array(
            [[-sL * cl, -sL * sl, cL], [-sl, cl, 0.0], [-cL * cl, -cL * sl, -sL]],
            dtype=np.float64,
        )
    L_b = np.asarray(L_b, dtype=np.float64)
    lambda_b = np.asarray(lambda_b, dtype=np.float64)
    sL, cL = np.sin(L_b), np.cos(L_b)
    sl, cl = np.sin(lambda_b), np.cos(lambda_b)
    zero = np.zeros_like(sL)
    rows = [
        [-sL * cl, -sL * sl, cL],
        [-sl, cl, zero],
        [-cL * cl, -cL * sl, -sL],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def C_e_enu(L_b: np.ndarray | float, lambda_b: np.ndarray | float) -> np.ndarray:
    """ECEF-to-ENU rotation matrix at latitude/longitude (rad); (3, 3) or (N, 3, 3)."""
    if isinstance(L_b, float) and isinstance(lambda_b, float):  # one point: plain floats
        sL, cL = math.sin(L_b), math.cos(L_b)
        sl, cl = math.sin(lambda_b), math.cos(lambda_b)
        return np.array(
            [[-sl, cl, 0.0], [-sL * cl, -sL * sl, cL], [cL * cl, cL * sl, sL]],
            dtype=np.float64,
        )
    C = C_e_n(L_b, lambda_b)
    return np.stack([C[..., 1, :], C[..., 0, :], -C[..., 2, :]], axis=-2)


def _apply(C: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``C @ d`` for C (…, 3, 3) and vectors d (…, 3), broadcasting the leading axes."""
    return np.einsum("...ij,...j->...i", C, np.asarray(d, dtype=np.float64))


def _apply_t(C: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``C^T @ d`` for C (…, 3, 3) and vectors d (…, 3), broadcasting the leading axes."""
    return np.einsum("...ji,...j->...i", C, np.asarray(d, dtype=np.float64))


def ecef_to_enu(
    d_e: np.ndarray, L_b: np.ndarray | float, lambda_b: np.ndarray | float
) -> np.ndarray:
    """Resolve ECEF vector(s) ``d_e`` (…, 3) in the local ENU frame at (L_b, lambda_b) (rad).

    ``L_b``/``lambda_b`` are one point (scalars) or one per vector (shape …); the unit of
    ``d_e`` is kept.
    """
    return _apply(C_e_enu(L_b, lambda_b), d_e)


def enu_to_ecef(
    d_enu: np.ndarray, L_b: np.ndarray | float, lambda_b: np.ndarray | float
) -> np.ndarray:
    """Resolve local ENU vector(s) (…, 3) at (L_b, lambda_b) (rad) in ECEF axes."""
    return _apply_t(C_e_enu(L_b, lambda_b), d_enu)


def ecef_to_ned(
    d_e: np.ndarray, L_b: np.ndarray | float, lambda_b: np.ndarray | float
) -> np.ndarray:
    """Resolve ECEF vector(s) (…, 3) in the local NED frame at (L_b, lambda_b) (rad)."""
    return _apply(C_e_n(L_b, lambda_b), d_e)


def ned_to_ecef(
    d_n: np.ndarray, L_b: np.ndarray | float, lambda_b: np.ndarray | float
) -> np.ndarray:
    """Resolve local NED vector(s) (…, 3) at (L_b, lambda_b) (rad) in ECEF axes."""
    return _apply_t(C_e_n(L_b, lambda_b), d_n)


def elevation_azimuth(r_ea_e: np.ndarray, r_ej_e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Elevation and azimuth (rad, azimuth clockwise from north in [0, 2π)) of points ``r_ej_e``
    (N, 3) seen from the receiver at ``r_ea_e`` (3,), on the WGS84 ellipsoid normal."""
    L, lam, _ = ecef_to_geodetic(np.asarray(r_ea_e, dtype=np.float64))
    d = np.asarray(r_ej_e, dtype=np.float64) - np.asarray(r_ea_e, dtype=np.float64)
    enu = ecef_to_enu(d, L, lam)
    el = np.arctan2(enu[..., 2], np.hypot(enu[..., 0], enu[..., 1]))
    az = np.mod(np.arctan2(enu[..., 0], enu[..., 1]), 2.0 * np.pi)
    return el, az
