"""The ``tightnav`` command: normal runs on the shipped sample, and bad input ending in a
one-line message with exit code 2 — never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tightnav.cli import SAMPLE_DIR, main
from tightnav.io.solution import read_rtklib_pos, read_solution_csv

OBS = SAMPLE_DIR / "rover.obs"
NAV_G = SAMPLE_DIR / "RINEX_GN_Spirent.23N"
NAV_E = SAMPLE_DIR / "RINEX_EN_Spirent.23L"
TRUTH = SAMPLE_DIR / "Rover-dynamic_PVA_Spirent.csv"


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_spp_then_evaluate(tmp_path: Path, capsys) -> None:
    sol = tmp_path / "sol.csv"
    code, out, _ = _run(
        [
            "spp",
            str(OBS),
            str(NAV_G),
            str(NAV_E),
            "--out",
            str(sol),
            "--systems",
            "G,E",
            "--iono",
            "off",
            "--tropo",
            "off",
        ],
        capsys,
    )
    assert code == 0
    assert "601 epochs read" in out and f"wrote 601 epochs to {sol}" in out
    s = read_solution_csv(sol)
    assert len(s) == 601 and set(s.mode) == {"spp"}
    assert {"clock_m", "clock_drift_mps", "isb_E_m", "pdop", "status"} <= set(s.extra)
    header = [ln for ln in sol.read_text().splitlines() if not ln.startswith("#")][0]
    assert header.startswith(
        "gps_week,gps_tow_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,lat_deg,lon_deg,height_m,num_sats,mode"
    )
    assert "# input.rover.obs: sha256=" in sol.read_text()
    js = tmp_path / "err.json"
    code, out, _ = _run(["evaluate", str(sol), "--truth", str(TRUTH), "--json", str(js)], capsys)
    assert code == 0
    assert "hRMS" in out and "sol.csv" in out
    import json

    d = json.loads(js.read_text())
    assert d["n_evaluated"] == 601
    assert d["rms_h_m"] < 0.002


def test_spp_formats_pos_read_back_by_evaluate(tmp_path: Path, capsys) -> None:
    """``--format csv,pos,nmea,kml``: every file written; ``evaluate`` reads the .pos back and
    finds the CSV's positions (to the .pos's printed 0.1 mm), with the same epochs."""
    sol = tmp_path / "sol.csv"
    argv = ["spp", str(OBS), str(NAV_G), str(NAV_E), "--out", str(sol), "--systems", "G,E"]
    code, out, _ = _run([*argv, "--format", "csv,pos,nmea,kml"], capsys)
    assert code == 0
    for suffix in (".csv", ".pos", ".nmea", ".kml"):
        assert sol.with_suffix(suffix).stat().st_size > 0, suffix
        assert str(sol.with_suffix(suffix)) in out
    # SPP's formal position covariance reaches the .pos as RTKLIB's signed-root off-diagonals
    s_csv = read_solution_csv(sol)
    s_pos = read_rtklib_pos(sol.with_suffix(".pos"))
    for key in ("cov_ne_m2", "cov_eu_m2", "cov_un_m2"):
        assert np.abs(s_csv.extra[key]).max() > 0.01, key
        np.testing.assert_allclose(s_pos.extra[key], s_csv.extra[key], rtol=0, atol=1e-4)
    js = tmp_path / "back.json"
    pos = str(sol.with_suffix(".pos"))
    assert main(["evaluate", pos, "--truth", str(sol), "--json", str(js)]) == 0
    import json

    d = json.loads(js.read_text())
    assert d["n_evaluated"] == len(read_solution_csv(sol)) == 601
    assert d["rms_h_m"] < 1e-4 and d["rms_v_m"] < 1e-4
    # and against the Spirent truth, the .pos scores as the CSV does
    assert main(["evaluate", pos, "--truth", str(TRUTH), "--json", str(js)]) == 0
    via_pos = json.loads(js.read_text())["rms_h_m"]
    assert main(["evaluate", str(sol), "--truth", str(TRUTH), "--json", str(js)]) == 0
    assert abs(via_pos - json.loads(js.read_text())["rms_h_m"]) < 1e-4
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--format", "csv,shp"])
    assert exc.value.code == 2 and "unknown format 'shp'" in capsys.readouterr().err
    # an output format that would overwrite an input is refused before anything is written
    obs_copy = tmp_path / "rover.pos"
    obs_copy.write_bytes(OBS.read_bytes())
    out2 = tmp_path / "rover.csv"
    code, _, err = _run(
        ["spp", str(obs_copy), str(NAV_G), "--out", str(out2), "--format", "csv,pos"], capsys
    )
    assert code == 2 and "--format pos" in err and "input obs" in err and not out2.exists()


def test_evaluate_fixed_point(tmp_path: Path, capsys) -> None:
    sol = tmp_path / "sol.csv"
    assert main(["spp", str(OBS), str(NAV_G), "--out", str(sol), "--systems", "G"]) == 0
    capsys.readouterr()
    code, out, _ = _run(["evaluate", str(sol), "--truth-llh", "48.78,9.18,320"], capsys)
    assert code == 0 and "avail" in out


def test_demo_prints_the_error_table(tmp_path: Path, capsys) -> None:
    """The demo's comparison: TC beats SPP on the degraded sample, and the robust variants
    beat the classic KF under the injected outliers (the seed's conclusion)."""
    code, out, _ = _run(["demo", "--out-dir", str(tmp_path)], capsys)
    assert code == 0
    lines = out.splitlines()
    pos = lines[next(i for i, ln in enumerate(lines) if ln.startswith("solution")) + 1 :]
    pos = pos[: next(i for i, ln in enumerate(pos) if not ln.strip())]  # the position table
    rows = {ln.split()[0]: ln.split() for ln in pos}
    hrms = {k: float(v[10]) for k, v in rows.items()}
    hmax = {k: max(float(v[1]), float(v[2])) for k, v in rows.items()}
    assert {"spp", "tc-kf", "tc-iae", "tc-mls"} <= set(hrms)
    assert hrms["tc-kf"] < hrms["spp"]
    assert hrms["tc-mls"] < 0.6 * hrms["spp"] and hrms["tc-iae"] < 0.6 * hrms["spp"]
    assert hmax["tc-mls"] < hmax["tc-kf"] and hmax["tc-iae"] < hmax["tc-kf"]
    assert float(rows["tc-mls"][14]) > 99.0  # availability through the partial outage
    assert (tmp_path / "demo_tc-mls.csv").exists()
    # the attitude of the filters against the Spirent truth (roll, pitch within 0.2°)
    motion = lines[next(i for i, ln in enumerate(lines) if "rms-roll" in ln) :]
    att = {ln.split()[0]: ln.split() for ln in motion[1:6]}
    assert att["spp"][5] == "-" and all(float(att[k][5]) < 0.2 for k in ("tc-iae", "tc-mls"))


def _assert_clean_error(code: int, err: str, *needles: str) -> None:
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("tightnav: error: ")
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]


def test_missing_file(tmp_path: Path, capsys) -> None:
    code, _, err = _run(["spp", str(tmp_path / "nope.obs"), str(NAV_G), "--out", "x.csv"], capsys)
    _assert_clean_error(code, err, "nope.obs", "not found")


def test_iono_free_on_single_frequency_data(tmp_path: Path, capsys) -> None:
    """``--iono iono-free`` on the L1-only sample: one line saying why, not an empty file."""
    argv = ["spp", str(OBS), str(NAV_G), "--iono", "iono-free", "--out", str(tmp_path / "x.csv")]
    code, _, err = _run(argv, capsys)
    _assert_clean_error(code, err, "rover.obs", "two frequencies", "C2W")
    assert not (tmp_path / "x.csv").exists()


def test_wrong_file_type(tmp_path: Path, capsys) -> None:
    """A navigation file given as the observation file, and the other way round."""
    code, _, err = _run(["spp", str(NAV_G), str(NAV_G), "--out", str(tmp_path / "x.csv")], capsys)
    _assert_clean_error(code, err, "RINEX_GN_Spirent.23N")
    code, _, err = _run(["spp", str(OBS), str(OBS), "--out", str(tmp_path / "x.csv")], capsys)
    _assert_clean_error(code, err, "rover.obs")


