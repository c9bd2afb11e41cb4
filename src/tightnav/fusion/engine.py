"""The GNSS/INS time loop: strapdown INS + Kalman filter, tightly or loosely coupled.

:func:`run_tc` (or :class:`TcFilter` step by step) processes an IMU record and a GNSS file's
observables (:class:`tightnav.gnss.observables.GnssObservables`) with pseudorange and
range-rate measurements; :func:`run_lc` runs the same filter (one prediction, update and
feedback code path) on the SPP antenna position and velocity instead (loosely coupled; see its
docstring for R and coasting):

1. **Initialisation** (:func:`initial_state_from_spp`): position, velocity and receiver
   clock(s) from SPP at the first suitable epoch inside the IMU record; the antenna position
   and velocity are moved to the IMU by the lever arm; attitude given, or from a moving
   alignment (GNSS track, accelerometers levelled after removing the GNSS acceleration) above
   2 m/s, or from a static alignment over the IMU data before the start (``alignment``).
2. **Prediction** to the next epoch: the IMU increments, corrected by the current bias estimates,
   are integrated by :class:`tightnav.ins.mechanization.Strapdown` up to the signal reception
   time ``t_tag − ĉlk/c`` (the straddling IMU sample is split there). The covariance is
   propagated with the seed's Φ and Q' every ``propagation_interval_s`` (default 0.1 s; Φ from
   the state at the start of each step and the mean specific force over it); the clock with its
   drift.
3. **Clock-jump repair** (the seed's ``Clock_Reset_Flag``): when the median pseudorange
   innovation is larger than ``clock_jump_threshold_m`` and 6σ of its prediction, and the
   innovations agree with it (median absolute deviation below a quarter of the threshold),
   the receiver clock jumped (1 ms steering); with a single satellite only a jump within the
   threshold of whole milliseconds is accepted. The clock state is shifted by the median (rounded
   to a whole number of c·1 ms when within the threshold of one), the repaired clock keeps its
   covariance (the seed: "the residual clock error that has not been repaired is 0"), and the
   measurements are re-predicted. The jump never reaches the position states.
4. **Update** with the method of :class:`~tightnav.fusion.states.FilterConfig`: ``kf`` (optional
   χ² gate), ``iae`` or ``mls`` (:mod:`tightnav.fusion.robust`), ``K = P Hᵀ (H P Hᵀ + R)⁻¹``,
   ``x⁺ = x⁻ + K δz``, ``P⁺ = (I − K H) P⁻``. Any number of satellites (one is enough) updates.
5. **Closed-loop correction** (the seed's 6.11): ``C ← (I − [δψ×]) C`` (re-orthonormalised),
   ``v ← v − δv``, ``r ← r − δr``, biases ``+= x[BA], x[BG]``; navigation states reset to 0.

Output (:class:`TcSolution`) per GNSS epoch, memory O(epochs): time, IMU position/velocity,
antenna position, roll/pitch/yaw, biases, clock, drift, ISBs, ENU sigmas of position/velocity,
attitude sigmas (about N/E/D and of roll/pitch/yaw), satellites used and rejected, status,
repaired clock jumps, IMU gaps; per-epoch summaries of the standardised innovations
``δz / √diag(H P⁻ Hᵀ + R)`` (RMS of the pseudorange and of the range-rate rows, largest
magnitude, rows down-weighted by the robust weighting: four numbers per epoch, never the rows);
optionally the 9×9 navigation covariance per epoch (for consistency tests).
:meth:`TcSolution.to_solution` gives the solution-CSV table. ``progress=True`` draws a progress
bar on stderr when it is a terminal (redrawn every ~1 % of the epochs; nothing otherwise).

Smoother (``smoother=True``): during the forward pass the loop keeps per GNSS epoch (never per
IMU sample) the update correction ``x⁺ − x⁻``, ``P⁺``, ``P⁻`` and the epoch-to-epoch transition
Φ (the product of the sub-step Φs of the covariance steps); a backward RTS pass
(:mod:`tightnav.fusion.smoother`) then corrects the stored epochs — states, biases, clocks and
all sigmas (from ``P^s``). Only the GNSS-epoch rows are smoothed; the extra memory is three
n×n matrices per epoch (~7.8 kB for 18 states).

Speed: the prediction of an epoch (interval increments, strapdown, covariance steps, clock,
Φ for the smoother) is one compiled call, and so are the Kalman update and the feedback; the
per-epoch GNSS corrections (:func:`tightnav.gnss.observables.correct_epoch`) and the TC
measurement model (:func:`tightnav.fusion.tc.tc_measurements`) are NumPy and take most of the
~0.6 ms per epoch (``benchmarks/bench_filter.py``: 2.0–2.2 s for a simulated hour at 100 Hz
with 14 satellites at 1 Hz). Memory: the IMU is read through an
:class:`~tightnav.imu.buffer.ImuBuffer` — a whole record, or a stream of chunks of which about
two are held at a time; the GNSS observables are held whole (O(epochs)); output rows are kept
finished in blocks (~0.4 kB per row); SPP for the start and for LC is solved
:data:`~tightnav.gnss.spp.SPP_CHUNK_EPOCHS` epochs at a time; no per-sample covariance is
ever kept.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np
from numba import njit

from ..constants import C_MPS, OMEGA_IE_RADPS, WGS84_A_M, WGS84_E2
from ..frames import C_e_enu, C_e_n, ecef_to_geodetic
from ..gnss.observables import (
    EpochMeasurements,
    GnssObservables,
    ObservableOptions,
    correct_epoch,
    select,
)
from ..gnss.rinex.nav import NavData
from ..gnss.spp import (
    SHARED_CLOCK,
    SPP_CHUNK_EPOCHS,
    SppOptions,
    SppResult,
    solve_spp,
    solve_spp_chunked,
)
from ..imu.buffer import ImuBuffer
from ..imu.data import ImuData
from ..ins.alignment import align_moving, align_static

# the compiled strapdown and gravity kernels, reused in _predict_blocks_nb
from ..ins.mechanization import Strapdown, gravity_ecef_nb, integrate_increments_nb
from ..rotation import dcm_to_euler321, euler321_to_dcm
from . import robust
from .lc import lc_measurements
from .smoother import apply_smoothed_errors, rts_errors
from .states import (
    ATT,
    BA,
    BG,
    CLK,
    CLKD,
    N_BASE,
    POS,
    VEL,
    FilterConfig,
    initial_covariance,
    isb_index,
    n_states,
    propagate_covariance_nb,
    q_prime,
    systems_order,
    transition_nb,
)
from .tc import KIND_PSEUDORANGE, KIND_RANGE_RATE, MeasurementSet, tc_measurements

__all__ = [
    "ALIGNMENTS",
    "ROWS_BLOCK",
    "STATUS_IMU_END",
    "STATUS_INS",
    "STATUS_PREDICTED",
    "STATUS_LC",
    "STATUS_TC",
    "InitialState",
    "TcFilter",
    "TcSolution",
    "initial_state_from_spp",
    "lc_spp_options",
    "run_lc",
    "run_tc",
]

STATUS_TC = "tc"  #: updated with GNSS measurements (tightly coupled)
STATUS_LC = "lc"  #: updated with an SPP position/velocity (loosely coupled)
STATUS_INS = "ins"  #: no usable measurement: INS only
STATUS_IMU_END = "imu-end"  #: IMU data ended before the epoch (not output)
#: a row between GNSS epochs (``output_rate_hz`` of :func:`run_tc`): the INS prediction
STATUS_PREDICTED = "predicted"

#: One millisecond of receiver clock, in metres.
MS_M = C_MPS * 1e-3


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


@dataclass
class TcSolution:
    """Per-epoch output of the filter (arrays of length E)."""

    t_gps_s: np.ndarray  #: time of the state (signal reception time), GPS s
    t_rx_gps_s: np.ndarray  #: receiver time tag of the epoch (predicted rows: the state time)
    r_eb_e: np.ndarray  #: (E, 3) IMU position (m)
    v_eb_e: np.ndarray  #: (E, 3) IMU velocity (m/s)
    r_ea_e: np.ndarray  #: (E, 3) antenna position (m)
    rpy_rad: np.ndarray  #: (E, 3) roll, pitch, yaw w.r.t. NED
    accel_bias_mps2: np.ndarray  #: (E, 3)
    gyro_bias_radps: np.ndarray  #: (E, 3)
    clock_m: np.ndarray  #: (E,) receiver clock of the reference system (m)
    clock_drift_mps: np.ndarray  #: (E,)
    isb_m: np.ndarray  #: (E, n_sys − 1) ISBs of the other clock systems (m)
    sd_enu_m: np.ndarray  #: (E, 3) position sigmas east, north, up
    sd_v_enu_mps: np.ndarray  #: (E, 3)
    sd_att_ned_rad: np.ndarray  #: (E, 3) attitude-error sigmas about north, east, down
    sd_rpy_rad: np.ndarray  #: (E, 3) sigmas of roll, pitch, yaw (first order)
    num_sats: np.ndarray  #: (E,) satellites with an accepted pseudorange
    num_rejected: np.ndarray  #: (E,) measurement rows rejected (gate / zero weight)
    #: (E,) STATUS_TC / STATUS_LC (updated), STATUS_INS (coasting) or STATUS_PREDICTED (a row
    #: between epochs, with ``output_rate_hz``)
    status: np.ndarray
    #: (E,) RMS of the standardised pseudorange innovations ``δz / √diag(H P⁻ Hᵀ + R)`` of
    #: the epoch (nominal R, every row before robust weighting; LC: of the position rows);
    #: ~1 for a consistent filter, NaN without an update. Always of the forward pass.
    innov_rms_pr: np.ndarray
    #: (E,) the same for the range-rate rows (LC: the velocity rows)
    innov_rms_rr: np.ndarray
    #: (E,) largest |standardised innovation| of the epoch over all rows (NaN: no update)
    innov_max_abs: np.ndarray
    #: (E,) rows down-weighted but not rejected by the robust weighting (gain > 1)
    num_downweighted: np.ndarray
    clock_systems: tuple[str, ...] = ()
    clock_jumps: list[tuple[float, float]] = field(default_factory=list)  #: (t_rx, shift m)
    #: IMU gaps (start, end GPS s) inside the processed span: intervals longer than 1.5 times
    #: the nominal (or median) sample interval, bridged at the rates of the sample that ends
    #: the gap (for increments, those over its nominal interval: the samples were lost)
    imu_gaps: list[tuple[float, float]] = field(default_factory=list)
    P_nav: np.ndarray | None = None  #: (E, 9, 9) covariance of ATT, VEL, POS errors (ECEF)
    #: True when the rows are the RTS-smoothed states (states, biases, clocks and sigmas)
    smoothed: bool = False

    @property
    def n(self) -> int:
        """Number of output epochs."""
        return int(self.t_gps_s.shape[0])

    def to_solution(self, point: str = "imu") -> object:
        """The epochs as a :class:`tightnav.io.solution.Solution` (the solution-CSV contract):
        position of the IMU (``point="imu"``) or of the antenna (``"antenna"``), velocity of
        the IMU, attitude, sigmas, satellites used, ``mode`` = ``tc``, ``lc`` or ``ins``, and
        the clock, drift, biases and ISBs as extra columns."""
        from ..io.solution import Solution
        from ..time import SECONDS_PER_WEEK

        if point not in ("imu", "antenna"):
            raise ValueError(f"point must be 'imu' or 'antenna', got {point!r}")
        week = np.floor(self.t_gps_s / SECONDS_PER_WEEK).astype(np.int64)
        extra: dict[str, np.ndarray] = {
            "clock_m": self.clock_m,
            "clock_drift_mps": self.clock_drift_mps,
        }
        for i, ax in enumerate("xyz"):
            extra[f"accel_bias_{ax}_mps2"] = self.accel_bias_mps2[:, i]
            extra[f"gyro_bias_{ax}_radps"] = self.gyro_bias_radps[:, i]
        for i, s in enumerate(self.clock_systems[1:]):
            extra[f"isb_{s}_m"] = self.isb_m[:, i]
        return Solution(
            gps_week=week,
            gps_tow_s=self.t_gps_s - week * SECONDS_PER_WEEK,
            r_eb_e=self.r_eb_e if point == "imu" else self.r_ea_e,
            v_eb_e=self.v_eb_e,
            num_sats=self.num_sats,
            mode=np.where(np.isin(self.status, (STATUS_TC, STATUS_LC)), self.status, "ins"),
            rpy_rad=self.rpy_rad,
            sd_enu_m=self.sd_enu_m,
            sd_v_enu_mps=self.sd_v_enu_mps,
            sd_rpy_rad=self.sd_rpy_rad,
            extra=extra,
        )


#: Alignment choices of :func:`initial_state_from_spp`.
ALIGNMENTS = ("auto", "moving", "static")
#: Horizontal speed (m/s) above which the GNSS track gives the heading.
MOVING_ALIGNMENT_SPEED_MPS = 2.0


#: IMU seconds first searched for a start epoch when the IMU is a stream (doubled as needed).
INIT_HEAD_S = 60.0


def initial_state_from_spp(
    gobs: GnssObservables,
    nav: NavData,
    imu: ImuData | ImuBuffer,
    config: FilterConfig,
    options: ObservableOptions | None = None,
    rpy_rad: np.ndarray | None = None,
    spp: SppResult | None = None,
    alignment: str = "auto",
    static_window_s: float = 60.0,
) -> InitialState:
    """Start state from SPP at the first suitable epoch inside the IMU record.

    ``rpy_rad``: attitude w.r.t. NED when known (rad); the start is then the first epoch with a
    valid SPP position and velocity. Otherwise ``alignment``:

    - ``"moving"``: the first such epoch with a horizontal speed above
      :data:`MOVING_ALIGNMENT_SPEED_MPS`; heading from the GNSS track, roll and pitch from the
      accelerometers over the last second less the GNSS acceleration (differenced SPP
      velocities; :func:`tightnav.ins.alignment.align_moving`);
    - ``"static"``: levelling and gyrocompassing over up to ``static_window_s`` of IMU data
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
    if alignment not in ALIGNMENTS:
        raise ValueError(f"alignment must be one of {', '.join(ALIGNMENTS)}, got {alignment!r}")
    if isinstance(imu, ImuBuffer):
        t_first = float(imu.t[0] - imu.dt[0])  # of the samples held
        span = INIT_HEAD_S
        while True:
            head = imu.head(t_first + span)
            try:
                return initial_state_from_spp(
                    gobs, nav, head, config, options, rpy_rad, spp, alignment, static_window_s
                )
            except ValueError:
                if imu.exhausted and imu.t_end_gps_s <= t_first + span:
                    raise
                span *= 2.0
    opt = options or ObservableOptions(systems=config.systems)
    t_imu0 = float(imu.t_gps_s[0] - imu.dt_s[0])
    args = (imu, config, rpy_rad, alignment, static_window_s)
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
    config: FilterConfig,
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
    lev = config.lever_arm
    r_b = r_a - C_b_e @ lev
    v_b = v_a - C_b_e @ np.cross(w_mean - C_b_e.T @ np.array([0.0, 0.0, OMEGA_IE_RADPS]), lev)
    systems = systems_order(config.systems)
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


