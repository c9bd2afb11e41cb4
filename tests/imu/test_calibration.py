"""Tests of tightnav.imu.calibration on simulated multi-position data with exact truth and on
imu_tk's Xsens raw record."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from tightnav.constants import OMEGA_IE_RADPS
from tightnav.earth import normal_gravity_magnitude
from tightnav.errors import ConfigError, InputFileError, TightnavError
from tightnav.imu.calibration import (
    TRIAD_FILE_MAPPING,
    CalibrationError,
    CalibrationResult,
    TriadCalibration,
    apply_calibration,
    calibrate,
    calibrate_accel,
    detect_static_intervals,
    moving_variance_norm,
    run_calibration,
    six_position,
    six_position_from_poses,
)
from tightnav.imu.data import ImuData
from tightnav.imu.errors import ImuErrorModel, apply
from tightnav.imu.io import read_imu_mapped, write_imu_csv
from tightnav.rotation import exp_so3

LAT = math.radians(45.5)
H = 120.0
RATE_HZ = 100.0
DT = 1.0 / RATE_HZ
# tactical MEMS white noise (ADIS16488 class): VRW 0.03 m/s/sqrt(h), ARW 0.3 deg/sqrt(h)
SIGMA_A = 0.03 / 60.0 * math.sqrt(RATE_HZ)  # per 100 Hz sample, m/s^2 (5e-3)
SIGMA_G = math.radians(0.3) / 60.0 * math.sqrt(RATE_HZ)  # per 100 Hz sample, rad/s (8.7e-4)

TRUE_ACC = TriadCalibration(
    [1.0021, 0.9968, 1.0043],
    [[0.0, 0.0, 0.0], [2.1e-3, 0.0, 0.0], [-3.4e-3, 1.6e-3, 0.0]],
    [0.052, -0.031, 0.074],  # m/s^2 (5, -3, 7.5 mg)
)
TRUE_GYRO = TriadCalibration(
    [0.9979, 1.0032, 1.0011],
    [[0.0, 1.8e-3, -2.5e-3], [-1.1e-3, 0.0, 2.9e-3], [3.3e-3, -0.7e-3, 0.0]],
    [0.0071, -0.0043, 0.0112],  # rad/s (0.4, -0.25, 0.64 deg/s)
)


def _smooth(x: np.ndarray) -> np.ndarray:
    """Smooth step 0 -> 1 on [0, 1] with zero rate at both ends."""
    return 0.5 * (1.0 - np.cos(np.pi * x))


def simulate(
    seed: int = 1,
    n_poses: int = 40,
    init_s: float = 50.0,
    acc: TriadCalibration = TRUE_ACC,
    gyro: TriadCalibration = TRUE_GYRO,
    noise: float = 1.0,
    g_sensitivity: np.ndarray | None = None,
) -> tuple[ImuData, np.ndarray]:
    """Hand-placed static poses (3-5 s) joined by 1-2 s rotations about a body-fixed axis.

    Exact rates: within a rotation ``C_b_n(t) = C_k exp(s(t) phi)``, so the mean body rate over a
    sample is ``phi (s(t_j) - s(t_j-1)) / dt``; the Earth rate ``C_n_b omega_ie_n`` is added;
    the specific force is ``C_n_b [0, 0, -g]`` (IMU at the rotation centre). Returns the raw
    record (``A = K_a (I + S_a) f + b_a + noise`` with ``noise`` × the white noise above,
    the same for the gyros) and the true
    attitudes of the poses."""
    rng = np.random.default_rng(seed)
    g = normal_gravity_magnitude(LAT, H)
    w_ie_n = OMEGA_IE_RADPS * np.array([math.cos(LAT), 0.0, -math.sin(LAT)])
    C = exp_so3(np.array([0.05, -0.03, 1.0]))
    omegas, fs, poses = [], [], [C]

    def static(n: int, C: np.ndarray) -> None:
        omegas.append(np.tile(C.T @ w_ie_n, (n, 1)))
        fs.append(np.tile(C.T @ np.array([0.0, 0.0, -g]), (n, 1)))

    static(int(init_s * RATE_HZ), C)
    for _ in range(n_poses - 1):
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        phi = axis * math.radians(rng.uniform(40.0, 140.0))
        n = int(rng.uniform(1.0, 2.0) * RATE_HZ)
        s = _smooth(np.arange(n + 1) / n)
        ds = np.diff(s)
        mid = 0.5 * (s[1:] + s[:-1])
        Cm = C @ exp_so3(mid[:, None] * phi)  # (n, 3, 3) C_b_n at mid-sample
        omegas.append(ds[:, None] * phi / DT + np.einsum("nji,j->ni", Cm, w_ie_n))
        fs.append(np.einsum("nji,j->ni", Cm, np.array([0.0, 0.0, -g])))
        C = C @ exp_so3(phi)
        poses.append(C)
        static(int(rng.uniform(3.0, 5.0) * RATE_HZ), C)
    w = np.concatenate(omegas)
    f = np.concatenate(fs)
    W = gyro.distort(w)
    if g_sensitivity is not None:  # gyro bias that depends on the specific force (rad/s per m/s^2)
        W = W + f @ np.asarray(g_sensitivity).T * gyro.K
    A = acc.distort(f)
    W = W + rng.standard_normal(W.shape) * (noise * SIGMA_G) * gyro.K
    A = A + rng.standard_normal(A.shape) * (noise * SIGMA_A) * acc.K
    t = 1000.0 + DT * np.arange(1, len(w) + 1)
    return ImuData(t, W, A, nominal_dt_s=DT), np.array(poses)


@pytest.fixture(scope="module")
def sim_result():
    imu, _ = simulate()
    return imu, calibrate(imu, lat_rad=LAT, h_m=H, raw_unit="si")


def test_static_detection_finds_every_pose():
    imu, poses = simulate()
    w, f = imu.rates()
    v = moving_variance_norm(f, 101)
    init = imu.t_gps_s < imu.t_gps_s[0] + 50.0
    v0 = np.linalg.norm(np.var(f[init], axis=0, ddof=1))
    iv = detect_static_intervals(v, 3.0 * v0, 100)
    assert len(iv) == len(poses)
    # windowed variance of white noise: the norm of three sample variances ~ sqrt(3) sigma^2
    assert np.median(v[np.isfinite(v)]) == pytest.approx(math.sqrt(3) * SIGMA_A**2, rel=0.2)


def test_moving_variance_exact():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((50, 3)) * [1.0, 2.0, 3.0] + 1e4
    v = moving_variance_norm(x, 11)
    ref = np.linalg.norm(np.var(x[10:21], axis=0, ddof=1))
    assert v[15] == pytest.approx(ref, rel=1e-9)
    assert np.all(np.isinf(v[:5])) and np.all(np.isinf(v[-5:]))


def test_simulated_parameters_recovered(sim_result):
    imu, res = sim_result
    assert res.n_poses == 40
    acc, gyr = res.accel, res.gyro
    # scale factors: 1e-4 relative; misalignments: 1e-4 rad (the requirement)
    assert np.max(np.abs(acc.K / TRUE_ACC.K - 1.0)) < 1e-4
    assert np.max(np.abs(acc.S - TRUE_ACC.S)) < 1e-4
    assert np.max(np.abs(gyr.K / TRUE_GYRO.K - 1.0)) < 1e-4
    assert np.max(np.abs(gyr.S - TRUE_GYRO.S)) < 1e-4
    # the same errors are within 4 formal sigma (LM Jacobian and residual scatter); the formal
    # sigma of the gyro parameters is ~2.5e-5 at this noise (0.3 deg/sqrt(h) over 1-2 s motions)
    sd_a = np.array(res.accel_theta_sd)
    sd_g = np.array(res.gyro_theta_sd)
    assert np.all(sd_g < 4e-5) and np.all(sd_a[:6] / [1, 1, 1, *TRUE_ACC.K] < 2.5e-5)
    S_err_a = (acc.S - TRUE_ACC.S)[[1, 2, 2], [0, 0, 1]]
    assert np.all(np.abs(S_err_a) < 4 * sd_a[:3])
    assert np.all(np.abs(acc.K - TRUE_ACC.K) < 4 * sd_a[3:6])
    assert np.all(
        np.abs((gyr.S - TRUE_GYRO.S)[[0, 0, 1, 1, 2, 2], [1, 2, 0, 2, 0, 1]]) < 4 * sd_g[:6]
    )
    assert np.all(np.abs(gyr.K - TRUE_GYRO.K) < 4 * sd_g[6:])
    # accelerometer biases: white noise 5e-3 m/s^2 per sample, ~400 samples per pose and 40
    # poses allow ~1e-4 m/s^2 per axis (the formal sd); bound: 4 formal sd, and 4e-4 m/s^2
    # (40 ug) in absolute terms
    sd_b = sd_a[6:9]
    assert np.all(sd_b < 1.5e-4)
    assert np.all(np.abs(acc.b - TRUE_ACC.b) < 4.0 * sd_b)
    assert np.max(np.abs(acc.b - TRUE_ACC.b)) < 4e-4
    # gyro bias = initial static mean minus the Earth rate of the initial pose (its heading is
    # fitted with the gyro parameters, or only the vertical part is removed): bound = the
    # horizontal Earth rate (Omega cos L = 5.1e-5 rad/s) + 4 sigma of the 50 s mean noise
    # (8.7e-4/sqrt(5000) = 1.2e-5 rad/s)
    err = gyr.b - TRUE_GYRO.b
    bound = OMEGA_IE_RADPS * math.cos(LAT) + 4 * SIGMA_G / math.sqrt(5000)
    assert np.linalg.norm(err) < bound
    assert res.accel_residual_rms_after_m2ps4 < 0.05 * res.accel_residual_rms_before_m2ps4
    assert res.gyro_residual_rms_after_rad < 0.1 * res.gyro_residual_rms_before_rad
    print("\nsimulated calibration:\n" + res.report())
    print(
        "acc K rel err", acc.K / TRUE_ACC.K - 1, "S err", (acc.S - TRUE_ACC.S)[[1, 2, 2], [0, 0, 1]]
    )
    print("acc b err", acc.b - TRUE_ACC.b, "sd", sd_b, "gyro sd", sd_g)
    print("gyro K rel err", gyr.K / TRUE_GYRO.K - 1, "b err", err)
    print("gyro S err", (gyr.S - TRUE_GYRO.S)[~np.eye(3, dtype=bool)])


def test_noise_free_is_exact():
    # 1e-6 of the noise: the static detection needs some variance to set its threshold
    imu, _ = simulate(seed=5, n_poses=20, noise=1e-6)
    res = calibrate(imu, lat_rad=LAT, h_m=H)
    assert np.max(np.abs(res.accel.K / TRUE_ACC.K - 1.0)) < 1e-9
    assert np.max(np.abs(res.accel.S - TRUE_ACC.S)) < 1e-9
    assert np.max(np.abs(res.accel.b - TRUE_ACC.b)) < 1e-8
    # gyros: only the ignored Earth rotation during the motions is left (< 1e-4 rad per motion)
    assert np.max(np.abs(res.gyro.K / TRUE_GYRO.K - 1.0)) < 3e-5
    assert np.max(np.abs(res.gyro.S - TRUE_GYRO.S)) < 3e-5


def test_raw_counts_and_apply(tmp_path):
    """A counts-like sensor (about 415 counts/(m/s^2), 4770 counts/(rad/s), offset 32768):
    the automatic initial guesses reach the same solution, and apply_calibration maps the raw
    record back to the true SI values."""
    acc = TriadCalibration(TRUE_ACC.K * 415.0, TRUE_ACC.S, 32768.0 + TRUE_ACC.b * 415.0)
    gyr = TriadCalibration(TRUE_GYRO.K * 4770.0, TRUE_GYRO.S, 32768.0 + TRUE_GYRO.b * 4770.0)
    imu, _ = simulate(seed=3, acc=acc, gyro=gyr)
    res = calibrate(imu, lat_rad=LAT, h_m=H)
    assert np.max(np.abs(res.accel.K / acc.K - 1.0)) < 1e-4
    assert np.max(np.abs(res.gyro.K / gyr.K - 1.0)) < 1e-4
    assert np.max(np.abs(res.gyro.S - gyr.S)) < 1e-4
    # round trip through the JSON file
    p = tmp_path / "cal.json"
    res.save(p)
    back = CalibrationResult.load(p)
    assert np.array_equal(back.accel.K, res.accel.K) and np.array_equal(back.gyro.S, res.gyro.S)
    assert back.n_poses == res.n_poses and back.settings["init_static_s"] == 50.0
    exact, _ = simulate(
        seed=3,
        acc=TriadCalibration.identity(),
        gyro=TriadCalibration.identity(),
        noise=0.0,
    )
    raw_exact = ImuData(
        exact.t_gps_s,
        gyr.distort(exact.omega_ib_b_radps),
        acc.distort(exact.f_ib_b_mps2),
        nominal_dt_s=DT,
    )
    out = apply_calibration(raw_exact, back)
    w, f = out.rates()
    assert np.max(np.abs(f - exact.f_ib_b_mps2)) < 2e-3  # 2e-4 g: bias + scale errors
    assert np.max(np.abs(w - exact.omega_ib_b_radps)) < 2e-3
    inc = apply_calibration(raw_exact.as_increments(), back)
    assert inc.is_increments
    assert np.allclose(inc.rates()[1], f, atol=1e-12)


def test_cross_check_with_error_model():
    """Errors put on by the shared error model (tightnav.imu.errors.apply, on increments) are
    recovered, and to_error_model() gives them back in its units."""
    exact, _ = simulate(
        seed=11, acc=TriadCalibration.identity(), gyro=TriadCalibration.identity(), noise=0.0
    )
    truth = ImuErrorModel(
        gyro_bias_deg_h=[800.0, -500.0, 300.0],
        accel_bias_mg=[4.0, -6.0, 2.5],
        gyro_scale_ppm=[1500.0, -2500.0, 800.0],
        accel_scale_ppm=[-1200.0, 2000.0, 3000.0],
        gyro_misalignment_rad=[[0.0, 1e-3, -2e-3], [1.5e-3, 0.0, 2.5e-3], [-1e-3, 3e-3, 0.0]],
        accel_misalignment_rad=[[0.0, 0.0, 0.0], [1e-3, 0.0, 0.0], [2e-3, -1.5e-3, 0.0]],
        gyro_arw_deg_sqrt_h=0.3,
        accel_vrw_mps_sqrt_h=0.03,
    )
    raw = apply(exact.as_increments(), truth, np.random.default_rng(12))
    res = calibrate(raw, lat_rad=LAT, h_m=H, raw_unit="si")
    est = res.to_error_model()
    assert np.max(np.abs(est.accel_scale_ppm - truth.accel_scale_ppm)) < 100.0
    assert np.max(np.abs(est.gyro_scale_ppm - truth.gyro_scale_ppm)) < 100.0
    assert np.max(np.abs(est.accel_misalignment_rad - truth.accel_misalignment_rad)) < 1e-4
    assert np.max(np.abs(est.gyro_misalignment_rad - truth.gyro_misalignment_rad)) < 1e-4
    assert np.max(np.abs(est.accel_bias_mg - truth.accel_bias_mg)) < 0.05  # 50 ug
    # gyro bias: the horizontal Earth rate (<= 10.5 deg/h at 45.5 deg) + noise of the mean
    assert np.max(np.abs(est.gyro_bias_deg_h - truth.gyro_bias_deg_h)) < 12.0
    with pytest.raises(ValueError, match="raw_unit"):
        CalibrationResult(accel=TRUE_ACC, gyro=None, g_mps2=9.8, n_poses=0).to_error_model()


def test_apply_inverts_model():
    cal = CalibrationResult(accel=TRUE_ACC, gyro=TRUE_GYRO, g_mps2=9.8, n_poses=0)
    rng = np.random.default_rng(0)
    w, f = rng.standard_normal((10, 3)), rng.standard_normal((10, 3)) * 9.8
    raw = ImuData(np.arange(10.0), TRUE_GYRO.distort(w), TRUE_ACC.distort(f))
    out = apply_calibration(raw, cal)
    assert np.allclose(out.f_ib_b_mps2, f, atol=1e-12)
    assert np.allclose(out.omega_ib_b_radps, w, atol=1e-13)


def test_six_position_closed_form():
    g = 9.80
    M = TRUE_GYRO.matrix()  # any full K(I+S): the six-position method gives a full S
    b = np.array([0.1, -0.2, 0.05])
    truth = TriadCalibration(np.diag(M), M / np.diag(M)[:, None] - np.eye(3), b)
    f = g * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    cal = six_position(truth.distort(f), g)
    assert np.allclose(cal.K, truth.K, rtol=1e-14)
    assert np.allclose(cal.S, truth.S, atol=1e-14)
    assert np.allclose(cal.b, b, atol=1e-14)
    # the seed's table 2.1 layout: z down is the level pose, reading about -g on z
    assert truth.distort(f[5])[2] == pytest.approx(-g * M[2, 2] + b[2])


def test_too_few_poses():
    imu, _ = simulate(seed=4, n_poses=6)
    with pytest.raises(CalibrationError, match="too few static poses"):
        calibrate(imu, lat_rad=LAT)
    assert issubclass(CalibrationError, TightnavError)


def test_no_initial_static_period():
    imu, _ = simulate(seed=4, n_poses=12, init_s=3.0)
    with pytest.raises(CalibrationError, match="no initial static period"):
        calibrate(imu, lat_rad=LAT, init_static_s=30.0)


def test_bad_calibration_file(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"accel": {}}')
    with pytest.raises(InputFileError, match="bad.json"):
        CalibrationResult.load(p)
    with pytest.raises(InputFileError, match="missing.json"):
        CalibrationResult.load(tmp_path / "missing.json")


def test_adjacent_bias_mode(sim_result):
    """Bias interpolated between the poses around each motion: same accuracy class (the pose
    means add their noise, 8.7e-4/sqrt(400) rad/s over 1-2 s motions)."""
    imu, res_initial = sim_result
    res = calibrate(imu, lat_rad=LAT, h_m=H, gyro_bias_mode="adjacent")
    assert np.max(np.abs(res.gyro.K / TRUE_GYRO.K - 1.0)) < 1e-4
    assert np.max(np.abs(res.gyro.S - TRUE_GYRO.S)) < 1e-4
    assert res.settings["gyro_bias_mode"] == "adjacent"
    with pytest.raises(ConfigError, match="bias_mode"):
        calibrate(imu, lat_rad=LAT, gyro_bias_mode="moving")


def test_adjacent_mode_follows_g_sensitive_bias():
    """A gyro bias that changes with the orientation (g-sensitivity 0.05 deg/s/g, consumer MEMS
    gyros: 0.01-0.1 deg/s/g): the initial-bias method is biased by the bias change between
    poses, the adjacent-pose bias follows it."""
    G = np.radians(0.05) / 9.81 * np.array([[1.0, -0.5, 0.3], [0.4, 1.0, -0.6], [-0.2, 0.7, 1.0]])
    imu, _ = simulate(seed=1, g_sensitivity=G)
    ini = calibrate(imu, lat_rad=LAT, h_m=H)
    adj = calibrate(imu, lat_rad=LAT, h_m=H, gyro_bias_mode="adjacent")
    err_ini = max(
        np.max(np.abs(ini.gyro.K / TRUE_GYRO.K - 1)), np.max(np.abs(ini.gyro.S - TRUE_GYRO.S))
    )
    err_adj = max(
        np.max(np.abs(adj.gyro.K / TRUE_GYRO.K - 1)), np.max(np.abs(adj.gyro.S - TRUE_GYRO.S))
    )
    print(f"\ng-sensitive gyro bias: max error initial {err_ini:.2e}, adjacent {err_adj:.2e}")
    # (linear-in-time interpolation does not follow the bias exactly during a motion: 1.3e-4)
    assert err_adj < 2e-4 and err_ini > 4 * err_adj


def test_run_calibration_files(tmp_path):
    """One canonical IMU CSV (SI units), and imu_tk-style one-triad files in counts."""
    imu, _ = simulate(seed=6, n_poses=24)
    p = tmp_path / "imu.csv"
    write_imu_csv(p, imu)
    res, report = run_calibration(p, lat_deg=math.degrees(LAT), height_m=H)
    assert res.raw_unit == "si" and res.n_poses == 24
    assert np.max(np.abs(res.accel.K / TRUE_ACC.K - 1.0)) < 2e-4
    assert "24 static poses" in report
    assert res.settings["accel_file_sha256"] == hashlib.sha256(p.read_bytes()).hexdigest()
    acc_file, gyr_file = tmp_path / "acc.txt", tmp_path / "gyro.txt"
    t = imu.t_gps_s - imu.t_gps_s[0]
    np.savetxt(acc_file, np.column_stack([t, imu.f_ib_b_mps2 * 415.0 + 32768.0]))
    np.savetxt(gyr_file, np.column_stack([t, imu.omega_ib_b_radps * 4770.0 + 32768.0]))
    res2, _ = run_calibration(acc_file, gyro_path=gyr_file, lat_deg=math.degrees(LAT), height_m=H)
    assert res2.raw_unit == "counts"
    assert np.allclose(res2.accel.K, res.accel.K * 415.0, rtol=1e-6)
    assert np.allclose(res2.gyro.K, res.gyro.K * 4770.0, rtol=1e-6)
    np.savetxt(gyr_file, np.column_stack([t[:-5], imu.omega_ib_b_radps[:-5]]))
    with pytest.raises(InputFileError, match="time tags differ"):
        run_calibration(acc_file, gyro_path=gyr_file, lat_deg=45.0)


@pytest.mark.shared
def test_imu_tk_xsens(shared_data):
    """imu_tk's example: raw counts, 100 Hz, first 50 s static, g = 9.81744 m/s^2."""
    d = shared_data / "imu-tk-xsens"
    # latitude of Padova (imu_tk's authors) for the Earth-rate terms; gravity as in imu_tk
    kw = dict(lat_deg=45.4, g_mps2=9.81744, init_static_s=50.0, accel_bias_guess=[32768.0] * 3)
    res, report = run_calibration(d / "xsens_acc.mat", gyro_path=d / "xsens_gyro.mat", **kw)
    adj, _ = run_calibration(
        d / "xsens_acc.mat", gyro_path=d / "xsens_gyro.mat", gyro_bias_mode="adjacent", **kw
    )
    print("\nadjacent-pose gyro bias: residual", adj.gyro_residual_rms_after_rad, "K", adj.gyro.K)
    # the gyro bias drifts between poses (up to 16 counts): interpolating it helps
    assert adj.gyro_residual_rms_after_rad < 0.7 * res.gyro_residual_rms_after_rad
    assert np.all(np.abs(adj.gyro.K - res.gyro.K) < 20.0)
    print("\n" + report)
    assert res.n_poses >= 35
    assert res.accel_norm_error_rms_mps2 < 2e-3  # the folder notes: accel residual ~1e-3
    assert np.all((res.accel.K > 405.0) & (res.accel.K < 425.0))  # counts/(m/s^2)
    assert np.all(np.abs(res.gyro.K - 4770.0) < 30.0)  # counts/(rad/s)
    assert np.all(np.abs(res.accel.b - 32768.0) < 1000.0)  # ~2.4 m/s^2 of ADC offset
    assert np.all(np.abs(res.gyro.b - 32768.0) < 500.0)
    assert np.max(np.abs(res.accel.S)) < 0.05 and np.max(np.abs(res.gyro.S)) < 0.05
    assert res.gyro_residual_rms_after_rad < 0.2 * res.gyro_residual_rms_before_rad
    # six-position method on the poses nearest to each axis up/down: the record has no pose
    # within 10 deg of +x and -z (hand placed), so only the y axis (both poses within 1.5 deg)
    # is comparable; its scale agrees with the multi-position fit to 1e-3
    acc = read_imu_mapped(d / "xsens_acc.mat", TRIAD_FILE_MAPPING).imu
    fit = calibrate_accel(acc.t_gps_s, acc.f_ib_b_mps2, 9.81744)
    assert np.allclose(fit.calibration.K, res.accel.K, rtol=1e-6)
    u = fit.calibration.correct(fit.pose_means)
    six, tilt = six_position_from_poses(fit.pose_means, 9.81744, u)
    print("six-position tilts (deg)", np.round(np.degrees(tilt), 2), "K", six.K)
    assert np.all(np.degrees(tilt[2:4]) < 1.5)
    assert abs(six.K[1] / res.accel.K[1] - 1.0) < 1e-3
