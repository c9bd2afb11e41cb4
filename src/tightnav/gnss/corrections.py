"""GNSS propagation corrections, vectorised over satellites.

- :func:`klobuchar_gps`: GPS broadcast ionosphere model (IS-GPS-200 20.3.3.5.2.5), delay on L1.
- :func:`klobuchar_bds`: BeiDou broadcast ionosphere model (BDS-SIS-ICD B1I 5.2.4.7), delay on B1I.
- :func:`iono_frequency_scale`: first-order ionosphere scaling (f_ref/f)² between frequencies.
- :func:`saastamoinen`: Saastamoinen troposphere with a standard atmosphere, RTKLIB
  ``tropmodel`` style; the default mapping is RTKLIB's 1/cos(z) (``mapping='cosz'``), the Niell
  (1996) mapping functions are available with ``mapping='niell'``.
- :func:`sagnac_rotation`, :func:`range_sagnac`, :func:`range_rate_sagnac`: the Earth-rotation
  (Sagnac) correction of Groves (8.36), (8.34) and (8.45).

Angles in radians (elevation ``el``, azimuth ``az`` clockwise from north, geodetic latitude
``L_b``, longitude ``lambda_b``); heights in metres; delays returned in metres.
"""

from __future__ import annotations

import datetime as _dt
import functools
import math

import numpy as np

from ..constants import C_MPS, F_L1_HZ, OMEGA_IE_RADPS
from ..time import BDT_MINUS_GPST_S, SECONDS_PER_DAY, SECONDS_PER_WEEK, gps_seconds_to_calendar

__all__ = [
    "day_of_year",
    "iono_frequency_scale",
    "klobuchar_bds",
    "klobuchar_gps",
    "niell_mapping",
    "range_rate_sagnac",
    "range_sagnac",
    "sagnac_rotation",
    "saastamoinen",
    "saastamoinen_zenith",
]


def _sec_of_day(t_s: np.ndarray | float) -> np.ndarray:
    t = np.asarray(t_s, dtype=np.float64)
    return np.mod(np.mod(t, SECONDS_PER_WEEK), SECONDS_PER_DAY)


def klobuchar_gps(
    alpha: np.ndarray,
    beta: np.ndarray,
    L_b: float | np.ndarray,
    lambda_b: float | np.ndarray,
    el: np.ndarray,
    az: np.ndarray,
    t_gps_s: float | np.ndarray,
) -> np.ndarray:
    """Klobuchar ionospheric delay (m) on GPS L1, IS-GPS-200 20.3.3.5.2.5.

    Args:
        alpha: α0…α3 (s, s/semicircle, s/semicircle², s/semicircle³), e.g. ``nav.iono['GPSA']``.
        beta: β0…β3 (s, s/semicircle, …), ``nav.iono['GPSB']``.
        L_b, lambda_b: receiver geodetic latitude and longitude (rad), scalars or arrays that
            broadcast with ``el``.
        el, az: satellite elevation and azimuth (rad), arrays of the same shape.
        t_gps_s: GPS time (s since the GPS epoch; only the time of day matters).

    Returns:
        Slant delay (m) on L1 = c·T_iono; scale to other frequencies with
        :func:`iono_frequency_scale`. Zero for el ≤ 0.
    """
    a = np.asarray(alpha, dtype=np.float64)
    b = np.asarray(beta, dtype=np.float64)
    el = np.asarray(el, dtype=np.float64)
    az = np.asarray(az, dtype=np.float64)
    E = el / math.pi  # semicircles
    phi_u = np.asarray(L_b, dtype=np.float64) / math.pi
    lam_u = np.asarray(lambda_b, dtype=np.float64) / math.pi
    psi = 0.0137 / (E + 0.11) - 0.022
    phi_i = np.clip(phi_u + psi * np.cos(az), -0.416, 0.416)
    lam_i = lam_u + psi * np.sin(az) / np.cos(phi_i * math.pi)
    phi_m = phi_i + 0.064 * np.cos((lam_i - 1.617) * math.pi)
    t = np.mod(4.32e4 * lam_i + _sec_of_day(t_gps_s), SECONDS_PER_DAY)
    F = 1.0 + 16.0 * (0.53 - E) ** 3
    amp = a[0] + phi_m * (a[1] + phi_m * (a[2] + phi_m * a[3]))
    per = b[0] + phi_m * (b[1] + phi_m * (b[2] + phi_m * b[3]))
    amp = np.maximum(amp, 0.0)
    per = np.maximum(per, 72000.0)
    x = 2.0 * math.pi * (t - 50400.0) / per
    x2 = x * x
    T = np.where(np.abs(x) < 1.57, F * (5e-9 + amp * (1.0 - x2 / 2.0 + x2 * x2 / 24.0)), F * 5e-9)
    return np.where(el > 0.0, C_MPS * T, 0.0)


