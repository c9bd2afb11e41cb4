"""GNSS observables: the per-epoch, per-satellite record that SPP and the TC filter consume.

Two steps, both vectorised across satellites and epochs:

1. :func:`build_observables` picks one signal per system from the RINEX observations
   (pseudorange, Doppler, C/N0), computes each signal's transmit time, the satellite position,
   velocity, clock bias and clock drift from the broadcast ephemeris. Nothing here depends on
   the receiver position. The result, :class:`GnssObservables`, is a long table (one row per
   epoch and satellite) with CSR offsets per epoch.
2. :func:`correct_epoch` (or :func:`line_of_sight` / :func:`atmospheric_delays` on arrays of
   any shape) adds what depends on the receiver position: the Earth rotation during signal
   travel (Sagnac), elevation and azimuth, Klobuchar ionosphere and Saastamoinen troposphere,
   giving the seed's *GNSS TC record* (:class:`EpochMeasurements`): time, satellite id,
   corrected pseudorange, pseudorange rate from Doppler, satellite position/velocity/clock/clock
   rate, elevation, azimuth, C/N0.

Sign conventions: corrected pseudorange ``pseudorange_m = P + c·dt_sv − I − T`` where ``dt_sv``
is the satellite clock correction for the signal used (relativistic term and group delay
included), so that ``pseudorange_m ≈ ρ + c·dt_rx``; pseudorange rate
``range_rate_mps = −λ·D + c·ddt_sv`` so that ``range_rate_mps ≈ ρ̇ + c·ddt_rx``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..constants import (
    C_MPS,
    F_B1I_HZ,
    F_B3I_HZ,
    F_E5B_HZ,
    F_E6_HZ,
    F_G1_BASE_HZ,
    F_G1_STEP_HZ,
    F_G2_BASE_HZ,
    F_G2_STEP_HZ,
    F_L1_HZ,
    F_L2_HZ,
    F_L5_HZ,
    OMEGA_IE_RADPS,
)
from ..frames import C_e_enu, ecef_to_geodetic
from ..options import GnssOptions
from . import corrections, ephemeris
from .rinex.nav import NavData
from .rinex.obs import ObsData

#: Pseudorange codes tried per system, first found wins (per satellite and epoch).
#: RINEX 2 codes ('C1', 'P1') are included so that version 2 files work unchanged.
DEFAULT_CODES: dict[str, tuple[str, ...]] = {
    "G": ("C1C", "C1", "C1X", "C1W", "C1P", "P1"),
    "E": ("C1C", "C1X", "C1B", "C1A", "C1Z", "C1"),
    "C": ("C2I", "C1I", "C2X", "C2"),
    "J": ("C1C", "C1X", "C1", "C1Z"),
    "R": ("C1C", "C1", "C1P", "P1"),
}

#: Second-frequency pseudorange codes of the ionosphere-free combination (``iono =
#: "iono-free"``), first found wins per satellite and epoch: GPS/QZSS L2 then L5, Galileo E5a
#: then E5b, BeiDou B2I/B2b then B3I, GLONASS G2.
DEFAULT_CODES2: dict[str, tuple[str, ...]] = {
    "G": ("C2W", "C2L", "C2X", "C2S", "C2P", "P2", "C2", "C5Q", "C5X", "C5I"),
    "E": ("C5Q", "C5X", "C5I", "C7Q", "C7X", "C7I"),
    "C": ("C7I", "C7X", "C7D", "C6I", "C6X"),
    "J": ("C2L", "C2X", "C2S", "C5Q", "C5X", "C5I"),
    "R": ("C2C", "C2P", "P2", "C2"),
}

#: Carrier frequency (Hz) of a RINEX band number per system (GLONASS FDMA bands separately).
_BAND_HZ: dict[str, dict[str, float]] = {
    "G": {"1": F_L1_HZ, "2": F_L2_HZ, "5": F_L5_HZ},
    "J": {"1": F_L1_HZ, "2": F_L2_HZ, "5": F_L5_HZ, "6": F_E6_HZ},
    "E": {"1": F_L1_HZ, "5": F_L5_HZ, "7": F_E5B_HZ, "6": F_E6_HZ},
    "C": {"2": F_B1I_HZ, "1": F_L1_HZ, "7": F_E5B_HZ, "5": F_L5_HZ, "6": F_B3I_HZ},
}

#: The observable options: :class:`tightnav.options.GnssOptions` (the ``[gnss]`` section of
#: the options tree, declared once there).
ObservableOptions = GnssOptions


def needed_codes(
    options: ObservableOptions, phase: bool = False, second_frequency: bool = False
) -> dict[str, set[str]]:
    """Per system, the observation codes :func:`build_observables` can use with ``options``:
    the pseudorange candidates, their Doppler and C/N0 (with ``phase`` their carrier phase),
    and the second-frequency pseudorange codes for the ionosphere-free combination (for
    :func:`tightnav.gnss.rinex.obs.read_obs`'s ``keep_codes``); with ``second_frequency`` also
    the second-frequency signals of :func:`second_frequency` (phase, Doppler, C/N0)."""
    out: dict[str, set[str]] = {}
    for s in options.systems:
        codes = options.codes.get(s, DEFAULT_CODES[s])
        out[s] = {c for code in codes for c in (code, *_signal_codes(code))}
        if phase:
            out[s] |= {"L" + code[1:] for code in codes}
        codes2 = options.codes2.get(s, DEFAULT_CODES2[s])
        if options.iono == "iono-free":  # the second signal's pseudorange only
            out[s] |= set(codes2)
        if second_frequency:
            out[s] |= {c for code in codes2 for c in (code, *_signal_codes(code), "L" + code[1:])}
    return out


def second_frequency(
    obs: ObsData, gobs: GnssObservables, options: ObservableOptions | None = None
) -> GnssObservables:
    """The second-frequency signal of each row of ``gobs`` (same rows, same satellite states):
    the first code of ``options.codes2`` (default :data:`DEFAULT_CODES2`) present for that
    satellite and epoch, with its carrier phase, Doppler, C/N0, LLI and carrier frequency;
    NaN where the satellite has none. The satellite clock is the first frequency's (what a
    between-receiver difference cancels)."""
    opt = options or ObservableOptions()
    M = gobs.sat.size
    pr2 = np.full(M, np.nan)
    dop2 = np.full(M, np.nan)
    snr2 = np.full(M, np.nan)
    ph2 = np.full(M, np.nan)
    lli2 = np.zeros(M, dtype=np.int8)
    code2 = np.full(M, "", dtype="U3")
    ep = np.repeat(np.arange(gobs.n_epochs), np.diff(gobs.epoch_start))
    for system in np.unique(gobs.system):
        s = str(system)
        if s not in obs.sats:
            continue
        codes2 = opt.codes2.get(s, DEFAULT_CODES2[s])
        picked = _pick_signal_phase(obs, s, codes2)
        if picked is None:
            continue
        pr, dop, snr, which, phase, lli = picked
        col = {sat: i for i, sat in enumerate(obs.sats[s])}
        rows = np.flatnonzero(gobs.system == system)
        ci = np.array([col[str(x)] for x in gobs.sat[rows]], dtype=np.int64)
        e = ep[rows]
        pr2[rows] = pr[e, ci]
        dop2[rows] = dop[e, ci]
        snr2[rows] = snr[e, ci]
        ph2[rows] = phase[e, ci]
        lli2[rows] = lli[e, ci]
        w = which[e, ci]
        code2[rows] = np.where(w >= 0, np.asarray(codes2, dtype="U3")[np.maximum(w, 0)], "")
    f2 = code_frequency_hz(gobs.system, code2, gobs.freq_hz)
    pr2 = np.where(np.isfinite(f2), pr2, np.nan)
    return replace(
        gobs,
        code=code2,
        freq_hz=np.where(np.isfinite(f2), f2, gobs.freq_hz),
        pseudorange_raw_m=pr2,
        doppler_hz=dop2,
        cn0_dbhz=snr2,
        phase_cyc=ph2,
        lli=lli2,
        code2=None,
        pr_var_factor=None,
    )


def _signal_codes(code: str) -> tuple[str, str]:
    """Doppler and C/N0 codes that go with a pseudorange code ('C1C' -> 'D1C', 'S1C')."""
    return "D" + code[1:], "S" + code[1:]


@dataclass
class GnssObservables:
    """Position-independent observables of a whole file: one row per epoch and satellite.

    Rows of epoch ``k`` are ``epoch_start[k]:epoch_start[k+1]``. Satellite states are at the
    signal transmit time and resolved in the ECEF frame *of the transmit time* (no Sagnac
    rotation yet: that needs the receiver position, see :func:`line_of_sight`).
    """

    t_rx_gps_s: np.ndarray  #: (E,) receiver time tags, GPS seconds
    epoch_start: np.ndarray  #: (E+1,) row offsets
    sat: np.ndarray  #: (M,) satellite ids 'G05'
    system: np.ndarray  #: (M,) system letter
    code: np.ndarray  #: (M,) pseudorange code used
    freq_hz: np.ndarray  #: (M,) carrier frequency
    pseudorange_raw_m: np.ndarray  #: (M,) as observed
    doppler_hz: np.ndarray  #: (M,) NaN when absent
    cn0_dbhz: np.ndarray  #: (M,) NaN when absent
    t_tx_gps_s: np.ndarray  #: (M,) transmit time, GPS seconds
    r_ej_e: np.ndarray  #: (M, 3) satellite position at transmit time (m)
    v_ej_e: np.ndarray  #: (M, 3) satellite velocity (m/s)
    dt_sv_s: np.ndarray  #: (M,) satellite clock correction for this signal (TGD/BGD included)
    ddt_sv_sps: np.ndarray  #: (M,) satellite clock drift (s/s)
    sv_var_m2: np.ndarray  #: (M,) broadcast accuracy variance (URA/SISA squared)
    skipped: dict[str, int] = field(default_factory=dict)  #: reason -> count
    #: (M,) second-frequency code of the ionosphere-free combination (None: single frequency;
    #: ``pseudorange_raw_m`` and ``dt_sv_s`` are then those of the combination)
    code2: np.ndarray | None = None
    #: (M,) code-noise variance factor of the combination (None: 1); see pr_noise_var_factor
    pr_var_factor: np.ndarray | None = None
    #: (M,) carrier phase of the signal of ``code`` (cycles, ``'L'`` + the code's band and
    #: attribute), NaN when absent; None when no file had it
    phase_cyc: np.ndarray | None = None
    #: (M,) loss-of-lock indicator of that carrier phase (RINEX LLI: bit 0 lost lock, bit 1
    #: half-cycle ambiguity); 0 when absent
    lli: np.ndarray | None = None

    @property
    def pr_noise_var_factor(self) -> np.ndarray:
        """(M,) factor of the code-noise variance of each pseudorange: 1, or for the
        ionosphere-free combination ``g² + (1 − g)²`` with ``g = f1²/(f1² − f2²)`` (8.9 for
        L1/L2, 6.7 for E1/E5a: its noise is that of both signals, amplified)."""
        if self.pr_var_factor is None:
            return np.ones(self.sat.shape)
        return self.pr_var_factor

    @property
    def n_epochs(self) -> int:
        """Number of epochs (including epochs left without any usable satellite)."""
        return int(self.t_rx_gps_s.shape[0])

    @property
    def range_rate_mps(self) -> np.ndarray:
        """Pseudorange rate from Doppler, satellite clock drift removed (m/s), (M,)."""
        return -self.doppler_hz * C_MPS / self.freq_hz + C_MPS * self.ddt_sv_sps

    def rows(self, k: int) -> slice:
        """Row slice of epoch ``k``."""
        return slice(int(self.epoch_start[k]), int(self.epoch_start[k + 1]))

    def epochs(self, k0: int, k1: int) -> GnssObservables:
        """The observables of epochs ``k0 <= k < k1`` (views of the row arrays)."""
        s0, s1 = int(self.epoch_start[k0]), int(self.epoch_start[k1])
        kw: dict[str, object] = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if name == "t_rx_gps_s":
                kw[name] = v[k0:k1]
            elif name == "epoch_start":
                kw[name] = v[k0 : k1 + 1] - s0
            elif isinstance(v, np.ndarray):
                kw[name] = v[s0:s1]
            else:
                kw[name] = v
        return GnssObservables(**kw)  # type: ignore[arg-type]

    def select_rows(self, keep: np.ndarray) -> GnssObservables:
        """A copy with only the rows where ``keep`` (M,) is true; every epoch stays (an epoch
        may be left empty)."""
        keep = np.asarray(keep, dtype=bool)
        epoch_of_row = np.repeat(np.arange(self.n_epochs), np.diff(self.epoch_start))
        counts = np.bincount(epoch_of_row[keep], minlength=self.n_epochs)
        kw: dict[str, object] = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if name == "t_rx_gps_s":
                kw[name] = v.copy()
            elif name == "epoch_start":
                kw[name] = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
            elif isinstance(v, np.ndarray):
                kw[name] = v[keep]
            else:
                kw[name] = v
        return GnssObservables(**kw)  # type: ignore[arg-type]


@dataclass
class EpochMeasurements:
    """The seed's GNSS TC record for one epoch, vectorised across its m satellites."""

    t_rx_gps_s: float
    sat: np.ndarray  #: (m,)
    system: np.ndarray  #: (m,)
    pseudorange_m: np.ndarray  #: corrected pseudorange P + c·dt_sv − I − T (m)
    range_rate_mps: np.ndarray  #: −λD + c·ddt_sv (m/s), NaN without Doppler
    r_ej_e: np.ndarray  #: (m, 3) satellite position, transmit time, ECEF of transmit time
    v_ej_e: np.ndarray  #: (m, 3)
    dt_sv_s: np.ndarray
    ddt_sv_sps: np.ndarray
    el_rad: np.ndarray
    az_rad: np.ndarray
    cn0_dbhz: np.ndarray
    iono_m: np.ndarray
    tropo_m: np.ndarray
    sv_var_m2: np.ndarray
    #: code-noise variance factor per satellite (iono-free combination; None: 1)
    pr_var_factor: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of satellites."""
        return int(self.sat.shape[0])


def _pick_signal(
    obs: ObsData, system: str, codes: Sequence[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Pseudorange, Doppler, C/N0 and code index per (epoch, satellite) of one system."""
    picked = _pick_signal_phase(obs, system, codes)
    return None if picked is None else picked[:4]


