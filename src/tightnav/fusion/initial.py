"""The filter's start state (:class:`InitialState`) and the heading alignment that may follow.

The start is the first GNSS fix inside the IMU data — from SPP (:func:`initial_state_from_spp`)
or from a solution file (:func:`initial_state_from_fixes`) — moved from the antenna to the IMU
by the lever arm; the attitude comes from ``init.alignment``:

- ``given``: ``init.attitude_deg``;
- ``moving``: the first fix whose horizontal speed reaches ``init.moving_speed_mps``
  (the filter waits for it): heading from the GNSS course, roll and pitch from the
  accelerometers over the last second less the GNSS acceleration
  (:func:`tightnav.ins.alignment.align_moving`);
- ``static``: the first fix; roll and pitch by levelling over the still IMU samples around it
  (up to ``init.static_s`` before *and after* the fix, stopping where motion starts: the
  still detector of :mod:`tightnav.ins.still`). The heading by gyrocompassing only when the
  gyros resolve the Earth rate — its sigma, the initial gyro-bias sigma over the horizontal
  Earth rate, below ``init.gyrocompass_max_sd_deg`` (tactical grade and better); otherwise the
  heading is *unknown* (sigma 180°) and :class:`HeadingAligner` sets it from the GNSS course
  as soon as the fixes move faster than ``init.moving_speed_mps``;
- ``auto``: moving when the first fix moves that fast, else static.

When no start is possible the error says why in one line (:class:`~tightnav.errors.DataError`).
SI units: GPS s, m, m/s, rad.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..constants import OMEGA_IE_RADPS
from ..errors import DataError
from ..frames import C_e_n, ecef_to_geodetic
from ..gnss.observables import GnssObservables
from ..gnss.rinex.nav import NavData
from ..gnss.spp import SPP_CHUNK_EPOCHS, SppOptions, SppResult, clock_systems, solve_spp
from ..imu.buffer import ImuBuffer
from ..imu.data import ImuData
from ..ins.alignment import align_moving, align_static, levelling
from ..options import ALIGNMENTS, InitOptions, Options
from ..rotation import euler321_to_dcm
from .models.base import imu_state_from_antenna
from .models.position_fix import Fixes, FixLookup

if TYPE_CHECKING:
    from .filter import ErrorStateFilter

__all__ = [
    "ALIGNMENTS",
    "INIT_HEAD_S",
    "UNKNOWN_HEADING_SD_RAD",
    "HeadingAligner",
    "InitialState",
    "course_heading_sd",
    "initial_state_from_fixes",
    "initial_state_from_spp",
]

#: Heading sigma of a start whose heading is unknown (rad).
UNKNOWN_HEADING_SD_RAD = math.pi


@dataclass
class InitialState:
    """Filter start: time (GPS s), IMU position (m), velocity (m/s), attitude, clocks."""

    t_gps_s: float
    r_eb_e: np.ndarray
    v_eb_e: np.ndarray
    C_b_e: np.ndarray
    clock_m: float = 0.0
    clock_drift_mps: float = 0.0
    isb_m: dict[str, float] = field(default_factory=dict)
    accel_bias_mps2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyro_bias_radps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    t_rx_gps_s: float | None = None  #: receiver tag of the start epoch (not re-processed)
    #: attitude-error sigmas about north, east, down (rad); None: ``init.init_att_sd_rad``
    att_sd_rad: tuple[float, float, float] | None = None
    #: False: the heading is not known yet (:class:`HeadingAligner` will set it)
    heading_known: bool = True
    #: how the attitude was found (for the run summary)
    how: str = ""


#: IMU seconds first searched for a start epoch when the IMU is a stream (doubled as needed).
INIT_HEAD_S = 60.0


def initial_state_from_spp(
    gobs: GnssObservables,
    nav: NavData,
    imu: ImuData | ImuBuffer,
    options: Options,
    spp: SppResult | None = None,
    spp_options: SppOptions | None = None,
) -> InitialState:
    """Start state from SPP at the first suitable epoch inside the IMU record (module
    docstring). Without ``spp`` SPP is solved here (with ``spp_options``, default the SPP
    defaults with the observable options of ``options.gnss``),
    :data:`~tightnav.gnss.spp.SPP_CHUNK_EPOCHS` epochs at a time from the start of the IMU
    data until a suitable epoch is found; with an
    :class:`~tightnav.imu.buffer.ImuBuffer` the search runs on the first :data:`INIT_HEAD_S`
    seconds of the samples it holds, doubled until a start is found or the data end (the
    samples read stay in the buffer for the filter; the epochs solved for a shorter head are
    not solved again)."""
    cache: dict[tuple[int, int], tuple[SppResult, Fixes]] = {}
    if isinstance(imu, ImuBuffer):
        return _over_buffer(
            imu, lambda head: _start_from_spp(gobs, nav, head, options, spp, spp_options, cache)
        )
    return _start_from_spp(gobs, nav, imu, options, spp, spp_options, cache)


def _start_from_spp(
    gobs: GnssObservables,
    nav: NavData,
    imu: ImuData,
    options: Options,
    spp: SppResult | None,
    spp_options: SppOptions | None,
    cache: dict[tuple[int, int], tuple[SppResult, Fixes]],
) -> InitialState:
    """:func:`initial_state_from_spp` on a record ``imu``; the chunks of epochs solved kept in
    ``cache`` by their epoch range."""
    if spp is not None:
        fx = Fixes.from_spp(spp)
        k = _start_index(fx, imu, options, 0, fx.n)
        if k is not None:
            return _with_clock(_align(fx, k, imu, options), spp, k, options)
    else:
        spp_opt = spp_options or SppOptions(observables=options.gnss)
        E = gobs.n_epochs
        t_imu0 = float(imu.t_gps_s[0] - imu.dt_s[0])
        k = int(np.searchsorted(gobs.t_rx_gps_s, t_imu0, side="left"))
        while k < E and gobs.t_rx_gps_s[k] < imu.t_gps_s[-1] + 1.0:
            # one epoch either side of the searched ones (the GNSS acceleration needs them)
            a, b = max(k - 1, 0), min(k + SPP_CHUNK_EPOCHS + 1, E)
            if (a, b) not in cache:
                res = solve_spp(gobs.epochs(a, b), nav, spp_opt)
                cache[a, b] = (res, Fixes.from_spp(res))
            res, fx = cache[a, b]
            j = _start_index(fx, imu, options, k - a, min(k + SPP_CHUNK_EPOCHS, E) - a)
            if j is not None:
                return _with_clock(_align(fx, j, imu, options), res, j, options)
            k += SPP_CHUNK_EPOCHS
    raise _no_start(options, "SPP")


def initial_state_from_fixes(
    fixes: Fixes, imu: ImuData | ImuBuffer, options: Options
) -> InitialState:
    """Start state from the first suitable fix of a solution file inside the IMU record
    (module docstring; no receiver clock)."""
    if isinstance(imu, ImuBuffer):
        return _over_buffer(imu, lambda head: initial_state_from_fixes(fixes, head, options))
    k = _start_index(fixes, imu, options, 0, fixes.n)
    if k is None:
        raise _no_start(options, "fix")
    return _align(fixes, k, imu, options)


def _over_buffer(buf: ImuBuffer, find: Callable[[ImuData], InitialState]) -> InitialState:
    """``find`` on growing heads of the buffer's samples until it succeeds or the data end."""
    t_first = float(buf.t[0] - buf.dt[0])  # of the samples held
    span = INIT_HEAD_S
    while True:
        head = buf.head(t_first + span)
        try:
            return find(head)
        except DataError:
            if buf.exhausted and buf.t_end_gps_s <= t_first + span:
                raise
            span *= 2.0


