"""Tests of tightnav.imu.errors: the simulated IMU errors have the requested statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tightnav.imu.data import ImuData
from tightnav.imu.errors import (
    PRESETS,
    ImuErrorModel,
    accel_noise_psd_m2ps3,
    apply,
    arw_from_psd_deg_sqrt_h,
    filter_psds,
    gyro_bias_psd_rad2ps3,
    gyro_noise_psd_rad2ps,
    gyro_rrw_psd_rad2ps3,
    preset,
    randomized,
    rrw_from_psd_deg_h_sqrt_h,
    vrw_from_psd_mps_sqrt_h,
)

DT = 0.01
DEG = math.pi / 180.0


def zeros_imu(n, dt=DT, t0=0.0):
    t = t0 + dt * np.arange(1, n + 1)
    return ImuData(t, dtheta_rad=np.zeros((n, 3)), dvel_mps=np.zeros((n, 3)), nominal_dt_s=dt)


def oadev(increments, dt, m):
    """Overlapping Allan deviation of a rate whose increments are given, at tau = m dt."""
    theta = np.concatenate([[0.0], np.cumsum(increments)])
    tau = m * dt
    d = theta[2 * m :] - 2.0 * theta[m:-m] + theta[: -2 * m]
    return math.sqrt(np.mean(d * d) / (2.0 * tau * tau))


def test_psd_conversions():
    # 1 deg/sqrt(h) = pi/180/60 rad/sqrt(s)
    assert gyro_noise_psd_rad2ps(1.0) == pytest.approx((math.pi / 180 / 60) ** 2, rel=1e-15)
    assert gyro_noise_psd_rad2ps(0.3) == pytest.approx(7.615e-9, rel=1e-3)
    assert accel_noise_psd_m2ps3(0.06) == pytest.approx(1e-6, rel=1e-12)
    assert gyro_rrw_psd_rad2ps3(1.0) == pytest.approx((math.pi / 180 / 3600 / 60) ** 2)
    assert gyro_bias_psd_rad2ps3(3600.0 / DEG * 1e-3, 100.0) == pytest.approx(2e-8)
    for x in (0.002, 0.15, 2.0):
        assert arw_from_psd_deg_sqrt_h(gyro_noise_psd_rad2ps(x)) == pytest.approx(x, rel=1e-14)
        assert vrw_from_psd_mps_sqrt_h(accel_noise_psd_m2ps3(x)) == pytest.approx(x, rel=1e-14)
        assert rrw_from_psd_deg_h_sqrt_h(gyro_rrw_psd_rad2ps3(x)) == pytest.approx(x, rel=1e-14)
    p = filter_psds(PRESETS["tactical"])
    assert p["gyro_noise_psd_rad2ps"] == pytest.approx(np.full(3, gyro_noise_psd_rad2ps(0.1)))


def test_presets_are_ordered_by_grade():
    names = ["consumer-mems", "industrial-mems", "tactical", "navigation"]
    assert list(PRESETS) == names
    arw = [PRESETS[n].gyro_arw_deg_sqrt_h[0] for n in names]
    gb = [abs(PRESETS[n].gyro_bias_deg_h[0]) for n in names]
    ab = [abs(PRESETS[n].accel_bias_mg[0]) for n in names]
    assert arw == sorted(arw, reverse=True) and gb == sorted(gb, reverse=True)
    assert ab == sorted(ab, reverse=True)
    with pytest.raises(ValueError, match="tactical"):
        preset("bogus")


def test_model_validation():
    with pytest.raises(ValueError, match="diagonal"):
        ImuErrorModel(gyro_misalignment_rad=np.eye(3) * 1e-3)
    with pytest.raises(ValueError, match="negative"):
        ImuErrorModel(gyro_arw_deg_sqrt_h=-1.0)
    with pytest.raises(ValueError, match="3 values"):
        ImuErrorModel(accel_bias_mg=[1.0, 2.0])
    with pytest.raises(ValueError, match="unknown"):
        ImuErrorModel.from_dict({"gyro_arw": 1.0})
    m = PRESETS["industrial-mems"]
    assert ImuErrorModel.from_dict(m.to_dict()) == m


@pytest.mark.parametrize("grade", list(PRESETS))
def test_arw_vrw_from_allan_slope_at_1s(grade):
    """Whole preset applied to a static record; sigma(1 s) of a white rate noise is N/sqrt(1 s).

    Bias instability and rate random walk add below 1 % at tau = 1 s for these grades; the
    statistical uncertainty of the overlapping estimate at 1 s over 30 min is ~2 %.
    """
    model = PRESETS[grade]
    n = 180_000
    out = apply(zeros_imu(n), model, np.random.default_rng(1))
    for j in range(3):
        sig = oadev(out.dtheta_rad[:, j], DT, 100)
        arw = sig * 60.0 / DEG  # rad/s at 1 s -> deg/sqrt(h)
        assert arw == pytest.approx(model.gyro_arw_deg_sqrt_h[j], rel=0.10)
        vrw = oadev(out.dvel_mps[:, j], DT, 100) * 60.0
        assert vrw == pytest.approx(model.accel_vrw_mps_sqrt_h[j], rel=0.10)
    if np.any(model.gyro_quantization_rad > 0):
        return  # quantisation (slope -1) lifts the curve below 1 s
    # the slope around 1 s is -1/2
    s01, s1 = oadev(out.dtheta_rad[:, 0], DT, 10), oadev(out.dtheta_rad[:, 0], DT, 100)
    assert math.log10(s1 / s01) == pytest.approx(-0.5, abs=0.05)


def test_constant_bias_within_sigma():
    model = ImuErrorModel(
        gyro_bias_deg_h=[10.0, -5.0, 2.0],
        accel_bias_mg=[1.0, -2.0, 0.5],
        gyro_arw_deg_sqrt_h=0.2,
        accel_vrw_mps_sqrt_h=0.05,
    )
    n = 60_000
    T = n * DT
    out = apply(zeros_imu(n), model, np.random.default_rng(7))
    bg = out.dtheta_rad.sum(0) / T / (DEG / 3600)
    ba = out.dvel_mps.sum(0) / T / 9.80665e-3
    # sigma of the mean of white noise over T: N / sqrt(T)
    sg = 0.2 * DEG / 60 / math.sqrt(T) / (DEG / 3600)
    sa = 0.05 / 60 / math.sqrt(T) / 9.80665e-3
    assert np.all(np.abs(bg - model.gyro_bias_deg_h) < 3 * sg)
    assert np.all(np.abs(ba - model.accel_bias_mg) < 3 * sa)
    assert sg < 1.0 and sa < 0.01  # the test is sharp


def test_gauss_markov_bias_statistics():
    sigma, T = 5.0, 20.0
    model = ImuErrorModel(gyro_bias_instability_deg_h=sigma, gyro_bias_corr_time_s=T)
    n = 2_000_000  # 20000 s = 1000 correlation times
    out = apply(zeros_imu(n), model, np.random.default_rng(3))
    b = out.dtheta_rad / DT / (DEG / 3600)
    # standard deviation ~ sigma (1000 T: relative uncertainty ~ sqrt(2 T / (n dt)) ~ 4.5 %)
    assert np.std(b, axis=0) == pytest.approx(np.full(3, sigma), rel=0.15)
    # autocorrelation at lag T is exp(-1)
    lag = int(T / DT)
    x = b[:, 0] - b[:, 0].mean()
    rho = np.dot(x[:-lag], x[lag:]) / np.dot(x, x)
    assert rho == pytest.approx(math.exp(-1.0), abs=0.08)


def test_rate_random_walk_allan():
    K = 2.0  # deg/h/sqrt(h)
    model = ImuErrorModel(gyro_rrw_deg_h_sqrt_h=K)
    n = 400_000
    sig = []
    for seed in range(4):
        out = apply(zeros_imu(n, dt=0.1), model, np.random.default_rng(seed))
        m = 2000  # tau = 200 s
        sig.append(oadev(out.dtheta_rad[:, 1], 0.1, m) ** 2)
    # sigma(tau) = K sqrt(tau / 3), K in rad/s/sqrt(s)
    Ks = K * DEG / 3600 / 60
    expect = Ks * math.sqrt(200.0 / 3.0)
    assert math.sqrt(np.mean(sig)) == pytest.approx(expect, rel=0.2)


def test_scale_and_misalignment_recovered_by_least_squares():
    rng = np.random.default_rng(11)
    n = 5000
    w_true = rng.normal(0, 1.0, (n, 3))  # rad/s, rotating input
    f_true = rng.normal(0, 9.8, (n, 3))  # m/s², many attitudes
    imu = ImuData(DT * np.arange(1, n + 1), w_true, f_true, nominal_dt_s=DT)
    model = PRESETS["industrial-mems"]
    rnd = randomized(model, np.random.default_rng(2))
    out = apply(imu, rnd, rng)
    w_meas, f_meas = out.rates()
    for x, y, M, b in (
        (w_true, w_meas, rnd.gyro_matrix(), rnd.gyro_bias_deg_h * DEG / 3600),
        (f_true, f_meas, rnd.accel_matrix(), rnd.accel_bias_mg * 9.80665e-3),
    ):
        X = np.hstack([x, np.ones((n, 1))])
        sol, *_ = np.linalg.lstsq(X, y, rcond=None)
        M_est, b_est = sol[:3].T, sol[3]
        K = np.diag(M_est)
        S = M_est / K[:, None] - np.eye(3)
        K_true = np.diag(M)
        S_true = M / K_true[:, None] - np.eye(3)
        # white noise of 0.15 deg/sqrt(h) at 100 Hz: 0.025 deg/s per sample, 5000 samples
        assert np.abs(K - K_true).max() < 3e-5
        assert np.abs(S - S_true).max() < 3e-5
        assert np.abs(b_est - b).max() < 5e-4 * max(1.0, np.abs(b).max())
    assert np.abs(rnd.gyro_scale_ppm).max() > 10.0  # non-trivial


def test_seed_model_form():
    """meas = K (I + S) true + b exactly (no noise), for the seed's lower-triangular S_a."""
    S_a = np.array([[0, 0, 0], [1e-3, 0, 0], [-2e-3, 5e-4, 0]])
    model = ImuErrorModel(accel_scale_ppm=[100, -200, 300], accel_misalignment_rad=S_a)
    f = np.array([[0.0, 0.0, -9.8], [1.0, 2.0, 3.0]])
    imu = ImuData([0.01, 0.02], np.zeros((2, 3)), f, nominal_dt_s=0.01)
    out = apply(imu, model, np.random.default_rng(0))
    K = np.diag([1.0001, 0.9998, 1.0003])
    assert np.allclose(out.f_ib_b_mps2, f @ (K @ (np.eye(3) + S_a)).T, rtol=0, atol=1e-13)
    assert not out.is_increments


