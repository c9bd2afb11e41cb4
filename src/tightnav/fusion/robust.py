"""Robust measurement weighting of the filter (the seed's IAE-KF and M-LS-KF) and the
classic KF's chi-square innovation gate — one place, shared by every measurement model.

IGG-III weight function on a standardised residual ``ṽ`` (thresholds ``0 < k0 < k1``)::

    p̄ = p                                  |ṽ| ≤ k0
    p̄ = p · k0/|ṽ| · ((k1 − |ṽ|)/(k1 − k0))²   k0 < |ṽ| ≤ k1
    p̄ = 0                                  |ṽ| > k1

As the weight ``p`` is ``1/σ²``, the filter applies it as an inflation of the measurement
variance, the seed's ``MGain = p/p̄ = (k1 − k0)²/k0 · |ṽ|/(k1 − |ṽ|)²`` (``∞`` beyond ``k1``:
the measurement is dropped). The filter uses :data:`REJECTED_GAIN` in place of infinity in
``R`` so that the algebra stays finite, and removes rejected rows where it can.

- IAE (innovation-based adaptive estimation): ``ṽ = δz / √diag(H P⁻ Hᵀ + R)`` before the
  update, one pass (:func:`iae_gain`).
- M-LS (robust M-estimation): after an update, post-fit residuals ``v = (I − H K) δz``, the
  unit-weight variance ``σ₀² = δzᵀ (H P⁻ Hᵀ + R)⁻¹ δz / n`` and the residual covariance
  ``Q_v = R − H P⁺ Hᵀ`` give ``ṽ = v / σ₀ / √diag(Q_v)`` (:func:`mls_standardised_residuals`);
  the filter then re-solves with ``R · MGain`` and iterates (``FilterConfig.mls_iterations``).
  ``σ₀`` is floored at 1 so that a well-fitting epoch is not made to look worse than its prior.
- Classic KF gate: a measurement with ``δz²/S > chi2_gate`` (``S = diag(H P⁻ Hᵀ + R)``) is
  rejected (:func:`chi2_gate`).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "REJECTED_GAIN",
    "chi2_gate",
    "iae_gain",
    "igg3_gain",
    "igg3_weight",
    "mls_standardised_residuals",
]

#: Variance inflation standing for "rejected" (the seed's "huge value").
REJECTED_GAIN = 1.0e12


def igg3_weight(v: np.ndarray, k0: float, k1: float) -> np.ndarray:
    """IGG-III weight factor ``p̄/p`` (0..1) of standardised residuals ``v``."""
    a = np.abs(np.asarray(v, dtype=np.float64))
    w = np.ones_like(a)
    mid = (a > k0) & (a <= k1)
    am = a[mid]
    w[mid] = k0 / am * ((k1 - am) / (k1 - k0)) ** 2
    w[a > k1] = 0.0
    return w


def igg3_gain(v: np.ndarray, k0: float, k1: float) -> np.ndarray:
    """The seed's ``MGain = p/p̄`` (≥ 1) of standardised residuals ``v``: the factor on the
    measurement variance; :data:`REJECTED_GAIN` beyond ``k1`` (and for NaN)."""
    a = np.abs(np.asarray(v, dtype=np.float64))
    g = np.ones_like(a)
    mid = (a > k0) & (a < k1)
    am = a[mid]
    g[mid] = (k1 - k0) ** 2 / k0 * am / (k1 - am) ** 2
    g[(a >= k1) | np.isnan(a)] = REJECTED_GAIN
    return np.minimum(g, REJECTED_GAIN)


def iae_gain(
    dz: np.ndarray, H: np.ndarray, P: np.ndarray, R: np.ndarray, k0: float, k1: float
) -> np.ndarray:
    """IAE-KF variance gains (m,) from the standardised innovations ``δz/√diag(HPHᵀ + R)``."""
    S = np.einsum("ij,jk,ik->i", H, P, H) + np.diag(R)
    return igg3_gain(dz / np.sqrt(S), k0, k1)


def mls_standardised_residuals(
    dz: np.ndarray, H: np.ndarray, P_prior: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, float]:
    """Standardised post-fit residuals of one KF update and the unit-weight variance σ₀².

    ``dz`` (m,) innovations, ``H`` (m, n), ``P_prior`` (n, n) = P⁻, ``R`` (m, m) the variances
    used in the update. Returns ``(ṽ (m,), σ₀²)`` (module docstring).
    """
    S = H @ P_prior @ H.T + R
    Sinv_dz = np.linalg.solve(S, dz)
    n = dz.shape[0]
    sigma0_2 = max(float(dz @ Sinv_dz) / max(n, 1), 1.0)
    # v = (I − H K) dz = R S⁻¹ dz; Q_v = R − H P⁺ Hᵀ = R S⁻¹ R
    v = R @ Sinv_dz
    Qv = R @ np.linalg.solve(S, R)
    d = np.clip(np.diag(Qv), 1e-30, None)
    return v / np.sqrt(sigma0_2) / np.sqrt(d), sigma0_2


def chi2_gate(
    dz: np.ndarray, H: np.ndarray, P: np.ndarray, R: np.ndarray, threshold: float
) -> np.ndarray:
    """Boolean (m,): measurements that pass ``δz²/(HPHᵀ + R)_ii ≤ threshold``."""
    S = np.einsum("ij,jk,ik->i", H, P, H) + np.diag(R)
    return dz * dz / S <= threshold
