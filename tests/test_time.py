"""Tests of tightnav.time against the standard library and published dates.

Independent truth: ``datetime`` arithmetic, IERS Bulletin C (TAI - UTC; GPS - UTC = TAI - UTC - 19),
the GPS week roll-over dates (1999-08-22, 2019-04-07), the BeiDou and Galileo epochs, and Unix
timestamps computed by ``datetime``.
"""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from tightnav import time as T

GPS_EPOCH = dt.datetime(1980, 1, 6)
UNIX_EPOCH = dt.datetime(1970, 1, 1, tzinfo=dt.UTC)


def cal(*args: float) -> float:
    return T.calendar_to_gps_seconds(*args)


# --- calendar <-> GPS seconds ---------------------------------------------------------------------


def test_calendar_to_gps_seconds_vs_datetime_random() -> None:
    g = np.random.default_rng(11)
    n = 2000
    days = g.integers(-3000, 45000, n)  # 1971 .. 2103
    secs = g.uniform(0, 86400, n)
    dts = [
        GPS_EPOCH + dt.timedelta(days=int(d), seconds=float(s))
        for d, s in zip(days, secs, strict=True)
    ]
    y = np.array([d.year for d in dts])
    mo = np.array([d.month for d in dts])
    da = np.array([d.day for d in dts])
    hh = np.array([d.hour for d in dts])
    mi = np.array([d.minute for d in dts])
    ss = np.array([d.second + d.microsecond * 1e-6 for d in dts])
    got = T.calendar_to_gps_seconds(y, mo, da, hh, mi, ss)
    expected = np.array([(d - GPS_EPOCH).total_seconds() for d in dts])
    assert got.shape == (n,)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)
    # scalar path returns a float and agrees with the vectorised one
    s0 = T.calendar_to_gps_seconds(int(y[0]), int(mo[0]), int(da[0]), int(hh[0]), int(mi[0]), ss[0])
    assert isinstance(s0, float)
    assert s0 == got[0]


@pytest.mark.parametrize(
    ("date", "expected"),
    [
        ((1980, 1, 6), 0.0),
        ((1980, 1, 5, 23, 59, 59.5), -0.5),
        ((2000, 2, 29, 12, 0, 0), (dt.datetime(2000, 2, 29, 12) - GPS_EPOCH).total_seconds()),
        ((2100, 3, 1), (dt.datetime(2100, 3, 1) - GPS_EPOCH).total_seconds()),
    ],
)
def test_calendar_known(date: tuple, expected: float) -> None:
    assert cal(*date) == expected


def test_gps_seconds_to_calendar_and_datetime() -> None:
    t = cal(2023, 1, 8, 10, 0, 12.25)
    assert T.gps_seconds_to_calendar(t) == (2023, 1, 8, 10, 0, 12.25)
    assert T.gps_seconds_to_calendar(-1.5) == (1980, 1, 5, 23, 59, 58.5)
    d = dt.datetime(2017, 1, 1, 0, 0, 18, 250000)
    assert T.datetime_to_gps_seconds(d) == 1167264018.25
    assert T.gps_seconds_to_datetime(1167264018.25) == d
    g = np.random.default_rng(5)
    for t in g.uniform(0, 2e9, 50):
        assert abs(cal(*T.gps_seconds_to_calendar(t)) - t) < 1e-6


# --- week / time of week --------------------------------------------------------------------------


def test_week_tow_round_trip() -> None:
    g = np.random.default_rng(7)
    week = g.integers(0, 4000, 1000)
    tow = g.uniform(0, 604800, 1000)
    t = T.gps_seconds(week, tow)
    w2, tow2 = T.week_tow(t)
    np.testing.assert_array_equal(w2, week)
    np.testing.assert_allclose(tow2, tow, atol=3e-7)  # float64 spacing near 2.4e9 s is 4.8e-7
    assert w2.dtype == np.int64
    w, s = T.week_tow(1167264018.0)
    assert (w, s) == (1930, 18.0)
    assert isinstance(w, int) and isinstance(s, float)
    assert T.gps_seconds(1930, 18.0) == 1167264018.0


def test_week_tow_at_boundaries() -> None:
    for week in (0, 1, 1023, 1024, 2047, 2048, 3000):
        t = week * 604800.0
        assert T.week_tow(t) == (week, 0.0)
        before = np.nextafter(t, -np.inf)
        w, s = T.week_tow(before)
        assert 0.0 <= s < 604800.0
        assert abs(T.gps_seconds(w, s) - before) <= np.spacing(t)
        if week > 0:
            assert w == week - 1
        w, s = T.week_tow(t + 604799.5)
        assert (w, s) == (week, 604799.5)
    # negative times (before the GPS epoch) fall in week -1
    assert T.week_tow(-1.0) == (-1, 604799.0)


