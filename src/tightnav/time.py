"""Time scales: GPS week / time of week, calendar dates, leap seconds and system time offsets.

The package keeps time as float seconds of GPS time since the GPS epoch (1980-01-06 00:00:00),
called ``t_gps_s`` (float64 resolves ~0.2 µs over decades), or as (week, time of week).

System time relations (nominal, without the broadcast sub-nanosecond offsets):
- Galileo System Time (GST) = GPST (GST week = GPS week − 1024).
- BeiDou Time (BDT) = GPST − 14 s (BDT week = GPS week − 1356).
- QZSS time = GPST.
- GLONASS time = UTC(SU) + 3 h.
"""

from __future__ import annotations

import datetime as _dt

import numpy as np

SECONDS_PER_WEEK = 604_800.0
SECONDS_PER_DAY = 86_400.0
GPS_EPOCH = _dt.datetime(1980, 1, 6)
#: BDT = GPST − 14 s.
BDT_MINUS_GPST_S = -14.0
#: GLONASS time = UTC + 3 h.
GLONASST_MINUS_UTC_S = 3 * 3600.0
#: Week offsets of the system week numbers to the GPS week.
GST_WEEK_OFFSET = 1024
BDT_WEEK_OFFSET = 1356

#: UTC dates from which GPS − UTC takes the value given (leap seconds, IERS Bulletin C).
_LEAP_TABLE: tuple[tuple[int, int, int, int], ...] = (
    (1981, 7, 1, 1),
    (1982, 7, 1, 2),
    (1983, 7, 1, 3),
    (1985, 7, 1, 4),
    (1988, 1, 1, 5),
    (1990, 1, 1, 6),
    (1991, 1, 1, 7),
    (1992, 7, 1, 8),
    (1993, 7, 1, 9),
    (1994, 7, 1, 10),
    (1996, 1, 1, 11),
    (1997, 7, 1, 12),
    (1999, 1, 1, 13),
    (2006, 1, 1, 14),
    (2009, 1, 1, 15),
    (2012, 7, 1, 16),
    (2015, 7, 1, 17),
    (2017, 1, 1, 18),
)


