"""GNSS-only differential filter: DGNSS (double-differenced code and Doppler) and RTK (plus
double-differenced carrier phase with integer ambiguity resolution).

States (:class:`~tightnav.fusion.layout.StateLayout` without INS blocks, total values):
``POS`` (rover antenna, ECEF m), in kinematic mode ``VEL`` (m/s) with a white-noise
acceleration, and in RTK mode one ``AMB_<sat>_<signal>`` block per satellite and carrier
phase (``AMB_G05_1C``): the *between-receiver single-differenced* ambiguity in cycles. Double
differences are formed in the measurement rows against one reference satellite per group, so a
change of reference satellite changes only the rows, never the states.

Per rover epoch (base brought to the rover's epoch by
:func:`tightnav.gnss.differential.to_epochs`):

1. prediction (kinematic: ``r += v·dt`` with the acceleration PSD ``rtk.accel_psd_m2ps3``);
2. ambiguities: a new satellite, or a cycle slip at the rover or the base (LLI, phase against
   Doppler, a gap — :func:`tightnav.gnss.differential.slip_flags`; with two frequencies the
   geometry-free combination, :func:`~tightnav.gnss.differential.geometry_free_slips`,
   ``rtk.gf_slip_m``), starts its ambiguity from
   the code (``(Φ − P)/λ`` single-differenced) with sigma ``rtk.init_amb_sd_m``; ambiguities of
   satellites gone for longer than ``rtk.max_gap_s`` are removed;
3. rows: single differences of O − C (rover at the predicted state minus base), differenced
   against the reference satellite (highest elevation, kept while it stays usable) of each
   group: code, Doppler range rate (kinematic), and carrier phase minus ``λ(N_i − N_ref)``;
   variances ``σ² g(el)`` per receiver (``filter.elevation_weighting``,
   :func:`tightnav.fusion.models.pseudorange.elevation_gain`)
   summed over both receivers, the reference's shared by a group's rows (a group: one system
   and one signal, e.g. GPS L1C; with ``rtk.frequencies = "l1+l2"`` the second-frequency
   signals form their own groups and ambiguities); an EKF update with
   :func:`tightnav.fusion.kernels.kalman_update_nb` (linearised again after a step of more than
   1 m, as at the start); gross code outliers against the prior are left out; the worst
   post-fit phase residual whose square, standardised, exceeds ``rtk.phase_gate`` restarts
   that ambiguity (all rows of a group off: its reference's) and the epoch is updated again;
4. RTK: the double-differenced float ambiguities and their covariance go to LAMBDA
   (:func:`tightnav.gnss.lambda_ils.lambda_ils`); with ratio ≥ ``rtk.min_ratio`` the position is
   conditioned on the integers (``x − P Dᵀ Q⁻¹ (â − ǎ)``) and the epoch is ``rtk-fix``; otherwise,
   with ``rtk.partial_ar``, the lowest satellites are left out one at a time while at least
   ``rtk.min_fix`` ambiguities remain. With two frequencies (``rtk.wide_lane``) the
   wide-lane double differences ``N₁ − N₂`` (86 cm for GPS L1/L2) are fixed first and the
   float solution conditioned on them, then the first-frequency ones (and the second-frequency
   ones the wide-lane does not determine); that fix is taken where its integers are also the
   best of the joint search on all ambiguities (whose ratio may fail), otherwise the joint
   search as above. The float filter is not changed by the fix
   (continuous ambiguity resolution) unless ``rtk.fix_and_hold``: then the fixed
   double-differenced ambiguities are applied to it as measurements (σ 0.001 cycle).
   A carrier phase flagged with a half-cycle ambiguity (LLI bit 1) is not used that epoch.

The epoch inputs, slip flags, references, rows, LAMBDA step and fix conditioning are the
functions of :mod:`tightnav.fusion.dd`, shared with the tightly coupled model
(:mod:`tightnav.fusion.models.differential`); the file reading is :func:`read_differential`.

Units: SI (GPS s, m, m/s); ambiguities in cycles.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..constants import C_MPS
from ..frames import C_e_enu, ecef_to_geodetic
from ..gnss.differential import ReceiverGrid, geometry_free_slips, grid_observables
from ..gnss.observables import GnssObservables, line_of_sight, range_rate
from ..gnss.rinex.nav import NavData
from ..options import Options
from .dd import (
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
    highest_refs,
    phase_culprit,
    resolve,
    resolve_wide_lane,
)
from .kernels import kalman_update_nb
from .layout import StateLayout

__all__ = [
    "DifferentialInputs",
    "RtkResult",
    "RtkRun",
    "read_differential",
    "run_rtk",
    "run_rtk_files",
]

MODE_FIX = "rtk-fix"
MODE_FLOAT = "rtk-float"
MODE_DGPS = "dgps"


@dataclass
class RtkResult:
    """Per rover epoch: the solution (NaN where none), its mode and the ambiguity resolution."""

    t_gps_s: np.ndarray  #: (E,)
    r_ea_e: np.ndarray  #: (E, 3) rover antenna, ECEF (m)
    v_ea_e: np.ndarray  #: (E, 3) (m/s); NaN in static mode
    mode: np.ndarray  #: (E,) 'rtk-fix', 'rtk-float', 'dgps' or '' (no solution)
    num_sats: np.ndarray  #: (E,) satellites in the double differences
    ratio: np.ndarray  #: (E,) ratio test statistic (NaN: no search)
    num_fixed: np.ndarray  #: (E,) double-differenced ambiguities fixed
    sd_enu_m: np.ndarray  #: (E, 3)
    sd_v_enu_mps: np.ndarray  #: (E, 3)
    age_s: np.ndarray  #: (E,) age of the base data
    slips: dict[str, int] = field(default_factory=dict)  #: satellite -> slips detected
    slips_by: dict[str, int] = field(default_factory=dict)  #: detector -> count
    #: every ambiguity restart for a slip: (time GPS s, signal e.g. ``G05_1C``, frequency
    #: index 0/1, detector)
    slip_log: list[tuple[float, str, int, str]] = field(default_factory=list)
    ref_changes: int = 0  #: reference-satellite changes
    skipped: dict[str, int] = field(default_factory=dict)  #: reason -> epochs

    @property
    def valid(self) -> np.ndarray:
        """Epochs with a solution."""
        return self.mode != ""

    def summary(self) -> str:
        """A few lines: epochs per mode, slips, what was skipped."""
        n = self.t_gps_s.size
        lines = [f"epochs: {n}"]
        for m in (MODE_FIX, MODE_FLOAT, MODE_DGPS):
            c = int(np.count_nonzero(self.mode == m))
            if c:
                lines.append(f"  {m}: {c} ({100.0 * c / max(n, 1):.1f} %)")
        none = int(np.count_nonzero(self.mode == ""))
        if none:
            lines.append(f"  no solution: {none}")
        fixed = np.flatnonzero(self.mode == MODE_FIX)
        if fixed.size:
            lines.append(f"  first fix {self.t_gps_s[fixed[0]] - self.t_gps_s[0]:.1f} s after "
                         "the first epoch")  # fmt: skip
        if self.slips:
            total = sum(self.slips.values())
            per = ", ".join(f"{s} {c}" for s, c in sorted(self.slips.items()))
            how = ", ".join(f"{k} {c}" for k, c in sorted(self.slips_by.items()))
            lines.append(f"  cycle slips: {total} ({per}; by {how})")
        if self.ref_changes:
            lines.append(f"  reference-satellite changes: {self.ref_changes}")
        for k, c in self.skipped.items():
            lines.append(f"  skipped: {k}: {c}")
        return "\n".join(lines)


def _process_noise(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition and process noise of POS, VEL with a white-noise acceleration of PSD ``q``."""
    F = np.eye(6)
    F[0:3, 3:6] = np.eye(3) * dt
    Q = np.zeros((6, 6))
    Q[0:3, 0:3] = np.eye(3) * q * dt**3 / 3.0
    Q[0:3, 3:6] = Q[3:6, 0:3] = np.eye(3) * q * dt**2 / 2.0
    Q[3:6, 3:6] = np.eye(3) * q * dt
    return F, Q