@pytest.mark.parametrize(
    ("date", "week"),
    [((1999, 8, 22), 1024), ((2019, 4, 7), 2048), ((1980, 1, 6), 0), ((2006, 1, 1), 1356)],
)
def test_week_rollover_dates(date: tuple, week: int) -> None:
    """GPS week roll-overs (10-bit week number wraps) at 1999-08-22 and 2019-04-07."""
    w, tow = T.week_tow(cal(*date))
    assert (w, tow) == (week, 0.0)
    assert w % 1024 == (0 if week in (1024, 2048, 0) else week % 1024)
    # the day before is the last second of the previous week
    assert T.week_tow(cal(*date) - 1.0) == (week - 1, 604799.0)


def test_system_week_offsets() -> None:
    # Galileo week 0 starts 1999-08-22 00:00 GST (= GPST); BDT week 0 at 2006-01-01 00:00 BDT
    assert T.week_tow(cal(1999, 8, 22))[0] == T.GST_WEEK_OFFSET
    bdt_epoch_in_gps = T.bdt_to_gps(cal(2006, 1, 1))
    assert T.week_tow(bdt_epoch_in_gps) == (T.BDT_WEEK_OFFSET, 14.0)


# --- leap seconds and UTC -------------------------------------------------------------------------

# (UTC date, TAI - UTC) from IERS Bulletin C; GPS - UTC = TAI - UTC - 19
TAI_MINUS_UTC = [
    ((1980, 1, 6), 19),
    ((1981, 6, 30, 23, 59, 59), 19),
    ((1981, 7, 1), 20),
    ((1985, 6, 30, 12), 22),
    ((1985, 7, 1), 23),
    ((1990, 1, 1), 25),
    ((1999, 1, 1), 32),
    ((2005, 12, 31, 23, 59, 59.999), 32),
    ((2006, 1, 1), 33),
    ((2009, 1, 1), 34),
    ((2012, 6, 30), 34),
    ((2012, 7, 1), 35),
    ((2015, 7, 1), 36),
    ((2016, 12, 31), 36),
    ((2016, 12, 31, 23, 59, 59.9), 36),
    ((2017, 1, 1), 37),
    ((2024, 6, 1), 37),
]


@pytest.mark.parametrize(("date", "tai_utc"), TAI_MINUS_UTC)
def test_leap_seconds_at_utc(date: tuple, tai_utc: int) -> None:
    assert T.leap_seconds_at_utc(cal(*date)) == tai_utc - 19


def test_leap_seconds_named_dates() -> None:
    assert T.leap_seconds_at_utc(cal(2017, 1, 1)) == 18
    assert T.leap_seconds_at_utc(cal(2016, 12, 31)) == 17
    assert T.leap_seconds_at_utc(cal(1980, 1, 6)) == 0
    assert T.leap_seconds_at_utc(cal(1980, 1, 1)) == 0
    t = np.array([cal(*d) for d, _ in TAI_MINUS_UTC])
    np.testing.assert_array_equal(T.leap_seconds_at_utc(t), [n - 19 for _, n in TAI_MINUS_UTC])


# UTC dates of the 18 leap seconds since 1980 (IERS Bulletin C); GPS - UTC is k from date k
LEAP_DATES = [
    (1981, 7, 1), (1982, 7, 1), (1983, 7, 1), (1985, 7, 1), (1988, 1, 1), (1990, 1, 1),
    (1991, 1, 1), (1992, 7, 1), (1993, 7, 1), (1994, 7, 1), (1996, 1, 1), (1997, 7, 1),
    (1999, 1, 1), (2006, 1, 1), (2009, 1, 1), (2012, 7, 1), (2015, 7, 1), (2017, 1, 1),
]  # fmt: skip


def test_leap_seconds_at_gps_around_every_leap() -> None:
    """GPS - UTC at GPS instants either side of each leap second."""
    for k, d in enumerate(LEAP_DATES, start=1):
        t_utc = cal(*d)  # first UTC second with GPS - UTC = k
        assert T.leap_seconds_at_utc(t_utc) == k
        assert T.leap_seconds_at_utc(t_utc - 0.001) == k - 1
        # GPS instant of that UTC instant, and of the last second before the leap second
        assert T.leap_seconds_at_gps(t_utc + k) == k
        assert T.leap_seconds_at_gps(t_utc + k + 3600.0) == k
        assert T.leap_seconds_at_gps(t_utc - 1.0 + (k - 1)) == k - 1
        assert T.leap_seconds_at_gps(t_utc - 1.5 + (k - 1)) == k - 1
        assert T.leap_seconds_at_gps(t_utc - 86400.0 * 30) == k - 1


