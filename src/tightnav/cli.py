"""The ``tightnav`` command line.

Every user error (bad file, bad option, an output that would overwrite an input, a file that
cannot be written) ends in a one-line message on stderr and exit code 2; an internal error
(a bug) in a one-line message asking for a report and exit code 3 (``--debug``: the
traceback instead); output cut off by a closed pipe (``tightnav options | head``) ends
quietly with exit code 141, as a Unix tool killed by SIGPIPE; Ctrl-C with 130.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from . import __version__
from .errors import ConfigError, TightnavError
from .options import IMU_FORMATS

SAMPLE_DIR = Path(__file__).resolve().parent / "data" / "sample" / "spirent_rose"


class _Parser(argparse.ArgumentParser):
    """An argument parser whose refusals are one line, as every other user error."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"tightnav: error: {self.prog}: {message} (see {self.prog} --help)\n")


def _systems(text: str) -> tuple[str, ...]:
    out = tuple(s.strip().upper() for s in text.split(",") if s.strip())
    if not out:
        raise argparse.ArgumentTypeError("give at least one system, e.g. G,E")
    for s in out:
        if s not in ("G", "E", "C", "J", "R"):
            raise argparse.ArgumentTypeError(f"unknown system {s!r} (use G, E, C, J, R)")
    return out


def _floats3(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three numbers a,b,c, got {text!r}") from None
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers a,b,c, got {text!r}")
    return vals  # type: ignore[return-value]


def _formats(text: str) -> tuple[str, ...]:
    from .options import OUTPUT_FORMATS

    out = tuple(f.strip().lower() for f in text.split(",") if f.strip())
    if not out:
        raise argparse.ArgumentTypeError("give at least one format, e.g. csv,pos")
    for f in out:
        if f not in OUTPUT_FORMATS:
            raise argparse.ArgumentTypeError(
                f"unknown format {f!r} (use {', '.join(OUTPUT_FORMATS)})"
            )
    if len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"a format is listed twice: {text}")
    return out


def _add_format_option(p: argparse.ArgumentParser, default: str | None) -> None:
    p.add_argument(
        "--format",
        type=_formats,
        default=None if default is None else _formats(default),
        metavar="FMT[,FMT]",
        help="files to write, each named as the solution with its suffix: csv (solution CSV), "
        "pos (RTKLIB .pos), nmea (GGA, RMC, GST), kml (track by mode, clamped to the ground), "
        "geojson" + (f" (default: {default})" if default else " (default: [output] format)"),
    )


def _solution_files(out: str, formats: tuple[str, ...]) -> dict[str, Path]:
    """The file of each format for ``--out`` (checked against the inputs by the caller)."""
    from .io.export import output_files

    return output_files(out, formats)


def _output_names(files: dict[str, Path]) -> dict[str, Path]:
    return {("--out" if f == "csv" else f"--format {f}"): p for f, p in files.items()}


def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers a[,b...], got {text!r}") from None