def test_randomized_spread():
    m = PRESETS["tactical"]
    draws = np.array([randomized(m, np.random.default_rng(s)).gyro_bias_deg_h for s in range(400)])
    assert np.std(draws, axis=0) == pytest.approx(np.abs(m.gyro_bias_deg_h), rel=0.1)


def test_quantization_does_not_accumulate():
    q = 1e-6
    model = ImuErrorModel(gyro_quantization_rad=q, accel_quantization_mps=1e-4)
    rng = np.random.default_rng(5)
    n = 20_000
    th = rng.normal(0, 3e-5, (n, 3)) + 2e-5
    dv = rng.normal(0, 1e-3, (n, 3))
    imu = ImuData(DT * np.arange(1, n + 1), dtheta_rad=th, dvel_mps=dv, nominal_dt_s=DT)
    out = apply(imu, model, rng)
    k = out.dtheta_rad / q
    assert np.abs(k - np.round(k)).max() < 1e-6
    err = np.cumsum(out.dtheta_rad - th, axis=0)
    assert np.abs(err).max() <= 0.5 * q * (1 + 1e-6)
    # the running-sum error is uniform in [-q/2, q/2] and independent from sample to sample
    # (the input moves by >> q per sample): Allan sigma(tau) = sqrt(3) Q / tau, Q = q / sqrt(12)
    for m in (1, 10):
        s = oadev(out.dtheta_rad[:, 0] - th[:, 0], DT, m)
        assert s == pytest.approx(math.sqrt(3.0) * q / math.sqrt(12.0) / (m * DT), rel=0.05)


