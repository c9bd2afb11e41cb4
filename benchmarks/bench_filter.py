"""Speed and memory of the GNSS/INS filter on one simulated hour (the issue's benchmark).

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/bench_filter.py [--minutes M] [--lc]
[--smoother] [--stream] [--whole-run] [--profile] [--kfgins PATH] [--gnss-hz 1,10]
[--side-by-side-only] [--load]``. Prints
figures only (no assertions).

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
- with ``--kfgins PATH`` (a KF-GINS binary built from its public repository
  i2Nav-WHU/KF-GINS; C++, loosely coupled, 21 states), KF-GINS on equivalent inputs written
  for it (the same IMU increments as its text IMU file, the SPP positions of the same GNSS
  epochs with their sigmas as its GNSS file, the truth's initial state, the IMU model's
  noise, the lever arm), timed in the same run, alternating with run_tc (method ``kf`` and
  ``mls``): medians, spread and best of wall and CPU time, and the ratios of the medians and
  of the best times (the machine's load comes and goes within a run: the best of each is the
  figure least touched by it). Without
  ``--kfgins`` no ratio is printed (there is no stored reference figure: the machine's load
  changes it by a factor of two). ``--gnss-hz 1,10``: the side-by-side at each GNSS rate.

With ``--whole-run`` also ``tightnav run`` end to end on the files (``pipeline.run``: RINEX
read, SPP where the filter needs a fix, IMU CSV streamed, TC, solution CSV written), as
KF-GINS's figure includes its own file reading: in each side-by-side (TC-KF and TC-MLS, in the
same alternating rounds as KF-GINS, with their ratios) and, without ``--side-by-side-only``,
once more on the hour with its traced peak memory. ``--load``: the side-by-side rounds run
beside a busy loop in another process (the other core of a two-core machine taken). With
``--stream`` also the run as ``tightnav run`` does it: the IMU written to a canonical IMU CSV
and read back in chunks
(:func:`tightnav.imu.io.open_imu_stream` → :class:`tightnav.imu.buffer.ImuBuffer`), timed
with the parsing, and its traced peak over the first half and the whole span (bounded
memory: the same peak). With ``--lc`` also ``run_lc`` (SPP solved beforehand, not timed, and
its time printed separately); with ``--smoother`` also ``run_tc(smoother=True)``;
``--profile`` prints the cProfile top functions of one TC run.

Measured on this machine (2 cores shared with other jobs, so ±10 %), one hour, 3596 epochs with
14 satellites (the "× KF-GINS" column divides by a stored 7.1 s, which is not a same-run
ratio — the reason ``--kfgins`` replaced it):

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

A TC epoch then took 0.56–0.61 ms; most of it was the NumPy GNSS side (``tc_measurements``,
``line_of_sight``, Klobuchar and Saastamoinen/Niell per epoch); the prediction (100 IMU samples,
10 covariance steps) and the update with feedback were ~0.035 ms each (compiled).

2026-12-20 (issue 14, same-run ratios to KF-GINS, medians of 9 alternating rounds, ``--gnss-hz
10 --minutes 10 --repeat 9 --side-by-side-only --whole-run``): ``tightnav run`` from the files
TC-MLS 0.86× (1.50× at b8fbab6 in a run just before), TC-KF 0.78× (1.31×); the filter alone
TC-MLS 0.56×, TC-KF 0.48×; with ``--load`` 0.87× and 0.77×. One hour at 1 Hz (``--gnss-hz 1
--minutes 60 --repeat 3``): ``tightnav run`` TC-KF 0.20×, TC-MLS 0.19×.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import resource
import subprocess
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


def _simulate(minutes: float, gnss_interval_s: float = 1.0):
    """The drive (the 300 s block of :data:`DRIVE_BLOCK` repeated), its IMU (the errors the 17
    states model) and GNSS every ``gnss_interval_s``, on the first nav that covers the
    span."""
    n = max(1, round(minutes * 60.0 / 300.0))
    span_s = n * sum(seg.duration_s for seg in DRIVE_BLOCK)
    nav, name, paths = _nav_covering(T0, T0 + span_s)
    if nav is None:
        print("no navigation data covers the simulated span: benchmark skipped")
        raise SystemExit(0)
    sc = mems_drive(
        DRIVE_BLOCK * n, modelled_errors_only=True, nav=nav, gnss_interval_s=gnss_interval_s
    )
    return sc, name, paths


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
        f"per hour {per_hour:.2f} s"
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
            "O(epochs))"
        )


def _run_config(sc, folder: Path, nav_paths: list[Path], method: str):  # noqa: ANN202
    """``tightnav run``'s inputs for the scenario ``sc`` in ``folder`` (the IMU CSV and the
    RINEX once, a TOML per ``method``; the solution CSV beside them); returns the loaded
    configuration."""
    from tightnav.config import load_config
    from tightnav.imu.io import write_imu_csv
    from tightnav.sim.gnss import write_rinex

    if not (folder / "imu.csv").is_file():
        write_imu_csv(folder / "imu.csv", sc.imu)
        write_rinex(folder / "gnss.obs", sc.sim)
    o = sc.filter_options()
    s = {**vars(o.imu)}
    navs = ", ".join(f'"{p}"' for p in nav_paths)
    path = folder / f"run_{method}.toml"
    path.write_text(
        f'[gnss]\nobs = "gnss.obs"\nnav = [{navs}]\nsystems = ["G", "E"]\n'
        f'[imu]\nfile = "imu.csv"\nlever_arm_m = {list(s["lever_arm_m"])}\n'
        f"gyro_noise_psd_rad2ps = {s['gyro_noise_psd_rad2ps']}\n"
        f"accel_noise_psd_m2ps3 = {s['accel_noise_psd_m2ps3']}\n"
        f"gyro_bias_psd_rad2ps3 = {s['gyro_bias_psd_rad2ps3']}\n"
        f"accel_bias_psd_m2ps5 = {s['accel_bias_psd_m2ps5']}\n"
        f'[filter]\nmode = "tc"\nmethod = "{method}"\nelevation_weighting = "equal"\n'
        f'[output]\nfile = "solution_{method}.csv"\n'
    )
    return load_config(path)


def _whole_run(sc, nav_paths: list[Path], method: str = "kf", repeat: int = 1) -> None:
    """``tightnav run`` end to end on files (``pipeline.run``: RINEX reading, SPP where the
    filter needs a fix, IMU CSV streamed, TC with ``method``, solution CSV written): wall time
    (best of ``repeat``) and traced peak."""
    from tightnav.pipeline import run

    with tempfile.TemporaryDirectory() as d:
        cfg = _run_config(sc, Path(d), nav_paths, method)
        secs, res = _timed(lambda: run(cfg, progress=False), repeat)
        span = float(sc.imu.t_gps_s[-1] - sc.imu.t_gps_s[0])
        label = f"tightnav run, TC-{method.upper()} (files to CSV)"
        _report(label, secs, sc.imu.n, span, secs * 3600.0 / span)
        print(f"  {len(res.solution)} epochs written; " + res.lines[-2].strip())
        peak, rss = _peak_memory(lambda: run(cfg, progress=False))
        print(f"  peak {peak:.1f} MiB traced, max RSS +{rss:.1f} MiB (inputs and outputs included)")


def _sow(t_gps_s: np.ndarray | float) -> np.ndarray:
    """GPS seconds of week (KF-GINS's time tags)."""
    return np.mod(np.asarray(t_gps_s, dtype=np.float64), 604800.0)


def _kfgins_inputs(sc, folder: Path) -> Path:
    """KF-GINS's inputs for the scenario ``sc`` in ``folder``: the IMU increments as its text
    IMU file (seconds of week, dθ rad, dv m/s, FRD), the SPP antenna positions of the GNSS
    epochs as its GNSS file (seconds of week, lat/lon deg, height m, σ north/east/down m), and
    its YAML configuration: the truth's state at the first IMU sample after the start, the
    IMU model's noise (its units: deg/√h, m/s/√h, deg/h, mGal, ppm, h), the lever arm and the
    initial sigmas of the scenario's filter. Returns the configuration's path."""
    from tightnav.rotation import dcm_to_euler321
    from tightnav.sim.scenario import INITIAL_SIGMAS

    imu = sc.imu
    dth, dv = imu.increments()
    np.savetxt(
        folder / "imu.txt",
        np.column_stack([_sow(imu.t_gps_s), dth, dv]),
        fmt=["%.6f"] + ["%.12e"] * 6,
    )
    spp = sc.spp
    ok = spp.valid
    L, lam, h = ecef_to_geodetic(spp.r_ea_e[ok])
    sd = spp.sd_enu_m[ok]
    np.savetxt(
        folder / "gnss.txt",
        np.column_stack(
            [_sow(spp.t_gps_s[ok]), np.degrees(L), np.degrees(lam), h, sd[:, 1], sd[:, 0], sd[:, 2]]
        ),
        fmt=["%.6f", "%.10f", "%.10f", "%.4f", "%.4f", "%.4f", "%.4f"],
    )
    t0 = float(imu.t_gps_s[1])
    r, v, _, C_b_e, _ = sc.trajectory.evaluate(t0)
    L0, lam0, h0 = ecef_to_geodetic(r[0])
    Cenu = C_e_enu(L0, lam0)
    v_enu = Cenu @ v[0]
    C_b_enu = Cenu @ C_b_e[0]
    # FRD body, NED navigation frame: C_b_n = T C_b_enu with T swapping east/north, flipping up
    T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    roll, pitch, yaw = (float(np.degrees(a)) for a in dcm_to_euler321(T @ C_b_enu))
    m = sc.model

    def axes(x, scale: float = 1.0) -> str:  # noqa: ANN001
        a = np.broadcast_to(np.asarray(x, dtype=np.float64) * scale, (3,))
        return "[" + ", ".join(f"{float(c):.9g}" for c in a) + "]"

    att_sd = np.degrees(INITIAL_SIGMAS["init_att_sd_rad"])
    ps, vs = INITIAL_SIGMAS["init_pos_sd_m"], INITIAL_SIGMAS["init_vel_sd_mps"]
    mgal = 980.665  # mGal per mg (1 mg = 9.80665e-3 m/s², 1 mGal = 1e-5 m/s²)
    (folder / "out").mkdir(exist_ok=True)
    cfg = folder / "kf-gins.yaml"
    cfg.write_text(
        f'imupath: "{folder / "imu.txt"}"\ngnsspath: "{folder / "gnss.txt"}"\n'
        f'outputpath: "{folder / "out"}"\nimudatalen: 7\nimudatarate: {round(1 / imu.dt_s[1])}\n'
        f"starttime: {float(_sow(t0)):.6f}\nendtime: -1\n"
        f"initpos: [{np.degrees(L0):.10f}, {np.degrees(lam0):.10f}, {h0:.4f}]\n"
        f"initvel: [{v_enu[1]:.6f}, {v_enu[0]:.6f}, {-v_enu[2]:.6f}]\n"
        f"initatt: [{roll:.6f}, {pitch:.6f}, {yaw:.6f}]\n"
        "initgyrbias: [0, 0, 0]\ninitaccbias: [0, 0, 0]\n"
        "initgyrscale: [0, 0, 0]\ninitaccscale: [0, 0, 0]\n"
        f"initposstd: [{ps}, {ps}, {ps}]\ninitvelstd: [{vs}, {vs}, {vs}]\n"
        f"initattstd: {axes(att_sd)}\n"
        "imunoise:\n"
        f"  arw: {axes(m.gyro_arw_deg_sqrt_h)}\n"
        f"  vrw: {axes(m.accel_vrw_mps_sqrt_h)}\n"
        f"  gbstd: {axes(m.gyro_bias_instability_deg_h)}\n"
        f"  abstd: {axes(m.accel_bias_instability_mg, mgal)}\n"
        "  gsstd: [10.0, 10.0, 10.0]\n"  # no scale factors simulated: small sigmas
        "  asstd: [10.0, 10.0, 10.0]\n"
        f"  corrtime: {m.gyro_bias_corr_time_s / 3600.0:.6f}\n"
        f"antlever: {axes(sc.lever_arm_m)}\n"
    )
    return cfg


def _kfgins_rms(sc, folder: Path) -> str:
    """Horizontal RMS (m) of KF-GINS's navigation result against the truth, as a check that it
    ran on these inputs (its positions are the IMU's, as tightnav's ``r_eb_e``)."""
    path = folder / "out" / "KF_GINS_Navresult.nav"
    if not path.is_file() or path.stat().st_size == 0:
        return "no result file"
    nav = np.loadtxt(path)
    week0 = np.floor(sc.imu.t_gps_s[0] / 604800.0) * 604800.0
    t = week0 + nav[:, 1]
    keep = (t >= sc.trajectory.t_gps_s[0]) & (t <= sc.trajectory.t_gps_s[-1])
    t = t[keep][:: max(1, int(np.sum(keep)) // 4000)]
    sel = nav[keep][:: max(1, int(np.sum(keep)) // 4000)]
    from tightnav.frames import geodetic_to_ecef

    r = geodetic_to_ecef(np.radians(sel[:, 2]), np.radians(sel[:, 3]), sel[:, 4])
    rt = sc.trajectory.evaluate(t)[0]
    L, lam, _ = ecef_to_geodetic(sc.trajectory.r_eb_e[0])
    e = (r - rt) @ C_e_enu(L, lam).T
    return f"horizontal RMS {np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)):.3f} m"


def _rounds(gobs, nav, imu, cfgs, runs, kfgins, yaml, repeat: int, times) -> None:  # noqa: ANN001
    """``repeat`` rounds of run_tc (kf, mls), the end-to-end runs of ``runs`` and KF-GINS
    (when given), in that order, their (wall, CPU) times appended to ``times``."""
    from tightnav.pipeline import run

    for _ in range(repeat):
        for name, method in (("TC-KF", "kf"), ("TC-MLS", "mls")):
            gc.collect()
            t, c = time.perf_counter(), time.process_time()
            run_tc(gobs, nav, imu, cfgs[method])
            times[name].append((time.perf_counter() - t, time.process_time() - c))
        for name, rc in runs.items():
            gc.collect()
            t, c = time.perf_counter(), time.process_time()
            run(rc, progress=False)
            times[name].append((time.perf_counter() - t, time.process_time() - c))
        if kfgins is not None:
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t = time.perf_counter()
            subprocess.run([str(kfgins), str(yaml)], check=True, stdout=subprocess.DEVNULL)
            wall = time.perf_counter() - t
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
            times["KF-GINS"].append((wall, cpu))


@contextlib.contextmanager
def _busy_core(on: bool):  # noqa: ANN202
    """With ``on``, a busy loop in another process while the block runs (the other core of
    a two-core machine taken, as by a second job)."""
    if not on:
        yield
        return
    p = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        yield
    finally:
        p.kill()
        p.wait()


def _side_by_side(
    sc,
    kfgins: Path | None,
    repeat: int,
    label: str,
    nav_paths: list[Path] | None = None,
    load: bool = False,
) -> None:
    """run_tc (kf, mls) and KF-GINS on the same scenario, alternating, ``repeat`` rounds:
    medians and spread of wall and CPU time, and the ratios of the medians. With
    ``nav_paths`` also ``tightnav run`` end to end from the files (``pipeline.run`` on the
    RINEX, the navigation files and the IMU CSV, solution CSV written; TC-KF and TC-MLS) in
    the same rounds — the like of KF-GINS's own figure, which includes reading its files. With
    ``load``, the rounds run beside a busy loop (:func:`_busy_core`)."""
    from tightnav.pipeline import run

    gobs, nav, imu = sc.gobs, sc.nav, sc.imu
    span = float(imu.t_gps_s[-1] - imu.t_gps_s[0])
    cfgs = {m: sc.filter_options(m) for m in ("kf", "mls")}
    if kfgins is None:
        print(f"{label}: KF-GINS not run (no --kfgins PATH given): no ratio printed")
    elif not kfgins.is_file():
        print(f"{label}: KF-GINS binary {kfgins} not found: skipped, no ratio printed")
        kfgins = None
    times: dict[str, list[tuple[float, float]]] = {"TC-KF": [], "TC-MLS": []}
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        runs = {}  # end to end from files: label -> configuration
        if nav_paths is not None:
            for method in ("kf", "mls"):
                runs[f"run TC-{method.upper()}"] = _run_config(sc, folder, nav_paths, method)
                times[f"run TC-{method.upper()}"] = []
                run(runs[f"run TC-{method.upper()}"], progress=False)  # warm-up
        if kfgins is not None:
            t = time.perf_counter()
            yaml = _kfgins_inputs(sc, folder)
            print(f"{label}: KF-GINS inputs written in {time.perf_counter() - t:.1f} s")
            times["KF-GINS"] = []
        run_tc(gobs, nav, imu.slice(imu.t_gps_s <= T0 + 30.0), cfgs["mls"])  # cache load
        with _busy_core(load):
            _rounds(gobs, nav, imu, cfgs, runs, kfgins, yaml if kfgins else None, repeat, times)
        if kfgins is not None:
            print(f"{label}: KF-GINS {_kfgins_rms(sc, folder)}")
    med, best = {}, {}
    for name, tc in times.items():
        a = np.array(tc)
        med[name], best[name] = np.median(a, axis=0), a.min(axis=0)
        print(
            f"{label}: {name:14s} wall median {med[name][0]:.2f} s (spread "
            f"{np.ptp(a[:, 0]):.2f}, best {best[name][0]:.2f}), CPU median {med[name][1]:.2f} s "
            f"(spread {np.ptp(a[:, 1]):.2f}) over {len(tc)}; per hour "
            f"{med[name][0] * 3600 / span:.2f} s"
        )
    if "KF-GINS" in med:
        k, kb = med["KF-GINS"], best["KF-GINS"]
        for name in ("TC-KF", "TC-MLS", *runs):
            print(
                f"{label}: {name} / KF-GINS (same run): medians wall {med[name][0] / k[0]:.2f}×, "
                f"CPU {med[name][1] / k[1]:.2f}×; best of each wall {best[name][0] / kb[0]:.2f}×"
            )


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
    ap.add_argument(
        "--kfgins",
        type=Path,
        help="a KF-GINS binary (built from i2Nav-WHU/KF-GINS): timed in the same run on "
        "equivalent inputs, alternating with run_tc, and the ratios printed",
    )
    ap.add_argument(
        "--gnss-hz",
        default="",
        help="comma-separated GNSS rates (Hz) of the side-by-side with KF-GINS, e.g. 1,10 "
        "(default: 1 when --kfgins is given, else none)",
    )
    ap.add_argument("--side-by-side-only", action="store_true", help="only the side-by-side runs")
    ap.add_argument(
        "--load",
        action="store_true",
        help="run the side-by-side rounds beside a busy loop in another process (a loaded "
        "two-core machine)",
    )
    args = ap.parse_args()
    rates = [float(r) for r in args.gnss_hz.split(",") if r] or ([1.0] if args.kfgins else [])
    for hz in rates:
        sc_r, nav_name_r, nav_paths_r = _simulate(args.minutes, 1.0 / hz)
        print(f"side-by-side at {hz:g} Hz GNSS ({sc_r.gobs.n_epochs} epochs, nav {nav_name_r}):")
        # with --whole-run also end to end from files, in the same rounds
        _side_by_side(
            sc_r, args.kfgins, args.repeat, f"{hz:g} Hz" + (" loaded" if args.load else ""),
            nav_paths_r if args.whole_run else None, load=args.load,
        )  # fmt: skip
    if args.side_by_side_only:
        return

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
        f"MiB; the IMU input itself holds {inputs:.1f} MiB"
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
