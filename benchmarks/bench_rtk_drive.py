"""GNSS-only RTK (and DGNSS, LC on RTK) on the simulated kinematic MEMS drive, against its exact
truth.

Usage (from the repository root):
    PYTHONPATH=src .venv/bin/python benchmarks/bench_rtk_drive.py [--variants rtk,dgps,lc-rtk]
        [--duration 600] [--frequencies l1|l1+l2] [--seed 4]

The scenario is :func:`tightnav.sim.scenario.rtk_drive`: a 10-minute MEMS drive near Stuttgart
(GPS + Galileo, 1 Hz), carrier phase 3 mm and code 0.3 m at zenith growing as 1/sin(el) (3 m at
the 5.7° mask of the simulation), random cycle slips (half of them without LLI), a 30 s total
GNSS outage in the middle, a static base 3.6 km away with its own clock and noise; the files
are written to a temporary folder and run as a user would: ``rtk``/``dgps`` through
:func:`tightnav.fusion.rtk.run_rtk_files`, the lc/tc variants through
:func:`tightnav.pipeline.run` (:data:`tightnav.pipeline.VARIANTS`: ``lc-rtk``, and ``tc-rtk``
once it exists). Options: :meth:`tightnav.sim.scenario.DriveScenario.run_options` (the
defaults with the simulated sigmas: ``[rtk]`` code 0.3 m, phase 3 mm, Doppler 0.05 m/s,
``filter.elevation_weighting = "sin"``, the scenario's IMU process noise); mask 10°.

Prints per variant: epochs fixed (fix rate over the epochs with GNSS), horizontal / vertical RMS
against the exact truth (GNSS-only: the antenna at the true reception time; lc/tc: the IMU
trajectory at the row times) over all rows with a solution and over the fixed ones, the time
from the end of the outage to the first fix, wrong fixes (fixed epochs more than 10 cm off),
and the simulated unflagged slips detected / missed / on satellites below the mask, with the
restarts the detectors made without a slip. Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from tightnav.frames import C_e_enu, ecef_to_geodetic  # noqa: E402
from tightnav.fusion.rtk import MODE_FIX, run_rtk_files  # noqa: E402
from tightnav.pipeline import VARIANTS, run  # noqa: E402
from tightnav.sim.scenario import DriveScenario, rtk_drive  # noqa: E402

WRONG_FIX_M = 0.10


def enu_errors(sc: DriveScenario, t: np.ndarray, r: np.ndarray, antenna: bool) -> np.ndarray:
    """East, north, up errors (m) of positions ``r`` at times ``t``: against the antenna at the
    true reception time of the epoch tagged ``t`` (GNSS-only), or the IMU trajectory at ``t``."""
    if antenna:
        i = np.searchsorted(sc.sim.t_gps_s, t - 1e-6)
        assert np.all(np.abs(sc.sim.t_gps_s[i] - t) < 1e-6)
        truth = sc.sim.r_ea_e[i]
    else:
        truth, *_ = sc.trajectory.evaluate(t)
    L, lam, _ = ecef_to_geodetic(sc.sim.r_ea_e[0])
    return (r - truth) @ C_e_enu(float(L), float(lam)).T


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a**2))) if a.size else float("nan")


def slip_lines(sc: DriveScenario, slip_log: list, mask_deg: float, dual: bool) -> list[str]:
    """Unflagged simulated slips detected / missed / below the mask; restarts without a slip."""
    sim = sc.sim
    events = {(round(t, 3), name.split("_")[0], f) for t, name, f, _ in slip_log}
    det = missed = low = 0
    for s in sim.slip_log:
        if s.flagged or (s.band == 2 and not dual):
            continue
        k = int(np.searchsorted(sim.t_gps_s, s.t_gps_s - 1e-6))
        j = sim.sat_index(s.sat)
        if (round(float(sim.t_gps_s[k]), 3), s.sat, s.band - 1) in events:
            det += 1
        elif np.degrees(sim.el_rad[k, j]) < mask_deg:
            low += 1
        else:
            missed += 1
    true = {(round(s.t_gps_s, 3), s.sat) for s in sim.slip_log}
    restarts = [
        e for e in slip_log if e[3] in ("doppler", "geometry-free", "innovation")
    ]  # detectors that can raise a false alarm (LLI, gaps and arc starts are the simulator's)
    false = sum((round(t, 3), name.split("_")[0]) not in true for t, name, _, _ in restarts)
    n_unfl = sum(not s.flagged and (s.band == 1 or dual) for s in sim.slip_log)
    return [
        f"    unflagged slips: {n_unfl} simulated; detected {det}, missed {missed}, "
        f"on satellites below the {mask_deg:g}° mask {low}",
        f"    restarts by Doppler/geometry-free/innovation tests without a slip: {false} "
        f"(of {len(restarts)})",
    ]


def report(label: str, sc: DriveScenario, t, r, mode, antenna: bool, t_after: float) -> list[str]:  # noqa: ANN001
    e = enu_errors(sc, t, r, antenna)
    h, u = np.hypot(e[:, 0], e[:, 1]), e[:, 2]
    fixed = np.asarray(mode) == MODE_FIX
    lines = [
        f"  {label}: {len(t)} rows; hRMS {rms(h) * 1e3:8.1f} mm  vRMS {rms(u) * 1e3:8.1f} mm  "
        f"max 3D {np.max(np.linalg.norm(e, axis=1)) * 1e3:8.1f} mm"
    ]
    if fixed.any():
        e3 = np.linalg.norm(e[fixed], axis=1)
        after = np.flatnonzero(fixed & (t >= t_after - 1e-6))
        refix = f"{t[after[0]] - t_after:.0f} s" if after.size else "never"
        lines.append(
            f"    fixed {int(fixed.sum())}: hRMS {rms(h[fixed]) * 1e3:.1f} mm, vRMS "
            f"{rms(u[fixed]) * 1e3:.1f} mm; wrong fixes (> {WRONG_FIX_M * 100:.0f} cm) "
            f"{int(np.sum(e3 > WRONG_FIX_M))}; first fix after the outage {refix}"
        )
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="rtk,dgps,lc-rtk")
    ap.add_argument("--duration", type=float, default=600.0, help="s (blocks of 300 s)")
    ap.add_argument("--frequencies", default="l1", choices=("l1", "l1+l2"))
    ap.add_argument("--seed", type=int, default=4, help="GNSS seed (the base's: + 1000)")
    a = ap.parse_args()
    variants = [v for v in a.variants.split(",") if v]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        ap.error(f"unknown variants {unknown} (choose from {', '.join(VARIANTS)})")
    dual = a.frequencies == "l1+l2"
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        t0 = time.perf_counter()
        sc = rtk_drive(a.duration, folder, second_frequency=dual, gnss_seed=a.seed)
        sim = sc.sim
        dark = np.flatnonzero(~sim.tracked.any(axis=1))
        t_after = float(sim.t_gps_s[dark[-1] + 1]) if dark.size else float(sim.t_gps_s[0])
        base_km = np.linalg.norm(sc.base_r_e - sim.r_ea_e[0]) / 1e3
        n_fl = sum(s.flagged for s in sim.slip_log)
        print(
            f"== rtk_drive: {sc.trajectory.duration_s:.0f} s, {sim.n_epochs} epochs, base "
            f"{base_km:.1f} km from the start, outage of {dark.size} epochs (GNSS back "
            f"{t_after - sim.t_gps_s[0]:.0f} s after the first epoch), "
            f"{len(sim.slip_log)} slips ({n_fl} flagged), {a.frequencies}; simulated in "
            f"{time.perf_counter() - t0:.1f} s"
        )
        opt = sc.run_options(**{"output.format": ("csv",), "rtk.frequencies": a.frequencies})
        for v in variants:
            mode, method, diff = VARIANTS[v]
            t1 = time.perf_counter()
            c = opt.with_({"filter.mode": mode, "filter.method": method,
                           "gnss.differential": diff})  # fmt: skip
            if mode in ("dgps", "rtk"):
                rr = run_rtk_files(c.gnss.obs, c.gnss.base_obs, list(c.gnss.nav), c)
                res = rr.result
                ok = res.valid
                lines = report(v, sc, res.t_gps_s[ok], res.r_ea_e[ok], res.mode[ok], True, t_after)
                n_gnss = int(np.count_nonzero(sim.tracked.any(axis=1)))
                fixed = int(np.count_nonzero(res.mode == MODE_FIX))
                if mode == "rtk":
                    lines.insert(
                        1, f"    fix rate {fixed} of {n_gnss} epochs with GNSS "
                        f"({100.0 * fixed / n_gnss:.1f} %)",
                    )  # fmt: skip
                    lines += slip_lines(sc, res.slip_log, c.gnss.elevation_mask_deg, dual)
            else:
                try:
                    rr = run(c, folder / f"{v}.csv", progress=False)
                except Exception as exc:  # noqa: BLE001 - a variant not available yet
                    print(f"  {v}: not run: {exc}")
                    continue
                sol = rr.solution
                modes = np.asarray(sol.mode)
                lines = report(v, sc, sol.t_gps_s, sol.r_eb_e, modes, False, t_after)
                lines += [f"    {ln.strip()}" for ln in rr.lines if ln.startswith("lc fixes")]
                out = ~np.isin(modes, ("ins",))
                e = enu_errors(sc, sol.t_gps_s[out], sol.r_eb_e[out], False)
                lines.append(
                    f"    rows updated by GNSS ({int(out.sum())}): hRMS "
                    f"{rms(np.hypot(e[:, 0], e[:, 1])) * 1e3:.1f} mm, vRMS "
                    f"{rms(e[:, 2]) * 1e3:.1f} mm"
                )
            print("\n".join(lines))
            print(f"    ({time.perf_counter() - t1:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
