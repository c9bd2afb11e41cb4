"""Tightly coupled DGNSS and RTK: double-differenced code, Doppler range rate and carrier
phase against a base station as measurements of the INS filter (``filter.mode = "tc"`` with
``gnss.differential = "code"`` or ``"phase"``).

The double-difference machinery is that of the GNSS-only filter (:mod:`tightnav.fusion.dd`,
used by :mod:`tightnav.fusion.rtk` as well); this model linearises it at the INS-predicted
antenna (lever arm and the move back to the reception time as
:mod:`~tightnav.fusion.models.pseudorange`). Per rover epoch:

1. the common signals with the base O − C on the rover epoch (older than ``rtk.max_age_s``:
   INS only), corrected at the predicted antenna;
2. ambiguities (``"phase"``): one ``AMB_<sat>_<signal>`` block per satellite and carrier
   phase — the between-receiver single-differenced ambiguity in cycles, a total value with
   an identity transition and no process noise — added for a new signal (from the code,
   sigma ``rtk.init_amb_sd_m``), restarted on a cycle slip of the rover or the base (LLI,
   phase against Doppler, a gap, geometry-free with two frequencies:
   :class:`~tightnav.fusion.dd.RoverSlips`), removed when the satellite has been gone for
   longer than ``rtk.max_gap_s`` (all of them after a GNSS gap that long). The new layout
   goes to the filter with the rows (:class:`~tightnav.fusion.models.base.StateChange`);
3. **INS-aided slip detection** (``rtk.ins_slip_gate``): each double-differenced phase
   against its prediction from the INS state and the ambiguities, standardised by
   ``√(H P⁻ Hᵀ + R)``; the worst beyond the gate (squared) restarts its ambiguity (the
   reference's when every row of its group is off) and the rows are formed again;
4. rows: kinds ``dd_pseudorange`` (m), ``dd_phase`` (m; not robustly weighted — slips are
   handled above) and ``dd_range_rate`` (m/s, with ``filter.use_range_rate``), with the
   covariance of :func:`~tightnav.fusion.dd.dd_rows` (``rtk.code_sd_m``, ``phase_sd_m``,
   ``doppler_sd_mps``, ``filter.elevation_weighting``). With ``u_dd = u_i − u_ref`` (lines of
   sight antenna → satellite): code and phase ``H[POS] = u_ddᵀ``, ``H[ATT] = −u_ddᵀ [(C l)×]``,
   phase ``H[AMB_i] = λ_i``, ``H[AMB_ref] = −λ_ref``; range rate ``H[VEL] = u_ddᵀ``,
   ``H[ATT] = u_ddᵀ (Ω_ie [(C l)×] − [(C (ω × l))×])``, ``H[BG] = −u_ddᵀ C [l×]`` (and SG;
   the light-time factor of the pseudorange model's range-rate Jacobian, 1 ± 1e-5, is left
   out);
5. after the update (:meth:`DifferentialModel.after_update`): LAMBDA with the ratio test and
   partial AR on the filter's double-differenced float ambiguities
   (:func:`~tightnav.fusion.dd.resolve`); a fixed epoch's row is the navigation state
   conditioned on the integers (position, velocity and attitude through the covariance),
   status ``rtk-fix``, else ``rtk-float`` (``dgps`` with ``"code"``). With
   ``rtk.fix_and_hold`` the fixed double differences are applied to the filter as
   measurements, so that the INS carries the fix through an outage.

**Receiver clock**: it cancels in the double differences, so the filter has no clock states
(a layout without CLK/CLKD, as LC on a solution file's fixes): nothing is left unobservable.
The reception time of an epoch (the state time) is its tag less the rover clock of the SPP
solution of that epoch (the last one held where SPP has none).

Units: SI (GPS s, m, m/s, rad); ambiguities in cycles.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ...constants import C_MPS
from ...earth import OMEGA_IE_SKEW
from ...gnss.differential import ReceiverGrid
from ...gnss.observables import GnssObservables, line_of_sight, range_rate
from ...gnss.rinex.nav import NavData
from ...options import Options
from ...rotation import orthonormalize, skew
from ..dd import (
    KIND_CODE,
    KIND_PHASE,
    KIND_RATE,
    DdEpoch,
    References,
    RoverSlips,
    amb_from_code,
    ar_pairs,
    dd_epoch,
    dd_rows,
    phase_culprit,
    resolve,
    resolve_wide_lane,
)
from ..kernels import feedback_nb, kalman_update_nb
from ..layout import StateLayout
from ..recorder import STATUS_DGPS, STATUS_INS, STATUS_RTK_FIX, STATUS_RTK_FLOAT
from .base import (
    EpochOutcome,
    MeasurementSet,
    NavSnapshot,
    ReceiverEpochs,
    StateChange,
    antenna_state,
    cross3,
    register_kind,
)

if TYPE_CHECKING:
    from ..filter import ErrorStateFilter

__all__ = [
    "KIND_DD_PHASE",
    "KIND_DD_PSEUDORANGE",
    "KIND_DD_RANGE_RATE",
    "DifferentialModel",
    "DifferentialReport",
]

KIND_DD_PSEUDORANGE = register_kind("dd_pseudorange", "m", summary="pr")
KIND_DD_PHASE = register_kind("dd_phase", "m", robust=False)
KIND_DD_RANGE_RATE = register_kind("dd_range_rate", "m/s", summary="rr")
_KIND_OF = np.zeros(3, dtype=np.int64)
_KIND_OF[[KIND_CODE, KIND_PHASE, KIND_RATE]] = (
    KIND_DD_PSEUDORANGE,
    KIND_DD_PHASE,
    KIND_DD_RANGE_RATE,
)
#: the INS-aided detector's name in :attr:`DifferentialReport.slips_by`
INS_DETECTOR = "ins"


@dataclass
class DifferentialReport:
    """What the differential model counted over a run."""

    phase: bool  #: carrier phase used (TC-RTK), else code only (TC-DGNSS)
    epochs: int = 0  #: epochs updated with double differences
    fixed: int = 0  #: of them fixed
    t_first: float = np.nan  #: first updated epoch (receiver tag, GPS s)
    t_first_fix: float = np.nan  #: first fixed epoch (receiver tag, GPS s)
    slips: dict[str, int] = field(default_factory=dict)  #: satellite -> slips
    slips_by: dict[str, int] = field(default_factory=dict)  #: detector -> slips
    ref_changes: int = 0  #: reference-satellite changes
    restarts: int = 0  #: every ambiguity dropped after a gap longer than rtk.max_gap_s
    skipped: dict[str, int] = field(default_factory=dict)  #: reason -> epochs (INS only)

    def lines(self) -> list[str]:
        """Summary lines for the run's report."""
        what = "TC-RTK (double-differenced code, Doppler, carrier phase)" if self.phase else (
            "TC-DGNSS (double-differenced code and Doppler)"
        )  # fmt: skip
        out = [f"  {what}: {self.epochs} epochs updated"]
        if self.phase:
            share = 100.0 * self.fixed / max(self.epochs, 1)
            out.append(f"    fixed: {self.fixed} ({share:.1f} %)")
            if np.isfinite(self.t_first_fix):
                out.append(
                    f"    first fix {self.t_first_fix - self.t_first:.1f} s after the first "
                    "differential epoch"
                )
        if self.slips:
            total = sum(self.slips.values())
            how = ", ".join(f"{k} {c}" for k, c in sorted(self.slips_by.items()))
            out.append(f"    cycle slips: {total} (by detector: {how})")
        if self.ref_changes:
            out.append(f"    reference-satellite changes: {self.ref_changes}")
        if self.restarts:
            out.append(f"    ambiguities dropped after a gap > rtk.max_gap_s: {self.restarts}")
        for k, c in sorted(self.skipped.items()):
            out.append(f"    INS only: {k}: {c}")
        return out


