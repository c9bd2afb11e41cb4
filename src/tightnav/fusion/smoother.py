"""Backward Rauch–Tung–Striebel smoother for the closed-loop error-state filter.

The forward filter keeps, at each GNSS epoch k, the nominal state *after* its update and
feedback, so the error estimate is zero after every epoch. For the smoother it stores (one
17×17-ish matrix triple per GNSS epoch, never per IMU sample)

- ``dx_k``  — the correction the update estimated at epoch k (the error of the *predicted*
  nominal, ``e⁻_k``; the updated nominal has ``e⁺_k = e⁻_k − dx_k``),
- ``P⁺_k``, ``P⁻_k`` — covariances after and before the update,
- ``Φ_k`` — the transition from epoch k−1 to k (``Φ_0`` unused).

With ``A_k = P⁺_k Φ_{k+1}ᵀ (P⁻_{k+1})⁻¹`` the smoothed error of the updated nominal at k is

    ê_k = A_k (ê_{k+1} + dx_{k+1}),      ê_{K−1} = 0,
    P^s_k = P⁺_k + A_k (P^s_{k+1} − P⁻_{k+1}) A_kᵀ,

(the standard RTS recursion written for errors of a nominal that is reset after each update:
``ê_{k+1} + dx_{k+1}`` is the smoothed error of the *predicted* nominal at k+1, whose forward
estimate is zero). The smoothed state is the updated nominal corrected by ``ê_k`` in the same
way the forward filter feeds back its estimates (:func:`apply_smoothed_errors`).
"""

from __future__ import annotations

import numpy as np

from ..rotation import skew
from .layout import ATT, POS, VEL

__all__ = ["apply_smoothed_errors", "rts_errors"]


def rts_errors(
    dx: np.ndarray, P_plus: np.ndarray, P_minus: np.ndarray, Phi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed errors ``ê`` (K, n) and covariances ``P^s`` (K, n, n) of the updated nominal
    states of a forward pass (arrays as described in the module docstring; K epochs)."""
    dx = np.asarray(dx, dtype=np.float64)
    K, n = dx.shape
    e = np.zeros((K, n))
    Ps = np.empty_like(P_plus)
    Ps[K - 1] = P_plus[K - 1]
    for k in range(K - 2, -1, -1):
        # A = P⁺_k Φᵀ (P⁻_{k+1})⁻¹, solved rather than inverted (P⁻ is symmetric); P⁻ is
        # equilibrated first (D⁻¹ P⁻ D⁻¹ with D its root diagonal), as its states span many
        # orders of magnitude (attitude rad² to clock m²)
        d = np.sqrt(np.diagonal(P_minus[k + 1]))
        d = np.where(d > 0.0, d, 1.0)
        X = np.linalg.solve(P_minus[k + 1] / np.outer(d, d), (Phi[k + 1] @ P_plus[k]) / d[:, None])
        A = (X / d[:, None]).T
        e[k] = A @ (e[k + 1] + dx[k + 1])
        Ps[k] = P_plus[k] + A @ (Ps[k + 1] - P_minus[k + 1]) @ A.T
        Ps[k] = 0.5 * (Ps[k] + Ps[k].T)
    return e, Ps


def apply_smoothed_errors(
    r_eb_e: np.ndarray, v_eb_e: np.ndarray, C_b_e: np.ndarray, e: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Correct nominal states (K, 3), (K, 3), (K, 3, 3) by smoothed errors ``e`` (K, n) as the
    filter's closed loop does: ``C ← (I − [δψ×]) C``, ``v ← v − δv``, ``r ← r − δr``."""
    r = r_eb_e - e[:, POS]
    v = v_eb_e - e[:, VEL]
    C = np.einsum("kij,kjl->kil", np.eye(3) - skew(e[:, ATT]), C_b_e)
    # re-orthonormalise the first-order correction
    u, _, vt = np.linalg.svd(C)
    return r, v, u @ vt
