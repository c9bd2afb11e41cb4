"""Tests of the RINEX observation reader (tightnav.gnss.rinex.obs).

Truth comes from three independent places:
- synthetic files written here with Python's own ``%14.3f`` formatting from a closed-form value
  formula (the expected value of every field is known exactly);
- small hand-made fixtures in tests/data/rinex with literal values read off the text;
- georinex on the shared real files (slow; skipped when georinex or ../shared/data is absent).
"""

from __future__ import annotations

import gzip
import math
import re
from pathlib import Path

import numpy as np
import pytest

from tightnav.errors import InputFileError
from tightnav.gnss.rinex.obs import read_obs
from tightnav.time import calendar_to_gps_seconds

# ---------------------------------------------------------------------------------------------
# synthetic files with a value formula


def _hline(content: str, label: str) -> str:
    return f"{content:<60s}{label:<20s}"


def _truth(sys: str, prn: int, code: str, j: int, e: int) -> tuple[float | None, int, int]:
    """Expected (value, LLI, SSI) of observable j (code) of satellite sys+prn at epoch e."""
    if (prn * 7 + j * 3 + e) % 11 == 0:
        return None, 0, 0
    s = "GRECJ".index(sys)
    kind = code[0]
    if kind == "C":
        x = 2.0e7 + 1.0e5 * prn + 1.0e3 * j + 0.125 * e + 0.001 * (prn + s)
    elif kind == "L":
        x = 1.0e8 + 1.7e5 * prn - 3.3e3 * j + 1234.567 * e - 0.001 * s
    elif kind == "D":
        x = -3000.0 + 97.3 * prn - 11.0 * e + 0.001 * j
    elif kind == "P":
        x = 2.1e7 + 1.0e5 * prn + 1.0e3 * j + 0.375 * e
    else:
        x = 30.0 + 0.25 * prn + 0.5 * j + 0.001 * e
    value = float(f"{x:14.3f}")
    lli = (prn + j + e) % 3 if kind == "L" else 0
    ssi = (prn + e) % 10 if kind in "CL" else 0
    return value, lli, ssi


def _field(value: float | None, lli: int, ssi: int) -> str:
    if value is None:
        return " " * 16
    return f"{value:14.3f}{lli if lli else ' '}{ssi if ssi else ' '}"


TYPES3 = {
    "G": ["C1C", "L1C", "D1C", "S1C", "C2W", "L2W"],
    "R": ["C1C", "L1C", "D1C", "S1C"],
    "E": ["C1C", "L1C", "D1C", "S1C", "C5Q", "L5Q", "D5Q", "S5Q", "C7Q", "L7Q", "D7Q", "S7Q"]
    + ["C8Q", "L8Q", "D8Q"],
    "C": ["C2I", "L2I", "D2I", "S2I"],
    "J": ["C1C", "L1C"],
}
# (seconds after 2024-06-24 08:20:00, flag, satellites); None = event record
EPOCHS3 = [
    (0.0, 0, ["G05", "G12", "R01", "R07", "E11", "E30", "C01", "C19", "J02", "G01"]),
    (1.0, 0, ["G05", "R01", "E11", "C19"]),
    None,  # event flag 4 (two header lines)
    (2.0, 0, []),  # empty epoch (kept)
    (3.0, 1, ["G12", "G05", "C01", "J02", "E30"]),
]


def _v3_header(types: dict[str, list[str]], time_system: str = "GPS", extra: str = "") -> str:
    out = [
        _hline("     3.04           OBSERVATION DATA    M", "RINEX VERSION / TYPE"),
        _hline(
            "tightnav test       hand-made           20260101 000000 UTC", "PGM / RUN BY / DATE"
        ),
        _hline("SYNTH", "MARKER NAME"),
        _hline("  -481819.3135  5507219.9538  3170373.7354", "APPROX POSITION XYZ"),
        _hline("        0.1000        0.0200        0.0300", "ANTENNA: DELTA H/E/N"),
    ]
    for sys, codes in types.items():
        for k in range(0, len(codes), 13):
            head = f"{sys}  {len(codes):3d}" if k == 0 else " " * 6
            out.append(
                _hline(head + "".join(f" {c}" for c in codes[k : k + 13]), "SYS / # / OBS TYPES")
            )
    out += [
        _hline("     1.000", "INTERVAL"),
        _hline(
            f"  2024     6    24     8    20    0.0000000     {time_system}", "TIME OF FIRST OBS"
        ),
        _hline("    18", "LEAP SECONDS"),
        _hline("  2 R01  1 R07  5", "GLONASS SLOT / FRQ #"),
    ]
    if extra:
        out.append(extra)
    out.append(_hline("", "END OF HEADER"))
    return "\n".join(out) + "\n"


def _v3_epoch_line(sec: float, flag: int, n: int, clock: float | None = None) -> str:
    s = f"> 2024 06 24 08 20{sec:11.7f}  {flag:1d}{n:3d}"
    return s + (f"      {clock:15.12f}" if clock is not None else "")


def _v3_text(time_system: str = "GPS") -> str:
    out = [_v3_header(TYPES3, time_system)]
    e = 0
    for ep in EPOCHS3:
        if ep is None:
            out.append(_v3_epoch_line(1.5, 4, 2) + "\n")
            out.append(_hline("EVENT COMMENT", "COMMENT") + "\n")
            out.append(_hline("NEWNAME", "MARKER NAME") + "\n")
            out.append(_v3_epoch_line(1.0, 6, 1) + "\n")  # cycle-slip record: skipped
            out.append("G05" + _field(1.0, 1, 1) * 6 + "\n")
            continue
        sec, flag, sats = ep
        clock = 0.000123456789 if e == 0 else None
        out.append(_v3_epoch_line(sec, flag, len(sats), clock) + "\n")
        for sat in sats:
            sys, prn = sat[0], int(sat[1:])
            fields = [_field(*_truth(sys, prn, c, j, e)) for j, c in enumerate(TYPES3[sys])]
            out.append((sat + "".join(fields)).rstrip() + "\n")
        e += 1
    return "".join(out)


TYPES2 = ["C1", "L1", "L2", "P2", "D1", "D2", "S1", "S2", "C2", "C5", "L5"]
EPOCHS2 = [
    # (year, month, day, hour, minute, second, flag, satellites)
    (1999, 12, 31, 23, 59, 30.0, 0, [f"G{p:02d}" for p in range(1, 11)] + ["R01", "R02", "R24"]),
    None,  # events: flag 6 (cycle slip), flag 5 (external event), flag 4 with a comment
    (2000, 1, 1, 0, 0, 0.0, 0, ["G01", "R01"]),
    (2000, 1, 1, 0, 0, 30.0, 0, ["G03"] + [f"G{p:02d}" for p in range(10, 24)]),
]


def _v2_header(system: str = "M", time_system: str = "GPS", types: list[str] = TYPES2) -> str:
    out = [
        _hline(f"     2.11           OBSERVATION DATA    {system}", "RINEX VERSION / TYPE"),
        _hline("SYNTH2", "MARKER NAME"),
        _hline("  4000000.0000  3000000.0000  4000000.0000", "APPROX POSITION XYZ"),
        _hline("        1.2340        0.0000        0.0000", "ANTENNA: DELTA H/E/N"),
    ]
    for k in range(0, len(types), 9):
        head = f"{len(types):6d}" if k == 0 else " " * 6
        out.append(
            _hline(head + "".join(f"    {c}" for c in types[k : k + 9]), "# / TYPES OF OBSERV")
        )
    out += [
        _hline("    30.000", "INTERVAL"),
        _hline(
            f"  1999    12    31    23    59   30.0000000     {time_system}", "TIME OF FIRST OBS"
        ),
        _hline("", "END OF HEADER"),
    ]
    return "\n".join(out) + "\n"