class TcFilter:
    """The filter state and its steps (:meth:`predict_to`, :meth:`update_epoch`).

    Holds the strapdown nominal state, the bias estimates, the state vector ``x`` (only clock,
    drift and ISB non-zero between epochs) and the covariance ``P``.
    """

    def __init__(self, config: FilterConfig, init: InitialState, imu: ImuData | ImuBuffer) -> None:
        self.config = config
        self.systems = systems_order(config.systems)
        self.n = n_states(len(self.systems))
        self.sd = Strapdown(
            init.r_eb_e,
            init.v_eb_e,
            init.C_b_e,
            init.t_gps_s,
            coning_sculling=config.coning_sculling,
            precise=True,
        )
        self.b_a = np.array(init.accel_bias_mps2, dtype=np.float64)
        self.b_g = np.array(init.gyro_bias_radps, dtype=np.float64)
        self.x = np.zeros(self.n)
        self.x[CLK] = init.clock_m
        self.x[CLKD] = init.clock_drift_mps
        for i, s in enumerate(self.systems[1:], start=1):
            self.x[isb_index(i)] = init.isb_m.get(s, 0.0)
        self.P = initial_covariance(config, len(self.systems))
        self._q_rate = np.diag(q_prime(config, 1.0, self.n)).copy()
        #: the IMU samples around the filter time (a whole record or a stream of chunks)
        self.imu = imu if isinstance(imu, ImuBuffer) else ImuBuffer(imu)
        self._isb_of = {s: isb_index(i) for i, s in enumerate(self.systems[1:], start=1)}
        self._sys_map = {s: s for s in self.systems}
        for s, ref in SHARED_CLOCK.items():
            if ref in self.systems and s not in self.systems:
                self._sys_map[s] = ref
        #: accumulate the product of the sub-step Φs in :attr:`Phi` (for the smoother)
        self.track_transition = False
        #: transition since the last :meth:`reset_transition` (when tracked)
        self.Phi = np.eye(self.n)
        #: the last update's correction ``x⁺ − x⁻`` (before feedback) and its prior covariance
        self.last_dx = np.zeros(self.n)
        self.last_P_prior = self.P
        #: the last update's standardised innovations ``δz / √diag(H P⁻ Hᵀ + R)`` (nominal R,
        #: all rows, before any robust weighting), their kinds and the final robust gains;
        #: None before the first update
        self.last_innov: np.ndarray | None = None
        self.last_kind: np.ndarray | None = None
        self.last_gains: np.ndarray | None = None

    # -- prediction ------------------------------------------------------------------------

    @property
    def t_gps_s(self) -> float:
        """Time of the nominal state (GPS s)."""
        return self.sd.t_gps_s

    @property
    def imu_gaps(self) -> list[tuple[float, float]]:
        """(start, end) GPS s of every IMU gap met so far (bridged; see :mod:`..imu.buffer`)."""
        return self.imu.gaps

    def imu_covers(self, t_gps_s: float) -> bool:
        """True when the IMU data reach ``t_gps_s`` (reading further chunks when needed)."""
        return self.imu.extend_to(t_gps_s)

    def mean_rates(self, t_a: float, t_b: float) -> tuple[np.ndarray, np.ndarray]:
        """Bias-corrected mean (f_ib_b m/s², omega_ib_b rad/s) of the samples ending in
        (t_a, t_b] (at least one sample: the one ending after ``t_a``)."""
        b = self.imu
        i0 = int(np.searchsorted(b.t, t_a, side="right"))
        i1 = int(np.searchsorted(b.t, t_b, side="right"))
        i0 = min(i0, b.t.shape[0] - 1)
        i1 = max(i1, i0 + 1)
        T = float(b.dt[i0:i1].sum())
        f = b.u[i0:i1].sum(axis=0) / T - self.b_a
        w = b.a[i0:i1].sum(axis=0) / T - self.b_g
        return f, w

    def _interval_increments(
        self, t_a: float, t_b: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Bias-corrected increments ``(dtheta, dvel, dt, t_end)`` covering (t_a, t_b]: the
        samples inside, the straddling ones split linearly (constant rates over a sample)."""
        b = self.imu
        return _interval_nb(b.t, b.dt, b.a, b.u, self.b_g, self.b_a, t_a, t_b)

    def predict_to(self, t_end_gps_s: float) -> bool:
        """Propagate the nominal state, clock and covariance to ``t_end_gps_s`` (GPS s).

        The IMU increments of the interval (edge samples split, :func:`_interval_nb`) are
        integrated in blocks of about ``propagation_interval_s``; after each block the
        covariance is propagated with Φ from the block's start state and its mean specific
        force (the compiled step of :func:`~tightnav.fusion.states.covariance_step`), and with
        :attr:`track_transition` the block's Φ is multiplied into :attr:`Phi` — all in one
        compiled call (:func:`_predict_blocks_nb`). Returns False (stopping at the end of the
        data) when the IMU record ends before ``t_end_gps_s``.
        """
        t_end = float(t_end_gps_s)
        sd = self.sd
        t_a = sd.t_gps_s
        if t_end <= t_a:
            return True
        self.imu.extend_to(t_end)
        self.imu.release_before(t_a)
        a, u, d, end = self._interval_increments(t_a, t_end)
        if d.size == 0:
            return False
        bounds = _block_bounds_nb(end, float(t_a), float(self.config.propagation_interval_s))
        self.P, t_b, self.Phi = _predict_blocks_nb(
            sd.r_eb_e, sd.v_eb_e, sd.C_b_e, sd.prev_increments, a, u, d, end, bounds, float(t_a),
            self.P, self._q_rate, self.x, sd.coning_sculling, sd.precise, OMEGA_IE_RADPS,
            self.track_transition, self.Phi,
        )  # fmt: skip
        sd.t_gps_s = float(t_b)
        return bool(sd.t_gps_s >= t_end - 1e-9)

    def reset_transition(self) -> None:
        """Restart the accumulated transition :attr:`Phi` at the identity."""
        self.Phi = np.eye(self.n)

    # -- update ------------------------------------------------------------------------------

    def isb_columns(self, system: np.ndarray) -> np.ndarray:
        """ISB state index per satellite system letter (−1: reference clock system)."""
        out = np.full(system.shape, -1, dtype=np.int64)
        for s, col in self._isb_of.items():
            out[system == s] = col
        for s, ref in self._sys_map.items():
            if s != ref and ref in self._isb_of:
                out[system == s] = self._isb_of[ref]
        return out

    def measurements(
        self,
        meas: EpochMeasurements,
        t_rx_gps_s: float,
        omega_ib_b: np.ndarray | None = None,
    ) -> MeasurementSet:
        """The TC measurement set for the current nominal state (reception time from the
        current clock estimate). ``omega_ib_b``: the bias-corrected angular rate (rad/s) at
        the state time when already known (default: from the last IMU sample)."""
        w = omega_ib_b
        if w is None:
            _, w = self.mean_rates(self.sd.t_gps_s - 1e-6, self.sd.t_gps_s)
        t_true = t_rx_gps_s - self.x[CLK] / C_MPS
        return tc_measurements(
            meas,
            self.sd.r_eb_e,
            self.sd.v_eb_e,
            self.sd.C_b_e,
            w,
            self.x,
            self.isb_columns(meas.system),
            self.config,
            dt_s=self.sd.t_gps_s - t_true,
        )

    def repair_clock_jump(self, ms: MeasurementSet) -> float:
        """Detect a receiver clock jump in the pseudorange innovations; shift the clock state.

        Returns the shift applied (m), 0 when no jump was detected.
        """
        cfg = self.config
        if not cfg.clock_jump_repair:
            return 0.0
        pr = ms.kind == KIND_PSEUDORANGE
        if pr.sum() == 0:
            return 0.0
        dz = ms.dz[pr]
        if float(np.abs(dz).max()) <= cfg.clock_jump_threshold_m:
            return 0.0  # |median| ≤ max |dz|: no candidate (the test below would fail)
        common = float(np.median(dz))
        sig = math.sqrt(self.P[CLK, CLK] + float(np.median(np.diag(ms.R)[pr])))
        if abs(common) <= max(cfg.clock_jump_threshold_m, 6.0 * sig):
            return 0.0
        n_ms = round(common / MS_M)
        near_ms = n_ms != 0 and abs(common - n_ms * MS_M) < cfg.clock_jump_threshold_m
        if dz.size == 1:
            # one satellite cannot confirm a common offset: accept whole milliseconds only
            if not near_ms:
                return 0.0
        elif float(np.median(np.abs(dz - common))) > 0.25 * cfg.clock_jump_threshold_m:
            return 0.0
        shift = n_ms * MS_M if near_ms else common
        self.x[CLK] += shift
        return shift

    @staticmethod
    def _weighted_R(R: np.ndarray, gains: np.ndarray, use: np.ndarray) -> np.ndarray:
        """``R`` of the rows ``use`` with variances inflated by ``gains``: ``G½ R G½`` (for a
        diagonal ``R`` (TC) the variances times the gains; correlations kept otherwise)."""
        s = np.sqrt(gains[use])
        return R[np.ix_(use, use)] * s[:, None] * s[None, :]

    def _solve(self, ms: MeasurementSet, gains: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Kalman update of the prior (self.x, self.P) with R·gains; returns (x⁺, P⁺)."""
        use = gains < robust.REJECTED_GAIN
        if use.all() and (gains == 1.0).all():
            H, dz, R = ms.H, ms.dz, ms.R
        else:
            H = ms.H[use]
            dz = ms.dz[use]
            R = self._weighted_R(ms.R, gains, use)
        if H.shape[0] == 0:
            return self.x.copy(), self.P.copy()
        return _kalman_update_nb(
            self.x,
            self.P,
            np.ascontiguousarray(H, dtype=np.float64),
            np.ascontiguousarray(dz, dtype=np.float64),
            np.ascontiguousarray(R, dtype=np.float64),
        )

    def update(self, ms: MeasurementSet) -> np.ndarray:
        """Measurement update with the configured method; returns the accepted-row mask.

        ``kf``: one update (rows failing the optional χ² gate removed). ``iae``: variances
        inflated by the IGG-III gain of the standardised innovations, one update. ``mls``:
        update, standardised post-fit residuals (with the variances of that update), gains
        multiplied by their IGG-III gain, re-update from the same prior; until the gains stop
        changing or ``mls_iterations`` re-updates. Rows at :data:`robust.REJECTED_GAIN` are
        dropped. The state is fed back (:meth:`_feedback`) afterwards.
        """
        cfg = self.config
        m = ms.m
        gains = np.ones(m)
        HP = ms.H @ self.P
        s2 = np.einsum("ij,ij->i", HP, ms.H) + np.diag(ms.R)
        self.last_innov = ms.dz / np.sqrt(np.maximum(s2, 1e-300))
        self.last_kind = ms.kind
        if cfg.method == "kf":
            if cfg.chi2_gate is not None:
                ok = robust.chi2_gate(ms.dz, ms.H, self.P, ms.R, cfg.chi2_gate)
                gains[~ok] = robust.REJECTED_GAIN
            x, P = self._solve(ms, gains)
        elif cfg.method == "iae":
            gains = robust.iae_gain(ms.dz, ms.H, self.P, ms.R, cfg.k0, cfg.k1)
            x, P = self._solve(ms, gains)
        else:  # mls
            x, P = self._solve(ms, gains)
            for _ in range(cfg.mls_iterations):
                use = gains < robust.REJECTED_GAIN
                if use.sum() == 0:
                    break
                R_used = self._weighted_R(ms.R, gains, use)
                v, _ = robust.mls_standardised_residuals(ms.dz[use], ms.H[use], self.P, R_used)
                new = gains.copy()
                new[use] = gains[use] * robust.igg3_gain(v, cfg.k0, cfg.k1)
                new = np.minimum(new, robust.REJECTED_GAIN)
                if np.allclose(new, gains):
                    break
                gains = new
                x, P = self._solve(ms, gains)
        self.last_dx = x - self.x
        self.last_P_prior = self.P
        self.last_gains = gains
        self.x, self.P = x, P
        self._feedback()
        return gains < robust.REJECTED_GAIN

    def _feedback(self) -> None:
        """Closed-loop correction of the nominal state and biases; navigation errors → 0."""
        x = self.x
        # in place on the strapdown state: r ← r − δr, v ← v − δv, C ← orth((I − [δψ×]) C)
        _feedback_nb(self.sd.r_eb_e, self.sd.v_eb_e, self.sd.C_b_e, x)
        self.b_a = self.b_a + x[BA]
        self.b_g = self.b_g + x[BG]
        x[:CLK] = 0.0


@njit(cache=True)
def _interval_nb(
    t: np.ndarray,
    dt: np.ndarray,
    A: np.ndarray,
    U: np.ndarray,
    b_g: np.ndarray,
    b_a: np.ndarray,
    t_a: float,
    t_b: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Compiled :meth:`TcFilter._interval_increments`: the samples ending in (t_a, t_b] and the
    one straddling ``t_b``, bias-corrected (``A − b_g dt``, ``U − b_a dt``), the first and last
    split linearly at ``t_a``/``t_b``; zero-length pieces dropped."""
    n = t.shape[0]
    i0 = np.searchsorted(t, t_a, side="right")  # first sample ending after t_a
    if i0 >= n:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0)
    i1 = min(np.searchsorted(t, t_b, side="left"), n - 1)
    m = i1 - i0 + 1
    a = np.empty((m, 3))
    u = np.empty((m, 3))
    d = dt[i0 : i1 + 1].copy()
    end = t[i0 : i1 + 1].copy()
    for j in range(m):
        for c in range(3):
            a[j, c] = A[i0 + j, c] - b_g[c] * d[j]
            u[j, c] = U[i0 + j, c] - b_a[c] * d[j]
    for e in range(1 if m == 1 else 2):  # one sample is both the first and the last
        jj = 0 if e == 0 else m - 1
        k = i0 + jj
        s_k = t[k] - dt[k]
        lo, hi = max(s_k, t_a), min(t[k], t_b)
        if lo > s_k or hi < t[k]:
            frac = (hi - lo) / dt[k] if hi > lo else 0.0
            for c in range(3):
                a[jj, c] *= frac
                u[jj, c] *= frac
            d[jj] = max(hi - lo, 0.0)
            end[jj] = hi
    keep = d > 0.0
    if not keep.all():
        return a[keep], u[keep], d[keep], end[keep]
    return a, u, d, end


@njit(cache=True)
def _block_bounds_nb(end: np.ndarray, t_a: float, step: float) -> np.ndarray:
    """Row bounds of the covariance blocks of about ``step`` s in the increments ending at
    ``end`` (an interval starting at ``t_a``): ``[0, …, len(end)]``, strictly increasing."""
    m = end.shape[0]
    n_blk = max(1, int(round((end[m - 1] - t_a) / step)))
    out = np.empty(n_blk + 1, dtype=np.int64)
    out[0] = 0
    k = 1
    for i in range(1, n_blk):
        e = np.searchsorted(end - t_a, step * i - 1e-9, side="left") + 1
        e = min(max(e, 1), m)
        if e > out[k - 1]:
            out[k] = e
            k += 1
    if m > out[k - 1]:
        out[k] = m
        k += 1
    return out[:k]


@njit(cache=True)
def _kalman_update_nb(
    x: np.ndarray, P: np.ndarray, H: np.ndarray, dz: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``K = P Hᵀ (H P Hᵀ + R)⁻¹``, ``x⁺ = x + K δz``, ``P⁺ = (I − K H) P`` (symmetrised)."""
    PHt = P @ H.T
    S = H @ PHt + R
    K = np.linalg.solve(S, PHt.T).T
    xn = x + K @ dz
    IKH = np.eye(P.shape[0]) - K @ H
    Pn = IKH @ P
    return xn, 0.5 * (Pn + Pn.T)


@njit(cache=True)
def _feedback_nb(r: np.ndarray, v: np.ndarray, C: np.ndarray, x: np.ndarray) -> None:
    """Closed-loop correction in place: ``r −= x[POS]``, ``v −= x[VEL]``, ``C ← (I −
    [δψ×]) C`` re-orthonormalised (``U Vᵀ`` of its SVD with ``det = +1``, as
    :func:`tightnav.rotation.orthonormalize`)."""
    for i in range(3):
        r[i] -= x[6 + i]
        v[i] -= x[3 + i]
    M = np.eye(3)
    M[0, 1], M[0, 2] = x[2], -x[1]
    M[1, 0], M[1, 2] = -x[2], x[0]
    M[2, 0], M[2, 1] = x[1], -x[0]
    M = M @ C
    U, _, Vt = np.linalg.svd(M)
    if np.linalg.det(U @ Vt) < 0.0:
        U[:, 2] *= -1.0
    C[:, :] = U @ Vt


@njit(cache=True)
def _gravity_terms_nb(r: np.ndarray) -> tuple[np.ndarray, float]:
    """Compiled :func:`~tightnav.fusion.states.gravity_gradient_terms`: gravity (m/s²) and
    the geocentric radius of the ellipsoid (m) at the geodetic latitude of ``r`` (the same
    fixed-point latitude iteration as :func:`tightnav.frames.ecef_to_geodetic`)."""
    x, y, z = r[0], r[1], r[2]
    p = math.sqrt(x * x + y * y)
    zk = z
    for _ in range(8):
        rho = math.sqrt(p * p + zk * zk)
        sinp = zk / rho if rho > 0.0 else 0.0
        zk = z + WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sinp * sinp) * WGS84_E2 * sinp
    lat = math.atan2(zk, p)
    sl, cl = math.sin(lat), math.cos(lat)
    R_E = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sl * sl)
    r_eS = R_E * math.sqrt(cl * cl + (1.0 - WGS84_E2) ** 2 * sl * sl)
    gx, gy, gz = gravity_ecef_nb(x, y, z)
    return np.array([gx, gy, gz]), r_eS


