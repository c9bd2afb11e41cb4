"""Tests of tightnav.imu.thermal on simulated thermal-drift data with exact truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tightnav.errors import ConfigError, InputFileError
from tightnav.imu.data import ImuData
from tightnav.imu.thermal import (
    ThermalModel,
    compensate,
    fit_bias_model,
    fit_thermal,
    temperature_rate,
)

RATE_HZ = 10.0
DURATION_S = 3 * 3600.0
SIGMA_G = math.radians(0.3) / 60.0 * math.sqrt(RATE_HZ)  # ARW 0.3 deg/sqrt(h), per sample
SIGMA_A = 0.03 / 60.0 * math.sqrt(RATE_HZ)  # VRW 0.03 m/s/sqrt(h), per sample
SIGMA_T = 0.01  # temperature sensor noise (degC)
WINDOW_S = 60.0

# seed coefficients a, b, c, e, f, g, h per channel (rows: gyro x y z in rad/s, accel x y z m/s^2)
COEF = np.array(
    [
        [2.0e-9, -3.0e-7, 1.2e-5, 0.8, 2.0e-3, -3.0e-5, 1.0e-3],
        [-1.5e-9, 2.0e-7, -8.0e-6, -0.5, -1.0e-3, 2.0e-5, -2.0e-3],
        [1.0e-9, 1.0e-7, 5.0e-6, 0.3, 1.5e-3, 1.0e-5, 5.0e-4],
        [4.0e-8, -5.0e-6, 3.0e-4, 20.0, 5.0e-2, -8.0e-4, 2.0e-2],
        [-3.0e-8, 2.0e-6, -2.0e-4, -10.0, -3.0e-2, 5.0e-4, -1.0e-2],
        [2.0e-8, 3.0e-6, 1.0e-4, 15.0, 4.0e-2, 3.0e-4, 3.0e-2],
    ]
)
#: references removed before fitting: Earth rate and specific force in body axes (static IMU)
REF_W = np.array([5.1e-5, 0.0, -5.2e-5])
REF_F = np.array([0.0, 0.0, -9.806])


def seed_model(coef: np.ndarray, T: np.ndarray, D: np.ndarray) -> np.ndarray:
    """The seed's formula, term by term: (N, k) for coefficient rows (k, 7)."""
    a, b, c, e, f, g, h = (coef[:, i][None, :] for i in range(7))
    T, D = T[:, None], D[:, None]
    return a * T**3 + b * T**2 + c * T + e * D**2 + f * D + g * T * D + h


