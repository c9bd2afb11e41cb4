"""Figures of the still detector (:mod:`tightnav.ins.still`) on real and simulated data.

Prints, at the default options, the detector's recall (share of truly still samples detected)
and precision (share of detections that are truly still) on

- the rtklibexplorer car (``../shared/data/rtklibexplorer-drive``): reference "still" = RTK
  speed below 0.05 m/s (the .pos Doppler velocities moved 0.13 s earlier, their lag behind the
  positions, 3-epoch running median), cross-checked with the speed of positions differenced
  over 1 s; the stops found in the reference are listed;
- the static VN-310 (``../shared/data/vn310-reachm2-static``): share detected;
- the hand-placed Xsens of imu_tk (``../shared/data/imu-tk-xsens``): still intervals found;
- a simulated drive (:func:`tightnav.sim.scenario.mems_drive`, presets ``industrial-mems`` and
  ``consumer-mems``) with stops, slow constant-speed segments and slow turns at 0.5-1.5 m/s:
  IMU only, IMU with the simulated SPP speed, and with a walking-like bounce added to the
  moving samples;
- the time of one :func:`~tightnav.ins.still.is_still` call on a 1 s window at 100 Hz.

``--adis`` adds the 2.8 h static ADIS16405 record (about 20 s). Run from the repository root::

    PYTHONPATH=src python scripts/still_eval.py [--adis]
"""

from __future__ import annotations

import argparse
import math
import timeit
from pathlib import Path

import numpy as np

from tightnav.imu.data import ImuData
from tightnav.ins.still import StillOptions, is_still, still_mask, still_statistics
from tightnav.sim.scenario import with_bounce

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