def test_binary_garbage_file(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "garbage.obs"
    bad.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    code, _, err = _run(["spp", str(bad), str(NAV_G), "--out", str(tmp_path / "x.csv")], capsys)
    _assert_clean_error(code, err, "garbage.obs")


def test_truncated_observation_file_is_reported(tmp_path: Path, capsys) -> None:
    """A file cut in the middle of an epoch: the partial epoch is dropped and said so."""
    text = OBS.read_text()
    cut = tmp_path / "cut.obs"
    cut.write_text(text[: len(text) // 2 + 37])
    sol = tmp_path / "sol.csv"
    code, out, _ = _run(["spp", str(cut), str(NAV_G), "--systems", "G", "--out", str(sol)], capsys)
    assert code == 0
    assert "truncated" in out
    assert 280 < len(read_solution_csv(sol)) < 310


def test_garbage_line_in_observation_file(tmp_path: Path, capsys) -> None:
    lines = OBS.read_text().splitlines(keepends=True)
    i = next(k for k, ln in enumerate(lines) if ln.startswith("G14")) + 200
    while not lines[i].startswith("G"):
        i += 1
    lines[i] = lines[i][:3] + "  this is not a number at all!!" + lines[i][34:]
    bad = tmp_path / "bad.obs"
    bad.write_text("".join(lines))
    sol = tmp_path / "sol.csv"
    code, out, _ = _run(["spp", str(bad), str(NAV_G), "--systems", "G", "--out", str(sol)], capsys)
    assert code == 0
    assert f"line {i + 1}" in out or f":{i + 1}" in out  # the skip names the line
    assert len(read_solution_csv(sol)) >= 600


def test_truncated_nav_file(tmp_path: Path, capsys) -> None:
    text = NAV_G.read_text()
    cut = tmp_path / "cut.23N"
    cut.write_text(text[: int(len(text) * 0.6)])
    sol = tmp_path / "sol.csv"
    code, out, err = _run(["spp", str(OBS), str(cut), "--systems", "G", "--out", str(sol)], capsys)
    assert "Traceback" not in err
    if code == 0:
        assert "skipped" in out or "warning" in out
    else:
        _assert_clean_error(code, err, "cut.23N")


def test_bad_options(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["spp", str(OBS), str(NAV_G), "--out", "x.csv", "--systems", "G,X"])
    assert exc.value.code == 2
    assert "unknown system" in capsys.readouterr().err
    code, _, err = _run(["evaluate", str(OBS)], capsys)
    _assert_clean_error(code, err, "--truth")


def test_unwritable_output(tmp_path: Path, capsys) -> None:
    # missing folders are created (test_outputs_into_new_folders_and_onto_devices); a folder
    # that cannot be created (a file is in the way) is a clean error naming the output
    (tmp_path / "no").write_text("a file, not a folder")
    out = tmp_path / "no" / "such" / "dir" / "sol.csv"
    code, _, err = _run(["spp", str(OBS), str(NAV_G), "--systems", "G", "--out", str(out)], capsys)
    _assert_clean_error(code, err, "sol.csv", "cannot create the folder")


def test_console_script_help() -> None:
    """`python -m tightnav.cli --help` works and lists the commands (help text stays true)."""
    r = subprocess.run(
        [sys.executable, "-m", "tightnav.cli", "--help"], capture_output=True, text=True, check=True
    )
    for cmd in ("spp", "evaluate", "demo"):
        assert cmd in r.stdout


def _static_imu_file(path: Path, lat_deg: float, lon_deg: float, rpy_deg, seconds: float = 120.0):
    """Error-free IMU of a body at rest (gravity and Earth rate exactly, FRD body axes)."""
    from tightnav.earth import OMEGA_IE_E, gravity_ecef
    from tightnav.frames import C_e_n, geodetic_to_ecef
    from tightnav.imu.data import ImuData
    from tightnav.imu.io import write_imu_csv
    from tightnav.rotation import euler321_to_dcm

    L, lam = np.radians(lat_deg), np.radians(lon_deg)
    r = geodetic_to_ecef(L, lam, 100.0)
    C_b_e = C_e_n(L, lam).T @ euler321_to_dcm(*np.radians(rpy_deg))
    f_b = C_b_e.T @ (-gravity_ecef(r))
    w_b = C_b_e.T @ OMEGA_IE_E
    t = 1357639200.0 + np.arange(1, int(seconds * 100) + 1) / 100.0
    n = t.size
    imu = ImuData(t, np.tile(w_b, (n, 1)), np.tile(f_b, (n, 1)), nominal_dt_s=0.01)
    write_imu_csv(path, imu)
    return r


def test_ins_dead_reckoning_static(tmp_path: Path, capsys) -> None:
    """`tightnav ins` on an error-free static IMU: a static alignment recovers the attitude and
    the position stays put."""
    imu = tmp_path / "imu.csv"
    r0 = _static_imu_file(imu, 48.78, 9.18, (2.0, -3.0, 120.0))
    sol = tmp_path / "ins.csv"
    code, out, _ = _run(
        [
            "ins",
            str(imu),
            "--out",
            str(sol),
            "--init-llh",
            "48.78,9.18,100",
            "--align",
            "static",
            "--align-s",
            "30",
        ],
        capsys,
    )
    assert code == 0, out
    assert "yaw 120.000" in out
    s = read_solution_csv(sol)
    assert set(s.mode) == {"ins"} and len(s) == 91
    assert np.abs(s.r_eb_e - r0).max() < 1e-3
    np.testing.assert_allclose(np.degrees(s.rpy_rad[-1]), [2.0, -3.0, 120.0], atol=1e-6)


def test_outputs_into_new_folders_and_onto_devices(tmp_path: Path, capsys) -> None:
    """Missing output folders are created (``--json``, ``--plot``, ``--out``); a device target
    is written in place, and one that cannot take the data is a one-line error naming it."""
    imu = tmp_path / "imu.csv"
    _static_imu_file(imu, 48.78, 9.18, (2.0, -3.0, 120.0), seconds=20.0)
    ins = ["ins", str(imu), "--init-llh", "48.78,9.18,100", "--align", "static", "--align-s", "10"]
    code, out, err = _run([*ins, "--out", "/dev/full"], capsys)
    assert (
        code == 2 and err == "tightnav: error: /dev/full: cannot write: No space left on device\n"
    )
    code, out, _ = _run([*ins, "--out", "/dev/null"], capsys)
    assert code == 0 and "wrote 11 epochs to /dev/null" in out
    sol = tmp_path / "a" / "b" / "ins.csv"
    code, out, _ = _run([*ins, "--out", str(sol)], capsys)
    assert code == 0 and len(read_solution_csv(sol)) == 11
    js = tmp_path / "nodir" / "x.json"
    code, out, err = _run(
        ["evaluate", str(sol), "--truth-llh", "48.78,9.18,100", "--json", str(js)], capsys
    )
    assert code == 0 and json.loads(js.read_text())["n_evaluated"] == 11, err
    aj = tmp_path / "allan" / "x.json"
    code, out, err = _run(["allan", str(imu), "--json", str(aj)], capsys)
    assert code == 0 and json.loads(aj.read_text())["n_samples"] == 2000, err


def test_ins_given_state_and_errors(tmp_path: Path, capsys) -> None:
    imu = tmp_path / "imu.csv"
    _static_imu_file(imu, 30.0, 95.0, (0.0, 0.0, 0.0), seconds=20.0)
    sol = tmp_path / "ins.csv"
    code, _, _ = _run(
        [
            "ins",
            str(imu),
            "--out",
            str(sol),
            "--init-llh",
            "30,95,100",
            "--init-att-deg",
            "0,0,0",
            "--out-rate-hz",
            "0",
        ],
        capsys,
    )
    assert code == 0
    assert len(read_solution_csv(sol)) == 2001  # the initial state and every sample
    code, _, err = _run(["ins", str(imu), "--out", str(sol), "--init-att-deg", "0,0,0"], capsys)
    _assert_clean_error(code, err, "--init-llh")
    code, _, err = _run(["ins", str(imu), "--out", str(sol), "--init-llh", "30,95,100"], capsys)
    _assert_clean_error(code, err, "--init-att-deg")
    code, _, err = _run(
        [
            "ins",
            str(imu),
            "--out",
            str(sol),
            "--init-llh",
            "30,95,100",
            "--init-att-deg",
            "0,0,0",
            "--init-tow",
            "1.0",
        ],
        capsys,
    )
    _assert_clean_error(code, err, "outside the IMU data")


def test_allan_command(tmp_path: Path, capsys) -> None:
    """`tightnav allan` on white noise of known density: the table, JSON and plot."""
    import json

    from tightnav.imu.data import ImuData
    from tightnav.imu.io import write_imu_csv

    rng = np.random.default_rng(5)
    n, rate = 200_000, 100.0
    arw_deg_sqrt_h = 0.5  # N (rad/√s) = ARW·π/180/60; per-sample sd = N·√rate
    sd = arw_deg_sqrt_h * np.pi / 180 / 60 * np.sqrt(rate)
    t = 1357639200.0 + np.arange(1, n + 1) / rate
    w = rng.normal(0.0, sd, (n, 3))
    f = rng.normal(0.0, 1e-3, (n, 3)) + [0.0, 0.0, -9.8]
    path = tmp_path / "imu.csv"
    write_imu_csv(path, ImuData(t, w, f, nominal_dt_s=1 / rate), digits=12)
    js = tmp_path / "allan.json"
    code, out, _ = _run(["allan", str(path), "--json", str(js)], capsys)
    assert code == 0
    assert "Random Walk" in out and "Bias Instability" in out
    d = json.loads(js.read_text())
    arw = [d["axes"][f"gyro_{ax}"]["arw_deg_sqrt_h"] for ax in ("x", "y", "z")]
    np.testing.assert_allclose(arw, arw_deg_sqrt_h, rtol=0.1)


def _example(folder: Path) -> Path:
    """`tightnav example simulate-drive --out folder`: the shipped example set, written where
    it is used (its paths to the shipped sample made absolute)."""
    assert main(["example", "simulate-drive", "--out", str(folder)]) == 0
    return folder


def test_simulate_example_then_spp_and_ins(tmp_path: Path, capsys) -> None:
    """The shipped example simulation: its files feed `spp` and `ins` back, with errors
    consistent with what was put in."""
    ex = _example(tmp_path / "ex")
    capsys.readouterr()
    code, out, _ = _run(
        ["simulate", str(ex / "simulate_drive.toml"), "--out", str(tmp_path)], capsys
    )
    assert code == 0, out
    for name in ("truth.csv", "imu.csv", "gnss.obs"):
        assert (tmp_path / name).exists()
    sol = tmp_path / "spp.csv"
    navs = [str(NAV_G), str(NAV_E)]
    code, out, _ = _run(
        [
            "spp",
            str(tmp_path / "gnss.obs"),
            *navs,
            "--systems",
            "G,E",
            "--out",
            str(sol),
            "--pseudorange-sd",
            "3",
        ],
        capsys,
    )
    assert code == 0
    import json

    js = tmp_path / "e.json"
    # the antenna is 1.3 m from the IMU (truth = IMU position): metre-level SPP errors
    assert (
        main(["evaluate", str(sol), "--truth", str(tmp_path / "truth.csv"), "--json", str(js)]) == 0
    )
    d = json.loads(js.read_text())
    assert d["n_evaluated"] >= 590 and 0.5 < d["rms_h_m"] < 10.0
    truth = read_solution_csv(tmp_path / "truth.csv")
    r0 = truth.r_eb_e[0]
    att = np.degrees(truth.rpy_rad[0])
    code, out, _ = _run(
        [
            "ins",
            str(tmp_path / "imu.csv"),
            "--out",
            str(tmp_path / "ins.csv"),
            "--init-ecef",
            ",".join(map(str, r0)),
            "--init-att-deg",
            ",".join(map(str, att)),
        ],
        capsys,
    )
    assert code == 0, out
    ins = read_solution_csv(tmp_path / "ins.csv")
    # industrial-MEMS preset, free inertial for 60 s at rest from the true state: the error
    # budget 0.5·|b_a|·t² + g·|b_g,horizontal|·t³/6 + 0.5·g·(scale + misalignment)·t²
    # (2 mg per axis, 50 °/h per axis, 500 ppm, 1 mrad) is about 210 m
    t = 60.0
    b_a = np.sqrt(3) * 2e-3 * 9.80665
    b_g = np.sqrt(2) * np.radians(50.0) / 3600.0
    budget = 0.5 * b_a * t**2 + 9.81 * b_g * t**3 / 6 + 0.5 * 9.81 * (5e-4 + 2e-3) * t**2
    k = np.searchsorted(ins.t_gps_s, truth.t_gps_s[0] + t)
    err = np.linalg.norm(ins.r_eb_e[k] - r0)
    assert 0.1 * budget < err < budget


def test_calibrate_command_on_imu_tk_data(shared_data: Path, tmp_path: Path, capsys) -> None:
    """`tightnav calibrate` on imu_tk's Xsens example (raw counts, first 50 s static): the
    figures of the folder's notes (≥ 35 poses, inverse accel scale 405–425 counts/(m/s²),
    gyro ≈ 4770 counts/(rad/s))."""
    import json

    d = shared_data / "imu-tk-xsens"
    out = tmp_path / "cal.json"
    code, text, _ = _run(
        [
            "calibrate",
            str(d / "xsens_acc.mat"),
            "--gyro",
            str(d / "xsens_gyro.mat"),
            "--lat",
            "45.4",
            "--g",
            "9.81744",
            "--accel-bias-guess",
            "32768",
            "--out",
            str(out),
        ],
        capsys,
    )
    assert code == 0, text
    assert "static poses" in text
    cal = json.loads(out.read_text())
    assert cal["n_poses"] >= 35
    k_acc = cal["accel"]["scale_raw_per_mps2"]
    k_gyr = cal["gyro"]["scale_raw_per_radps"]
    assert all(405 < k < 425 for k in k_acc)
    assert all(abs(k - 4770) < 30 for k in k_gyr)


def test_run_config_tc_beats_spp(tmp_path: Path, capsys) -> None:
    """`tightnav run` with the shipped example configuration on the example simulation."""
    import json

    ex = _example(tmp_path / "examples")
    assert main(["simulate", str(ex / "simulate_drive.toml"), "--out", str(ex / "sim_out")]) == 0
    code, out, _ = _run(["run", str(ex / "run_tc.toml")], capsys)
    assert code == 0, out
    sol = ex / "sim_out" / "solution_tc.csv"
    assert sol.exists() and sol.with_suffix(".kml").exists()
    truth = ex / "sim_out" / "truth.csv"
    res = {}
    for mode, path in (("tc", sol), ("spp", tmp_path / "spp.csv")):
        if mode == "spp":
            text = (ex / "run_tc.toml").read_text().replace('mode = "tc"', 'mode = "spp"')
            text = text.replace('method = "mls"', 'method = "kf"')
            (ex / "run_spp.toml").write_text(text)
            assert main(["run", str(ex / "run_spp.toml"), "--out", str(path)]) == 0
        js = tmp_path / f"{mode}.json"
        assert main(["evaluate", str(path), "--truth", str(truth), "--json", str(js)]) == 0
        res[mode] = json.loads(js.read_text())
    # the same run in the other formats only: the .pos holds the CSV's rows
    other = tmp_path / "tc_other.csv"
    argv = ["run", str(ex / "run_tc.toml"), "--out", str(other), "--format", "pos,nmea,kml"]
    assert main(argv) == 0
    assert not other.exists() and other.with_suffix(".nmea").stat().st_size > 0
    js = tmp_path / "pos_vs_csv.json"
    assert (
        main(["evaluate", str(other.with_suffix(".pos")), "--truth", str(sol), "--json", str(js)])
        == 0
    )
    back = json.loads(js.read_text())
    assert back["n_evaluated"] == len(read_solution_csv(sol)) and back["rms_h_m"] < 1e-4
    header = [ln for ln in sol.read_text().splitlines() if not ln.startswith("#")][0].split(",")
    assert {"gyro_bias_z_deg_h", "accel_bias_x_mg"} <= set(header)
    assert not any(h.endswith(("bias_x_radps", "bias_x_mps2")) for h in header)
    capsys.readouterr()
    # TC gives the IMU position (the truth's point); SPP the antenna 1.3 m away
    assert res["tc"]["rms_h_m"] < 0.6 * res["spp"]["rms_h_m"]
    assert res["tc"]["availability"] > 0.99
    # a later start (init.start_tow_s): the filter begins at that epoch
    text = (
        (ex / "run_tc.toml")
        .read_text()
        .replace('alignment = "moving"', 'alignment = "moving"\nstart_tow_s = 36200.0')
    )
    (ex / "run_late.toml").write_text(text)
    late = tmp_path / "late.csv"
    assert main(["run", str(ex / "run_late.toml"), "--out", str(late)]) == 0
    capsys.readouterr()
    s_late = read_solution_csv(late)
    assert 36200.0 - 1e-3 <= s_late.gps_tow_s[0] < 36215.0
    assert s_late.gps_tow_s[-1] == pytest.approx(read_solution_csv(sol).gps_tow_s[-1])
    # output at the IMU rate: the epochs plus an INS-predicted row at every IMU sample
    text = (ex / "run_tc.toml").read_text().replace("rate_hz = 1.0", 'rate_hz = "imu"')
    (ex / "run_imu.toml").write_text(text.replace('format = ["csv", "kml"]', 'format = ["csv"]'))
    fast = tmp_path / "fast.csv"
    assert main(["run", str(ex / "run_imu.toml"), "--out", str(fast)]) == 0
    js = tmp_path / "fast.json"
    assert main(["evaluate", str(fast), "--truth", str(truth), "--json", str(js)]) == 0
    capsys.readouterr()
    s_fast, s_ep = read_solution_csv(fast), read_solution_csv(sol)
    dt = np.diff(s_fast.gps_tow_s)
    assert np.median(dt) == pytest.approx(0.01, abs=1e-6) and dt.min() > 0.0
    assert abs(s_fast.gps_tow_s.size - 100 * s_ep.gps_tow_s.size) < 200
    assert set(np.unique(s_fast.mode)) <= {"tc", "ins"}
    assert json.loads(js.read_text())["rms_h_m"] < 1.2 * res["tc"]["rms_h_m"]


def test_run_config_errors(tmp_path: Path, capsys) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[gnss]\nobs = "missing.obs"\nnav = ["x.nav"]\n')
    code, _, err = _run(["run", str(cfg)], capsys)
    _assert_clean_error(code, err, "gnss.obs: file not found")


def test_run_without_time_overlap(tmp_path: Path, capsys) -> None:
    """IMU and GNSS from different days: a one-line error naming both files and spans."""
    imu = tmp_path / "imu.csv"
    _static_imu_file(imu, 48.78, 9.18, (0.0, 0.0, 0.0), seconds=20.0)  # five days later
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        f'[gnss]\nobs = "{OBS}"\nnav = ["{NAV_G}"]\nsystems = ["G"]\n'
        f'[imu]\nfile = "imu.csv"\n[filter]\nmode = "tc"\n'
    )
    code, _, err = _run(["run", str(cfg)], capsys)
    _assert_clean_error(code, err, "do not overlap in time", "imu.csv", "rover.obs")


def test_ins_applies_a_calibration_file(tmp_path: Path, capsys) -> None:
    """A static IMU with a known accelerometer bias and scale error: dead reckoning drifts by
    metres without the calibration and stays put with it."""
    import json

    from tightnav.imu.calibration import CalibrationResult
    from tightnav.imu.io import read_imu, write_imu_csv

    clean = tmp_path / "clean.csv"
    r0 = _static_imu_file(clean, 48.78, 9.18, (0.0, 0.0, 30.0), seconds=30.0)
    imu, _ = read_imu(clean)
    k = np.array([1.002, 0.999, 1.001])
    b = np.array([0.05, -0.03, 0.02])  # raw = K·f + b (S = 0)
    raw = type(imu)(imu.t_gps_s, imu.omega_ib_b_radps, imu.f_ib_b_mps2 * k + b, nominal_dt_s=0.01)
    raw_path = tmp_path / "raw.csv"
    write_imu_csv(raw_path, raw)
    cal = {
        "method": "test",
        "raw_unit": "si",
        "g_mps2": 9.81,
        "n_poses": 0,
        "accel": {
            "scale_raw_per_mps2": k.tolist(),
            "misalignment_rad": np.zeros((3, 3)).tolist(),
            "bias_raw": b.tolist(),
        },
        "gyro": None,
        "static_intervals_s": [],
        "settings": {},
    }
    cal_path = tmp_path / "cal.json"
    cal_path.write_text(json.dumps(cal))
    CalibrationResult.load(cal_path)  # the file is a valid calibration
    args = ["--init-llh", "48.78,9.18,100", "--init-att-deg", "0,0,30"]
    for extra, bound in (([], None), (["--calibration", str(cal_path)], 1e-3)):
        out = tmp_path / "ins.csv"
        code, text, _ = _run(["ins", str(raw_path), "--out", str(out), *args, *extra], capsys)
        assert code == 0, text
        err = np.linalg.norm(read_solution_csv(out).r_eb_e[-1] - r0)
        if bound is None:
            assert err > 10.0  # 0.06 m/s² over 30 s
        else:
            assert "calibration" in text and err < bound


def test_run_with_plots_writes_innovations_and_no_progress_off_a_terminal(
    tmp_path: Path, capfd
) -> None:
    """`tightnav run` with ``[output] plots = true``: the innovations PNG next to the
    solution, the RMS of the standardised innovations in the summary, and — stderr not being a
    terminal here — not a byte of progress bar."""
    pytest.importorskip("matplotlib")

    ex = _example(tmp_path / "examples")
    text = (ex / "run_tc.toml").read_text()
    assert 'format = ["csv", "kml"]' in text
    (ex / "run_tc.toml").write_text(
        text.replace('format = ["csv", "kml"]', 'format = ["csv"]\nplots = true')
    )
    assert main(["simulate", str(ex / "simulate_drive.toml"), "--out", str(ex / "sim_out")]) == 0
    capfd.readouterr()
    assert main(["run", str(ex / "run_tc.toml")]) == 0
    out = capfd.readouterr()
    assert out.err == ""  # progress=True, but stderr is no terminal
    png = ex / "sim_out" / "solution_tc_innovations.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    line = next(ln for ln in out.out.splitlines() if "standardised" in ln)
    rms = float(line.split("RMS")[1].split()[0].rstrip(","))
    rr = float(line.split("range-rate/velocity")[1].split()[0])
    assert 0.8 < rr < 1.2, line  # measured 0.98
    # measured 1.00: the example's filter weights σ₀/sin(el) as the simulation's noise (with
    # the seed's rule, σ₀ = 5 m above 30°, it was 1.75: the innovations show a too-small R)
    assert 0.85 < rms < 1.2, line


# --------------------------------------------------------------------------------------------
# no command overwrites its own input; one line for every failure
# --------------------------------------------------------------------------------------------


def _inputs(tmp_path: Path) -> dict[str, Path]:
    """Copies of the sample files (a failing check must never touch the shipped ones); the
    truth as ``ref.kml``, the name of the KML beside an output ``ref.csv``."""
    import shutil

    out = {}
    for name, src, dst in (
        ("obs", OBS, OBS.name),
        ("nav", NAV_G, NAV_G.name),
        ("truth", TRUTH, "ref.kml"),
    ):
        out[name] = tmp_path / dst
        shutil.copy(src, out[name])
    out["imu"] = tmp_path / "imu.csv"
    _static_imu_file(out["imu"], 48.78, 9.18, (0.0, 0.0, 0.0), seconds=5.0)
    out["compare_obs"] = tmp_path / "sol_spp.csv"  # compare's spp solution of output sol.csv
    shutil.copy(OBS, out["compare_obs"])
    return out


def test_no_command_overwrites_its_input(tmp_path: Path, capsys) -> None:
    f = _inputs(tmp_path)
    obs, nav, truth, imu = f["obs"], f["nav"], f["truth"], f["imu"]
    cfg, cfg2 = tmp_path / "run.toml", tmp_path / "cmp.toml"
    text = (
        f'[gnss]\nobs = "{obs.name}"\nnav = ["{nav.name}"]\nsystems = ["G"]\n'
        f'[imu]\nfile = "{imu.name}"\n[filter]\nmode = "tc"\n'
        f'[output]\nfile = "out/sol.csv"\ntruth = "{truth.name}"\nformat = ["csv", "kml"]\n'
    )
    cfg.write_text(text)
    cfg2.write_text(text.replace(obs.name, f["compare_obs"].name))
    before = {p: p.read_bytes() for p in (*f.values(), cfg, cfg2)}
    ins = ["--init-llh", "48.78,9.18,100", "--init-att-deg", "0,0,0"]
    cases = [
        (["spp", str(obs), str(nav), "--out", str(nav)], "--out", "input nav"),
        (["spp", str(obs), str(nav), "--out", str(obs)], "--out", "input obs"),
        (["evaluate", str(truth), "--truth", str(truth), "--json", str(truth)], "--json", "input"),
        (["ins", str(imu), "--out", str(imu), *ins], "--out", "input imu"),
        (["allan", str(imu), "--json", str(imu)], "--json", "input imu"),
        (["calibrate", str(imu), "--lat", "48", "--out", str(imu)], "--out", "input imu"),
        (["run", str(cfg), "--out", str(cfg)], "output solution", "input config"),
        (["run", str(cfg), "--out", str(imu)], "output solution", "input imu.file"),
        # the KML beside the solution ref.csv would be the truth ref.kml
        (["run", str(cfg), "--out", str(tmp_path / "ref.csv")], "output kml", "input output.truth"),
        (["compare", str(cfg2), "--out-dir", str(tmp_path), "--variants", "spp"],
         "output spp", "input gnss.obs"),
    ]  # fmt: skip
    for argv, who, what in cases:
        code, _, err = _run(argv, capsys)
        _assert_clean_error(code, err, who, what, "refusing to overwrite")
    code, _, err = _run(["allan", str(imu), "--json", "a.out", "--plot", "a.out"], capsys)
    _assert_clean_error(code, err, "--plot", "also the output --json")
    for p, b in before.items():
        assert p.read_bytes() == b, p
    assert not (tmp_path / "out").exists() and not (tmp_path / "a.out").exists()


def test_simulate_refuses_to_overwrite_its_config(tmp_path: Path, capsys) -> None:
    """The simulation TOML named like an output of the simulation."""
    cfg = tmp_path / "imu.csv"
    text = (_example(tmp_path / "ex") / "simulate_drive.toml").read_bytes()
    cfg.write_bytes(text)
    code, _, err = _run(["simulate", str(cfg), "--out", str(tmp_path)], capsys)
    _assert_clean_error(code, err, "output.imu_file", "input config", "refusing to overwrite")
    assert cfg.read_bytes() == text


def test_failures_are_one_line(tmp_path: Path, capsys, monkeypatch) -> None:
    """An unwritable --json, an internal error, a closed pipe: one line (or none), never a
    traceback; --debug shows the traceback of an internal error."""
    import tightnav.cli as cli
    from tightnav.errors import DataError

    f = _inputs(tmp_path)
    # a missing folder is created now; one that cannot be (under a file) is the unwritable case
    bad_json = f"{f['truth']}/dir/x.json"
    code, _, err = _run(
        ["evaluate", str(f["truth"]), "--truth", str(f["truth"]), "--json", bad_json],
        capsys,
    )
    _assert_clean_error(code, err, bad_json, "cannot create the folder", "Not a directory")

    def raiser(exc: BaseException):
        def cmd(args) -> int:
            raise exc

        return cmd

    def run_with(exc: BaseException, argv=("options",)) -> tuple[int, str]:
        monkeypatch.setattr(cli, "cmd_options", raiser(exc))
        code = main(list(argv))
        return code, capsys.readouterr().err

    code, err = run_with(DataError("first line\n  second line"))
    _assert_clean_error(code, err, "first line second line")
    code, err = run_with(PermissionError(13, "Permission denied", "sol.csv"))
    _assert_clean_error(code, err, "sol.csv: Permission denied")
    code, err = run_with(ZeroDivisionError("float division by zero"))
    assert code == 3 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("tightnav: internal error: ZeroDivisionError: float division by zero")
    assert "--debug" in err
    with pytest.raises(ZeroDivisionError):
        run_with(ZeroDivisionError("x"), ("--debug", "options"))
    code, err = run_with(BrokenPipeError())
    assert code == 141 and err == ""


def test_a_closed_pipe_ends_quietly() -> None:
    """`tightnav options | head -1`: the reader stops, tightnav ends without a word."""
    p = subprocess.Popen(
        [sys.executable, "-m", "tightnav.cli", "options"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert p.stdout is not None and p.stderr is not None
    p.stdout.read(10)
    p.stdout.close()
    code = p.wait(timeout=60)
    assert p.stderr.read() == b""
    assert code in (0, 141)  # 0: everything fitted into the pipe before it closed


# ------------------------------------------------------------------ imu convert, truth quality


def test_imu_convert_presets_and_mapping(tmp_path: Path, fixtures: Path, capsys) -> None:
    from tightnav.imu.io import read_imu, read_imu_csv

    d = fixtures / "imu"
    out = tmp_path / "euroc_canonical.csv"
    code, text, _ = _run(["imu", "convert", str(d / "euroc.csv"), "--out", str(out)], capsys)
    assert code == 0 and "(rates, euroc)" in text and "wrote" in text
    ref, back = read_imu(d / "euroc.csv").imu, read_imu_csv(out).imu
    np.testing.assert_array_equal(back.t_gps_s, ref.t_gps_s)
    np.testing.assert_array_equal(back.omega_ib_b_radps, ref.omega_ib_b_radps)
    np.testing.assert_array_equal(back.f_ib_b_mps2, ref.f_ib_b_mps2)
    # a TOML's [imu]: the preset with a field changed, the mounting applied (z up -> FRD)
    csv = tmp_path / "x.csv"
    csv.write_text((d / "xsens.txt").read_text().replace("\t", ","))
    toml = tmp_path / "imu.toml"
    toml.write_text('[imu]\nformat = "xsens"\nmounting = "FLU"\n[imu.mapping]\ndelimiter = ","\n')
    out2 = tmp_path / "xsens_canonical.csv"
    code, text, _ = _run(
        ["imu", "convert", str(csv), "--config", str(toml), "--out", str(out2)], capsys
    )
    assert code == 0, text
    xs = read_imu(d / "xsens.txt", fmt="xsens").imu
    got = read_imu_csv(out2).imu
    np.testing.assert_allclose(got.f_ib_b_mps2, xs.f_ib_b_mps2 * [1, -1, -1], rtol=1e-15)
    np.testing.assert_allclose(got.omega_ib_b_radps, xs.omega_ib_b_radps * [1, -1, -1])
    assert got.f_ib_b_mps2[0, 2] < -9.8  # body z down: the specific force points up
    # --mapping fields as TOML values
    out3 = tmp_path / "kf.csv"
    argv = ["imu", "convert", str(d / "headerless_rates.txt"), "--out", str(out3),
            "--mapping", "time_format=gps_tow", "--mapping", "gps_week=2200"]  # fmt: skip
    code, text, _ = _run(argv, capsys)
    assert code == 0, text
    t = read_imu_csv(out3).imu.t_gps_s
    np.testing.assert_allclose(t - 2200 * 604800.0, 456300.0 + 0.01 * np.arange(6), atol=1e-9)


def test_imu_convert_errors_are_one_line(tmp_path: Path, fixtures: Path, capsys) -> None:
    d = fixtures / "imu"
    p = d / "headerless_rates.txt"
    code, _, err = _run(["imu", "convert", str(p), "--out", str(tmp_path / "o.csv")], capsys)
    _assert_clean_error(code, err, str(p), "not KF-GINS", "--imu-format")
    code, _, err = _run(
        ["imu", "convert", str(p), "--out", str(p), "--imu-format", "kf-gins"], capsys
    )
    _assert_clean_error(code, err, "--out")
    argv = ["imu", "convert", str(p), "--out", str(tmp_path / "o.csv"), "--mapping", "gyro=[1]"]
    code, _, err = _run(argv, capsys)
    _assert_clean_error(code, err, "imu.mapping.gyro: give three columns")
    assert not (tmp_path / "o.csv").exists()


def test_evaluate_truth_quality(fixtures: Path, capsys) -> None:
    pos = fixtures / "solution" / "dms_utc.pos"  # Q = 5, 1, 2
    code, text, _ = _run(["evaluate", str(pos), "--truth", str(pos)], capsys)
    assert code == 0 and text.splitlines()[2].split()[-1] == "3"
    argv = ["evaluate", str(pos), "--truth", str(pos), "--truth-quality", "1"]
    code, text, _ = _run(argv, capsys)
    assert code == 0 and text.splitlines()[2].split()[-1] == "1"
    code, text, _ = _run(
        ["evaluate", str(pos), "--truth", str(pos), "--truth-quality", "1,2"], capsys
    )
    assert code == 0 and text.splitlines()[2].split()[-1] == "2"
    code, _, err = _run(["evaluate", str(pos), "--truth", str(pos), "--truth-quality", "4"], capsys)
    _assert_clean_error(code, err, str(pos), "no epoch of quality Q in [4]")


# -- plausibility limits of options and flags, the sensor range, bounded output grids ----------


def _config_with(tmp_path: Path, line: str) -> Path:
    """A run configuration on the shipped sample with ``line`` (``section: key = value``)."""
    sec, kv = line.split(": ", 1)
    cfg = tmp_path / "limits.toml"
    tables = {
        "gnss": f'obs = "{OBS}"\nnav = ["{NAV_G}"]\nsystems = ["G"]\n',
        "filter": 'mode = "spp"\n',
    }
    tables[sec] = tables.get(sec, "") + kv + "\n"
    cfg.write_text("".join(f"[{s}]\n{body}" for s, body in tables.items()))
    return cfg


@pytest.mark.parametrize(
    ("line", "needles"),
    [
        ("init: static_s = 0.001", ("init.static_s", ">= 1.0 s", "0.001")),
        ("filter: pseudorange_sd_m = 1e-300", ("filter.pseudorange_sd_m", ">= 0.01 m")),
        ("filter: pseudorange_sd_m = 1e300", ("filter.pseudorange_sd_m", "<= 10000.0 m")),
        ("filter: pseudorange_sd_m = nan", ("filter.pseudorange_sd_m", "finite")),
        ("imu: lever_arm_m = [1e308, 0, 0]", ("imu.lever_arm_m", "<= 100.0 m")),
        ("imu: lever_arm_m = [1e9, 0, 0]", ("imu.lever_arm_m", "<= 100.0 m")),
        ("imu: lever_arm_m = [0, -inf, 0]", ("imu.lever_arm_m", "finite")),
        ("imu: gyro_arw_deg_sqrt_h = 1e6", ("imu.gyro_arw_deg_sqrt_h", "gyro_noise_psd_rad2ps")),
        ("imu: accel_vrw_mps_sqrt_h = 1e6", ("imu.accel_vrw_mps_sqrt_h", "<= 1.0 m²/s³")),
        ("imu: gyro_bias_sd_deg_h = 1e-300", ("imu.gyro_bias_sd_deg_h", "init_gyro_bias_sd")),
        ("imu: gyro_noise_psd_rad2ps = 1e6", ("imu.gyro_noise_psd_rad2ps", "<= 0.001")),
        ("imu: max_angular_rate_radps = 1e9", ("imu.max_angular_rate_radps", "<= 1000.0")),
        ("imu: max_specific_force_mps2 = 0", ("imu.max_specific_force_mps2", "positive")),
        ("imu: max_gap_s = 1e9", ("imu.max_gap_s", "<= 3600.0 s")),
        ("gnss: cn0_mask_dbhz = 1000", ("gnss.cn0_mask_dbhz", "<= 70.0")),
        ("output: rate_hz = 1e9", ("output.rate_hz", "<= 10000.0 Hz")),
        ("output: rate_hz = 1e-300", ("output.rate_hz", ">= 0.0001 Hz")),
        ("zupt: rate_hz = 0", ("zupt.rate_hz", "positive")),
        ("filter: propagation_interval_s = 1e-300", ("filter.propagation_interval_s",)),
        ("integrity: max_speed_mps = 1e300", ("integrity.max_speed_mps", "<= 10000.0")),
    ],
)
def test_implausible_option_values_are_one_line_errors(tmp_path: Path, capsys, line, needles):
    code, _, err = _run(["run", str(_config_with(tmp_path, line))], capsys)
    _assert_clean_error(code, err, *needles)


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["--rate", "0"], ("--rate", "positive")),
        (["--rate", "-100"], ("--rate", "positive")),
        (["--rate", "nan"], ("--rate", "finite")),
    ],
)
def test_allan_rate_flag(tmp_path: Path, capsys, argv, needles) -> None:
    imu = tmp_path / "imu.csv"
    _static_imu_file(imu, 48.78, 9.18, (0.0, 0.0, 0.0), seconds=2.0)
    code, _, err = _run(["allan", str(imu), *argv], capsys)
    _assert_clean_error(code, err, *needles)


@pytest.mark.parametrize("rows", [2, 3, 5, 10, 200])
def test_allan_on_a_few_rows(tmp_path: Path, capsys, rows: int) -> None:
    """White noise of 2-10 rows: a one-line error; 200 rows: a (rough) table."""
    from tightnav.imu.data import ImuData
    from tightnav.imu.io import write_imu_csv

    rng = np.random.default_rng(rows)
    t = 1357639200.0 + np.arange(1, rows + 1) / 100.0
    imu = tmp_path / "imu.csv"
    w, f = rng.normal(0.0, 1e-3, (rows, 3)), rng.normal(0.0, 1e-2, (rows, 3)) + [0, 0, -9.8]
    write_imu_csv(imu, ImuData(t, w, f, nominal_dt_s=0.01), digits=12)
    code, out, err = _run(["allan", str(imu)], capsys)
    if rows == 200:
        assert code == 0 and "Random Walk" in out and err == ""
    else:
        _assert_clean_error(code, err, "imu.csv", f"{rows} samples: no Allan fit", "too few")


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["--init-llh", "30,95,100", "--align", "static", "--align-s", "0"],
         ("--align-s", "positive")),
        (["--init-llh", "30,95,100", "--align", "static", "--align-s", "nan"],
         ("--align-s", "finite")),
        (["--init-att-deg", "0,0,0", "--init-llh", "nan,nan,nan"], ("--init-llh", "finite")),
        (["--init-att-deg", "0,0,0", "--init-llh", "95,0,0"], ("--init-llh", "<= 90.0 deg")),
        (["--init-att-deg", "0,0,0", "--init-llh", "0,0,1e9"], ("--init-llh", "<= 100000.0 m")),
        (["--init-att-deg", "0,0,0", "--init-ecef", "0,0,0"], ("--init-ecef", "height")),
        (["--init-att-deg", "0,0,inf", "--init-llh", "30,95,100"], ("--init-att-deg", "finite")),
        (["--init-att-deg", "0,0,0", "--init-llh", "30,95,100", "--init-vel-ned", "1e9,0,0"],
         ("--init-vel-ned", "<= 10000.0")),
        (["--init-att-deg", "0,0,0", "--init-llh", "30,95,100", "--init-tow", "-5"],
         ("--init-tow", "must not be negative")),
        (["--init-att-deg", "0,0,0", "--init-llh", "30,95,100", "--out-rate-hz", "nan"],
         ("--out-rate-hz", "finite")),
        (["--init-att-deg", "0,0,0", "--init-llh", "30,95,100", "--out-rate-hz", "1e9"],
         ("--out-rate-hz", "<= 10000.0 Hz")),
        (["--init-att-deg", "0,0,0", "--init-llh", "30,95,100", "--out-rate-hz", "500"],
         ("--out-rate-hz", "exceeds the IMU rate (100 Hz)")),
    ],
)  # fmt: skip
def test_ins_flags(tmp_path: Path, capsys, argv, needles) -> None:
    imu = tmp_path / "imu.csv"
    _static_imu_file(imu, 30.0, 95.0, (0.0, 0.0, 0.0), seconds=5.0)
    out = tmp_path / "ins.csv"
    code, _, err = _run(["ins", str(imu), "--out", str(out), *argv], capsys)
    _assert_clean_error(code, err, *needles)
    assert not out.exists()


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["--pseudorange-sd", "nan"], ("--pseudorange-sd", "finite")),
        (["--pseudorange-sd", "0"], ("--pseudorange-sd", "positive")),
        (["--elevation-mask", "inf"], ("--elevation-mask", "finite")),
        (["--elevation-mask", "90"], ("--elevation-mask", "< 90.0 deg")),
        (["--cn0-mask", "1000"], ("--cn0-mask", "<= 70.0 dB-Hz")),
    ],
)
def test_spp_flags(tmp_path: Path, capsys, argv, needles) -> None:
    out = tmp_path / "sol.csv"
    code, _, err = _run(["spp", str(OBS), str(NAV_G), "--out", str(out), *argv], capsys)
    _assert_clean_error(code, err, *needles)
    assert not out.exists()


