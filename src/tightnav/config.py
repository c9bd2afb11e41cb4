"""Run configuration: a typed, validated object read from TOML (``tightnav run CONFIG.toml``).

Every problem is a one-line :class:`~tightnav.errors.ConfigError` naming the key
(``filter.method: 'xyz' is not one of kf, iae, mls``), or an
:class:`~tightnav.errors.InputFileError` naming the file (and the line of a TOML syntax
error). Paths are relative to the configuration file's folder.

Schema (units in the names; defaults in brackets)::

    [gnss]
    obs = "rover.obs"                     # RINEX observation file (required)
    nav = ["rover.nav"]                   # navigation file(s) (required)
    systems = ["G", "E"]                  # [G, E, C, J]
    elevation_mask_deg = 10.0             # [10]
    cn0_mask_dbhz = 0.0                   # [0: off]
    iono = "klobuchar"                    # klobuchar | off | iono-free (dual-frequency
                                          # combination; its ~3x noise is in the weights)
    tropo = "saastamoinen"                # saastamoinen | off
    exclude_sats = ["G05"]                # [none]
    [imu]
    file = "imu.csv"                      # canonical IMU CSV or KF-GINS text (required for lc/tc)
    calibration = "cal.json"              # `tightnav calibrate` output applied to the file [none]
    lever_arm_m = [0.0, 0.0, -0.5]        # IMU -> antenna, body FRD [0, 0, 0]
    gyro_arw_deg_sqrt_h = 0.3             # white noise of the gyros
    accel_vrw_mps_sqrt_h = 0.1            # white noise of the accelerometers
    gyro_bias_instability_deg_h = 10.0    # bias variation (drives the bias states' PSD)
    accel_bias_instability_mg = 0.1
    bias_corr_time_s = 300.0              # time scale turning bias instability into a PSD
    gyro_bias_sd_deg_h = 50.0             # initial uncertainty of the bias states
    accel_bias_sd_mg = 3.0
    [init]
    alignment = "moving"                  # static | moving | given
    attitude_deg = [0.0, 0.0, 45.0]       # roll, pitch, yaw (alignment = "given")
    start_tow_s = 36000.0                 # [first GNSS epoch]
    static_s = 60.0                       # static alignment window
    [filter]
    mode = "tc"                           # spp | lc | tc
    method = "mls"                        # kf | iae | mls
    pseudorange_sd_m = 3.0
    range_rate_sd_mps = 0.1
    k0 = 1.5                              # IGG-III thresholds on standardised residuals
    k1 = 4.0
    chi2_gate = 10.83                     # classic KF innovation gate (χ²₁ quantile) or false
    elevation_weighting = "seed"          # seed | sin | sin2 | equal
    cn0_weighting = false
    smoother = false
    clock_phase_psd_m2ps = 0.01           # receiver clock noise PSDs (Groves' TCXO values;
    clock_freq_psd_m2ps3 = 0.04           # a Septentrio receiver: <= 3e-4 m²/s³)
    [output]
    file = "solution.csv"                 # [solution.csv]
    rate_hz = 1.0                         # [every GNSS epoch]; below the GNSS rate: epochs
                                          # decimated; above it or "imu": INS rows between
                                          # the epochs too (mode "ins"; lc/tc only; with
                                          # smoother = true from the smoothed epochs)
    kml = false
    geojson = false
    plots = false                         # PNGs (trajectory, satellites, innovations, errors)
    truth = "truth.csv"                   # reference (solution CSV, .pos, Spirent PVA): the
                                          # seed's error table in the summary [none]

The noise values may instead be given as PSDs (``gyro_noise_psd_rad2ps``,
``accel_noise_psd_m2ps3``, ``gyro_bias_psd_rad2ps3``, ``accel_bias_psd_m2ps5``) — not both forms
of the same quantity.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from .errors import ConfigError, InputFileError

_SYSTEMS = ("G", "E", "C", "J", "R")


@dataclass(frozen=True)
class GnssConfig:
    """``[gnss]``."""

    obs: Path
    nav: tuple[Path, ...]
    systems: tuple[str, ...] = ("G", "E", "C", "J")
    elevation_mask_deg: float = 10.0
    cn0_mask_dbhz: float = 0.0
    iono: str = "klobuchar"
    tropo: str = "saastamoinen"
    exclude_sats: tuple[str, ...] = ()


@dataclass(frozen=True)
class ImuConfig:
    """``[imu]``: file, lever arm and the noise model of the filter (SI PSDs derived)."""

    file: Path | None = None
    calibration: Path | None = None
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_noise_psd_rad2ps: float = (0.3 * math.pi / 180 / 60) ** 2
    accel_noise_psd_m2ps3: float = (0.1 / 60) ** 2
    gyro_bias_psd_rad2ps3: float = 2 * (10.0 * math.pi / 180 / 3600) ** 2 / 300.0
    accel_bias_psd_m2ps5: float = 2 * (0.1e-3 * 9.80665) ** 2 / 300.0
    gyro_bias_sd_radps: float = 50.0 * math.pi / 180 / 3600
    accel_bias_sd_mps2: float = 3.0e-3 * 9.80665


@dataclass(frozen=True)
class InitConfig:
    """``[init]``."""

    alignment: str = "moving"
    attitude_deg: tuple[float, float, float] | None = None
    start_tow_s: float | None = None
    static_s: float = 60.0


@dataclass(frozen=True)
class FilterConfigToml:
    """``[filter]`` as written in the file (the estimator builds its own from it)."""

    mode: str = "tc"
    method: str = "kf"
    pseudorange_sd_m: float = 3.0
    range_rate_sd_mps: float = 0.1
    k0: float = 1.5
    k1: float = 4.0
    chi2_gate: float | None = None
    elevation_weighting: str = "seed"
    cn0_weighting: bool = False
    smoother: bool = False
    clock_phase_psd_m2ps: float = 0.01
    clock_freq_psd_m2ps3: float = 0.04


@dataclass(frozen=True)
class OutputConfig:
    """``[output]``."""

    file: Path = Path("solution.csv")
    #: None = every GNSS epoch; a rate (Hz) or "imu" (every IMU sample), see the module doc
    rate_hz: float | str | None = None
    kml: bool = False
    geojson: bool = False
    plots: bool = False
    #: reference trajectory (solution CSV, RTKLIB .pos or Spirent PVA CSV) to evaluate against
    truth: Path | None = None


@dataclass(frozen=True)
class RunConfig:
    """The whole validated configuration."""

    path: Path
    gnss: GnssConfig
    imu: ImuConfig
    init: InitConfig
    filter: FilterConfigToml
    output: OutputConfig = field(default_factory=OutputConfig)


# ------------------------------------------------------------------------------------------
def _type_name(v: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "a table"}.get(type(v), type(v).__name__)  # fmt: skip


def _num(sec: str, key: str, v: Any, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{sec}.{key}: expected a number, got {_type_name(v)}")
    x = float(v)
    if not math.isfinite(x):
        raise ConfigError(f"{sec}.{key}: expected a finite number")
    if positive and x <= 0:
        raise ConfigError(f"{sec}.{key}: must be positive, got {v}")
    if nonneg and x < 0:
        raise ConfigError(f"{sec}.{key}: must not be negative, got {v}")
    return x


def _bool(sec: str, key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ConfigError(f"{sec}.{key}: expected true or false, got {_type_name(v)}")
    return v


def _choice(sec: str, key: str, v: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(v, str):
        raise ConfigError(f"{sec}.{key}: expected a string, got {_type_name(v)}")
    if v not in choices:
        raise ConfigError(f"{sec}.{key}: {v!r} is not one of {', '.join(choices)}")
    return v


def _vec3(sec: str, key: str, v: Any) -> tuple[float, float, float]:
    if not isinstance(v, list) or len(v) != 3:
        raise ConfigError(f"{sec}.{key}: expected a list of three numbers")
    a, b, c = (_num(sec, key, x) for x in v)
    return a, b, c


def _file(sec: str, key: str, v: Any, base: Path) -> Path:
    if not isinstance(v, str) or not v:
        raise ConfigError(f"{sec}.{key}: expected a file name (string)")
    p = Path(v)
    p = p if p.is_absolute() else base / p
    if not p.is_file():
        raise ConfigError(f"{sec}.{key}: file not found: {p}")
    return p


def _check_keys(sec: str, table: Any, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise ConfigError(f"{sec}: expected a table")
    for k in table:
        if k not in allowed:
            raise ConfigError(f"{sec}: unknown key {k!r} (allowed: {', '.join(sorted(allowed))})")
    return table


def _gnss(t: dict[str, Any], base: Path) -> GnssConfig:
    allowed = {f.name for f in fields(GnssConfig)}
    t = _check_keys("gnss", t, allowed)
    for k in ("obs", "nav"):
        if k not in t:
            raise ConfigError(f"gnss.{k}: missing (required)")
    navs = t["nav"] if isinstance(t["nav"], list) else [t["nav"]]
    if not navs:
        raise ConfigError("gnss.nav: give at least one navigation file")
    kw: dict[str, Any] = {
        "obs": _file("gnss", "obs", t["obs"], base),
        "nav": tuple(_file("gnss", "nav", n, base) for n in navs),
    }
    if "systems" in t:
        s = t["systems"]
        if not isinstance(s, list) or not s or not all(isinstance(x, str) for x in s):
            raise ConfigError('gnss.systems: expected a non-empty list such as ["G", "E"]')
        for x in s:
            if x not in _SYSTEMS:
                raise ConfigError(f"gnss.systems: unknown system {x!r} (use G, E, C, J, R)")
        kw["systems"] = tuple(s)
    if "elevation_mask_deg" in t:
        kw["elevation_mask_deg"] = _num("gnss", "elevation_mask_deg", t["elevation_mask_deg"])
        if not 0.0 <= kw["elevation_mask_deg"] < 90.0:
            raise ConfigError("gnss.elevation_mask_deg: must be in [0, 90)")
    if "cn0_mask_dbhz" in t:
        kw["cn0_mask_dbhz"] = _num("gnss", "cn0_mask_dbhz", t["cn0_mask_dbhz"], nonneg=True)
    if "iono" in t:
        kw["iono"] = _choice("gnss", "iono", t["iono"], ("klobuchar", "off", "iono-free"))
    if "tropo" in t:
        kw["tropo"] = _choice("gnss", "tropo", t["tropo"], ("saastamoinen", "off"))
    if "exclude_sats" in t:
        ex = t["exclude_sats"]
        if not isinstance(ex, list) or not all(isinstance(x, str) and len(x) == 3 for x in ex):
            raise ConfigError('gnss.exclude_sats: expected a list of ids such as ["G05"]')
        kw["exclude_sats"] = tuple(ex)
    return GnssConfig(**kw)


_DEG_H = math.pi / 180 / 3600
_MG = 9.80665e-3


def _imu(t: dict[str, Any], base: Path, needed: bool) -> ImuConfig:
    datasheet = {
        "gyro_arw_deg_sqrt_h",
        "accel_vrw_mps_sqrt_h",
        "gyro_bias_instability_deg_h",
        "accel_bias_instability_mg",
        "bias_corr_time_s",
        "gyro_bias_sd_deg_h",
        "accel_bias_sd_mg",
    }
    psds = {
        "gyro_noise_psd_rad2ps",
        "accel_noise_psd_m2ps3",
        "gyro_bias_psd_rad2ps3",
        "accel_bias_psd_m2ps5",
    }
    t = _check_keys("imu", t, {"file", "calibration", "lever_arm_m"} | datasheet | psds)
    kw: dict[str, Any] = {}
    if "calibration" in t:
        kw["calibration"] = _file("imu", "calibration", t["calibration"], base)
    if "file" in t:
        kw["file"] = _file("imu", "file", t["file"], base)
    elif needed:
        raise ConfigError("imu.file: missing (required for filter.mode lc and tc)")
    if "lever_arm_m" in t:
        kw["lever_arm_m"] = _vec3("imu", "lever_arm_m", t["lever_arm_m"])
    pairs = [
        ("gyro_arw_deg_sqrt_h", "gyro_noise_psd_rad2ps"),
        ("accel_vrw_mps_sqrt_h", "accel_noise_psd_m2ps3"),
        ("gyro_bias_instability_deg_h", "gyro_bias_psd_rad2ps3"),
        ("accel_bias_instability_mg", "accel_bias_psd_m2ps5"),
    ]
    for a, b in pairs:
        if a in t and b in t:
            raise ConfigError(f"imu: give {a} or {b}, not both")
    tc = _num("imu", "bias_corr_time_s", t.get("bias_corr_time_s", 300.0), positive=True)
    if "gyro_arw_deg_sqrt_h" in t:
        arw = _num("imu", "gyro_arw_deg_sqrt_h", t["gyro_arw_deg_sqrt_h"], nonneg=True)
        kw["gyro_noise_psd_rad2ps"] = (arw * math.pi / 180 / 60) ** 2
    if "accel_vrw_mps_sqrt_h" in t:
        vrw = _num("imu", "accel_vrw_mps_sqrt_h", t["accel_vrw_mps_sqrt_h"], nonneg=True)
        kw["accel_noise_psd_m2ps3"] = (vrw / 60) ** 2
    if "gyro_bias_instability_deg_h" in t:
        b = _num(
            "imu", "gyro_bias_instability_deg_h", t["gyro_bias_instability_deg_h"], nonneg=True
        )
        kw["gyro_bias_psd_rad2ps3"] = 2 * (b * _DEG_H) ** 2 / tc  # Gauss–Markov σ² · 2/τ
    if "accel_bias_instability_mg" in t:
        b = _num("imu", "accel_bias_instability_mg", t["accel_bias_instability_mg"], nonneg=True)
        kw["accel_bias_psd_m2ps5"] = 2 * (b * _MG) ** 2 / tc
    for k in psds:
        if k in t:
            kw[k] = _num("imu", k, t[k], nonneg=True)
    if "gyro_bias_sd_deg_h" in t:
        kw["gyro_bias_sd_radps"] = (
            _num("imu", "gyro_bias_sd_deg_h", t["gyro_bias_sd_deg_h"], positive=True) * _DEG_H
        )
    if "accel_bias_sd_mg" in t:
        kw["accel_bias_sd_mps2"] = (
            _num("imu", "accel_bias_sd_mg", t["accel_bias_sd_mg"], positive=True) * _MG
        )
    return ImuConfig(**kw)


def _init(t: dict[str, Any]) -> InitConfig:
    t = _check_keys("init", t, {f.name for f in fields(InitConfig)})
    kw: dict[str, Any] = {}
    if "alignment" in t:
        kw["alignment"] = _choice(
            "init", "alignment", t["alignment"], ("static", "moving", "given")
        )
    if "attitude_deg" in t:
        kw["attitude_deg"] = _vec3("init", "attitude_deg", t["attitude_deg"])
    if "start_tow_s" in t:
        kw["start_tow_s"] = _num("init", "start_tow_s", t["start_tow_s"], nonneg=True)
    if "static_s" in t:
        kw["static_s"] = _num("init", "static_s", t["static_s"], positive=True)
    out = InitConfig(**kw)
    if out.alignment == "given" and out.attitude_deg is None:
        raise ConfigError('init.attitude_deg: required when init.alignment = "given"')
    if out.alignment != "given" and out.attitude_deg is not None:
        raise ConfigError(
            f'init.attitude_deg: only used with alignment = "given" (alignment is '
            f"{out.alignment!r})"
        )
    return out


def _filter(t: dict[str, Any]) -> FilterConfigToml:
    t = _check_keys("filter", t, {f.name for f in fields(FilterConfigToml)})
    kw: dict[str, Any] = {}
    if "mode" in t:
        kw["mode"] = _choice("filter", "mode", t["mode"], ("spp", "lc", "tc"))
    if "method" in t:
        kw["method"] = _choice("filter", "method", t["method"], ("kf", "iae", "mls"))
    for k in ("pseudorange_sd_m", "range_rate_sd_mps", "k0", "k1"):
        if k in t:
            kw[k] = _num("filter", k, t[k], positive=True)
    for k in ("cn0_weighting", "smoother"):
        if k in t:
            kw[k] = _bool("filter", k, t[k])
    for k in ("clock_phase_psd_m2ps", "clock_freq_psd_m2ps3"):
        if k in t:
            kw[k] = _num("filter", k, t[k], nonneg=True)
    if "chi2_gate" in t:
        g = t["chi2_gate"]
        if g is False:
            kw["chi2_gate"] = None
        elif g is True:
            raise ConfigError("filter.chi2_gate: give the threshold (e.g. 10.83) or false")
        else:
            kw["chi2_gate"] = _num("filter", "chi2_gate", g, positive=True)
    if "elevation_weighting" in t:
        kw["elevation_weighting"] = _choice(
            "filter",
            "elevation_weighting",
            t["elevation_weighting"],
            ("seed", "sin", "sin2", "equal"),
        )
    out = FilterConfigToml(**kw)
    if out.k1 <= out.k0:
        raise ConfigError(f"filter.k1: must exceed filter.k0 ({out.k1} <= {out.k0})")
    if out.mode == "spp" and out.method != "kf":
        raise ConfigError("filter.method: robust methods need mode lc or tc, not spp")
    return out


def _output(t: dict[str, Any], base: Path) -> OutputConfig:
    t = _check_keys("output", t, {f.name for f in fields(OutputConfig)})
    kw: dict[str, Any] = {}
    if "file" in t:
        if not isinstance(t["file"], str) or not t["file"]:
            raise ConfigError("output.file: expected a file name (string)")
        p = Path(t["file"])
        kw["file"] = p if p.is_absolute() else base / p
    else:
        kw["file"] = base / "solution.csv"
    if "rate_hz" in t:
        r = t["rate_hz"]
        if isinstance(r, str) and r != "imu":
            raise ConfigError(f'output.rate_hz: expected a number (Hz) or "imu", got {r!r}')
        kw["rate_hz"] = "imu" if r == "imu" else _num("output", "rate_hz", r, positive=True)
    for k in ("kml", "geojson", "plots"):
        if k in t:
            kw[k] = _bool("output", k, t[k])
    if "truth" in t:
        kw["truth"] = _file("output", "truth", t["truth"], base)
    return OutputConfig(**kw)


def parse_config(doc: dict[str, Any], path: Path) -> RunConfig:
    """Validate a parsed TOML document; ``path`` is the file it came from (for relative paths)."""
    base = path.parent
    sections = {"gnss", "imu", "init", "filter", "output"}
    for k in doc:
        if k not in sections:
            raise ConfigError(
                f"unknown section or key {k!r} (allowed: {', '.join(sorted(sections))})"
            )
    if "gnss" not in doc:
        raise ConfigError("gnss: missing section [gnss]")
    flt = _filter(doc.get("filter", {}))
    out = _output(doc.get("output", {}), base)
    if out.rate_hz == "imu":
        if flt.mode == "spp":
            raise ConfigError('output.rate_hz: "imu" needs filter.mode = "lc" or "tc"')
    return RunConfig(
        path=path,
        gnss=_gnss(doc["gnss"], base),
        imu=_imu(doc.get("imu", {}), base, needed=flt.mode != "spp"),
        init=_init(doc.get("init", {})),
        filter=flt,
        output=out,
    )


def load_config(path: str | Path) -> RunConfig:
    """Read and validate a run configuration TOML file."""
    p = Path(path)
    if not p.is_file():
        raise InputFileError(p, "file not found")
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputFileError(p, "not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        line = None
        if "(at line " in msg:
            try:
                line = int(msg.split("(at line ")[1].split(",")[0])
            except ValueError:
                line = None
            msg = msg.split(" (at line")[0]
        raise InputFileError(p, f"TOML syntax error: {msg}", line) from None
    return parse_config(doc, p)
