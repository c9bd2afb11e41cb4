"""Reference trajectories and their exact (error-free) IMU.

A :class:`Trajectory` is a set of **nodes** (time, ECEF position, velocity, acceleration,
body-to-ECEF attitude and body rate w.r.t. the Earth) and one continuous interpolant through
them that is the truth between nodes:

- position: the quintic Hermite polynomial through ``r, v, a`` at both ends of every node
  interval, so ``v = dr/dt`` and ``a = dv/dt`` hold exactly (C² position);
- attitude: ``C_b_e(t) = C_b_e[i] · exp([phi(s) x])`` with ``phi`` the cubic Hermite polynomial
  that starts at 0 with slope ``omega_eb_b[i]`` and ends at ``log(C_b_e[i]^T C_b_e[i+1])`` with
  the slope that gives ``omega_eb_b[i+1]`` (through the inverse right Jacobian), so
  ``dC_b_e/dt = C_b_e [omega_eb_b x]`` holds exactly (C¹ attitude, continuous body rate).

:func:`exact_imu` integrates the kinematic specific force and angular rate of this interpolant,

    ``omega_ib_b = omega_eb_b + C_e_b omega_ie_e``,
    ``f_ib_b = C_e_b (a_eb_e + 2 Omega_ie v_eb_e − g_b^e(r_eb_e))``

(the inverse of Groves' ECEF mechanization, with :func:`tightnav.earth.gravity_ecef`), over each
IMU interval by Gauss–Legendre quadrature on every piece between node times and IMU edges. The
increments ``dtheta = ∫ omega_ib_b dt`` and ``dvel = ∫ f_ib_b dt`` are the exact outputs of an
ideal integrating IMU (physical increments, not coning-corrected rotation vectors).

Accuracy (measured in the tests): the integrand is smooth on each piece, and 6 and 12 Gauss
points agree to 1e-18 rad and 1e-16 m/s per sample; a strapdown integrator with two-sample
coning/sculling compensation integrates 600 s of 100 Hz all-axes motion (banked circles,
figure-eights, climbs, 3/2/1.5 deg attitude wobble) back to the nodes within 0.5 mm (without
coning/sculling compensation the same record drifts by ~2.6 m: the wobble is real coning).
The instantaneous kinematics between nodes (:meth:`Trajectory.kinematics`) carry a floor of
~4e-5 m/s² of zero-mean wiggle from the 1e-9 m rounding of ECEF node positions; it averages out
of the increments.

Trajectories come from motion **segments** (:func:`build_trajectory` with :class:`Straight`,
:class:`Turn`, :class:`Climb`, :class:`Accelerate`, :class:`Stop`, :class:`Static` and an optional
attitude :class:`Wobble`) or from a **PVA file** (:func:`trajectory_from_solution`,
:func:`trajectory_from_file`: Spirent ECEF PVA, Groves motion profiles, tightnav truth CSV).

Units: SI and radians inside, GPS seconds for time; segment fields are in the units their names
say (``_deg``, ``_s``, ``_mps``). Body axes FRD; attitude w.r.t. local NED as Euler 3-2-1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..constants import OMEGA_IE_RADPS
from ..earth import gravity_ecef
from ..errors import InputFileError
from ..frames import C_e_n, ecef_to_geodetic, geodetic_to_ecef, radii_of_curvature
from ..imu.data import ImuData
from ..rotation import dcm_to_euler321, euler321_to_dcm, exp_so3, log_so3, skew

__all__ = [
    "DEFAULT_T0_GPS_S",
    "Accelerate",
    "Climb",
    "Segment",
    "Start",
    "Static",
    "Stop",
    "Straight",
    "Trajectory",
    "Turn",
    "Wobble",
    "build_trajectory",
    "exact_imu",
    "figure_eight",
    "read_groves_profile",
    "trajectory_from_file",
    "trajectory_from_solution",
]

#: Default start time: GPS week 2300, TOW 0 (2024-02-11 00:00:00 GPS), in GPS seconds.
DEFAULT_T0_GPS_S = 2300 * 604800.0

_OMEGA_IE_E = np.array([0.0, 0.0, OMEGA_IE_RADPS])


# --- SO(3) helpers (right Jacobian) ---------------------------------------------------------------


def _jr(phi: np.ndarray) -> np.ndarray:
    """Right Jacobian ``J_r(phi)`` (..., 3, 3): ``d/dt exp(phi) = exp(phi) [(J_r phi_dot) x]``."""
    th2 = np.einsum("...i,...i->...", phi, phi)
    th = np.sqrt(th2)
    small = th < 1e-4
    ts = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0 + th2 * th2 / 720.0, (1.0 - np.cos(ts)) / ts**2)
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0 + th2 * th2 / 5040.0, (ts - np.sin(ts)) / ts**3)
    K = skew(phi)
    return np.eye(3) - a[..., None, None] * K + b[..., None, None] * (K @ K)


def _jr_inv(phi: np.ndarray) -> np.ndarray:
    """Inverse right Jacobian (..., 3, 3), valid for ``|phi| < 2 pi``."""
    th2 = np.einsum("...i,...i->...", phi, phi)
    th = np.sqrt(th2)
    small = th < 1e-4
    ts = np.where(small, 1.0, th)
    c = np.where(
        small,
        1.0 / 12.0 + th2 / 720.0 + th2 * th2 / 30240.0,
        1.0 / ts**2 - (1.0 + np.cos(ts)) / (2.0 * ts * np.sin(ts)),
    )
    K = skew(phi)
    return np.eye(3) + 0.5 * K + c[..., None, None] * (K @ K)


def _matvec(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", M, v)


def _matTvec(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...ji,...j->...i", M, v)


# --- the trajectory type --------------------------------------------------------------------------


@dataclass
class Trajectory:
    """Truth trajectory: nodes plus the Hermite interpolant between them (module docstring)."""

    t_gps_s: np.ndarray  #: (N,) node times, GPS seconds (rounded to ~0.2 µs by float64)
    r_eb_e: np.ndarray  #: (N, 3) ECEF position (m)
    v_eb_e: np.ndarray  #: (N, 3) ECEF velocity (m/s)
    a_eb_e: np.ndarray  #: (N, 3) ECEF acceleration dv_eb_e/dt (m/s²)
    C_b_e: np.ndarray  #: (N, 3, 3) body (FRD) to ECEF DCM
    omega_eb_b: np.ndarray  #: (N, 3) body angular rate w.r.t. ECEF, body axes (rad/s)
    meta: dict[str, str] = field(default_factory=dict)
    #: (N,) exact node times in seconds since the first node (default ``t_gps_s − t_gps_s[0]``).
    #: The interpolant uses these: absolute GPS seconds near 1.4e9 s carry ±0.12 µs of rounding,
    #: which at 25 m/s is 3 µm of position and would put 0.3 m/s² wiggles into the acceleration
    #: between 100 Hz nodes if the states were computed at the exact times.
    t_rel_s: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.t_gps_s = np.asarray(self.t_gps_s, dtype=np.float64)
        n = self.t_gps_s.shape[0]
        if n < 2:
            raise ValueError("a Trajectory needs at least two nodes")
        if self.t_rel_s is None:
            self.t_rel_s = self.t_gps_s - self.t_gps_s[0]
        self.t_rel_s = np.asarray(self.t_rel_s, dtype=np.float64)
        if self.t_rel_s.shape != (n,) or self.t_rel_s[0] != 0.0:
            raise ValueError("Trajectory.t_rel_s: shape (N,) starting at 0 expected")
        if not np.all(np.diff(self.t_rel_s) > 0.0):
            raise ValueError("Trajectory node times must be strictly increasing")
        for name, shape in (
            ("r_eb_e", (n, 3)),
            ("v_eb_e", (n, 3)),
            ("a_eb_e", (n, 3)),
            ("C_b_e", (n, 3, 3)),
            ("omega_eb_b", (n, 3)),
        ):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != shape:
                raise ValueError(f"Trajectory.{name}: shape {a.shape}, expected {shape}")
            setattr(self, name, a)
        self._coef: tuple[np.ndarray, ...] | None = None

    # -- basic properties --

    @property
    def n(self) -> int:
        """Number of nodes."""
        return int(self.t_gps_s.shape[0])

    @property
    def duration_s(self) -> float:
        """Time from the first to the last node (s)."""
        return float(self.t_rel_s[-1])

    def llh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Latitude, longitude (rad) and ellipsoidal height (m) at the nodes."""
        L, lam, h = ecef_to_geodetic(self.r_eb_e)
        return np.asarray(L), np.asarray(lam), np.asarray(h)

    def C_b_n(self) -> np.ndarray:
        """(N, 3, 3) body-to-local-NED DCM at the nodes."""
        L, lam, _ = self.llh()
        return C_e_n(L, lam) @ self.C_b_e

    def rpy_rad(self) -> np.ndarray:
        """(N, 3) roll, pitch, yaw (Euler 3-2-1 w.r.t. local NED, rad) at the nodes."""
        r, p, y = dcm_to_euler321(self.C_b_n())
        return np.stack([r, p, y], axis=-1)

    def v_eb_n(self) -> np.ndarray:
        """(N, 3) NED velocity (m/s) at the nodes."""
        L, lam, _ = self.llh()
        return _matvec(C_e_n(L, lam), self.v_eb_e)

    # -- interpolation --

    def _coefficients(self) -> tuple[np.ndarray, ...]:
        if self._coef is None:
            h = np.diff(self.t_rel_s)[:, None]
            dP = self.r_eb_e[1:] - self.r_eb_e[:-1]
            V0 = h * self.v_eb_e[:-1]
            V1 = h * self.v_eb_e[1:]
            A0 = h * h * self.a_eb_e[:-1]
            A1 = h * h * self.a_eb_e[1:]
            c3 = 10.0 * dP - 6.0 * V0 - 4.0 * V1 - 1.5 * A0 + 0.5 * A1
            c4 = -15.0 * dP + 8.0 * V0 + 7.0 * V1 + 1.5 * A0 - A1
            c5 = 6.0 * dP - 3.0 * V0 - 3.0 * V1 - 0.5 * A0 + 0.5 * A1
            Phi = log_so3(np.swapaxes(self.C_b_e[:-1], -1, -2) @ self.C_b_e[1:])
            W0 = h * self.omega_eb_b[:-1]
            W1 = h * _matvec(_jr_inv(Phi), self.omega_eb_b[1:])
            self._coef = (V0, 0.5 * A0, c3, c4, c5, Phi, W0, W1)
        return self._coef

    def evaluate(
        self, t_gps_s: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Interpolant at times ``t_gps_s`` (M,) within the node span.

        Returns ``(r_eb_e (M,3) m, v_eb_e (M,3) m/s, a_eb_e (M,3) m/s², C_b_e (M,3,3),
        omega_eb_b (M,3) rad/s)``; exact at the nodes. Absolute GPS seconds carry ~0.2 µs of
        rounding; :meth:`evaluate_rel` takes times relative to the first node instead.
        """
        t = np.atleast_1d(np.asarray(t_gps_s, dtype=np.float64))
        return self.evaluate_rel(t - self.t_gps_s[0])

    def evaluate_rel(
        self, tau_s: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`evaluate`, with times ``tau_s`` in seconds since the first node."""
        t = np.atleast_1d(np.asarray(tau_s, dtype=np.float64))
        tn = self.t_rel_s
        tol = 1e-9 * max(1.0, tn[-1])
        if t.size and (t.min() < -tol or t.max() > tn[-1] + tol):
            raise ValueError("evaluate: time outside the trajectory's span")
        i = np.clip(np.searchsorted(tn, t, side="right") - 1, 0, self.n - 2)
        h = tn[i + 1] - tn[i]
        s = ((t - tn[i]) / h)[:, None]
        V0, A0h, c3, c4, c5, Phi, W0, W1 = self._coefficients()
        V0, A0h, c3, c4, c5 = V0[i], A0h[i], c3[i], c4[i], c5[i]
        hh = h[:, None]
        dr = s * (V0 + s * (A0h + s * (c3 + s * (c4 + s * c5))))
        r = self.r_eb_e[i] + dr
        v = (V0 + s * (2.0 * A0h + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))) / hh
        a = (2.0 * A0h + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))) / (hh * hh)
        s2, s3 = s * s, s * s * s
        phi = (s3 - 2.0 * s2 + s) * W0[i] + (-2.0 * s3 + 3.0 * s2) * Phi[i] + (s3 - s2) * W1[i]
        dphi = (3.0 * s2 - 4.0 * s + 1.0) * W0[i] + (6.0 * s - 6.0 * s2) * Phi[i]
        dphi += (3.0 * s2 - 2.0 * s) * W1[i]
        C = self.C_b_e[i] @ exp_so3(phi)
        w = _matvec(_jr(phi), dphi) / hh
        return r, v, a, C, w

    def resample(self, t_rel_s: np.ndarray) -> Trajectory:
        """A new trajectory with nodes at ``t_rel_s`` (s since the first node, starting at 0)
        taken from this interpolant.

        The new interpolant equals this one at the new nodes; between them the position is the
        same where the new nodes subdivide the old ones, the attitude differs at the 1e-12 rad
        level. Generate the IMU from the original trajectory for exactness.
        """
        tau = np.asarray(t_rel_s, dtype=np.float64)
        r, v, a, C, w = self.evaluate_rel(tau)
        t = self.t_gps_s[0] + tau
        return Trajectory(t, r, v, a, C, w, dict(self.meta), t_rel_s=tau)

    def kinematics(
        self, t_gps_s: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Instantaneous ``(f_ib_b (M,3) m/s², omega_ib_b (M,3) rad/s, r_eb_e, C_b_e)`` at times.

        ``f_ib_b = C_e_b (a + 2 Omega_ie v − g(r))``, ``omega_ib_b = omega_eb_b + C_e_b omega_ie``.
        """
        t = np.atleast_1d(np.asarray(t_gps_s, dtype=np.float64))
        return self.kinematics_rel(t - self.t_gps_s[0])

    def kinematics_rel(
        self, tau_s: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`kinematics`, with times in seconds since the first node."""
        r, v, a, C, w = self.evaluate_rel(tau_s)
        cor = 2.0 * np.cross(_OMEGA_IE_E, v)
        f = _matTvec(C, a + cor - gravity_ecef(r))
        om = w + _matTvec(C, np.broadcast_to(_OMEGA_IE_E, v.shape))
        return f, om, r, C

    def to_solution(self, mode: str = "truth", index: np.ndarray | slice | None = None) -> object:
        """The nodes (or ``index`` of them) as a :class:`tightnav.io.solution.Solution` with
        attitude (``rpy_rad``), ``mode`` for every row and ``num_sats`` −1."""
        from ..io.solution import Solution
        from ..time import SECONDS_PER_WEEK

        sel = slice(None) if index is None else index
        t = self.t_gps_s[sel]
        week = np.floor(t / SECONDS_PER_WEEK).astype(np.int64)
        tow = t - week * SECONDS_PER_WEEK
        n = t.shape[0]
        return Solution(
            gps_week=week,
            gps_tow_s=tow,
            r_eb_e=self.r_eb_e[sel],
            v_eb_e=self.v_eb_e[sel],
            num_sats=np.full(n, -1),
            mode=mode,
            rpy_rad=self.rpy_rad()[sel],
            meta=dict(self.meta),
        )


# --- exact IMU ------------------------------------------------------------------------------------


def exact_imu(
    traj: Trajectory,
    rate_hz: float,
    n_gauss: int = 6,
    t_start_gps_s: float | None = None,
) -> ImuData:
    """Error-free IMU increments of ``traj`` at ``rate_hz`` (FRD body axes, SI units).

    Sample ``k`` has time tag ``t0 + k / rate_hz`` (``k = 1, 2, …`` while within the trajectory;
    ``t0`` = ``t_start_gps_s`` or the first node) and holds the exact integrals
    ``dtheta = ∫ omega_ib_b dt`` (rad) and ``dvel = ∫ f_ib_b dt`` (m/s) over ``(t[k-1], t[k]]``,
    computed with ``n_gauss``-point Gauss–Legendre quadrature on every piece between node
    times and IMU edges (see the module docstring for the accuracy). A strapdown integrator
    started from the truth at ``t0`` should reproduce the trajectory.
    Returns :class:`ImuData` stored as increments with ``nominal_dt_s = 1 / rate_hz``.
    """
    if rate_hz <= 0.0:
        raise ValueError("rate_hz must be positive")
    dt = 1.0 / rate_hz
    tn = traj.t_rel_s  # exact relative node times
    off = 0.0 if t_start_gps_s is None else float(t_start_gps_s) - float(traj.t_gps_s[0])
    n = int(np.floor((tn[-1] - off) / dt + 1e-6))
    if n < 1 or off < 0.0:
        raise ValueError("trajectory shorter than one IMU interval (or start outside it)")
    edges = off + dt * np.arange(n + 1)  # relative IMU edges
    tol = 1e-7 * dt
    inner = tn[(tn > edges[0] + tol) & (tn < edges[-1] - tol)]
    # drop node times that coincide with an IMU edge (no tiny pieces)
    k = np.clip(np.searchsorted(edges, inner), 1, n)
    near = np.minimum(np.abs(inner - edges[k]), np.abs(inner - edges[k - 1])) < tol
    bp = np.union1d(edges, inner[~near])
    a, b = bp[:-1], bp[1:]
    x, wq = np.polynomial.legendre.leggauss(n_gauss)
    half = 0.5 * (b - a)
    tq = (0.5 * (a + b))[:, None] + half[:, None] * x[None, :]
    f, om, _, _ = traj.kinematics_rel(tq.ravel())
    w_all = (half[:, None] * wq[None, :]).ravel()[:, None]
    piece_dv = (f * w_all).reshape(-1, n_gauss, 3).sum(axis=1)
    piece_dth = (om * w_all).reshape(-1, n_gauss, 3).sum(axis=1)
    owner = np.searchsorted(edges, 0.5 * (a + b)) - 1
    dvel = np.zeros((n, 3))
    dth = np.zeros((n, 3))
    np.add.at(dvel, owner, piece_dv)
    np.add.at(dth, owner, piece_dth)
    meta = {"source": "tightnav.sim.exact_imu", "rate_hz": repr(float(rate_hz))}
    t_tags = traj.t_gps_s[0] + edges[1:]
    return ImuData(t_tags, dtheta_rad=dth, dvel_mps=dvel, nominal_dt_s=dt, meta=meta)


# --- segment profiles -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Start:
    """Initial state of a segment-built trajectory (datasheet/I-O units)."""

    lat_deg: float
    lon_deg: float
    height_m: float
    heading_deg: float = 0.0  #: initial heading (yaw) from north towards east
    speed_mps: float = 0.0  #: initial ground speed along the heading
    t_gps_s: float = DEFAULT_T0_GPS_S  #: time of the first node (GPS seconds)


@dataclass(frozen=True)
class Straight:
    """Constant speed, heading and level flight for ``duration_s``."""

    duration_s: float


@dataclass(frozen=True)
class Static:
    """At rest (speed must already be zero) for ``duration_s``."""

    duration_s: float


@dataclass(frozen=True)
class Turn:
    """Heading change ``angle_deg`` (positive = to the right, clockwise seen from above).

    The yaw rate ramps up smoothly over ``ramp_s`` (C² smootherstep), stays constant, and ramps
    down; the roll follows the yaw-rate profile up to ``bank_deg`` (positive = right wing down).
    ``ramp_s`` None means ``min(2 s, duration/4)``.
    """

    duration_s: float
    angle_deg: float
    bank_deg: float = 0.0
    ramp_s: float | None = None


@dataclass(frozen=True)
class Climb:
    """Climb (or descent, negative) with flight-path angle rising to ``angle_deg`` and back to 0.

    The body pitch equals the flight-path angle; ramps as in :class:`Turn`.
    """

    duration_s: float
    angle_deg: float
    ramp_s: float | None = None


@dataclass(frozen=True)
class Accelerate:
    """Change of speed by ``delta_speed_mps`` (negative = decelerate), jerk-limited ramps."""

    duration_s: float
    delta_speed_mps: float
    ramp_s: float | None = None


@dataclass(frozen=True)
class Stop:
    """Decelerate to zero speed over ``duration_s`` (jerk-limited)."""

    duration_s: float
    ramp_s: float | None = None


Segment = Straight | Static | Turn | Climb | Accelerate | Stop


@dataclass(frozen=True)
class Wobble:
    """Sinusoidal attitude motion added to roll, pitch and yaw over the whole trajectory.

    ``angle = amplitude · sin(2 pi t / period + phase) · envelope(t)``, with an envelope that
    rises smoothly from 0 over ``ramp_s`` after the start and falls to 0 over ``ramp_s`` before
    the end (t from the start). A zero amplitude switches an axis off.
    """

    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    roll_period_s: float = 7.0
    pitch_period_s: float = 11.0
    yaw_period_s: float = 13.0
    roll_phase_deg: float = 0.0
    pitch_phase_deg: float = 90.0
    yaw_phase_deg: float = 0.0
    ramp_s: float = 5.0


def _smoother(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smootherstep S(x) = 6x⁵ − 15x⁴ + 10x³, S', and ∫_0^x S, for x in [0, 1]."""
    x2 = x * x
    S = x2 * x * (10.0 + x * (-15.0 + 6.0 * x))
    dS = 30.0 * x2 * (1.0 - x) ** 2
    IS = x2 * x2 * (2.5 + x * (-3.0 + x))
    return S, dS, IS


def _plateau(tau: np.ndarray, T: float, ramp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Window w(tau) on [0, T]: 0 → 1 over ``ramp``, 1, 1 → 0 over the last ``ramp``.

    Returns ``(w, dw/dtau, ∫_0^tau w)``; ``∫_0^T w = T − ramp``.
    """
    w = np.ones_like(tau)
    dw = np.zeros_like(tau)
    W = 0.5 * ramp + (tau - ramp)
    up = tau < ramp
    if np.any(up):
        S, dS, IS = _smoother(tau[up] / ramp)
        w[up], dw[up], W[up] = S, dS / ramp, ramp * IS
    dn = tau > T - ramp
    if np.any(dn):
        u = (T - tau[dn]) / ramp
        S, dS, IS = _smoother(u)
        w[dn], dw[dn], W[dn] = S, -dS / ramp, (T - ramp) - ramp * IS
    return w, dw, W


def _ramp_of(seg: Turn | Climb | Accelerate | Stop) -> float:
    r = seg.ramp_s if seg.ramp_s is not None else min(2.0, seg.duration_s / 4.0)
    if not 0.0 < r <= 0.5 * seg.duration_s:
        raise ValueError(f"{type(seg).__name__}: ramp_s must be in (0, duration_s/2]")
    return r


def _profiles(segments: Sequence[Segment], start: Start, tau: np.ndarray) -> dict[str, np.ndarray]:
    """Speed, heading, path angle and bank (and their rates) at times ``tau`` (s from start)."""
    out = {
        k: np.zeros_like(tau) for k in ("s", "ds", "psi", "dpsi", "gam", "dgam", "bank", "dbank")
    }
    spd = float(start.speed_mps)
    psi = np.deg2rad(start.heading_deg)
    t_a = 0.0
    out["s"][:] = spd
    out["psi"][:] = psi
    for seg in segments:
        T = float(seg.duration_s)
        if not T > 0.0:
            raise ValueError(f"{type(seg).__name__}: duration_s must be positive")
        m = tau >= t_a
        if isinstance(seg, Static) and abs(spd) > 1e-12:
            raise ValueError("Static segment needs zero speed (add a Stop first)")
        if isinstance(seg, Turn | Climb | Accelerate | Stop):
            ramp = _ramp_of(seg)
            tl = np.clip(tau[m] - t_a, 0.0, T)
            w, dw, W = _plateau(tl, T, ramp)
            inside = (tau[m] - t_a) <= T
            if isinstance(seg, Turn):
                d = np.deg2rad(seg.angle_deg)
                R = d / (T - ramp)
                out["psi"][m] = psi + R * W
                out["dpsi"][m] = np.where(inside, R * w, 0.0)
                bank = np.deg2rad(seg.bank_deg)
                out["bank"][m] = np.where(inside, bank * w, 0.0)
                out["dbank"][m] = np.where(inside, bank * dw, 0.0)
                psi += d
            elif isinstance(seg, Climb):
                g = np.deg2rad(seg.angle_deg)
                out["gam"][m] = np.where(inside, g * w, 0.0)
                out["dgam"][m] = np.where(inside, g * dw, 0.0)
            else:
                dv = seg.delta_speed_mps if isinstance(seg, Accelerate) else -spd
                A = dv / (T - ramp)
                out["s"][m] = spd + A * W
                out["ds"][m] = np.where(inside, A * w, 0.0)
                spd += dv
                if spd < -1e-9:
                    raise ValueError("Accelerate: speed would become negative")
                if abs(spd) < 1e-12:
                    spd = 0.0
        t_a += T
    return out


def _wobble(wob: Wobble | None, tau: np.ndarray, total: float) -> np.ndarray:
    """(M, 2, 3): wobble angles (roll, pitch, yaw) and their rates (rad, rad/s)."""
    out = np.zeros((tau.shape[0], 2, 3))
    if wob is None:
        return out
    ramp = min(wob.ramp_s, 0.5 * total)
    env, denv, _ = _plateau(np.clip(tau, 0.0, total), total, ramp)
    axes = (
        (wob.roll_deg, wob.roll_period_s, wob.roll_phase_deg),
        (wob.pitch_deg, wob.pitch_period_s, wob.pitch_phase_deg),
        (wob.yaw_deg, wob.yaw_period_s, wob.yaw_phase_deg),
    )
    for j, (amp_deg, per, ph_deg) in enumerate(axes):
        if amp_deg == 0.0:
            continue
        amp, om = np.deg2rad(amp_deg), 2.0 * np.pi / per
        arg = om * tau + np.deg2rad(ph_deg)
        out[:, 0, j] = amp * np.sin(arg) * env
        out[:, 1, j] = amp * (om * np.cos(arg) * env + np.sin(arg) * denv)
    return out


def _omega_nb_b(
    roll: np.ndarray,
    pitch: np.ndarray,
    droll: np.ndarray,
    dpitch: np.ndarray,
    dyaw: np.ndarray,
) -> np.ndarray:
    """Body rate w.r.t. NED in body axes from Euler 3-2-1 angles and rates (rad/s)."""
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    return np.stack(
        [
            droll - dyaw * sp,
            dpitch * cr + dyaw * sr * cp,
            -dpitch * sr + dyaw * cr * cp,
        ],
        axis=-1,
    )


def build_trajectory(
    segments: Sequence[Segment],
    start: Start,
    rate_hz: float = 100.0,
    wobble: Wobble | None = None,
    picard_iterations: int = 6,
) -> Trajectory:
    """Trajectory from motion segments, with nodes at ``rate_hz`` (Hz) from ``start.t_gps_s``.

    Speed ``s``, heading ``psi``, flight-path angle ``gamma`` and bank follow the segments
    analytically (smooth ramps); the NED velocity is
    ``s [cos gamma cos psi, cos gamma sin psi, −sin gamma]`` and the attitude is
    ``C_b_n = euler321(bank + wobble_roll, gamma + wobble_pitch, psi + wobble_yaw)``. Latitude,
    longitude and height are integrated on the WGS84 ellipsoid (Simpson's rule per node
    interval, Picard iterations for the dependence on latitude and height); node velocity,
    acceleration (``C_n_e (dv_n/dt + omega_en_n x v_n)``) and body rate
    (``omega_nb_b + C_n_b omega_en_n``) are evaluated analytically at the node positions.
    """
    if not segments:
        raise ValueError("build_trajectory: no segments")
    total = float(sum(s.duration_s for s in segments))
    dt = 1.0 / rate_hz
    n_int = int(round(total / dt))
    if n_int < 1 or abs(n_int * dt - total) > 1e-6 * dt:
        raise ValueError("total duration must be a whole number of node intervals (1/rate_hz)")
    # fine grid: nodes and interval mid-points
    tau = np.arange(2 * n_int + 1) * (0.5 * dt)
    P = _profiles(segments, start, tau)
    wob = _wobble(wobble, tau, total)
    s, psi, gam = P["s"], P["psi"], P["gam"]
    cg, sg, cps, sps = np.cos(gam), np.sin(gam), np.cos(psi), np.sin(psi)
    v_n = np.stack([s * cg * cps, s * cg * sps, -s * sg], axis=-1)
    dv_n = np.stack(
        [
            P["ds"] * cg * cps - s * sg * P["dgam"] * cps - s * cg * sps * P["dpsi"],
            P["ds"] * cg * sps - s * sg * P["dgam"] * sps + s * cg * cps * P["dpsi"],
            -P["ds"] * sg - s * cg * P["dgam"],
        ],
        axis=-1,
    )

    def cumulative(f: np.ndarray, y0: float) -> np.ndarray:
        """Integral of f on the fine grid: Simpson at nodes, quadratic rule at mid-points."""
        f0, fm, f1 = f[0:-1:2], f[1::2], f[2::2]
        inc = dt / 6.0 * (f0 + 4.0 * fm + f1)
        y_nodes = y0 + np.concatenate([[0.0], np.cumsum(inc)])
        y = np.empty_like(f)
        y[0::2] = y_nodes
        y[1::2] = y_nodes[:-1] + dt / 24.0 * (5.0 * f0 + 8.0 * fm - f1)
        return y

    L0, lam0 = np.deg2rad(start.lat_deg), np.deg2rad(start.lon_deg)
    hgt = cumulative(-v_n[:, 2], float(start.height_m))
    L = np.full_like(tau, L0)
    lam = np.full_like(tau, lam0)
    for _ in range(picard_iterations):
        R_N, R_E = radii_of_curvature(L)
        dL = v_n[:, 0] / (R_N + hgt)
        dlam = v_n[:, 1] / ((R_E + hgt) * np.cos(L))
        L = cumulative(dL, L0)
        lam = cumulative(dlam, lam0)
    R_N, R_E = radii_of_curvature(L)
    dL = v_n[:, 0] / (R_N + hgt)
    dlam = v_n[:, 1] / ((R_E + hgt) * np.cos(L))
    sel = slice(0, None, 2)  # nodes
    L, lam, hgt, v_n, dv_n = L[sel], lam[sel], hgt[sel], v_n[sel], dv_n[sel]
    dL, dlam, wob, P = dL[sel], dlam[sel], wob[sel], {k: v[sel] for k, v in P.items()}
    w_en_n = np.stack([dlam * np.cos(L), -dL, -dlam * np.sin(L)], axis=-1)
    C_n_e = np.swapaxes(C_e_n(L, lam), -1, -2)
    r = geodetic_to_ecef(L, lam, hgt)
    v = _matvec(C_n_e, v_n)
    a = _matvec(C_n_e, dv_n + np.cross(w_en_n, v_n))
    roll = P["bank"] + wob[:, 0, 0]
    pitch = P["gam"] + wob[:, 0, 1]
    yaw = P["psi"] + wob[:, 0, 2]
    droll = P["dbank"] + wob[:, 1, 0]
    dpitch = P["dgam"] + wob[:, 1, 1]
    dyaw = P["dpsi"] + wob[:, 1, 2]
    C_b_n = euler321_to_dcm(roll, pitch, yaw)
    w_nb_b = _omega_nb_b(roll, pitch, droll, dpitch, dyaw)
    w_eb_b = w_nb_b + _matTvec(C_b_n, w_en_n)
    t = start.t_gps_s + tau[sel]
    t_rel = tau[sel] - tau[0]
    meta = {"source": "tightnav.sim.build_trajectory", "node_rate_hz": repr(float(rate_hz))}
    return Trajectory(t, r, v, a, C_n_e @ C_b_n, w_eb_b, meta, t_rel_s=t_rel)


def figure_eight(
    loop_s: float = 60.0, bank_deg: float = 15.0, ramp_s: float = 3.0
) -> list[Segment]:
    """Segments of one figure-eight: a full right-hand loop then a full left-hand loop."""
    return [
        Turn(loop_s, 360.0, bank_deg=bank_deg, ramp_s=ramp_s),
        Turn(loop_s, -360.0, bank_deg=-bank_deg, ramp_s=ramp_s),
    ]


# --- trajectories from PVA files ------------------------------------------------------------------


def _node_rates(C: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Body rates (rad/s) at attitude nodes: the time-weighted mean of the backward and forward
    rotation vectors over their intervals (exact for a constant rate), one-sided at the ends."""
    rel = log_so3(np.swapaxes(C[:-1], -1, -2) @ C[1:])  # (N-1, 3), same in both frames
    h = np.diff(t)[:, None]
    rate = rel / h
    w = np.empty((C.shape[0], 3))
    w[0], w[-1] = rate[0], rate[-1]
    hb, hf = h[:-1], h[1:]
    w[1:-1] = (hf * rate[:-1] + hb * rate[1:]) / (hb + hf)
    return w


def trajectory_from_solution(
    sol: object,
    t_rel_s: np.ndarray | None = None,
    position_knot_spacing_s: float | None = 10.0,
) -> Trajectory:
    """Trajectory through a truth :class:`tightnav.io.solution.Solution` with velocity and
    attitude (``v_eb_e``, ``rpy_rad`` w.r.t. local NED).

    The ECEF velocity is interpolated by a C² cubic spline (not-a-knot) whose derivative is the
    acceleration; the position is the start position plus the spline's exact integral, so
    ``v = dr/dt`` holds exactly. Files whose velocities are rounded or not exactly the
    derivative of their positions (Spirent: 1e-4 m/s, ~1 cm of drift over 600 s) would then
    drift from the file positions, so a smooth correction (least-squares cubic spline with knots
    every ``position_knot_spacing_s``; None switches it off) of the position residual is added
    to position, velocity and acceleration alike. ``meta`` records the largest position
    residual before and after (``max_position_residual_raw_m``, ``max_position_residual_m``)
    and the largest velocity change (``max_velocity_correction_mps``).
    Attitude nodes are the file's; body rates at them are centred rotation-vector differences.
    Nodes are the file's epochs, or ``t_rel_s`` (seconds since the first epoch, inside the
    file's span; the attitude is then resampled from the file-rate SO(3) Hermite interpolant).
    Relative times come from week and time-of-week differences, so they are exact.
    """
    from scipy.interpolate import CubicSpline

    from ..time import SECONDS_PER_WEEK

    week = np.asarray(sol.gps_week, dtype=np.int64)
    tow = np.asarray(sol.gps_tow_s, dtype=np.float64)
    t_file = week * SECONDS_PER_WEEK + tow
    rel_file = (week - week[0]) * SECONDS_PER_WEEK + (tow - tow[0])
    if sol.v_eb_e is None or sol.rpy_rad is None:
        raise ValueError("trajectory_from_solution needs velocity and attitude")
    keep = np.concatenate([[True], np.diff(rel_file) > 0.0])
    t_file = t_file[keep]
    rel_file = rel_file[keep]
    r_file = np.asarray(sol.r_eb_e)[keep]
    v_file = np.asarray(sol.v_eb_e)[keep]
    rpy = np.asarray(sol.rpy_rad)[keep]
    tr = rel_file
    spl = CubicSpline(tr, v_file, axis=0, bc_type="not-a-knot")
    pos = spl.antiderivative()
    r_int = r_file[0] + pos(tr)
    raw = float(np.max(np.linalg.norm(r_int - r_file, axis=1)))
    corr = None
    if position_knot_spacing_s is not None and tr[-1] > 2.0 * position_knot_spacing_s:
        from scipy.interpolate import make_lsq_spline

        nk = int(np.floor(tr[-1] / position_knot_spacing_s))
        inner = np.linspace(0.0, tr[-1], nk + 1)[1:-1]
        knots = np.concatenate([[0.0] * 4, inner, [tr[-1]] * 4])
        corr = make_lsq_spline(tr, r_file - r_int, knots, k=3, axis=0)

    def path(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r, v, a = r_file[0] + pos(tt), spl(tt), spl(tt, 1)
        if corr is not None:
            r, v, a = r + corr(tt), v + corr(tt, 1), a + corr(tt, 2)
        return r, v, a

    r_n, v_n, a_n = path(tr)
    resid = float(np.max(np.linalg.norm(r_n - r_file, axis=1)))
    dv_max = 0.0 if corr is None else float(np.max(np.abs(corr(tr, 1))))
    L, lam, _ = ecef_to_geodetic(r_file)
    C_be_file = np.swapaxes(C_e_n(L, lam), -1, -2) @ euler321_to_dcm(
        rpy[:, 0], rpy[:, 1], rpy[:, 2]
    )
    w_file = _node_rates(C_be_file, tr)
    meta = {
        "source": "tightnav.sim.trajectory_from_solution",
        "max_position_residual_raw_m": f"{raw:.6f}",
        "max_position_residual_m": f"{resid:.6f}",
        "max_velocity_correction_mps": f"{dv_max:.3e}",
    }
    meta.update({k: str(v) for k, v in getattr(sol, "meta", {}).items() if k == "source_file"})
    base = Trajectory(t_file, r_n, v_n, a_n, C_be_file, w_file, meta, t_rel_s=tr)
    if t_rel_s is None:
        return base
    tt = np.asarray(t_rel_s, dtype=np.float64)
    _, _, _, C, w = base.evaluate_rel(tt)
    return Trajectory(t_file[0] + tt, *path(tt), C, w, meta, t_rel_s=tt)


def read_groves_profile(path: str | Path, t0_gps_s: float = DEFAULT_T0_GPS_S) -> object:
    """Read a Groves motion-profile CSV (no header; time s, lat/lon deg, h m, v_N/v_E/v_D m/s,
    roll/pitch/yaw deg) into a :class:`tightnav.io.solution.Solution` (mode ``truth``).

    Profile time 0 is placed at ``t0_gps_s``. Bad rows raise :class:`InputFileError` with the
    line number.
    """
    from ..io.solution import Solution
    from ..time import SECONDS_PER_WEEK

    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise InputFileError(p, f"cannot read: {e.strerror or e}") from None
    rows = []
    for i, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        parts = s.split(",")
        if len(parts) != 10:
            raise InputFileError(p, f"expected 10 comma-separated fields, found {len(parts)}", i)
        try:
            rows.append([float(x) for x in parts])
        except ValueError:
            raise InputFileError(p, "non-numeric field", i) from None
    if len(rows) < 2:
        raise InputFileError(p, "fewer than two profile rows")
    a = np.array(rows)
    L, lam = np.deg2rad(a[:, 1]), np.deg2rad(a[:, 2])
    r = geodetic_to_ecef(L, lam, a[:, 3])
    v = _matTvec(C_e_n(L, lam), a[:, 4:7])
    week0 = math.floor(t0_gps_s / SECONDS_PER_WEEK)
    tow = (t0_gps_s - week0 * SECONDS_PER_WEEK) + a[:, 0]  # small numbers: exact differences
    wk = np.floor(tow / SECONDS_PER_WEEK).astype(np.int64)
    return Solution(
        gps_week=week0 + wk,
        gps_tow_s=tow - wk * SECONDS_PER_WEEK,
        r_eb_e=r,
        v_eb_e=v,
        num_sats=np.full(len(tow), -1),
        mode="truth",
        rpy_rad=np.deg2rad(a[:, 7:10]),
        meta={"source_file": str(p)},
    )


def trajectory_from_file(
    path: str | Path,
    rate_hz: float | None = None,
    t0_gps_s: float = DEFAULT_T0_GPS_S,
) -> Trajectory:
    """Trajectory from a PVA file: a Groves motion profile (headerless 10-column CSV) or any
    file :func:`tightnav.io.solution.read_truth` reads (Spirent PVA, tightnav truth CSV) with
    velocity and attitude. With ``rate_hz`` the nodes are resampled to that rate (from the first
    epoch), otherwise they are the file's epochs. ``t0_gps_s`` places a Groves profile in time.
    """
    from ..io.solution import read_truth

    p = Path(path)
    try:
        with p.open() as fh:
            first = fh.readline()
    except OSError as e:
        raise InputFileError(p, f"cannot read: {e.strerror or e}") from None
    fields = first.strip().split(",")
    groves = len(fields) == 10 and all(_is_float(x) for x in fields)
    sol = read_groves_profile(p, t0_gps_s) if groves else read_truth(p)
    if getattr(sol, "v_eb_e", None) is None or getattr(sol, "rpy_rad", None) is None:
        raise InputFileError(p, "the file has no velocity or no attitude columns")
    base = trajectory_from_solution(sol)
    if rate_hz is None:
        return base
    dt = 1.0 / rate_hz
    n = int(np.floor(base.duration_s / dt + 1e-6))
    return trajectory_from_solution(sol, dt * np.arange(n + 1))


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
