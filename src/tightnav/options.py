"""The one options tree of tightnav: every option of a run declared once, with its unit,
default, limits and meaning.

:class:`Options` holds the sections :class:`GnssOptions` (``[gnss]``), :class:`ImuOptions`
(``[imu]``, with the IMU file's layout :class:`ImuMapping`, ``[imu.mapping]``, and the
named layouts :data:`IMU_PRESETS`), :class:`InitOptions` (``[init]``),
:class:`FilterOptions` (``[filter]``), :class:`ZuptOptions` (``[zupt]``),
:class:`NhcOptions` (``[nhc]``) and :class:`OutputOptions` (``[output]``). The
configuration file (:mod:`tightnav.config`) maps a TOML document onto it key for key; the
pipeline, the filter (:mod:`tightnav.fusion`), SPP's observables
(:mod:`tightnav.gnss.observables`: ``ObservableOptions`` is :class:`GnssOptions`) and the
simulator's matching settings (:meth:`tightnav.sim.scenario.DriveScenario.filter_options`)
all read the same objects — no field is copied by hand from one to another.

Each field is declared with :func:`option`: its default, unit, a one-line description, and
its limits (``lo``/``hi``, inclusive unless ``lo_open``/``hi_open``), or its choices; values
are checked when a section is built, so a bad value is a one-line
:class:`~tightnav.errors.ConfigError` naming ``section.key``. Every numeric option has both
limits, plausible ones (a sigma a positive floor, not just "> 0"; NaN and infinities never).
Quantities that the command line takes but no run option holds (coordinates, an IMU rate, …)
have theirs in :data:`QUANTITIES`; :func:`limits` gives either, and the command line checks
its flags with them (:data:`tightnav.cli.FLAG_LIMITS`). A few options may also be given
in datasheet units in a configuration file (:data:`ALIASES`, e.g. ``gyro_arw_deg_sqrt_h`` for
``gyro_noise_psd_rad2ps``); the tree itself holds SI values (PSDs, rad, m/s²), except where
the unit in the name says otherwise (``_deg``, ``_ppm``).

Sections are frozen dataclasses; :meth:`Options.with_` returns a copy with changes given as
``name=value`` (a name unique in the tree) or ``{"section.name": value}``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar

from .errors import ConfigError
from .rotation import euler321_to_dcm, mounting_matrix
from .units import (
    accel_bias_psd_m2ps5,
    accel_noise_psd_m2ps3,
    deg_h_to_radps,
    gyro_bias_psd_rad2ps3,
    gyro_noise_psd_rad2ps,
    mg_to_mps2,
)

__all__ = [
    "ALIASES",
    "ALIGNMENTS",
    "ELEVATION_WEIGHTINGS",
    "IMU_FORMATS",
    "DIFFERENTIAL_CHOICES",
    "IONO_CHOICES",
    "METHODS",
    "MODES",
    "OUTPUT_FORMATS",
    "SYSTEMS",
    "TROPO_CHOICES",
    "FilterOptions",
    "GnssOptions",
    "IMU_PRESETS",
    "IMU_TIME_FORMATS",
    "ImuMapping",
    "ImuOptions",
    "InitOptions",
    "IntegrityOptions",
    "NhcOptions",
    "QUANTITIES",
    "RATE_HZ_LIMITS",
    "Options",
    "OutputOptions",
    "RtkOptions",
    "ZuptOptions",
    "check_number",
    "limits",
    "option",
    "preset_mapping",
    "sections",
]

#: GNSS systems by RINEX letter.
SYSTEMS = ("G", "E", "C", "J", "R")
IONO_CHOICES = ("klobuchar", "off", "iono-free")
TROPO_CHOICES = ("saastamoinen", "off")
#: ``[gnss] differential`` of an lc/tc run: none (SPP / pseudoranges), code (DGNSS), phase (RTK)
DIFFERENTIAL_CHOICES = ("none", "code", "phase")
TROPO_MAPPINGS = ("niell", "cosz")
#: What a run computes.
MODES = ("spp", "lc", "tc", "dgps", "rtk")
#: RTK receiver dynamics and frequencies (``[rtk]``).
RTK_DYNAMICS = ("kinematic", "static")
RTK_FREQUENCIES = ("l1", "l1+l2")
#: Robust estimation of the filter (the seed's KF, IAE-KF, M-LS-KF).
METHODS = ("kf", "iae", "mls")
#: Elevation weighting of the GNSS rows
#: (:func:`tightnav.fusion.models.pseudorange.elevation_gain`).
ELEVATION_WEIGHTINGS = ("seed", "sin", "sin2", "equal")
#: How the start attitude is found.
ALIGNMENTS = ("auto", "moving", "static", "given")
#: Solution file formats (``[output] format``, ``--format``): the solution CSV, RTKLIB .pos,
#: NMEA 0183, KML, GeoJSON.
OUTPUT_FORMATS = ("csv", "pos", "nmea", "kml", "geojson")

#: Named IMU file layouts (``[imu] format``; :data:`tightnav.imu.io.IMU_PRESETS` maps the last
#: three onto :class:`tightnav.imu.io.ImuMapping`).
IMU_FORMATS = ("canonical", "kf-gins", "euroc", "vectornav", "xsens")

_DEG = math.pi / 180.0

#: Limits of ``output.rate_hz`` as a number (it may also be "imu" or none); at run time it must
#: not exceed the IMU's rate either (:func:`tightnav.pipeline.run`).
RATE_HZ_LIMITS = {"lo": 1e-4, "hi": 1e4, "lo_open": False, "hi_open": False}


def option(
    default: Any = MISSING,
    *,
    unit: str = "",
    doc: str = "",
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple[str, ...] | None = None,
    items: tuple[str, ...] | None = None,
    item_name: str = "value",
    length: int | None = None,
    optional: bool = False,
    kind: str | None = None,
    default_factory: Callable[[], Any] | None = None,
) -> Any:
    """A declared option: a dataclass field with its metadata (module docstring).

    ``choices``: the allowed strings; ``items``: the allowed strings of a tuple of strings
    (``item_name``: what one is, for messages);
    ``length``: the length of a tuple of numbers; ``optional``: None allowed; ``kind``:
    ``"file"``/``"files"`` (paths, resolved by the configuration reader), ``"bool"``,
    ``"int"``, ``"str"``, ``"any"`` (no check) — otherwise inferred from the default.
    """
    meta = {
        "unit": unit,
        "doc": doc,
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "hi_open": hi_open,
        "choices": choices,
        "items": items,
        "item_name": item_name,
        "length": length,
        "optional": optional,
        "kind": kind,
    }
    if default_factory is not None:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)


_TYPE_NAMES = {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
               list: "a list", tuple: "a list", dict: "a table"}  # fmt: skip


def _type_name(v: Any) -> str:
    return _TYPE_NAMES.get(type(v), type(v).__name__)


def check_number(key: str, v: Any, m: Mapping[str, Any]) -> float:
    """``v`` as a finite float within the limits of the option metadata ``m`` (ConfigError
    naming ``key`` otherwise)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(f"{key}: expected a number, got {_type_name(v)}")
    x = float(v)
    if not math.isfinite(x):
        raise ConfigError(f"{key}: expected a finite number, got {v}")
    lo, hi = m["lo"], m["hi"]
    unit = f" {m['unit']}" if m["unit"] else ""
    if lo is not None and (x <= lo if m["lo_open"] else x < lo):
        if lo == 0.0:
            what = "must be positive" if m["lo_open"] else "must not be negative"
            raise ConfigError(f"{key}: {what}, got {v}")
        if lo > 0.0 and x <= 0.0:  # a positive floor: the sign first
            raise ConfigError(f"{key}: must be positive (>= {lo:g}{unit}), got {v}")
        raise ConfigError(f"{key}: must be {'>' if m['lo_open'] else '>='} {lo}{unit}, got {v}")
    if hi is not None and (x >= hi if m["hi_open"] else x > hi):
        raise ConfigError(f"{key}: must be {'<' if m['hi_open'] else '<='} {hi}{unit}, got {v}")
    return x