def test_evaluate_and_calibrate_flags(tmp_path: Path, capsys) -> None:
    code, _, err = _run(["evaluate", str(TRUTH), "--truth-llh", "nan,9,300"], capsys)
    _assert_clean_error(code, err, "--truth-llh", "finite")
    imu = tmp_path / "imu.csv"
    _static_imu_file(imu, 48.78, 9.18, (0.0, 0.0, 0.0), seconds=2.0)
    cal = ["calibrate", str(imu), "--out", str(tmp_path / "cal.json")]
    for argv, needles in (
        (["--lat", "91"], ("--lat", "<= 90.0 deg")),
        (["--lat", "45", "--g", "0"], ("--g", "positive")),
        (["--lat", "45", "--height", "nan"], ("--height", "finite")),
        (["--lat", "45", "--init-static-s", "-1"], ("--init-static-s", "positive")),
        (["--lat", "45", "--accel-bias-guess", "inf"], ("--accel-bias-guess", "finite")),
    ):
        code, _, err = _run([*cal, *argv], capsys)
        _assert_clean_error(code, err, *needles)


_SHORT_DRIVE = """seed = 3
[trajectory]
rate_hz = 10.0
segments = [
    { type = "static", duration_s = 10.0 },
    { type = "accelerate", duration_s = 10.0, delta_speed_mps = 10.0 },
    { type = "turn", duration_s = 20.0, angle_deg = 90.0, bank_deg = 5.0 },
    { type = "straight", duration_s = 40.0 },
]
[trajectory.start]
lat_deg = 48.78
lon_deg = 9.18
height_m = 320.0
heading_deg = 30.0
gps_week = 2244
gps_tow_s = 36000.0
[imu]
preset = "industrial-mems"
rate_hz = 100.0
[gnss]
nav = ["NAV_G", "NAV_E"]
rate_hz = 1.0
systems = ["G", "E"]
pseudorange_sd_m = 3.0
doppler_sd_mps = 0.05
"""


