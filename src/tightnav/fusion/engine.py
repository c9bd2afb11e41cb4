"""The GNSS/INS time loop: one loop over the epochs of any set of measurement models.

:func:`run_models` drives an :class:`~tightnav.fusion.filter.ErrorStateFilter` with measurement
models (:mod:`tightnav.fusion.models`): it merges the models' epochs in time order, predicts to
each, asks the model for its rows, repairs receiver clock jumps in the clock-common rows,
updates with the robust weighting chosen once (:mod:`tightnav.fusion.robust`) and records a row
for the epochs of the recording (GNSS) models. :func:`run_tc` (pseudoranges and range rates,
:class:`~tightnav.fusion.models.pseudorange.PseudorangeModel`) and :func:`run_lc` (SPP position
and velocity fixes, :class:`~tightnav.fusion.models.position_fix.PositionFixModel`) build the
filter and the models and call it.

1. **Initialisation** (:func:`~tightnav.fusion.initial.initial_state_from_spp`): position,
   velocity and receiver clock(s) from SPP at the first suitable epoch inside the IMU record;
   the antenna position and velocity are moved to the IMU by the lever arm; attitude given or
   from an alignment.
2. **Prediction** to the state time of the next epoch (for GNSS the signal reception time
   ``t_tag − ĉlk/c``), :meth:`~tightnav.fusion.filter.ErrorStateFilter.predict_to`.
3. **Rows** of the model at the predicted state; a state reset the model asks for (a loosely
   coupled fix's clock) applied first.
4. **Clock-jump repair** (:mod:`tightnav.fusion.clock_jump`) on the rows of the clock-common
   kinds: the clock state shifted and the epoch re-linearised.
5. **Update** with the weighting of ``filter.method`` (``kf`` with an optional χ² gate,
   ``iae``, ``mls``) and closed-loop feedback.

Output (:class:`~tightnav.fusion.recorder.TcSolution`) per recorded epoch, memory O(epochs):
time, IMU position/velocity, antenna position, roll/pitch/yaw, biases, clock, drift, ISBs, ENU
sigmas of position/velocity, attitude sigmas (about N/E/D and of roll/pitch/yaw), satellites
used and rejected, status, repaired clock jumps, IMU gaps; per-epoch summaries of the
standardised innovations ``δz / √diag(H P⁻ Hᵀ + R)`` (RMS of the rows of the ``pr`` and ``rr``
summary kinds, largest magnitude, rows down-weighted by the robust weighting: four numbers per
epoch, never the rows); optionally the 9×9 navigation covariance per epoch (for consistency
tests). ``progress=True`` draws a progress bar on stderr when it is a terminal
(:mod:`tightnav.fusion.progress`).

Smoother (``smoother=True``): during the forward pass the loop keeps per update node (a
recorded epoch or an update of an auxiliary model; never per IMU sample) the update correction
``x⁺ − x⁻``, ``P⁺``, ``P⁻`` and the node-to-node transition Φ (the product of the sub-step Φs
of the covariance steps); a backward RTS pass (:mod:`tightnav.fusion.smoother`) then corrects
the recorded epochs — states, biases, clocks and all sigmas (from ``P^s``). The extra memory is
three n×n matrices per node (~7.8 kB for 18 states).

Speed: the prediction of an epoch (interval increments, strapdown, covariance steps, clock,
Φ for the smoother) is one compiled call, and so are the Kalman update and the feedback, the
per-epoch GNSS corrections (:func:`tightnav.gnss.observables.correct_epoch`), the TC rows
(:func:`~tightnav.fusion.models.pseudorange.tc_measurements`) and the M-LS gain iteration; what
is left per epoch is the Python between those calls (``benchmarks/bench_epoch.py``).
Memory: the IMU is read through an :class:`~tightnav.imu.buffer.ImuBuffer` — a whole record,
or a stream of chunks of which about two are held at a time; the GNSS observables are held
whole (O(epochs)); output rows are kept finished in blocks (~0.4 kB per row).

The public names of :mod:`~tightnav.fusion.initial` and :mod:`~tightnav.fusion.recorder` that
users import from here (``STATUS_*``, ``TcSolution``, ``InitialState``,
``initial_state_from_spp``, ``ALIGNMENTS``, ``ROWS_BLOCK``) are re-exported.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np

from ..gnss.differential import ReceiverGrid
from ..gnss.observables import GnssObservables
from ..gnss.rinex.nav import NavData
from ..gnss.spp import SppOptions, SppResult, clock_systems, solve_spp_chunked
from ..imu.buffer import ImuBuffer
from ..imu.data import ImuData
from ..io.solution import Solution
from ..options import Options
from . import robust
from .clock_jump import MS_M, clock_jump
from .filter import ErrorStateFilter
from .initial import (
    ALIGNMENTS,
    HeadingAligner,
    InitialState,
    initial_state_from_fixes,
    initial_state_from_spp,
)
from .integrity import InnovationReport, IntegrityMonitor
from .layout import StateLayout
from .models.base import MeasurementModel, kinds_with
from .models.differential import DifferentialModel, DifferentialReport
from .models.grid import GridModel
from .models.nhc import NhcModel
from .models.position_fix import Fixes, FixLookup, PositionFixModel, lc_spp_options
from .models.pseudorange import PseudorangeModel
from .models.zupt import ZuptModel
from .progress import ProgressBar, progress_bar
from .recorder import (
    ROWS_BLOCK,
    STATUS_IMU_END,
    STATUS_INS,
    STATUS_LC,
    STATUS_PREDICTED,
    STATUS_TC,
    OutputRows,
    TcSolution,
    apply_smoothed,
    finish_rows,
    output_times_fn,
    record,
)
from .smoother import apply_smoothed_errors, rts_errors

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
    "TcSolution",
    "filter_layout",
    "initial_state_from_spp",
    "lc_spp_options",
    "GridModel",
    "aux_models",
    "run_lc",
    "run_lc_fixes",
    "run_models",
    "run_tc",
    "run_tc_differential",
]


def filter_layout(options: Options) -> StateLayout:
    """The state layout of ``options``: the base states, the scale factors when
    ``imu.scale_factors``, and one clock per clock system of ``gnss.systems``
    (:func:`tightnav.gnss.spp.clock_systems`: QZSS on the GPS clock)."""
    return StateLayout(clock_systems(options.gnss.systems), scale_factors=options.imu.scale_factors)


def _weighting(options: Options) -> robust.Weighting:
    f, i = options.filter, options.integrity
    starved = i.starved_share if i.enabled else None
    return robust.make_weighting(f.method, f.k0, f.k1, f.mls_iterations, f.chi2_gate, starved)


def run_tc(
    gobs: GnssObservables,
    nav: NavData,
    imu: ImuData | ImuBuffer,
    options: Options,
    init: InitialState | None = None,
    store_covariance: bool = False,
    smoother: bool = False,
    progress: bool = False,
    output_rate_hz: float | str | None = None,
    row_sink: Callable[[TcSolution], None] | None = None,
    spp: SppResult | None = None,
    grid_hz: float | None = None,
    spp_options: SppOptions | None = None,
) -> TcSolution:
    """Tightly coupled GNSS/INS over the whole record (module docstring).

    ``gobs``/``nav``: GNSS observables and navigation data; ``imu``: FRD IMU record in GPS time,
    whole or as an :class:`~tightnav.imu.buffer.ImuBuffer` over a stream of chunks (then only
    about two chunks are held at a time);
    ``options``: the run's options (:class:`tightnav.options.Options`; ``options.gnss`` are
    the observable options of the per-epoch corrections; satellites of other systems than
    ``gnss.systems`` are not used); ``init``: start state (default
    :func:`initial_state_from_spp`).
    ``store_covariance``: keep the 9×9 navigation covariance per epoch (``P_nav``);
    ``smoother``: return the RTS-smoothed epochs; ``progress``: show a progress bar on stderr
    when it is a terminal (nothing otherwise; :class:`~tightnav.fusion.progress.ProgressBar`).
    ``output_rate_hz``: rows between the epochs too, with status :data:`STATUS_PREDICTED` (the
    INS prediction and its propagated covariance): ``"imu"`` at every IMU sample, a number on
    the grid of multiples of ``1/output_rate_hz`` GPS s (not with ``smoother``); rows are
    finished in blocks (:class:`~tightnav.fusion.recorder.OutputRows`), ~0.4 kB per row in
    memory — or, with ``row_sink``, handed to it block by block as :class:`TcSolution` pieces
    (all rows, in time order) while the returned solution keeps only the epoch rows.
    ``spp``: the SPP result of ``gobs`` (one row per epoch), used for the start and, when the
    start's heading is unknown, for the heading alignment from the GNSS course (solved here
    when needed and not given, chunk by chunk, with ``spp_options``: default the SPP defaults
    with ``options.gnss``). ``grid_hz``: INS rows on the grid of multiples of
    ``1/grid_hz`` GPS s wherever no epoch is recorded (GNSS outages) and to the end of the
    IMU data (:class:`GridModel`; not with ``output_rate_hz``).
    """
    spp_opt = spp_options or SppOptions(observables=options.gnss)
    if init is None:
        init = initial_state_from_spp(gobs, nav, imu, options, spp=spp, spp_options=spp_opt)
    layout = filter_layout(options)
    flt = ErrorStateFilter(options, layout, init, imu)
    outages = options.gnss.outage_mask(gobs.t_rx_gps_s)
    model = PseudorangeModel(gobs, nav, options, layout, outages)
    if spp is not None:
        lookup = FixLookup(spp=spp)
    else:  # solved on demand: only a reset or an unknown heading needs them
        lookup = FixLookup(gobs=gobs, nav=nav, spp_options=spp_opt)
    return _run_with(
        flt, model, init, lookup, grid_hz=grid_hz, output_rate_hz=output_rate_hz,
        progress=progress, store_covariance=store_covariance, smoother=smoother,
        row_sink=row_sink,
    )  # fmt: skip


def run_lc(
    gobs: GnssObservables,
    nav: NavData,
    imu: ImuData | ImuBuffer,
    options: Options,
    init: InitialState | None = None,
    spp: SppResult | None = None,
    store_covariance: bool = False,
    smoother: bool = False,
    spp_options: SppOptions | None = None,
    progress: bool = False,
    output_rate_hz: float | str | None = None,
    row_sink: Callable[[TcSolution], None] | None = None,
    grid_hz: float | None = None,
) -> TcSolution:
    """Loosely coupled GNSS/INS: the SPP antenna position and velocity as measurements.

    The same filter and loop as :func:`run_tc` (prediction, robust update of
    ``filter.method``, closed-loop feedback, smoother) with the rows of
    :class:`~tightnav.fusion.models.position_fix.PositionFixModel` (lever arm included; its
    docstring says how R is scaled and how the clock is kept) in the local ENU frame of the SPP
    solution. ``spp``: the SPP result of ``gobs`` (one row per epoch of ``gobs``), solved here
    with :func:`lc_spp_options` when None; ``spp_options``: the options ``spp`` was solved
    with, for the scaling of its sigmas (default: :func:`lc_spp_options`, i.e. an SPP run with
    the filter's sigmas). Epochs without a valid SPP solution are INS only (status ``ins``,
    coasting); updated epochs have status ``lc``. ``progress``, ``output_rate_hz``,
    ``row_sink``, ``grid_hz``: as :func:`run_tc`.
    """
    spp_opt = spp_options or lc_spp_options(options)
    if spp is None:
        spp = solve_spp_chunked(gobs, nav, spp_opt)
    if spp.t_rx_gps_s.shape[0] != gobs.n_epochs:
        raise ValueError(
            f"spp has {spp.t_rx_gps_s.shape[0]} epochs, the observables {gobs.n_epochs}"
        )
    if init is None:
        init = initial_state_from_spp(gobs, nav, imu, options, spp=spp)
    layout = filter_layout(options)
    flt = ErrorStateFilter(options, layout, init, imu)
    P_clk0 = flt.P[layout.clock, layout.clock].copy()  # the initial clock sigmas
    outages = options.gnss.outage_mask(spp.t_rx_gps_s)
    model = PositionFixModel.for_spp(spp, spp_opt, options, layout, P_clk0, outages)
    return _run_with(
        flt, model, init, FixLookup(model.fixes, spp), grid_hz=grid_hz,
        output_rate_hz=output_rate_hz, progress=progress, store_covariance=store_covariance,
        smoother=smoother, row_sink=row_sink,
    )  # fmt: skip


def run_lc_fixes(
    fixes: Fixes | Solution,
    imu: ImuData | ImuBuffer,
    options: Options,
    init: InitialState | None = None,
    store_covariance: bool = False,
    smoother: bool = False,
    progress: bool = False,
    output_rate_hz: float | str | None = None,
    row_sink: Callable[[TcSolution], None] | None = None,
    grid_hz: float | None = None,
) -> TcSolution:
    """Loosely coupled GNSS/INS on position (and velocity) fixes of a solution file — e.g. an
    RTK ``.pos`` — instead of SPP (``[gnss] solution``). The filter has no clock states; the
    fixes' sigmas are used as they are (``sd_enu_m``, ``sd_v_enu_mps`` of the file); velocity
    rows where the file has velocities and ``filter.use_range_rate``. ``init``: default
    :func:`~tightnav.fusion.initial.initial_state_from_fixes`. ``options.gnss.outage_*``:
    simulated outages (the fixes inside are left out). Other arguments as :func:`run_tc`.
    """
    fx = fixes if isinstance(fixes, Fixes) else Fixes.from_solution(fixes)
    fx = fx.without(options.gnss.outage_mask(fx.t_tag))
    if init is None:
        init = initial_state_from_fixes(fx, imu, options)
    layout = StateLayout(clock=False, scale_factors=options.imu.scale_factors)
    flt = ErrorStateFilter(options, layout, init, imu)
    return _run_with(
        flt, PositionFixModel(fx, options, layout), init, FixLookup(fx), grid_hz=grid_hz,
        output_rate_hz=output_rate_hz, progress=progress, store_covariance=store_covariance,
        smoother=smoother, row_sink=row_sink,
    )  # fmt: skip


def run_tc_differential(
    sigs: Sequence[GnssObservables],
    nav: NavData,
    bases: Sequence[ReceiverGrid],
    base_age_s: np.ndarray,
    imu: ImuData | ImuBuffer,
    options: Options,
    spp: SppResult,
    init: InitialState | None = None,
    store_covariance: bool = False,
    smoother: bool = False,
    progress: bool = False,
    output_rate_hz: float | str | None = None,
    row_sink: Callable[[TcSolution], None] | None = None,
    grid_hz: float | None = None,
) -> tuple[TcSolution, DifferentialReport]:
    """Tightly coupled GNSS/INS against a base station (``gnss.differential = "code"``:
    TC-DGNSS, ``"phase"``: TC-RTK): the rows of
    :class:`~tightnav.fusion.models.differential.DifferentialModel` (its docstring: double
    differences, ambiguity states, INS-aided slip detection, integer fixes) in the filter and
    loop of :func:`run_tc`, with a layout without clock states (the receiver clock cancels).

    ``sigs``: the rover observables (the second frequency too with ``rtk.frequencies =
    "l1+l2"``); ``bases``, ``base_age_s``: the base O − C on the rover epochs and its age
    (:func:`tightnav.gnss.differential.to_epochs`); ``spp``: the rover's SPP result (start,
    heading alignment, the receiver clock of each epoch's reception time, integrity checks).
    Other arguments as :func:`run_tc`; no ``smoother`` (the state size changes between
    epochs). Returns the rows and the model's counts (fixes, slips per detector).
    """
    if smoother:
        raise ValueError("smoother: not with a differential model (the state size changes)")
    gobs = sigs[0]
    if init is None:
        init = initial_state_from_spp(gobs, nav, imu, options, spp=spp)
    layout = StateLayout(clock=False, scale_factors=options.imu.scale_factors)
    flt = ErrorStateFilter(options, layout, init, imu)
    outages = options.gnss.outage_mask(gobs.t_rx_gps_s)
    model = DifferentialModel(sigs, nav, bases, base_age_s, options, spp.clock_m, outages)
    sol = _run_with(
        flt, model, init, FixLookup(spp=spp), grid_hz=grid_hz, output_rate_hz=output_rate_hz,
        progress=progress, store_covariance=store_covariance, smoother=False, row_sink=row_sink,
    )  # fmt: skip
    return sol, model.report


def _run_with(
    flt: ErrorStateFilter,
    model: PseudorangeModel | PositionFixModel | DifferentialModel,
    init: InitialState,
    fixes: FixLookup,
    *,
    grid_hz: float | None,
    output_rate_hz: float | str | None,
    progress: bool,
    store_covariance: bool,
    smoother: bool,
    row_sink: Callable[[TcSolution], None] | None,
) -> TcSolution:
    """The common part of :func:`run_tc`, :func:`run_lc` and :func:`run_lc_fixes`: the GNSS
    ``model`` with the auxiliary models the options switch on and the output grid, the
    supervisors over ``fixes``, and the loop."""
    opts = flt.options
    models: list[MeasurementModel] = [model, *aux_models(opts, flt.layout, flt, init)]
    models += _grid(grid_hz, output_rate_hz, init, [model.epoch_tags])
    return run_models(
        flt, models, init, store_covariance=store_covariance, smoother=smoother,
        bar=progress_bar(progress, model.name), supervisors=_supervisors(opts, flt, init, fixes),
        output_times=output_times_fn(output_rate_hz, flt.imu), row_sink=row_sink,
    )  # fmt: skip


def _grid(
    grid_hz: float | None,
    output_rate_hz: float | str | None,
    init: InitialState,
    tags: list[np.ndarray],
) -> list[MeasurementModel]:
    """The :class:`GridModel` of ``grid_hz`` (none without it)."""
    if grid_hz is None:
        return []
    if output_rate_hz is not None:
        raise ValueError("grid_hz: not with output_rate_hz (rows between the epochs already)")
    if not grid_hz > 0.0:
        raise ValueError(f"grid_hz must be positive, got {grid_hz!r}")
    return [GridModel(1.0 / grid_hz, init.t_gps_s, tags)]


def _supervisors(
    options: Options, flt: ErrorStateFilter, init: InitialState, fixes: FixLookup
) -> list[Supervisor]:
    """The heading aligner (acting while the start's heading is unknown) and the integrity
    monitor (``integrity.enabled``), over the GNSS fixes of the run (SPP's or a file's)."""
    aligner = HeadingAligner(fixes, options, known=init.heading_known)
    out: list[Supervisor] = [aligner]
    if options.integrity.enabled:
        out.append(IntegrityMonitor(options, fixes, flt.P.copy(), aligner))
    return out


def aux_models(
    options: Options, layout: StateLayout, flt: ErrorStateFilter, init: InitialState
) -> list[MeasurementModel]:
    """The auxiliary models the options switch on: ZUPT/ZARU (``zupt.enabled``, with the
    still detector of :mod:`tightnav.ins.still`) and NHC (``nhc.enabled``)."""
    out: list[MeasurementModel] = []
    t0 = init.t_gps_s
    if options.zupt.enabled:
        from ..ins.still import StillDetector, StillOptions

        det = StillDetector(StillOptions.from_options(options))
        imu = flt.imu

        def still(t_end: float) -> bool:
            return det(imu, t_end)

        out.append(ZuptModel(options, layout, imu, t0, still))
    if options.nhc.enabled:
        out.append(NhcModel(options, layout, t0))
    return out


def _first_epoch_after(model: MeasurementModel, t: float) -> int:
    """Index of the model's first epoch with a tag after ``t`` (GPS s)."""
    tags = getattr(model, "epoch_tags", None)
    if tags is not None:
        return int(np.searchsorted(tags, t, side="right"))
    k = 0
    while (tag := model.epoch_tag(k)) is not None and tag <= t:
        k += 1
    return k


def run_models(
    flt: ErrorStateFilter,
    models: Sequence[MeasurementModel],
    init: InitialState,
    *,
    store_covariance: bool = False,
    smoother: bool = False,
    bar: ProgressBar | None = None,
    output_times: Callable[[float, float], np.ndarray] | None = None,
    row_sink: Callable[[TcSolution], None] | None = None,
    supervisors: Sequence[Supervisor] = (),
) -> TcSolution:
    """The time loop over the epochs of ``models`` after the start epoch (module docstring).

    Epochs are taken in the order of their state times (ties: the order of ``models``). For
    each: predict to its state time (:meth:`MeasurementModel.state_time` with the receiver
    clock predicted from the last epoch of a clock-tagged model), rows, state reset,
    clock-jump repair, robust update; a recording model's epoch is stored as an output row
    (status of the model when any row was accepted, else ``ins``; satellites used; rows
    rejected), with ``smoother`` also as a smoother node, as is every update of an auxiliary
    model. ``bar``: a progress bar advanced every ~1 % of the recorded epochs.
    ``output_times``: the times of the predicted rows between the state and the next epoch
    (:func:`~tightnav.fusion.recorder.output_times_fn`); ``row_sink``: receives the finished
    rows block by block (:class:`~tightnav.fusion.recorder.OutputRows`). ``supervisors``:
    checked after each recorded epoch's update (:class:`Supervisor`: the heading alignment,
    the integrity monitor); what they did is in ``TcSolution.events`` and the row's ``event``
    column. Stops at the end of the IMU data or of the recording models' epochs.
    """
    if smoother and output_times is not None:
        raise ValueError("rows between epochs (output_rate_hz) cannot be smoothed")
    cfg = flt.options
    lay = flt.layout
    weighting = _weighting(cfg)
    t_start = init.t_rx_gps_s if init.t_rx_gps_s is not None else init.t_gps_s
    ks = [_first_epoch_after(m, t_start) for m in models]
    recording = [i for i, m in enumerate(models) if m.records]
    E = sum(max(getattr(models[i], "n_epochs", 0) - ks[i], 0) for i in recording)
    #: optional output columns the models fill (an outcome's ratio, num_fixed, age_s)
    filled = tuple(dict.fromkeys(c for m in models for c in getattr(m, "filled_columns", ())))
    #: the models' optional hooks, looked up once
    wants = [getattr(m, "wants", None) for m in models]
    afters = [getattr(m, "after_update", None) for m in models]
    clk_i = lay.index("CLK") if lay.has_clock else -1
    clkd_i = lay.index("CLKD") if lay.has_clock else -1
    sink = None
    if row_sink is not None:
        if smoother:
            raise ValueError("row_sink: smoothed rows are only known at the end (no smoother)")

        def sink(part: dict[str, np.ndarray]) -> None:  # P_nav absent unless kept
            row_sink(TcSolution(**part, clock_systems=lay.clock_systems, filled_columns=filled))  # type: ignore[arg-type]

    rows = OutputRows(
        len(lay.clock_systems[1:]), cfg.lever_arm, keep_raw=smoother, keep_P=store_covariance,
        sink=sink,
    )  # fmt: skip
    nodes: dict[str, list[np.ndarray]] | None = (
        {"dx": [], "P_plus": [], "P_minus": [], "Phi": []} if smoother else None
    )
    node_of_row: list[int] = []
    flt.track_transition = smoother
    clock_jumps: list[tuple[float, float]] = []
    events: list[tuple[float, str]] = []
    report = InnovationReport()
    repair = cfg.filter.clock_jump_repair and lay.has_clock
    t_prev_tag = t_start
    t_prev_state = flt.t_gps_s  # the state time at that tag
    j = 0  # recorded rows
    if bar is not None:
        bar.start(E)

    def store_node() -> None:
        if nodes is None:
            return
        nodes["Phi"].append(flt.Phi)
        nodes["P_plus"].append(flt.P)
        if flt.last_dx is None:  # no update: nothing corrected
            nodes["P_minus"].append(flt.P)
            nodes["dx"].append(np.zeros(flt.n))
        else:
            nodes["dx"].append(flt.last_dx)
            nodes["P_minus"].append(flt.last_P_prior)
        flt.reset_transition()

    try:
        while True:
            # the next epoch over all models: the earliest state time; the end when the
            # recording models have no epoch left
            best: tuple[int, float, float] | None = None
            recording_left = False
            for i, m in enumerate(models):
                tag = m.epoch_tag(ks[i])
                if tag is None:
                    continue
                recording_left = recording_left or m.records
                # the clock at the state time, on to the tag (less what auxiliary epochs
                # since the last recorded one have already predicted)
                dt_clk = tag - t_prev_tag - (flt.t_gps_s - t_prev_state)
                clk_pred = flt.x[clk_i] + flt.x[clkd_i] * dt_clk if clk_i >= 0 else 0.0
                t_target = m.state_time(ks[i], tag, clk_pred)
                if best is None or t_target < best[2]:
                    best = (i, tag, t_target)
            if not recording_left or best is None:
                break
            i, t_tag, t_target = best
            model, k = models[i], ks[i]
            ks[i] += 1
            if not flt.imu_covers(t_target):
                break
            if wants[i] is not None and not wants[i](k, t_tag):
                continue
            flt.forget_update()
            if output_times is not None:
                for t_o in output_times(flt.t_gps_s, t_target):
                    flt.predict_to(float(t_o))
                    out, r = rows.slot()
                    record(out, r, flt.output_state(), flt.t_gps_s, 0, 0, STATUS_PREDICTED)
                    rows.commit()
            if not flt.predict_to(t_target):
                break
            if model.clock_tagged:
                t_prev_tag, t_prev_state = t_tag, flt.t_gps_s
            flt.last_dx = None
            n_used, n_rej, status = _update(flt, model, k, t_tag, weighting, repair, clock_jumps)
            report.add(flt.last_innov, flt.last_kind)
            if not model.records:
                if flt.last_dx is not None:
                    store_node()
                continue
            after = afters[i]
            outcome = after(k, flt, status) if after is not None else None
            if outcome is not None:
                status = outcome.status
            event = ""
            for sv in supervisors:
                what = sv.after_epoch(flt, t_tag)
                if what is not None:
                    events.append((t_tag, what))
                    event = sv.event
            out, r = rows.slot()
            st = flt.output_state()
            if outcome is not None and outcome.nav is not None:
                r_o, v_o, C_o, P_o = outcome.nav
                st = st._replace(r_eb_e=r_o, v_eb_e=v_o, C_b_e=C_o, P_nav=P_o)
            record(out, r, st, t_tag, n_used, n_rej, status)
            if outcome is not None:
                out["ratio"][r], out["num_fixed"][r] = outcome.ratio, outcome.num_fixed
                out["age_s"][r] = outcome.age_s
            if event:
                out["event"][r] = event
            rows.commit()
            if nodes is not None:
                node_of_row.append(len(nodes["dx"]))
                store_node()
            j += 1
            if bar is not None and j >= bar.next_at:
                bar.update(j)
    finally:
        if bar is not None:
            bar.close(j)
    sol = rows.result()
    if nodes is not None:
        if j > 1:
            _smooth(sol, {k: np.array(v) for k, v in nodes.items()}, np.array(node_of_row), lay)
        finish_rows(sol, cfg.lever_arm)
    if not store_covariance:
        sol["P_nav"] = None  # type: ignore[assignment]
    return TcSolution(
        **sol,  # type: ignore[arg-type]
        clock_systems=lay.clock_systems,
        clock_jumps=clock_jumps,
        imu_gaps=[
            g for g in flt.imu_gaps if j and g[1] > init.t_gps_s and g[0] < sol["t_gps_s"][-1]
        ],
        smoothed=nodes is not None,
        events=events,
        report=report,
        n_starved=weighting.n_starved,
        filled_columns=filled,
    )


class Supervisor(Protocol):
    """Checks the filter after each recorded epoch and may act on it (reset a state, set the
    heading); returns a description of what it did, or None. ``event``: the row's ``event``
    column when it acted."""

    event: str

    def after_epoch(self, flt: ErrorStateFilter, t_tag: float) -> str | None: ...


def _update(
    flt: ErrorStateFilter,
    model: MeasurementModel,
    k: int,
    t_tag: float,
    weighting: robust.Weighting,
    repair: bool,
    clock_jumps: list[tuple[float, float]],
) -> tuple[int, int, str]:
    """Rows, state reset, clock-jump repair and update of one epoch; returns (satellites used,
    rows rejected, status)."""
    ms = model.rows(k, t_tag, flt.snapshot())
    if ms is None:
        return 0, 0, STATUS_INS
    if ms.state is not None:
        flt.apply_state_change(ms.state)
    if ms.reset is not None:
        flt.apply_reset(ms.reset)
    if repair:
        c = flt.layout.index("CLK")
        shift = clock_jump(ms, float(flt.P[c, c]), flt.options.filter.clock_jump_threshold_m)
        if shift != 0.0:
            flt.shift_clock(shift)
            clock_jumps.append((t_tag, shift))
            ms = model.rows(k, t_tag, flt.snapshot())
            if ms is None:
                return 0, 0, STATUS_INS
    ok = flt.update(ms, weighting)
    n_ok = int(np.count_nonzero(ok))
    n_rej = ok.size - n_ok
    if n_ok == 0:
        return 0, n_rej, STATUS_INS
    if ms.num_sats is not None:
        return ms.num_sats, n_rej, model.status
    common = kinds_with(clock_common=True)[ms.kind]
    return len(set(ms.sat[ok & common].tolist())), n_rej, model.status


def _smooth(
    sol: dict[str, np.ndarray],
    nodes: dict[str, np.ndarray],
    node_of_row: np.ndarray,
    layout: StateLayout,
) -> None:
    """Replace the forward epochs by the RTS-smoothed ones, in place.

    :func:`tightnav.fusion.smoother.rts_errors` on the stored corrections ``dx = x⁺ − x⁻``,
    covariances and transitions of every node, all in the filter's state space; the rows take
    the smoothed errors of their nodes (``node_of_row``). Its sign conventions: the smoother's
    error ``e`` is that of the updated nominal in the state's own sense, and its recursion
    ``e⁻ = e⁺ + dx`` holds for every state: navigation errors are ``x = nominal − truth`` (fed
    back as ``r ← r − x``), the bias states ``x = truth − nominal`` (``b ← b + x``), the clock
    and ISB states the values themselves (``clk⁺ = clk⁻ + dx``). So the smoothed states are the
    forward ones corrected exactly as the feedback corrects: position, velocity, attitude by
    :func:`~tightnav.fusion.smoother.apply_smoothed_errors`, the columns declared with a state
    block (biases, clock, drift, ISBs; :func:`~tightnav.fusion.recorder.apply_smoothed`) by
    ``+ e``; ``P_nav`` and hence every sigma from ``P^s``. Only recorded rows are smoothed
    (the filter stores no IMU-rate states).
    """
    e_all, Ps_all = rts_errors(nodes["dx"], nodes["P_plus"], nodes["P_minus"], nodes["Phi"])
    e, Ps = e_all[node_of_row], Ps_all[node_of_row]
    sol["r_eb_e"], sol["v_eb_e"], sol["C_b_e"] = apply_smoothed_errors(
        sol["r_eb_e"], sol["v_eb_e"], sol["C_b_e"], e
    )
    apply_smoothed(sol, e, layout)
    sol["P_nav"] = Ps[:, :9, :9].copy()
