"""Speed of the whole Allan analysis against a plain allantools script, on the same CSV.

Usage (from the repository root):  PYTHONPATH=src .venv/bin/python benchmarks/bench_allan.py [N]

Writes a 1,000,000-sample × 6-axis IMU CSV (canonical header: time_s, gyro_*_radps,
accel_*_mps2; white + random-walk noise, 100 Hz) into a temporary directory, then times

(a) tightnav: ``np.loadtxt`` of the CSV + :func:`tightnav.imu.allan.run_allan` (ADEV of all six
    axes on ~100 log-spaced τ, EDF/CIs, the Q/N/B/K/R fits, table, JSON; no plot);
(b) a plain script: ``np.loadtxt`` of the same CSV + ``allantools.oadev(..., data_type="freq")``
    on 100 log-spaced τ per axis (skipped when allantools is missing);

each in-process (best of 3, imports done) and as a fresh interpreter (``python -c``: imports,
Numba cache load and all), and prints the times, the ADEV-only times and the ratios. Prints
figures; asserts nothing.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from tightnav.imu.allan import overlapping_adev, run_allan  # noqa: E402

RATE_HZ = 100.0

TIGHTNAV_SCRIPT = """
import sys, numpy as np
from tightnav.imu.allan import run_allan
d = np.loadtxt(sys.argv[1], delimiter=",", skiprows=1)
text = run_allan((d[:, 1:4], d[:, 4:7]), {rate}, json_path=sys.argv[2])
"""

ALLANTOOLS_SCRIPT = """
import sys, numpy as np, allantools
d = np.loadtxt(sys.argv[1], delimiter=",", skiprows=1)
n = d.shape[0]
taus = np.logspace(np.log10(1 / {rate}), np.log10(n / 10 / {rate}), 100)
out = [allantools.oadev(d[:, j], rate={rate}, data_type="freq", taus=taus) for j in range(1, 7)]
"""


def make_csv(path: Path, n: int) -> None:
    rng = np.random.default_rng(0)
    t = np.arange(1, n + 1) / RATE_HZ
    w = 1e-3 * rng.normal(size=(n, 3)) + np.cumsum(1e-6 * rng.normal(size=(n, 3)), axis=0)
    f = 2e-3 * rng.normal(size=(n, 3)) + np.cumsum(1e-5 * rng.normal(size=(n, 3)), axis=0)
    f[:, 2] -= 9.80665
    header = "time_s,gyro_x_radps,gyro_y_radps,gyro_z_radps,accel_x_mps2,accel_y_mps2,accel_z_mps2"
    np.savetxt(
        path, np.column_stack([t, w, f]), delimiter=",", header=header, comments="", fmt="%.9g"
    )


def best_of(fn, n: int = 3) -> float:  # noqa: ANN001
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def fresh(script: str, *args: str) -> float:
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", script, *args], check=True, env=env)
    return time.perf_counter() - t0


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    try:
        import allantools
    except ImportError:
        allantools = None
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "imu.csv"
        t0 = time.perf_counter()
        make_csv(csv, n)
        print(f"wrote {n} × 6 samples ({csv.stat().st_size / 1e6:.0f} MB) in "
              f"{time.perf_counter() - t0:.1f} s")  # fmt: skip
        out_json = str(Path(tmp) / "allan.json")

        t0 = time.perf_counter()
        d = np.loadtxt(csv, delimiter=",", skiprows=1)
        t_load = time.perf_counter() - t0
        y = d[:, 1:7]
        overlapping_adev(y[:1000], RATE_HZ)  # Numba compile / cache load, outside the timing

        def tn_whole() -> None:
            dd = np.loadtxt(csv, delimiter=",", skiprows=1)
            run_allan((dd[:, 1:4], dd[:, 4:7]), RATE_HZ, json_path=out_json)

        t_tn_adev = best_of(lambda: overlapping_adev(y, RATE_HZ))
        t_tn_whole = best_of(tn_whole)
        t_tn_fresh = fresh(TIGHTNAV_SCRIPT.format(rate=RATE_HZ), str(csv), out_json)
        print(f"numpy loadtxt of the CSV:                        {t_load:6.2f} s")
        print(f"(a) tightnav overlapping_adev, 6 axes, ~100 τ:   {t_tn_adev:6.2f} s")
        print(f"(a) tightnav load + run_allan (fits, JSON):      {t_tn_whole:6.2f} s")
        print(f"(a) tightnav as a fresh interpreter:             {t_tn_fresh:6.2f} s")
        if allantools is None:
            print("(b) allantools not installed: skipped")
            return
        taus = np.logspace(np.log10(1 / RATE_HZ), np.log10(n / 10 / RATE_HZ), 100)

        def at_adev() -> None:
            for j in range(6):
                allantools.oadev(y[:, j], rate=RATE_HZ, data_type="freq", taus=taus)

        def at_whole() -> None:
            dd = np.loadtxt(csv, delimiter=",", skiprows=1)
            for j in range(1, 7):
                allantools.oadev(dd[:, j], rate=RATE_HZ, data_type="freq", taus=taus)

        t_at_adev = best_of(at_adev)
        t_at_whole = best_of(at_whole)
        t_at_fresh = fresh(ALLANTOOLS_SCRIPT.format(rate=RATE_HZ), str(csv))
        print(f"(b) allantools oadev, 6 axes, 100 τ:             {t_at_adev:6.2f} s")
        print(f"(b) allantools load + oadev:                     {t_at_whole:6.2f} s")
        print(f"(b) allantools as a fresh interpreter:           {t_at_fresh:6.2f} s")
        print(f"ratio (b)/(a): ADEV only {t_at_adev / t_tn_adev:.1f}×, "
              f"load + analysis {t_at_whole / t_tn_whole:.2f}×, "
              f"fresh interpreter {t_at_fresh / t_tn_fresh:.2f}×")  # fmt: skip


if __name__ == "__main__":
    main()
