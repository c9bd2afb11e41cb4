"""Solution CSV, RTKLIB .pos and Spirent PVA readers/writers (tightnav.io.solution)."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from tightnav.errors import InputFileError
from tightnav.io.solution import (
    SOLUTION_CSV_BASE_COLUMNS,
    Solution,
    SolutionCsvWriter,
    make_provenance,
    read_rtklib_pos,
    read_solution_csv,
    read_spirent_pva,
    read_truth,
    write_solution_csv,
)

# Spirent static scenario: lat 30°, lon 95°, h 0 m (data README)
R_STATIC = np.array([-481819.31349724, 5507219.95375401, 3170373.73538364])
A = 6378137.0
E2 = 6.69437999014e-3


def llh_to_ecef(lat_deg: float, lon_deg: float, h: float) -> np.ndarray:
    """Independent textbook geodetic -> ECEF (WGS84)."""
    la, lo = math.radians(lat_deg), math.radians(lon_deg)
    N = A / math.sqrt(1 - E2 * math.sin(la) ** 2)
    return np.array(
        [
            (N + h) * math.cos(la) * math.cos(lo),
            (N + h) * math.cos(la) * math.sin(lo),
            (N * (1 - E2) + h) * math.sin(la),
        ]
    )


def enu_rows(lat_deg: float, lon_deg: float) -> np.ndarray:
    """ECEF -> ENU rotation written out by hand."""
    la, lo = math.radians(lat_deg), math.radians(lon_deg)
    return np.array(
        [
            [-math.sin(lo), math.cos(lo), 0.0],
            [-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)],
            [math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)],
        ]
    )


def test_independent_helper_matches_readme_point():
    assert np.allclose(llh_to_ecef(30.0, 95.0, 0.0), R_STATIC, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# Solution CSV
# ---------------------------------------------------------------------------------------------


def make_solution(n: int = 50, seed: int = 1, sub_ms: bool = False) -> Solution:
    rng = np.random.default_rng(seed)
    tow = 604790.0 + np.arange(n) * 0.5  # crosses the week boundary
    week = np.full(n, 2244)
    roll = tow >= 604800.0
    week[roll] += 1
    tow[roll] -= 604800.0
    if sub_ms:
        tow = tow + 1.234567e-4
    r = R_STATIC + rng.normal(0, 100.0, (n, 3))
    v = rng.normal(0, 5.0, (n, 3))
    v[3] = np.nan
    rpy = np.column_stack(
        [rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-np.pi, np.pi, n)]
    )
    return Solution(
        gps_week=week,
        gps_tow_s=tow,
        r_eb_e=r,
        v_eb_e=v,
        num_sats=rng.integers(0, 20, n),
        mode=np.where(np.arange(n) % 3 == 0, "tc", "ins"),
        rpy_rad=rpy,
        sd_enu_m=rng.uniform(0.1, 5, (n, 3)),
        sd_v_enu_mps=rng.uniform(0.01, 1, (n, 3)),
        sd_rpy_rad=rng.uniform(1e-4, 1e-2, (n, 3)),
        extra={
            "clock_m": rng.normal(0, 1e5, n),
            "clock_drift_mps": rng.normal(0, 10, n),
            "pdop": rng.uniform(1, 3, n),
            "status": rng.integers(0, 4, n),
        },
    )


def test_round_trip_to_printed_precision(tmp_path):
    sol = make_solution()
    path = tmp_path / "sol.csv"
    prov = {"tightnav_version": "9.9", "command": "tightnav tc --config a b.toml"}
    write_solution_csv(path, sol, provenance=prov)
    text = path.read_text().splitlines()
    assert text[0] == "# tightnav_version: 9.9"
    assert text[1] == "# command: tightnav tc --config a b.toml"
    assert text[2].startswith(",".join(SOLUTION_CSV_BASE_COLUMNS) + ",roll_deg,pitch_deg,yaw_deg")
    assert text[2].endswith("clock_m,clock_drift_mps,pdop,status")

    back = read_solution_csv(path)
    assert back.meta == prov
    assert len(back) == len(sol)
    assert np.array_equal(back.gps_week, sol.gps_week)
    assert np.array_equal(back.gps_tow_s, np.round(sol.gps_tow_s, 3))
    assert np.array_equal(back.r_eb_e, np.round(sol.r_eb_e, 4))
    assert np.array_equal(np.isnan(back.v_eb_e), np.isnan(sol.v_eb_e))
    ok = np.isfinite(sol.v_eb_e)
    assert np.array_equal(back.v_eb_e[ok], np.round(sol.v_eb_e, 5)[ok])
    assert np.array_equal(back.num_sats, sol.num_sats)
    assert list(back.mode) == list(sol.mode)
    assert np.allclose(np.degrees(back.rpy_rad), np.round(np.degrees(sol.rpy_rad), 6), atol=1e-12)
    assert np.array_equal(back.sd_enu_m, np.round(sol.sd_enu_m, 4))
    assert np.array_equal(back.sd_v_enu_mps, np.round(sol.sd_v_enu_mps, 5))
    assert np.allclose(
        np.degrees(back.sd_rpy_rad), np.round(np.degrees(sol.sd_rpy_rad), 6), atol=1e-12
    )
    assert np.array_equal(back.extra["clock_m"], np.round(sol.extra["clock_m"], 4))
    assert np.array_equal(back.extra["clock_drift_mps"], np.round(sol.extra["clock_drift_mps"], 5))
    assert np.array_equal(back.extra["pdop"], sol.extra["pdop"])  # no suffix: exact repr
    assert back.extra["status"].dtype.kind == "i"
    assert np.array_equal(back.extra["status"], sol.extra["status"])
    # a second round trip is exact (lat/lon are re-derived from the rounded ECEF, so they may
    # move by one unit of the 9th decimal, 0.1 mm)
    path2 = tmp_path / "sol2.csv"
    write_solution_csv(path2, back, provenance=back.meta)
    again = read_solution_csv(path2)
    for name in ("gps_week", "gps_tow_s", "r_eb_e", "v_eb_e", "num_sats", "mode", "sd_enu_m"):
        assert np.array_equal(getattr(again, name), getattr(back, name), equal_nan=name == "v_eb_e")
    for k in back.extra:
        assert np.array_equal(again.extra[k], back.extra[k], equal_nan=k != "status")
    lat1 = np.array([float(ln.split(",")[8]) for ln in path.read_text().splitlines()[3:]])
    lat2 = np.array([float(ln.split(",")[8]) for ln in path2.read_text().splitlines()[3:]])
    assert np.max(np.abs(lat1 - lat2)) <= 1.01e-9


def test_block_writer_equals_one_write(tmp_path):
    """:class:`SolutionCsvWriter`: blocks appended give the file of one write; a block with
    other columns is refused; nothing is created before the first block."""
    sol = make_solution()
    prov = {"command": "tightnav run x.toml"}
    write_solution_csv(tmp_path / "one.csv", sol, provenance=prov)
    n = len(sol)
    with SolutionCsvWriter(tmp_path / "blocks.csv", prov) as w:
        assert not (tmp_path / "blocks.csv").exists()
        for k in range(0, n, 3):
            w.write(sol.subset(slice(k, k + 3)))
        assert w.n_rows == n
        other = Solution.from_t_gps_s(sol.t_gps_s[:2], sol.r_eb_e[:2])
        with pytest.raises(ValueError, match="columns differ"):
            w.write(other)
    assert (tmp_path / "blocks.csv").read_text() == (tmp_path / "one.csv").read_text()


def test_whole_solution_written_in_row_blocks_is_the_one_block_file(tmp_path, monkeypatch):
    """write_solution_csv formats WRITE_BLOCK_ROWS rows at a time: the same bytes as one
    block, with the time-of-week decimals of the whole solution (a block of whole seconds in
    a file with sub-millisecond tags keeps the file's decimals)."""
    from tightnav.io import solution as sol_mod

    sol = make_solution(n=40, sub_ms=True)
    sol.gps_tow_s[:10] = np.round(sol.gps_tow_s[:10])  # a first block of whole seconds
    write_solution_csv(tmp_path / "one.csv", sol)
    monkeypatch.setattr(sol_mod, "WRITE_BLOCK_ROWS", 7)
    write_solution_csv(tmp_path / "blocks.csv", sol)
    assert (tmp_path / "blocks.csv").read_bytes() == (tmp_path / "one.csv").read_bytes()


def test_week_rollover_and_t_gps_s():
    sol = make_solution(n=30)
    assert sol.gps_week[0] == 2244 and sol.gps_week[-1] == 2245
    dt = np.diff(sol.t_gps_s)
    assert np.allclose(dt, 0.5, atol=1e-9)


def test_sub_millisecond_tags_keep_more_decimals(tmp_path):
    sol = make_solution(n=10, sub_ms=True)
    path = tmp_path / "s.csv"
    write_solution_csv(path, sol)
    back = read_solution_csv(path)
    assert np.max(np.abs(back.gps_tow_s - sol.gps_tow_s)) < 1e-9
    assert back.rpy_rad is not None


def test_written_geodetic_columns(tmp_path):
    sol = Solution(gps_week=2244, gps_tow_s=[36000.0], r_eb_e=[R_STATIC], mode="spp", num_sats=9)
    path = tmp_path / "p.csv"
    write_solution_csv(path, sol)
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(SOLUTION_CSV_BASE_COLUMNS)  # no attitude, sigmas or extras
    assert lines[1] == (
        "2244,36000.000,-481819.3135,5507219.9538,3170373.7354,,,,"
        "30.000000000,95.000000000,0.0000,9,spp"
    )


def test_provenance_hashes(tmp_path):
    f = tmp_path / "rover.obs"
    f.write_bytes(b"some rinex bytes\n")
    prov = make_provenance("tightnav spp rover.obs", [f])
    assert prov["command"] == "tightnav spp rover.obs"
    assert prov["input.rover.obs"] == "sha256=" + hashlib.sha256(b"some rinex bytes\n").hexdigest()
    assert "tightnav_version" in prov
    with pytest.raises(InputFileError, match="missing.obs"):
        make_provenance(None, [tmp_path / "missing.obs"])


def test_llh_only_csv_with_week_in_header(fixtures):
    sol = read_solution_csv(fixtures / "solution" / "llh_only.csv")
    assert list(sol.gps_week) == [2244, 2244]
    assert np.allclose(sol.r_eb_e[0], R_STATIC, atol=1e-4)
    assert np.allclose(sol.r_eb_e[1], llh_to_ecef(-33.856, 151.215, 10.0), atol=1e-6)
    assert np.isnan(sol.extra["clock_m"][1]) and sol.extra["clock_m"][0] == 12.3456
    assert list(sol.extra["status"]) == [1, 2]
    assert list(sol.num_sats) == [-1, -1]
    assert np.isnan(sol.v_eb_e).all()
    assert sol.meta["tightnav_version"] == "test fixture"


def test_write_100k_rows_is_quick(tmp_path):
    # not a benchmark: a guard against per-value Python slowness creeping in (generous bound)
    import time

    n = 100_000
    sol = Solution.from_t_gps_s(
        1.357e9 + np.arange(n) * 0.01,
        R_STATIC + np.zeros((n, 3)),
        v_eb_e=np.zeros((n, 3)),
        mode="tc",
        num_sats=8,
    )
    t0 = time.perf_counter()
    write_solution_csv(tmp_path / "big.csv", sol)
    t1 = time.perf_counter()
    back = read_solution_csv(tmp_path / "big.csv")
    t2 = time.perf_counter()
    assert len(back) == n
    assert t1 - t0 < 10.0 and t2 - t1 < 20.0


# --- bad input -------------------------------------------------------------------------------


def write(tmp_path, text: str, name: str = "bad.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


HEADER = ",".join(SOLUTION_CSV_BASE_COLUMNS)
ROW = "2244,36000.000,-481819.3135,5507219.9538,3170373.7354,,,,30,95,0,9,spp"


def test_bad_missing_column(tmp_path):
    p = write(tmp_path, "# c\ngps_week,x_m,y_m,z_m\n2244,1,2,3\n")
    with pytest.raises(InputFileError, match=r"bad\.csv:2: missing required column 'gps_tow_s'"):
        read_solution_csv(p)
    p = write(tmp_path, "gps_week,gps_tow_s,x_m,y_m\n2244,1,2,3\n")
    with pytest.raises(InputFileError, match=r":1: missing position columns") as exc:
        read_solution_csv(p)
    assert exc.value.line == 1 and exc.value.path.endswith("bad.csv")
    p = write(tmp_path, "gps_tow_s,x_m,y_m,z_m\n1,2,3,4\n")
    with pytest.raises(InputFileError, match="gps_week"):
        read_solution_csv(p)


def test_bad_garbage_value(tmp_path):
    bad = ROW.replace("5507219.9538", "55O7219.9538")
    p = write(tmp_path, f"{HEADER}\n{ROW}\n\n{bad}\n")
    with pytest.raises(InputFileError, match=r"bad\.csv:4: column 'y_m': '55O7219\.9538'") as e:
        read_solution_csv(p)
    assert e.value.line == 4
    p = write(tmp_path, f"{HEADER}\n{ROW.replace(',9,', ',9.5,')}\n")
    with pytest.raises(InputFileError, match=r":2: column 'num_sats'"):
        read_solution_csv(p)
    p = write(tmp_path, f"{HEADER}\n{ROW.replace('36000.000', '')}\n")
    with pytest.raises(InputFileError, match=r":2: gps_tow_s is empty"):
        read_solution_csv(p)


def test_bad_column_count(tmp_path):
    p = write(tmp_path, f"{HEADER}\n{ROW}\n{ROW},extra\n")
    with pytest.raises(InputFileError, match=r":3: expected 13 comma-separated fields, found 14"):
        read_solution_csv(p)


def test_bad_empty_and_comment_only(tmp_path):
    p = write(tmp_path, "")
    with pytest.raises(InputFileError, match=r"bad\.csv:1: file is empty"):
        read_solution_csv(p)
    p = write(tmp_path, "# only: comments\n# here: too\n")
    with pytest.raises(InputFileError, match=r":2: no header row"):
        read_solution_csv(p)
    with pytest.raises(InputFileError, match="file not found"):
        read_solution_csv(tmp_path / "nope.csv")
    p = write(tmp_path, "gps_week,gps_week,gps_tow_s\n")
    with pytest.raises(InputFileError, match=r":1: column 'gps_week' appears twice"):
        read_solution_csv(p)


def test_header_only_gives_empty_solution(tmp_path):
    p = write(tmp_path, HEADER + "\n")
    sol = read_solution_csv(p)
    assert len(sol) == 0 and sol.r_eb_e.shape == (0, 3)


def test_read_truth_unknown_format(tmp_path):
    p = write(tmp_path, "a,b,c\n1,2,3\n")
    with pytest.raises(InputFileError, match="unrecognised"):
        read_truth(p)


# ---------------------------------------------------------------------------------------------
# RTKLIB .pos: own fixtures
# ---------------------------------------------------------------------------------------------


def test_rtklib_dms_utc(fixtures):
    sol = read_rtklib_pos(fixtures / "solution" / "dms_utc.pos")
    assert len(sol) == 3
    # UTC 09:59:42 + 18 leap seconds = GPST 10:00:00 = week 2244, 36000 s
    assert list(sol.gps_week) == [2244, 2244, 2245]
    assert np.allclose(sol.gps_tow_s, [36000.0, 36001.5, 8.0], atol=1e-9)
    assert np.allclose(sol.r_eb_e[0], R_STATIC, atol=1e-4)
    lat2, lon2 = -0.5, -(120 + 15 / 60 + 36 / 3600)  # '-0 30 00' keeps its sign
    assert np.allclose(sol.r_eb_e[1], llh_to_ecef(lat2, lon2, 123.4567), atol=1e-6)
    lat3 = 48 + 46 / 60 + 50.64882 / 3600
    lon3 = 9 + 10 / 60 + 24.07031 / 3600
    assert np.allclose(sol.r_eb_e[2], llh_to_ecef(lat3, lon3, 320.0008), atol=1e-6)
    assert list(sol.mode) == ["spp", "rtk-fix", "rtk-float"]
    assert list(sol.num_sats) == [9, 12, 7]
    assert np.allclose(sol.sd_enu_m[0], [4.4801, 3.9781, 10.4256])  # sde, sdn, sdu
    assert list(sol.extra["rtklib_q"]) == [5, 1, 2]
    assert np.allclose(sol.extra["ratio"], [0.0, 999.9, 2.5])
    assert np.isnan(sol.v_eb_e).all()


def test_rtklib_jst(fixtures):
    sol = read_rtklib_pos(fixtures / "solution" / "dms_jst.pos")
    assert sol.gps_week[0] == 2244 and sol.gps_tow_s[0] == pytest.approx(36000.0, abs=1e-9)
    assert np.allclose(sol.r_eb_e[0], llh_to_ecef(-30.0, -95.0, 10.0), atol=1e-6)


def test_rtklib_xyz_week_velocity_and_sigmas(fixtures):
    sol = read_truth(fixtures / "solution" / "xyz_week.pos")
    assert list(sol.gps_week) == [2244, 2244]
    assert list(sol.gps_tow_s) == [36000.0, 604799.5]
    assert np.array_equal(sol.r_eb_e[0], [-481819.3135, 5507219.9538, 3170373.7354])
    assert np.array_equal(sol.v_eb_e[0], [0.1, -0.2, 0.3])
    # ECEF covariance from sd and signed-root cross terms, rotated to ENU by hand
    s = np.array([3.0, 4.0, 5.0])
    P = np.diag(s**2)
    P[0, 1] = P[1, 0] = 1.0  # sdxy = 1
    P[1, 2] = P[2, 1] = -4.0  # sdyz = -2
    P[2, 0] = P[0, 2] = 0.25  # sdzx = 0.5
    C = enu_rows(30.0, 95.0)
    sd_enu = np.sqrt(np.diag(C @ P @ C.T))
    assert np.allclose(sol.sd_enu_m[0], sd_enu, atol=1e-6)
    sdv = np.sqrt(np.diag(C @ np.diag([0.01, 0.04, 0.09]) @ C.T))
    assert np.allclose(sol.sd_v_enu_mps[0], sdv, atol=1e-7)
    assert np.allclose(sol.sd_enu_m[1], 2.0)


def test_rtklib_rejections(tmp_path):
    enu = (
        "%  GPST          e-baseline(m)  n-baseline(m)  u-baseline(m)   Q  ns   sde(m)   sdn(m)"
        "   sdu(m)  sden(m)  sdnu(m)  sdue(m) age(s)  ratio\n"
        "2244 36000.000 1.0 2.0 3.0 1 7 0 0 0 0 0 0 0 0\n"
    )
    with pytest.raises(InputFileError, match=r"x\.pos:1: ENU-baseline"):
        read_rtklib_pos(write(tmp_path, enu, "x.pos"))
    geo = (
        "% (lat/lon/height=WGS84/geodetic,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp)\n"
        "%  GPST  latitude(deg) longitude(deg)  height(m)   Q  ns\n"
        "2244 36000.000 30.0 95.0 0.0 5 9\n"
    )
    with pytest.raises(InputFileError, match=r":1: heights are geodetic"):
        read_rtklib_pos(write(tmp_path, geo, "x.pos"))
    short = (
        "%  GPST  latitude(deg) longitude(deg)  height(m)   Q  ns\n"
        "2244 36000.000 30.0 95.0 0.0 5 9\n"
        "2244 36001.000 30.0 95.0 0.0 5\n"
    )
    with pytest.raises(InputFileError, match=r":3: expected 7 fields"):
        read_rtklib_pos(write(tmp_path, short, "x.pos"))
    garbage = (
        "%  GPST  latitude(deg) longitude(deg)  height(m)   Q  ns\n2244 36000.000 3O.0 95 0 5 9\n"
    )
    with pytest.raises(InputFileError, match=r":2: column 'latitude\(deg\)'"):
        read_rtklib_pos(write(tmp_path, garbage, "x.pos"))
    badtime = (
        "%  GPST  latitude(deg) longitude(deg)  height(m)   Q  ns\n"
        "2023/01/08 1O:00:00 30 95 0 5 9\n"
    )
    with pytest.raises(InputFileError, match=r":2: cannot parse time"):
        read_rtklib_pos(write(tmp_path, badtime, "x.pos"))
    nohead = "% program : x\n2244 36000.000 30.0 95.0 0.0 5 9\n"
    with pytest.raises(InputFileError, match=r":2: no RTKLIB column header"):
        read_rtklib_pos(write(tmp_path, nohead, "x.pos"))


# ---------------------------------------------------------------------------------------------
# RTKLIB .pos and Spirent truth: real files in ../shared/data
# ---------------------------------------------------------------------------------------------

STATIC = "spirent-static-4h/Iono-none_tropo-none"


def data_lines(path):
    return [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("%")]


def test_real_rtklib_gps_static_within_1mm(shared_data):
    path = shared_data / STATIC / "RTKLIB_demo5_SPP" / "Spirent_RINEX_G.pos"
    sol = read_truth(path)
    lines = data_lines(path)
    assert len(sol) == len(lines) == 43
    # first row against the text: 2023/01/08 10:00:00.000 30.000000002 95.000000001 0.0001 5 9
    f = lines[0].split()
    assert (f[0], f[1]) == ("2023/01/08", "10:00:00.000")
    assert sol.gps_week[0] == 2244 and sol.gps_tow_s[0] == 36000.0
    assert np.allclose(sol.r_eb_e[0], llh_to_ecef(float(f[2]), float(f[3]), float(f[4])), atol=1e-6)
    assert sol.num_sats[0] == int(f[6]) and sol.mode[0] == "spp"
    last = lines[-1].split()
    assert sol.gps_tow_s[-1] == 36000.0 + 3600 * (int(last[1][:2]) - 10) + 60 * int(last[1][3:5])
    # the data README: RTKLIB GPS-only reaches < 1 mm of the simulated point
    err = np.linalg.norm(sol.r_eb_e - R_STATIC, axis=1)
    assert err.max() < 1e-3
    # velocity vn/ve/vu -> ECEF -> back to ENU reproduces the text
    vn, ve, vu = float(f[15]), float(f[16]), float(f[17])
    assert np.allclose(enu_rows(30.0, 95.0) @ sol.v_eb_e[0], [ve, vn, vu], atol=1e-9)
    assert np.allclose(sol.sd_v_enu_mps[0], [float(f[19]), float(f[18]), float(f[20])])


def test_real_rtklib_header_only(shared_data):
    sol = read_rtklib_pos(shared_data / STATIC / "RTKLIB_demo5_SPP" / "Spirent_RINEX_E.pos")
    assert len(sol) == 0


def test_real_septentrio_pos(shared_data):
    path = shared_data / STATIC / "Septentrio-PolaRx5T" / "Septentrio-PolaRx5T_GE.pos"
    sol = read_rtklib_pos(path)
    lines = data_lines(path)
    assert len(sol) == len(lines) == 49
    assert np.allclose(np.diff(sol.t_gps_s), 300.0)
    f = lines[10].split()
    L, lam, h = sol.geodetic()
    assert math.degrees(L[10]) == pytest.approx(float(f[2]), abs=1e-9)
    assert math.degrees(lam[10]) == pytest.approx(float(f[3]), abs=1e-9)
    assert h[10] == pytest.approx(float(f[4]), abs=1e-6)
    assert np.linalg.norm(sol.r_eb_e - R_STATIC, axis=1).max() < 2.0  # a real receiver: metres


def test_real_rose_rtk_pos(shared_data):
    path = shared_data / "spirent-rose/iono-none_tropo-none/RTKLIB"
    sol = read_rtklib_pos(path / "Rover-dynamic_RTK_GPS-GAL_Forward_FixAndHold.pos")
    lines = data_lines(path / "Rover-dynamic_RTK_GPS-GAL_Forward_FixAndHold.pos")
    assert len(sol) == 601
    assert np.allclose(np.diff(sol.t_gps_s), 1.0)
    assert sol.gps_tow_s[0] == 36000.0 and sol.gps_tow_s[-1] == 36600.0
    q = np.array([int(ln.split()[5]) for ln in lines])
    assert set(sol.mode[q == 1]) == {"rtk-fix"} and set(sol.mode[q == 2]) == {"rtk-float"}
    f = lines[-1].split()
    L, lam, _ = sol.geodetic()
    C = enu_rows(math.degrees(L[-1]), math.degrees(lam[-1]))
    assert np.allclose(C @ sol.v_eb_e[-1], [float(f[16]), float(f[15]), float(f[17])], atol=1e-9)
    assert sol.extra["age_s"][-1] == 0.0 and sol.extra["ratio"][-1] == 999.9


def test_real_spirent_pva(shared_data):
    path = shared_data / "spirent-rose" / "Rover-dynamic_PVA_Spirent.csv"
    sol = read_truth(path)
    assert sol.meta["format"] == "spirent-pva"
    assert len(sol) == 6002
    assert set(sol.gps_week) == {2244}  # GpsCycle 2, GpsWeek 196 -> 2·1024 + 196
    assert sol.gps_tow_s[0] == 36000.0 and sol.gps_tow_s[-1] == pytest.approx(36600.1, abs=1e-9)
    # first row: 0,2,196,36000,4157161.126,671329.198,4774767.031,-3.8893,-0.6267,3.45,
    #            0,-5.7296e-08,0.015249
    assert np.array_equal(sol.r_eb_e[0], [4157161.126, 671329.198, 4774767.031])
    assert np.array_equal(sol.v_eb_e[0], [-3.8893, -0.6267, 3.45])
    assert np.allclose(np.degrees(sol.rpy_rad[0]), [0.0, -5.7296e-08, 0.015249], atol=1e-12)
    assert set(sol.mode) == {"truth"}
    # attitude convention: yaw is the heading of the horizontal velocity (north -> east), the
    # vehicle does not side-slip in the simulation; roll stays 0
    L, lam, _ = sol.geodetic()
    v_enu = np.array(
        [
            enu_rows(math.degrees(a), math.degrees(b)) @ v
            for a, b, v in zip(L, lam, sol.v_eb_e, strict=True)
        ]
    )
    course = np.arctan2(v_enu[:, 0], v_enu[:, 1])
    moving = np.hypot(v_enu[:, 0], v_enu[:, 1]) > 1.0
    d = (sol.rpy_rad[moving, 2] - course[moving] + np.pi) % (2 * np.pi) - np.pi
    assert moving.sum() > 5000
    assert np.degrees(np.abs(d)).max() < 0.01
    assert np.abs(sol.rpy_rad[:, 0]).max() == 0.0


def test_read_spirent_pva_bad_row(tmp_path):
    text = (
        "Time [s],GpsCycle,GpsWeek,GpsToW [s],Pos ECEF X [m],Pos ECEF Y [m],Pos ECEF Z [m],"
        "Vel ECEF X [m/s],Vel ECEF Y [m/s],Vel ECEF Z [m/s],Roll [deg],Pitch [deg],Yaw [deg]\n"
        "0,2,196,36000,1,2,3,0,0,0,0,0,0\n"
        "0.1,2,196,36000.1,1,2,x,0,0,0,0,0,0\n"
    )
    with pytest.raises(InputFileError, match=r"pva\.csv:3: column 'Pos ECEF Z \[m\]'"):
        read_spirent_pva(write(tmp_path, text, "pva.csv"))
    sol = read_spirent_pva(write(tmp_path, "\n".join(text.splitlines()[:2]), "ok.csv"))
    assert sol.gps_week[0] == 2244 and np.array_equal(sol.r_eb_e[0], [1.0, 2.0, 3.0])


# --------------------------------------------------------------------------------------------
# RTKLIB .pos writer
# --------------------------------------------------------------------------------------------


def _solution_with_covariance(n: int = 6) -> Solution:
    """Rows around Stuttgart with velocity, full ENU position covariances, ns and modes."""
    from tightnav.io.solution import _COV_ENU_INDEX

    rng = np.random.default_rng(7)
    lat = 48.78 + 1e-4 * np.arange(n)
    r = np.array([llh_to_ecef(la, 9.18, 320.0 + k) for k, la in enumerate(lat)])
    P = np.empty((n, 3, 3))
    for k in range(n):
        A_ = rng.normal(size=(3, 3))
        P[k] = A_ @ A_.T + 0.5 * np.eye(3)  # SPD, metres²
    extra = {key: P[:, a, b] for key, (a, b) in _COV_ENU_INDEX.items()}
    v_enu = rng.normal(size=(n, 3))
    v_e = np.array([enu_rows(la, 9.18).T @ v for la, v in zip(lat, v_enu, strict=True)])
    return Solution.from_t_gps_s(
        1357639200.0 + 0.5 * np.arange(n),
        r,
        v_eb_e=v_e,
        num_sats=np.arange(n) + 5,
        mode=["spp", "tc", "lc", "ins", "rtk-fix", "rtk-float"][:n],
        sd_enu_m=np.sqrt(np.diagonal(P, axis1=1, axis2=2)),
        sd_v_enu_mps=np.full((n, 3), 0.1),
        extra=extra,
    )


@pytest.mark.parametrize("coords", ["llh", "xyz"])
@pytest.mark.parametrize("tag_offset_s", [0.0, 7.3e-5])
def test_rtklib_pos_round_trip(tmp_path, coords, tag_offset_s):
    """Sub-millisecond time tags (a receiver clock offset) keep 6 decimals, whole ones 3."""
    from tightnav.io.solution import rtklib_q, write_rtklib_pos

    sol = _solution_with_covariance()
    sol.gps_tow_s = sol.gps_tow_s + tag_offset_s
    p = tmp_path / "s.pos"
    assert write_rtklib_pos(p, sol, coords=coords) == len(sol)
    back = read_rtklib_pos(p)
    first = [ln for ln in p.read_text().splitlines() if not ln.startswith("%")][0]
    assert first.split()[1] == ("10:00:00.000" if tag_offset_s == 0 else "10:00:00.000073")
    np.testing.assert_allclose(back.gps_tow_s, sol.gps_tow_s, rtol=0, atol=1e-9)
    assert np.array_equal(back.num_sats, sol.num_sats)
    # Q from our modes: spp, tc, lc -> 5 (single), ins -> 7 (dead reckoning), RTK 1 and 2
    assert back.extra["rtklib_q"].tolist() == [5, 5, 5, 7, 1, 2] == rtklib_q(sol).tolist()
    assert back.mode.tolist() == ["spp", "spp", "spp", "ins", "rtk-fix", "rtk-float"]
    # printed precision: 1e-9 deg / 1e-4 m, sigmas 1e-4 m, velocity 1e-5 m/s
    assert np.abs(back.r_eb_e - sol.r_eb_e).max() < (2e-4 if coords == "xyz" else 1e-4)
    assert np.abs(back.sd_enu_m - sol.sd_enu_m).max() < 3e-4
    for key in ("cov_ne_m2", "cov_eu_m2", "cov_un_m2"):
        assert np.abs(back.extra[key] - sol.extra[key]).max() < 2e-3, key
    assert np.abs(back.v_eb_e - sol.v_eb_e).max() < 2e-5
    assert np.abs(back.sd_v_enu_mps - 0.1).max() < 2e-5


def test_rtklib_pos_header_and_missing_rows(tmp_path):
    from tightnav.io.solution import write_rtklib_pos

    sol = _solution_with_covariance()
    sol.r_eb_e[2] = np.nan  # no position: left out
    p = tmp_path / "s.pos"
    prov = make_provenance("tightnav test", [])
    prov["input.rover.obs"] = "sha256=00"
    assert write_rtklib_pos(p, sol, provenance=prov) == len(sol) - 1
    head = [ln for ln in p.read_text().splitlines() if ln.startswith("%")]
    assert head[0].startswith("% program   : tightnav ")
    assert head[1] == "% inp file  : rover.obs (sha256=00)"
    assert head[2] == "% obs start : 2023/01/13 10:00:00.0 GPST (week2244 468000.0s)"
    assert head[-2].startswith("% (lat/lon/height=WGS84/ellipsoidal,Q=1:fix")
    assert head[-1].split()[1:5] == ["GPST", "latitude(deg)", "longitude(deg)", "height(m)"]
    assert head[-1].split()[-1] == "sdvun"
    assert len(read_rtklib_pos(p)) == len(sol) - 1
    with pytest.raises(ValueError, match="coords"):
        write_rtklib_pos(p, sol, coords="enu")


def test_rtklib_pos_rewrites_rtklib_own_file(shared_data, tmp_path):
    """RTKLIB's own SPP file read and written again: the same numbers in the same columns
    (velocity off-diagonals are not kept: zero)."""
    from tightnav.io.solution import write_rtklib_pos

    src = shared_data / STATIC / "RTKLIB_demo5_SPP" / "Spirent_RINEX_GE.pos"
    p = tmp_path / "again.pos"
    write_rtklib_pos(p, read_rtklib_pos(src))
    ours, theirs = data_lines(p), data_lines(src)
    assert len(ours) == len(theirs) == 43
    for a, b in zip(ours, theirs, strict=True):
        fa, fb = a.split(), b.split()
        assert fa[:2] == fb[:2] and len(fa) == len(fb) == 24
        np.testing.assert_allclose(
            [float(x) for x in fa[2:21]], [float(x) for x in fb[2:21]], rtol=0, atol=1e-9
        )
    # the column headers are RTKLIB's, character for character
    hdr = [ln for ln in src.read_text().splitlines() if ln.startswith("%  GPST")]
    assert [ln for ln in p.read_text().splitlines() if ln.startswith("%  GPST")] == hdr


@pytest.mark.parametrize("coords", ["llh", "xyz"])
def test_rtklib_pos_read_by_pos2kml(tmp_path, coords):
    """RTKLIB's own pos2kml reads our .pos: one point per row at our coordinates."""
    import shutil
    import subprocess
    import xml.etree.ElementTree as ET

    from tightnav.io.solution import write_rtklib_pos

    exe = shutil.which("pos2kml")
    if exe is None:
        pytest.skip("RTKLIB's pos2kml is not installed")
    sol = _solution_with_covariance()
    p = tmp_path / "s.pos"
    write_rtklib_pos(p, sol, coords=coords)
    out = tmp_path / "s.kml"
    subprocess.run([exe, "-a", "-tg", "-o", str(out), str(p)], check=True, capture_output=True)
    root = ET.parse(out).getroot()
    pts = [
        e.text.split(",")
        for e in root.iter()
        if e.tag.endswith("coordinates")
        and e.text
        and e.text.strip()
        and "," in e.text
        and len(e.text.split()) == 1
    ]
    assert len(pts) == len(sol)
    L, lam, h = sol.geodetic()
    got = np.array([[float(x) for x in c] for c in pts])
    np.testing.assert_allclose(got[:, 0], np.degrees(lam), atol=2e-9)
    np.testing.assert_allclose(got[:, 1], np.degrees(L), atol=2e-9)
    np.testing.assert_allclose(got[:, 2], h, atol=2e-3)  # pos2kml prints millimetres
    whens = [e.text for e in root.iter() if e.tag.endswith("when")]
    assert whens[0].startswith("2023-01-13T10:00:00")  # -tg: GPS time


def test_rtklib_pos_read_back_by_evaluate(tmp_path):
    """`tightnav evaluate` of the .pos against the solution it was written from: zero errors."""
    from tightnav.evaluate import evaluate_files
    from tightnav.io.solution import write_rtklib_pos

    sol = _solution_with_covariance()
    write_solution_csv(tmp_path / "s.csv", sol)
    write_rtklib_pos(tmp_path / "s.pos", sol)
    table = evaluate_files(tmp_path / "s.pos", truth_path=tmp_path / "s.csv")
    assert table.n_evaluated == len(sol)
    assert max(table.rms_h_m, table.rms_v_m) < 1e-4


# --------------------------------------------------------------------------------------------
# pandas
# --------------------------------------------------------------------------------------------


def _spp_of_the_sample():
    from tightnav.gnss.observables import ObservableOptions
    from tightnav.gnss.spp import SppOptions, run_spp_files
    from tightnav.io.results import solution_from_spp

    sample = Path(__file__).resolve().parents[2] / "src/tightnav/data/sample/spirent_rose"
    nav = [sample / "RINEX_GN_Spirent.23N", sample / "RINEX_EN_Spirent.23L"]
    opt = SppOptions(observables=ObservableOptions(systems=("G", "E")))
    return solution_from_spp(run_spp_files(sample / "rover.obs", nav, opt).result)


def test_to_dataframe_agrees_with_read_csv(tmp_path):
    pd = pytest.importorskip("pandas")
    sol = _spp_of_the_sample()
    sol.rpy_rad = np.zeros((len(sol), 3)) + np.radians([1.0, -2.0, 370.0 - 360.0])
    p = tmp_path / "spp.csv"
    write_solution_csv(p, sol, make_provenance("test"))
    csv = pd.read_csv(p, comment="#")
    df = sol.to_dataframe()
    assert list(df.columns) == [*csv.columns, "time_utc"]
    assert len(df) == len(csv) == 601
    for name in csv.columns:
        a, b = df[name].to_numpy(), csv[name].to_numpy()
        if a.dtype.kind in "OUS":
            assert (a.astype(str) == b.astype(str)).all(), name
        else:  # to the CSV's printed precision (at most 4 decimals for these columns)
            np.testing.assert_allclose(a, b, rtol=0, atol=6e-5, equal_nan=True, err_msg=name)
    # the time index: GPS time; UTC 18 s earlier (2023)
    assert df.index.name == "time_gpst" and str(df.index[0]) == "2023-01-08 10:00:00"
    assert str(df["time_utc"].iloc[0]) == "2023-01-08 09:59:42+00:00"
    t = (df.index - pd.Timestamp("1980-01-06")).total_seconds().to_numpy()
    np.testing.assert_allclose(t, sol.t_gps_s, rtol=0, atol=1e-6)
    utc = sol.to_dataframe(index="utc")
    assert utc.index.name == "time_utc" and (utc["time_gpst"].to_numpy() == df.index).all()
    # read back: the same frame from the file
    back = read_solution_csv(p).to_dataframe()
    np.testing.assert_allclose(back["lat_deg"], df["lat_deg"], atol=1e-9)
    with pytest.raises(ValueError, match="index"):
        sol.to_dataframe(index="tai")


def test_read_solution_any_format(tmp_path, fixtures):
    from tightnav.io.solution import read_solution, write_rtklib_pos

    sol = _solution_with_covariance()
    write_solution_csv(tmp_path / "s.csv", sol)
    write_rtklib_pos(tmp_path / "s.pos", sol)
    a, b = read_solution(tmp_path / "s.csv"), read_solution(tmp_path / "s.pos")
    assert b.meta["format"] == "rtklib-pos" and "format" not in a.meta
    assert np.abs(a.r_eb_e - b.r_eb_e).max() < 1e-4
    assert read_solution(fixtures / "solution" / "xyz_week.pos").gps_week[0] == 2244
    assert read_truth is read_solution


def test_block_writer_failure_keeps_the_previous_file(tmp_path):
    """An exception after some blocks (a failure mid-run): the previous file is untouched,
    no partial or temporary file is left, the exception says the previous file was kept."""
    sol = make_solution()
    path = tmp_path / "sol.csv"
    write_solution_csv(path, sol.subset(slice(0, 2)))
    previous = path.read_bytes()
    with pytest.raises(RuntimeError, match="mid-run") as info:
        with SolutionCsvWriter(path) as w:
            w.write(sol.subset(slice(0, 3)))
            w.write(sol.subset(slice(3, 6)))
            raise RuntimeError("mid-run")
    assert info.value.__notes__ == ["previous sol.csv kept"]
    assert path.read_bytes() == previous
    assert [p.name for p in tmp_path.iterdir()] == ["sol.csv"]


def test_integers_too_large_for_int64_are_no_traceback(fixtures, tmp_path):
    """A 20-digit number in an extra column is read as a float, in the gps_week header line it
    is a one-line error (found by tests/fuzz)."""
    text = (fixtures / "solution" / "llh_only.csv").read_text()
    p = tmp_path / "big.csv"
    p.write_text(text.replace("# gps_week: ", "# gps_week: 99999999999999999999  # was "))
    with pytest.raises(InputFileError, match="gps_week.*is not an integer"):
        read_solution_csv(p)
