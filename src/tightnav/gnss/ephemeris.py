"""Broadcast ephemeris: selection, satellite position, velocity and clock, vectorised.

Orbits
    GPS, Galileo, QZSS, BeiDou MEO/IGSO: the Keplerian broadcast model of IS-GPS-200 (20.3.3.4.3),
    each system with its own GM and Earth rotation rate (:mod:`tightnav.constants`); Kepler's
    equation is solved by Newton iteration to |ΔE| < 1e-13 rad.
    BeiDou GEO (C01–C05, C59–C63): BDS-SIS-ICD 5.2.4.12 — the orbit is computed in an inertial-
    like frame (no Earth rotation in Ω_k other than at t_oe), rotated by −5° about x and then by
    ω_e·t_k about z.
    GLONASS: the PZ-90 equations of motion (central term, J2, Earth rotation terms in the
    rotating frame) plus the broadcast luni-solar acceleration, integrated by fourth-order
    Runge–Kutta from t_b with steps of at most 60 s (as RTKLIB). PZ-90.11 is used as WGS84
    (the difference is at the centimetre level).

Positions are ECEF at the transmit time (the Earth-fixed frame of the instant of transmission,
no Sagnac rotation; see :func:`tightnav.gnss.corrections.sagnac_rotation`).

Satellite clock (IS-GPS-200 20.3.3.3.3.1), with t_k = t − t_oc::

    dt_sv_s    = af0 + af1·t_k + af2·t_k² + Δt_r,     Δt_r = F·e·√A·sin E,  F = −2√μ / c²
    ddt_sv_sps = af1 + 2·af2·t_k + F·e·√A·cos E·Ė,    Ė = n / (1 − e·cos E)

The seed's single-frequency formulas are ``sat_clk = af0 + af1·tk + af2·tk² − tgd`` and
``rate_clock = af1 + af2·tk``. Here ``sat_clk = dt_sv_s − tgd_s`` except that ``dt_sv_s``
also contains the relativistic term Δt_r (the seed applies it elsewhere, "relativistic delay"),
and ``ddt_sv_sps`` is the exact time derivative: the derivative of af2·t_k² is 2·af2·t_k (the seed
omits the 2; the difference is below 1e-15 s/s for typical af2) plus the derivative of Δt_r
(up to ~1e-12 s/s, i.e. ~0.3 mm/s in range rate). The group delay is *not* in ``dt_sv_s``:
a single-frequency L1/E1/B1I user subtracts ``tgd_s`` (dt_L1 = dt_sv_s − tgd_s).
GLONASS: dt_sv_s = −τ_n + γ_n·(t − t_b), ddt_sv_sps = γ_n (relativity is in the broadcast clock).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..constants import (
    C_MPS,
    GLO_A_M,
    GLO_J2,
    GM_BDS_M3PS2,
    GM_GAL_M3PS2,
    GM_GLO_M3PS2,
    GM_GPS_M3PS2,
    GM_QZS_M3PS2,
    OMEGA_E_BDS_RADPS,
    OMEGA_E_GAL_RADPS,
    OMEGA_E_GLO_RADPS,
    OMEGA_E_GPS_RADPS,
    OMEGA_E_QZS_RADPS,
)
from .rinex.nav import GlonassEphemeris, KeplerEphemeris, NavData

__all__ = [
    "MAX_DTOE_S",
    "SatelliteStates",
    "glonass_orbit",
    "is_bds_geo",
    "kepler_clock",
    "kepler_orbit",
    "satellite_clocks",
    "satellite_states",
    "satellite_states_from_pseudorange",
    "select_ephemeris",
    "transmit_time",
]

#: Maximum |t − t_oe| (s) for which an ephemeris is used (RTKLIB MAXDTOE values; GPS's 7200 s
#: is a 4 h window centred on t_oe, i.e. the 2 h curve fit plus a margin on each side).
MAX_DTOE_S: dict[str, float] = {"G": 7200.0, "J": 7200.0, "E": 14400.0, "C": 21600.0, "R": 1800.0}
#: Gravitational constant per system (m³/s²).
GM_M3PS2: dict[str, float] = {
    "G": GM_GPS_M3PS2,
    "J": GM_QZS_M3PS2,
    "E": GM_GAL_M3PS2,
    "C": GM_BDS_M3PS2,
    "R": GM_GLO_M3PS2,
}
#: Earth rotation rate per system (rad/s).
OMEGA_E_RADPS: dict[str, float] = {
    "G": OMEGA_E_GPS_RADPS,
    "J": OMEGA_E_QZS_RADPS,
    "E": OMEGA_E_GAL_RADPS,
    "C": OMEGA_E_BDS_RADPS,
    "R": OMEGA_E_GLO_RADPS,
}
#: Galileo data-source bits (RINEX 3): I/NAV (E1-B, E5b-I), F/NAV (E5a-I), clock pair.
GAL_INAV_BITS = 0b101
GAL_FNAV_BITS = 0b010
GAL_CLOCK_E5A_BIT = 1 << 8
GAL_CLOCK_E5B_BIT = 1 << 9

_KEPLER_TOL_RAD = 1e-13
_GEO_INCL_RAD = math.radians(-5.0)
_GLO_STEP_S = 60.0


def is_bds_geo(sat: str | Sequence[str] | np.ndarray) -> np.ndarray | bool:
    """True for BeiDou GEO satellites (PRN 1–5 and 59–63)."""
    arr = np.atleast_1d(np.asarray(sat, dtype="<U3"))
    # decode each distinct id once (arrays of observations repeat a few dozen ids)
    uniq, inverse = _unique_ids(arr.ravel())
    prn = np.array([int(s[1:]) if s[:1] == "C" else 0 for s in uniq.tolist()], dtype=np.int64)
    geo = (uniq.astype("<U1") == "C") & (((prn >= 1) & (prn <= 5)) | ((prn >= 59) & (prn <= 63)))
    out = geo[inverse.reshape(arr.shape)]
    return bool(out[0]) if np.ndim(sat) == 0 else out


def _healthy(system: str, health: np.ndarray, data_source: np.ndarray) -> np.ndarray:
    """Health test per system.

    GPS, BeiDou, GLONASS: the broadcast flag must be 0. QZSS: bit 0 (L1C/B signal, masked by
    RTKLIB as well) is ignored. Galileo SVH bits (RINEX 3: 0 E1-B DVS, 1–2 E1-B HS, 3 E5a DVS,
    4–5 E5a HS, 6 E5b DVS, 7–8 E5b HS): an I/NAV record needs its E1-B bits 0, an F/NAV-only
    record its E5a bits 0.
    """
    h = np.asarray(health, dtype=np.int64)
    if system == "J":
        return (h & ~1) == 0
    if system == "E":
        inav = (np.asarray(data_source) & GAL_INAV_BITS) != 0
        mask = np.where(inav, 0x007, 0x038)
        return (h & mask) == 0
    return h == 0


def _galileo_kind(data_source: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ds = np.asarray(data_source, dtype=np.int64)
    return (ds & GAL_INAV_BITS) != 0, (ds & GAL_FNAV_BITS) != 0


def _unique_ids(arr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(arr, return_inverse=True)`` for an array of satellite ids; ``<U3`` ids are
    packed into one integer each first (sorting integers is several times faster)."""
    if arr.dtype == np.dtype("<U3") and arr.ndim == 1:
        cp = np.ascontiguousarray(arr).view(np.uint32).reshape(-1, 3).astype(np.int64)
        code = (cp[:, 0] << 42) | (cp[:, 1] << 21) | cp[:, 2]
        _, first, inverse = np.unique(code, return_index=True, return_inverse=True)
        return arr[first], inverse.reshape(-1)
    uniq, inverse = np.unique(arr, return_inverse=True)
    return uniq, inverse.reshape(-1)


