"""Peak memory and time of ``tightnav run`` (tightly coupled) on a simulated day: 24 h of
100 Hz IMU and 1 Hz GNSS, from files.

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/bench_run_day.py [--hours 24] [--keep DIR]
[--mode tc]``. Prints figures only (no assertions).

The inputs: a car near Stuttgart that stands 60 s, speeds up to 10 m/s in 20 s and then
drives laps of a closed course (straight 120 s, a 180° turn in 60 s, straight back, a 180°
turn: 360 s, back at the same point, heading and speed) with an industrial-MEMS IMU at
100 Hz. ``tightnav simulate`` makes one hour of it (nine laps after the start: simulating a
whole day at once needs tens of GB); its IMU and truth rows after the start are repeated
with times shifted by the nine laps' 3240 s up to ``--hours`` (the ideal IMU signals and
the truth repeat with the laps; the sensor noise repeats too, the bias random walk jumps a
little at each repeat). The GPS observations (1 Hz) are then simulated for the whole span at
the repeated truth positions (:func:`tightnav.sim.gnss.simulate_gnss`, one receiver clock),
so they are consistent with the trajectory. The broadcast ephemerides of the shipped sample
(``RINEX_GN_Spirent.23N``, one set at 10:00) cover two hours only, so a navigation file for
the whole span is made from them: per satellite, copies every 2 h with the reference times,
mean anomaly, node, inclination and clock polynomial moved on by the time shift (a smooth
continuation of each orbit); the simulator and the run read the same file. The antenna is
at the IMU (no lever arm). The making of the inputs is timed, not measured closely. Then
``tightnav run`` of a TC configuration (MLS, moving alignment, rows at 1 Hz, error table
against the repeated truth) runs alone in a fresh process whose peak resident set
(``ru_maxrss`` of :func:`os.wait4`) and wall time are printed, with the run's own summary
(the error table shows that the filter navigates normally all day).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

SAMPLE = Path(__file__).resolve().parents[1] / "src" / "tightnav" / "data" / "sample"
NAV_SRC = SAMPLE / "spirent_rose" / "RINEX_GN_Spirent.23N"
T0_TOW_S = 36000.0  # 2023-01-08 10:00 GPS (week 2244), the sample ephemerides' epoch
GM = 3.986005e14  # GPS value of the gravitational parameter (IS-GPS-200)


def day_nav(dst: Path, hours: float) -> Path:
    """A GPS navigation file spanning ``hours`` (+ 2 h margin) from the sample's ephemerides."""
    from tightnav.gnss.rinex.nav import NavData, read_nav
    from tightnav.gnss.rinex.nav_writer import write_rinex3_nav

    nav = read_nav([NAV_SRC])
    k = nav.kepler["G"]
    _, first = np.unique(k.sat, return_index=True)
    base = k.take(first)
    shifts = 7200.0 * np.arange(-1, int(np.ceil(hours / 2.0)) + 2)
    parts = []
    for j, dt in enumerate(shifts):
        n = np.sqrt(GM / base.sqrt_a**6) + base.delta_n
        parts.append(
            replace(
                base,
                toe_gps_s=base.toe_gps_s + dt,
                toc_gps_s=base.toc_gps_s + dt,
                toe_sow=base.toe_sow + dt,
                m0=base.m0 + n * dt,
                omega0=base.omega0 + base.omega_dot * dt,
                i0=base.i0 + base.idot * dt,
                af0=base.af0 + base.af1 * dt + base.af2 * dt * dt,
                af1=base.af1 + 2.0 * base.af2 * dt,
                iode=(base.iode + j) % 256,
                iodc=(base.iodc + j) % 1024,
                ttm_gps_s=base.toe_gps_s + dt - 3600.0,
            )
        )
    fields = base.__dataclass_fields__
    merged = type(base)(**{f: np.concatenate([getattr(p, f) for p in parts]) for f in fields})
    order = np.lexsort((merged.toe_gps_s, merged.sat))
    merged = merged.take(order)
    out = NavData(kepler={"G": merged}, iono=nav.iono, leap_seconds=nav.leap_seconds)
    return write_rinex3_nav(dst, out)


