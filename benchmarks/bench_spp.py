"""Speed of ``tightnav spp`` against RTKLIB's ``rnx2rtkp`` on the same job, in the same run.

Usage (from the repository root):  PYTHONPATH=src .venv/bin/python benchmarks/bench_spp.py [N]

The job: ../shared/data/matrtklib-static (Septentrio mosaic-X5, static, 301 epochs at 1 Hz),
single point positioning with GPS + Galileo + BeiDou + QZSS on L1/E1/B1I, elevation mask 10°,
broadcast ephemerides, broadcast (Klobuchar) ionosphere, Saastamoinen troposphere — the settings
of the RTKLIB reference figures in ../shared/data/README.md. ``tightnav spp`` runs with its
defaults, which are these settings.

Prints (best of N runs each, default 3; wall-clock times):

(a) the whole ``tightnav spp rover.obs base.nav --out sol.csv`` command in a fresh interpreter,
    run as the console script runs it, with cached byte code (as an installed package runs; the
    sources are compiled once into a temporary ``PYTHONPYCACHEPREFIX``) and with
    ``PYTHONDONTWRITEBYTECODE=1`` (a checkout without ``__pycache__``: every module of the
    package compiled on each start) and with ``OPENBLAS_NUM_THREADS=1`` (NumPy's BLAS threads
    are started at import and cost time on a busy machine; the solver does not use them); also
    interpreter start-up and the command's imports alone, and which heavy modules (SciPy,
    Numba) the command imports;
(b) ``rnx2rtkp -x 0 -k spp.conf -o out.pos rover.obs base.nav`` with the matching options
    (skipped with a message when ``rnx2rtkp`` is not installed);
(c) the in-process split of tightnav: read obs, read nav, observables, solve, write;

then the ratio tightnav / rnx2rtkp and the accuracy of both outputs against the RTK-fixed truth
point of ``rover_position.txt`` (epochs, mean satellites used, horizontal and vertical RMS), so
that the times compare equal work. Prints figures; asserts nothing.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

DATA = REPO.parent / "shared" / "data"
JOB = DATA / "matrtklib-static"
OBS = JOB / "rover.obs"
NAV = JOB / "base.nav"
#: RTK-fixed antenna position of rover_position.txt: latitude, longitude (deg), height (m)
TRUTH_LLH = (35.13469901, 136.97757549, 104.8626)

RTKLIB_CONF = """\
pos1-posmode       =single
pos1-frequency     =l1
pos1-elmask        =10
pos1-ionoopt       =brdc
pos1-tropopt       =saas
pos1-sateph        =brdc
pos1-navsys        =57
out-solformat      =xyz
"""

#: What the ``tightnav`` console script does (pyproject: tightnav = "tightnav.cli:main").
CONSOLE = "import sys; from tightnav.cli import main; sys.exit(main())"
IMPORTS = "import tightnav.cli, tightnav.gnss.spp, tightnav.io.results, tightnav.io.solution"
HEAVY = (
    "import sys; from tightnav.cli import main; main(sys.argv[1:]); "
    "print(','.join(sorted({m.split('.')[0] + ('.stats' if m == 'scipy.stats' else '') "
    "for m in sys.modules if m.split('.')[0] in ('scipy', 'numba')})) or 'none')"
)


def best_walls(cmds: list[tuple[list[str], dict[str, str]]], runs: int) -> list[float]:
    """Best wall time (s) of each command over ``runs`` rounds; the commands take turns within
    a round, so that they share the machine's load. Raises if a command fails."""
    best = [float("inf")] * len(cmds)
    for _ in range(runs):
        for k, (cmd, env) in enumerate(cmds):
            t0 = time.perf_counter()
            done = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            dt = time.perf_counter() - t0
            if done.returncode != 0:
                err = done.stderr.decode(errors="replace")[-400:]
                raise RuntimeError(f"{' '.join(cmd[:3])} failed: {err}")
            best[k] = min(best[k], dt)
    return best


