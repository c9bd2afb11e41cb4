"""Single point positioning: weighted least squares position, clock, velocity and clock drift.

All epochs are solved together (batched Gauss–Newton over padded (epoch, satellite) arrays), so a
file of a few hundred epochs takes milliseconds of numerical work.

State per epoch: ``[x, y, z, c·dt_G, c·dt_E, …]`` — one receiver clock per configured system
(QZSS shares the GPS clock when both are used: QZSS time is steered to GPS time, and a separate
clock would waste the few QZSS satellites on estimating it),
which is the same as one clock plus one inter-system bias per extra system (reported as
``isb_m[sys] = clock[sys] − clock[reference]``, the reference being the first configured system
seen in the epoch). A system without satellites in an epoch has its clock held by a unit
pseudo-observation of the normal matrix and does not count as an unknown.

Measurement variance (m²) of a pseudorange, after RTKLIB's error budget::

    σ² = σ_code² · g(el) [+ σ_eph²] + (0.5·I)² + (0.3 / (sin el + 0.1))² + σ_bias²

with ``g(el) = 1 + 1/sin²el`` for ``weighting="sin2"`` (RTKLIB's a² + b²/sin²el with a = b),
``g = 1/sin²el`` for ``"sin"`` (a σ/sin el noise), the seed's rule ``g(el) = 1/(2 sin el)``
below 30° and 1 above for ``weighting="seed"``, and
``g = 1`` for ``"equal"``; ``σ_eph`` from the broadcast URA/SISA (only with
``use_broadcast_accuracy``), I the ionospheric delay, and
``σ_bias`` = 0.3 m for code biases (GLONASS code variance × 1.5², as RTKLIB).

Fault detection and exclusion: after convergence the weighted residual sum of squares is tested
against χ²(1 − α, n − m); an epoch that fails has its satellites excluded one at a time (the
subset with the smallest residual sum wins) until the test passes or too few remain (an
exclusion keeps at least one degree of freedom). The satellite to exclude is found without a
re-solve per candidate: the largest w-test statistic ``w v² / (1 − p)`` of the full solution's
residuals (``p`` the leverage) is the candidate whose removal lowers the linearised residual
sum most (a rank-one downdate of the normal equations); the epoch is re-solved once without
it, and only when that re-solve fails (diverged, no degree of freedom left) are all the
candidates tried, one re-solve each.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..constants import C_MPS
from ..errors import ConfigError, InputFileError
from ..frames import C_e_enu, ecef_to_geodetic
from .observables import (
    GnssObservables,
    ObservableOptions,
    _enu_el_az,
    _los_components,
    atmospheric_delays,
    concat_observables,
    light_time_factor,
    line_of_sight,
    range_rate,
)
from .rinex.nav import NavData

WEIGHTINGS = ("sin2", "sin", "seed", "equal")

#: Systems whose receiver clock is that of another system when both are used.
SHARED_CLOCK = {"J": "G"}


def clock_systems(systems: tuple[str, ...]) -> tuple[str, ...]:
    """The systems that get a receiver-clock state of their own, in configured order."""
    return tuple(s for s in systems if SHARED_CLOCK.get(s) not in systems)


#: χ²(0.999, k) quantiles for k = 1…100 degrees of freedom (the default ``chi2_alpha`` = 1e-3),
#: the values of ``scipy.stats.chi2.ppf(0.999, k)``; a table keeps SciPy's import (≈ 0.5 s)
#: off the SPP path. Other α or more degrees of freedom fall back to SciPy.
_CHI2_ALPHA_TABLE = 1e-3
# fmt: off
_CHI2_TABLE = np.array([
    10.827566170662733, 13.815510557964274, 16.26623619623813, 18.46682695290317,
    20.515005652432873, 22.457744484825323, 24.321886347856854, 26.12448155837614,
    27.877164871256568, 29.58829844507442, 31.264133620239985, 32.90949040736021,
    34.52817897487089, 36.12327368039813, 37.69729821835383, 39.252354790768464,
    40.79021670690253, 42.31239633167996, 43.82019596451753, 45.31474661812586,
    46.797038041561315, 48.26794229083518, 49.7282324664315, 51.17859777737739,
    52.619655776172834, 54.05196238857664, 55.47602020574521, 56.892285393353625,
    58.301173489794905, 59.70306430442994, 61.098306081058126, 62.487219057088474,
    63.870098522344946, 65.24721746094244, 66.61882884370104, 67.98516762602424, 69.3464524962412,
    70.70288741150503, 72.0546629519878, 73.40195751899103, 74.74493839842374, 76.08376270770002,
    77.41857824131394, 78.74952422804303, 80.07673201081901, 81.40032565870999, 82.72042251912399,
    84.03713371722348, 85.35056460859305, 86.66081519040317, 87.96798047562868, 89.27215083430448,
    90.5734123052986, 91.8718468816601, 93.16753277222854, 94.46054464187807, 95.75095383248956,
    97.03882856650883, 98.32423413474163, 99.60723306984946, 100.8878853068583,
    102.16624833184879, 103.44237731987324, 104.71632526304057, 105.98814308961282,
    107.25787977487072, 108.52558244443486, 109.79129647066172, 111.05506556267146,
    112.31693185051572, 113.57693596394476, 114.83511710619328, 116.09151312316095,
    117.34616056833929, 118.59909476379528, 119.85034985750531, 121.09995887729859,
    122.34795378165676, 123.59436550758484, 124.83922401576478, 126.08255833316952,
    127.32439659331791, 128.56476607432293, 129.80369323488026, 131.04120374833502,
    132.27732253494605, 133.51207379246583, 134.7454810251423, 135.97756707124026,
    137.20835412917324, 138.437863782331, 139.66611702268335, 140.8931342732306,
    142.11893540936777, 143.34353977923126, 144.56696622308277, 145.7892330917839,
    147.01035826441762, 148.23035916510173, 149.44925277903886,
])
# fmt: on


def _chi2_limit(alpha: float, dof: np.ndarray) -> np.ndarray:
    """χ²(1 − α, dof) quantile per element (dof ≥ 1 expected; smaller values read as 1)."""
    k = np.maximum(np.asarray(dof), 1)
    if alpha == _CHI2_ALPHA_TABLE and (k.size == 0 or int(k.max()) <= _CHI2_TABLE.size):
        return _CHI2_TABLE[k - 1]
    from scipy.stats import chi2

    return chi2.ppf(1.0 - alpha, k)


#: Status of an epoch's solution.
STATUS_OK = "ok"
STATUS_FDE = "fde"  # passed after excluding satellites (at least one degree of freedom left)
#: as many satellites as unknowns: a position, but no redundancy for the residual test, so a
#: faulty measurement cannot be seen (counted as valid; left out of error tables by default)
STATUS_UNCHECKED = "unchecked"
STATUS_CHI2 = "chi2"  # failed the residual test (position kept but flagged)
STATUS_FEW = "few-sats"  # fewer satellites than unknowns
STATUS_GDOP = "gdop"  # geometry too weak
STATUS_DIVERGED = "diverged"


@dataclass(frozen=True)
class SppOptions:
    """Options of :func:`solve_spp`. Units in the names; elevation weighting by name."""

    observables: ObservableOptions = field(default_factory=ObservableOptions)
    weighting: str = "sin2"
    pseudorange_sd_m: float = 0.3
    doppler_sd_mps: float = 0.1
    code_bias_sd_m: float = 0.3
    #: add the broadcast URA/SISA² to the variances (RTKLIB does). Off by default: on the
    #: MatRTKLIB receiver data it raises the G+E+C+J horizontal RMS from 2.35 to 2.47 m (the
    #: conservative Galileo SISA down-weights Galileo, whose broadcast orbits are the best)
    use_broadcast_accuracy: bool = False
    fde: bool = True
    chi2_alpha: float = 1e-3
    max_exclusions: int = 3
    max_gdop: float = 30.0
    max_iterations: int = 10

    def __post_init__(self) -> None:
        if self.weighting not in WEIGHTINGS:
            raise ConfigError(
                f"weighting: {self.weighting!r} is not one of {', '.join(WEIGHTINGS)}"
            )
        if self.pseudorange_sd_m <= 0 or self.doppler_sd_mps <= 0:
            raise ConfigError("pseudorange_sd_m and doppler_sd_mps must be positive")


@dataclass
class SppResult:
    """SPP solution of every epoch (arrays of length E; NaN where no solution)."""

    t_rx_gps_s: np.ndarray  #: receiver time tags
    t_gps_s: np.ndarray  #: solution time = tag − receiver clock offset
    r_ea_e: np.ndarray  #: (E, 3) antenna position (m)
    v_ea_e: np.ndarray  #: (E, 3) antenna velocity (m/s), NaN without Doppler
    clock_m: np.ndarray  #: receiver clock c·dt of the reference system (m)
    clock_drift_mps: np.ndarray  #: c·d(dt)/dt (m/s)
    isb_m: dict[str, np.ndarray]  #: inter-system bias per extra system (m)
    sd_enu_m: np.ndarray  #: (E, 3) formal standard deviations east/north/up
    cov_enu_m2: np.ndarray  #: (E, 3, 3) formal covariance of the position, east/north/up
    sd_v_enu_mps: np.ndarray  #: (E, 3)
    gdop: np.ndarray
    pdop: np.ndarray
    hdop: np.ndarray
    vdop: np.ndarray
    num_sats: np.ndarray  #: satellites used
    chi2: np.ndarray  #: weighted residual sum of squares
    status: np.ndarray  #: per-epoch status string
    excluded: list[list[str]]  #: satellites excluded by FDE per epoch
    skipped: dict[str, int] = field(default_factory=dict)

    @property
    def valid(self) -> np.ndarray:
        """Epochs with a usable position (status ok, fde or unchecked)."""
        return np.isin(self.status, (STATUS_OK, STATUS_FDE, STATUS_UNCHECKED))


@dataclass
class _Batch:
    """Padded (B, S) arrays of the satellites of B epoch problems."""

    epoch: np.ndarray  # (B,) epoch index of each problem
    t: np.ndarray  # (B,)
    rs: np.ndarray  # (B, S, 3)
    vs: np.ndarray
    pr: np.ndarray  # pseudorange + c·dt_sv (m)
    rr: np.ndarray  # range rate from Doppler (m/s)
    sys: np.ndarray  # (B, S) system index, -1 padding
    sysl: np.ndarray  # (B, S) system letter
    freq: np.ndarray
    sv_var: np.ndarray
    sat: np.ndarray  # (B, S) ids
    valid: np.ndarray  # (B, S) bool
    pr_scale: np.ndarray  # (B, S) code-noise variance factor (iono-free combination)


def _make_batch(gobs: GnssObservables, systems: tuple[str, ...]) -> _Batch:
    E = gobs.n_epochs
    counts = np.diff(gobs.epoch_start)
    S = int(counts.max()) if E and counts.size else 0
    S = max(S, 1)
    ep = np.repeat(np.arange(E), counts)
    col = np.arange(gobs.sat.shape[0]) - gobs.epoch_start[ep]
    valid = np.zeros((E, S), dtype=bool)
    valid[ep, col] = True

    def pad(a: np.ndarray, fill: float | str) -> np.ndarray:
        out = np.full((E, S) + a.shape[1:], fill, dtype=a.dtype)
        out[ep, col] = a
        return out

    sys_index = np.full(gobs.sat.shape, -1, dtype=np.int64)
    clocks = clock_systems(systems)
    for s in systems:
        owner = s if s in clocks else SHARED_CLOCK[s]
        sys_index[gobs.system == s] = clocks.index(owner)
    valid[ep, col] &= sys_index >= 0
    return _Batch(
        epoch=np.arange(E),
        t=gobs.t_rx_gps_s.copy(),
        rs=pad(gobs.r_ej_e, 0.0),
        vs=pad(gobs.v_ej_e, 0.0),
        pr=pad(gobs.pseudorange_raw_m + C_MPS * gobs.dt_sv_s, np.nan),
        rr=pad(gobs.range_rate_mps, np.nan),
        sys=pad(sys_index, -1),
        sysl=pad(gobs.system.astype("U1"), ""),
        freq=pad(gobs.freq_hz, np.nan),
        sv_var=pad(gobs.sv_var_m2, 0.0),
        sat=pad(gobs.sat.astype("U3"), ""),
        valid=valid,
        pr_scale=pad(gobs.pr_noise_var_factor, 1.0),
    )


#: The fields of :class:`_Batch` that :func:`_wls` reads.
_WLS_FIELDS = ("t", "rs", "pr", "sys", "sysl", "freq", "sv_var", "valid", "pr_scale")


def _take(b: _Batch, rows: np.ndarray, fields: Sequence[str] | None = None) -> _Batch:
    """The problems ``rows`` of ``b``; with ``fields``, only those are copied (the others are
    left empty)."""
    keep = b.__dataclass_fields__ if fields is None else fields
    empty = np.zeros(0)
    return _Batch(
        **{k: getattr(b, k)[rows] if k in keep else empty for k in b.__dataclass_fields__}
    )


def _code_variance(
    el: np.ndarray, sysl: np.ndarray, iono: np.ndarray, sv_var: np.ndarray, opt: SppOptions
) -> np.ndarray:
    return _code_variance_f(el, np.where(sysl == "R", 1.5**2, 1.0), iono, sv_var, opt)


def _code_variance_f(
    el: np.ndarray, fact: np.ndarray, iono: np.ndarray, sv_var: np.ndarray, opt: SppOptions
) -> np.ndarray:
    """:func:`_code_variance` with the per-system factor (GLONASS 1.5², else 1) given."""
    sin_el = np.clip(np.sin(el), 0.05, 1.0)
    if opt.weighting == "sin2":
        g = 1.0 + 1.0 / sin_el**2
    elif opt.weighting == "sin":
        g = 1.0 / sin_el**2
    elif opt.weighting == "seed":
        g = np.where(el < np.radians(30.0), 1.0 / (2.0 * sin_el), 1.0)
    else:
        g = np.ones_like(el)
    return (
        fact * opt.pseudorange_sd_m**2 * g
        + sv_var
        + (0.5 * iono) ** 2
        + (0.3 / (sin_el + 0.1)) ** 2 * (opt.observables.tropo != "off")
        + opt.code_bias_sd_m**2
    )


@dataclass
class _Wls:
    x: np.ndarray  # (B, n)
    Q: np.ndarray  # (B, n, n) covariance (a-priori variances)
    v: np.ndarray  # (B, S) residuals (m)
    w: np.ndarray  # (B, S) weights (1/m²), 0 for unused
    used: np.ndarray  # (B, S)
    u: np.ndarray  # (B, S, 3) line of sight
    el: np.ndarray
    converged: np.ndarray
    nsys: np.ndarray  # (B,) systems present


def _geometry(
    x: np.ndarray,
    planes: tuple[np.ndarray, np.ndarray, np.ndarray],
    b: _Batch,
    nav: NavData,
    opt: SppOptions,
) -> tuple[np.ndarray, ...]:
    """Range, line of sight (3 components), elevation, ionosphere, troposphere (all (B, S))
    and the receivers' 'near the Earth' flag (B,) at the states ``x``; ``planes`` are the
    satellite x, y, z coordinates (B, S) each."""
    r = x[:, :3]
    rng, ux, uy, uz = _los_components(r, *planes)
    near = np.linalg.norm(r, axis=1) > 1e6
    L, lam, h = ecef_to_geodetic(r)
    el, az = _enu_el_az(C_e_enu(L, lam)[:, None, :, :], ux, uy, uz)
    el = np.where(near[:, None], el, np.pi / 2)
    iono, tropo = atmospheric_delays(
        nav,
        b.sysl,
        b.freq,
        b.t[:, None],
        L[:, None],
        lam[:, None],
        h[:, None],
        el,
        az,
        opt.observables,
    )
    return rng, ux, uy, uz, el, iono, tropo, near


def _wls(
    b: _Batch,
    x0: np.ndarray,
    nav: NavData,
    systems: tuple[str, ...],
    opt: SppOptions,
    template: np.ndarray | None = None,
) -> _Wls:
    """Batched iterative weighted least squares on the pseudoranges.

    ``template`` (B,), optional: problem ``i`` starts from the same state and sees the same
    satellites as problem ``template[i]`` (FDE trials of one epoch), so that the geometry and
    atmosphere of the first iteration are computed once per template and shared.
    """
    B, S = b.valid.shape
    nsys = len(systems)
    n = 3 + nsys
    x = x0.copy()
    mask_rad = np.radians(opt.observables.elevation_mask_deg)
    in_sys = b.sys[..., None] == np.arange(nsys)  # (B, S, nsys)
    in_sys_f = in_sys.astype(np.float64)
    sys0 = np.maximum(b.sys, 0)
    has_sys = b.sys >= 0
    fact = np.where(b.sysl == "R", 1.5**2, 1.0) * b.pr_scale
    candidate = b.valid & np.isfinite(b.pr)
    diag = np.arange(3, n)
    H = np.empty((B, S, n))
    H[..., 3:] = in_sys_f
    planes = (
        np.ascontiguousarray(b.rs[..., 0]),
        np.ascontiguousarray(b.rs[..., 1]),
        np.ascontiguousarray(b.rs[..., 2]),
    )
    converged = np.zeros(B, dtype=bool)
    eye = np.eye(n)
    for it in range(opt.max_iterations):
        if it == 0 and template is not None:
            reps, inv = np.unique(template, return_inverse=True)
            rep_planes = (planes[0][reps], planes[1][reps], planes[2][reps])
            g = _geometry(x[reps], rep_planes, _take(b, reps, _WLS_FIELDS), nav, opt)
            rng, ux, uy, uz, el, iono, tropo, near = (a[inv] for a in g)
        else:
            rng, ux, uy, uz, el, iono, tropo, near = _geometry(x, planes, b, nav, opt)
        used = candidate & ((el >= mask_rad) | ~near[:, None])
        # receiver clock of each satellite's system (0 for padding)
        clk = np.where(has_sys, np.take_along_axis(x[:, 3:], sys0, axis=1), 0.0)
        v = np.where(used, b.pr - iono - tropo - (rng + clk), 0.0)
        var = _code_variance_f(el, fact, iono, b.sv_var, opt)
        w = np.where(used, 1.0 / var, 0.0)
        H[..., 0] = -ux
        H[..., 1] = -uy
        H[..., 2] = -uz
        HwT = np.swapaxes(H * w[..., None], 1, 2)  # (B, n, S)
        N = HwT @ H
        rhs = (HwT @ v[..., None])[..., 0]
        # systems with satellites in use (a count by matrix product: exact, and fast)
        present = (used.astype(np.float64)[:, None, :] @ in_sys_f)[:, 0, :] > 0  # (B, nsys)
        # systems without satellites: hold their clock with a unit pseudo-observation
        N[:, diag, diag] += ~present
        ok = np.count_nonzero(used, axis=1) >= 3 + np.count_nonzero(present, axis=1)
        N[~ok] = eye
        rhs[~ok] = 0.0
        dx = np.linalg.solve(N, rhs[..., None])[..., 0]
        x = x + dx
        step = np.linalg.norm(dx[:, :3], axis=1) + np.abs(dx[:, 3:]).max(axis=1)
        converged = ok & (step < 1e-4)
        if np.all(converged | ~ok):
            break
    Q = np.linalg.inv(N)
    # residuals at the final state
    rng, ux, uy, uz = _los_components(x[:, :3], *planes)
    clk = np.where(has_sys, np.take_along_axis(x[:, 3:], sys0, axis=1), 0.0)
    v = np.where(used, b.pr - iono - tropo - (rng + clk), 0.0)
    return _Wls(
        x=x,
        Q=Q,
        v=v,
        w=w,
        used=used,
        u=np.stack([ux, uy, uz], axis=-1),
        el=el,
        converged=converged,
        nsys=np.count_nonzero(present, axis=1),
    )


def _chi2_test(sol: _Wls, alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    chi = np.sum(sol.w * sol.v**2, axis=1)
    dof = sol.used.sum(axis=1) - 3 - sol.nsys
    limit = np.where(dof > 0, _chi2_limit(alpha, dof), np.inf)
    return chi, dof, chi <= limit


def _wtest_candidate(sol: _Wls, epochs: np.ndarray, sys_idx: np.ndarray) -> np.ndarray:
    """The satellite (column) of each epoch whose exclusion lowers the χ² of the linearised
    solution most, −1 when none: the largest ``w v² / (1 − p)`` over the used satellites
    (Baarda's w-test statistic squared; ``p = w hᵀ Q h`` the leverage, ``h`` the row of the
    design matrix), which is the χ² a re-solve without the satellite drops by to first order
    (the rank-one downdate of the normal equations). Satellites with ``1 − p ≤ 1e-9`` (the
    only one of a system: no redundancy) are not candidates; ties go to the first column."""
    w, v, used = sol.w[epochs], sol.v[epochs], sol.used[epochs]
    nsys = sol.x.shape[1] - 3
    sys = sys_idx[epochs]
    h = np.concatenate(
        [-sol.u[epochs], (sys[..., None] == np.arange(nsys)).astype(np.float64)], axis=2
    )
    p = w * np.einsum("esi,eij,esj->es", h, sol.Q[epochs], h)
    red = 1.0 - p
    ok = used & (red > 1e-9)
    stat = np.where(ok, w * v * v / np.where(ok, red, 1.0), -np.inf)
    best = np.argmax(stat, axis=1)
    return np.where(np.isfinite(stat[np.arange(epochs.size), best]), best, -1)


def _exclusion_trials(
    b: _Batch,
    sol: _Wls,
    todo: np.ndarray,
    nav: NavData,
    systems: tuple[str, ...],
    opt: SppOptions,
) -> tuple[np.ndarray, ...]:
    """One re-solve per (epoch of ``todo``, used satellite), the best (smallest χ² of a
    converged trial with a degree of freedom) per epoch: ``(epochs, columns, trials, best
    trial index, χ², dof, passed)`` of the epochs with such a trial."""
    rows, cand = np.nonzero(sol.used[todo])
    sub = _take(b, todo[rows], _WLS_FIELDS)
    sub.valid = sub.valid & sol.used[todo[rows]]
    sub.valid[np.arange(rows.size), cand] = False
    # the trials of one epoch share their first-iteration geometry (rows is sorted)
    template = np.searchsorted(rows, rows, side="left")
    trial = _wls(sub, sol.x[todo[rows]], nav, systems, opt, template=template)
    tchi, tdof, tpass = _chi2_test(trial, opt.chi2_alpha)
    tchi = np.where(trial.converged & (tdof >= 1), tchi, np.inf)
    # best trial per epoch: smallest χ² (first one on ties; NaN wins, as np.argmin)
    key = np.where(np.isnan(tchi), -np.inf, tchi)
    order = np.lexsort((np.arange(rows.size), key, rows))
    head = np.ones(rows.size, dtype=bool)
    head[1:] = rows[order][1:] != rows[order][:-1]
    best = order[head]
    best = best[np.isfinite(tchi[best])]
    return todo[rows[best]], cand[best], trial, best, tchi, tdof, tpass


def _dops(u_enu: np.ndarray, used: np.ndarray) -> tuple[np.ndarray, ...]:
    """GDOP, PDOP, HDOP, VDOP from ENU lines of sight (B, S, 3) (single receiver clock)."""
    H = np.concatenate([-u_enu, np.ones(u_enu.shape[:2] + (1,))], axis=2) * used[..., None]
    N = np.swapaxes(H, 1, 2) @ H
    good = np.count_nonzero(used, axis=1) >= 4
    N[~good] = np.eye(4)
    Q = np.linalg.inv(N)
    d = np.diagonal(Q, axis1=1, axis2=2)
    nan = np.where(good, 1.0, np.nan)
    gdop = np.sqrt(np.abs(d.sum(axis=1))) * nan
    pdop = np.sqrt(np.abs(d[:, :3].sum(axis=1))) * nan
    hdop = np.sqrt(np.abs(d[:, :2].sum(axis=1))) * nan
    vdop = np.sqrt(np.abs(d[:, 2])) * nan
    return gdop, pdop, hdop, vdop


def solve_spp(
    gobs: GnssObservables,
    nav: NavData,
    options: SppOptions | None = None,
    r_approx_e: np.ndarray | None = None,
) -> SppResult:
    """Position, clock(s), velocity and clock drift of every epoch of ``gobs``.

    ``r_approx_e`` (3,) is the starting point of the iteration (the RINEX header position, say);
    without it the iteration starts at the Earth's centre as RTKLIB does.
    """
    opt = options or SppOptions()
    b = _make_batch(gobs, tuple(opt.observables.systems))
    if not opt.use_broadcast_accuracy:
        b.sv_var = np.zeros_like(b.sv_var)
    systems = clock_systems(tuple(opt.observables.systems))
    nsys = len(systems)
    E = b.valid.shape[0]
    x0 = np.zeros((E, 3 + nsys))
    if r_approx_e is not None and np.linalg.norm(r_approx_e) > 6.0e6:
        x0[:, :3] = r_approx_e
    sol = _wls(b, x0, nav, systems, opt)
    chi, dof, passed = _chi2_test(sol, opt.chi2_alpha)
    status = np.full(E, STATUS_OK, dtype="U10")
    excluded: list[list[str]] = [[] for _ in range(E)]

    if opt.fde:
        # an exclusion must leave at least one degree of freedom, or the test that accepts it
        # is empty (any wrong set of as many satellites as unknowns "passes")
        todo = np.nonzero(~passed & sol.converged & (dof > 1))[0]
        for _ in range(opt.max_exclusions):
            if todo.size == 0:
                break
            # the candidate of each epoch from the full solution's residuals (w-test), then
            # one re-solve without it; the epochs whose re-solve fails (diverged, no degree of
            # freedom) fall back to one trial per satellite
            cand_w = _wtest_candidate(sol, todo, b.sys)
            has = cand_w >= 0
            ep_w = todo[has]
            sel = np.empty((0,), dtype=np.int64)
            if ep_w.size:
                sub = _take(b, ep_w, _WLS_FIELDS)
                sub.valid = sub.valid & sol.used[ep_w]
                sub.valid[np.arange(ep_w.size), cand_w[has]] = False
                trial_w = _wls(sub, sol.x[ep_w], nav, systems, opt)
                tchi_w, tdof_w, tpass_w = _chi2_test(trial_w, opt.chi2_alpha)
                good_w = trial_w.converged & (tdof_w >= 1) & np.isfinite(tchi_w)
                sel = np.flatnonzero(good_w)
            rest = np.setdiff1d(todo, ep_w[sel])
            picks = []
            if sel.size:
                picks.append((ep_w[sel], cand_w[has][sel], trial_w, sel, tchi_w, tdof_w, tpass_w))
            if rest.size:
                picks.append(_exclusion_trials(b, sol, rest, nav, systems, opt))
            nxt = []
            for ep_sel, sat_sel, trial, best, tchi, tdof, tpass in picks:
                for e, c in zip(ep_sel.tolist(), sat_sel.tolist(), strict=True):
                    excluded[e].append(str(b.sat[e, c]))
                b.valid[ep_sel, sat_sel] = False
                for name in ("x", "Q", "v", "w", "used", "u", "el", "converged", "nsys"):
                    getattr(sol, name)[ep_sel] = getattr(trial, name)[best]
                chi[ep_sel], dof[ep_sel] = tchi[best], tdof[best]
                ok_sel = tpass[best]
                passed[ep_sel[ok_sel]] = True
                status[ep_sel[ok_sel]] = STATUS_FDE
                nxt.append(ep_sel[~ok_sel & (tdof[best] > 1)].astype(np.int64))
            todo = np.sort(np.concatenate(nxt)) if nxt else np.empty((0,), dtype=np.int64)

    status[~passed] = STATUS_CHI2
    status[passed & (dof == 0)] = STATUS_UNCHECKED
    nused = sol.used.sum(axis=1)
    r = sol.x[:, :3]
    L, lam, _ = ecef_to_geodetic(r)
    C = C_e_enu(L, lam)  # (E, 3, 3)
    u_enu = sol.u @ np.swapaxes(C, 1, 2)  # (E, S, 3)
    gdop, pdop, hdop, vdop = _dops(u_enu, sol.used)
    status[gdop > opt.max_gdop] = STATUS_GDOP
    status[~sol.converged] = STATUS_DIVERGED
    status[nused < 3 + np.maximum(sol.nsys, 1)] = STATUS_FEW
    good = np.isin(status, (STATUS_OK, STATUS_FDE, STATUS_CHI2, STATUS_UNCHECKED))

    Qenu = np.einsum("eij,ejk,elk->eil", C, sol.Q[:, :3, :3], C)
    sd_enu = np.sqrt(np.abs(np.diagonal(Qenu, axis1=1, axis2=2)))

    # reference clock: first configured system with satellites; ISBs relative to it
    onehot = (b.sys[..., None] == np.arange(nsys)) & sol.used[..., None]
    present = onehot.any(axis=1)  # (E, nsys)
    ref = np.argmax(present, axis=1)
    clk_ref = sol.x[np.arange(E), 3 + ref]
    isb = {
        s: np.where(present[:, j], sol.x[:, 3 + j] - clk_ref, np.nan)
        for j, s in enumerate(systems[1:], start=1)
    }

    v, drift, sd_v = _solve_velocity(b, sol, opt)
    nan = np.where(good, 1.0, np.nan)
    return SppResult(
        t_rx_gps_s=b.t,
        t_gps_s=b.t - clk_ref / C_MPS * np.where(good, 1.0, 0.0),
        r_ea_e=r * nan[:, None],
        v_ea_e=v * nan[:, None],
        clock_m=clk_ref * nan,
        clock_drift_mps=drift * nan,
        isb_m=isb,
        sd_enu_m=sd_enu * nan[:, None],
        cov_enu_m2=Qenu * nan[:, None, None],
        sd_v_enu_mps=sd_v * nan[:, None],
        gdop=gdop,
        pdop=pdop,
        hdop=hdop,
        vdop=vdop,
        num_sats=np.where(good, nused, 0),
        chi2=chi,
        status=status,
        excluded=excluded,
        skipped=dict(gobs.skipped),
    )


def _solve_velocity(
    b: _Batch, sol: _Wls, opt: SppOptions
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity and clock drift from the Doppler range rates (linear weighted LS, with a
    χ² test that drops the worst standardised residual until it passes)."""
    E = b.valid.shape[0]
    r = sol.x[:, :3]
    los = line_of_sight(r[:, None, :], b.rs, b.vs)
    use = sol.used & np.isfinite(b.rr)
    sin_el = np.clip(np.sin(sol.el), 0.05, 1.0)
    var = opt.doppler_sd_mps**2 * (1.0 + 1.0 / sin_el**2) / 2.0
    # range rate = k·(u·C(v_j + Ω r_j) − u·(v_a + Ω r_a)) + drift, k the light-time factor
    k = light_time_factor(los)
    H = np.concatenate([-los.u_as_e * k[..., None], np.ones((E, b.valid.shape[1], 1))], axis=2)
    rr0 = range_rate(los, r[:, None, :], np.zeros_like(b.rs))  # without receiver velocity
    v = np.zeros((E, 3))
    drift = np.zeros(E)
    Q = np.tile(np.eye(4), (E, 1, 1))
    for _ in range(opt.max_exclusions + 1):
        w = np.where(use, 1.0 / var, 0.0)
        HwT = np.swapaxes(H * w[..., None], 1, 2)
        N = HwT @ H
        ok = np.count_nonzero(use, axis=1) >= 4
        N[~ok] = np.eye(4)
        y = np.where(use, b.rr - rr0, 0.0)
        rhs = (HwT @ y[..., None])[..., 0]
        xv = np.linalg.solve(N, rhs[..., None])[..., 0]
        Q = np.linalg.inv(N)
        res = np.where(use, y - (H @ xv[..., None])[..., 0], 0.0)
        chi = np.sum(w * res**2, axis=1)
        dof = np.count_nonzero(use, axis=1) - 4
        limit = np.where(dof > 0, _chi2_limit(opt.chi2_alpha, dof), np.inf)
        v = np.where(ok[:, None], xv[:, :3], np.nan)
        drift = np.where(ok, xv[:, 3], np.nan)
        bad = (chi > limit) & (dof > 1)
        if not opt.fde or not bad.any():
            break
        # drop the largest standardised residual in failing epochs
        std = np.abs(res) * np.sqrt(w)
        worst = np.argmax(np.where(use, std, -1.0), axis=1)
        use[np.nonzero(bad)[0], worst[bad]] = False
    L, lam, _ = ecef_to_geodetic(r)
    C = C_e_enu(L, lam)
    Qenu = np.einsum("eij,ejk,elk->eil", C, Q[:, :3, :3], C)
    sd = np.sqrt(np.abs(np.diagonal(Qenu, axis1=1, axis2=2)))
    return v, drift, sd