def _no_start(options: Options, what: str) -> DataError:
    if options.init.alignment == "moving":
        return DataError(
            f"init.alignment = moving: no {what} inside the IMU data moves faster than "
            f"init.moving_speed_mps = {options.init.moving_speed_mps} m/s (a static start: "
            'use alignment = "auto" or "static")'
        )
    return DataError(f"no epoch with a valid {what} inside the IMU data to start the filter from")


def _horizontal_speed(fx: Fixes, sl: slice) -> np.ndarray:
    """Horizontal speed (m/s) of the fixes ``sl`` (NaN without velocity)."""
    ok = fx.valid[sl]
    r = np.where(ok[:, None], fx.r_ea_e[sl], 6.4e6)
    L, lam, _ = ecef_to_geodetic(r)
    v_n = np.einsum("eij,ej->ei", C_e_n(L, lam), fx.v_ea_e[sl])
    return np.hypot(v_n[:, 0], v_n[:, 1])


def _start_index(fx: Fixes, imu: ImuData, options: Options, k0: int, k1: int) -> int | None:
    """First fix index in [k0, k1) suitable as the start (module docstring), None if none."""
    t_imu0 = float(imu.t_gps_s[0] - imu.dt_s[0])
    sl = slice(k0, k1)
    t = fx.t_fix[sl]
    ok = fx.valid[sl] & (t > t_imu0 + 0.5) & (t < imu.t_gps_s[-1] - 0.5)
    if options.init.alignment == "moving":
        with np.errstate(invalid="ignore"):
            ok &= _horizontal_speed(fx, sl) >= options.init.moving_speed_mps
    idx = np.flatnonzero(ok)
    return int(idx[0]) + k0 if idx.size else None


