"""Cold compile cost of each Numba kernel of a command (issue 14).

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/bench_compile.py [ARGS ...]``. Prints figures
only (no assertions).

Runs ``tightnav ARGS`` (default: ``run`` of the ``simulate-drive`` example, simulated once
into a temporary folder; any other command line, e.g. ``compile`` or ``spp OBS NAV --out
F``) in a fresh interpreter with an empty Numba cache (``NUMBA_CACHE_DIR`` a new temporary
folder) and lists, per compiled tightnav kernel and signature, the CPU seconds of its
compilation from Numba's ``numba:compile`` events — inclusive: a kernel's figure contains the
first compilation of what it calls (other kernels, NumPy overloads), so the figures do not
add up; the total CPU time of the process is printed too. CPU time, not wall time: the
machine is shared.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
sys.path.insert(0, str(SRC))

#: The child: records the numba:compile events with process CPU time, runs the command.
CHILD = r"""
import contextlib, io, sys, time
from numba.core import event as ev

class Rec(ev.Listener):
    def __init__(self):
        self.buf = []
    def on_start(self, e):
        self.buf.append((time.process_time(), True, e))
    def on_end(self, e):
        self.buf.append((time.process_time(), False, e))

rec = Rec()
ev.register("numba:compile", rec)
from tightnav.cli import main
c0 = time.process_time()
with contextlib.redirect_stdout(io.StringIO()):
    rc = main(sys.argv[1:])
cpu = time.process_time() - c0
starts, costs = {}, {}
for t, is_start, e in rec.buf:
    f = e.data["dispatcher"].py_func
    key = (f.__module__ + "." + f.__qualname__, str(e.data["args"]))
    if is_start:
        starts[key] = t
    else:
        costs[key] = costs.get(key, 0.0) + t - starts.pop(key)
for (name, sig), c in sorted(costs.items(), key=lambda kv: -kv[1]):
    if name.startswith("tightnav."):
        print(f"{c:7.2f} s  {name}  {sig[:70]}")
n = sum(1 for k in costs if k[0].startswith("tightnav."))
print(f"exit {rc}; process CPU {cpu:.2f} s; {n} tightnav kernel signatures compiled")
"""


def main() -> None:
    args = sys.argv[1:]
    with tempfile.TemporaryDirectory() as d, tempfile.TemporaryDirectory() as cache:
        if not args:
            from tightnav.cli import main as cli
            from tightnav.example import write_example

            folder = Path(d)
            write_example("simulate-drive", folder)
            with contextlib.redirect_stdout(io.StringIO()):
                cli(["simulate", str(folder / "simulate_drive.toml"), "--out",
                     str(folder / "sim_out")])  # fmt: skip
            args = ["run", str(folder / "run_tc.toml"), "--out", str(folder / "run.csv")]
        env = {**os.environ, "PYTHONPATH": str(SRC), "NUMBA_CACHE_DIR": cache}
        print(f"tightnav {' '.join(args)[:100]} with an empty Numba cache; CPU s per kernel:")
        p = subprocess.run([sys.executable, "-c", CHILD, *args], env=env, text=True,
                           capture_output=True, check=False)  # fmt: skip
        print(p.stdout, end="")
        if p.returncode != 0:
            print(p.stderr[-2000:])


if __name__ == "__main__":
    main()