@pytest.fixture(scope="module")
def short_drive(tmp_path_factory) -> Path:
    """An 80 s simulated drive (IMU increments, GNSS obs, truth) and a TC configuration."""
    d = tmp_path_factory.mktemp("drive")
    (d / "sim.toml").write_text(
        _SHORT_DRIVE.replace("NAV_G", str(NAV_G)).replace("NAV_E", str(NAV_E))
    )
    assert main(["simulate", str(d / "sim.toml"), "--out", str(d)]) == 0
    return d


def _drive_config(d: Path, imu: str, extra: str = "") -> Path:
    cfg = d / f"run_{imu}.toml"
    cfg.write_text(
        f'[gnss]\nobs = "gnss.obs"\nnav = ["{NAV_G}", "{NAV_E}"]\nsystems = ["G", "E"]\n'
        f'[imu]\nfile = "{imu}"\ngyro_arw_deg_sqrt_h = 0.15\naccel_vrw_mps_sqrt_h = 0.04\n'
        f'[init]\nalignment = "moving"\n[filter]\nmode = "tc"\n'
        f'[output]\nfile = "sol_{imu}"\nrate_hz = 1.0\n{extra}'
    )
    return cfg


def _damaged_copy(src: Path, dst: Path, edit) -> None:  # noqa: ANN001
    """``src`` with ``edit(fields, k)`` applied to the fields of every data row k."""
    out, k = [], 0
    for ln in src.read_text().splitlines():
        if ln.startswith("#") or ln.startswith("gps_week"):
            out.append(ln)
            continue
        f = ln.split(",")
        edit(f, k)
        out.append(",".join(f))
        k += 1
    dst.write_text("\n".join(out) + "\n")


