"""GNSS measurement simulator: pseudorange, carrier phase, Doppler and C/N0 from a real broadcast
navigation file and a receiver trajectory, written as RINEX 3 observation files.

Time model (what the receiver clock does to the time tags)
    The epochs are tagged at the given times ``t_gps_s`` — these are **receiver clock** readings
    (round numbers, as a real receiver writes them). The receiver clock is ahead of GPS time by
    ``dt_rx``, so the true GPS time of reception is ``t_true = t_gps_s − dt_rx``. A signal
    transmitted at true time ``t_tx`` by a satellite whose clock reads ``t_tx + dt_sv`` gives the
    pseudorange ``P = c·(t_tag − (t_tx + dt_sv))``, i.e.::

        P = ρ + c·(dt_rx − dt_sv) + I + T + ε            (dt_sv = dt_sv_s − tgd_s: L1/E1/B1I)

    which is what :func:`tightnav.gnss.observables.build_observables` inverts: its transmit time
    ``t_tag − P/c − dt_sv`` is then the exact ``t_tx`` (the receiver clock cancels), and SPP's
    clock estimate is ``c·dt_rx`` and its solution time ``t_tag − dt_rx = t_true``.
    The trajectory samples ``r_ea_e[k], v_ea_e[k]`` are taken at GPS time ``t_gps_s[k]``; the
    antenna position at the true reception time is extrapolated to first order
    (``r − v·dt_rx``; the error ½·|a|·dt_rx² is 5 µm for 1 ms and 10 m/s²) and returned as
    :attr:`SimulatedGnss.r_ea_e`, the truth to compare an SPP solution with.

Geometry
    For every epoch and satellite the light time τ is iterated to 1e-12 s with the exact Sagnac
    form: the satellite state at ``t_true − τ`` (broadcast ephemeris, ECEF of the transmit time)
    is rotated about z by ω_ie·τ into the ECEF frame of reception (Groves (8.36)) and
    τ = (ρ + I + T)/c. The range rate is Groves (8.45) with the light-time factor
    (:func:`tightnav.gnss.corrections.range_rate_sagnac`, ``light_time=True``)::

        D = −(ρ̇ + c·(ddt_rx − ddt_sv))/λ + ε_D

    Ionosphere (Klobuchar, with BeiDou's own coefficients when present) and troposphere
    (Saastamoinen, Niell mapping) are the package's own models
    (:func:`tightnav.gnss.observables.atmospheric_delays`), so that a receiver applying the same
    corrections removes them exactly. Carrier phase (cycles) is
    ``(ρ + c·(dt_rx − dt_sv_s) − I + T)/λ + N + ε_Φ`` (satellite clock without the code group
    delay; N an integer per continuous tracking arc).

Receiver clock
    Two-state model (bias b, drift d, in seconds and s/s) driven by white noise with the
    phase and frequency PSDs S_φ (m²/s) and S_f (m²/s³) — the seed's and Groves'
    ``clock_phase_PSD`` / ``clock_freq_PSD``. Defaults: a typical TCXO, from the Allan-variance
    coefficients h₀ ≈ 2e-19 s, h₋₂ ≈ 2e-20 /s: S_φ ≈ c²h₀/2 ≈ 0.01 m²/s,
    S_f ≈ 2π²c²h₋₂ ≈ 0.04 m²/s³. Discretised exactly::

        Φ = [[1, τ], [0, 1]],   Q = [[S_φ τ + S_f τ³/3, S_f τ²/2], [S_f τ²/2, S_f τ]] / c²

    Millisecond jumps (receiver clock steering) are added to the bias at given times, or
    automatically whenever |b| exceeds a threshold: the pseudoranges jump by c·(jump), the
    Doppler does not, the carrier phase does or not (``phase_follows_clock_jumps``).

Noise
    Pseudorange noise σ(el) = σ₀·g(el) with ``noise_elevation_model``: ``'sin'`` g = 1/sin el
    (default), ``'rtklib'`` g = √(1 + 1/sin² el) (RTKLIB's a = b model), ``'none'`` g = 1; the
    same g scales the Doppler noise (σ_D in m/s) and the carrier-phase noise (cycles).
    C/N0 = C/N0_horizon + (C/N0_zenith − C/N0_horizon)·sin el + N(0, σ_cn0²).

Second frequency (``second_frequency``)
    GPS L2, QZSS L2, Galileo E5b, GLONASS G2 (:data:`SIGNAL_CODES2`): pseudorange with the
    ionosphere scaled by γ = (f₁/f₂)² and the group delay γ·TGD, and — with carrier phase —
    its own carrier phase ``(ρ + c·(dt_rx − dt_sv_s) − γ·I + T)/λ₂ + N₂ + ε`` (an own integer
    ambiguity per arc, the phase advanced by the ionosphere), Doppler and C/N0.

Faults
    Outliers: biases (m) on chosen satellites and time windows, and/or a random fraction of all
    pseudoranges with a random sign and a magnitude uniform in a range. Outages: time windows in
    which no satellite (``n_visible = 0``) or only the ``n_visible`` highest satellites are
    tracked; the epochs are still written (with 0 satellites) and carrier phase restarts with
    a new ambiguity and the loss-of-lock indicator set.
    Cycle slips: integer jumps of the carrier phase of one satellite and frequency from a given
    time on (:class:`Slip`; flagged with LLI bit 0 or not), and/or random slips at
    ``slip_rate_per_s`` per tracked satellite and frequency; the slips applied are listed in
    :attr:`SimulatedGnss.slip_log` and contained in :attr:`SimulatedGnss.ambiguity_cycles`.

Everything random is drawn from one ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..constants import (
    C_MPS,
    F_B1I_HZ,
    F_G1_BASE_HZ,
    F_G1_STEP_HZ,
    F_L1_HZ,
)
from ..errors import ConfigError
from ..gnss import corrections, ephemeris
from ..gnss.observables import (
    ObservableOptions,
    atmospheric_delays,
    code_frequency_hz,
    elevation_azimuth_from_los,
)
from ..gnss.rinex.nav import NavData
from ..gnss.rinex.obs_writer import ObsFileInfo, ssi_from_cn0, write_rinex3_obs

__all__ = [
    "BASE_CLOCK",
    "GnssSimConfig",
    "Outage",
    "Outlier",
    "SimulatedGnss",
    "Slip",
    "base_config",
    "simulate_clock",
    "simulate_gnss",
    "write_rinex",
]

#: RINEX 3 codes written per system: pseudorange, carrier phase, Doppler, signal strength.
SIGNAL_CODES: dict[str, tuple[str, str, str, str]] = {
    "G": ("C1C", "L1C", "D1C", "S1C"),
    "E": ("C1C", "L1C", "D1C", "S1C"),
    "J": ("C1C", "L1C", "D1C", "S1C"),
    "R": ("C1C", "L1C", "D1C", "S1C"),
    "C": ("C2I", "L2I", "D2I", "S2I"),
}
#: Second-frequency pseudorange code per system (``second_frequency``): GPS L2 P(Y), QZSS L2C,
#: Galileo E5b (the pair of the I/NAV clock), GLONASS G2 C/A; BeiDou has none here (its B2I
#: group delay TGD2 is not carried by the simulation).
SIGNAL_CODES2: dict[str, str] = {"G": "C2W", "J": "C2L", "E": "C7Q", "R": "C2C"}
NOISE_MODELS = ("sin", "rtklib", "none")
_MAX_ROWS = 150_000  # (epoch, satellite) rows processed at once (bounds memory)
_TAU_TOL_S = 1e-12


@dataclass(frozen=True)
class Outlier:
    """A pseudorange bias ``bias_m`` on ``sat`` for tags in [t_start_gps_s, t_end_gps_s]."""

    sat: str
    t_start_gps_s: float
    t_end_gps_s: float
    bias_m: float


@dataclass(frozen=True)
class Outage:
    """Tracking outage for tags in [t_start_gps_s, t_end_gps_s]: no satellite at all
    (``n_visible = 0``) or only the ``n_visible`` highest ones ("all but N")."""

    t_start_gps_s: float
    t_end_gps_s: float
    n_visible: int = 0


@dataclass(frozen=True)
class Slip:
    """A cycle slip: the carrier phase of ``sat`` on frequency ``band`` (1 or 2) jumps by the
    integer ``cycles`` from the first tracked epoch at or after ``t_gps_s`` on; ``flagged``:
    with the loss-of-lock indicator (LLI bit 0) set at that epoch."""

    sat: str
    t_gps_s: float
    cycles: int
    flagged: bool = True
    band: int = 1


def _as_slip(x: Slip | Sequence) -> Slip:
    if isinstance(x, Slip):
        return x
    sat, t, n, *rest = x
    flagged = bool(rest[0]) if rest else True
    band = int(rest[1]) if len(rest) > 1 else 1
    return Slip(str(sat), float(t), int(n), flagged, band)


def _as_outlier(x: Outlier | Sequence) -> Outlier:
    if isinstance(x, Outlier):
        return x
    sat, a, b, bias = x
    return Outlier(str(sat), float(a), float(b), float(bias))


def _as_outage(x: Outage | Sequence) -> Outage:
    if isinstance(x, Outage):
        return x
    a, b, n = x
    return Outage(float(a), float(b), int(n))


@dataclass(frozen=True)
class GnssSimConfig:
    """Options of :func:`simulate_gnss` (units in the names; see the module docstring).

    Outliers may be given as :class:`Outlier` or as tuples ``(sat, t_start, t_end, bias_m)``,
    outages as :class:`Outage` or ``(t_start, t_end, n_visible)``; clock jumps as
    ``(t_gps_s, jump_s)`` pairs, applied from the first tag at or after ``t_gps_s``.
    """

    systems: tuple[str, ...] = ("G", "E")
    elevation_mask_deg: float = 10.0
    pseudorange_sd_m: float = 0.5
    doppler_sd_mps: float = 0.05
    carrier_phase: bool = True
    carrier_phase_sd_cycles: float = 0.01
    noise_elevation_model: str = "sin"
    cn0_zenith_dbhz: float = 50.0
    cn0_horizon_dbhz: float = 35.0
    cn0_sd_dbhz: float = 1.0
    clock_bias_s: float = 1e-4
    clock_drift_sps: float = 5e-8
    clock_phase_psd_m2ps: float = 0.01
    clock_freq_psd_m2ps3: float = 0.04
    clock_jumps: tuple[tuple[float, float], ...] = ()
    clock_jump_threshold_s: float | None = None
    clock_jump_s: float = 1e-3
    phase_follows_clock_jumps: bool = True
    isb_m: Mapping[str, float] = field(default_factory=dict)
    iono: str = "klobuchar"
    tropo: str = "saastamoinen"
    tropo_mapping: str = "niell"
    outliers: tuple[Outlier, ...] = ()
    outlier_fraction: float = 0.0
    outlier_range_m: tuple[float, float] = (20.0, 100.0)
    outages: tuple[Outage, ...] = ()
    #: cycle slips (:class:`Slip` or ``(sat, t_gps_s, cycles[, flagged[, band]])``)
    slips: tuple[Slip, ...] = ()
    #: random cycle slips per tracked satellite, frequency and second
    slip_rate_per_s: float = 0.0
    #: share of the random slips flagged with LLI bit 0
    slip_flagged_fraction: float = 0.5
    #: random slips are ±1 … this many cycles
    slip_max_cycles: int = 10
    seed: int = 0
    #: also the second frequency (:data:`SIGNAL_CODES2`; pseudorange with its own noise, the
    #: ionosphere scaled by (f1/f2)², the group delay γ·TGD, outliers on the first only; with
    #: ``carrier_phase`` its carrier phase, Doppler and C/N0 too)
    second_frequency: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "systems", tuple(self.systems))
        object.__setattr__(self, "outliers", tuple(_as_outlier(x) for x in self.outliers))
        object.__setattr__(self, "outages", tuple(_as_outage(x) for x in self.outages))
        object.__setattr__(self, "slips", tuple(_as_slip(x) for x in self.slips))
        object.__setattr__(
            self, "clock_jumps", tuple((float(a), float(b)) for a, b in self.clock_jumps)
        )
        for s in self.systems:
            if s not in SIGNAL_CODES:
                raise ConfigError(f"systems: unknown GNSS system {s!r} (use G, E, C, J, R)")
        if self.noise_elevation_model not in NOISE_MODELS:
            raise ConfigError(
                f"noise_elevation_model: {self.noise_elevation_model!r} is not one of "
                + ", ".join(NOISE_MODELS)
            )
        if self.iono not in ("klobuchar", "off"):
            raise ConfigError(f"iono: {self.iono!r} is not one of klobuchar, off")
        if self.tropo not in ("saastamoinen", "off"):
            raise ConfigError(f"tropo: {self.tropo!r} is not one of saastamoinen, off")
        if not 0.0 <= self.elevation_mask_deg < 90.0:
            raise ConfigError(f"elevation_mask_deg {self.elevation_mask_deg} is out of [0, 90)")
        for name in (
            "pseudorange_sd_m",
            "doppler_sd_mps",
            "carrier_phase_sd_cycles",
            "cn0_sd_dbhz",
            "clock_phase_psd_m2ps",
            "clock_freq_psd_m2ps3",
        ):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must not be negative")
        if not 0.0 <= self.outlier_fraction <= 1.0:
            raise ConfigError("outlier_fraction must be in [0, 1]")
        lo, hi = self.outlier_range_m
        if not 0.0 <= lo <= hi:
            raise ConfigError("outlier_range_m must be (low, high) with 0 <= low <= high")
        if self.clock_jump_threshold_s is not None and self.clock_jump_threshold_s <= 0:
            raise ConfigError("clock_jump_threshold_s must be positive")
        if self.slip_rate_per_s < 0 or not 0.0 <= self.slip_flagged_fraction <= 1.0:
            raise ConfigError("slip_rate_per_s must be >= 0 and slip_flagged_fraction in [0, 1]")
        if self.slip_max_cycles < 1:
            raise ConfigError("slip_max_cycles must be at least 1")
        for sl in self.slips:
            if sl.band not in (1, 2) or sl.cycles == 0:
                raise ConfigError(f"slip {sl}: needs band 1 or 2 and a non-zero cycle count")
            if sl.band == 2 and not self.second_frequency:
                raise ConfigError(f"slip {sl}: band 2 needs second_frequency = true")
        for o in self.outages:
            if o.n_visible < 0 or o.t_end_gps_s < o.t_start_gps_s:
                raise ConfigError(f"outage {o}: needs t_start <= t_end and n_visible >= 0")

    def observable_options(self) -> ObservableOptions:
        """The atmosphere options in the form of the receiver-side model."""
        return ObservableOptions(
            systems=self.systems, iono=self.iono, tropo=self.tropo, tropo_mapping=self.tropo_mapping
        )


#: Receiver clock of a simulated base station (:func:`base_config`; bias s, drift s/s).
BASE_CLOCK: dict[str, float] = {"clock_bias_s": -2.5e-4, "clock_drift_sps": -3e-8}


def base_config(config: GnssSimConfig, seed: int) -> GnssSimConfig:
    """The options of a static base station beside a rover simulated with ``config``: the same
    signals, noise levels and atmosphere, its own clock (:data:`BASE_CLOCK`) and ``seed``, and
    none of the rover's faults (outliers, outages, cycle slips, clock jumps)."""
    return replace(
        config, seed=int(seed), outliers=(), outlier_fraction=0.0, outages=(), slips=(),
        slip_rate_per_s=0.0, clock_jumps=(), clock_jump_threshold_s=None, **BASE_CLOCK,
    )  # fmt: skip