def _still_window(imu: ImuData, t0: float, options: Options) -> ImuData | None:
    """The still IMU samples around ``t0`` (up to ``init.static_s`` either side, contiguous
    with ``t0``), None when the IMU is not still at ``t0``."""
    from ..ins.still import StillOptions, still_mask

    half = options.init.static_s
    sel = (imu.t_gps_s > t0 - half) & (imu.t_gps_s <= t0 + half)
    if np.count_nonzero(sel) < 4:
        return None
    win = imu.slice(sel)
    still = still_mask(win, StillOptions.from_options(options))
    i0 = int(np.clip(np.searchsorted(win.t_gps_s, t0), 0, win.n - 1))
    if not still[i0]:
        return None
    moving = np.flatnonzero(~still)
    lo = moving[moving < i0]
    hi = moving[moving > i0]
    a = int(lo[-1]) + 1 if lo.size else 0
    b = int(hi[0]) if hi.size else win.n
    if b - a < 4:
        return None
    return win.slice(np.arange(a, b))


def _align(fx: Fixes, k: int, imu: ImuData, options: Options) -> InitialState:
    """The start state at fix ``k`` (module docstring)."""
    ini = options.init
    t0 = float(fx.t_fix[k])
    r_a = np.asarray(fx.r_ea_e[k], dtype=np.float64)
    v_a = np.asarray(fx.v_ea_e[k], dtype=np.float64)
    has_v = bool(np.all(np.isfinite(v_a)))
    L, lam, h = (float(a) for a in ecef_to_geodetic(r_a))
    Cen = C_e_n(L, lam)
    v_n = Cen @ v_a if has_v else np.zeros(3)
    speed = math.hypot(v_n[0], v_n[1])
    f_last, w_last = _mean_rates(imu, t0 - 1.0, t0)
    sd = ini.init_att_sd_rad
    heading_known = True
    if ini.alignment == "given":
        assert ini.attitude_deg is not None
        C_b_n = euler321_to_dcm(*np.radians(ini.attitude_deg))
        how = f"attitude given {tuple(ini.attitude_deg)} deg"
    elif ini.alignment == "moving" or (
        ini.alignment == "auto" and has_v and speed >= ini.moving_speed_mps
    ):
        rpy = align_moving(f_last, v_n, _gnss_acceleration(fx, k, Cen), min_speed_mps=0.0)
        C_b_n = euler321_to_dcm(*rpy)
        sd = (sd[0], sd[1], max(sd[2], course_heading_sd(options.init, speed)))
        how = f"moving alignment at {speed:.2f} m/s (heading from the GNSS course)"
    else:
        win = _still_window(imu, t0, options)
        bias_sd = options.imu.init_gyro_bias_sd_radps
        hor = OMEGA_IE_RADPS * abs(math.cos(L))
        gc_sd = bias_sd / hor if hor > 0 else math.inf
        if win is not None:
            res = align_static(win, L, h)
            roll, pitch, yaw = res.roll, res.pitch, res.yaw
            st = res.stats
            assert st is not None
            tilt_sd = max(st.tilt_sd_rad, options.imu.init_accel_bias_sd_mps2 / 9.81)
            dt = st.duration_s / max(st.n_samples, 1)
            arw = np.degrees(st.omega_ib_b_sd) * math.sqrt(dt) * 60.0
            vrw = st.f_ib_b_sd * math.sqrt(dt) * 60.0
            what = (
                f"static levelling over {st.duration_s:.1f} s of still IMU data (noise there, as "
                f"ARW {'/'.join(f'{x:.2g}' for x in arw)} deg/sqrt(h), VRW "
                f"{'/'.join(f'{x:.2g}' for x in vrw)} m/s/sqrt(h) on x/y/z)"
            )
        else:  # not still (slow motion): the last second's mean specific force, coarser
            roll, pitch = levelling(f_last)
            yaw = 0.0
            tilt_sd = math.radians(5.0)
            what = f"levelling over the last second (not still; {speed:.2f} m/s)"
        if win is not None and gc_sd <= math.radians(ini.gyrocompass_max_sd_deg):
            yaw_sd = max(gc_sd, st.yaw_sd_rad)
            how = f"{what}, heading by gyrocompassing (sigma {math.degrees(yaw_sd):.1f} deg)"
        else:
            yaw, yaw_sd, heading_known = 0.0, UNKNOWN_HEADING_SD_RAD, False
            how = (
                f"{what}, heading unknown (gyro bias sigma {math.degrees(bias_sd) * 3600:.0f} "
                f"deg/h: no gyrocompassing) until the GNSS course moves faster than "
                f"{ini.moving_speed_mps} m/s"
            )
        C_b_n = euler321_to_dcm(roll, pitch, yaw)
        sd = (max(sd[0], tilt_sd), max(sd[1], tilt_sd), yaw_sd)
        if not has_v or speed < ini.moving_speed_mps and win is not None:
            v_n = np.zeros(3)  # still: the IMU is at rest
    C_b_e = Cen.T @ C_b_n
    r_b, v_b = imu_state_from_antenna(r_a, Cen.T @ v_n, C_b_e, w_last, options.lever_arm)
    return InitialState(
        t_gps_s=t0,
        r_eb_e=r_b,
        v_eb_e=v_b,
        C_b_e=C_b_e,
        t_rx_gps_s=float(fx.t_tag[k]),
        att_sd_rad=(float(sd[0]), float(sd[1]), float(sd[2])),
        heading_known=heading_known,
        how=how,
    )


