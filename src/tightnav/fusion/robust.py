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
  the filter then re-solves with ``R · MGain`` and iterates (``filter.mls_iterations``).
  ``σ₀`` is floored at 1 so that a well-fitting epoch is not made to look worse than its prior.
- Classic KF gate: a measurement with ``δz²/S > chi2_gate`` (``S = diag(H P⁻ Hᵀ + R)``) is
  rejected (:func:`chi2_gate`).

The filter's weighting is one :class:`Weighting` chosen once per run (:func:`make_weighting`):
:class:`KfWeighting`, :class:`IaeWeighting` or :class:`MlsWeighting`, applied to the rows of
every update, whatever model made them. Rows of a kind registered with ``robust=False``
(:class:`tightnav.fusion.models.base.Kind`) keep their nominal variance and are never gated.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

__all__ = [
    "REJECTED_GAIN",
    "STARVED_GATE",
    "IaeWeighting",
    "KfWeighting",
    "MlsWeighting",
    "Weighting",
    "chi2_gate",
    "iae_gain",
    "igg3_gain",
    "igg3_weight",
    "make_weighting",
    "mls_standardised_residuals",
    "starved_update",
    "weighted_R",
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


def weighted_R(R: np.ndarray, gains: np.ndarray, use: np.ndarray) -> np.ndarray:
    """``R`` of the rows ``use`` with variances inflated by ``gains``: ``G½ R G½`` (for a
    diagonal ``R`` the variances times the gains; correlations kept otherwise)."""
    s = np.sqrt(gains[use])
    return R[np.ix_(use, use)] * s[:, None] * s[None, :]


#: ``solve(ms, gains, P) -> (x⁺, P⁺)``: the Kalman update of the filter's prior state with the
#: prior covariance ``P`` and the rows of ``ms``, their variances times ``gains``
#: (:meth:`~tightnav.fusion.filter.ErrorStateFilter.solve`)
Solve = Callable[[object, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]

#: Result of :meth:`Weighting.solve`: ``(x⁺, P⁺, gains, the prior covariance used)``.
WeightedUpdate = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

#: Median of a χ²₁ variable (for the prior inflation of a starved update).
CHI2_1_MEDIAN = 0.454936
#: The KF gate of a starved update (χ²₁ 99.9 %).
STARVED_GATE = 10.83
#: A row whose variance gain is at least this counts as refused by the robust weighting (for
#: the starved test): its weight is halved or less.
STARVED_GAIN = 2.0


def _fixed_rows(ms: object) -> np.ndarray | None:
    """Rows whose kind is not robustly weighted (None when there are none)."""
    from .models.base import kinds_with

    fixed = kinds_with(robust=False)[ms.kind]  # type: ignore[attr-defined]
    return fixed if np.count_nonzero(fixed) else None


class Weighting(Protocol):
    """A robust weighting strategy: the update of the prior ``P`` with the rows ``ms``."""

    #: epochs whose rows were starved (IAE/M-LS: see :func:`starved_update`), and whether
    #: the last update was
    n_starved: int
    last_starved: bool

    def solve(self, ms: object, x: np.ndarray, P: np.ndarray, solve: Solve) -> WeightedUpdate:
        """``(x⁺, P⁺, gains, P used)`` of the prior ``x``, ``P``: the updated state and
        covariance (``solve``: the filter's Kalman update with given gains), each row's final
        variance gain (:data:`REJECTED_GAIN`: rejected) and the prior covariance used."""
        ...


def _starved(gains: np.ndarray, fixed: np.ndarray | None, share: float) -> bool:
    """More than ``share`` of the robust rows (those not ``fixed``, :func:`_fixed_rows`)
    refused (gain ≥ :data:`STARVED_GAIN`)."""
    g = gains if fixed is None else gains[~fixed]
    return g.size > 1 and np.count_nonzero(g >= STARVED_GAIN) / g.size > share


def starved_update(ms: object, P: np.ndarray, solve: Solve) -> WeightedUpdate:
    """The update of an epoch whose robust weights are starved — most rows rejected because the
    *prior* disagrees with all of them, not because they disagree with each other (a poor
    start, a divergence): the prior covariance is inflated by ``α = max(1, median(z²) /
    median(χ²₁))`` of the standardised innovations ``z`` (their median then fits a
    consistent filter's), and the epoch updated with the classic KF and the χ² gate
    :data:`STARVED_GATE` on that inflated prior — single outliers are still rejected, and the
    covariance tells honestly how uncertain the state was."""
    S = np.einsum("ij,jk,ik->i", ms.H, P, ms.H) + np.diag(ms.R)  # type: ignore[attr-defined]
    z2 = ms.dz**2 / S  # type: ignore[attr-defined]
    alpha = max(1.0, float(np.median(z2)) / CHI2_1_MEDIAN)
    P_inf = P * alpha
    gains = _gated_gains(ms, P_inf, STARVED_GATE)
    x, Pn = solve(ms, gains, P_inf)
    return x, Pn, gains, P_inf


def _gated_gains(ms: object, P: np.ndarray, gate: float | None) -> np.ndarray:
    """Gains 1, or :data:`REJECTED_GAIN` for the robust rows with ``δz²/S`` above ``gate``
    (:func:`chi2_gate`; None: no gate)."""
    gains = np.ones(ms.m)  # type: ignore[attr-defined]
    if gate is not None:
        ok = chi2_gate(ms.dz, ms.H, P, ms.R, gate)  # type: ignore[attr-defined]
        fixed = _fixed_rows(ms)
        if fixed is not None:
            ok |= fixed
        gains[~ok] = REJECTED_GAIN
    return gains


class KfWeighting:
    """The classic KF: nominal variances; with ``chi2_gate`` a row with ``δz²/S`` above it is
    rejected (:func:`chi2_gate`)."""

    def __init__(self, chi2_gate: float | None = None) -> None:
        self.chi2_gate = chi2_gate
        self.n_starved = 0
        self.last_starved = False

    def solve(self, ms: object, x: np.ndarray, P: np.ndarray, solve: Solve) -> WeightedUpdate:
        gains = _gated_gains(ms, P, self.chi2_gate)
        xn, Pn = solve(ms, gains, P)
        return xn, Pn, gains, P


class _StarvableWeighting:
    """The starved fallback of the robust weightings: ``starved_share`` (None: never)."""

    def __init__(self, starved_share: float | None) -> None:
        self.starved_share = starved_share
        self.n_starved = 0
        self.last_starved = False

    def _fallback(
        self,
        ms: object,
        gains: np.ndarray,
        fixed: np.ndarray | None,
        P: np.ndarray,
        solve: Solve,
    ) -> WeightedUpdate | None:
        """:func:`starved_update` (counted) when ``gains`` are starved (``fixed``: the rows of
        :func:`_fixed_rows`), else None."""
        self.last_starved = self.starved_share is not None and _starved(
            gains, fixed, self.starved_share
        )
        if not self.last_starved:
            return None
        self.n_starved += 1
        return starved_update(ms, P, solve)


class IaeWeighting(_StarvableWeighting):
    """IAE-KF: variances inflated by the IGG-III gain of the standardised innovations, one
    update (:func:`iae_gain`)."""

    def __init__(self, k0: float, k1: float, starved_share: float | None = None) -> None:
        super().__init__(starved_share)
        self.k0, self.k1 = k0, k1

    def solve(self, ms: object, x: np.ndarray, P: np.ndarray, solve: Solve) -> WeightedUpdate:
        gains = iae_gain(ms.dz, ms.H, P, ms.R, self.k0, self.k1)  # type: ignore[attr-defined]
        fixed = _fixed_rows(ms)
        if fixed is not None:
            gains[fixed] = 1.0
        if (starved := self._fallback(ms, gains, fixed, P, solve)) is not None:
            return starved
        xn, Pn = solve(ms, gains, P)
        return xn, Pn, gains, P


class MlsWeighting(_StarvableWeighting):
    """M-LS-KF: update, standardised post-fit residuals (with the variances of that update),
    gains multiplied by their IGG-III gain, re-update from the same prior; until the gains
    stop changing or ``iterations`` re-updates (:func:`mls_standardised_residuals`). The
    iteration of the gains is compiled (:func:`tightnav.fusion.kernels.mls_gains_nb`: for a
    diagonal R each iteration turns the last update into the one with the new gains by the
    rows whose gains changed); its last update is the result when the gains converged, else
    one Kalman solve with the final gains."""

    def __init__(
        self, k0: float, k1: float, iterations: int, starved_share: float | None = None
    ) -> None:
        super().__init__(starved_share)
        self.k0, self.k1, self.iterations = k0, k1, iterations

    def solve(self, ms: object, x: np.ndarray, P: np.ndarray, solve: Solve) -> WeightedUpdate:
        from .kernels import mls_gains_nb

        fixed = _fixed_rows(ms)
        gains, dx, Pn, done = mls_gains_nb(
            np.ascontiguousarray(ms.dz, dtype=np.float64),  # type: ignore[attr-defined]
            np.ascontiguousarray(ms.H, dtype=np.float64),  # type: ignore[attr-defined]
            np.ascontiguousarray(P, dtype=np.float64),
            np.ascontiguousarray(ms.R, dtype=np.float64),  # type: ignore[attr-defined]
            np.zeros(ms.m, dtype=np.bool_) if fixed is None else fixed,  # type: ignore[attr-defined]
            float(self.k0),
            float(self.k1),
            int(self.iterations),
            REJECTED_GAIN,
        )
        if (starved := self._fallback(ms, gains, fixed, P, solve)) is not None:
            return starved
        if done:  # the iteration's last update had these gains
            return x + dx, Pn, gains, P
        xn, Pn = solve(ms, gains, P)
        return xn, Pn, gains, P


def make_weighting(
    method: str,
    k0: float,
    k1: float,
    mls_iterations: int,
    chi2_gate: float | None,
    starved_share: float | None = None,
) -> Weighting:
    """The :class:`Weighting` of ``method`` (``kf``, ``iae`` or ``mls``); ``starved_share``:
    IAE/M-LS fall back to :func:`starved_update` when they reject more than this share of an
    epoch's rows (None: never)."""
    if method == "kf":
        return KfWeighting(chi2_gate)
    if method == "iae":
        return IaeWeighting(k0, k1, starved_share)
    if method == "mls":
        return MlsWeighting(k0, k1, mls_iterations, starved_share)
    raise ValueError(f"method: {method!r} is not one of kf, iae, mls")
