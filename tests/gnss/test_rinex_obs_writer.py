"""RINEX 3.04 observation writer: column layout, round trip through the project's reader
(exact to the printed precision) and through georinex (slow, skipped when not installed)."""

from __future__ import annotations

import datetime as dt
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from tightnav.gnss.rinex.obs import read_obs
from tightnav.gnss.rinex.obs_writer import (
    ObsFileInfo,
    ssi_from_cn0,
    write_obs_data,
    write_rinex3_obs,
)
from tightnav.time import calendar_to_gps_seconds

SAMPLE = (
    Path(__file__).resolve().parents[2] / "src" / "tightnav" / "data" / "sample" / "spirent_rose"
)
T0 = float(calendar_to_gps_seconds(2023, 1, 8, 10, 0, 0.0))
#: 15 types for GPS: more than the 13 of one SYS / # / OBS TYPES line (continuation line)
G_TYPES = [f"{k}{b}{a}" for b, a in (("1", "C"), ("2", "W"), ("5", "Q")) for k in "CLDS"]
G_TYPES += ["C1W", "L1W", "C2L"]
E_TYPES = ["C1C", "L1C", "D1C", "S1C"]
R_TYPES = ["C1C", "D1C"]


def _synthetic(seed: int = 1, n_ep: int = 40):
    """Arrays with NaN holes, negative values, indicators, epochs with no satellite at all."""
    rng = np.random.default_rng(seed)
    t = T0 + np.arange(n_ep) * 0.5 + 0.1234567  # fractional tags: 0.1 µs is printed
    t[-1] = T0 + 86400 + 3599.99999996  # rounds up to the next hour: 11:00:00.0000000
    sats = {"G": ["G01", "G05", "G32"], "E": ["E11", "E36"], "R": ["R03", "R24"]}
    types = {"G": G_TYPES, "E": E_TYPES, "R": R_TYPES}
    values, lli, ssi = {}, {}, {}
    for s, ids in sats.items():
        k = len(types[s])
        v = rng.uniform(-5e3, 3e7, size=(n_ep, len(ids), k))
        v[rng.random(v.shape) < 0.15] = np.nan
        v[5] = np.nan  # an epoch where this system has nothing
        values[s] = v
        lli[s] = np.where(rng.random(v.shape) < 0.1, rng.integers(1, 8, v.shape), 0).astype(np.int8)
        ssi[s] = rng.integers(0, 10, v.shape).astype(np.int8)
        lli[s][np.isnan(v)] = 0
        ssi[s][np.isnan(v)] = 0
    values["G"][0, 0, 0] = -123456789.0005  # negative, 13 characters with its sign
    values["G"][0, 0, 1] = 9_999_999_999.999  # the largest F14.3 value
    flags = np.zeros(n_ep, dtype=np.int8)
    flags[3] = 1
    clk = rng.normal(0, 1e-4, n_ep)
    clk[2] = np.nan
    return t, sats, types, values, lli, ssi, flags, clk


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    t, sats, types, values, lli, ssi, flags, clk = _synthetic()
    path = tmp_path_factory.mktemp("w") / "synthetic.obs"
    info = ObsFileInfo(
        marker_name="TEST MARKER",
        approx_position_m=(4157161.126, 671329.198, 4774767.031),
        antenna_delta_hen_m=(0.1, 0.0, 0.0),
        comments=["x" * 75],
        glonass_slots={"R03": 5, "R24": -7},
        creation_time=dt.datetime(2024, 2, 3, 4, 5, 6),
    )
    write_rinex3_obs(
        path,
        t,
        sats,
        types,
        values,
        lli=lli,
        ssi=ssi,
        epoch_flag=flags,
        clock_offset_s=clk,
        info=info,
    )
    return path, (t, sats, types, values, lli, ssi, flags, clk)


