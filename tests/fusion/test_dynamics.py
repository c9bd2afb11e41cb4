"""Transition matrix Φ of the filter against a numerical Jacobian of the mechanization, the
process noise and initial covariance per block, and the compiled forms.

The error growth over one short step is measured by running the reference mechanization
(:func:`tightnav.ins.mechanization.nav_equations_ecef`, Groves' form) from an estimate and from a
"truth" that differs from it by a small error state, and compared with Φ column by column —
with the optional scale-factor states too.
"""

from __future__ import annotations

import numpy as np
import pytest

from tightnav.constants import OMEGA_IE_RADPS
from tightnav.frames import geodetic_to_ecef
from tightnav.fusion import dynamics as dy
from tightnav.fusion.layout import StateLayout
from tightnav.ins.mechanization import nav_equations_ecef
from tightnav.options import Options
from tightnav.rotation import euler321_to_dcm, exp_so3, log_so3

L_B, LAM_B, H_B = np.radians(48.78), np.radians(9.18), 320.0
R0 = np.asarray(geodetic_to_ecef(L_B, LAM_B, H_B), dtype=np.float64)
C0 = exp_so3(np.array([0.3, -0.2, 1.1]))
V0 = np.array([12.0, -7.0, 3.0])
F_B = np.array([1.5, -0.8, -9.6])
W_B = np.array([0.02, -0.05, 0.3])
SF = StateLayout(("G",), scale_factors=True, clock=False)  # 21 states


def _propagate_error(x: np.ndarray, tau: float, lay: StateLayout) -> np.ndarray:
    """Error after one step, started from estimate (R0, V0, C0) and truth = corrected(x).

    The estimate integrates the corrected samples F_B, W_B; with bias and scale-factor states
    ``b = b̂ + x_b``, ``s = ŝ + x_s`` (ŝ = 0) the truth's are ``F_B − x_ba − F_B x_sa`` and
    ``W_B − x_bg − W_B x_sg`` to first order."""
    r_t = R0 - x[lay["POS"]]
    v_t = V0 - x[lay["VEL"]]
    C_t = exp_so3(-x[lay["ATT"]]) @ C0
    f_t = F_B - x[lay["BA"]]
    w_t = W_B - x[lay["BG"]]
    if lay.scale_factors:
        f_t = f_t - F_B * x[lay["SA"]]
        w_t = w_t - W_B * x[lay["SG"]]
    r1, v1, C1 = nav_equations_ecef(tau, R0, C0, V0, F_B, W_B)
    r2, v2, C2 = nav_equations_ecef(tau, r_t, C_t, v_t, f_t, w_t)
    e = x.copy()  # IMU-error states are constant over the step
    e[lay["ATT"]] = log_so3(C1 @ C2.T)
    e[lay["VEL"]] = v1 - v2
    e[lay["POS"]] = r1 - r2
    return e


@pytest.mark.parametrize("lay", [StateLayout(("G",), clock=False), SF], ids=["15", "21"])
def test_transition_matrix_matches_numerical_jacobian(lay) -> None:
    tau = 0.01
    n = lay.n
    Phi = dy.transition_matrix(tau, C0, F_B, R0, lay, omega_ib_b=W_B)
    steps = np.array([1e-6] * 3 + [1e-3] * 3 + [1.0] * 3 + [1e-4] * 3 + [1e-6] * 3 + [1e-4] * 6)
    J = np.zeros((n, n))
    for j in range(n):
        x = np.zeros(n)
        x[j] = steps[j]
        J[:, j] = (_propagate_error(x, tau, lay) - _propagate_error(-x, tau, lay)) / (2 * steps[j])
    # Φ is first order in τ: compare the τ-proportional part, tolerance O(τ²) terms
    D_phi = Phi - np.eye(n)
    D_num = J - np.eye(n)
    blocks = [("ATT", "ATT"), ("ATT", "BG"), ("VEL", "ATT"), ("VEL", "VEL"), ("VEL", "BA")]
    blocks += [("POS", "VEL")] + ([("VEL", "SA"), ("ATT", "SG")] if lay.scale_factors else [])
    # the blocks Φ models are reproduced to a few % of their τ-term (second-order terms)
    for rows, cols in blocks:
        a, b = D_phi[lay[rows], lay[cols]], D_num[lay[rows], lay[cols]]
        scale = np.abs(a).max()
        assert scale > 0
        assert np.abs(a - b).max() < 0.02 * scale, (rows, cols, a, b)
    # gravity gradient F23: the radial part (2g/r) is what the seed models; the numerical
    # Jacobian has the full gradient (also ±g/r transverse terms), compare along the radial
    u = R0 / np.linalg.norm(R0)
    rad_phi = u @ D_phi[lay["VEL"], lay["POS"]] @ u
    rad_num = u @ D_num[lay["VEL"], lay["POS"]] @ u
    assert rad_phi == pytest.approx(rad_num, rel=0.01)
    assert rad_phi == pytest.approx(tau * 2 * 9.81 / 6.366e6, rel=0.01)
    # what Φ leaves out (position from attitude/acceleration) is second order in τ
    assert np.abs(D_num[lay["POS"], lay["ATT"]]).max() < 2 * tau**2 * 10.0