def _v2_epoch_lines(t: tuple, flag: int, sats: list[str], clock: float | None = None) -> list[str]:
    y, mo, d, h, mi, s = t
    head = f" {y % 100:02d} {mo:2d} {d:2d} {h:2d} {mi:2d}{s:11.7f}  {flag:1d}{len(sats):3d}"
    ids = [sat[0] + f"{int(sat[1:]):2d}" for sat in sats]  # 'G 3' style PRNs
    lines = [head + "".join(ids[:12]) + (f"{clock:12.9f}" if clock is not None else "")]
    for k in range(12, len(ids), 12):
        lines.append(" " * 32 + "".join(ids[k : k + 12]))
    return lines


def _v2_text(system: str = "M", time_system: str = "GPS") -> str:
    out = [_v2_header(system, time_system).rstrip("\n")]
    e = 0
    for ep in EPOCHS2:
        if ep is None:
            out += _v2_epoch_lines((2000, 1, 1, 0, 0, 0.0), 6, ["G01"])
            out += [_field(1.0, 1, 1) * 5] * 3
            out.append(" 00  1  1  0  0  0.5000000  5  0")
            out.append("                            4  1")
            out.append(_hline("A COMMENT INSIDE THE DATA", "COMMENT"))
            continue
        *t, flag, sats = ep
        out += _v2_epoch_lines(tuple(t), flag, sats, 0.000123456 if e == 0 else None)
        for sat in sats:
            sys, prn = sat[0], int(sat[1:])
            fields = [_field(*_truth(sys, prn, c, j, e)) for j, c in enumerate(TYPES2)]
            for k in range(0, len(fields), 5):
                out.append("".join(fields[k : k + 5]).rstrip())
        e += 1
    return "\n".join(out) + "\n"


def _check_against_truth(d, types: dict[str, list[str]], epochs: list[list[str]]) -> int:
    """Compare every value/LLI/SSI of ``d`` with the formula; return the number of values."""
    count = 0
    for sys, codes in types.items():
        expected_sats = sorted({s for sats in epochs for s in sats if s[0] == sys})
        assert d.sats[sys] == expected_sats
        assert d.header.obs_types[sys] == codes
        v = d.values[sys]
        assert v.shape == (len(epochs), len(expected_sats), len(codes))
        for e, sats in enumerate(epochs):
            for i, sat in enumerate(expected_sats):
                for j, code in enumerate(codes):
                    if sat in sats:
                        val, lli, ssi = _truth(sys, int(sat[1:]), code, j, e)
                    else:
                        val, lli, ssi = None, 0, 0
                    if val is None:
                        assert math.isnan(v[e, i, j]), (sys, sat, code, e)
                    else:
                        assert v[e, i, j] == val, (sys, sat, code, e)
                        count += 1
                    assert d.lli[sys][e, i, j] == lli
                    assert d.ssi[sys][e, i, j] == ssi
    return count


@pytest.fixture
def v3_file(tmp_path: Path) -> Path:
    p = tmp_path / "synth.rnx"
    p.write_text(_v3_text())
    return p


@pytest.fixture
def v2_file(tmp_path: Path) -> Path:
    p = tmp_path / "synth.00o"
    p.write_text(_v2_text())
    return p


