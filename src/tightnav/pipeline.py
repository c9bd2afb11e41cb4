"""Configuration-driven runs (``tightnav run CONFIG.toml``): files in, solution files out.

:func:`run` reads the RINEX and IMU files of an :class:`~tightnav.options.Options`, solves SPP
(at every epoch for ``spp`` and ``lc``; for ``tc`` only where the filter needs a fix: its
start, the heading, a reset), then the configured mode — ``spp``, ``lc`` or ``tc`` with
the configured method (lc with ``gnss.differential`` code/phase: on the DGNSS/RTK fixes
against ``gnss.base_obs`` instead of SPP), or dgps/rtk — and writes the solution in the
formats of ``[output] format`` (CSV, RTKLIB .pos, NMEA, KML, GeoJSON) and plots on request.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ConfigError
from .options import ImuOptions, Options

if TYPE_CHECKING:
    from .gnss.spp import SppOptions

__all__ = [
    "DEFAULT_VARIANTS",
    "IMU_CHUNK_ROWS",
    "VARIANTS",
    "CompareResult",
    "RunResult",
    "compare",
    "needs_base",
    "open_imu_file",
    "read_imu_file",
    "run",
]

#: IMU file lines per chunk: the run holds about two chunks (plus the start search's head)
IMU_CHUNK_ROWS = 16384


@dataclass
class RunResult:
    """What a run produced: the solution table, the files written and a printable summary."""

    solution: object  #: :class:`tightnav.io.solution.Solution`
    files: dict[str, Path] = field(default_factory=dict)
    lines: list[str] = field(default_factory=list)
    #: :class:`tightnav.evaluate.ErrorTable` against ``[output] truth`` (None without one)
    table: object = None
    #: the filter's :class:`~tightnav.fusion.recorder.TcSolution` (lc/tc; with ``P_nav`` when
    #: :func:`run` was asked for the covariance), None in spp mode
    filter_solution: object = None

    def summary(self) -> str:
        """The run's report for the terminal."""
        return "\n".join(self.lines)


def _decimate(t_gps_s: np.ndarray, rate_hz: float | None) -> np.ndarray:
    """Indices of the rows on the output grid t0 + k/rate (the nearest row within a tenth of
    the grid step); all rows when ``rate_hz`` is None."""
    if rate_hz is None or t_gps_s.size == 0:
        return np.arange(t_gps_s.size)
    step = 1.0 / rate_hz
    k = np.round((t_gps_s - t_gps_s[0]) / step)
    near = np.abs(t_gps_s - t_gps_s[0] - k * step) <= 0.1 * step
    idx = np.flatnonzero(near)
    _, first = np.unique(k[idx], return_index=True)
    return idx[first]


def _motion_lines(tables: dict) -> list[str]:
    """The velocity/attitude RMS table of :func:`tightnav.evaluate.format_motion_table`, with
    its title, or nothing when neither is compared."""
    from .evaluate import format_motion_table

    text = format_motion_table(tables)
    return ["velocity (m/s) and attitude (deg) RMS errors:", text] if text else []


def _gnss_rate_hz(t_tags: np.ndarray) -> float:
    """Nominal GNSS epoch rate (Hz) of the epoch tags (1/median interval; 1 Hz for one)."""
    d = np.diff(t_tags)
    d = d[d > 0]
    return 1.0 / float(np.median(d)) if d.size else 1.0


def _filter_output_rate(cfg: Options, t_tags: np.ndarray) -> float | str | None:
    """``output.rate_hz`` when the filter must output rows between the GNSS epochs ("imu" or a
    rate above the GNSS rate, lc/tc), else None (rows decimated from the epochs)."""
    r = cfg.output.rate_hz
    if r is None or cfg.filter.mode in ("spp", *DIFFERENTIAL_MODES):
        return None
    if r == "imu" or float(r) > 1.001 * _gnss_rate_hz(t_tags):
        return r
    return None


def output_paths(cfg: Options, out_path: Path) -> dict[str, Path]:
    """The files a run of ``cfg`` writes for the solution ``out_path``: one per format of
    ``[output] format`` — ``solution`` (the CSV, ``out_path`` itself) and ``pos`` / ``nmea`` /
    ``kml`` / ``geojson`` (``out_path`` with that suffix) — and the ``plot_*`` PNGs
    (``<stem>_trajectory.png``, ``_satellites``, with a filter ``_innovations``, with a truth
    ``_errors``), as ``[output]`` asks for them."""
    from .io.export import output_files

    o = cfg.output
    files = {
        ("solution" if f == "csv" else f): p for f, p in output_files(out_path, o.format).items()
    }
    if o.plots:
        plots = ["trajectory", "satellites"]
        plots += ["innovations"] if cfg.filter.mode != "spp" else []
        plots += ["errors"] if o.truth is not None else []
        for what in plots:
            files[f"plot_{what}"] = out_path.with_name(f"{out_path.stem}_{what}.png")
    return files