#: Epochs per :func:`solve_spp` call in :func:`solve_spp_chunked`.
SPP_CHUNK_EPOCHS = 120


def solve_spp_chunked(
    gobs: GnssObservables,
    nav: NavData,
    options: SppOptions,
    chunk_epochs: int = SPP_CHUNK_EPOCHS,
    r_approx_e: np.ndarray | None = None,
) -> SppResult:
    """:func:`solve_spp` on ``chunk_epochs`` epochs at a time: the same per-epoch solutions,
    with the batch memory of one chunk (~50 kB per epoch: 180 MiB for one hour of 1 Hz in one
    call), concatenated."""
    E = gobs.n_epochs
    if E <= chunk_epochs:
        return solve_spp(gobs, nav, options, r_approx_e)
    parts = [
        solve_spp(gobs.epochs(k, min(k + chunk_epochs, E)), nav, options, r_approx_e)
        for k in range(0, E, chunk_epochs)
    ]
    return concat_spp(parts, dict(gobs.skipped))


def concat_spp(parts: Sequence[SppResult], skipped: dict[str, int]) -> SppResult:
    """The results of consecutive epochs (``parts`` in epoch order) as one, with the
    ``skipped`` counts of the whole (every part carries only its own)."""
    kw: dict[str, object] = {}
    for name in SppResult.__dataclass_fields__:
        vals = [getattr(p, name) for p in parts]
        if name == "isb_m":
            kw[name] = {s: np.concatenate([v[s] for v in vals]) for s in vals[0]}
        elif name == "excluded":
            kw[name] = [e for v in vals for e in v]
        elif name == "skipped":
            kw[name] = dict(skipped)
        else:
            kw[name] = np.concatenate(vals)
    return SppResult(**kw)  # type: ignore[arg-type]


