"""The error-state Kalman filter: nominal strapdown state, state vector and covariance, and
its steps — :meth:`ErrorStateFilter.predict_to`, :meth:`~ErrorStateFilter.update`,
:meth:`~ErrorStateFilter.snapshot`.

The filter knows the state layout (:class:`~tightnav.fusion.layout.StateLayout`) and nothing
of the measurements: models (:mod:`tightnav.fusion.models`) turn a :class:`NavSnapshot` into
rows, the robust weighting (:mod:`tightnav.fusion.robust`) decides their variances, the
engine (:mod:`tightnav.fusion.engine`) drives the loop.

1. **Prediction** to a time: the IMU increments, corrected by the current bias (and
   scale-factor) estimates, are integrated by the strapdown
   (:class:`tightnav.ins.mechanization.Strapdown`) up to that time (the straddling IMU sample
   is split there); the covariance is propagated with the seed's Φ and Q' every
   ``propagation_interval_s`` (Φ from the state at the start of each step and the mean
   specific force and angular rate over it); the clock with its drift — all in one compiled
   call (:func:`tightnav.fusion.kernels.predict_blocks_nb`).
2. **Update** with rows ``(dz, H, R)`` and a weighting: ``K = P Hᵀ (H P Hᵀ + R)⁻¹``,
   ``x⁺ = x⁻ + K δz``, ``P⁺ = (I − K H) P⁻`` (compiled).
3. **Layout changes** between epochs (per-item blocks such as carrier-phase ambiguities,
   :meth:`~ErrorStateFilter.apply_state_change`): the process noise follows the new layout;
   those blocks have an identity transition and no process noise.
4. **Closed-loop correction** (the seed's 6.11): ``C ← (I − [δψ×]) C`` (re-orthonormalised),
   ``v ← v − δv``, ``r ← r − δr``, biases and scale factors ``+= x``; the error states reset
   to 0 (:attr:`~tightnav.fusion.layout.StateLayout.error_mask`).

Units: SI (GPS s, m, m/s, rad); states as in :mod:`tightnav.fusion.layout`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..constants import OMEGA_IE_RADPS
from ..imu.buffer import ImuBuffer
from ..imu.data import ImuData
from ..ins.mechanization import Strapdown
from ..options import Options
from ..rotation import orthonormalize
from . import robust
from .dynamics import block_initial_sds, block_psds, initial_covariance, process_noise_rate
from .initial import InitialState
from .kernels import (
    block_bounds_nb,
    feedback_nb,
    interval_increments_nb,
    kalman_update_gains_nb,
    mean_rates_nb,
    predict_blocks_nb,
    standardised_innovations_nb,
)
from .layout import StateLayout
from .models.base import (
    MeasurementSet,
    NavSnapshot,
    StateChange,
    StateReset,
    imu_state_from_antenna,
)

__all__ = ["ErrorStateFilter", "OutputState"]


class OutputState(NamedTuple):
    """What the filter shows the output recorder (:func:`tightnav.fusion.recorder.record`)."""

    t_gps_s: float  #: time of the state (GPS s)
    r_eb_e: np.ndarray  #: (3,) IMU position (m, ECEF)
    v_eb_e: np.ndarray  #: (3,) IMU velocity (m/s, ECEF)
    C_b_e: np.ndarray  #: (3, 3) body-to-ECEF
    accel_bias_mps2: np.ndarray  #: (3,)
    gyro_bias_radps: np.ndarray  #: (3,)
    accel_scale: np.ndarray | None  #: (3,) scale-factor estimates; None without such states
    gyro_scale: np.ndarray | None  #: (3,)
    clock_m: float | None  #: receiver clock of the reference system; None without a clock
    clock_drift_mps: float | None
    isb_m: np.ndarray | None  #: (n_isb,)
    P_nav: np.ndarray  #: (9, 9) covariance of ATT, VEL, POS
    innov: np.ndarray | None  #: the last update's standardised innovations (None: no update)
    innov_kind: np.ndarray | None  #: their row kinds
    gains: np.ndarray | None  #: their final robust gains


def _ned_covariance(r_eb_e: np.ndarray, sd_ned: tuple[float, float, float]) -> np.ndarray:
    """Attitude-error covariance in ECEF axes from sigmas about north, east, down."""
    from ..frames import C_e_n, ecef_to_geodetic

    L, lam, _ = ecef_to_geodetic(np.asarray(r_eb_e, dtype=np.float64))
    Cen = C_e_n(float(L), float(lam))
    return Cen.T @ np.diag(np.square(sd_ned)) @ Cen


class ErrorStateFilter:
    """The filter state and its steps (module docstring).

    Holds the strapdown nominal state, the IMU-error estimates (biases, scale factors), the
    state vector ``x`` (only the total-value blocks — clock, drift, ISBs — non-zero between
    updates) and the covariance ``P``, over the IMU samples of ``imu`` (a whole record or an
    :class:`~tightnav.imu.buffer.ImuBuffer` over a stream of chunks).
    """

    def __init__(
        self,
        options: Options,
        layout: StateLayout,
        init: InitialState,
        imu: ImuData | ImuBuffer,
    ) -> None:
        self.options = options
        self.layout = layout
        self.n = layout.n
        self.sd = Strapdown(
            init.r_eb_e,
            init.v_eb_e,
            init.C_b_e,
            init.t_gps_s,
            coning_sculling=options.filter.coning_sculling,
            precise=True,
        )
        self.b_a = np.array(init.accel_bias_mps2, dtype=np.float64)
        self.b_g = np.array(init.gyro_bias_radps, dtype=np.float64)
        #: scale-factor estimates (dimensionless; zero without scale-factor states)
        self.s_a = np.zeros(3)
        self.s_g = np.zeros(3)
        self.x = np.zeros(self.n)
        if layout.has_clock:
            self.x[layout.index("CLK")] = init.clock_m
            self.x[layout.index("CLKD")] = init.clock_drift_mps
            for s in layout.clock_systems[1:]:
                self.x[layout.isb_index(s)] = init.isb_m.get(s, 0.0)
        self.P = initial_covariance(layout, block_initial_sds(options))
        if init.att_sd_rad is not None:  # the alignment's sigmas about north, east, down
            self.P[layout["ATT"], layout["ATT"]] = _ned_covariance(init.r_eb_e, init.att_sd_rad)
        self._q_rate = process_noise_rate(layout, block_psds(options))
        #: the IMU samples around the filter time (a whole record or a stream of chunks)
        self.imu = imu if isinstance(imu, ImuBuffer) else ImuBuffer(imu)
        #: accumulate the product of the sub-step Φs in :attr:`Phi` (for the smoother)
        self.track_transition = False
        #: transition since the last :meth:`reset_transition` (when tracked)
        self.Phi = np.eye(self.n)
        #: the last update's correction ``x⁺ − x⁻`` (before feedback; None: no update since
        #: :meth:`forget_update`) and its prior covariance
        self.last_dx: np.ndarray | None = np.zeros(self.n)
        self.last_P_prior = self.P
        #: the last update's standardised innovations ``δz / √diag(H P⁻ Hᵀ + R)`` (nominal R,
        #: all rows, before any robust weighting), their kinds and the final robust gains;
        #: None before the first update
        self.last_innov: np.ndarray | None = None
        self.last_kind: np.ndarray | None = None
        self.last_gains: np.ndarray | None = None
        #: the last update's robust weights were starved (:func:`robust.starved_update`)
        self.last_starved = False

    # -- state --------------------------------------------------------------------------------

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
        """Corrected mean (f_ib_b m/s², omega_ib_b rad/s) of the samples ending in
        (t_a, t_b] (at least one sample: the one ending after ``t_a``)."""
        b = self.imu
        return mean_rates_nb(
            b.t, b.dt, b.a, b.u, self.b_g, self.b_a, self.s_g, self.s_a, float(t_a), float(t_b)
        )

    def snapshot(self) -> NavSnapshot:
        """The current nominal state for the measurement models (copies)."""
        sd = self.sd
        f, w = self.mean_rates(sd.t_gps_s - 1e-6, sd.t_gps_s)
        return NavSnapshot(
            t_gps_s=sd.t_gps_s,
            r_eb_e=sd.r_eb_e.copy(),
            v_eb_e=sd.v_eb_e.copy(),
            C_b_e=sd.C_b_e.copy(),
            omega_ib_b=w,
            f_ib_b=f,
            x=self.x.copy(),
            P=self.P.copy(),
            layout=self.layout,
            mean_rates=self.mean_rates,
        )

    def output_state(self) -> OutputState:
        """The state as the output recorder reads it (views, not copies: record at once)."""
        sd, lay, x = self.sd, self.layout, self.x
        clk = lay.has_clock
        sf = lay.scale_factors
        return OutputState(
            sd.t_gps_s,
            sd.r_eb_e,
            sd.v_eb_e,
            sd.C_b_e,
            self.b_a,
            self.b_g,
            self.s_a if sf else None,
            self.s_g if sf else None,
            x[lay.index("CLK")] if clk else None,
            x[lay.index("CLKD")] if clk else None,
            x[lay.isb] if clk else None,
            self.P[:9, :9],
            self.last_innov,
            self.last_kind,
            self.last_gains,
        )

    # -- prediction ------------------------------------------------------------------------

    def interval_increments(
        self, t_a: float, t_b: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Corrected increments ``(dtheta, dvel, dt, t_end)`` covering (t_a, t_b]: the samples
        inside, the straddling ones split linearly (constant rates over a sample)."""
        b = self.imu
        return interval_increments_nb(
            b.t, b.dt, b.a, b.u, self.b_g, self.b_a, self.s_g, self.s_a, t_a, t_b
        )

    def predict_to(self, t_end_gps_s: float) -> bool:
        """Propagate the nominal state, clock and covariance to ``t_end_gps_s`` (GPS s).

        The IMU increments of the interval (edge samples split,
        :func:`~tightnav.fusion.kernels.interval_increments_nb`) are
        integrated in blocks of about ``propagation_interval_s``; after each block the
        covariance is propagated with Φ from the block's start state and its mean specific
        force and angular rate, and with :attr:`track_transition` the block's Φ is multiplied
        into :attr:`Phi` — all in one compiled call
        (:func:`~tightnav.fusion.kernels.predict_blocks_nb`). Returns False (stopping at the
        end of the data) when the IMU record ends before ``t_end_gps_s``.
        """
        t_end = float(t_end_gps_s)
        sd = self.sd
        t_a = sd.t_gps_s
        if t_end <= t_a:
            return True
        self.imu.extend_to(t_end)
        self.imu.release_before(t_a)
        a, u, d, end = self.interval_increments(t_a, t_end)
        if d.size == 0:
            return False
        bounds = block_bounds_nb(end, float(t_a), float(self.options.filter.propagation_interval_s))
        self.P, t_b, self.Phi = predict_blocks_nb(
            sd.r_eb_e, sd.v_eb_e, sd.C_b_e, sd.prev_increments, a, u, d, end, bounds, float(t_a),
            self.P, self._q_rate, self.x, sd.coning_sculling, sd.precise, OMEGA_IE_RADPS,
            self.track_transition, self.Phi, self.layout.kernel_index,
        )  # fmt: skip
        sd.t_gps_s = float(t_b)
        return bool(sd.t_gps_s >= t_end - 1e-9)

    def reset_transition(self) -> None:
        """Restart the accumulated transition :attr:`Phi` at the identity."""
        self.Phi = np.eye(self.n)

    # -- update ------------------------------------------------------------------------------

    def apply_state_change(self, change: StateChange) -> None:
        """Take the layout, state and covariance of ``change`` (per-item blocks added or
        removed between epochs): the process noise follows the new layout (the per-item
        blocks have none and an identity transition, :mod:`tightnav.fusion.dynamics`), the
        accumulated transition restarts at the identity."""
        lay = change.layout
        if change.x.shape != (lay.n,) or change.P.shape != (lay.n, lay.n):
            raise ValueError(f"state change: x {change.x.shape}, P {change.P.shape}, n {lay.n}")
        self.layout, self.n = lay, lay.n
        self.x = np.array(change.x, dtype=np.float64)
        self.P = np.array(change.P, dtype=np.float64)
        self._q_rate = process_noise_rate(lay, block_psds(self.options))
        self.Phi = np.eye(self.n)
        self.last_P_prior = self.P
        if self.last_dx is not None:
            self.last_dx = np.zeros(self.n)

    def apply_reset(self, reset: StateReset) -> None:
        """Set the states of ``reset`` (their covariance rows/columns replaced)."""
        i = reset.index
        self.x[i] = reset.value
        P = self.P.copy()
        P[i, :] = 0.0
        P[:, i] = 0.0
        if isinstance(i, slice):
            P[i, i] = reset.P_block
        else:
            P[np.ix_(i, i)] = reset.P_block
        self.P = P

    def _set_yaw(self, yaw_rad: float | None) -> np.ndarray:
        """The attitude's heading set to ``yaw_rad`` (None: kept), roll and pitch kept;
        returns C_e_n at the state."""
        from ..frames import C_e_n, ecef_to_geodetic
        from ..rotation import dcm_to_euler321, euler321_to_dcm

        sd = self.sd
        L, lam, _ = ecef_to_geodetic(sd.r_eb_e)
        Cen = C_e_n(float(L), float(lam))
        roll, pitch, yaw = dcm_to_euler321(Cen @ sd.C_b_e)
        y = float(yaw) if yaw_rad is None else yaw_rad
        sd.C_b_e[:, :] = Cen.T @ euler321_to_dcm(float(roll), float(pitch), y)
        return Cen

    def _to_antenna_fix(self, r_ea_e: np.ndarray | None, v_ea_e: np.ndarray) -> None:
        """IMU position (unless ``r_ea_e`` is None: kept) and velocity from the antenna's,
        through the lever arm at the current attitude and rate."""
        sd = self.sd
        _, w = self.mean_rates(sd.t_gps_s - 1e-6, sd.t_gps_s)
        r_a = sd.r_eb_e if r_ea_e is None else r_ea_e
        r_b, v_b = imu_state_from_antenna(r_a, v_ea_e, sd.C_b_e, w, self.options.lever_arm)
        if r_ea_e is not None:
            sd.r_eb_e[:] = r_b
        sd.v_eb_e[:] = v_b

    @staticmethod
    def _yaw_covariance(P_att: np.ndarray, Cen: np.ndarray, yaw_sd_rad: float) -> np.ndarray:
        """``P_att`` (ECEF axes) with the heading's variance set to ``yaw_sd_rad²`` and its
        correlations with roll and pitch removed."""
        P_n = Cen @ P_att @ Cen.T
        P_n[2, :] = 0.0
        P_n[:, 2] = 0.0
        P_n[2, 2] = yaw_sd_rad**2
        return Cen.T @ P_n @ Cen

    def set_heading(
        self, yaw_rad: float, yaw_sd_rad: float, v_ea_e: np.ndarray, v_sd_mps: float
    ) -> None:
        """Heading alignment: the attitude's heading set to ``yaw_rad`` (roll and pitch kept),
        the IMU velocity to the antenna velocity ``v_ea_e`` (m/s, ECEF) less the lever-arm
        term, their covariance rows reset (heading ``yaw_sd_rad``, roll/pitch kept,
        velocity ``v_sd_mps``; no correlation with the other states)."""
        lay = self.layout
        Cen = self._set_yaw(yaw_rad)
        self._to_antenna_fix(None, v_ea_e)
        A, V = lay["ATT"], lay["VEL"]
        P_att = self._yaw_covariance(self.P[A, A], Cen, yaw_sd_rad)
        P = self.P.copy()
        for blk in (A, V):
            P[blk, :] = 0.0
            P[:, blk] = 0.0
        P[A, A] = P_att
        P[V, V] = np.eye(3) * v_sd_mps**2
        self.P = P

    def reset_navigation(
        self,
        r_ea_e: np.ndarray,
        v_ea_e: np.ndarray,
        P0: np.ndarray,
        yaw_rad: float | None,
        yaw_sd_rad: float,
        clock: tuple[float, float, dict[str, float]] | None = None,
    ) -> None:
        """Restart from a GNSS fix (the integrity monitor's reset): IMU position and velocity
        from the antenna's ``r_ea_e`` (m), ``v_ea_e`` (m/s) less the lever arm, roll and pitch
        kept, heading ``yaw_rad`` with sigma ``yaw_sd_rad`` (None: kept, unknown), IMU-error
        estimates kept, covariance ``P0`` otherwise (per-item blocks the layout gained since
        ``P0`` was taken are dropped); ``clock``: (clock m, drift m/s, ISBs by
        system) from SPP."""
        if self.layout.extra_blocks and np.shape(P0)[0] != self.n:  # per-item blocks dropped
            base = self.layout.with_blocks(remove=self.layout.extra_blocks)
            x, P = self.layout.transfer(self.x, self.P, base, {})
            self.apply_state_change(StateChange(base, x, P))
        lay = self.layout
        self.sd.r_eb_e[:] = np.asarray(r_ea_e, dtype=np.float64)  # for C_e_n at the fix
        Cen = self._set_yaw(yaw_rad)
        self._to_antenna_fix(r_ea_e, v_ea_e)
        P = np.array(P0, dtype=np.float64)
        A = lay["ATT"]
        P[A, A] = self._yaw_covariance(P[A, A], Cen, yaw_sd_rad)
        self.P = P
        self.x[lay.error_mask] = 0.0
        if clock is not None and lay.has_clock:
            self.x[lay.index("CLK")] = clock[0]
            self.x[lay.index("CLKD")] = clock[1]
            for s, v in clock[2].items():
                if s in lay.clock_systems[1:]:
                    self.x[lay.isb_index(s)] = v

    def shift_clock(self, shift_m: float) -> None:
        """Add ``shift_m`` (m) to the receiver clock state (a repaired clock jump)."""
        self.x[self.layout.index("CLK")] += shift_m

    def solve(
        self, ms: MeasurementSet, gains: np.ndarray, P: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Kalman update of the prior (x, ``P`` — default the filter's) with the rows of
        ``ms``, their variances inflated by ``gains`` (rows at
        :data:`~tightnav.fusion.robust.REJECTED_GAIN` dropped); returns ``(x⁺, P⁺)`` without
        changing the filter."""
        P = self.P if P is None else P
        return kalman_update_gains_nb(
            self.x,
            P,
            np.ascontiguousarray(ms.H, dtype=np.float64),
            np.ascontiguousarray(ms.dz, dtype=np.float64),
            np.ascontiguousarray(ms.R, dtype=np.float64),
            np.ascontiguousarray(gains, dtype=np.float64),
            robust.REJECTED_GAIN,
        )

    def update(self, ms: MeasurementSet, weighting: robust.Weighting) -> np.ndarray:
        """Measurement update of ``ms`` with the robust ``weighting``
        (:mod:`tightnav.fusion.robust`), then the closed-loop feedback; returns the mask of
        the accepted rows. Records the standardised innovations, the kinds, the gains, the
        correction ``x⁺ − x⁻`` and the prior covariance (for the smoother)."""
        self.last_innov = standardised_innovations_nb(
            np.ascontiguousarray(ms.dz, dtype=np.float64),
            np.ascontiguousarray(ms.H, dtype=np.float64),
            self.P,
            np.ascontiguousarray(ms.R, dtype=np.float64),
        )
        self.last_kind = ms.kind
        x, P, gains, P_prior = weighting.solve(ms, self.x, self.P, self.solve)
        self.last_starved = bool(weighting.last_starved)
        self.last_dx = x - self.x
        self.last_P_prior = P_prior
        self.last_gains = gains
        self.x, self.P = x, P
        self.feedback()
        return gains < robust.REJECTED_GAIN

    def forget_update(self) -> None:
        """Mark that no update happened yet at the current epoch (:attr:`last_dx` None, no
        innovations)."""
        self.last_dx = None
        self.last_innov = self.last_kind = self.last_gains = None
        self.last_starved = False

    def feedback(self) -> None:
        """Closed-loop correction of the nominal state and IMU errors; error states → 0."""
        x = self.x
        lay = self.layout
        # in place on the strapdown state: r ← r − δr, v ← v − δv, C ← orth((I − [δψ×]) C)
        if not feedback_nb(self.sd.r_eb_e, self.sd.v_eb_e, self.sd.C_b_e, x, lay.kernel_index):
            self.sd.C_b_e[:, :] = orthonormalize(self.sd.C_b_e)  # a correction of ~1 rad
        self.b_a = self.b_a + x[lay["BA"]]
        self.b_g = self.b_g + x[lay["BG"]]
        if lay.scale_factors:
            self.s_a = self.s_a + x[lay["SA"]]
            self.s_g = self.s_g + x[lay["SG"]]
        x[lay.error_mask] = 0.0