def spp_options(cfg: Options) -> SppOptions:
    """The SPP options of a run of ``cfg``: its observable options and the filter's
    pseudorange sigma."""
    from .gnss.spp import SppOptions

    return SppOptions(observables=cfg.gnss, pseudorange_sd_m=cfg.filter.pseudorange_sd_m)


#: GNSS-only differential modes (:mod:`tightnav.fusion.rtk`): no IMU, rows at the rover epochs.
DIFFERENTIAL_MODES = ("dgps", "rtk")


def run(
    cfg: Options,
    out: str | Path | None = None,
    *,
    command: str | None = None,
    progress: bool = True,
    covariance: bool = False,
) -> RunResult:
    """Process the files of ``cfg``; write the solution (``out`` overrides ``[output] file``).
    ``progress``: the filter's progress bar on a terminal; ``covariance``: keep the filter's
    9×9 navigation covariance per row (``RunResult.filter_solution.P_nav``)."""
    from .gnss.spp import run_spp_files
    from .io.export import write_outputs
    from .io.paths import check_outputs
    from .io.results import solution_from_spp
    from .io.solution import make_provenance

    t_start = time.perf_counter()
    out_path = Path(out) if out is not None else cfg.output.file
    paths = output_paths(cfg, out_path)
    check_outputs({f"output {k}": p for k, p in paths.items()}, cfg.input_files())
    if cfg.output.geoid:
        from .io.export import require_geoid

        require_geoid(np.zeros(1), np.zeros(1))  # before the work: is the EGM96 grid there?
    tc_diff = cfg.filter.mode == "tc" and cfg.gnss.differential != "none"
    diff = None  # the rover and base read for TC against the base
    if tc_diff and cfg.filter.smoother:
        raise ConfigError(
            "filter.smoother: not with gnss.differential (the ambiguity states change the "
            "state size between epochs)"
        )
    res = RunResult(solution=None)
    lines = res.lines
    truth = _read_run_truth(cfg, lines)  # before the work: a bad truth fails before any output
    if cfg.gnss.solution is not None:  # lc on a solution file's fixes: no RINEX, no SPP
        from .fusion.models.position_fix import Fixes
        from .io.solution import read_solution

        g = cfg.gnss
        fix_sol = read_solution(g.solution)
        fixes = Fixes.from_solution(
            fix_sol, quality=g.solution_quality or None, sd_scale=g.solution_sd_scale,
            sd_floor_m=g.solution_sd_floor_m, source=g.solution,
        )  # fmt: skip
        lines.append(
            f"{g.solution}: {fixes.n} fixes, {int(fixes.valid.sum())} usable "
            f"(modes {', '.join(sorted(set(np.asarray(fix_sol.mode).tolist())))})"
        )
        if g.solution_quality:
            lines.append(f"  {fixes.note}")
        spp = gobs = nav = None
        inputs: list[Path] = [g.solution]
        tags = fixes.t_tag
    elif cfg.filter.mode == "lc" and cfg.gnss.differential != "none":  # lc on DGNSS/RTK
        fixes, rtk_run = _differential_fixes(cfg, lines)
        spp = gobs = nav = None
        inputs = [cfg.gnss.obs, cfg.gnss.base_obs, *cfg.gnss.nav]  # type: ignore[list-item]
        tags = fixes.t_tag
    elif cfg.filter.mode in DIFFERENTIAL_MODES:  # GNSS-only DGNSS/RTK against a base
        from .fusion.rtk import run_rtk_files

        fixes = spp = gobs = nav = None
        rtk_run = run_rtk_files(cfg.gnss.obs, cfg.gnss.base_obs, list(cfg.gnss.nav), cfg)
        lines.append(rtk_run.summary())
        inputs = [cfg.gnss.obs, cfg.gnss.base_obs, *cfg.gnss.nav]  # type: ignore[list-item]
        tags = rtk_run.result.t_gps_s
    elif tc_diff:  # TC against a base: the rover and base read for double differences
        fixes = None
        spp, gobs, nav, diff = _read_tc_differential(cfg, lines)
        inputs = [cfg.gnss.obs, cfg.gnss.base_obs, *cfg.gnss.nav]  # type: ignore[list-item]
        tags = gobs.t_rx_gps_s
    else:
        fixes = None
        spp_opt = spp_options(cfg)
        keep = cfg.filter.mode != "spp"  # the filter needs the observables, SPP's rows not
        # TC solves SPP only where it needs a fix (the start, the heading, a reset)
        solve = cfg.filter.mode != "tc"
        spp_run = run_spp_files(
            cfg.gnss.obs, list(cfg.gnss.nav), spp_opt, keep_observables=keep, solve=solve
        )
        spp, gobs, nav = spp_run.result, spp_run.observables, spp_run.nav
        lines.append(spp_run.summary())
        inputs = [cfg.gnss.obs, *cfg.gnss.nav]  # type: ignore[list-item]
        tags = spp.t_rx_gps_s if spp is not None else gobs.t_rx_gps_s
    if cfg.filter.mode not in ("spp", *DIFFERENTIAL_MODES):
        inputs.append(cfg.imu.file)  # type: ignore[arg-type]
    prov = make_provenance(command or " ".join(["tightnav", *sys.argv[1:]]), inputs)
    prov["config"] = str(cfg.path)
    fsol = None  # the filter's TcSolution (innovations) in lc/tc mode
    rate = _filter_output_rate(cfg, tags)  # None: the rows are (decimated) epochs
    if cfg.filter.mode == "spp":
        sol = solution_from_spp(spp)
    elif cfg.filter.mode in DIFFERENTIAL_MODES:
        from .io.results import solution_from_rtk

        sol = solution_from_rtk(rtk_run.result)
    elif rate is not None and "csv" in cfg.output.format:
        # rows between the epochs: written block by block as the filter finishes them; the
        # epoch rows stay in memory for the summary, the other formats, plots and the table
        from .io.solution import SolutionCsvWriter

        point = cfg.output.point
        with SolutionCsvWriter(out_path, prov) as writer:

            def sink(b: Any) -> None:
                writer.write(b.to_solution(point))

            sol, fsol = _run_filter(
                cfg, gobs, nav, spp, fixes, lines, rate, sink,
                progress=progress, covariance=covariance, diff=diff,
            )  # fmt: skip
        lines.append(
            f"  {writer.n_rows} rows written, {writer.n_rows - len(sol)} of them INS-predicted "
            "between the epochs (the other formats, plots and the error table use the epochs)"
        )
    else:
        if rate is not None:
            lines.append(
                f"  output.rate_hz = {rate!r}: rows between the epochs go to the CSV only, which "
                "output.format does not list; the other formats get the epochs"
            )
        sol, fsol = _run_filter(
            cfg, gobs, nav, spp, fixes, lines, None, None, progress=progress,
            covariance=covariance, diff=diff,
        )  # fmt: skip
    streamed = rate is not None and "csv" in cfg.output.format  # the CSV is written
    if rate is None:
        sol = sol.subset(_decimate(sol.t_gps_s, cfg.output.rate_hz))  # type: ignore[arg-type]
    formats = {
        f: paths["solution" if f == "csv" else f]
        for f in cfg.output.format
        if not (f == "csv" and streamed)
    }
    write_outputs(formats, sol, prov, pos_coords=cfg.output.pos_coords, geoid=cfg.output.geoid)
    for f in cfg.output.format:
        key = "solution" if f == "csv" else f
        res.files[key] = paths[key]
    label = (
        cfg.filter.mode
        if cfg.filter.mode in ("spp", *DIFFERENTIAL_MODES)
        else f"{cfg.filter.mode}-{cfg.filter.method}"
    )
    if cfg.gnss.differential != "none" and cfg.filter.mode in ("lc", "tc"):
        kind = "rtk" if cfg.gnss.differential == "phase" else "dgps"
        label = f"{cfg.filter.mode}-{kind}" + (
            f"-{cfg.filter.method}" if cfg.filter.method != "kf" else ""
        )
    table = None
    if truth is not None:
        from .evaluate import ERROR_TABLE_NOTE, format_error_table, position_errors

        table = position_errors(sol, truth)
        lines += [
            f"against {cfg.output.truth}:",
            ERROR_TABLE_NOTE,
            format_error_table({label: table}),
            *_motion_lines({label: table}),
        ]
        from .evaluate import format_sigma_check

        if (check := format_sigma_check(table)) is not None:
            lines.append(check)
    res.table = table
    res.filter_solution = fsol
    if cfg.output.plots:
        from .plots import plot_errors, plot_innovations, plot_satellites, plot_trajectory

        res.files["plot_trajectory"] = plot_trajectory(paths["plot_trajectory"], {label: sol})
        res.files["plot_satellites"] = plot_satellites(paths["plot_satellites"], {label: sol})
        if fsol is not None:
            res.files["plot_innovations"] = plot_innovations(
                paths["plot_innovations"], {label: fsol}
            )
        if table is not None:
            res.files["plot_errors"] = plot_errors(paths["plot_errors"], {label: table})
    modes, counts = np.unique(np.asarray(sol.mode), return_counts=True)
    lines.append(
        "  solution: "
        + ", ".join(f"{m} {c}" for m, c in zip(modes, counts, strict=True))
        + f" epochs in {time.perf_counter() - t_start:.1f} s"
    )
    for kind, p in res.files.items():
        lines.append(f"wrote {kind}: {p}")
    res.solution = sol
    return res


