"""Memory and speed of the streaming IMU reader against the whole-file reader.

Usage (from the repository root):
    PYTHONPATH=src .venv/bin/python benchmarks/bench_imu_stream.py [minutes ...]

Writes canonical IMU CSVs (gps_week, gps_tow_s, rates, temp_c; tightnav.imu.io.write_imu_csv)
of N minutes of simulated 100 Hz data (default 10 and 60 min) to a temporary folder, then for
each file measures ``read_imu`` and iterating ``open_imu_stream`` (default chunk_rows = 65536):
wall time (best of 3, alternating, without tracing) and the peak of traced Python/NumPy allocations
(tracemalloc, a separate run; also for chunk_rows = 8192). "thru ratio" is the stream's rows per
second over read_imu's (1.0 = as fast). The streamed chunks are checked to equal the whole-file
arrays and report ("equal"). Prints a table; asserts nothing. 600 minutes (10 h) needs about
0.6 GB of disk and 1.3 GB of memory for read_imu.
"""

from __future__ import annotations

import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from tightnav.imu.data import ImuData  # noqa: E402
from tightnav.imu.io import open_imu_stream, read_imu, write_imu_csv  # noqa: E402

RATE_HZ = 100.0
SMALL_CHUNK = 8192  #: a second, smaller chunk size whose memory peak is also measured
T0_GPS_S = 2300 * 604800.0 + 345600.0  # a GPS week / time of week in 2024


def synthetic_imu(minutes: float, seed: int = 1) -> ImuData:
    """Stationary-ish 100 Hz IMU: rates (rad/s), specific force (m/s²), temperature (°C)."""
    n = int(round(minutes * 60.0 * RATE_HZ))
    rng = np.random.default_rng(seed)
    t = T0_GPS_S + np.arange(1, n + 1) / RATE_HZ
    w = rng.normal(0.0, 0.01, (n, 3))
    f = rng.normal(0.0, 0.05, (n, 3)) + [0.0, 0.0, -9.80665]
    temp = 25.0 + rng.normal(0.0, 0.05, n)
    return ImuData(t, w, f, temp_c=temp, nominal_dt_s=1.0 / RATE_HZ)


def run_whole(path: Path) -> float:
    imu, _ = read_imu(path)
    return float(imu.omega_ib_b_radps[:, 2].sum())  # type: ignore[index]


def run_stream(path: Path, chunk_rows: int = 65536) -> float:
    total = 0.0
    with open_imu_stream(path, chunk_rows=chunk_rows) as st:
        for chunk in st:
            total += float(chunk.omega_ib_b_radps[:, 2].sum())  # type: ignore[index]
    return total


def best_times(fns: list[Callable[[Path], float]], path: Path, n: int = 3) -> list[float]:
    """Best wall time (s) of each function over ``n`` rounds, run alternately (shared CPUs)."""
    best = [float("inf")] * len(fns)
    for _ in range(n):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn(path)
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def peak_mb(fn: Callable[[Path], float], path: Path) -> float:
    tracemalloc.start()
    try:
        fn(path)
        return tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


def check_equal(path: Path) -> bool:
    whole, rep = read_imu(path)
    with open_imu_stream(path) as st:
        chunks = list(st)
        srep = st.report
    same = all(
        np.array_equal(np.concatenate([getattr(c, name) for c in chunks]), getattr(whole, name))
        for name in ("t_gps_s", "omega_ib_b_radps", "f_ib_b_mps2", "temp_c")
    )
    return same and srep.n_read == rep.n_read and srep.gaps == rep.gaps


def main() -> None:
    minutes = [float(a) for a in sys.argv[1:]] or [10.0, 60.0]
    print(
        f"{'minutes':>7} {'rows':>8} {'MB':>6} | {'read_imu s':>10} {'peak MB':>8} | "
        f"{'stream s':>8} {'peak MB':>8} {'peak@8192':>9} | {'thru ratio':>10} {'equal':>5}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for m in minutes:
            path = Path(tmp) / f"imu_{m:g}min.csv"
            imu = synthetic_imu(m)
            write_imu_csv(path, imu, provenance=f"synthetic {m:g} min at {RATE_HZ:g} Hz")
            n = imu.n
            del imu
            t_whole, t_stream = best_times([run_whole, run_stream], path)
            p_whole = peak_mb(run_whole, path)
            p_stream = peak_mb(run_stream, path)
            p_small = peak_mb(lambda q: run_stream(q, SMALL_CHUNK), path)
            eq = check_equal(path)
            mb = path.stat().st_size / 1e6
            print(
                f"{m:7g} {n:8d} {mb:6.1f} | {t_whole:10.2f} {p_whole:8.1f} | "
                f"{t_stream:8.2f} {p_stream:8.1f} {p_small:9.1f} | "
                f"{t_whole / t_stream:10.2f} {str(eq):>5}"
            )


if __name__ == "__main__":
    main()
