"""Tightly coupled GNSS model: pseudoranges and pseudorange rates at the antenna.

For the current nominal (INS) state the model returns one
:class:`~tightnav.fusion.models.base.MeasurementSet` ``(dz, H, R)`` for the satellites of one
epoch's GNSS TC record (:class:`tightnav.gnss.observables.EpochMeasurements`, corrected for
the satellite clock, relativity, group delay and the atmosphere at the predicted antenna
position by :func:`tightnav.gnss.observables.correct_epoch`). Row kinds: ``pseudorange``
(m; a receiver clock jump shifts them all alike) and ``range_rate`` (m/s).

Antenna state from the IMU state and the lever arm ``l = l_ba^b`` (body FRD, IMU → antenna),
:func:`~tightnav.fusion.models.base.antenna_state`. Prediction (the full form of the seed's
equation, Groves (8.34)–(8.45)): with the exact Sagnac rotation of
:func:`tightnav.gnss.observables.line_of_sight`,

    ρ̂ = |C_I^e(τ) r_ej − r_ea| + c·dt_rx (+ ISB of the satellite's system)
    ρ̂̇ = u_as^T [C_I^e(τ)(v_ej + Ω r_ej) − (v_ea + Ω r_ea)] + c·ddt_rx

The innovation is ``dz = measured − predicted``; with the error conventions of the state
(``x = estimate − truth`` for the navigation part) it is ``dz ≈ H x``, where, per satellite with
line of sight ``u``:

- pseudorange: ``H[POS] = uᵀ``, ``H[ATT] = −uᵀ [(C l)×]``, ``H[CLK] = 1`` (or the ISB column
  as well for a non-reference system);
- pseudorange rate: ``H[VEL] = uᵀ``,
  ``H[ATT] = uᵀ (Ω_ie [(C l)×] − [(C (ω × l))×])``, ``H[BG] = −uᵀ C [l×]``, ``H[CLKD] = 1``;
  with gyro scale-factor states also ``H[SG] = −uᵀ C [l×] diag(ω)``.

(Without lever arm these are the seed's H.) The dependence of the range rate on position
(through ``u`` and Ω r, ~1e-4 (m/s)/m) is neglected, as in the seed.

Measurement variances (the seed's 6.6): ``σ_ρ² g`` and ``σ_ρ̇² g²`` with the elevation gain
``g = 1/(2 sin el)`` below 30° and 1 above (``elevation_weighting = "seed"``; ``"equal"``: 1);
or ``σ² g`` for both with ``g = 1/sin² el`` (``"sin"``) or ``1 + 1/sin² el`` (``"sin2"``);
optional C/N0 weighting multiplies both by ``10^((C/N0_ref − C/N0)/10)`` where C/N0 < ref.
"""

from __future__ import annotations

import numpy as np

from ...constants import C_MPS
from ...earth import OMEGA_IE_SKEW
from ...gnss.observables import (
    EpochMeasurements,
    GnssObservables,
    correct_epoch,
    light_time_factor,
    line_of_sight,
    range_rate,
    select,
)
from ...gnss.rinex.nav import NavData
from ...gnss.spp import SHARED_CLOCK
from ...options import Options
from ...rotation import skew
from ..layout import StateLayout
from .base import MeasurementSet, NavSnapshot, antenna_state, cross3, register_kind

__all__ = [
    "KIND_PSEUDORANGE",
    "KIND_RANGE_RATE",
    "PseudorangeModel",
    "elevation_gain",
    "isb_columns",
    "tc_measurements",
]

KIND_PSEUDORANGE = register_kind("pseudorange", "m", clock_common=True, summary="pr")
KIND_RANGE_RATE = register_kind("range_rate", "m/s", summary="rr")

#: Status of an epoch updated with GNSS measurements (tightly coupled).
STATUS_TC = "tc"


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