def _pick_signal_phase(
    obs: ObsData, system: str, codes: Sequence[str]
) -> tuple[np.ndarray, ...] | None:
    """As :func:`_pick_signal`, then the carrier phase (cycles) and its LLI of the code used."""
    present = [c for c in codes if obs.get(system, c) is not None]
    if not present:
        return None
    n_ep = obs.n_epochs
    n_sat = len(obs.sats[system])
    pr = np.full((n_ep, n_sat), np.nan)
    dop = np.full((n_ep, n_sat), np.nan)
    snr = np.full((n_ep, n_sat), np.nan)
    which = np.full((n_ep, n_sat), -1, dtype=np.int16)
    phase = np.full((n_ep, n_sat), np.nan)
    lli = np.zeros((n_ep, n_sat), dtype=np.int8)
    types = obs.header.obs_types.get(system, [])
    for c in present:
        p = obs.get(system, c)
        take = np.isnan(pr) & np.isfinite(p) & (p != 0.0)
        if not take.any():
            continue
        pr[take] = p[take]
        which[take] = codes.index(c)
        dcode, scode = _signal_codes(c)
        d = obs.get(system, dcode)
        s = obs.get(system, scode)
        if d is not None:
            dop[take] = d[take]
        if s is not None:
            snr[take] = s[take]
        lcode = "L" + c[1:]
        ph = obs.get(system, lcode)
        if ph is not None:
            phase[take] = np.where(ph[take] != 0.0, ph[take], np.nan)
            lli[take] = obs.lli[system][:, :, types.index(lcode)][take]
    return pr, dop, snr, which, phase, lli


