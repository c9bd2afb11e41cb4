"""Transition matrix Φ of the TC filter against a numerical Jacobian of the mechanization.

The error growth over one short step is measured by running the reference mechanization
(:func:`tightnav.ins.mechanization.nav_equations_ecef`, Groves' form) from an estimate and from a
"truth" that differs from it by a small error state, and compared with Φ column by column.
"""

from __future__ import annotations

import numpy as np
import pytest

from tightnav.errors import ConfigError
from tightnav.frames import geodetic_to_ecef
from tightnav.fusion import states as st
from tightnav.imu.errors import gyro_noise_psd_rad2ps
from tightnav.ins.mechanization import nav_equations_ecef
from tightnav.rotation import euler321_to_dcm, exp_so3, log_so3

L_B, LAM_B, H_B = np.radians(48.78), np.radians(9.18), 320.0
R0 = np.asarray(geodetic_to_ecef(L_B, LAM_B, H_B), dtype=np.float64)
C0 = exp_so3(np.array([0.3, -0.2, 1.1]))
V0 = np.array([12.0, -7.0, 3.0])
F_B = np.array([1.5, -0.8, -9.6])
W_B = np.array([0.02, -0.05, 0.3])


def _propagate_error(x: np.ndarray, tau: float) -> np.ndarray:
    """Error after one step, started from estimate (R0, V0, C0) and truth = corrected(x)."""
    r_t = R0 - x[st.POS]
    v_t = V0 - x[st.VEL]
    C_t = exp_so3(-x[st.ATT]) @ C0
    # estimated IMU = truth + bias error: the estimate uses F_B, W_B; truth = F_B - x_ba
    r1, v1, C1 = nav_equations_ecef(tau, R0, C0, V0, F_B, W_B)
    r2, v2, C2 = nav_equations_ecef(tau, r_t, C_t, v_t, F_B - x[st.BA], W_B - x[st.BG])
    e = np.zeros(15)
    e[st.ATT] = log_so3(C1 @ C2.T)
    e[st.VEL] = v1 - v2
    e[st.POS] = r1 - r2
    e[st.BA] = x[st.BA]
    e[st.BG] = x[st.BG]
    return e


def test_transition_matrix_matches_numerical_jacobian() -> None:
    tau = 0.01
    Phi = st.transition_matrix(tau, C0, F_B, R0)
    steps = np.array([1e-6] * 3 + [1e-3] * 3 + [1.0] * 3 + [1e-4] * 3 + [1e-6] * 3)
    J = np.zeros((15, 15))
    for j in range(15):
        x = np.zeros(15)
        x[j] = steps[j]
        J[:, j] = (_propagate_error(x, tau) - _propagate_error(-x, tau)) / (2 * steps[j])
    # Φ is first order in τ: compare the τ-proportional part, tolerance O(τ²) terms
    D_phi = Phi[:15, :15] - np.eye(15)
    D_num = J - np.eye(15)
    # the blocks Φ models are reproduced to a few % of their τ-term (second-order terms)
    for rows, cols in (
        (st.ATT, st.ATT),
        (st.ATT, st.BG),
        (st.VEL, st.ATT),
        (st.VEL, st.VEL),
        (st.VEL, st.BA),
        (st.POS, st.VEL),
    ):
        a, b = D_phi[rows, cols], D_num[rows, cols]
        scale = np.abs(a).max()
        assert np.abs(a - b).max() < 0.02 * scale, (rows, cols, a, b)
    # gravity gradient F23: the radial part (2g/r) is what the seed models; the numerical
    # Jacobian has the full gradient (also ±g/r transverse terms), compare along the radial
    u = R0 / np.linalg.norm(R0)
    rad_phi = u @ D_phi[st.VEL, st.POS] @ u
    rad_num = u @ D_num[st.VEL, st.POS] @ u
    assert rad_phi == pytest.approx(rad_num, rel=0.01)
    assert rad_phi == pytest.approx(tau * 2 * 9.81 / 6.366e6, rel=0.01)
    # what Φ leaves out (position from attitude/acceleration) is second order in τ
    assert np.abs(D_num[st.POS, st.ATT]).max() < 2 * tau**2 * 10.0


def test_clock_transition_and_isb_layout() -> None:
    Phi = st.transition_matrix(2.0, np.eye(3), F_B, R0, n=st.n_states(3))
    assert Phi.shape == (19, 19)
    assert Phi[st.CLK, st.CLKD] == 2.0
    assert st.isb_index(1) == 17 and st.isb_index(2) == 18
    np.testing.assert_array_equal(Phi[17:, 17:], np.eye(2))
    with pytest.raises(ValueError):
        st.isb_index(0)