@njit(cache=True)
def _predict_blocks_nb(
    r: np.ndarray,
    v: np.ndarray,
    C: np.ndarray,
    prev: np.ndarray,
    a: np.ndarray,
    u: np.ndarray,
    d: np.ndarray,
    end: np.ndarray,
    bounds: np.ndarray,
    t0: float,
    P: np.ndarray,
    q_rate: np.ndarray,
    x: np.ndarray,
    cs: bool,
    precise: bool,
    w_ie: float,
    track: bool,
    Phi: np.ndarray,
) -> tuple[np.ndarray, float, np.ndarray]:
    """The prediction loop of :meth:`TcFilter.predict_to` compiled: for each block
    ``bounds[b]:bounds[b+1]`` of the bias-corrected increments, the strapdown steps (in place on
    ``r``, ``v``, ``C``, ``prev``), the covariance step with Φ from the block's start state and
    mean specific force (gravity terms at the interval's start), the clock prediction (in
    place on ``x``); with ``track`` the block's Φ (the same
    :func:`~tightnav.fusion.states.transition_nb`) multiplied into ``Phi``. Returns (P⁻, time
    of the state, Phi)."""
    g, r_eS = _gravity_terms_nb(r)
    e3 = np.zeros((0, 3))
    e33 = np.zeros((0, 3, 3))
    f = np.zeros(3)
    t = t0
    for b in range(bounds.shape[0] - 1):
        c0, c1 = bounds[b], bounds[b + 1]
        tau = end[c1 - 1] - t
        T = 0.0
        f[:] = 0.0
        for i in range(c0, c1):
            T += d[i]
            for j in range(3):
                f[j] += u[i, j]
        f /= T
        C0 = C.copy()
        r0 = r.copy()
        integrate_increments_nb(
            r, v, C, prev, a[c0:c1], u[c0:c1], d[c0:c1], cs, precise, e3, e3, e33
        )
        t = end[c1 - 1]
        Phi_b = transition_nb(P.shape[0], tau, C0, f, r0, g, r_eS, w_ie)
        P = propagate_covariance_nb(P, Phi_b, q_rate, tau)
        if track:
            Phi = Phi_b @ Phi
        x[CLK] += tau * x[CLKD]
    return P, t, Phi