def _carrier_frequency(system: str, sats: np.ndarray, obs: ObsData, nav: NavData) -> np.ndarray:
    """Carrier frequency (Hz) of the signal used, per satellite row."""
    if system in ("G", "E", "J"):
        return np.full(sats.shape, F_L1_HZ)
    if system == "C":
        return np.full(sats.shape, F_B1I_HZ)
    # GLONASS FDMA: channel number from the observation header or the navigation message
    slots = dict(obs.header.glonass_slots or {})
    glo = nav.glonass
    if glo is not None:
        for s, k in zip(glo.sat, glo.freq_num, strict=True):
            slots.setdefault(str(s), int(k))
    k = np.array([slots.get(str(s), np.nan) for s in sats], dtype=np.float64)
    return F_G1_BASE_HZ + k * F_G1_STEP_HZ


#: Orbit/clock variance (m²) assumed for GLONASS, whose messages carry no accuracy in RINEX
#: (RTKLIB's ERREPH_GLO = 5 m).
GLONASS_EPH_VAR_M2 = 5.0**2


def broadcast_variance(nav: NavData, sat: np.ndarray, eph_index: np.ndarray) -> np.ndarray:
    """Variance (m²) of the broadcast orbit and clock per row: the URA (GPS, QZSS, BeiDou) or
    SISA (Galileo) of the ephemeris used, squared; GLONASS gets :data:`GLONASS_EPH_VAR_M2`."""
    var = np.zeros(sat.shape)
    system = sat.astype("U1")
    for s in np.unique(system):
        rows = (system == s) & (eph_index >= 0)
        if s == "R":
            var[rows] = GLONASS_EPH_VAR_M2
            continue
        eph = nav.kepler.get(str(s))
        if eph is None or not rows.any():
            continue
        acc = np.asarray(eph.sv_accuracy_m, dtype=np.float64)[eph_index[rows]]
        var[rows] = np.where(np.isfinite(acc) & (acc > 0) & (acc < 1e3), acc, 0.0) ** 2
    return var


def code_frequency_hz(system: np.ndarray, code2: np.ndarray, f1: np.ndarray) -> np.ndarray:
    """Carrier frequency (Hz) of each row's second-frequency code, from its RINEX band digit
    (``'C2W'`` → GPS L2; GLONASS band 2: the G2 channel of the satellite's G1 carrier ``f1``);
    NaN for a band not known for the system."""
    f2 = np.full(code2.shape, np.nan)
    digit = np.array([c[1:2] for c in code2.tolist()], dtype="U1")
    for s_, bands in _BAND_HZ.items():
        for band, f in bands.items():
            f2[(system == s_) & (digit == band)] = f
    glo = system == "R"
    if glo.any():
        k = (f1[glo] - F_G1_BASE_HZ) / F_G1_STEP_HZ
        f2[glo] = F_G2_BASE_HZ + k * F_G2_STEP_HZ
    return f2