def _check_value(key: str, v: Any, m: Mapping[str, Any], default: Any) -> Any:
    """The checked (and normalised) value ``v`` of option ``key`` with metadata ``m``."""
    if v is None:
        if m["optional"] or default is None:
            return None
        raise ConfigError(f"{key}: a value is required")
    kind = m["kind"]
    if kind == "any":
        return v
    if kind == "file":
        if not isinstance(v, str | Path) or not str(v):
            raise ConfigError(f"{key}: expected a file name (string)")
        return Path(v)
    if kind == "files":
        vs = [v] if isinstance(v, str | Path) else v
        if not isinstance(vs, list | tuple) or not all(isinstance(p, str | Path) for p in vs):
            raise ConfigError(f"{key}: expected a file name or a list of file names")
        return tuple(Path(p) for p in vs)
    if m["choices"] is not None:
        if not isinstance(v, str):
            raise ConfigError(f"{key}: expected a string, got {_type_name(v)}")
        if v not in m["choices"]:
            raise ConfigError(f"{key}: {v!r} is not one of {', '.join(m['choices'])}")
        return v
    if m["items"] is not None:
        if not isinstance(v, list | tuple) or not all(isinstance(x, str) for x in v):
            raise ConfigError(f"{key}: expected a list of strings such as {list(m['items'][:2])}")
        for x in v:
            if m["items"] and x not in m["items"]:
                raise ConfigError(
                    f"{key}: unknown {m['item_name']} {x!r} (use {', '.join(m['items'])})"
                )
        return tuple(v)
    if kind == "bool" or isinstance(default, bool):
        if not isinstance(v, bool):
            raise ConfigError(f"{key}: expected true or false, got {_type_name(v)}")
        return v
    if kind == "int" or (isinstance(default, int) and not isinstance(default, bool)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{key}: expected an integer, got {_type_name(v)}")
        check_number(key, v, m)
        return int(v)
    if kind == "str":
        if not isinstance(v, str):
            raise ConfigError(f"{key}: expected a string, got {_type_name(v)}")
        return v
    if m["length"] is not None:
        n = m["length"]
        try:
            vals = list(v)  # type: ignore[call-overload]
        except TypeError:
            vals = None
        if isinstance(v, str) or vals is None or len(vals) != n:
            raise ConfigError(f"{key}: expected a list of {n} numbers")
        return tuple(check_number(key, x, m) for x in vals)
    return check_number(key, v, m)


class _Section:
    """Checks the declared fields of a section dataclass (``SECTION``: its TOML name)."""

    SECTION: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            if not f.metadata:
                continue
            default = f.default if f.default is not MISSING else None
            v = _check_value(f"{self.SECTION}.{f.name}", getattr(self, f.name), f.metadata, default)
            object.__setattr__(self, f.name, v)
        self._check()

    def _check(self) -> None:
        """Checks that involve several fields (per section)."""


@dataclass(frozen=True)
class GnssOptions(_Section):
    """``[gnss]``: the receiver files and which signals and measurements to use (these are
    also the observable options of :mod:`tightnav.gnss.observables`)."""

    SECTION: ClassVar[str] = "gnss"

    systems: tuple[str, ...] = option(
        ("G", "E", "C", "J"), items=SYSTEMS, item_name="system",
        doc="GNSS systems used (RINEX letters)",
    )  # fmt: skip
    elevation_mask_deg: float = option(10.0, unit="deg", lo=-90.0, hi=90.0, hi_open=True,
                                       doc="satellites below are not used")  # fmt: skip
    cn0_mask_dbhz: float = option(
        0.0, unit="dB-Hz", lo=0.0, hi=70.0, doc="signals below are not used (0: off)"
    )
    iono: str = option(
        "klobuchar", choices=IONO_CHOICES,
        doc="ionosphere: broadcast model, none, or the dual-frequency combination",
    )  # fmt: skip
    tropo: str = option("saastamoinen", choices=TROPO_CHOICES, doc="troposphere model")
    tropo_mapping: str = option(
        "niell", choices=TROPO_MAPPINGS, doc="troposphere mapping: Niell or RTKLIB's 1/cos z"
    )
    exclude_sats: tuple[str, ...] = option((), items=(), doc='satellites never used ("G05")')
    #: per system, the pseudorange codes tried in order (``{"G": ("C1C",)}``; missing systems:
    #: :data:`tightnav.gnss.observables.DEFAULT_CODES`)
    codes: dict[str, tuple[str, ...]] = option(default_factory=dict, kind="any")
    #: per system, the second-frequency codes of the ionosphere-free combination
    codes2: dict[str, tuple[str, ...]] = option(default_factory=dict, kind="any")
    obs: Path | None = option(None, kind="file", doc="RINEX observation file")
    nav: tuple[Path, ...] = option((), kind="files", doc="RINEX navigation file(s)")
    solution: Path | None = option(
        None, kind="file",
        doc="lc on the fixes of a solution file (RTKLIB .pos with Q and sigmas, or a solution "
        "CSV) instead of SPP of obs/nav (a configuration file may call it fixes)",
    )  # fmt: skip
    solution_quality: tuple[int, ...] = option(
        (), kind="any",
        doc="use only the solution's epochs of these RTKLIB Q flags (1 fix, 2 float, 3 sbas, "
        "4 dgps, 5 single, 6 ppp; a CSV's modes map onto them); empty: every epoch",
    )  # fmt: skip
    solution_sd_scale: tuple[float, float, float, float, float, float] = option(
        (1.0,) * 6, length=6, lo=0.0, lo_open=True, hi=1e4,
        doc="per Q 1..6: the solution's position sigmas times this …",
    )  # fmt: skip
    solution_sd_floor_m: tuple[float, float, float, float, float, float] = option(
        (0.0,) * 6, unit="m", length=6, lo=0.0, hi=1e4,
        doc="… and then at least this (per Q 1..6); epochs without a Q keep their sigmas",
    )  # fmt: skip
    base_obs: Path | None = option(
        None, kind="file",
        doc="base station RINEX observation file (filter.mode dgps/rtk, or lc/tc with "
        "gnss.differential code/phase)",
    )  # fmt: skip
    differential: str = option(
        "none", choices=DIFFERENTIAL_CHOICES,
        doc="lc/tc against gnss.base_obs: none (SPP fixes / pseudoranges), code (DGNSS), "
        "phase (RTK)",
    )  # fmt: skip
    base_position_llh: tuple[float, float, float] | None = option(
        None, optional=True, length=3, unit="deg, deg, m", lo=-180.0, hi=1e5,
        doc="base antenna latitude, longitude, ellipsoidal height (else the base header's "
        "APPROX POSITION, with a warning)",
    )  # fmt: skip
    base_position_ecef_m: tuple[float, float, float] | None = option(
        None,
        optional=True,
        length=3,
        unit="m",
        lo=-1e8,
        hi=1e8,
        doc="base antenna position, ECEF x, y, z",
    )
    outage_s: float = option(
        0.0, unit="s", lo=0.0, hi=1e6,
        doc="simulated GNSS outages of this length (0: none), to test",
    )  # fmt: skip
    outage_every_s: float = option(
        90.0, unit="s", lo=0.1, hi=1e6, doc="one simulated outage every …"
    )
    outage_first_s: float = option(
        40.0, unit="s", lo=0.0, hi=1e6, doc="first simulated outage this long after the first epoch"
    )

    def outage_mask(self, t_gps_s: Any) -> Any:
        """True for the epochs at ``t_gps_s`` (GPS s) inside a simulated outage: from
        ``outage_first_s`` after the first epoch, ``outage_s`` long, every ``outage_every_s``."""
        import numpy as np

        t = np.asarray(t_gps_s, dtype=np.float64)
        if self.outage_s <= 0.0 or t.size == 0:
            return np.zeros(t.shape, dtype=bool)
        d = t - float(t[0]) - self.outage_first_s
        return (d >= 0.0) & (np.mod(d, self.outage_every_s) < self.outage_s)

    def _check(self) -> None:
        q = self.solution_quality
        if not isinstance(q, list | tuple) or not all(
            isinstance(x, int) and not isinstance(x, bool) and 1 <= x <= 6 for x in q
        ):
            raise ConfigError(
                f"gnss.solution_quality: expected a list of Q flags from 1 to 6, got {q!r}"
            )
        if len(set(q)) != len(q):
            raise ConfigError(f"gnss.solution_quality: a Q flag is given twice in {list(q)}")
        object.__setattr__(self, "solution_quality", tuple(int(x) for x in q))
        if self.solution is None and (
            q or self.solution_sd_scale != (1.0,) * 6 or self.solution_sd_floor_m != (0.0,) * 6
        ):
            raise ConfigError("gnss.solution_quality/_sd_*: only with gnss.solution")
        if not self.systems:
            raise ConfigError('gnss.systems: expected a non-empty list such as ["G", "E"]')
        if self.base_position_llh is not None and self.base_position_ecef_m is not None:
            raise ConfigError(
                "gnss.base_position_llh: give either it or gnss.base_position_ecef_m, not both"
            )
        if self.base_position_llh is not None:
            lat, lon, h = self.base_position_llh
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 360.0 and -1e4 < h < 1e5):
                raise ConfigError(
                    f"gnss.base_position_llh: {list(self.base_position_llh)} is not a latitude "
                    "(°), longitude (°) and height (m)"
                )
        for s in self.exclude_sats:
            if len(s) != 3 or s[0] not in SYSTEMS:
                raise ConfigError(f"gnss.exclude_sats: {s!r} is not a satellite id such as G05")


