"""The compiled (Numba) rows of the tightly coupled GNSS model of one epoch.

:func:`tc_rows_nb` is :func:`tightnav.fusion.models.pseudorange.tc_measurements` — antenna
state by the lever arm, line of sight (:func:`tightnav.gnss.epoch_kernels.los_nb`), predicted
pseudoranges and range rates, their Jacobian rows and variances — in one compiled call, the
same operations in the same order as the NumPy form it replaced (the formulas are in the
docstring of :mod:`tightnav.fusion.models.pseudorange`). :func:`tc_epoch_nb` is the whole
epoch in one call: the corrections (:func:`tightnav.gnss.epoch_kernels.correct_epoch_nb`),
the masks of :func:`tightnav.gnss.observables.correct_epoch` and the systems, then
:func:`tc_rows_nb` — the same kernels on the same figures, without the Python between them.
Imported at the first TC epoch only.

Units: SI (m, m/s, rad, rad/s); states as in :mod:`tightnav.fusion.layout`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...constants import C_MPS, OMEGA_IE_RADPS
from ...gnss.epoch_kernels import correct_epoch_nb, los_nb

__all__ = ["ELEVATION_RULES", "tc_epoch_nb", "tc_rows_nb"]

#: ``rule`` of :func:`tc_rows_nb` by the name of ``filter.elevation_weighting``.
ELEVATION_RULES = {"seed": 0, "sin": 1, "sin2": 2, "equal": 3}
_EL_30 = float(np.radians(30.0))
_EL_1 = float(np.radians(1.0))


@njit(cache=True)
def _skew_nb(v0: float, v1: float, v2: float) -> np.ndarray:
    S = np.zeros((3, 3))
    S[0, 1], S[0, 2] = -v2, v1
    S[1, 0], S[1, 2] = v2, -v0
    S[2, 0], S[2, 1] = -v1, v0
    return S


@njit(cache=True)
def _mv(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    for i in range(3):
        out[i] = M[i, 0] * v[0] + M[i, 1] * v[1] + M[i, 2] * v[2]
    return out


@njit(cache=True)
def tc_rows_nb(
    r_eb: np.ndarray,
    v_eb: np.ndarray,
    C: np.ndarray,
    w: np.ndarray,
    lev: np.ndarray,
    dt_s: float,
    x: np.ndarray,
    ix: np.ndarray,
    n: int,
    isb_col: np.ndarray,
    r_ej: np.ndarray,
    v_ej: np.ndarray,
    pr: np.ndarray,
    rr: np.ndarray,
    el: np.ndarray,
    cn0: np.ndarray,
    var_factor: np.ndarray,
    rule: int,
    cn0_weighting: bool,
    cn0_ref: float,
    var_pr0: float,
    var_rr0: float,
    use_rr: bool,
    scale_factors: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rows of one epoch: ``(dz (M,), H (M, n), var (M,), row_sat (M,))`` — the pseudoranges
    of all ``m`` satellites, then the range rates of those with a finite ``rr`` (when
    ``use_rr``); ``row_sat`` the satellite index of each row.

    Nominal IMU state ``r_eb``, ``v_eb``, ``C`` (C_b_e), corrected rate ``w`` (rad/s), lever
    arm ``lev`` (body, m); ``dt_s`` the state time minus the reception time (s); ``x`` the
    state vector, ``ix`` the layout's kernel index, ``n`` its size; ``isb_col`` the ISB state
    of each satellite (−1: none). Per satellite: ``r_ej``, ``v_ej`` (m, 3), corrected
    pseudorange ``pr`` (m) and range rate ``rr`` (m/s), elevation ``el`` (rad), C/N0 ``cn0``
    (dB-Hz), ``var_factor`` (empty: 1). ``rule``: :data:`ELEVATION_RULES`; C/N0 weighting
    below ``cn0_ref``; ``var_pr0``, ``var_rr0`` the nominal variances (m², m²/s²);
    ``scale_factors``: the layout has gyro scale-factor states."""
    m = r_ej.shape[0]
    a0, vi, p0, bg0, sg0, clk, clkd = ix[0], ix[1], ix[2], ix[4], ix[6], ix[7], ix[8]
    Cl = _mv(C, lev)
    wl = np.empty(3)  # ω × l
    wl[0] = w[1] * lev[2] - w[2] * lev[1]
    wl[1] = w[2] * lev[0] - w[0] * lev[2]
    wl[2] = w[0] * lev[1] - w[1] * lev[0]
    Cwl = _mv(C, wl)
    r_ea = np.empty(3)
    v_ea = np.empty(3)
    om_cl = (-OMEGA_IE_RADPS * Cl[1], OMEGA_IE_RADPS * Cl[0], 0.0)  # Ω_ie C l
    for i in range(3):
        r_ea[i] = r_eb[i] + Cl[i]
        v_ea[i] = v_eb[i] + Cwl[i] - om_cl[i]
    for i in range(3):
        r_ea[i] = r_ea[i] - v_ea[i] * dt_s
    rng, u, _, vj = los_nb(r_ea, r_ej, v_ej)

    gain = np.ones(m)
    for i in range(m):
        e = el[i]
        if rule == 0:
            if e < _EL_30:
                gain[i] = 1.0 / (2.0 * math.sin(max(e, _EL_1)))
        elif rule == 1 or rule == 2:
            s = min(max(math.sin(e), 0.05), 1.0)
            s2 = s * s
            gain[i] = 1.0 / s2 if rule == 1 else 1.0 + 1.0 / s2
        if cn0_weighting:
            c = cn0[i] if math.isfinite(cn0[i]) else cn0_ref
            gain[i] = gain[i] * math.pow(10.0, max(cn0_ref - c, 0.0) / 10.0)

    n_rr = 0
    if use_rr:
        for i in range(m):
            if math.isfinite(rr[i]):
                n_rr += 1
    M = m + n_rr
    dz = np.empty(M)
    H = np.zeros((M, n))
    var = np.empty(M)
    row_sat = np.empty(M, dtype=np.int64)
    S_cl = _skew_nb(Cl[0], Cl[1], Cl[2])
    for i in range(m):
        isb = x[isb_col[i]] if isb_col[i] >= 0 else 0.0
        dz[i] = pr[i] - (rng[i] + x[clk] + isb)
        ux, uy, uz = -u[i, 0], -u[i, 1], -u[i, 2]
        for j in range(3):
            H[i, p0 + j] = u[i, j]
            H[i, a0 + j] = ux * S_cl[0, j] + uy * S_cl[1, j] + uz * S_cl[2, j]
        H[i, clk] = 1.0
        if isb_col[i] >= 0:
            H[i, isb_col[i]] = 1.0
        v = var_pr0 * gain[i]
        if var_factor.shape[0] == m:
            v = v * var_factor[i]
        var[i] = v
        row_sat[i] = i
    if n_rr == 0:
        return dz, H, var, row_sat
    # Ω_ie [(C l)×] − [(C (ω × l))×], and C [l×]
    Om = _skew_nb(0.0, 0.0, OMEGA_IE_RADPS)
    S_w = _skew_nb(Cwl[0], Cwl[1], Cwl[2])
    A_rr = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            A_rr[r, c] = (
                Om[r, 0] * S_cl[0, c] + Om[r, 1] * S_cl[1, c] + Om[r, 2] * S_cl[2, c]
            ) - S_w[r, c]
    S_l = _skew_nb(lev[0], lev[1], lev[2])
    k = m
    for i in range(m):
        if not math.isfinite(rr[i]):
            continue
        a = u[i, 0] * vj[i, 0] + u[i, 1] * vj[i, 1] + u[i, 2] * vj[i, 2]
        b = (
            u[i, 0] * (v_ea[0] + OMEGA_IE_RADPS * -r_ea[1])
            + u[i, 1] * (v_ea[1] + OMEGA_IE_RADPS * r_ea[0])
            + u[i, 2] * v_ea[2]
        )
        rr_pred = (a - b) / (1.0 + a / C_MPS) + x[clkd]
        dz[k] = rr[i] - rr_pred
        ltf = 1.0 / (1.0 + a / C_MPS)
        uo0, uo1, uo2 = u[i, 0] * ltf, u[i, 1] * ltf, u[i, 2] * ltf
        # −uo C, then (−uo C) [l×]
        nc = np.empty(3)
        for j in range(3):
            nc[j] = -uo0 * C[0, j] + -uo1 * C[1, j] + -uo2 * C[2, j]
        for j in range(3):
            H[k, vi + j] = (uo0, uo1, uo2)[j]
            H[k, a0 + j] = uo0 * A_rr[0, j] + uo1 * A_rr[1, j] + uo2 * A_rr[2, j]
            h_bg = nc[0] * S_l[0, j] + nc[1] * S_l[1, j] + nc[2] * S_l[2, j]
            H[k, bg0 + j] = h_bg
            if scale_factors:
                H[k, sg0 + j] = h_bg * w[j]
        H[k, clkd] = 1.0
        g = gain[i] * gain[i] if rule == 0 else gain[i]
        var[k] = var_rr0 * g
        row_sat[k] = i
        k += 1
    return dz, H, var, row_sat


