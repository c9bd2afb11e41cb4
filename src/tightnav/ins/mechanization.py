"""ECEF strapdown mechanization (the seed's section 4, Groves' ``Nav_equations_ECEF``).

One update over an IMU interval of length ``tau_i`` (s), with the angle increment
``alpha = omega_ib_b tau_i`` (rad) and the velocity increment ``upsilon = f_ib_b tau_i`` (m/s),
both resolved in FRD body axes and covering the interval that ends at the sample's time tag:

1. Earth rotation over the interval: ``alpha_ie = omega_ie tau_i``,
   ``C_Earth = [[cos a, sin a, 0], [-sin a, cos a, 0], [0, 0, 1]]``.
2. Attitude increment by Rodrigues,
   ``C_new_old = I + sin|a|/|a| [a x] + (1 - cos|a|)/|a|^2 [a x]^2`` (``I + [a x]`` when
   ``|a| <= 1e-8``), then ``C_b_e = C_Earth C_b_e(-) C_new_old`` (Groves 5.75).
3. Averaged body-to-ECEF matrix for the specific force (Groves 5.84/5.85):
   ``ave_C_b_e = C_b_e(-) (I + (1 - cos|a|)/|a|^2 [a x] + (1 - sin|a|/|a|)/|a|^2 [a x]^2)
   - 1/2 [[0, 0, alpha_ie] x] C_b_e(-)`` (``C_b_e(-) - 1/2 [..] C_b_e(-)`` when ``|a| <= 1e-8``).
4. Velocity: ``v(+) = v(-) + ave_C_b_e upsilon + tau_i (g(r(-)) - 2 Omega_ie v(-))`` with Groves'
   ``Gravity_ECEF`` (J2 + centrifugal, :func:`tightnav.earth.gravity_ecef`).
5. Position (trapezoidal): ``r(+) = r(-) + (v(-) + v(+)) tau_i / 2``.

The coefficients are the same functions as Groves' but evaluated without cancellation:
``(1 - cos x)/x^2 = (sin(x/2)/(x/2))^2 / 2`` and, below ``x = 1e-3``, the Taylor series of
``(1 - sin x / x)/x^2``. This matters for a body at rest, whose ``|alpha|`` is ~7e-7 rad at 100 Hz:
Groves' literal ``(1 - cos x)/x^2`` has a relative rounding error of ~1e-4 there, a specific-force
bias of ~1e-9 m/s^2. Groves' ``1e-8`` small-angle branches are kept as they are.

Optional coning and sculling compensation (increments only, two-sample "current + previous
interval" form of Savage / Groves section 5.5.4, exact to second order for linearly varying rates):
``alpha_c = alpha_k + 1/12 alpha_{k-1} x alpha_k`` and
``upsilon_c = upsilon_k + 1/12 (alpha_{k-1} x upsilon_k + upsilon_{k-1} x alpha_k)``; the
rotation term ``1/2 alpha x upsilon`` of the velocity increment is not added here because the
averaged matrix ``ave_C_b_e`` already contains it (and its higher orders). The previous increments
are the raw (uncorrected) ones; the first interval uses its own increments as the previous ones
(constant rates: no correction). The formula
assumes equal interval lengths; for an interval split at a GNSS epoch the parts are treated as
consecutive intervals (an approximation of the same order as the correction).

Optional ``precise`` velocity update (an extension, not in Groves' code; off in the reference
:func:`nav_equations_ecef`, on by default in the compiled API): gravity
is evaluated at the extrapolated mid-interval position ``r(-) + v(-) tau_i / 2`` and the Coriolis
term on the mean velocity, ``-Omega_ie (v(-) + v(+))`` (solved exactly, a 2x2 system). Groves'
form evaluates both at the start of the interval, which lags them by half an interval: for a
vehicle at speed ``v`` this leaves a velocity error of about ``omega_ie tau_i v`` (1.5e-5 m/s at
20 m/s and 100 Hz, ~5 mm of position after 600 s); the precise form removes it.

Implementations: :func:`nav_equations_ecef` is the plain NumPy reference (kept for tests); the
per-sample loop is compiled with Numba (``cache=True``) in :func:`integrate`, :func:`run_ins`
and the streaming :class:`Strapdown`. Numba is imported by this module only (it costs ~0.5 s);
nothing in the GNSS path imports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..constants import OMEGA_IE_RADPS, WGS84_A_M, WGS84_GM_M3PS2, WGS84_J2
from ..earth import OMEGA_IE_SKEW, gravity_ecef
from ..frames import C_e_n, ecef_to_geodetic
from ..imu.data import ImuData
from ..rotation import dcm_to_euler321, skew

__all__ = [
    "NavState",
    "Strapdown",
    "Trajectory",
    "gravity_ecef_numba",
    "integrate",
    "nav_equations_ecef",
    "run_ins",
    "split_increment",
]

#: Groves' threshold (rad) below which the attitude increment uses the first-order forms.
SMALL_ANGLE_RAD = 1e-8
#: Below this |alpha| (rad) ``(1 - sin x / x) / x^2`` comes from its Taylor series.
_TAYLOR_RAD = 1e-3


# --- NumPy reference --------------------------------------------------------------------------


def _coefficients(mag: float) -> tuple[float, float, float]:
    """``sin x / x``, ``(1 - cos x)/x^2``, ``(1 - sin x / x)/x^2`` for ``x = mag > 1e-8``."""
    s1 = math.sin(mag) / mag
    half = 0.5 * mag
    sh = math.sin(half) / half
    c1 = 0.5 * sh * sh
    if mag < _TAYLOR_RAD:
        x2 = mag * mag
        c2 = 1.0 / 6.0 - x2 / 120.0 + x2 * x2 / 5040.0
    else:
        c2 = (1.0 - s1) / (mag * mag)
    return s1, c1, c2


def nav_equations_ecef(
    tau_i: float,
    old_r_eb_e: np.ndarray,
    old_C_b_e: np.ndarray,
    old_v_eb_e: np.ndarray,
    f_ib_b: np.ndarray,
    omega_ib_b: np.ndarray,
    precise: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One ECEF mechanization step, Groves' ``Nav_equations_ECEF`` (NumPy reference).

    ``tau_i``: interval (s); ``old_r_eb_e`` (m), ``old_C_b_e``, ``old_v_eb_e`` (m/s): state at the
    start of the interval; ``f_ib_b`` (m/s^2) and ``omega_ib_b`` (rad/s): specific force and
    angular rate w.r.t. inertial space, FRD body axes, averaged over the interval.
    Returns ``(r_eb_e, v_eb_e, C_b_e)`` at the end of the interval. See the module docstring;
    ``precise=True`` is the extension described there (not in Groves' code).
    """
    old_r = np.asarray(old_r_eb_e, dtype=np.float64)
    old_C = np.asarray(old_C_b_e, dtype=np.float64)
    old_v = np.asarray(old_v_eb_e, dtype=np.float64)
    f = np.asarray(f_ib_b, dtype=np.float64)
    w = np.asarray(omega_ib_b, dtype=np.float64)

    alpha_ie = OMEGA_IE_RADPS * tau_i
    ce, se = math.cos(alpha_ie), math.sin(alpha_ie)
    C_Earth = np.array([[ce, se, 0.0], [-se, ce, 0.0], [0.0, 0.0, 1.0]])

    alpha_ib_b = w * tau_i
    mag_alpha = math.sqrt(float(alpha_ib_b @ alpha_ib_b))
    Alpha_ib_b = skew(alpha_ib_b)
    Omega_ie_tau = skew(np.array([0.0, 0.0, alpha_ie]))
    if mag_alpha > SMALL_ANGLE_RAD:
        s1, c1, c2 = _coefficients(mag_alpha)
        A2 = Alpha_ib_b @ Alpha_ib_b
        C_new_old = np.eye(3) + s1 * Alpha_ib_b + c1 * A2
        ave_C_b_e = old_C @ (np.eye(3) + c1 * Alpha_ib_b + c2 * A2) - 0.5 * Omega_ie_tau @ old_C
    else:
        C_new_old = np.eye(3) + Alpha_ib_b
        ave_C_b_e = old_C - 0.5 * Omega_ie_tau @ old_C
    C_b_e = C_Earth @ old_C @ C_new_old

    f_ib_e = ave_C_b_e @ f
    if precise:
        g = gravity_ecef(old_r + 0.5 * tau_i * old_v)
        b = old_v + tau_i * (f_ib_e + g - OMEGA_IE_SKEW @ old_v)
        v_eb_e = np.linalg.solve(np.eye(3) + tau_i * OMEGA_IE_SKEW, b)
    else:
        v_eb_e = old_v + tau_i * (f_ib_e + gravity_ecef(old_r) - 2.0 * OMEGA_IE_SKEW @ old_v)
    r_eb_e = old_r + (v_eb_e + old_v) * 0.5 * tau_i
    return r_eb_e, v_eb_e, C_b_e