def _read_tc_differential(cfg: Options, lines: list[str]) -> tuple[Any, Any, Any, Any]:
    """The rover and base of ``[gnss]`` read for TC against the base
    (:func:`tightnav.fusion.rtk.read_differential`) and the rover's SPP (the filter's start,
    heading and receiver clock); returns (spp, rover observables, nav, the inputs)."""
    from .fusion.rtk import read_differential
    from .gnss.spp import SppRun, solve_spp_chunked

    g = cfg.gnss
    d = read_differential(g.obs, g.base_obs, list(g.nav), cfg, g.differential == "phase")  # type: ignore[arg-type]
    gobs, nav = d.rovers[0], d.nav
    spp = solve_spp_chunked(gobs, nav, spp_options(cfg))
    run = SppRun(
        result=spp, obs_path=str(g.obs), nav_paths=[str(p) for p in g.nav],
        n_epochs_read=d.n_rover_epochs, warnings=d.warnings, observables=gobs, nav=nav,
    )  # fmt: skip
    b = d.r_base_e
    lines.append(run.summary())
    lines.append(
        f"base {g.base_obs}: {b[0]:.4f} {b[1]:.4f} {b[2]:.4f} m ECEF ({d.base_source}); "
        f"{d.n_base_epochs} epochs, {int(np.isfinite(d.age_s).sum())} of the rover's within "
        f"rtk.max_age_s"
    )
    return spp, gobs, nav, d


