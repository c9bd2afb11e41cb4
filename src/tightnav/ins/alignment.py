"""Initial alignment: static coarse alignment, levelling + gyrocompassing, moving alignment.

Conventions: FRD body axes, NED navigation frame, ``C_b_n`` maps body to NED, Euler 321
``(roll, pitch, yaw)`` as in :mod:`tightnav.rotation`. At rest an accelerometer triad measures the
specific force ``f_ib_b = -C_n_b g_n`` (it points *up*: ``f_z ~ -g`` for a level body) and the gyro
triad the Earth rate ``omega_ib_b = C_n_b omega_ie_n`` with
``omega_ie_n = [Omega cos L, 0, -Omega sin L]``.

- :func:`static_coarse_alignment` — the seed's construction (section 3): the body vectors
  ``B = [f, omega, f x omega]`` and the same vectors in NED ``N = [-g_n, omega_ie_n,
  (-g_n) x omega_ie_n]`` are related by ``B = C_n_b N``, so ``C_b_n = N B^-1`` (the seed writes
  ``B inv(N)``, which with the vectors as columns is ``C_n_b``), then orthonormalised.
- :func:`levelling` and :func:`gyrocompass` — Groves (5.101)-(5.103): roll and pitch from the
  accelerometers, then the heading from the levelled gyro components.
- :func:`align_static` — both over a window of :class:`~tightnav.imu.data.ImuData`, with statistics.
- :func:`align_moving` — roll/pitch from the accelerometers (optionally after removing the GNSS
  acceleration), yaw from the GNSS velocity ``atan2(v_E, v_N)`` (no side slip assumed).
- :func:`detect_motion`, :func:`is_static`, :func:`choose_alignment` — a stationarity detector
  deciding which alignment applies.

Error budgets (first order, used by the tests): an accelerometer bias ``b_a`` tilts the levelled
frame by ``|b_a x f| / g^2 <= |b_a| / g`` (0.5 mg -> 0.029 deg); a gyro bias with NED east
component ``b_E`` rotates the gyrocompass heading by ``-b_E / (Omega cos L)`` and a tilt error
``delta_N`` about north adds ``delta_N tan L`` (0.01 deg/h at 45 deg -> 9.4e-4 rad = 0.054 deg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..constants import OMEGA_IE_RADPS
from ..earth import gravity_ecef, gravity_ned
from ..frames import C_e_n, geodetic_to_ecef
from ..imu.data import ImuData
from ..rotation import dcm_to_euler321, euler321_to_dcm, exp_so3, log_so3, orthonormalize

__all__ = [
    "AlignmentResult",
    "AlignmentStats",
    "align_moving",
    "align_static",
    "choose_alignment",
    "detect_motion",
    "gyrocompass",
    "is_static",
    "levelling",
    "static_coarse_alignment",
]

#: Nominal gravity magnitude (m/s^2) used by the motion detector when no latitude is given.
G_NOMINAL_MPS2 = 9.80665


def _v3(x: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (3,):
        raise ValueError(f"{name}: expected shape (3,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: non-finite values")
    return a


def _omega_ie_n(L_b: float) -> np.ndarray:
    return np.array([OMEGA_IE_RADPS * math.cos(L_b), 0.0, -OMEGA_IE_RADPS * math.sin(L_b)])


def static_coarse_alignment(
    f_ib_b_mean: np.ndarray, omega_ib_b_mean: np.ndarray, L_b: float, h_b: float = 0.0
) -> np.ndarray:
    """The seed's static coarse alignment: ``C_b_n = N B^-1``, orthonormalised.

    ``f_ib_b_mean`` (m/s^2) and ``omega_ib_b_mean`` (rad/s): specific force and angular rate
    averaged over a static window (FRD). ``L_b`` latitude (rad), ``h_b`` height (m) for gravity
    (Groves' ``Gravity_NED``). ``B = [f, omega, f x omega]`` (body), ``N = [-g_n, omega_ie_n,
    -g_n x omega_ie_n]`` (NED), the nearest rotation matrix to ``N B^-1`` is returned (3, 3).

    All three columns enter with their own errors and the orthonormalisation spreads them: to
    first order the heading error is the gyrocompass one, ``-b_E / (Omega cos L)``, but the
    *vertical* gyro error ``b_D`` also tilts the solution about east by ``b_D / (2 Omega cos L)``
    (for a navigation-grade gyro ~30x the levelling tilt). :func:`levelling` +
    :func:`gyrocompass` keep the tilt from the accelerometers only and are the default of
    :func:`align_static`.
    """
    f = _v3(f_ib_b_mean, "f_ib_b_mean")
    w = _v3(omega_ib_b_mean, "omega_ib_b_mean")
    f_n = -gravity_ned(L_b, h_b)
    w_n = _omega_ie_n(L_b)
    B = np.column_stack([f, w, np.cross(f, w)])
    N = np.column_stack([f_n, w_n, np.cross(f_n, w_n)])
    if abs(np.linalg.det(B)) < 1e-300 or np.linalg.cond(B) > 1e12:
        raise ValueError("specific force and angular rate are (nearly) parallel: no alignment")
    return orthonormalize(N @ np.linalg.inv(B))


def levelling(f_ib_b_mean: np.ndarray) -> tuple[float, float]:
    """Roll and pitch (rad) from the mean specific force (m/s^2, FRD) at rest, Groves (5.101).

    ``roll = atan2(-f_y, -f_z)``, ``pitch = atan(f_x / sqrt(f_y^2 + f_z^2))``; exact for an
    error-free accelerometer at rest (any attitude away from pitch = +-90 deg).
    """
    f = _v3(f_ib_b_mean, "f_ib_b_mean")
    roll = math.atan2(-f[1], -f[2])
    pitch = math.atan2(f[0], math.hypot(f[1], f[2]))
    return roll, pitch


def gyrocompass(omega_ib_b_mean: np.ndarray, roll: float, pitch: float) -> float:
    """Heading (yaw, rad in ``[-pi, pi]``) from the mean gyro output (rad/s) and roll/pitch (rad).

    Groves (5.103): ``sin psi ~ -w_y cos(roll) + w_z sin(roll)``, ``cos psi ~ w_x cos(pitch) +
    (w_y sin(roll) + w_z cos(roll)) sin(pitch)`` — the gyro vector levelled into the heading
    frame, whose horizontal part is the Earth rate's north component ``Omega cos L``.
    """
    w = _v3(omega_ib_b_mean, "omega_ib_b_mean")
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    s = -w[1] * cr + w[2] * sr
    c = w[0] * cp + (w[1] * sr + w[2] * cr) * sp
    return math.atan2(s, c)


@dataclass
class AlignmentStats:
    """Window statistics of a static alignment (SI units).

    ``*_sd`` are per-sample standard deviations; ``tilt_sd_rad`` and ``yaw_sd_rad`` the noise-only
    standard deviations of the aligned angles predicted from them (``sd / sqrt(n)`` of the mean
    divided by ``g`` or by ``Omega cos L``); biases are not included. ``gravity_residual_mps2`` =
    ``|f_mean| - |g|`` and ``earth_rate_residual_radps`` = ``|omega_mean| - Omega`` show how well
    the sensor sees the two references; ``seed_vs_levelling_rad`` is the rotation angle between
    the seed's ``N B^-1`` solution and the levelling + gyrocompass one.
    """

    n_samples: int
    duration_s: float
    f_ib_b_mean: np.ndarray
    omega_ib_b_mean: np.ndarray
    f_ib_b_sd: np.ndarray
    omega_ib_b_sd: np.ndarray
    gravity_residual_mps2: float
    earth_rate_residual_radps: float
    tilt_sd_rad: float
    yaw_sd_rad: float
    seed_vs_levelling_rad: float


@dataclass
class AlignmentResult:
    """Aligned attitude: Euler 321 ``roll``, ``pitch``, ``yaw`` (rad) and ``C_b_n``; ``stats``."""

    roll: float
    pitch: float
    yaw: float
    C_b_n: np.ndarray
    stats: AlignmentStats | None = None
    method: str = "levelling"


def _window(imu: ImuData, t_start: float | None, duration_s: float | None) -> ImuData:
    t = imu.t_gps_s
    if imu.n == 0:
        raise ValueError("no IMU samples")
    t0 = float(t[0] - imu.dt_s[0]) if t_start is None else float(t_start)
    t1 = float(t[-1]) if duration_s is None else t0 + float(duration_s)
    sel = (t > t0) & (t <= t1 + 1e-9)
    if np.count_nonzero(sel) < 2:
        raise ValueError(f"fewer than 2 IMU samples in the window ({t0}, {t1}]")
    return imu.slice(sel)


def align_static(
    imu: ImuData,
    L_b: float,
    h_b: float = 0.0,
    t_start: float | None = None,
    duration_s: float | None = None,
    method: str = "levelling",
) -> AlignmentResult:
    """Static alignment over the samples with ``t_start < t <= t_start + duration_s`` (GPS s).

    Defaults: from the first sample's interval start to the last sample. The means are exact
    interval means (sum of increments / total time). ``method``: ``"levelling"`` (levelling +
    gyrocompass, the default) or ``"seed"`` (:func:`static_coarse_alignment`). ``L_b`` (rad),
    ``h_b`` (m) give gravity and the Earth-rate components.
    """
    if method not in ("levelling", "seed"):
        raise ValueError(f"method must be 'levelling' or 'seed', got {method!r}")
    win = _window(imu, t_start, duration_s)
    a, u = win.increments()
    dt = win.dt_s
    T = float(np.sum(dt))
    w_mean = a.sum(axis=0) / T
    f_mean = u.sum(axis=0) / T
    w_s, f_s = win.rates()
    n = win.n
    w_sd = np.std(w_s, axis=0, ddof=1)
    f_sd = np.std(f_s, axis=0, ddof=1)
    g = float(np.linalg.norm(gravity_ned(L_b, h_b)))

    roll, pitch = levelling(f_mean)
    yaw = gyrocompass(w_mean, roll, pitch)
    # levelling takes gravity along the ellipsoid normal; the mechanization's J2 gravity model
    # (earth.gravity_ecef) is off the normal by up to ~6e-6 rad: tilt the levelled frame onto
    # the model's gravity direction so that an error-free IMU at rest stays at rest
    C_lev = _model_gravity_tilt(L_b, h_b) @ euler321_to_dcm(roll, pitch, yaw)
    roll, pitch, yaw = (float(x) for x in dcm_to_euler321(C_lev))
    C_seed = static_coarse_alignment(f_mean, w_mean, L_b, h_b)
    if method == "levelling":
        C = C_lev
    else:
        C = C_seed
        roll, pitch, yaw = (float(x) for x in dcm_to_euler321(C))
    hor = OMEGA_IE_RADPS * abs(math.cos(L_b))
    stats = AlignmentStats(
        n_samples=n,
        duration_s=T,
        f_ib_b_mean=f_mean,
        omega_ib_b_mean=w_mean,
        f_ib_b_sd=f_sd,
        omega_ib_b_sd=w_sd,
        gravity_residual_mps2=float(np.linalg.norm(f_mean) - g),
        earth_rate_residual_radps=float(np.linalg.norm(w_mean) - OMEGA_IE_RADPS),
        tilt_sd_rad=float(np.max(f_sd) / math.sqrt(n) / g),
        yaw_sd_rad=float(np.max(w_sd) / math.sqrt(n) / hor) if hor > 0 else math.inf,
        seed_vs_levelling_rad=float(np.linalg.norm(log_so3(C_seed.T @ C_lev))),
    )
    return AlignmentResult(float(roll), float(pitch), float(yaw), C, stats, method)


def _model_gravity_tilt(L_b: float, h_b: float) -> np.ndarray:
    """Rotation taking the NED down axis onto the direction of the ECEF gravity model's vector
    at latitude ``L_b`` and height ``h_b`` (the J2 model is axisymmetric: longitude is free)."""
    g_n = C_e_n(L_b, 0.0) @ gravity_ecef(geodetic_to_ecef(L_b, 0.0, h_b))
    d = g_n / np.linalg.norm(g_n)
    axis = np.cross(np.array([0.0, 0.0, 1.0]), d)
    s = float(np.linalg.norm(axis))
    if s < 1e-15:
        return np.eye(3)
    return exp_so3(axis / s * math.asin(min(s, 1.0)))


def align_moving(
    f_ib_b_mean: np.ndarray,
    v_eb_n: np.ndarray,
    a_eb_n: np.ndarray | None = None,
    min_speed_mps: float = 2.0,
) -> tuple[float, float, float]:
    """Moving alignment: ``(roll, pitch, yaw)`` (rad) from accelerometers and GNSS velocity.

    ``f_ib_b_mean`` (m/s^2, FRD) averaged over a short window, ``v_eb_n`` (m/s, NED) the GNSS
    velocity over the same window. Yaw is the track ``atan2(v_E, v_N)`` (vehicle axis along the
    velocity, no side slip); roll and pitch come from :func:`levelling`, which is biased by the
    vehicle's acceleration (tilt error ~ |a_horizontal| / g). When the GNSS acceleration
    ``a_eb_n`` (m/s^2, NED, e.g. from differenced velocities) is given it is removed first:
    ``f_ib_b - C_n_b a_eb_n = -C_n_b g_n`` is levelled, with ``C_n_b`` from the previous pass
    (three fixed-point passes; gravity is taken as vertical). Raises ValueError when the
    horizontal speed is below ``min_speed_mps`` (the track is then meaningless).
    """
    f = _v3(f_ib_b_mean, "f_ib_b_mean")
    v = _v3(v_eb_n, "v_eb_n")
    speed = math.hypot(v[0], v[1])
    if speed < min_speed_mps:
        raise ValueError(f"horizontal speed {speed:.3f} m/s below {min_speed_mps} m/s")
    yaw = math.atan2(v[1], v[0])
    roll, pitch = levelling(f)
    if a_eb_n is not None:
        a = _v3(a_eb_n, "a_eb_n")
        for _ in range(3):
            C_n_b = euler321_to_dcm(roll, pitch, yaw).T
            # f = C_n_b (a - g_n): the gravity-only part -C_n_b g_n is f - C_n_b a
            roll, pitch = levelling(f - C_n_b @ a)
    return roll, pitch, yaw


def is_static(
    f_ib_b: np.ndarray,
    omega_ib_b: np.ndarray,
    gyro_thresh_radps: float = 0.01,
    accel_thresh_mps2: float = 0.1,
    g_mps2: float = G_NOMINAL_MPS2,
) -> bool:
    """Whether a window of samples ``f_ib_b`` (M, 3) m/s^2, ``omega_ib_b`` (M, 3) rad/s is static.

    Static means all of: every gyro axis' standard deviation <= ``gyro_thresh_radps``; the mean
    rate's norm <= ``gyro_thresh_radps`` (a steady turn is not static; Earth rate and gyro
    biases are far below the default); every accelerometer axis' standard deviation <=
    ``accel_thresh_mps2``; ``| |mean f| - g |`` <= ``accel_thresh_mps2``. Constant-velocity motion
    in a straight line cannot be seen by an IMU: use GNSS speed for that (:func:`choose_alignment`).
    """
    f = np.asarray(f_ib_b, dtype=np.float64).reshape(-1, 3)
    w = np.asarray(omega_ib_b, dtype=np.float64).reshape(-1, 3)
    if f.shape[0] < 2 or w.shape != f.shape:
        raise ValueError("is_static needs at least 2 samples of f_ib_b and omega_ib_b (M, 3)")
    return bool(
        np.all(w.std(axis=0) <= gyro_thresh_radps)
        and np.linalg.norm(w.mean(axis=0)) <= gyro_thresh_radps
        and np.all(f.std(axis=0) <= accel_thresh_mps2)
        and abs(np.linalg.norm(f.mean(axis=0)) - g_mps2) <= accel_thresh_mps2
    )


def _sliding(x: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray]:
    """Centred moving mean and standard deviation (per column) over ``2 half + 1`` samples."""
    n = x.shape[0]
    x = x - x.mean(axis=0)  # keeps the sums of squares well conditioned
    c1 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    c2 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x * x, axis=0)])
    i = np.arange(n)
    lo = np.maximum(i - half, 0)
    hi = np.minimum(i + half + 1, n)
    m = (hi - lo)[:, None].astype(np.float64)
    s1 = c1[hi] - c1[lo]
    s2 = c2[hi] - c2[lo]
    mean = s1 / m
    var = np.maximum(s2 / m - mean * mean, 0.0) * m / np.maximum(m - 1.0, 1.0)
    return mean, np.sqrt(var)


def detect_motion(
    imu: ImuData,
    window_s: float = 1.0,
    gyro_thresh_radps: float = 0.01,
    accel_thresh_mps2: float = 0.1,
    g_mps2: float = G_NOMINAL_MPS2,
) -> np.ndarray:
    """Per-sample motion flag (N,) bool, True = moving, from a centred window of ``window_s``.

    Each sample is judged by the :func:`is_static` criteria evaluated over the samples within
    ``window_s / 2`` of it (fewer at the ends). Motion starts are flagged up to half a window
    early (the window sees them coming), which keeps static alignment windows clean.
    """
    n = imu.n
    if n < 2:
        raise ValueError("detect_motion needs at least 2 samples")
    w, f = imu.rates()
    dt = float(np.median(imu.dt_s))
    half = max(1, int(round(0.5 * window_s / dt)))
    w_mean, w_sd = _sliding(np.asarray(w), half)
    f_mean, f_sd = _sliding(np.asarray(f), half)
    w_mean = w_mean + np.asarray(w).mean(axis=0)
    f_mean = f_mean + np.asarray(f).mean(axis=0)
    static = (
        np.all(w_sd <= gyro_thresh_radps, axis=1)
        & (np.linalg.norm(w_mean, axis=1) <= gyro_thresh_radps)
        & np.all(f_sd <= accel_thresh_mps2, axis=1)
        & (np.abs(np.linalg.norm(f_mean, axis=1) - g_mps2) <= accel_thresh_mps2)
    )
    return ~static


def choose_alignment(
    imu: ImuData,
    t_start: float,
    window_s: float,
    speed_mps: float | None = None,
    min_speed_mps: float = 2.0,
    gyro_thresh_radps: float = 0.01,
    accel_thresh_mps2: float = 0.1,
) -> str:
    """Which alignment applies to the window ``(t_start, t_start + window_s]``.

    Returns ``"moving"`` when the GNSS horizontal speed ``speed_mps`` is at least
    ``min_speed_mps``; otherwise ``"static"`` when :func:`is_static` holds for the window, else
    ``"wait"`` (moving slowly or manoeuvring: neither alignment is reliable yet).
    """
    if speed_mps is not None and speed_mps >= min_speed_mps:
        return "moving"
    win = _window(imu, t_start, window_s)
    w, f = win.rates()
    if is_static(f, w, gyro_thresh_radps, accel_thresh_mps2):
        return "static"
    return "wait"
