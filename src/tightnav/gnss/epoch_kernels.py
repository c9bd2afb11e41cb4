"""The compiled (Numba) corrections of one epoch's satellites, for one receiver position.

:func:`tightnav.gnss.observables.correct_epoch` (the filter's per-epoch GNSS record, called
once or twice per epoch) spends most of its time in the per-call overhead of NumPy on a dozen
satellites; here the same arithmetic is one compiled call per epoch:

- :func:`los_nb`: range and line of sight with the exact Sagnac rotation, and the satellite
  position and velocity resolved at the reception
  (:func:`tightnav.gnss.observables.line_of_sight`);
- :func:`correct_epoch_nb`: geodetic receiver position, elevation and azimuth
  (:func:`tightnav.gnss.observables.elevation_azimuth_from_los`), the broadcast ionosphere
  (:func:`tightnav.gnss.corrections.klobuchar_gps`, :func:`~.corrections.klobuchar_bds`,
  scaled to the signal's frequency) and the Saastamoinen troposphere with Niell's or the
  1/cos z mapping (:func:`~.corrections.saastamoinen`), as
  :func:`tightnav.gnss.observables.atmospheric_delays` computes them, and the corrected
  pseudoranges and range rates.

They are the compiled form of those NumPy functions (which stay the definition and serve the
batched SPP and the simulator), written operation for operation in the same order;
``tests/gnss/test_epoch_kernels.py`` checks them against the NumPy functions. The module is
imported at the first call of ``correct_epoch`` only, so a command that never calls it
(``tightnav spp``) never loads these kernels.

Units: SI (m, m/s, s, Hz, rad); ECEF positions and velocities.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..constants import C_MPS, F_B1I_HZ, F_L1_HZ, OMEGA_IE_RADPS, WGS84_A_M, WGS84_E2
from ..time import BDT_MINUS_GPST_S, SECONDS_PER_DAY, SECONDS_PER_WEEK
from .corrections import (
    _NMF_HT,
    _NMF_HYD_AMP,
    _NMF_HYD_AVG,
    _NMF_LAT,
    _NMF_WET,
    BDS_IONO_H_M,
    BDS_IONO_R_M,
)

__all__ = ["IONO_NONE", "IONO_KLOBUCHAR", "TROPO_NONE", "TROPO_COSZ", "TROPO_NIELL",
           "NIELL_TABLES", "correct_epoch_nb", "los_nb"]  # fmt: skip

#: ``iono_mode`` of :func:`correct_epoch_nb`
IONO_NONE, IONO_KLOBUCHAR = 0, 1
#: ``tropo_mode`` of :func:`correct_epoch_nb`
TROPO_NONE, TROPO_COSZ, TROPO_NIELL = 0, 1, 2

#: Niell's coefficient tables as one (10, 5) array: hydrostatic average a, b, c; their
#: amplitudes; wet a, b, c; and the latitude nodes (deg) in the last row.
NIELL_TABLES = np.ascontiguousarray(
    np.vstack([_NMF_HYD_AVG, _NMF_HYD_AMP, _NMF_WET, _NMF_LAT[None, :]]), dtype=np.float64
)
_HT_A, _HT_B, _HT_C = _NMF_HT


@njit(cache=True)
def los_nb(
    r_ea: np.ndarray, r_ej: np.ndarray, v_ej: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`tightnav.gnss.observables.line_of_sight` for one receiver ``r_ea`` (3,) and the
    satellites ``r_ej``, ``v_ej`` (m, 3) (ECEF of the transmit time): ``(range (m,), u (m, 3),
    r_ej_rx (m, 3), v_ej_rx (m, 3))``."""
    m = r_ej.shape[0]
    rng = np.empty(m)
    u = np.empty((m, 3))
    r_rot = np.empty((m, 3))
    v_rot = np.empty((m, 3))
    ax, ay, az = r_ea[0], r_ea[1], r_ea[2]
    for i in range(m):
        sx, sy, sz = r_ej[i, 0], r_ej[i, 1], r_ej[i, 2]
        d0x, d0y, d0z = sx - ax, sy - ay, sz - az
        tau = math.sqrt(d0x * d0x + d0y * d0y + d0z * d0z) / C_MPS
        th = OMEGA_IE_RADPS * tau
        c, s = math.cos(th), math.sin(th)
        rx = c * sx + s * sy
        ry = -s * sx + c * sy
        r_rot[i, 0], r_rot[i, 1], r_rot[i, 2] = rx, ry, sz
        dx, dy, dz = rx - ax, ry - ay, sz - az
        rg = math.sqrt(dx * dx + dy * dy + dz * dz)
        rng[i] = rg
        den = rg if rg > 0 else 1.0
        u[i, 0], u[i, 1], u[i, 2] = dx / den, dy / den, dz / den
        vx = v_ej[i, 0] + OMEGA_IE_RADPS * -sy
        vy = v_ej[i, 1] + OMEGA_IE_RADPS * sx
        v_rot[i, 0] = c * vx + s * vy
        v_rot[i, 1] = -s * vx + c * vy
        v_rot[i, 2] = v_ej[i, 2]
    return rng, u, r_rot, v_rot