def select_ephemeris(
    nav: NavData,
    sats: Sequence[str],
    t_gps_s: float | np.ndarray,
    iode: Mapping[str, int] | None = None,
    *,
    galileo_nav: str = "inav",
    max_dtoe_s: Mapping[str, float] | None = None,
) -> np.ndarray:
    """Index of the ephemeris record to use for each satellite at GPS time ``t_gps_s``.

    Rules (RTKLIB ``seleph`` style): healthy records only (see :func:`_healthy`), |t − t_oe| ≤
    ``MAX_DTOE_S[system]`` + 1 s (GLONASS: |t − t_b|), the closest t_oe wins and ties go to the
    later record (later t_oe, then later transmission time). Galileo: records of the preferred
    message type (``galileo_nav='inav'`` for E1 users, ``'fnav'``, or ``'any'``) are chosen when a
    valid one exists, the other type otherwise.

    Args:
        nav: navigation data.
        sats: satellite ids (``'G05'``, ``'R12'``, …).
        t_gps_s: GPS time (s since GPS epoch), scalar or one per satellite.
        iode: optional required issue of data per satellite (e.g. to keep the ephemeris used by
            a correction stream); satellites absent from the mapping select freely.
        galileo_nav: Galileo message preference.
        max_dtoe_s: overrides of the validity per system letter.

    Returns:
        (N,) int array: index into ``nav.kepler[system]`` (or ``nav.glonass`` for ``'R'``
        satellites), −1 when no usable ephemeris exists.
    """
    if galileo_nav not in ("inav", "fnav", "any"):
        raise ValueError("galileo_nav must be 'inav', 'fnav' or 'any'")
    arr = np.asarray(sats) if isinstance(sats, np.ndarray) else np.asarray(list(sats), dtype=str)
    n = arr.shape[0]
    t = np.broadcast_to(np.asarray(t_gps_s, dtype=np.float64), (n,))
    lim = dict(MAX_DTOE_S)
    if max_dtoe_s:
        lim.update(max_dtoe_s)
    out = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return out
    # one vectorised pass per distinct satellite over all its requested times
    uniq, inverse = _unique_ids(arr)
    ttm_all: dict[str, np.ndarray] = {}
    order = np.argsort(inverse, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(inverse, minlength=uniq.size))])
    for u, sat in enumerate(uniq.tolist()):
        system = sat[:1]
        eph: KeplerEphemeris | GlonassEphemeris | None
        if system == "R":
            eph = nav.glonass
        else:
            eph = nav.kepler.get(system)
        if eph is None or system not in lim:
            continue
        idx = eph.indices_of(sat)
        if idx.size == 0:
            continue
        if system == "R":
            tref = eph.toc_gps_s[idx]
            ok0 = eph.health[idx] == 0
            ttm = eph.toc_gps_s[idx]
        else:
            tref = eph.toe_gps_s[idx]
            ok0 = _healthy(system, eph.health[idx], eph.data_source[idx])
            if system not in ttm_all:
                ttm_all[system] = np.nan_to_num(eph.ttm_gps_s, nan=-np.inf)
            ttm = ttm_all[system][idx]
            if iode is not None and sat in iode:
                ok0 &= eph.iode[idx] == int(iode[sat])
        rows = order[bounds[u] : bounds[u + 1]]
        dt = np.abs(t[rows][:, None] - tref[None, :])  # (rows, records)
        ok = ok0[None, :] & (dt <= lim[system] + 1.0)
        if system == "E" and galileo_nav != "any":
            inav, fnav = _galileo_kind(eph.data_source[idx])
            pref = inav if galileo_nav == "inav" else fnav
            ok = np.where(np.any(ok & pref, axis=1)[:, None], ok & pref, ok)
        has = ok.any(axis=1)
        if not has.any():
            continue
        # closest reference time; ties -> later t_oe, then later transmission time, then the
        # later record: the rank of each record in that (t_oe, ttm, position) order
        rank = np.empty(idx.size, dtype=np.int64)
        rank[np.lexsort((np.arange(idx.size), ttm, tref))] = np.arange(idx.size)
        dmin = np.where(ok, dt, np.inf).min(axis=1)
        score = np.where(ok & (dt == dmin[:, None]), rank, -1)
        pick = np.argmax(score, axis=1)
        out[rows[has]] = idx[pick[has]]
    return out