def test_q_prime_and_propagation() -> None:
    cfg = st.FilterConfig(
        gyro_noise_psd_rad2ps=1e-7,
        accel_noise_psd_m2ps3=1e-4,
        clock_phase_psd_m2ps=0.5,
        clock_freq_psd_m2ps3=0.2,
        isb_psd_m2ps=1e-3,
    )
    Q = st.q_prime(cfg, 0.5, n=18)
    np.testing.assert_allclose(np.diag(Q)[:3], 0.5e-7)
    np.testing.assert_allclose(np.diag(Q)[3:6], 0.5e-4)
    assert np.all(np.diag(Q)[6:9] == 0.0)
    assert Q[st.CLK, st.CLK] == 0.25 and Q[st.CLKD, st.CLKD] == pytest.approx(0.1)
    assert Q[17, 17] == pytest.approx(5e-4)
    # clock: P⁻ = Φ(P + Q/2)Φᵀ + Q/2, by hand for the 2x2 block
    P = st.initial_covariance(cfg, 2)
    Phi = st.transition_matrix(0.5, np.eye(3), F_B, R0, n=18)
    Pm = st.propagate_covariance(P, Phi, Q)
    p11, p22 = 10.0**2 + 0.125, 0.1**2 + 0.05
    assert Pm[st.CLK, st.CLK] == pytest.approx(p11 + 0.25 * p22 + 0.125)
    assert Pm[st.CLK, st.CLKD] == pytest.approx(0.5 * p22)
    np.testing.assert_allclose(Pm, Pm.T)


def test_psds_from_datasheet_units() -> None:
    p = st.psds_from_datasheet(0.3, 0.1, 10.0, 0.1, bias_corr_time_s=100.0)
    assert p["gyro_noise_psd_rad2ps"] == pytest.approx((0.3 * np.pi / 180 / 60) ** 2)
    assert p["gyro_noise_psd_rad2ps"] == pytest.approx(float(gyro_noise_psd_rad2ps(0.3)))
    assert p["accel_noise_psd_m2ps3"] == pytest.approx((0.1 / 60) ** 2)
    assert p["gyro_bias_psd_rad2ps3"] == pytest.approx(2 * (10 * np.pi / 180 / 3600) ** 2 / 100)
    assert p["accel_bias_psd_m2ps5"] == pytest.approx(2 * (0.1e-3 * 9.80665) ** 2 / 100)
    b = st.bias_sd_si(36.0, 1.0)
    assert b["init_gyro_bias_sd_radps"] == pytest.approx(np.radians(0.01))
    assert b["init_accel_bias_sd_mps2"] == pytest.approx(9.80665e-3)


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="method"):
        st.FilterConfig(method="ukf")
    with pytest.raises(ConfigError, match="k0"):
        st.FilterConfig(k0=3.0, k1=2.0)
    with pytest.raises(ConfigError, match="lever_arm"):
        st.FilterConfig(lever_arm_m=(1.0, 2.0))
    assert st.FilterConfig(init_att_sd_rad=0.1).init_att_sd_rad == (0.1, 0.1, 0.1)


def test_compiled_covariance_step_matches_reference() -> None:
    cfg = st.FilterConfig(isb_psd_m2ps=1e-3)
    n = st.n_states(2)
    rng = np.random.default_rng(0)
    A = rng.standard_normal((n, n))
    P = A @ A.T + np.eye(n)
    tau = 0.1
    grav = st.gravity_gradient_terms(R0)
    ref = st.propagate_covariance(
        P, st.transition_matrix(tau, C0, F_B, R0, n, grav), st.q_prime(cfg, tau, n)
    )
    q_rate = np.diag(st.q_prime(cfg, 1.0, n))
    got = st.covariance_step(P, tau, C0, F_B, R0, grav, q_rate)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_compiled_transition_equals_the_reference() -> None:
    """The compiled Φ (states.transition_nb: of the covariance step and the smoother) is
    states.transition_matrix."""
    from tightnav.constants import OMEGA_IE_RADPS
    from tightnav.fusion.states import gravity_gradient_terms, transition_matrix, transition_nb

    rng = np.random.default_rng(5)
    r = np.array([4157161.1, 671329.2, 4774767.0])
    grav = gravity_gradient_terms(r)
    for n in (17, 18, 19):
        C = euler321_to_dcm(*rng.uniform(-1.0, 1.0, 3))
        f = rng.normal(0.0, 5.0, 3) + np.array([0.0, 0.0, -9.81])
        tau = float(rng.uniform(0.01, 0.2))
        ref = transition_matrix(tau, C, f, r, n, grav)
        got = transition_nb(n, tau, C, f, r, grav[0], grav[1], OMEGA_IE_RADPS)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)
