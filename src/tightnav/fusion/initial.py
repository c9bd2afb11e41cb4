"""The filter's start state: :class:`InitialState` and :func:`initial_state_from_spp`.

Position, velocity and receiver clock(s) from SPP at the first suitable epoch inside the IMU
record, moved from the antenna to the IMU by the lever arm; attitude given, or from a moving
alignment (GNSS track and levelled accelerometers less the GNSS acceleration) above
:data:`MOVING_ALIGNMENT_SPEED_MPS`, or from a static alignment over the IMU data before the
start (:data:`ALIGNMENTS`). SI units: GPS s, m, m/s, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..constants import OMEGA_IE_RADPS
from ..frames import C_e_n, ecef_to_geodetic
from ..gnss.observables import GnssObservables
from ..gnss.rinex.nav import NavData
from ..gnss.spp import SPP_CHUNK_EPOCHS, SppOptions, SppResult, clock_systems, solve_spp
from ..imu.buffer import ImuBuffer
from ..imu.data import ImuData
from ..ins.alignment import align_moving, align_static
from ..options import ALIGNMENTS, Options
from ..rotation import euler321_to_dcm

__all__ = [
    "ALIGNMENTS",
    "INIT_HEAD_S",
    "MOVING_ALIGNMENT_SPEED_MPS",
    "InitialState",
    "initial_state_from_spp",
]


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


#: Horizontal speed (m/s) above which the GNSS track gives the heading.
MOVING_ALIGNMENT_SPEED_MPS = 2.0


#: IMU seconds first searched for a start epoch when the IMU is a stream (doubled as needed).
INIT_HEAD_S = 60.0


def initial_state_from_spp(
    gobs: GnssObservables,
    nav: NavData,
    imu: ImuData | ImuBuffer,
    options: Options,
    spp: SppResult | None = None,
) -> InitialState:
    """Start state from SPP at the first suitable epoch inside the IMU record.

    ``options.init``: with ``alignment = "given"`` the attitude ``attitude_deg`` (roll, pitch,
    yaw w.r.t. NED); the start is then the first epoch with a valid SPP position and velocity.
    Otherwise ``alignment``:

    - ``"moving"``: the first such epoch with a horizontal speed above
      :data:`MOVING_ALIGNMENT_SPEED_MPS`; heading from the GNSS track, roll and pitch from the
      accelerometers over the last second less the GNSS acceleration (differenced SPP
      velocities; :func:`tightnav.ins.alignment.align_moving`);
    - ``"static"``: levelling and gyrocompassing over up to ``static_s`` of IMU data
      before the first epoch (:func:`tightnav.ins.alignment.align_static`) — only meaningful
      for gyros that resolve the Earth rate (tactical grade and better; a MEMS gyro's bias
      makes the heading arbitrary);
    - ``"auto"``: moving when the first epoch is moving, else static.

    The IMU velocity is the antenna's minus the lever-arm rotation term ``C (ω × l)``.
    Without ``spp`` SPP is solved here, on :data:`~tightnav.gnss.spp.SPP_CHUNK_EPOCHS` epochs
    at a time from the start of the IMU data until a suitable epoch is found.

    With an :class:`~tightnav.imu.buffer.ImuBuffer` the search runs on the first
    :data:`INIT_HEAD_S` seconds of the samples it holds, doubled until a start is found or the
    data end (the samples read stay in the buffer for the filter).
    """
    ini = options.init
    rpy_rad = np.radians(ini.attitude_deg) if ini.attitude_deg is not None else None
    alignment = "auto" if ini.alignment == "given" else ini.alignment
    return _initial_state(gobs, nav, imu, options, rpy_rad, spp, alignment, ini.static_s)


def _initial_state(
    gobs: GnssObservables,
    nav: NavData,
    imu: ImuData | ImuBuffer,
    options: Options,
    rpy_rad: np.ndarray | None,
    spp: SppResult | None,
    alignment: str,
    static_window_s: float,
) -> InitialState:
    """:func:`initial_state_from_spp` with its options unpacked."""
    if isinstance(imu, ImuBuffer):
        t_first = float(imu.t[0] - imu.dt[0])  # of the samples held
        span = INIT_HEAD_S
        while True:
            head = imu.head(t_first + span)
            try:
                return _initial_state(
                    gobs, nav, head, options, rpy_rad, spp, alignment, static_window_s
                )
            except ValueError:
                if imu.exhausted and imu.t_end_gps_s <= t_first + span:
                    raise
                span *= 2.0
    opt = options.gnss
    t_imu0 = float(imu.t_gps_s[0] - imu.dt_s[0])
    args = (imu, options, rpy_rad, alignment, static_window_s)
    if spp is not None:
        k = _start_epoch(spp, imu, rpy_rad, alignment, 0, spp.t_gps_s.shape[0])
        if k is not None:
            return _initial_state_at(spp, k, *args)
    else:
        spp_opt = SppOptions(observables=opt)
        E = gobs.n_epochs
        k = int(np.searchsorted(gobs.t_rx_gps_s, t_imu0, side="left"))  # 1 s margin
        while k < E and gobs.t_rx_gps_s[k] < imu.t_gps_s[-1] + 1.0:
            # one epoch either side of the searched ones (the GNSS acceleration needs them)
            a, b = max(k - 1, 0), min(k + SPP_CHUNK_EPOCHS + 1, E)
            res = solve_spp(gobs.epochs(a, b), nav, spp_opt)
            j = _start_epoch(res, imu, rpy_rad, alignment, k - a, min(k + SPP_CHUNK_EPOCHS, E) - a)
            if j is not None:
                return _initial_state_at(res, j, *args)
            k += SPP_CHUNK_EPOCHS
    raise ValueError(
        "no epoch with a valid SPP position and velocity inside the IMU data"
        + (" while moving" if alignment == "moving" and rpy_rad is None else "")
    )


def _start_epoch(
    res: SppResult,
    imu: ImuData,
    rpy_rad: np.ndarray | None,
    alignment: str,
    k0: int,
    k1: int,
) -> int | None:
    """First epoch index in [k0, k1) of ``res`` suitable as the start (see
    :func:`initial_state_from_spp`), None when there is none."""
    t_imu0 = float(imu.t_gps_s[0] - imu.dt_s[0])
    sl = slice(k0, k1)
    ok = res.valid[sl] & np.all(np.isfinite(res.v_ea_e[sl]), axis=1)
    ok &= (res.t_gps_s[sl] > t_imu0 + 1.0) & (res.t_gps_s[sl] < imu.t_gps_s[-1])
    if rpy_rad is None and alignment == "moving":
        r_all = np.where(ok[:, None], res.r_ea_e[sl], 6.4e6)
        L_all, lam_all, _ = ecef_to_geodetic(r_all)
        v_n = np.einsum("eij,ej->ei", C_e_n(L_all, lam_all), np.nan_to_num(res.v_ea_e[sl]))
        ok &= np.hypot(v_n[:, 0], v_n[:, 1]) > MOVING_ALIGNMENT_SPEED_MPS
    idx = np.flatnonzero(ok)
    return int(idx[0]) + k0 if idx.size else None


def _initial_state_at(
    res: SppResult,
    k: int,
    imu: ImuData,
    options: Options,
    rpy_rad: np.ndarray | None,
    alignment: str,
    static_window_s: float,
) -> InitialState:
    """The start state at epoch ``k`` of the SPP result ``res``."""
    t_imu0 = float(imu.t_gps_s[0] - imu.dt_s[0])
    t0 = float(res.t_gps_s[k])
    r_a = np.asarray(res.r_ea_e[k], dtype=np.float64)
    v_a = np.asarray(res.v_ea_e[k], dtype=np.float64)
    L, lam, h = (float(a) for a in ecef_to_geodetic(r_a))
    Cen = C_e_n(L, lam)
    win = (imu.t_gps_s > t0 - 1.0) & (imu.t_gps_s <= t0)
    if not win.any():
        win = np.zeros(imu.n, dtype=bool)
        win[int(np.clip(np.searchsorted(imu.t_gps_s, t0), 0, imu.n - 1))] = True
    a_inc, u_inc = imu.increments()
    T_win = float(imu.dt_s[win].sum())
    f_mean = u_inc[win].sum(axis=0) / T_win
    w_mean = a_inc[win].sum(axis=0) / T_win
    if rpy_rad is not None:
        C_b_n = euler321_to_dcm(*np.asarray(rpy_rad, dtype=np.float64))
    else:
        v_n = Cen @ v_a
        moving = math.hypot(v_n[0], v_n[1]) > MOVING_ALIGNMENT_SPEED_MPS
        if alignment == "moving" or (alignment == "auto" and moving):
            C_b_n = euler321_to_dcm(*align_moving(f_mean, v_n, _gnss_acceleration(res, k, Cen)))
        else:
            dur = min(static_window_s, t0 - t_imu0)
            C_b_n = align_static(imu, L, h, t_start=t0 - dur, duration_s=dur).C_b_n
    C_b_e = Cen.T @ C_b_n
    lev = options.lever_arm
    r_b = r_a - C_b_e @ lev
    v_b = v_a - C_b_e @ np.cross(w_mean - C_b_e.T @ np.array([0.0, 0.0, OMEGA_IE_RADPS]), lev)
    systems = clock_systems(options.gnss.systems)
    isb = {
        s: float(res.isb_m[s][k])
        for s in systems[1:]
        if s in res.isb_m and np.isfinite(res.isb_m[s][k])
    }
    return InitialState(
        t_gps_s=t0,
        r_eb_e=r_b,
        v_eb_e=v_b,
        C_b_e=C_b_e,
        clock_m=float(res.clock_m[k]),
        clock_drift_mps=float(res.clock_drift_mps[k]),
        isb_m=isb,
        t_rx_gps_s=float(res.t_rx_gps_s[k]),
    )


def _gnss_acceleration(res: SppResult, k: int, C_e_n_k: np.ndarray) -> np.ndarray | None:
    """NED acceleration (m/s²) at SPP epoch ``k`` from the velocities of the neighbouring
    epochs (central, or one-sided at the ends); None when they are missing or > 2 s apart."""
    E = res.t_gps_s.shape[0]
    i0, i1 = max(k - 1, 0), min(k + 1, E - 1)
    if i1 == i0:
        return None
    dt = float(res.t_gps_s[i1] - res.t_gps_s[i0])
    dv = res.v_ea_e[i1] - res.v_ea_e[i0]
    if not (0.0 < dt <= 2.0 * (i1 - i0)) or not np.all(np.isfinite(dv)):
        return None
    return C_e_n_k @ (dv / dt)
