"""Tightly coupled measurement model: pseudoranges and pseudorange rates at the antenna.

For the current nominal (INS) state the model returns one :class:`MeasurementSet`
``(dz, H, R)`` — innovations, Jacobian w.r.t. the error state of :mod:`tightnav.fusion.states`,
measurement covariance — for the satellites of one epoch's GNSS TC record
(:class:`tightnav.gnss.observables.EpochMeasurements`).

Antenna state from the IMU state and the lever arm ``l = l_ba^b`` (body FRD, IMU → antenna)::

    r_ea^e = r_eb^e + C_b^e l
    v_ea^e = v_eb^e + C_b^e (ω_ib^b × l) − Ω_ie^e C_b^e l

Prediction (the full form of the seed's equation, Groves (8.34)–(8.45)): with the exact Sagnac
rotation of :func:`tightnav.gnss.observables.line_of_sight`,

    ρ̂ = |C_I^e(τ) r_ej − r_ea| + c·dt_rx (+ ISB of the satellite's system)
    ρ̂̇ = u_as^T [C_I^e(τ)(v_ej + Ω r_ej) − (v_ea + Ω r_ea)] + c·ddt_rx

The innovation is ``dz = measured − predicted``; with the error conventions of the state
(``x = estimate − truth`` for the navigation part) it is ``dz ≈ H x``, where, per satellite with
line of sight ``u``:

- pseudorange: ``H[POS] = uᵀ``, ``H[ATT] = −uᵀ [(C l)×]``, ``H[CLK] = 1`` (or the ISB column
  as well for a non-reference system);
- pseudorange rate: ``H[VEL] = uᵀ``,
  ``H[ATT] = uᵀ (Ω_ie [(C l)×] − [(C (ω × l))×])``, ``H[BG] = −uᵀ C [l×]``, ``H[CLKD] = 1``.

(Without lever arm these are the seed's H.) The dependence of the range rate on position
(through ``u`` and Ω r, ~1e-4 (m/s)/m) is neglected, as in the seed.

Measurement variances (the seed's 6.6): ``σ_ρ² g`` and ``σ_ρ̇² g²`` with the elevation gain
``g = 1/(2 sin el)`` below 30° and 1 above (``elevation_weighting = "seed"``; ``"equal"``: 1);
or ``σ² g`` for both with ``g = 1/sin² el`` (``"sin"``) or ``1 + 1/sin² el`` (``"sin2"``);
optional C/N0 weighting multiplies both by ``10^((C/N0_ref − C/N0)/10)`` where C/N0 < ref.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..earth import OMEGA_IE_SKEW
from ..gnss.observables import EpochMeasurements, light_time_factor, line_of_sight, range_rate
from ..rotation import skew
from .states import ATT, BG, CLK, CLKD, POS, VEL, FilterConfig

__all__ = [
    "KIND_PSEUDORANGE",
    "KIND_RANGE_RATE",
    "MeasurementSet",
    "antenna_state",
    "elevation_gain",
    "tc_measurements",
]

KIND_PSEUDORANGE = 0
KIND_RANGE_RATE = 1


@dataclass
class MeasurementSet:
    """Linearised measurements of one epoch: ``dz ≈ H x + noise``, ``noise ~ N(0, R)``."""

    dz: np.ndarray  #: (m,) innovations, measured − predicted (m or m/s)
    H: np.ndarray  #: (m, n) Jacobian w.r.t. the error state
    R: np.ndarray  #: (m, m) measurement covariance (diagonal here)
    kind: np.ndarray  #: (m,) KIND_PSEUDORANGE or KIND_RANGE_RATE
    sat: np.ndarray  #: (m,) satellite id of each row

    @property
    def m(self) -> int:
        """Number of rows."""
        return int(self.dz.shape[0])

    def select(self, keep: np.ndarray) -> MeasurementSet:
        """The rows where ``keep`` is true."""
        keep = np.asarray(keep, dtype=bool)
        return MeasurementSet(
            self.dz[keep], self.H[keep], self.R[np.ix_(keep, keep)], self.kind[keep], self.sat[keep]
        )


def antenna_state(
    r_eb_e: np.ndarray,
    v_eb_e: np.ndarray,
    C_b_e: np.ndarray,
    omega_ib_b: np.ndarray,
    l_ba_b: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Antenna position (m) and velocity (m/s), ECEF, from the IMU state and the lever arm
    ``l_ba_b`` (body FRD, m); ``omega_ib_b`` (rad/s) the bias-corrected angular rate."""
    Cl = C_b_e @ l_ba_b
    r_ea = r_eb_e + Cl
    v_ea = v_eb_e + C_b_e @ _cross(omega_ib_b, l_ba_b) - OMEGA_IE_SKEW @ Cl
    return r_ea, v_ea


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b``; written out in plain floats for two 3-vectors (np.cross is slow on those)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != (3,) or b.shape != (3,):
        return np.cross(a, b)
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def elevation_gain(el_rad: np.ndarray, rule: str = "seed") -> np.ndarray:
    """Variance gain of the elevation: the seed's ``1/(2 sin el)`` below 30° and 1 above
    (``"seed"``), ``1/sin² el`` (``"sin"``: a σ/sin el noise), RTKLIB's ``1 + 1/sin² el``
    (``"sin2"``, as SPP's), or 1 (``"equal"``); sin el is floored at 0.05 for ``sin``/``sin2``."""
    el = np.asarray(el_rad, dtype=np.float64)
    g = np.ones_like(el)
    if rule == "seed":
        low = el < np.radians(30.0)
        g[low] = 1.0 / (2.0 * np.sin(np.clip(el[low], np.radians(1.0), None)))
    elif rule in ("sin", "sin2"):
        s2 = np.clip(np.sin(el), 0.05, 1.0) ** 2
        g = 1.0 / s2 if rule == "sin" else 1.0 + 1.0 / s2
    return g