LAP_S = 360.0
START_S = 80.0  # static 60 s + accelerate 20 s
N_LAPS = 9  # laps of the simulated hour; the repeated period is N_LAPS * LAP_S


def sim_toml() -> str:
    """The simulation of the first hour: static 60 s, 10 m/s, nine laps of a closed course."""
    lap = [
        '{ type = "straight", duration_s = 120.0 }',
        '{ type = "turn", duration_s = 60.0, angle_deg = 180.0 }',
        '{ type = "straight", duration_s = 120.0 }',
        '{ type = "turn", duration_s = 60.0, angle_deg = 180.0 }',
    ]
    segs = [
        '{ type = "static", duration_s = 60.0 }',
        '{ type = "accelerate", duration_s = 20.0, delta_speed_mps = 10.0 }',
        *(lap * N_LAPS),
    ]
    body = ",\n    ".join(segs)
    return f"""seed = 11
[trajectory]
rate_hz = 10.0
segments = [
    {body},
]
[trajectory.start]
lat_deg = 48.78
lon_deg = 9.18
height_m = 320.0
heading_deg = 30.0
gps_week = 2244
gps_tow_s = {T0_TOW_S}
[imu]
preset = "industrial-mems"
rate_hz = 100.0
[output]
truth_rate_hz = 1.0
"""


def repeat_csv(src: Path, dst: Path, n_rep: int, t_from_s: float, period_s: float) -> int:
    """``src`` (CSV: comment lines, a header, rows ``gps_week,gps_tow_s,...``) and then its rows
    after ``t_from_s`` (tow) ``n_rep`` times with ``gps_tow_s`` shifted by ``k * period_s``;
    written piece by piece; returns the rows written."""
    lines = src.read_text().splitlines(keepends=True)
    k0 = next(i for i, ln in enumerate(lines) if ln.startswith("gps_week"))
    head, rows = lines[: k0 + 1], lines[k0 + 1 :]
    parts = [r.split(",", 2) for r in rows]
    tow = np.array([float(p[1]) for p in parts])
    dec = len(parts[0][1].split(".")[1])
    tail = [(p[0], p[2]) for p, t in zip(parts, tow, strict=True) if t > t_from_s + 1e-6]
    tow_tail = tow[tow > t_from_s + 1e-6]
    n = len(rows)
    with dst.open("w") as f:
        f.writelines(head + rows)
        for k in range(1, n_rep + 1):
            t = tow_tail + k * period_s
            f.writelines(
                f"{w},{x:.{dec}f},{rest}" for (w, rest), x in zip(tail, t.tolist(), strict=True)
            )
            n += len(tail)
    return n