def test_one_sample_beyond_the_range_does_not_move_the_run(short_drive: Path, capsys) -> None:
    """One 1e6 rad/s sample and one 1e6 m/s² sample in the simulated drive (mid-turn): both
    dropped, bridged and counted; the solution stays within 5 cm of the clean run's (it moved
    metres before: the TC filter re-converges from the pseudoranges)."""
    d = short_drive

    def spike(f: list[str], k: int) -> None:
        if k == 3000:
            f[4] = repr(1e6 * 0.01)  # dtheta_z over 10 ms
        if k == 3500:
            f[5] = repr(1e6 * 0.01)  # dvel_x

    _damaged_copy(d / "imu.csv", d / "imu_spiked.csv", spike)
    assert main(["run", str(_drive_config(d, "imu.csv"))]) == 0
    capsys.readouterr()
    code, out, _ = _run(["run", str(_drive_config(d, "imu_spiked.csv"))], capsys)
    assert code == 0, out
    assert "2 rows beyond the sensor range" in out
    clean, spiked = (
        read_solution_csv(d / "sol_imu.csv"),
        read_solution_csv(d / "sol_imu_spiked.csv"),
    )
    assert np.array_equal(clean.gps_tow_s, spiked.gps_tow_s) and len(clean) > 60
    assert np.abs(spiked.r_eb_e - clean.r_eb_e).max() < 0.05
    assert np.abs(spiked.v_eb_e - clean.v_eb_e).max() < 0.05