def _solve_kepler(M: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Eccentric anomaly E from mean anomaly M (rad) by Newton iteration to 1e-13 rad."""
    E = M.copy()
    for _ in range(30):
        dE = (E - e * np.sin(E) - M) / (1.0 - e * np.cos(E))
        E = E - dE
        if np.all(np.abs(dE) < _KEPLER_TOL_RAD):
            break
    return E


def _kepler_anomaly(
    eph: KeplerEphemeris, idx: np.ndarray, t_gps_s: np.ndarray, system: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Semi-major axis A, eccentricity e, corrected mean motion n, time from t_oe t_k and
    eccentric anomaly E of records ``idx`` at GPS times ``t_gps_s``."""
    t = np.asarray(t_gps_s, dtype=np.float64)
    A = eph.sqrt_a[idx] ** 2
    e = eph.e[idx]
    n0 = np.sqrt(GM_M3PS2[system] / A**3)
    tk = t - eph.toe_gps_s[idx]
    n = n0 + eph.delta_n[idx]
    M = eph.m0[idx] + n * tk
    return A, e, n, tk, _solve_kepler(M, e)


def kepler_orbit(
    eph: KeplerEphemeris,
    idx: np.ndarray,
    t_gps_s: np.ndarray,
    system: str,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ECEF position/velocity of Keplerian records ``idx`` at GPS times ``t_gps_s``.

    BeiDou GEO records are recognised from the satellite id. Velocity is the analytic time
    derivative of the position formulas.

    Returns:
        r_ej_e (N, 3) m, v_ej_e (N, 3) m/s, eccentric anomaly E (N,) rad and its rate Ė (rad/s).
    """
    idx = np.asarray(idx, dtype=np.int64)
    we = OMEGA_E_RADPS[system]
    A, e, n, tk, E = _kepler_anomaly(eph, idx, t_gps_s, system)
    sinE, cosE = np.sin(E), np.cos(E)
    den = 1.0 - e * cosE
    Edot = n / den
    sq = np.sqrt(1.0 - e * e)
    nu = np.arctan2(sq * sinE, cosE - e)
    phi = nu + eph.omega[idx]
    s2, c2 = np.sin(2.0 * phi), np.cos(2.0 * phi)
    cus, cuc = eph.cus[idx], eph.cuc[idx]
    crs, crc = eph.crs[idx], eph.crc[idx]
    cis, cic = eph.cis[idx], eph.cic[idx]
    u = phi + cus * s2 + cuc * c2
    r = A * den + crs * s2 + crc * c2
    inc = eph.i0[idx] + cis * s2 + cic * c2 + eph.idot[idx] * tk
    phidot = Edot * sq / den
    udot = phidot * (1.0 + 2.0 * (cus * c2 - cuc * s2))
    rdot = A * e * sinE * Edot + 2.0 * phidot * (crs * c2 - crc * s2)
    incdot = eph.idot[idx] + 2.0 * phidot * (cis * c2 - cic * s2)
    cu, su = np.cos(u), np.sin(u)
    xp, yp = r * cu, r * su
    xpdot = rdot * cu - r * udot * su
    ypdot = rdot * su + r * udot * cu

    if system == "C":
        geo = np.asarray(is_bds_geo(eph.sat), dtype=bool)[idx]  # per record, then per row
    else:
        geo = np.zeros(idx.shape, dtype=bool)
    # Ω_k: rotating (ECEF) node for normal satellites, inertial-like node for BeiDou GEO
    omega_rate = eph.omega_dot[idx] - np.where(geo, 0.0, we)
    Om = eph.omega0[idx] + omega_rate * tk - we * eph.toe_sow[idx]
    cO, sO = np.cos(Om), np.sin(Om)
    ci, si = np.cos(inc), np.sin(inc)
    X = xp * cO - yp * ci * sO
    Y = xp * sO + yp * ci * cO
    Z = yp * si
    Xd = xpdot * cO - ypdot * ci * sO + yp * si * sO * incdot - Y * omega_rate
    Yd = xpdot * sO + ypdot * ci * cO - yp * si * cO * incdot + X * omega_rate
    Zd = ypdot * si + yp * ci * incdot
    r_e = np.stack([X, Y, Z], axis=-1)
    v_e = np.stack([Xd, Yd, Zd], axis=-1)
    if np.any(geo):
        g = np.flatnonzero(geo)
        cx, sx = math.cos(_GEO_INCL_RAD), math.sin(_GEO_INCL_RAD)
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, sx], [0.0, -sx, cx]])
        rg = r_e[g] @ Rx.T
        vg = v_e[g] @ Rx.T
        th = we * tk[g]
        ct, st = np.cos(th), np.sin(th)
        x, y = rg[:, 0], rg[:, 1]
        vx, vy = vg[:, 0], vg[:, 1]
        r_e[g, 0] = ct * x + st * y
        r_e[g, 1] = -st * x + ct * y
        r_e[g, 2] = rg[:, 2]
        v_e[g, 0] = ct * vx + st * vy + we * (-st * x + ct * y)
        v_e[g, 1] = -st * vx + ct * vy + we * (-ct * x - st * y)
        v_e[g, 2] = vg[:, 2]
    return r_e, v_e, E, Edot


def kepler_clock(
    eph: KeplerEphemeris,
    idx: np.ndarray,
    t_gps_s: np.ndarray,
    system: str,
    E: np.ndarray,
    Edot: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Satellite clock bias (s, incl. relativistic term, no group delay) and drift (s/s).

    ``E``/``Edot`` are the eccentric anomaly and its rate from :func:`kepler_orbit`.
    """
    idx = np.asarray(idx, dtype=np.int64)
    tk = np.asarray(t_gps_s, dtype=np.float64) - eph.toc_gps_s[idx]
    F = -2.0 * math.sqrt(GM_M3PS2[system]) / C_MPS**2
    k = F * eph.e[idx] * eph.sqrt_a[idx]
    af0, af1, af2 = eph.af0[idx], eph.af1[idx], eph.af2[idx]
    dt = af0 + af1 * tk + af2 * tk * tk + k * np.sin(E)
    ddt = af1 + 2.0 * af2 * tk + k * np.cos(E) * Edot
    return dt, ddt


def _glonass_deriv(x: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """Time derivative of the state (N, 6) [r, v] in PZ-90 (ICD A.3.1.2, RTKLIB deq)."""
    r = x[:, :3]
    v = x[:, 3:]
    r2 = np.einsum("ij,ij->i", r, r)
    rn = np.sqrt(r2)
    r3 = r2 * rn
    we = OMEGA_E_GLO_RADPS
    a = 1.5 * GLO_J2 * GM_GLO_M3PS2 * GLO_A_M**2 / (r2 * r3)
    b = 5.0 * r[:, 2] ** 2 / r2
    c = -GM_GLO_M3PS2 / r3 - a * (1.0 - b)
    out = np.empty_like(x)
    out[:, :3] = v
    out[:, 3] = (c + we * we) * r[:, 0] + 2.0 * we * v[:, 1] + acc[:, 0]
    out[:, 4] = (c + we * we) * r[:, 1] - 2.0 * we * v[:, 0] + acc[:, 1]
    out[:, 5] = (c - 2.0 * a) * r[:, 2] + acc[:, 2]
    return out


def glonass_orbit(
    geph: GlonassEphemeris,
    idx: np.ndarray,
    t_gps_s: np.ndarray,
    max_step_s: float = _GLO_STEP_S,
) -> tuple[np.ndarray, np.ndarray]:
    """GLONASS position (m) and velocity (m/s) in PZ-90 (≈ WGS84) at GPS times ``t_gps_s``.

    RK4 integration from t_b with equal steps per satellite, each ≤ ``max_step_s``.
    """
    idx = np.asarray(idx, dtype=np.int64)
    dt = np.asarray(t_gps_s, dtype=np.float64) - geph.toc_gps_s[idx]
    x = np.concatenate([geph.pos_m[idx], geph.vel_mps[idx]], axis=1)
    acc = geph.acc_mps2[idx]
    if x.shape[0] == 0:
        return x[:, :3], x[:, 3:]
    nstep = max(1, int(math.ceil(float(np.max(np.abs(dt))) / max_step_s)))
    h = (dt / nstep)[:, None]
    for _ in range(nstep):
        k1 = _glonass_deriv(x, acc)
        k2 = _glonass_deriv(x + 0.5 * h * k1, acc)
        k3 = _glonass_deriv(x + 0.5 * h * k2, acc)
        k4 = _glonass_deriv(x + h * k3, acc)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x[:, :3].copy(), x[:, 3:].copy()


@dataclass
class SatelliteStates:
    """Satellite states at the transmit time, one row per requested satellite.

    Attributes:
        sats: the satellite ids, as requested.
        r_ej_e: (N, 3) ECEF position at the transmit time, in the ECEF frame of the transmit
            time (no Sagnac/Earth-rotation correction applied) (m).
        v_ej_e: (N, 3) ECEF velocity (m/s), same frame.
        dt_sv_s: (N,) satellite clock offset incl. the relativistic correction, without group
            delay (s).
        ddt_sv_sps: (N,) satellite clock drift (s/s).
        tgd_s: (N,) group delay to subtract for the single-frequency user on L1 C/A (GPS/QZSS
            TGD), E1 (Galileo BGD E1/E5b for the I/NAV clock, E1/E5a for the F/NAV clock) or B1I
            (BeiDou TGD1); 0 for GLONASS (s).
        valid: (N,) True where an ephemeris was found and the state is finite.
        eph_index: (N,) index of the record used (into ``nav.kepler[sys]`` / ``nav.glonass``),
            −1 where none.
    """

    sats: np.ndarray
    r_ej_e: np.ndarray
    v_ej_e: np.ndarray
    dt_sv_s: np.ndarray
    ddt_sv_sps: np.ndarray
    tgd_s: np.ndarray
    valid: np.ndarray
    eph_index: np.ndarray


def _galileo_tgd(eph: KeplerEphemeris, idx: np.ndarray) -> np.ndarray:
    ds = eph.data_source[idx]
    inav, _ = _galileo_kind(ds)
    use_e5b = np.where(
        (ds & GAL_CLOCK_E5B_BIT) != 0, True, np.where((ds & GAL_CLOCK_E5A_BIT) != 0, False, inav)
    )
    return np.where(use_e5b, eph.tgd2_s[idx], eph.tgd_s[idx])


def satellite_states(
    nav: NavData,
    sats: Sequence[str],
    t_tx_gps_s: float | np.ndarray,
    *,
    eph_index: np.ndarray | None = None,
    iode: Mapping[str, int] | None = None,
    galileo_nav: str = "inav",
    velocity: str = "analytic",
) -> SatelliteStates:
    """Positions, velocities and clocks of ``sats`` at their transmit times.

    Args:
        nav: navigation data.
        sats: satellite ids.
        t_tx_gps_s: GPS system time of transmission (s since GPS epoch), scalar or (N,).
        eph_index: records to use (as from :func:`select_ephemeris`); selected at ``t_tx_gps_s``
            when None.
        iode, galileo_nav: passed to :func:`select_ephemeris`.
        velocity: ``'analytic'`` (derivative of the orbit formulas) or ``'difference'``
            (central difference of positions over ±0.5 s; Kepler systems only, GLONASS always
            uses the integrated velocity).

    Returns:
        :class:`SatelliteStates`; rows without a usable ephemeris have ``valid`` False and NaN.
    """
    if velocity not in ("analytic", "difference"):
        raise ValueError("velocity must be 'analytic' or 'difference'")
    return _states(nav, sats, t_tx_gps_s, eph_index, iode, galileo_nav, velocity, orbits=True)


def satellite_clocks(
    nav: NavData,
    sats: Sequence[str],
    t_tx_gps_s: float | np.ndarray,
    *,
    eph_index: np.ndarray | None = None,
) -> SatelliteStates:
    """Satellite clocks only: :func:`satellite_states` without the orbit (Kepler's equation is
    still solved, for the relativistic term).

    ``dt_sv_s``, ``tgd_s``, ``eph_index`` are those :func:`satellite_states` returns for the
    same arguments, bit for bit; ``r_ej_e``/``v_ej_e`` are NaN, ``ddt_sv_sps`` is NaN and
    ``valid`` only says that an ephemeris was found. Used for the first estimate of the
    transmit time, where the satellite position is not needed.
    """
    return _states(nav, sats, t_tx_gps_s, eph_index, None, "inav", "analytic", orbits=False)


def _states(
    nav: NavData,
    sats: Sequence[str],
    t_tx_gps_s: float | np.ndarray,
    eph_index: np.ndarray | None,
    iode: Mapping[str, int] | None,
    galileo_nav: str,
    velocity: str,
    *,
    orbits: bool,
) -> SatelliteStates:
    sats_arr = np.asarray(sats if isinstance(sats, np.ndarray) else list(sats), dtype="<U3")
    n = sats_arr.shape[0]
    t = np.broadcast_to(np.asarray(t_tx_gps_s, dtype=np.float64), (n,)).copy()
    if eph_index is None:
        eph_index = select_ephemeris(nav, sats_arr, t, iode, galileo_nav=galileo_nav)
    eph_index = np.asarray(eph_index, dtype=np.int64)
    if eph_index.shape != (n,):
        raise ValueError(f"eph_index has shape {eph_index.shape}, expected ({n},)")
    r = np.full((n, 3), np.nan)
    v = np.full((n, 3), np.nan)
    dts = np.full(n, np.nan)
    ddts = np.full(n, np.nan)
    tgd = np.full(n, np.nan)
    systems = sats_arr.astype("<U1")
    for system in np.unique(systems):
        rows = np.flatnonzero((systems == system) & (eph_index >= 0))
        if rows.size == 0:
            continue
        idx = eph_index[rows]
        table = nav.glonass if system == "R" else nav.kepler.get(str(system))
        n_rec = 0 if table is None else len(table)
        if np.any(idx >= n_rec):
            raise ValueError(f"eph_index out of range for system {system} ({n_rec} records)")
        if system == "R":
            geph = nav.glonass
            if geph is None:
                continue
            tb = t[rows] - geph.toc_gps_s[idx]
            dts[rows] = -geph.tau_n_s[idx] + geph.gamma_n[idx] * tb
            if orbits:
                r[rows], v[rows] = glonass_orbit(geph, idx, t[rows])
                ddts[rows] = geph.gamma_n[idx]
            tgd[rows] = 0.0
            continue
        eph = nav.kepler.get(str(system))
        if eph is None:
            continue
        if not orbits:
            _, _, _, _, E = _kepler_anomaly(eph, idx, t[rows], str(system))
            dts[rows], _ = kepler_clock(eph, idx, t[rows], str(system), E, np.zeros_like(E))
        else:
            rr, vv, E, Edot = kepler_orbit(eph, idx, t[rows], str(system))
            if velocity == "difference":
                rp, _, _, _ = kepler_orbit(eph, idx, t[rows] + 0.5, str(system))
                rm, _, _, _ = kepler_orbit(eph, idx, t[rows] - 0.5, str(system))
                vv = rp - rm
            r[rows], v[rows] = rr, vv
            dts[rows], ddts[rows] = kepler_clock(eph, idx, t[rows], str(system), E, Edot)
        if system == "E":
            tgd[rows] = _galileo_tgd(eph, idx)
        else:
            tgd[rows] = eph.tgd_s[idx]
    tgd = np.where(np.isnan(tgd) & (eph_index >= 0), 0.0, tgd)
    valid = (eph_index >= 0) & np.isfinite(dts)
    if orbits:
        valid &= np.all(np.isfinite(r), axis=1)
    return SatelliteStates(sats_arr, r, v, dts, ddts, tgd, valid, eph_index)


def transmit_time(
    t_rx_gps_s: float | np.ndarray,
    pseudorange_m: np.ndarray,
    dt_sv_s: float | np.ndarray = 0.0,
) -> np.ndarray:
    """Signal transmit time in GPS time: t_tx = t_rx − P/c − dt_sv (s).

    The usual iteration: call with ``dt_sv_s=0`` to get the satellite-clock time of
    transmission, evaluate the clock there (:func:`satellite_states`), call again with it
    (one clock iteration is enough: dt_sv changes by < 1e-15 s over the correction).
    """
    return (
        np.asarray(t_rx_gps_s, dtype=np.float64)
        - np.asarray(pseudorange_m, dtype=np.float64) / C_MPS
        - np.asarray(dt_sv_s, dtype=np.float64)
    )


def satellite_states_from_pseudorange(
    nav: NavData,
    sats: Sequence[str],
    t_rx_gps_s: float,
    pseudorange_m: np.ndarray,
    *,
    iode: Mapping[str, int] | None = None,
    galileo_nav: str = "inav",
) -> tuple[SatelliteStates, np.ndarray]:
    """Satellite states at the transmit time implied by the pseudoranges (one clock iteration).

    The ephemeris is selected once, at the receive time ``t_rx_gps_s`` (GPS s); t_tx follows
    :func:`transmit_time`. Returns the states and t_tx (N,) in GPS seconds.
    """
    pr = np.asarray(pseudorange_m, dtype=np.float64)
    idx = select_ephemeris(nav, list(sats), t_rx_gps_s, iode, galileo_nav=galileo_nav)
    t0 = transmit_time(t_rx_gps_s, pr)
    first = satellite_states(nav, sats, t0, eph_index=idx)
    t_tx = transmit_time(t_rx_gps_s, pr, np.nan_to_num(first.dt_sv_s))
    return satellite_states(nav, sats, t_tx, eph_index=idx), t_tx
