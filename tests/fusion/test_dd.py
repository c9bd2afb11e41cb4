"""The shared double-difference functions (fusion.dd): the integer fix and its conditioning,
partial resolution, the phase culprit. The whole chain against exact truth is in
tests/fusion/test_rtk.py (GNSS only) and tests/fusion/models/test_differential.py (TC)."""

from __future__ import annotations

import numpy as np

from tightnav.fusion.dd import HOLD_VAR_CYC2, KIND_CODE, KIND_PHASE, phase_culprit, resolve
from tightnav.options import RtkOptions


def _state(sd_cyc: float, seed: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """Position (3) and five single-differenced ambiguities: a float state near the true
    integers with a covariance correlating them with the position."""
    rng = np.random.default_rng(seed)
    n = 8
    A = rng.standard_normal((n, n)) * 0.3
    P = A @ A.T + np.eye(n) * 0.05
    P[3:, 3:] *= sd_cyc**2 / np.mean(np.diag(P[3:, 3:]))
    P[:3, 3:] *= sd_cyc
    P[3:, :3] *= sd_cyc
    P = 0.5 * (P + P.T) + np.eye(n) * 1e-9
    truth = np.array([1.0, 2.0, 3.0, 7.0, -3.0, 12.0, 40.0, -8.0])
    x = truth + np.linalg.cholesky(P) @ rng.standard_normal(n)
    cols = [(3 + i, 7) for i in range(4)]  # against the reference ambiguity in state 7
    return x, P, truth, cols


def test_a_fix_is_the_state_conditioned_on_the_true_integers() -> None:
    x, P, truth, cols = _state(0.05)
    fix = resolve(x, P, cols, RtkOptions(min_ratio=3.0))
    assert fix is not None and fix.n_fixed == 4 and fix.ratio >= 3.0
    D = np.zeros((4, 8))
    for a, (i, j) in enumerate(cols):
        D[a, i], D[a, j] = 1.0, -1.0
    a_true = D @ truth
    np.testing.assert_array_equal(fix.a_fixed, a_true)
    # x − P Dᵀ Q⁻¹ (D x − ǎ), P − P Dᵀ Q⁻¹ D P, written out
    Q = D @ P @ D.T
    G = P @ D.T @ np.linalg.inv(Q)
    np.testing.assert_allclose(fix.x, x - G @ (D @ x - a_true), atol=1e-9)
    np.testing.assert_allclose(fix.P, P - G @ D @ P, atol=1e-12)
    np.testing.assert_allclose(D @ fix.x, a_true, atol=1e-9)  # the integers hold exactly
    H, dz, R = fix.hold_rows()
    np.testing.assert_array_equal(H, D)
    np.testing.assert_allclose(dz, a_true - D @ x)
    np.testing.assert_array_equal(np.diag(R), HOLD_VAR_CYC2)


def test_no_fix_when_the_floats_are_too_loose_and_partial_needs_enough_pairs() -> None:
    x, P, _, cols = _state(3.0)
    fix = resolve(x, P, cols, RtkOptions(min_ratio=3.0, partial_ar=False))
    assert fix is not None and fix.n_fixed == 0 and np.isfinite(fix.ratio)
    np.testing.assert_array_equal(fix.x, x)
    assert resolve(x, P, cols[:3], RtkOptions(min_fix=4)) is None


def test_phase_culprit_names_the_satellite_or_its_reference() -> None:
    class Ep:  # the two fields phase_culprit reads
        group = np.array(["G1C"] * 4 + ["E1C"] * 2)

    kinds = np.array(
        [[KIND_CODE, 1, 0], [KIND_PHASE, 1, 0], [KIND_PHASE, 2, 0], [KIND_PHASE, 3, 0],
         [KIND_PHASE, 5, 4]]
    )  # fmt: skip
    assert phase_culprit(Ep(), np.array([1.0, 2.0, 3.0, 1.0]), kinds, 25.0) is None
    assert phase_culprit(Ep(), np.array([1.0, 90.0, 3.0, 1.0]), kinds, 25.0) == 2
    # every row of the GPS group off: the common reference (signal 0) slipped
    assert phase_culprit(Ep(), np.array([40.0, 90.0, 50.0, 1.0]), kinds, 25.0) == 0