class _SppStream:
    """:func:`solve_spp_chunked` over observables that come chunk by chunk (:meth:`add`):
    solved in the same groups of ``chunk_epochs`` epochs, counted from the first epoch of the
    file, so the solutions are those of the whole file's observables solved at once."""

    def __init__(
        self,
        nav: NavData,
        options: SppOptions,
        r_approx_e: np.ndarray | None,
        chunk_epochs: int = SPP_CHUNK_EPOCHS,
    ) -> None:
        self.nav, self.options, self.r_approx_e = nav, options, r_approx_e
        self.chunk_epochs = chunk_epochs
        self._pending: list[GnssObservables] = []
        self._n_pending = 0
        self._parts: list[SppResult] = []

    def _solve(self, g: GnssObservables) -> None:
        opt, r0 = self.options, self.r_approx_e
        self._parts.append(solve_spp_chunked(g, self.nav, opt, self.chunk_epochs, r0))

    def add(self, g: GnssObservables) -> None:
        """Solve what ``g`` completes of the groups of epochs; keep the rest for later."""
        self._pending.append(g)
        self._n_pending += g.n_epochs
        if self._n_pending < self.chunk_epochs:
            return
        both = concat_observables(self._pending)
        k = self._n_pending // self.chunk_epochs * self.chunk_epochs
        self._solve(both.epochs(0, k))
        rest = both.epochs(k, self._n_pending)
        self._pending = [replace(rest, **_copied(rest))] if rest.n_epochs else []
        self._n_pending = rest.n_epochs

    def finish(self, skipped: dict[str, int]) -> SppResult:
        """The solutions of every epoch added, with the file's ``skipped`` counts."""
        if self._pending:
            self._solve(concat_observables(self._pending))
        self._pending = []
        return concat_spp(self._parts, skipped)


