"""Initial alignment on synthesised IMU data: exact rates from the Earth model + biases/noise.

At rest the sensors measure exactly ``f_ib_b = -C_n_b g_n`` and ``omega_ib_b = C_n_b omega_ie_n``
(``omega_ie_n = [Omega cos L, 0, -Omega sin L]``). Every bound below is the first-order error
budget of the method, stated next to its test (see also the module docstring):

- levelling: an accelerometer bias b_a tilts the solution by |b_a x f| / g^2 <= |b_a| / g;
- gyrocompass: heading error = -b_E / (Omega cos L) - eps_N tan L (b_E the NED east component of
  the gyro bias, eps_N the north tilt error), plus white noise: the mean of T seconds of ARW N
  has sd N / sqrt(T), divided by Omega cos L for the heading and by g for the tilt (VRW).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tightnav.constants import OMEGA_IE_RADPS
from tightnav.earth import gravity_ned
from tightnav.imu.data import ImuData
from tightnav.ins.alignment import (
    align_moving,
    align_static,
    choose_alignment,
    detect_motion,
    gyrocompass,
    is_static,
    levelling,
    static_coarse_alignment,
)
from tightnav.rotation import euler321_to_dcm, log_so3

MG = 9.80665e-3  # m/s^2 per milli-g
DEG_H = math.pi / 180.0 / 3600.0  # rad/s per deg/h
ARW = math.pi / 180.0 / 60.0  # rad/sqrt(s) per deg/sqrt(h)
VRW = 1.0 / 60.0  # m/s/sqrt(s) per m/s/sqrt(h)


def _true_static(L, h, rpy):
    C_b_n = euler321_to_dcm(*rpy)
    g_n = gravity_ned(L, h)
    w_n = np.array([OMEGA_IE_RADPS * math.cos(L), 0.0, -OMEGA_IE_RADPS * math.sin(L)])
    return C_b_n, -C_b_n.T @ g_n, C_b_n.T @ w_n


def _err(C_est, C_true):
    """Attitude error vector eps (rad, NED) with C_est = exp([eps x]) C_true."""
    return log_so3(C_est @ C_true.T)


def _tilt(C_est, C_true):
    """Tilt error (rad): angle between the estimated and the true down axis seen in body axes
    (the third rows of C_b_n); independent of any heading error."""
    c = np.clip(C_est[2] @ C_true[2], -1.0, 1.0)
    return (
        float(np.arccos(c)) if c < 0.999 else float(np.linalg.norm(np.cross(C_est[2], C_true[2])))
    )


def _static_imu(L, h, rpy, T_s, dt=0.01, b_a=None, b_g=None, vrw=0.0, arw=0.0, seed=0, t0=1e9):
    C, f, w = _true_static(L, h, rpy)
    n = int(round(T_s / dt))
    rng = np.random.default_rng(seed)
    f_s = f + (0.0 if b_a is None else b_a) + rng.normal(0.0, vrw / math.sqrt(dt), (n, 3))
    w_s = w + (0.0 if b_g is None else b_g) + rng.normal(0.0, arw / math.sqrt(dt), (n, 3))
    t = t0 + dt * np.arange(1, n + 1)
    return C, ImuData(t, dtheta_rad=w_s * dt, dvel_mps=f_s * dt)


ATTITUDES_DEG = [
    (0.0, 0.0, 0.0),
    (3.0, -2.0, 45.0),
    (-20.0, 15.0, -170.0),
    (170.0, -60.0, 179.9),
    (45.0, 80.0, -90.0),
]


@pytest.mark.parametrize("rpy_deg", ATTITUDES_DEG)
@pytest.mark.parametrize("lat_deg", [-60.0, 0.0, 45.0])
def test_error_free_alignment_is_exact(rpy_deg, lat_deg):
    L = math.radians(lat_deg)
    rpy = np.radians(rpy_deg)
    C, f, w = _true_static(L, 0.0, rpy)
    roll, pitch = levelling(f)
    yaw = gyrocompass(w, roll, pitch)
    assert np.linalg.norm(_err(euler321_to_dcm(roll, pitch, yaw), C)) < 1e-9
    C_seed = static_coarse_alignment(f, w, L, 0.0)
    assert np.linalg.norm(_err(C_seed, C)) < 1e-9
    assert abs(np.linalg.det(C_seed) - 1.0) < 1e-12


@pytest.mark.parametrize("rpy_deg", ATTITUDES_DEG[:4])
def test_levelling_accelerometer_bias_bound(rpy_deg):
    """0.5 mg bias in 20 directions: tilt error = |b x f|/g^2 (to 1%), always <= |b|/g (0.029 deg).

    For a level body the roll and pitch errors are individually -b_y/g and b_x/g.
    """
    L = math.radians(45.0)
    rpy = np.radians(rpy_deg)
    C, f, w = _true_static(L, 0.0, rpy)
    g = np.linalg.norm(f)
    bound = 0.5 * MG / g  # 5.0e-4 rad = 0.0286 deg
    rng = np.random.default_rng(3)
    for _ in range(20):
        b = rng.normal(size=3)
        b *= 0.5 * MG / np.linalg.norm(b)
        roll, pitch = levelling(f + b)
        eps = _err(euler321_to_dcm(roll, pitch, rpy[2]), C)
        tilt = math.hypot(eps[0], eps[1])
        predicted = np.linalg.norm(np.cross(b, f)) / g**2
        assert tilt == pytest.approx(predicted, rel=0.01, abs=1e-8)
        assert tilt <= bound * 1.001
    # level body: per-axis errors
    _, f0, _ = _true_static(L, 0.0, [0.0, 0.0, 0.3])
    b = np.array([0.3, -0.4, 0.1]) * MG
    roll, pitch = levelling(f0 + b)
    assert roll == pytest.approx(-b[1] / g, rel=1e-3)
    assert pitch == pytest.approx(b[0] / g, rel=1e-3)


@pytest.mark.parametrize("lat_deg", [10.0, 45.0, -60.0])
@pytest.mark.parametrize("rpy_deg", ATTITUDES_DEG[:3])
def test_gyrocompass_bias_first_order_prediction(lat_deg, rpy_deg):
    """Noise-free, nav-grade biases (0.01 deg/h gyro, 25 ug accel in fixed directions).

    Heading error eps_D must equal -b_E/(Omega cos L) - eps_N tan L to 2% (first order).
    At 45 deg the gyro term alone is 0.01 deg/h / (15.04 deg/h * cos 45) = 9.4e-4 rad (0.054 deg).
    """
    L = math.radians(lat_deg)
    rpy = np.radians(rpy_deg)
    C, f, w = _true_static(L, 0.0, rpy)
    b_g_n = np.array([0.3, -0.8, 0.5]) / math.sqrt(0.98) * 0.01 * DEG_H  # |b_g| = 0.01 deg/h
    b_a_n = np.array([0.6, 0.64, -0.48]) * 0.025 * MG
    b_g, b_a = C.T @ b_g_n, C.T @ b_a_n
    roll, pitch = levelling(f + b_a)
    yaw = gyrocompass(w + b_g, roll, pitch)
    eps = _err(euler321_to_dcm(roll, pitch, yaw), C)
    hor = OMEGA_IE_RADPS * math.cos(L)
    predicted = -b_g_n[1] / hor - eps[0] * math.tan(L)
    assert eps[2] == pytest.approx(predicted, rel=0.02, abs=2e-7)
    bound = np.linalg.norm(b_g_n) / hor + np.linalg.norm(b_a_n) / 9.8 * abs(math.tan(L))
    assert abs(eps[2]) <= bound
    # the seed's N B^-1 construction sees the same heading error (to 5%)
    eps_seed = _err(static_coarse_alignment(f + b_a, w + b_g, L, 0.0), C)
    assert eps_seed[2] == pytest.approx(eps[2], rel=0.05, abs=2e-6)


def test_align_static_navigation_grade_with_noise():
    """300 s at 100 Hz, 45 deg N, navigation grade: 0.01 deg/h + ARW 0.002 deg/sqrt(h) gyros,
    25 ug + VRW 0.0005 m/s/sqrt(h) accelerometers, seeded noise.

    Bounds (each the sum of bias term and 4 sd of the white-noise term):
      tilt    <= |b_a|/g + 4 VRW/sqrt(T)/g
      heading <= |b_g|/(Omega cos L) + tilt_bound tan L + 4 ARW/sqrt(T)/(Omega cos L)
    """
    L, h = math.radians(45.0), 120.0
    rpy = np.radians([2.0, -1.5, 123.0])
    T = 300.0
    b_g = np.array([0.006, -0.006, 0.0048]) * DEG_H  # |b_g| = 0.00974 deg/h
    b_a = np.array([15.0, -15.0, 12.0]) * 1e-3 * MG  # |b_a| = 24.4 ug
    arw, vrw = 0.002 * ARW, 0.0005 * VRW
    C, imu = _static_imu(L, h, rpy, T, b_a=b_a, b_g=b_g, arw=arw, vrw=vrw, seed=11)
    res = align_static(imu, L, h)
    g = np.linalg.norm(gravity_ned(L, h))
    hor = OMEGA_IE_RADPS * math.cos(L)
    tilt_bound = np.linalg.norm(b_a) / g + 4 * vrw / math.sqrt(T) / g
    head_bound = np.linalg.norm(b_g) / hor + tilt_bound * math.tan(L) + 4 * arw / math.sqrt(T) / hor
    eps = _err(res.C_b_n, C)
    tilt = _tilt(res.C_b_n, C)
    print(
        f"nav grade: tilt {tilt:.2e} rad (bound {tilt_bound:.2e}), heading {eps[2]:.2e} rad "
        f"(bound {head_bound:.2e} = {math.degrees(head_bound):.3f} deg)"
    )
    assert tilt <= tilt_bound
    assert abs(eps[2]) <= head_bound
    assert res.stats.n_samples == 30000
    assert res.stats.duration_s == pytest.approx(T)
    # predicted noise-only sd of the heading, ARW/sqrt(T)/(Omega cos L): within 10% of truth
    assert res.stats.yaw_sd_rad == pytest.approx(arw / math.sqrt(T) / hor, rel=0.1)
    # the seed's construction: same heading budget
    res_seed = align_static(imu, L, h, method="seed")
    eps_seed = _err(res_seed.C_b_n, C)
    print(f"seed N B^-1: tilt {_tilt(res_seed.C_b_n, C):.2e} rad, heading {eps_seed[2]:.2e} rad")
    assert abs(eps_seed[2]) <= head_bound
    assert res.stats.seed_vs_levelling_rad < head_bound
    # its tilt carries the vertical gyro error: b_D / (2 Omega cos L) to first order, so bounded
    # by (|b_g| + 4 ARW / sqrt(T)) / (2 Omega cos L) (1.8e-3 rad here)
    assert _tilt(res_seed.C_b_n, C) <= (np.linalg.norm(b_g) + 4 * arw / math.sqrt(T)) / (2 * hor)


def test_align_static_window_and_mems_heading_is_poor():
    """Window selection by time; a MEMS gyro (10 deg/h bias) cannot gyrocompass (seed, sec. 4).

    With |b_g| = 10 deg/h against Omega cos 45 = 10.6 deg/h the bias term of the bound is ~0.94,
    i.e. the heading is essentially undetermined: the test asserts the error is large (> 10 deg)
    while roll and pitch still meet the levelling bound (|b_a| = 2 mg -> 0.115 deg).
    """
    L = math.radians(45.0)
    rpy = np.radians([1.0, 2.0, 30.0])
    b_g = np.array([0.0, 10.0, 0.0]) * DEG_H
    b_a = np.array([2.0, 0.0, 0.0]) * MG
    C, imu = _static_imu(L, 0.0, rpy, 120.0, b_a=b_a, b_g=b_g)
    res = align_static(imu, L, 0.0, t_start=imu.t_gps_s[0] + 10.0, duration_s=60.0)
    assert res.stats.n_samples == 6000
    eps = _err(res.C_b_n, C)
    assert _tilt(res.C_b_n, C) <= np.linalg.norm(b_a) / 9.8 * 1.001
    assert abs(math.degrees(eps[2])) > 10.0
    with pytest.raises(ValueError):
        align_static(imu, L, 0.0, t_start=imu.t_gps_s[-1] + 1.0, duration_s=10.0)


def _moving_case(rng, speed, yaw, a_along):
    """Vehicle with body x along the velocity (no side slip), on a slope, turning."""
    pitch = rng.uniform(-0.08, 0.08)
    roll = rng.uniform(-0.05, 0.05)
    C = euler321_to_dcm(roll, pitch, yaw)
    x_n = C[:, 0]
    y_h = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    v_n = speed * x_n
    a_n = a_along * x_n + rng.uniform(-1.0, 1.0) * y_h  # along-track + centripetal
    f_b = C.T @ (a_n - gravity_ned(math.radians(40.0), 0.0))
    return C, f_b, v_n, a_n


def test_align_moving_yaw_within_2deg_above_2mps():
    """Yaw = atan2(v_E, v_N) within 2 deg for speeds 2..30 m/s (300 seeded trials).

    GNSS velocity noise 0.05 m/s per axis averaged over 10 epochs (sd 0.016 m/s): at 2 m/s the
    yaw sd is 0.016/2 rad = 0.45 deg, so 2 deg is > 4 sd; faster is better.
    """
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(300):
        speed = rng.uniform(2.0, 30.0)
        yaw = rng.uniform(-math.pi, math.pi)
        C, f_b, v_n, a_n = _moving_case(rng, speed, yaw, rng.uniform(-1.0, 1.0))
        v_meas = v_n + rng.normal(0.0, 0.05, (10, 3)).mean(axis=0)
        _, _, yaw_est = align_moving(f_b, v_meas)
        d = math.degrees(abs((yaw_est - yaw + math.pi) % (2 * math.pi) - math.pi))
        worst = max(worst, d)
    print(f"moving alignment: worst yaw error {worst:.2f} deg")
    assert worst < 2.0
    with pytest.raises(ValueError):
        align_moving(f_b, np.array([1.0, 1.0, 0.0]))


def test_align_moving_tilt_with_and_without_gnss_acceleration():
    """Without a_eb_n the tilt error is the vehicle acceleration's: <= |a_h| / g (first order,
    1% slack); with a_eb_n given it drops to the accelerometer bias level (0.5 mg -> <= |b|/g)."""
    rng = np.random.default_rng(8)
    b_a = np.array([0.3, 0.4, 0.0]) * MG / 0.5 * 0.5  # |b_a| = 0.5 mg
    for _ in range(50):
        C, f_b, v_n, a_n = _moving_case(rng, 10.0, rng.uniform(-3, 3), rng.uniform(-2.0, 2.0))
        roll, pitch, yaw = align_moving(f_b + b_a, v_n)
        eps = _err(euler321_to_dcm(roll, pitch, yaw), C)
        a_h = math.hypot(a_n[0], a_n[1])
        assert math.hypot(eps[0], eps[1]) <= (a_h + np.linalg.norm(b_a)) / 9.8 * 1.01
        roll, pitch, yaw = align_moving(f_b + b_a, v_n, a_eb_n=a_n)
        eps = _err(euler321_to_dcm(roll, pitch, yaw), C)
        assert math.hypot(eps[0], eps[1]) <= np.linalg.norm(b_a) / 9.8 * 1.01


def _motion_imu(seed=2):
    """30 s static, 20 s manoeuvring, 30 s static at 100 Hz, MEMS noise."""
    dt = 0.01
    t = dt * np.arange(1, 8001)
    rng = np.random.default_rng(seed)
    _, f0, w0 = _true_static(math.radians(45.0), 0.0, [0.02, -0.01, 1.0])
    w = w0 + rng.normal(0.0, 1e-3, (t.size, 3))
    f = f0 + rng.normal(0.0, 0.02, (t.size, 3))
    mov = (t > 30.0) & (t <= 50.0)
    tm = t[mov] - 30.0
    w[mov, 2] += 0.2 * np.sin(2 * np.pi * 0.1 * tm) + 0.05
    f[mov, 0] += 1.0 * np.sin(2 * np.pi * 0.07 * tm) + 0.3
    f[mov, 1] += 0.5 * np.cos(2 * np.pi * 0.1 * tm)
    return t, mov, ImuData(1e9 + t, w, f)


def test_detect_motion_and_choose_alignment():
    t, mov, imu = _motion_imu()
    moving = detect_motion(imu, window_s=1.0)
    edge = 0.6  # half a window plus margin
    static_core = ~mov & ((t < 30.0 - edge) | (t > 50.0 + edge))
    moving_core = mov & (t > 30.0 + edge) & (t < 50.0 - edge)
    assert not moving[static_core].any()
    assert moving[moving_core].all()
    w, f = imu.rates()
    assert is_static(f[:1000], w[:1000])
    assert not is_static(f[3500:3600], w[3500:3600])
    t0 = imu.t_gps_s[0] - 0.01
    assert choose_alignment(imu, t0, 20.0) == "static"
    assert choose_alignment(imu, t0 + 35.0, 5.0) == "wait"
    assert choose_alignment(imu, t0 + 35.0, 5.0, speed_mps=5.0) == "moving"


def test_seed_construction_vertical_gyro_error_tilts_about_east():
    """Noise-free check of the first-order finding in static_coarse_alignment's docstring: a
    vertical gyro bias b_D leaves the heading alone and tilts about east by b_D/(2 Omega cos L)."""
    L = math.radians(30.0)
    C, f, w = _true_static(L, 0.0, [0.0, 0.0, 0.0])
    b_D = 0.05 * DEG_H
    eps = _err(static_coarse_alignment(f, w + C.T @ np.array([0.0, 0.0, b_D]), L, 0.0), C)
    hor = OMEGA_IE_RADPS * math.cos(L)
    assert abs(eps[1]) == pytest.approx(b_D / (2 * hor), rel=0.02)
    assert abs(eps[2]) < 0.02 * b_D / hor
    assert abs(eps[0]) < 0.02 * b_D / hor