# --- compiled kernels -------------------------------------------------------------------------

_GM = WGS84_GM_M3PS2
_J2_A2_15 = 1.5 * WGS84_J2 * WGS84_A_M**2
_W = OMEGA_IE_RADPS
_W2 = OMEGA_IE_RADPS**2


@njit(cache=True)
def gravity_ecef_nb(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Compiled gravity ``g_b^e`` (m/s², J2 gravitation plus centrifugal) at the ECEF
    position (x, y, z) m — the kernel of :func:`gravity_ecef` for compiled callers."""
    mag2 = x * x + y * y + z * z
    if mag2 == 0.0:
        return 0.0, 0.0, 0.0
    mag = math.sqrt(mag2)
    zs = 5.0 * z * z / mag2
    k = _J2_A2_15 / mag2
    s = -_GM / (mag2 * mag)
    gx = s * (x + k * (1.0 - zs) * x) + _W2 * x
    gy = s * (y + k * (1.0 - zs) * y) + _W2 * y
    gz = s * (z + k * (3.0 - zs) * z)
    return gx, gy, gz


@njit(cache=True)
def _gravity_many(r: np.ndarray, out: np.ndarray) -> None:
    for i in range(r.shape[0]):
        gx, gy, gz = gravity_ecef_nb(r[i, 0], r[i, 1], r[i, 2])
        out[i, 0] = gx
        out[i, 1] = gy
        out[i, 2] = gz


@njit(cache=True)
def _step_nb(
    r: np.ndarray,
    v: np.ndarray,
    C: np.ndarray,
    prev: np.ndarray,
    ax: float,
    ay: float,
    az: float,
    ux: float,
    uy: float,
    uz: float,
    tau: float,
    cs: bool,
    precise: bool,
) -> None:
    """In-place update of r (3,), v (3,), C (3, 3); ``prev`` (7,) holds the previous raw
    increments (dtheta, dvel) for coning/sculling and a "valid" flag, and is updated."""
    if cs:
        if prev[6] == 0.0:  # no previous interval: take the current one (constant rates)
            prev[0], prev[1], prev[2] = ax, ay, az
            prev[3], prev[4], prev[5] = ux, uy, uz
            prev[6] = 1.0
        pax, pay, paz = prev[0], prev[1], prev[2]
        pux, puy, puz = prev[3], prev[4], prev[5]
        prev[0], prev[1], prev[2] = ax, ay, az
        prev[3], prev[4], prev[5] = ux, uy, uz
        k = 1.0 / 12.0
        sx = k * ((pay * uz - paz * uy) + (puy * az - puz * ay))
        sy = k * ((paz * ux - pax * uz) + (puz * ax - pux * az))
        sz = k * ((pax * uy - pay * ux) + (pux * ay - puy * ax))
        cx = k * (pay * az - paz * ay)
        cy = k * (paz * ax - pax * az)
        cz = k * (pax * ay - pay * ax)
        ax += cx
        ay += cy
        az += cz
        ux += sx
        uy += sy
        uz += sz

    alpha_ie = _W * tau
    ce = math.cos(alpha_ie)
    se = math.sin(alpha_ie)

    mag2 = ax * ax + ay * ay + az * az
    mag = math.sqrt(mag2)
    # [a x]^2 = a a^T - |a|^2 I
    if mag > SMALL_ANGLE_RAD:
        s1 = math.sin(mag) / mag
        half = 0.5 * mag
        sh = math.sin(half) / half
        c1 = 0.5 * sh * sh
        if mag < _TAYLOR_RAD:
            c2 = 1.0 / 6.0 - mag2 / 120.0 + mag2 * mag2 / 5040.0
        else:
            c2 = (1.0 - s1) / mag2
        b2 = c1
        d2 = c2
    else:
        s1 = 1.0
        c1 = 0.0
        c2 = 0.0
        b2 = 0.0
        d2 = 0.0
    # C_new_old = I + s1 [a x] + c1 [a x]^2
    n00 = 1.0 + c1 * (ax * ax - mag2)
    n11 = 1.0 + c1 * (ay * ay - mag2)
    n22 = 1.0 + c1 * (az * az - mag2)
    n01 = -s1 * az + c1 * ax * ay
    n10 = s1 * az + c1 * ax * ay
    n02 = s1 * ay + c1 * ax * az
    n20 = -s1 * ay + c1 * ax * az
    n12 = -s1 * ax + c1 * ay * az
    n21 = s1 * ax + c1 * ay * az
    # M = I + b2 [a x] + d2 [a x]^2 (small-angle branch: M = I)
    m00 = 1.0 + d2 * (ax * ax - mag2)
    m11 = 1.0 + d2 * (ay * ay - mag2)
    m22 = 1.0 + d2 * (az * az - mag2)
    m01 = -b2 * az + d2 * ax * ay
    m10 = b2 * az + d2 * ax * ay
    m02 = b2 * ay + d2 * ax * az
    m20 = -b2 * ay + d2 * ax * az
    m12 = -b2 * ax + d2 * ay * az
    m21 = b2 * ax + d2 * ay * az
    # M u
    wx = m00 * ux + m01 * uy + m02 * uz
    wy = m10 * ux + m11 * uy + m12 * uz
    wz = m20 * ux + m21 * uy + m22 * uz
    # f_ib_e tau = C(-) M u - 1/2 [[0,0,alpha_ie] x] C(-) u
    o0 = C[0, 0] * ux + C[0, 1] * uy + C[0, 2] * uz
    o1 = C[1, 0] * ux + C[1, 1] * uy + C[1, 2] * uz
    fx = C[0, 0] * wx + C[0, 1] * wy + C[0, 2] * wz + 0.5 * alpha_ie * o1
    fy = C[1, 0] * wx + C[1, 1] * wy + C[1, 2] * wz - 0.5 * alpha_ie * o0
    fz = C[2, 0] * wx + C[2, 1] * wy + C[2, 2] * wz

    # attitude: C(+) = C_Earth C(-) C_new_old
    for i in range(3):
        c0 = C[i, 0]
        c1r = C[i, 1]
        c2r = C[i, 2]
        C[i, 0] = c0 * n00 + c1r * n10 + c2r * n20
        C[i, 1] = c0 * n01 + c1r * n11 + c2r * n21
        C[i, 2] = c0 * n02 + c1r * n12 + c2r * n22
    for j in range(3):
        t0 = C[0, j]
        t1 = C[1, j]
        C[0, j] = ce * t0 + se * t1
        C[1, j] = -se * t0 + ce * t1

    # velocity and position
    vx, vy, vz = v[0], v[1], v[2]
    if precise:
        # gravity at the extrapolated mid-interval position, Coriolis on the mean velocity
        gx, gy, gz = gravity_ecef_nb(
            r[0] + 0.5 * tau * vx, r[1] + 0.5 * tau * vy, r[2] + 0.5 * tau * vz
        )
        k = _W * tau
        bx = vx + fx + tau * gx + k * vy
        by = vy + fy + tau * gy - k * vx
        den = 1.0 / (1.0 + k * k)
        nvx = (bx + k * by) * den
        nvy = (by - k * bx) * den
    else:
        gx, gy, gz = gravity_ecef_nb(r[0], r[1], r[2])
        nvx = vx + fx + tau * (gx + 2.0 * _W * vy)
        nvy = vy + fy + tau * (gy - 2.0 * _W * vx)
    nvz = vz + fz + tau * gz
    r[0] += (nvx + vx) * 0.5 * tau
    r[1] += (nvy + vy) * 0.5 * tau
    r[2] += (nvz + vz) * 0.5 * tau
    v[0] = nvx
    v[1] = nvy
    v[2] = nvz


@njit(cache=True)
def integrate_increments_nb(
    r: np.ndarray,
    v: np.ndarray,
    C: np.ndarray,
    prev: np.ndarray,
    dth: np.ndarray,
    dv: np.ndarray,
    dt: np.ndarray,
    cs: bool,
    precise: bool,
    out_r: np.ndarray,
    out_v: np.ndarray,
    out_C: np.ndarray,
) -> None:
    """Compiled strapdown loop (for compiled callers such as the filter's prediction).

    Integrates the increments ``dth`` (rad), ``dv`` (m/s) over the intervals ``dt`` (s) row by
    row, updating ``r`` (m), ``v`` (m/s) and ``C`` (C_b_e) in place; ``prev``: the previous
    sample's dtheta, dvel and a valid flag (7 floats, :attr:`Strapdown.prev_increments`) for
    coning/sculling (``cs``), updated in place; ``precise``: see :func:`nav_equations_ecef`.
    Stores each end state in ``out_r``/``out_v``/``out_C`` when they have rows (else pass
    empty arrays).
    """
    store = out_r.shape[0] > 0
    for k in range(dt.shape[0]):
        _step_nb(
            r,
            v,
            C,
            prev,
            dth[k, 0],
            dth[k, 1],
            dth[k, 2],
            dv[k, 0],
            dv[k, 1],
            dv[k, 2],
            dt[k],
            cs,
            precise,
        )
        if store:
            for i in range(3):
                out_r[k, i] = r[i]
                out_v[k, i] = v[i]
                for j in range(3):
                    out_C[k, i, j] = C[i, j]


def gravity_ecef_numba(r_eb_e: np.ndarray) -> np.ndarray:
    """The compiled ``Gravity_ECEF`` used by the loop (m/s^2) at ECEF position(s) (m).

    Same model as :func:`tightnav.earth.gravity_ecef`; exposed for tests. (3,) or (N, 3).
    """
    r = np.ascontiguousarray(np.asarray(r_eb_e, dtype=np.float64))
    r2 = r.reshape(-1, 3)
    out = np.empty_like(r2)
    _gravity_many(r2, out)
    return out.reshape(r.shape)


# --- public API -------------------------------------------------------------------------------


def split_increment(
    dtheta: np.ndarray, dvel: np.ndarray, fraction: float
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Split one interval's increments at ``fraction`` (0..1) of its length, linearly.

    Returns ``((dtheta_1, dvel_1), (dtheta_2, dvel_2))`` for the first ``fraction`` and the rest of
    the interval (rad, m/s); the parts add up exactly to the inputs (``part_2 = whole - part_1``).
    Linear split = constant rates over the interval, the mechanization's own assumption.
    """
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"fraction must be in [0, 1], got {fraction}")
    a = np.asarray(dtheta, dtype=np.float64)
    u = np.asarray(dvel, dtype=np.float64)
    a1 = a * fraction
    u1 = u * fraction
    return (a1, u1), (a - a1, u - u1)


@dataclass
class NavState:
    """Navigation state: ``t_gps_s`` (s), ``r_eb_e`` (m), ``v_eb_e`` (m/s), ``C_b_e`` (3, 3)."""

    t_gps_s: float
    r_eb_e: np.ndarray
    v_eb_e: np.ndarray
    C_b_e: np.ndarray

    def __post_init__(self) -> None:
        self.t_gps_s = float(self.t_gps_s)
        self.r_eb_e = np.array(self.r_eb_e, dtype=np.float64).reshape(3)
        self.v_eb_e = np.array(self.v_eb_e, dtype=np.float64).reshape(3)
        self.C_b_e = np.array(self.C_b_e, dtype=np.float64).reshape(3, 3)


@dataclass
class Trajectory:
    """INS output: ``t_gps_s`` (M,) s, ``r_eb_e`` (M, 3) m, ``v_eb_e`` (M, 3) m/s, ``C_b_e``.

    Row 0 is the initial state; row ``k`` the state at the end of the k-th integrated interval.
    """

    t_gps_s: np.ndarray
    r_eb_e: np.ndarray
    v_eb_e: np.ndarray
    C_b_e: np.ndarray

    def geodetic(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(L_b rad, lambda_b rad, h_b m)`` of every row."""
        L, lam, h = ecef_to_geodetic(self.r_eb_e)
        return np.asarray(L), np.asarray(lam), np.asarray(h)

    def C_b_n(self) -> np.ndarray:
        """Body-to-NED matrices (M, 3, 3) at each row's own position."""
        L, lam, _ = self.geodetic()
        return C_e_n(L, lam) @ self.C_b_e

    def v_eb_n(self) -> np.ndarray:
        """Velocity resolved in local NED (M, 3) m/s."""
        L, lam, _ = self.geodetic()
        return np.einsum("nij,nj->ni", C_e_n(L, lam), self.v_eb_e)

    def rpy(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Euler 321 ``(roll, pitch, yaw)`` (rad) of the body w.r.t. local NED, per row."""
        r, p, y = dcm_to_euler321(self.C_b_n())
        return np.asarray(r), np.asarray(p), np.asarray(y)


def _increments_f64(imu: ImuData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a, u = imu.increments()
    return (
        np.ascontiguousarray(a, dtype=np.float64),
        np.ascontiguousarray(u, dtype=np.float64),
        np.ascontiguousarray(imu.dt_s, dtype=np.float64),
    )


class Strapdown:
    """Streaming strapdown integrator (compiled), for dead reckoning and for the Kalman filter.

    Holds the nominal state ``r_eb_e`` (m), ``v_eb_e`` (m/s), ``C_b_e`` at time ``t_gps_s`` and the
    previous interval's increments (for coning/sculling). ``coning_sculling`` and ``precise`` are
    the options of the module docstring (with both on, the 600 s / 100 Hz test trajectories are
    reproduced to < 0.2 mm; with Groves' plain form to 5 mm for a level turn and 8 cm with 10 deg
    roll / 5 deg pitch oscillations). Methods:

    - :meth:`step` one interval (Python call overhead ~µs; for occasional use);
    - :meth:`propagate_block` many intervals in one compiled call (final state only);
    - :meth:`propagate_to` from the current time to ``t_end`` over an :class:`ImuData`, splitting
      the samples that straddle the start or the end linearly (:func:`split_increment`), so a
      filter can stop exactly at a GNSS epoch, correct the state (:meth:`set_state`) and go on.
    """

    def __init__(
        self,
        r_eb_e: np.ndarray,
        v_eb_e: np.ndarray,
        C_b_e: np.ndarray,
        t_gps_s: float = 0.0,
        coning_sculling: bool = False,
        precise: bool = True,
    ) -> None:
        self.precise = bool(precise)
        self.r_eb_e = np.array(r_eb_e, dtype=np.float64).reshape(3)
        self.v_eb_e = np.array(v_eb_e, dtype=np.float64).reshape(3)
        self.C_b_e = np.array(C_b_e, dtype=np.float64).reshape(3, 3)
        self.t_gps_s = float(t_gps_s)
        self.coning_sculling = bool(coning_sculling)
        #: previous sample's dtheta (rad), dvel (m/s) and a valid flag, for coning/sculling
        self.prev_increments = np.zeros(7)
        self._empty3 = np.zeros((0, 3))
        self._empty33 = np.zeros((0, 3, 3))

    @property
    def state(self) -> NavState:
        """A copy of the current state."""
        return NavState(self.t_gps_s, self.r_eb_e, self.v_eb_e, self.C_b_e)

    def set_state(
        self,
        r_eb_e: np.ndarray | None = None,
        v_eb_e: np.ndarray | None = None,
        C_b_e: np.ndarray | None = None,
    ) -> None:
        """Overwrite parts of the state (e.g. after a filter correction); time is unchanged."""
        if r_eb_e is not None:
            self.r_eb_e[:] = np.asarray(r_eb_e, dtype=np.float64).reshape(3)
        if v_eb_e is not None:
            self.v_eb_e[:] = np.asarray(v_eb_e, dtype=np.float64).reshape(3)
        if C_b_e is not None:
            self.C_b_e[:] = np.asarray(C_b_e, dtype=np.float64).reshape(3, 3)

    def step(self, dtheta: np.ndarray, dvel: np.ndarray, dt: float) -> None:
        """One interval: increments ``dtheta`` (rad) and ``dvel`` (m/s) over ``dt`` (s)."""
        a = np.asarray(dtheta, dtype=np.float64)
        u = np.asarray(dvel, dtype=np.float64)
        _step_nb(
            self.r_eb_e,
            self.v_eb_e,
            self.C_b_e,
            self.prev_increments,
            float(a[0]),
            float(a[1]),
            float(a[2]),
            float(u[0]),
            float(u[1]),
            float(u[2]),
            float(dt),
            self.coning_sculling,
            self.precise,
        )
        self.t_gps_s += float(dt)

    def propagate_block(
        self,
        dtheta: np.ndarray,
        dvel: np.ndarray,
        dt: np.ndarray,
        out: Trajectory | None = None,
    ) -> None:
        """Integrate M intervals: ``dtheta`` (M, 3) rad, ``dvel`` (M, 3) m/s, ``dt`` (M,) s.

        With ``out`` (a :class:`Trajectory` whose arrays have M rows) the end state of every
        interval is written into it (its ``t_gps_s`` included).
        """
        a = np.ascontiguousarray(dtheta, dtype=np.float64).reshape(-1, 3)
        u = np.ascontiguousarray(dvel, dtype=np.float64).reshape(-1, 3)
        d = np.ascontiguousarray(dt, dtype=np.float64).reshape(-1)
        if not (a.shape[0] == u.shape[0] == d.shape[0]):
            raise ValueError("dtheta, dvel and dt must have the same number of rows")
        if out is None:
            integrate_increments_nb(
                self.r_eb_e, self.v_eb_e, self.C_b_e, self.prev_increments, a, u, d,
                self.coning_sculling, self.precise, self._empty3, self._empty3, self._empty33,
            )  # fmt: skip
        else:
            integrate_increments_nb(
                self.r_eb_e, self.v_eb_e, self.C_b_e, self.prev_increments, a, u, d,
                self.coning_sculling, self.precise, out.r_eb_e, out.v_eb_e, out.C_b_e,
            )  # fmt: skip
            out.t_gps_s[:] = self.t_gps_s + np.cumsum(d)
        self.t_gps_s += float(np.sum(d))

    def propagate_to(
        self, imu: ImuData, t_end_gps_s: float, record: bool = False
    ) -> Trajectory | None:
        """Integrate ``imu`` from the current time to ``t_end_gps_s`` (s), splitting edge samples.

        Sample k covers ``(t[k] - dt[k], t[k]]``; the part of it inside
        ``(t_gps_s, t_end_gps_s]`` is used (linear split). If the IMU data end before
        ``t_end_gps_s`` the state stops at the last covered time. With ``record`` the states at
        the end of each (partial) interval are returned (without the initial row). A current
        time before the start of the IMU data raises ValueError (nothing to integrate there).
        """
        t = imu.t_gps_s
        dtk = imu.dt_s
        t_a = self.t_gps_s
        t_b = float(t_end_gps_s)
        n = t.shape[0]
        if n and t_a < t[0] - dtk[0] - 1e-9:
            raise ValueError(
                f"state time {t_a:.6f} s is before the IMU data start {t[0] - dtk[0]:.6f} s"
            )
        i0 = int(np.searchsorted(t, t_a, side="right"))  # first sample ending after t_a
        if i0 >= n or t_b <= t_a:
            return _empty_traj() if record else None
        i1 = int(np.searchsorted(t, t_b, side="left"))  # first sample ending at/after t_b
        i1 = min(i1, n - 1)
        a_all, u_all = imu.increments()
        a = np.array(a_all[i0 : i1 + 1], dtype=np.float64)
        u = np.array(u_all[i0 : i1 + 1], dtype=np.float64)
        d = np.array(dtk[i0 : i1 + 1], dtype=np.float64)
        end = np.array(t[i0 : i1 + 1], dtype=np.float64)
        # only the first and the last sample of the block can be partial
        for j in {0, a.shape[0] - 1}:
            k = i0 + j
            s_k = t[k - 1] if k > 0 else t[k] - dtk[k]
            lo = max(s_k, t_a)
            hi = min(t[k], t_b)
            if lo > s_k or hi < t[k]:
                frac = (hi - lo) / dtk[k] if hi > lo else 0.0
                a[j] *= frac
                u[j] *= frac
                d[j] = hi - lo if hi > lo else 0.0
                end[j] = hi
        keep = d > 0.0
        if not np.all(keep):
            a, u, d, end = a[keep], u[keep], d[keep], end[keep]
        if a.shape[0] == 0:
            return _empty_traj() if record else None
        out = None
        if record:
            m = a.shape[0]
            out = Trajectory(np.empty(m), np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3, 3)))
        self.propagate_block(a, u, d, out)
        self.t_gps_s = float(end[-1])
        if out is not None:
            out.t_gps_s[:] = end
        return out


def _empty_traj() -> Trajectory:
    return Trajectory(np.empty(0), np.empty((0, 3)), np.empty((0, 3)), np.empty((0, 3, 3)))


def integrate(
    state0: NavState,
    imu: ImuData,
    coning_sculling: bool = False,
    t_end_gps_s: float | None = None,
    precise: bool = True,
) -> Trajectory:
    """Dead-reckon from ``state0`` through the IMU samples (compiled loop).

    Uses the samples (or their parts, linearly split) after ``state0.t_gps_s`` up to
    ``t_end_gps_s`` (default: the last sample). Returns a :class:`Trajectory` whose row 0 is
    ``state0`` and whose following rows are the states at the end of each interval.
    """
    sd = Strapdown(
        state0.r_eb_e, state0.v_eb_e, state0.C_b_e, state0.t_gps_s, coning_sculling, precise
    )
    t_end = float(imu.t_gps_s[-1]) if t_end_gps_s is None else float(t_end_gps_s)
    tr = sd.propagate_to(imu, t_end, record=True)
    if tr is None:  # pragma: no cover - record=True always returns a Trajectory
        tr = _empty_traj()
    return Trajectory(
        np.concatenate([[state0.t_gps_s], tr.t_gps_s]),
        np.concatenate([state0.r_eb_e[None], tr.r_eb_e]),
        np.concatenate([state0.v_eb_e[None], tr.v_eb_e]),
        np.concatenate([state0.C_b_e[None], tr.C_b_e]),
    )


def run_ins(
    imu: ImuData,
    r0_e: np.ndarray,
    v0_e: np.ndarray,
    C_b_e0: np.ndarray,
    t0_gps_s: float,
    coning_sculling: bool = False,
    t_end_gps_s: float | None = None,
    precise: bool = True,
) -> Trajectory:
    """INS-only dead reckoning (the seed's "result of only INS").

    ``r0_e`` (m), ``v0_e`` (m/s) ECEF, ``C_b_e0`` body-to-ECEF at ``t0_gps_s`` (GPS s). Returns a
    :class:`Trajectory` (``.rpy()`` gives roll/pitch/yaw w.r.t. NED, ``.geodetic()`` lat/lon/h).
    """
    return integrate(
        NavState(t0_gps_s, r0_e, v0_e, C_b_e0),
        imu,
        coning_sculling,
        t_end_gps_s=t_end_gps_s,
        precise=precise,
    )
