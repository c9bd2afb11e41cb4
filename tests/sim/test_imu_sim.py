"""Tests of tightnav.sim.imu: simulated IMU from a trajectory, its statistics, files and config."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tightnav.errors import ConfigError
from tightnav.imu.errors import PRESETS, ImuErrorModel
from tightnav.sim.imu import segments_from_config, simulate_from_config, simulate_imu
from tightnav.sim.trajectory import Start, Static, Straight, Turn, build_trajectory, exact_imu

DEG = math.pi / 180.0


def oadev(increments, dt, m):
    theta = np.concatenate([[0.0], np.cumsum(increments)])
    d = theta[2 * m :] - 2.0 * theta[m:-m] + theta[: -2 * m]
    return math.sqrt(np.mean(d * d) / (2.0 * (m * dt) ** 2))


@pytest.fixture(scope="module")
def static_traj():
    return build_trajectory([Static(1200.0)], Start(45.0, 10.0, 200.0, 60.0), 1.0)


def test_static_simulation_matches_requested_parameters(static_traj):
    """Tactical preset on a static trajectory: ARW/VRW from sigma(1 s) within 10 %, the constant
    biases recovered from the record mean within 3 sigma (sigma from the white noise, the
    Gauss–Markov bias and the rate random walk over the record)."""
    model = PRESETS["tactical"]
    exact = exact_imu(static_traj, 100.0)
    meas = simulate_imu(exact, model, seed=123)
    err_g = meas.dtheta_rad - exact.dtheta_rad @ model.gyro_matrix().T
    err_a = meas.dvel_mps - exact.dvel_mps @ model.accel_matrix().T
    T = 1200.0
    for j in range(3):
        arw = oadev(err_g[:, j], 0.01, 100) * 60.0 / DEG
        vrw = oadev(err_a[:, j], 0.01, 100) * 60.0
        assert arw == pytest.approx(model.gyro_arw_deg_sqrt_h[j], rel=0.1)
        assert vrw == pytest.approx(model.accel_vrw_mps_sqrt_h[j], rel=0.1)
    bg = err_g.sum(0) / T / (DEG / 3600.0)
    # sigma of the mean: white (ARW/sqrt(T)), GM (~sigma sqrt(2 tau_c / T) for T < tau_c: sigma)
    s_white = model.gyro_arw_deg_sqrt_h * 60.0 / math.sqrt(T)  # deg/h
    s_gm = model.gyro_bias_instability_deg_h
    s_rrw = model.gyro_rrw_deg_h_sqrt_h / 60.0 * math.sqrt(T / 3.0)
    sig = np.sqrt(s_white**2 + s_gm**2 + s_rrw**2)
    assert np.all(np.abs(bg - model.gyro_bias_deg_h) < 3 * sig)
    ba = err_a.sum(0) / T / 9.80665e-3
    sig_a = np.sqrt(
        (model.accel_vrw_mps_sqrt_h / 60.0 / math.sqrt(T) / 9.80665e-3) ** 2
        + model.accel_bias_instability_mg**2
        + (model.accel_rrw_mps2_sqrt_h / 60.0 * math.sqrt(T / 3.0) / 9.80665e-3) ** 2
    )
    assert np.all(np.abs(ba - model.accel_bias_mg) < 3 * sig_a)


def test_simulate_from_trajectory_and_seed(static_traj):
    tr = build_trajectory([Straight(20.0), Turn(20.0, 90.0)], Start(0, 0, 0, 0, 10.0), 100.0)
    a = simulate_imu(tr, "industrial-mems", seed=5)
    b = simulate_imu(tr, "industrial-mems", seed=5)
    c = simulate_imu(tr, "industrial-mems", seed=6, randomize_constants=True)
    assert a.n == 4000 and a.is_increments
    assert np.array_equal(a.dtheta_rad, b.dtheta_rad)
    assert not np.array_equal(a.dvel_mps, c.dvel_mps)
    m = ImuErrorModel.from_dict(json.loads(a.meta["imu_error_model_json"]))
    assert m == PRESETS["industrial-mems"]
    assert a.meta["seed"] == "5"
    # a zero model reproduces the exact IMU
    z = simulate_imu(tr, ImuErrorModel(), seed=1)
    ex = exact_imu(tr, 100.0)
    assert np.array_equal(z.dtheta_rad, ex.dtheta_rad)


def test_write_and_read_back(tmp_path):
    io = pytest.importorskip("tightnav.imu.io")
    tr = build_trajectory([Straight(5.0)], Start(10, 20, 30, 40, 5.0), 100.0)
    meas = simulate_imu(tr, "consumer-mems", seed=9)
    from tightnav.sim.imu import write_simulated_imu

    p = tmp_path / "imu.csv"
    write_simulated_imu(p, meas)
    back, _ = io.read_imu_csv(p)
    assert np.array_equal(back.t_gps_s, meas.t_gps_s)
    assert np.array_equal(back.dtheta_rad, meas.dtheta_rad)
    assert np.array_equal(back.dvel_mps, meas.dvel_mps)
    text = p.read_text()
    assert "consumer-mems" in text.splitlines()[1] or "consumer-mems" in text[:2000]


def test_simulate_from_config(tmp_path):
    pytest.importorskip("tightnav.imu.io")
    from tightnav.io.solution import read_solution_csv

    cfg = {
        "seed": 3,
        "trajectory": {
            "rate_hz": 100,
            "start": {"lat_deg": 30.5, "lon_deg": 114.3, "height_m": 20.0, "gps_week": 2300},
            "segments": [
                {"type": "static", "duration_s": 5},
                {"type": "accelerate", "duration_s": 10, "delta_speed_mps": 10},
                {"type": "turn", "duration_s": 10, "angle_deg": 90, "bank_deg": 5},
                {"type": "decelerate", "duration_s": 5, "delta_speed_mps": 10},
            ],
            "wobble": {"roll_deg": 1.0},
        },
        "imu": {"preset": "tactical", "rate_hz": 200, "errors": {"gyro_arw_deg_sqrt_h": 0.05}},
        "output": {"truth_rate_hz": 10},
    }
    paths = simulate_from_config(cfg, tmp_path / "out")
    truth = read_solution_csv(paths["truth"])
    assert len(truth.gps_tow_s) == 301
    assert set(np.asarray(truth.mode)) == {"truth"}
    assert np.asarray(truth.rpy_rad).shape == (301, 3)
    assert np.linalg.norm(truth.v_eb_e[-1]) == pytest.approx(0.0, abs=1e-6)
    from tightnav.imu.io import read_imu_csv

    imu, _ = read_imu_csv(paths["imu"])
    assert imu.n == 6000
    assert imu.t_gps_s[0] == pytest.approx(2300 * 604800.0 + 0.005, abs=1e-6)


def test_config_errors(tmp_path):
    base = {"trajectory": {"segments": [{"type": "straight", "duration_s": 1}]}}
    with pytest.raises(ConfigError, match="segments\\[0\\].type"):
        segments_from_config([{"type": "loop", "duration_s": 1}])
    with pytest.raises(ConfigError, match="unknown key 'angle'"):
        segments_from_config([{"type": "turn", "duration_s": 1, "angle": 3}])
    with pytest.raises(ConfigError, match="trajectory.start"):
        simulate_from_config({**base}, tmp_path)  # start missing lat/lon/height
    cfg = {
        "trajectory": {
            "start": {"lat_deg": 0, "lon_deg": 0, "height_m": 0},
            "segments": [{"type": "straight", "duration_s": 1}],
        },
        "imu": {"preset": "space-grade"},
    }
    with pytest.raises(ConfigError, match="imu.preset"):
        simulate_from_config(cfg, tmp_path)
    cfg["imu"] = {"errors": {"gyro_arw": 1.0}}
    with pytest.raises(ConfigError, match="gyro_arw"):
        simulate_from_config(cfg, tmp_path)
    with pytest.raises(ConfigError, match="pva_file"):
        simulate_from_config({"trajectory": {"pva_file": "nope.csv"}}, tmp_path)


def test_simulate_from_toml(tmp_path):
    pytest.importorskip("tightnav.imu.io")
    from tightnav.errors import InputFileError
    from tightnav.sim.imu import simulate_from_toml

    cfg = tmp_path / "sim.toml"
    cfg.write_text(
        """seed = 4
