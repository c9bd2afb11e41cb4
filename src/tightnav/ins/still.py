"""Still (zero-velocity, zero-angular-rate) detection from IMU increments alone.

The filter's zero-velocity (ZUPT) and zero-angular-rate (ZARU) updates need to know when the
IMU is at rest. Per-sample standard deviations and ``|f| ~ g`` (as in
:func:`tightnav.ins.alignment.is_static`) fail on real vehicles: an idling engine shakes a
car-mounted MEMS IMU by degrees per second at 20-30 Hz, and an uncalibrated accelerometer reads
``|f|`` tens of mg off the local gravity. The statistics here measure instead what a ZUPT
assumes — that the IMU's velocity and attitude do not change — over the window of
``window_s`` seconds ending at ``t_end`` (the samples with ``t_end - window_s < t <= t_end``,
``T`` the sum of their intervals):

- ``gyro_mean_radps``: the norm of the window's mean angular rate, ``|sum(a) / T - b_g|``
  (``b_g`` an optional gyro bias estimate). Vibration averages out of it; a turn does not.
- ``angle_wander_rad``: the RMS over the window's samples of ``|theta_k|``, with
  ``theta_k = sum_{i<=k} (a_i - dt_i sum(a) / T)`` the attitude's excursion from a constant
  rotation rate (a bridge: zero at both ends of the window). Rocking, pitching over bumps and
  steering show here; vibration is integrated down to its tiny angle amplitude (2.6 deg/s at
  25 Hz is 0.02 deg).
- ``vel_wander_mps``: the same for the velocity increments, ``v_k = sum_{i<=k} (u_i - dt_i
  sum(u) / T)``: the excursion of the integrated specific force from a constant one. Gravity and
  the accelerometer's bias and scale errors are constant over a still window and drop out with
  the mean, so ``|f|`` need not equal ``g``; braking, bumps, footsteps show here (a vertical
  bounce of 0.25 m/s² at 1-2.5 Hz exceeds the default 0.01 m/s; walking bounces by 1-3 m/s²).
- ``f_change_mps2``: the change of the mean specific force from the window before,
  ``(t_end - 2 window_s, t_end - window_s]``, to this one. A steady acceleration is a constant
  specific force within one window — no wander — but a vehicle that sets off from rest (or
  rolls off a brake on a hill) changes its mean specific force from one window to the next.

Rule: still when the two windows can be judged (their samples cover at least
``min_coverage`` of each, no interval in them is longer than :data:`GAP_FACTOR` times the
nominal one, and the data reach ``t_end``) and every statistic is at most its threshold
(:class:`StillOptions`; defaults for a 1 s window: 1 deg/s, 0.1 deg, 0.01 m/s, 0.05 m/s²);
with a GNSS speed given, it must also be at most ``gnss_speed_max_mps`` (default 0.3 m/s; NaN
is ignored). A window that cannot be judged is not still. Rest is therefore declared
``2 window_s`` after a stop at the earliest, and motion as soon as the window sees it.

Noise floor: at rest with white sensor noise of PSD ``q`` (rad²/s or m²/s³) a bridge over ``T``
seconds has ``E|theta|²`` averaged over the window ``= 3 q T / 6 = q T / 2`` (three axes), the
mean rate ``E|w|² = 3 q / T`` and the difference of two window means ``6 q / T``. When the noise
PSDs are given each threshold is raised to at least ``noise_factor`` times those RMS values
(:meth:`StillOptions.thresholds`), so a noisy sensor is not called moving by its own noise.
With the defaults (PSDs 0) the fixed thresholds apply alone: they are well above the noise of
consumer MEMS (ARW 0.3 deg/√h, VRW 0.18 m/s/√h give 0.004 deg, 0.002 m/s and 0.007 m/s²).

What an IMU cannot see: motion at constant velocity in a straight line. A vehicle or walker at
a steady speed on smooth ground gives the increments of rest (a simulated constant-speed segment
is called still by any IMU-only detector); real motion shakes the sensor, which the statistics
catch, and the GNSS speed rules out the rest.

Cost: :func:`is_still` reads one window with a few vectorised NumPy calls (no loop per sample),
about 40 µs for a 1 s window at 100 Hz; :func:`still_statistics` / :func:`still_mask` evaluate
the window ending at (or centred on) every sample of a record, in blocks of windows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from ..errors import ConfigError
from ..imu.data import ImuData
from ..options import Options, ZuptOptions

__all__ = [
    "GAP_FACTOR",
    "StillDetector",
    "StillOptions",
    "StillSeries",
    "StillStats",
    "is_still",
    "still_mask",
    "still_statistics",
    "window_stats",
]

#: A sample interval longer than this multiple of the nominal one is a gap: the window holding
#: it is not judged (not still).
GAP_FACTOR = 1.5

#: Windows evaluated at once by :func:`still_statistics` (bounds its memory: ~10 MB per array).
_BLOCK = 4096


def _positive(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not (v > 0 and math.isfinite(v)):
        raise ConfigError(f"{name}: {v!r} is not a positive finite number")
    return float(v)


def _non_negative(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not (v >= 0 and math.isfinite(v)):
        raise ConfigError(f"{name}: {v!r} is not a non-negative finite number")
    return float(v)


class StillOptions:
    """The still detector's parameters: the thresholds of the options tree's ``[zupt]``
    section (:class:`tightnav.options.ZuptOptions`: ``window_s``, ``gyro_mean_max_radps``,
    ``angle_wander_max_rad``, ``vel_wander_max_mps``, ``f_change_max_mps2``,
    ``gnss_speed_max_mps``, ``noise_factor``, ``min_coverage`` — declared and checked there,
    with their defaults and meaning) and the sensor's white-noise PSDs
    (``gyro_noise_psd_rad2ps``, ``accel_noise_psd_m2ps3``: the ``[imu]`` values; 0 leaves the
    fixed thresholds alone). Keyword changes of the ``[zupt]`` thresholds are applied to
    ``zupt`` (default the tree's defaults): ``StillOptions(window_s=0.5)``.
    """

    def __init__(
        self,
        zupt: ZuptOptions | None = None,
        *,
        gyro_noise_psd_rad2ps: float = 0.0,
        accel_noise_psd_m2ps3: float = 0.0,
        **changes: float,
    ) -> None:
        z = zupt if zupt is not None else ZuptOptions()
        self.zupt = replace(z, **changes) if changes else z
        self.gyro_noise_psd_rad2ps = _non_negative("gyro_noise_psd_rad2ps", gyro_noise_psd_rad2ps)
        self.accel_noise_psd_m2ps3 = _non_negative("accel_noise_psd_m2ps3", accel_noise_psd_m2ps3)

    @classmethod
    def from_options(cls, options: Options) -> StillOptions:
        """The detector of a run: ``options.zupt`` and the IMU noise of ``options.imu``."""
        return cls(
            options.zupt,
            gyro_noise_psd_rad2ps=options.imu.gyro_noise_psd_rad2ps,
            accel_noise_psd_m2ps3=options.imu.accel_noise_psd_m2ps3,
        )

    def __getattr__(self, name: str) -> float:
        # the [zupt] thresholds (only called for names not set on the instance)
        if name == "zupt":
            raise AttributeError(name)
        return getattr(self.zupt, name)

    def thresholds(self, duration_s: float | None = None) -> tuple[float, float, float, float]:
        """``(gyro_mean_max_radps, angle_wander_max_rad, vel_wander_max_mps,
        f_change_max_mps2)`` in force for a window of ``duration_s`` seconds (default
        ``window_s``): each fixed threshold, raised to ``noise_factor`` times the noise-only RMS
        when the noise PSDs are set (module docstring)."""
        fixed = (
            self.gyro_mean_max_radps,
            self.angle_wander_max_rad,
            self.vel_wander_max_mps,
            self.f_change_max_mps2,
        )
        qg, qa = self.gyro_noise_psd_rad2ps, self.accel_noise_psd_m2ps3
        if qg == 0.0 and qa == 0.0:
            return fixed
        T = self.window_s if duration_s is None or not duration_s > 0 else float(duration_s)
        k = self.noise_factor
        return (
            max(fixed[0], k * math.sqrt(3.0 * qg / T)),
            max(fixed[1], k * math.sqrt(qg * T / 2.0)),
            max(fixed[2], k * math.sqrt(qa * T / 2.0)),
            max(fixed[3], k * math.sqrt(6.0 * qa / T)),
        )

    def _thresholds_array(self, T: np.ndarray) -> tuple[np.ndarray, ...]:
        Ts = np.where(T > 0, T, self.window_s)
        k = self.noise_factor
        qg, qa = self.gyro_noise_psd_rad2ps, self.accel_noise_psd_m2ps3
        return (
            np.maximum(self.gyro_mean_max_radps, k * np.sqrt(3.0 * qg / Ts)),
            np.maximum(self.angle_wander_max_rad, k * np.sqrt(qg * Ts / 2.0)),
            np.maximum(self.vel_wander_max_mps, k * np.sqrt(qa * Ts / 2.0)),
            np.maximum(self.f_change_max_mps2, k * np.sqrt(6.0 * qa / Ts)),
        )


#: The default options (built once: :func:`is_still` is called at several Hz).
_DEFAULT = StillOptions()


@dataclass(frozen=True)
class StillStats:
    """Statistics of one window (module docstring); ``duration_s`` is the time the window's
    samples cover (sum of their intervals), ``n_samples`` their number."""

    gyro_mean_radps: float
    angle_wander_rad: float
    vel_wander_mps: float
    f_change_mps2: float
    duration_s: float
    n_samples: int

    def is_still(self, options: StillOptions | None = None) -> bool:
        """The rule of the module docstring on these statistics (no GNSS speed)."""
        g, th, v, df = (options or _DEFAULT).thresholds(self.duration_s)
        return bool(
            self.gyro_mean_radps <= g
            and self.angle_wander_rad <= th
            and self.vel_wander_mps <= v
            and self.f_change_mps2 <= df
        )


def _bias(gyro_bias_radps: Sequence[float] | np.ndarray | None) -> np.ndarray:
    if gyro_bias_radps is None:
        return np.zeros(3)
    b = np.asarray(gyro_bias_radps, dtype=np.float64)
    if b.shape != (3,) or not np.all(np.isfinite(b)):
        raise ValueError(f"gyro_bias_radps: expected 3 finite values, got {gyro_bias_radps!r}")
    return b


def _core(
    a: np.ndarray, u: np.ndarray, dt: np.ndarray, n: np.ndarray, bias: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Statistics of ``M`` windows of ``L`` samples: ``a``, ``u`` (M, L, 3), ``dt`` (M, L),
    ``n`` (M,) samples used; samples past a window's end are zero (they add nothing: the bridge
    is back at zero there). Returns gyro mean, angle wander, velocity wander, duration (M,)
    and the mean specific force (M, 3)."""
    T = dt.sum(axis=1)
    Ts = np.where(T > 0, T, 1.0)[:, None]
    w_mean = a.sum(axis=1) / Ts
    f_mean = u.sum(axis=1) / Ts
    dt3 = dt[:, :, None]
    th = np.cumsum(a - dt3 * w_mean[:, None, :], axis=1)
    dv = np.cumsum(u - dt3 * f_mean[:, None, :], axis=1)
    ns = np.maximum(n, 1)
    ang = np.sqrt(np.einsum("mlk,mlk->m", th, th) / ns)
    vel = np.sqrt(np.einsum("mlk,mlk->m", dv, dv) / ns)
    gm = np.linalg.norm(w_mean - bias, axis=1)
    return gm, ang, vel, T, f_mean


def window_stats(
    t: np.ndarray,
    dt: np.ndarray,
    a: np.ndarray,
    u: np.ndarray,
    t_end: float,
    window_s: float = 1.0,
    *,
    gyro_bias_radps: Sequence[float] | np.ndarray | None = None,
    min_coverage: float = 0.9,
    nominal_dt_s: float | None = None,
) -> StillStats | None:
    """Statistics of the window ``(t_end - window_s, t_end]`` (module docstring), the
    specific-force change against ``(t_end - 2 window_s, t_end - window_s]``; None when they
    cannot be judged: the samples cover less than ``min_coverage`` of either window, one of
    their intervals is a gap (longer than :data:`GAP_FACTOR` times ``nominal_dt_s``, default
    the mean interval of the two windows), or the data stop before ``t_end``.

    ``t`` (N,) end times of the samples (s, increasing), ``dt`` (N,) their intervals (s),
    ``a`` (N, 3) angle increments (rad), ``u`` (N, 3) velocity increments (m/s) — the arrays of
    an :class:`~tightnav.imu.buffer.ImuBuffer`. ``gyro_bias_radps`` (3,) is removed from the
    mean rate.
    """
    bias = None if gyro_bias_radps is None else _bias(gyro_bias_radps)
    return _window_stats(
        t, dt, a, u, float(t_end), _positive("window_s", window_s), bias, min_coverage, nominal_dt_s
    )


def _window_stats(
    t: np.ndarray,
    dt: np.ndarray,
    a: np.ndarray,
    u: np.ndarray,
    t_end: float,
    W: float,
    bias: np.ndarray | None,
    min_coverage: float,
    nominal_dt_s: float | None,
) -> StillStats | None:
    """:func:`window_stats` without the argument checks (the filter's path: ~30 µs)."""
    lo0, lo, hi = (int(k) for k in np.searchsorted(t, (t_end - 2.0 * W, t_end - W, t_end), "right"))
    n, n0 = hi - lo, lo - lo0
    if n < 2 or n0 < 2:
        return None
    d = dt[lo0:hi]
    T0 = float(d[:n0].sum())
    T = float(d[n0:].sum())
    nominal = nominal_dt_s or (T0 + T) / (n + n0)
    if (
        T < min_coverage * W
        or T0 < min_coverage * W
        or float(d.max()) > GAP_FACTOR * nominal
        or t_end - float(t[hi - 1]) > GAP_FACTOR * nominal
    ):
        return None
    # angle and velocity increments side by side: one pass of each NumPy call over (n, 6)
    x = np.concatenate((a[lo:hi], u[lo:hi]), axis=1)
    m = x.sum(axis=0) / T
    b = np.cumsum(x - d[n0:, None] * m, axis=0)
    ss = np.einsum("ij,ij->j", b, b)
    wb = m[:3] if bias is None else m[:3] - bias
    df = m[3:] - u[lo0:lo].sum(axis=0) / T0
    return StillStats(
        math.sqrt(float(wb @ wb)),
        math.sqrt(float(ss[:3].sum()) / n),
        math.sqrt(float(ss[3:].sum()) / n),
        math.sqrt(float(df @ df)),
        T,
        n,
    )


def _speed_ok(gnss_speed_mps: float | None, options: StillOptions) -> bool:
    return (
        gnss_speed_mps is None
        or not math.isfinite(gnss_speed_mps)
        or gnss_speed_mps <= options.gnss_speed_max_mps
    )


def is_still(
    t: np.ndarray,
    dt: np.ndarray,
    a: np.ndarray,
    u: np.ndarray,
    t_end: float,
    options: StillOptions | None = None,
    *,
    gyro_bias_radps: Sequence[float] | np.ndarray | None = None,
    gnss_speed_mps: float | None = None,
) -> bool:
    """Whether the IMU is still over the window ending at ``t_end`` (GPS s).

    Arrays as in :func:`window_stats`; ``options`` the thresholds and window
    (:class:`StillOptions`, defaults for 100 Hz vehicles and pedestrians); ``gyro_bias_radps``
    an optional gyro bias estimate (3,) rad/s; ``gnss_speed_mps`` an optional GNSS speed (m/s)
    at ``t_end``, which must then also be at most ``options.gnss_speed_max_mps``. False when the
    window cannot be judged.
    """
    o = options or _DEFAULT
    if not _speed_ok(gnss_speed_mps, o):
        return False
    bias = None if gyro_bias_radps is None else _bias(gyro_bias_radps)
    s = _window_stats(t, dt, a, u, float(t_end), o.window_s, bias, o.min_coverage, None)
    return s is not None and s.is_still(o)


class _Increments(Protocol):
    t: np.ndarray
    dt: np.ndarray
    a: np.ndarray
    u: np.ndarray


class StillDetector:
    """:func:`is_still` with its options and gyro bias bound, for the filter's buffer.

    ``detector(buffer, t_end, gnss_speed_mps=None)`` reads the arrays ``t``, ``dt``, ``a``,
    ``u`` of ``buffer`` (an :class:`~tightnav.imu.buffer.ImuBuffer` or anything with them;
    its ``nominal_dt_s``, when it has one, sets the gap limit); :attr:`gyro_bias_radps` (3,)
    rad/s may be replaced as the filter's estimate improves.
    """

    def __init__(
        self,
        options: StillOptions | None = None,
        gyro_bias_radps: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        self.options = options or _DEFAULT
        self.gyro_bias_radps = _bias(gyro_bias_radps)

    def stats(self, buffer: _Increments, t_end: float) -> StillStats | None:
        """:func:`window_stats` of the window ending at ``t_end``."""
        o = self.options
        nominal = getattr(buffer, "nominal_dt_s", None) or None
        return _window_stats(
            buffer.t,
            buffer.dt,
            buffer.a,
            buffer.u,
            float(t_end),
            o.window_s,
            self.gyro_bias_radps,
            o.min_coverage,
            nominal,
        )

    def __call__(
        self, buffer: _Increments, t_end: float, gnss_speed_mps: float | None = None
    ) -> bool:
        """Whether the IMU is still over the window ending at ``t_end`` (:func:`is_still`)."""
        if not _speed_ok(gnss_speed_mps, self.options):
            return False
        s = self.stats(buffer, t_end)
        return s is not None and s.is_still(self.options)


@dataclass
class StillSeries:
    """Window statistics at every sample of a record (arrays (N,), units as named):
    ``judged`` is False where the windows could not be judged (statistics NaN there)."""

    t_gps_s: np.ndarray
    gyro_mean_radps: np.ndarray
    angle_wander_rad: np.ndarray
    vel_wander_mps: np.ndarray
    f_change_mps2: np.ndarray
    duration_s: np.ndarray
    judged: np.ndarray

    def is_still(self, options: StillOptions | None = None) -> np.ndarray:
        """(N,) bool: the rule on every window (no GNSS speed)."""
        g, th, v, df = (options or _DEFAULT)._thresholds_array(self.duration_s)
        with np.errstate(invalid="ignore"):
            return (
                self.judged
                & (self.gyro_mean_radps <= g)
                & (self.angle_wander_rad <= th)
                & (self.vel_wander_mps <= v)
                & (self.f_change_mps2 <= df)
            )


def still_statistics(
    imu: ImuData,
    window_s: float = 1.0,
    *,
    gyro_bias_radps: Sequence[float] | np.ndarray | None = None,
    centred: bool = False,
    min_coverage: float = 0.9,
) -> StillSeries:
    """:func:`window_stats` for the window ending at every sample's time tag (as the filter
    asks; ``centred=True``: the window centred on it), vectorised in blocks of windows.

    A sample interval is a gap when longer than :data:`GAP_FACTOR` times the record's nominal
    interval (``imu.nominal_dt_s``, else the median); judging rules as in :func:`window_stats`.
    """
    window_s = _positive("window_s", window_s)
    bias = _bias(gyro_bias_radps)
    t = np.asarray(imu.t_gps_s, dtype=np.float64)
    N = imu.n
    nan = np.full(N, np.nan)
    out = StillSeries(
        t, nan.copy(), nan.copy(), nan.copy(), nan.copy(), np.zeros(N), np.zeros(N, bool)
    )
    if N < 2:
        return out
    dt = np.asarray(imu.dt_s, dtype=np.float64)
    a, u = (np.asarray(x, dtype=np.float64) for x in imu.increments())
    nominal = float(imu.nominal_dt_s or np.median(dt))
    if centred:
        t_end = t + 0.5 * window_s
        hi = np.searchsorted(t, t_end, side="right")  # exclusive
    else:
        t_end = t
        hi = np.arange(1, N + 1)
    lo = np.searchsorted(t, t_end - window_s, side="right")
    lo0 = np.searchsorted(t, t_end - 2.0 * window_s, side="right")
    gap_c = np.concatenate([[0], np.cumsum(dt > GAP_FACTOR * nominal)])
    dt_c = np.concatenate([[0.0], np.cumsum(dt)])
    u_c = np.vstack([np.zeros((1, 3)), np.cumsum(u, axis=0)])
    T0 = dt_c[lo] - dt_c[lo0]
    ok = (
        (hi - lo >= 2)
        & (lo - lo0 >= 2)
        & (gap_c[hi] - gap_c[lo0] == 0)
        & (T0 >= min_coverage * window_s)
        # the data must reach t_end (a centred window near the record's end does not)
        & (t_end - t[np.maximum(hi - 1, 0)] <= GAP_FACTOR * nominal)
    )
    f_prev = (u_c[lo] - u_c[lo0]) / np.where(T0 > 0, T0, 1.0)[:, None]
    n_all = hi - lo
    for b0 in range(0, N, _BLOCK):
        b1 = min(b0 + _BLOCK, N)
        lo_b, n_b = lo[b0:b1], n_all[b0:b1]
        L = max(int(n_b.max()), 1)
        valid = np.arange(L)[None, :] < n_b[:, None]
        idx = np.where(valid, lo_b[:, None] + np.arange(L)[None, :], 0)
        w = valid.astype(np.float64)
        gm, ang, vel, T, f_mean = _core(
            a[idx] * w[:, :, None], u[idx] * w[:, :, None], dt[idx] * w, n_b, bias
        )
        out.gyro_mean_radps[b0:b1] = gm
        out.angle_wander_rad[b0:b1] = ang
        out.vel_wander_mps[b0:b1] = vel
        out.f_change_mps2[b0:b1] = np.linalg.norm(f_mean - f_prev[b0:b1], axis=1)
        out.duration_s[b0:b1] = T
    ok &= out.duration_s >= min_coverage * window_s
    out.judged = ok
    for arr in (out.gyro_mean_radps, out.angle_wander_rad, out.vel_wander_mps, out.f_change_mps2):
        arr[~ok] = np.nan
    return out


def still_mask(
    imu: ImuData,
    options: StillOptions | None = None,
    *,
    gyro_bias_radps: Sequence[float] | np.ndarray | None = None,
    gnss_speed_mps: np.ndarray | None = None,
    centred: bool = False,
) -> np.ndarray:
    """(N,) bool: :func:`is_still` of the window ending at every sample (``centred=True``:
    centred on it), for analysis and tests.

    ``gnss_speed_mps`` (N,): an optional GNSS speed at every sample (m/s; NaN where none), e.g.
    interpolated from the epochs; where given, it must also be at most
    ``options.gnss_speed_max_mps``.
    """
    o = options or _DEFAULT
    s = still_statistics(
        imu,
        o.window_s,
        gyro_bias_radps=gyro_bias_radps,
        centred=centred,
        min_coverage=o.min_coverage,
    )
    m = s.is_still(o)
    if gnss_speed_mps is not None:
        v = np.asarray(gnss_speed_mps, dtype=np.float64)
        if v.shape != (imu.n,):
            raise ValueError(f"gnss_speed_mps: shape {v.shape}, expected ({imu.n},)")
        m &= ~(v > o.gnss_speed_max_mps)  # NaN compares False: ignored
    return m