def test_v3_synthetic_values_exact(v3_file: Path):
    d = read_obs(v3_file)
    obs_epochs = [ep[2] for ep in EPOCHS3 if ep is not None]
    assert d.n_epochs == 4
    t0 = calendar_to_gps_seconds(2024, 6, 24, 8, 20, 0.0)
    np.testing.assert_array_equal(d.t_gps_s, t0 + np.array([0.0, 1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(d.epoch_flag, [0, 0, 0, 1])
    assert d.clock_offset_s[0] == 0.000123456789
    assert np.isnan(d.clock_offset_s[1:]).all()
    n = _check_against_truth(d, TYPES3, obs_epochs)
    assert n > 100
    # the empty epoch is kept with all-NaN rows
    assert all(np.isnan(d.values[s][2]).all() for s in d.values)
    # event record recorded with its lines; cycle-slip record skipped
    assert len(d.events) == 1
    line_no, flag, text = d.events[0]
    assert flag == 4 and len(text) == 2 and text[0].startswith("EVENT COMMENT")
    assert _v3_text().split("\n")[line_no - 1].startswith("> 2024 06 24 08 20  1.5000000  4")
    assert d.warnings == []
    h = d.header
    assert h.version == 3.04 and h.file_system == "M" and h.marker_name == "SYNTH"
    np.testing.assert_array_equal(h.approx_position_m, [-481819.3135, 5507219.9538, 3170373.7354])
    np.testing.assert_array_equal(h.antenna_delta_hen_m, [0.1, 0.02, 0.03])
    assert h.interval_s == 1.0 and h.leap_seconds == 18 and h.time_system == "GPS"
    assert h.glonass_slots == {"R01": 1, "R07": 5}
    assert h.time_first_obs_gps_s == t0
    # accessors
    g = d.get("G", "L1C")
    assert g.shape == (4, 3)
    assert g[0, d.sat_index("G12")] == _truth("G", 12, "L1C", 1, 0)[0]
    assert d.get("G", "C5Q") is None and d.get("S", "C1C") is None


def test_v2_synthetic_values_exact(v2_file: Path):
    d = read_obs(v2_file)
    obs_epochs = [ep[7] for ep in EPOCHS2 if ep is not None]
    assert d.n_epochs == 3
    expected_t = [
        calendar_to_gps_seconds(1999, 12, 31, 23, 59, 30.0),  # two-digit year 99 -> 1999
        calendar_to_gps_seconds(2000, 1, 1, 0, 0, 0.0),  # 00 -> 2000
        calendar_to_gps_seconds(2000, 1, 1, 0, 0, 30.0),
    ]
    np.testing.assert_array_equal(d.t_gps_s, expected_t)
    assert d.clock_offset_s[0] == 0.000123456 and np.isnan(d.clock_offset_s[1])
    n = _check_against_truth(d, {"G": TYPES2, "R": TYPES2}, obs_epochs)
    assert n > 250
    assert [(f, len(t)) for _, f, t in d.events] == [(5, 0), (4, 1)]
    assert d.warnings == []
    assert d.header.version == 2.11 and d.header.marker_name == "SYNTH2"
    assert d.header.time_first_obs_gps_s == expected_t[0]


def test_compressed_inputs_give_identical_arrays(tmp_path: Path, v3_file: Path, v2_file: Path):
    hatanaka = pytest.importorskip("hatanaka")
    # rnx2crx rejects RINEX 2 cycle-slip records (flag 6) that carry data: leave that one out
    v2_lines = _lines_of(v2_file)
    k = next(i for i, ln in enumerate(v2_lines) if ln[26:29] == "  6")
    v2_noslip = tmp_path / "noslip.00o"
    v2_noslip.write_text("\n".join(v2_lines[:k] + v2_lines[k + 4 :]))
    for src in (v3_file, v2_noslip):
        ref = read_obs(src)
        gz = tmp_path / (src.name + ".gz")
        gz.write_bytes(gzip.compress(src.read_bytes()))
        crx = tmp_path / (src.stem + ".crx")
        crx.write_bytes(hatanaka.rnx2crx(src.read_bytes()))
        for p in (gz, crx):
            d = read_obs(p)
            np.testing.assert_array_equal(d.t_gps_s, ref.t_gps_s)
            for s in ref.values:
                assert d.sats[s] == ref.sats[s]
                np.testing.assert_array_equal(d.values[s], ref.values[s])
                np.testing.assert_array_equal(d.lli[s], ref.lli[s])


@pytest.mark.parametrize(
    ("time_system", "offset_s"), [("GPS", 0.0), ("GAL", 0.0), ("BDT", 14.0), ("GLO", 18.0)]
)
def test_time_system_conversion(tmp_path: Path, time_system: str, offset_s: float):
    """BDT = GPST - 14 s; RINEX 'GLO' tags are UTC, GPS - UTC = 18 s in 2024."""
    p = tmp_path / "ts.rnx"
    p.write_text(_v3_text(time_system))
    d = read_obs(p)
    assert d.header.time_system == time_system
    t0 = calendar_to_gps_seconds(2024, 6, 24, 8, 20, 0.0)
    assert d.t_gps_s[0] == t0 + offset_s


def test_v2_glonass_only_file_defaults_to_utc(tmp_path: Path):
    text = _v2_header("R", time_system="   ", types=["C1", "L1"])
    text += "\n".join(_v2_epoch_lines((2005, 4, 2, 0, 0, 0.0), 0, ["R01"]))
    text += "\n  20000000.000   100000000.000\n"
    p = tmp_path / "glo.05o"
    p.write_text(text)
    d = read_obs(p)
    assert d.header.time_system == "GLO" and d.sats == {"R": ["R01"]}
    assert d.t_gps_s[0] == calendar_to_gps_seconds(2005, 4, 2, 0, 0, 0.0) + 13.0  # GPS-UTC
    assert d.values["R"][0, 0, 1] == 100000000.0


def test_scale_factor_applied(tmp_path: Path):
    scale = _hline("G   10  1 L1C", "SYS / SCALE FACTOR")
    text = _v3_header({"G": ["C1C", "L1C"]}, extra=scale)
    text += _v3_epoch_line(0.0, 0, 1) + "\n"
    text += "G07  22000000.123  1234567890.1230\n"
    p = tmp_path / "scale.rnx"
    p.write_text(text)
    d = read_obs(p)
    assert d.header.scale_factors == {"G": {"L1C": 10.0}}
    assert d.values["G"][0, 0, 0] == 22000000.123
    assert d.values["G"][0, 0, 1] == pytest.approx(123456789.0123, abs=1e-7)


# ---------------------------------------------------------------------------------------------
# bad input


def _lines_of(p: Path) -> list[str]:
    return p.read_text().split("\n")


def test_truncated_last_epoch_v3(tmp_path: Path, v3_file: Path):
    lines = _lines_of(v3_file)
    last_epoch = max(i for i, ln in enumerate(lines) if ln.startswith(">"))
    for cut, desc in ((len(lines) - 3, "missing records"), (len(lines) - 2, "cut mid-line")):
        text = "\n".join(lines[:cut]) + "\n"
        if desc == "cut mid-line":
            text = "\n".join(lines[: cut + 1])[:-40]  # last record cut inside a number
        p = tmp_path / f"trunc_{cut}.rnx"
        p.write_text(text)
        d = read_obs(p)
        assert d.n_epochs == 3, desc
        assert f"truncated last epoch at line {last_epoch + 1} dropped" in d.warnings
        ref = read_obs(v3_file)
        np.testing.assert_array_equal(d.values["G"][:, :2], ref.values["G"][:3, :2])


def test_truncated_last_epoch_v2(tmp_path: Path, v2_file: Path):
    lines = _lines_of(v2_file)
    last_epoch = max(i for i, ln in enumerate(lines) if ln.startswith(" 00  1  1  0  0 30"))
    p = tmp_path / "trunc.00o"
    p.write_text("\n".join(lines[:-5]) + "\n")
    d = read_obs(p)
    assert d.n_epochs == 2
    assert d.warnings == [f"truncated last epoch at line {last_epoch + 1} dropped"]
    p.write_text("\n".join(lines[:-2])[:-30])  # cut inside the last number
    d = read_obs(p)
    assert d.n_epochs == 2 and len(d.warnings) == 1


def test_truncated_everything_is_an_error(tmp_path: Path, v3_file: Path):
    lines = _lines_of(v3_file)
    first = min(i for i, ln in enumerate(lines) if ln.startswith(">"))
    p = tmp_path / "t.rnx"
    p.write_text("\n".join(lines[: first + 3]) + "\n")
    with pytest.raises(InputFileError, match="no readable observation epoch"):
        read_obs(p)
    p.write_text("\n".join(lines[:first]) + "\n")  # header only
    with pytest.raises(InputFileError, match=r"t\.rnx"):
        read_obs(p)


def test_garbage_line_v3_skips_only_that_record(tmp_path: Path, v3_file: Path):
    lines = _lines_of(v3_file)
    first = min(i for i, ln in enumerate(lines) if ln.startswith(">"))
    bad_field = lines[first + 2][:20] + "  12x45.678" + lines[first + 2][31:]
    lines2 = lines[: first + 2] + ["%%% garbage line %%%", bad_field] + lines[first + 3 :]
    p = tmp_path / "garbage.rnx"
    p.write_text("\n".join(lines2))
    d = read_obs(p)
    ref = read_obs(v3_file)
    assert d.n_epochs == ref.n_epochs
    assert f"1 unreadable lines skipped (line {first + 3})" in d.warnings
    msg = f"1 satellite records with unreadable fields skipped (line {first + 4})"
    assert msg in d.warnings
    sat = lines[first + 2][:3]
    i = ref.sat_index(sat)
    assert np.isnan(d.values[sat[0]][0, i]).all()  # that record is dropped ...
    ref.values[sat[0]][0, i] = np.nan
    for s in ref.values:  # ... and nothing else changed
        np.testing.assert_array_equal(d.values[s], ref.values[s])


def test_garbage_epoch_line_v3(tmp_path: Path, v3_file: Path):
    lines = _lines_of(v3_file)
    k = [i for i, ln in enumerate(lines) if ln.startswith(">")][1]
    lines[k] = "> 2024 06 24 08 2x  1.0000000  0  4"
    p = tmp_path / "badepoch.rnx"
    p.write_text("\n".join(lines))
    d = read_obs(p)
    assert d.n_epochs == 3
    assert f"1 unreadable epoch lines: epoch skipped (line {k + 1})" in d.warnings


def test_garbage_inside_v2_resynchronises(tmp_path: Path, v2_file: Path):
    lines = _lines_of(v2_file)
    k = next(i for i, ln in enumerate(lines) if ln.startswith(" 00  1  1  0  0  0.0000000  0"))
    lines.insert(k + 2, "THIS LINE IS GARBAGE")
    p = tmp_path / "garbage.00o"
    p.write_text("\n".join(lines))
    d = read_obs(p)
    assert d.n_epochs == 2  # the damaged epoch is skipped, the next one is found again
    assert any(f"line {k + 1})" in w and "skipped" in w for w in d.warnings)
    ref = read_obs(v2_file)
    np.testing.assert_array_equal(d.t_gps_s, ref.t_gps_s[[0, 2]])
    np.testing.assert_array_equal(d.get("G", "C1")[1], ref.get("G", "C1")[2])


def test_v2_garbage_that_cannot_be_resynchronised(tmp_path: Path):
    text = _v2_header("G", types=["C1"]) + "garbage garbage\nmore garbage\n"
    p = tmp_path / "bad.05o"
    p.write_text(text)
    with pytest.raises(InputFileError) as ei:
        read_obs(p)
    assert ei.value.line == len(text.split("\n")) - 2 and "bad.05o" in str(ei.value)


def test_wrong_file_types(tmp_path: Path):
    nav = tmp_path / "brdc.24n"
    nav.write_text(
        _hline("     3.04           N: GNSS NAV DATA    M: MIXED", "RINEX VERSION / TYPE")
        + "\n"
        + _hline("", "END OF HEADER")
        + "\n"
    )
    binary = tmp_path / "random.bin"
    binary.write_bytes(bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8)))
    text = tmp_path / "notes.txt"
    text.write_text("hello\nworld\n")
    for p in (nav, binary, text):
        with pytest.raises(InputFileError, match="not a RINEX observation file") as ei:
            read_obs(p)
        assert p.name in str(ei.value)
    with pytest.raises(InputFileError, match="not found"):
        read_obs(tmp_path / "missing.obs")


def test_shared_nav_file_is_rejected(shared_data: Path):
    with pytest.raises(InputFileError, match="not a RINEX observation file"):
        read_obs(shared_data / "matrtklib-static" / "base.nav")


def test_header_without_end_of_header(tmp_path: Path, v3_file: Path):
    p = tmp_path / "noend.rnx"
    p.write_text(v3_file.read_text().replace("END OF HEADER", "COMMENT"))
    with pytest.raises(InputFileError, match="END OF HEADER"):
        read_obs(p)


def test_bad_obs_type_count_is_an_error(tmp_path: Path, v3_file: Path):
    p = tmp_path / "badtypes.rnx"
    p.write_text(v3_file.read_text().replace("G    6 C1C", "G    x C1C"))
    with pytest.raises(InputFileError, match="number of observation types") as ei:
        read_obs(p)
    assert ei.value.line == 6


# ---------------------------------------------------------------------------------------------
# fixtures kept in the repository


def test_fixture_matrtklib_trimmed(fixtures: Path):
    """First three epochs of MatRTKLIB's rover.obs (MIT); literal values read off the text."""
    d = read_obs(fixtures / "rinex" / "matrtklib_rover_3epochs.obs")
    assert d.n_epochs == 3
    assert d.header.version == 3.04 and d.header.marker_name == "SEPT"
    assert d.header.glonass_slots["R03"] == 5 and d.header.glonass_slots["R02"] == -4
    assert d.header.obs_types["G"][:5] == ["X1", "C1C", "L1C", "D1C", "S1C"]
    c01 = d.sat_index("C01")
    # "C01         9.000    36842422.530 7 191848164.08007       161.587 7 ..."
    assert d.get("C", "C2I")[0, c01] == 36842422.530
    assert d.get("C", "L2I")[0, c01] == 191848164.080
    assert d.lli["C"][0, c01, 2] == 0 and d.ssi["C"][0, c01, 2] == 7
    assert d.get("C", "D2I")[0, c01] == 161.587
    c23 = d.sat_index("C23")  # C23 has no B3 (C6I) signal: blank fields
    assert np.isnan(d.get("C", "C7I")[0, c23]) and d.get("C", "C6I")[0, c23] == 24656796.061
    assert d.t_gps_s[2] - d.t_gps_s[0] == 2.0


# ---------------------------------------------------------------------------------------------
# against georinex on the shared real files (slow)

SHARED_FILES = {
    "rover": "matrtklib-static/rover.obs",
    "spirent_static": "spirent-static-4h/Iono-none_tropo-none/Spirent_RINEX_MO.obs",
    "rose": "spirent-rose/iono-none_tropo-none/Rover-dynamic_MO_Spirent.obs",
    "rinex2": "rtklib-rinex2/07590920.05o",
}


def _fix_counts(src: Path, dst: Path) -> None:
    """Copy of a RINEX 3 file with each epoch's satellite count set to its number of records.

    The Spirent static file declares 43 satellites per epoch but holds 41 records; georinex
    trusts the count (and then fails), tightnav uses the '>' markers. georinex reads the
    corrected copy, tightnav the original.
    """
    lines = src.read_bytes().split(b"\n")
    h = next(i for i, ln in enumerate(lines) if b"END OF HEADER" in ln)
    mk = [i for i in range(h + 1, len(lines)) if lines[i][:1] == b">"]
    mk.append(len(lines) - (lines[-1] == b""))
    for a, b in zip(mk[:-1], mk[1:], strict=True):
        lines[a] = lines[a][:32] + b"%3d" % (b - a - 1) + lines[a][35:]
    dst.write_bytes(b"\n".join(lines))


@pytest.fixture(scope="module", params=list(SHARED_FILES))
def georinex_pair(request, shared_data: Path, tmp_path_factory):
    gr = pytest.importorskip("georinex")
    import warnings

    path = shared_data / SHARED_FILES[request.param]
    gr_path = path
    if request.param == "spirent_static":
        gr_path = tmp_path_factory.mktemp("gr") / path.name
        _fix_counts(path, gr_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = gr.load(gr_path, useindicators=request.param == "rinex2")
    return request.param, read_obs(path), ds


@pytest.mark.slow
@pytest.mark.shared
def test_against_georinex(georinex_pair):
    name, d, ds = georinex_pair
    # same epochs (georinex truncates time tags to the millisecond: 30.0020000 -> 30.001)
    t_gr = (ds.time.values - np.datetime64("1980-01-06")) / np.timedelta64(1, "ns") * 1e-9
    assert d.n_epochs == t_gr.size
    np.testing.assert_allclose(d.t_gps_s, t_gr, rtol=0, atol=1.001e-3)
    # same satellites
    ours = sorted(s for v in d.sats.values() for s in v)
    assert ours == sorted(ds.sv.values.tolist())
    n = 0
    for sys, sats in d.sats.items():
        for code in d.header.obs_types[sys]:
            a = d.get(sys, code)
            if code not in ds:
                assert np.isnan(a).all(), (sys, code)
                continue
            b = ds[code].sel(sv=sats).values
            np.testing.assert_array_equal(a, b, err_msg=f"{name} {sys} {code}")
            n += int(np.isfinite(b).sum())
            if f"{code}lli" in ds:
                lli = ds[f"{code}lli"].sel(sv=sats).values
                j = d.header.obs_types[sys].index(code)
                np.testing.assert_array_equal(d.lli[sys][:, :, j], np.nan_to_num(lli))
    assert n > 3000


@pytest.mark.shared
def test_rinex2_exact_time_tag(shared_data: Path):
    """07590920.05o line 399 reads ' 05  4  2  0 21 30.0020000': kept to the microsecond."""
    d = read_obs(shared_data / SHARED_FILES["rinex2"])
    t = calendar_to_gps_seconds(2005, 4, 2, 0, 21, 30.002)
    assert np.min(np.abs(d.t_gps_s - t)) < 1e-6
    assert [f for _, f, _ in d.events] == [4, 4, 4]  # three "RINEX FILE SPLICE" comments
    assert d.header.approx_position_m[0] == -3976219.5082


@pytest.mark.shared
def test_spirent_static_count_mismatch_is_reported(shared_data: Path):
    d = read_obs(shared_data / SHARED_FILES["spirent_static"])
    assert d.n_epochs == 49
    assert sum(len(v) for v in d.sats.values()) == 65
    assert any("fewer satellite records than declared" in w for w in d.warnings)
    assert d.header.glonass_slots["R10"] == -7 and len(d.header.glonass_slots) == 26


def test_v2_observation_types_redefined_by_event(tmp_path: Path):
    """A flag-4 event carrying '# / TYPES OF OBSERV' changes the record layout from there on."""
    text = _v2_header("G", types=["C1", "L1"])
    text += "\n".join(_v2_epoch_lines((2005, 4, 2, 0, 0, 0.0), 0, ["G01"]))
    text += "\n" + _field(20000000.001, 0, 0) + _field(100000000.002, 0, 0) + "\n"
    text += "                            4  1\n"
    text += _hline("     3    C1    S1    L1", "# / TYPES OF OBSERV") + "\n"
    text += "\n".join(_v2_epoch_lines((2005, 4, 2, 0, 0, 30.0), 0, ["G01"]))
    text += "\n" + _field(20000000.003, 0, 0) + _field(45.25, 0, 0) + _field(100000000.004, 0, 0)
    text += "\n"
    p = tmp_path / "redef.05o"
    p.write_text(text)
    d = read_obs(p)
    assert d.header.obs_types["G"] == ["C1", "L1", "S1"]
    np.testing.assert_array_equal(d.get("G", "C1")[:, 0], [20000000.001, 20000000.003])
    np.testing.assert_array_equal(d.get("G", "L1")[:, 0], [100000000.002, 100000000.004])
    assert np.isnan(d.get("G", "S1")[0, 0]) and d.get("G", "S1")[1, 0] == 45.25


def test_random_corruption_never_escapes_as_traceback(tmp_path: Path, v3_file: Path, v2_file: Path):
    """Seeded mutations (deleted, duplicated, swapped, garbled, truncated lines): every outcome is
    either a result or an InputFileError naming the file."""
    rng = np.random.default_rng(20260101)
    sources = [_lines_of(v3_file), _lines_of(v2_file)]
    p = tmp_path / "mutant.obs"
    outcomes = {"ok": 0, "error": 0}
    for it in range(300):
        lines = list(sources[it % 2])
        for _ in range(int(rng.integers(1, 4))):
            i = int(rng.integers(len(lines)))
            op = int(rng.integers(5))
            if op == 0:
                del lines[i]
            elif op == 1:
                lines.insert(i, lines[i])
            elif op == 2:
                j = int(rng.integers(len(lines)))
                lines[i], lines[j] = lines[j], lines[i]
            elif op == 3 and lines[i]:
                chars = list(lines[i])
                for k in rng.integers(len(chars), size=3):
                    chars[k] = chr(int(rng.integers(32, 127)))
                lines[i] = "".join(chars)
            else:
                lines = lines[: i + 1]
                lines[-1] = lines[-1][: int(rng.integers(len(lines[-1]) + 1))]
        p.write_text("\n".join(lines), encoding="latin-1")
        try:
            d = read_obs(p)
        except InputFileError as exc:
            assert "mutant.obs" in str(exc)
            outcomes["error"] += 1
            continue
        outcomes["ok"] += 1
        assert d.n_epochs >= 1 and d.t_gps_s.shape == d.epoch_flag.shape
        for s, v in d.values.items():
            assert v.shape[:2] == (d.n_epochs, len(d.sats[s]))
    assert outcomes["ok"] > 100 and outcomes["error"] > 0


def test_writer_that_overcounts_every_epoch_keeps_them_all(tmp_path: Path, v3_file: Path):
    """Like the Spirent files: every epoch line declares more satellites than it has records."""
    lines = _lines_of(v3_file)
    marks = [i for i, ln in enumerate(lines) if ln.startswith(">") and ln[31] in "01"]
    for i in marks:
        lines[i] = lines[i][:32] + f"{int(lines[i][32:35]) + 2:3d}" + lines[i][35:]
    p = tmp_path / "overcount.rnx"
    p.write_text("\n".join(lines))
    d = read_obs(p)
    ref = read_obs(v3_file)
    assert d.n_epochs == ref.n_epochs == 4
    for s in ref.values:
        np.testing.assert_array_equal(d.values[s], ref.values[s])
    lines_no = ", ".join(str(i + 1) for i in marks)
    assert d.warnings == [
        f"4 epochs with fewer satellite records than declared (kept) (lines {lines_no})"
    ]


def test_missing_obs_types_continuation_is_an_error(tmp_path: Path, v3_file: Path):
    lines = [ln for ln in _lines_of(v3_file) if not ln.startswith("       L8Q D8Q")]
    p = tmp_path / "nocont.rnx"
    p.write_text("\n".join(lines))
    with pytest.raises(InputFileError, match="E: 13 observation types, 15 declared"):
        read_obs(p)


def test_keep_codes_drops_the_other_columns() -> None:
    """``keep_codes``: the kept observables equal the full read's; the others are gone; a
    system not in the mapping keeps all its codes."""
    from tightnav.gnss.observables import ObservableOptions, needed_codes

    path = Path(__file__).resolve().parents[2] / "src/tightnav/data/sample/spirent_rose/rover.obs"
    full = read_obs(path)
    part = read_obs(path, keep_codes={"G": {"C1C", "D1C"}})
    assert part.header.obs_types["G"] == ["C1C", "D1C"]
    assert part.header.obs_types["E"] == full.header.obs_types["E"]
    for code in ("C1C", "D1C"):
        np.testing.assert_array_equal(part.get("G", code), full.get("G", code))
    assert part.get("G", "L1C") is None and part.values["G"].shape[2] == 2
    need = needed_codes(ObservableOptions(systems=("G",), iono="iono-free"))
    assert {"C1C", "D1C", "S1C", "C2W", "C5Q"} <= need["G"]
    assert "L1C" not in need["G"] and "D2W" not in need["G"]


def test_keep_codes_gives_the_same_observables(shared_data: Path) -> None:
    """On the triple-frequency Septentrio file: the observables of the filtered read equal
    those of the full read (single and dual frequency), with a fraction of the arrays."""
    from tightnav.gnss.observables import ObservableOptions, build_observables, needed_codes
    from tightnav.gnss.rinex.nav import read_nav

    d = shared_data / "matrtklib-static"
    nav = read_nav([d / "base.nav"])
    full = read_obs(d / "rover.obs")
    for iono in ("klobuchar", "iono-free"):
        oo = ObservableOptions(systems=("G", "E", "C", "J"), iono=iono)
        part = read_obs(d / "rover.obs", keep_codes=needed_codes(oo))
        a, b = build_observables(full, nav, oo), build_observables(part, nav, oo)
        np.testing.assert_array_equal(a.pseudorange_raw_m, b.pseudorange_raw_m)
        np.testing.assert_array_equal(a.doppler_hz, b.doppler_hz)
        np.testing.assert_array_equal(a.sat, b.sat)
        size = lambda o: sum(v.nbytes for v in o.values.values())  # noqa: E731
        print(
            f"\n[figure] keep_codes ({iono}): arrays {size(part) / size(full):.2f} of the full read"
        )
        assert size(part) < (0.35 if iono == "klobuchar" else 0.5) * size(full)


# ---------------------------------------------------------------------------------------------
# ObsData.to_xarray against georinex's load()

SAMPLE_OBS = Path(__file__).resolve().parents[2] / "src/tightnav/data/sample/spirent_rose/rover.obs"


@pytest.mark.slow
@pytest.mark.parametrize(
    "path",
    [SAMPLE_OBS, Path(__file__).resolve().parents[1] / "data/rinex/matrtklib_rover_3epochs.obs"],
    ids=["shipped-sample", "matrtklib-3epochs"],
)
def test_to_xarray_matches_georinex(path: Path):
    gr = pytest.importorskip("georinex")
    pytest.importorskip("xarray")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = gr.load(path)
    ds = read_obs(path).to_xarray()
    assert dict(ds.sizes) == dict(ref.sizes)
    assert ds.sv.values.tolist() == ref.sv.values.tolist()
    # georinex keeps the time tags to the microsecond, we to 0.1 µs: the same instants
    dt = (ds.time.values - ref.time.values.astype("datetime64[ns]")) / np.timedelta64(1, "ns")
    assert np.abs(dt).max() <= 1000.0
    assert set(ds.data_vars) == set(ref.data_vars)
    n = 0
    for code in ref.data_vars:
        assert ds[code].dims == ref[code].dims == ("time", "sv")
        np.testing.assert_array_equal(ds[code].values, ref[code].values, err_msg=code)
        n += int(np.isfinite(ref[code].values).sum())
    assert n > (9000 if path == SAMPLE_OBS else 500)
    for key in ("version", "interval", "rinextype", "time_system", "filename"):
        assert ds.attrs[key] == ref.attrs[key], key
    np.testing.assert_array_equal(ds.attrs["position"], ref.attrs["position"])


def test_v2_damaged_epoch_line_loses_only_that_epoch(tmp_path: Path, v2_file: Path):
    """A damaged epoch line between two good epochs: only its own epoch is lost (the one
    before it used to go too), and the warning counts exactly one epoch."""
    lines = _lines_of(v2_file)
    k = next(i for i, ln in enumerate(lines) if ln.startswith(" 00  1  1  0  0  0.0000000  0"))
    lines[k] = lines[k][:9] + "x" + lines[k][10:]  # the hour field of the middle epoch
    p = tmp_path / "damaged.00o"
    p.write_text("\n".join(lines) + "\n")
    d, ref = read_obs(p), read_obs(v2_file)
    assert ref.n_epochs == 3 and d.n_epochs == 2
    np.testing.assert_array_equal(d.t_gps_s, ref.t_gps_s[[0, 2]])
    for e_d, e_ref in ((0, 0), (1, 2)):  # the neighbours keep every value
        for sy in ref.sats:
            for j, s in enumerate(d.sats[sy]):
                i_ref = ref.sats[sy].index(s)
                np.testing.assert_array_equal(
                    d.values[sy][e_d, j], ref.values[sy][e_ref, i_ref], strict=True
                )
    assert d.warnings == [
        f"1 damaged epoch lines: that epoch skipped (resynchronised at the next one) (line {k + 1})"
    ]


@pytest.mark.shared
def test_v2_damaged_epoch_line_in_a_real_file(shared_data: Path, tmp_path: Path):
    """GEONET 0759 (120 epochs): the epoch line at 00:30 damaged -> 119 epochs, one counted."""
    src = shared_data / "rtklib-rinex2" / "07590920.05o"
    lines = src.read_text().splitlines()
    k = lines.index(" 05  4  2  0 30  0.0020000  0  8G 1G 7G 8G11G19G20G24G28")
    lines[k] = " 05  4  2  0 30  0.00?0000  0  8G 1G 7G 8G11G19G20G24G28"
    p = tmp_path / "0759_damaged.05o"
    p.write_text("\n".join(lines) + "\n")
    d, ref = read_obs(p), read_obs(src)
    assert ref.n_epochs == 120 and d.n_epochs == 119
    assert ref.t_gps_s[60] not in d.t_gps_s
    np.testing.assert_array_equal(np.delete(ref.t_gps_s, 60), d.t_gps_s)
    assert d.warnings == [
        f"1 damaged epoch lines: that epoch skipped (resynchronised at the next one) (line {k + 1})"
    ]


def _gzip_case(tmp_path: Path, src: Path, name: str, data: bytes) -> tuple:
    p = tmp_path / name
    p.write_bytes(data)
    return read_obs(p), read_obs(src)


def test_truncated_gzip_keeps_the_text_before_the_cut(tmp_path: Path, fixtures: Path):
    """A gzip stream cut short: the text before the cut is read, the truncated epoch and the
    lost rest are both said (how many bytes and lines of text were recovered)."""
    src = fixtures / "rinex" / "matrtklib_rover_3epochs.obs"
    raw = src.read_bytes()
    gz = gzip.compress(raw)
    d, ref = _gzip_case(tmp_path, src, "cut.obs.gz", gz[: len(gz) * 4 // 5])
    pattern = (
        r"truncated gzip stream: decompression ended after (\d+) bytes of text "
        r"\((\d+) lines\); the rest of the file is lost"
    )
    m = re.search(pattern, " ".join(d.warnings))
    assert m is not None, d.warnings
    n_bytes, n_lines = int(m.group(1)), int(m.group(2))
    assert 0 < n_bytes < len(raw) and n_lines == raw[:n_bytes].count(b"\n")
    assert d.n_epochs == 2 and ref.n_epochs == 3
    assert "truncated last epoch at line 158 dropped" in d.warnings
    np.testing.assert_array_equal(d.t_gps_s, ref.t_gps_s[:2])
    for s in d.values:
        np.testing.assert_array_equal(d.values[s], ref.values[s][: d.n_epochs, : len(d.sats[s])])


def test_gzip_checksum_damage_is_reported(tmp_path: Path, v3_file: Path, fixtures: Path):
    """A damaged CRC-32 trailer: all the text is there (every epoch read) but the file is
    said to be damaged; damaged deflate data keeps the text before the damage."""
    gz = bytearray(gzip.compress(v3_file.read_bytes()))
    gz[-6] ^= 0xFF  # in the CRC-32
    d, ref = _gzip_case(tmp_path, v3_file, "crc.rnx.gz", bytes(gz))
    raw = v3_file.read_bytes()
    n_lines = raw.count(b"\n")
    assert d.n_epochs == ref.n_epochs
    assert [w for w in d.warnings if "gzip" in w] == [
        f"gzip checksum mismatch (Error -3 while decompressing data: incorrect data check): "
        f"{len(raw)} bytes of text ({n_lines} lines) "
        "decompressed, damaged somewhere (records that do not parse are skipped and counted, "
        "others may be wrong)"
    ]
    src = fixtures / "rinex" / "matrtklib_rover_3epochs.obs"
    gz = bytearray(gzip.compress(src.read_bytes()))
    k = len(gz) * 3 // 5
    gz[k:] = b"\xff" * (len(gz) - k)  # garbage from there on
    d, ref = _gzip_case(tmp_path, src, "half.obs.gz", bytes(gz))
    assert d.n_epochs == 1 and ref.n_epochs == 3
    assert any(w.startswith("damaged gzip data (Error -3") and "the rest of the file is lost" in w
               for w in d.warnings), d.warnings  # fmt: skip


@pytest.mark.shared
def test_hatanaka_skip_is_counted(shared_data: Path, tmp_path: Path):
    """A CRINEX line repeated (GEONET 0759, 120 epochs): crx2rnx skips to the next
    initialised epoch; the reader says which lines and how many epochs are missing instead of
    leaving it to a library UserWarning."""
    hatanaka = pytest.importorskip("hatanaka")
    src = shared_data / "rtklib-rinex2" / "07590920.05o"
    lines = hatanaka.rnx2crx(src.read_bytes()).split(b"\n")
    p = tmp_path / "0759.05d"
    p.write_bytes(b"\n".join(lines[:68] + [lines[68]] + lines[68:]))
    d = read_obs(p)
    assert d.n_epochs == 29
    assert d.warnings[0].startswith(
        "Hatanaka decompression skipped CRINEX lines 70-953 (884 lines): crx2rnx: line 70 : "
        "skip until an initialized epoch is found."
    )
    assert d.warnings[1:] == [
        "91 of 120 epochs missing between the first and last epoch read (at the header "
        "INTERVAL of 30 s)"
    ]


def _same_obs(a, b) -> None:
    """Two ObsData equal field by field (NaN equal to NaN)."""
    np.testing.assert_array_equal(a.t_gps_s, b.t_gps_s)
    np.testing.assert_array_equal(a.epoch_flag, b.epoch_flag)
    np.testing.assert_array_equal(a.clock_offset_s, b.clock_offset_s)
    assert a.sats == b.sats
    from dataclasses import fields

    for f in fields(a.header):
        x, y = getattr(a.header, f.name), getattr(b.header, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)
        else:
            assert x == y, f.name
    for sys_ in a.values:
        np.testing.assert_array_equal(a.values[sys_], b.values[sys_])
        np.testing.assert_array_equal(a.lli[sys_], b.lli[sys_])
        np.testing.assert_array_equal(a.ssi[sys_], b.ssi[sys_])
    assert set(a.values) == set(b.values)
    assert a.events == b.events and a.warnings == b.warnings


def _v3_variants(tmp_path: Path, v3_file: Path) -> list[Path]:
    """The synthetic RINEX 3 file and damaged copies: a garbage record, a bad epoch line, a
    truncated last epoch, every epoch overcounted (a writer that miscounts)."""
    text = v3_file.read_text()
    lines = text.splitlines(keepends=True)
    body = [i for i, ln in enumerate(lines) if ln.startswith(">")]
    out = [v3_file]
    garbage = lines.copy()
    garbage[body[1] + 1] = "G?? this is no record\n"
    bad_epoch = lines.copy()
    bad_epoch[body[2]] = "> 20xx 01 01 00 00  0.0000000  0  2\n"
    overcount = [re.sub(r"^(>.{31})(...)", lambda m: m.group(1) + f"{int(m.group(2)) + 1:3d}", ln)
                 for ln in lines]  # fmt: skip
    for name, ls in (("garbage", garbage), ("epoch", bad_epoch), ("over", overcount)):
        p = tmp_path / f"{name}.rnx"
        p.write_text("".join(ls))
        out.append(p)
    trunc = tmp_path / "trunc.rnx"
    trunc.write_text(text[: len(text) - 40])
    return [*out, trunc]


@pytest.mark.parametrize("chunk", [200, 1500, 20000])
def test_chunked_reading_gives_the_whole_file_result(tmp_path: Path, v3_file: Path, fixtures,
                                                      monkeypatch, chunk: int) -> None:  # fmt: skip
    """A plain RINEX 3 file read in chunks of whole epochs (forced with a small
    STREAM_CHUNK_BYTES) equals the file read whole: arrays, satellites, warnings, events."""
    from tightnav.gnss.rinex import obs as obs_mod

    rover = fixtures / "rinex" / "matrtklib_rover_3epochs.obs"
    files = [*_v3_variants(tmp_path, v3_file), rover]
    for path in files[:]:  # gzip copies, one truncated (the text before the cut is kept)
        data = gzip.compress(path.read_bytes())
        for name, d in ((f"{path.name}.gz", data), (f"cut_{path.name}.gz", data[: len(data) // 2])):
            (tmp_path / name).write_bytes(d)
            files.append(tmp_path / name)
    keep = {"G": ["C1C", "L1C"], "E": ["C1C"]}

    def read(path: Path, kc: dict | None):  # the ObsData, or the message of the error
        try:
            return read_obs(path, keep_codes=kc)
        except InputFileError as exc:
            return str(exc)

    for path in files:
        for kc in (None, keep):
            whole = read(path, kc)
            with monkeypatch.context() as m:
                m.setattr(obs_mod, "STREAM_CHUNK_BYTES", chunk)
                streamed = obs_mod._open_streamed(path, [])
                if path.suffix != ".gz" or not path.name.startswith("cut_"):  # ISIZE is garbage
                    assert streamed is not None or path.stat().st_size <= 2 * chunk
                if streamed is not None:
                    streamed.close()
                part = read(path, kc)
            if isinstance(whole, str):
                assert part == whole
            else:
                _same_obs(whole, part)


@pytest.mark.shared
def test_chunked_reading_of_real_files(shared_data: Path, monkeypatch) -> None:
    from tightnav.gnss.rinex import obs as obs_mod

    for path in (shared_data / "matrtklib-static" / "rover.obs",
                 *sorted((shared_data / "spirent-static-4h").rglob("*.*O"))[:1],
                 *sorted((shared_data / "rtklib-rinex2").glob("*.05o"))):  # fmt: skip
        whole = read_obs(path)
        with monkeypatch.context() as m:
            m.setattr(obs_mod, "STREAM_CHUNK_BYTES", 300_000 if path.suffix != ".05o" else 20_000)
            with obs_mod.ObsStream(path) as s:
                assert s.chunked
            part = read_obs(path)
        _same_obs(whole, part)


@pytest.mark.parametrize("chunk", [400, 20000])
def test_hatanaka_streamed_through_crx2rnx_gives_the_whole_file_result(
    tmp_path: Path, v3_file: Path, fixtures, monkeypatch, chunk: int
) -> None:
    """A Hatanaka file (plain and gzip) decompressed through the crx2rnx pipe and read in
    chunks equals the file decompressed and read whole (and a truncated one)."""
    hatanaka = pytest.importorskip("hatanaka")
    from tightnav.gnss.rinex import obs as obs_mod
    from tightnav.gnss.rinex._open import CrxStream

    rover = fixtures / "rinex" / "matrtklib_rover_3epochs.obs"
    files = []
    for src in [*_v3_variants(tmp_path, v3_file), rover]:
        crx = tmp_path / f"{src.stem}.crx"
        try:
            crx.write_bytes(hatanaka.rnx2crx(src.read_bytes()))
        except hatanaka.HatanakaException:  # a garbage record: not compressible
            continue
        gz = tmp_path / f"{src.stem}.crx.gz"
        gz.write_bytes(gzip.compress(crx.read_bytes()))
        files += [crx, gz]
    cut = tmp_path / "cut.crx"  # a truncated CRINEX file: what crx2rnx makes of it, both ways
    cut.write_bytes(files[0].read_bytes()[:-40])
    files.append(cut)
    assert len(files) == 5

    def read(path: Path, kc: dict | None):  # the ObsData, or the message of the error
        try:
            return read_obs(path, keep_codes=kc)
        except InputFileError as exc:
            return str(exc)

    for path in files:
        for kc in (None, {"G": ["C1C"]}):
            whole = read(path, kc)
            with monkeypatch.context() as m:
                m.setattr(obs_mod, "STREAM_CHUNK_BYTES", chunk)
                s = obs_mod._open_streamed(path, [])
                assert isinstance(s, CrxStream) or path.stat().st_size <= chunk // 2
                s is not None and s.close()
                part = read(path, kc)
            if isinstance(whole, str):
                assert part == whole and "truncated" in whole
            else:
                _same_obs(whole, part)


def test_obs_stream_chunks_join_to_the_file(tmp_path: Path, fixtures, monkeypatch) -> None:
    """ObsStream's chunks of a file read in chunks: whole epochs in file order, each with
    its own satellites; together the epochs and values of read_obs; the file's warnings and
    epoch count after the iteration."""
    from tightnav.gnss.rinex import obs as obs_mod

    rover = fixtures / "rinex" / "matrtklib_rover_3epochs.obs"
    whole = read_obs(rover)
    with monkeypatch.context() as m:
        m.setattr(obs_mod, "STREAM_CHUNK_BYTES", 3000)
        with obs_mod.ObsStream(rover) as stream:
            assert stream.chunked
            chunks = list(stream)
    assert len(chunks) >= 2 and stream.n_epochs == whole.n_epochs
    assert stream.warnings == whole.warnings and stream.header is chunks[0].header
    np.testing.assert_array_equal(np.concatenate([c.t_gps_s for c in chunks]), whole.t_gps_s)
    k = 0
    for c in chunks:
        for sys_, names in c.sats.items():
            for j, sat in enumerate(names):
                col = whole.sats[sys_].index(sat)
                ref = whole.values[sys_][k : k + c.n_epochs, col]
                np.testing.assert_array_equal(c.values[sys_][:, j], ref)
        k += c.n_epochs
    small = obs_mod.ObsStream(rover)  # below the threshold: one ObsData, read_obs's
    assert not small.chunked
    (one,) = list(small)
    _same_obs(one, whole)
    with pytest.raises(RuntimeError):
        list(small)


@pytest.mark.shared
def test_hatanaka_skip_is_counted_when_streamed(shared_data: Path, tmp_path: Path,
                                                monkeypatch) -> None:  # fmt: skip
    """crx2rnx's skip message and the missing epochs, through the pipe as read whole (the
    RINEX 3 file of the MatRTKLIB rover with a CRINEX line repeated)."""
    hatanaka = pytest.importorskip("hatanaka")
    from tightnav.gnss.rinex import obs as obs_mod

    src = shared_data / "matrtklib-static" / "rover.obs"
    lines = hatanaka.rnx2crx(src.read_bytes()).split(b"\n")
    k = next(i for i, ln in enumerate(lines) if ln.startswith(b">")) + 40
    p = tmp_path / "rover.crx"
    p.write_bytes(b"\n".join(lines[:k] + [lines[k]] + lines[k:]))
    whole = read_obs(p)
    assert any(w.startswith("Hatanaka decompression: crx2rnx: line") for w in whole.warnings)
    with monkeypatch.context() as m:
        m.setattr(obs_mod, "STREAM_CHUNK_BYTES", 200_000)
        with obs_mod.ObsStream(p) as stream:
            assert stream.chunked
        _same_obs(whole, read_obs(p))


def _v2_variants(tmp_path: Path, v2_file: Path) -> list[Path]:
    """The synthetic RINEX 2 file and damaged copies: garbage inside a record, a damaged
    epoch line, a truncated last epoch; and a GPS file whose types an event redefines."""
    lines = _lines_of(v2_file)
    k = next(i for i, ln in enumerate(lines) if ln.startswith(" 00  1  1  0  0  0.0000000  0"))
    garbage = [*lines[: k + 2], "THIS LINE IS GARBAGE", *lines[k + 2 :]]
    damaged = [*lines[:k], lines[k][:9] + "x" + lines[k][10:], *lines[k + 1 :]]
    out = [v2_file]
    for name, ls in (("garbage", garbage), ("damaged", damaged)):
        p = tmp_path / f"{name}.00o"
        p.write_text("\n".join(ls) + "\n")
        out.append(p)
    trunc = tmp_path / "trunc.00o"
    trunc.write_text(v2_file.read_text()[:-40])
    text = _v2_header("G", types=["C1", "L1"])
    for e in range(6):
        text += "\n".join(_v2_epoch_lines((2005, 4, 2, 0, e, 0.0), 0, ["G01", "G07"])) + "\n"
        n_types = 2 if e < 3 else 3
        for prn in (1, 7):
            text += "".join(_field(1e7 + 1000.0 * e + prn + j / 8, 0, 0) for j in range(n_types))
            text += "\n"
        if e == 2:
            text += "                            4  1\n"
            text += _hline("     3    C1    S1    L1", "# / TYPES OF OBSERV") + "\n"
    redef = tmp_path / "redef.05o"
    redef.write_text(text)
    return [*out, trunc, redef]


@pytest.mark.parametrize("chunk", [150, 700, 20000])
def test_chunked_reading_of_rinex2_gives_the_whole_file_result(
    tmp_path: Path, v2_file: Path, monkeypatch, chunk: int
) -> None:
    """A RINEX 2 file (plain, gzip, Hatanaka) read in chunks (forced with a small
    STREAM_CHUNK_BYTES; an epoch cut by a chunk's end carried over to the next) equals the
    file read whole: arrays, satellites, observation types (redefined by an event), warnings,
    events."""
    from tightnav.gnss.rinex import obs as obs_mod

    files = _v2_variants(tmp_path, v2_file)
    for path in files[:]:
        data = gzip.compress(path.read_bytes())
        (tmp_path / f"{path.name}.gz").write_bytes(data)
        files.append(tmp_path / f"{path.name}.gz")
    hatanaka = pytest.importorskip("hatanaka")
    for path in files[:5]:  # rnx2crx rejects some (cycle-slip records with data)
        crx = tmp_path / f"{path.stem}.crx"
        try:
            crx.write_bytes(hatanaka.rnx2crx(path.read_bytes()))
        except hatanaka.HatanakaException:
            continue
        files.append(crx)
    assert files[-1].suffix == ".crx"

    def read(path: Path, kc: dict | None):  # the ObsData, or the message of the error
        try:
            return read_obs(path, keep_codes=kc)
        except InputFileError as exc:
            return str(exc)

    n_streamed = 0
    for path in files:
        for kc in (None, {"G": ["C1", "S1"]}):
            whole = read(path, kc)
            with monkeypatch.context() as m:
                m.setattr(obs_mod, "STREAM_CHUNK_BYTES", chunk)
                with obs_mod.ObsStream(path) as s:
                    n_streamed += s.chunked
                part = read(path, kc)
            if isinstance(whole, str):
                assert part == whole
            else:
                _same_obs(whole, part)
    if chunk == 150:  # every file streamed
        assert n_streamed == 2 * len(files)
