"""Tightly coupled GNSS model: pseudoranges and pseudorange rates at the antenna.

For the current nominal (INS) state the model returns one
:class:`~tightnav.fusion.models.base.MeasurementSet` ``(dz, H, R)`` for the satellites of one
epoch's GNSS TC record (:class:`tightnav.gnss.observables.EpochMeasurements`, corrected for
the satellite clock, relativity, group delay and the atmosphere at the predicted antenna
position as :func:`tightnav.gnss.observables.correct_epoch` does, in one compiled call with
the rows: :func:`~tightnav.fusion.models.pseudorange_nb.tc_epoch_nb`). Row kinds: ``pseudorange``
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

The broadcast ionosphere's error (``filter.iono_residual_sd_factor`` > 0, with Klobuchar): it
changes over tens of minutes, so as white noise in ``σ_ρ`` the filter would average it away and
report a sigma far below the error it leaves. Instead each satellite gets a state ``ION_<sat>``
(m, a total value, added to its predicted pseudorange: ``H[ION] = 1``), a first-order
Gauss-Markov process with the correlation time ``filter.iono_residual_tau_s`` and the sigma
``factor · I_klob`` of that satellite's Klobuchar slant delay at the epoch: started at 0 with
that variance when the satellite appears, ``x ← φ x``, ``P ← Φ P Φᵀ + σ²(1 − φ²)`` with
``φ = exp(−Δt/τ)`` at each epoch (the INS prediction leaves per-item blocks unchanged; the two
transitions act on different states), removed after :data:`ION_MAX_GAP_S` without the satellite.
The layout change reaches the filter as the rows' :class:`~tightnav.fusion.models.base.
StateChange`; the range rates do not see these states.
"""

from __future__ import annotations

import numpy as np

from ...constants import C_MPS
from ...gnss import corrections
from ...gnss.observables import (
    EpochMeasurements,
    GnssObservables,
    atmosphere_args,
    correct_epoch,
    select,
)
from ...gnss.rinex.nav import NavData
from ...gnss.spp import SHARED_CLOCK
from ...options import Options
from ..layout import StateLayout
from .base import MeasurementSet, NavSnapshot, ReceiverEpochs, StateChange, register_kind

