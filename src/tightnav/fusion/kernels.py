"""The compiled (Numba) kernels of the filter's prediction, update and feedback.

:class:`tightnav.fusion.filter.ErrorStateFilter` calls them once per GNSS epoch each (never per IMU
sample from Python):

- :func:`interval_increments_nb`: the bias-corrected IMU increments over the interval to
  predict, the straddling samples split at its ends;
- :func:`mean_rates_nb`: the corrected mean rates of the samples before a time (for the
  measurement models' snapshot);
- :func:`block_bounds_nb`: those increments cut into covariance steps of about
  ``propagation_interval_s``;
- :func:`predict_blocks_nb`: the whole prediction — strapdown steps
  (:func:`tightnav.ins.mechanization.integrate_increments_nb`), one covariance step per block
  with the seed's Φ (:func:`tightnav.fusion.dynamics.transition_nb`), the clock, and the product
  of the blocks' Φs for the smoother; gravity terms from :func:`gravity_terms_nb`;
- :func:`kalman_update_nb`: the Kalman update of the state and covariance (with the robust
  weighting's variance gains: :func:`kalman_update_gains_nb`);
- :func:`mls_gains_nb`: the M-LS-KF's iterated IGG-III variance gains of one update
  (:class:`tightnav.fusion.robust.MlsWeighting`);
- :func:`feedback_nb`: the closed-loop correction of the strapdown state;
- :func:`standardised_innovations_nb`, :func:`innovation_summary_nb`, :func:`state_fault_nb`,
  :func:`integrity_figures_nb`, :func:`masked_max_abs_nb`: the per-epoch bookkeeping (the
  recorded innovations and their summaries, the integrity monitor's tests, the clock-jump
  test's first look).

Units: SI throughout (s, m, m/s, m/s², rad, rad/s); increments in rad and m/s; states as in
:mod:`tightnav.fusion.layout`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..constants import WGS84_A_M, WGS84_E2

# the compiled strapdown and gravity kernels, reused in predict_blocks_nb
from ..ins.mechanization import gravity_ecef_nb, integrate_increments_nb
from .dynamics import propagate_covariance_nb, transition_nb

__all__ = [
    "block_bounds_nb",
    "feedback_nb",
    "gravity_terms_nb",
    "innovation_summary_nb",
    "integrity_figures_nb",
    "interval_increments_nb",
    "kalman_update_gains_nb",
    "masked_max_abs_nb",
    "kalman_update_nb",
    "mean_rates_nb",
    "mls_gains_nb",
    "predict_blocks_nb",
    "standardised_innovations_nb",
    "state_fault_nb",
]


@njit(cache=True)
def interval_increments_nb(
    t: np.ndarray,
    dt: np.ndarray,
    A: np.ndarray,
    U: np.ndarray,
    b_g: np.ndarray,
    b_a: np.ndarray,
    s_g: np.ndarray,
    s_a: np.ndarray,
    t_a: float,
    t_b: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Corrected IMU increments covering (``t_a``, ``t_b``] (GPS s); compiled
    :meth:`tightnav.fusion.filter.ErrorStateFilter.interval_increments`.

    ``t`` (s): end time of each sample, ``dt`` (s) its interval, ``A`` (rad) and ``U`` (m/s)
    its angular and velocity increments (N, 3), ``b_g`` (rad/s) and ``b_a`` (m/s²) the bias
    estimates, ``s_g`` and ``s_a`` the scale-factor estimates (dimensionless, per axis). The
    samples ending in (t_a, t_b] and the one straddling ``t_b``, corrected to
    ``(A − b_g dt)/(1 + s_g)`` and ``(U − b_a dt)/(1 + s_a)``, the first and last split
    linearly at ``t_a``/``t_b``
    (constant rates over a sample); zero-length pieces dropped. Returns ``(dtheta (m, 3) rad,
    dvel (m, 3) m/s, dt (m,) s, t_end (m,) GPS s)``, empty when no sample ends after ``t_a``.
    """
    n = t.shape[0]
    i0 = np.searchsorted(t, t_a, side="right")  # first sample ending after t_a
    if i0 >= n:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0)
    i1 = min(np.searchsorted(t, t_b, side="left"), n - 1)
    m = i1 - i0 + 1
    a = np.empty((m, 3))
    u = np.empty((m, 3))
    d = dt[i0 : i1 + 1].copy()
    end = t[i0 : i1 + 1].copy()
    for j in range(m):
        for c in range(3):
            a[j, c] = (A[i0 + j, c] - b_g[c] * d[j]) / (1.0 + s_g[c])
            u[j, c] = (U[i0 + j, c] - b_a[c] * d[j]) / (1.0 + s_a[c])
    for e in range(1 if m == 1 else 2):  # one sample is both the first and the last
        jj = 0 if e == 0 else m - 1
        k = i0 + jj
        s_k = t[k] - dt[k]
        lo, hi = max(s_k, t_a), min(t[k], t_b)
        if lo > s_k or hi < t[k]:
            frac = (hi - lo) / dt[k] if hi > lo else 0.0
            for c in range(3):
                a[jj, c] *= frac
                u[jj, c] *= frac
            d[jj] = max(hi - lo, 0.0)
            end[jj] = hi
    keep = d > 0.0
    if not keep.all():
        return a[keep], u[keep], d[keep], end[keep]
    return a, u, d, end