@dataclass
class SimulatedGnss:
    """Simulated observations: one row per epoch (E) and one column per satellite (S).

    Per-satellite arrays are NaN (or 0 / False) where the satellite is not tracked.
    """

    t_gps_s: np.ndarray  #: (E,) receiver time tags (receiver clock), GPS seconds
    t_true_gps_s: np.ndarray  #: (E,) true GPS time of reception = tag − dt_rx
    r_ea_e: np.ndarray  #: (E, 3) antenna position at the true reception time (m)
    v_ea_e: np.ndarray  #: (E, 3) antenna velocity (m/s)
    clock_bias_s: np.ndarray  #: (E,) receiver clock offset dt_rx incl. jumps (s)
    clock_drift_sps: np.ndarray  #: (E,) receiver clock drift (s/s)
    clock_jump_s: np.ndarray  #: (E,) cumulative clock jumps contained in clock_bias_s (s)
    sats: np.ndarray  #: (S,) satellite ids
    freq_hz: np.ndarray  #: (S,) carrier frequency
    tracked: np.ndarray  #: (E, S) bool: observation present in the output
    above_mask: np.ndarray  #: (E, S) bool: above the mask with a valid ephemeris (pre-outage)
    range_m: np.ndarray  #: (E, S) geometric range ρ (Sagnac included)
    range_rate_mps: np.ndarray  #: (E, S) ρ̇ (Groves 8.45 with light-time factor)
    u_as_e: np.ndarray  #: (E, S, 3) unit line of sight receiver -> satellite, ECEF
    el_rad: np.ndarray  #: (E, S)
    az_rad: np.ndarray  #: (E, S)
    iono_m: np.ndarray  #: (E, S) ionospheric delay on the pseudorange
    tropo_m: np.ndarray  #: (E, S) tropospheric delay
    dt_sv_s: np.ndarray  #: (E, S) satellite clock for the signal (dt_sv_s − tgd_s)
    ddt_sv_sps: np.ndarray  #: (E, S)
    t_tx_gps_s: np.ndarray  #: (E, S) true transmit time
    pseudorange_m: np.ndarray  #: (E, S) simulated pseudorange
    carrier_phase_cycles: np.ndarray  #: (E, S) NaN when carrier phase is off
    doppler_hz: np.ndarray  #: (E, S)
    cn0_dbhz: np.ndarray  #: (E, S)
    lli: np.ndarray  #: (E, S) int8 loss-of-lock indicator of the carrier phase
    pr_noise_m: np.ndarray  #: (E, S) noise added to the pseudorange
    pr_sd_m: np.ndarray  #: (E, S) standard deviation of that noise
    doppler_noise_mps: np.ndarray  #: (E, S) noise added to the range rate
    outlier_m: np.ndarray  #: (E, S) outlier bias added to the pseudorange
    config: GnssSimConfig = field(default_factory=GnssSimConfig)
    #: (E, S) second-frequency pseudorange (``second_frequency``; NaN otherwise / for BeiDou)
    pseudorange2_m: np.ndarray | None = None
    #: (E, S) integer ambiguity of the carrier phase (cycles), slips included (NaN: untracked)
    ambiguity_cycles: np.ndarray | None = None
    #: (S,) second carrier frequency (``second_frequency``; NaN where none)
    freq2_hz: np.ndarray | None = None
    #: (E, S) second-frequency carrier phase, its ambiguity, Doppler, C/N0 and LLI
    carrier_phase2_cycles: np.ndarray | None = None
    ambiguity2_cycles: np.ndarray | None = None
    doppler2_hz: np.ndarray | None = None
    cn02_dbhz: np.ndarray | None = None
    lli2: np.ndarray | None = None
    #: the slips applied (given and random), each at the tag of the epoch where it appears
    slip_log: tuple[Slip, ...] = ()

    @property
    def n_epochs(self) -> int:
        """Number of epochs."""
        return int(self.t_gps_s.shape[0])

    @property
    def clock_bias_m(self) -> np.ndarray:
        """c·dt_rx (m), what SPP estimates as the receiver clock."""
        return C_MPS * self.clock_bias_s

    @property
    def clock_drift_mps(self) -> np.ndarray:
        """c·ddt_rx (m/s)."""
        return C_MPS * self.clock_drift_sps

    def sat_index(self, sat: str) -> int:
        """Column of ``sat``; ValueError when it was never simulated."""
        hit = np.flatnonzero(self.sats == sat)
        if hit.size == 0:
            raise ValueError(f"{sat} is not among the simulated satellites")
        return int(hit[0])