def test_imu_time_tags_that_jump_end_the_run(short_drive: Path, capsys) -> None:
    """Time tags jumping by 1e9 s, or the last one at 1e20 s: the IMU data end there, the run
    says so, and the output grid stops there (no giant allocation)."""
    d = short_drive
    weeks = {"jump": 1653, "far": int(1e20 / 604800.0)}  # 1653 weeks ≈ 1e9 s

    for name, w in weeks.items():

        def jump(f: list[str], k: int, w: int = w, name: str = name) -> None:
            if (name == "jump" and k >= 6000) or (name == "far" and k == 7999):
                f[0] = str(int(f[0]) + w)

        _damaged_copy(d / "imu.csv", d / f"imu_{name}.csv", jump)
        code, out, _ = _run(["run", str(_drive_config(d, f"imu_{name}.csv"))], capsys)
        assert code == 0, out
        assert "the time tags jump by" in out and "imu.max_gap_s = 60 s" in out, out
        sol = read_solution_csv(d / f"sol_imu_{name}.csv")
        last = 36000.0 + (60.0 if name == "jump" else 79.99)
        assert sol.gps_tow_s[-1] <= last + 1e-6 and len(sol) > 40


def test_output_rate_above_the_imu_rate(short_drive: Path, capsys) -> None:
    cfg = (
        _drive_config(short_drive, "imu.csv").read_text().replace("rate_hz = 1.0", "rate_hz = 1e3")
    )
    (short_drive / "fast.toml").write_text(cfg)
    code, _, err = _run(["run", str(short_drive / "fast.toml")], capsys)
    _assert_clean_error(code, err, "output.rate_hz", "1000 Hz exceeds the rate of", "(100 Hz)")