def isb_columns(layout: StateLayout, system: np.ndarray) -> np.ndarray:
    """ISB state index per satellite system letter (−1: the reference clock system; QZSS on
    the GPS clock, :data:`tightnav.gnss.spp.SHARED_CLOCK`)."""
    out = np.full(system.shape, -1, dtype=np.int64)
    for s in layout.clock_systems[1:]:
        out[system == s] = layout.isb_index(s)
    for s, ref in SHARED_CLOCK.items():
        if s not in layout.clock_systems and ref in layout.clock_systems[1:]:
            out[system == s] = layout.isb_index(ref)
    return out


def tc_measurements(
    meas: EpochMeasurements,
    r_eb_e: np.ndarray,
    v_eb_e: np.ndarray,
    C_b_e: np.ndarray,
    omega_ib_b: np.ndarray,
    x: np.ndarray,
    isb_col: np.ndarray,
    options: Options,
    layout: StateLayout,
    dt_s: float = 0.0,
) -> MeasurementSet:
    """Innovations, Jacobian and covariance of one epoch's pseudoranges and range rates.

    ``r_eb_e``, ``v_eb_e``, ``C_b_e``: IMU nominal state (m, m/s); ``omega_ib_b`` (rad/s)
    corrected angular rate; ``x`` the state vector (clock, drift, ISB taken from it);
    ``isb_col`` (m,) the ISB state index of each satellite's system (−1 for the reference
    clock system, :func:`isb_columns`). ``dt_s``: the nominal state's time minus the signal
    reception time (s); the antenna is moved back by ``v_ea dt_s`` (first order) to the
    reception time.
    """
    n = layout.n
    A, V, P_, BG = (layout[b] for b in ("ATT", "VEL", "POS", "BG"))
    clk, clkd = layout.index("CLK"), layout.index("CLKD")
    lev = np.asarray(options.imu.lever_arm_m, dtype=np.float64)
    r_ea, v_ea = antenna_state(r_eb_e, v_eb_e, C_b_e, omega_ib_b, lev)
    r_ea = r_ea - v_ea * dt_s
    los = line_of_sight(r_ea, meas.r_ej_e, meas.v_ej_e)
    u = los.u_as_e
    m_sat = meas.n
    isb = (
        np.where(isb_col >= 0, x[np.maximum(isb_col, 0)], 0.0)
        if len(layout.clock_systems) > 1
        else 0.0
    )
    pr_pred = los.range_m + x[clk] + isb
    rr_pred = range_rate(los, r_ea, v_ea) + x[clkd]

    Cl = C_b_e @ lev
    H_pr = np.zeros((m_sat, n))
    H_pr[:, P_] = u
    H_pr[:, A] = -u @ skew(Cl)
    H_pr[:, clk] = 1.0
    rows = np.flatnonzero(isb_col >= 0)
    H_pr[rows, isb_col[rows]] = 1.0

    gain = elevation_gain(meas.el_rad, options.filter.elevation_weighting)
    if options.filter.cn0_weighting:
        cn0 = np.where(np.isfinite(meas.cn0_dbhz), meas.cn0_dbhz, options.filter.cn0_ref_dbhz)
        gain = gain * 10.0 ** (np.clip(options.filter.cn0_ref_dbhz - cn0, 0.0, None) / 10.0)
    var_pr = options.filter.pseudorange_sd_m**2 * gain
    if meas.pr_var_factor is not None:  # iono-free combination: the noise of both signals
        var_pr = var_pr * meas.pr_var_factor

    dz = [meas.pseudorange_m - pr_pred]
    H = [H_pr]
    var = [var_pr]
    kind = [np.full(m_sat, KIND_PSEUDORANGE)]
    sat = [meas.sat]
    if options.filter.use_range_rate:
        ok = np.isfinite(meas.range_rate_mps)
        if ok.any():
            uo = u[ok] * light_time_factor(los)[ok, None]  # ∂ρ̇/∂(antenna velocity)
            w_l = C_b_e @ cross3(omega_ib_b, lev)
            H_rr = np.zeros((int(ok.sum()), n))
            H_rr[:, V] = uo
            H_rr[:, A] = uo @ (OMEGA_IE_SKEW @ skew(Cl) - skew(w_l))
            H_bg = -uo @ C_b_e @ skew(lev)
            H_rr[:, BG] = H_bg
            if layout.scale_factors:
                H_rr[:, layout["SG"]] = H_bg * np.asarray(omega_ib_b)[None, :]
            H_rr[:, clkd] = 1.0
            dz.append(meas.range_rate_mps[ok] - rr_pred[ok])
            H.append(H_rr)
            # the seed squares its gain for the range rate; the sin rules are variance gains
            g_rr = gain[ok] ** 2 if options.filter.elevation_weighting == "seed" else gain[ok]
            var.append(options.filter.range_rate_sd_mps**2 * g_rr)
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