@dataclass
class _EpochRows:
    """What :meth:`DifferentialModel.rows` leaves for :meth:`~DifferentialModel.after_update`."""

    k: int
    t: float
    ep: DdEpoch
    kinds: np.ndarray
    phase_names: list[str]


class DifferentialModel(ReceiverEpochs):
    """The TC-DGNSS/TC-RTK model over a rover's observables and the base on its epochs
    (module docstring).

    ``sigs``: the rover observables (one, or two frequencies with ``rtk.frequencies =
    "l1+l2"``: :func:`tightnav.gnss.observables.second_frequency`); ``bases``: the base O − C
    of each on the rover's epochs, ``age_s`` its age per epoch
    (:func:`tightnav.gnss.differential.to_epochs`); ``clock_m``: the rover clock per epoch (m,
    from SPP; NaN: the last one held); ``outages``: epochs left out (simulated outages).
    """

    name = "tc-rtk"
    records = True
    clock_tagged = True
    #: the optional output columns its outcomes fill (in every row block of the run)
    filled_columns = ("ratio", "num_fixed", "age_s")

    def __init__(
        self,
        sigs: Sequence[GnssObservables],
        nav: NavData,
        bases: Sequence[ReceiverGrid],
        age_s: np.ndarray,
        options: Options,
        clock_m: np.ndarray,
        outages: np.ndarray | None = None,
    ) -> None:
        self.sigs, self.nav, self.bases = list(sigs), nav, list(bases)
        if len(self.sigs) != len(self.bases) or not 1 <= len(self.sigs) <= 2:
            raise ValueError("DifferentialModel: one or two frequencies, as many base grids")
        self.gobs = self.sigs[0]
        self.age = np.asarray(age_s, dtype=np.float64)
        self.options = options
        self.ro = options.rtk
        self.phase = options.gnss.differential == "phase"
        if self.phase and self.ro.frequencies == "l1+l2" and len(self.sigs) < 2:
            raise ValueError("rtk.frequencies l1+l2 needs the second-frequency data")
        self.name = "tc-rtk" if self.phase else "tc-dgps"
        self.status = STATUS_RTK_FLOAT if self.phase else STATUS_DGPS
        self.outages = outages if outages is not None and outages.any() else None
        clk = np.asarray(clock_m, dtype=np.float64).copy()
        last = 0.0
        for i in range(clk.size):  # the last SPP clock held where SPP has none
            if np.isfinite(clk[i]):
                last = clk[i]
            else:
                clk[i] = last
        self.clock_m = clk
        self._lever = options.lever_arm
        self.slips = RoverSlips(self.sigs, self.ro) if self.phase else None
        self.refs = References()
        self.lock: dict[str, int] = {}
        self.last_seen: dict[str, float] = {}
        self.t_last = np.nan  # the last epoch updated with double differences
        self.report = DifferentialReport(phase=self.phase)
        self._last: _EpochRows | None = None

    # -- epochs -------------------------------------------------------------------------------

    def state_time(self, k: int, t_tag: float, clock_pred_m: float) -> float:
        return t_tag - float(self.clock_m[k]) / C_MPS

    def _skip(self, why: str) -> None:
        self.report.skipped[why] = self.report.skipped.get(why, 0) + 1

    # -- rows -----------------------------------------------------------------------------------

    def rows(self, k: int, t_tag: float, snap: NavSnapshot) -> MeasurementSet | None:
        self._last = None
        if self.outages is not None and self.outages[k]:
            return None
        if not np.isfinite(self.age[k]):
            self._skip("no base data within rtk.max_age_s")
            return None
        ro = self.ro
        lay: StateLayout = snap.layout
        x, P = snap.x, snap.P
        changed = False
        remove: list[str] = []
        if np.isfinite(self.t_last) and t_tag - self.t_last > ro.max_gap_s:
            remove = [b for b in lay.extra_blocks if b.startswith("AMB_")]
            self.refs.clear()
            self.lock.clear()
            if remove:
                self.report.restarts += 1
        r_a, v_a = antenna_state(snap.r_eb_e, snap.v_eb_e, snap.C_b_e, snap.omega_ib_b, self._lever)
        r_a = r_a - v_a * (snap.t_gps_s - self.state_time(k, t_tag, 0.0))
        ep = dd_epoch(self.sigs, self.bases, self.nav, self.options, k, r_a, self.phase)
        if ep is None or ep.sat.size < 2:
            self._skip("fewer than 2 common satellites")
            return None
        has_phase = ep.has_phase if self.phase else np.zeros(ep.sat.size, bool)
        slipped: set[str] = set()
        why: dict[str, str] = {}  # satellite -> the first detector of its slip this epoch
        resets: list[tuple[str, float, float]] = []
        add: list[tuple[str, float, float]] = []
        if self.phase:
            gone_now = set(remove)
            for i in np.flatnonzero(has_phase):
                name = str(ep.name[i])
                n0 = amb_from_code(ep, int(i))
                var0 = (ro.init_amb_sd_m / ep.lam[i]) ** 2
                if "AMB_" + name not in lay:
                    add.append((name, n0, var0))
                    continue
                if "AMB_" + name in gone_now:  # after a long gap: from the code again
                    resets.append((name, n0, var0))
                    continue
                assert self.slips is not None
                reason = self.slips.reason(ep, int(i), self.bases, k)
                if reason is None:
                    continue
                why.setdefault(str(ep.sat[i]), reason)
                resets.append((name, n0, var0))
            for name in ep.name[has_phase]:
                self.last_seen[str(name)] = t_tag
            seen = {"AMB_" + str(n) for n in ep.name[has_phase]}
            gone = [
                b
                for b in lay.extra_blocks
                if b.startswith("AMB_")
                and (
                    (b in gone_now and b not in seen)
                    or t_tag - self.last_seen.get(b[4:], -np.inf) > ro.max_gap_s
                )
            ]
            if add or gone:
                new = lay.with_blocks(add=[("AMB_" + s, 1) for s, _, _ in add], remove=gone)
                x, P = lay.transfer(x, P, new, {"AMB_" + s: v for s, _, v in add})
                lay = new
                for s, val, _ in add:
                    x[lay.index("AMB_" + s)] = val
                changed = True
            for s, val, var in resets:
                self._reset(lay, x, P, s, val, var)
                changed = True
            for s, _, _ in add:
                self.lock[s] = 0
            for b in gone:
                self.lock.pop(b[4:], None)
            slipped = {s for s, _, _ in add} | {s for s, _, _ in resets}
        refs = self.refs.choose(ep, has_phase, slipped)
        if not refs:
            self._skip("no system with 2 common satellites")
            return None
        use_code = np.ones(ep.sat.size, bool)
        gate = ro.ins_slip_gate
        for _attempt in range(6):
            val, H, R, kinds = self._rows(ep, snap, r_a, v_a, refs, has_phase, use_code, x, lay)
            if not (self.phase and gate > 0.0):
                break
            ph = np.flatnonzero(kinds[:, 0] == KIND_PHASE)
            if ph.size == 0:
                break
            Hp = H[ph]
            S = np.einsum("ij,jk,ik->i", Hp, P, Hp) + np.diag(R)[ph]
            c = phase_culprit(ep, val[ph] ** 2 / S, kinds, gate)
            if c is None:
                break
            name = str(ep.name[c])
            self._reset(lay, x, P, name, amb_from_code(ep, c), (ro.init_amb_sd_m / ep.lam[c]) ** 2)
            changed = True
            why.setdefault(str(ep.sat[c]), INS_DETECTOR)
            self.report.slips[str(ep.sat[c])] = self.report.slips.get(str(ep.sat[c]), 0) + 1
            self.report.slips_by[INS_DETECTOR] = self.report.slips_by.get(INS_DETECTOR, 0) + 1
        if val.size == 0:
            self._skip("no double differences")
            return None
        for sat, reason in why.items():
            if reason == INS_DETECTOR:
                continue  # counted above, per detection
            self.report.slips[sat] = self.report.slips.get(sat, 0) + 1
            self.report.slips_by[reason] = self.report.slips_by.get(reason, 0) + 1
        self.report.ref_changes = self.refs.n_changes
        names = [str(n) for n in ep.name[has_phase]]
        self._last = _EpochRows(k, t_tag, ep, kinds, names)
        sats = np.unique(np.concatenate([ep.sat[kinds[:, 1]], ep.sat[kinds[:, 2]]]))
        return MeasurementSet(
            dz=val,
            H=H,
            R=R,
            kind=_KIND_OF[kinds[:, 0]],
            sat=ep.sat[kinds[:, 1]],
            num_sats=int(sats.size),
            state=StateChange(lay, x, P) if changed else None,
        )

    def _reset(
        self, lay: StateLayout, x: np.ndarray, P: np.ndarray, name: str, value: float, var: float
    ) -> None:
        """Restart the ambiguity of signal ``name`` in ``x``, ``P`` (in place)."""
        i = lay.index("AMB_" + name)
        P[i, :] = 0.0
        P[:, i] = 0.0
        P[i, i] = var
        x[i] = value
        self.lock[name] = 0

    def _rows(
        self, ep: DdEpoch, snap: NavSnapshot, r_a: np.ndarray, v_a: np.ndarray,
        refs: dict[str, int], has_phase: np.ndarray, use_code: np.ndarray, x: np.ndarray,
        lay: StateLayout,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """Innovations, Jacobian, covariance and (kind, satellite, reference) of the double
        differences at the antenna ``r_a``, ``v_a`` (module docstring)."""
        opt = self.options
        los = line_of_sight(r_a, ep.r_ej_e, ep.v_ej_e)
        rate = range_rate(los, r_a, v_a) if opt.filter.use_range_rate else None
        amb = (
            {str(nm): lay.index("AMB_" + str(nm)) for nm in ep.name[has_phase]}
            if self.phase
            else None
        )
        rows = dd_rows(
            ep, los.range_m, los.u_as_e, rate, refs, has_phase, use_code, amb, x, lay.n,
            self.ro, opt.filter.elevation_weighting,
        )  # fmt: skip
        H, K, u = rows.H, rows.kinds[:, 0], rows.u_dd
        if rows.m:
            C, lev, w = snap.C_b_e, self._lever, snap.omega_ib_b
            Cl = C @ lev
            pr = K != KIND_RATE
            H[pr, lay["POS"]] = u[pr]
            H[pr, lay["ATT"]] = -u[pr] @ skew(Cl)
            rr = ~pr
            if rr.any():
                ur = u[rr]
                w_l = C @ cross3(w, lev)
                H[rr, lay["VEL"]] = ur
                H[rr, lay["ATT"]] = ur @ (OMEGA_IE_SKEW @ skew(Cl) - skew(w_l))
                H_bg = -ur @ C @ skew(lev)
                H[rr, lay["BG"]] = H_bg
                if lay.scale_factors:
                    H[rr, lay["SG"]] = H_bg * np.asarray(w)[None, :]
        return rows.val, H, rows.R, rows.kinds

    # -- after the update -----------------------------------------------------------------------

    def after_update(self, k: int, flt: ErrorStateFilter, status: str) -> EpochOutcome | None:
        """Ambiguity resolution on the updated filter ``flt``
        (:class:`~tightnav.fusion.filter.ErrorStateFilter`), fix-and-hold, and the row's
        status and state (module docstring)."""
        last, self._last = self._last, None
        age = float(self.age[k])
        if last is None or last.k != k:
            return EpochOutcome(STATUS_INS, age_s=age) if np.isfinite(age) else None
        if status == STATUS_INS:
            return EpochOutcome(STATUS_INS, age_s=age)
        rep = self.report
        self.t_last = last.t
        rep.epochs += 1
        if not np.isfinite(rep.t_first):
            rep.t_first = last.t
        if not self.phase:
            return EpochOutcome(STATUS_DGPS, age_s=age)
        lay: StateLayout = flt.layout
        for s in last.phase_names:
            if "AMB_" + s in lay:
                self.lock[s] = self.lock.get(s, 0) + 1
        ep = last.ep
        pairs = [
            (i, j)
            for i, j in ar_pairs(ep, last.kinds, self.lock, self.ro.ar_min_lock_epochs)
            if "AMB_" + str(ep.name[i]) in lay and "AMB_" + str(ep.name[j]) in lay
        ]
        col = {str(ep.name[i]): lay.index("AMB_" + str(ep.name[i])) for p in pairs for i in p}
        fix = None
        if self.ro.wide_lane and len(self.sigs) == 2:  # wide-lane first, then the joint search
            fix = resolve_wide_lane(flt.x, flt.P, ep, pairs, col, self.ro)
        if fix is None:
            cols = [(col[str(ep.name[i])], col[str(ep.name[j])]) for i, j in pairs]
            fix = resolve(flt.x, flt.P, cols, self.ro)
        if fix is None:
            return EpochOutcome(STATUS_RTK_FLOAT, age_s=age)
        if fix.n_fixed == 0:
            return EpochOutcome(STATUS_RTK_FLOAT, ratio=fix.ratio, age_s=age)
        sd = flt.sd
        r, v, C = sd.r_eb_e.copy(), sd.v_eb_e.copy(), sd.C_b_e.copy()
        if not feedback_nb(r, v, C, np.ascontiguousarray(fix.x), lay.kernel_index):
            C = orthonormalize(C)
        nav = (r, v, C, fix.P[:9, :9].copy())
        if self.ro.fix_and_hold:  # the filter held to the integers, then fed back
            D, dz, R = fix.hold_rows()
            flt.x, flt.P = kalman_update_nb(
                np.ascontiguousarray(flt.x), np.ascontiguousarray(flt.P),
                np.ascontiguousarray(D), np.ascontiguousarray(dz), R,
            )  # fmt: skip
            flt.feedback()
        rep.fixed += 1
        if not np.isfinite(rep.t_first_fix):
            rep.t_first_fix = last.t
        return EpochOutcome(
            STATUS_RTK_FIX, nav=nav, ratio=fix.ratio, num_fixed=fix.n_fixed, age_s=age
        )
