"""A real car (../shared/data/rtklibexplorer-drive): LC on its RTK fixes with simulated GNSS
outages, with and without ZUPT and NHC, through ``tightnav run``'s configuration path.

The IMU (TDK ICM-45686, 100 Hz) is read with its RTKLIB time tags (−0.235 s), mounted "BRU"
with the author's residual attitude; the antenna 5 cm left of the IMU; IMU noise at the car's
vibration level (ARW 5 °/√h, VRW 0.5 m/s/√h: the datasheet's 0.23 / 0.04 leave the
standardised innovations at 2–4). Errors: horizontal distance of the antenna to the RTK fix at
the end of each outage (15 s or 60 s every 90 s from 40 s on). Measured
(``benchmarks/bench_drive_outages.py``): 15 s — LC median 9.2 m / max 23.8 m, LC+ZUPT+NHC
0.50 / 2.13 m; 60 s — LC 263 / 646 m, LC+ZUPT+NHC 5.4 / 33 m.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from tightnav.config import load_config
from tightnav.frames import C_e_enu, ecef_to_geodetic
from tightnav.fusion.engine import run_lc_fixes
from tightnav.fusion.models.position_fix import Fixes
from tightnav.imu.timetag import read_imu_with_timetag
from tightnav.io.solution import read_rtklib_pos, read_solution_csv
from tightnav.pipeline import run

pytestmark = pytest.mark.shared

CONFIG = """
[gnss]
fixes = "{d}/gnss_1934_sf.pos"
outage_s = {outage}
[imu]
file = "{d}/imu_1934.csv"
timetag = "{d}/imu_1934.csv.tag"
time_offset_s = -0.235
mounting = "BRU"
mounting_rpy_deg = [-0.29, -6.60, 5.35]
lever_arm_m = [0.0, -0.05, 0.0]
gyro_arw_deg_sqrt_h = 5.0
accel_vrw_mps_sqrt_h = 0.5
gyro_bias_psd_rad2ps3 = 4.4e-13
accel_bias_psd_m2ps5 = 4.7e-9
gyro_bias_sd_deg_h = 1800.0
accel_bias_sd_mg = 20.0
[init]
alignment = "auto"
[filter]
mode = "lc"
[zupt]
enabled = {aux}
[nhc]
enabled = {aux}
[output]
file = "{out}"
rate_hz = 4.0
"""


@cache
def _data(d: Path):
    return read_rtklib_pos(d / "gnss_1934_sf.pos")


def _config(tmp: Path, d: Path, outage: float, aux: bool):
    p = tmp / f"drive_{outage:.0f}_{aux}.toml"
    p.write_text(CONFIG.format(d=d, outage=outage, aux=str(aux).lower(), out=tmp / f"{p.stem}.csv"))
    return load_config(p)


def _end_errors(sol_csv, fixes: Fixes, mask: np.ndarray) -> np.ndarray:
    idx = np.flatnonzero(mask)
    ends = idx[np.r_[np.diff(idx) > 1, True]]
    t = sol_csv.t_gps_s
    j = np.clip(np.searchsorted(t, fixes.t_tag[ends] - 1e-6), 0, t.size - 1)
    assert np.all(np.abs(t[j] - fixes.t_tag[ends]) < 0.01)  # a row at every outage end
    L, lam, _ = ecef_to_geodetic(fixes.r_ea_e[0])
    e = (sol_csv.r_eb_e[j] - fixes.r_ea_e[ends]) @ C_e_enu(float(L), float(lam)).T
    return np.hypot(e[:, 0], e[:, 1])


@pytest.mark.slow
def test_outages_bridged_with_zupt_and_nhc(shared_data: Path, tmp_path: Path) -> None:
    d = shared_data / "rtklibexplorer-drive"
    fixes = Fixes.from_solution(_data(d))
    res = {}
    for outage in (15.0, 60.0):
        for aux in (False, True):
            cfg = _config(tmp_path, d, outage, aux)
            out = run(cfg, command="test")
            text = out.summary()
            assert "heading set from the GNSS course" in text  # static start, MEMS gyros
            assert "reset from the GNSS fix" not in text
            # the antenna's position is what the fixes are; the CSV holds the IMU's
            sol = read_solution_csv(cfg.output.file)
            assert set(np.unique(sol.mode)) <= {"lc", "ins"}
            assert np.all(np.diff(sol.t_gps_s) > 0)
            mask = cfg.gnss.outage_mask(fixes.t_tag)
            res[(outage, aux)] = _end_errors(sol, fixes, mask)
    for (outage, aux), h in res.items():
        print(f"\n[figure] drive {outage:.0f} s outages, zupt+nhc {aux}: end error median "
              f"{np.median(h):.2f} m, max {h.max():.2f} m (IMU position; n {h.size})")  # fmt: skip
    lc15, both15 = res[(15.0, False)], res[(15.0, True)]
    lc60, both60 = res[(60.0, False)], res[(60.0, True)]
    assert lc15.size == both15.size == 6
    assert np.median(both15) < 1.5 and both15.max() < 4.0
    assert np.median(both60) < 12.0 and both60.max() < 60.0
    # ZUPT and NHC are what bridges the outages: several times smaller errors
    assert np.median(both15) < 0.25 * np.median(lc15)
    assert np.median(both60) < 0.1 * np.median(lc60)


def test_datasheet_noise_is_too_small_for_a_car(shared_data: Path) -> None:
    """The innovations say so: with the IMU datasheet's noise the standardised position
    innovations are far above 1 and the integrity monitor resets the filter; with the
    vibration-level noise they are near 1 and it never resets."""
    from tightnav.options import Options

    d = shared_data / "rtklibexplorer-drive"
    C = Options().with_(mounting="BRU", mounting_rpy_deg=(-0.29, -6.60, 5.35)).imu.C_s_b
    imu = read_imu_with_timetag(
        d / "imu_1934.csv", d / "imu_1934.csv.tag", time_offset_s=-0.235, mounting=C
    ).imu
    fixes = Fixes.from_solution(_data(d))
    rms = {}
    for arw, vrw in ((0.23, 0.04), (5.0, 0.5)):
        o = Options().with_(
            lever_arm_m=(0.0, -0.05, 0.0), mode="lc", alignment="auto",
            gyro_noise_psd_rad2ps=(arw * np.pi / 180 / 60) ** 2,
            accel_noise_psd_m2ps3=(vrw / 60) ** 2,
            init_gyro_bias_sd_radps=float(np.radians(0.5)), init_accel_bias_sd_mps2=0.196,
        )  # fmt: skip
        sol = run_lc_fixes(fixes, imu, o, grid_hz=4.0)
        resets = sum("reset" in e for _, e in sol.events)
        rms[arw] = (sol.report.rms("position"), resets)
    print(f"\n[figure] drive position innovations RMS / resets: datasheet noise "
          f"{rms[0.23][0]:.2f} / {rms[0.23][1]}, vibration-level {rms[5.0][0]:.2f} / "
          f"{rms[5.0][1]}")  # fmt: skip
    assert rms[0.23][0] > 3.0 and rms[0.23][1] >= 1
    assert rms[5.0][0] < 2.0 and rms[5.0][1] == 0


EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "drive_lc_solution.toml"


def _example(tmp: Path, d: Path, **changes: str) -> Path:
    """examples/drive_lc_solution.toml with its data folder at ``d`` and its output in
    ``tmp``; ``changes``: lines ``key = value`` replaced (key at the start of a line)."""
    text = EXAMPLE.read_text().replace("../../shared/data/rtklibexplorer-drive", str(d))
    text = text.replace('file = "drive_lc_solution.csv"', f'file = "{tmp / "example.csv"}"')
    lines = text.splitlines()
    for k, v in changes.items():
        i = next(n for n, ln in enumerate(lines) if ln.split("=")[0].strip() == k)
        lines[i] = f"{k} = {v}"
    p = tmp / "example.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.mark.slow
def test_example_config_reads_the_log_through_a_mapping_and_lc_on_the_solution(
    shared_data: Path, tmp_path: Path
) -> None:
    """examples/drive_lc_solution.toml: the IMU through [imu.mapping] with rtklib-tag time, LC
    on [gnss] solution (Q = 1), 15 s outages, scored against the Q = 1 epochs. The same
    solution as the earlier keys ([gnss] fixes, [imu] timetag: the fixed time-tag layout) and
    as the Python route (read_imu_with_timetag, Fixes.from_solution, run_lc_fixes)."""
    from tightnav.evaluate import position_errors, share_inside_2drms, truth_of_quality
    from tightnav.fusion.initial import initial_state_from_fixes

    d = shared_data / "rtklibexplorer-drive"
    cfg = load_config(_example(tmp_path, d))
    assert cfg.imu.mapping is not None and cfg.imu.timetag is None
    out = run(cfg, command="test")
    text = out.summary()
    assert "quality filter Q in [1]: 2189 of 2197 epochs kept (left out Q=2: 8)" in text
    assert "time offset -0.235 s applied" in text and "reset from the GNSS fix" not in text
    sol = out.solution

    # the earlier keys: gnss.fixes + imu.timetag, the Q filter as in the example
    old = (
        EXAMPLE.read_text().split("\n[imu.mapping]")[0].replace("solution = ", "fixes = ")
        + f'timetag = "{d}/imu_1934.csv.tag"\n[init]\nalignment = "auto"\n[filter]\n'
        + 'mode = "lc"\n[zupt]\nenabled = true\n[output]\n'
        + f'file = "{tmp_path / "old.csv"}"\nrate_hz = 4.0\npoint = "antenna"\n'
    ).replace("../../shared/data/rtklibexplorer-drive", str(d))
    (tmp_path / "old.toml").write_text(old)
    sol_old = run(load_config(tmp_path / "old.toml"), command="test").solution
    np.testing.assert_array_equal(sol.t_gps_s, sol_old.t_gps_s)
    np.testing.assert_array_equal(sol.r_eb_e, sol_old.r_eb_e)
    np.testing.assert_array_equal(sol.sd_enu_m, sol_old.sd_enu_m)

    # the Python route
    imu = read_imu_with_timetag(
        d / "imu_1934.csv", d / "imu_1934.csv.tag", time_offset_s=-0.235, mounting=cfg.imu.C_s_b
    ).imu
    pos = _data(d)
    fixes = Fixes.from_solution(pos, quality=[1])
    py = run_lc_fixes(
        fixes, imu, cfg, init=initial_state_from_fixes(fixes, imu, cfg), grid_hz=4.0
    ).to_solution("antenna")
    np.testing.assert_array_equal(py.t_gps_s, sol.t_gps_s)
    np.testing.assert_allclose(py.r_eb_e, sol.r_eb_e, rtol=0, atol=1e-6)  # rotation order

    # scored: the end of each outage, and the reported 2DRMS inside the outages
    mask = cfg.gnss.outage_mask(fixes.t_tag)
    h = _end_errors(sol, fixes, mask)
    table = position_errors(sol, truth_of_quality(pos, [1], "pos"))
    share_all, n_all, nees_all = share_inside_2drms(sol, table)
    ins = sol.subset(np.asarray(sol.mode) == "ins")
    t_ins = position_errors(ins, truth_of_quality(pos, [1], "pos"))
    share_out, n_out, nees_out = share_inside_2drms(ins, t_ins)
    lc = sol.subset(np.asarray(sol.mode) == "lc")
    t_lc = position_errors(lc, truth_of_quality(pos, [1], "pos"))
    sd_h = {
        name: float(np.median(np.hypot(x.sd_enu_m[:, 0], x.sd_enu_m[:, 1])))
        for name, x in (("lc", lc), ("ins", ins))
    }
    print(
        f"\n[figure] drive example (LC on the Q=1 RTK fixes, ZUPT, 15 s outages): end errors "
        f"{np.array2string(h, precision=2)} m, median {np.median(h):.2f} m, max {h.max():.2f} m;"
        f" inside 2DRMS: outage epochs {share_out:.1%} of {n_out} (NEES {nees_out:.1f}), all "
        f"epochs {share_all:.1%} of {n_all} (NEES {nees_all:.1f}); horizontal RMS error "
        f"against the median horizontal sd: lc rows {t_lc.rms_h_m:.3f} / {sd_h['lc']:.3f} m, "
        f"outage rows {t_ins.rms_h_m:.2f} / {sd_h['ins']:.2f} m"
    )
    assert h.size == 6
    assert np.median(h) < 15.0 and h.max() < 40.0  # LC + ZUPT: of the LC-only size (9 / 24 m)
