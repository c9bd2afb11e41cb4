"""A real static VN-310 with an Emlid Reach M2 (../shared/data/vn310-reachm2-static): TC on
the receiver's raw RINEX (10 Hz, G+E+C) and the VN-310's uncompensated IMU (50 Hz, 33 s, the
IMU starts 18 s after the first GNSS epoch). Static start: levelled at once, the heading
unknown (gyro biases up to ~370 °/h: no gyrocompassing) and said so; the moving alignment is a
one-line error. Measured (this test, -s): SPP spread 0.466 m and velocity RMS 0.038 m/s over the
IMU span; TC 0.244 m / 0.010 m/s; TC+ZUPT 0.231 m / 0.003 m/s; TC-MLS+ZUPT 0.161 m."""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from tightnav.errors import DataError
from tightnav.frames import C_e_enu, ecef_to_geodetic
from tightnav.fusion.engine import initial_state_from_spp, run_tc
from tightnav.gnss.spp import SppOptions, run_spp_files
from tightnav.imu.io import ImuMapping, read_imu_mapped
from tightnav.options import Options

pytestmark = pytest.mark.shared


@cache
def _data(d: Path):
    m = ImuMapping(
        header=True,
        delimiter=",",
        time="GpsTow [s]",
        time_format="gps_tow",
        week_column="Time::GpsWeek",  # GpsWeek counts within a 1024-week cycle
        gyro=tuple(f"IMU::UncompGyro::{a} [rad/s]" for a in "XYZ"),  # type: ignore[arg-type]
        accel=tuple(f"IMU::UncompAccel::{a} [m/s^2]" for a in "XYZ"),  # type: ignore[arg-type]
    )
    imu = read_imu_mapped(d / "vn310-imu.csv", m).imu
    o = Options().with_(
        systems=("G", "E", "C"), mode="tc", alignment="auto", elevation_weighting="sin2",
        gyro_noise_psd_rad2ps=(0.2 * math.pi / 180 / 60) ** 2,
        accel_noise_psd_m2ps3=(0.05 / 60) ** 2,
        init_gyro_bias_sd_radps=math.radians(400 / 3600),
    )  # fmt: skip
    run = run_spp_files(
        d / "reach-m2-01_raw_202306291111.23O",
        [d / "reach-m2-01_raw_202306291111.nav"],
        SppOptions(observables=o.gnss),
    )
    return imu, o, run.result, run.observables, run.nav


def _spread(r: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """Horizontal RMS about the mean (m) and velocity RMS (m/s): the receiver is static."""
    m = r.mean(axis=0)
    L, lam, _ = ecef_to_geodetic(m)
    C = C_e_enu(float(L), float(lam))
    e = (r - m) @ C.T
    return float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))), float(
        np.sqrt(np.mean(np.sum(v**2, axis=1)))
    )


def test_static_tc_is_tighter_than_spp(shared_data: Path) -> None:
    imu, o, spp, gobs, nav = _data(shared_data / "vn310-reachm2-static")
    inside = spp.valid & (spp.t_gps_s > imu.t_gps_s[0]) & (spp.t_gps_s < imu.t_gps_s[-1])
    s_spp = _spread(spp.r_ea_e[inside], spp.v_ea_e[inside])
    init = initial_state_from_spp(gobs, nav, imu, o, spp=spp)
    assert not init.heading_known and "heading unknown" in init.how
    assert init.t_gps_s - float(imu.t_gps_s[0]) < 1.0  # starts with the IMU data
    out, honesty = {}, {}
    for name, kw in (("tc", {}), ("tc+zupt", {"zupt.enabled": True}),
                     ("tc-mls+zupt", {"zupt.enabled": True, "method": "mls"})):  # fmt: skip
        sol = run_tc(gobs, nav, imu, o.with_(kw), spp=spp, init=init)
        ok = sol.status == "tc"
        assert ok.mean() > 0.99 and not sol.events
        out[name] = _spread(sol.r_ea_e[ok], sol.v_eb_e[ok])
        # the reported sigmas: the position's against the spread (no surveyed point here); the
        # velocity's against its error (the truth is zero)
        L, lam, _ = ecef_to_geodetic(sol.r_ea_e[ok].mean(axis=0))
        v_enu = sol.v_eb_e[ok] @ C_e_enu(float(L), float(lam)).T
        sd_v = sol.sd_v_enu_mps[ok]
        honesty[name] = (
            float(np.median(np.hypot(sol.sd_enu_m[ok, 0], sol.sd_enu_m[ok, 1]))),
            float(
                np.mean(np.hypot(v_enu[:, 0], v_enu[:, 1]) <= 2 * np.hypot(sd_v[:, 0], sd_v[:, 1]))
            ),
            float(np.mean(np.sum((v_enu / sd_v) ** 2, axis=1))),
        )
        # static: the heading stays unknown, and the reported sigma says so
        assert np.degrees(np.median(sol.sd_rpy_rad[ok, 2])) > 20.0
    print(f"\n[figure] VN-310 static, over the IMU span: SPP spread {s_spp[0]:.3f} m, velocity "
          f"RMS {s_spp[1]:.3f} m/s; " + "; ".join(f"{k} {a:.3f} m / {b:.3f} m/s"
                                                  for k, (a, b) in out.items()))  # fmt: skip
    print("[figure] VN-310 static, reported sigmas: " + "; ".join(
        f"{k}: horizontal sd {a:.3f} m (spread {out[k][0]:.3f} m), velocity inside 2DRMS "
        f"{b:.1%}, velocity NEES {c:.2f} (3)" for k, (a, b, c) in honesty.items()))  # fmt: skip
    assert out["tc"][0] < 0.7 * s_spp[0] and out["tc"][1] < 0.5 * s_spp[1]
    # the velocity sigma contains the velocity error (it is pessimistic: NEES well below 3)
    assert all(b >= 0.95 for _, b, _ in honesty.values())
    assert out["tc+zupt"][1] < 0.2 * s_spp[1]
    assert out["tc-mls+zupt"][0] < 0.5 * s_spp[0]


