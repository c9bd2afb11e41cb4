"""Double differences between a rover and a base: what the GNSS-only DGNSS/RTK filter
(:mod:`tightnav.fusion.rtk`) and the tightly coupled DGNSS/RTK model of the INS filter
(:mod:`tightnav.fusion.models.differential`) share.

- :func:`dd_epoch`: the common signals of one rover epoch with the base's O − C on that epoch
  (:func:`tightnav.gnss.differential.to_epochs`), corrected at a linearisation point
  (:class:`DdEpoch`);
- :class:`RoverSlips`: the rover's cycle-slip flags of the whole file (LLI, phase against
  Doppler, gaps — :func:`tightnav.gnss.differential.slip_flags`; with two frequencies the
  geometry-free combination), and :meth:`RoverSlips.reason`, the first detector that flags a
  signal at an epoch (the base's own flags included);
- :class:`References`: the reference signal per group (one system and one signal: highest
  elevation, kept while it stays usable and has not slipped), counting the changes;
- :func:`dd_rows`: the double-differenced code, carrier phase (minus ``λ(N_i − N_ref)`` of the
  between-receiver single-differenced ambiguity states ``AMB_<sat>_<signal>``, total values in
  cycles) and Doppler range-rate rows from the predicted ranges and range rates, with their
  covariance (``σ² g(el)`` per receiver summed, the reference's shared by a group's rows);
- :func:`amb_from_code`: a new ambiguity from phase minus code;
- :func:`phase_culprit`: the phase row beyond a gate (its satellite; the reference when every
  row of its group is off);
- :func:`ar_pairs` and :func:`resolve`: LAMBDA (:func:`tightnav.gnss.lambda_ils.lambda_ils`) on
  the double-differenced float ambiguities of the locked phase rows, the ratio test
  (``rtk.min_ratio``) and partial resolution (``rtk.partial_ar``: the lowest satellites left out
  one at a time while ``rtk.min_fix`` remain); a fix conditions the state on the integers,
  ``x − P Dᵀ Q⁻¹ (â − ǎ)``, ``P − P Dᵀ Q⁻¹ D P`` (:class:`Fix`, which also carries the
  fix-and-hold pseudo-measurements, :meth:`Fix.hold_rows`); with two frequencies
  :func:`resolve_wide_lane` first: the wide-lane double differences, then the first frequency
  given them, taken where the joint search agrees.

Units: SI (GPS s, m, m/s); ambiguities in cycles.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..constants import C_MPS
from ..gnss.differential import ReceiverGrid, geometry_free_slips, grid_observables, slip_flags
from ..gnss.lambda_ils import lambda_ils
from ..gnss.observables import GnssObservables, correct_epoch
from ..gnss.rinex.nav import NavData
from ..options import Options, RtkOptions
from .models.pseudorange import elevation_gain

__all__ = [
    "HOLD_VAR_CYC2",
    "KIND_CODE",
    "KIND_PHASE",
    "KIND_RATE",
    "PHASE_SYSTEMS",
    "DdEpoch",
    "DdRows",
    "Fix",
    "References",
    "RoverSlips",
    "amb_from_code",
    "ar_pairs",
    "dd_epoch",
    "dd_rows",
    "highest_refs",
    "phase_culprit",
    "resolve",
    "resolve_wide_lane",
]

#: variance (cycles²) of the pseudo-measurements that hold the ambiguities to a fix
HOLD_VAR_CYC2 = 1e-6
#: systems whose carrier phases are double-differenced (GLONASS FDMA: code only)
PHASE_SYSTEMS = ("G", "E", "C", "J")
#: row kinds of :func:`dd_rows` (the first column of its ``kinds``)
KIND_CODE, KIND_PHASE, KIND_RATE = 0, 1, 2


class DdEpoch:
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

    @property
    def has_phase(self) -> np.ndarray:
        """Signals with a carrier phase at both receivers."""
        return np.isfinite(self.phase_r) & np.isfinite(self.phase_b)


def dd_epoch(
    sigs: Sequence[GnssObservables],
    bases: Sequence[ReceiverGrid],
    nav: NavData,
    opt: Options,
    k: int,
    r_lin: np.ndarray,
    phase: bool,
) -> DdEpoch | None:
    """The common signals of rover epoch ``k`` (all frequencies of ``sigs``, the base grids
    ``bases`` on the rover's epochs), corrected at the antenna position ``r_lin`` (m, ECEF):
    elevation and C/N0 masks, the same signal at both receivers; carrier phase (``phase``)
    of :data:`PHASE_SYSTEMS` only, not where flagged with a half-cycle ambiguity (LLI bit 1)."""
    parts: list[dict[str, np.ndarray]] = []
    for f, (g, base) in enumerate(zip(sigs, bases, strict=True)):
        sl = g.rows(k)
        if sl.stop == sl.start:
            continue
        meas = correct_epoch(g, k, nav, r_lin, opt.gnss, apply_masks=False)
        sat = meas.sat
        bcol = base.column(sat)
        have_b = bcol >= 0
        bc = np.where(have_b, bcol, 0)
        lam = C_MPS / g.freq_hz[sl]
        ok = np.isfinite(meas.pseudorange_m) & have_b
        if base.code is not None:  # the same signal at both receivers
            ok &= base.code[k, bc] == g.code[sl]
        ok &= np.isfinite(np.where(have_b, base.code_m[k, bc], np.nan))
        ok &= meas.el_rad >= np.radians(opt.gnss.elevation_mask_deg)
        if opt.gnss.cn0_mask_dbhz > 0:
            ok &= ~(meas.cn0_dbhz < opt.gnss.cn0_mask_dbhz)
        if g.phase_cyc is not None and phase:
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
    return DdEpoch(
        c["sat"], c["system"], c["r"], c["v"], c["code_r"], c["phase_r"], c["rate_r"],
        c["code_b"], c["phase_b"], c["rate_b"], c["el_r"], c["el_b"], c["lam"], c["bcol"],
        c["freq"], c["grow"], c["code"],
    )  # fmt: skip


class RoverSlips:
    """The rover's cycle-slip flags per row of each frequency's observables (module
    docstring), computed once for the whole file with ``rtk.doppler_slip_cyc``,
    ``rtk.max_gap_s`` and, with two frequencies, ``rtk.gf_slip_m``."""

    def __init__(self, sigs: Sequence[GnssObservables], ro: RtkOptions) -> None:
        self.slip: list[np.ndarray] = []
        self.dop: list[np.ndarray] = []
        self.lli: list[np.ndarray] = []
        for g_ in sigs:
            n_ = g_.sat.size
            if g_.phase_cyc is None:
                for lst in (self.slip, self.dop, self.lli):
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
                g_.t_rx_gps_s, g["phase"], g["dop"], g["lli"], ro.doppler_slip_cyc,
                ro.max_gap_s, g["lam"],
            )  # fmt: skip
            self.slip.append(slip[ep, col])
            self.dop.append(by_dop[ep, col])
            self.lli.append((lli & 1).astype(bool))
        g0 = sigs[0]
        self.gf = np.zeros(g0.sat.size, bool)
        if len(sigs) == 2 and sigs[0].phase_cyc is not None and sigs[1].phase_cyc is not None:
            gf = (C_MPS / sigs[0].freq_hz) * sigs[0].phase_cyc - (C_MPS / sigs[1].freq_hz) * sigs[
                1
            ].phase_cyc
            _, g, ep, col = grid_observables(g0, {"gf": gf})
            gslip = geometry_free_slips(g0.t_rx_gps_s, g["gf"], ro.gf_slip_m, ro.max_gap_s)
            self.gf = gslip[ep, col]

    def reason(
        self, ep: DdEpoch, i: int, bases: Sequence[ReceiverGrid], k: int
    ) -> str | None:  # fmt: skip
        """The first detector flagging signal ``i`` of ``ep`` (rover epoch ``k``): ``lli``,
        ``geometry-free``, ``doppler``, ``gap`` (rover) or ``base``; None: no slip."""
        f, gr = int(ep.freq[i]), int(ep.grow[i])
        if self.lli[f][gr]:
            return "lli"
        if self.gf[gr]:
            return "geometry-free"
        if self.dop[f][gr]:
            return "doppler"
        if self.slip[f][gr]:
            return "gap"
        if bases[f].slip[k, ep.bcol[i]]:
            return "base"
        return None


class References:
    """The reference signal of each double-difference group, kept between epochs."""

    def __init__(self) -> None:
        self.refs: dict[str, str] = {}
        self.n_changes = 0

    def clear(self) -> None:
        """Forget the references (a restart)."""
        self.refs.clear()

    def choose(self, ep: DdEpoch, has_phase: np.ndarray, slipped: set[str]) -> dict[str, int]:
        """Reference signal (index into the epoch) per group (system and frequency) with ≥ 2
        signals: the previous one while it has a phase (when ≥ 2 do) and has not slipped,
        else the highest of the clean ones."""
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
                self.n_changes += 1
            self.refs[str(s)] = str(ep.name[best])
            out[str(s)] = best
        return out


def highest_refs(ep: DdEpoch) -> dict[str, int]:
    """The highest signal of each group with ≥ 2 signals (a reference for one epoch)."""
    refs = {}
    for s in np.unique(ep.group):
        idx = np.flatnonzero(ep.group == s)
        if idx.size >= 2:
            refs[str(s)] = int(idx[np.argmax(ep.el_r[idx])])
    return refs


@dataclass
class DdRows:
    """Double-differenced rows of one epoch (:func:`dd_rows`)."""

    val: np.ndarray  #: (m,) innovations, measured − predicted (m, m/s)
    u_dd: np.ndarray  #: (m, 3) ``u_i − u_ref`` of the lines of sight (antenna to satellite)
    H: np.ndarray  #: (m, n) only the ambiguity columns filled (``λ_i``, ``−λ_ref``)
    R: np.ndarray  #: (m, m)
    kinds: np.ndarray  #: (m, 3) kind (KIND_*), satellite and reference (indices into the epoch)

    @property
    def m(self) -> int:
        """Number of rows."""
        return int(self.val.size)


def dd_rows(
    ep: DdEpoch,
    rho: np.ndarray,
    u: np.ndarray,
    rate_pred: np.ndarray | None,
    refs: dict[str, int],
    has_phase: np.ndarray,
    use_code: np.ndarray,
    amb_index: dict[str, int] | None,
    x: np.ndarray,
    n: int,
    ro: RtkOptions,
    rule: str,
) -> DdRows:
    """Double-differenced rows of ``ep`` from the predicted ranges ``rho`` (m), lines of
    sight ``u`` (antenna to satellite) and range rates ``rate_pred`` (m/s; None: no Doppler
    rows) at the rover: single differences of O − C (rover minus base) differenced against
    each group's reference ``refs``; code where ``use_code``; phase where ``has_phase`` and
    ``amb_index`` (signal name -> state index of its ambiguity in ``x``; None: no phase rows)
    is given; variances ``σ² g(el)`` of each receiver summed (``rtk.code_sd_m``,
    ``phase_sd_m``, ``doppler_sd_mps``; ``rule`` the elevation weighting), the reference's
    shared by the rows of a group and kind. ``n``: the state size of ``H``."""
    gsum = elevation_gain(ep.el_r, rule) + elevation_gain(ep.el_b, rule)
    SD = np.stack(
        [
            (ep.code_r - rho) - ep.code_b,
            (ep.phase_r - rho) - ep.phase_b,
            (ep.rate_r - rate_pred) - ep.rate_b
            if rate_pred is not None
            else np.full(rho.shape, np.nan),
        ]
    )
    ok = np.isfinite(SD)
    ok[0] &= use_code
    ok[1] &= has_phase if amb_index is not None else False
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
    H = np.zeros((m, n))
    if m == 0:
        return DdRows(
            np.zeros(0), np.zeros((0, 3)), H, np.zeros((0, 0)), np.zeros((0, 3), dtype=np.int64)
        )
    val = SD[K, I] - SD[K, J]
    u_dd = u[I] - u[J]
    ph = np.flatnonzero(K == KIND_PHASE)
    if ph.size:
        assert amb_index is not None
        ai = np.array([amb_index[str(ep.name[i])] for i in I[ph]])
        aj = np.array([amb_index[str(ep.name[j])] for j in J[ph]])
        H[ph, ai] = ep.lam[I[ph]]
        H[ph, aj] = -ep.lam[J[ph]]
        val[ph] -= ep.lam[I[ph]] * x[ai] - ep.lam[J[ph]] * x[aj]
    sig2 = np.array([ro.code_sd_m, ro.phase_sd_m, ro.doppler_sd_mps])[K] ** 2
    var_i = sig2 * gsum[I]
    var_j = sig2 * gsum[J]
    key = K * 100000 + J
    R = np.where(key[:, None] == key[None, :], var_j[:, None], 0.0)
    R[np.diag_indices(m)] += var_i
    return DdRows(val, u_dd, H, R, np.stack([K, I, J], axis=1))


def amb_from_code(ep: DdEpoch, i: int) -> float:
    """Single-differenced ambiguity (cycles) of signal ``i`` from phase minus code."""
    return float(((ep.phase_r[i] - ep.code_r[i]) - (ep.phase_b[i] - ep.code_b[i])) / ep.lam[i])


def phase_culprit(ep: DdEpoch, z2: np.ndarray, kinds: np.ndarray, gate: float) -> int | None:
    """The signal (index into ``ep``) whose phase does not fit: ``z2`` the squared
    standardised residuals of the phase rows of ``kinds`` (in their order); the worst beyond
    ``gate`` names its satellite — or its reference when every row of that group is beyond;
    None when none is."""
    ph = np.flatnonzero(kinds[:, 0] == KIND_PHASE)
    if ph.size == 0:
        return None
    w = int(np.argmax(z2))
    if z2[w] <= gate:
        return None
    i, j = int(kinds[ph[w], 1]), int(kinds[ph[w], 2])
    same = ep.group[kinds[ph, 1]] == ep.group[i]
    if same.sum() >= 2 and np.all(z2[same] > gate):
        return j  # every row of the system is off: its reference slipped
    return i


def ar_pairs(
    ep: DdEpoch, kinds: np.ndarray, lock: dict[str, int], min_lock: int
) -> list[tuple[int, int]]:
    """The (signal, reference) pairs of the phase rows of ``kinds`` whose ambiguities have
    been tracked for ``min_lock`` epochs, highest first (partial resolution drops the last)."""
    pairs = [
        (int(i), int(j))
        for kd, i, j in kinds.tolist()
        if kd == KIND_PHASE
        and lock.get(str(ep.name[i]), 0) >= min_lock
        and lock.get(str(ep.name[j]), 0) >= min_lock
    ]
    pairs.sort(key=lambda p: -ep.el_r[p[0]])
    return pairs


@dataclass
class Fix:
    """An ambiguity resolution (:func:`resolve`)."""

    x: np.ndarray  #: state conditioned on the integers (the float state when none fixed)
    P: np.ndarray
    ratio: float  #: the ratio test statistic of the first search (NaN: none)
    n_fixed: int  #: double-differenced ambiguities fixed (0: float)
    D: np.ndarray | None = None  #: (k, n) the fixed double differences of the states
    a_float: np.ndarray | None = None  #: (k,) their float values (cycles)
    a_fixed: np.ndarray | None = None  #: (k,) the integers

    def hold_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fix-and-hold pseudo-measurements ``(H, dz, R)``: the fixed double differences with
        variance :data:`HOLD_VAR_CYC2`."""
        assert self.D is not None and self.a_fixed is not None and self.a_float is not None
        k = self.D.shape[0]
        return self.D, self.a_fixed - self.a_float, np.eye(k) * HOLD_VAR_CYC2


def resolve(
    x: np.ndarray, P: np.ndarray, cols: list[tuple[int, int]], ro: RtkOptions
) -> Fix | None:
    """LAMBDA on the double differences ``x[ci] − x[cj]`` of the state columns ``cols``
    (highest first), the ratio test ``rtk.min_ratio`` and, with ``rtk.partial_ar``, the last
    pairs left out one at a time while ``rtk.min_fix`` remain (module docstring); None when
    fewer than ``rtk.min_fix`` pairs or the search fails."""
    if len(cols) < ro.min_fix:
        return None
    n = x.size
    first_ratio = np.nan
    while len(cols) >= ro.min_fix:
        D = np.zeros((len(cols), n))
        for a, (ci, cj) in enumerate(cols):
            D[a, ci] = 1.0
            D[a, cj] = -1.0
        a_f = D @ x
        PD = P @ D.T
        Qa = D @ PD
        try:
            res = lambda_ils(a_f, Qa)
        except ValueError:
            return None
        if np.isnan(first_ratio):
            first_ratio = res.ratio
        if res.candidates.shape[0] >= 2 and res.ratio >= ro.min_ratio:
            G = np.linalg.solve(Qa, PD.T).T  # P Dᵀ Q⁻¹
            x_f = x - G @ (a_f - res.candidates[0])
            P_f = P - G @ PD.T
            return Fix(x_f, P_f, float(res.ratio), len(cols), D, a_f, res.candidates[0])
        if not ro.partial_ar:
            break
        cols = cols[:-1]
    return Fix(x, P, float(first_ratio), 0)


def _condition(
    x: np.ndarray, P: np.ndarray, D: np.ndarray, z: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The state and covariance conditioned on the integers ``D x = z``:
    ``x − P Dᵀ Q⁻¹ (D x − z)``, ``P − P Dᵀ Q⁻¹ D P`` with ``Q = D P Dᵀ``."""
    PD = P @ D.T
    G = np.linalg.solve(D @ PD, PD.T).T  # P Dᵀ Q⁻¹
    return x - G @ (D @ x - z), P - G @ PD.T


def _search_all(
    x: np.ndarray, P: np.ndarray, D: np.ndarray, ro: RtkOptions
) -> tuple[np.ndarray, float] | None:
    """LAMBDA on all the combinations ``D x`` at once (no partial resolution): the integers and
    the ratio when the ratio test passes, else None."""
    try:
        res = lambda_ils(D @ x, D @ P @ D.T)
    except ValueError:
        return None
    if res.candidates.shape[0] >= 2 and res.ratio >= ro.min_ratio:
        return res.candidates[0], float(res.ratio)
    return None


def resolve_wide_lane(
    x: np.ndarray,
    P: np.ndarray,
    ep: DdEpoch,
    pairs: list[tuple[int, int]],
    col: dict[str, int],
    ro: RtkOptions,
) -> Fix | None:
    """Wide-lane first (two frequencies, ``rtk.wide_lane``): the double-differenced wide-lane
    ambiguities ``(N₁ − N₂)_i − (N₁ − N₂)_j`` of the first-frequency pairs of ``pairs`` whose
    satellites have both signals (their wavelength c/(f₁ − f₂), 86 cm for GPS L1/L2, makes them
    easy to fix) are searched and, when the ratio test passes, the state is conditioned on
    them; then the first-frequency pairs and the second-frequency pairs the wide-lane integers
    do not determine are searched on that conditioned state. Both steps take all their
    ambiguities or none (a partial subset passes the ratio test too easily). The result is
    taken only where its integers are also the best of the joint search on every pair of
    ``pairs`` (whose ratio may fail): else None, and the caller's joint search
    (:func:`resolve`) decides. ``col``: the state column of each signal's ambiguity
    (``ep.name``). The :class:`Fix` carries every fixed combination (wide-lane and
    first-step rows) for fix-and-hold, and the ratio of the second step."""
    n = x.size

    def rows(combos: list[list[tuple[int, float]]]) -> np.ndarray:
        D = np.zeros((len(combos), n))
        for a, terms in enumerate(combos):
            for idx, sign in terms:
                D[a, col[str(ep.name[idx])]] += sign
        return D

    n2 = {str(ep.sat[i]): int(i) for i in np.flatnonzero(ep.freq == 1)}
    locked = {str(ep.name[i]) for p in pairs for i in p}
    wl: list[tuple[int, int, int, int]] = []
    for i, j in pairs:
        if ep.freq[i] != 0:
            continue
        i2, j2 = n2.get(str(ep.sat[i])), n2.get(str(ep.sat[j]))
        if i2 is None or j2 is None:
            continue
        if str(ep.name[i2]) in locked and str(ep.name[j2]) in locked:
            wl.append((i, j, i2, j2))
    if len(wl) < ro.min_fix:
        return None
    Dw = rows([[(i, 1.0), (j, -1.0), (i2, -1.0), (j2, 1.0)] for i, j, i2, j2 in wl])
    found_w = _search_all(x, P, Dw, ro)
    if found_w is None:
        return None
    zw = found_w[0]
    x_w, P_w = _condition(x, P, Dw, zw)
    # with one reference per system, a second-frequency pair of two satellites whose
    # wide-lanes are fixed against the same reference is the first-frequency double
    # difference minus the wide-lane one: determined already
    covered: dict[str, set[str]] = {}
    for i, j, _i2, _j2 in wl:
        covered.setdefault(str(ep.system[j]), {str(ep.sat[j])}).add(str(ep.sat[i]))
    rest = [
        (i, j)
        for i, j in pairs
        if ep.freq[i] == 0
        or not (
            str(ep.sat[i]) in covered.get(str(ep.system[i]), ())
            and str(ep.sat[j]) in covered.get(str(ep.system[j]), ())
        )
    ]
    D1 = rows([[(i, 1.0), (j, -1.0)] for i, j in rest])
    found = _search_all(x_w, P_w, D1, ro)
    if found is None:
        return None
    z1, ratio = found
    x_f, P_f = _condition(x_w, P_w, D1, z1)
    # the joint search on every pair must agree with the cascade's integers
    Dj = rows([[(i, 1.0), (j, -1.0)] for i, j in pairs])
    try:
        best = lambda_ils(Dj @ x, Dj @ P @ Dj.T).candidates[0]
    except (ValueError, IndexError):
        return None
    if not np.array_equal(np.round(Dj @ x_f), best):
        return None
    D = np.vstack([Dw, D1])
    return Fix(x_f, P_f, ratio, D.shape[0], D, D @ x, np.concatenate([zw, z1]))
