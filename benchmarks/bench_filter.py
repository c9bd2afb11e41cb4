"""Speed and memory of the GNSS/INS filter on one simulated hour (the issue's benchmark).

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/bench_filter.py [--minutes M] [--lc]
[--smoother] [--stream] [--whole-run] [--profile]``. Prints figures only (no assertions).

The job (:func:`tightnav.sim.scenario.mems_drive` on 12 × ``DRIVE_BLOCK``, with the filter
settings of the scenario): 1 h of 100 Hz IMU (industrial MEMS, the errors the 17 states model)
on a drive near Stuttgart (turns, bank, speed changes; 15–20 m/s), 1 Hz
GPS + Galileo pseudoranges (3 m) and Dopplers (0.1 m/s) simulated on the broadcast ephemerides
of the shipped Spirent sample (``src/tightnav/data/sample/spirent_rose``: one GPS and one
Galileo record per satellite at 2023-01-08 10:00 GPS, usable for ±2 h (GPS) / ±4 h (Galileo),
so 10:00–11:00 is covered — checked below); when an epoch of the hour is not covered the
4-hour Spirent nav of ``../shared/data/spirent-static-4h`` is used, and the benchmark stops
with a message when that is absent. The RINEX is written and read back as in the tests; only
the filter is timed:

- ``run_tc`` (tightly coupled, method ``kf``) over the hour after a warm-up run on one minute
  (Numba compilation or cache load); best of ``--repeat`` runs, wall clock;
- IMU samples per second and multiple of real time;
- peak memory of the run: ``tracemalloc`` peak of a separate traced run (Python and NumPy
  allocations) and the growth of the process's maximum resident set;
- against the reference figure of the issue: *KF-GINS (C++, loosely coupled, 21 states)
  processes such an hour in 7.1 s, streaming in 4.6 MiB; goal at most half that time*.

With ``--whole-run`` also ``tightnav run`` end to end on the files (``pipeline.run``: RINEX
read, SPP of all epochs, IMU CSV streamed, TC, solution CSV written), as KF-GINS's figure
includes its own file reading. With ``--stream`` also the run as ``tightnav run`` does it: the
IMU written to a canonical IMU CSV and read back in chunks
(:func:`tightnav.imu.io.open_imu_stream` → :class:`tightnav.imu.buffer.ImuBuffer`), timed
with the parsing, and its traced peak over the first half and the whole span (bounded
memory: the same peak). With ``--lc`` also ``run_lc`` (SPP solved beforehand, not timed, and
its time printed separately); with ``--smoother`` also ``run_tc(smoother=True)``;
``--profile`` prints the cProfile top functions of one TC run.

Measured on this machine (2 cores shared with other jobs, so ±10 %), one hour, 3596 epochs with
14 satellites:

============================  ==========  ============  ================================
run                           s per hour  × KF-GINS     peak traced memory of the run
============================  ==========  ============  ================================
run_tc, before (31eee0b)      6.11        0.86          180 MiB (SPP of the whole file)
run_tc, compiled loop         3.4–4.0     0.48–0.56     8.6 MiB (+ the 22 MiB IMU input)
run_tc, single-point paths    2.0–2.2     0.29–0.31
run_tc smoother, now          2.3–2.4     0.33–0.34     45 MiB (3 n×n matrices per epoch)
run_lc, now (SPP given)       0.8         0.11
run_tc, IMU in memory         1.96        0.28          11.9 MiB (+ the 22 MiB IMU input)
run_tc, IMU streamed (file)   2.53        0.36          15.3 MiB over 30 min and over 60 min
tightnav run, files to CSV    3.06        0.43          32.4 MiB (RINEX, SPP, IMU stream, CSV)
============================  ==========  ============  ================================

The filter core as measurement models (issue 9, 2026-12-19), against 3eb2413 in the same
session, alternating, best of 3 × 4 runs (``--minutes 60 --repeat 4 --lc``): run_tc 2.37 →
2.53 s (+7 %; medians 2.41 → 2.71 s on the shared machine), run_lc 0.87 → 0.81 s. The extra
per epoch is the integrity monitor and the per-kind innovation report (~40 µs).

The streamed run (``--stream``, 2026-12-14) holds at most 16 682 of the 360 000 IMU samples
(chunks of 16 384 lines) and includes parsing the 53 MiB CSV; its peak does not grow with the
span. What does grow is O(GNSS epochs): the observables (6.8 MiB per hour at 14 satellites,
read before the run) and the output rows (~0.4 kB per row).

A TC epoch now takes 0.56–0.61 ms; most of it is the NumPy GNSS side (``tc_measurements``,
``line_of_sight``, Klobuchar and Saastamoinen/Niell per epoch); the prediction (100 IMU samples,
10 covariance steps) and the update with feedback are ~0.035 ms each (compiled).
"""