def test_layout(written) -> None:
    path, (t, *_rest) = written
    lines = path.read_text().split("\n")
    h = lines.index(next(ln for ln in lines if ln[60:].strip() == "END OF HEADER"))
    for ln in lines[: h + 1]:
        assert len(ln) == 80, ln
    labels = [ln[60:].strip() for ln in lines[: h + 1]]
    assert labels[0] == "RINEX VERSION / TYPE" and labels[-1] == "END OF HEADER"
    assert lines[0][:9] == "     3.04" and lines[0][20] == "O" and lines[0][40] == "M"
    assert labels.count("COMMENT") == 2  # 75 characters wrapped at 60
    g = [ln for ln in lines[: h + 1] if ln[60:].strip() == "SYS / # / OBS TYPES"]
    assert g[0][:6] == "G   15" and g[1][:6] == "      "  # 15 types: one continuation line
    assert g[0][6:60].split() == G_TYPES[:13] and g[1][6:60].split() == G_TYPES[13:]
    epoch = re.compile(
        r"^> \d{4} \d\d \d\d \d\d \d\d [ \d]\d\.\d{7}  [01][ \d]{2}\d( {6}[- ]\d\.\d{12})?$"
    )
    ep_lines = [ln for ln in lines[h + 1 :] if ln.startswith(">")]
    assert len(ep_lines) == t.size
    assert all(epoch.match(ln) for ln in ep_lines), [ln for ln in ep_lines if not epoch.match(ln)]
    assert ep_lines[0][:29] == "> 2023 01 08 10 00  0.1234567"  # seconds F11.7 in columns 19-29
    assert ep_lines[-1][:29] == "> 2023 01 09 11 00  0.0000000"
    for ln in lines[h + 1 :]:
        if ln and not ln.startswith(">"):
            assert re.match(r"^[GER]\d\d", ln)
            assert (len(ln) - 3) % 16 in (0, 14, 15)


def test_round_trip_exact(written) -> None:
    path, (t, sats, types, values, lli, ssi, flags, clk) = written
    d = read_obs(path)
    assert d.warnings == []
    assert d.header.version == 3.04
    assert d.header.marker_name == "TEST MARKER"
    np.testing.assert_array_equal(
        d.header.approx_position_m, [4157161.126, 671329.198, 4774767.031]
    )
    np.testing.assert_array_equal(d.header.antenna_delta_hen_m, [0.1, 0.0, 0.0])
    assert d.header.glonass_slots == {"R03": 5, "R24": -7}
    assert d.header.interval_s == pytest.approx(0.5)
    assert d.header.time_first_obs_gps_s == pytest.approx(t[0], abs=2.5e-7)
    # tags: to the 0.1 µs printed (one float64 ulp at 1.36e9 s is 2.4e-7 s)
    np.testing.assert_allclose(d.t_gps_s, t, rtol=0, atol=2.5e-7)
    np.testing.assert_array_equal(d.epoch_flag, flags)
    np.testing.assert_array_equal(np.isnan(d.clock_offset_s), np.isnan(clk))
    ok = np.isfinite(clk)
    np.testing.assert_array_equal(
        d.clock_offset_s[ok], np.array([float(f"{c:15.12f}") for c in clk[ok]])
    )
    n = 0
    for s in sats:
        assert d.header.obs_types[s] == types[s]
        assert d.sats[s] == sats[s]
        printed = np.vectorize(lambda x: float(f"{x:.3f}") if np.isfinite(x) else np.nan)(values[s])
        np.testing.assert_array_equal(d.values[s], printed)
        np.testing.assert_array_equal(d.lli[s], lli[s])
        np.testing.assert_array_equal(d.ssi[s], ssi[s])
        n += int(np.isfinite(printed).sum())
    assert n > 1500
    assert d.values["G"][0, 0, 1] == 9_999_999_999.999


def test_sample_file_round_trip(tmp_path: Path) -> None:
    """The shipped Spirent rover file, read, written and read again: identical arrays."""
    a = read_obs(SAMPLE / "rover.obs")
    out = write_obs_data(tmp_path / "copy.obs", a)
    b = read_obs(out)
    assert b.warnings == []
    np.testing.assert_array_equal(a.t_gps_s, b.t_gps_s)
    np.testing.assert_array_equal(a.epoch_flag, b.epoch_flag)
    assert a.header.obs_types == b.header.obs_types
    for s in a.values:
        assert a.sats[s] == b.sats[s]
        np.testing.assert_array_equal(a.values[s], b.values[s])
        np.testing.assert_array_equal(a.lli[s], b.lli[s])
        np.testing.assert_array_equal(a.ssi[s], b.ssi[s])
    assert sum(int(np.isfinite(v).sum()) for v in b.values.values()) > 40000