@njit(cache=True)
def tc_epoch_nb(
    a: int,
    b: int,
    r_ea: np.ndarray,
    r_ej: np.ndarray,
    v_ej: np.ndarray,
    pr_raw: np.ndarray,
    dt_sv: np.ndarray,
    doppler: np.ndarray,
    freq: np.ndarray,
    ddt_sv: np.ndarray,
    bds: np.ndarray,
    cn0: np.ndarray,
    var_factor: np.ndarray,
    allowed: np.ndarray,
    isb_col: np.ndarray,
    t_rx_gps_s: float,
    iono_mode: int,
    gps_a: np.ndarray,
    gps_b: np.ndarray,
    bds_a: np.ndarray,
    bds_b: np.ndarray,
    tropo_mode: int,
    doy: float,
    niell: np.ndarray,
    el_mask_rad: float,
    cn0_mask: float,
    r_eb: np.ndarray,
    v_eb: np.ndarray,
    C: np.ndarray,
    w: np.ndarray,
    lev: np.ndarray,
    dt_s: float,
    x: np.ndarray,
    ix: np.ndarray,
    n: int,
    rule: int,
    cn0_weighting: bool,
    cn0_ref: float,
    var_pr0: float,
    var_rr0: float,
    use_rr: bool,
    scale_factors: bool,
    kind_pr: int,
    kind_rr: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rows of the epoch in rows ``a:b`` of the whole file's observable arrays (per row:
    ``r_ej``, ``v_ej``, ``pr_raw``, ``dt_sv``, ``doppler``, ``freq``, ``ddt_sv``, ``bds`` as
    :func:`~tightnav.gnss.epoch_kernels.correct_epoch_nb`; ``cn0``; ``var_factor`` (empty: 1);
    ``allowed`` the rows of the systems used; ``isb_col`` as :func:`tc_rows_nb`): corrections
    at the antenna ``r_ea`` (``t_rx_gps_s`` and the atmosphere arguments as
    :func:`~tightnav.gnss.epoch_kernels.correct_epoch_nb`); the satellites at or above
    ``el_mask_rad``, not below ``cn0_mask`` (when positive; an unknown C/N0 passes), of the
    allowed systems; their rows by :func:`tc_rows_nb` (the state and weighting arguments
    from ``r_eb`` on). Returns ``(dz, H, R, kind, row)``: ``R`` the diagonal covariance,
    ``kind`` ``kind_pr`` / ``kind_rr`` per row and ``row`` the file row of each row's
    satellite; empty when no satellite is kept."""
    el, _, _, _, pr, rr = correct_epoch_nb(
        r_ea, r_ej[a:b], v_ej[a:b], pr_raw[a:b], dt_sv[a:b], doppler[a:b], freq[a:b],
        ddt_sv[a:b], bds[a:b], t_rx_gps_s, iono_mode, gps_a, gps_b, bds_a, bds_b, tropo_mode,
        doy, niell,
    )  # fmt: skip
    m = b - a
    keep = np.empty(m, dtype=np.int64)
    q = 0
    for i in range(m):
        ok = el[i] >= el_mask_rad and allowed[a + i]
        if cn0_mask > 0.0 and cn0[a + i] < cn0_mask:
            ok = False
        if ok:
            keep[q] = i
            q += 1
    if q == 0:
        return np.zeros(0), np.zeros((0, n)), np.zeros((0, 0)), np.zeros(0, np.int64), keep[:0]
    k = keep[:q]
    r_k = np.empty((q, 3))
    v_k = np.empty((q, 3))
    pr_k = np.empty(q)
    rr_k = np.empty(q)
    el_k = np.empty(q)
    cn0_k = np.empty(q)
    isb_k = np.empty(q, dtype=np.int64)
    vf_k = np.empty(q if var_factor.shape[0] > 0 else 0)
    for j in range(q):
        i = k[j]
        for c in range(3):
            r_k[j, c] = r_ej[a + i, c]
            v_k[j, c] = v_ej[a + i, c]
        pr_k[j], rr_k[j], el_k[j] = pr[i], rr[i], el[i]
        cn0_k[j], isb_k[j] = cn0[a + i], isb_col[a + i]
        if vf_k.shape[0]:
            vf_k[j] = var_factor[a + i]
    dz, H, var, row_sat = tc_rows_nb(
        r_eb, v_eb, C, w, lev, dt_s, x, ix, n, isb_k, r_k, v_k, pr_k, rr_k, el_k, cn0_k, vf_k,
        rule, cn0_weighting, cn0_ref, var_pr0, var_rr0, use_rr, scale_factors,
    )  # fmt: skip
    M = dz.shape[0]
    R = np.zeros((M, M))
    kind = np.empty(M, dtype=np.int64)
    row = np.empty(M, dtype=np.int64)
    for j in range(M):
        R[j, j] = var[j]
        kind[j] = kind_pr if j < q else kind_rr
        row[j] = a + k[row_sat[j]]
    return dz, H, R, kind, row