def _out_arrays(E: int, n_isb: int) -> dict[str, np.ndarray]:
    nan3 = lambda: np.full((E, 3), np.nan)  # noqa: E731
    d = {
        "t_gps_s": np.full(E, np.nan),
        "t_rx_gps_s": np.full(E, np.nan),
        "r_eb_e": nan3(),
        "v_eb_e": nan3(),
        "C_b_e": np.full((E, 3, 3), np.nan),
        "accel_bias_mps2": nan3(),
        "gyro_bias_radps": nan3(),
        "clock_m": np.full(E, np.nan),
        "clock_drift_mps": np.full(E, np.nan),
        "isb_m": np.full((E, n_isb), np.nan),
        "P_nav": np.full((E, 9, 9), np.nan),
        "num_sats": np.zeros(E, dtype=np.int64),
        "num_rejected": np.zeros(E, dtype=np.int64),
        "status": np.full(E, "", dtype="U10"),
        "innov_rms_pr": np.full(E, np.nan),
        "innov_rms_rr": np.full(E, np.nan),
        "innov_max_abs": np.full(E, np.nan),
        "num_downweighted": np.zeros(E, dtype=np.int64),
    }
    return d


#: Output rows per block of :class:`_Rows`.
ROWS_BLOCK = 4096


class _Rows:
    """The output rows of a run, stored in blocks of :data:`ROWS_BLOCK`.

    ``keep_raw`` (the smoother needs the raw states and covariances of every epoch): blocks
    are kept as stored and finished at the end; otherwise each full block is finished at once
    (:func:`_finish`: antenna position, Euler angles, sigmas) and its 9×9 covariances dropped
    unless ``keep_P`` — about 0.4 kB per row, whatever the output rate. With ``sink`` every
    finished block is passed to it and only its epoch rows are kept (not the
    :data:`STATUS_PREDICTED` ones), so that IMU-rate output needs no memory per row.
    """

    def __init__(
        self,
        n_isb: int,
        lever_arm: np.ndarray,
        keep_raw: bool,
        keep_P: bool,
        sink: Callable[[dict[str, np.ndarray]], None] | None = None,
    ) -> None:
        if keep_raw and sink is not None:
            raise ValueError("rows for a sink are finished block by block: not with keep_raw")
        self._sink = sink
        self._n_isb = n_isb
        self._lever = lever_arm
        self._keep_raw = keep_raw
        self._keep_P = keep_P
        self._blocks: list[dict[str, np.ndarray]] = []
        self._cur = _out_arrays(ROWS_BLOCK, n_isb)
        self._j = 0
        self.n = 0

    def slot(self) -> tuple[dict[str, np.ndarray], int]:
        """The block and row index to store the next row in (then :meth:`commit`)."""
        if self._j == ROWS_BLOCK:
            self._close()
        return self._cur, self._j

    def commit(self) -> None:
        self._j += 1
        self.n += 1

    def _close(self) -> None:
        part = {k: v[: self._j] for k, v in self._cur.items()}
        if not self._keep_raw:
            _finish(part, self._lever)
            if not self._keep_P:
                del part["P_nav"]
            if self._sink is not None:
                if self._j:
                    self._sink(part)
                keep = part["status"] != STATUS_PREDICTED
                part = {k: v[keep] for k, v in part.items()}
        self._blocks.append(part)
        self._cur = _out_arrays(ROWS_BLOCK, self._n_isb)
        self._j = 0

    def result(self) -> dict[str, np.ndarray]:
        """All rows, concatenated (raw when ``keep_raw``, else finished)."""
        self._close()
        return {k: np.concatenate([b[k] for b in self._blocks]) for k in self._blocks[0]}