def test_clock_transition_and_isb_layout() -> None:
    lay = StateLayout(("G", "E", "C"))
    Phi = dy.transition_matrix(2.0, np.eye(3), F_B, R0, lay)
    assert Phi.shape == (19, 19)
    assert Phi[lay.index("CLK"), lay.index("CLKD")] == 2.0
    assert lay.isb_index("E") == 17 and lay.isb_index("C") == 18 and lay.isb_index("G") == -1
    np.testing.assert_array_equal(Phi[17:, 17:], np.eye(2))


def test_process_noise_and_propagation() -> None:
    cfg = Options().with_(
        gyro_noise_psd_rad2ps=1e-7,
        accel_noise_psd_m2ps3=1e-4,
        clock_phase_psd_m2ps=0.5,
        clock_freq_psd_m2ps3=0.2,
        isb_psd_m2ps=1e-3,
    )
    lay = StateLayout(("G", "E"))
    q = dy.process_noise_rate(lay, dy.block_psds(cfg))
    Q = np.diag(q * 0.5)
    np.testing.assert_allclose(np.diag(Q)[:3], 0.5e-7)
    np.testing.assert_allclose(np.diag(Q)[3:6], 0.5e-4)
    assert np.all(np.diag(Q)[6:9] == 0.0)
    c, d = lay.index("CLK"), lay.index("CLKD")
    assert Q[c, c] == 0.25 and Q[d, d] == pytest.approx(0.1)
    assert Q[17, 17] == pytest.approx(5e-4)
    # clock: P⁻ = Φ(P + Q/2)Φᵀ + Q/2, by hand for the 2x2 block
    P = dy.initial_covariance(lay, dy.block_initial_sds(cfg))
    Phi = dy.transition_matrix(0.5, np.eye(3), F_B, R0, lay)
    Pm = dy.propagate_covariance(P, Phi, Q)
    p11, p22 = 10.0**2 + 0.125, 0.1**2 + 0.05
    assert Pm[c, c] == pytest.approx(p11 + 0.25 * p22 + 0.125)
    assert Pm[c, d] == pytest.approx(0.5 * p22)
    np.testing.assert_allclose(Pm, Pm.T)


@pytest.mark.parametrize("lay", [StateLayout(("G", "E")), SF], ids=["18", "21"])
def test_compiled_covariance_step_matches_reference(lay) -> None:
    cfg = Options().with_(isb_psd_m2ps=1e-3)
    n = lay.n
    rng = np.random.default_rng(0)
    A = rng.standard_normal((n, n))
    P = A @ A.T + np.eye(n)
    tau = 0.1
    grav = dy.gravity_gradient_terms(R0)
    q = dy.process_noise_rate(lay, dy.block_psds(cfg))
    Phi = dy.transition_matrix(tau, C0, F_B, R0, lay, omega_ib_b=W_B, gravity_terms=grav)
    ref = dy.propagate_covariance(P, Phi, np.diag(q * tau))
    got = dy.covariance_step(P, tau, C0, F_B, R0, grav, q, lay, omega_ib_b=W_B)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_compiled_transition_equals_the_reference() -> None:
    """The compiled Φ (dynamics.transition_nb: of the covariance step and the smoother) is
    dynamics.transition_matrix, for several layouts."""
    rng = np.random.default_rng(5)
    r = np.array([4157161.1, 671329.2, 4774767.0])
    grav = dy.gravity_gradient_terms(r)
    layouts = [StateLayout(s) for s in (("G",), ("G", "E"), ("G", "E", "C"))]
    layouts += [SF, StateLayout(("G", "E"), scale_factors=True, extra=[("AMB_G01", 1)])]
    for lay in layouts:
        C = euler321_to_dcm(*rng.uniform(-1.0, 1.0, 3))
        f = rng.normal(0.0, 5.0, 3) + np.array([0.0, 0.0, -9.81])
        w = rng.normal(0.0, 0.3, 3)
        tau = float(rng.uniform(0.01, 0.2))
        ref = dy.transition_matrix(tau, C, f, r, lay, omega_ib_b=w, gravity_terms=grav)
        got = dy.transition_nb(
            lay.n, tau, C, f, w, r, grav[0], grav[1], OMEGA_IE_RADPS, lay.kernel_index
        )
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)