def _with_clock(init: InitialState, res: SppResult, k: int, options: Options) -> InitialState:
    """``init`` with the receiver clock, drift and ISBs of SPP epoch ``k``."""
    systems = clock_systems(options.gnss.systems)
    init.clock_m = float(res.clock_m[k])
    drift = float(res.clock_drift_mps[k])
    init.clock_drift_mps = drift if math.isfinite(drift) else 0.0
    init.isb_m = {
        s: float(res.isb_m[s][k])
        for s in systems[1:]
        if s in res.isb_m and np.isfinite(res.isb_m[s][k])
    }
    return init


def course_heading_sd(init: InitOptions, speed_mps: float) -> float:
    """Heading sigma (rad) from a GNSS course at ``speed_mps``: ``init.course_heading_sd_deg``
    (side slip, a handheld not pointing along the track) and the course's own noise."""
    return math.hypot(math.radians(init.course_heading_sd_deg), 0.05 / max(speed_mps, 0.05))


def _mean_rates(imu: ImuData, t_a: float, t_b: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean specific force (m/s²) and angular rate (rad/s) of the samples ending in (t_a, t_b]
    (the nearest sample when none)."""
    win = (imu.t_gps_s > t_a) & (imu.t_gps_s <= t_b)
    if not win.any():
        win = np.zeros(imu.n, dtype=bool)
        win[int(np.clip(np.searchsorted(imu.t_gps_s, t_b), 0, imu.n - 1))] = True
    a_inc, u_inc = imu.increments()
    T = float(imu.dt_s[win].sum())
    return u_inc[win].sum(axis=0) / T, a_inc[win].sum(axis=0) / T


def _gnss_acceleration(fx: Fixes, k: int, C_e_n_k: np.ndarray) -> np.ndarray | None:
    """NED acceleration (m/s²) at fix ``k`` from the velocities of the neighbouring fixes
    (central, or one-sided at the ends); None when they are missing or > 2 s apart."""
    E = fx.n
    i0, i1 = max(k - 1, 0), min(k + 1, E - 1)
    if i1 == i0:
        return None
    dt = float(fx.t_fix[i1] - fx.t_fix[i0])
    dv = fx.v_ea_e[i1] - fx.v_ea_e[i0]
    if not (0.0 < dt <= 2.0 * (i1 - i0)) or not np.all(np.isfinite(dv)):
        return None
    return C_e_n_k @ (dv / dt)


class HeadingAligner:
    """Sets an unknown heading from the GNSS course once the fixes move (module docstring).

    After each recorded epoch (:meth:`after_epoch`), while the heading is unknown: when the
    fixes at this and the previous epoch both move faster than ``init.moving_speed_mps`` with
    courses within 20° of each other, the attitude's heading is set to the course (roll and
    pitch kept), the IMU velocity to the fix's, and their covariance reset (heading sigma
    :func:`course_heading_sd`, velocity sigma the fix's; no correlation with the other states).
    """

    event = "heading"

    def __init__(self, fixes: FixLookup, options: Options, known: bool) -> None:
        self.fixes, self.options = fixes, options
        self.known = known
        self._prev_course: float | None = None
        #: (time GPS s, heading rad) when the heading was set
        self.done: tuple[float, float] | None = None

    def after_epoch(self, flt: ErrorStateFilter, t_tag: float) -> str | None:
        """Check the fix of the epoch tagged ``t_tag``; returns a description when the heading
        was set, else None."""
        if self.known:
            return None
        got = self.fixes.get(t_tag)
        if got is None:
            self._prev_course = None
            return None
        fx, k, _ = got
        motion = fx.course(k)
        if motion is None or motion[1] < self.options.init.moving_speed_mps:
            self._prev_course = None
            return None
        course, speed = motion
        prev, self._prev_course = self._prev_course, course
        if prev is None or abs(math.remainder(course - prev, 2 * math.pi)) > math.radians(20.0):
            return None
        sd_v = fx.sd_v_enu_mps[k]
        sd_v = float(np.nanmax(sd_v)) if np.any(np.isfinite(sd_v)) else 0.1
        flt.set_heading(course, course_heading_sd(self.options.init, speed), fx.v_ea_e[k], sd_v)
        self.known = True
        self.done = (float(t_tag), course)
        return f"heading set from the GNSS course {math.degrees(course):.1f} deg at {speed:.2f} m/s"
