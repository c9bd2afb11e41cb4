"""Run configuration: the documented schema is accepted; every kind of mistake is a one-line
error naming the key or the file."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tightnav.config import load_config
from tightnav.errors import ConfigError, InputFileError

FULL = """
[gnss]
obs = "rover.obs"
nav = ["rover.nav"]
systems = ["G", "E"]
elevation_mask_deg = 10.0
[imu]
file = "imu.csv"
lever_arm_m = [0.0, 0.0, -0.5]
gyro_arw_deg_sqrt_h = 0.3
accel_vrw_mps_sqrt_h = 0.1
gyro_bias_instability_deg_h = 10.0
accel_bias_instability_mg = 0.1
gyro_bias_sd_deg_h = 50.0
accel_bias_sd_mg = 3.0
[init]
alignment = "moving"
[filter]
mode = "tc"
method = "mls"
pseudorange_sd_m = 3.0
range_rate_sd_mps = 0.1
smoother = false
[output]
file = "solution.csv"
rate_hz = 1.0
"""


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    for name in ("rover.obs", "rover.nav", "imu.csv"):
        (tmp_path / name).write_text("x\n")
    return tmp_path


def _write(folder: Path, text: str) -> Path:
    p = folder / "run.toml"
    p.write_text(text)
    return p


def test_issue_example_is_valid(folder: Path) -> None:
    cfg = load_config(_write(folder, FULL))
    assert cfg.gnss.obs == folder / "rover.obs"
    assert cfg.gnss.nav == (folder / "rover.nav",)
    assert cfg.gnss.systems == ("G", "E")
    assert cfg.imu.lever_arm_m == (0.0, 0.0, -0.5)
    # 0.3 °/√h = 0.3·π/180/60 rad/√s → PSD in rad²/s
    assert cfg.imu.gyro_noise_psd_rad2ps == pytest.approx((0.3 * math.pi / 180 / 60) ** 2)
    assert cfg.imu.accel_noise_psd_m2ps3 == pytest.approx((0.1 / 60) ** 2)
    assert cfg.imu.init_gyro_bias_sd_radps == pytest.approx(50 * math.pi / 180 / 3600)
    assert cfg.imu.init_accel_bias_sd_mps2 == pytest.approx(3e-3 * 9.80665)
    assert cfg.filter.mode == "tc" and cfg.filter.method == "mls"
    assert cfg.output.file == folder / "solution.csv" and cfg.output.rate_hz == 1.0
    assert (cfg.filter.clock_phase_psd_m2ps, cfg.filter.clock_freq_psd_m2ps3) == (0.01, 0.04)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("[filter]", "[filter]\nfoo = 1"), "filter: unknown key 'foo'"),
        (("[output]", "[outptu]"), "unknown section or key 'outptu'"),
        (('method = "mls"', 'method = "robust"'), "filter.method: 'robust' is not one of"),
        (("pseudorange_sd_m = 3.0", 'pseudorange_sd_m = "3"'), "pseudorange_sd_m: expected a"),
        (("pseudorange_sd_m = 3.0", "pseudorange_sd_m = -3.0"), "must be positive"),
        (('obs = "rover.obs"', 'obs = "missing.obs"'), "gnss.obs: file not found"),
        (('file = "imu.csv"', 'file = "nope.csv"'), "imu.file: file not found"),
        (('systems = ["G", "E"]', 'systems = ["G", "X"]'), "unknown system 'X'"),
        (("lever_arm_m = [0.0, 0.0, -0.5]", "lever_arm_m = [0.0, 0.5]"), "imu.lever_arm_m"),
        (('alignment = "moving"', 'alignment = "given"'), "init.attitude_deg: required"),
        (("smoother = false", "smoother = 1"), "filter.smoother: expected true or false"),
        (("smoother = false", "chi2_gate = true"), "filter.chi2_gate: give the threshold"),
        (("rate_hz = 1.0", 'rate_hz = "fast"'), "output.rate_hz: expected a number"),
        (("rate_hz = 1.0", "rate_hz = 0"), "output.rate_hz: must be positive"),
        (("smoother = false", "clock_freq_psd_m2ps3 = -1"), "clock_freq_psd_m2ps3: must not be"),
        (
            (
                "gyro_arw_deg_sqrt_h = 0.3",
                "gyro_arw_deg_sqrt_h = 0.3\ngyro_noise_psd_rad2ps = 1e-8",
            ),
            "not both",
        ),
    ],
)
def test_mistakes_name_the_key(folder: Path, change, message: str) -> None:
    old, new = change
    assert old in FULL
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace("[", r"\[")):
        load_config(_write(folder, FULL.replace(old, new, 1)))


def test_spp_mode_needs_no_imu(folder: Path) -> None:
    text = FULL.replace('mode = "tc"', 'mode = "spp"').replace('method = "mls"', 'method = "kf"')
    text = text.replace('file = "imu.csv"\n', "")
    cfg = load_config(_write(folder, text))
    assert cfg.imu.file is None
    with pytest.raises(ConfigError, match="imu.file: missing"):
        load_config(_write(folder, text.replace('mode = "spp"', 'mode = "lc"')))


def test_output_at_the_imu_rate(folder: Path) -> None:
    cfg = load_config(_write(folder, FULL.replace("rate_hz = 1.0", 'rate_hz = "imu"')))
    assert cfg.output.rate_hz == "imu"
    text = FULL.replace("rate_hz = 1.0", 'rate_hz = "imu"')
    smoothed = load_config(_write(folder, text.replace("smoother = false", "smoother = true")))
    assert smoothed.filter.smoother and smoothed.output.rate_hz == "imu"
    text = text.replace('mode = "tc"', 'mode = "spp"').replace('method = "mls"', 'method = "kf"')
    with pytest.raises(ConfigError, match='"imu" needs filter.mode'):
        load_config(_write(folder, text))


def test_inconsistent_choices(folder: Path) -> None:
    with pytest.raises(ConfigError, match="filter.k1: must exceed"):
        load_config(_write(folder, FULL.replace("[filter]", "[filter]\nk0 = 3.0\nk1 = 2.0")))
    text = FULL.replace('mode = "tc"', 'mode = "spp"')
    with pytest.raises(ConfigError, match="robust methods need mode lc or tc"):
        load_config(_write(folder, text))


def test_file_problems(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="file not found"):
        load_config(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text('[gnss]\nobs = "a"\nnav = ["b" "c"]\n')
    with pytest.raises(InputFileError, match="TOML syntax error") as exc:
        load_config(bad)
    assert exc.value.line == 3
    with pytest.raises(ConfigError, match=r"gnss: missing section \[gnss\]"):
        load_config(_write(tmp_path, '[filter]\nmode = "tc"\n'))


def test_output_formats_and_the_old_booleans(folder: Path, capsys) -> None:
    """``[output] format`` lists the files; the old ``kml``/``geojson`` booleans still work,
    folded into it with a note; bad lists are one-line errors naming the key."""
    base = FULL.replace('file = "solution.csv"', 'file = "solution.csv"\nFMT')
    cfg = load_config(_write(folder, base.replace("FMT", 'format = ["csv", "pos", "nmea"]')))
    assert cfg.output.format == ("csv", "pos", "nmea") and cfg.output.pos_coords == "llh"
    assert load_config(_write(folder, base.replace("FMT", ""))).output.format == ("csv",)
    capsys.readouterr()
    old = load_config(_write(folder, base.replace("FMT", "kml = true\ngeojson = false")))
    assert old.output.format == ("csv", "kml")
    err = capsys.readouterr().err
    assert 'format = ["csv", "kml"]' in err and "output.kml and output.geojson" in err
    both = base.replace("FMT", 'format = ["pos"]\ngeojson = true')
    assert load_config(_write(folder, both)).output.format == ("pos", "geojson")
    for text, msg in (
        ('format = ["csv", "shp"]', "output.format: unknown format 'shp'"),
        ("format = []", "output.format: give at least one format"),
        ('format = ["csv", "csv"]', "output.format: a format is listed twice"),
        ('format = "csv"', "output.format: expected a list of strings"),
        ('pos_coords = "enu"', "output.pos_coords: 'enu' is not one of llh, xyz"),
        ('kml = "yes"', "output.kml: expected true or false"),
    ):
        with pytest.raises(ConfigError, match=msg):
            load_config(_write(folder, base.replace("FMT", text)))


# ------------------------------------------------------------------ IMU layouts and solutions

LC_SOL = """
[gnss]
{gnss}
[imu]
file = "imu.csv"
{imu}
[filter]
mode = "lc"
"""


def _lc(folder: Path, gnss: str = 'obs = "rover.obs"\nnav = ["rover.nav"]', imu: str = ""):
    return load_config(_write(folder, LC_SOL.format(gnss=gnss, imu=imu)))


def test_imu_mapping_table_and_presets(folder: Path) -> None:
    table = (
        '[imu.mapping]\ntime = 6\ngyro = [3, 4, 5]\naccel = [0, 1, 2]\ndelimiter = ","\n'
        'gyro_unit = "deg/s"\naccel_unit = "g"\ntime_scale = 1e-3'
    )
    cfg = _lc(folder, imu=table)
    m = cfg.imu.layout
    assert m is not None and m.gyro == (3, 4, 5) and m.time_scale == 1e-3
    cfg = _lc(folder, imu='format = "xsens"\n[imu.mapping]\ndelimiter = ","')
    m = cfg.imu.layout
    assert m is not None and m.delimiter == "," and m.time == "SampleTimeFine"
    assert _lc(folder, imu='format = "kf-gins"').imu.layout is None


@pytest.mark.parametrize(
    "imu,message",
    [
        ('[imu.mapping]\ntime_scale = 0', "imu.mapping.time_scale: must be positive"),
        ('[imu.mapping]\ntime_scale = "ms"', "imu.mapping.time_scale: expected a number"),
        ('[imu.mapping]\nskip_lines = 10000000', "imu.mapping.skip_lines: must be <= 1000000"),
        ('[imu.mapping]\ngyro = [1, 2]', "imu.mapping.gyro: give three columns"),
        ('[imu.mapping]\ngyro_unit = "furlong/s"', "imu.mapping.gyro_unit: 'furlong/s'"),
        ('[imu.mapping]\ngps_week = 2000', "imu.mapping.gps_week / week_column: only with"),
        ('[imu.mapping]\ntime_format = "tai"', "imu.mapping.time_format: 'tai' is not"),
        ('[imu.mapping]\ngyro_units = "deg/s"', "imu.mapping: unknown key 'gyro_units'"),
        ('[imu.mapping]\nmounting = "FLU"', "imu.mapping.mounting: give the mounting as imu"),
        ('format = "canonical"\n[imu.mapping]\ntime = 1', "imu.mapping: not with imu.format"),
        ('format = "novatel"', "imu.format: 'novatel' is not one of canonical, kf-gins, euroc"),
        ('format = "euroc"\n[imu.mapping]\ntime = "t"\nheader = false', "column names need"),
        ('time_offset_s = 0.1', "imu.time_offset_s: only for a time-tagged log"),
        ('[imu.mapping]\ntime_format = "rtklib-tag"\nheader = true',
         "imu.mapping.header: must be false with time_format = 'rtklib-tag'"),
    ],
)  # fmt: skip
def test_imu_layout_mistakes_name_the_key(folder: Path, imu: str, message: str) -> None:
    with pytest.raises(ConfigError) as ei:
        _lc(folder, imu=imu)
    assert message in str(ei.value) and "\n" not in str(ei.value), str(ei.value)


def test_timetag_with_a_layout(folder: Path) -> None:
    (folder / "imu.csv.tag").write_bytes(b"x")
    tagged = 'timetag = "imu.csv.tag"\ntime_offset_s = -0.2\n'
    cfg = _lc(folder, imu=tagged)  # the fixed time-tag layout
    assert cfg.imu.timetag == folder / "imu.csv.tag" and cfg.imu.time_offset_s == -0.2
    cfg = _lc(folder, imu='time_offset_s = -0.2\n[imu.mapping]\ntime_format = "rtklib-tag"')
    assert cfg.imu.timetag is None  # FILE.tag beside the CSV
    with pytest.raises(ConfigError, match="imu.mapping.time_format: 'gps_seconds', but imu.tim"):
        _lc(folder, imu=tagged + "[imu.mapping]\ntime = 6")
    with pytest.raises(ConfigError, match="imu.timetag: a time-tagged log is read with"):
        _lc(folder, imu=tagged + 'format = "vectornav"')


def test_gnss_solution_and_its_earlier_name(folder: Path) -> None:
    (folder / "rover.pos").write_text("x\n")
    cfg = _lc(folder, gnss='solution = "rover.pos"\nsolution_quality = [1, 2]\n'
              "solution_sd_floor_m = [0.02, 0.2, 1, 1, 2, 0.1]")  # fmt: skip
    assert cfg.gnss.solution == folder / "rover.pos" and cfg.gnss.solution_quality == (1, 2)
    assert cfg.gnss.solution_sd_floor_m == (0.02, 0.2, 1.0, 1.0, 2.0, 0.1)
    assert cfg.input_files()["gnss.solution"] == (folder / "rover.pos",)
    assert _lc(folder, gnss='fixes = "rover.pos"').gnss.solution == folder / "rover.pos"
    bad = [
        ('solution = "rover.pos"\nfixes = "rover.pos"', "gnss: give solution or fixes"),
        ('solution = "rover.pos"\nsolution_quality = [0]', "gnss.solution_quality: expected"),
        ('solution = "rover.pos"\nsolution_quality = [1, 1]', "a Q flag is given twice"),
        ('solution = "rover.pos"\nsolution_sd_scale = [1, 1]', "gnss.solution_sd_scale: expec"),
        ('solution = "rover.pos"\nsolution_sd_scale = [0, 1, 1, 1, 1, 1]', "must be positive"),
        ('obs = "rover.obs"\nnav = ["rover.nav"]\nsolution_quality = [1]', "only with gnss.sol"),
        ('solution = "nope.pos"', "gnss.solution: file not found"),
    ]
    for gnss, message in bad:
        with pytest.raises(ConfigError, match=message):
            _lc(folder, gnss=gnss)
    text = LC_SOL.format(gnss='solution = "rover.pos"', imu="").replace('"lc"', '"tc"')
    with pytest.raises(ConfigError, match='gnss.solution: only with filter.mode = "lc"'):
        load_config(_write(folder, text))
    text = LC_SOL.format(gnss='solution = "rover.pos"', imu="") + "[output]\ntruth_quality = [1]"
    with pytest.raises(ConfigError, match="output.truth_quality: only with output.truth"):
        load_config(_write(folder, text))


@pytest.mark.parametrize("value", ["[]", "[1.0, 2.0]"])
def test_an_alias_given_a_list_is_a_one_line_error(folder: Path, value: str) -> None:
    text = FULL.replace("gyro_arw_deg_sqrt_h = 0.3", f"gyro_arw_deg_sqrt_h = {value}", 1)
    with pytest.raises(ConfigError, match=r"^imu\.gyro_arw_deg_sqrt_h: cannot use "):
        load_config(_write(folder, text))


def test_differential_lc_tc_needs_a_base(folder: Path) -> None:
    (folder / "base.obs").write_text("x\n")
    tc = FULL.replace('nav = ["rover.nav"]', 'nav = ["rover.nav"]\ndifferential = "phase"')
    with pytest.raises(ConfigError, match="gnss.base_obs: missing .required for differential"):
        load_config(_write(folder, tc))
    ok = tc.replace('differential = "phase"', 'differential = "phase"\nbase_obs = "base.obs"')
    cfg = load_config(_write(folder, ok))
    assert cfg.gnss.differential == "phase" and cfg.gnss.base_obs == folder / "base.obs"
    bad = [
        (ok.replace('mode = "tc"', 'mode = "spp"').replace('"mls"', '"kf"'),
         'differential: only with filter.mode = "lc"'),
        (ok.replace('"phase"', '"rtk"'), "gnss.differential"),
        (FULL.replace('nav = ["rover.nav"]', 'nav = ["rover.nav"]\nbase_obs = "base.obs"'),
         'gnss.differential "code" or "phase"'),
    ]  # fmt: skip
    for text, message in bad:
        with pytest.raises(ConfigError, match=message):
            load_config(_write(folder, text))


def test_iono_error_states_only_where_they_mean_something(folder: Path) -> None:
    ok = FULL.replace("smoother = false", "smoother = false\niono_residual_sd_factor = 0.5")
    cfg = load_config(_write(folder, ok))
    assert cfg.filter.iono_residual_sd_factor == 0.5 and cfg.gnss.iono == "klobuchar"
    bad = [
        (ok.replace('mode = "tc"', 'mode = "lc"'), "only with tc on pseudoranges"),
        (ok.replace("elevation_mask_deg = 10.0", 'elevation_mask_deg = 10.0\niono = "off"'),
         'only with gnss.iono = "klobuchar"'),
        (ok.replace("smoother = false", "smoother = true"), "only with no smoother"),
    ]  # fmt: skip
    for text, message in bad:
        with pytest.raises(ConfigError, match=message):
            load_config(_write(folder, text))
