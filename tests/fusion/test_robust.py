"""IGG-III weights, the seed's MGain, IAE/M-LS standardisation and the chi-square gate."""

from __future__ import annotations

import numpy as np
import pytest

from tightnav.fusion import robust


def test_igg3_weight_and_gain_are_reciprocal() -> None:
    k0, k1 = 1.5, 4.0
    v = np.array([0.0, -1.0, 1.5, 2.0, -3.0, 3.9, 4.0, 4.5, -100.0])
    w = robust.igg3_weight(v, k0, k1)
    np.testing.assert_allclose(w[:3], 1.0)
    # by hand: k0/|v| ((k1-|v|)/(k1-k0))²
    assert w[3] == pytest.approx(1.5 / 2.0 * (2.0 / 2.5) ** 2)
    assert w[4] == pytest.approx(1.5 / 3.0 * (1.0 / 2.5) ** 2)
    assert w[6] == 0.0 and w[7] == 0.0 and w[8] == 0.0
    g = robust.igg3_gain(v, k0, k1)
    mid = (np.abs(v) > k0) & (np.abs(v) < k1)
    np.testing.assert_allclose(g[mid] * w[mid], 1.0)
    # the seed's MGain formula
    assert g[3] == pytest.approx((k1 - k0) ** 2 / k0 * 2.0 / (k1 - 2.0) ** 2)
    assert np.all(g[~mid & (np.abs(v) >= k1)] == robust.REJECTED_GAIN)
    assert np.all(g[np.abs(v) <= k0] == 1.0)
    assert robust.igg3_gain(np.array([np.nan]), k0, k1)[0] == robust.REJECTED_GAIN
    # weight decreases monotonically
    a = np.linspace(0, 5, 501)
    assert np.all(np.diff(robust.igg3_weight(a, k0, k1)) <= 1e-15)


def _problem(rng: np.random.Generator, m: int = 8, n: int = 4):
    H = rng.standard_normal((m, n))
    P = np.diag(rng.uniform(1.0, 4.0, n))
    R = np.diag(rng.uniform(0.5, 2.0, m))
    return H, P, R


def test_iae_standardised_innovations() -> None:
    rng = np.random.default_rng(1)
    H, P, R = _problem(rng)
    S = H @ P @ H.T + R
    dz = np.sqrt(np.diag(S)) * np.array([0.1, -1.0, 2.0, 0.5, 10.0, -0.3, 3.0, 0.0])
    g = robust.iae_gain(dz, H, P, R, 1.5, 4.0)
    np.testing.assert_allclose(g, robust.igg3_gain(dz / np.sqrt(np.diag(S)), 1.5, 4.0))
    assert g[4] == robust.REJECTED_GAIN and g[0] == 1.0 and g[2] > 1.0


def test_mls_residuals_match_explicit_update() -> None:
    rng = np.random.default_rng(2)
    H, P, R = _problem(rng)
    x_true = rng.standard_normal(4)
    dz = H @ x_true + rng.standard_normal(8) * np.sqrt(np.diag(R))
    dz[3] += 40.0  # one outlier
    # the seed's formulas with an explicit update
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    Pp = (np.eye(4) - K @ H) @ P
    v = (np.eye(8) - H @ K) @ dz
    s0 = dz @ np.linalg.solve(S, dz) / 8
    Qv = R - H @ Pp @ H.T
    expect = v / np.sqrt(s0) / np.sqrt(np.diag(Qv))
    got, s0_got = robust.mls_standardised_residuals(dz, H, P, R)
    assert s0_got == pytest.approx(s0)
    np.testing.assert_allclose(got, expect, rtol=1e-9)
    assert np.argmax(np.abs(got)) == 3
    # clean data: σ0² floored at 1, residuals standard normal scale
    dz0 = H @ x_true
    got0, s00 = robust.mls_standardised_residuals(dz0, H, P, R)
    assert s00 == 1.0


def test_chi2_gate() -> None:
    H = np.zeros((3, 2))
    P = np.eye(2)
    R = np.eye(3) * 4.0
    ok = robust.chi2_gate(np.array([1.0, 6.0, -7.0]), H, P, R, threshold=9.0)
    np.testing.assert_array_equal(ok, [True, True, False])