@njit(cache=True)
def _geodetic_nb(x: float, y: float, z: float) -> tuple[float, float, float]:
    """:func:`tightnav.frames.ecef_to_geodetic` of one point (the same iteration)."""
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    zk = z
    for _ in range(8):
        rho = math.sqrt(p * p + zk * zk)
        sinp = zk / rho if rho > 0.0 else 0.0
        v = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sinp * sinp)
        zk = z + v * WGS84_E2 * sinp
    lat = math.atan2(zk, p)
    sinl = math.sin(lat)
    v = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sinl * sinl)
    h = math.sqrt(p * p + zk * zk) - v
    return lat, lon, h


@njit(cache=True)
def _sec_of_day_nb(t: float) -> float:
    return (t % SECONDS_PER_WEEK) % SECONDS_PER_DAY


@njit(cache=True)
def _klobuchar_gps_nb(
    a: np.ndarray, b: np.ndarray, L: float, lam: float, el: float, az: float, t_gps_s: float
) -> float:
    """:func:`tightnav.gnss.corrections.klobuchar_gps` of one satellite (m on L1)."""
    E = el / math.pi
    phi_u = L / math.pi
    lam_u = lam / math.pi
    psi = 0.0137 / (E + 0.11) - 0.022
    phi_i = min(max(phi_u + psi * math.cos(az), -0.416), 0.416)
    lam_i = lam_u + psi * math.sin(az) / math.cos(phi_i * math.pi)
    phi_m = phi_i + 0.064 * math.cos((lam_i - 1.617) * math.pi)
    t = (4.32e4 * lam_i + _sec_of_day_nb(t_gps_s)) % SECONDS_PER_DAY
    F = 1.0 + 16.0 * math.pow(0.53 - E, 3.0)
    amp = a[0] + phi_m * (a[1] + phi_m * (a[2] + phi_m * a[3]))
    per = b[0] + phi_m * (b[1] + phi_m * (b[2] + phi_m * b[3]))
    amp = max(amp, 0.0)
    per = max(per, 72000.0)
    x = 2.0 * math.pi * (t - 50400.0) / per
    x2 = x * x
    if abs(x) < 1.57:
        T = F * (5e-9 + amp * (1.0 - x2 / 2.0 + x2 * x2 / 24.0))
    else:
        T = F * 5e-9
    return C_MPS * T if el > 0.0 else 0.0