def _differential_fixes(cfg: Options, lines: list[str]) -> tuple[Any, Any]:
    """LC on a base station (``gnss.differential`` code or phase): the DGNSS (``code``) or RTK
    (``phase``) filter of :mod:`tightnav.fusion.rtk` on ``gnss.obs`` against
    ``gnss.base_obs`` with the ``[rtk]`` options, its antenna positions and velocities with
    their sigmas as the fixes (:meth:`~tightnav.fusion.models.position_fix.Fixes.from_solution`,
    as a solution file's); returns the fixes and the :class:`~tightnav.fusion.rtk.RtkRun`."""
    from dataclasses import replace

    from .fusion.models.position_fix import Fixes
    from .fusion.rtk import MODE_DGPS, MODE_FIX, MODE_FLOAT, run_rtk_files
    from .io.results import solution_from_rtk

    g = cfg.gnss
    mode = "dgps" if g.differential == "code" else "rtk"
    dcfg = replace(
        cfg,
        filter=replace(cfg.filter, mode=mode),
        output=replace(cfg.output, rate_hz=None),
    )
    rtk_run = run_rtk_files(g.obs, g.base_obs, list(g.nav), dcfg)  # type: ignore[arg-type]
    lines.append(rtk_run.summary())
    sol = solution_from_rtk(rtk_run.result)
    fixes = Fixes.from_solution(sol, source=g.obs)
    m = np.asarray(sol.mode)
    counts = ", ".join(
        f"{name} {int(np.count_nonzero(m == name))}" for name in (MODE_FIX, MODE_FLOAT, MODE_DGPS)
    )
    lines.append(
        f"lc fixes from {mode} against {g.base_obs}: {fixes.n} ({counts}), "
        f"{int(fixes.valid.sum())} usable"
    )
    return fixes, rtk_run


def _read_run_truth(cfg: Options, lines: list[str]) -> Any:
    """``[output] truth`` (its epochs of ``truth_quality``), or None."""
    if cfg.output.truth is None:
        return None
    from .io.solution import read_truth

    truth = read_truth(cfg.output.truth)
    if cfg.output.truth_quality:
        from .evaluate import truth_of_quality

        truth = truth_of_quality(truth, cfg.output.truth_quality, cfg.output.truth)
        lines.append(f"truth: the epochs of Q in {list(cfg.output.truth_quality)} ({len(truth)})")
    return truth


def _open_imu(cfg: Options):  # noqa: ANN202
    """The IMU file of ``cfg`` as a stream of chunks (:data:`IMU_CHUNK_ROWS` lines) and the
    per-sample correction to apply to it: ``imu.calibration`` (in sensor axes), then the
    mounting (``imu.mounting``, ``imu.mounting_rpy_deg``) to body axes; None when neither."""
    from .imu.buffer import axes_rotation, chained

    calibrate = None
    if cfg.imu.calibration is not None:
        from .imu.calibration import CalibrationResult

        calibrate = CalibrationResult.load(cfg.imu.calibration).correct_rates
    C = cfg.imu.C_s_b
    mount = None if np.array_equal(C, np.eye(3)) else axes_rotation(C)
    correct = chained(calibrate, mount)
    return open_imu_file(cfg.imu), correct