def _iono_free_group_delay(
    nav: NavData,
    system: np.ndarray,
    st: ephemeris.SatelliteStates,
    f1: np.ndarray,
    f2: np.ndarray,
) -> np.ndarray:
    """Group delay (s) to subtract from the broadcast clock for the ionosphere-free pair.

    GPS/QZSS: 0 (the clock refers to the L1/L2 P(Y) combination; C/A–P and L5 inter-signal
    corrections are not applied, ~1 ns); Galileo: 0 (the I/NAV or F/NAV clock refers to E1/E5b
    or E1/E5a; the other pairing differs by the BGD difference, ~1 ns); GLONASS: 0; BeiDou:
    the clock refers to B3I, so ``(f1² TGD1 − f2² TGD2)/(f1² − f2²)`` for B1I/B2I and
    ``f1² TGD1/(f1² − f3²)`` for B1I/B3I."""
    out = np.zeros(system.shape)
    rows = np.flatnonzero((system == "C") & (np.asarray(st.eph_index) >= 0))
    eph = nav.kepler.get("C")
    if rows.size and eph is not None:
        idx = np.asarray(st.eph_index)[rows]
        t1 = np.nan_to_num(np.asarray(eph.tgd_s, dtype=np.float64)[idx])
        t2 = np.nan_to_num(np.asarray(eph.tgd2_s, dtype=np.float64)[idx])
        a, b = f1[rows] ** 2, f2[rows] ** 2
        t2 = np.where(np.abs(f2[rows] - F_B3I_HZ) < 1.0, 0.0, t2)  # B3I: the reference
        out[rows] = (a * t1 - b * t2) / (a - b)
    return out


def build_observables(
    obs: ObsData, nav: NavData, options: ObservableOptions | None = None
) -> GnssObservables:
    """Select signals and compute satellite states for every epoch and satellite of ``obs``.

    Satellites without a usable ephemeris (none, unhealthy or too old), or without the carrier
    frequency (GLONASS without channel number), are dropped and counted in ``skipped``.
    """
    builder = ObservablesBuilder(nav, options)
    return builder.join([builder.add(obs)])


class ObservablesBuilder:
    """:func:`build_observables` over the chunks of a file (:class:`~tightnav.gnss.rinex.obs.
    ObsStream`), one at a time: :meth:`add` gives the observables of a chunk, :meth:`join`
    puts chunks' observables together, with the ``skipped`` counts and the carrier-phase
    columns as :func:`build_observables` gives them for the whole file."""

    def __init__(self, nav: NavData, options: ObservableOptions | None = None) -> None:
        self.nav = nav
        self.options = options or ObservableOptions()
        self._skips: list[tuple] = []
        self._any_phase = False
        self.n_rows = 0  #: rows of all chunks added so far

    def add(self, obs: ObsData) -> GnssObservables:
        """The observables of the epochs of ``obs`` (its ``skipped``: this chunk's counts;
        carrier-phase columns NaN where absent, unless iono-free)."""
        gobs, skips, any_phase = _build_part(obs, self.nav, self.options)
        self._skips += skips
        self._any_phase |= any_phase
        self.n_rows += gobs.sat.size
        return gobs

    @property
    def skipped(self) -> dict[str, int]:
        """What the chunks added so far skipped, counted over all of them."""
        return _format_skips(self._skips)

    def join(self, parts: Sequence[GnssObservables], consume: bool = False) -> GnssObservables:
        """The observables of ``parts`` (chunks from :meth:`add`, in epoch order) as one,
        ``skipped`` and the carrier-phase columns those of all chunks added; ``consume``: as
        :func:`concat_observables`."""
        g = concat_observables(parts, consume=consume)
        no_phase = self.options.iono == "iono-free" or not self._any_phase
        return replace(
            g,
            skipped=self.skipped,
            phase_cyc=None if no_phase else g.phase_cyc,
            lli=None if no_phase else g.lli,
        )


def concat_observables(parts: Sequence[GnssObservables], consume: bool = False) -> GnssObservables:
    """Observables of consecutive epochs (``parts`` in epoch order) as one (``skipped``: the
    first part's; a column that some parts lack is NaN there, LLI 0). With ``consume`` each
    column is taken from the parts once joined (the parts are left without it), so that the
    parts and the whole are not held at once: the peak is the whole and one column."""
    if len(parts) == 1:
        return parts[0]
    kw: dict[str, object] = {}
    rows = [p.sat.shape for p in parts]
    for name in GnssObservables.__dataclass_fields__:
        vals = [getattr(p, name) for p in parts]
        if consume and name != "skipped":  # the column taken from the parts
            for p in parts:
                setattr(p, name, None)
        if name == "epoch_start":
            offs = np.cumsum([0] + [int(v[-1]) for v in vals[:-1]])
            kw[name] = np.concatenate(
                [vals[0][:1]] + [v[1:] + o for v, o in zip(vals, offs, strict=True)]
            )
        elif name == "skipped":
            kw[name] = dict(vals[0])
        elif all(v is None for v in vals):
            kw[name] = None
        else:
            fill, dt = (0, np.int8) if name == "lli" else (np.nan, np.float64)
            kw[name] = np.concatenate(
                [
                    v if v is not None else np.full(shape, fill, dt)
                    for v, shape in zip(vals, rows, strict=True)
                ]
            )
    return GnssObservables(**kw)  # type: ignore[arg-type]


def _format_skips(items: Sequence[tuple]) -> dict[str, int]:
    """The ``skipped`` dict of :func:`build_observables` from :func:`_build_part`'s items of
    one or more chunks: ``(rank, kind, key, count, satellites)``; kind ``flag`` (counted
    once), ``count`` (added), ``excluded`` / ``noeph`` (added; the key lists the satellites
    of all chunks), in the order of ``rank``."""
    acc: dict[tuple, list] = {}
    for rank, kind, key, n, sats in items:
        a = acc.setdefault(rank, [kind, key, 0, set()])
        a[2] = max(a[2], n) if kind == "flag" else a[2] + n
        a[3].update(sats)
    out: dict[str, int] = {}
    for rank in sorted(acc):
        kind, key, n, sats = acc[rank]
        names = sorted(sats)
        if kind == "excluded":
            key = f"excluded by option ({', '.join(names)})"
        elif kind == "noeph":
            key = f"no valid ephemeris ({', '.join(names[:12])}{'…' if len(names) > 12 else ''})"
        out[key] = n
    return out