def test_field_text_is_pythons_format(tmp_path: Path) -> None:
    """The vectorised F14.3 text equals Python's '{:14.3f}' (correct rounding, incl. exact ties
    such as 1.0625 and near-ties), over 11 orders of magnitude and both signs."""
    rng = np.random.default_rng(3)
    mag = 10.0 ** rng.uniform(-4, 9.99, 20000)
    v = mag * np.where(rng.random(mag.size) < 0.3, -1.0, 1.0)
    v = v[v > -999_999_999.9995]
    ties = np.arange(-4000, 4000) / 16.0  # k/16: exact binary values, many exact 0.0005 ties
    near = np.arange(1, 2000) * 0.001 + 0.0005  # the nearest doubles of x.xxx5
    v = np.concatenate([v, ties, near, [0.0, -0.0, 9_999_999_999.999, -999_999_999.999]])
    t = T0 + np.arange(float(v.size))
    path = write_rinex3_obs(
        tmp_path / "f.obs", t, {"G": ["G01"]}, {"G": ["C1C"]}, {"G": v[:, None, None]}
    )
    recs = [ln for ln in path.read_text().split("\n") if ln.startswith("G01")]
    got = [ln[3:17] for ln in recs]
    zero = f"{0.0:14.3f}"  # '-0.000' and '0.000' read back alike
    want = [f"{x:14.3f}" for x in v]
    want = [w if w.strip() != "-0.000" else zero for w in want]
    got = [g if g.strip() != "-0.000" else zero for g in got]
    assert got == want


def test_ssi_from_cn0() -> None:
    got = ssi_from_cn0(np.array([5.0, 12.0, 17.9, 18.0, 47.9, 48.0, 53.9, 54.0, 70.0, np.nan]))
    np.testing.assert_array_equal(got, [1, 2, 2, 3, 7, 8, 8, 9, 9, 0])


def test_bad_input(tmp_path: Path) -> None:
    t = T0 + np.arange(3.0)
    v = np.zeros((3, 1, 1))
    with pytest.raises(ValueError, match="do not fit F14.3"):
        write_rinex3_obs(tmp_path / "a.obs", t, {"G": ["G01"]}, {"G": ["C1C"]}, {"G": v + 1e10})
    with pytest.raises(ValueError, match="do not fit F14.3"):
        write_rinex3_obs(tmp_path / "a.obs", t, {"G": ["G01"]}, {"G": ["C1C"]}, {"G": v - 1e9})
    with pytest.raises(ValueError, match="shape"):
        write_rinex3_obs(tmp_path / "a.obs", t, {"G": ["G01", "G02"]}, {"G": ["C1C"]}, {"G": v})
    with pytest.raises(ValueError, match="epoch_flag"):
        write_rinex3_obs(
            tmp_path / "a.obs", t, {"G": ["G01"]}, {"G": ["C1C"]}, {"G": v}, epoch_flag=[0, 4, 0]
        )
    with pytest.raises(ValueError, match="unknown satellite system"):
        write_rinex3_obs(tmp_path / "a.obs", t, {"X": ["X01"]}, {"X": ["C1C"]}, {"X": v})


@pytest.mark.slow
def test_against_georinex(written) -> None:
    gr = pytest.importorskip("georinex")
    path, (t, sats, types, values, *_rest) = written
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = gr.load(path)
    t_gr = (ds.time.values - np.datetime64("1980-01-06")) / np.timedelta64(1, "ns") * 1e-9
    # georinex drops epochs without observations (epoch 5 here) and keeps time tags to the
    # microsecond at best
    ours = read_obs(path)
    has = np.zeros(t.size, dtype=bool)
    for v in values.values():
        has |= np.isfinite(v).any(axis=(1, 2))
    assert not has[5] and has.sum() == t.size - 1
    np.testing.assert_allclose(t_gr, t[has], rtol=0, atol=1.001e-6)
    n = 0
    for s, ids in sats.items():
        for j, code in enumerate(types[s]):
            a = ours.values[s][has, :, j]
            b = ds[code].sel(sv=ids).values
            np.testing.assert_array_equal(a, b, err_msg=f"{s} {code}")
            n += int(np.isfinite(b).sum())
    assert n > 1500