def temperature_profile(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heating 20 -> 60 degC and cooling back over the record, with a 15-minute ripple:
    (T degC, dT/dt degC/s), exact."""
    P = DURATION_S
    T = 20.0 + 20.0 * (1.0 - np.cos(2 * np.pi * t / P)) + 2.0 * np.sin(2 * np.pi * t / 900.0)
    D = 20.0 * 2 * np.pi / P * np.sin(2 * np.pi * t / P) + 2.0 * 2 * np.pi / 900.0 * np.cos(
        2 * np.pi * t / 900.0
    )
    return T, D


def simulate(seed: int = 7, coef_fn=None) -> tuple[ImuData, np.ndarray]:
    """Static IMU through a heating/cooling cycle: output = reference + B(T, dT) + white noise;
    the temperature channel has white noise SIGMA_T. Returns the record and the true bias."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(DURATION_S * RATE_HZ)) / RATE_HZ
    T, D = temperature_profile(t)
    B = seed_model(COEF, T, D) if coef_fn is None else coef_fn(T, D)
    w = REF_W + B[:, :3] + rng.standard_normal((t.size, 3)) * SIGMA_G
    f = REF_F + B[:, 3:] + rng.standard_normal((t.size, 3)) * SIGMA_A
    Tm = T + rng.standard_normal(t.size) * SIGMA_T
    return ImuData(t, w, f, temp_c=Tm, nominal_dt_s=1.0 / RATE_HZ), B


def window_means(x: np.ndarray, n: int) -> np.ndarray:
    m = x.shape[0] // n
    return x[: m * n].reshape(m, n, -1).mean(axis=1)


def residual_stats(imu: ImuData) -> tuple[np.ndarray, np.ndarray]:
    """RMS and max |.| of the WINDOW_S means of output − reference, in units of the white-noise
    standard deviation of such a mean (sigma/sqrt(n)), per channel."""
    w, f = imu.rates()
    n = int(WINDOW_S * RATE_HZ)
    r = np.column_stack([w - REF_W, f - REF_F])
    z = window_means(r, n) / (np.array([SIGMA_G] * 3 + [SIGMA_A] * 3) / math.sqrt(n))
    return np.sqrt(np.mean(z**2, axis=0)), np.max(np.abs(z), axis=0)


def test_temperature_rate_exact_on_quadratic():
    t = np.arange(0.0, 600.0, 0.1)
    T = 20.0 + 0.01 * t + 2e-5 * t**2
    D = temperature_rate(t, T, smooth_s=30.0)
    assert np.allclose(D, 0.01 + 4e-5 * t, atol=1e-10)


def test_seed_coefficients_match_evaluation():
    rng = np.random.default_rng(1)
    T = rng.uniform(-10.0, 70.0, 500)
    D = rng.uniform(-0.05, 0.05, 500)
    model = fit_bias_model(T, D, seed_model(COEF, T, D))  # noise free: exact fit
    b = model.bins[0]
    assert np.allclose(b.seed_coefficients().T, COEF, rtol=1e-6, atol=1e-18)
    T2, D2 = rng.uniform(0, 60, 50), rng.uniform(-0.02, 0.02, 50)
    assert np.allclose(
        model.evaluate(T2, D2), seed_model(b.seed_coefficients().T, T2, D2), rtol=1e-9, atol=1e-12
    )


def test_compensation_reaches_noise_floor(tmp_path):
    """Criterion: after compensation, the 60 s means of output − reference behave as white
    noise means: RMS < 1.3 sigma/sqrt(n) and max < 5 sigma/sqrt(n) (n = 600 samples; 180
    windows per channel: the RMS of pure noise would be 1 +- 0.05)."""
    imu, B = simulate()
    rms0, _ = residual_stats(imu)
    assert np.all(rms0 > 20.0)  # the drift is far above the noise floor before compensation
    model = fit_thermal(imu, reference_gyro_radps=REF_W, reference_accel_mps2=REF_F)
    out = compensate(imu, model)
    rms, mx = residual_stats(out)
    print("\nwindow-mean residual / (sigma/sqrt(n)): before", np.round(rms0, 1))
    print("after: rms", np.round(rms, 2), "max", np.round(mx, 2))
    assert np.all(rms < 1.3) and np.all(mx < 5.0)
    # JSON round trip gives the same compensation
    p = tmp_path / "thermal.json"
    model.save(p)
    back = ThermalModel.load(p)
    out2 = compensate(imu, back)
    assert np.allclose(out2.f_ib_b_mps2, out.f_ib_b_mps2, atol=1e-12)
    assert np.allclose(out2.omega_ib_b_radps, out.omega_ib_b_radps, atol=1e-14)
    # increments in, increments out
    inc = compensate(imu.as_increments(), model)
    assert inc.is_increments and np.allclose(inc.rates()[0], out.omega_ib_b_radps, atol=1e-12)


def test_without_reference_t_ref():
    """Fitted on the raw outputs (h holds gravity and Earth rate): compensating relative to a
    reference temperature removes only the change of the bias."""
    imu, B = simulate(seed=8)
    model = fit_thermal(imu)
    out = compensate(imu, model, t_ref_c=25.0)
    w, f = out.rates()
    expect = seed_model(COEF, np.array([25.0]), np.array([0.0]))[0]
    n = int(WINDOW_S * RATE_HZ)
    resid = np.column_stack([w - REF_W, f - REF_F]) - expect
    z = window_means(resid, n) / (np.array([SIGMA_G] * 3 + [SIGMA_A] * 3) / math.sqrt(n))
    assert np.all(np.sqrt(np.mean(z**2, axis=0)) < 1.3)


def test_piecewise_bins():
    """A bias whose law changes at 40 degC: one global polynomial leaves residual drift, two
    bins split at 40 degC reach the noise floor."""
    coef_hi = COEF * np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0, 1.0])
    mid = seed_model(COEF, np.array([40.0]), np.array([0.0])) - seed_model(
        coef_hi, np.array([40.0]), np.array([0.0])
    )
    coef_hi[:, 6] += mid[0]  # continuous at 40 degC, different slope and curvature above

    def law(T: np.ndarray, D: np.ndarray) -> np.ndarray:
        return np.where((T < 40.0)[:, None], seed_model(COEF, T, D), seed_model(coef_hi, T, D))

    imu, _ = simulate(seed=9, coef_fn=law)
    kw = dict(reference_gyro_radps=REF_W, reference_accel_mps2=REF_F)
    rms1, _ = residual_stats(compensate(imu, fit_thermal(imu, **kw)))
    model2 = fit_thermal(imu, breakpoints_c=[40.0], **kw)
    assert len(model2.bins) == 2 and model2.bins[1].t_min_c == 40.0
    rms2, mx2 = residual_stats(compensate(imu, model2))
    print("\nglobal fit rms", np.round(rms1, 2), "two bins rms", np.round(rms2, 2))
    assert np.max(rms1) > 2.0
    # the measured temperature (noise 0.01 degC) puts a few samples near 40 degC in the wrong
    # bin; that is below the floor
    assert np.all(rms2 < 1.3) and np.all(mx2 < 5.0)


def test_errors(tmp_path):
    imu, _ = simulate()
    with pytest.raises(ConfigError, match="too few"):
        fit_thermal(imu, breakpoints_c=[65.0])
    with pytest.raises(ConfigError, match="increase"):
        fit_thermal(imu, breakpoints_c=[40.0, 30.0])
    no_temp = ImuData(imu.t_gps_s, imu.omega_ib_b_radps, imu.f_ib_b_mps2)
    with pytest.raises(ConfigError, match="temperature"):
        fit_thermal(no_temp)
    p = tmp_path / "x.json"
    p.write_text("{}")
    with pytest.raises(InputFileError, match="x.json"):
        ThermalModel.load(p)
