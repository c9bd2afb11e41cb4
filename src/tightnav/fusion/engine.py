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
:meth:`~tightnav.fusion.solution.TcSolution.to_solution` gives the solution-CSV table.
``progress=True`` draws a progress bar on stderr when it is a terminal (redrawn every ~1 % of
the epochs; nothing otherwise; :mod:`tightnav.fusion.progress`).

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

Modules: this one holds :class:`TcFilter` (the filter state and its steps), :func:`run_tc`,
:func:`run_lc`, the shared epoch loop and the smoothing glue; around it

- :mod:`tightnav.fusion.states`: state layout, :class:`~tightnav.fusion.states.FilterConfig`,
  Φ, Q' and the covariance propagation (also compiled);
- :mod:`tightnav.fusion.kernels`: the compiled prediction, update and feedback kernels;
- :mod:`tightnav.fusion.tc` / :mod:`tightnav.fusion.lc`: the measurement models;
  :mod:`tightnav.fusion.robust`: the robust weighting; :mod:`tightnav.fusion.smoother`: RTS;
- :mod:`tightnav.fusion.initial`: the start state (SPP, alignment);
- :mod:`tightnav.fusion.solution`: the output (``STATUS_*``, ``TcSolution``, the row storage);
- :mod:`tightnav.fusion.progress`: the progress bar.

The public names of :mod:`~tightnav.fusion.initial` and :mod:`~tightnav.fusion.solution` that
users import from here (``STATUS_*``, ``TcSolution``, ``InitialState``,
``initial_state_from_spp``, ``ALIGNMENTS``, ``ROWS_BLOCK``) are re-exported.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..constants import C_MPS, OMEGA_IE_RADPS
from ..frames import C_e_enu, ecef_to_geodetic
from ..gnss.observables import (
    EpochMeasurements,
    GnssObservables,
    ObservableOptions,
    correct_epoch,
    select,
)
from ..gnss.rinex.nav import NavData
from ..gnss.spp import SHARED_CLOCK, SppOptions, SppResult, solve_spp_chunked
from ..imu.buffer import ImuBuffer
from ..imu.data import ImuData
from ..ins.mechanization import Strapdown
from . import robust
from .initial import ALIGNMENTS, InitialState, initial_state_from_spp
from .kernels import (
    block_bounds_nb,
    feedback_nb,
    interval_increments_nb,
    kalman_update_nb,
    predict_blocks_nb,
)
from .lc import lc_measurements
from .progress import ProgressBar, progress_bar
from .smoother import apply_smoothed_errors, rts_errors
from .solution import (
    ROWS_BLOCK,
    STATUS_IMU_END,
    STATUS_INS,
    STATUS_LC,
    STATUS_PREDICTED,
    STATUS_TC,
    OutputRows,
    TcSolution,
    finish_rows,
    output_times_fn,
    store_row,
)
from .states import (
    BA,
    BG,
    CLK,
    CLKD,
    N_BASE,
    FilterConfig,
    initial_covariance,
    isb_index,
    n_states,
    q_prime,
    systems_order,
)
from .tc import KIND_PSEUDORANGE, MeasurementSet, tc_measurements

__all__ = [
    "ALIGNMENTS",
    "MS_M",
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

#: One millisecond of receiver clock, in metres.
MS_M = C_MPS * 1e-3


class TcFilter:
    """The filter state and its steps (:meth:`predict_to`, :meth:`update`).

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
        return interval_increments_nb(b.t, b.dt, b.a, b.u, self.b_g, self.b_a, t_a, t_b)

    def predict_to(self, t_end_gps_s: float) -> bool:
        """Propagate the nominal state, clock and covariance to ``t_end_gps_s`` (GPS s).

        The IMU increments of the interval (edge samples split,
        :func:`~tightnav.fusion.kernels.interval_increments_nb`) are
        integrated in blocks of about ``propagation_interval_s``; after each block the
        covariance is propagated with Φ from the block's start state and its mean specific
        force (the compiled step of :func:`~tightnav.fusion.states.covariance_step`), and with
        :attr:`track_transition` the block's Φ is multiplied into :attr:`Phi` — all in one
        compiled call (:func:`~tightnav.fusion.kernels.predict_blocks_nb`). Returns False
        (stopping at the end of the data) when the IMU record ends before ``t_end_gps_s``.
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
        bounds = block_bounds_nb(end, float(t_a), float(self.config.propagation_interval_s))
        self.P, t_b, self.Phi = predict_blocks_nb(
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
        return kalman_update_nb(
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
        feedback_nb(self.sd.r_eb_e, self.sd.v_eb_e, self.sd.C_b_e, x)
        self.b_a = self.b_a + x[BA]
        self.b_g = self.b_g + x[BG]
        x[:CLK] = 0.0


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
    progress bar on stderr when it is a terminal (nothing otherwise;
    :class:`~tightnav.fusion.progress.ProgressBar`).
    ``output_rate_hz``: rows between the epochs too, with status :data:`STATUS_PREDICTED` (the
    INS prediction and its propagated covariance): ``"imu"`` at every IMU sample, a number on
    the grid of multiples of ``1/output_rate_hz`` GPS s (not with ``smoother``); rows are
    finished in blocks (:class:`~tightnav.fusion.solution.OutputRows`), ~0.4 kB per row in
    memory — or, with ``row_sink``, handed to it block by block as :class:`TcSolution` pieces
    (all rows, in time order) while the returned solution keeps only the epoch rows.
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

    bar = progress_bar(progress, "tc")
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

    bar = progress_bar(progress, "lc")
    return _run_loop(
        flt, init, spp.t_rx_gps_s, target, epoch, store_covariance, smoother, [], bar,
        output_times_fn(output_rate_hz, flt.imu), row_sink,
    )  # fmt: skip


def _run_loop(
    flt: TcFilter,
    init: InitialState,
    t_tags: np.ndarray,
    target: Callable[[int, float, float], float],
    epoch: Callable[[int, float], tuple[int, int, str]],
    store_covariance: bool,
    smoother: bool,
    clock_jumps: list[tuple[float, float]],
    bar: ProgressBar | None = None,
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
    predicted rows between the state and the next epoch
    (:func:`~tightnav.fusion.solution.output_times_fn`); ``row_sink``: receives the finished
    rows block by block (:class:`~tightnav.fusion.solution.OutputRows`).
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

        def sink(part: dict[str, np.ndarray]) -> None:  # P_nav absent unless kept
            row_sink(TcSolution(**part, clock_systems=flt.systems))  # type: ignore[arg-type]

    rows = OutputRows(
        n_isb, flt.config.lever_arm, keep_raw=smoother, keep_P=store_covariance, sink=sink
    )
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
                    store_row(out, i, flt, flt.t_gps_s, 0, 0, STATUS_PREDICTED)
                    rows.commit()
            if not flt.predict_to(t_target):
                break
            t_prev_tag = t_tag
            flt.last_dx = None  # type: ignore[assignment]
            n_used, n_rej, status = epoch(k, t_tag)
            out, i = rows.slot()
            store_row(out, i, flt, t_tag, n_used, n_rej, status)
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
        finish_rows(sol, flt.config.lever_arm)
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