#: Radius of the Earth and height of the ionosphere shell of the BDS Klobuchar model (m).
BDS_IONO_R_M = 6_378_000.0
BDS_IONO_H_M = 375_000.0


def klobuchar_bds(
    alpha: np.ndarray,
    beta: np.ndarray,
    L_b: float | np.ndarray,
    lambda_b: float | np.ndarray,
    el: np.ndarray,
    az: np.ndarray,
    t_gps_s: float | np.ndarray,
) -> np.ndarray:
    """BeiDou broadcast (Klobuchar-type) ionospheric delay (m) on B1I, BDS-SIS-ICD 5.2.4.7.

    Single layer at 375 km over a 6378 km sphere: Earth-central angle
    ψ = π/2 − E − asin(R/(R+h)·cos E); pierce point φ_M = asin(sin φ_u cos ψ + cos φ_u sin ψ cos A),
    λ_M = λ_u + asin(sin ψ sin A / cos φ_M); local time t = t_BDT(sec of day) + λ_M·43200/π;
    A2 = Σ α_n |φ_M/π|ⁿ (≥ 0), A4 = Σ β_n |φ_M/π|ⁿ (clipped to [72000, 172800] s);
    I_z = 5e-9 + A2·cos(2π(t − 50400)/A4) when |t − 50400| < A4/4, else 5e-9;
    slant factor 1/√(1 − (R/(R+h)·cos E)²).

    Args:
        alpha, beta: BDS coefficients ``nav.iono['BDSA']``, ``nav.iono['BDSB']``.
        L_b, lambda_b: receiver latitude/longitude (rad), scalars or arrays like ``el``.
        el, az: elevation/azimuth (rad).
        t_gps_s: GPS time (s); converted to BDT (GPST − 14 s) for the local time.

    Returns:
        Slant delay (m) on B1I (1561.098 MHz). Zero for el ≤ 0.
    """
    a = np.asarray(alpha, dtype=np.float64)
    b = np.asarray(beta, dtype=np.float64)
    el = np.asarray(el, dtype=np.float64)
    az = np.asarray(az, dtype=np.float64)
    k = BDS_IONO_R_M / (BDS_IONO_R_M + BDS_IONO_H_M) * np.cos(el)
    psi = math.pi / 2.0 - el - np.arcsin(k)
    L_b = np.asarray(L_b, dtype=np.float64)
    phi_m = np.arcsin(np.sin(L_b) * np.cos(psi) + np.cos(L_b) * np.sin(psi) * np.cos(az))
    lam_m = lambda_b + np.arcsin(np.clip(np.sin(psi) * np.sin(az) / np.cos(phi_m), -1.0, 1.0))
    t_bdt = np.asarray(t_gps_s, dtype=np.float64) + BDT_MINUS_GPST_S
    t = np.mod(_sec_of_day(t_bdt) + lam_m * 43200.0 / math.pi, SECONDS_PER_DAY)
    p = np.abs(phi_m / math.pi)
    A2 = np.maximum(a[0] + p * (a[1] + p * (a[2] + p * a[3])), 0.0)
    A4 = np.clip(b[0] + p * (b[1] + p * (b[2] + p * b[3])), 72000.0, 172800.0)
    Iz = np.where(
        np.abs(t - 50400.0) < A4 / 4.0,
        5e-9 + A2 * np.cos(2.0 * math.pi * (t - 50400.0) / A4),
        5e-9,
    )
    slant = Iz / np.sqrt(1.0 - k * k)
    return np.where(el > 0.0, C_MPS * slant, 0.0)