def _g_elevation(el: np.ndarray, model: str) -> np.ndarray:
    s = np.clip(np.sin(el), 0.05, 1.0)
    if model == "sin":
        return 1.0 / s
    if model == "rtklib":
        return np.sqrt(1.0 + 1.0 / s**2)
    return np.ones_like(s)


def simulate_clock(
    t_gps_s: np.ndarray, config: GnssSimConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Receiver clock bias (s), drift (s/s) and cumulative jumps (s) at the tags ``t_gps_s``.

    The two-state random process of the module docstring, started at ``config.clock_bias_s``
    and ``config.clock_drift_sps``; jumps from ``config.clock_jumps`` and, with
    ``clock_jump_threshold_s``, steering jumps of ∓``clock_jump_s`` whenever |bias| exceeds the
    threshold. The bias returned contains the jumps.
    """
    t = np.asarray(t_gps_s, dtype=np.float64)
    n = t.size
    tau = np.diff(t)
    qb = config.clock_phase_psd_m2ps / C_MPS**2
    qd = config.clock_freq_psd_m2ps3 / C_MPS**2
    # exact discrete noise: w = L z with L the Cholesky factor of Q(τ) (closed form, 2x2)
    q11 = qb * tau + qd * tau**3 / 3.0
    q12 = qd * tau**2 / 2.0
    q22 = qd * tau
    z = rng.standard_normal((max(n - 1, 0), 2))
    l11 = np.sqrt(q11)
    l21 = np.divide(q12, l11, out=np.zeros_like(q12), where=l11 > 0)
    l22 = np.sqrt(np.maximum(q22 - l21**2, 0.0))
    wb = l11 * z[:, 0]
    wd = l21 * z[:, 0] + l22 * z[:, 1]
    drift = np.empty(n)
    bias = np.empty(n)
    if n:
        drift[0] = config.clock_drift_sps
        drift[1:] = config.clock_drift_sps + np.cumsum(wd)
        bias[0] = config.clock_bias_s
        bias[1:] = config.clock_bias_s + np.cumsum(drift[:-1] * tau + wb)
    jumps = np.zeros(n)
    for tj, dj in config.clock_jumps:
        jumps[t >= tj] += dj
    thr = config.clock_jump_threshold_s
    if thr is not None and n:
        extra = 0.0
        for k in range(n):
            b = bias[k] + jumps[k] + extra
            if abs(b) > thr:
                extra -= (
                    np.sign(b) * config.clock_jump_s * np.ceil((abs(b) - thr) / config.clock_jump_s)
                )
            jumps[k] += extra
    return bias + jumps, drift, jumps


def _candidate_sats(nav: NavData, systems: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Satellites of ``systems`` with at least one record, and their carrier frequencies."""
    sats: list[str] = []
    freq: list[float] = []
    for s in systems:
        if s == "R":
            g = nav.glonass
            if g is None:
                continue
            ch: dict[str, int] = {}
            for sat, k in zip(g.sat, g.freq_num, strict=True):
                ch.setdefault(str(sat), int(k))
            for sat in sorted(ch):
                sats.append(sat)
                freq.append(F_G1_BASE_HZ + ch[sat] * F_G1_STEP_HZ)
            continue
        k = nav.kepler.get(s)
        if k is None:
            continue
        for sat in sorted(set(str(x) for x in k.sat)):
            sats.append(sat)
            freq.append(F_B1I_HZ if s == "C" else F_L1_HZ)
    return np.asarray(sats, dtype="U3"), np.asarray(freq, dtype=np.float64)


@dataclass
class _Geometry:
    tau: np.ndarray
    rho: np.ndarray
    rr: np.ndarray
    u: np.ndarray
    el: np.ndarray
    az: np.ndarray
    iono: np.ndarray
    tropo: np.ndarray
    dt_sv: np.ndarray
    dt_sv_nogd: np.ndarray
    ddt_sv: np.ndarray
    valid: np.ndarray


def _geometry(
    nav: NavData,
    sats: np.ndarray,
    freq: np.ndarray,
    t_rx: np.ndarray,
    r_a: np.ndarray,
    v_a: np.ndarray,
    opt: ObservableOptions,
) -> _Geometry:
    """Light-time solution with exact Sagnac rotation for rows of (receiver, satellite)."""
    m = sats.shape[0]
    system = sats.astype("U1")
    tau = np.full(m, 0.075)
    atm = np.zeros(m)
    iono = np.zeros(m)
    tropo = np.zeros(m)

    def solve(tau: np.ndarray, atm: np.ndarray) -> tuple:
        for _ in range(10):
            st = ephemeris.satellite_states(nav, sats, t_rx - tau)
            r_rot = corrections.sagnac_rotation(np.nan_to_num(st.r_ej_e), tau)
            d = r_rot - r_a
            rho = np.sqrt(np.einsum("ij,ij->i", d, d))
            new = (rho + atm) / C_MPS
            done = np.nanmax(np.abs(new - tau)) < _TAU_TOL_S if m else True
            tau = new
            if done:
                break
        st = ephemeris.satellite_states(nav, sats, t_rx - tau)
        r_rot = corrections.sagnac_rotation(np.nan_to_num(st.r_ej_e), tau)
        d = r_rot - r_a
        rho = np.sqrt(np.einsum("ij,ij->i", d, d))
        return tau, st, rho, d / np.where(rho > 0, rho, 1.0)[:, None]

    tau, st, rho, u = solve(tau, atm)
    el, az, L, lam, h = elevation_azimuth_from_los(r_a, u[:, None, :])
    el, az = el[:, 0], az[:, 0]
    if opt.iono != "off" or opt.tropo != "off":
        iono, tropo = atmospheric_delays(nav, system, freq, t_rx, L, lam, h, el, az, opt)
        tau, st, rho, u = solve(tau, iono + tropo)
        el, az, *_ = elevation_azimuth_from_los(r_a, u[:, None, :])
        el, az = el[:, 0], az[:, 0]
    rr = corrections.range_rate_sagnac(
        np.nan_to_num(st.r_ej_e), np.nan_to_num(st.v_ej_e), r_a, v_a, tau, light_time=True
    )
    valid = np.asarray(st.valid, dtype=bool) & np.isfinite(rho)
    return _Geometry(
        tau=tau,
        rho=rho,
        rr=rr,
        u=u,
        el=el,
        az=az,
        iono=iono,
        tropo=tropo,
        dt_sv=st.dt_sv_s - st.tgd_s,
        dt_sv_nogd=st.dt_sv_s,
        ddt_sv=st.ddt_sv_sps,
        valid=valid,
    )


_COARSE_S = 30.0
_COARSE_MARGIN_RAD = np.radians(3.0)


def _coarse_candidates(
    nav: NavData, sats: np.ndarray, t: np.ndarray, r: np.ndarray, mask_rad: float
) -> np.ndarray:
    """(E, S) bool: pairs whose elevation at the neighbouring points of a ~30 s grid is within
    3° of the mask (a GNSS satellite moves by < 0.5°/min in elevation)."""
    n_ep, n_s = t.size, sats.size
    grid = np.unique(
        np.concatenate([np.searchsorted(t, np.arange(t[0], t[-1], _COARSE_S)), [n_ep - 1]])
    )
    grid = grid[grid < n_ep]
    ep = np.repeat(grid, n_s)
    col = np.tile(np.arange(n_s), grid.size)
    st = ephemeris.satellite_states(nav, sats[col], t[ep] - 0.075)
    d = np.nan_to_num(st.r_ej_e) - r[ep]
    u = d / np.linalg.norm(d, axis=1)[:, None]
    el, *_ = elevation_azimuth_from_los(r[ep], u[:, None, :])
    el = np.where(np.asarray(st.valid, dtype=bool), el[:, 0], -np.pi).reshape(grid.size, n_s)
    ok = el >= mask_rad - _COARSE_MARGIN_RAD
    # epoch k lies between grid points i-1 and i (i = first grid index >= k)
    i = np.searchsorted(grid, np.arange(n_ep))
    lo = np.maximum(i - 1, 0)
    hi = np.minimum(i, grid.size - 1)
    return ok[lo] | ok[hi]


def simulate_gnss(
    nav: NavData,
    t_gps_s: np.ndarray,
    r_ea_e: np.ndarray,
    v_ea_e: np.ndarray | None = None,
    config: GnssSimConfig | None = None,
) -> SimulatedGnss:
    """Simulate the observations of a receiver on a trajectory (see the module docstring).

    Args:
        nav: broadcast navigation data (orbits, clocks, Klobuchar coefficients).
        t_gps_s: (E,) epoch tags = receiver clock readings, GPS seconds; also the GPS times of
            the trajectory samples.
        r_ea_e: (E, 3) or (3,) antenna position, ECEF (m).
        v_ea_e: (E, 3) or (3,) antenna velocity, ECEF (m/s); zero when None.
        config: simulation options.

    Returns:
        :class:`SimulatedGnss` with the observations and their truth.
    """
    cfg = config or GnssSimConfig()
    rng = np.random.default_rng(cfg.seed)
    t = np.atleast_1d(np.asarray(t_gps_s, dtype=np.float64))
    n_ep = t.size
    r = np.broadcast_to(np.asarray(r_ea_e, dtype=np.float64), (n_ep, 3))
    v = np.zeros((n_ep, 3)) if v_ea_e is None else np.asarray(v_ea_e, dtype=np.float64)
    v = np.broadcast_to(v, (n_ep, 3))
    if n_ep > 1 and np.any(np.diff(t) <= 0):
        raise ConfigError("simulate_gnss: epoch tags must be strictly increasing")
    opt = cfg.observable_options()

    clk, drift, jumps = simulate_clock(t, cfg, rng)
    t_true = t - clk
    r_true = r - v * clk[:, None]
    sats, freq = _candidate_sats(nav, cfg.systems)
    n_s = sats.size
    if n_s == 0:
        raise ConfigError(f"the navigation data has no satellite of systems {cfg.systems}")

    # coarse visibility (every ~30 s, 3° margin) so that the light-time iteration runs only on
    # (epoch, satellite) pairs that can be above the mask
    cand = _coarse_candidates(nav, sats, t_true, r_true, np.radians(cfg.elevation_mask_deg))
    keep_cols = np.flatnonzero(cand.any(axis=0))
    sats, freq, cand = sats[keep_cols], freq[keep_cols], cand[:, keep_cols]
    n_s = sats.size
    shape = (n_ep, n_s)
    out = {
        k: np.full(shape, np.nan)
        for k in ("tau", "rho", "rr", "el", "az", "iono", "tropo", "dt_sv", "dt_nogd", "ddt")
    }
    u_all = np.full(shape + (3,), np.nan)
    valid = np.zeros(shape, dtype=bool)
    ep_all, col_all = np.nonzero(cand)
    for a in range(0, ep_all.size, _MAX_ROWS):
        ep = ep_all[a : a + _MAX_ROWS]
        col = col_all[a : a + _MAX_ROWS]
        g = _geometry(nav, sats[col], freq[col], t_true[ep], r_true[ep], v[ep], opt)
        for key, val in (
            ("tau", g.tau),
            ("rho", g.rho),
            ("rr", g.rr),
            ("el", g.el),
            ("az", g.az),
            ("iono", g.iono),
            ("tropo", g.tropo),
            ("dt_sv", g.dt_sv),
            ("dt_nogd", g.dt_sv_nogd),
            ("ddt", g.ddt_sv),
        ):
            out[key][ep, col] = val
        u_all[ep, col] = g.u
        valid[ep, col] = g.valid
    if n_s == 0:
        raise ConfigError("no satellite above the elevation mask during the simulation")
    above = valid & (out["el"] >= np.radians(cfg.elevation_mask_deg))

    # outages: keep nobody, or the n highest
    tracked = above.copy()
    for o in cfg.outages:
        rows = np.flatnonzero((t >= o.t_start_gps_s) & (t <= o.t_end_gps_s))
        if rows.size == 0:
            continue
        if o.n_visible == 0:
            tracked[rows] = False
            continue
        el = np.where(above[rows], out["el"][rows], -np.inf)
        order = np.argsort(-el, axis=1)
        keep = np.zeros((rows.size, n_s), dtype=bool)
        np.put_along_axis(keep, order[:, : o.n_visible], True, axis=1)
        tracked[rows] &= keep

    # keep the satellites that are ever above the mask
    cols = np.flatnonzero(above.any(axis=0))
    sats, freq = sats[cols], freq[cols]
    for key in out:
        out[key] = out[key][:, cols]
    u_all = u_all[:, cols]
    above, tracked = above[:, cols], tracked[:, cols]
    shape = (n_ep, cols.size)
    system = sats.astype("U1")

    el = out["el"]
    g_el = _g_elevation(np.where(np.isfinite(el), el, np.pi / 2), cfg.noise_elevation_model)
    pr_sd = cfg.pseudorange_sd_m * g_el
    pr_noise = pr_sd * rng.standard_normal(shape)
    dop_noise = cfg.doppler_sd_mps * g_el * rng.standard_normal(shape)
    ph_noise = cfg.carrier_phase_sd_cycles * g_el * rng.standard_normal(shape)
    cn0 = (
        cfg.cn0_horizon_dbhz
        + (cfg.cn0_zenith_dbhz - cfg.cn0_horizon_dbhz) * np.sin(np.clip(el, 0.0, None))
        + cfg.cn0_sd_dbhz * rng.standard_normal(shape)
    )

    outlier = np.zeros(shape)
    if cfg.outlier_fraction > 0:
        hit = rng.random(shape) < cfg.outlier_fraction
        lo, hi = cfg.outlier_range_m
        mag = rng.uniform(lo, hi, shape) * np.where(rng.random(shape) < 0.5, -1.0, 1.0)
        outlier += np.where(hit, mag, 0.0)
    for o in cfg.outliers:
        j = np.flatnonzero(sats == o.sat)
        if j.size == 0:
            continue
        rows = (t >= o.t_start_gps_s) & (t <= o.t_end_gps_s)
        outlier[rows, j[0]] += o.bias_m
    outlier = np.where(tracked, outlier, 0.0)

    isb = np.array([cfg.isb_m.get(str(s), 0.0) for s in system]) if cfg.isb_m else 0.0
    lam = C_MPS / freq
    clk_m = (C_MPS * clk)[:, None]
    pr = (
        out["rho"]
        + clk_m
        - C_MPS * out["dt_sv"]
        + out["iono"]
        + out["tropo"]
        + isb
        + outlier
        + pr_noise
    )
    pr2 = None
    if cfg.second_frequency:
        code2 = np.array([SIGNAL_CODES2.get(str(x), "") for x in system], dtype="U3")
        f2 = code_frequency_hz(system, code2, freq)
        gamma = (freq / f2) ** 2
        tgd = out["dt_nogd"] - out["dt_sv"]  # the first signal's group delay (s)
        pr2 = (
            out["rho"]
            + clk_m
            - C_MPS * (out["dt_nogd"] - gamma * tgd)
            + gamma * out["iono"]
            + out["tropo"]
            + isb
            + pr_sd * rng.standard_normal(shape)
        )
    rate = out["rr"] + C_MPS * (drift[:, None] - out["ddt"]) + dop_noise
    doppler = -rate / lam

    # carrier phase: one integer ambiguity per continuous tracking arc
    lli = np.zeros(shape, dtype=np.int8)
    prev = np.vstack([np.zeros((1, shape[1]), dtype=bool), tracked[:-1]])
    start = tracked & ~prev
    lli[1:][start[1:]] = 1
    arc = np.cumsum(start, axis=0)
    amb_table = rng.integers(-100_000, 100_000, size=(int(arc.max(initial=0)) + 1, shape[1]))
    amb = np.take_along_axis(amb_table, arc, axis=0).astype(np.float64)
    clk_phase = clk if cfg.phase_follows_clock_jumps else clk - jumps
    if cfg.carrier_phase:
        phase = (
            (
                out["rho"]
                + C_MPS * (clk_phase[:, None] - out["dt_nogd"])
                - out["iono"]
                + out["tropo"]
            )
            / lam
            + amb
            + ph_noise
        )
    else:
        phase = np.full(shape, np.nan)
    # the second frequency's phase (drawn after everything above: the first frequency's
    # records do not depend on it)
    f2 = phase2 = amb2 = dop2 = cn02 = lli2 = None
    if cfg.second_frequency and cfg.carrier_phase:
        code2 = np.array([SIGNAL_CODES2.get(str(x), "") for x in system], dtype="U3")
        f2 = code_frequency_hz(system, code2, freq)
        gamma = (freq / f2) ** 2
        lam2 = C_MPS / f2
        amb2_table = rng.integers(-100_000, 100_000, size=amb_table.shape)
        amb2 = np.take_along_axis(amb2_table, arc, axis=0).astype(np.float64)
        phase2 = (
            out["rho"]
            + C_MPS * (clk_phase[:, None] - out["dt_nogd"])
            - gamma * out["iono"]
            + out["tropo"]
        ) / lam2 + amb2
        phase2 += cfg.carrier_phase_sd_cycles * g_el * rng.standard_normal(shape)
        dop2 = -(rate - dop_noise + cfg.doppler_sd_mps * g_el * rng.standard_normal(shape)) / lam2
        cn02 = cn0 - 3.0 + cfg.cn0_sd_dbhz * rng.standard_normal(shape)
        lli2 = lli.copy()
        have2 = np.isfinite(f2)[None, :] & tracked
        phase2 = np.where(have2, phase2, np.nan)
    slip_log: list[Slip] = []
    if cfg.carrier_phase:
        has2 = None if f2 is None else np.isfinite(f2)
        slip_log = _apply_slips(cfg, rng, t, sats, tracked, start, amb, lli, amb2, lli2, has2)
        phase += amb - np.take_along_axis(amb_table, arc, axis=0)
        if phase2 is not None:
            phase2 += amb2 - np.take_along_axis(amb2_table, arc, axis=0)

    def mask(a: np.ndarray) -> np.ndarray:
        return np.where(tracked, a, np.nan)

    return SimulatedGnss(
        t_gps_s=t.copy(),
        t_true_gps_s=t_true,
        r_ea_e=r_true,
        v_ea_e=np.array(v),
        clock_bias_s=clk,
        clock_drift_sps=drift,
        clock_jump_s=jumps,
        sats=sats,
        freq_hz=freq,
        tracked=tracked,
        above_mask=above,
        range_m=out["rho"],
        range_rate_mps=out["rr"],
        u_as_e=u_all,
        el_rad=el,
        az_rad=out["az"],
        iono_m=out["iono"],
        tropo_m=out["tropo"],
        dt_sv_s=out["dt_sv"],
        ddt_sv_sps=out["ddt"],
        t_tx_gps_s=t_true[:, None] - out["tau"],
        pseudorange_m=mask(pr),
        carrier_phase_cycles=mask(phase),
        doppler_hz=mask(doppler),
        cn0_dbhz=mask(cn0),
        lli=np.where(tracked, lli, 0).astype(np.int8),
        pr_noise_m=mask(pr_noise),
        pr_sd_m=mask(pr_sd),
        doppler_noise_mps=mask(dop_noise),
        outlier_m=outlier,
        config=cfg,
        pseudorange2_m=None if pr2 is None else mask(pr2),
        ambiguity_cycles=mask(amb) if cfg.carrier_phase else None,
        freq2_hz=f2,
        carrier_phase2_cycles=None if phase2 is None else mask(phase2),
        ambiguity2_cycles=None if amb2 is None else mask(amb2),
        doppler2_hz=None if dop2 is None else mask(dop2),
        cn02_dbhz=None if cn02 is None else mask(cn02),
        lli2=None if lli2 is None else np.where(tracked, lli2, 0).astype(np.int8),
        slip_log=tuple(slip_log),
    )


def _apply_slips(
    cfg: GnssSimConfig,
    rng: np.random.Generator,
    t: np.ndarray,
    sats: np.ndarray,
    tracked: np.ndarray,
    start: np.ndarray,
    amb: np.ndarray,
    lli: np.ndarray,
    amb2: np.ndarray | None,
    lli2: np.ndarray | None,
    has2: np.ndarray | None,
) -> list[Slip]:
    """Add the given and the random cycle slips to the ambiguities (in place, from the slip
    epoch to the end) and set LLI bit 0 of the flagged ones; returns the slips applied."""
    events: list[tuple[int, int, int, int, bool]] = []  # epoch, column, band, cycles, flagged
    for sl in cfg.slips:
        j = np.flatnonzero(sats == sl.sat)
        if j.size == 0:
            continue
        k = np.flatnonzero(tracked[:, j[0]] & (t >= sl.t_gps_s - 1e-9))
        if k.size == 0 or (sl.band == 2 and (has2 is None or not has2[j[0]])):
            continue
        events.append((int(k[0]), int(j[0]), sl.band, sl.cycles, sl.flagged))
    if cfg.slip_rate_per_s > 0 and t.size > 1:
        dt = np.r_[0.0, np.diff(t)][:, None]
        bands = (1, 2) if has2 is not None else (1,)
        for band in bands:
            can = tracked & ~start  # not at the start of an arc (a new ambiguity anyway)
            can[0] = False
            if band == 2:
                can &= has2[None, :]  # type: ignore[index]
            hit = can & (rng.random(tracked.shape) < cfg.slip_rate_per_s * dt)
            ks, js = np.nonzero(hit)
            n = rng.integers(1, cfg.slip_max_cycles + 1, ks.size)
            n = n * np.where(rng.random(ks.size) < 0.5, -1, 1)
            fl = rng.random(ks.size) < cfg.slip_flagged_fraction
            events += [
                (int(k), int(j), band, int(c), bool(f))
                for k, j, c, f in zip(ks, js, n, fl, strict=True)
            ]
    out = []
    for k, j, band, n, flagged in sorted(events):
        a, ll = (amb, lli) if band == 1 else (amb2, lli2)
        a[k:, j] += n  # type: ignore[index]
        if flagged:
            ll[k, j] |= 1  # type: ignore[index]
        out.append(Slip(str(sats[j]), float(t[k]), n, flagged, band))
    return out


def write_rinex(
    path: str | Path,
    sim: SimulatedGnss,
    info: ObsFileInfo | None = None,
    *,
    clock_offset: bool = False,
    marker_name: str = "SIM",
) -> Path:
    """Write ``sim`` as a RINEX 3.04 observation file (C, L, D, S of one signal per system,
    plus the second-frequency code of :data:`SIGNAL_CODES2` when simulated, with its L, D, S
    when the carrier phase is).

    ``info`` defaults to marker ``marker_name``, the first true position as APPROX POSITION
    XYZ (a static receiver's position) and a comment naming the simulator and its seed. With
    ``clock_offset`` the simulated receiver clock offset is written in the epoch lines (most
    receivers leave it blank).
    """
    if info is None:
        cfg = sim.config
        info = ObsFileInfo(
            marker_name=marker_name,
            approx_position_m=tuple(float(x) for x in sim.r_ea_e[0]),
            receiver_type="tightnav.sim.gnss",
            comments=(
                f"tightnav GNSS simulator, seed {cfg.seed}, iono {cfg.iono}, tropo {cfg.tropo}",
                f"code sd {cfg.pseudorange_sd_m} m ({cfg.noise_elevation_model}), "
                f"Doppler sd {cfg.doppler_sd_mps} m/s",
            ),
            glonass_slots={
                str(s): int(round((f - F_G1_BASE_HZ) / F_G1_STEP_HZ))
                for s, f in zip(sim.sats, sim.freq_hz, strict=True)
                if str(s).startswith("R")
            },
        )
    system = sim.sats.astype("U1")
    sats: dict[str, list[str]] = {}
    types: dict[str, list[str]] = {}
    values: dict[str, np.ndarray] = {}
    lli: dict[str, np.ndarray] = {}
    ssi: dict[str, np.ndarray] = {}
    with_phase = bool(np.isfinite(sim.carrier_phase_cycles).any())
    for s in sim.config.systems:
        cols = np.flatnonzero(system == s)
        if cols.size == 0:
            continue
        c, ph, d, sn = SIGNAL_CODES[s]
        codes = [c, ph, d, sn] if with_phase else [c, d, sn]
        arrays = [sim.pseudorange_m[:, cols]]
        if with_phase:
            arrays.append(sim.carrier_phase_cycles[:, cols])
        arrays += [sim.doppler_hz[:, cols], sim.cn0_dbhz[:, cols]]
        ph2 = None
        if sim.pseudorange2_m is not None and s in SIGNAL_CODES2:
            c2 = SIGNAL_CODES2[s]
            codes = [*codes, c2]
            arrays.append(sim.pseudorange2_m[:, cols])
            if with_phase and sim.carrier_phase2_cycles is not None:
                ph2 = len(codes)
                codes += ["L" + c2[1:], "D" + c2[1:], "S" + c2[1:]]
                arrays += [
                    sim.carrier_phase2_cycles[:, cols],
                    sim.doppler2_hz[:, cols],  # type: ignore[index]
                    sim.cn02_dbhz[:, cols],  # type: ignore[index]
                ]
        v = np.stack(arrays, axis=2)
        sats[s] = [str(x) for x in sim.sats[cols]]
        types[s] = codes
        values[s] = v
        ind = np.repeat(ssi_from_cn0(sim.cn0_dbhz[:, cols])[:, :, None], len(codes), axis=2)
        ssi[s] = ind
        ll = np.zeros(v.shape, dtype=np.int8)
        if with_phase:
            ll[:, :, 1] = sim.lli[:, cols]
        if ph2 is not None and sim.lli2 is not None:
            ll[:, :, ph2] = sim.lli2[:, cols]
            ind[:, :, ph2:] = ssi_from_cn0(sim.cn02_dbhz[:, cols])[:, :, None]  # type: ignore[index]
        lli[s] = ll
    return write_rinex3_obs(
        path,
        sim.t_gps_s,
        sats,
        types,
        values,
        lli=lli,
        ssi=ssi,
        clock_offset_s=sim.clock_bias_s if clock_offset else None,
        info=info,
    )