def _build_part(
    obs: ObsData, nav: NavData, opt: ObservableOptions
) -> tuple[GnssObservables, list[tuple], bool]:
    """:func:`build_observables` of one chunk: the observables (``skipped`` of the chunk;
    carrier phase NaN where absent, unless iono-free), the items of :func:`_format_skips` and
    whether any pseudorange had a carrier phase."""
    items: list[tuple] = []
    ep_list: list[np.ndarray] = []
    sat_list: list[np.ndarray] = []
    cols: dict[str, list[np.ndarray]] = {
        "pr": [],
        "dop": [],
        "snr": [],
        "code": [],
        "phase": [],
        "lli": [],
    }
    cols2: dict[str, list[np.ndarray]] = {"pr": [], "code": []}  # iono-free: second signal
    dual = opt.iono == "iono-free"
    for i_sys, system in enumerate(opt.systems):
        if system not in obs.sats:
            continue
        codes = opt.codes.get(system, DEFAULT_CODES[system])
        picked = _pick_signal_phase(obs, system, codes)
        if picked is None:
            items.append(
                (
                    (i_sys, 0),
                    "flag",
                    f"{system}: none of the codes {'/'.join(codes)} in the file",
                    1,
                    (),
                )
            )
            continue
        pr, dop, snr, which, phase, lli = picked
        if dual:
            codes2 = opt.codes2.get(system, DEFAULT_CODES2[system])
            picked2 = _pick_signal(obs, system, codes2)
            if picked2 is None:
                key = f"{system}: none of the second-frequency codes {'/'.join(codes2)}"
                items.append(((i_sys, 1), "count", key, int(np.isfinite(pr).sum()), ()))
                continue
            pr2, _, _, which2 = picked2
        sats = np.asarray(obs.sats[system], dtype="U3")
        excluded = np.isin(sats, np.asarray(opt.exclude_sats, dtype="U3"))
        if excluded.any():
            n_ex = int(np.isfinite(pr[:, excluded]).sum())
            items.append(((i_sys, 2), "excluded", "", n_ex, tuple(sats[excluded].tolist())))
            pr[:, excluded] = np.nan
        if dual:
            single = np.isfinite(pr) & ~np.isfinite(pr2)
            if single.any():
                key = f"{system}: no second-frequency pseudorange (iono-free)"
                items.append(((i_sys, 3), "count", key, int(single.sum()), ()))
                pr[single] = np.nan
        ei, si = np.nonzero(np.isfinite(pr))
        ep_list.append(ei)
        sat_list.append(sats[si])
        cols["pr"].append(pr[ei, si])
        cols["dop"].append(dop[ei, si])
        cols["snr"].append(snr[ei, si])
        cols["code"].append(np.asarray(codes, dtype="U3")[which[ei, si]])
        cols["phase"].append(phase[ei, si])
        cols["lli"].append(lli[ei, si])
        if dual:
            cols2["pr"].append(pr2[ei, si])
            cols2["code"].append(np.asarray(codes2, dtype="U3")[which2[ei, si]])
    if ep_list:
        ep = np.concatenate(ep_list)
        sat = np.concatenate(sat_list)
        pr = np.concatenate(cols["pr"])
        dop = np.concatenate(cols["dop"])
        snr = np.concatenate(cols["snr"])
        code = np.concatenate(cols["code"])
        phase = np.concatenate(cols["phase"])
        lli = np.concatenate(cols["lli"])
    else:
        ep = np.zeros(0, dtype=np.int64)
        sat = np.zeros(0, dtype="U3")
        pr = dop = snr = np.zeros(0)
        code = np.zeros(0, dtype="U3")
        phase = np.zeros(0)
        lli = np.zeros(0, dtype=np.int8)
    if dual and ep_list:
        pr2 = np.concatenate(cols2["pr"])
        code2 = np.concatenate(cols2["code"])
    else:
        pr2 = np.full(pr.shape, np.nan)
        code2 = np.full(pr.shape, "", dtype="U3")
    order = np.lexsort((sat, ep))
    ep, sat, pr, dop, snr, code, pr2, code2, phase, lli = (
        a[order] for a in (ep, sat, pr, dop, snr, code, pr2, code2, phase, lli)
    )
    system = sat.astype("U1")
    freq = np.full(sat.shape, np.nan)
    for s in np.unique(system):
        m = system == s
        freq[m] = _carrier_frequency(str(s), sat[m], obs, nav)

    t_rx = obs.t_gps_s[ep]
    # transmit time: t_tx = t_rx − P/c − dt_sv, the clock taken at the first estimate
    t_tx = t_rx - pr / C_MPS
    clk = ephemeris.satellite_clocks(nav, sat, t_tx)  # no orbit needed for the clock
    t_tx = t_tx - (clk.dt_sv_s - clk.tgd_s)
    st = ephemeris.satellite_states(nav, sat, t_tx)
    dt_sv = st.dt_sv_s - st.tgd_s
    if dual:
        f2 = code_frequency_hz(system, code2, freq)
        g = freq**2 / (freq**2 - f2**2)  # P_IF = g·P1 + (1 − g)·P2
        pr = g * pr + (1.0 - g) * pr2
        var_factor = g**2 + (1.0 - g) ** 2
        dt_sv = st.dt_sv_s - _iono_free_group_delay(nav, system, st, freq, f2)
    keep = np.asarray(st.valid, dtype=bool) & np.isfinite(freq)
    if dual:
        no_f2 = keep & ~np.isfinite(pr)
        if no_f2.any():
            key = "second-frequency carrier unknown (iono-free)"
            items.append(((len(opt.systems), 0), "count", key, int(no_f2.sum()), ()))
        keep &= np.isfinite(pr)
    n_noeph = int(np.count_nonzero(~np.asarray(st.valid, dtype=bool)))
    if n_noeph:
        bad = np.unique(sat[~np.asarray(st.valid, dtype=bool)])
        items.append(((len(opt.systems), 1), "noeph", "", n_noeph, tuple(bad.tolist())))
    n_nofreq = int(np.count_nonzero(np.asarray(st.valid, dtype=bool) & ~np.isfinite(freq)))
    if n_nofreq:
        key = "GLONASS without frequency channel"
        items.append(((len(opt.systems), 2), "count", key, n_nofreq, ()))
    sv_var = broadcast_variance(nav, sat, np.asarray(st.eph_index))
    counts = np.bincount(ep[keep], minlength=obs.n_epochs)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    gobs = GnssObservables(
        t_rx_gps_s=np.asarray(obs.t_gps_s, dtype=np.float64),
        epoch_start=start,
        sat=sat[keep],
        system=system[keep],
        code=code[keep],
        freq_hz=freq[keep],
        pseudorange_raw_m=pr[keep],
        doppler_hz=dop[keep],
        cn0_dbhz=snr[keep],
        t_tx_gps_s=t_tx[keep],
        r_ej_e=np.asarray(st.r_ej_e)[keep],
        v_ej_e=np.asarray(st.v_ej_e)[keep],
        dt_sv_s=dt_sv[keep],
        ddt_sv_sps=np.asarray(st.ddt_sv_sps)[keep],
        sv_var_m2=np.asarray(sv_var, dtype=np.float64)[keep],
        skipped=_format_skips(items),
        code2=code2[keep] if dual else None,
        pr_var_factor=var_factor[keep] if dual else None,
        phase_cyc=None if dual else phase[keep],
        lli=None if dual else lli[keep],
    )
    return gobs, items, bool(np.isfinite(phase).any())