def output_times_fn(
    rate: float | str | None, imu: ImuBuffer
) -> Callable[[float, float], np.ndarray] | None:
    """The times of the rows between epochs for ``output_rate_hz`` (see :func:`run_tc`):
    a function of (t_a, t_b) GPS s giving the times strictly inside, at least half an IMU
    interval from both ends; None for epochs only."""
    if rate is None:
        return None
    if rate == "imu":

        def at_samples(t_a: float, t_b: float) -> np.ndarray:
            m = 0.5 * imu.nominal_dt_s
            i0 = int(np.searchsorted(imu.t, t_a + m, side="right"))
            i1 = int(np.searchsorted(imu.t, t_b - m, side="left"))
            return imu.t[i0:i1]

        return at_samples
    if isinstance(rate, str) or not float(rate) > 0.0:
        raise ValueError(f"output_rate_hz must be a positive number or 'imu', got {rate!r}")
    step = 1.0 / float(rate)

    def on_grid(t_a: float, t_b: float) -> np.ndarray:
        m = 0.5 * imu.nominal_dt_s
        k0 = math.floor((t_a + m) / step) + 1
        k1 = math.ceil((t_b - m) / step) - 1
        return np.arange(k0, k1 + 1) * step if k1 >= k0 else np.zeros(0)

    return on_grid