__all__ = [
    "ION_MAX_GAP_S",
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
#: an ionosphere-error state is dropped after this long without its satellite (s)
ION_MAX_GAP_S = 60.0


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
    reception time. One compiled call
    (:func:`tightnav.fusion.models.pseudorange_nb.tc_rows_nb`).
    """
    nb = _kernels()

    def c(a: np.ndarray) -> np.ndarray:  # one signature: C-contiguous float64
        return np.ascontiguousarray(a, dtype=np.float64)

    dz, H, var, row_sat = nb.tc_rows_nb(
        c(r_eb_e), c(v_eb_e), c(C_b_e), c(omega_ib_b), c(options.imu.lever_arm_m), float(dt_s),
        c(x), layout.kernel_index, layout.n, np.ascontiguousarray(isb_col, dtype=np.int64),
        c(meas.r_ej_e), c(meas.v_ej_e), c(meas.pseudorange_m), c(meas.range_rate_mps),
        c(meas.el_rad), c(meas.cn0_dbhz),
        _NO_FACTOR if meas.pr_var_factor is None else c(meas.pr_var_factor),
        *_weighting_args(options, layout),
    )  # fmt: skip
    kind = np.full(dz.shape[0], KIND_RANGE_RATE)
    kind[: meas.n] = KIND_PSEUDORANGE
    return MeasurementSet(dz=dz, H=H, R=np.diag(var), kind=kind, sat=meas.sat[row_sat])


_NO_FACTOR = np.zeros(0)
_NB = None


def _kernels():  # noqa: ANN202
    """:mod:`tightnav.fusion.models.pseudorange_nb`, imported (compiled) at the first use."""
    global _NB
    if _NB is None:
        from . import pseudorange_nb

        _NB = pseudorange_nb
    return _NB


def _weighting_args(options: Options, layout: StateLayout) -> tuple:
    """The weighting and layout arguments that end :func:`tc_rows_nb`'s (elevation rule,
    C/N0 weighting and reference, nominal variances, range rates used, gyro scale factors)."""
    f, nb = options.filter, _kernels()
    return (
        nb.ELEVATION_RULES.get(f.elevation_weighting, nb.ELEVATION_RULES["equal"]),
        bool(f.cn0_weighting), float(f.cn0_ref_dbhz), f.pseudorange_sd_m**2,
        f.range_rate_sd_mps**2, bool(f.use_range_rate), bool(layout.scale_factors),
    )  # fmt: skip


class PseudorangeModel(ReceiverEpochs):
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
        #: isb_columns by an epoch's system letters (a few patterns per file; not changed)
        self._isb: dict[tuple[str, bytes], np.ndarray] = {}
        f = options.filter
        self._ion_factor, self._ion_tau = f.iono_residual_sd_factor, f.iono_residual_tau_s
        self._ion_t: float | None = None  # time of the last Gauss-Markov step
        self._ion_seen: dict[str, float] = {}  # satellite -> last epoch with it
        self._ion_var: dict[str, float] = {}  # satellite -> its latest steady-state variance
        #: the whole file's arrays for the one-call epochs (:meth:`_rows_compiled`), at first use
        self._file: tuple[np.ndarray, ...] | None = None
        #: (layout, isb_columns of every row, the weighting arguments, the clock index) of the
        #: last layout seen
        self._lay_args: tuple | None = None

    def state_time(self, k: int, t_tag: float, clock_pred_m: float) -> float:
        return t_tag - clock_pred_m / C_MPS

    def _epoch_measurements(self, k: int, snap: NavSnapshot) -> EpochMeasurements | None:
        """The corrected measurements of epoch ``k`` at the snapshot's antenna position (kept
        for a second linearisation of the same epoch, e.g. after a clock-jump repair)."""
        if self._meas is not None and self._meas[0] == k:
            return self._meas[1]
        gobs = self.gobs
        if not self._has_epoch(k):
            return None
        meas = correct_epoch(gobs, k, self.nav, self._antenna(snap), self.options.gnss)
        if not self._allowed.issuperset(meas.system.tolist()):
            meas = select(meas, np.isin(meas.system, self.options.gnss.systems))
        self._meas = (k, meas)
        return meas

    def _has_epoch(self, k: int) -> bool:
        """Epoch ``k`` has satellites and is not left out (a simulated outage)."""
        return self.gobs.epoch_start[k + 1] > self.gobs.epoch_start[k] and not (
            self.outages is not None and self.outages[k]
        )

    def _antenna(self, snap: NavSnapshot) -> np.ndarray:
        """The antenna position of the snapshot (m, ECEF; as antenna_state)."""
        return snap.r_eb_e + snap.C_b_e @ self._lever

    def _isb_columns(self, system: np.ndarray) -> np.ndarray:
        """:func:`isb_columns` of the layout, kept per pattern of system letters."""
        key = (system.dtype.str, system.tobytes())
        col = self._isb.get(key)
        if col is None:
            col = self._isb[key] = isb_columns(self.layout, system)
        return col

    def rows(self, k: int, t_tag: float, snap: NavSnapshot) -> MeasurementSet | None:
        if self._ion_factor > 0.0:  # the corrections first, then the states, then the rows
            return self._rows_with_iono_states(k, t_tag, snap)
        return self._rows_compiled(k, t_tag, snap)

    def _rows_compiled(self, k: int, t_tag: float, snap: NavSnapshot) -> MeasurementSet | None:
        """The rows of epoch ``k`` in one compiled call
        (:func:`~tightnav.fusion.models.pseudorange_nb.tc_epoch_nb`: the corrections and masks
        of :func:`~tightnav.gnss.observables.correct_epoch`, then :func:`tc_measurements`'s
        kernel), the same figures as :meth:`_rows_with_iono_states` without those states. A
        second call for the same epoch (after a clock-jump repair, which moves neither the
        position nor the attitude) corrects at the same antenna position again."""
        gobs = self.gobs
        if not self._has_epoch(k):
            return None
        a, b = int(gobs.epoch_start[k]), int(gobs.epoch_start[k + 1])
        t_rx = float(gobs.t_rx_gps_s[k])
        if self._file is None:
            self._file = self._file_arrays(t_rx)
        lay, x = snap.layout, snap.x
        if self._lay_args is None or self._lay_args[0] is not lay:  # per layout, not per epoch
            self._lay_args = (
                lay, isb_columns(lay, gobs.system), _weighting_args(self.options, lay),
                lay.index("CLK"),
            )  # fmt: skip
        _, isb_rows, weighting, i_clk = self._lay_args
        atm = self._atm
        if self._niell:  # the seasonal term's day of year
            atm = (*atm[:6], corrections.day_of_year(t_rx), atm[7])
        t_true = t_tag - x[i_clk] / C_MPS
        c = np.ascontiguousarray
        r_a = c(self._antenna(snap), dtype=np.float64)
        dz, H, R, kind, row = _kernels().tc_epoch_nb(
            a, b, r_a, *self._file, isb_rows, t_rx, *atm, *self._masks,
            c(snap.r_eb_e, dtype=np.float64), c(snap.v_eb_e, dtype=np.float64),
            c(snap.C_b_e, dtype=np.float64), c(snap.omega_ib_b, dtype=np.float64),
            self._lever_f64, float(snap.t_gps_s - t_true), c(x, dtype=np.float64),
            lay.kernel_index, lay.n, *weighting, KIND_PSEUDORANGE, KIND_RANGE_RATE,
        )  # fmt: skip
        if dz.shape[0] == 0:
            return None
        return MeasurementSet(dz=dz, H=H, R=R, kind=kind, sat=gobs.sat[row])

    def _file_arrays(self, t_rx_gps_s: float) -> tuple[np.ndarray, ...]:
        """The observables' arrays :func:`tc_epoch_nb` takes, C-contiguous (``r_ej`` … ``cn0``,
        ``var_factor``, ``allowed``); also the run's constant arguments: the atmosphere's
        (:func:`~tightnav.gnss.observables.atmosphere_args`, the day of year of the Niell
        mapping set per epoch), the masks, the lever arm."""
        g, opt = self.gobs, self.options.gnss

        def f(v: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(v, dtype=np.float64)

        self._lever_f64 = f(self.options.imu.lever_arm_m)
        self._atm = atmosphere_args(t_rx_gps_s, self.nav, opt)
        self._niell = opt.tropo == "saastamoinen" and opt.tropo_mapping == "niell"
        self._masks = (float(np.radians(opt.elevation_mask_deg)), float(opt.cn0_mask_dbhz))
        return (
            f(g.r_ej_e), f(g.v_ej_e), f(g.pseudorange_raw_m), f(g.dt_sv_s), f(g.doppler_hz),
            f(g.freq_hz), f(g.ddt_sv_sps), np.ascontiguousarray(g.system == "C"),
            f(g.cn0_dbhz), _NO_FACTOR if g.pr_var_factor is None else f(g.pr_var_factor),
            np.ascontiguousarray(np.isin(g.system, list(self.options.gnss.systems))),
        )  # fmt: skip

    def _rows_with_iono_states(
        self, k: int, t_tag: float, snap: NavSnapshot
    ) -> MeasurementSet | None:
        """The rows of epoch ``k`` from its corrected measurements (:meth:`_epoch_measurements`)
        with the ionosphere-error states (module docstring) stepped and changed first."""
        meas = self._epoch_measurements(k, snap)
        if meas is None or meas.n == 0:
            return None
        # the filter's layout of the moment (per-item blocks come and go between epochs)
        lay, x, state = snap.layout, snap.x, None
        if self._ion_factor > 0.0:
            state = self._iono_states(t_tag, meas, snap)
            if state is not None:
                lay, x = state.layout, state.x
        t_true = t_tag - x[lay.index("CLK")] / C_MPS
        ms = tc_measurements(
            meas,
            snap.r_eb_e,
            snap.v_eb_e,
            snap.C_b_e,
            snap.omega_ib_b,
            x,
            self._isb_columns(meas.system),
            self.options,
            lay,
            dt_s=snap.t_gps_s - t_true,
        )
        if self._ion_factor > 0.0:
            cols = np.array([lay.index("ION_" + str(s)) for s in meas.sat], dtype=np.int64)
            rows = np.arange(meas.n)
            ms.H[rows, cols] = 1.0
            ms.dz[: meas.n] -= x[cols]
            ms.state = state
        return ms

    def _iono_states(
        self, t_tag: float, meas: EpochMeasurements, snap: NavSnapshot
    ) -> StateChange | None:
        """The ionosphere-error states at ``t_tag`` (module docstring): the Gauss-Markov step
        since the last epoch, blocks for new satellites, none for those gone longer than
        :data:`ION_MAX_GAP_S`; None when nothing changes (a second call for the same epoch)."""
        lay = snap.layout
        for s_, i_m in zip(meas.sat.tolist(), meas.iono_m.tolist(), strict=True):
            self._ion_seen[s_] = t_tag
            self._ion_var[s_] = (self._ion_factor * abs(i_m)) ** 2
        dt = 0.0 if self._ion_t is None else t_tag - self._ion_t
        self._ion_t = t_tag
        present = [b.name[4:] for b in lay.blocks if b.name.startswith("ION_")]
        have = set(present)
        add = [s_ for s_ in meas.sat.tolist() if s_ not in have]
        gone = [s_ for s_ in present if t_tag - self._ion_seen[s_] > ION_MAX_GAP_S]
        if not add and not gone and dt <= 0.0:
            return None
        x, P = snap.x.copy(), snap.P.copy()
        if dt > 0.0 and present:
            phi = float(np.exp(-dt / self._ion_tau))
            idx = np.array([lay.index("ION_" + s_) for s_ in present], dtype=np.int64)
            x[idx] *= phi
            P[idx, :] *= phi
            P[:, idx] *= phi
            q = np.array([self._ion_var[s_] for s_ in present]) * (1.0 - phi * phi)
            P[idx, idx] += q
        if add or gone:
            new = lay.with_blocks([("ION_" + s_, 1) for s_ in add], ["ION_" + s_ for s_ in gone])
            x, P = lay.transfer(x, P, new, {"ION_" + s_: self._ion_var[s_] for s_ in add})
            lay = new
        return StateChange(lay, x, P)
