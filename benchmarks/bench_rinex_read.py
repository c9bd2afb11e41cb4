"""Speed of the RINEX observation reader against georinex, measured in the same run.

Usage (from the repository root):  PYTHONPATH=src .venv/bin/python benchmarks/bench_rinex_read.py

Loads ../shared/data/matrtklib-static/rover.obs (RINEX 3.04, 3.5 MB, 301 epochs) with
tightnav.gnss.rinex.obs.read_obs (best of 3) and with georinex.load (once), and prints both times
and their ratio. The other shared observation files are timed with tightnav only. Prints figures;
asserts nothing.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from tightnav.gnss.rinex.obs import read_obs  # noqa: E402

DATA = REPO.parent / "shared" / "data"
MAIN = DATA / "matrtklib-static" / "rover.obs"
OTHERS = [
    DATA / "spirent-static-4h" / "Iono-none_tropo-none" / "Spirent_RINEX_MO.obs",
    DATA / "spirent-rose" / "iono-none_tropo-none" / "Rover-dynamic_MO_Spirent.obs",
    DATA / "rtklib-rinex2" / "07590920.05o",
]


def best_of(path: Path, n: int = 3) -> tuple[float, object]:
    best = float("inf")
    d = None
    for _ in range(n):
        t0 = time.perf_counter()
        d = read_obs(path)
        best = min(best, time.perf_counter() - t0)
    return best, d


def main() -> None:
    if not MAIN.exists():
        print(f"{MAIN} not found: nothing to measure")
        return
    t_tn, d = best_of(MAIN)
    n_val = sum(int((v == v).sum()) for v in d.values.values())
    print(
        f"file: {MAIN.name}  {MAIN.stat().st_size / 1e6:.2f} MB, {d.n_epochs} epochs, "
        f"{n_val} values"
    )
    print(f"tightnav read_obs (best of 3): {t_tn * 1e3:8.1f} ms")
    try:
        import georinex
    except ImportError:
        print("georinex not installed: comparison skipped")
        georinex = None
    if georinex is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            georinex.load(MAIN)
            t_gr = time.perf_counter() - t0
        print(f"georinex.load (once):          {t_gr * 1e3:8.1f} ms")
        print(f"speed-up: {t_gr / t_tn:.0f}x")
    for p in OTHERS:
        if p.exists():
            t, d = best_of(p)
            print(
                f"tightnav {p.name:34s} {p.stat().st_size / 1e6:5.2f} MB "
                f"{d.n_epochs:4d} epochs: {t * 1e3:7.1f} ms"
            )


if __name__ == "__main__":
    main()
