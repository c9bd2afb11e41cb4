"""Per-epoch cost of the tightly coupled filter's GNSS path, per stage (issue 14).

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/bench_epoch.py [--minutes 10] [--method mls]
[--outliers 0.05] [--gnss-interval 1.0] [--repeat 3]``. Prints figures only (no assertions).

The job: :func:`tightnav.sim.scenario.mems_drive` over ``--minutes`` (the 300 s
:data:`~tightnav.sim.scenario.DRIVE_BLOCK` repeated; 100 Hz IMU, GPS + Galileo on the shipped
sample's ephemerides), ``--outliers`` of the pseudoranges made outliers (so that the robust
weighting has work to do), then ``run_tc`` with ``--method`` after a warm-up run (Numba cache
load). Printed:

- the wall time of the run without the profiler (best and median of ``--repeat``) and per GNSS
  epoch;
- one cProfile run: the cumulative time per GNSS epoch (ms) of each stage — the corrections
  and rows of the epoch (``PseudorangeModel.rows``; where they are two Python calls,
  ``correct_epoch`` and ``tc_measurements`` below it, zero where the epoch is one compiled
  call), the update (``ErrorStateFilter.update``, of which the robust weighting and its
  Kalman solves), the prediction (``predict_to``), the snapshot, the output row and the
  integrity monitor. The profiler adds its
  own cost per Python call, so these figures are above the unprofiled ones; compare them with
  each other and with a profile of another version, not with the wall time.
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import pstats
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from tightnav.fusion.engine import run_tc  # noqa: E402
from tightnav.sim.scenario import DRIVE_BLOCK, DRIVE_T0_GPS_S, mems_drive  # noqa: E402

#: (label, file suffix, function name) of the stages reported, in print order.
STAGES = (
    ("corrections and rows (PseudorangeModel.rows)", "models/pseudorange.py", "rows"),
    ("  corrections (correct_epoch)", "gnss/observables.py", "correct_epoch"),
    ("  measurement rows (tc_measurements)", "models/pseudorange.py", "tc_measurements"),
    ("update (ErrorStateFilter.update)", "fusion/filter.py", "update"),
    ("  robust weighting (Weighting.solve)", "fusion/robust.py", "solve"),
    ("  Kalman solves (ErrorStateFilter.solve)", "fusion/filter.py", "solve"),
    ("prediction (predict_to)", "fusion/filter.py", "predict_to"),
    ("snapshot", "fusion/filter.py", "snapshot"),
    ("output row (record)", "fusion/recorder.py", "record"),
    ("integrity monitor (after_epoch)", "fusion/integrity.py", "after_epoch"),
)


def _stage_times(stats: pstats.Stats) -> dict[str, float]:
    """Cumulative seconds of each stage of :data:`STAGES` (summed over same-named functions)."""
    out = dict.fromkeys((s[0] for s in STAGES), 0.0)
    for (file, _line, func), (_cc, _nc, _tt, ct, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        f = file.replace("\\", "/")
        for label, suffix, name in STAGES:
            if func == name and f.endswith(suffix):
                out[label] += ct
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--method", default="mls", choices=("kf", "iae", "mls"))
    ap.add_argument("--outliers", type=float, default=0.05, help="share of outlier pseudoranges")
    ap.add_argument("--gnss-interval", type=float, default=1.0, help="GNSS epoch interval (s)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--top", type=int, default=0, help="also print the top N functions")
    args = ap.parse_args()

    n = max(1, round(args.minutes * 60.0 / 300.0))
    t = time.perf_counter()
    sc = mems_drive(DRIVE_BLOCK * n, modelled_errors_only=True, gnss_interval_s=args.gnss_interval)
    if args.outliers > 0:
        sc = sc.with_gnss(outlier_fraction=args.outliers)
    gobs, nav, imu = sc.gobs, sc.nav, sc.imu
    cfg = sc.filter_options(args.method)
    E = gobs.n_epochs
    print(
        f"simulated {n * 5} min: {imu.n} IMU samples, {E} GNSS epochs, "
        f"{gobs.sat.size / E:.1f} satellites per epoch, outliers {args.outliers:.0%}, "
        f"method {args.method}; {time.perf_counter() - t:.1f} s"
    )
    short = imu.slice(imu.t_gps_s <= DRIVE_T0_GPS_S + 30.0)
    t = time.perf_counter()
    run_tc(gobs, nav, short, cfg)
    print(f"warm-up (30 s run: Numba cache load or compilation): {time.perf_counter() - t:.2f} s")

    walls = []
    sol = None
    for _ in range(args.repeat):
        gc.collect()
        t = time.perf_counter()
        sol = run_tc(gobs, nav, imu, cfg)
        walls.append(time.perf_counter() - t)
    assert sol is not None
    w = np.array(walls)
    print(
        f"run_tc without profiler: best {w.min():.3f} s, median {np.median(w):.3f} s, "
        f"spread {w.max() - w.min():.3f} s over {args.repeat}; per epoch best "
        f"{1e3 * w.min() / sol.n:.3f} ms, median {1e3 * np.median(w) / sol.n:.3f} ms "
        f"({sol.n} epochs)"
    )

    pr = cProfile.Profile()
    gc.collect()
    pr.enable()
    sol = run_tc(gobs, nav, imu, cfg)
    pr.disable()
    st = pstats.Stats(pr)
    total = sum(v[2] for v in st.stats.values())  # type: ignore[attr-defined]
    print(f"profiled run: {total:.3f} s = {1e3 * total / sol.n:.3f} ms per epoch; per stage:")
    for label, secs in _stage_times(st).items():
        print(f"  {label:42s} {1e3 * secs / sol.n:7.3f} ms per epoch  {100 * secs / total:5.1f} %")
    if args.top:
        st.sort_stats("tottime").print_stats(args.top)


if __name__ == "__main__":
    main()