@pytest.mark.parametrize(
    ("old", "new", "needles"),
    [
        ("rate_hz = 100.0", "rate_hz = 0.0", ("imu.rate_hz", "positive")),
        ("rate_hz = 100.0", "rate_hz = 1e9", ("imu.rate_hz", "<= 10000.0 Hz")),
        ("rate_hz = 100.0", "rate_hz = nan", ("imu.rate_hz", "finite")),
        ("rate_hz = 10.0", "rate_hz = -1.0", ("trajectory.rate_hz", "positive")),
        ("rate_hz = 1.0\n", "rate_hz = 1e9\n", ("gnss.rate_hz", "<= 10000.0 Hz")),
        ("duration_s = 40.0", "duration_s = 1e12", ("segments[3].duration_s", "<= 604800.0 s")),
        ("duration_s = 40.0", "duration_s = -4.0", ("segments[3].duration_s", "negative")),
    ],
)
def test_simulate_implausible_values(tmp_path: Path, capsys, old, new, needles) -> None:
    """The simulator's rates and durations: one-line errors before anything is allocated."""
    text = _SHORT_DRIVE.replace("NAV_G", str(NAV_G)).replace("NAV_E", str(NAV_E))
    assert old in text
    (tmp_path / "sim.toml").write_text(text.replace(old, new, 1))
    code, _, err = _run(["simulate", str(tmp_path / "sim.toml"), "--out", str(tmp_path)], capsys)
    _assert_clean_error(code, err, *needles)


def test_file_names_that_are_not_utf8(tmp_path: Path, capsys) -> None:
    """A byte that is not UTF-8 in the input and output names (issue 10: a traceback): the
    command works, prints the names and writes them escaped into the provenance lines."""
    import os

    imu = tmp_path / os.fsdecode(b"imu\xff.csv")
    _static_imu_file(imu, 48.78, 9.18, (0.0, 0.0, 0.0), seconds=5.0)
    out = tmp_path / os.fsdecode(b"sol\xfe.csv")
    argv = ["ins", str(imu), "--out", str(out), "--format", "csv,pos,kml"]
    argv += ["--init-llh", "48.78,9.18,100", "--init-att-deg", "0,0,0"]
    code, text, err = _run(argv, capsys)
    assert code == 0, err
    assert "sol\\udcfe.csv" in text  # printed escaped
    head = out.read_text(encoding="utf-8").splitlines()
    assert any(ln.startswith("# input.imu\\udcff.csv: sha256=") for ln in head)
    assert out.with_suffix(".pos").exists() and out.with_suffix(".kml").exists()


_BASE_120 = Path(__file__).resolve().parent / "data" / "rinex" / "spirent_rose_base_120s.obs"
_ROSE_BASE = "4157177.06580187,671230.476590636,4774767.03105544"


def test_rtk_command_and_its_errors(tmp_path: Path, capsys) -> None:
    out = tmp_path / "rtk.csv"
    nav = [str(SAMPLE_DIR / "RINEX_GN_Spirent.23N"), str(SAMPLE_DIR / "RINEX_EN_Spirent.23L")]
    argv = ["rtk", str(SAMPLE_DIR / "rover.obs"), str(_BASE_120), *nav, "--out", str(out)]
    code, txt, _ = _run([*argv, "--systems", "G,E", "--base-ecef", _ROSE_BASE], capsys)
    assert code == 0 and "rtk-fix: 150" in txt and "no base data" in txt
    sol = read_solution_csv(out)
    assert len(sol) == 150 and set(sol.mode.tolist()) == {"rtk-fix"}
    assert np.all(sol.extra["ratio"] >= 3.0) and np.all(sol.extra["num_fixed"] >= 4)
    code, txt, _ = _run([*argv, "--systems", "G,E", "--mode", "dgps"], capsys)
    assert code == 0 and "dgps: 150" in txt and "APPROX POSITION" in txt  # with the warning
    code, _, err = _run([*argv, "--base-ecef", _ROSE_BASE, "--base-llh", "48,9,300"], capsys)
    _assert_clean_error(code, err, "--base-llh and --base-ecef")
    code, _, err = _run([*argv[:-1], str(_BASE_120)], capsys)  # the output is an input
    assert code == 2 and "base" in err


def test_run_config_rtk_and_its_errors(tmp_path: Path, capsys) -> None:
    cfg = tmp_path / "rtk.toml"
    body = (
        f'[gnss]\nobs = "{SAMPLE_DIR / "rover.obs"}"\n'
        f'nav = ["{SAMPLE_DIR / "RINEX_GN_Spirent.23N"}",\n'
        f'       "{SAMPLE_DIR / "RINEX_EN_Spirent.23L"}"]\n'
        f'systems = ["G", "E"]\niono = "off"\ntropo = "off"\n'
    )
    cfg.write_text(
        body + f'base_obs = "{_BASE_120}"\nbase_position_ecef_m = [{_ROSE_BASE}]\n'
        f'[filter]\nmode = "rtk"\n[rtk]\nmin_ratio = 2.5\n[output]\nfile = "sol.csv"\n'
        f'truth = "{SAMPLE_DIR / "Rover-dynamic_PVA_Spirent.csv"}"\n'
    )
    code, txt, _ = _run(["run", str(cfg)], capsys)
    assert code == 0 and "rtk-fix 150 epochs" in txt
    sol = read_solution_csv(tmp_path / "sol.csv")
    assert set(sol.mode.tolist()) == {"rtk-fix"}
    cfg.write_text(body + '[filter]\nmode = "rtk"\n')
    code, _, err = _run(["run", str(cfg)], capsys)
    _assert_clean_error(code, err, "gnss.base_obs: missing")
    cfg.write_text(
        body + f'base_obs = "{_BASE_120}"\nbase_position_llh = [48.0, 9.0, 300.0]\n'
        f"base_position_ecef_m = [{_ROSE_BASE}]\n"
        '[filter]\nmode = "rtk"\n'
    )
    code, _, err = _run(["run", str(cfg)], capsys)
    _assert_clean_error(code, err, "base_position_llh", "not both")
    cfg.write_text(body + '[filter]\nmode = "rtk"\n[rtk]\nmin_ratio = 0.5\n')
    code, _, err = _run(["run", str(cfg)], capsys)
    _assert_clean_error(code, err, "rtk.min_ratio")