@njit(cache=True)
def mean_rates_nb(
    t: np.ndarray,
    dt: np.ndarray,
    A: np.ndarray,
    U: np.ndarray,
    b_g: np.ndarray,
    b_a: np.ndarray,
    s_g: np.ndarray,
    s_a: np.ndarray,
    t_a: float,
    t_b: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Corrected mean specific force (m/s²) and angular rate (rad/s) of the samples ending in
    (``t_a``, ``t_b``] (at least one: the one ending after ``t_a``); compiled
    :meth:`tightnav.fusion.filter.ErrorStateFilter.mean_rates`. Arguments as
    :func:`interval_increments_nb`."""
    n = t.shape[0]
    i0 = min(np.searchsorted(t, t_a, side="right"), n - 1)
    i1 = max(np.searchsorted(t, t_b, side="right"), i0 + 1)
    T = 0.0
    for i in range(i0, i1):
        T += dt[i]
    f = np.zeros(3)
    w = np.zeros(3)
    for i in range(i0, i1):
        for c in range(3):
            f[c] += U[i, c]
            w[c] += A[i, c]
    for c in range(3):
        f[c] = (f[c] / T - b_a[c]) / (1.0 + s_a[c])
        w[c] = (w[c] / T - b_g[c]) / (1.0 + s_g[c])
    return f, w


@njit(cache=True)
def block_bounds_nb(end: np.ndarray, t_a: float, step: float) -> np.ndarray:
    """Row bounds of the covariance blocks of about ``step`` (s) in the increments ending at
    ``end`` (GPS s; an interval starting at ``t_a``, GPS s): ``[0, …, len(end)]``, strictly
    increasing (int64)."""
    m = end.shape[0]
    n_blk = max(1, int(round((end[m - 1] - t_a) / step)))
    out = np.empty(n_blk + 1, dtype=np.int64)
    out[0] = 0
    k = 1
    for i in range(1, n_blk):
        e = np.searchsorted(end - t_a, step * i - 1e-9, side="left") + 1
        e = min(max(e, 1), m)
        if e > out[k - 1]:
            out[k] = e
            k += 1
    if m > out[k - 1]:
        out[k] = m
        k += 1
    return out[:k]


@njit(cache=True)
def kalman_update_nb(
    x: np.ndarray, P: np.ndarray, H: np.ndarray, dz: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Kalman update: ``K = P Hᵀ (H P Hᵀ + R)⁻¹``, ``x⁺ = x + K δz``, ``P⁺ = (I − K H) P``
    (symmetrised); returns ``(x⁺, P⁺)``.

    ``x`` (n,) and ``P`` (n, n): the prior state and covariance in the units of
    :mod:`tightnav.fusion.layout`; ``H`` (m, n), ``dz`` (m,) innovations and ``R`` (m, m) their
    covariance, in the measurement units (m for pseudoranges and positions, m/s for range rates
    and velocities). All C-contiguous float64.
    """
    PHt = P @ H.T
    S = H @ PHt + R
    K = np.linalg.solve(S, PHt.T).T
    xn = x + K @ dz
    IKH = np.eye(P.shape[0]) - K @ H
    Pn = IKH @ P
    return xn, 0.5 * (Pn + Pn.T)


@njit(cache=True)
def kalman_update_gains_nb(
    x: np.ndarray,
    P: np.ndarray,
    H: np.ndarray,
    dz: np.ndarray,
    R: np.ndarray,
    gains: np.ndarray,
    rejected: float,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`kalman_update_nb` with the rows' variances inflated by ``gains`` (m,): the rows
    with a gain below ``rejected`` and their covariance ``G½ R G½``
    (:func:`tightnav.fusion.robust.weighted_R`); the prior unchanged (copies) when no row is
    left. A diagonal ``R`` takes :func:`_sequential_update_nb` (one row at a time)."""
    m = dz.shape[0]
    use = np.flatnonzero(gains < rejected)
    mu = use.shape[0]
    if mu == 0:
        return x.copy(), P.copy()
    if _is_diagonal_nb(R):  # uncorrelated rows (TC, ZUPT, NHC): one row at a time
        r = np.empty(m)
        for i in range(m):
            r[i] = R[i, i]
        dx, Pn, _, ok = _sequential_update_nb(P, H, dz, r, gains, rejected)
        if ok:
            return x + dx, Pn
    plain = mu == m
    for i in range(m):
        if gains[i] != 1.0:
            plain = False
    if plain:
        return kalman_update_nb(x, P, H, dz, R)
    s = np.sqrt(gains[use])
    Hu = np.empty((mu, H.shape[1]))
    dzu = np.empty(mu)
    Ru = np.empty((mu, mu))
    for a in range(mu):
        Hu[a] = H[use[a]]
        dzu[a] = dz[use[a]]
        for b in range(mu):
            Ru[a, b] = R[use[a], use[b]] * s[a] * s[b]
    return kalman_update_nb(x, P, Hu, dzu, Ru)


@njit(cache=True)
def _is_diagonal_nb(R: np.ndarray) -> bool:
    """Whether the off-diagonal elements of ``R`` (m, m) are all zero."""
    m = R.shape[0]
    for a in range(m):
        for b in range(m):
            if a != b and R[a, b] != 0.0:
                return False
    return True


@njit(cache=True)
def _sequential_update_nb(
    P: np.ndarray,
    H: np.ndarray,
    dz: np.ndarray,
    r: np.ndarray,
    gains: np.ndarray,
    rejected: float,
) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """The Kalman update of uncorrelated rows (variances ``r`` (m,) times ``gains``; rows at
    ``rejected`` or above left out) one row at a time — the same ``x⁺ − x⁻`` and ``P⁺`` as the
    batch :func:`kalman_update_nb` with ``R = diag(r·gains)`` (exactly so in exact
    arithmetic), in ``O(m n (n + nnz))`` with ``nnz`` the non-zeros of a row of ``H`` instead
    of the batch's ``O(m n² + m² n + m³)``. Row ``i``, against the state already updated by
    the rows before it: ``e = δz_i − h_i δx``, ``p = P h_iᵀ``, ``s = h_i p + r_i g_i``, ``δx +=
    p e / s``, ``P −= p pᵀ / s``. Returns ``(δx, P⁺, δzᵀ S⁻¹ δz, ok)``: the correction, the
    symmetrised covariance, the sum of ``e² / s`` (the batch's ``δzᵀ S⁻¹ δz``) and False when
    an ``s`` is not positive (then the caller takes the batch path)."""
    n = P.shape[0]
    m = dz.shape[0]
    Pn = P.copy()
    dx = np.zeros(n)
    idx = np.empty(n, dtype=np.int64)
    hv = np.empty(n)
    p = np.empty(n)
    chi2 = 0.0
    for i in range(m):
        g = gains[i]
        if g >= rejected:
            continue
        e, s = _row_terms_nb(dx, Pn, H, dz, i, r[i] * g, idx, hv, p)
        if not s > 0.0:
            return dx, Pn, chi2, False
        chi2 += e * e / s
        _row_apply_nb(dx, Pn, p, e, s)
    _symmetrise_nb(Pn)
    return dx, Pn, chi2, True


@njit(cache=True)
def _row_terms_nb(
    dx: np.ndarray,
    Pn: np.ndarray,
    H: np.ndarray,
    dz: np.ndarray,
    i: int,
    var: float,
    idx: np.ndarray,
    hv: np.ndarray,
    p: np.ndarray,
) -> tuple[float, float]:
    """Row ``i`` against the update so far (``dx``, ``Pn``) with variance ``var``: its
    innovation ``e = δz_i − h_i δx`` and ``s = h_i p + var``, with ``p = Pn h_iᵀ`` written to
    ``p`` (``idx``, ``hv``: work space for the row's non-zeros)."""
    n = Pn.shape[0]
    q = 0  # the row's non-zeros
    for j in range(n):
        if H[i, j] != 0.0:
            idx[q] = j
            hv[q] = H[i, j]
            q += 1
    e = dz[i]
    for a in range(q):
        e -= hv[a] * dx[idx[a]]
    for j in range(n):
        p[j] = 0.0
    for a in range(q):  # P hᵀ from the rows of the symmetric P (contiguous)
        ha = hv[a]
        row = Pn[idx[a]]
        for j in range(n):
            p[j] += ha * row[j]
    s = var
    for a in range(q):
        s += hv[a] * p[idx[a]]
    return e, s


@njit(cache=True)
def _row_apply_nb(dx: np.ndarray, Pn: np.ndarray, p: np.ndarray, e: float, s: float) -> None:
    """The row's correction in place: ``δx += p e / s``, ``P −= p pᵀ / s``."""
    n = Pn.shape[0]
    inv = 1.0 / s
    for j in range(n):
        kj = p[j] * inv
        dx[j] += kj * e
        row = Pn[j]
        for c in range(n):
            row[c] -= kj * p[c]


@njit(cache=True)
def _symmetrise_nb(Pn: np.ndarray) -> None:
    """``(P + Pᵀ) / 2`` in place."""
    n = Pn.shape[0]
    for j in range(n):
        for c in range(j + 1, n):
            v = 0.5 * (Pn[j, c] + Pn[c, j])
            Pn[j, c] = v
            Pn[c, j] = v


@njit(cache=True)
def standardised_innovations_nb(
    dz: np.ndarray, H: np.ndarray, P: np.ndarray, R: np.ndarray
) -> np.ndarray:
    """``δz / √diag(H P Hᵀ + R)`` (m,) of an update's rows (the variance floored at 1e-300);
    arguments as :func:`kalman_update_nb`."""
    m, n = H.shape
    HP = H @ P
    out = np.empty(m)
    for i in range(m):
        s2 = 0.0
        for j in range(n):
            s2 += HP[i, j] * H[i, j]
        out[i] = dz[i] / math.sqrt(max(s2 + R[i, i], 1e-300))
    return out


@njit(cache=True)
def innovation_summary_nb(
    v: np.ndarray, kind: np.ndarray, groups: np.ndarray, gains: np.ndarray, rejected: float
) -> tuple[np.ndarray, float, int]:
    """The output row's summaries of one update's standardised innovations ``v`` (m,) of kind
    codes ``kind`` (m,): the RMS of the rows of each group (``groups`` (G, n_kinds) a
    kind-code table per group; NaN for a group without rows), the largest ``|v|`` (NaN when
    any is NaN) and the rows down-weighted (``1 < gains < rejected``; ``gains`` empty: 0)."""
    G = groups.shape[0]
    ss = np.zeros(G)
    cnt = np.zeros(G, dtype=np.int64)
    mx = -np.inf
    for i in range(v.shape[0]):
        a = abs(v[i])
        if a > mx or a != a:
            if mx == mx:  # NaN stays
                mx = a
        for g in range(G):
            if groups[g, kind[i]]:
                ss[g] += v[i] * v[i]
                cnt[g] += 1
    rms = np.full(G, np.nan)
    for g in range(G):
        if cnt[g]:
            rms[g] = math.sqrt(ss[g] / cnt[g])
    n_down = 0
    for i in range(gains.shape[0]):
        if gains[i] > 1.0 and gains[i] < rejected:
            n_down += 1
    return rms, mx, n_down


@njit(cache=True)
def integrity_figures_nb(
    P: np.ndarray,
    x: np.ndarray,
    r: np.ndarray,
    v: np.ndarray,
    t: float,
    v_prev: np.ndarray,
    t_prev: float,
    dv_update: np.ndarray,
    innov: np.ndarray,
    kind: np.ndarray,
    table: np.ndarray,
) -> tuple[int, float, float, float]:
    """The integrity monitor's figures of an epoch in one call: :func:`state_fault_nb`
    (``P``, ``x``, ``r``); the speed ``|v|`` (m/s); the acceleration ``|v − v_prev +
    dv_update| / (t − t_prev)`` (m/s²; NaN without a previous epoch — ``v_prev`` empty — or
    within 1 ms of it; ``dv_update`` the update's velocity correction, empty: none); the mean
    squared standardised innovation of the rows whose kind is flagged in ``table`` (NaN when
    none)."""
    fault = state_fault_nb(P, x, r)
    speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    acc = math.nan
    if v_prev.shape[0] == 3 and t > t_prev + 1e-3:
        ss = 0.0
        for c in range(3):
            d = v[c] - v_prev[c]
            if dv_update.shape[0] == 3:
                d = d + dv_update[c]
            ss += d * d
        acc = math.sqrt(ss) / (t - t_prev)
    s2 = 0.0
    cnt = 0
    for i in range(innov.shape[0]):
        if table[kind[i]]:
            s2 += innov[i] * innov[i]
            cnt += 1
    return fault, speed, acc, s2 / cnt if cnt else math.nan


@njit(cache=True)
def masked_max_abs_nb(v: np.ndarray, kind: np.ndarray, table: np.ndarray) -> float:
    """``max |v|`` over the rows whose kind code is flagged in ``table``; −1 when there is no
    such row, NaN when one of them is NaN (as ``numpy.abs(v[rows]).max()``)."""
    mx = -1.0
    for i in range(v.shape[0]):
        if table[kind[i]]:
            a = abs(v[i])
            if a != a:
                return a
            if a > mx:
                mx = a
    return mx


@njit(cache=True)
def state_fault_nb(P: np.ndarray, x: np.ndarray, r: np.ndarray) -> int:
    """0 when the state is sane, 1 when ``P``, ``x`` or ``r`` has a non-finite value, 2 when a
    diagonal element of ``P`` is not positive (the integrity monitor's first checks)."""
    t = 0.0
    for v in P.flat:
        t += v
    for v in x:
        t += v
    for v in r:
        t += v
    if not math.isfinite(t):
        return 1
    for i in range(P.shape[0]):
        if P[i, i] <= 0.0:
            return 2
    return 0


@njit(cache=True)
def igg3_gain_nb(a: float, k0: float, k1: float, rejected: float) -> float:
    """IGG-III variance gain of one standardised residual (the formula of
    :func:`tightnav.fusion.robust.igg3_gain`, element by element; ``rejected`` beyond ``k1``
    and for NaN)."""
    a = abs(a)
    if a >= k1 or a != a:
        return rejected
    if a > k0:
        return min((k1 - k0) ** 2 / k0 * a / (k1 - a) ** 2, rejected)
    return 1.0


@njit(cache=True)
def _reweight_rows_nb(
    dx: np.ndarray,
    Pn: np.ndarray,
    H: np.ndarray,
    dz: np.ndarray,
    r: np.ndarray,
    g_old: np.ndarray,
    g_new: np.ndarray,
    rejected: float,
) -> bool:
    """The update ``dx``, ``Pn`` (in place) of uncorrelated rows with variances ``r·g_old``
    turned into the one with ``r·g_new`` (gains that only grow, as the M-LS's do): each
    changed row once more as a measurement of weight ``1/(r g_new) − 1/(r g_old) < 0`` (0 for
    a row now at ``rejected``) — the information form's rank-one change, by the formulas of
    :func:`_sequential_update_nb` with that negative variance. False (``dx``, ``Pn`` then
    unusable) when a gain fell, or a row carries so much of what is known of a state that
    taking its weight back cancels (``|s|`` below 1e-6 of its variance): solve again then."""
    n = Pn.shape[0]
    idx = np.empty(n, dtype=np.int64)
    hv = np.empty(n)
    p = np.empty(n)
    changed = False
    for i in range(dz.shape[0]):
        go, gn = g_old[i], g_new[i]
        if go >= rejected or gn == go:
            continue
        if gn < go:
            return False
        w = (0.0 if gn >= rejected else 1.0 / (r[i] * gn)) - 1.0 / (r[i] * go)
        var = 1.0 / w
        e, s = _row_terms_nb(dx, Pn, H, dz, i, var, idx, hv, p)
        if not (s < 0.0 and -s > 1e-6 * -var):
            return False
        _row_apply_nb(dx, Pn, p, e, s)
        changed = True
    if changed:
        _symmetrise_nb(Pn)
    return True


@njit(cache=True)
def _mls_gains_diag_nb(
    dz: np.ndarray,
    H: np.ndarray,
    P: np.ndarray,
    R: np.ndarray,
    fixed: np.ndarray,
    k0: float,
    k1: float,
    iterations: int,
    rejected: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool, bool]:
    """:func:`mls_gains_nb` for a diagonal ``R``: the update with gains 1 one row at a time
    (:func:`_sequential_update_nb`), then per iteration only the rows whose gain changed
    re-weighted (:func:`_reweight_rows_nb`; solved again from the prior when that cancels).
    Each update gives the post-fit residuals ``v = δz − H δx`` (``= R_g S⁻¹ δz``), their
    variances ``diag(Q_v) = r_g − diag(H P⁺ Hᵀ)`` (``= R_g² diag(S⁻¹)``) and ``δzᵀ S⁻¹ δz =
    δzᵀ R_g⁻¹ v`` without forming ``S``. Returns ``(gains, δx, P⁺, done, ok)`` as
    :func:`mls_gains_nb` and False as ``ok`` when an update is not positive definite (the
    caller then takes the general path)."""
    m, n = H.shape
    gains = np.ones(m)
    r = np.empty(m)
    for i in range(m):
        r[i] = R[i, i]
    nz = np.empty((m, n), dtype=np.int64)  # each row's non-zero columns
    nnz = np.zeros(m, dtype=np.int64)
    for i in range(m):
        for j in range(n):
            if H[i, j] != 0.0:
                nz[i, nnz[i]] = j
                nnz[i] += 1
    dx, Pn = np.zeros(n), P
    g_upd = gains  # the gains of the update dx, Pn (none yet)
    have = False
    for _ in range(iterations):
        use = np.flatnonzero(gains < rejected)
        mu = use.shape[0]
        if mu == 0:
            break
        if not (have and _reweight_rows_nb(dx, Pn, H, dz, r, g_upd, gains, rejected)):
            dx, Pn, _, ok = _sequential_update_nb(P, H, dz, r, gains, rejected)
            if not ok:
                return gains, dx, Pn, False, False
        have, g_upd = True, gains
        chi2 = 0.0
        v = np.empty(mu)
        qv = np.empty(mu)
        for a in range(mu):
            ua = use[a]
            q = nnz[ua]
            hdx = 0.0
            hph = 0.0
            for b in range(q):
                j = nz[ua, b]
                hj = H[ua, j]
                hdx += hj * dx[j]
                t = 0.0
                for c in range(q):
                    t += Pn[j, nz[ua, c]] * H[ua, nz[ua, c]]
                hph += hj * t
            v[a] = dz[ua] - hdx
            qv[a] = r[ua] * gains[ua] - hph
            chi2 += dz[ua] * v[a] / (r[ua] * gains[ua])
        sigma0_2 = max(chi2 / mu, 1.0)
        new, same = _igg3_step_nb(gains, use, v, qv, sigma0_2, fixed, k0, k1, rejected)
        if same:  # converged: this update is the one with the final gains
            return gains, dx, Pn, True, True
        gains = new
    return gains, dx, Pn, False, True


@njit(cache=True)
def _igg3_step_nb(
    gains: np.ndarray,
    use: np.ndarray,
    v: np.ndarray,
    qv: np.ndarray,
    sigma0_2: float,
    fixed: np.ndarray,
    k0: float,
    k1: float,
    rejected: float,
) -> tuple[np.ndarray, bool]:
    """One M-LS iteration's new gains from the post-fit residuals ``v`` and ``diag(Q_v)``
    ``qv`` of the rows ``use``: each gain times the IGG-III gain of ``v / σ₀ / √qv`` (capped
    at ``rejected``), rows ``fixed`` at 1; and whether no gain changed beyond
    ``numpy.allclose``'s default tolerances."""
    new = gains.copy()
    for a in range(use.shape[0]):
        d = max(qv[a], 1e-30)
        g = igg3_gain_nb(v[a] / math.sqrt(sigma0_2) / math.sqrt(d), k0, k1, rejected)
        new[use[a]] = min(gains[use[a]] * g, rejected)
    same = True
    for i in range(gains.shape[0]):
        if fixed[i]:
            new[i] = 1.0
        if abs(new[i] - gains[i]) > 1e-8 + 1e-5 * abs(gains[i]):
            same = False
    return new, same


@njit(cache=True)
def mls_gains_nb(
    dz: np.ndarray,
    H: np.ndarray,
    P: np.ndarray,
    R: np.ndarray,
    fixed: np.ndarray,
    k0: float,
    k1: float,
    iterations: int,
    rejected: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The M-LS-KF's variance gains (m,) of one update from the same prior ``P`` (n, n): from
    gains 1, up to ``iterations`` times the standardised post-fit residuals of the update with
    the current gains (rows at ``rejected`` left out; ``S = H P Hᵀ + R_g``, ``σ₀² = max(δzᵀ
    S⁻¹ δz / m, 1)``, ``v = R_g S⁻¹ δz``, ``Q_v = R_g S⁻¹ R_g``, ``ṽ = v / σ₀ / √diag(Q_v)`` as
    :func:`tightnav.fusion.robust.mls_standardised_residuals`) multiply the gains by their
    IGG-III gain (:func:`igg3_gain_nb`, capped at ``rejected``); rows ``fixed`` keep gain 1;
    stops when the gains change no more than ``numpy.allclose``'s default tolerances or no row
    is left. ``dz`` (m,) innovations, ``H`` (m, n), ``R`` (m, m) nominal covariance, in the
    measurement units; C-contiguous float64. A diagonal ``R`` takes
    :func:`_mls_gains_diag_nb` (one row at a time), the general solve otherwise.

    Returns ``(gains, δx, P⁺, done)``: with ``done`` the correction ``x⁺ − x⁻`` and covariance
    of the update with exactly these gains (the last iteration's, when the gains converged on
    the diagonal path: the caller need not solve again), else ``δx``, ``P⁺`` mean nothing."""
    m = dz.shape[0]
    gains = np.ones(m)
    # a diagonal R (the TC, ZUPT and NHC rows): one row at a time; the general path below
    # takes v and diag(Q_v) element by element then (its off-diagonal zeros add exact zeros)
    diag_R = _is_diagonal_nb(R)
    if diag_R:
        g, dx, Pn, done, ok = _mls_gains_diag_nb(dz, H, P, R, fixed, k0, k1, iterations, rejected)
        if ok:
            return g, dx, Pn, done
    for _ in range(iterations):
        use = np.flatnonzero(gains < rejected)
        mu = use.shape[0]
        if mu == 0:
            break
        s = np.sqrt(gains[use])
        Hu = np.empty((mu, H.shape[1]))
        dzu = np.empty(mu)
        Ru = np.empty((mu, mu))
        for a in range(mu):
            Hu[a] = H[use[a]]
            dzu[a] = dz[use[a]]
            for b in range(mu):
                Ru[a, b] = R[use[a], use[b]] * s[a] * s[b]
        S = Hu @ P @ Hu.T + Ru
        rhs = np.empty((mu, mu + 1))  # [δz | R_g]: one factorisation of S for both
        rhs[:, 0] = dzu
        rhs[:, 1:] = Ru
        X = np.linalg.solve(S, rhs)
        Sinv_dz = np.ascontiguousarray(X[:, 0])
        sigma0_2 = max((dzu @ Sinv_dz) / mu, 1.0)
        qv = np.empty(mu)  # diag(Q_v)
        if diag_R:
            v = np.empty(mu)
            for a in range(mu):
                v[a] = Ru[a, a] * Sinv_dz[a]
                qv[a] = Ru[a, a] * X[a, 1 + a]
        else:
            v = Ru @ Sinv_dz
            Qv = Ru @ np.ascontiguousarray(X[:, 1:])
            for a in range(mu):
                qv[a] = Qv[a, a]
        new, same = _igg3_step_nb(gains, use, v, qv, sigma0_2, fixed, k0, k1, rejected)
        if same:
            break
        gains = new
    return gains, np.zeros(H.shape[1]), P, False


@njit(cache=True)
def feedback_nb(r: np.ndarray, v: np.ndarray, C: np.ndarray, x: np.ndarray, ix: np.ndarray) -> bool:
    """Closed-loop correction of the strapdown state in place: ``r −= x[POS]`` (m), ``v −=
    x[VEL]`` (m/s), ``C ← (I − [δψ×]) C`` with ``δψ = x[ATT]`` (rad), re-orthonormalised
    (its polar factor ``U Vᵀ`` with ``det = +1``, as :func:`tightnav.rotation.orthonormalize`,
    by :func:`_nearest_rotation_nb`). Returns False when that iteration does not converge
    (an attitude correction of the order of a radian): ``C`` is then the product, not yet
    orthonormalised — the caller finishes it with :func:`tightnav.rotation.orthonormalize`.
    ``r``, ``v``: ECEF position and velocity; ``C``: C_b_e; ``x``: the state vector; ``ix``:
    the layout's kernel index."""
    a, vi, p = ix[0], ix[1], ix[2]
    for i in range(3):
        r[i] -= x[p + i]
        v[i] -= x[vi + i]
    d0, d1, d2 = x[a], x[a + 1], x[a + 2]
    M = np.empty((3, 3))
    for j in range(3):  # (I − [δψ×]) C
        c0, c1, c2 = C[0, j], C[1, j], C[2, j]
        M[0, j] = c0 + d2 * c1 - d1 * c2
        M[1, j] = -d2 * c0 + c1 + d0 * c2
        M[2, j] = d1 * c0 - d0 * c1 + c2
    Y, ok = _nearest_rotation_nb(M)
    C[:, :] = Y
    return ok


@njit(cache=True)
def _nearest_rotation_nb(M: np.ndarray) -> tuple[np.ndarray, bool]:
    """The rotation nearest to a near-rotation ``M`` (3, 3) — its polar factor, ``U Vᵀ`` of
    its SVD — by the Newton–Schulz iteration ``M ← M (3 I − MᵀM) / 2``, which converges
    quadratically to it while the singular values are within (0, √3): until ``MᵀM`` is the
    identity to 1e-15. Returns ``(rotation, True)``, or ``(M, False)`` when ``M`` is too far
    from a rotation for the iteration (or a reflection)."""
    Y = M.copy()
    G = np.empty((3, 3))
    Z = np.empty((3, 3))
    for _ in range(8):
        err = 0.0
        for i in range(3):
            for j in range(3):
                g = Y[0, i] * Y[0, j] + Y[1, i] * Y[1, j] + Y[2, i] * Y[2, j]
                G[i, j] = g
                err = max(err, abs(g - (1.0 if i == j else 0.0)))
        if err < 1e-15:
            det = (
                Y[0, 0] * (Y[1, 1] * Y[2, 2] - Y[1, 2] * Y[2, 1])
                - Y[0, 1] * (Y[1, 0] * Y[2, 2] - Y[1, 2] * Y[2, 0])
                + Y[0, 2] * (Y[1, 0] * Y[2, 1] - Y[1, 1] * Y[2, 0])
            )
            return (Y, True) if det > 0.0 else (M, False)
        if err > 0.5:  # outside the iteration's safe range
            return M, False
        for i in range(3):
            for j in range(3):
                t = 0.0
                for k in range(3):
                    t += Y[i, k] * ((1.5 if k == j else 0.0) - 0.5 * G[k, j])
                Z[i, j] = t
        Y, Z = Z, Y
    return M, False


@njit(cache=True)
def gravity_terms_nb(r: np.ndarray) -> tuple[np.ndarray, float]:
    """Compiled :func:`~tightnav.fusion.dynamics.gravity_gradient_terms`: ECEF gravity (3,)
    (m/s²) at ``r`` (ECEF, m) and the geocentric radius of the ellipsoid (m) at its geodetic
    latitude (the same fixed-point latitude iteration as
    :func:`tightnav.frames.ecef_to_geodetic`)."""
    x, y, z = r[0], r[1], r[2]
    p = math.sqrt(x * x + y * y)
    zk = z
    for _ in range(8):
        rho = math.sqrt(p * p + zk * zk)
        sinp = zk / rho if rho > 0.0 else 0.0
        zk = z + WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sinp * sinp) * WGS84_E2 * sinp
    lat = math.atan2(zk, p)
    sl, cl = math.sin(lat), math.cos(lat)
    R_E = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sl * sl)
    r_eS = R_E * math.sqrt(cl * cl + (1.0 - WGS84_E2) ** 2 * sl * sl)
    gx, gy, gz = gravity_ecef_nb(x, y, z)
    return np.array([gx, gy, gz]), r_eS


@njit(cache=True)
def predict_blocks_nb(
    r: np.ndarray,
    v: np.ndarray,
    C: np.ndarray,
    prev: np.ndarray,
    a: np.ndarray,
    u: np.ndarray,
    d: np.ndarray,
    end: np.ndarray,
    bounds: np.ndarray,
    t0: float,
    P: np.ndarray,
    q_rate: np.ndarray,
    x: np.ndarray,
    cs: bool,
    precise: bool,
    w_ie: float,
    track: bool,
    Phi: np.ndarray,
    ix: np.ndarray,
) -> tuple[np.ndarray, float, np.ndarray]:
    """The prediction of :meth:`tightnav.fusion.filter.ErrorStateFilter.predict_to`, compiled.

    For each block ``bounds[b]:bounds[b+1]`` (:func:`block_bounds_nb`) of the bias-corrected
    increments ``a`` (rad), ``u`` (m/s) over ``d`` (s) ending at ``end`` (GPS s)
    (:func:`interval_increments_nb`): the strapdown steps in place on ``r`` (ECEF, m), ``v``
    (m/s), ``C`` (C_b_e) and ``prev`` (the coning/sculling memory, see
    :func:`tightnav.ins.mechanization.integrate_increments_nb`; ``cs``, ``precise`` as there);
    the covariance step ``P⁻ = Φ (P + Q'/2) Φᵀ + Q'/2`` with Φ
    (:func:`~tightnav.fusion.dynamics.transition_nb`) from the block's start state and mean
    specific force (m/s²) and angular rate (rad/s), gravity terms at the interval's start,
    ``Q' = q_rate · τ`` (``q_rate``: PSDs per state); the clock prediction
    ``x[CLK] += τ x[CLKD]`` (m, in place on ``x``; ``ix``: the layout's kernel index).
    ``t0``: time of the start state (GPS s); ``w_ie``: Earth rate (rad/s). With
    ``track`` each block's Φ is multiplied into ``Phi`` (the epoch transition for the
    smoother). Returns ``(P⁻, time of the state (GPS s), Phi)``.
    """
    g, r_eS = gravity_terms_nb(r)
    e3 = np.zeros((0, 3))
    e33 = np.zeros((0, 3, 3))
    f = np.zeros(3)
    w = np.zeros(3)
    clk, clkd = ix[7], ix[8]
    t = t0
    for b in range(bounds.shape[0] - 1):
        c0, c1 = bounds[b], bounds[b + 1]
        tau = end[c1 - 1] - t
        T = 0.0
        f[:] = 0.0
        w[:] = 0.0
        for i in range(c0, c1):
            T += d[i]
            for j in range(3):
                f[j] += u[i, j]
                w[j] += a[i, j]
        f /= T
        w /= T
        C0 = C.copy()
        r0 = r.copy()
        integrate_increments_nb(
            r, v, C, prev, a[c0:c1], u[c0:c1], d[c0:c1], cs, precise, e3, e3, e33
        )
        t = end[c1 - 1]
        Phi_b = transition_nb(P.shape[0], tau, C0, f, w, r0, g, r_eS, w_ie, ix)
        P = propagate_covariance_nb(P, Phi_b, q_rate, tau)
        if track:
            Phi = Phi_b @ Phi
        if clk >= 0:
            x[clk] += tau * x[clkd]
    return P, t, Phi