def _enu_sd(r: np.ndarray, P: np.ndarray) -> np.ndarray:
    L, lam, _ = ecef_to_geodetic(r)
    C = C_e_enu(float(L), float(lam))
    return np.sqrt(np.maximum(np.diag(C @ P @ C.T), 0.0))


def run_rtk(
    gobs: GnssObservables | Sequence[GnssObservables],
    nav: NavData,
    base: ReceiverGrid | Sequence[ReceiverGrid],
    base_age_s: np.ndarray,
    r_base_e: np.ndarray,
    options: Options,
) -> RtkResult:
    """Run the DGNSS (``filter.mode = "dgps"``) or RTK (``"rtk"``) filter over the rover
    observables ``gobs`` with the base O − C ``base`` on the rover's epochs (module docstring).

    For ``rtk.frequencies = "l1+l2"`` both are pairs: the first-frequency observables and those
    of the second frequency on the same rows
    (:func:`tightnav.gnss.observables.second_frequency`), and the base grids of both.
    """
    g_list = [gobs] if isinstance(gobs, GnssObservables) else list(gobs)
    b_list = [base] if isinstance(base, ReceiverGrid) else list(base)
    if len(g_list) != len(b_list) or not 1 <= len(g_list) <= 2:
        raise ValueError("run_rtk: one or two frequencies, the same number for rover and base")
    return _RtkFilter(g_list, nav, b_list, base_age_s, np.asarray(r_base_e, float), options).run()