def tc_measurements(
    meas: EpochMeasurements,
    r_eb_e: np.ndarray,
    v_eb_e: np.ndarray,
    C_b_e: np.ndarray,
    omega_ib_b: np.ndarray,
    x: np.ndarray,
    isb_col: np.ndarray,
    config: FilterConfig,
    dt_s: float = 0.0,
) -> MeasurementSet:
    """Innovations, Jacobian and covariance of one epoch's pseudoranges and range rates.

    ``r_eb_e``, ``v_eb_e``, ``C_b_e``: IMU nominal state (m, m/s); ``omega_ib_b`` (rad/s)
    bias-corrected angular rate; ``x`` the state vector (clock, drift, ISB taken from it);
    ``isb_col`` (m,) the ISB state index of each satellite's system (−1 for the reference
    clock system). ``dt_s``: the nominal state's time minus the signal reception time (s);
    the antenna is moved back by ``v_ea dt_s`` (first order) to the reception time.
    """
    n = x.shape[0]
    lev = np.asarray(config.lever_arm_m, dtype=np.float64)
    r_ea, v_ea = antenna_state(r_eb_e, v_eb_e, C_b_e, omega_ib_b, lev)
    r_ea = r_ea - v_ea * dt_s
    los = line_of_sight(r_ea, meas.r_ej_e, meas.v_ej_e)
    u = los.u_as_e
    m_sat = meas.n
    isb = np.where(isb_col >= 0, x[np.maximum(isb_col, 0)], 0.0) if n > CLKD + 1 else 0.0
    pr_pred = los.range_m + x[CLK] + isb
    rr_pred = range_rate(los, r_ea, v_ea) + x[CLKD]

    Cl = C_b_e @ lev
    H_pr = np.zeros((m_sat, n))
    H_pr[:, POS] = u
    H_pr[:, ATT] = -u @ skew(Cl)
    H_pr[:, CLK] = 1.0
    rows = np.flatnonzero(isb_col >= 0)
    H_pr[rows, isb_col[rows]] = 1.0

    gain = elevation_gain(meas.el_rad, config.elevation_weighting)
    if config.cn0_weighting:
        cn0 = np.where(np.isfinite(meas.cn0_dbhz), meas.cn0_dbhz, config.cn0_ref_dbhz)
        gain = gain * 10.0 ** (np.clip(config.cn0_ref_dbhz - cn0, 0.0, None) / 10.0)
    var_pr = config.pseudorange_sd_m**2 * gain
    if meas.pr_var_factor is not None:  # iono-free combination: the noise of both signals
        var_pr = var_pr * meas.pr_var_factor

    dz = [meas.pseudorange_m - pr_pred]
    H = [H_pr]
    var = [var_pr]
    kind = [np.full(m_sat, KIND_PSEUDORANGE)]
    sat = [meas.sat]
    if config.use_range_rate:
        ok = np.isfinite(meas.range_rate_mps)
        if ok.any():
            uo = u[ok] * light_time_factor(los)[ok, None]  # ∂ρ̇/∂(antenna velocity)
            w_l = C_b_e @ _cross(omega_ib_b, lev)
            H_rr = np.zeros((int(ok.sum()), n))
            H_rr[:, VEL] = uo
            H_rr[:, ATT] = uo @ (OMEGA_IE_SKEW @ skew(Cl) - skew(w_l))
            H_rr[:, BG] = -uo @ C_b_e @ skew(lev)
            H_rr[:, CLKD] = 1.0
            dz.append(meas.range_rate_mps[ok] - rr_pred[ok])
            H.append(H_rr)
            # the seed squares its gain for the range rate; the sin rules are variance gains
            g_rr = gain[ok] ** 2 if config.elevation_weighting == "seed" else gain[ok]
            var.append(config.range_rate_sd_mps**2 * g_rr)
            kind.append(np.full(int(ok.sum()), KIND_RANGE_RATE))
            sat.append(meas.sat[ok])
    v = np.concatenate(var)
    return MeasurementSet(
        dz=np.concatenate(dz),
        H=np.vstack(H),
        R=np.diag(v),
        kind=np.concatenate(kind),
        sat=np.concatenate(sat),
    )