@njit(cache=True)
def _klobuchar_bds_nb(
    a: np.ndarray, b: np.ndarray, L: float, lam: float, el: float, az: float, t_gps_s: float
) -> float:
    """:func:`tightnav.gnss.corrections.klobuchar_bds` of one satellite (m on B1I)."""
    k = BDS_IONO_R_M / (BDS_IONO_R_M + BDS_IONO_H_M) * math.cos(el)
    psi = math.pi / 2.0 - el - math.asin(k)
    phi_m = math.asin(math.sin(L) * math.cos(psi) + math.cos(L) * math.sin(psi) * math.cos(az))
    q = min(max(math.sin(psi) * math.sin(az) / math.cos(phi_m), -1.0), 1.0)
    lam_m = lam + math.asin(q)
    t_bdt = t_gps_s + BDT_MINUS_GPST_S
    t = (_sec_of_day_nb(t_bdt) + lam_m * 43200.0 / math.pi) % SECONDS_PER_DAY
    p = abs(phi_m / math.pi)
    A2 = max(a[0] + p * (a[1] + p * (a[2] + p * a[3])), 0.0)
    A4 = min(max(b[0] + p * (b[1] + p * (b[2] + p * b[3])), 72000.0), 172800.0)
    if abs(t - 50400.0) < A4 / 4.0:
        Iz = 5e-9 + A2 * math.cos(2.0 * math.pi * (t - 50400.0) / A4)
    else:
        Iz = 5e-9
    slant = Iz / math.sqrt(1.0 - k * k)
    return C_MPS * slant if el > 0.0 else 0.0


@njit(cache=True)
def _mf_nb(sinel: float, a: float, b: float, c: float) -> float:
    """Marini continued fraction normalised to 1 at zenith (corrections._mf)."""
    return (1.0 + a / (1.0 + b / (1.0 + c))) / (sinel + a / (sinel + b / (sinel + c)))