def run_tc(
    gobs: GnssObservables,
    nav: NavData,
    imu: ImuData | ImuBuffer,
    config: FilterConfig,
    init: InitialState | None = None,
    options: ObservableOptions | None = None,
    store_covariance: bool = False,
    smoother: bool = False,
    progress: bool = False,
    output_rate_hz: float | str | None = None,
    row_sink: Callable[[TcSolution], None] | None = None,
) -> TcSolution:
    """Tightly coupled GNSS/INS over the whole record (module docstring).

    ``gobs``/``nav``: GNSS observables and navigation data; ``imu``: FRD IMU record in GPS time,
    whole or as an :class:`~tightnav.imu.buffer.ImuBuffer` over a stream of chunks (then only
    about two chunks are held at a time);
    ``init``: start state (default :func:`initial_state_from_spp`); ``options``: the observable
    options (elevation mask, atmosphere) used for the per-epoch corrections. Satellites of
    systems not in ``config.systems`` are not used (they would have no clock state).
    ``store_covariance``: keep the 9×9 navigation covariance per epoch (``P_nav``);
    ``smoother``: return the RTS-smoothed epochs (:func:`_smooth`); ``progress``: show a
    progress bar on stderr when it is a terminal (nothing otherwise; :class:`_ProgressBar`).
    ``output_rate_hz``: rows between the epochs too, with status :data:`STATUS_PREDICTED` (the
    INS prediction and its propagated covariance): ``"imu"`` at every IMU sample, a number on
    the grid of multiples of ``1/output_rate_hz`` GPS s (not with ``smoother``); rows are
    finished in blocks (:class:`_Rows`), ~0.4 kB per row in memory — or, with ``row_sink``,
    handed to it block by block as :class:`TcSolution` pieces (all rows, in time order) while
    the returned solution keeps only the epoch rows.
    """
    opt = options or ObservableOptions(systems=config.systems)
    if init is None:
        init = initial_state_from_spp(gobs, nav, imu, config, opt)
    flt = TcFilter(config, init, imu)
    jumps: list[tuple[float, float]] = []
    lever = config.lever_arm
    allowed = set(config.systems)

    def target(k: int, t_tag: float, clk_pred_m: float) -> float:
        return t_tag - clk_pred_m / C_MPS

    def epoch(k: int, t_tag: float) -> tuple[int, int, str]:
        if gobs.epoch_start[k + 1] <= gobs.epoch_start[k]:
            return 0, 0, STATUS_INS
        _, w = flt.mean_rates(flt.t_gps_s - 1e-6, flt.t_gps_s)
        sd = flt.sd
        r_a = sd.r_eb_e + sd.C_b_e @ lever  # antenna position (as antenna_state)
        meas = correct_epoch(gobs, k, nav, r_a, opt)
        if not allowed.issuperset(meas.system.tolist()):
            meas = select(meas, np.isin(meas.system, config.systems))
        if meas.n == 0:
            return 0, 0, STATUS_INS
        ms = flt.measurements(meas, t_tag, w)
        shift = flt.repair_clock_jump(ms)
        if shift != 0.0:
            jumps.append((t_tag, shift))
            ms = flt.measurements(meas, t_tag, w)
        ok = flt.update(ms)
        pr_ok = ok & (ms.kind == KIND_PSEUDORANGE)
        n_used = int(np.unique(ms.sat[pr_ok]).size)
        return n_used, int((~ok).sum()), STATUS_TC if ok.any() else STATUS_INS

    bar = _progress_bar(progress, "tc")
    return _run_loop(
        flt, init, gobs.t_rx_gps_s, target, epoch, store_covariance, smoother, jumps, bar,
        output_times_fn(output_rate_hz, flt.imu), row_sink,
    )  # fmt: skip


def lc_spp_options(config: FilterConfig, observables: ObservableOptions) -> SppOptions:
    """The SPP options :func:`run_lc` solves with when no SPP result is given: the filter's
    pseudorange and range-rate sigmas, its elevation weighting, no extra code-bias variance —
    so that the SPP covariance is already in the filter's measurement units (scale 1)."""
    return SppOptions(
        observables=observables,
        weighting=config.elevation_weighting,
        pseudorange_sd_m=config.pseudorange_sd_m,
        doppler_sd_mps=config.range_rate_sd_mps,
        code_bias_sd_m=0.0,
    )


def run_lc(
    gobs: GnssObservables,
    nav: NavData,
    imu: ImuData | ImuBuffer,
    config: FilterConfig,
    init: InitialState | None = None,
    options: ObservableOptions | None = None,
    spp: SppResult | None = None,
    store_covariance: bool = False,
    smoother: bool = False,
    spp_options: SppOptions | None = None,
    progress: bool = False,
    output_rate_hz: float | str | None = None,
    row_sink: Callable[[TcSolution], None] | None = None,
) -> TcSolution:
    """Loosely coupled GNSS/INS: the SPP antenna position and velocity as measurements.

    The same filter as :func:`run_tc` (prediction, robust update of ``config.method``,
    closed-loop feedback, smoother) with the rows of :func:`tightnav.fusion.lc.lc_measurements`
    (lever arm included) in the local ENU frame of the SPP solution. ``spp``: the SPP result
    of ``gobs`` (one row per epoch of ``gobs``), solved here with :func:`lc_spp_options` when
    None; ``spp_options``: the options ``spp`` was solved with, for the scaling of its sigmas
    below (default: :func:`lc_spp_options`, i.e. an SPP run with the filter's sigmas).

    Measurement covariance: SPP states only ENU sigmas ``sd_enu_m``, ``sd_v_enu_mps``, computed
    with its own a-priori sigmas; they are scaled to the filter's::

        R_pos = diag((k_ρ · sd_enu)²),   k_ρ = σ_ρ,filter / √(σ_ρ,spp² + σ_bias,spp²)
        R_vel = diag((k_ρ̇ · sd_v_enu)²), k_ρ̇ = σ_ρ̇,filter / σ_D,spp

    in ENU (i.e. ``C_enu_e R C_e_enu`` in ECEF), with ``σ_ρ,filter = config.pseudorange_sd_m``,
    ``σ_ρ̇,filter = config.range_rate_sd_mps`` and the SPP options' ``pseudorange_sd_m``,
    ``code_bias_sd_m`` and ``doppler_sd_mps`` (the elevation-independent part of SPP's
    a-priori variances). With :func:`lc_spp_options` both factors are 1.

    Epochs without a valid SPP solution (``SppResult.valid`` false: too few satellites, χ²
    failure, …) are INS only (status ``ins``, coasting); updated epochs have status ``lc``.
    The receiver clock is not a measurement here: the clock and ISB states take SPP's values at
    every valid epoch (their covariance reset to the initial sigmas) and are otherwise
    predicted with the drift; the epoch's state time is SPP's solution time. ``num_sats`` is
    SPP's number of satellites on updated epochs. ``progress``, ``output_rate_hz``,
    ``row_sink``: as :func:`run_tc`.
    """
    opt = options or ObservableOptions(systems=config.systems)
    spp_opt = spp_options or lc_spp_options(config, opt)
    if spp is None:
        spp = solve_spp_chunked(gobs, nav, spp_opt)
    if spp.t_rx_gps_s.shape[0] != gobs.n_epochs:
        raise ValueError(
            f"spp has {spp.t_rx_gps_s.shape[0]} epochs, the observables {gobs.n_epochs}"
        )
    if init is None:
        init = initial_state_from_spp(gobs, nav, imu, config, opt, spp=spp)
    k_r = config.pseudorange_sd_m / math.hypot(spp_opt.pseudorange_sd_m, spp_opt.code_bias_sd_m)
    k_v = config.range_rate_sd_mps / spp_opt.doppler_sd_mps
    flt = TcFilter(config, init, imu)
    systems = flt.systems
    valid = (
        spp.valid
        & np.all(np.isfinite(spp.r_ea_e), axis=1)
        & np.all(np.isfinite(spp.sd_enu_m) & (spp.sd_enu_m > 0.0), axis=1)
    )
    P_clk0 = initial_covariance(config, len(systems))[CLK:, CLK:]
    lever = config.lever_arm

    def target(k: int, t_tag: float, clk_pred_m: float) -> float:
        return float(spp.t_gps_s[k]) if valid[k] else t_tag - clk_pred_m / C_MPS

    def epoch(k: int, t_tag: float) -> tuple[int, int, str]:
        if not valid[k]:
            return 0, 0, STATUS_INS
        # clock and ISBs from SPP (not measurements here)
        flt.x[CLK] = spp.clock_m[k]
        if np.isfinite(spp.clock_drift_mps[k]):
            flt.x[CLKD] = spp.clock_drift_mps[k]
        for i, s in enumerate(systems[1:], start=1):
            v = spp.isb_m.get(s)
            if v is not None and np.isfinite(v[k]):
                flt.x[isb_index(i)] = v[k]
        P = flt.P.copy()
        P[CLK:, :] = 0.0
        P[:, CLK:] = 0.0
        P[CLK:, CLK:] = P_clk0
        flt.P = P
        r_m = spp.r_ea_e[k]
        L, lam, _ = ecef_to_geodetic(r_m)
        Cenu = C_e_enu(float(L), float(lam))
        cov_r = Cenu.T @ np.diag((k_r * spp.sd_enu_m[k]) ** 2) @ Cenu
        v_m = spp.v_ea_e[k]
        sd_v = spp.sd_v_enu_mps[k]
        has_v = config.use_range_rate and bool(
            np.all(np.isfinite(v_m)) and np.all(np.isfinite(sd_v) & (sd_v > 0.0))
        )
        cov_v = Cenu.T @ np.diag((k_v * sd_v) ** 2) @ Cenu if has_v else None
        _, w = flt.mean_rates(flt.t_gps_s - 1e-6, flt.t_gps_s)
        ms = lc_measurements(
            flt.sd.r_eb_e,
            flt.sd.v_eb_e,
            flt.sd.C_b_e,
            w,
            lever,
            r_m,
            cov_r,
            flt.n,
            v_m if has_v else None,
            cov_v,
            C_e_m=Cenu,
        )
        ok = flt.update(ms)
        n_rej = int((~ok).sum())
        if not ok.any():
            return 0, n_rej, STATUS_INS
        return int(spp.num_sats[k]), n_rej, STATUS_LC

    bar = _progress_bar(progress, "lc")
    return _run_loop(
        flt, init, spp.t_rx_gps_s, target, epoch, store_covariance, smoother, [], bar,
        output_times_fn(output_rate_hz, flt.imu), row_sink,
    )  # fmt: skip