def test_a_bad_truth_fails_before_the_output_is_replaced(tmp_path: Path, capsys) -> None:
    """[output] truth naming a file that is no trajectory: exit 2 before any work, and the
    previous solution stays as it was (found by tests/fuzz)."""
    f = _inputs(tmp_path)
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        f'[gnss]\nobs = "{f["obs"].name}"\nnav = ["{f["nav"].name}"]\nsystems = ["G"]\n'
        f'[filter]\nmode = "spp"\n[output]\nfile = "sol.csv"\ntruth = "{f["imu"].name}"\n'
    )
    (tmp_path / "sol.csv").write_bytes(b"previous\n")
    code, out, err = _run(["run", str(cfg)], capsys)
    _assert_clean_error(code, err, f["imu"].name)
    assert (tmp_path / "sol.csv").read_bytes() == b"previous\n" and "epochs" not in out


def test_ins_start_or_alignment_outside_the_data_names_the_flag(tmp_path: Path, capsys) -> None:
    """``--init-tow`` before the IMU data, or ``--align-s`` running past their end (the first was
    an internal error, found by tests/fuzz)."""
    imu = tmp_path / "imu.csv"
    _static_imu_file(imu, 48.78, 9.18, (0.0, 0.0, 0.0), seconds=5.0)
    base = ["ins", str(imu), "--out", str(tmp_path / "o.csv"), "--init-llh", "48.78,9.18,100"]
    code, _, err = _run([*base, "--align", "static", "--init-tow", "0"], capsys)
    _assert_clean_error(code, err, "--init-tow", "outside the IMU data")
    code, _, err = _run([*base, "--align", "static", "--align-s", "60"], capsys)
    _assert_clean_error(code, err, "--align-s", "past the end of the IMU data")
    assert not (tmp_path / "o.csv").exists()


def test_argument_parser_refusals_are_one_line(capsys) -> None:
    for argv, needle in (
        (["spp", "a.obs", "--elevation-mask", "abc"], "argument --elevation-mask: invalid float"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
    ):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        err = capsys.readouterr().err
        assert exc.value.code == 2 and err.count("\n") == 1 and needle in err
        assert err.startswith("tightnav: error: ") and "--help" in err


def test_the_new_commands_do_not_overwrite_their_inputs(tmp_path: Path, capsys) -> None:
    """convert, rtk and imu convert refuse an output that is one of their inputs."""
    import shutil

    ubx = tmp_path / "log.ubx"
    shutil.copy(Path(__file__).parent / "data" / "ubx" / "walk_1730_trim.ubx", ubx)
    obs, nav = tmp_path / OBS.name, tmp_path / NAV_G.name
    shutil.copy(OBS, obs)
    shutil.copy(NAV_G, nav)
    imu = tmp_path / "imu.csv"
    _static_imu_file(imu, 48.78, 9.18, (0.0, 0.0, 0.0), seconds=2.0)
    before = {p: p.read_bytes() for p in (ubx, obs, nav, imu)}
    for argv, what in (
        (["convert", str(ubx), "--rinex", str(ubx)], "input UBX log"),
        (["convert", str(ubx), "--nav", str(tmp_path / "sub" / ".." / "log.ubx")], "UBX log"),
        (["rtk", str(obs), str(obs), str(nav), "--out", str(nav)], "input nav"),
        (["rtk", str(obs), str(obs), str(nav), "--out", str(tmp_path / "s.csv"),
          "--format", "csv,pos"], None),
        (["imu", "convert", str(imu), "--out", str(imu)], "input"),
    ):  # fmt: skip
        code, _, err = _run(argv, capsys)
        if what is None:  # a run that works: its .pos beside the CSV, no input touched
            assert code == 0, err
            continue
        _assert_clean_error(code, err, "refusing to overwrite", what)
    for p, b in before.items():
        assert p.read_bytes() == b, p


def test_run_config_tc_rtk_on_the_sample(tmp_path: Path, capsys) -> None:
    """``[filter] mode = "tc"`` with ``[gnss] differential = "phase"`` through ``tightnav run``:
    the shipped rose rover against the first 120 s of its base, an IMU simulated from the
    sample's exact truth (tactical grade); every updated epoch fixed, mm-level against the
    truth; ``.pos`` Q = 1; ``"code"`` gives dgps rows; the smoother is refused in one line."""
    from tightnav.imu.errors import preset
    from tightnav.sim.imu import simulate_imu, write_simulated_imu
    from tightnav.sim.trajectory import trajectory_from_file

    imu = simulate_imu(trajectory_from_file(TRUTH), preset("tactical"), seed=3, rate_hz=100.0)
    write_simulated_imu(tmp_path / "imu.csv", imu.slice(imu.t_gps_s < imu.t_gps_s[0] + 125.0))
    cfg = tmp_path / "tc_rtk.toml"
    body = (
        f'[gnss]\nobs = "{OBS}"\nnav = ["{NAV_G}", "{NAV_E}"]\n'
        f'systems = ["G", "E"]\niono = "off"\ntropo = "off"\nbase_obs = "{_BASE_120}"\n'
        f"base_position_ecef_m = [{_ROSE_BASE}]\n"
        '[imu]\nfile = "imu.csv"\ngyro_arw_deg_sqrt_h = 0.05\naccel_vrw_mps_sqrt_h = 0.05\n'
        '[init]\nalignment = "moving"\n'
        f'[output]\nfile = "sol.csv"\nformat = ["csv", "pos"]\ntruth = "{TRUTH}"\n'
    )
    cfg.write_text(body.replace("[imu]", 'differential = "phase"\n[filter]\nmode = "tc"\n[imu]'))
    code, txt, _ = _run(["run", str(cfg)], capsys)
    assert code == 0, txt
    assert "TC-RTK" in txt and "first fix" in txt
    sol = read_solution_csv(tmp_path / "sol.csv")
    fixed = np.asarray(sol.mode) == "rtk-fix"
    assert fixed.sum() >= 0.95 * len(sol) and len(sol) >= 115
    assert set(sol.mode.tolist()) <= {"rtk-fix", "rtk-float", "ins"}
    assert np.all(sol.extra["num_fixed"][fixed] >= 4) and np.all(sol.extra["ratio"][fixed] >= 3)
    from tightnav.evaluate import position_errors
    from tightnav.io.solution import read_truth

    tab = position_errors(sol.subset(fixed), read_truth(TRUTH))
    e = tab.e_enu_m
    h = float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))
    v = float(np.sqrt(np.mean(e[:, 2] ** 2)))
    assert h < 0.01 and v < 0.02
    pos = read_rtklib_pos(tmp_path / "sol.pos")
    assert set(np.asarray(pos.extra["rtklib_q"])[fixed].tolist()) == {1}
    cfg.write_text(body.replace("[imu]", 'differential = "code"\n[filter]\nmode = "tc"\n[imu]'))
    code, txt, _ = _run(["run", str(cfg)], capsys)
    assert code == 0 and "TC-DGNSS" in txt
    assert set(read_solution_csv(tmp_path / "sol.csv").mode.tolist()) <= {"dgps", "ins"}
    cfg.write_text(
        body.replace(
            "[imu]", 'differential = "phase"\n[filter]\nmode = "tc"\nsmoother = true\n[imu]'
        )
    )
    code, _, err = _run(["run", str(cfg)], capsys)
    _assert_clean_error(code, err, "filter.smoother", "gnss.differential")
    # the compare variant against the plain TC filter on the same files
    cfg.write_text(body.replace("[imu]", 'differential = "phase"\n[filter]\nmode = "tc"\n[imu]'))
    code, txt, _ = _run(["compare", str(cfg), "--variants", "tc-kf,tc-rtk"], capsys)
    assert code == 0, txt
    lines = txt.splitlines()
    i = next(i for i, ln in enumerate(lines) if ln.startswith("solution") and "max-e" in ln)
    hrms = {ln.split()[0]: float(ln.split()[10]) for ln in lines[i + 1 : i + 3]}
    assert set(hrms) == {"tc-kf", "tc-rtk"} and hrms["tc-rtk"] < 0.1 * hrms["tc-kf"], hrms
    assert (tmp_path / "sol_tc-rtk.csv").exists()
    # the auxiliary models (ZUPT, NHC) build their rows on the filter's layout of the moment:
    # the ambiguity blocks come and go (the first real static log crashed here)
    aux = body.replace("[imu]", 'differential = "phase"\n[filter]\nmode = "tc"\n[imu]')
    cfg.write_text(aux + "[zupt]\nenabled = true\n[nhc]\nenabled = true\n")
    code, txt, _ = _run(["run", str(cfg)], capsys)
    assert code == 0 and "nhc" in txt, txt
    sol = read_solution_csv(tmp_path / "sol.csv")
    assert np.mean(np.asarray(sol.mode) == "rtk-fix") >= 0.95
    cfg.write_text(
        body.replace(f'base_obs = "{_BASE_120}"\n', "").replace(
            "[imu]", '[filter]\nmode = "tc"\n[imu]'
        )
    )
    code, _, err = _run(["compare", str(cfg), "--variants", "tc-rtk"], capsys)
    _assert_clean_error(code, err, "gnss.base_obs", "tc-rtk")