from __future__ import annotations

import argparse
import gc
import resource
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from tightnav.frames import C_e_enu, ecef_to_geodetic  # noqa: E402
from tightnav.fusion.engine import lc_spp_options, run_lc, run_tc  # noqa: E402
from tightnav.gnss.ephemeris import MAX_DTOE_S  # noqa: E402
from tightnav.gnss.rinex.nav import read_nav  # noqa: E402
from tightnav.gnss.spp import solve_spp  # noqa: E402
from tightnav.sim.scenario import (  # noqa: E402
    DRIVE_BLOCK,
    DRIVE_T0_GPS_S,
    SAMPLE_NAV_PATHS,
    mems_drive,
)

STATIC_4H = REPO.parent / "shared" / "data" / "spirent-static-4h"
T0 = DRIVE_T0_GPS_S
SYSTEMS = ("G", "E")
KF_GINS_S = 7.1  #: the issue's reference: KF-GINS on one hour (s)
KF_GINS_MIB = 4.6


def _nav_covering(t_a: float, t_b: float):
    """(nav, name, paths): the sample nav when every GPS/Galileo satellite in it has an ephemeris
    within ``MAX_DTOE_S`` of both ends of [t_a, t_b], else the 4-hour Spirent nav; (None, None)
    when neither does."""
    candidates = [
        ("shipped sample", list(SAMPLE_NAV_PATHS)),
        (
            "spirent-static-4h",
            [STATIC_4H / "Spirent_RINEX_GN.23N", STATIC_4H / "Spirent_RINEX_EN.23L"],
        ),
    ]
    for name, paths in candidates:
        if not all(p.is_file() for p in paths):
            print(f"nav {name}: not found")
            continue
        nav = read_nav(paths)
        sats = sorted({str(s) for sy in SYSTEMS if sy in nav.kepler for s in nav.kepler[sy].sat})
        bad = []
        for sat in sats:
            k = nav.kepler[sat[0]]
            toe = k.toe_gps_s[k.sat == sat]
            dmax = MAX_DTOE_S[sat[0]]
            if not (np.any(np.abs(toe - t_a) <= dmax) and np.any(np.abs(toe - t_b) <= dmax)):
                bad.append(sat)
        ok = bool(sats) and not bad
        print(
            f"nav {name}: {len(sats)} satellites, "
            + ("all covered over the span" if ok else f"not covered: {', '.join(bad) or 'none'}")
        )
        if ok:
            return nav, name, paths
    return None, None, []


def _simulate(minutes: float):
    """The drive (the 300 s block of :data:`DRIVE_BLOCK` repeated), its IMU (the errors the 17
    states model) and GNSS, on the first nav that covers the span."""
    n = max(1, round(minutes * 60.0 / 300.0))
    span_s = n * sum(seg.duration_s for seg in DRIVE_BLOCK)
    nav, name, paths = _nav_covering(T0, T0 + span_s)
    if nav is None:
        print("no navigation data covers the simulated span: benchmark skipped")
        raise SystemExit(0)
    return mems_drive(DRIVE_BLOCK * n, modelled_errors_only=True, nav=nav), name, paths


def _horizontal_rms(traj, sol) -> float:
    rt = traj.evaluate(sol.t_gps_s)[0]
    L, lam, _ = ecef_to_geodetic(traj.r_eb_e[0])
    e = (sol.r_eb_e - rt) @ C_e_enu(L, lam).T
    return float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))


def _timed(fn, repeat: int):
    best = np.inf
    out = None
    for _ in range(repeat):
        gc.collect()
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def _peak_memory(fn) -> tuple[float, float]:
    """(tracemalloc peak MiB, growth of the max RSS MiB) of one call."""
    gc.collect()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20, (rss1 - rss0) / 1024.0  # ru_maxrss is in KiB on Linux