def iono_frequency_scale(f_hz: float | np.ndarray, f_ref_hz: float = F_L1_HZ) -> np.ndarray:
    """Factor (f_ref/f)² that turns a first-order ionospheric delay at ``f_ref_hz`` into one at
    ``f_hz`` (e.g. GPS L1 model delay → BeiDou B1I or GLONASS G1 channel k)."""
    return (f_ref_hz / np.asarray(f_hz, dtype=np.float64)) ** 2


def saastamoinen_zenith(
    L_b: float | np.ndarray,
    h_b: float | np.ndarray,
    humidity: float = 0.7,
    temp0_c: float = 15.0,
) -> tuple[np.ndarray | float, np.ndarray | float]:
    """Zenith hydrostatic and wet delays (m) of the Saastamoinen model, standard atmosphere.

    Standard atmosphere at the height ``h_b`` (m, clipped at 0):
    p = 1013.25·(1 − 2.2557e-5·h)^5.2568 hPa, T = ``temp0_c`` − 6.5e-3·h + 273.16 K, water
    vapour pressure from ``humidity`` (0…1) (RTKLIB ``tropmodel``). Scalars or arrays.
    """
    L = np.asarray(L_b, dtype=np.float64)
    hgt = np.maximum(np.asarray(h_b, dtype=np.float64), 0.0)
    pres = 1013.25 * (1.0 - 2.2557e-5 * hgt) ** 5.2568
    temp = temp0_c - 6.5e-3 * hgt + 273.16
    e = 6.108 * humidity * np.exp((17.15 * temp - 4684.0) / (temp - 38.45))
    zhd = 0.0022768 * pres / (1.0 - 0.00266 * np.cos(2.0 * L) - 0.00028 * hgt / 1e3)
    zwd = 0.002277 * (1255.0 / temp + 0.05) * e
    if zhd.ndim == 0:
        return float(zhd), float(zwd)
    return zhd, zwd


# Niell (1996) mapping coefficients: latitudes 15, 30, 45, 60, 75 deg
_NMF_LAT = np.array([15.0, 30.0, 45.0, 60.0, 75.0])
_NMF_HYD_AVG = np.array(
    [
        [1.2769934e-3, 1.2683230e-3, 1.2465397e-3, 1.2196049e-3, 1.2045996e-3],
        [2.9153695e-3, 2.9152299e-3, 2.9288445e-3, 2.9022565e-3, 2.9024912e-3],
        [62.610505e-3, 62.837393e-3, 63.721774e-3, 63.824265e-3, 64.258455e-3],
    ]
)
_NMF_HYD_AMP = np.array(
    [
        [0.0, 1.2709626e-5, 2.6523662e-5, 3.4000452e-5, 4.1202191e-5],
        [0.0, 2.1414979e-5, 3.0160779e-5, 7.2562722e-5, 11.723375e-5],
        [0.0, 9.0128400e-5, 4.3497037e-5, 84.795348e-5, 170.37206e-5],
    ]
)
_NMF_WET = np.array(
    [
        [5.8021897e-4, 5.6794847e-4, 5.8118019e-4, 5.9727542e-4, 6.1641693e-4],
        [1.4275268e-3, 1.5138625e-3, 1.4572752e-3, 1.5007428e-3, 1.7599082e-3],
        [4.3472961e-2, 4.6729510e-2, 4.3908931e-2, 4.4626982e-2, 5.4736038e-2],
    ]
)
_NMF_HT = (2.53e-5, 5.49e-3, 1.14e-3)