def _copied(g: GnssObservables) -> dict[str, np.ndarray]:
    """The arrays of ``g`` copied (views of a larger chunk would hold all of it)."""
    return {
        n: getattr(g, n).copy()
        for n in g.__dataclass_fields__
        if isinstance(getattr(g, n), np.ndarray)
    }


def fixable_epochs(gobs: GnssObservables) -> np.ndarray:
    """The epochs (E,) with satellites enough for a fix of position and clock (4 or more)."""
    return np.diff(gobs.epoch_start) >= 4


@dataclass
class SppRun:
    """SPP of a pair of files: the result and what was read or skipped on the way."""

    #: the solutions; None when the files were only read (``run_spp_files(solve=False)``)
    result: SppResult | None
    obs_path: str
    nav_paths: list[str]
    n_epochs_read: int
    warnings: list[str]
    observables: GnssObservables | None = None  #: what was solved (for a filter run after)
    nav: NavData | None = None

    def summary(self) -> str:
        """A few lines for the terminal: epochs, solutions by status (or, read without
        solving, the epochs with measurements), what was skipped."""
        res = self.result
        lines = [f"{self.obs_path}: {self.n_epochs_read} epochs read"]
        if res is None:
            g = self.observables
            assert g is not None  # read without solving: the observables are kept
            n_any = int(np.count_nonzero(np.diff(g.epoch_start)))
            lines.append(
                f"  measurements: {n_any} epochs with satellites, "
                f"{int(np.count_nonzero(fixable_epochs(g)))} with 4 or more (SPP not solved per "
                "epoch: only where the filter needs a fix)"
            )
            skipped = g.skipped
        else:
            st, counts = np.unique(res.status, return_counts=True)
            lines.append(
                "  solutions: "
                + ", ".join(f"{s} {c}" for s, c in zip(st, counts, strict=True))
                + f" (valid {int(res.valid.sum())} of {res.status.size})"
            )
            n_ex = sum(len(e) for e in res.excluded)
            if n_ex:
                lines.append(f"  FDE excluded {n_ex} satellite measurements")
            skipped = res.skipped
        for reason, n in skipped.items():
            lines.append(f"  skipped: {reason}: {n}")
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)