class _RtkFilter:
    def __init__(
        self,
        gobs: list[GnssObservables],
        nav: NavData,
        base: list[ReceiverGrid],
        base_age_s: np.ndarray,
        r_base_e: np.ndarray,
        options: Options,
    ) -> None:
        self.gobs, self.nav, self.base, self.age = gobs[0], nav, base, base_age_s
        self.sigs = gobs
        self.r_base = r_base_e
        self.opt = options
        self.ro = options.rtk
        self.rtk = options.filter.mode == "rtk"
        if self.rtk and self.ro.frequencies == "l1+l2" and len(gobs) < 2:
            raise ValueError("run_rtk: rtk.frequencies l1+l2 needs the second-frequency data")
        self.kinematic = self.ro.dynamics == "kinematic"
        nav_blocks = [("POS", 3), ("VEL", 3)] if self.kinematic else [("POS", 3)]
        self.layout0 = StateLayout(clock=False, ins=False, extra=nav_blocks)
        self.layout = self.layout0
        self._amb_index: dict[str, int] = {}
        self.x = np.zeros(self.layout.n)
        self.P = np.zeros((self.layout.n, self.layout.n))
        self.initialised = False
        self.t_prev = np.nan
        self.refs = References()
        self.last_seen: dict[str, float] = {}
        self.lock: dict[str, int] = {}
        # rover cycle slips on the whole file at once, per frequency (rows of each signal)
        self.slips = RoverSlips(gobs, self.ro)

    # -- state helpers --------------------------------------------------------------------------

    def _amb(self, sat: str) -> int:
        i = self._amb_index.get(sat)
        if i is None:
            i = self._amb_index[sat] = self.layout.index("AMB_" + sat)
        return i

    def _has_amb(self, sat: str) -> bool:
        return ("AMB_" + sat) in self.layout

    def _reset_amb(self, sat: str, value: float, var: float) -> None:
        i = self._amb(sat)
        self.P[i, :] = 0.0
        self.P[:, i] = 0.0
        self.P[i, i] = var
        self.x[i] = value
        self.lock[sat] = 0

    def _set_blocks(self, add: list[tuple[str, float, float]], remove: list[str]) -> None:
        if not add and not remove:
            return
        new = self.layout.with_blocks(
            add=[("AMB_" + s, 1) for s, _, _ in add], remove=["AMB_" + s for s in remove]
        )
        init = {"AMB_" + s: var for s, _, var in add}
        self.x, self.P = self.layout.transfer(self.x, self.P, new, init)
        self.layout = new
        self._amb_index = {}
        for s, val, _ in add:
            self.x[self._amb(s)] = val
            self.lock[s] = 0
        for s in remove:
            self.lock.pop(s, None)

    # -- epoch inputs ---------------------------------------------------------------------------

    def _epoch(self, k: int, r_lin: np.ndarray) -> DdEpoch | None:
        """The common signals of rover epoch ``k`` (all frequencies), corrected at ``r_lin``."""
        return dd_epoch(self.sigs, self.base, self.nav, self.opt, k, r_lin, self.rtk)

    # -- rows -----------------------------------------------------------------------------------

    def _rows(
        self, ep: DdEpoch, x: np.ndarray, refs: dict[str, int], has_phase: np.ndarray,
        use_code: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """Innovations, Jacobian, covariance and the rows' (kind, satellite, reference) — kind
        0 code, 1 phase, 2 range rate; satellite and reference as indices into the epoch
        (:func:`tightnav.fusion.dd.dd_rows` at the state ``x``)."""
        lay = self.layout
        r = x[lay["POS"]]
        v = x[lay["VEL"]] if self.kinematic else np.zeros(3)
        los = line_of_sight(r, ep.r_ej_e, ep.v_ej_e)
        if self.rtk:
            amb = {str(nm): self._amb(str(nm)) for nm in ep.name[has_phase]}
        rows = dd_rows(
            ep, los.range_m, los.u_as_e, range_rate(los, r, v) if self.kinematic else None,
            refs, has_phase, use_code, amb if self.rtk else None, x, lay.n, self.ro,
            self.opt.filter.elevation_weighting,
        )  # fmt: skip
        H, K = rows.H, rows.kinds[:, 0]
        if rows.m:
            du = -rows.u_dd  # the state is the position itself
            pos_rows = K != KIND_RATE
            ip = lay.index("POS")
            H[pos_rows, ip : ip + 3] = du[pos_rows]
            if self.kinematic:
                iv = lay.index("VEL")
                H[~pos_rows, iv : iv + 3] = du[~pos_rows]
        return rows.val, H, rows.R, rows.kinds

    # -- the loop -------------------------------------------------------------------------------

    def _init_position(self, k: int) -> np.ndarray | None:
        """Least squares of the double-differenced code from the base position."""
        x = np.zeros(self.layout.n)
        x[self.layout["POS"]] = self.r_base
        for _ in range(8):
            ep = self._epoch(k, x[self.layout["POS"]])
            if ep is None:
                return None
            has_phase = np.zeros(ep.sat.size, bool)
            refs = highest_refs(ep)
            v, H, R, kinds = self._rows(ep, x, refs, has_phase, np.ones(ep.sat.size, bool))
            code = kinds[:, 0] == KIND_CODE
            if code.sum() < 3:
                return None
            Hp = H[code][:, self.layout["POS"]]
            W = np.linalg.inv(R[np.ix_(code, code)])
            N = Hp.T @ W @ Hp
            if np.linalg.cond(N) > 1e12:
                return None
            dx = np.linalg.solve(N, Hp.T @ W @ v[code])
            x[self.layout["POS"]] += dx
            if np.linalg.norm(dx) < 1e-4:
                break
        return x[self.layout["POS"]].copy()

    def run(self) -> RtkResult:
        g = self.gobs
        E = g.n_epochs
        out_r = np.full((E, 3), np.nan)
        out_v = np.full((E, 3), np.nan)
        mode = np.full(E, "", dtype="<U9")
        nsat = np.zeros(E, dtype=np.int64)
        ratio = np.full(E, np.nan)
        nfix = np.zeros(E, dtype=np.int64)
        sd = np.full((E, 3), np.nan)
        sdv = np.full((E, 3), np.nan)
        slips: dict[str, int] = {}
        slips_by: dict[str, int] = {}
        slip_log: list[tuple[float, str, int, str]] = []
        skipped: dict[str, int] = {}
        ro = self.ro

        def skip(why: str) -> None:
            skipped[why] = skipped.get(why, 0) + 1

        for k in range(E):
            t = float(g.t_rx_gps_s[k])
            if not np.isfinite(self.age[k]):
                skip("no base data within rtk.max_age_s")
                continue
            if self.initialised and t - self.t_prev > ro.max_gap_s:
                self._restart()
            if not self.initialised:
                r0 = self._init_position(k)
                if r0 is None:
                    skip("fewer than 4 common satellites")
                    continue
                self.x = np.zeros(self.layout.n)
                self.P = np.zeros((self.layout.n, self.layout.n))
                self.x[self.layout["POS"]] = r0
                self.P[self.layout["POS"], self.layout["POS"]] = np.eye(3) * 10.0**2
                if self.kinematic:
                    self.P[self.layout["VEL"], self.layout["VEL"]] = np.eye(3) * 10.0**2
                self.initialised = True
                self.t_prev = t
            # 1. prediction
            dt = t - self.t_prev
            if dt > 0 and self.kinematic:
                F6, Q6 = _process_noise(dt, ro.accel_psd_m2ps3)
                n = self.layout.n
                F = np.eye(n)
                F[:6, :6] = F6
                self.x = F @ self.x
                self.P = F @ self.P @ F.T
                self.P[:6, :6] += Q6
            self.t_prev = t
            ep = self._epoch(k, self.x[self.layout["POS"]])
            if ep is None or ep.sat.size < 2:
                skip("fewer than 2 common satellites")
                continue
            # 2. ambiguities
            has_phase = ep.has_phase
            slipped: set[str] = set()  # signal names restarting this epoch
            if self.rtk:
                add: list[tuple[str, float, float]] = []
                why: dict[str, str] = {}  # satellite -> first reason of its slip this epoch
                for i in np.flatnonzero(has_phase):
                    name = str(ep.name[i])
                    n0 = amb_from_code(ep, int(i))
                    var0 = (ro.init_amb_sd_m / ep.lam[i]) ** 2
                    if not self._has_amb(name):
                        add.append((name, n0, var0))
                        continue
                    reason = self.slips.reason(ep, int(i), self.base, k)
                    if reason is None:
                        continue
                    why.setdefault(str(ep.sat[i]), reason)
                    slipped.add(name)
                    self._reset_amb(name, n0, var0)
                    slip_log.append((t, name, int(ep.freq[i]), reason))
                for sat_, reason in why.items():
                    slips[sat_] = slips.get(sat_, 0) + 1
                    slips_by[reason] = slips_by.get(reason, 0) + 1
                for name in ep.name[has_phase]:
                    self.last_seen[str(name)] = t
                gone = [
                    b.name[4:]
                    for b in self.layout.blocks
                    if b.name.startswith("AMB_")
                    and t - self.last_seen.get(b.name[4:], -np.inf) > ro.max_gap_s
                ]
                self._set_blocks(add, gone)
                slipped |= {n for n, _, _ in add}
            refs = self.refs.choose(ep, has_phase, slipped)
            if not refs:
                skip("no system with 2 common satellites")
                continue
            # 3. iterated update; the worst post-fit phase residual beyond the gate restarts
            #    its ambiguity (the reference's when the whole system is off), then again
            use_code = np.ones(ep.sat.size, bool)
            upd = None
            for _attempt in range(6):
                upd = self._update(ep, refs, has_phase, use_code)
                if upd is None:
                    break
                culprit = self._postfit_culprit(ep, upd[0], refs, has_phase, use_code)
                if culprit is None:
                    break
                s = str(ep.sat[culprit])
                self._reset_amb(str(ep.name[culprit]), amb_from_code(ep, culprit),
                                (ro.init_amb_sd_m / ep.lam[culprit]) ** 2)  # fmt: skip
                slips[s] = slips.get(s, 0) + 1
                slips_by["innovation"] = slips_by.get("innovation", 0) + 1
                slip_log.append((t, str(ep.name[culprit]), int(ep.freq[culprit]), "innovation"))
            if upd is None:
                skip("no double differences")
                continue
            self.x, self.P, kinds = upd
            for s in ep.name[has_phase]:
                self.lock[str(s)] = self.lock.get(str(s), 0) + 1
            nsat[k] = np.unique(ep.sat[kinds[:, 1:]]).size
            # 4. ambiguity resolution
            x_out, P_out = self.x, self.P
            mode[k] = MODE_FLOAT if self.rtk else MODE_DGPS
            if self.rtk:
                res = self._resolve(ep, kinds)
                if res is not None:
                    x_out, P_out, ratio[k], nfix[k] = res
                    if nfix[k] > 0:
                        mode[k] = MODE_FIX
            ipos = self.layout["POS"]
            out_r[k] = x_out[ipos]
            sd[k] = _enu_sd(out_r[k], P_out[ipos, ipos])
            if self.kinematic:
                iv = self.layout["VEL"]
                out_v[k] = x_out[iv]
                sdv[k] = _enu_sd(out_r[k], P_out[iv, iv])
        return RtkResult(
            t_gps_s=np.asarray(g.t_rx_gps_s, dtype=np.float64),
            r_ea_e=out_r,
            v_ea_e=out_v,
            mode=mode,
            num_sats=nsat,
            ratio=ratio,
            num_fixed=nfix,
            sd_enu_m=sd,
            sd_v_enu_mps=sdv,
            age_s=np.asarray(self.age, dtype=np.float64),
            slips=slips,
            slips_by={k_: c for k_, c in slips_by.items() if c},
            slip_log=slip_log,
            ref_changes=self.refs.n_changes,
            skipped=skipped,
        )

    def _update(
        self, ep: DdEpoch, refs: dict[str, int], has_phase: np.ndarray, use_code: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The iterated EKF update of one epoch from the prior ``self.x``, ``self.P`` (gross code
        outliers against the prior left out: ``use_code`` is updated)."""
        x_prior, P_prior = self.x, self.P
        x_lin = x_prior.copy()
        v, H, R, kinds = self._rows(ep, x_lin, refs, has_phase, use_code)
        if v.size == 0:
            return None
        S = np.einsum("ij,jk,ik->i", H, P_prior, H) + np.diag(R)
        code = kinds[:, 0] == KIND_CODE
        badc = (v**2 / S > 100.0) & code
        if badc.any() and badc.sum() < code.sum() / 2:
            use_code[kinds[badc, 1]] = False
            v, H, R, kinds = self._rows(ep, x_lin, refs, has_phase, use_code)
        Pn = P_prior
        ip = self.layout["POS"]
        for it in range(3):
            if it:  # relinearise only after a large step (the range is linear to < 1e-7 m/m)
                if np.linalg.norm(x_lin[ip] - x_prior[ip]) < 1.0:
                    break
                v, H, R, kinds = self._rows(ep, x_lin, refs, has_phase, use_code)
            dz = v + H @ (x_lin - x_prior)
            x_new, Pn = kalman_update_nb(
                np.ascontiguousarray(x_prior), np.ascontiguousarray(P_prior),
                np.ascontiguousarray(H), np.ascontiguousarray(dz), np.ascontiguousarray(R),
            )  # fmt: skip
            post = dz - H @ (x_new - x_prior)  # post-fit residuals
            x_lin = x_new
        self._post = (post, R, kinds)
        return x_lin, Pn, kinds

    def _postfit_culprit(
        self,
        ep: DdEpoch,
        x: np.ndarray,
        refs: dict[str, int],
        has_phase: np.ndarray,
        use_code: np.ndarray,
    ) -> int | None:
        """The satellite (epoch index) whose phase does not fit after the update, or None."""
        if not self.rtk:
            return None
        v, R, kinds = self._post
        ph = np.flatnonzero(kinds[:, 0] == KIND_PHASE)
        if ph.size == 0:
            return None
        z2 = v[ph] ** 2 / np.diag(R)[ph]
        return phase_culprit(ep, z2, kinds, self.ro.phase_gate)

    def _restart(self) -> None:
        """After a long gap: start again from the code (ambiguities dropped)."""
        self.layout = self.layout0
        self._amb_index = {}
        self.x = np.zeros(self.layout.n)
        self.P = np.zeros((self.layout.n, self.layout.n))
        self.initialised = False
        self.refs.clear()
        self.lock.clear()

    def _resolve(
        self, ep: DdEpoch, kinds: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float, int] | None:
        """LAMBDA on the double-differenced ambiguities of this epoch's phase rows, with the
        ratio test and partial resolution (module docstring; with two frequencies and
        ``rtk.wide_lane`` the wide-lane first, :func:`tightnav.fusion.dd.resolve_wide_lane`;
        else, or where that does not fix, :func:`tightnav.fusion.dd.resolve`)."""
        pairs = ar_pairs(ep, kinds, self.lock, self.ro.ar_min_lock_epochs)
        fix = None
        if self.ro.wide_lane and len(self.sigs) == 2:
            col = {str(ep.name[i]): self._amb(str(ep.name[i])) for p in pairs for i in p}
            fix = resolve_wide_lane(self.x, self.P, ep, pairs, col, self.ro)
        if fix is None:
            cols = [(self._amb(str(ep.name[i])), self._amb(str(ep.name[j]))) for i, j in pairs]
            fix = resolve(self.x, self.P, cols, self.ro)
        if fix is None:
            return None
        if fix.n_fixed and self.ro.fix_and_hold:  # the float filter held to the integers
            D, dz, R = fix.hold_rows()
            self.x, self.P = kalman_update_nb(
                np.ascontiguousarray(self.x), np.ascontiguousarray(self.P),
                np.ascontiguousarray(D), np.ascontiguousarray(dz), R,
            )  # fmt: skip
        return fix.x, fix.P, fix.ratio, fix.n_fixed


@dataclass
class RtkRun:
    """A DGNSS/RTK run on files: the result and what the run read."""

    result: RtkResult
    r_base_e: np.ndarray  #: base position used (ECEF m)
    base_source: str  #: where it came from
    n_rover_epochs: int
    n_base_epochs: int
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """The run's summary lines (base, epochs per mode, slips, warnings)."""
        b = self.r_base_e
        lines = [
            f"base: {b[0]:.4f} {b[1]:.4f} {b[2]:.4f} m ECEF ({self.base_source}); "
            f"{self.n_base_epochs} base epochs, {self.n_rover_epochs} rover epochs",
            self.result.summary(),
        ]
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)


@dataclass
class DifferentialInputs:
    """A rover and a base read for double differences (:func:`read_differential`)."""

    rovers: list[GnssObservables]  #: the rover observables (the second frequency too)
    bases: list[ReceiverGrid]  #: the base O − C of each on the rover's epochs
    age_s: np.ndarray  #: (E,) age of the base data per rover epoch (NaN: none)
    nav: NavData
    r_base_e: np.ndarray  #: base position used (ECEF m)
    base_source: str  #: where it came from
    n_rover_epochs: int
    n_base_epochs: int
    warnings: list[str] = field(default_factory=list)


@dataclass
class _FileInfo:
    """What :func:`read_differential` keeps of an observation file besides its observables."""

    header: Any
    warnings: list[str]
    n_epochs: int


def _signals(
    path: str | Path,
    ubx: dict,
    nav: NavData,
    gopt: Any,
    codes: Any,
    dual: bool,
) -> tuple[_FileInfo, GnssObservables, GnssObservables | None]:
    """The observables of an observation file (and with ``dual`` its second-frequency signals,
    :func:`~tightnav.gnss.observables.second_frequency`): a UBX log of ``ubx`` (path →
    (observations, own navigation), read whole), or a RINEX file read, turned into observables
    and joined chunk by chunk (:class:`~tightnav.gnss.rinex.obs.ObsStream`,
    :class:`~tightnav.gnss.observables.ObservablesBuilder`), so that only the observables of
    the whole file are held, not its observation arrays."""
    from dataclasses import replace

    from ..gnss.observables import ObservablesBuilder, concat_observables, second_frequency
    from ..gnss.rinex.obs import ObsStream

    builder = ObservablesBuilder(nav, gopt)
    first: list[GnssObservables] = []
    second: list[GnssObservables] = []
    n_epochs = 0
    if path in ubx:
        chunks, stream = iter([ubx[path][0]]), None
    else:
        stream = ObsStream(path, keep_codes=codes)
        chunks = iter(stream)
    header, warnings = None, []
    try:
        for obs in chunks:
            header, warnings = obs.header, obs.warnings
            n_epochs += obs.n_epochs
            g = builder.add(obs)
            first.append(g)
            if dual:
                second.append(second_frequency(obs, g, gopt))
            del obs, g
    finally:
        if stream is not None:
            stream.close()
    if stream is not None:
        header, warnings = stream.header, stream.warnings
    g1 = builder.join(first, consume=True)  # the chunks are not needed after
    g2 = None
    if dual:
        g2 = replace(concat_observables(second, consume=True), skipped=g1.skipped)
    return _FileInfo(header, list(warnings), n_epochs), g1, g2


def read_differential(
    rover_obs: str | Path,
    base_obs: str | Path,
    nav_paths: Sequence[str | Path],
    options: Options,
    phase: bool,
    base_llh_deg: Sequence[float] | None = None,
    base_ecef_m: Sequence[float] | None = None,
) -> DifferentialInputs:
    """Read the rover and base observation files (RINEX or UBX) and the navigation file(s)
    for double differences — with the carrier phase when ``phase`` (and the second frequency
    with ``rtk.frequencies = "l1+l2"``) — and bring the base O − C to the rover's epochs
    (:func:`tightnav.gnss.differential.to_epochs`, ``rtk.max_age_s``). The base position is
    ``base_llh_deg``/``base_ecef_m``, else ``options.gnss.base_position_llh``/``_ecef_m``, else
    the base header's APPROX POSITION (with a warning)."""
    from ..errors import InputFileError
    from ..gnss.differential import base_position, base_residuals, to_epochs
    from ..gnss.observables import needed_codes
    from ..gnss.rinex.nav import read_nav
    from ..gnss.ubx import is_ubx_file, read_observations

    gopt = options.gnss
    if gopt.iono == "iono-free":
        from ..errors import ConfigError

        raise ConfigError(
            'gnss.iono: "iono-free" is not for double differences (dgps/rtk, gnss.differential;'
            ' use "klobuchar" or "off")'
        )
    dual = phase and options.rtk.frequencies == "l1+l2"
    codes = needed_codes(gopt, phase=phase, second_frequency=dual)
    # a UBX log is read whole (its own ephemerides may be the navigation data); a RINEX file
    # in chunks of epochs, after the navigation data (:func:`_signals`)
    ubx = {p: read_observations(p, keep_codes=codes) for p in (rover_obs, base_obs)
           if is_ubx_file(p)}  # fmt: skip
    if nav_paths:
        nav = read_nav(list(nav_paths))
    elif any(own is not None for _, own in ubx.values()):  # a UBX log's own ephemerides
        nav = next(own for _, own in ubx.values() if own is not None)
    else:
        raise InputFileError(
            rover_obs,
            "no navigation file given (only a u-blox UBX log with RXM-SFRBX ephemerides "
            "brings its own)",
        )
    rover, g_r, g_r2 = _signals(rover_obs, ubx, nav, gopt, codes, dual)
    base, g_b, g_b2 = _signals(base_obs, ubx, nav, gopt, codes, dual)
    if base_llh_deg is None and base_ecef_m is None:
        base_llh_deg, base_ecef_m = gopt.base_position_llh, gopt.base_position_ecef_m
    r_b, source, warn = base_position(base.header, base_llh_deg, base_ecef_m)
    warnings = [f"rover: {w}" for w in rover.warnings] + [f"base: {w}" for w in base.warnings]
    warnings += list(nav.warnings)
    if warn:
        warnings.append(warn)
    if g_r.sat.size == 0:
        raise InputFileError(rover_obs, "no usable pseudoranges for the systems chosen")
    if g_b.sat.size == 0:
        raise InputFileError(base_obs, "no usable pseudoranges for the systems chosen")
    if phase and (g_r.phase_cyc is None or g_b.phase_cyc is None):
        which = rover_obs if g_r.phase_cyc is None else base_obs
        raise InputFileError(which, "no carrier phase for the signals used: RTK needs it")
    ro = options.rtk
    rovers, bases = [g_r], [g_b]
    if dual:
        rovers.append(g_r2)
        bases.append(g_b2)
        for which, g2 in ((rover_obs, rovers[1]), (base_obs, bases[1])):
            if not np.isfinite(g2.phase_cyc).any():
                raise InputFileError(
                    which, "no second-frequency carrier phase (rtk.frequencies l1+l2): use l1"
                )
    grids = [base_residuals(g, nav, r_b, gopt, ro.doppler_slip_cyc, ro.max_gap_s) for g in bases]
    if dual:  # geometry-free slips of the base restart both frequencies
        gf = (C_MPS / bases[0].freq_hz) * bases[0].phase_cyc - (C_MPS / bases[1].freq_hz) * bases[
            1
        ].phase_cyc
        _, gg, _, _ = grid_observables(bases[0], {"gf": gf})
        gslip = geometry_free_slips(bases[0].t_rx_gps_s, gg["gf"], ro.gf_slip_m, ro.max_gap_s)
        for grid in grids:
            grid.slip |= gslip
    on_rover = [to_epochs(grid, g_r.t_rx_gps_s, ro.max_age_s) for grid in grids]
    base_e = [b for b, _ in on_rover]
    age = on_rover[0][1]
    if not np.isfinite(age).any():
        from ..errors import DataError
        from ..time import gps_seconds_to_calendar

        def span(t: np.ndarray) -> str:
            def one(x: float) -> str:
                y, mo, d, h, mi, sec = gps_seconds_to_calendar(float(x))
                return f"{y:04d}-{mo:02d}-{d:02d} {h:02d}:{mi:02d}:{sec:04.1f}"

            return f"{one(t[0])} to {one(t[-1])} GPST" if t.size else "no epochs"

        raise DataError(
            f"{base_obs} ({span(g_b.t_rx_gps_s)}) has no epoch within rtk.max_age_s = "
            f"{ro.max_age_s:g} s of the rover {rover_obs} ({span(g_r.t_rx_gps_s)})"
        )
    for k_, c in g_r.skipped.items():
        warnings.append(f"rover skipped: {k_}: {c}")
    for k_, c in g_b.skipped.items():
        warnings.append(f"base skipped: {k_}: {c}")
    return DifferentialInputs(
        rovers=rovers, bases=base_e, age_s=age, nav=nav, r_base_e=r_b, base_source=source,
        n_rover_epochs=rover.n_epochs, n_base_epochs=base.n_epochs, warnings=warnings,
    )  # fmt: skip


def run_rtk_files(
    rover_obs: str | Path,
    base_obs: str | Path,
    nav_paths: Sequence[str | Path],
    options: Options,
    base_llh_deg: Sequence[float] | None = None,
    base_ecef_m: Sequence[float] | None = None,
) -> RtkRun:
    """Read the rover and base observation files and the navigation file(s)
    (:func:`read_differential`) and run :func:`run_rtk` (``options.filter.mode`` ``"dgps"``
    or ``"rtk"``). The base position is ``base_llh_deg``/``base_ecef_m``, else
    ``options.gnss.base_position_llh``/``_ecef_m``, else the base header's APPROX POSITION
    (with a warning)."""
    if options.filter.mode not in ("dgps", "rtk"):
        raise ValueError(f"run_rtk_files: filter.mode is {options.filter.mode!r}, not dgps/rtk")
    d = read_differential(
        rover_obs, base_obs, nav_paths, options, options.filter.mode == "rtk", base_llh_deg,
        base_ecef_m,
    )  # fmt: skip
    result = run_rtk(d.rovers, d.nav, d.bases, d.age_s, d.r_base_e, options)
    return RtkRun(
        result=result,
        r_base_e=d.r_base_e,
        base_source=d.base_source,
        n_rover_epochs=d.n_rover_epochs,
        n_base_epochs=d.n_base_epochs,
        warnings=d.warnings,
    )
