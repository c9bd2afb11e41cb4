"""Start-up budget of the ``tightnav`` command: what a process pays before and around its work.

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/bench_startup.py [--repeat 5] [--cold]``.
Prints figures only (no assertions).

Each figure is the median (and spread) of ``--repeat`` fresh interpreters, the stages
alternated round by round (the machine is shared), wall clock:

- ``python -c pass``: the interpreter alone;
- ``import tightnav.cli`` and ``tightnav --help``: what every command pays;
- the imports of the filter path (``tightnav.pipeline``, ``tightnav.fusion.engine``) and
  whether they pull in SciPy, Numba or matplotlib;
- ``tightnav spp`` on the shipped Spirent sample (600 epochs) and ``tightnav run`` of the
  ``simulate-drive`` example (simulated once, not timed) with a warm Numba cache;
- with ``--cold``: the same ``tightnav run`` once with an empty Numba cache
  (``NUMBA_CACHE_DIR`` a new temporary folder: every kernel compiled), and whether the
  "compiling kernels" notice was shown; then, in another empty cache, ``tightnav compile``
  (the ahead-of-time warm-up of every command's kernels) and the same run after it.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
sys.path.insert(0, str(SRC))

CLI = "import sys; from tightnav.cli import main; sys.exit(main())"
SAMPLE = SRC / "tightnav" / "data" / "sample" / "spirent_rose"


def _run(args: list[str], env: dict[str, str] | None = None) -> tuple[float, str]:
    """Wall time (s) and stderr of one fresh interpreter."""
    e = {**os.environ, "PYTHONPATH": str(SRC), **(env or {})}
    t = time.perf_counter()
    p = subprocess.run([sys.executable, *args], env=e, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(args)[:80]}: exit {p.returncode}\n{p.stderr[-2000:]}")
    return wall, p.stderr


def _heavy(modules: str) -> str:
    code = (
        f"import sys; import {modules}; "
        "print(','.join(m for m in ('scipy', 'numba', 'matplotlib', 'pandas') "
        "if m in sys.modules))"
    )
    e = {**os.environ, "PYTHONPATH": str(SRC)}
    out = subprocess.run(
        [sys.executable, "-c", code], env=e, capture_output=True, text=True, check=True
    )
    return out.stdout.strip() or "none"


def _example(folder: Path) -> Path:
    """The simulate-drive example simulated into ``folder``; returns its run_tc.toml."""
    from tightnav.cli import main as cli
    from tightnav.example import write_example

    write_example("simulate-drive", folder)
    with contextlib.redirect_stdout(io.StringIO()):
        rc = cli(
            ["simulate", str(folder / "simulate_drive.toml"), "--out", str(folder / "sim_out")]
        )
    if rc not in (0, None):
        raise SystemExit("simulate failed")
    toml = folder / "run_tc.toml"
    toml.write_text(toml.read_text().replace('format = ["csv", "kml"]', 'format = ["csv"]'))
    return toml


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cold", action="store_true", help="also one run with an empty cache")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        toml = _example(folder)
        stages = {
            "python -c pass": ["-c", "pass"],
            "import tightnav.cli": ["-c", "import tightnav.cli"],
            "tightnav --help": ["-c", CLI, "--help"],
            "import the filter path": ["-c", "import tightnav.pipeline, tightnav.fusion.engine"],
            "tightnav spp (sample, 600 epochs)": [
                "-c", CLI, "spp", str(SAMPLE / "rover.obs"), str(SAMPLE / "RINEX_GN_Spirent.23N"),
                str(SAMPLE / "RINEX_EN_Spirent.23L"), "--out", str(folder / "spp.csv"),
            ],
            "tightnav run (example, warm cache)": [
                "-c", CLI, "run", str(toml), "--out", str(folder / "run.csv"),
            ],
        }  # fmt: skip
        _run(stages["tightnav run (example, warm cache)"])  # make sure the cache is warm
        times: dict[str, list[float]] = {k: [] for k in stages}
        for _ in range(args.repeat):
            for name, a in stages.items():
                times[name].append(_run(a)[0])
        print(f"start-up budget, median (spread) of {args.repeat} fresh interpreters:")
        for name, ts in times.items():
            t = np.array(ts)
            print(f"  {name:40s} {np.median(t):6.2f} s ({np.ptp(t):.2f})")
        print(f"  heavy modules after import tightnav.cli: {_heavy('tightnav.cli')}")
        print(
            "  heavy modules after the filter path's imports: "
            + _heavy("tightnav.pipeline, tightnav.fusion.engine")
        )
        if args.cold:
            with tempfile.TemporaryDirectory() as cache:
                wall, err = _run(
                    stages["tightnav run (example, warm cache)"], {"NUMBA_CACHE_DIR": cache}
                )
            warm = float(np.median(times["tightnav run (example, warm cache)"]))
            notice = "compiling kernels" in err
            print(
                f"  tightnav run, empty Numba cache: {wall:.2f} s (+{wall - warm:.2f} s over the "
                f"warm median); notice shown: {'yes' if notice else 'no'}"
            )
            with tempfile.TemporaryDirectory() as cache:
                env = {"NUMBA_CACHE_DIR": cache}
                t_comp, _ = _run(["-c", CLI, "compile"], env)
                wall, err = _run(stages["tightnav run (example, warm cache)"], env)
            notice = "compiling kernels" in err
            print(
                f"  tightnav compile, empty Numba cache: {t_comp:.2f} s; tightnav run after it: "
                f"{wall:.2f} s (+{wall - warm:.2f} s over the warm median); notice shown: "
                f"{'yes' if notice else 'no'}"
            )


if __name__ == "__main__":
    main()