def _report(label: str, secs: float, n_imu: int, span_s: float, per_hour: float) -> None:
    print(
        f"{label}: {secs:.2f} s for {n_imu} IMU samples ({span_s / 60:.1f} min): "
        f"{n_imu / secs / 1e3:.0f} k samples/s, {span_s / secs:.0f}× real time; "
        f"per hour {per_hour:.2f} s = {per_hour / KF_GINS_S:.2f}× KF-GINS's {KF_GINS_S} s "
        f"(goal ≤ 0.5×: {'met' if per_hour <= 0.5 * KF_GINS_S else 'not met'})"
    )


def _gobs_mib(gobs) -> float:
    return sum(v.nbytes for v in vars(gobs).values() if isinstance(v, np.ndarray)) / 2**20


def _streamed(sc, cfg, repeat: int) -> None:
    """The run with its IMU read from a canonical IMU CSV in chunks (``open_imu_stream`` →
    ``ImuBuffer``, as ``tightnav run``): wall time including the parsing, and the traced peak
    over the first half and the whole span — bounded memory means the same peak for both."""
    from tightnav.imu.buffer import ImuBuffer
    from tightnav.imu.io import open_imu_stream, write_imu_csv
    from tightnav.pipeline import IMU_CHUNK_ROWS

    imu, gobs, nav = sc.imu, sc.gobs, sc.nav
    span = float(imu.t_gps_s[-1] - imu.t_gps_s[0])
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "imu.csv"
        t = time.perf_counter()
        write_imu_csv(path, imu)
        print(
            f"streamed: wrote {path.stat().st_size / 2**20:.0f} MiB IMU CSV in "
            f"{time.perf_counter() - t:.1f} s; chunks of {IMU_CHUNK_ROWS} lines"
        )

        def run(n_epochs: int):
            with open_imu_stream(path, chunk_rows=IMU_CHUNK_ROWS) as st:
                buf = ImuBuffer(st)
                sol = run_tc(gobs.epochs(0, n_epochs), nav, buf, cfg)
            return sol, buf

        E = gobs.n_epochs
        secs, (sol, buf) = _timed(lambda: run(E), repeat)
        _report("run_tc streamed from the file", secs, buf.n_seen, span, secs * 3600.0 / span)
        print(f"  held at most {buf.max_held} of {buf.n_seen} IMU samples")
        for n_ep in (E // 2, E):
            peak, rss = _peak_memory(lambda n=n_ep: run(n))
            print(
                f"  {n_ep} epochs ({n_ep / E * span / 60:.0f} min): peak {peak:.1f} MiB traced, "
                f"max RSS +{rss:.1f} MiB"
            )
        print(
            f"  (GNSS observables held in memory, not in the peak: {_gobs_mib(gobs):.1f} MiB, "
            f"O(epochs); KF-GINS streams in {KF_GINS_MIB} MiB)"
        )


def _whole_run(sc, nav_paths: list[Path]) -> None:
    """``tightnav run`` end to end on files (``pipeline.run``: RINEX reading, SPP of every
    epoch, IMU CSV streamed, TC, solution CSV written): wall time and traced peak."""
    from tightnav.config import load_config
    from tightnav.imu.io import write_imu_csv
    from tightnav.pipeline import run
    from tightnav.sim.gnss import write_rinex

    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        write_imu_csv(folder / "imu.csv", sc.imu)
        write_rinex(folder / "gnss.obs", sc.sim)
        o = sc.filter_options()
        s = {**vars(o.imu)}
        navs = ", ".join(f'"{p}"' for p in nav_paths)
        (folder / "run.toml").write_text(
            f'[gnss]\nobs = "gnss.obs"\nnav = [{navs}]\nsystems = ["G", "E"]\n'
            f'[imu]\nfile = "imu.csv"\nlever_arm_m = {list(s["lever_arm_m"])}\n'
            f"gyro_noise_psd_rad2ps = {s['gyro_noise_psd_rad2ps']}\n"
            f"accel_noise_psd_m2ps3 = {s['accel_noise_psd_m2ps3']}\n"
            f"gyro_bias_psd_rad2ps3 = {s['gyro_bias_psd_rad2ps3']}\n"
            f"accel_bias_psd_m2ps5 = {s['accel_bias_psd_m2ps5']}\n"
            '[filter]\nmode = "tc"\nmethod = "kf"\nelevation_weighting = "equal"\n'
            '[output]\nfile = "solution.csv"\n'
        )
        cfg = load_config(folder / "run.toml")
        secs, res = _timed(lambda: run(cfg), 1)
        span = float(sc.imu.t_gps_s[-1] - sc.imu.t_gps_s[0])
        _report("tightnav run (files to CSV)", secs, sc.imu.n, span, secs * 3600.0 / span)
        print(f"  {len(res.solution)} epochs written; " + res.lines[-2].strip())
        peak, rss = _peak_memory(lambda: run(cfg))
        print(f"  peak {peak:.1f} MiB traced, max RSS +{rss:.1f} MiB (inputs and outputs included)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--lc", action="store_true")
    ap.add_argument("--smoother", action="store_true")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument(
        "--whole-run",
        action="store_true",
        help="also `tightnav run` end to end on files (RINEX, SPP, streamed IMU CSV, CSV out)",
    )
    ap.add_argument(
        "--stream",
        action="store_true",
        help="also run from an IMU CSV file streamed in chunks: time and peak memory over half "
        "and the whole span",
    )
    args = ap.parse_args()

    t = time.perf_counter()
    sc, nav_name, nav_paths = _simulate(args.minutes)
    traj, imu, nav, gobs = sc.trajectory, sc.imu, sc.nav, sc.gobs
    span = float(imu.t_gps_s[-1] - imu.t_gps_s[0])
    print(
        f"simulated {span / 60:.1f} min: {imu.n} IMU samples at 100 Hz, {gobs.n_epochs} GNSS "
        f"epochs, {gobs.sat.size / gobs.n_epochs:.1f} satellites per epoch (nav: {nav_name}); "
        f"{time.perf_counter() - t:.1f} s"
    )
    cfg = sc.filter_options()

    # warm-up on one minute (Numba compilation / cache load)
    t = time.perf_counter()
    short = imu.slice(imu.t_gps_s <= T0 + 60.0)
    run_tc(gobs, nav, short, cfg)
    print(f"warm-up (1 min run, compilation / cache load): {time.perf_counter() - t:.2f} s")

    def tc():
        return run_tc(gobs, nav, imu, cfg)

    secs, sol = _timed(tc, args.repeat)
    per_hour = secs * 3600.0 / span
    _report("run_tc", secs, imu.n, span, per_hour)
    print(
        f"  {sol.n} epochs, {1e3 * secs / sol.n:.2f} ms per epoch; horizontal RMS "
        f"{_horizontal_rms(traj, sol):.3f} m"
    )
    peak, rss = _peak_memory(tc)
    inputs = (imu.t_gps_s.nbytes + imu.dt_s.nbytes) / 2**20 + 2 * imu.n * 3 * 8 / 2**20
    print(
        f"  peak memory of the run: {peak:.1f} MiB traced (tracemalloc), max RSS +{rss:.1f} "
        f"MiB; the IMU input itself holds {inputs:.1f} MiB (KF-GINS streams in {KF_GINS_MIB} MiB)"
    )

    if args.stream:
        _streamed(sc, cfg, args.repeat)
    if args.whole_run:
        _whole_run(sc, nav_paths)

    if args.smoother:

        def tcs():
            return run_tc(gobs, nav, imu, cfg, smoother=True)

        secs_s, sol_s = _timed(tcs, 1)
        _report("run_tc smoother", secs_s, imu.n, span, secs_s * 3600.0 / span)
        print(f"  smoothed horizontal RMS {_horizontal_rms(traj, sol_s):.3f} m")
        peak_s, _ = _peak_memory(tcs)
        print(f"  peak memory (tracemalloc) {peak_s:.1f} MiB")

    if args.lc:
        t = time.perf_counter()
        spp_opt = lc_spp_options(cfg)
        spp = solve_spp(gobs, nav, spp_opt)
        print(f"SPP of all epochs (input of LC): {time.perf_counter() - t:.2f} s")

        def lc():
            return run_lc(gobs, nav, imu, cfg, spp=spp, spp_options=spp_opt)

        secs_l, sol_l = _timed(lc, args.repeat)
        _report("run_lc", secs_l, imu.n, span, secs_l * 3600.0 / span)
        print(f"  horizontal RMS {_horizontal_rms(traj, sol_l):.3f} m")

    if args.profile:
        import cProfile
        import pstats

        pr = cProfile.Profile()
        pr.enable()
        tc()
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(25)


if __name__ == "__main__":
    main()