def open_imu_file(imu: ImuOptions, chunk_rows: int | None = None) -> Any:
    """The IMU file of ``[imu]`` in its layout (``format``, ``[imu.mapping]``, time tags) as
    a stream of chunks of ``chunk_rows`` lines (default :data:`IMU_CHUNK_ROWS`) — a
    time-tagged log is read whole — without the calibration and the mounting
    (:func:`_open_imu` adds them)."""
    from .imu.io import SensorRange, open_imu_stream

    mapping = imu.layout
    if imu.time_tagged:
        return _WholeImu(_read_time_tagged(imu))
    fmt = imu.format if mapping is None else None
    rows = IMU_CHUNK_ROWS if chunk_rows is None else chunk_rows
    return open_imu_stream(
        imu.file,  # type: ignore[arg-type]
        mapping=mapping,
        fmt=fmt,
        chunk_rows=rows,
        sensor_range=SensorRange.of(imu),
    )


def _read_time_tagged(imu: ImuOptions) -> Any:
    """The whole time-tagged log of ``[imu]`` (RTKLIB .tag) in its layout."""
    from .imu.io import SensorRange
    from .imu.timetag import read_imu_with_timetag

    return read_imu_with_timetag(
        imu.file,  # type: ignore[arg-type]
        imu.timetag,
        time_offset_s=imu.time_offset_s,
        mapping=imu.layout,
        sensor_range=SensorRange.of(imu),
    )


def read_imu_file(imu: ImuOptions) -> Any:
    """The whole IMU file of ``[imu]`` (layout as :func:`open_imu_file`) in body axes: the
    mounting (``imu.mounting``, ``imu.mounting_rpy_deg``) applied, the calibration not; an
    :class:`~tightnav.imu.io.ImuReadResult` (``tightnav imu convert``)."""
    from dataclasses import replace

    from .imu.io import ImuReadResult, SensorRange, read_imu

    mapping = imu.layout
    if imu.time_tagged:
        res = _read_time_tagged(imu)
    else:
        fmt = imu.format if mapping is None else None
        res = read_imu(imu.file, mapping=mapping, fmt=fmt, sensor_range=SensorRange.of(imu))  # type: ignore[arg-type]
    C = imu.C_s_b
    if np.array_equal(C, np.eye(3)):
        return res
    d = res.imu
    names = ("omega_ib_b_radps", "f_ib_b_mps2", "dtheta_rad", "dvel_mps")
    rot = {n: getattr(d, n) @ C.T for n in names if getattr(d, n) is not None}
    return ImuReadResult(replace(d, **rot), res.report)


class _WholeImu:
    """An IMU record read whole (a time-tagged log), with the stream's interface."""

    def __init__(self, res: Any) -> None:
        self.report = res.report
        self._imu = res.imu

    def __iter__(self) -> Any:
        return iter([self._imu])

    def close(self) -> None:
        """Nothing to close."""

    def __enter__(self) -> _WholeImu:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _run_filter(cfg: Options, gobs, nav, spp, fixes, lines: list[str], rate, row_sink, *,  # noqa: ANN001, ANN202
                progress: bool = True, covariance: bool = False, diff: Any = None):  # fmt: skip
    """LC or TC over the IMU file (progress bar on a terminal's stderr); returns the per-epoch
    Solution (IMU position) and the filter's :class:`~tightnav.fusion.engine.TcSolution`.
    ``rate``: :func:`_filter_output_rate`; ``row_sink``: receives the rows block by block
    (``row_sink`` of ``run_tc``); ``progress``, ``covariance``: as in :func:`run`; ``diff``:
    the rover and base for TC against the base (:func:`_read_tc_differential`)."""
    stream, correct = _open_imu(cfg)
    try:
        return _run_filter_on(
            cfg, gobs, nav, spp, fixes, lines, stream, correct, rate, row_sink, progress,
            covariance, diff,
        )  # fmt: skip
    finally:
        stream.close()