class _ProgressBar:
    """A dependency-free progress indicator of the epoch loop on a terminal stream (tqdm's
    bar instead when tqdm happens to be installed; it is not a dependency).

    :meth:`update` redraws one line (``\\r``) with the percentage, epochs done, elapsed time
    and an estimate of the time left; the loop calls it only every ~1 % of the epochs
    (:attr:`next_at`), so its cost is negligible. Build it with :func:`_progress_bar`, which
    returns None when the stream is not a terminal (CI, pipes, tests): nothing is printed.
    """

    WIDTH = 30  #: characters of the bar

    def __init__(self, label: str, stream: TextIO) -> None:
        self.label = label
        self.stream = stream
        self.total = 0
        self.step = 1
        self.next_at = 1
        self.t0 = time.perf_counter()
        self._tqdm = None
        self._done = 0

    def start(self, total: int) -> None:
        """Begin a loop of ``total`` epochs."""
        self.total = max(int(total), 1)
        self.step = -(-self.total // 100)  # ceil: at most ~100 redraws
        self.next_at = self.step
        self.t0 = time.perf_counter()
        try:
            from tqdm import tqdm  # optional; not a dependency
        except ImportError:
            self._draw(0)
        else:
            self._tqdm = tqdm(
                total=self.total, desc=self.label, unit="epoch", file=self.stream, leave=True
            )

    def update(self, done: int) -> None:
        """``done`` epochs processed: redraw, and schedule the next redraw ~1 % later."""
        self.next_at = done + self.step
        if self._tqdm is not None:
            self._tqdm.update(done - self._done)
        else:
            self._draw(done)
        self._done = done

    def close(self, done: int) -> None:
        """End of the loop (``done`` epochs processed): final state and a newline."""
        if self._tqdm is not None:
            self._tqdm.update(done - self._done)
            self._tqdm.close()
        else:
            self._draw(done)
            self.stream.write("\n")
            self.stream.flush()
        self._done = done

    def _draw(self, done: int) -> None:
        frac = min(done / self.total, 1.0)
        fill = int(round(frac * self.WIDTH))
        el = time.perf_counter() - self.t0
        eta = f", {el * (1.0 - frac) / frac:.0f} s left" if 0.0 < frac < 1.0 else ""
        self.stream.write(
            f"\r{self.label} [{'#' * fill}{'.' * (self.WIDTH - fill)}] {100.0 * frac:3.0f}% "
            f"{done}/{self.total} epochs, {el:.1f} s{eta}   "
        )
        self.stream.flush()


def _progress_bar(enabled: bool, label: str, stream: TextIO | None = None) -> _ProgressBar | None:
    """A :class:`_ProgressBar` on ``stream`` (default ``sys.stderr``) when ``enabled`` and the
    stream is a terminal, else None (nothing is ever printed to a pipe or file)."""
    if not enabled:
        return None
    st = stream if stream is not None else sys.stderr
    try:
        tty = bool(st.isatty())
    except (AttributeError, ValueError):  # closed or replaced streams
        tty = False
    return _ProgressBar(label, st) if tty else None


def _run_loop(
    flt: TcFilter,
    init: InitialState,
    t_tags: np.ndarray,
    target: Callable[[int, float, float], float],
    epoch: Callable[[int, float], tuple[int, int, str]],
    store_covariance: bool,
    smoother: bool,
    clock_jumps: list[tuple[float, float]],
    bar: _ProgressBar | None = None,
    output_times: Callable[[float, float], np.ndarray] | None = None,
    row_sink: Callable[[TcSolution], None] | None = None,
) -> TcSolution:
    """The time loop shared by :func:`run_tc` and :func:`run_lc`.

    For every epoch tag after the start epoch: predict to ``target(k, t_tag, clk_pred)`` (the
    state time of the epoch, GPS s), run ``epoch(k, t_tag)`` (measurements and
    :meth:`TcFilter.update`; returns satellites used, rows rejected, status), store the state;
    with ``smoother`` also the update correction, the covariances before and after it and the
    transition from the previous epoch (per GNSS epoch only), smoothed at the end. ``bar``:
    a progress bar, advanced every ~1 % of the epochs. ``output_times``: the times of the
    predicted rows between the state and the next epoch (:func:`output_times_fn`);
    ``row_sink``: receives the finished rows block by block (:class:`_Rows`).
    """
    if smoother and output_times is not None:
        raise ValueError("rows between epochs (output_rate_hz) cannot be smoothed")
    t_start = init.t_rx_gps_s if init.t_rx_gps_s is not None else init.t_gps_s
    start = int(np.searchsorted(t_tags, t_start, side="right"))
    E = max(t_tags.shape[0] - start, 0)
    n_isb = len(flt.systems) - 1
    sink = None
    if row_sink is not None:
        if smoother:
            raise ValueError("row_sink: smoothed rows are only known at the end (no smoother)")

        def sink(part: dict[str, np.ndarray]) -> None:
            P = part.get("P_nav")
            fields = {k: v for k, v in part.items() if k != "P_nav"}
            row_sink(TcSolution(**fields, clock_systems=flt.systems, P_nav=P))  # type: ignore[arg-type]

    rows = _Rows(n_isb, flt.config.lever_arm, keep_raw=smoother, keep_P=store_covariance, sink=sink)
    n = flt.n
    sm = (
        {
            "dx": np.zeros((E, n)),
            "P_plus": np.zeros((E, n, n)),
            "P_minus": np.zeros((E, n, n)),
            "Phi": np.zeros((E, n, n)),
        }
        if smoother
        else None
    )
    flt.track_transition = smoother
    t_prev_tag = t_start
    j = 0
    if bar is not None:
        bar.start(E)
    try:
        for k in range(start, t_tags.shape[0]):
            t_tag = float(t_tags[k])
            clk_pred = flt.x[CLK] + flt.x[CLKD] * (t_tag - t_prev_tag)
            t_target = target(k, t_tag, clk_pred)
            if not flt.imu_covers(t_target):
                break
            flt.reset_transition()
            flt.last_innov = flt.last_kind = flt.last_gains = None
            if output_times is not None:
                for t_o in output_times(flt.t_gps_s, t_target):
                    flt.predict_to(float(t_o))
                    out, i = rows.slot()
                    _store(out, i, flt, flt.t_gps_s, 0, 0, STATUS_PREDICTED)
                    rows.commit()
            if not flt.predict_to(t_target):
                break
            t_prev_tag = t_tag
            flt.last_dx = None  # type: ignore[assignment]
            n_used, n_rej, status = epoch(k, t_tag)
            out, i = rows.slot()
            _store(out, i, flt, t_tag, n_used, n_rej, status)
            rows.commit()
            if sm is not None:
                sm["Phi"][j] = flt.Phi
                sm["P_plus"][j] = flt.P
                if flt.last_dx is None:  # no update: nothing corrected
                    sm["P_minus"][j] = flt.P
                else:
                    sm["dx"][j] = flt.last_dx
                    sm["P_minus"][j] = flt.last_P_prior
            j += 1
            if bar is not None and j >= bar.next_at:
                bar.update(j)
    finally:
        if bar is not None:
            bar.close(j)
    sol = rows.result()
    if sm is not None:
        if j > 1:
            _smooth(sol, {k: v[:j] for k, v in sm.items()})
        _finish(sol, flt.config.lever_arm)
    if not store_covariance:
        sol["P_nav"] = None  # type: ignore[assignment]
    return TcSolution(
        **sol,  # type: ignore[arg-type]
        clock_systems=flt.systems,
        clock_jumps=clock_jumps,
        imu_gaps=[
            g for g in flt.imu_gaps if j and g[1] > init.t_gps_s and g[0] < sol["t_gps_s"][-1]
        ],
        smoothed=sm is not None,
    )


def _smooth(sol: dict[str, np.ndarray], sm: dict[str, np.ndarray]) -> None:
    """Replace the forward epochs by the RTS-smoothed ones, in place.

    :func:`tightnav.fusion.smoother.rts_errors` on the stored corrections ``dx = x⁺ − x⁻``,
    covariances and transitions, all in the filter's state space. Its sign conventions: the
    smoother's error ``e`` is that of the updated nominal in the state's own sense, and its
    recursion ``e⁻ = e⁺ + dx`` holds for every state: navigation errors are ``x = nominal −
    truth`` (fed back as ``r ← r − x``), the bias states ``x = truth − nominal`` (``b ← b +
    x``), the clock and ISB states the values themselves (``clk⁺ = clk⁻ + dx``). So the smoothed
    states are the forward ones corrected exactly as the feedback corrects: position, velocity,
    attitude by :func:`~tightnav.fusion.smoother.apply_smoothed_errors`, biases, clock, drift
    and ISBs by ``+ e``; ``P_nav`` and hence every sigma from ``P^s``. Only GNSS-epoch rows are
    smoothed (the filter stores no IMU-rate states).
    """
    e, Ps = rts_errors(sm["dx"], sm["P_plus"], sm["P_minus"], sm["Phi"])
    sol["r_eb_e"], sol["v_eb_e"], sol["C_b_e"] = apply_smoothed_errors(
        sol["r_eb_e"], sol["v_eb_e"], sol["C_b_e"], e
    )
    sol["accel_bias_mps2"] = sol["accel_bias_mps2"] + e[:, BA]
    sol["gyro_bias_radps"] = sol["gyro_bias_radps"] + e[:, BG]
    sol["clock_m"] = sol["clock_m"] + e[:, CLK]
    sol["clock_drift_mps"] = sol["clock_drift_mps"] + e[:, CLKD]
    sol["isb_m"] = sol["isb_m"] + e[:, N_BASE:]
    sol["P_nav"] = Ps[:, :9, :9].copy()


def _store(
    out: dict[str, np.ndarray],
    j: int,
    flt: TcFilter,
    t_tag: float,
    n_used: int,
    n_rej: int,
    status: str,
) -> None:
    """Raw per-epoch state; the derived outputs are computed at the end (:func:`_finish`)."""
    sd = flt.sd
    out["t_gps_s"][j] = sd.t_gps_s
    out["t_rx_gps_s"][j] = t_tag
    out["r_eb_e"][j] = sd.r_eb_e
    out["v_eb_e"][j] = sd.v_eb_e
    out["C_b_e"][j] = sd.C_b_e
    out["accel_bias_mps2"][j] = flt.b_a
    out["gyro_bias_radps"][j] = flt.b_g
    out["clock_m"][j] = flt.x[CLK]
    out["clock_drift_mps"][j] = flt.x[CLKD]
    out["isb_m"][j] = flt.x[N_BASE:]
    out["P_nav"][j] = flt.P[:9, :9]
    out["num_sats"][j] = n_used
    out["num_rejected"][j] = n_rej
    out["status"][j] = status
    v = flt.last_innov
    if v is not None and v.size:
        kind = flt.last_kind
        for key, kd in (("innov_rms_pr", KIND_PSEUDORANGE), ("innov_rms_rr", KIND_RANGE_RATE)):
            vk = v[kind == kd]
            if vk.size:
                out[key][j] = math.sqrt(float(vk @ vk) / vk.size)
        out["innov_max_abs"][j] = float(np.abs(v).max())
        g = flt.last_gains
        if g is not None:
            out["num_downweighted"][j] = int(
                np.count_nonzero((g > 1.0) & (g < robust.REJECTED_GAIN))
            )


def _finish(out: dict[str, np.ndarray], lever_arm: np.ndarray) -> None:
    """Antenna position, Euler angles and local-frame sigmas of all stored epochs at once."""
    r, C = out["r_eb_e"], out.pop("C_b_e")
    E = r.shape[0]
    if E == 0:
        for k in ("r_ea_e", "rpy_rad", "sd_enu_m", "sd_v_enu_mps", "sd_att_ned_rad", "sd_rpy_rad"):
            out[k] = np.zeros((0, 3))
        return
    out["r_ea_e"] = r + np.einsum("eij,j->ei", C, lever_arm)
    L, lam, _ = ecef_to_geodetic(r)
    Cen = C_e_n(L, lam)
    Cenu = C_e_enu(L, lam)
    rpy = np.stack(dcm_to_euler321(Cen @ C), axis=-1).reshape(E, 3)
    out["rpy_rad"] = rpy
    P = out["P_nav"]

    def local_sd(R: np.ndarray, blk: slice) -> np.ndarray:
        Pl = R @ P[:, blk, blk] @ np.swapaxes(R, 1, 2)
        return np.sqrt(np.abs(np.diagonal(Pl, axis1=1, axis2=2)))

    out["sd_enu_m"] = local_sd(Cenu, POS)
    out["sd_v_enu_mps"] = local_sd(Cenu, VEL)
    out["sd_att_ned_rad"] = local_sd(Cen, ATT)
    J = _euler_jacobian(rpy) @ Cen  # ∂rpy/∂δψ^e
    out["sd_rpy_rad"] = local_sd(J, ATT)


def _euler_jacobian(rpy: np.ndarray) -> np.ndarray:
    """∂(roll, pitch, yaw)/∂δψ^n for ``C_b_n → exp([δψ^n ×]) C_b_n`` at Euler 321 angles
    ``rpy`` (..., 3); returns (..., 3, 3).

    ``δψ^n = M δ(rpy)`` with the columns of ``M`` the roll axis ``R_z(ψ) R_y(θ) e_x``, the pitch
    axis ``R_z(ψ) e_y`` and the yaw axis ``e_z``; returns ``M⁻¹`` (pseudo-inverse at ±90° pitch).
    """
    rpy = np.asarray(rpy, dtype=np.float64)
    th, ps = rpy[..., 1], rpy[..., 2]
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    M = np.zeros(rpy.shape[:-1] + (3, 3))
    M[..., 0, 0], M[..., 1, 0], M[..., 2, 0] = ct * cp, ct * sp, -st
    M[..., 0, 1], M[..., 1, 1] = -sp, cp
    M[..., 2, 2] = 1.0
    return np.linalg.pinv(M)