def make_inputs(work: Path, hours: float) -> None:
    """The navigation file, the hour simulated, the repeated IMU and truth, the GPS file."""
    from tightnav.gnss.rinex.nav import read_nav
    from tightnav.io.solution import read_solution
    from tightnav.sim.gnss import GnssSimConfig, simulate_gnss, write_rinex

    t0 = time.perf_counter()
    nav_path = day_nav(work / "day.nav", hours)
    (work / "simulate.toml").write_text(sim_toml())
    cmd = [sys.executable, "-m", "tightnav.cli", "simulate", "simulate.toml", "--out", "hour"]
    wall, rss, code, text = measure(cmd, work)
    if code:
        raise SystemExit(text)
    period = N_LAPS * LAP_S
    n_rep = max(0, int(np.ceil((hours * 3600.0 - START_S) / period)) - 1)
    out = work / "sim_out"
    out.mkdir(exist_ok=True)
    t_from = T0_TOW_S + START_S
    n_imu = repeat_csv(work / "hour" / "imu.csv", out / "imu.csv", n_rep, t_from, period)
    repeat_csv(work / "hour" / "truth.csv", out / "truth.csv", n_rep, t_from, period)
    truth = read_solution(out / "truth.csv")
    closure = np.linalg.norm(truth.r_eb_e[int(START_S)] - truth.r_eb_e[int(START_S + period)])
    cfg = GnssSimConfig(systems=("G",), pseudorange_sd_m=3.0, doppler_sd_mps=0.05, seed=11)
    sim = simulate_gnss(read_nav([nav_path]), truth.t_gps_s, truth.r_eb_e, truth.v_eb_e, cfg)
    write_rinex(out / "gnss.obs", sim)
    print(
        f"inputs made in {time.perf_counter() - t0:.0f} s: the hour simulated in {wall:.0f} s "
        f"({rss:.0f} MB), repeated {n_rep} times: {n_imu} IMU rows, {sim.n_epochs} GPS epochs; "
        f"the course closes to {closure * 1000:.1f} mm after the {N_LAPS} laps"
    )


def run_toml(nav: Path, mode: str) -> str:
    """The run: TC (or LC) MLS of the simulated files, 1 Hz rows, error table."""
    return f"""[gnss]
obs = "sim_out/gnss.obs"
nav = ["{nav}"]
systems = ["G"]
elevation_mask_deg = 10.0
[imu]
file = "sim_out/imu.csv"
gyro_arw_deg_sqrt_h = 0.15
accel_vrw_mps_sqrt_h = 0.04
gyro_bias_instability_deg_h = 3.0
accel_bias_instability_mg = 0.02
gyro_bias_sd_deg_h = 100.0
accel_bias_sd_mg = 5.0
[init]
alignment = "moving"
[filter]
mode = "{mode}"
method = "mls"
pseudorange_sd_m = 3.0
range_rate_sd_mps = 0.05
elevation_weighting = "sin"
[output]
file = "sim_out/solution_{mode}.csv"
rate_hz = 1.0
format = ["csv"]
truth = "sim_out/truth.csv"
"""


def measure(cmd: list[str], cwd: Path) -> tuple[float, float, int, str]:
    """Wall time (s), peak RSS (MB), exit code and output of ``cmd`` run alone."""
    import tightnav

    src = str(Path(tightnav.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as out:
        p = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(p.pid, 0)
        out.seek(0)
        text = out.read().decode(errors="replace")
    wall = time.perf_counter() - t0
    return wall, usage.ru_maxrss / 1024.0, os.waitstatus_to_exitcode(status), text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--mode", choices=("tc", "lc"), default="tc")
    ap.add_argument("--keep", help="work in this folder (kept; the simulation is reused)")
    args = ap.parse_args()
    with contextlib.ExitStack() as stack:
        work = (
            Path(args.keep)
            if args.keep
            else Path(stack.enter_context(tempfile.TemporaryDirectory()))
        )
        work.mkdir(parents=True, exist_ok=True)
        nav = work / "day.nav"
        sim_dir = work / "sim_out"
        if not (sim_dir / "gnss.obs").is_file():
            make_inputs(work, args.hours)
        sizes = ", ".join(
            f"{p.name} {p.stat().st_size / 1e6:.0f} MB" for p in sorted(sim_dir.iterdir())
        )
        print(f"inputs: {sizes}")
        (work / f"run_{args.mode}.toml").write_text(run_toml(nav, args.mode))
        cmd = [sys.executable, "-m", "tightnav.cli", "run", f"run_{args.mode}.toml"]
        wall, rss, code, text = measure(cmd, work)
        print(text.rstrip())
        print(f"tightnav run ({args.mode}, {args.hours:g} h): {wall:.1f} s wall, "
              f"{rss:.0f} MB peak RSS, exit code {code}")  # fmt: skip


if __name__ == "__main__":
    main()