def _run_filter_on(cfg: Options, gobs, nav, spp, fixes, lines, stream, correct, rate, row_sink,  # noqa: ANN001, ANN202
                   progress: bool = True, covariance: bool = False, diff: Any = None):  # fmt: skip
    """:func:`_run_filter` on an open IMU stream (closed by the caller)."""
    from .fusion import engine
    from .imu.buffer import ImuBuffer

    imu = ImuBuffer(stream, correct=correct, max_gap_s=cfg.imu.max_gap_s)
    r_out, imu_hz = cfg.output.rate_hz, 1.0 / imu.nominal_dt_s
    if isinstance(r_out, float) and r_out > imu_hz * (1.0 + 1e-6):
        raise ConfigError(
            f"output.rate_hz: {r_out:g} Hz exceeds the rate of {cfg.imu.file} ({imu_hz:.6g} Hz); "
            'use "imu" for a row at every sample'
        )
    src = cfg.gnss.solution if cfg.gnss.solution is not None else cfg.gnss.obs
    if fixes is not None:
        ok, t_fix = fixes.valid, fixes.t_fix
    elif spp is not None:
        ok, t_fix = spp.valid, spp.t_gps_s
    else:  # TC without SPP per epoch: the epochs that could have a fix
        from .gnss.spp import fixable_epochs

        ok, t_fix = fixable_epochs(gobs), gobs.t_rx_gps_s
    if not ok.any():
        raise ConfigError(f"{src}: no epoch with a GNSS fix to start the filter from")
    t_gnss = (float(t_fix[ok][0]), float(t_fix[ok][-1]))
    if cfg.init.start_tow_s is not None and fixes is not None:
        what = "gnss.solution" if cfg.gnss.solution is not None else "gnss.differential"
        raise ConfigError(f"init.start_tow_s: not with {what} (cut the input files)")
    if cfg.init.start_tow_s is not None:
        week = np.floor(t_gnss[0] / 604800.0)
        t0 = week * 604800.0 + cfg.init.start_tow_s
        keep = gobs.t_rx_gps_s >= t0 - 1e-6
        if not keep.any():
            raise ConfigError(f"init.start_tow_s: {cfg.init.start_tow_s} is after the last epoch")
        gobs, spp = _from_epoch(gobs, spp, int(np.argmax(keep)))
    # IMU data long before the first epoch are not needed (beyond the static alignment window)
    imu.release_before(t_gnss[0] - cfg.init.static_s - 2.0)
    if t_gnss[1] < imu.t_start_gps_s or not imu.extend_to(t_gnss[0]):
        end = f"{imu.t_end_gps_s:.1f}" if imu.exhausted else "…"
        raise ConfigError(
            f"IMU and GNSS do not overlap in time: {cfg.imu.file} covers GPS s "
            f"{imu.t_start_gps_s:.1f}–{end}, {src} {t_gnss[0]:.1f}–{t_gnss[1]:.1f}"
        )
    spp_opt = spp_options(cfg)  # those of the SPP solved where the filter needs a fix
    if fixes is not None:
        init = engine.initial_state_from_fixes(fixes, imu, cfg)
    else:
        init = engine.initial_state_from_spp(gobs, nav, imu, cfg, spp=spp, spp_options=spp_opt)
    lines.append(f"  start at GPS s {init.t_gps_s:.2f}: {init.how}")
    dense = bool(cfg.filter.smoother) and rate is not None  # smoothed rows between epochs
    kw = {
        "progress": progress,
        "smoother": bool(cfg.filter.smoother),
        "output_rate_hz": None if dense else rate,
        "row_sink": None if dense else row_sink,
        "store_covariance": dense or covariance,
        # at or below the GNSS rate: a fixed grid, INS rows through outages to the IMU's end
        "grid_hz": None if rate is not None else (cfg.output.rate_hz or _gnss_rate_hz(t_fix)),
    }
    if fixes is not None:
        fsol = engine.run_lc_fixes(fixes, imu, cfg, init=init, **kw)
    elif cfg.filter.mode == "lc":
        fsol = engine.run_lc(gobs, nav, imu, cfg, init=init, spp=spp, **kw)
    elif diff is not None:
        fsol, report = engine.run_tc_differential(
            diff.rovers, nav, diff.bases, diff.age_s, imu, cfg, spp, init=init, **kw
        )
        lines += report.lines()
    else:
        fsol = engine.run_tc(gobs, nav, imu, cfg, init=init, spp=spp, spp_options=spp_opt, **kw)
    for t, what in fsol.events:
        lines.append(f"  at GPS s {t:.2f}: {what}")
    if dense:
        from .fusion.densify import densify

        again, _ = _open_imu(cfg)  # a second pass over the file, from the smoothed epochs
        with again:
            buf = ImuBuffer(again, correct=correct, max_gap_s=cfg.imu.max_gap_s)
            every = 1 if rate == "imu" else max(1, round(1.0 / (float(rate) * buf.nominal_dt_s)))
            densify(fsol, buf, cfg, every=every, row_sink=row_sink)
        lines.append(
            f"  smoothed rows between the epochs at every {every} IMU sample(s): strapdown from "
            "each smoothed epoch, the closure to the next spread over the interval"
        )
    lines.append(stream.report.summary().rstrip())
    if imu.cut is not None:
        lines.append(
            f"  IMU data end at GPS s {imu.cut[0]:.3f}: the time tags jump by {imu.cut[1]:.6g} s "
            f"there (more than imu.max_gap_s = {cfg.imu.max_gap_s:g} s); the rest of "
            f"{cfg.imu.file} is not used"
        )
    if not imu.exhausted:
        lines.append(
            f"  (read up to GPS s {imu.t_end_gps_s:.3f}: the rest follows the last GNSS epoch)"
        )
    if cfg.imu.calibration is not None:
        lines.append(f"  calibration {cfg.imu.calibration} applied")
    if not np.array_equal(cfg.imu.C_s_b, np.eye(3)):
        lines.append(f"  mounting {cfg.imu.mounting} (+ rpy {cfg.imu.mounting_rpy_deg}) applied")
    lines.append(f"  IMU samples held at most: {imu.max_held} of {imu.n_seen} read")
    for a, b in getattr(fsol, "imu_gaps", []):
        lines.append(f"  IMU gap {b - a:.3f} s at GPS s {a:.3f}: bridged")
    for t, shift in getattr(fsol, "clock_jumps", []):
        lines.append(f"  receiver clock jump of {shift / 299792.458:.3f} ms repaired at {t:.1f}")
    if np.isfinite(fsol.innov_rms_pr).any():
        rms = float(np.sqrt(np.nanmean(fsol.innov_rms_pr**2)))
        text = f"  standardised pseudorange/position innovations: RMS {rms:.2f}"
        if np.isfinite(fsol.innov_rms_rr).any():
            rr = float(np.sqrt(np.nanmean(fsol.innov_rms_rr**2)))
            text += f", range-rate/velocity {rr:.2f}"
        lines.append(text + " (1 = consistent with the configured sigmas)")
    if fsol.report is not None and fsol.report.n:
        lines.append("  consistency per row kind (standardised innovations; 1 = consistent):")
        lines += [f"    {ln}" for ln in fsol.report.lines()]
    if fsol.n_starved:
        lines.append(
            f"  {fsol.n_starved} epochs with starved robust weights: updated with the KF gate "
            "on an inflated prior"
        )
    n_grid = int(np.count_nonzero((fsol.status == "ins") & ~np.isfinite(fsol.innov_rms_pr)))
    if n_grid:
        lines.append(f"  {n_grid} INS-only rows (GNSS outages, to the end of the IMU data)")
    return fsol.to_solution(cfg.output.point), fsol


