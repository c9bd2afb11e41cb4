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

Units: SI (GPS s, m, m/s); ambiguities in cycles.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..constants import C_MPS
from ..frames import C_e_enu, ecef_to_geodetic
from ..gnss.differential import (
    ReceiverGrid,
    geometry_free_slips,
    grid_observables,
    slip_flags,
)
from ..gnss.lambda_ils import lambda_ils
from ..gnss.observables import GnssObservables, correct_epoch, line_of_sight, range_rate
from ..gnss.rinex.nav import NavData
from ..options import Options
from .kernels import kalman_update_nb
from .layout import StateLayout
from .models.pseudorange import elevation_gain

__all__ = ["RtkResult", "RtkRun", "run_rtk", "run_rtk_files"]

MODE_FIX = "rtk-fix"
MODE_FLOAT = "rtk-float"
MODE_DGPS = "dgps"
#: variance (cycles²) of the pseudo-measurements that hold the ambiguities to a fix
HOLD_VAR_CYC2 = 1e-6
#: systems whose carrier phases are double-differenced (GLONASS FDMA: code only)
PHASE_SYSTEMS = ("G", "E", "C", "J")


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


class _Epoch:
    """The per-satellite inputs of one rover epoch (common satellites only)."""

    def __init__(
        self,
        sat: np.ndarray,
        system: np.ndarray,
        r_ej_e: np.ndarray,
        v_ej_e: np.ndarray,
        code_r: np.ndarray,
        phase_r: np.ndarray,
        rate_r: np.ndarray,
        code_b: np.ndarray,
        phase_b: np.ndarray,
        rate_b: np.ndarray,
        el_r: np.ndarray,
        el_b: np.ndarray,
        lam: np.ndarray,
        bcol: np.ndarray,
        freq: np.ndarray,
        grow: np.ndarray,
        code: np.ndarray,
    ) -> None:
        self.sat, self.system, self.r_ej_e, self.v_ej_e = sat, system, r_ej_e, v_ej_e
        self.code_r, self.phase_r, self.rate_r = code_r, phase_r, rate_r
        self.code_b, self.phase_b, self.rate_b = code_b, phase_b, rate_b
        self.el_r, self.el_b, self.lam = el_r, el_b, lam
        self.bcol = bcol  #: column of each satellite in the base grid
        self.freq = freq  #: frequency index of each signal (0: L1, 1: L2)
        self.grow = grow  #: row of the signal in its GnssObservables
        #: signal name (ambiguity block AMB_<sat>_<band+attribute>, e.g. AMB_G05_1C) and
        #: double-difference group (system, band and attribute: one wavelength and signal)
        band = np.array([c_[1:] for c_ in code.tolist()], dtype="U2")
        self.name = np.char.add(np.char.add(sat.astype("U3"), "_"), band)
        self.group = np.char.add(system.astype("U1"), band)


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
        self.refs: dict[str, str] = {}
        self.last_seen: dict[str, float] = {}
        self.lock: dict[str, int] = {}
        # rover cycle slips on the whole file at once, per frequency (rows of each signal)
        self.row_slip: list[np.ndarray] = []
        self.row_slip_dop: list[np.ndarray] = []
        self.row_slip_lli: list[np.ndarray] = []
        for g_ in gobs:
            n_ = g_.sat.size
            if g_.phase_cyc is None:
                for lst in (self.row_slip, self.row_slip_dop, self.row_slip_lli):
                    lst.append(np.zeros(n_, bool))
                continue
            lli = g_.lli if g_.lli is not None else np.zeros(n_, np.int8)
            _, g, ep, col = grid_observables(
                g_,
                {
                    "phase": g_.phase_cyc,
                    "dop": g_.doppler_hz,
                    "lli": lli,
                    "lam": C_MPS / g_.freq_hz,
                },
            )
            slip, by_dop = slip_flags(
                g_.t_rx_gps_s, g["phase"], g["dop"], g["lli"], self.ro.doppler_slip_cyc,
                self.ro.max_gap_s, g["lam"],
            )  # fmt: skip
            self.row_slip.append(slip[ep, col])
            self.row_slip_dop.append(by_dop[ep, col])
            self.row_slip_lli.append((lli & 1).astype(bool))
        self.row_slip_gf = np.zeros(self.gobs.sat.size, bool)
        if len(gobs) == 2 and gobs[0].phase_cyc is not None and gobs[1].phase_cyc is not None:
            gf = (C_MPS / gobs[0].freq_hz) * gobs[0].phase_cyc - (C_MPS / gobs[1].freq_hz) * gobs[
                1
            ].phase_cyc
            _, g, ep, col = grid_observables(gobs[0], {"gf": gf})
            gslip = geometry_free_slips(
                gobs[0].t_rx_gps_s, g["gf"], self.ro.gf_slip_m, self.ro.max_gap_s
            )
            self.row_slip_gf = gslip[ep, col]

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

    def _epoch(self, k: int, r_lin: np.ndarray) -> _Epoch | None:
        """The common signals of rover epoch ``k`` (all frequencies), corrected at ``r_lin``."""
        parts: list[dict[str, np.ndarray]] = []
        for f, (g, base) in enumerate(zip(self.sigs, self.base, strict=True)):
            sl = g.rows(k)
            if sl.stop == sl.start:
                continue
            meas = correct_epoch(g, k, self.nav, r_lin, self.opt.gnss, apply_masks=False)
            sat = meas.sat
            bcol = base.column(sat)
            have_b = bcol >= 0
            bc = np.where(have_b, bcol, 0)
            lam = C_MPS / g.freq_hz[sl]
            ok = np.isfinite(meas.pseudorange_m) & have_b
            if base.code is not None:  # the same signal at both receivers
                ok &= base.code[k, bc] == g.code[sl]
            ok &= np.isfinite(np.where(have_b, base.code_m[k, bc], np.nan))
            ok &= meas.el_rad >= np.radians(self.opt.gnss.elevation_mask_deg)
            if self.opt.gnss.cn0_mask_dbhz > 0:
                ok &= ~(meas.cn0_dbhz < self.opt.gnss.cn0_mask_dbhz)
            if g.phase_cyc is not None and self.rtk:
                phase_r = lam * g.phase_cyc[sl] + C_MPS * meas.dt_sv_s + meas.iono_m - meas.tropo_m
                usable = np.isin(meas.system, PHASE_SYSTEMS)
                if g.lli is not None:
                    usable &= (g.lli[sl] & 2) == 0  # half-cycle ambiguity: not this epoch
                phase_r = np.where(usable, phase_r, np.nan)
            else:
                phase_r = np.full(sat.shape, np.nan)
            rows = np.flatnonzero(ok)
            bcr = bc[rows]
            rate_r = meas.range_rate_mps[rows] if f == 0 else np.full(rows.size, np.nan)
            rate_b = base.rate_mps[k, bcr] if f == 0 else np.full(rows.size, np.nan)
            parts.append(
                {
                    "sat": sat[rows], "system": meas.system[rows], "r": meas.r_ej_e[rows],
                    "v": meas.v_ej_e[rows], "code_r": meas.pseudorange_m[rows],
                    "phase_r": phase_r[rows], "rate_r": rate_r, "code_b": base.code_m[k, bcr],
                    "phase_b": base.phase_m[k, bcr], "rate_b": rate_b,
                    "el_r": meas.el_rad[rows], "el_b": base.el_rad[k, bcr], "lam": lam[rows],
                    "bcol": bcr, "freq": np.full(rows.size, f), "grow": rows + sl.start,
                    "code": g.code[sl][rows].astype("U3"),
                }
            )  # fmt: skip
        if not parts:
            return None
        c = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
        return _Epoch(
            c["sat"], c["system"], c["r"], c["v"], c["code_r"], c["phase_r"], c["rate_r"],
            c["code_b"], c["phase_b"], c["rate_b"], c["el_r"], c["el_b"], c["lam"], c["bcol"],
            c["freq"], c["grow"], c["code"],
        )  # fmt: skip

    # -- rows -----------------------------------------------------------------------------------

    def _refs(self, ep: _Epoch, has_phase: np.ndarray, slipped: set[str]) -> dict[str, int]:
        """Reference signal (index into the epoch) per group (system and frequency) with ≥ 2
        signals."""
        out: dict[str, int] = {}
        for s in np.unique(ep.group):
            idx = np.flatnonzero(ep.group == s)
            if idx.size < 2:
                continue
            pool = idx[has_phase[idx]] if has_phase[idx].sum() >= 2 else idx
            prev = self.refs.get(str(s))
            keep = [i for i in pool if ep.name[i] == prev and prev not in slipped]
            if keep:
                out[str(s)] = int(keep[0])
                continue
            clean = [i for i in pool if ep.name[i] not in slipped] or list(pool)
            best = int(max(clean, key=lambda i: ep.el_r[i]))
            if prev is not None:
                self.n_ref_changes += 1
            self.refs[str(s)] = str(ep.name[best])
            out[str(s)] = best
        return out

    def _rows(
        self, ep: _Epoch, x: np.ndarray, refs: dict[str, int], has_phase: np.ndarray,
        use_code: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """Innovations, Jacobian, covariance and the rows' (kind, satellite, reference) — kind
        0 code, 1 phase, 2 range rate; satellite and reference as indices into the epoch."""
        lay = self.layout
        r = x[lay["POS"]]
        v = x[lay["VEL"]] if self.kinematic else np.zeros(3)
        los = line_of_sight(r, ep.r_ej_e, ep.v_ej_e)
        rho = los.range_m
        u = los.u_as_e
        ro = self.ro
        rule = self.opt.filter.elevation_weighting
        gsum = elevation_gain(ep.el_r, rule) + elevation_gain(ep.el_b, rule)
        SD = np.stack(
            [
                (ep.code_r - rho) - ep.code_b,
                (ep.phase_r - rho) - ep.phase_b,
                (ep.rate_r - range_rate(los, r, v)) - ep.rate_b
                if self.kinematic
                else np.full(rho.shape, np.nan),
            ]
        )
        ok = np.isfinite(SD)
        ok[0] &= use_code
        ok[1] &= has_phase if self.rtk else False
        n_s = ep.sat.size
        ref_of = np.full(n_s, -1)
        for _s, j in refs.items():
            ref_of[ep.group == ep.group[j]] = j
        cand = (ref_of >= 0) & (np.arange(n_s) != ref_of)
        Ks, Is = [], []
        for kind in range(3):
            okk = ok[kind] & cand
            okk &= ok[kind][np.where(ref_of >= 0, ref_of, 0)]
            i = np.flatnonzero(okk)
            Ks.append(np.full(i.size, kind))
            Is.append(i)
        K = np.concatenate(Ks)
        I = np.concatenate(Is)  # noqa: E741
        J = ref_of[I]
        m = I.size
        H = np.zeros((m, lay.n))
        if m == 0:
            return np.zeros(0), H, np.zeros((0, 0)), np.zeros((0, 3), dtype=np.int64)
        val = SD[K, I] - SD[K, J]
        du = -(u[I] - u[J])
        pos_rows = K != 2
        ip = lay.index("POS")
        H[pos_rows, ip : ip + 3] = du[pos_rows]
        if self.kinematic:
            iv = lay.index("VEL")
            H[~pos_rows, iv : iv + 3] = du[~pos_rows]
        ph = np.flatnonzero(K == 1)
        if ph.size:
            ai = np.array([self._amb(str(ep.name[i])) for i in I[ph]])
            aj = np.array([self._amb(str(ep.name[j])) for j in J[ph]])
            H[ph, ai] = ep.lam[I[ph]]
            H[ph, aj] = -ep.lam[J[ph]]
            val[ph] -= ep.lam[I[ph]] * x[ai] - ep.lam[J[ph]] * x[aj]
        sig2 = np.array([ro.code_sd_m, ro.phase_sd_m, ro.doppler_sd_mps])[K] ** 2
        var_i = sig2 * gsum[I]
        var_j = sig2 * gsum[J]
        key = K * 100000 + J
        R = np.where(key[:, None] == key[None, :], var_j[:, None], 0.0)
        R[np.diag_indices(m)] += var_i
        return val, H, R, np.stack([K, I, J], axis=1)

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
            refs = {}
            for s in np.unique(ep.group):
                idx = np.flatnonzero(ep.group == s)
                if idx.size >= 2:
                    refs[str(s)] = int(idx[np.argmax(ep.el_r[idx])])
            v, H, R, kinds = self._rows(ep, x, refs, has_phase, np.ones(ep.sat.size, bool))
            code = kinds[:, 0] == 0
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
        self.n_ref_changes = 0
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
            has_phase = np.isfinite(ep.phase_r) & np.isfinite(ep.phase_b)
            slipped: set[str] = set()  # signal names restarting this epoch
            if self.rtk:
                add: list[tuple[str, float, float]] = []
                why: dict[str, str] = {}  # satellite -> first reason of its slip this epoch
                for i in np.flatnonzero(has_phase):
                    name = str(ep.name[i])
                    n0 = self._amb_from_code(ep, int(i))
                    var0 = (ro.init_amb_sd_m / ep.lam[i]) ** 2
                    if not self._has_amb(name):
                        add.append((name, n0, var0))
                        continue
                    f, gr = int(ep.freq[i]), int(ep.grow[i])
                    reason = None
                    if self.row_slip_lli[f][gr]:
                        reason = "lli"
                    elif self.row_slip_gf[gr]:
                        reason = "geometry-free"
                    elif self.row_slip_dop[f][gr]:
                        reason = "doppler"
                    elif self.row_slip[f][gr]:
                        reason = "gap"
                    elif self.base[f].slip[k, ep.bcol[i]]:
                        reason = "base"
                    if reason is None:
                        continue
                    why.setdefault(str(ep.sat[i]), reason)
                    slipped.add(name)
                    self._reset_amb(name, n0, var0)
                    slip_log.append((t, name, f, reason))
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
            refs = self._refs(ep, has_phase, slipped)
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
                self._reset_amb(str(ep.name[culprit]), self._amb_from_code(ep, culprit),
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
            ref_changes=self.n_ref_changes,
            skipped=skipped,
        )

    @staticmethod
    def _amb_from_code(ep: _Epoch, i: int) -> float:
        """Single-differenced ambiguity (cycles) of satellite ``i`` from phase minus code."""
        return float(((ep.phase_r[i] - ep.code_r[i]) - (ep.phase_b[i] - ep.code_b[i])) / ep.lam[i])

    def _update(
        self, ep: _Epoch, refs: dict[str, int], has_phase: np.ndarray, use_code: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The iterated EKF update of one epoch from the prior ``self.x``, ``self.P`` (gross code
        outliers against the prior left out: ``use_code`` is updated)."""
        x_prior, P_prior = self.x, self.P
        x_lin = x_prior.copy()
        v, H, R, kinds = self._rows(ep, x_lin, refs, has_phase, use_code)
        if v.size == 0:
            return None
        S = np.einsum("ij,jk,ik->i", H, P_prior, H) + np.diag(R)
        code = kinds[:, 0] == 0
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
        ep: _Epoch,
        x: np.ndarray,
        refs: dict[str, int],
        has_phase: np.ndarray,
        use_code: np.ndarray,
    ) -> int | None:
        """The satellite (epoch index) whose phase does not fit after the update, or None."""
        if not self.rtk:
            return None
        v, R, kinds = self._post
        ph = np.flatnonzero(kinds[:, 0] == 1)
        if ph.size == 0:
            return None
        z2 = v[ph] ** 2 / np.diag(R)[ph]
        w = int(np.argmax(z2))
        if z2[w] <= self.ro.phase_gate:
            return None
        i, j = int(kinds[ph[w], 1]), int(kinds[ph[w], 2])
        same = ep.group[kinds[ph, 1]] == ep.group[i]
        if same.sum() >= 2 and np.all(z2[same] > self.ro.phase_gate):
            return j  # every row of the system is off: its reference slipped
        return i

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
        self, ep: _Epoch, kinds: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float, int] | None:
        """LAMBDA on the double-differenced ambiguities of this epoch's phase rows, with the
        ratio test and partial resolution (module docstring); with two frequencies and
        ``rtk.wide_lane`` the wide-lane first (:meth:`_resolve_wide_lane`), the joint search
        where that does not fix."""
        ro = self.ro
        pairs = [
            (int(i), int(j))
            for kd, i, j in kinds.tolist()
            if kd == 1
            and self.lock.get(str(ep.name[i]), 0) >= ro.ar_min_lock_epochs
            and self.lock.get(str(ep.name[j]), 0) >= ro.ar_min_lock_epochs
        ]
        if len(pairs) < ro.min_fix:
            return None
        pairs.sort(key=lambda p: -ep.el_r[p[0]])  # highest first: partial AR drops the last
        D = self._dd_rows(ep, pairs)
        if ro.wide_lane and len(self.sigs) == 2:
            wl = self._resolve_wide_lane(ep, pairs)
            if wl is not None:  # taken where its integers are the joint search's best too
                x_f, P_f, r, Dh, zh = wl
                try:
                    best = lambda_ils(D @ self.x, D @ self.P @ D.T).candidates[0]
                except (ValueError, IndexError):
                    best = None
                if best is not None and np.array_equal(np.round(D @ x_f), best):
                    self._hold(Dh, zh)
                    return x_f, P_f, r, Dh.shape[0]
        found, first_ratio = self._search(D, self.x, self.P)
        if found is None:
            return self.x, self.P, float(first_ratio), 0
        Df, z, r = found
        x_f, P_f = _condition(self.x, self.P, Df, z)
        self._hold(Df, z)
        return x_f, P_f, float(r), Df.shape[0]

    def _dd_rows(self, ep: _Epoch, pairs: list[tuple[int, int]]) -> np.ndarray:
        """(len(pairs), n): the double difference ``N_i − N_j`` of each pair of signals."""
        D = np.zeros((len(pairs), self.layout.n))
        for a, (i, j) in enumerate(pairs):
            D[a, self._amb(str(ep.name[i]))] = 1.0
            D[a, self._amb(str(ep.name[j]))] = -1.0
        return D

    def _search(
        self, D: np.ndarray, x: np.ndarray, P: np.ndarray, partial: bool = True
    ) -> tuple[tuple[np.ndarray, np.ndarray, float] | None, float]:
        """LAMBDA on the ambiguity combinations ``D x`` (rows ordered highest satellite first)
        with the ratio test; with ``partial`` and ``rtk.partial_ar`` the last rows left out one
        at a time while ``rtk.min_fix`` remain. Returns ``((D used, integers, ratio) or None,
        first ratio)``."""
        ro = self.ro
        first = np.nan
        k = D.shape[0]
        while k >= ro.min_fix:
            Dk = D[:k]
            try:
                res = lambda_ils(Dk @ x, Dk @ P @ Dk.T)
            except ValueError:
                return None, first
            if np.isnan(first):
                first = res.ratio
            if res.candidates.shape[0] >= 2 and res.ratio >= ro.min_ratio:
                return (Dk, res.candidates[0], float(res.ratio)), first
            if not (partial and ro.partial_ar):
                break
            k -= 1
        return None, first

    def _hold(self, D: np.ndarray, z: np.ndarray) -> None:
        """``rtk.fix_and_hold``: the float filter held to the fixed integers ``D x = z``."""
        if not self.ro.fix_and_hold:
            return
        self.x, self.P = kalman_update_nb(
            np.ascontiguousarray(self.x), np.ascontiguousarray(self.P),
            np.ascontiguousarray(D), np.ascontiguousarray(z - D @ self.x),
            np.eye(D.shape[0]) * HOLD_VAR_CYC2,
        )  # fmt: skip

    def _resolve_wide_lane(
        self, ep: _Epoch, pairs: list[tuple[int, int]]
    ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray] | None:
        """Wide-lane first (two frequencies): the double-differenced wide-lane ambiguities
        ``(N₁ − N₂)_i − (N₁ − N₂)_j`` of the first-frequency pairs whose satellites have both
        signals (their wavelength c/(f₁ − f₂), 86 cm for GPS L1/L2, makes them easy to fix)
        are searched and, when the ratio test passes, the float solution is conditioned on
        them; then the first-frequency pairs and the second-frequency pairs not determined by
        the wide-lane integers are searched on that conditioned solution. Both steps take all
        their ambiguities or none (a partial subset passes the ratio test too easily here);
        a fix of both returns the solution conditioned on all integers, the ratio of the
        second step and the integer combinations fixed (``D``, ``z``); otherwise None."""
        n2 = {str(ep.sat[i]): int(i) for i in np.flatnonzero(ep.freq == 1)}
        # the signals of the pairs: present this epoch and locked long enough
        lock_ok = {str(ep.name[i]) for p in pairs for i in p}
        wl_pairs: list[tuple[int, int, int, int]] = []
        for i, j in pairs:
            if ep.freq[i] != 0:
                continue
            si, sj = str(ep.sat[i]), str(ep.sat[j])
            i2, j2 = n2.get(si), n2.get(sj)
            if i2 is None or j2 is None:
                continue
            if str(ep.name[i2]) in lock_ok and str(ep.name[j2]) in lock_ok:
                wl_pairs.append((i, j, i2, j2))
        if len(wl_pairs) < self.ro.min_fix:
            return None
        Dw = np.zeros((len(wl_pairs), self.layout.n))
        for a, (i, j, i2, j2) in enumerate(wl_pairs):
            for idx, sign in ((i, 1.0), (j, -1.0), (i2, -1.0), (j2, 1.0)):
                Dw[a, self._amb(str(ep.name[idx]))] += sign
        found_w, _ = self._search(Dw, self.x, self.P, partial=False)
        if found_w is None:
            return None
        Dw_f, zw, _ = found_w
        x_w, P_w = _condition(self.x, self.P, Dw_f, zw)
        # satellites whose wide-lane is fixed against each first-frequency reference
        fixed_wl: dict[int, set[str]] = {}  # reference index -> satellites (itself included)
        for i, j, _i2, _j2 in wl_pairs[: Dw_f.shape[0]]:
            fixed_wl.setdefault(j, {str(ep.sat[j])}).add(str(ep.sat[i]))
        # with one reference per system, an L2 pair of two covered satellites of one system is
        # the L1 double difference minus the wide-lane one: determined already
        ref_sys = {str(ep.system[j]): sats for j, sats in fixed_wl.items()}
        rest = [
            (i, j)
            for i, j in pairs
            if ep.freq[i] == 0
            or not (
                str(ep.sat[i]) in ref_sys.get(str(ep.system[i]), ())
                and str(ep.sat[j]) in ref_sys.get(str(ep.system[j]), ())
            )
        ]
        D2 = self._dd_rows(ep, rest)
        found, _ = self._search(D2, x_w, P_w, partial=False)
        if found is None:
            return None
        D2_f, z2, r2 = found
        x_f, P_f = _condition(x_w, P_w, D2_f, z2)
        return x_f, P_f, float(r2), np.vstack([Dw_f, D2_f]), np.concatenate([zw, z2])


def _condition(
    x: np.ndarray, P: np.ndarray, D: np.ndarray, z: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The state and covariance conditioned on the integers ``D x = z``:
    ``x − P Dᵀ Q⁻¹ (D x − z)``, ``P − P Dᵀ Q⁻¹ D P`` with ``Q = D P Dᵀ``."""
    PD = P @ D.T
    G = np.linalg.solve(D @ PD, PD.T).T  # P Dᵀ Q⁻¹
    return x - G @ (D @ x - z), P - G @ PD.T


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


def run_rtk_files(
    rover_obs: str | Path,
    base_obs: str | Path,
    nav_paths: Sequence[str | Path],
    options: Options,
    base_llh_deg: Sequence[float] | None = None,
    base_ecef_m: Sequence[float] | None = None,
) -> RtkRun:
    """Read the rover and base RINEX observation files and the navigation file(s) and run
    :func:`run_rtk` (``options.filter.mode`` ``"dgps"`` or ``"rtk"``). The base position is
    ``base_llh_deg``/``base_ecef_m``, else ``options.gnss.base_position_llh``/``_ecef_m``, else
    the base header's APPROX POSITION (with a warning)."""
    from ..errors import InputFileError
    from ..gnss.differential import base_position, base_residuals, to_epochs
    from ..gnss.observables import build_observables, needed_codes, second_frequency
    from ..gnss.rinex.nav import read_nav
    from ..gnss.ubx import read_observations

    gopt = options.gnss
    if options.filter.mode not in ("dgps", "rtk"):
        raise ValueError(f"run_rtk_files: filter.mode is {options.filter.mode!r}, not dgps/rtk")
    if gopt.iono == "iono-free":
        from ..errors import ConfigError

        raise ConfigError('gnss.iono: "iono-free" is not for dgps/rtk (use "klobuchar" or "off")')
    dual = options.filter.mode == "rtk" and options.rtk.frequencies == "l1+l2"
    codes = needed_codes(gopt, phase=options.filter.mode == "rtk", second_frequency=dual)
    rover, rover_nav = read_observations(rover_obs, keep_codes=codes)
    base, base_nav = read_observations(base_obs, keep_codes=codes)
    if nav_paths:
        nav = read_nav(list(nav_paths))
    elif rover_nav is not None or base_nav is not None:  # a UBX log's own ephemerides
        nav = rover_nav if rover_nav is not None else base_nav
    else:
        raise InputFileError(
            rover_obs,
            "no navigation file given (only a u-blox UBX log with RXM-SFRBX ephemerides "
            "brings its own)",
        )
    if base_llh_deg is None and base_ecef_m is None:
        base_llh_deg, base_ecef_m = gopt.base_position_llh, gopt.base_position_ecef_m
    r_b, source, warn = base_position(base.header, base_llh_deg, base_ecef_m)
    warnings = [f"rover: {w}" for w in rover.warnings] + [f"base: {w}" for w in base.warnings]
    warnings += list(nav.warnings)
    if warn:
        warnings.append(warn)
    g_r = build_observables(rover, nav, gopt)
    g_b = build_observables(base, nav, gopt)
    if g_r.sat.size == 0:
        raise InputFileError(rover_obs, "no usable pseudoranges for the systems chosen")
    if g_b.sat.size == 0:
        raise InputFileError(base_obs, "no usable pseudoranges for the systems chosen")
    if options.filter.mode == "rtk" and (g_r.phase_cyc is None or g_b.phase_cyc is None):
        which = rover_obs if g_r.phase_cyc is None else base_obs
        raise InputFileError(which, "no carrier phase for the signals used: RTK needs it")
    ro = options.rtk
    rovers, bases = [g_r], [g_b]
    if dual:
        rovers.append(second_frequency(rover, g_r, gopt))
        bases.append(second_frequency(base, g_b, gopt))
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
            f"{base_obs} ({span(base.t_gps_s)}) has no epoch within rtk.max_age_s = "
            f"{ro.max_age_s:g} s of the rover {rover_obs} ({span(rover.t_gps_s)})"
        )
    for k_, c in g_r.skipped.items():
        warnings.append(f"rover skipped: {k_}: {c}")
    for k_, c in g_b.skipped.items():
        warnings.append(f"base skipped: {k_}: {c}")
    result = run_rtk(rovers, nav, base_e, age, r_b, options)
    return RtkRun(
        result=result,
        r_base_e=r_b,
        base_source=source,
        n_rover_epochs=rover.n_epochs,
        n_base_epochs=base.n_epochs,
        warnings=warnings,
    )