def _days_from_civil(y: np.ndarray, m: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Days since 1970-01-01 for proleptic Gregorian dates (vectorised, integer arithmetic)."""
    y = np.asarray(y, dtype=np.int64)
    m = np.asarray(m, dtype=np.int64)
    d = np.asarray(d, dtype=np.int64)
    y = y - (m <= 2)
    era = np.floor_divide(y, 400)
    yoe = y - era * 400
    mp = (m + 9) % 12
    doy = (153 * mp + 2) // 5 + d - 1
    doe = yoe * 365 + yoe // 4 - yoe // 100 + doy
    return era * 146097 + doe - 719468


_GPS_EPOCH_DAYS_1970 = 3657  # 1980-01-06 minus 1970-01-01 in days


def calendar_to_gps_seconds(
    year: np.ndarray | int,
    month: np.ndarray | int,
    day: np.ndarray | int,
    hour: np.ndarray | int = 0,
    minute: np.ndarray | int = 0,
    second: np.ndarray | float = 0.0,
) -> np.ndarray | float:
    """Seconds since the GPS epoch of a calendar date in the same time scale (no leap seconds).

    Vectorised over array arguments. Two-digit years (RINEX 2) must be expanded by the caller.
    """
    days = _days_from_civil(year, month, day) - _GPS_EPOCH_DAYS_1970
    out = (
        days * SECONDS_PER_DAY
        + np.asarray(hour, dtype=np.float64) * 3600.0
        + np.asarray(minute, dtype=np.float64) * 60.0
        + np.asarray(second, dtype=np.float64)
    )
    return float(out) if np.ndim(out) == 0 else out


def gps_seconds_to_calendar(t_gps_s: float) -> tuple[int, int, int, int, int, float]:
    """Calendar date (year, month, day, hour, minute, second) of seconds since the GPS epoch."""
    whole = int(np.floor(t_gps_s))
    frac = float(t_gps_s - whole)
    d = GPS_EPOCH + _dt.timedelta(seconds=whole)
    return d.year, d.month, d.day, d.hour, d.minute, d.second + frac


def gps_seconds(week: np.ndarray | int, tow_s: np.ndarray | float) -> np.ndarray | float:
    """Seconds since the GPS epoch from GPS week and time of week."""
    w = np.asarray(week, dtype=np.float64)
    out = w * SECONDS_PER_WEEK + np.asarray(tow_s, dtype=np.float64)
    return float(out) if np.ndim(out) == 0 else out


def week_tow(t_gps_s: np.ndarray | float) -> tuple[np.ndarray | int, np.ndarray | float]:
    """GPS week and time of week (s) from seconds since the GPS epoch.

    The time of week is always in ``[0, 604800)``; times before the epoch give negative weeks.
    Returns ``(int, float)`` for a scalar, ``(int64 array, float array)`` otherwise.
    """
    t = np.asarray(t_gps_s, dtype=np.float64)
    week = np.floor(t / SECONDS_PER_WEEK)
    tow = t - week * SECONDS_PER_WEEK
    # guard against the division rounding across a week boundary: keep 0 <= tow < 1 week
    neg = tow < 0.0
    week = np.where(neg, week - 1.0, week)
    tow = np.where(neg, tow + SECONDS_PER_WEEK, tow)
    over = tow >= SECONDS_PER_WEEK
    week = np.where(over, week + 1.0, week)
    tow = np.where(over, tow - SECONDS_PER_WEEK, tow)
    if np.ndim(t) == 0:
        return int(week), float(tow)
    return week.astype(np.int64), tow


def datetime_to_gps_seconds(t: _dt.datetime) -> float:
    """Seconds since the GPS epoch of a naive datetime already expressed in GPS time."""
    return (t - GPS_EPOCH).total_seconds()


def gps_seconds_to_datetime(t_gps_s: float) -> _dt.datetime:
    """Naive datetime (in GPS time) of seconds since the GPS epoch (µs resolution)."""
    return GPS_EPOCH + _dt.timedelta(seconds=float(t_gps_s))


_LEAP_T_UTC_S = np.array(
    [calendar_to_gps_seconds(y, m, d) for y, m, d, _ in _LEAP_TABLE], dtype=np.float64
)
_LEAP_VALUE_S = np.array([n for *_, n in _LEAP_TABLE], dtype=np.float64)


def leap_seconds_at_utc(t_utc_s: np.ndarray | float) -> np.ndarray | float:
    """GPS − UTC (s) at a UTC instant given as seconds of UTC since 1980-01-06 (table lookup)."""
    idx = np.searchsorted(_LEAP_T_UTC_S, np.asarray(t_utc_s, dtype=np.float64), side="right")
    out = np.where(idx > 0, _LEAP_VALUE_S[np.maximum(idx - 1, 0)], 0.0)
    return float(out) if np.ndim(out) == 0 else out


def leap_seconds_at_gps(t_gps_s: np.ndarray | float) -> np.ndarray | float:
    """GPS − UTC (s) at a GPS-time instant (seconds since the GPS epoch)."""
    t = np.asarray(t_gps_s, dtype=np.float64)
    first = leap_seconds_at_utc(t - 18.0)  # close enough to pick the right interval, then refine
    out = leap_seconds_at_utc(t - first)
    return float(out) if np.ndim(out) == 0 else out


def utc_to_gps(t_utc_s: np.ndarray | float) -> np.ndarray | float:
    """GPS time from UTC, both as seconds since 1980-01-06 00:00:00 of their own scale."""
    return t_utc_s + leap_seconds_at_utc(t_utc_s)


def gps_to_utc(t_gps_s: np.ndarray | float) -> np.ndarray | float:
    """UTC from GPS time, both as seconds since 1980-01-06 00:00:00 of their own scale."""
    return t_gps_s - leap_seconds_at_gps(t_gps_s)


#: Seconds from the Unix epoch (1970-01-01) to the GPS epoch, on a scale without leap seconds.
UNIX_TO_GPS_EPOCH_S = _GPS_EPOCH_DAYS_1970 * SECONDS_PER_DAY


def unix_to_gps(t_unix_s: np.ndarray | float) -> np.ndarray | float:
    """GPS seconds since the GPS epoch from Unix time (UTC, leap seconds applied from the table)."""
    return utc_to_gps(np.asarray(t_unix_s, dtype=np.float64) - UNIX_TO_GPS_EPOCH_S)


def gps_to_unix(t_gps_s: np.ndarray | float) -> np.ndarray | float:
    """Unix time (UTC) from GPS seconds since the GPS epoch."""
    return gps_to_utc(t_gps_s) + UNIX_TO_GPS_EPOCH_S


def bdt_to_gps(t_bdt_s: np.ndarray | float) -> np.ndarray | float:
    """GPS time from BeiDou time (both as seconds since 1980-01-06 of their own scale)."""
    return t_bdt_s - BDT_MINUS_GPST_S


def gps_to_bdt(t_gps_s: np.ndarray | float) -> np.ndarray | float:
    """BeiDou time from GPS time (both as seconds since 1980-01-06 of their own scale)."""
    return t_gps_s + BDT_MINUS_GPST_S


def glonasst_to_gps(t_glo_s: np.ndarray | float) -> np.ndarray | float:
    """GPS time from GLONASS time (UTC(SU) + 3 h), as seconds since 1980-01-06 of their scale."""
    return utc_to_gps(np.asarray(t_glo_s, dtype=np.float64) - GLONASST_MINUS_UTC_S)


def gps_to_glonasst(t_gps_s: np.ndarray | float) -> np.ndarray | float:
    """GLONASS time from GPS time."""
    return gps_to_utc(t_gps_s) + GLONASST_MINUS_UTC_S


def system_time_to_gps(system: str, t_sys_s: np.ndarray | float) -> np.ndarray | float:
    """GPS time from a system's own time scale, for the RINEX system letter ``system``.

    GPS, Galileo, QZSS and IRNSS time are aligned with GPST to the nanosecond level; BeiDou
    time is 14 s behind; GLONASS time is UTC + 3 h.
    """
    if system == "C":
        return bdt_to_gps(t_sys_s)
    if system == "R":
        return glonasst_to_gps(t_sys_s)
    return t_sys_s


def wrap_tow_diff(dt_s: np.ndarray | float) -> np.ndarray | float:
    """Fold a time-of-week difference into ±half a week (IS-GPS-200 'tk' correction)."""
    dt = np.asarray(dt_s, dtype=np.float64)
    out = dt - np.round(dt / SECONDS_PER_WEEK) * SECONDS_PER_WEEK
    return float(out) if np.ndim(out) == 0 else out