def _from_epoch(gobs, spp, k: int):  # noqa: ANN001, ANN202
    """Observables and SPP result (None: none) from epoch ``k`` on (``init.start_tow_s``)."""
    from dataclasses import replace

    if spp is None:
        return gobs.epochs(k, gobs.n_epochs), None
    sp2 = replace(
        spp,
        **{
            n: (getattr(spp, n)[k:] if isinstance(getattr(spp, n), np.ndarray) else getattr(spp, n))
            for n in spp.__dataclass_fields__
            if n not in ("isb_m", "excluded", "skipped")
        },
        isb_m={s_: v[k:] for s_, v in spp.isb_m.items()},
        excluded=spp.excluded[k:],
    )
    return gobs.epochs(k, gobs.n_epochs), sp2


#: Variants of :func:`compare`: label -> (filter.mode, filter.method, gnss.differential).
#: Those of :func:`needs_base` run against ``gnss.base_obs``.
VARIANTS: dict[str, tuple[str, str, str]] = {
    "spp": ("spp", "kf", "none"),
    "dgps": ("dgps", "kf", "none"),
    "rtk": ("rtk", "kf", "none"),
    "lc-rtk": ("lc", "kf", "phase"),
    "lc-kf": ("lc", "kf", "none"),
    "lc-iae": ("lc", "iae", "none"),
    "lc-mls": ("lc", "mls", "none"),
    "tc-kf": ("tc", "kf", "none"),
    "tc-iae": ("tc", "iae", "none"),
    "tc-mls": ("tc", "mls", "none"),
    "tc-rtk": ("tc", "kf", "phase"),
}


def needs_base(variant: str) -> bool:
    """Whether the :data:`VARIANTS` entry ``variant`` runs against a base station (modes
    dgps/rtk, or lc/tc with ``gnss.differential`` code/phase)."""
    mode, _, diff = VARIANTS[variant]
    return mode in DIFFERENTIAL_MODES or diff != "none"


#: The seed's comparison: SPP, LC and the three TC filters.
DEFAULT_VARIANTS = ("spp", "lc-kf", "tc-kf", "tc-iae", "tc-mls")


@dataclass
class CompareResult:
    """What :func:`compare` produced: an error table per variant, the files, a summary."""

    tables: dict[str, object] = field(default_factory=dict)  #: label -> ErrorTable
    files: dict[str, Path] = field(default_factory=dict)
    lines: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """The comparison for the terminal."""
        return "\n".join(self.lines)