class PseudorangeModel:
    """The tightly coupled GNSS model over a file's observables (module docstring).

    ``gobs``/``nav``: GNSS observables and navigation data; ``options``: the run's options
    (``options.gnss``: elevation mask and atmosphere of the per-epoch corrections; the
    satellites of other systems than ``options.gnss.systems`` are not used); ``outages``:
    epochs left out (a simulated outage, :meth:`tightnav.options.GnssOptions.outage_mask`).
    """

    name = "tc"
    status = STATUS_TC
    records = True
    clock_tagged = True

    def __init__(
        self,
        gobs: GnssObservables,
        nav: NavData,
        options: Options,
        layout: StateLayout,
        outages: np.ndarray | None = None,
    ) -> None:
        self.gobs, self.nav = gobs, nav
        self.options, self.layout = options, layout
        #: epochs left out (simulated outages), or None
        self.outages = outages if outages is not None and outages.any() else None
        self._allowed = set(options.gnss.systems)
        self._lever = options.lever_arm
        self._meas: tuple[int, EpochMeasurements] | None = None

    @property
    def n_epochs(self) -> int:
        """Number of epochs of the observables."""
        return self.gobs.n_epochs

    @property
    def epoch_tags(self) -> np.ndarray:
        """Receiver time tags of all epochs (GPS s)."""
        return self.gobs.t_rx_gps_s

    def epoch_tag(self, k: int) -> float | None:
        return float(self.gobs.t_rx_gps_s[k]) if k < self.gobs.n_epochs else None

    def state_time(self, k: int, t_tag: float, clock_pred_m: float) -> float:
        return t_tag - clock_pred_m / C_MPS

    def _epoch_measurements(self, k: int, snap: NavSnapshot) -> EpochMeasurements | None:
        """The corrected measurements of epoch ``k`` at the snapshot's antenna position (kept
        for a second linearisation of the same epoch, e.g. after a clock-jump repair)."""
        if self._meas is not None and self._meas[0] == k:
            return self._meas[1]
        gobs = self.gobs
        if gobs.epoch_start[k + 1] <= gobs.epoch_start[k]:
            return None
        if self.outages is not None and self.outages[k]:
            return None
        r_a = snap.r_eb_e + snap.C_b_e @ self._lever  # antenna position (as antenna_state)
        meas = correct_epoch(gobs, k, self.nav, r_a, self.options.gnss)
        if not self._allowed.issuperset(meas.system.tolist()):
            meas = select(meas, np.isin(meas.system, self.options.gnss.systems))
        self._meas = (k, meas)
        return meas

    def rows(self, k: int, t_tag: float, snap: NavSnapshot) -> MeasurementSet | None:
        meas = self._epoch_measurements(k, snap)
        if meas is None or meas.n == 0:
            return None
        lay = self.layout
        t_true = t_tag - snap.x[lay.index("CLK")] / C_MPS
        return tc_measurements(
            meas,
            snap.r_eb_e,
            snap.v_eb_e,
            snap.C_b_e,
            snap.omega_ib_b,
            snap.x,
            isb_columns(lay, meas.system),
            self.options,
            lay,
            dt_s=snap.t_gps_s - t_true,
        )