@njit(cache=True)
def correct_epoch_nb(
    r_ea: np.ndarray,
    r_ej: np.ndarray,
    v_ej: np.ndarray,
    pr_raw: np.ndarray,
    dt_sv: np.ndarray,
    doppler: np.ndarray,
    freq: np.ndarray,
    ddt_sv: np.ndarray,
    bds: np.ndarray,
    t_gps_s: float,
    iono_mode: int,
    gps_a: np.ndarray,
    gps_b: np.ndarray,
    bds_a: np.ndarray,
    bds_b: np.ndarray,
    tropo_mode: int,
    doy: float,
    niell: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The corrections of one epoch's satellites for the receiver at ``r_ea`` (3,) (module
    docstring), as :func:`tightnav.gnss.observables.correct_epoch` defines them.

    Per satellite (m,): ``r_ej``, ``v_ej`` (m, 3) position and velocity (ECEF of the transmit
    time), ``pr_raw`` (m) pseudorange, ``dt_sv`` (s) satellite clock, ``doppler`` (Hz),
    ``freq`` (Hz), ``ddt_sv`` (s/s) clock drift, ``bds`` the satellites that take the BeiDou
    ionosphere model. ``t_gps_s``: the epoch (GPS s). ``iono_mode``: :data:`IONO_NONE` or
    :data:`IONO_KLOBUCHAR` with the GPS coefficients ``gps_a``, ``gps_b`` (α, β; empty when
    the navigation data has none: no GPS-model delay) and the BeiDou ones ``bds_a``,
    ``bds_b`` (empty when absent: the BeiDou satellites take the GPS model). ``tropo_mode``:
    :data:`TROPO_NONE`, :data:`TROPO_COSZ` or :data:`TROPO_NIELL` with the UT day of year
    ``doy`` and the tables :data:`NIELL_TABLES` (``niell``). A receiver more than 100 km from
    the surface gets no atmospheric delays. Returns ``(el, az, iono, tropo, pr, rr)``:
    elevation and azimuth (rad), ionospheric and tropospheric delays (m), corrected
    pseudoranges ``P + c·dt_sv − I − T`` (m) and range rates ``−D c/f + c·ddt_sv`` (m/s)."""
    m = r_ej.shape[0]
    _, u, _, _ = los_nb(r_ea, r_ej, v_ej)
    L, lam, h = _geodetic_nb(r_ea[0], r_ea[1], r_ea[2])
    sL, cL = math.sin(L), math.cos(L)
    sl, cl = math.sin(lam), math.cos(lam)
    el = np.empty(m)
    az = np.empty(m)
    for i in range(m):
        ux, uy, uz = u[i, 0], u[i, 1], u[i, 2]
        east = -sl * ux + cl * uy + 0.0 * uz
        north = -sL * cl * ux + -sL * sl * uy + cL * uz
        up = cL * cl * ux + cL * sl * uy + sL * uz
        el[i] = math.asin(min(max(up, -1.0), 1.0))
        az[i] = math.atan2(east, north) % (2.0 * math.pi)
    iono = np.zeros(m)
    tropo = np.zeros(m)
    near_rx = abs(h) < 100e3
    if near_rx and iono_mode == IONO_KLOBUCHAR:
        have_gps = gps_a.shape[0] == 4 and gps_b.shape[0] == 4
        have_bds = bds_a.shape[0] == 4 and bds_b.shape[0] == 4
        for i in range(m):
            if not el[i] > 0:
                continue
            if bds[i] and have_bds:
                d = _klobuchar_bds_nb(bds_a, bds_b, L, lam, el[i], az[i], t_gps_s)
                iono[i] = d * (F_B1I_HZ / freq[i]) ** 2
            elif have_gps:
                d = _klobuchar_gps_nb(gps_a, gps_b, L, lam, el[i], az[i], t_gps_s)
                iono[i] = d * (F_L1_HZ / freq[i]) ** 2
    if near_rx and tropo_mode != TROPO_NONE:
        hc = min(max(h, -100.0), 1e4)
        hgt = max(hc, 0.0)
        pres = 1013.25 * math.pow(1.0 - 2.2557e-5 * hgt, 5.2568)
        temp = 15.0 - 6.5e-3 * hgt + 273.16
        e = 6.108 * 0.7 * math.exp((17.15 * temp - 4684.0) / (temp - 38.45))
        zhd = 0.0022768 * pres / (1.0 - 0.00266 * math.cos(2.0 * L) - 0.00028 * hgt / 1e3)
        zwd = 0.002277 * (1255.0 / temp + 0.05) * e
        h_ok = h >= -100.0 and h <= 1e4
        if tropo_mode == TROPO_NIELL:
            lat = abs(np.degrees(L))
            day = doy + (182.625 if L < 0.0 else 0.0)
            cosy = math.cos(2.0 * math.pi * (day - 28.0) / 365.25)
            nodes = niell[9]
            co = np.empty(9)
            for j in range(9):
                co[j] = np.interp(lat, nodes, niell[j])
            ah = co[0] - co[3] * cosy
            bh = co[1] - co[4] * cosy
            ch = co[2] - co[5] * cosy
        for i in range(m):
            if not (el[i] > 0.0 and h_ok):
                continue
            s = math.sin(el[i])
            if tropo_mode == TROPO_COSZ:
                tropo[i] = (zhd + zwd) / s
            else:
                mh = _mf_nb(s, ah, bh, ch)
                dm = (1.0 / s - _mf_nb(s, _HT_A, _HT_B, _HT_C)) * h / 1e3
                mw = _mf_nb(s, co[6], co[7], co[8])
                tropo[i] = zhd * (mh + dm) + zwd * mw
    pr = np.empty(m)
    rr = np.empty(m)
    for i in range(m):
        pr[i] = pr_raw[i] + C_MPS * dt_sv[i] - iono[i] - tropo[i]
        rr[i] = -doppler[i] * C_MPS / freq[i] + C_MPS * ddt_sv[i]
    return el, az, iono, tropo, pr, rr