def _mf(sinel: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    """Marini continued fraction normalised to 1 at zenith."""
    return (1.0 + a / (1.0 + b / (1.0 + c))) / (sinel + a / (sinel + b / (sinel + c)))


def niell_mapping(
    L_b: float | np.ndarray,
    h_b: float | np.ndarray,
    el: np.ndarray,
    day_of_year: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Niell (1996) hydrostatic and wet mapping functions at elevation ``el`` (rad).

    ``L_b`` (rad) and ``h_b`` (m) are scalars or arrays that broadcast with ``el``;
    ``day_of_year`` is the UT day of year (1 = 1 January); the seasonal term is phased to
    day 28 (southern hemisphere shifted by half a year). Returns (m_h, m_w).
    """
    el = np.asarray(el, dtype=np.float64)
    L = np.asarray(L_b, dtype=np.float64)
    lat = np.abs(np.degrees(L))
    doy = day_of_year + np.where(L < 0.0, 182.625, 0.0)
    cosy = np.cos(2.0 * math.pi * (doy - 28.0) / 365.25)

    def interp(tab: np.ndarray) -> list[np.ndarray]:
        return [np.interp(lat, _NMF_LAT, row) for row in tab]

    avg, amp, wet = interp(_NMF_HYD_AVG), interp(_NMF_HYD_AMP), interp(_NMF_WET)
    ah, bh, ch = (avg[i] - amp[i] * cosy for i in range(3))
    s = np.sin(el)
    mh = _mf(s, ah, bh, ch)
    dm = (1.0 / s - _mf(s, *_NMF_HT)) * np.asarray(h_b, dtype=np.float64) / 1e3
    mw = _mf(s, *wet)
    return mh + dm, mw


def day_of_year(t_gps_s: float) -> float:
    """Day of the year with its fraction (1.0 = 1 January 0 h) of a GPS time (s), as the Niell
    mapping's seasonal term takes it: the calendar of :func:`~tightnav.time.gps_seconds_to_calendar`
    (the date looked up once per day, the time of day in integer arithmetic, the same figures)."""
    whole = math.floor(t_gps_s)
    frac = float(t_gps_s - whole)
    day, sod = divmod(int(whole), SECONDS_PER_DAY_INT)
    hh, rest = divmod(sod, 3600)
    mi, sec = divmod(rest, 60)
    ss = sec + frac
    return _day_number(day) + 1 + (hh + mi / 60 + ss / 3600) / 24


SECONDS_PER_DAY_INT = 86400


@functools.lru_cache(maxsize=64)
def _day_number(day: int) -> int:
    """Days since 1 January of the GPS day ``day`` (days since the GPS epoch)."""
    y, mo, dd, _, _, _ = gps_seconds_to_calendar(float(day * SECONDS_PER_DAY_INT))
    return (_dt.date(y, mo, dd) - _dt.date(y, 1, 1)).days


def saastamoinen(
    L_b: float | np.ndarray,
    h_b: float | np.ndarray,
    el: np.ndarray,
    humidity: float = 0.7,
    *,
    mapping: str = "cosz",
    t_gps_s: float | None = None,
    temp0_c: float = 15.0,
) -> np.ndarray:
    """Slant tropospheric delay (m): Saastamoinen zenith delays × mapping function.

    Args:
        L_b, h_b: receiver geodetic latitude (rad) and height (m; RTKLIB uses the ellipsoidal
            height for want of a geoid; outside −100 m … 10 km the delay is 0); scalars or
            arrays that broadcast with ``el``.
        el: elevation (rad); 0 for el ≤ 0.
        humidity: relative humidity 0…1 (RTKLIB default 0.7).
        mapping: ``'cosz'`` (default, RTKLIB ``tropmodel``: both parts / cos z) or ``'niell'``
            (Niell hydrostatic/wet mapping; needs ``t_gps_s`` for the day of year).
        t_gps_s: GPS time (s), for the Niell seasonal term.
        temp0_c: sea-level temperature of the standard atmosphere (°C).
    """
    el = np.asarray(el, dtype=np.float64)
    h = np.asarray(h_b, dtype=np.float64)
    zhd, zwd = saastamoinen_zenith(L_b, np.clip(h, -100.0, 1e4), humidity, temp0_c)
    pos = (el > 0.0) & (h >= -100.0) & (h <= 1e4)
    safe = np.where(pos, el, math.pi / 2.0)
    if mapping == "cosz":
        d = (zhd + zwd) / np.sin(safe)
    elif mapping == "niell":
        if t_gps_s is None:
            raise ValueError("mapping='niell' needs t_gps_s (day of year)")
        mh, mw = niell_mapping(L_b, h_b, safe, day_of_year(float(t_gps_s)))
        d = zhd * mh + zwd * mw
    else:
        raise ValueError("mapping must be 'cosz' or 'niell'")
    return np.where(pos, d, 0.0)


def sagnac_rotation(
    r_ej_e: np.ndarray, tau_s: float | np.ndarray, omega_ie: float = OMEGA_IE_RADPS
) -> np.ndarray:
    """Resolve vectors given in the ECEF frame of the transmit time in the ECEF frame of the
    reception time, ``tau_s`` later: rotation about z by ω_ie·τ (Groves (8.36), exact form).

    Works for positions and velocities alike ((N, 3) or (3,)); for the range rate use
    :func:`range_rate_sagnac`, which also adds the Ω×r terms.
    """
    r = np.asarray(r_ej_e, dtype=np.float64)
    th = omega_ie * np.asarray(tau_s, dtype=np.float64)
    c, s = np.cos(th), np.sin(th)
    out = np.empty(np.broadcast_shapes(r.shape, np.shape(th) + (3,)))
    out[..., 0] = c * r[..., 0] + s * r[..., 1]
    out[..., 1] = -s * r[..., 0] + c * r[..., 1]
    out[..., 2] = r[..., 2]
    return out


def range_sagnac(
    r_ej_e: np.ndarray,
    r_ea_e: np.ndarray,
    tau_s: float | np.ndarray,
    omega_ie: float = OMEGA_IE_RADPS,
) -> tuple[np.ndarray, np.ndarray]:
    """Geometric range (m) and line-of-sight unit vectors u_as^e (N, 3) from the receiver at
    ``r_ea_e`` to satellites at ``r_ej_e`` (ECEF at transmit time), Sagnac-corrected (8.34)."""
    d = sagnac_rotation(r_ej_e, tau_s, omega_ie) - np.asarray(r_ea_e, dtype=np.float64)
    rng = np.linalg.norm(d, axis=-1)
    return rng, d / rng[..., None]


def range_rate_sagnac(
    r_ej_e: np.ndarray,
    v_ej_e: np.ndarray,
    r_ea_e: np.ndarray,
    v_ea_e: np.ndarray,
    tau_s: float | np.ndarray,
    omega_ie: float = OMEGA_IE_RADPS,
    *,
    light_time: bool = False,
) -> np.ndarray:
    """Predicted range rate (m/s), Groves (8.45):
    u_as^eT [C_I^e(τ)(v_ej^e + Ω_ie^e r_ej^e) − (v_ea^e + Ω_ie^e r_ea^e)].

    Satellite states are ECEF at the transmit time; the receiver's at the reception time.
    With ``light_time=True`` the rate of change of the signal travel time is included:
    the transmit time moves at dt_tx/dt_rx = 1 − dτ/dt, so with a = u·C(v_ej + Ω r_ej) and
    b = u·(v_ea + Ω r_ea) the rate is (a − b)/(1 + a/c) instead of a − b (a relative change of
    ~ρ̇/c, up to 3 mm/s; this is what the Spirent simulator's ``Range_rate`` contains).
    """
    r_s = np.asarray(r_ej_e, dtype=np.float64)
    v_s = np.asarray(v_ej_e, dtype=np.float64)
    r_a = np.asarray(r_ea_e, dtype=np.float64)
    v_a = np.asarray(v_ea_e, dtype=np.float64)
    w = np.array([0.0, 0.0, omega_ie])
    _, u = range_sagnac(r_s, r_a, tau_s, omega_ie)
    vs_i = sagnac_rotation(v_s + np.cross(w, r_s), tau_s, omega_ie)
    va_i = v_a + np.cross(w, r_a)
    a = np.sum(u * vs_i, axis=-1)
    b = np.sum(u * va_i, axis=-1)
    if light_time:
        return (a - b) / (1.0 + a / C_MPS)
    return a - b