def compare(
    cfg: Options,
    variants: tuple[str, ...] | list[str] = DEFAULT_VARIANTS,
    *,
    truth: str | Path | None = None,
    out_dir: str | Path | None = None,
) -> CompareResult:
    """The seed's comparison table on the files of ``cfg``: each variant of :data:`VARIANTS`
    run with the rest of the configuration unchanged (:func:`run`), its solution written to
    ``out_dir`` (default: the folder of ``[output] file``) as ``<stem>_<variant>.csv`` (each
    format of ``[output] format`` with its suffix) and evaluated against ``truth`` (default
    ``[output] truth``) over the same span (availability comparable); with ``[output] plots``
    also the error and trajectory PNGs of all variants.

    Raises ConfigError for an unknown variant, no reference, LC/TC without ``imu.file``, or a
    variant against a base (:func:`needs_base`) without ``gnss.base_obs``.
    """
    from dataclasses import replace

    from .evaluate import ERROR_TABLE_NOTE, format_error_table, position_errors
    from .io.paths import check_outputs
    from .io.solution import read_truth

    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or not variants:
        raise ConfigError(
            f"variants: {', '.join(unknown) or 'none given'} (choose from {', '.join(VARIANTS)})"
        )
    ref = Path(truth) if truth is not None else cfg.output.truth
    if ref is None:
        raise ConfigError("compare needs a reference trajectory: [output] truth or --truth")
    if cfg.imu.file is None and any(VARIANTS[v][0] in ("lc", "tc") for v in variants):
        raise ConfigError("imu.file: the lc/tc variants need an IMU file")
    based = [v for v in variants if needs_base(v)]
    if based and cfg.gnss.base_obs is None:
        what = f"the variants {', '.join(based)} need" if len(based) > 1 else f"{based[0]} needs"
        raise ConfigError(
            f"gnss.base_obs: {what} a base station (set gnss.base_obs and its position)"
        )
    folder = Path(out_dir) if out_dir is not None else cfg.output.file.parent
    stem = cfg.output.file.stem
    from .io.export import output_files

    outputs: dict[str, Path] = {}
    for v in variants:  # <stem>_<variant>.csv and the other formats of [output] format
        for f, p in output_files(folder / f"{stem}_{v}.csv", cfg.output.format).items():
            outputs[v if f == "csv" else f"{v} {f}"] = p
    if cfg.output.plots:
        outputs |= {
            f"plot_{w}": folder / f"{stem}_compare_{w}.png" for w in ("errors", "trajectory")
        }
    check_outputs(
        {f"output {k}": p for k, p in outputs.items()}, {**cfg.input_files(), "truth": ref}
    )
    truth_sol = read_truth(ref)
    folder.mkdir(parents=True, exist_ok=True)
    res = CompareResult()
    sols = {}
    for v in variants:
        mode, method, diff = VARIANTS[v]
        gnss_only = mode in ("spp", *DIFFERENTIAL_MODES)
        rate = None if gnss_only and cfg.output.rate_hz == "imu" else cfg.output.rate_hz
        c = replace(
            cfg,
            gnss=replace(
                cfg.gnss, differential=diff, base_obs=cfg.gnss.base_obs if needs_base(v) else None
            ),
            filter=replace(cfg.filter, mode=mode, method=method),
            output=replace(cfg.output, truth=None, plots=False, rate_hz=rate),
        )
        t0 = time.perf_counter()
        run_res = run(c, folder / f"{stem}_{v}.csv")
        sols[v] = run_res.solution
        for kind, p in run_res.files.items():
            res.files[v if kind == "solution" else f"{v} {kind}"] = p
        res.lines.append(f"{v}: {len(run_res.solution)} epochs in {time.perf_counter() - t0:.1f} s")
    t_all = [s.t_gps_s for s in sols.values() if len(s)]
    span = (min(float(t[0]) for t in t_all), max(float(t[-1]) for t in t_all)) if t_all else None
    for v, s in sols.items():
        res.tables[v] = position_errors(s, truth_sol, span_s=span)
    res.lines += ["", f"against {ref}:", ERROR_TABLE_NOTE, format_error_table(res.tables)]  # type: ignore[arg-type]
    antenna = [v for v in variants if VARIANTS[v][0] in ("spp", *DIFFERENTIAL_MODES)]
    if antenna and any(VARIANTS[v][0] in ("lc", "tc") for v in variants):
        if np.any(np.asarray(cfg.imu.lever_arm_m) != 0.0):
            res.lines.append(
                f"note: the rows of {', '.join(antenna)} are the antenna's, those of lc/tc the "
                f"IMU's: with imu.lever_arm_m = {list(cfg.imu.lever_arm_m)} m the former's "
                "errors include the lever arm"
            )
    res.lines += _motion_lines(res.tables)
    if cfg.output.plots:
        from .plots import plot_errors, plot_trajectory

        res.files["plot_errors"] = plot_errors(outputs["plot_errors"], res.tables)  # type: ignore[arg-type]
        res.files["plot_trajectory"] = plot_trajectory(outputs["plot_trajectory"], sols)
    for k, p in res.files.items():
        res.lines.append(f"wrote {k}: {p}")
    return res
