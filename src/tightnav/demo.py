"""``tightnav demo``: the seed's comparison table on the shipped sample.

The sample is the Spirent SimGEN "rose" drive (real RINEX 3.04 of a hardware simulator, GPS and
Galileo L1/E1, 10 min at 1 Hz, no atmosphere) with its exact 10 Hz PVA truth. The demo

1. simulates an industrial-MEMS IMU at 100 Hz from the truth (:mod:`tightnav.sim`);
2. degrades the simulator's noise-free GNSS in memory, reproducibly (seed 1): 3 m white noise on
   every pseudorange, 0.05 m/s on every range rate, 20–100 m errors on 5 % of the pseudoranges,
   and a 60 s partial outage with only the 2 highest satellites;
3. runs SPP, LC-KF, TC-KF, TC-IAE and TC-MLS and prints the seed's table (max, mean and std per
   east/north/up, horizontal RMS and availability) against the truth; writes each solution CSV
   and, with matplotlib, the plots.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .constants import C_MPS

SAMPLE_DIR = Path(__file__).resolve().parent / "data" / "sample" / "spirent_rose"
NOISE_M = 3.0
RANGE_RATE_NOISE_MPS = 0.05
OUTLIER_FRACTION = 0.05
OUTLIER_RANGE_M = (20.0, 100.0)
OUTAGE_S = (300.0, 360.0)  #: seconds after the first epoch
OUTAGE_N_SATS = 2
SYSTEMS = ("G", "E")


def degrade(gobs, nav, seed: int = 1):  # noqa: ANN001, ANN201 - gnss types
    """Noise, outliers and a partial outage added to noise-free observables (a copy)."""
    from .gnss.observables import line_of_sight

    rng = np.random.default_rng(seed)
    M = gobs.sat.size
    pr = gobs.pseudorange_raw_m + rng.normal(0.0, NOISE_M, M)
    bad = rng.random(M) < OUTLIER_FRACTION
    lo, hi = OUTLIER_RANGE_M
    pr[bad] += rng.choice([-1.0, 1.0], bad.sum()) * rng.uniform(lo, hi, bad.sum())
    lam = C_MPS / gobs.freq_hz
    dop = gobs.doppler_hz + rng.normal(0.0, RANGE_RATE_NOISE_MPS, M) / lam
    # partial outage: keep the OUTAGE_N_SATS highest satellites of each epoch in the window
    keep = np.ones(M, dtype=bool)
    t0 = gobs.t_rx_gps_s[0]
    for k in range(gobs.n_epochs):
        if not OUTAGE_S[0] <= gobs.t_rx_gps_s[k] - t0 < OUTAGE_S[1]:
            continue
        sl = gobs.rows(k)
        r_rx = SAMPLE_R_APPROX_E  # the rover stays within 300 m of it: elevations to ~0.01°
        los = line_of_sight(r_rx, gobs.r_ej_e[sl])
        up = r_rx / np.linalg.norm(r_rx)
        order = np.argsort(-(los.u_as_e @ up))
        drop = order[OUTAGE_N_SATS:]
        keep[sl.start + drop] = False
    out = replace(gobs, pseudorange_raw_m=pr, doppler_hz=dop).select_rows(keep)
    return out, int(bad[keep].sum()), int((~keep).sum())


#: The rose run's centre (RINEX header approximate position), for the outage's elevations.
SAMPLE_R_APPROX_E = np.array([4157161.1260, 671329.1980, 4774767.0310])


def run_demo(out_dir: str | Path) -> str:
    """Run the comparison; returns the text to print. Writes CSVs (and PNGs) to ``out_dir``."""
    from .evaluate import format_error_table, format_motion_table, position_errors
    from .fusion import engine
    from .gnss.observables import ObservableOptions, build_observables
    from .gnss.rinex.nav import read_nav
    from .gnss.rinex.obs import read_obs
    from .gnss.spp import SppOptions, solve_spp
    from .imu.errors import filter_psds, preset
    from .io.results import solution_from_spp
    from .io.solution import read_truth, write_solution_csv
    from .options import Options
    from .sim.imu import simulate_imu
    from .sim.trajectory import trajectory_from_file

    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lo, hi = OUTLIER_RANGE_M
    lines = [
        "tightnav demo: Spirent SimGEN 'rose' drive near Stuttgart (10 min, 1 Hz, GPS + Galileo",
        "L1/E1), IMU simulated from the truth (industrial MEMS, 100 Hz); GNSS degraded:",
        f"{NOISE_M:g} m noise, {OUTLIER_FRACTION:.0%} outliers of {lo:g}–{hi:g} m, only "
        f"{OUTAGE_N_SATS} satellites from {OUTAGE_S[0]:g} to {OUTAGE_S[1]:g} s.",
    ]
    truth_path = SAMPLE_DIR / "Rover-dynamic_PVA_Spirent.csv"
    truth = read_truth(truth_path)
    model = preset("industrial-mems")
    imu = simulate_imu(trajectory_from_file(truth_path), model, seed=2, rate_hz=100.0)
    nav = read_nav([SAMPLE_DIR / "RINEX_GN_Spirent.23N", SAMPLE_DIR / "RINEX_EN_Spirent.23L"])
    obs = read_obs(SAMPLE_DIR / "rover.obs")
    oo = ObservableOptions(systems=SYSTEMS, iono="off", tropo="off")
    gobs, n_out, n_drop = degrade(build_observables(obs, nav, oo), nav)
    lines.append(
        f"  {n_out} pseudoranges with outliers, {n_drop} measurements removed by the outage"
    )
    spp = solve_spp(gobs, nav, SppOptions(observables=oo, pseudorange_sd_m=NOISE_M))
    psd = filter_psds(model)
    cfg = Options(gnss=oo).with_(
        gyro_noise_psd_rad2ps=float(np.mean(psd["gyro_noise_psd_rad2ps"])),
        accel_noise_psd_m2ps3=float(np.mean(psd["accel_noise_psd_m2ps3"])),
        gyro_bias_psd_rad2ps3=float(np.mean(psd["gyro_bias_psd_rad2ps3"])),
        accel_bias_psd_m2ps5=float(np.mean(psd["accel_bias_psd_m2ps5"])),
        init_gyro_bias_sd_radps=float(np.radians(100.0 / 3600.0)),
        init_accel_bias_sd_mps2=5e-3 * 9.80665,
        pseudorange_sd_m=NOISE_M,
        range_rate_sd_mps=0.1,
        elevation_weighting="equal",
        alignment="moving",
    )
    init = engine.initial_state_from_spp(gobs, nav, imu, cfg, spp=spp)
    sols = {"spp": solution_from_spp(spp)}
    fsols = {}  # the filters' TcSolutions (innovation summaries)
    runs: list[tuple[str, str, str]] = [
        ("lc-kf", "lc", "kf"),
        ("tc-kf", "tc", "kf"),
        ("tc-iae", "tc", "iae"),
        ("tc-mls", "tc", "mls"),
    ]
    for label, mode, method in runs:
        c = cfg.with_(method=method)
        if mode == "lc":
            fs = engine.run_lc(gobs, nav, imu, c, init=init, spp=spp)
        else:
            fs = engine.run_tc(gobs, nav, imu, c, init=init)
        sols[label] = fs.to_solution()
        fsols[label] = fs
    span = (float(gobs.t_rx_gps_s[0]), float(gobs.t_rx_gps_s[-1]))
    tables = {k: position_errors(s, truth, span_s=span) for k, s in sols.items()}
    for k, s in sols.items():
        write_solution_csv(out / f"demo_{k}.csv", s)
    lines += [
        "",
        "errors in metres, east/north/up against the truth; max = largest |error|; "
        "hRMS = horizontal RMS; avail% = epochs with a solution",
        format_error_table(tables),
        "",
        "velocity (m/s) and attitude (deg; the filters) RMS errors against the truth:",
        format_motion_table(tables),
        "",
        "standardised pseudorange/position innovations (RMS over the run; 1 = consistent; "
        "the outliers raise it), rows down-weighted / rejected by the robust weighting:",
    ]
    for k, fs in fsols.items():
        v = fs.innov_rms_pr[np.isfinite(fs.innov_rms_pr)]
        rms = float(np.sqrt(np.mean(v**2))) if v.size else float("nan")
        med = float(np.median(v)) if v.size else float("nan")
        lines.append(
            f"  {k:<7} RMS {rms:6.2f}  median {med:5.2f}  "
            f"down-weighted {int(fs.num_downweighted.sum()):5d}  "
            f"rejected {int(fs.num_rejected.sum()):5d}"
        )
    from .errors import ConfigError

    try:
        from .plots import plot_errors, plot_innovations, plot_satellites, plot_trajectory

        plot_trajectory(out / "demo_trajectory.png", {"truth": truth, **sols})
        plot_errors(out / "demo_errors.png", tables)
        plot_satellites(out / "demo_satellites.png", sols)
        plot_innovations(out / "demo_innovations.png", fsols)
        lines.append(
            f"plots: {out}/demo_trajectory.png, demo_errors.png, demo_satellites.png, "
            "demo_innovations.png"
        )
    except ConfigError as exc:  # matplotlib missing: the table is the main result
        lines.append(f"(no plots: {exc})")
    lines.append(f"solutions written to {out}/demo_*.csv; {time.perf_counter() - t_start:.1f} s")
    return "\n".join(lines)