#: Why an observation file needs a navigation file beside it.
_NO_OWN_NAV = " (only a u-blox UBX log with RXM-SFRBX ephemerides brings its own)"


def run_spp_files(
    obs_path: str | Path,
    nav_paths: Sequence[str | Path],
    options: SppOptions | None = None,
    *,
    keep_observables: bool = True,
    solve: bool = True,
) -> SppRun:
    """Read a RINEX observation file and navigation file(s) and solve SPP for every epoch
    (with ``solve`` false only read them: ``SppRun.result`` is None and the observables are
    kept — a tightly coupled run solves SPP only where it needs a fix).

    ``obs_path`` may also be a u-blox UBX log (:func:`tightnav.gnss.ubx.is_ubx_file`): its
    RXM-RAWX observations are used, with the ephemerides of its RXM-SFRBX frames when no
    navigation file is given.

    A long RINEX file is read, turned into observables and solved in chunks of epochs
    (:class:`~tightnav.gnss.rinex.obs.ObsStream`): what is held grows with the file only by
    the per-epoch results and, with ``keep_observables`` (``SppRun.observables``, for a
    filter run after), the observables' rows.
    """
    from .observables import ObservablesBuilder, needed_codes
    from .rinex.nav import read_nav
    from .rinex.obs import ObsStream
    from .ubx import is_ubx_file, read_observations

    opt = options or SppOptions()
    keep_observables = keep_observables or not solve  # read only: for a filter after
    codes = needed_codes(opt.observables)
    stream = None
    if is_ubx_file(obs_path):
        obs, own_nav = read_observations(obs_path, keep_codes=codes)
        chunks = iter([obs])
        del obs
    else:
        stream = ObsStream(obs_path, keep_codes=codes)
        chunks, own_nav = iter(stream), None
    try:
        held = [next(chunks)]  # the header (and a small file) read before the navigation
        if nav_paths:
            nav = read_nav(list(nav_paths))
        elif own_nav is not None:  # a UBX log's own ephemerides
            nav = own_nav
        else:
            raise InputFileError(obs_path, f"no navigation file given{_NO_OWN_NAV}")
        header = held[0].header
        builder = ObservablesBuilder(nav, opt.observables)
        solver = _SppStream(nav, opt, header.approx_position_m)
        kept: list[GnssObservables] = []
        n_epochs = 0
        while True:
            obs = held.pop() if held else next(chunks, None)
            if obs is None:
                break
            n_epochs += obs.n_epochs
            warnings = obs.warnings
            g = builder.add(obs)
            del obs  # the chunk's observations are no longer needed
            if solve:
                solver.add(g)
            if keep_observables:
                kept.append(g)
            del g
    finally:
        if stream is not None:
            stream.close()
    if opt.observables.iono == "iono-free" and builder.n_rows == 0:
        why = "; ".join(k for k in builder.skipped if "second-frequency" in k) or "no pseudoranges"
        raise InputFileError(
            obs_path,
            f"iono-free needs two frequencies per satellite and none has them ({why}); "
            "use the Klobuchar model for single-frequency data",
        )
    res = solver.finish(builder.skipped) if solve else None
    if stream is not None:
        warnings = stream.warnings
    return SppRun(
        result=res,
        obs_path=str(obs_path),
        nav_paths=[str(p) for p in nav_paths],
        n_epochs_read=n_epochs,
        warnings=[*warnings, *nav.warnings],
        observables=builder.join(kept, consume=True) if keep_observables else None,
        nav=nav,
    )