@dataclass
class LineOfSight:
    """Geometry between receiver and satellites, Earth rotation during signal travel included."""

    range_m: np.ndarray  #: geometric range ρ (m)
    u_as_e: np.ndarray  #: unit line of sight receiver -> satellite, (..., 3)
    r_ej_rx_e: np.ndarray  #: satellite position resolved in the ECEF frame at reception
    v_ej_rx_e: np.ndarray  #: satellite velocity, same frame


def line_of_sight(
    r_ea_e: np.ndarray, r_ej_e: np.ndarray, v_ej_e: np.ndarray | None = None
) -> LineOfSight:
    """Range and line of sight with the Sagnac effect, exact rotation form (Groves 8.34–8.36).

    ``r_ea_e`` (..., 3) broadcasts against the satellite arrays (..., 3). The signal travel
    time is taken from the geometric range itself (one fixed-point step, error < 1e-9 m).
    The velocity returned includes the frame rotation, so that the range rate is
    ``u · (v_ej_rx_e − (v_ea_e + Ω r_ea_e))`` with :func:`range_rate`.
    """
    r_ej_e = np.asarray(r_ej_e, dtype=np.float64)
    r_ea_e = np.asarray(r_ea_e, dtype=np.float64)
    d0 = r_ej_e - r_ea_e
    tau = np.sqrt(_dot3(d0, d0)) / C_MPS
    # Sagnac rotation about z by ω_ie·τ (as corrections.sagnac_rotation), cos/sin shared by
    # the position and the velocity
    th = OMEGA_IE_RADPS * tau
    c, s = np.cos(th), np.sin(th)
    sx, sy = r_ej_e[..., 0], r_ej_e[..., 1]
    r_rot = np.empty(np.broadcast_shapes(r_ej_e.shape, th.shape + (3,)))
    r_rot[..., 0] = c * sx + s * sy
    r_rot[..., 1] = -s * sx + c * sy
    r_rot[..., 2] = r_ej_e[..., 2]
    d = r_rot - r_ea_e
    rng = np.sqrt(_dot3(d, d))
    u = d / np.where(rng > 0, rng, 1.0)[..., None]
    if v_ej_e is None:
        v_rot = np.zeros_like(r_rot)
    else:
        # C (v + Ω r) of Groves (8.45), i.e. inertial-frame velocity of the satellite
        v = np.asarray(v_ej_e, dtype=np.float64)
        vx = v[..., 0] + OMEGA_IE_RADPS * -sy
        vy = v[..., 1] + OMEGA_IE_RADPS * sx
        v_rot = np.empty(np.broadcast_shapes(v.shape, r_ej_e.shape, th.shape + (3,)))
        v_rot[..., 0] = c * vx + s * vy
        v_rot[..., 1] = -s * vx + c * vy
        v_rot[..., 2] = v[..., 2]
    return LineOfSight(range_m=rng, u_as_e=u, r_ej_rx_e=r_rot, v_ej_rx_e=v_rot)