def test_same_seed_same_output():
    m = PRESETS["consumer-mems"]
    a = apply(zeros_imu(1000), m, np.random.default_rng(42))
    b = apply(zeros_imu(1000), m, np.random.default_rng(42))
    c = apply(zeros_imu(1000), m, np.random.default_rng(43))
    assert np.array_equal(a.dtheta_rad, b.dtheta_rad) and np.array_equal(a.dvel_mps, b.dvel_mps)
    assert not np.array_equal(a.dtheta_rad, c.dtheta_rad)


def test_gauss_markov_irregular_sampling():
    """Jittered intervals take the per-sample recursion; the steady state is still sigma."""
    rng = np.random.default_rng(8)
    n = 200_000
    dt = 0.01 * (1.0 + 0.05 * rng.uniform(-1, 1, n))
    t = np.cumsum(dt)
    imu = ImuData(t, dtheta_rad=np.zeros((n, 3)), dvel_mps=np.zeros((n, 3)), nominal_dt_s=dt[0])
    model = ImuErrorModel(accel_bias_instability_mg=2.0, accel_bias_corr_time_s=2.0)
    out = apply(imu, model, rng)
    b = out.dvel_mps / imu.dt_s[:, None] / 9.80665e-3
    assert np.std(b, axis=0) == pytest.approx(np.full(3, 2.0), rel=0.1)