def test_moving_alignment_on_a_static_log_is_a_one_line_error(shared_data: Path) -> None:
    imu, o, spp, gobs, nav = _data(shared_data / "vn310-reachm2-static")
    with pytest.raises(DataError, match="init.alignment = moving: no SPP") as exc:
        initial_state_from_spp(gobs, nav, imu, o.with_(alignment="moving"), spp=spp)
    assert "\n" not in str(exc.value) and 'alignment = "auto"' in str(exc.value)


@pytest.mark.parametrize("iono_factor", [0.0, 0.5])
def test_the_vn310_log_runs_from_a_configuration_file(
    shared_data: Path, tmp_path: Path, iono_factor: float
) -> None:
    """No Python: ``[imu] format = "vectornav"`` in a run TOML, TC + ZUPT on the Reach RINEX.
    The reported velocity sigma is compared with the velocity error (the truth is zero), the
    position sigma with the spread (no surveyed point, so the absolute error, e.g. the
    broadcast ionosphere's that ``filter.iono_residual_sd_factor`` models, is not known)."""
    from tightnav.cli import main
    from tightnav.io.solution import read_solution_csv

    d = shared_data / "vn310-reachm2-static"
    cfg = tmp_path / "vn.toml"
    cfg.write_text(
        f'[gnss]\nobs = "{d / "reach-m2-01_raw_202306291111.23O"}"\n'
        f'nav = ["{d / "reach-m2-01_raw_202306291111.nav"}"]\nsystems = ["G", "E", "C"]\n'
        f'[imu]\nfile = "{d / "vn310-imu.csv"}"\nformat = "vectornav"\n'
        "gyro_arw_deg_sqrt_h = 0.2\naccel_vrw_mps_sqrt_h = 0.05\ngyro_bias_sd_deg_h = 400.0\n"
        '[init]\nalignment = "auto"\n[filter]\nmode = "tc"\nelevation_weighting = "sin2"\n'
        f"iono_residual_sd_factor = {iono_factor}\n"
        '[zupt]\nenabled = true\n[output]\nfile = "vn_tc.csv"\n'
    )
    assert main(["run", str(cfg)]) == 0
    s = read_solution_csv(tmp_path / "vn_tc.csv")
    ok = s.mode == "tc"
    m = s.r_eb_e[ok].mean(axis=0)
    L, lam, _ = ecef_to_geodetic(m)
    C = C_e_enu(float(L), float(lam))
    e, v, sd_v = (s.r_eb_e[ok] - m) @ C.T, s.v_eb_e[ok] @ C.T, s.sd_v_enu_mps[ok]
    spread = float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))
    sd_h = float(np.median(np.hypot(s.sd_enu_m[ok, 0], s.sd_enu_m[ok, 1])))
    inside = float(np.mean(np.hypot(v[:, 0], v[:, 1]) <= 2 * np.hypot(sd_v[:, 0], sd_v[:, 1])))
    nees = float(np.mean(np.sum((v / sd_v) ** 2, axis=1)))
    print(f"\n[figure] VN-310 from a TOML (iono states {iono_factor}): {int(ok.sum())} tc rows, "
          f"horizontal spread {spread:.3f}"
          f" m against a median horizontal sd {sd_h:.3f} m; velocity inside 2DRMS {inside:.1%},"
          f" velocity NEES {nees:.2f} (3: consistent; below: pessimistic)")  # fmt: skip
    assert ok.sum() > 300 and spread < sd_h and inside >= 0.95