def _los_components(
    r_ea_e: np.ndarray, sx: np.ndarray, sy: np.ndarray, sz: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Range and unit line of sight (x, y, z components) of :func:`line_of_sight`, the same
    arithmetic for receivers ``r_ea_e`` (B, 3) and satellite coordinates given as separate
    (B, S) arrays (contiguous components are much faster than (B, S, 3) for the solver)."""
    rx, ry, rz = r_ea_e[:, 0:1], r_ea_e[:, 1:2], r_ea_e[:, 2:3]
    dx, dy, dz = sx - rx, sy - ry, sz - rz
    tau = np.sqrt(dx * dx + dy * dy + dz * dz) / C_MPS
    th = OMEGA_IE_RADPS * tau  # Sagnac rotation as corrections.sagnac_rotation
    c, s = np.cos(th), np.sin(th)
    dx = c * sx + s * sy - rx
    dy = -s * sx + c * sy - ry
    rng = np.sqrt(dx * dx + dy * dy + dz * dz)
    den = np.where(rng > 0, rng, 1.0)
    return rng, dx / den, dy / den, dz / den


def _enu_el_az(
    C: np.ndarray, ux: np.ndarray, uy: np.ndarray, uz: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Elevation and azimuth (rad) of unit vectors (components ``ux``, ``uy``, ``uz``) with the
    ECEF-to-ENU matrices ``C`` (..., 1, 3, 3) that broadcast against them."""
    east = C[..., 0, 0] * ux + C[..., 0, 1] * uy + C[..., 0, 2] * uz
    north = C[..., 1, 0] * ux + C[..., 1, 1] * uy + C[..., 1, 2] * uz
    up = C[..., 2, 0] * ux + C[..., 2, 1] * uy + C[..., 2, 2] * uz
    el = np.arcsin(np.clip(up, -1.0, 1.0))
    az = np.mod(np.arctan2(east, north), 2.0 * np.pi)
    return el, az


def light_time_factor(los: LineOfSight) -> np.ndarray:
    """``1 / (1 + u·v_j/c)``: the rate of the transmit time per receive time seen in a range
    rate (``a = u · C(v_j + Ω r_j)``; 1 − 3e-6 … 1 + 3e-6), the factor of :func:`range_rate` and
    of its derivatives."""
    return 1.0 / (1.0 + _dot3(los.u_as_e, los.v_ej_rx_e) / C_MPS)


def range_rate(los: LineOfSight, r_ea_e: np.ndarray, v_ea_e: np.ndarray) -> np.ndarray:
    """Predicted range rate (m/s) of Groves (8.45) with the light-time factor:
    ``u·[C(v_j + Ω r_j) − (v_a + Ω r_a)] / (1 + u·C(v_j + Ω r_j)/c)`` — the change of the
    signal travel time makes the transmit time run at 1 − dτ/dt (up to 3 mm/s;
    :func:`tightnav.gnss.corrections.range_rate_sagnac` with ``light_time=True``, as the
    simulators)."""
    r = np.asarray(r_ea_e, dtype=np.float64)
    v = np.asarray(v_ea_e, dtype=np.float64)
    u = los.u_as_e
    vj = los.v_ej_rx_e
    if r.shape == (3,) and v.shape == (3,):  # one receiver: plain floats
        rx, ry, _ = r.tolist()
        vx, vy, vz = v.tolist()
        a = u[..., 0] * vj[..., 0] + u[..., 1] * vj[..., 1] + u[..., 2] * vj[..., 2]
        b = (
            u[..., 0] * (vx + OMEGA_IE_RADPS * -ry)
            + u[..., 1] * (vy + OMEGA_IE_RADPS * rx)
            + u[..., 2] * vz
        )
        return (a - b) / (1.0 + a / C_MPS)
    w = np.stack([-r[..., 1], r[..., 0], np.zeros_like(r[..., 0])], axis=-1)
    v_a = v + OMEGA_IE_RADPS * w
    a = _dot3(u, vj)
    return (a - _dot3(u, v_a)) / (1.0 + a / C_MPS)


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over the last axis (length 3), written out (faster than einsum here)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def elevation_azimuth_from_los(
    r_ea_e: np.ndarray, u_as_e: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Elevation, azimuth (rad) of lines of sight ``u_as_e`` (..., n, 3) from receivers
    ``r_ea_e`` (..., 3); also returns the receivers' latitude, longitude and height."""
    L, lam, h = ecef_to_geodetic(r_ea_e)
    C = C_e_enu(L, lam)
    if np.ndim(L) > 0:
        C = C[..., None, :, :]  # (..., 1, 3, 3): one per receiver
    el, az = _enu_el_az(C, u_as_e[..., 0], u_as_e[..., 1], u_as_e[..., 2])
    return el, az, np.asarray(L), np.asarray(lam), np.asarray(h)


def atmospheric_delays(
    nav: NavData,
    system: np.ndarray,
    freq_hz: np.ndarray,
    t_gps_s: np.ndarray | float,
    L_b: np.ndarray,
    lambda_b: np.ndarray,
    h_b: np.ndarray,
    el_rad: np.ndarray,
    az_rad: np.ndarray,
    options: ObservableOptions,
) -> tuple[np.ndarray, np.ndarray]:
    """Ionospheric and tropospheric slant delays (m) for arrays of any common shape.

    Ionosphere: GPS Klobuchar (IS-GPS-200) scaled by (f_L1/f)² for GPS, Galileo, QZSS and
    GLONASS; the BeiDou Klobuchar variant with the BDS coefficients for BeiDou when the
    navigation header has them (else GPS Klobuchar scaled to B1I). Troposphere: Saastamoinen
    zenith delays with the standard atmosphere, mapped with Niell's functions (default) or
    RTKLIB's 1/cos z. Receivers far from the Earth's surface (|h| > 100 km, e.g.
    the first SPP iterate at the Earth's centre) get no atmospheric corrections.
    """
    shape = np.broadcast(system, el_rad).shape
    iono = np.zeros(shape)
    tropo = np.zeros(shape)
    near = np.broadcast_to(np.abs(h_b) < 100e3, shape) & (np.broadcast_to(el_rad, shape) > 0)
    if not near.any():
        return iono, tropo
    sysb = np.broadcast_to(system, shape)
    fb = np.broadcast_to(freq_hz, shape)
    rx = (np.asarray(L_b), np.asarray(lambda_b), np.asarray(h_b), np.asarray(t_gps_s))
    if options.iono == "klobuchar":
        alpha = nav.iono.get("GPSA")
        beta = nav.iono.get("GPSB")
        bds_a = nav.iono.get("BDSA")
        bds_b = nav.iono.get("BDSB")
        use_bds = near & (sysb == "C") & (bds_a is not None) & (bds_b is not None)
        use_gps = near & ~use_bds
        if alpha is not None and beta is not None and use_gps.any():
            iono = _where_evaluated(
                use_gps,
                iono,
                lambda L, lam, h, t, e, a, f: (
                    corrections.klobuchar_gps(alpha, beta, L, lam, e, a, t) * (F_L1_HZ / f) ** 2
                ),
                rx,
                (el_rad, az_rad, fb),
            )
        if use_bds.any():
            iono = _where_evaluated(
                use_bds,
                iono,
                lambda L, lam, h, t, e, a, f: (
                    corrections.klobuchar_bds(bds_a, bds_b, L, lam, e, a, t) * (F_B1I_HZ / f) ** 2
                ),
                rx,
                (el_rad, az_rad, fb),
            )
    if options.tropo == "saastamoinen":
        if np.ndim(t_gps_s) == 0:
            t_doy = float(t_gps_s)
        else:
            t_doy = float(np.min(np.broadcast_to(t_gps_s, shape)[near]))  # Niell's seasonal term
        tropo = _where_evaluated(
            near,
            tropo,
            lambda L, lam, h, t, e, a, f: corrections.saastamoinen(
                L, h, e, mapping=options.tropo_mapping, t_gps_s=t_doy
            ),
            rx,
            (el_rad, az_rad, fb),
        )
    return iono, tropo


#: Stand-in elevation, azimuth and frequency for the elements a dense evaluation does not use.
_SAFE_SAT_VALUES = (np.pi / 2.0, 0.0, F_L1_HZ)


def _where_evaluated(
    mask: np.ndarray,
    out: np.ndarray,
    func: Callable[..., np.ndarray],
    rx: tuple[np.ndarray, ...],
    sat: tuple[np.ndarray, ...],
) -> np.ndarray:
    """``out`` with ``func(*rx, *sat)`` written where ``mask`` is true.

    The model is evaluated element by element either way (same numbers): when most elements
    are wanted, on the whole arrays — receiver quantities ``rx`` unbroadcast, so that what
    depends only on the receiver is computed once per receiver, and stand-in values in the
    satellite quantities ``sat`` where the mask is false; otherwise on the masked elements.
    """
    shape = out.shape
    if mask.all():  # every element wanted: no stand-ins needed
        with np.errstate(all="ignore"):
            val = np.asarray(func(*rx, *sat), dtype=np.float64)
        return val if val.shape == shape else np.broadcast_to(val, shape).copy()
    if np.count_nonzero(mask) * 4 >= 3 * mask.size:
        safe = [np.where(mask, x, fill) for x, fill in zip(sat, _SAFE_SAT_VALUES, strict=True)]
        with np.errstate(all="ignore"):  # receivers far from the Earth, padding
            val = np.broadcast_to(func(*rx, *safe), shape)
        return np.where(mask, val, out)
    res = out.copy()
    res[mask] = func(
        *(np.broadcast_to(x, shape)[mask] for x in rx),
        *(np.broadcast_to(x, shape)[mask] for x in sat),
    )
    return res


_EMPTY = np.zeros(0)


def _f64(a: np.ndarray | None) -> np.ndarray:
    """C-contiguous float64 (one signature for the compiled calls); None: empty."""
    return _EMPTY if a is None else np.ascontiguousarray(a, dtype=np.float64)


def atmosphere_args(t_rx_gps_s: float, nav: NavData, opt: ObservableOptions) -> tuple:
    """The atmosphere arguments of :func:`tightnav.gnss.epoch_kernels.correct_epoch_nb` for an
    epoch at ``t_rx_gps_s``: ``(iono_mode, gps_a, gps_b, bds_a, bds_b, tropo_mode, doy,
    niell)`` as ``opt`` asks for them (the navigation data's ionosphere read only for
    Klobuchar; the day of year only for the Niell mapping)."""
    from . import epoch_kernels as ek

    iono_mode = ek.IONO_KLOBUCHAR if opt.iono == "klobuchar" else ek.IONO_NONE
    iono = nav.iono if iono_mode == ek.IONO_KLOBUCHAR else {}  # nav read only when needed
    if opt.tropo != "saastamoinen":
        tropo_mode, doy = ek.TROPO_NONE, 0.0
    elif opt.tropo_mapping == "niell":
        tropo_mode, doy = ek.TROPO_NIELL, corrections.day_of_year(float(t_rx_gps_s))
    else:
        tropo_mode, doy = ek.TROPO_COSZ, 0.0
    return (
        iono_mode, _f64(iono.get("GPSA")), _f64(iono.get("GPSB")), _f64(iono.get("BDSA")),
        _f64(iono.get("BDSB")), tropo_mode, doy, ek.NIELL_TABLES,
    )  # fmt: skip


def _correct_epoch_compiled(
    gobs: GnssObservables,
    k: int,
    sl: slice,
    nav: NavData,
    r_ea_e: np.ndarray,
    opt: ObservableOptions,
) -> tuple[np.ndarray, ...]:
    """``(el, az, iono, tropo, pr, rr)`` of epoch ``k`` (rows ``sl``) for the receiver at
    ``r_ea_e``: :func:`line_of_sight`, :func:`elevation_azimuth_from_los`,
    :func:`atmospheric_delays` and the corrected pseudoranges and range rates in one compiled
    call (:func:`tightnav.gnss.epoch_kernels.correct_epoch_nb`, imported at the first call)."""
    from . import epoch_kernels as ek

    c = _f64
    t = float(gobs.t_rx_gps_s[k])
    return ek.correct_epoch_nb(
        c(r_ea_e), c(gobs.r_ej_e[sl]), c(gobs.v_ej_e[sl]), c(gobs.pseudorange_raw_m[sl]),
        c(gobs.dt_sv_s[sl]), c(gobs.doppler_hz[sl]), c(gobs.freq_hz[sl]),
        c(gobs.ddt_sv_sps[sl]), np.ascontiguousarray(gobs.system[sl] == "C"), t,
        *atmosphere_args(t, nav, opt),
    )  # fmt: skip


def correct_epoch(
    gobs: GnssObservables,
    k: int,
    nav: NavData,
    r_ea_e: np.ndarray,
    options: ObservableOptions | None = None,
    apply_masks: bool = True,
) -> EpochMeasurements:
    """The seed's GNSS TC record of epoch ``k`` for a receiver near ``r_ea_e`` (m).

    Elevation/azimuth and the atmospheric delays use ``r_ea_e`` (an SPP or INS position is
    good enough: a 10 m error changes them by millimetres). With ``apply_masks`` the
    satellites below the elevation mask or under the C/N0 mask are removed. The corrections
    are those of :func:`line_of_sight`, :func:`elevation_azimuth_from_los` and
    :func:`atmospheric_delays`, computed in one compiled call
    (:mod:`tightnav.gnss.epoch_kernels`).
    """
    opt = options or ObservableOptions()
    sl = gobs.rows(k)
    el, az, iono, tropo, pr, rr = _correct_epoch_compiled(gobs, k, sl, nav, r_ea_e, opt)
    meas = EpochMeasurements(
        t_rx_gps_s=float(gobs.t_rx_gps_s[k]),
        sat=gobs.sat[sl],
        system=gobs.system[sl],
        pseudorange_m=pr,
        range_rate_mps=rr,  # as GnssObservables.range_rate_mps, on this epoch's rows only
        r_ej_e=gobs.r_ej_e[sl],
        v_ej_e=gobs.v_ej_e[sl],
        dt_sv_s=gobs.dt_sv_s[sl],
        ddt_sv_sps=gobs.ddt_sv_sps[sl],
        el_rad=el,
        az_rad=az,
        cn0_dbhz=gobs.cn0_dbhz[sl],
        iono_m=iono,
        tropo_m=tropo,
        sv_var_m2=gobs.sv_var_m2[sl],
        pr_var_factor=None if gobs.pr_var_factor is None else gobs.pr_var_factor[sl],
    )
    if not apply_masks:
        return meas
    keep = el >= np.radians(opt.elevation_mask_deg)
    if opt.cn0_mask_dbhz > 0:
        keep &= ~(gobs.cn0_dbhz[sl] < opt.cn0_mask_dbhz)
    return meas if keep.all() else select(meas, keep)


def select(meas: EpochMeasurements, keep: np.ndarray) -> EpochMeasurements:
    """A copy of ``meas`` with only the satellites where ``keep`` is true."""
    kw = {}
    for name in meas.__dataclass_fields__:
        v = getattr(meas, name)
        kw[name] = v[keep] if isinstance(v, np.ndarray) else v
    return EpochMeasurements(**kw)