# --------------------------------------------------------------------------------------------
# [imu.mapping]: the layout of an IMU text file
# --------------------------------------------------------------------------------------------

#: How an [imu.mapping] time column is read.
IMU_TIME_FORMATS = ("gps_tow", "gps_seconds", "unix", "rtklib-tag")

Column = int | str


def _check_column(key: str, v: object) -> None:
    if isinstance(v, bool) or not isinstance(v, int | str):
        raise ConfigError(f"{key}: column {v!r} is not an index or a header name")
    if isinstance(v, int) and v < 0:
        raise ConfigError(f"{key}: column index {v} is negative (indices are 0-based)")
    if isinstance(v, str) and not v.strip():
        raise ConfigError(f"{key}: empty column name")


def _finite(key: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(f"{key}: {v!r} is not a finite number")
    return float(v)


def _triple(key: str, v: object) -> Any:
    """One value or three (x, y, z) as a (3,) array."""
    import numpy as np

    if isinstance(v, list | tuple):
        if len(v) != 3:
            raise ConfigError(f"{key}: give one value or three (x, y, z), got {len(v)}")
        return np.array([_finite(key, x) for x in v])
    return np.full(3, _finite(key, v))


@dataclass
class ImuMapping(_Section):
    """``[imu.mapping]``: how to read an IMU text file that is not in the canonical layout
    (:func:`tightnav.imu.io.read_imu_mapped`; in a run, the table ``[imu.mapping]`` of
    :class:`ImuOptions`, alone or changing a preset ``[imu] format``).

    Each sensor value is ``(raw × scale + offset)`` in the channel's unit, then converted to SI,
    then rotated to FRD body axes with the mounting: ``v_b = C_s_b @ v_s``. With unit
    ``"counts"`` the scale is SI per count (rad/s, m/s² — or rad, m/s for increments) and must be
    given; the offset is then in SI too. Columns are 0-based indices or, with ``header=True``,
    header names (case-insensitive). Messages name ``imu.mapping.<field>``.

    ``time_format``: ``"gps_seconds"`` (GPS seconds since the GPS epoch, or any relative
    scale), ``"gps_tow"`` (time of week: with ``gps_week`` or ``week_column``, else kept as
    seconds of week), ``"unix"`` (UTC seconds since 1970, converted with the package's
    leap-second table), ``"rtklib-tag"`` (the time column is a device tick, raw × time_scale
    in seconds; GPS times come from RTKLIB's ``.tag`` file beside the CSV:
    :func:`tightnav.imu.timetag.read_imu_with_timetag`, which also skips the first line —
    logging may start mid-line; needs ``header = false`` and ``time_offset_s = 0``: a delay is
    the reader's ``time_offset_s``, ``[imu] time_offset_s``). Time: seconds = raw ×
    ``time_scale`` + ``time_offset_s``, applied before the time format is interpreted.
    """

    SECTION: ClassVar[str] = "imu.mapping"

    time: Column = option(0, kind="any", doc="column of the time tag (index or header name)")
    gyro: tuple[Column, Column, Column] = option(
        (1, 2, 3), kind="any", doc="columns of the sensor x, y, z gyro channels"
    )
    accel: tuple[Column, Column, Column] = option(
        (4, 5, 6), kind="any", doc="columns of the sensor x, y, z accelerometer channels"
    )
    temp: Column | None = option(
        None, kind="any", optional=True, doc="temperature column (°C after temp_scale/offset)"
    )
    delimiter: str | None = option(
        None, kind="any", optional=True,
        doc='one character; none or "whitespace": runs of spaces/tabs',
    )  # fmt: skip
    skip_lines: int = option(
        0, kind="int", lo=0, hi=1_000_000, doc="raw lines skipped at the start before anything"
    )
    header: bool = option(False, doc="a header row (after skipped and comment lines) names columns")
    comment: str | None = option(
        "#", kind="any", optional=True,
        doc="comment marker (rest of a line ignored); none (false in a TOML): no comments",
    )  # fmt: skip
    n_columns: int | None = option(
        None, kind="int", lo=1, hi=100_000, optional=True,
        doc="fields per row (default: the header's, else the first row's)",
    )  # fmt: skip
    kind: str = option("rates", choices=("rates", "increments"), doc="rates or increments")
    gyro_unit: str | None = option(
        None, kind="any", optional=True,
        doc="rates rad/s, deg/s, deg/h, counts; increments rad, deg, counts (default SI)",
    )  # fmt: skip
    accel_unit: str | None = option(
        None, kind="any", optional=True,
        doc="rates m/s^2, g (9.80665), mg, counts; increments m/s, counts (default SI)",
    )  # fmt: skip
    gyro_scale: float | tuple[float, float, float] | None = option(
        None, kind="any", optional=True, doc="one value or one per axis (SI per count: counts)"
    )
    gyro_offset: float | tuple[float, float, float] = option(
        0.0, kind="any", doc="one value or one per axis"
    )
    accel_scale: float | tuple[float, float, float] | None = option(
        None, kind="any", optional=True, doc="one value or one per axis (SI per count: counts)"
    )
    accel_offset: float | tuple[float, float, float] = option(
        0.0, kind="any", doc="one value or one per axis"
    )
    temp_scale: float = option(1.0, doc="temperature = raw × temp_scale + temp_offset (°C)")
    temp_offset: float = option(0.0, unit="°C")
    mounting: str | tuple[tuple[float, float, float], ...] | Any = option(
        "FRD", kind="any",
        doc="letters (FLU: sensor x forward, y left, z up) or a 3×3 C_s_b (in a run: "
        "[imu] mounting)",
    )  # fmt: skip
    time_format: str = option(
        "gps_seconds", choices=IMU_TIME_FORMATS, doc="how the time column is read (above)"
    )
    time_scale: float = option(
        1.0, lo=0.0, lo_open=True, hi=1e6, doc="seconds per raw unit (1e-3: milliseconds)"
    )
    time_offset_s: float = option(0.0, unit="s", lo=-1e10, hi=1e10, doc="added to raw × time_scale")
    gps_week: int | None = option(
        None, kind="int", lo=0, hi=9999, optional=True, doc="GPS week for gps_tow"
    )
    week_column: Column | None = option(
        None, kind="any", optional=True, doc="column with the GPS week for gps_tow"
    )
    #: C_s_b computed from ``mounting`` (not an input).
    mounting_C_s_b: Any = field(init=False, repr=False, compare=False)

    def _check(self) -> None:
        from .units import IMU_SI_UNITS, IMU_UNITS, normalise_imu_unit

        S = self.SECTION
        if self.delimiter == "whitespace":
            self.delimiter = None
        if self.comment is not None and (not isinstance(self.comment, str) or not self.comment):
            raise ConfigError(f"{S}.comment: {self.comment!r} is not a non-empty string")
        if self.delimiter is not None and (
            not isinstance(self.delimiter, str)
            or len(self.delimiter) != 1
            or self.delimiter in "\r\n"
            or self.delimiter == self.comment
        ):
            raise ConfigError(
                f"{S}.delimiter: {self.delimiter!r} is not one character (or 'whitespace'), "
                "other than the comment marker"
            )
        if self.time is None:
            raise ConfigError(f"{S}.time: a time column is required")
        for name in ("time", "temp", "week_column"):
            v = getattr(self, name)
            if v is not None:
                _check_column(f"{S}.{name}", v)
        for name in ("gyro", "accel"):
            v = getattr(self, name)
            if not isinstance(v, list | tuple) or len(v) != 3:
                raise ConfigError(f"{S}.{name}: give three columns (x, y, z), got {v!r}")
            for c in v:
                _check_column(f"{S}.{name}", c)
            self.__dict__[name] = tuple(v)
        for sensor in ("gyro", "accel"):
            unit = getattr(self, f"{sensor}_unit")
            if unit is None:
                unit = IMU_SI_UNITS[(self.kind, sensor)]
                self.__dict__[f"{sensor}_unit"] = unit
            table = IMU_UNITS[self.kind][sensor]
            if not isinstance(unit, str) or normalise_imu_unit(unit) not in table:
                raise ConfigError(
                    f"{S}.{sensor}_unit: {unit!r} is not one of {', '.join(table)} for {self.kind}"
                )
            scale = getattr(self, f"{sensor}_scale")
            if scale is None and normalise_imu_unit(unit) == "counts":
                raise ConfigError(
                    f"{S}.{sensor}_scale: needed with {sensor}_unit counts (SI per count)"
                )
            for k in ("scale", "offset"):
                v = getattr(self, f"{sensor}_{k}")
                if isinstance(v, list):
                    v = tuple(v)
                    self.__dict__[f"{sensor}_{k}"] = v
                if v is not None:
                    _triple(f"{S}.{sensor}_{k}", v)
        if self.time_format != "gps_tow" and (
            self.gps_week is not None or self.week_column is not None
        ):
            raise ConfigError(f"{S}.gps_week / week_column: only with time_format = 'gps_tow'")
        if self.gps_week is not None and self.week_column is not None:
            raise ConfigError(f"{S}: give gps_week or week_column, not both")
        if self.time_format == "rtklib-tag":
            if self.header:
                raise ConfigError(f"{S}.header: must be false with time_format = 'rtklib-tag'")
            if self.time_offset_s:
                raise ConfigError(
                    f"{S}.time_offset_s: not with time_format = 'rtklib-tag' (a constant "
                    "added to the device tick changes nothing); give the delay as the "
                    "time-tag reader's time_offset_s ([imu] time_offset_s)"
                )
        if not self.header:
            for name in ("time", "temp", "week_column", "gyro", "accel"):
                v = getattr(self, name)
                vs = v if isinstance(v, tuple) else (v,)
                if any(isinstance(c, str) for c in vs):
                    raise ConfigError(f"{S}.{name}: column names need header = true")
        try:
            C = mounting_matrix(self.mounting)
        except ConfigError as exc:
            raise ConfigError(f"{S}.{exc}") from None
        self.__dict__["mounting_C_s_b"] = C
        if not isinstance(self.mounting, str):
            self.__dict__["mounting"] = tuple(tuple(float(x) for x in r) for r in C)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ImuMapping:
        """Build from a TOML-like table (lists for tuples, ``comment = false`` for none); an
        unknown key or a bad value raises ConfigError naming ``imu.mapping.<key>``."""
        S = cls.SECTION
        if not isinstance(d, Mapping):
            raise ConfigError(f"{S}: expected a table, got {_type_name(d)}")
        known = [f.name for f in fields(cls) if f.init]
        for k in d:
            if k not in known:
                raise ConfigError(f"{S}: unknown key {k!r} (known: {', '.join(known)})")
        kw = dict(d)
        if kw.get("comment") is False:  # TOML has no None: comment = false, no comment marker
            kw["comment"] = None
        if isinstance(kw.get("mounting"), list):
            import numpy as np

            try:
                kw["mounting"] = np.asarray(kw["mounting"], dtype=np.float64)
            except (TypeError, ValueError):
                raise ConfigError(f"{S}.mounting: {kw['mounting']!r} is not a 3x3 matrix") from None
        return cls(**kw)


#: The mapped presets of ``[imu] format``: :class:`ImuMapping` fields of each vendor's CSV
#: layout (a ``[imu.mapping]`` table given with a preset changes single fields). The sensor
#: axes are kept as the file gives them; ``[imu] mounting`` maps them to FRD body axes.
IMU_PRESETS: dict[str, dict[str, Any]] = {
    # EuRoC MAV (ASL, ETH Zürich) imu0/data.csv: "#timestamp [ns],w_RS_S_x [rad s^-1],...,
    # a_RS_S_z [m s^-2]" — Unix time in ns, rates in rad/s, specific force in m/s²
    "euroc": {
        "time": 0, "gyro": (1, 2, 3), "accel": (4, 5, 6), "delimiter": ",", "header": True,
        "comment": None, "time_format": "unix", "time_scale": 1e-9,
    },
    # VectorNav VN-310/VN-300 logs as INSTINCT exports them (the shared VN-310 log): GPS time
    # of week "GpsTow [s]", full week "Time::GpsWeek", uncompensated IMU::UncompGyro/Accel
    "vectornav": {
        "header": True, "delimiter": ",", "time": "GpsTow [s]", "time_format": "gps_tow",
        "week_column": "Time::GpsWeek",
        "gyro": tuple(f"IMU::UncompGyro::{a} [rad/s]" for a in "XYZ"),
        "accel": tuple(f"IMU::UncompAccel::{a} [m/s^2]" for a in "XYZ"),
    },
    # Xsens MT Manager text export: "//" comment lines, a tab-separated header row with
    # PacketCounter, SampleTimeFine (ticks of 100 µs), Acc_X..Z (m/s²), Gyr_X..Z (rad/s)
    "xsens": {
        "header": True, "delimiter": "\t", "comment": "//", "time": "SampleTimeFine",
        "time_scale": 1e-4, "gyro": ("Gyr_X", "Gyr_Y", "Gyr_Z"),
        "accel": ("Acc_X", "Acc_Y", "Acc_Z"),
    },
}  # fmt: skip


def preset_mapping(fmt: str, changes: Mapping[str, Any] | None = None) -> ImuMapping:
    """The :class:`ImuMapping` of preset ``fmt`` (:data:`IMU_PRESETS`), with the fields of
    ``changes`` (a ``[imu.mapping]`` table) replaced."""
    if fmt not in IMU_PRESETS:
        raise ConfigError(
            f"imu.format: {fmt!r} is not a mapped preset (one of {', '.join(IMU_PRESETS)})"
        )
    return ImuMapping.from_dict({**IMU_PRESETS[fmt], **(changes or {})})


@dataclass(frozen=True)
class ImuOptions(_Section):
    """``[imu]``: the IMU file, its mounting and lever arm, and the noise model of the filter
    (PSDs; :data:`ALIASES` gives the datasheet forms of a configuration file)."""

    SECTION: ClassVar[str] = "imu"

    file: Path | None = option(None, kind="file", doc="IMU file (required for lc/tc)")
    calibration: Path | None = option(
        None, kind="file", doc="`tightnav calibrate` output applied to the samples"
    )
    timetag: Path | None = option(
        None, kind="file",
        doc="RTKLIB time-tag file of an IMU text log (ax ay az g, gx gy gz deg/s, tick ms): "
        "the samples' times from the logger's ticks (tightnav.imu.timetag)",
    )  # fmt: skip
    time_offset_s: float = option(
        0.0, unit="s", lo=-10.0, hi=10.0,
        doc="added to the IMU time tags (logging delay) of a time-tagged log",
    )  # fmt: skip
    format: str | None = option(
        None, choices=IMU_FORMATS, optional=True,
        doc="the file's layout (none: the canonical CSV, EuRoC or KF-GINS, recognised)",
    )  # fmt: skip
    #: ``[imu.mapping]``: the layout as :class:`tightnav.imu.io.ImuMapping` fields (time, gyro,
    #: accel, delimiter, header, skip_lines, units, scales/offsets, time_format incl.
    #: "rtklib-tag", time_scale, time_offset_s, gps_week, week_column); with a mapped preset
    #: ``format`` it changes that preset's fields; :attr:`layout` is the checked ImuMapping.
    mapping: Mapping[str, Any] | ImuMapping | None = option(
        None, kind="any", optional=True,
        doc="the file's columns, units and time (the keys of [imu.mapping] below)",
    )  # fmt: skip
    lever_arm_m: tuple[float, float, float] = option(
        (0.0, 0.0, 0.0), unit="m", length=3, lo=-100.0, hi=100.0,
        doc="IMU -> antenna, body FRD (each component within ±100 m: a vehicle, not a survey)",
    )  # fmt: skip
    max_angular_rate_radps: float = option(
        35.0, unit="rad/s", lo=1.0, hi=1000.0,
        doc="the gyros' range: a sample whose angular rate (an increment: over its interval) "
        "exceeds it on any axis is dropped, bridged as a gap and counted (tightnav.imu.io)",
    )  # fmt: skip
    max_specific_force_mps2: float = option(
        160.0, unit="m/s²", lo=10.0, hi=1e4,
        doc="the accelerometers' range, likewise (default about 16 g)",
    )  # fmt: skip
    max_gap_s: float = option(
        60.0, unit="s", lo=0.1, hi=3600.0,
        doc="the IMU data end at the first gap between time tags longer than this (a jump of "
        "the time tags, not an outage a strapdown can bridge); the rest is not used, and said",
    )  # fmt: skip
    gyro_noise_psd_rad2ps: float = option(
        float(gyro_noise_psd_rad2ps(0.3)), unit="rad²/s", lo=0.0, hi=1e-3,
        doc="gyro white noise (ARW²; datasheet form gyro_arw_deg_sqrt_h, default 0.3; at most "
        "1e-3 rad²/s, an ARW of 109 °/√h)",
    )  # fmt: skip
    accel_noise_psd_m2ps3: float = option(
        float(accel_noise_psd_m2ps3(0.1)), unit="m²/s³", lo=0.0, hi=1.0,
        doc="accelerometer white noise (VRW²; datasheet form accel_vrw_mps_sqrt_h, default 0.1; "
        "at most 1 m²/s³, a VRW of 60 m/s/√h)",
    )  # fmt: skip
    gyro_bias_psd_rad2ps3: float = option(
        float(gyro_bias_psd_rad2ps3(10.0, 300.0)), unit="rad²/s³", lo=0.0, hi=1e-6,
        doc="gyro bias random walk (datasheet form gyro_bias_instability_deg_h, default 10)",
    )  # fmt: skip
    accel_bias_psd_m2ps5: float = option(
        float(accel_bias_psd_m2ps5(0.1, 300.0)), unit="m²/s⁵", lo=0.0, hi=1e-2,
        doc="accelerometer bias random walk (datasheet form accel_bias_instability_mg, "
        "default 0.1)",
    )  # fmt: skip
    bias_corr_time_s: float = option(
        300.0, unit="s", lo=1.0, hi=1e6,
        doc="turns a datasheet bias instability into the bias PSD (2σ²/T)",
    )  # fmt: skip
    init_gyro_bias_sd_radps: float = option(
        float(deg_h_to_radps(50.0)), unit="rad/s", lo=1e-10, hi=0.1,
        doc="initial gyro bias sigma (datasheet form gyro_bias_sd_deg_h, default 50)",
    )  # fmt: skip
    init_accel_bias_sd_mps2: float = option(
        float(mg_to_mps2(3.0)), unit="m/s²", lo=1e-7, hi=10.0,
        doc="initial accelerometer bias sigma (datasheet form accel_bias_sd_mg, default 3)",
    )  # fmt: skip
    scale_factors: bool = option(
        False, doc="estimate gyro and accelerometer scale factors (6 more states, as KF-GINS)"
    )
    init_gyro_scale_sd_ppm: float = option(
        1000.0, unit="ppm", lo=1e-3, hi=1e5, doc="initial gyro scale-factor sigma"
    )
    init_accel_scale_sd_ppm: float = option(
        1000.0, unit="ppm", lo=1e-3, hi=1e5,
        doc="initial accelerometer scale-factor sigma",
    )  # fmt: skip
    scale_psd_ppm2ps: float = option(
        10.0, unit="ppm²/s", lo=0.0, hi=1e6, doc="random walk of the scale-factor states"
    )
    mounting: str | tuple[tuple[float, float, float], ...] = option(
        "FRD", kind="any",
        doc="sensor axes in body (vehicle) axes: letters (FRD, FLU, RFU …) or a 3×3 C_s_b",
    )  # fmt: skip
    mounting_rpy_deg: tuple[float, float, float] | None = option(
        None, unit="deg", length=3, lo=-360.0, hi=360.0, optional=True,
        doc="the attitude (roll, pitch, yaw) of the IMU, its axes as mounting names them, in "
        "the vehicle frame: C_s_b = C(rpy) C_mounting",
    )  # fmt: skip

    def _check(self) -> None:
        self._check_layout()
        m = self.mounting
        if not isinstance(m, str):
            try:
                m = tuple(tuple(float(x) for x in row) for row in m)  # type: ignore[union-attr]
            except TypeError:
                raise ConfigError(
                    f"imu.mounting: {m!r} is neither letters nor a 3x3 matrix"
                ) from None
            object.__setattr__(self, "mounting", m)
        try:
            mounting_matrix(m)
        except ConfigError as exc:
            raise ConfigError(f"imu.{exc}") from None

    def _check_layout(self) -> None:
        """The file's layout (:attr:`layout`) from ``format`` and ``mapping``, and the keys of
        a time-tagged log."""
        mp, fmt = self.mapping, self.format
        if mp is not None and not isinstance(mp, Mapping | ImuMapping):
            raise ConfigError(f"imu.mapping: expected a table, got {_type_name(mp)}")
        if (
            isinstance(mp, Mapping)
            and "mounting" in mp
            or (isinstance(mp, ImuMapping) and mp.mounting != "FRD")
        ):
            raise ConfigError(
                "imu.mapping.mounting: give the mounting as imu.mounting (and "
                "imu.mounting_rpy_deg), once for every layout"
            )
        preset = fmt in IMU_PRESETS and isinstance(mp, Mapping)
        if mp is not None and fmt is not None and not preset:
            raise ConfigError(
                f"imu.mapping: not with imu.format = {fmt!r} (a mapping table changes the "
                f"fields of a mapped preset: {', '.join(IMU_PRESETS)})"
            )
        if fmt in IMU_PRESETS:
            layout: ImuMapping | None = preset_mapping(fmt, mp)  # type: ignore[arg-type]
        elif isinstance(mp, ImuMapping):
            layout = mp
        else:
            layout = None if mp is None else ImuMapping.from_dict(mp)
        tagged = layout is not None and layout.time_format == "rtklib-tag"
        if self.timetag is not None and not tagged and fmt is not None:
            raise ConfigError(
                "imu.timetag: a time-tagged log is read with [imu.mapping] time_format = "
                f"'rtklib-tag' (or without imu.format), not as {fmt!r}"
            )
        if self.timetag is not None and layout is not None and not tagged:
            raise ConfigError(
                f"imu.mapping.time_format: {layout.time_format!r}, but imu.timetag is given: "
                "use 'rtklib-tag' (the time column is the device tick)"
            )
        if self.time_offset_s != 0.0 and self.timetag is None and not tagged:
            raise ConfigError(
                "imu.time_offset_s: only for a time-tagged log (imu.timetag, or imu.mapping."
                "time_format = 'rtklib-tag'); shift other files with imu.mapping.time_offset_s"
            )
        object.__setattr__(self, "_layout", layout)

    @property
    def layout(self) -> ImuMapping | None:
        """The :class:`ImuMapping` of the file (``[imu.mapping]``, over a mapped preset
        ``format``); None when it is read by its own reader (canonical, KF-GINS, or
        recognised)."""
        return self.__dict__.get("_layout")

    @property
    def time_tagged(self) -> bool:
        """The file is read with RTKLIB time tags (``timetag`` or ``rtklib-tag``)."""
        m = self.layout
        return self.timetag is not None or (m is not None and m.time_format == "rtklib-tag")

    @property
    def C_s_b(self) -> Any:
        """The sensor-to-body rotation of ``mounting`` and ``mounting_rpy_deg``
        (``v_b = C_s_b v_s``): the letters map the sensor axes to nominal body axes, then
        ``C(rpy)`` — the IMU's attitude (Euler 3-2-1, as a body's in NED) in the vehicle
        frame — rotates them into the vehicle's: ``C_s_b = C(rpy) C_mounting``."""
        C = mounting_matrix(self.mounting)
        if self.mounting_rpy_deg is not None:
            C = euler321_to_dcm(*(math.radians(a) for a in self.mounting_rpy_deg)) @ C
        return C


@dataclass(frozen=True)
class InitOptions(_Section):
    """``[init]``: the start of the filter (alignment and initial uncertainty)."""

    SECTION: ClassVar[str] = "init"

    alignment: str = option(
        "auto", choices=ALIGNMENTS,
        doc="moving (waits for the GNSS course), static (levelling; gyrocompass or unknown "
        "heading), given, or auto (moving when the first epoch moves, else static)",
    )  # fmt: skip
    attitude_deg: tuple[float, float, float] | None = option(
        None, unit="deg", length=3, lo=-360.0, hi=360.0, optional=True,
        doc="roll, pitch, yaw (alignment = given)",
    )  # fmt: skip
    start_tow_s: float | None = option(
        None, unit="s", lo=0.0, hi=604800.0, optional=True, doc="first epoch (time of week)"
    )
    static_s: float = option(
        60.0, unit="s", lo=1.0, hi=3600.0,
        doc="static alignment: at most this much still IMU data around the first epoch",
    )  # fmt: skip
    moving_speed_mps: float = option(
        0.5, unit="m/s", lo=0.05, hi=100.0,
        doc="GNSS horizontal speed from which the heading is the GNSS course",
    )  # fmt: skip
    gyrocompass_max_sd_deg: float = option(
        10.0, unit="deg", lo=0.0, hi=180.0,
        doc="static start: gyrocompass only when its heading sigma (gyro bias / Earth rate) "
        "is below this; else the heading is unknown until the GNSS course gives it",
    )  # fmt: skip
    course_heading_sd_deg: float = option(
        5.0, unit="deg", lo=0.0, lo_open=True, hi=90.0,
        doc="heading sigma when the heading is taken from the GNSS course",
    )  # fmt: skip
    init_att_sd_rad: tuple[float, float, float] = option(
        (_DEG, _DEG, _DEG), unit="rad", length=3, lo=1e-6, hi=math.pi,
        doc="initial roll/pitch/yaw-error sigma",
    )  # fmt: skip
    init_vel_sd_mps: float = option(0.1, unit="m/s", lo=1e-4, hi=1e3, doc="initial velocity sigma")
    init_pos_sd_m: float = option(10.0, unit="m", lo=1e-3, hi=1e6, doc="initial position sigma")

    def __post_init__(self) -> None:
        v = self.init_att_sd_rad
        if isinstance(v, int | float) and not isinstance(v, bool):
            object.__setattr__(self, "init_att_sd_rad", (float(v),) * 3)
        super().__post_init__()

    def _check(self) -> None:
        if self.alignment == "given" and self.attitude_deg is None:
            raise ConfigError('init.attitude_deg: required when init.alignment = "given"')
        if self.alignment != "given" and self.attitude_deg is not None:
            raise ConfigError(
                f'init.attitude_deg: only used with alignment = "given" (alignment is '
                f"{self.alignment!r})"
            )


@dataclass(frozen=True)
class FilterOptions(_Section):
    """``[filter]``: what the run computes and how the filter weighs its measurements."""

    SECTION: ClassVar[str] = "filter"

    mode: str = option(
        "tc", choices=MODES,
        doc="spp, loosely (lc) or tightly (tc) coupled; GNSS only against a base: dgps, rtk",
    )  # fmt: skip
    method: str = option("kf", choices=METHODS, doc="classic KF, IAE-KF or M-LS-KF")
    pseudorange_sd_m: float = option(3.0, unit="m", lo=0.01, hi=1e4,
                                     doc="pseudorange sigma (zenith)")  # fmt: skip
    range_rate_sd_mps: float = option(0.1, unit="m/s", lo=1e-4, hi=1e3,
                                      doc="range-rate (Doppler) sigma (zenith)")  # fmt: skip
    elevation_weighting: str = option(
        "seed", choices=ELEVATION_WEIGHTINGS,
        doc="seed: 1/(2 sin el) below 30° (the design specification's rule); sin: 1/sin² el; "
        "sin2: 1 + 1/sin² el; equal",
    )  # fmt: skip
    cn0_weighting: bool = option(
        False, doc="variance × 10^((cn0_ref − C/N0)/10) where C/N0 < cn0_ref"
    )
    cn0_ref_dbhz: float = option(45.0, unit="dB-Hz", lo=0.0, hi=70.0)
    use_range_rate: bool = option(True, doc="Doppler range rates as measurements")
    iono_residual_sd_factor: float = option(
        0.0, lo=0.0, hi=10.0,
        doc="tc with gnss.iono klobuchar: the broadcast ionosphere's error as a Gauss-Markov "
        "state per satellite, its sigma this fraction of the satellite's Klobuchar delay "
        "(0: off, the error is white noise in the pseudorange sigma)",
    )  # fmt: skip
    iono_residual_tau_s: float = option(
        1800.0, unit="s", lo=1.0, hi=1e6,
        doc="correlation time of the per-satellite ionosphere-error states",
    )  # fmt: skip
    k0: float = option(1.5, lo=0.1, hi=100.0, doc="IGG-III: full weight up to k0")
    k1: float = option(4.0, lo=0.1, hi=1000.0, doc="IGG-III: zero weight beyond k1")
    mls_iterations: int = option(3, lo=1, hi=50, doc="M-LS re-updates at most")
    chi2_gate: float | None = option(
        None, lo=0.1, hi=1e6, optional=True,
        doc="classic KF: reject rows with z²/S above (χ²₁ quantile, e.g. 10.83); none: off",
    )  # fmt: skip
    clock_phase_psd_m2ps: float = option(
        0.01, unit="m²/s", lo=0.0, hi=1e6, doc="receiver clock phase noise (TCXO)"
    )
    clock_freq_psd_m2ps3: float = option(
        0.04, unit="m²/s³", lo=0.0, hi=1e6, doc="receiver clock frequency noise (TCXO)"
    )
    isb_psd_m2ps: float = option(1.0e-4, unit="m²/s", lo=0.0, hi=1e6, doc="inter-system bias noise")
    init_clock_sd_m: float = option(10.0, unit="m", lo=1e-3, hi=1e7)
    init_clock_drift_sd_mps: float = option(0.1, unit="m/s", lo=1e-4, hi=1e5)
    init_isb_sd_m: float = option(10.0, unit="m", lo=1e-3, hi=1e6)
    clock_jump_repair: bool = option(True, doc="repair receiver clock jumps (1 ms steering)")
    clock_jump_threshold_m: float = option(
        1000.0, unit="m", lo=1.0, hi=1e7, doc="a common innovation above is a jump candidate"
    )
    propagation_interval_s: float = option(
        0.1, unit="s", lo=1e-3, hi=10.0, doc="covariance propagation step"
    )
    coning_sculling: bool = option(True, doc="coning/sculling terms in the strapdown")
    smoother: bool = option(False, doc="RTS smoother after the forward pass")

    def _check(self) -> None:
        if self.k1 <= self.k0:
            raise ConfigError(f"filter.k1: must exceed filter.k0 ({self.k1} <= {self.k0})")
        if self.mode == "spp" and self.method != "kf":
            raise ConfigError("filter.method: robust methods need mode lc or tc, not spp")


@dataclass(frozen=True)
class OutputOptions(_Section):
    """``[output]``: what is written."""

    SECTION: ClassVar[str] = "output"

    file: Path = option(Path("solution.csv"), kind="file", doc="solution CSV")
    #: None = every GNSS epoch; a rate (Hz) or "imu" (every IMU sample)
    rate_hz: float | str | None = option(None, optional=True, kind="any", unit="Hz")
    format: tuple[str, ...] = option(
        ("csv",), items=OUTPUT_FORMATS, item_name="format",
        doc="files written, each named as output.file with its suffix (.csv .pos .nmea .kml "
        ".geojson): solution CSV, RTKLIB .pos, NMEA GGA/RMC/GST, KML track, GeoJSON",
    )  # fmt: skip
    pos_coords: str = option(
        "llh", choices=("llh", "xyz"), doc="RTKLIB .pos positions: lat/lon/height or ECEF x/y/z"
    )
    geoid: bool = option(
        False,
        doc="KML and NMEA heights above the EGM96 geoid (needs pyproj and its EGM96 grid); "
        "false: KML clamped to the ground, NMEA ellipsoidal",
    )
    plots: bool = option(False, doc="PNGs (trajectory, satellites, innovations, errors)")
    point: str = option(
        "imu", choices=("imu", "antenna"),
        doc="lc/tc: the position written is the IMU's or the antenna's (IMU + C_b_e lever arm; "
        "velocity and sigmas stay the IMU's); compare it with a truth of the same point",
    )  # fmt: skip
    truth: Path | None = option(
        None, kind="file", doc="reference (solution CSV, .pos, Spirent PVA): error table"
    )
    truth_quality: tuple[int, ...] = option(
        (), kind="any",
        doc="use only the truth's epochs of these RTKLIB Q flags (e.g. [1]: fixed); empty: all",
    )  # fmt: skip

    def _check(self) -> None:
        if not self.format:
            raise ConfigError('output.format: give at least one format, e.g. ["csv"]')
        if len(set(self.format)) != len(self.format):
            raise ConfigError(f"output.format: a format is listed twice: {list(self.format)}")
        q = self.truth_quality
        if not isinstance(q, list | tuple) or not all(
            isinstance(x, int) and not isinstance(x, bool) and 1 <= x <= 6 for x in q
        ):
            raise ConfigError(f"output.truth_quality: expected Q flags from 1 to 6, got {q!r}")
        object.__setattr__(self, "truth_quality", tuple(q))
        if q and self.truth is None:
            raise ConfigError("output.truth_quality: only with output.truth")
        r = self.rate_hz
        if r is None or r == "imu":
            return
        if isinstance(r, str):
            raise ConfigError(f'output.rate_hz: expected a number (Hz) or "imu", got {r!r}')
        meta = {f.name: f.metadata for f in fields(self)}["rate_hz"]
        x = check_number("output.rate_hz", r, {**meta, **RATE_HZ_LIMITS})
        object.__setattr__(self, "rate_hz", x)


@dataclass(frozen=True)
class ZuptOptions(_Section):
    """``[zupt]``: zero-velocity (ZUPT) and zero-angular-rate (ZARU) updates whenever the IMU
    is detected still (:mod:`tightnav.fusion.models.zupt`)."""

    SECTION: ClassVar[str] = "zupt"

    enabled: bool = option(False, doc="ZUPT/ZARU updates while the IMU is still")
    rate_hz: float = option(5.0, unit="Hz", lo=0.01, hi=100.0, doc="candidate update rate")
    velocity_sd_mps: float = option(
        0.02, unit="m/s", lo=1e-5, hi=10.0, doc="zero-velocity sigma per axis"
    )
    zaru: bool = option(True, doc="also the zero angular rate (gyro biases)")
    angular_rate_sd_radps: float = option(
        2e-4, unit="rad/s", lo=1e-8, hi=1.0,
        doc="zero-rate sigma floor (the window mean's standard error is added)",
    )  # fmt: skip
    max_speed_mps: float = option(
        1.0, unit="m/s", lo=1e-3, hi=100.0,
        doc="no ZUPT while the filter's own speed is above this (an IMU cannot tell constant "
        "velocity from rest)",
    )  # fmt: skip
    # the still detector (tightnav.ins.still): thresholds for a window of window_s
    window_s: float = option(
        1.0, unit="s", lo=0.05, hi=10.0,
        doc="still-detector window ending at the update (the force change needs two)",
    )  # fmt: skip
    gyro_mean_max_radps: float = option(
        math.radians(1.0), unit="rad/s", lo=1e-7, hi=1.0,
        doc="largest norm of the window's mean angular rate (above MEMS gyro biases)",
    )  # fmt: skip
    angle_wander_max_rad: float = option(
        math.radians(0.1), unit="rad", lo=1e-7, hi=1.0,
        doc="largest RMS attitude excursion from a constant rate",
    )  # fmt: skip
    vel_wander_max_mps: float = option(
        0.01, unit="m/s", lo=1e-6, hi=10.0,
        doc="largest RMS velocity excursion from a constant specific force",
    )  # fmt: skip
    f_change_max_mps2: float = option(
        0.05, unit="m/s²", lo=1e-5, hi=1e4,
        doc="largest change of the mean specific force from the previous window",
    )  # fmt: skip
    gnss_speed_max_mps: float = option(
        0.3, unit="m/s", lo=1e-3, hi=100.0, doc="with a GNSS speed: the largest still"
    )
    noise_factor: float = option(
        3.0, lo=0.1, hi=1000.0, doc="thresholds at least this × the sensor noise's RMS"
    )
    min_coverage: float = option(
        0.9, lo=0.0, lo_open=True, hi=1.0, doc="share of each window the samples must cover"
    )


@dataclass(frozen=True)
class NhcOptions(_Section):
    """``[nhc]``: non-holonomic constraint of a wheeled vehicle — no sideways and no vertical
    velocity in the vehicle frame (:mod:`tightnav.fusion.models.nhc`)."""

    SECTION: ClassVar[str] = "nhc"

    enabled: bool = option(False, doc="NHC updates (vehicles only, not pedestrians)")
    rate_hz: float = option(2.0, unit="Hz", lo=0.01, hi=100.0, doc="update rate")
    lateral_sd_mps: float = option(
        0.1, unit="m/s", lo=1e-4, hi=100.0, doc="sideways-velocity sigma"
    )
    vertical_sd_mps: float = option(
        0.1, unit="m/s", lo=1e-4, hi=100.0, doc="vertical-velocity sigma"
    )
    misalignment_rpy_deg: tuple[float, float, float] = option(
        (0.0, 0.0, 0.0), unit="deg", length=3, lo=-180.0, hi=180.0,
        doc="the attitude (roll, pitch, yaw) of the IMU body frame in the vehicle frame",
    )  # fmt: skip
    point_m: tuple[float, float, float] = option(
        (0.0, 0.0, 0.0), unit="m", length=3, lo=-100.0, hi=100.0,
        doc="IMU -> the point without side slip (rear axle centre), body FRD",
    )  # fmt: skip
    min_speed_mps: float = option(
        0.5, unit="m/s", lo=0.0, hi=100.0, doc="no NHC update below this speed"
    )


@dataclass(frozen=True)
class IntegrityOptions(_Section):
    """``[integrity]``: divergence detection and reset from the GNSS fix
    (:mod:`tightnav.fusion.integrity`)."""

    SECTION: ClassVar[str] = "integrity"

    enabled: bool = option(True, doc="detect divergence and reset the filter from the GNSS fix")
    max_speed_mps: float = option(
        150.0, unit="m/s", lo=1.0, hi=1e4, doc="a faster filter has diverged"
    )
    max_accel_mps2: float = option(
        50.0, unit="m/s²", lo=0.1, hi=1e4,
        doc="a larger velocity change between recorded epochs means divergence",
    )  # fmt: skip
    max_nis: float = option(
        100.0, lo=1.0, hi=1e8,
        doc="mean squared standardised pseudorange/position innovation over the window",
    )  # fmt: skip
    window_epochs: int = option(10, lo=2, hi=10000, doc="epochs of that mean")
    starved_share: float = option(
        0.5, lo=0.0, lo_open=True, hi=1.0,
        doc="IAE/M-LS: when they reject more than this share of an epoch's rows, the prior "
        "is inflated to the innovations and the epoch updated with the KF gate instead",
    )  # fmt: skip


@dataclass(frozen=True)
class RtkOptions(_Section):
    """``[rtk]``: the differential GNSS-only filter (``filter.mode = "dgps"`` or ``"rtk"``)
    and TC against a base (``filter.mode = "tc"`` with ``gnss.differential``):
    double-differenced code, Doppler and carrier phase, ambiguity resolution."""

    SECTION: ClassVar[str] = "rtk"

    dynamics: str = option(
        "kinematic", choices=RTK_DYNAMICS,
        doc="kinematic: position and velocity states with white-noise acceleration; static: "
        "one position",
    )  # fmt: skip
    frequencies: str = option(
        "l1", choices=RTK_FREQUENCIES,
        doc="carrier phases used: l1, or l1+l2 (the second frequency of gnss.codes2: GPS L2 "
        "or L5, Galileo E5a or E5b, BeiDou B2I or B3I)",
    )  # fmt: skip
    min_ratio: float = option(
        3.0, lo=1.0, hi=1e3, doc="ratio test: fix when second-best / best ≥ this"
    )
    phase_sd_m: float = option(
        0.003, unit="m", lo=0.0, lo_open=True, hi=1.0, doc="carrier-phase sigma (zenith)"
    )
    code_sd_m: float = option(
        0.3, unit="m", lo=0.0, lo_open=True, hi=1e3, doc="pseudorange sigma (zenith)"
    )
    doppler_sd_mps: float = option(
        0.05, unit="m/s", lo=0.0, lo_open=True, hi=1e2, doc="range-rate (Doppler) sigma (zenith)"
    )
    accel_psd_m2ps3: float = option(
        3.0, unit="m²/s³", lo=0.0, lo_open=True, hi=1e4,
        doc="kinematic: white-noise acceleration PSD of the rover",
    )  # fmt: skip
    init_amb_sd_m: float = option(
        30.0,
        unit="m",
        lo=0.0,
        lo_open=True,
        hi=1e4,
        doc="sigma of a new ambiguity (from the code)",
    )
    doppler_slip_cyc: float = option(
        2.0, unit="cycles", lo=0.0, hi=1e4,
        doc="cycle slip when the phase change departs from the integrated Doppler by more "
        "(0: off)",
    )  # fmt: skip
    gf_slip_m: float = option(
        0.05, unit="m", lo=0.0, hi=10.0,
        doc="l1+l2: cycle slip when the geometry-free phase jumps by more between epochs "
        "(0: off)",
    )  # fmt: skip
    max_gap_s: float = option(
        60.0, unit="s", lo=0.0, lo_open=True, hi=86400.0,
        doc="a phase gap longer than this restarts its ambiguity (a gap of the rover: the "
        "filter); keep it above the data interval",
    )  # fmt: skip
    max_age_s: float = option(
        30.0, unit="s", lo=0.0, hi=86400.0, doc="base data older than this are not used"
    )
    phase_gate: float = option(
        25.0, lo=1.0, hi=1e6,
        doc="the worst phase row whose squared standardised post-fit residual exceeds this "
        "restarts its ambiguity",
    )  # fmt: skip
    ins_slip_gate: float = option(
        25.0, lo=0.0, hi=1e6,
        doc="TC-RTK (filter.mode tc, gnss.differential phase): the worst phase whose squared "
        "standardised innovation against the INS prediction exceeds this restarts its "
        "ambiguity (0: off)",
    )  # fmt: skip
    partial_ar: bool = option(
        True, doc="when the ratio test fails, retry without the lowest satellites"
    )
    fix_and_hold: bool = option(
        False, doc="apply each fix to the float filter (faster re-fix, a wrong fix persists)"
    )
    min_fix: int = option(
        4, lo=1, hi=100, doc="fewest double-differenced ambiguities fixed at once"
    )
    ar_min_lock_epochs: int = option(
        1, lo=1, hi=10000, doc="an ambiguity takes part in the fix after this many epochs"
    )
    wide_lane: bool = option(
        True, doc="l1+l2: fix the wide-lane (L1 − L2) double differences first, then L1 given "
        "them; the joint search on all ambiguities where that fails",
    )  # fmt: skip


_SECTIONS: dict[str, type[_Section]] = {
    "gnss": GnssOptions,
    "imu": ImuOptions,
    "init": InitOptions,
    "filter": FilterOptions,
    "zupt": ZuptOptions,
    "nhc": NhcOptions,
    "integrity": IntegrityOptions,
    "output": OutputOptions,
    "rtk": RtkOptions,
}


@dataclass(frozen=True)
class Options:
    """The whole options tree (module docstring). ``path``: the configuration file it was
    read from (relative paths in it are relative to its folder), None when built in code."""

    gnss: GnssOptions = field(default_factory=GnssOptions)
    imu: ImuOptions = field(default_factory=ImuOptions)
    init: InitOptions = field(default_factory=InitOptions)
    filter: FilterOptions = field(default_factory=FilterOptions)
    zupt: ZuptOptions = field(default_factory=ZuptOptions)
    nhc: NhcOptions = field(default_factory=NhcOptions)
    integrity: IntegrityOptions = field(default_factory=IntegrityOptions)
    output: OutputOptions = field(default_factory=OutputOptions)
    rtk: RtkOptions = field(default_factory=RtkOptions)
    path: Path | None = None

    def __post_init__(self) -> None:
        if self.output.rate_hz == "imu" and self.filter.mode in ("spp", "dgps", "rtk"):
            raise ConfigError('output.rate_hz: "imu" needs filter.mode = "lc" or "tc"')

    # -- convenience views ----------------------------------------------------------------------

    @property
    def systems(self) -> tuple[str, ...]:
        """The GNSS systems used (``gnss.systems``)."""
        return self.gnss.systems

    @property
    def lever_arm(self) -> Any:
        """Lever arm IMU → antenna, body FRD (m), as a NumPy array."""
        import numpy as np

        return np.array(self.imu.lever_arm_m, dtype=np.float64)

    def input_files(self) -> dict[str, tuple[Path, ...]]:
        """Every file a run of these options reads: ``section.key`` -> its paths for each
        file option that is set (all but ``output.file``, the output), and ``config`` -> the
        configuration file when there is one."""
        out: dict[str, tuple[Path, ...]] = {}
        if self.path is not None:
            out["config"] = (self.path,)
        for sec in _SECTIONS:
            section = getattr(self, sec)
            for f in fields(section):
                key = f"{sec}.{f.name}"
                v = getattr(section, f.name)
                if f.metadata.get("kind") not in ("file", "files") or v is None:
                    continue
                if key != "output.file":
                    out[key] = (v,) if isinstance(v, Path) else tuple(v)
        return out

    # -- changes ---------------------------------------------------------------------------------

    def with_(self, changes: Mapping[str, Any] | None = None, /, **kw: Any) -> Options:
        """A copy with options changed: ``name=value`` for a name that is unique in the tree
        (``method="iae"``), or ``{"section.name": value}``; checked as when built."""
        per: dict[str, dict[str, Any]] = {}
        for key, v in {**(changes or {}), **kw}.items():
            sec, name = _resolve(key)
            per.setdefault(sec, {})[name] = v
        return replace(self, **{s: replace(getattr(self, s), **c) for s, c in per.items()})


def _resolve(key: str) -> tuple[str, str]:
    """``(section, name)`` of an option given as ``section.name`` or a unique ``name``."""
    if "." in key:
        sec, name = key.split(".", 1)
        if sec not in _SECTIONS or name not in {f.name for f in fields(_SECTIONS[sec])}:
            raise ConfigError(f"{key}: no such option")
        return sec, name
    found = [s for s, cls in _SECTIONS.items() if key in {f.name for f in fields(cls)}]
    if not found:
        raise ConfigError(f"{key}: no such option")
    if len(found) > 1:
        raise ConfigError(f"{key}: in several sections ({', '.join(found)}): give section.{key}")
    return found[0], key


def _corr_time(t: Mapping[str, Any]) -> float:
    return float(t.get("bias_corr_time_s", ImuOptions.bias_corr_time_s))


#: Configuration-file aliases: ``(section, key) -> (option, conversion(value, section table))``
#: — a datasheet form of an option (not both forms of one option in one file).
ALIASES: dict[tuple[str, str], tuple[str, Callable[[float, Mapping[str, Any]], float]]] = {
    ("imu", "gyro_arw_deg_sqrt_h"): (
        "gyro_noise_psd_rad2ps",
        lambda v, t: float(gyro_noise_psd_rad2ps(v)),
    ),
    ("imu", "accel_vrw_mps_sqrt_h"): (
        "accel_noise_psd_m2ps3",
        lambda v, t: float(accel_noise_psd_m2ps3(v)),
    ),
    ("imu", "gyro_bias_instability_deg_h"): (
        "gyro_bias_psd_rad2ps3",
        lambda v, t: float(gyro_bias_psd_rad2ps3(v, _corr_time(t))),
    ),
    ("imu", "accel_bias_instability_mg"): (
        "accel_bias_psd_m2ps5",
        lambda v, t: float(accel_bias_psd_m2ps5(v, _corr_time(t))),
    ),
    ("imu", "gyro_bias_sd_deg_h"): (
        "init_gyro_bias_sd_radps",
        lambda v, t: float(deg_h_to_radps(v)),
    ),
    ("imu", "accel_bias_sd_mg"): ("init_accel_bias_sd_mps2", lambda v, t: float(mg_to_mps2(v))),
    ("init", "attitude_sd_deg"): (
        "init_att_sd_rad",
        lambda v, t: tuple(x * _DEG for x in (v if isinstance(v, list | tuple) else [v] * 3)),
    ),
}


def _limits(lo: float, hi: float, unit: str, doc: str) -> dict[str, Any]:
    return {**option(lo=lo, hi=hi, unit=unit, doc=doc).metadata}


#: Limits of the quantities the command line takes that are not options of a run (in the form
#: of an option's metadata, checked with :func:`check_number`): coordinates, an IMU rate, …
QUANTITIES: dict[str, dict[str, Any]] = {
    "lat_deg": _limits(-90.0, 90.0, "deg", "geodetic latitude"),
    "lon_deg": _limits(-360.0, 360.0, "deg", "longitude"),
    "height_m": _limits(-1e4, 1e5, "m", "ellipsoidal height: deep sea floor to 100 km"),
    "ecef_m": _limits(-1e8, 1e8, "m", "an ECEF coordinate (the height is checked as well)"),
    "speed_mps": _limits(-1e4, 1e4, "m/s", "a velocity component"),
    "attitude_deg": _limits(-360.0, 360.0, "deg", "an Euler angle"),
    "tow_s": _limits(0.0, 604800.0, "s", "GPS time of week"),
    "imu_rate_hz": _limits(0.1, 1e5, "Hz", "an IMU's sample rate"),
    "out_rate_hz": _limits(0.0, 1e4, "Hz", "an output rate (0: every IMU sample)"),
    "gravity_mps2": _limits(9.0, 10.5, "m/s²", "local gravity"),
    "static_period_s": _limits(1.0, 1e5, "s", "a static period of a calibration"),
    "raw": _limits(-1e12, 1e12, "", "a value in raw sensor units (counts)"),
    "sim_rate_hz": _limits(0.01, 1e4, "Hz", "a rate of the simulator (nodes, IMU, GNSS, truth)"),
    "sim_duration_s": _limits(0.0, 604800.0, "s", "a simulated trajectory: at most a week"),
}


def limits(name: str) -> Mapping[str, Any]:
    """The limits (option metadata) of ``name``: an option ``section.key`` of the tree, or a
    quantity of :data:`QUANTITIES`."""
    if name in QUANTITIES:
        return QUANTITIES[name]
    sec, key = _resolve(name)
    return {f.name: f.metadata for f in fields(_SECTIONS[sec])}[key]


def sections() -> dict[str, type[_Section]]:
    """The section classes by TOML name."""
    return dict(_SECTIONS)