def _toml_value(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` with VALUE a TOML value (a bare word is taken as a string)."""
    import tomllib

    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        v: object = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        v = value.strip()
    return key.strip(), v


#: The limits of each numeric flag: an option of the run configuration (``section.key``) or a
#: quantity of :data:`tightnav.options.QUANTITIES` — one definition of each limit.
FLAG_LIMITS: dict[str, dict[str, str]] = {
    "spp": {
        "--elevation-mask": "gnss.elevation_mask_deg",
        "--cn0-mask": "gnss.cn0_mask_dbhz",
        "--pseudorange-sd": "filter.pseudorange_sd_m",
    },
    "evaluate": {"--truth-llh": "lat_deg,lon_deg,height_m"},
    "ins": {
        "--init-tow": "tow_s",
        "--init-llh": "lat_deg,lon_deg,height_m",
        "--init-ecef": "ecef_m",
        "--init-vel-ned": "speed_mps",
        "--init-att-deg": "attitude_deg",
        "--align-s": "init.static_s",
        "--out-rate-hz": "out_rate_hz",
    },
    "allan": {"--rate": "imu_rate_hz"},
    "rtk": {
        "--elevation-mask": "gnss.elevation_mask_deg",
        "--min-ratio": "rtk.min_ratio",
        "--base-llh": "lat_deg,lon_deg,height_m",
        "--base-ecef": "ecef_m",
    },
    "calibrate": {
        "--lat": "lat_deg",
        "--height": "height_m",
        "--g": "gravity_mps2",
        "--init-static-s": "static_period_s",
        "--accel-bias-guess": "raw",
    },
}


def check_flags(command: str, args: argparse.Namespace) -> None:
    """Check every numeric flag of ``command`` given in ``args`` against its limits
    (:data:`FLAG_LIMITS`); a ConfigError naming the flag otherwise."""
    from .options import check_number, limits

    for flag, spec in FLAG_LIMITS.get(command, {}).items():
        v = getattr(args, flag.lstrip("-").replace("-", "_"), None)
        if v is None:
            continue
        vals = v if isinstance(v, tuple) else (v,)
        names = spec.split(",")
        for i, x in enumerate(vals):
            check_number(flag, x, limits(names[min(i, len(names) - 1)]))


def _add_gnss_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--systems",
        type=_systems,
        default=("G", "E", "C", "J"),
        help="GNSS systems to use, comma separated from G,E,C,J,R (default G,E,C,J)",
    )
    p.add_argument(
        "--elevation-mask",
        type=float,
        default=10.0,
        metavar="DEG",
        help="elevation mask in degrees (default 10)",
    )
    p.add_argument(
        "--cn0-mask", type=float, default=0.0, metavar="DBHZ", help="C/N0 mask (default off)"
    )
    p.add_argument(
        "--iono",
        choices=("klobuchar", "off", "iono-free"),
        default="klobuchar",
        help="ionosphere: Klobuchar model, none, or the dual-frequency iono-free combination "
        "(L1 with L2/L5, E1 with E5a/E5b, B1I with B2I/B3I; default: %(default)s)",
    )
    p.add_argument("--tropo", choices=("saastamoinen", "off"), default="saastamoinen")
    p.add_argument(
        "--weighting",
        choices=("sin2", "sin", "seed", "equal"),
        default="sin2",
        help="pseudorange elevation weighting: sin2 = a²+b²/sin²(el) (default), "
        "sin = 1/sin²(el), seed = 1/(2 sin el) below 30° (the rule of the design "
        "specification the filter follows), equal",
    )
    p.add_argument(
        "--pseudorange-sd",
        type=float,
        default=0.3,
        metavar="M",
        help="pseudorange standard deviation at zenith for weighting and the chi-square test "
        "(default 0.3 m, RTKLIB's)",
    )
    p.add_argument(
        "--no-fde", action="store_true", help="no chi-square fault detection and exclusion"
    )


def _spp_options(args: argparse.Namespace):  # noqa: ANN202 - lazy import of the types
    from .gnss.observables import ObservableOptions
    from .gnss.spp import SppOptions

    obs_opt = ObservableOptions(
        systems=args.systems,
        elevation_mask_deg=args.elevation_mask,
        cn0_mask_dbhz=args.cn0_mask,
        iono=args.iono,
        tropo=args.tropo,
    )
    return SppOptions(
        observables=obs_opt,
        weighting=args.weighting,
        fde=not args.no_fde,
        pseudorange_sd_m=args.pseudorange_sd,
    )


def cmd_spp(args: argparse.Namespace) -> int:
    """Run SPP on a RINEX observation file and navigation file(s); write a solution CSV."""
    from .gnss.spp import run_spp_files
    from .io.export import write_outputs
    from .io.paths import check_outputs
    from .io.results import solution_from_spp
    from .io.solution import make_provenance

    check_flags("spp", args)
    files = _solution_files(args.out, args.format)
    check_outputs(_output_names(files), {"obs": args.obs, "nav": args.nav})
    t0 = time.perf_counter()
    opt = _spp_options(args)
    run = run_spp_files(args.obs, args.nav, opt, keep_observables=False)
    sol = solution_from_spp(run.result)
    prov = make_provenance(" ".join(["tightnav", *sys.argv[1:]]), [args.obs, *args.nav])
    write_outputs(files, sol, prov)  # each file through atomic_output: errors name it
    dt = time.perf_counter() - t0
    print(run.summary())
    print(f"wrote {len(sol)} epochs to {', '.join(map(str, files.values()))} in {dt:.2f} s")
    return 0


def cmd_convert(args: argparse.Namespace) -> int:
    """Convert a UBX log to RINEX 3 observation/navigation files (and NAV-PVT to CSV)."""
    from .gnss.rinex.nav_writer import write_rinex3_nav
    from .gnss.rinex.obs_writer import ObsFileInfo, write_obs_data
    from .gnss.ubx import read_ubx
    from .io.paths import check_outputs
    from .io.solution import make_provenance, write_solution_csv

    outs = {"--rinex": args.rinex, "--nav": args.nav, "--pvt": args.pvt}
    if not any(outs.values()):
        raise TightnavError("convert: give at least one of --rinex, --nav, --pvt")
    check_outputs(outs, {"UBX log": args.input})
    data = read_ubx(args.input)
    print(f"{args.input}: " + ", ".join(f"{k} {v}" for k, v in sorted(data.counts.items())))
    for w in data.warnings:
        print(f"  {w}")
    try:
        if args.rinex:
            if data.obs is None:
                raise TightnavError(f"{args.input}: no RXM-RAWX observations to write")
            info = ObsFileInfo(
                marker_name=data.obs.header.marker_name,
                marker_type="NON_GEODETIC",
                approx_position_m=data.obs.header.approx_position_m,
                leap_seconds=data.obs.header.leap_seconds,
                glonass_slots=data.obs.header.glonass_slots,
                comments=(f"converted from {Path(args.input).name}",),
            )
            write_obs_data(args.rinex, data.obs, info)
            n_sat = sum(len(v) for v in data.obs.sats.values())
            print(f"wrote {data.obs.n_epochs} epochs, {n_sat} satellites to {args.rinex}")
        if args.nav:
            write_rinex3_nav(args.nav, data.nav)
            cnt = ", ".join(f"{s} {n}" for s, n in data.nav.count().items()) or "none"
            print(f"wrote ephemerides ({cnt}) to {args.nav}")
        if args.pvt:
            if data.pvt is None:
                raise TightnavError(f"{args.input}: no NAV-PVT fix to write")
            prov = make_provenance(" ".join(["tightnav", *sys.argv[1:]]), [args.input])
            write_solution_csv(Path(args.pvt), data.pvt, prov)
            print(f"wrote {len(data.pvt)} NAV-PVT fixes to {args.pvt}")
    except OSError as exc:
        raise TightnavError(f"cannot write: {exc}") from None
    return 0


def cmd_rtk(args: argparse.Namespace) -> int:
    """DGNSS or RTK of a rover against a base station; write a solution CSV."""
    from .fusion.rtk import run_rtk_files
    from .io.export import write_outputs
    from .io.paths import check_outputs
    from .io.results import solution_from_rtk
    from .io.solution import make_provenance
    from .options import Options

    check_flags("rtk", args)
    files = _solution_files(args.out, args.format)
    check_outputs(_output_names(files), {"rover": args.rover, "base": args.base, "nav": args.nav})
    if args.base_llh is not None and args.base_ecef is not None:
        raise ConfigError("--base-llh and --base-ecef: give one of them")
    t0 = time.perf_counter()
    opt = Options().with_(
        {
            "gnss.systems": args.systems,
            "gnss.elevation_mask_deg": args.elevation_mask,
            "gnss.iono": args.iono,
            "gnss.tropo": args.tropo,
            "filter.mode": "dgps" if args.mode == "dgps" else "rtk",
            "rtk.dynamics": "static" if args.mode == "static" else "kinematic",
            "rtk.frequencies": args.frequencies,
            "rtk.min_ratio": args.min_ratio,
        }
    )
    run = run_rtk_files(
        args.rover, args.base, args.nav, opt, base_llh_deg=args.base_llh,
        base_ecef_m=args.base_ecef,
    )  # fmt: skip
    sol = solution_from_rtk(run.result)
    prov = make_provenance(
        " ".join(["tightnav", *sys.argv[1:]]), [args.rover, args.base, *args.nav]
    )
    write_outputs(files, sol, prov)
    print(run.summary())
    print(
        f"wrote {len(sol)} epochs to {', '.join(map(str, files.values()))} in "
        f"{time.perf_counter() - t0:.2f} s"
    )
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Print the error table of a solution CSV against a truth file or a fixed point."""
    import json

    from .evaluate import (
        ERROR_TABLE_NOTE,
        evaluate_files,
        format_error_table,
        format_motion_table,
        format_sigma_check,
    )
    from .io.paths import check_outputs

    if (args.truth is None) == (args.truth_llh is None):
        raise ConfigError("give exactly one of --truth FILE or --truth-llh LAT,LON,H")
    check_flags("evaluate", args)
    check_outputs({"--json": args.json}, {"solution": args.solution, "--truth": args.truth})
    table = evaluate_files(
        args.solution,
        truth_path=args.truth,
        truth_llh=args.truth_llh,
        include_unchecked=args.include_unchecked,
        truth_quality=args.truth_quality,
    )
    print(ERROR_TABLE_NOTE)
    print(format_error_table({Path(args.solution).name: table}))
    motion = format_motion_table({Path(args.solution).name: table})
    if motion:
        print("velocity (m/s) and attitude (deg) RMS errors:")
        print(motion)
    if (check := format_sigma_check(table)) is not None:
        print(check)
    if args.json:
        from .io.paths import atomic_output

        with atomic_output(args.json) as tmp:
            tmp.write_text(json.dumps(table.to_dict(), indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


def cmd_compile(args: argparse.Namespace) -> int:
    """Compile the Numba kernels of every command once (or load them when cached)."""
    from .jitcache import warm_cache

    t = time.perf_counter()
    cold = warm_cache()
    if cold:
        print(
            f"kernels compiled in {time.perf_counter() - t:.1f} s, but Numba wrote no cache for "
            f"{', '.join(cold)} (is the cache folder writable? NUMBA_CACHE_DIR sets it): "
            "every run compiles them again"
        )
        return 1
    print(f"kernels compiled and cached in {time.perf_counter() - t:.1f} s")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The comparison table (SPP, LC, TC-KF, TC-IAE, TC-MLS) on the shipped sample."""
    from .demo import run_demo

    print(run_demo(args.out_dir))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    """A configuration-driven run: SPP, LC or TC with the configured method."""
    from .config import load_config
    from .pipeline import run

    cfg = load_config(args.config)
    if args.format is not None:
        cfg = cfg.with_({"output.format": args.format})
    res = run(cfg, args.out)
    print(res.summary())
    return 0


def cmd_batch(args: argparse.Namespace) -> int:
    """Many runs of one base configuration (a manifest), or a Monte Carlo on the simulator."""
    import numpy as np

    from .batch import (
        check_batch_outputs,
        dask_client,
        execute,
        format_summary,
        read_manifest,
        read_monte_carlo,
        worker_costs,
    )
    from .fusion.progress import progress_bar

    if args.jobs < 1:
        raise ConfigError(f"-j: give at least one worker process, got {args.jobs}")
    cores = os.cpu_count() or 1
    if args.jobs > 8 * cores:
        raise ConfigError(
            f"-j: {args.jobs} worker processes on {cores} cores (at most {8 * cores}); "
            "for more, use a Dask cluster (--scheduler)"
        )
    if args.scheduler is not None and args.dask_local is not None:
        raise ConfigError("--scheduler and --dask-local exclude each other")
    mc = None
    if args.monte_carlo is not None:
        if args.base is not None:
            raise ConfigError("--base: not with --monte-carlo (give base in its configuration)")
        mc = read_monte_carlo(args.manifest, args.monte_carlo)
        specs = mc.specs
    else:
        specs = read_manifest(args.manifest, args.base)
    check_batch_outputs(specs)
    ens_path = mc.out_dir / "ensemble.csv" if mc is not None else None
    if ens_path is not None:
        from .io.paths import check_outputs

        check_outputs({"ensemble": ens_path}, {"config": args.manifest})
    client = None
    if args.scheduler is not None or args.dask_local is not None:
        client = dask_client(args.scheduler, args.dask_local)
    bar = progress_bar(True, "batch", unit="run")
    if bar is not None:
        bar.start(len(specs))
    n_done = 0

    def done(o) -> None:  # noqa: ANN001
        nonlocal n_done
        n_done += 1
        if bar is not None:
            bar.update(n_done)
        if args.verbose and o.ok:
            print(f"== {o.name}\n" + "\n".join(o.lines), flush=True)

    from .jitcache import COMMAND_KERNELS, cold_modules

    parallel = client is not None or args.jobs > 1
    try:  # a cold Numba cache: the first run alone compiles it, the others load it
        first_alone = parallel and bool(cold_modules(COMMAND_KERNELS["batch"]))
    except Exception:  # only an optimisation
        first_alone = False
    t0 = time.perf_counter()
    try:
        outcomes = execute(
            specs, jobs=args.jobs, client=client, on_done=done, first_alone=first_alone
        )
    finally:
        if bar is not None:
            bar.close(n_done)
        if client is not None:
            client.close()
    wall = time.perf_counter() - t0
    where = (
        f"Dask scheduler {args.scheduler}"
        if args.scheduler
        else f"a Dask LocalCluster of {args.dask_local} workers"
        if args.dask_local
        else f"{min(args.jobs, len(specs))} worker processes"
        if args.jobs > 1
        else "this process"
    )
    print(format_summary(outcomes))
    if mc is None or args.verbose or client is not None or args.jobs > 1:
        for line in worker_costs(outcomes):
            print(line)
    ok = [o for o in outcomes if o.ok]
    print(f"{len(ok)} of {len(outcomes)} runs done in {wall:.1f} s in {where}")
    if mc is not None and ok:
        from .ensemble import ensemble_statistics
        from .errors import DataError
        from .io.paths import atomic_output

        try:
            stats = ensemble_statistics(
                [o.ensemble for o in ok], skip_s=mc.skip_s, names=[o.name for o in ok]
            )
        except ValueError as exc:  # no common epoch, nothing left after skip_s
            raise DataError(f"{args.manifest}: {exc}") from None
        print(stats.table())
        header, rows = stats.to_csv_rows()
        with atomic_output(ens_path) as tmp:
            np.savetxt(tmp, rows, delimiter=",", header=",".join(header), comments="", fmt="%.6f")
        print(f"wrote ensemble: {ens_path} (ANEES per epoch with its bounds)")
    failed = [o for o in outcomes if not o.ok]
    for o in failed:
        print(f"tightnav: run {o.name} failed: {o.message}", file=sys.stderr)
    if failed:
        names = ", ".join(o.name for o in failed)
        print(f"tightnav: error: {len(failed)} of {len(outcomes)} runs failed: {names}",
              file=sys.stderr)  # fmt: skip
        return 1
    return 0


def cmd_options(args: argparse.Namespace) -> int:
    """Every run-configuration key with its default, unit and meaning."""
    from .config import schema

    print(schema())
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """The comparison table of SPP, LC and TC variants on the files of a configuration."""
    from .config import load_config
    from .pipeline import compare

    cfg = load_config(args.config)
    if args.format is not None:
        cfg = cfg.with_({"output.format": args.format})
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    res = compare(cfg, variants, truth=args.truth, out_dir=args.out_dir)
    print(res.summary())
    return 0


def cmd_ins(args: argparse.Namespace) -> int:
    """INS-only dead reckoning of an IMU file from a given or statically aligned initial state."""
    import numpy as np

    from .frames import C_e_n, ecef_to_geodetic, geodetic_to_ecef
    from .imu.io import read_imu
    from .ins.alignment import align_static
    from .ins.mechanization import run_ins
    from .io.export import write_outputs
    from .io.paths import check_outputs
    from .io.solution import Solution, make_provenance
    from .rotation import euler321_to_dcm
    from .time import SECONDS_PER_WEEK

    if (args.init_llh is None) == (args.init_ecef is None):
        raise ConfigError("give the initial position with exactly one of --init-llh or --init-ecef")
    if args.align == "given" and args.init_att_deg is None:
        raise ConfigError("--init-att-deg ROLL,PITCH,YAW is needed unless --align static")
    if args.align == "static" and args.init_att_deg is not None:
        raise ConfigError("--init-att-deg and --align static exclude each other")
    check_flags("ins", args)
    files = _solution_files(args.out, args.format)
    check_outputs(_output_names(files), {"imu": args.imu, "--calibration": args.calibration})
    imu, report = read_imu(args.imu, fmt=args.imu_format)
    print(report.summary())
    from .options import ImuOptions

    jump = np.flatnonzero(np.diff(imu.t_gps_s) > ImuOptions.max_gap_s)
    if jump.size:  # a jump of the time tags: the data end before it (as in `run`)
        k = int(jump[0]) + 1
        print(
            f"  IMU data end at t = {imu.t_gps_s[k - 1]:.3f} s: the time tags jump by "
            f"{imu.t_gps_s[k] - imu.t_gps_s[k - 1]:.6g} s there (more than "
            f"{ImuOptions.max_gap_s:g} s, imu.max_gap_s); the {imu.n - k} samples after it "
            "are not used"
        )
        imu = imu.slice(slice(0, k))
    if args.calibration:
        from .imu.calibration import CalibrationResult, apply_calibration

        imu = apply_calibration(imu, CalibrationResult.load(args.calibration))
        print(f"calibration {args.calibration} applied")
    if args.init_llh is not None:
        lat, lon, h = args.init_llh
        r0 = geodetic_to_ecef(np.radians(lat), np.radians(lon), h)
    else:
        r0 = np.asarray(args.init_ecef, dtype=float)
    L, lam, h0 = ecef_to_geodetic(r0)
    if args.init_ecef is not None:  # a point near the Earth's surface
        from .options import check_number, limits

        check_number("--init-ecef (its height)", float(h0), limits("height_m"))
    t_first = float(imu.t_gps_s[0] - imu.dt_s[0])
    if args.init_tow is not None:
        week = np.floor(t_first / SECONDS_PER_WEEK) if t_first > SECONDS_PER_WEEK else 0.0
        t0 = float(week * SECONDS_PER_WEEK + args.init_tow)
    else:
        t0 = t_first
    t_last = float(imu.t_gps_s[-1])
    span = f"the IMU data span {t_first:.3f} to {t_last:.3f} s"
    if not t_first - 1e-9 <= t0 < t_last:
        who = "--init-tow" if args.init_tow is not None else "start time"
        raise ConfigError(f"{who}: the start {t0:.3f} s is outside the IMU data ({span})")
    if args.align == "static" and t0 + args.align_s >= t_last:  # no data left to integrate
        raise ConfigError(
            f"--align-s: {args.align_s:g} s of static alignment from {t0:.3f} s run past the end "
            f"of the IMU data ({span}); give a shorter --align-s"
        )
    if args.align == "static":
        al = align_static(imu, L, h0, t_start=t0, duration_s=args.align_s)
        C_b_n = al.C_b_n
        t0 = t0 + args.align_s
        print(
            f"static alignment over {args.align_s:g} s: roll {np.degrees(al.roll):.3f}, "
            f"pitch {np.degrees(al.pitch):.3f}, yaw {np.degrees(al.yaw):.3f} deg"
        )
    else:
        roll, pitch, yaw = np.radians(args.init_att_deg)
        C_b_n = euler321_to_dcm(roll, pitch, yaw)
    v_n = np.asarray(args.init_vel_ned if args.init_vel_ned is not None else (0.0, 0.0, 0.0))
    C_n_e = C_e_n(L, lam).T
    traj = run_ins(imu, r0, C_n_e @ v_n, C_n_e @ C_b_n, t0, coning_sculling=imu.is_increments)
    keep = np.arange(traj.t_gps_s.size)
    imu_hz = 1.0 / float(imu.nominal_dt_s or np.median(imu.dt_s))
    if args.out_rate_hz > imu_hz * (1.0 + 1e-6):
        raise ConfigError(
            f"--out-rate-hz: {args.out_rate_hz:g} Hz exceeds the IMU rate ({imu_hz:.6g} Hz); "
            "use 0 for every sample"
        )
    if args.out_rate_hz > 0:
        # the IMU sample nearest to each output time t0 + k / rate (within half an interval)
        t = traj.t_gps_s
        grid = t[0] + np.arange(0.0, (t[-1] - t[0]) * args.out_rate_hz + 1e-9) / args.out_rate_hz
        j = np.clip(np.searchsorted(t, grid), 1, t.size - 1)
        j = np.where(np.abs(t[j - 1] - grid) <= np.abs(t[j] - grid), j - 1, j)
        keep = np.unique(j[np.abs(t[j] - grid) <= 0.5 * float(np.median(imu.dt_s))])
    roll, pitch, yaw = traj.rpy()
    sol = Solution.from_t_gps_s(
        traj.t_gps_s[keep],
        traj.r_eb_e[keep],
        v_eb_e=traj.v_eb_e[keep],
        num_sats=0,
        mode="ins",
        rpy_rad=np.stack([roll, pitch, yaw], axis=1)[keep],
    )
    write_outputs(files, sol, make_provenance(" ".join(["tightnav", *sys.argv[1:]]), [args.imu]))
    dur = traj.t_gps_s[-1] - traj.t_gps_s[0]
    print(
        f"integrated {traj.t_gps_s.size - 1} IMU samples ({dur:.1f} s); "
        f"wrote {len(sol)} epochs to {', '.join(map(str, files.values()))}"
    )
    return 0


def cmd_imu_convert(args: argparse.Namespace) -> int:
    """Read an IMU file in any layout ([imu] of a TOML, --format, --mapping) and write the
    canonical IMU CSV in body axes."""
    from .config import load_imu_options
    from .imu.io import write_imu_csv
    from .io.paths import check_outputs
    from .options import ImuOptions
    from .pipeline import read_imu_file

    table = dict(args.mapping) if args.mapping else None
    given = {"file": Path(args.input), "format": args.imu_format, "timetag": args.timetag}
    given["time_offset_s"] = args.time_offset_s
    if args.config is not None:
        imu = load_imu_options(args.config, **given)
        if table is not None:
            imu = ImuOptions(**{**_fields(imu), "mapping": {**(imu.mapping or {}), **table}})
    else:
        imu = ImuOptions(**{k: v for k, v in given.items() if v is not None}, mapping=table)
    inputs = {"input": imu.file, "--timetag": imu.timetag, "--config": args.config}
    check_outputs({"--out": args.out}, {k: v for k, v in inputs.items() if v is not None})
    imu_data, report = read_imu_file(imu)
    print(report.summary())
    prov = [f"tightnav imu convert {args.input}: {report.format} layout, {report.kind}"]
    if imu.mounting != "FRD" or imu.mounting_rpy_deg is not None:
        prov.append(f"mounting {imu.mounting} {imu.mounting_rpy_deg or ''} applied: body FRD")
    write_imu_csv(args.out, imu_data, prov)
    print(f"wrote {args.out}: {imu_data.n} samples")
    return 0


def _fields(section: object) -> dict[str, object]:
    from dataclasses import fields

    return {f.name: getattr(section, f.name) for f in fields(section)}  # type: ignore[arg-type]


def cmd_allan(args: argparse.Namespace) -> int:
    """Allan deviation and noise identification of every gyro and accelerometer axis."""
    from .imu.allan import run_allan
    from .io.paths import check_outputs

    check_flags("allan", args)
    check_outputs({"--json": args.json, "--plot": args.plot}, {"imu": args.imu})
    if args.plot:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise ConfigError("--plot needs matplotlib: pip install 'tightnav[plot]'") from None
    text = run_allan(
        args.imu, args.rate, json_path=args.json, plot_path=args.plot, fmt=args.imu_format
    )
    print(text, end="")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    """Simulate a trajectory, its IMU and (optionally) its GNSS observations from a TOML file."""
    from .sim.imu import simulate_from_toml

    t0 = time.perf_counter()
    paths = simulate_from_toml(args.config, args.out)
    for kind, path in paths.items():
        print(f"wrote {kind}: {path}")
    print(f"simulation done in {time.perf_counter() - t0:.1f} s")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Multi-position IMU calibration without a turntable; writes the calibration JSON."""
    from .imu.calibration import run_calibration
    from .io.paths import check_outputs

    check_flags("calibrate", args)
    check_outputs({"--out": args.out}, {"imu": args.imu, "--gyro": args.gyro})
    opts = {}
    if args.accel_bias_guess is not None:
        opts["accel_bias_guess"] = (args.accel_bias_guess,) * 3
    result, report = run_calibration(
        args.imu,
        gyro_path=args.gyro,
        lat_deg=args.lat,
        height_m=args.height,
        g_mps2=args.g,
        init_static_s=args.init_static_s,
        **opts,
    )
    print(report)
    result.save(args.out)
    print(f"wrote {args.out}")
    return 0


def cmd_example(args: argparse.Namespace) -> int:
    """Write an example set of configuration files that works from the folder it is put in."""
    from .example import next_steps, write_example

    for p in write_example(args.name, args.out):
        print(f"wrote {p}")
    print("then:")
    for line in next_steps(args.name, args.out):
        print(f"  {line}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``tightnav`` command."""
    p = _Parser(
        prog="tightnav",
        description="GNSS/INS integrated navigation: RINEX, single point positioning, DGNSS and "
        "RTK against a base station, strapdown "
        "INS, tightly and loosely coupled Kalman filtering, IMU calibration, simulation and "
        "evaluation against truth.",
    )
    p.add_argument("--version", action="version", version=f"tightnav {__version__}")
    p.add_argument("--debug", action="store_true", help="show the traceback of an internal error")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    sp = sub.add_parser(
        "spp",
        help="single point positioning from RINEX obs + nav (or a u-blox UBX log)",
        description="Single point positioning (weighted least squares, Doppler velocity, "
        "chi-square FDE) of every epoch of a RINEX observation file or u-blox UBX log.",
    )
    sp.add_argument(
        "obs",
        help="RINEX observation file (2.x/3.x, plain, .gz or Hatanaka) or u-blox UBX log "
        "(RXM-RAWX)",
    )
    sp.add_argument(
        "nav",
        nargs="*",
        help="RINEX navigation file(s); optional for a UBX log (its RXM-SFRBX ephemerides)",
    )
    sp.add_argument("--out", required=True, metavar="SOL.csv", help="solution CSV to write")
    _add_format_option(sp, "csv")
    _add_gnss_options(sp)
    sp.set_defaults(func=cmd_spp)

    cv = sub.add_parser(
        "convert",
        help="convert a u-blox UBX log to RINEX 3 obs + nav",
        description="Decode a u-blox UBX log (RXM-RAWX observations, RXM-SFRBX ephemerides) "
        "and write RINEX 3.04 observation and navigation files; NAV-PVT optionally as a "
        "solution CSV.",
    )
    cv.add_argument("input", help="u-blox UBX log")
    cv.add_argument("--rinex", metavar="OUT.obs", help="RINEX 3.04 observation file to write")
    cv.add_argument("--nav", metavar="OUT.nav", help="RINEX 3.04 navigation file to write")
    cv.add_argument("--pvt", metavar="PVT.csv", help="NAV-PVT fixes as a solution CSV")
    cv.set_defaults(func=cmd_convert)

    rk = sub.add_parser(
        "rtk",
        help="DGNSS / RTK of a rover against a base station (RINEX obs + obs + nav)",
        description="Double-differenced code and Doppler (dgps), plus carrier phase with "
        "LAMBDA integer ambiguity resolution and the ratio test (kinematic, static): modes "
        "dgps, rtk-float, rtk-fix; columns ratio, num_fixed, age_s. Base position from "
        "--base-llh/--base-ecef, else the base header's APPROX POSITION (with a warning).",
    )
    rk.add_argument("rover", help="rover RINEX observation file or u-blox UBX log")
    rk.add_argument("base", help="base station RINEX observation file or u-blox UBX log")
    rk.add_argument(
        "nav", nargs="*", help="RINEX navigation file(s) (none: a UBX log's own ephemerides)"
    )
    rk.add_argument("--out", required=True, metavar="SOL.csv", help="solution CSV to write")
    _add_format_option(rk, "csv")
    rk.add_argument(
        "--base-llh", type=_floats3, metavar="LAT,LON,H",
        help="base antenna latitude, longitude (deg) and ellipsoidal height (m)",
    )  # fmt: skip
    rk.add_argument("--base-ecef", type=_floats3, metavar="X,Y,Z", help="base antenna ECEF (m)")
    rk.add_argument(
        "--mode", choices=("kinematic", "static", "dgps"), default="kinematic",
        help="kinematic or static RTK, or DGNSS (code and Doppler only); default %(default)s",
    )  # fmt: skip
    rk.add_argument(
        "--systems", type=_systems, default=("G", "E", "C", "J"),
        help="GNSS systems, comma separated from G,E,C,J,R (default G,E,C,J; GLONASS: code "
        "only)",
    )  # fmt: skip
    rk.add_argument(
        "--elevation-mask", type=float, default=10.0, metavar="DEG",
        help="elevation mask in degrees (default 10)",
    )  # fmt: skip
    rk.add_argument(
        "--frequencies", choices=("l1", "l1+l2"), default="l1",
        help="carrier phases used (default l1)",
    )  # fmt: skip
    rk.add_argument(
        "--min-ratio", type=float, default=3.0, metavar="R",
        help="ratio test threshold of the ambiguity fix (default 3.0)",
    )  # fmt: skip
    rk.add_argument("--iono", choices=("klobuchar", "off"), default="klobuchar")
    rk.add_argument("--tropo", choices=("saastamoinen", "off"), default="saastamoinen")
    rk.set_defaults(func=cmd_rtk)

    ev = sub.add_parser(
        "evaluate",
        help="error table of a solution against truth",
        description="Position errors (east/north/up max, mean, std; horizontal/3D RMS, 95th "
        "percentile, availability) of a solution CSV against a truth.",
    )
    ev.add_argument("solution", help="solution CSV written by tightnav (or an RTKLIB .pos)")
    ev.add_argument(
        "--truth", help="truth: solution CSV, RTKLIB .pos, or Spirent PVA CSV (interpolated)"
    )
    ev.add_argument(
        "--truth-llh",
        type=_floats3,
        metavar="LAT,LON,H",
        help="fixed true point: latitude, longitude (deg), ellipsoidal height (m)",
    )
    ev.add_argument(
        "--truth-quality",
        type=_ints,
        metavar="Q[,Q...]",
        help="use only the truth's epochs of these RTKLIB Q flags (1 fix, 2 float, … 6 ppp; "
        "e.g. 1: the fixed epochs of a .pos)",
    )
    ev.add_argument("--json", metavar="OUT.json", help="also write the figures as JSON")
    ev.add_argument(
        "--include-unchecked",
        action="store_true",
        help="also evaluate epochs of status unchecked (SPP without redundancy: no residual "
        "test was possible); by default they are left out and counted below the table",
    )
    ev.set_defaults(func=cmd_evaluate)

    ins = sub.add_parser(
        "ins",
        help="INS-only dead reckoning of an IMU file",
        description="Strapdown ECEF mechanization (Groves) of an IMU file from a given initial "
        "state or a static alignment; writes a solution CSV with attitude (mode 'ins').",
    )
    ins.add_argument("imu", help="IMU file: canonical IMU CSV or KF-GINS text")
    ins.add_argument(
        "--imu-format",
        choices=IMU_FORMATS,
        help="its layout (default: recognised; any other: tightnav imu convert)",
    )
    ins.add_argument("--out", required=True, metavar="SOL.csv", help="solution CSV to write")
    _add_format_option(ins, "csv")
    ins.add_argument(
        "--calibration",
        metavar="CAL.json",
        help="apply a `tightnav calibrate` result to the IMU data first",
    )
    ins.add_argument(
        "--init-tow",
        type=float,
        metavar="S",
        help="start time, GPS time of week (default: the first IMU sample)",
    )
    ins.add_argument(
        "--init-llh",
        type=_floats3,
        metavar="LAT,LON,H",
        help="initial position: latitude, longitude (deg), height (m)",
    )
    ins.add_argument("--init-ecef", type=_floats3, metavar="X,Y,Z", help="initial ECEF position")
    ins.add_argument(
        "--init-vel-ned",
        type=_floats3,
        metavar="VN,VE,VD",
        help="initial velocity north/east/down (m/s, default 0)",
    )
    ins.add_argument(
        "--init-att-deg",
        type=_floats3,
        metavar="ROLL,PITCH,YAW",
        help="initial attitude, Euler 3-2-1 of FRD body w.r.t. NED (deg)",
    )
    ins.add_argument(
        "--align",
        choices=("given", "static"),
        default="given",
        help="static: levelling + gyrocompassing over the first --align-s seconds",
    )
    ins.add_argument(
        "--align-s",
        type=float,
        default=60.0,
        metavar="S",
        help="static alignment window (default 60 s)",
    )
    ins.add_argument(
        "--out-rate-hz",
        type=float,
        default=1.0,
        metavar="HZ",
        help="output rate (default 1 Hz; 0 = every IMU sample)",
    )
    ins.set_defaults(func=cmd_ins)

    im = sub.add_parser(
        "imu",
        help="IMU files: convert any layout to the canonical IMU CSV",
        description="IMU file tools.",
    )
    im_sub = im.add_subparsers(dest="imu_command", metavar="IMU_COMMAND", required=True)
    ic = im_sub.add_parser(
        "convert",
        help="write an IMU file of any layout as the canonical IMU CSV (body FRD, SI)",
        description="Read an IMU file through its layout — [imu] format and [imu.mapping] of a "
        "TOML file (a run configuration works), --imu-format, --mapping KEY=VALUE, an RTKLIB .tag "
        "time-tag file — apply the mounting ([imu] mounting, mounting_rpy_deg) and write the "
        "canonical IMU CSV (gps_week, gps_tow_s, rates or increments in SI, body FRD axes).",
    )
    ic.add_argument("input", help="the IMU file")
    ic.add_argument("--out", required=True, metavar="OUT.csv", help="canonical IMU CSV (.gz ok)")
    ic.add_argument("--config", metavar="FILE.toml", help="a TOML file with an [imu] section")
    ic.add_argument(
        "--imu-format", choices=IMU_FORMATS, help="a named layout (default: recognised or [imu])"
    )
    ic.add_argument(
        "--mapping",
        type=_toml_value,
        action="append",
        metavar="KEY=VALUE",
        help="an [imu.mapping] field as TOML (repeatable), e.g. time=6 'gyro=[3,4,5]' "
        "'gyro_unit=\"deg/s\"'",
    )
    ic.add_argument("--timetag", metavar="FILE.tag", help="RTKLIB time-tag file of the log")
    ic.add_argument(
        "--time-offset-s", type=float, metavar="S", help="added to a time-tagged log's times"
    )
    ic.set_defaults(func=cmd_imu_convert)

    al = sub.add_parser(
        "allan",
        help="Allan deviation noise analysis of an IMU file",
        description="Overlapping Allan deviation of every axis and a least-squares fit of "
        "quantisation, random walk, bias instability, rate random walk and rate ramp; prints a "
        "noise table per sensor and the values to paste into a run configuration.",
    )
    al.add_argument("imu", help="IMU file (canonical IMU CSV or KF-GINS text; .gz allowed)")
    al.add_argument(
        "--imu-format",
        choices=IMU_FORMATS,
        help="its layout (default: recognised; any other: tightnav imu convert)",
    )
    al.add_argument(
        "--rate", type=float, metavar="HZ", help="sample rate (default: from time tags)"
    )
    al.add_argument("--json", metavar="OUT.json", help="write the figures as JSON")
    al.add_argument("--plot", metavar="OUT.png", help="log-log plot (needs matplotlib)")
    al.set_defaults(func=cmd_allan)

    cb = sub.add_parser(
        "calibrate",
        help="multi-position IMU calibration without a turntable",
        description="Tedaldi et al. (2014) / imu_tk calibration: static poses detected "
        "automatically after an initial static period; accelerometer scale, misalignment and "
        "bias by Levenberg-Marquardt on |g|^2 - |a|^2 (Somigliana gravity at the given "
        "latitude/height), gyro scale, misalignment and bias by matching the gravity direction "
        "between poses. Writes a calibration JSON that apply_calibration uses.",
    )
    cb.add_argument("imu", help="IMU file, or with --gyro the accelerometer file 't x y z'")
    cb.add_argument("--gyro", metavar="FILE", help="gyro file 't x y z' (imu_tk layout, counts)")
    cb.add_argument("--lat", type=float, required=True, metavar="DEG", help="latitude (deg)")
    cb.add_argument("--height", type=float, default=0.0, metavar="M", help="height (m)")
    cb.add_argument("--g", type=float, metavar="MPS2", help="local gravity (default Somigliana)")
    cb.add_argument(
        "--init-static-s",
        type=float,
        default=50.0,
        metavar="S",
        help="length of the initial static period (default 50 s)",
    )
    cb.add_argument(
        "--accel-bias-guess",
        type=float,
        metavar="RAW",
        help="initial accelerometer bias guess in raw units (e.g. 32768 counts)",
    )
    cb.add_argument("--out", required=True, metavar="CAL.json", help="calibration file to write")
    cb.set_defaults(func=cmd_calibrate)

    sm = sub.add_parser(
        "simulate",
        help="simulate truth, IMU and GNSS files from a TOML description",
        description="Reference trajectory (segments or a PVA file), IMU with an error model "
        "(presets consumer-mems, industrial-mems, tactical, navigation) and optionally RINEX 3 "
        "GNSS observations from broadcast ephemerides; an example: `tightnav example "
        "simulate-drive --out DIR`.",
    )
    sm.add_argument("config", help="simulation TOML file")
    sm.add_argument("--out", required=True, metavar="DIR", help="output folder")
    sm.set_defaults(func=cmd_simulate)

    rn = sub.add_parser(
        "run",
        help="run SPP, DGNSS, RTK, LC or TC as a TOML configuration says",
        description="Configuration-driven processing (every key: `tightnav options`; "
        "example: `tightnav example simulate-drive --out DIR`): RINEX obs + nav (or the fixes "
        "of a solution file, [gnss] solution, filtered by Q) and an IMU file (streamed in "
        "chunks; its layout [imu] format or [imu.mapping], RTKLIB time tags), mode spp | dgps "
        "| rtk (with [gnss] base_obs, no IMU) | lc | tc, method kf | iae | mls, lever arm, "
        "mounting, alignment, ZUPT/ZARU, NHC, scale factors, integrity resets; output CSV on a "
        "time grid through GNSS outages, or at the IMU rate (+ RTKLIB .pos, NMEA, KML, GeoJSON: "
        "[output] format; plots, the error table against [output] truth).",
    )
    rn.add_argument("config", help="run configuration (TOML)")
    rn.add_argument("--out", metavar="SOL.csv", help="solution CSV (overrides [output] file)")
    _add_format_option(rn, None)
    rn.set_defaults(func=cmd_run)

    bt = sub.add_parser(
        "batch",
        help="many runs of a base configuration (a manifest), or a Monte Carlo on the simulator",
        description="Runs each run of a manifest (TOML: base = CONFIG.toml, [defaults], "
        "[[run]] tables of section.key overrides, [[glob]] tables over folders; or CSV with "
        "--base: a column per section.key, a row per run) in worker processes or on Dask, with "
        "every override checked as in a configuration file and outputs that must not collide; "
        "prints one summary (status, epochs, time, the error table against [output] truth). "
        "Exit code 1 and the failed runs' one-line messages when some failed (the others "
        "finish). --monte-carlo N CONFIG: N seeds of a simulation (CONFIG: simulation = "
        "SIM.toml, base = RUN.toml, out_dir, first_seed, skip_s, [defaults]) each run through "
        "the filter, with the ensemble statistics: RMS per axis and the ANEES of position, "
        "velocity and attitude per epoch against its two-sided 95 % chi-square bounds.",
    )
    bt.add_argument("manifest", help="manifest (.toml or .csv), or with --monte-carlo its CONFIG")
    bt.add_argument("--base", metavar="CONFIG.toml", help="base configuration (replaces base)")
    bt.add_argument(
        "-j", "--jobs", type=int, default=1, metavar="N",
        help="worker processes on this machine (default 1: in this process)",
    )  # fmt: skip
    bt.add_argument(
        "--monte-carlo", type=int, metavar="N", help="N seeds of the simulation of CONFIG"
    )
    bt.add_argument(
        "--scheduler", metavar="tcp://HOST:8786", help="run on a Dask cluster (tightnav[dask])"
    )
    bt.add_argument(
        "--dask-local", type=int, metavar="N", help="run on a Dask LocalCluster of N workers"
    )
    bt.add_argument("-v", "--verbose", action="store_true", help="print each run's summary")
    bt.set_defaults(func=cmd_batch)

    op = sub.add_parser(
        "options",
        help="every run-configuration key with its default, unit and meaning",
        description="Prints the options tree of a run configuration: each [section], its keys "
        "with default, unit, choices or limits and meaning, and the datasheet forms a file "
        "may use.",
    )
    op.set_defaults(func=cmd_options)

    cp = sub.add_parser(
        "compare",
        help="error table of SPP, LC and TC variants side by side on a configuration's files",
        description="Runs each variant (mode and method) of a run configuration on its files, "
        "writes each solution and prints their error table against a reference "
        "trajectory (max, mean, std per axis, RMS, availability), with [output] plots the "
        "error and trajectory PNGs of all variants.",
    )
    cp.add_argument("config", help="run configuration (TOML)")
    cp.add_argument(
        "--variants",
        default="spp,lc-kf,tc-kf,tc-iae,tc-mls",
        help="comma-separated: spp, dgps, rtk, lc-rtk, lc-kf, lc-iae, lc-mls, tc-kf, tc-iae, "
        "tc-mls, tc-rtk; dgps, rtk, lc-rtk and tc-rtk need gnss.base_obs (default: %(default)s)",
    )
    cp.add_argument("--truth", help="reference trajectory (default: [output] truth)")
    cp.add_argument("--out-dir", help="folder of the solutions (default: that of [output] file)")
    _add_format_option(cp, None)
    cp.set_defaults(func=cmd_compare)

    from .example import EXAMPLES

    ex = sub.add_parser(
        "example",
        help="write a working set of example configuration files into a folder",
        description="Writes an example set (configuration files using the sample shipped with "
        "tightnav) into a folder and prints the commands that use it: "
        + "; ".join(f"{k}: {v[0]}" for k, v in EXAMPLES.items())
        + ".",
    )
    ex.add_argument("name", choices=tuple(EXAMPLES), help="which example set")
    ex.add_argument("--out", required=True, metavar="DIR", help="folder to write it into")
    ex.set_defaults(func=cmd_example)

    dm = sub.add_parser(
        "demo",
        help="run the main job on the shipped sample",
        description="On the shipped Spirent rose sample with a simulated MEMS IMU and degraded "
        "GNSS (noise, outliers, a partial outage): SPP, LC, TC-KF, TC-IAE and TC-MLS, and "
        "their error table against the exact truth; plots with matplotlib.",
    )
    dm.add_argument("--out-dir", default="out", help="where to write results (default ./out)")
    dm.set_defaults(func=cmd_demo)

    co = sub.add_parser(
        "compile",
        help="compile the Numba kernels once (otherwise the first run does it)",
        description="Compiles the Numba kernels of the filter and INS commands (run, compare, "
        "demo, batch, ins) into Numba's on-disk cache by running them on a short simulated "
        "drive, so that no later run compiles; run it once after installing or upgrading. "
        "Exit status 1 when the cache could not be written.",
    )
    co.set_defaults(func=cmd_compile)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tightnav`` command; returns the exit code."""
    for stream in (sys.stdout, sys.stderr):  # names that are not UTF-8 printed as \udcXX
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        from .jitcache import compile_notice

        compile_notice(args.command)  # first run: say why it takes half a minute
        return int(args.func(args))
    except TightnavError as exc:
        return _fail(f"error: {exc}{_notes(exc)}", 2)
    except KeyboardInterrupt as exc:
        return _fail(f"interrupted{_notes(exc)}", 130)
    except BrokenPipeError:
        # the reader went away: nothing more to say, and nothing to flush at exit
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):  # stdout is no file (captured)
            pass
        return 141
    except OSError as exc:  # a file the command writes or reads (permissions, disk full …)
        where = f"{exc.filename}: " if exc.filename else ""
        return _fail(f"error: {where}{exc.strerror or exc}{_notes(exc)}", 2)
    except MemoryError:
        return _fail("error: out of memory (the input is too large for this machine)", 2)
    except Exception as exc:
        if args.debug:
            raise
        return _fail(
            f"internal error: {type(exc).__name__}: {exc}{_notes(exc)} (a bug: please report "
            "it with the "
            "command and its inputs; tightnav --debug … shows the traceback)",
            3,
        )


def _notes(exc: BaseException) -> str:
    """The notes added on the way out (e.g. "previous out.csv kept"), as "; …"."""
    return "".join(f"; {n}" for n in getattr(exc, "__notes__", ()))


def _fail(message: str, code: int) -> int:
    """``message`` on stderr as one line (line breaks joined); returns ``code``."""
    print("tightnav: " + " ".join(ln.strip() for ln in message.splitlines()), file=sys.stderr)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