[trajectory]
rate_hz = 50
segments = [
  { type = "straight", duration_s = 4 },
  { type = "climb", duration_s = 6, angle_deg = 3 },
]
[trajectory.start]
lat_deg = 48.0
lon_deg = 11.0
height_m = 500.0
speed_mps = 15.0
[imu]
preset = "navigation"
"""
    )
    paths = simulate_from_toml(cfg, tmp_path / "o")
    assert paths["imu"].exists() and paths["truth"].exists()
    bad = tmp_path / "bad.toml"
    bad.write_text("seed = 1\n[trajectory\n")
    with pytest.raises(InputFileError) as e:
        simulate_from_toml(bad, tmp_path / "o2")
    assert e.value.line == 2


def test_simulate_from_config_with_a_base_station(tmp_path):
    """``[gnss.base]``: base.obs beside gnss.obs, the same epochs, its position in the header;
    the rover's slips and outages are not the base's; a bad position is a one-line error."""
    from pathlib import Path

    from tightnav.frames import geodetic_to_ecef
    from tightnav.gnss.rinex.obs import read_obs

    sample = Path(__file__).resolve().parents[2] / "src/tightnav/data/sample/spirent_rose"
    cfg = {
        "seed": 5,
        "trajectory": {
            "rate_hz": 10,
            "start": {
                "lat_deg": 48.78,
                "lon_deg": 9.18,
                "height_m": 320.0,
                "heading_deg": 30.0,
                "speed_mps": 10.0,
                "gps_week": 2244,
                "gps_tow_s": 36000.0,
            },  # fmt: skip
            "segments": [{"type": "straight", "duration_s": 30}],
        },
        "gnss": {
            "nav": [str(sample / "RINEX_GN_Spirent.23N"), str(sample / "RINEX_EN_Spirent.23L")],
            "second_frequency": True,
            "slip_rate_per_s": 0.01,
            "outages": [[2244 * 604800.0 + 36010.0, 2244 * 604800.0 + 36012.0, 0]],
            "base": {"position_llh": [48.8, 9.2, 300.0]},
        },
    }
    paths = simulate_from_config(cfg, tmp_path / "out")
    assert paths["base"] == tmp_path / "out" / "base.obs"
    rover, base = read_obs(paths["obs"]), read_obs(paths["base"])
    np.testing.assert_array_equal(rover.t_gps_s, base.t_gps_s)
    r_b = np.asarray(geodetic_to_ecef(np.radians(48.8), np.radians(9.2), 300.0)).reshape(3)
    np.testing.assert_allclose(base.header.approx_position_m, r_b, atol=1e-4)
    assert "L2W" in base.header.obs_types["G"] and "L7Q" in base.header.obs_types["E"]
    types = list(base.header.obs_types["G"])
    assert not (base.lli["G"][1:, :, types.index("L1C")] & 1).any()  # no slips, no outage
    cfg["gnss"]["base"] = {"position_llh": [48.8, 9.2]}
    with pytest.raises(ConfigError, match="gnss.base.position_llh"):
        simulate_from_config(cfg, tmp_path / "out2")
    cfg["gnss"]["base"] = {"position_llh": [48.8, 9.2, 3.0], "marker": "X"}
    with pytest.raises(ConfigError, match="gnss.base: unknown key 'marker'"):
        simulate_from_config(cfg, tmp_path / "out3")