def test_utc_gps_round_trips() -> None:
    g = np.random.default_rng(13)
    t_utc = g.uniform(0, 1.5e9, 5000)
    t_gps = T.utc_to_gps(t_utc)
    np.testing.assert_array_equal(T.gps_to_utc(t_gps), t_utc)
    # around each leap (outside the inserted second itself) both ways are exact
    for d, _ in TAI_MINUS_UTC:
        for off in (-2.0, -1.0, -0.25, 0.0, 0.5, 1.0, 10.0):
            u = cal(*d) + off
            assert T.gps_to_utc(T.utc_to_gps(u)) == u
    assert T.utc_to_gps(cal(2017, 1, 1)) == cal(2017, 1, 1) + 18
    assert T.utc_to_gps(cal(2016, 12, 31, 23, 59, 59)) == cal(2016, 12, 31, 23, 59, 59) + 17
    # the inserted second 2016-12-31T23:59:60 UTC (GPS t_L + 17 .. t_L + 18) has no seconds-count
    # of its own on the UTC scale: it maps onto the second before 2017-01-01
    t_l = cal(2017, 1, 1)
    assert t_l - 1.0 <= T.gps_to_utc(t_l + 17.5) < t_l


def test_unix_gps() -> None:
    assert T.unix_to_gps(1483228800.0) == 1167264018.0  # 2017-01-01T00:00:00Z
    assert T.gps_to_unix(1167264018.0) == 1483228800.0
    assert T.unix_to_gps(315964800.0) == 0.0  # GPS epoch, no leap seconds yet
    assert (
        T.UNIX_TO_GPS_EPOCH_S
        == (dt.datetime(1980, 1, 6, tzinfo=dt.UTC) - UNIX_EPOCH).total_seconds()
    )
    d = dt.datetime(2023, 1, 8, 10, 0, 0, tzinfo=dt.UTC)
    assert T.unix_to_gps(d.timestamp()) == cal(2023, 1, 8, 10, 0, 18)
    g = np.random.default_rng(17)
    u = g.uniform(3.2e8, 2.0e9, 3000)
    np.testing.assert_array_equal(T.gps_to_unix(T.unix_to_gps(u)), u)


# --- system times ---------------------------------------------------------------------------------


def test_bdt() -> None:
    t = cal(2023, 1, 8, 10)
    assert T.BDT_MINUS_GPST_S == -14.0
    assert T.gps_to_bdt(t) == t - 14.0
    assert T.bdt_to_gps(t - 14.0) == t
    assert T.system_time_to_gps("C", t - 14.0) == t
    arr = np.array([t, t + 1.0])
    np.testing.assert_array_equal(T.bdt_to_gps(T.gps_to_bdt(arr)), arr)


def test_glonass_time() -> None:
    # GLONASST = UTC + 3 h; on 2023-01-08 GPS - UTC = 18 s
    t_glo = cal(2023, 1, 8, 13, 0, 0)
    assert T.glonasst_to_gps(t_glo) == cal(2023, 1, 8, 10, 0, 18)
    assert T.system_time_to_gps("R", t_glo) == cal(2023, 1, 8, 10, 0, 18)
    assert T.gps_to_glonasst(cal(2023, 1, 8, 10, 0, 18)) == t_glo
    # before 1981-07-01 there were no leap seconds: GLONASST - GPST = 3 h
    assert T.glonasst_to_gps(cal(1981, 1, 1, 3)) == cal(1981, 1, 1)
    g = np.random.default_rng(19)
    t = g.uniform(0, 1.5e9, 1000)
    t_gps = T.utc_to_gps(t)
    np.testing.assert_array_equal(T.glonasst_to_gps(T.gps_to_glonasst(t_gps)), t_gps)


@pytest.mark.parametrize("system", ["G", "E", "J", "I", "S"])
def test_systems_aligned_with_gpst(system: str) -> None:
    t = 1.3e9 + 0.125
    assert T.system_time_to_gps(system, t) == t


def test_wrap_tow_diff() -> None:
    assert T.wrap_tow_diff(100.0) == 100.0
    assert T.wrap_tow_diff(604000.0) == -800.0
    assert T.wrap_tow_diff(-604000.0) == 800.0
    assert T.wrap_tow_diff(302399.0) == 302399.0
    assert T.wrap_tow_diff(-302399.0) == -302399.0
    assert T.wrap_tow_diff(302401.0) == -302399.0
    # across a week boundary: ephemeris at tow 604000, observation at tow 100 of the next week
    assert T.wrap_tow_diff(100.0 - 604000.0) == 900.0
    x = np.array([0.0, 604800.0 + 5.0, -2 * 604800.0 - 5.0, 302400.0])
    out = T.wrap_tow_diff(x)
    np.testing.assert_array_equal(out[:3], [0.0, 5.0, -5.0])
    assert abs(out[3]) == 302400.0
    assert np.all(np.abs(out) <= 302400.0)