#: RTK speed below which the car is taken as still (m/s), and the .pos velocity lag (s).
CAR_STILL_MPS = 0.05
POS_VELOCITY_LAG_S = 0.13


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end exclusive) of the runs of True in ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def _score(det: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    tp = int(np.count_nonzero(det & ref))
    return tp / max(int(ref.sum()), 1), tp / max(int(det.sum()), 1)


def car_reference(sol: object, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference speed at the IMU times ``t`` (NaN outside the RTK span): the .pos velocity
    norm, moved ``POS_VELOCITY_LAG_S`` earlier, 3-epoch running median; and the speed of
    positions differenced over +-2 epochs (1 s at 4 Hz)."""
    ts = sol.t_gps_s  # type: ignore[attr-defined]
    spd = np.linalg.norm(sol.v_eb_e, axis=1)  # type: ignore[attr-defined]
    med = np.median(np.stack([np.r_[spd[0], spd[:-1]], spd, np.r_[spd[1:], spd[-1]]]), axis=0)
    v_ref = np.interp(t, ts - POS_VELOCITY_LAG_S, med, left=np.nan, right=np.nan)
    r = sol.r_eb_e  # type: ignore[attr-defined]
    dp = np.full(len(ts), np.nan)
    dp[2:-2] = np.linalg.norm(r[4:] - r[:-4], axis=1) / (ts[4:] - ts[:-4])
    p_ref = np.interp(t, ts, dp, left=np.nan, right=np.nan)
    return v_ref, p_ref


def load_car() -> tuple[ImuData, object]:
    from tightnav.imu.timetag import read_imu_with_timetag
    from tightnav.io.solution import read_rtklib_pos

    d = SHARED / "rtklibexplorer-drive"
    imu, _ = read_imu_with_timetag(
        d / "imu_1934.csv", d / "imu_1934.csv.tag", mounting="BRU", time_offset_s=-0.235
    )
    return imu, read_rtklib_pos(d / "gnss_1934_sf.pos")


def car() -> None:
    imu, sol = load_car()
    t = imu.t_gps_s
    v_ref, p_ref = car_reference(sol, t)
    ok = np.isfinite(v_ref)
    ref = ok & (v_ref < CAR_STILL_MPS)
    det = still_mask(imu) & ok
    print("== rtklibexplorer car (ICM-45686, 100 Hz), reference: RTK speed < 0.05 m/s")
    for a, b in _runs(ref):
        print(f"  still in the reference: {t[a] - t[0]:7.2f} .. {t[b - 1] - t[0]:7.2f} s")
    print(f"  reference still {ref.sum() / 100:.1f} s of {ok.sum() / 100:.1f} s")
    rec, prec = _score(det, ref)
    print(f"  defaults: recall {rec:.3f}, precision {prec:.4f} ({det.sum() / 100:.1f} s detected)")
    ok2 = ok & np.isfinite(p_ref)
    ref2 = ok2 & (p_ref < CAR_STILL_MPS)
    rec2, prec2 = _score(det & ok2, ref2)
    print(f"  against differenced positions: recall {rec2:.3f}, precision {prec2:.4f}")
    bad = det & ~ref
    if bad.any():
        print(
            f"  detections outside the reference: {bad.sum()} samples, reference speed there "
            f"<= {np.nanmax(v_ref[bad]):.3f} m/s"
        )
    # how near the moving windows come to the thresholds: score = max(statistic / threshold)
    s = still_statistics(imu)
    thr = StillOptions().thresholds()
    ratios = np.stack(
        [
            s.gyro_mean_radps / thr[0],
            s.angle_wander_rad / thr[1],
            s.vel_wander_mps / thr[2],
            s.f_change_mps2 / thr[3],
        ],
        axis=1,
    )
    score = ratios.max(axis=1)
    for lo, hi in ((0.1, 1.5), (1.5, np.inf)):
        mv = s.judged & (v_ref > lo) & (v_ref <= hi)
        k = int(np.argmin(np.where(mv, score, np.inf)))
        print(
            f"  moving {lo}-{hi} m/s: lowest score {score[k]:.2f} (1 = a threshold) at "
            f"{t[k] - t[0]:.1f} s, {v_ref[k]:.2f} m/s; ratios gyro/angle/vel/df "
            f"{np.round(ratios[k], 2)}"
        )
    st = s.judged & ref
    print(
        f"  still windows: median score {np.median(score[st]):.2f}, "
        f"ratios' medians {np.round(np.median(ratios[st], axis=0), 2)}"
    )
    for w in (0.5, 1.5, 2.0):
        m = still_mask(imu, StillOptions(window_s=w)) & ok
        r_, p_ = _score(m, ref)
        print(f"  window_s={w}: recall {r_:.3f}, precision {p_:.4f}")


def load_vn310() -> ImuData:
    from tightnav.imu.io import ImuMapping, read_imu_mapped

    ax = ("X", "Y", "Z")
    m = ImuMapping(
        time="GpsTow [s]",
        week_column="Time::GpsWeek",
        time_format="gps_tow",
        header=True,
        delimiter=",",
        gyro=tuple(f"IMU::UncompGyro::{c} [rad/s]" for c in ax),  # type: ignore[arg-type]
        accel=tuple(f"IMU::UncompAccel::{c} [m/s^2]" for c in ax),  # type: ignore[arg-type]
    )
    imu, _ = read_imu_mapped(SHARED / "vn310-reachm2-static" / "vn310-imu.csv", m)
    return imu


def vn310() -> None:
    imu = load_vn310()
    s = still_statistics(imu)
    m = s.is_still()
    print("== VN-310 static (50 Hz, uncompensated)")
    gaps = np.flatnonzero(imu.dt_s > 1.5 * float(np.median(imu.dt_s)))
    for k in gaps:
        print(f"  gap: {imu.dt_s[k]:.3f} s ending {imu.t_gps_s[k] - imu.t_gps_s[0]:.2f} s")
    print(
        f"  judged {s.judged.mean():.3f} of the samples; still: {m[s.judged].mean():.4f} of the "
        f"judged, {m.mean():.3f} of all"
    )
    for name in ("gyro_mean_radps", "angle_wander_rad", "vel_wander_mps", "f_change_mps2"):
        x = getattr(s, name)[s.judged]
        x = np.degrees(x) if "rad" in name else x
        unit = name.split("_")[-1].replace("rad", "deg")
        print(f"  {name}: max {x.max():.4g} ({unit})")


def xsens() -> None:
    d = SHARED / "imu-tk-xsens"
    acc = np.loadtxt(d / "xsens_acc.mat")
    gyr = np.loadtxt(d / "xsens_gyro.mat")
    t = acc[:, 0]
    # imu_tk's example: accel offset 32768 counts, ~415 counts/(m/s²), gyro ~4770 counts/(rad/s),
    # the first 50 s static (the gyro bias is taken from them)
    f = (acc[:, 1:] - 32768.0) / 415.0
    w = (gyr[:, 1:] - 32768.0) / 4770.0
    w -= w[t < t[0] + 50.0].mean(axis=0)
    imu = ImuData(t, w, f, nominal_dt_s=0.01)
    m = still_mask(imu)
    runs = _runs(m)
    dur = np.array([(b - a) * 0.01 for a, b in runs])
    print("== imu_tk Xsens, hand-placed static poses (100 Hz, 512 s)")
    print(
        f"  still intervals >= 1 s: {(dur >= 1.0).sum()} (imu_tk's example: >= 35 poses + the "
        f"initial 50 s); still share {m.mean():.3f}"
    )


def adis() -> None:
    x = np.loadtxt(SHARED / "adis16405" / "adis16405_imu1.csv.gz", delimiter=",", skiprows=1)
    imu = ImuData(x[:, 0], np.radians(x[:, 1:4]), x[:, 4:7] * 9.80665, nominal_dt_s=0.01)
    s = still_statistics(imu)
    m = s.is_still()
    print("== ADIS16405 static, 2.8 h at 100 Hz")
    print(
        f"  still: {m[s.judged].mean():.5f} of the judged samples; gyro mean (bias) up to "
        f"{math.degrees(np.nanmax(s.gyro_mean_radps)):.3f} deg/s"
    )


def sim_drive(model: str, **kw: object) -> object:
    from tightnav.sim.scenario import STOP_AND_GO_SEGMENTS, STOP_AND_GO_START, mems_drive

    return mems_drive(
        STOP_AND_GO_SEGMENTS, STOP_AND_GO_START, imu_model=model, doppler_sd_mps=0.03, **kw
    )


def sim() -> None:
    print("== simulated drive (mems_drive, 100 Hz): truth still = speed < 0.005 m/s")
    for model in ("industrial-mems", "consumer-mems"):
        sc = sim_drive(model, imu_seed=11, gnss_seed=12)
        imu = sc.imu  # type: ignore[attr-defined]
        t = imu.t_gps_s
        _, v, _, _, w = sc.trajectory.evaluate(t)  # type: ignore[attr-defined]
        spd = np.linalg.norm(v, axis=1)
        rate = np.linalg.norm(w, axis=1)
        ref = spd < 0.005
        slow = (spd > 0.4) & (spd < 1.6)
        slow_straight = slow & (rate < 1e-4)
        slow_turn = slow & (rate > math.radians(2.0))
        spp = sc.spp  # type: ignore[attr-defined]
        k = np.searchsorted(spp.t_gps_s, t, side="right") - 1  # latest epoch at or before t
        g = np.where(k >= 0, np.linalg.norm(spp.v_ea_e[np.maximum(k, 0)], axis=1), np.nan)
        print(f"  {model}:")
        for name, m in (
            ("IMU only", still_mask(imu)),
            ("IMU + SPP speed", still_mask(imu, gnss_speed_mps=g)),
            ("IMU only, 0.5 m/s² bounce", still_mask(with_bounce(imu, spd, 0.5))),
        ):
            rec, prec = _score(m, ref)
            print(
                f"    {name}: recall {rec:.3f}, precision {prec:.3f}; detected on slow "
                f"straights {m[slow_straight].mean():.3f}, slow turns {m[slow_turn].mean():.3f}"
            )


def timing() -> None:
    rng = np.random.default_rng(1)
    n = 360_000  # one hour at 100 Hz
    dt = np.full(n, 0.01)
    t = 1.4e9 + np.cumsum(dt)
    a = rng.normal(0.0, 1e-4, (n, 3))
    u = rng.normal(0.0, 1e-3, (n, 3))
    u[:, 2] -= 0.098
    te = float(t[200_000])
    reps = 20_000
    best = min(timeit.repeat(lambda: is_still(t, dt, a, u, te), number=reps, repeat=5)) / reps
    print(f"== is_still on a 1 s window at 100 Hz (1 h buffer): {best * 1e6:.1f} µs per call")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--adis", action="store_true", help="also the 2.8 h ADIS16405 record")
    args = p.parse_args()
    if SHARED.is_dir():
        car()
        vn310()
        xsens()
        if args.adis:
            adis()
    else:
        print(f"{SHARED} is absent: real-data figures skipped")
    sim()
    timing()


if __name__ == "__main__":
    main()