def best_call(fn: Callable[[], object], runs: int) -> tuple[float, object]:
    """Best time (s) of ``runs`` calls of ``fn`` and its last result."""
    best = float("inf")
    out = None
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def python_env(tmp: Path, cached: bool) -> dict[str, str]:
    """Environment of the tightnav subprocesses: the checkout's sources on the path; byte code
    cached in ``tmp`` (``cached``) or never written (``PYTHONDONTWRITEBYTECODE``)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(REPO / "src"), *filter(None, [os.environ.get("PYTHONPATH")])]
    )
    if cached:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
    else:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        env.pop("PYTHONPYCACHEPREFIX", None)
    return env


def accuracy(label: str, sol: object, truth_e: object) -> str:
    """One line: epochs, mean satellites, horizontal/vertical RMS against the truth point."""
    import numpy as np

    from tightnav.evaluate import position_errors

    t = position_errors(sol, truth_e)  # type: ignore[arg-type]
    ns = np.asarray(sol.num_sats, dtype=float)  # type: ignore[attr-defined]
    ns_txt = f"{np.nanmean(ns):5.1f}" if ns.size and np.isfinite(ns).any() else "    -"
    return (
        f"  {label:<10} {t.n_evaluated:4d} epochs  {ns_txt} sats  horizontal RMS "
        f"{t.rms_h_m:6.3f} m  vertical RMS {t.rms_v_m:6.3f} m"
    )


def main() -> None:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    if not (OBS.exists() and NAV.exists()):
        print(f"{JOB} not found (the shared validation data is absent): nothing to measure")
        return
    tmp = Path(tempfile.mkdtemp(prefix="bench_spp_"))
    try:
        run(tmp, runs)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run(tmp: Path, runs: int) -> None:
    import numpy as np

    from tightnav.frames import geodetic_to_ecef
    from tightnav.gnss.observables import build_observables
    from tightnav.gnss.rinex.nav import read_nav
    from tightnav.gnss.rinex.obs import read_obs
    from tightnav.gnss.spp import SppOptions, solve_spp
    from tightnav.io.results import solution_from_spp
    from tightnav.io.solution import (
        make_provenance,
        read_rtklib_pos,
        read_solution_csv,
        write_solution_csv,
    )

    print(f"job: {OBS.parent.name}/{OBS.name} + {NAV.name}, G+E+C+J L1, mask 10 deg, ")
    print("     broadcast iono (Klobuchar) + Saastamoinen, broadcast ephemerides")
    print(f"best of {runs} runs, wall-clock time\n")

    # (a) the whole command in a fresh interpreter
    py = sys.executable
    sol_csv = tmp / "sol.csv"
    cmd = [py, "-c", CONSOLE, "spp", str(OBS), str(NAV), "--out", str(sol_csv)]
    env_c = python_env(tmp, cached=True)
    env_n = python_env(tmp, cached=False)
    rtk = shutil.which("rnx2rtkp")
    pos = tmp / "out.pos"
    env_1 = dict(env_c, OPENBLAS_NUM_THREADS="1")
    cmds = [
        (cmd, env_c),
        (cmd, env_n),
        (cmd, env_1),
        ([py, "-c", "pass"], env_c),
        ([py, "-c", "import numpy"], env_c),
        ([py, "-c", IMPORTS], env_c),
    ]
    if rtk is not None:
        conf = tmp / "spp.conf"
        conf.write_text(RTKLIB_CONF)
        cmds.append(([rtk, "-x", "0", "-k", str(conf), "-o", str(pos), str(OBS), str(NAV)], env_c))
    best_walls(cmds[:1], 1)  # compile the byte code once (an installed package has it)
    times = best_walls(cmds, runs)
    t_cmd, t_cmd_nocache, t_cmd_1thread, t_start, t_numpy, t_imports = times[:6]
    t_rtk = times[6] if rtk is not None else None
    heavy = (
        subprocess.run(
            [py, "-c", HEAVY, "spp", str(OBS), str(NAV), "--out", str(tmp / "sol_h.csv")],
            env=env_c,
            capture_output=True,
            text=True,
        )
        .stdout.strip()
        .splitlines()
    )
    print("(a) tightnav spp rover.obs base.nav --out sol.csv   (fresh interpreter)")
    print(f"    whole command, cached byte code:        {t_cmd * 1e3:7.1f} ms")
    print(f"    whole command, PYTHONDONTWRITEBYTECODE: {t_cmd_nocache * 1e3:7.1f} ms")
    t1 = t_cmd_1thread * 1e3
    print(f"    whole command, OPENBLAS_NUM_THREADS=1:  {t1:7.1f} ms  (cached byte code)")
    print(
        f"    of which: python start-up {t_start * 1e3:5.1f} ms, + numpy import "
        f"{(t_numpy - t_start) * 1e3:5.1f} ms, + tightnav imports "
        f"{(t_imports - t_numpy) * 1e3:5.1f} ms (cached byte code)"
    )
    print(f"    heavy modules imported by the command: {heavy[-1] if heavy else '?'}")

    # (b) RTKLIB
    if t_rtk is None:
        print("\n(b) rnx2rtkp not installed (apt-get install rtklib): RTKLIB comparison skipped")
    else:
        print(f"\n(b) rnx2rtkp -x 0 -k spp.conf -o out.pos rover.obs base.nav ({rtk})")
        print(f"    whole command:                          {t_rtk * 1e3:7.1f} ms")

    # (c) in-process split
    opt = SppOptions()
    t_obs, obs = best_call(lambda: read_obs(OBS), runs)
    t_nav, nav = best_call(lambda: read_nav([NAV]), runs)
    t_gobs, gobs = best_call(lambda: build_observables(obs, nav, opt.observables), runs)
    t_solve, res = best_call(
        lambda: solve_spp(gobs, nav, opt, r_approx_e=obs.header.approx_position_m), runs
    )

    def write() -> None:
        sol = solution_from_spp(res)
        prov = make_provenance("tightnav spp (benchmark)", [OBS, NAV])
        write_solution_csv(tmp / "sol_inproc.csv", sol, prov)

    t_write, _ = best_call(write, runs)
    total = t_obs + t_nav + t_gobs + t_solve + t_write
    print("\n(c) tightnav in-process split")
    for name, t in (
        ("read obs (RINEX 3.04, 3.5 MB)", t_obs),
        ("read nav", t_nav),
        ("observables (signals, satellite states)", t_gobs),
        ("solve (WLS + FDE + velocity + DOPs)", t_solve),
        ("write (solution table, provenance, CSV)", t_write),
    ):
        print(f"    {name:<42} {t * 1e3:7.1f} ms")
    print(f"    {'total':<42} {total * 1e3:7.1f} ms")

    # ratio and accuracy
    print()
    if t_rtk is not None:
        print(
            f"ratio tightnav / rnx2rtkp (whole commands): {t_cmd / t_rtk:5.2f} "
            f"(cached byte code), {t_cmd_nocache / t_rtk:5.2f} (no byte code cache)"
        )
    truth_e = geodetic_to_ecef(np.radians(TRUTH_LLH[0]), np.radians(TRUTH_LLH[1]), TRUTH_LLH[2])
    print("accuracy against the RTK-fixed point (same job):")
    print(accuracy("tightnav", read_solution_csv(sol_csv), truth_e))
    if t_rtk is not None:
        print(accuracy("rnx2rtkp", read_rtklib_pos(pos), truth_e))


if __name__ == "__main__":
    main()
