"""Navigation solution tables: the :class:`Solution` struct, the solution CSV, RTKLIB .pos and
the Spirent PVA truth file.

The **solution CSV** is the contract every tightnav command writes and :mod:`tightnav.evaluate`
reads (DESIGN.md, "Solution CSV"):

- optional provenance lines first, each ``# key: value`` (tightnav version, command, input file
  names with their SHA-256); every line starting with ``#`` is skipped by the reader;
- a header row starting exactly with
  ``gps_week,gps_tow_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,lat_deg,lon_deg,height_m,num_sats,mode``,
  then ``roll_deg,pitch_deg,yaw_deg`` where attitude exists, then the sigmas that are known
  (``sd_e_m,sd_n_m,sd_u_m``, ``sd_ve_mps,sd_vn_mps,sd_vu_mps``,
  ``sd_roll_deg,sd_pitch_deg,sd_yaw_deg``), then extra columns with unit-suffixed names
  (``clock_m``, ``clock_drift_mps``, ``pdop``, ``status`` …);
- one row per epoch. An unknown value (NaN) is an empty field; ``num_sats`` −1 means unknown.

Printed precision: time of week 3 decimals (6 or 9 where the tags need it), ECEF position and
height 4 decimals (0.1 mm), latitude/longitude 9 decimals (0.1 mm), velocity 5 decimals,
angles 6 decimals of a degree, sigmas 4 (m), 5 (m/s) or 6 (deg) decimals, IMU biases 4
decimals of deg/h (gyro, ``_deg_h``) and mg (accelerometer, ``_mg``).

The reader takes columns by name in any order; it needs ``gps_tow_s`` (with ``gps_week`` as a
column or as a ``# gps_week: N`` provenance line) and either ``x_m,y_m,z_m`` or
``lat_deg,lon_deg,height_m``.

Inside, everything is SI and radians: ``r_eb_e`` (m, ECEF), ``v_eb_e`` (m/s, ECEF),
``rpy_rad`` = roll, pitch, yaw (Euler 3-2-1 angles of the body frame FRD with respect to local
NED, rad).
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

from ..errors import InputFileError
from ..frames import C_e_enu, ecef_to_geodetic, geodetic_to_ecef
from ..time import SECONDS_PER_WEEK, calendar_to_gps_seconds, leap_seconds_at_utc

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "RTK_COLUMNS",
    "SOLUTION_CSV_BASE_COLUMNS",
    "Solution",
    "SolutionCsvWriter",
    "make_provenance",
    "read_rtklib_pos",
    "read_solution_csv",
    "read_solution",
    "read_spirent_pva",
    "read_truth",
    "rtklib_q",
    "write_rtklib_pos",
    "solution_quality",
    "write_solution_csv",
]

#: The columns every solution CSV starts with, in this order.
SOLUTION_CSV_BASE_COLUMNS: tuple[str, ...] = (
    "gps_week",
    "gps_tow_s",
    "x_m",
    "y_m",
    "z_m",
    "vx_mps",
    "vy_mps",
    "vz_mps",
    "lat_deg",
    "lon_deg",
    "height_m",
    "num_sats",
    "mode",
)
_ATT_COLUMNS = ("roll_deg", "pitch_deg", "yaw_deg")
_SD_POS_COLUMNS = ("sd_e_m", "sd_n_m", "sd_u_m")
_SD_VEL_COLUMNS = ("sd_ve_mps", "sd_vn_mps", "sd_vu_mps")
_SD_ATT_COLUMNS = ("sd_roll_deg", "sd_pitch_deg", "sd_yaw_deg")
_STANDARD_COLUMNS = frozenset(
    SOLUTION_CSV_BASE_COLUMNS + _ATT_COLUMNS + _SD_POS_COLUMNS + _SD_VEL_COLUMNS + _SD_ATT_COLUMNS
)
#: Extra columns of a differential (DGNSS/RTK) solution: the ratio-test statistic of the
#: ambiguity search (second-best / best squared norm; empty where no search was made), the
#: number of double-differenced ambiguities fixed, and the age of the base data (s).
RTK_COLUMNS: tuple[str, ...] = ("ratio", "num_fixed", "age_s")
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

# RTKLIB solution quality flag Q -> mode string
RTKLIB_Q_MODES: dict[int, str] = {
    1: "rtk-fix",
    2: "rtk-float",
    3: "sbas",
    4: "dgps",
    5: "spp",
    6: "ppp",
    7: "ins",  # RTKLIB's dead reckoning
}
#: Our modes -> RTKLIB Q (the inverse of :data:`RTKLIB_Q_MODES`, plus the filter's modes:
#: code-based ``tc``/``lc`` are single-point quality, rows between updates dead reckoning).
_MODE_RTKLIB_Q: dict[str, int] = {
    **{m: q for q, m in RTKLIB_Q_MODES.items()},
    "tc": 5,
    "lc": 5,
    "predicted": 7,
}


def _as_float_array(a: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"Solution.{name}: shape {arr.shape}, expected {shape}")
    return arr


@dataclass
class Solution:
    """A navigation solution (or truth) table with ``n`` epochs, as a struct of arrays.

    Attributes:
        gps_week: GPS week of each epoch (int64, (n,)), full week number (no 1024 roll-over).
        gps_tow_s: GPS time of week (s, float64, (n,)).
        r_eb_e: ECEF position (m, (n, 3)); NaN where an epoch has no position.
        v_eb_e: ECEF velocity (m/s, (n, 3)); NaN where unknown. Default: all NaN.
        num_sats: satellites used (int64, (n,)); −1 = unknown. Default: all −1.
        mode: what produced each row (str, (n,)): ``spp``, ``lc``, ``tc``, ``ins`` (coasting),
            ``truth``, ``rtk-fix`` … Default: all ``""``.
        rpy_rad: roll, pitch, yaw (rad, (n, 3)), Euler 3-2-1 of body FRD w.r.t. local NED, or
            None when no attitude is known.
        sd_enu_m: 1-σ position uncertainty east/north/up (m, (n, 3)) or None.
        sd_v_enu_mps: 1-σ velocity uncertainty east/north/up (m/s, (n, 3)) or None.
        sd_rpy_rad: 1-σ attitude uncertainty roll/pitch/yaw (rad, (n, 3)) or None.
        extra: further per-epoch columns by their CSV name with unit suffix (e.g. ``clock_m``,
            ``clock_drift_mps``, ``pdop``, ``status``), each of length n (float, int or str).
        meta: provenance / header information (``# key: value`` lines of a CSV, RTKLIB header
            items …).
    """

    gps_week: np.ndarray
    gps_tow_s: np.ndarray
    r_eb_e: np.ndarray
    v_eb_e: np.ndarray | None = None
    num_sats: np.ndarray | None = None
    mode: np.ndarray | Sequence[str] | str | None = None
    rpy_rad: np.ndarray | None = None
    sd_enu_m: np.ndarray | None = None
    sd_v_enu_mps: np.ndarray | None = None
    sd_rpy_rad: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        tow = np.atleast_1d(np.asarray(self.gps_tow_s, dtype=np.float64))
        n = tow.shape[0]
        if tow.ndim != 1:
            raise ValueError("Solution.gps_tow_s must be one-dimensional")
        self.gps_tow_s = tow
        week = np.asarray(self.gps_week)
        if week.ndim == 0:
            week = np.full(n, int(week), dtype=np.int64)
        self.gps_week = week.astype(np.int64)
        if self.gps_week.shape != (n,):
            raise ValueError(f"Solution.gps_week: shape {self.gps_week.shape}, expected ({n},)")
        self.r_eb_e = _as_float_array(self.r_eb_e, (n, 3), "r_eb_e")
        if self.v_eb_e is None:
            self.v_eb_e = np.full((n, 3), np.nan)
        else:
            self.v_eb_e = _as_float_array(self.v_eb_e, (n, 3), "v_eb_e")
        if self.num_sats is None:
            self.num_sats = np.full(n, -1, dtype=np.int64)
        else:
            ns = np.asarray(self.num_sats)
            if ns.ndim == 0:
                ns = np.full(n, int(ns))
            self.num_sats = ns.astype(np.int64)
            if self.num_sats.shape != (n,):
                raise ValueError(f"Solution.num_sats: shape {self.num_sats.shape}, expected ({n},)")
        if self.mode is None:
            self.mode = np.full(n, "", dtype="<U1")
        elif isinstance(self.mode, str):
            self.mode = np.full(n, self.mode)
        else:
            self.mode = np.asarray(self.mode, dtype=str)
            if self.mode.shape != (n,):
                raise ValueError(f"Solution.mode: shape {self.mode.shape}, expected ({n},)")
        for name in ("rpy_rad", "sd_enu_m", "sd_v_enu_mps", "sd_rpy_rad"):
            val = getattr(self, name)
            if val is not None:
                setattr(self, name, _as_float_array(val, (n, 3), name))
        extra: dict[str, np.ndarray] = {}
        for key, val in self.extra.items():
            arr = np.asarray(val)
            if arr.shape != (n,):
                raise ValueError(f"Solution.extra[{key!r}]: shape {arr.shape}, expected ({n},)")
            extra[key] = arr
        self.extra = extra
        self.meta = dict(self.meta)

    # --- construction helpers ------------------------------------------------------------
    @classmethod
    def from_t_gps_s(cls, t_gps_s: np.ndarray, r_eb_e: np.ndarray, **kwargs: object) -> Solution:
        """Build a Solution from times in seconds since the GPS epoch (s) instead of week/TOW.

        Other keyword arguments as for the constructor.
        """
        t = np.atleast_1d(np.asarray(t_gps_s, dtype=np.float64))
        week = np.floor(t / SECONDS_PER_WEEK)
        tow = t - week * SECONDS_PER_WEEK
        return cls(gps_week=week.astype(np.int64), gps_tow_s=tow, r_eb_e=r_eb_e, **kwargs)

    @classmethod
    def empty(cls) -> Solution:
        """A solution with no epochs."""
        return cls(np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)))

    # --- derived quantities ---------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.gps_tow_s.shape[0])

    @property
    def t_gps_s(self) -> np.ndarray:
        """Epoch times as seconds since the GPS epoch 1980-01-06 (s, (n,))."""
        return self.gps_week.astype(np.float64) * SECONDS_PER_WEEK + self.gps_tow_s

    def geodetic(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Latitude L_b (rad), longitude lambda_b (rad), ellipsoidal height h_b (m), each (n,)."""
        if len(self) == 0:
            z = np.zeros(0)
            return z, z.copy(), z.copy()
        L, lam, h = ecef_to_geodetic(self.r_eb_e)
        return np.atleast_1d(L), np.atleast_1d(lam), np.atleast_1d(h)

    @property
    def lat_rad(self) -> np.ndarray:
        """Geodetic latitude (rad, (n,))."""
        return self.geodetic()[0]

    @property
    def lon_rad(self) -> np.ndarray:
        """Longitude (rad, (n,))."""
        return self.geodetic()[1]

    @property
    def height_m(self) -> np.ndarray:
        """Ellipsoidal height (m, (n,))."""
        return self.geodetic()[2]

    @property
    def has_velocity(self) -> bool:
        """True when at least one epoch has a finite velocity."""
        return bool(np.isfinite(self.v_eb_e).all(axis=1).any())

    def subset(self, index: np.ndarray | slice) -> Solution:
        """The rows selected by a boolean mask, an index array or a slice (a new Solution)."""

        def pick(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[index]

        return Solution(
            gps_week=self.gps_week[index],
            gps_tow_s=self.gps_tow_s[index],
            r_eb_e=self.r_eb_e[index],
            v_eb_e=self.v_eb_e[index],
            num_sats=self.num_sats[index],
            mode=self.mode[index],
            rpy_rad=pick(self.rpy_rad),
            sd_enu_m=pick(self.sd_enu_m),
            sd_v_enu_mps=pick(self.sd_v_enu_mps),
            sd_rpy_rad=pick(self.sd_rpy_rad),
            extra={k: v[index] for k, v in self.extra.items()},
            meta=dict(self.meta),
        )

    def sorted_by_time(self) -> Solution:
        """The same rows in increasing time order (stable)."""
        order = np.argsort(self.t_gps_s, kind="stable")
        return self.subset(order)

    def columns(self) -> dict[str, np.ndarray]:
        """The rows as the solution CSV's columns, in its order and units (module docstring):
        name -> array of length n (NaN / −1 where unknown)."""
        lat, lon, h = self.geodetic()
        out: dict[str, np.ndarray] = {
            "gps_week": self.gps_week,
            "gps_tow_s": self.gps_tow_s,
            "x_m": self.r_eb_e[:, 0],
            "y_m": self.r_eb_e[:, 1],
            "z_m": self.r_eb_e[:, 2],
            "vx_mps": self.v_eb_e[:, 0],
            "vy_mps": self.v_eb_e[:, 1],
            "vz_mps": self.v_eb_e[:, 2],
            "lat_deg": np.degrees(lat),
            "lon_deg": np.degrees(lon),
            "height_m": h,
            "num_sats": self.num_sats,
            "mode": np.asarray(self.mode),
        }
        for names, arr, is_angle in _column_groups(self):
            vals = np.degrees(arr) if is_angle else arr
            for k, name in enumerate(names):
                out[name] = vals[:, k]
        out.update(self.extra)
        return out

    def to_dataframe(self, index: str = "gpst") -> pd.DataFrame:
        """The rows as a pandas DataFrame (pandas imported here: ``pip install
        'tightnav[pandas]'``): the solution CSV's columns, names with their units (what
        ``pd.read_csv(path, comment="#")`` of the CSV gives, to its printed precision), and a
        time index — ``index="gpst"``: ``time_gpst`` (GPS time, no time zone) with a column
        ``time_utc`` (UTC, leap seconds from :mod:`tightnav.time`); ``index="utc"``: the
        other way round."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError(
                "Solution.to_dataframe needs pandas: pip install 'tightnav[pandas]'"
            ) from None
        from ..time import leap_seconds_at_gps

        if index not in ("gpst", "utc"):
            raise ValueError(f"index must be 'gpst' or 'utc', got {index!r}")
        # whole weeks in integer ns, the time of week rounded to the ns: exact for GPS tags
        ns = self.gps_week.astype(np.int64) * (int(SECONDS_PER_WEEK) * 10**9) + np.round(
            self.gps_tow_s * 1e9
        ).astype(np.int64)
        gpst = np.datetime64("1980-01-06T00:00:00", "ns") + ns.astype("timedelta64[ns]")
        leap = np.asarray(leap_seconds_at_gps(self.t_gps_s), dtype=np.int64)
        utc = pd.DatetimeIndex(gpst - (leap * 10**9).astype("timedelta64[ns]")).tz_localize("UTC")
        df = pd.DataFrame(self.columns())
        t_gpst = pd.DatetimeIndex(gpst, name="time_gpst")
        if index == "gpst":
            df.index = t_gpst
            df["time_utc"] = utc
        else:
            df.index = utc.rename("time_utc")
            df["time_gpst"] = t_gpst
        return df


# ============================================================================================
# Provenance
# ============================================================================================


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def make_provenance(
    command: str | None = None, inputs: Iterable[str | Path] = ()
) -> dict[str, str]:
    """Provenance items for :func:`write_solution_csv`: tightnav version, the command line and
    each input file's name with its SHA-256 (``input.<name>: sha256=<hex>``).

    Raises InputFileError when an input file cannot be read.
    """
    from .. import __version__

    prov: dict[str, str] = {"tightnav_version": __version__}
    if command:
        prov["command"] = command
    for p in inputs:
        path = Path(p)
        try:
            digest = _sha256(path)
        except OSError as exc:
            raise InputFileError(path, f"cannot read for provenance hash: {exc.strerror}") from None
        key = f"input.{path.name}"
        k, i = key, 2
        while k in prov:  # same file name in two folders
            k = f"{key}.{i}"
            i += 1
        prov[k] = f"sha256={digest}"
    return prov


# ============================================================================================
# Writing
# ============================================================================================


# Each column is formatted as (printf format, list of values); rows are then formatted with one
# '%' operation each, about twice as fast as formatting every value on its own.
_Column = tuple[str, list]


def _fmt_float(a: np.ndarray, decimals: int) -> _Column:
    fmt = f"%.{decimals}f"
    # rounding first and adding +0.0 turns values that round to zero into '0.000', not '-0.000'
    vals = np.round(np.asarray(a, dtype=np.float64), decimals) + 0.0
    nan = np.isnan(vals)
    if not nan.any():
        return fmt, vals.tolist()
    out = [fmt % v for v in vals.tolist()]
    for i in np.flatnonzero(nan).tolist():
        out[i] = ""  # unknown values are empty fields
    return "%s", out


def _tow_decimals(tow: np.ndarray) -> int:
    finite = tow[np.isfinite(tow)]
    for d in (3, 6, 9):
        if finite.size == 0 or np.max(np.abs(finite - np.round(finite, d))) < 5e-10:
            return d
    return 9


def _extra_decimals(name: str) -> int:
    if name.endswith(("_deg_h", "_mg")):
        return 4
    if name == "ratio":
        return 2
    if name == "age_s":
        return 3
    if name.endswith(("_mps2",)):
        return 6
    if name.endswith(("_mps", "_radps", "_dps")):
        return 5
    if name.endswith(("_deg", "_rad")):
        return 9
    if name.endswith("_m"):
        return 4
    if name.endswith("_s"):
        return 9
    return -1  # no unit suffix: shortest repr that reads back exactly


def _fmt_extra(name: str, a: np.ndarray) -> _Column:
    if a.dtype.kind == "b":
        return "%d", a.astype(np.int64).tolist()
    if a.dtype.kind in "iu":
        return "%d", a.tolist()
    if a.dtype.kind == "f":
        d = _extra_decimals(name)
        if d >= 0:
            return _fmt_float(a, d)
        out = [repr(v + 0.0) for v in a.tolist()]  # shortest exact round trip
        for i in np.flatnonzero(np.isnan(a)).tolist():
            out[i] = ""
        return "%s", out
    out = [str(v) for v in a.tolist()]
    for v in set(out):
        if "," in v or "\n" in v or "\r" in v:
            raise ValueError(f"extra column {name!r}: value {v!r} contains a comma or newline")
    return "%s", out


_GROUP_DECIMALS = {_ATT_COLUMNS: 6, _SD_POS_COLUMNS: 4, _SD_VEL_COLUMNS: 5, _SD_ATT_COLUMNS: 6}


def _column_groups(sol: Solution) -> list[tuple[tuple[str, ...], np.ndarray, bool]]:
    """The optional triples of the CSV in its order: (names, (n, 3) values, is an angle)."""
    groups = (
        (_ATT_COLUMNS, sol.rpy_rad, True),
        (_SD_POS_COLUMNS, sol.sd_enu_m, False),
        (_SD_VEL_COLUMNS, sol.sd_v_enu_mps, False),
        (_SD_ATT_COLUMNS, sol.sd_rpy_rad, True),
    )
    return [(names, arr, ang) for names, arr, ang in groups if arr is not None]


def _csv_header_and_rows(sol: Solution, tow_decimals: int | None = None) -> tuple[list[str], str]:
    """The header fields and the formatted data lines of ``sol`` (module docstring layout);
    ``tow_decimals``: the time of week's decimals (default: the fewest that hold ``sol``'s)."""
    n = len(sol)
    tow_dec = _tow_decimals(sol.gps_tow_s) if tow_decimals is None else tow_decimals
    lat, lon, h = sol.geodetic()
    header = list(SOLUTION_CSV_BASE_COLUMNS)
    cols: list[_Column] = [
        ("%d", sol.gps_week.tolist()),
        _fmt_float(sol.gps_tow_s, tow_dec),
        _fmt_float(sol.r_eb_e[:, 0], 4),
        _fmt_float(sol.r_eb_e[:, 1], 4),
        _fmt_float(sol.r_eb_e[:, 2], 4),
        _fmt_float(sol.v_eb_e[:, 0], 5),
        _fmt_float(sol.v_eb_e[:, 1], 5),
        _fmt_float(sol.v_eb_e[:, 2], 5),
        _fmt_float(np.degrees(lat), 9),
        _fmt_float(np.degrees(lon), 9),
        _fmt_float(h, 4),
        ("%d", sol.num_sats.tolist()),
    ]
    modes = [str(m) for m in sol.mode.tolist()]
    for m in set(modes):
        if "," in m or "\n" in m or "\r" in m:
            raise ValueError(f"mode {m!r} contains a comma or newline")
    cols.append(("%s", modes))
    for names, arr, is_angle in _column_groups(sol):
        dec = _GROUP_DECIMALS[names]
        vals = np.degrees(arr) if is_angle else arr
        for k, name in enumerate(names):
            header.append(name)
            cols.append(_fmt_float(vals[:, k], dec))
    for name, arr in sol.extra.items():
        if not _NAME_RE.match(name) or name in _STANDARD_COLUMNS:
            raise ValueError(f"extra column name {name!r} is not a valid, non-standard CSV name")
        header.append(name)
        cols.append(_fmt_extra(name, arr))
    rows = ""
    if n:
        row_fmt = ",".join(c[0] for c in cols) + "\n"
        rows = "".join([row_fmt % row for row in zip(*(c[1] for c in cols), strict=True)])
    return header, rows


class SolutionCsvWriter:
    """A solution CSV written block by block (for outputs too long to hold in memory).

    The first :meth:`write` writes the provenance lines and the header; every later block
    must have the same columns. Use as a context manager, or call :meth:`close`. The rows go
    to a temporary file that replaces ``path`` only when the writer is closed without an
    exception (:func:`tightnav.io.paths.atomic_output`): a run that fails half-way leaves the
    previous output as it was and no partial file.
    """

    def __init__(self, path: str | Path, provenance: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        self._prov = provenance or {}
        self._header: list[str] | None = None
        self._f: TextIO | None = None  # opened by the first block (after its formatting)
        self._out: contextlib.AbstractContextManager[Path] | None = None
        #: data rows written so far
        self.n_rows = 0

    def write(self, sol: Solution, tow_decimals: int | None = None) -> None:
        """Append the rows of ``sol`` (ValueError: other columns than the first block's);
        ``tow_decimals``: as :func:`_csv_header_and_rows`."""
        from .paths import atomic_output

        header, rows = _csv_header_and_rows(sol, tow_decimals)
        parts: list[str] = []
        if self._header is None:
            for key, value in self._prov.items():
                k = " ".join(str(key).split())
                v = " ".join(str(value).split())
                parts.append(f"# {k}: {v}\n")
            parts.append(",".join(header) + "\n")
            self._header = header
        elif header != self._header:
            raise ValueError(f"{self.path}: block columns differ from the header's")
        parts.append(rows)
        if self._f is None:
            self._out = atomic_output(self.path)
            tmp = self._out.__enter__()
            try:
                # file names that are not UTF-8 (surrogate escapes) as \udcXX in the header
                self._f = tmp.open("w", encoding="utf-8", errors="backslashreplace", newline="\n")
            except OSError as exc:
                self._drop(exc)
                raise
        try:
            self._f.write("".join(parts))  # type: ignore[union-attr]
        except OSError as exc:
            self._drop(exc)
            raise
        self.n_rows += len(sol)

    def _drop(self, exc: BaseException) -> None:
        """Remove the temporary file after ``exc`` (the output may raise its own error)."""
        f, out, self._f, self._out = self._f, self._out, None, None
        if f is not None:
            with contextlib.suppress(OSError):
                f.close()
        if out is not None:
            out.__exit__(type(exc), exc, exc.__traceback__)

    def close(self) -> None:
        """Close the file and put it in place (nothing is created when no block was
        written)."""
        f = self._f
        if f is None:
            return
        try:
            f.close()
        except OSError as exc:
            self._drop(exc)
            raise
        out, self._f, self._out = self._out, None, None
        assert out is not None
        out.__exit__(None, None, None)

    def __enter__(self) -> SolutionCsvWriter:
        return self

    def __exit__(self, exc_type: object, exc: BaseException | None, tb: object) -> None:
        if exc is None:
            self.close()
        elif self._f is not None:
            self._drop(exc)


#: Rows a whole solution is formatted at a time by :func:`write_solution_csv`.
WRITE_BLOCK_ROWS = 8192


def write_solution_csv(
    path: str | Path, sol: Solution, provenance: dict[str, str] | None = None
) -> None:
    """Write ``sol`` as a solution CSV (see the module docstring for the layout and precision).

    ``provenance`` items are written first as ``# key: value`` lines (see
    :func:`make_provenance`). Latitude/longitude/height are derived from ``r_eb_e``.
    Raises ValueError for column names or mode strings that cannot be written as CSV. The
    rows are formatted :data:`WRITE_BLOCK_ROWS` at a time (a day's text is never held whole),
    the same file as in one block.
    """
    n, tow_dec = len(sol), _tow_decimals(sol.gps_tow_s)
    with SolutionCsvWriter(path, provenance) as w:
        for a in range(0, max(n, 1), WRITE_BLOCK_ROWS):
            w.write(sol if n <= WRITE_BLOCK_ROWS else sol.subset(slice(a, a + WRITE_BLOCK_ROWS)),
                    tow_dec)  # fmt: skip


# ============================================================================================
# Reading: common helpers
# ============================================================================================


def _read_lines(path: str | Path) -> tuple[Path, list[str]]:
    p = Path(path)
    if not p.exists():
        raise InputFileError(p, "file not found")
    if p.is_dir():
        raise InputFileError(p, "is a directory, not a solution file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputFileError(p, f"cannot read: {exc.strerror}") from None
    if raw[:2] == b"\x1f\x8b":
        import gzip

        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError) as exc:
            raise InputFileError(p, f"corrupt gzip data: {exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise InputFileError(p, "not a text file (invalid UTF-8)", line) from None
    lines = text.splitlines()
    if not any(s.strip() for s in lines):
        raise InputFileError(p, "file is empty", 1)
    return p, lines


def _to_float_column(path: Path, name: str, values: list[str], linenos: list[int]) -> np.ndarray:
    """Strings -> float64; '' and 'nan' are NaN; garbage raises with file and line."""
    try:
        return np.array(values, dtype=np.float64)
    except ValueError:
        pass
    out = np.empty(len(values))
    for i, s in enumerate(values):
        s = s.strip()
        if s == "":
            out[i] = np.nan
            continue
        try:
            out[i] = float(s)
        except ValueError:
            raise InputFileError(
                path, f"column {name!r}: {s!r} is not a number", linenos[i]
            ) from None
    return out


def _to_int_column(
    path: Path, name: str, values: list[str], linenos: list[int], missing: int | None
) -> np.ndarray:
    out = np.empty(len(values), dtype=np.int64)
    for i, s in enumerate(values):
        s = s.strip()
        if s == "" and missing is not None:
            out[i] = missing
            continue
        try:
            try:
                out[i] = int(s)
            except ValueError:
                try:
                    f = float(s)
                except ValueError:
                    f = math.nan
                if not (math.isfinite(f) and f == int(f)):
                    raise InputFileError(
                        path, f"column {name!r}: {s!r} is not an integer", linenos[i]
                    ) from None
                out[i] = int(f)
        except OverflowError:
            raise InputFileError(
                path, f"column {name!r}: {s!r} is out of range", linenos[i]
            ) from None
    return out


_INT_RE = re.compile(r"^[+-]?\d+$")


def _auto_column(values: list[str]) -> np.ndarray:
    """An extra column: int if every field is an integer, float if numeric (empty = NaN),
    otherwise str."""
    stripped = [s.strip() for s in values]
    if stripped and all(_INT_RE.match(s) and len(s.lstrip("+-")) <= 18 for s in stripped):
        return np.array([int(s) for s in stripped], dtype=np.int64)
    try:
        return np.array([float(s) if s else math.nan for s in stripped], dtype=np.float64)
    except ValueError:
        return np.array(stripped, dtype=str)


def _parse_meta_line(line: str, meta: dict[str, str]) -> None:
    body = line.lstrip()[1:].strip()
    if ":" in body:
        key, value = body.split(":", 1)
        key = key.strip()
        if key and key not in meta:
            meta[key] = value.strip()


# ============================================================================================
# Solution CSV
# ============================================================================================


def read_solution_csv(path: str | Path) -> Solution:
    """Read a solution CSV written by :func:`write_solution_csv` (or any CSV that follows the
    contract: columns by name in any order, see the module docstring).

    Raises InputFileError naming the file and the 1-based line for a missing header or
    required column, a wrong number of fields or a value that is not a number.
    """
    p, lines = _read_lines(path)
    return _solution_csv_from_lines(p, lines)


def _split_csv_table(
    p: Path,
    lines: list[str],
    meta: dict[str, str] | None = None,
    header_name: Callable[[str], str] = str.strip,
    strip_fields: bool = False,
) -> tuple[list[str] | None, int, list[list[str]], list[int]]:
    """``(header, header line, data rows, their 1-based lines)`` of a comma-separated table.

    Blank lines are skipped; with ``meta`` lines starting with ``#`` are comments (those before
    the header parsed into ``meta``); the first other line is the header (names through
    ``header_name``); every data row must have the header's number of fields (InputFileError
    naming the line). ``header`` is None when there is no header row.
    """
    header: list[str] | None = None
    header_line = 0
    rows: list[list[str]] = []
    linenos: list[int] = []
    for i, line in enumerate(lines, start=1):
        s = line.strip()
        if not s:
            continue
        if meta is not None and s.startswith("#"):
            if header is None:
                _parse_meta_line(s, meta)
            continue
        fields = s.split(",")
        if strip_fields:
            fields = [f.strip() for f in fields]
        if header is None:
            header = [header_name(f) for f in fields]
            header_line = i
            continue
        if len(fields) != len(header):
            raise InputFileError(
                p, f"expected {len(header)} comma-separated fields, found {len(fields)}", i
            )
        rows.append(fields)
        linenos.append(i)
    return header, header_line, rows, linenos


def _solution_csv_from_lines(p: Path, lines: list[str]) -> Solution:
    meta: dict[str, str] = {}
    header, header_line, rows, linenos = _split_csv_table(p, lines, meta)
    if header is None:
        raise InputFileError(p, "no header row (only comments)", len(lines))
    seen: set[str] = set()
    for name in header:
        if name == "":
            raise InputFileError(p, "empty column name in header row", header_line)
        if name in seen:
            raise InputFileError(p, f"column {name!r} appears twice in header row", header_line)
        seen.add(name)
    col = {name: j for j, name in enumerate(header)}
    n = len(rows)

    def values(name: str) -> list[str]:
        j = col[name]
        return [r[j] for r in rows]

    def floats(name: str) -> np.ndarray:
        return _to_float_column(p, name, values(name), linenos)

    if "gps_tow_s" not in col:
        raise InputFileError(p, "missing required column 'gps_tow_s'", header_line)
    tow = floats("gps_tow_s")
    if "gps_week" in col:
        week = _to_int_column(p, "gps_week", values("gps_week"), linenos, None)
    elif "gps_week" in meta:
        try:
            week = np.full(n, int(meta["gps_week"]), dtype=np.int64)
        except (ValueError, OverflowError):
            raise InputFileError(
                p, f"'# gps_week: {meta['gps_week']}' is not an integer", header_line
            ) from None
    else:
        raise InputFileError(
            p, "missing required column 'gps_week' (nor a '# gps_week: N' line)", header_line
        )
    bad = np.flatnonzero(~np.isfinite(tow))
    if bad.size:
        raise InputFileError(p, "gps_tow_s is empty or not finite", linenos[bad[0]])

    used = {"gps_week", "gps_tow_s"}
    if all(c in col for c in ("x_m", "y_m", "z_m")):
        r = np.column_stack([floats(c) for c in ("x_m", "y_m", "z_m")]) if n else np.zeros((0, 3))
    elif all(c in col for c in ("lat_deg", "lon_deg", "height_m")):
        lat, lon, h = (floats(c) for c in ("lat_deg", "lon_deg", "height_m"))
        r = geodetic_to_ecef(np.radians(lat), np.radians(lon), h).reshape(n, 3)
    else:
        raise InputFileError(
            p,
            "missing position columns: need x_m,y_m,z_m or lat_deg,lon_deg,height_m",
            header_line,
        )
    used |= {"x_m", "y_m", "z_m", "lat_deg", "lon_deg", "height_m"}

    def triple(names: Sequence[str], scale: float = 1.0) -> np.ndarray | None:
        if not any(c in col for c in names):
            return None
        out = np.full((n, 3), np.nan)
        for k, c in enumerate(names):
            if c in col:
                out[:, k] = floats(c) * scale
        used.update(names)
        return out

    v = triple(("vx_mps", "vy_mps", "vz_mps"))
    deg = math.pi / 180.0
    rpy = triple(_ATT_COLUMNS, deg)
    sd_p = triple(_SD_POS_COLUMNS)
    sd_v = triple(_SD_VEL_COLUMNS)
    sd_a = triple(_SD_ATT_COLUMNS, deg)
    ns = (
        _to_int_column(p, "num_sats", values("num_sats"), linenos, -1)
        if "num_sats" in col
        else None
    )
    mode = np.array([m.strip() for m in values("mode")], dtype=str) if "mode" in col else None
    used |= {"num_sats", "mode"}
    extra = {name: _auto_column(values(name)) for name in header if name not in used}
    return Solution(
        gps_week=week,
        gps_tow_s=tow,
        r_eb_e=r,
        v_eb_e=v,
        num_sats=ns,
        mode=mode,
        rpy_rad=rpy,
        sd_enu_m=sd_p,
        sd_v_enu_mps=sd_v,
        sd_rpy_rad=sd_a,
        extra=extra,
        meta=meta,
    )


# ============================================================================================
# RTKLIB .pos
# ============================================================================================

_RTK_SPLIT = re.compile(r"[\s,]+")
#: RTKLIB's llh off-diagonal columns (signed roots) -> our ENU covariance extras (m²); the
#: first name is the one RTKLIB writes.
_POS_COV_LLH = (
    ("sdne(m)", "cov_ne_m2"),
    ("sdeu(m)", "cov_eu_m2"),
    ("sdun(m)", "cov_un_m2"),
    ("sdue(m)", "cov_un_m2"),
)
#: ENU covariance extras -> their (row, column) in an east/north/up matrix.
_COV_ENU_INDEX = {"cov_ne_m2": (1, 0), "cov_eu_m2": (0, 2), "cov_un_m2": (2, 1)}
_POS_HEAD = {
    "llh": (
        "% (lat/lon/height=WGS84/ellipsoidal,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,"
        "ns=# of satellites)",
        "%  GPST                  latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   "
        "sde(m)   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio",
        "    vn(m/s)    ve(m/s)    vu(m/s)      sdvn     sdve     sdvu    sdvne    sdveu    sdvun",
    ),
    "xyz": (
        "% (x/y/z-ecef=WGS84,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of satellites)",
        "%  GPST                      x-ecef(m)      y-ecef(m)      z-ecef(m)   Q  ns   sdx(m)   "
        "sdy(m)   sdz(m)  sdxy(m)  sdyz(m)  sdzx(m) age(s)  ratio",
        "    vx(m/s)    vy(m/s)    vz(m/s)      sdvx     sdvy     sdvz    sdvxy    sdvyz    sdvzx",
    ),
}


def rtklib_q(sol: Solution) -> np.ndarray:
    """RTKLIB's quality flag Q of each row (int64, (n,)): the row's own flag when it was read
    from a .pos file (``extra['rtklib_q']``), else from ``mode``: ``rtk-fix`` 1, ``rtk-float``
    2, ``sbas`` 3, ``dgps`` 4, ``spp``/``tc``/``lc`` 5 (code-based), ``ppp`` 6, ``ins`` and
    ``predicted`` 7 (RTKLIB's dead reckoning), ``qN`` N; anything else 5."""
    if "rtklib_q" in sol.extra:
        return np.asarray(sol.extra["rtklib_q"]).astype(np.int64)
    out = np.empty(len(sol), dtype=np.int64)
    for i, m in enumerate(np.asarray(sol.mode).tolist()):
        q = _MODE_RTKLIB_Q.get(m)
        if q is None:
            q = int(m[1:]) if re.fullmatch(r"q\d", m) else 5
        out[i] = q
    return out


def _signed_root(q: np.ndarray) -> np.ndarray:
    return np.sign(q) * np.sqrt(np.abs(q))


def _enu_cov(sol: Solution) -> np.ndarray:
    """(n, 3, 3) position covariance east/north/up from the sigmas and the ``cov_*_m2``
    extras (0 where unknown)."""
    n = len(sol)
    P = np.zeros((n, 3, 3))
    if sol.sd_enu_m is not None:
        for k in range(3):
            P[:, k, k] = sol.sd_enu_m[:, k] ** 2
    for key, (a, b) in _COV_ENU_INDEX.items():
        if key in sol.extra:
            P[:, a, b] = P[:, b, a] = np.asarray(sol.extra[key], dtype=np.float64)
    return np.nan_to_num(P, nan=0.0)


def write_rtklib_pos(
    path: str | Path,
    sol: Solution,
    coords: str = "llh",
    provenance: dict[str, str] | None = None,
) -> int:
    """Write ``sol`` as an RTKLIB solution file (.pos) in GPST, as ``rnx2rtkp`` writes it.

    ``coords``: ``"llh"`` (latitude/longitude in degrees, ellipsoidal height, sigmas and
    signed-root covariances ``sdne/sdeu/sdun`` north/east/up) or ``"xyz"`` (ECEF with
    ``sdx … sdzx``, the ENU covariance rotated to ECEF). Header lines ``% key : value`` first
    (program, the input files of ``provenance``, first and last epoch, the modes), then
    RTKLIB's two column-header lines. Q from :func:`rtklib_q`, ns from ``num_sats`` (0 when
    unknown), the off-diagonals from the ``cov_ne_m2``/``cov_eu_m2``/``cov_un_m2`` extras
    (read from a .pos file), age and ratio from the ``age_s``/``ratio`` extras; velocity
    columns (vn, ve, vu or vx, vy, vz and their sigmas) when the solution has a velocity.
    Unknown sigmas, age and ratio are 0, as RTKLIB writes them; rows without a position
    are left out. Returns the number of rows written.

    Raises ValueError for an unknown ``coords``; InputFileError when the file cannot be
    written.
    """
    from .. import __version__
    from ..time import gps_seconds_to_calendar

    if coords not in _POS_HEAD:
        raise ValueError(f"coords must be 'llh' or 'xyz', got {coords!r}")
    p = Path(path)
    ok = np.isfinite(sol.r_eb_e).all(axis=1)
    s = sol.subset(ok)
    n = len(s)
    L, lam, h = s.geodetic()
    C = C_e_enu(L, lam).reshape(n, 3, 3)  # ECEF -> ENU
    P_enu = _enu_cov(s)
    q = rtklib_q(s)
    ns = np.where(s.num_sats >= 0, s.num_sats, 0)
    age = np.nan_to_num(np.asarray(s.extra.get("age_s", np.zeros(n)), dtype=float))
    ratio = np.nan_to_num(np.asarray(s.extra.get("ratio", np.zeros(n)), dtype=float))
    with_vel = s.has_velocity
    v_e = np.nan_to_num(s.v_eb_e)
    sd_v = np.zeros((n, 3)) if s.sd_v_enu_mps is None else np.nan_to_num(s.sd_v_enu_mps)
    if coords == "llh":
        pos = np.column_stack([np.degrees(L), np.degrees(lam), h])
        sd = np.sqrt(np.column_stack([P_enu[:, 1, 1], P_enu[:, 0, 0], P_enu[:, 2, 2]]))
        off = _signed_root(np.column_stack([P_enu[:, 1, 0], P_enu[:, 0, 2], P_enu[:, 2, 1]]))
        pos_fmt = "%14.9f %14.9f %10.4f"
        v_enu = np.einsum("nij,nj->ni", C, v_e)
        vel = np.column_stack([v_enu[:, 1], v_enu[:, 0], v_enu[:, 2]])
        sd_vel = np.column_stack([sd_v[:, 1], sd_v[:, 0], sd_v[:, 2]])
    else:
        pos = s.r_eb_e
        P_e = np.swapaxes(C, 1, 2) @ P_enu @ C
        sd = np.sqrt(np.diagonal(P_e, axis1=1, axis2=2))
        off = _signed_root(np.column_stack([P_e[:, 0, 1], P_e[:, 1, 2], P_e[:, 2, 0]]))
        pos_fmt = "%14.4f %14.4f %14.4f"
        vel = v_e
        Pv = np.zeros((n, 3, 3))
        for k in range(3):
            Pv[:, k, k] = sd_v[:, k] ** 2
        sd_vel = np.sqrt(np.diagonal(np.swapaxes(C, 1, 2) @ Pv @ C, axis1=1, axis2=2))
    row_fmt = (
        "%s "
        + pos_fmt
        + " %3d %3d %8.4f %8.4f %8.4f %8.4f %8.4f %8.4f %6.2f %6.1f"
        + (" %10.5f %10.5f %10.5f  %8.5f %8.5f %8.5f %8.5f %8.5f %8.5f" if with_vel else "")
        + "\n"
    )
    t = s.t_gps_s
    # RTKLIB's 3 decimals of a second, 6 or 9 where the time tags need them
    dec = _tow_decimals(s.gps_tow_s)
    units = np.round(s.gps_tow_s * 10.0**dec).astype(np.int64)  # of the week, < 2**53
    whole = s.gps_week * int(SECONDS_PER_WEEK) + units // 10**dec
    frac = units % 10**dec

    def stamp(t_whole: int, t_frac: int, d: int = dec) -> str:
        y, mo, dd, hh, mi, sec = gps_seconds_to_calendar(t_whole)
        return f"{y:04d}/{mo:02d}/{dd:02d} {hh:02d}:{mi:02d}:{int(sec):02d}.{t_frac:0{d}d}"

    def epoch_line(key: str, tk: float) -> str:
        week = math.floor(tk / SECONDS_PER_WEEK)
        return (
            f"% {key:<10}: {stamp(math.floor(round(tk, 1)), round(tk * 10) % 10, 1)} GPST "
            f"(week{week:4d} "
            f"{tk - week * SECONDS_PER_WEEK:8.1f}s)\n"
        )

    head = [f"% program   : tightnav {__version__}\n"]
    for key, value in (provenance or {}).items():
        if key.startswith("input."):
            head.append(f"% inp file  : {key[len('input.') :]} ({value})\n")
    if n:
        head += [epoch_line("obs start", float(t[0])), epoch_line("obs end", float(t[-1]))]
    modes = sorted(set(np.asarray(s.mode).tolist()))
    head.append(f"% pos mode  : tightnav {', '.join(m for m in modes if m) or 'unknown'}\n")
    line1, line2, vel_head = _POS_HEAD[coords]
    head += ["%\n", line1 + "\n", line2 + (vel_head if with_vel else "") + "\n"]
    zero3 = np.zeros((n, 3))
    cols = [pos, q, ns, sd, off, age, ratio] + ([vel, sd_vel, zero3] if with_vel else [])
    parts = [c[:, None] if c.ndim == 1 else c for c in cols]
    table = np.column_stack([np.asarray(c, dtype=np.float64) for c in parts]) if n else None
    body = []
    for i in range(n):
        vals = table[i].tolist()  # type: ignore[index]
        vals[3], vals[4] = int(vals[3]), int(vals[4])
        body.append(row_fmt % (stamp(int(whole[i]), int(frac[i])), *vals))
    from .paths import atomic_output

    with (
        atomic_output(p) as tmp,
        tmp.open("w", encoding="utf-8", errors="backslashreplace", newline="\n") as f,
    ):
        f.write("".join(head) + "".join(body))
    return n


def _calendar_week_tow(
    date: list[str], clock: list[str], path: Path, linenos: list[int]
) -> tuple[np.ndarray, np.ndarray]:
    """'yyyy/mm/dd' and 'hh:mm:ss.sss' strings -> (week, seconds of week) in the same scale."""
    n = len(date)
    ymd = np.empty((n, 3), dtype=np.int64)
    hms = np.empty((n, 3), dtype=np.float64)
    for i in range(n):
        try:
            y, mo, d = date[i].split("/")
            hh, mm, ss = clock[i].split(":")
            ymd[i] = (int(y), int(mo), int(d))
            hms[i] = (int(hh), int(mm), float(ss))
        except ValueError:
            raise InputFileError(
                path, f"cannot parse time {date[i]} {clock[i]!r}", linenos[i]
            ) from None
        if not (1 <= ymd[i, 1] <= 12 and 1 <= ymd[i, 2] <= 31 and 0 <= hms[i, 0] <= 24):
            raise InputFileError(path, f"invalid date {date[i]} {clock[i]}", linenos[i])
    t_day = np.asarray(calendar_to_gps_seconds(ymd[:, 0], ymd[:, 1], ymd[:, 2]), dtype=float)
    week = np.floor(t_day / SECONDS_PER_WEEK)
    tow = (t_day - week * SECONDS_PER_WEEK) + hms[:, 0] * 3600.0 + hms[:, 1] * 60.0 + hms[:, 2]
    return week.astype(np.int64), tow


def _normalise_week_tow(week: np.ndarray, tow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    shift = np.floor(tow / SECONDS_PER_WEEK)
    return week + shift.astype(np.int64), tow - shift * SECONDS_PER_WEEK


def _dms_to_deg(d: str, m: str, s: str) -> float:
    neg = d.strip().startswith("-")
    val = abs(float(d)) + float(m) / 60.0 + float(s) / 3600.0
    return -val if neg else val


def _cov_from_signed_sd(sd: np.ndarray, sd_off: np.ndarray) -> np.ndarray:
    """RTKLIB covariance from sigmas (n,3) and signed root off-diagonals (n,3) in the order
    (01, 12, 20): q = sign(s)·s²."""
    n = sd.shape[0]
    P = np.zeros((n, 3, 3))
    for k in range(3):
        P[:, k, k] = sd[:, k] ** 2
    for (a, b), k in (((0, 1), 0), ((1, 2), 1), ((2, 0), 2)):
        q = np.sign(sd_off[:, k]) * sd_off[:, k] ** 2
        P[:, a, b] = q
        P[:, b, a] = q
    return P


def read_rtklib_pos(path: str | Path) -> Solution:
    """Read an RTKLIB solution file (.pos) of ``rnx2rtkp`` / RTKPOST / demo5.

    Supported: time as ``yyyy/mm/dd hh:mm:ss.sss`` or ``week tow``, in GPST, UTC or JST (UTC
    and JST converted to GPS time with the leap-second table); position as latitude/longitude
    in degrees or in degrees-minutes-seconds with ellipsoidal height (WGS84), or as x/y/z-ecef;
    optional velocity (vn/ve/vu or vx/vy/vz) and sigmas; space, comma or tab separators. The
    column layout is taken from the header line starting with ``%`` that names the columns.

    ``mode`` follows the Q flag (1 ``rtk-fix``, 2 ``rtk-float``, 3 ``sbas``, 4 ``dgps``,
    5 ``spp``, 6 ``ppp``); the raw flag is kept in ``extra['rtklib_q']``, ``age(s)`` and
    ``ratio`` in ``extra['age_s']`` / ``extra['ratio']``. ECEF sigmas are rotated to ENU with
    their full covariance. ENU-baseline and NMEA outputs are rejected with a clear message.
    """
    p, lines = _read_lines(path)
    return _rtklib_from_lines(p, lines)


def _rtklib_from_lines(p: Path, lines: list[str]) -> Solution:
    meta: dict[str, str] = {}
    names: list[str] | None = None
    time_scale = "GPST"
    header_line = 0
    data: list[list[str]] = []
    linenos: list[int] = []
    for i, line in enumerate(lines, start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("%"):
            body = s[1:].strip()
            if names is None and re.match(r"^(GPST|UTC|JST)\b", body) and "(" in body:
                tokens = [t for t in _RTK_SPLIT.split(body) if t]
                time_scale = tokens[0]
                names = tokens[1:]
                header_line = i
            else:
                if body.startswith("(") and "lat/lon/height" in body:
                    m = re.search(r"lat/lon/height=([^/,]+)/([^,)]+)", body)
                    if m and m.group(1).strip().upper() != "WGS84":
                        raise InputFileError(p, f"datum {m.group(1)} is not supported", i)
                    if m and m.group(2).strip().lower() != "ellipsoidal":
                        raise InputFileError(
                            p,
                            "heights are geodetic (above the geoid); export ellipsoidal heights",
                            i,
                        )
                if ":" in body:
                    _parse_meta_line("%" + body, meta)
            continue
        if s.startswith("$"):
            raise InputFileError(p, "NMEA output is not supported; export a .pos file", i)
        if names is None:
            raise InputFileError(
                p, "no RTKLIB column header ('%  GPST  latitude(deg) ...') before the data", i
            )
        data.append([t for t in _RTK_SPLIT.split(s) if t])
        linenos.append(i)
    if names is None:
        raise InputFileError(p, "no RTKLIB column header line ('%  GPST ...') found", len(lines))

    if "e-baseline(m)" in names:
        raise InputFileError(
            p,
            "ENU-baseline solutions are not supported; export lat/lon/height or x/y/z-ecef",
            header_line,
        )
    dms = "latitude(d'\")" in names
    if "latitude(deg)" in names or dms:
        pos_kind = "llh"
        pos_names = (
            ["latitude(d'\")", "longitude(d'\")", "height(m)"]
            if dms
            else ["latitude(deg)", "longitude(deg)", "height(m)"]
        )
    elif "x-ecef(m)" in names:
        pos_kind = "xyz"
        pos_names = ["x-ecef(m)", "y-ecef(m)", "z-ecef(m)"]
    else:
        raise InputFileError(p, "header names no position columns", header_line)
    missing = [nm for nm in pos_names if nm not in names]
    if missing:
        raise InputFileError(p, f"header lacks the column {missing[0]}", header_line)
    # token layout: 2 time tokens, then 3 tokens per DMS angle, then one per name
    width = {nm: 1 for nm in names}
    if dms:
        width[pos_names[0]] = 3
        width[pos_names[1]] = 3
    start: dict[str, int] = {}
    k = 2
    for nm in names:
        start[nm] = k
        k += width[nm]
    ntok = k
    n = len(data)
    for row, ln in zip(data, linenos, strict=True):
        if len(row) != ntok:
            raise InputFileError(
                p, f"expected {ntok} fields for the header's columns, found {len(row)}", ln
            )

    def col(nm: str) -> np.ndarray:
        j = start[nm]
        return _to_float_column(p, nm, [r[j] for r in data], linenos)

    def opt(*nms: str) -> np.ndarray | None:
        for nm in nms:
            if nm in start:
                return col(nm)
        return None

    # time
    if n and "/" in data[0][0]:
        week, tow = _calendar_week_tow([r[0] for r in data], [r[1] for r in data], p, linenos)
    else:
        week = _to_int_column(p, "week", [r[0] for r in data], linenos, None)
        tow = _to_float_column(p, "tow", [r[1] for r in data], linenos)
    if time_scale == "JST":
        tow = tow - 9 * 3600.0
    if time_scale in ("UTC", "JST"):
        week, tow = _normalise_week_tow(week, tow)
        t_utc = week.astype(np.float64) * SECONDS_PER_WEEK + tow
        tow = tow + np.asarray(leap_seconds_at_utc(t_utc), dtype=np.float64)
        meta["time_scale_in_file"] = time_scale
    week, tow = _normalise_week_tow(week, tow)

    # position
    if pos_kind == "llh":
        if dms:
            lat = np.empty(n)
            lon = np.empty(n)
            for i, r in enumerate(data):
                try:
                    j = start[pos_names[0]]
                    lat[i] = _dms_to_deg(r[j], r[j + 1], r[j + 2])
                    j = start[pos_names[1]]
                    lon[i] = _dms_to_deg(r[j], r[j + 1], r[j + 2])
                except ValueError:
                    raise InputFileError(
                        p, "cannot parse d m s latitude/longitude", linenos[i]
                    ) from None
        else:
            lat, lon = col(pos_names[0]), col(pos_names[1])
        hgt = col(pos_names[2])
        L, lam = np.radians(lat), np.radians(lon)
        r_eb_e = geodetic_to_ecef(L, lam, hgt).reshape(n, 3)
    else:
        r_eb_e = np.column_stack([col(nm) for nm in pos_names]) if n else np.zeros((0, 3))
        if n:
            L, lam, _ = ecef_to_geodetic(r_eb_e)
            L, lam = np.atleast_1d(L), np.atleast_1d(lam)
        else:
            L = lam = np.zeros(0)
    C = C_e_enu(L, lam).reshape(n, 3, 3)  # ECEF -> ENU per epoch

    # quality, satellites
    q = (
        _to_int_column(p, "Q", [r[start["Q"]] for r in data], linenos, None)
        if "Q" in start
        else None
    )
    ns = (
        _to_int_column(p, "ns", [r[start["ns"]] for r in data], linenos, -1)
        if "ns" in start
        else None
    )
    mode = (
        np.array([RTKLIB_Q_MODES.get(int(v), f"q{int(v)}") for v in q], dtype=str)
        if q is not None
        else None
    )

    # sigmas
    sd_enu = None
    cov_off: dict[str, np.ndarray] = {}  # RTKLIB's off-diagonals as ENU covariances (m²)
    if pos_kind == "llh":
        sdn, sde, sdu = opt("sdn(m)"), opt("sde(m)"), opt("sdu(m)")
        if sdn is not None and sde is not None and sdu is not None:
            sd_enu = np.column_stack([sde, sdn, sdu])
        for nm, key in _POS_COV_LLH:
            v = opt(nm)
            if v is not None:
                cov_off[key] = np.sign(v) * v**2
    else:
        sdx, sdy, sdz = opt("sdx(m)"), opt("sdy(m)"), opt("sdz(m)")
        if sdx is not None and sdy is not None and sdz is not None:
            off = [opt("sdxy(m)"), opt("sdyz(m)"), opt("sdzx(m)")]
            off_arr = np.column_stack([o if o is not None else np.zeros(n) for o in off])
            P = _cov_from_signed_sd(np.column_stack([sdx, sdy, sdz]), off_arr)
            P_enu = C @ P @ np.swapaxes(C, 1, 2)
            sd_enu = np.sqrt(np.clip(np.diagonal(P_enu, axis1=1, axis2=2), 0.0, None))
            cov_off = {key: P_enu[:, a, b] for key, (a, b) in _COV_ENU_INDEX.items()}

    # velocity
    v_eb_e = None
    sd_v_enu = None
    vn, ve, vu = opt("vn(m/s)"), opt("ve(m/s)"), opt("vu(m/s)")
    vx, vy, vz = opt("vx(m/s)"), opt("vy(m/s)"), opt("vz(m/s)")
    if vn is not None and ve is not None and vu is not None:
        v_enu = np.column_stack([ve, vn, vu])
        v_eb_e = np.einsum("nji,nj->ni", C, v_enu)  # C^T v
        s_n, s_e, s_u = opt("sdvn", "sdvn(m/s)"), opt("sdve", "sdve(m/s)"), opt("sdvu", "sdvu(m/s)")
        if s_n is not None and s_e is not None and s_u is not None:
            sd_v_enu = np.column_stack([s_e, s_n, s_u])
    elif vx is not None and vy is not None and vz is not None:
        v_eb_e = np.column_stack([vx, vy, vz])
        s = [opt(nm, nm + "(m/s)") for nm in ("sdvx", "sdvy", "sdvz")]
        if all(a is not None for a in s):
            o = [opt(nm, nm + "(m/s)") for nm in ("sdvxy", "sdvyz", "sdvzx")]
            off_arr = np.column_stack([a if a is not None else np.zeros(n) for a in o])
            P = _cov_from_signed_sd(np.column_stack(s), off_arr)
            P_enu = C @ P @ np.swapaxes(C, 1, 2)
            sd_v_enu = np.sqrt(np.clip(np.diagonal(P_enu, axis1=1, axis2=2), 0.0, None))

    extra: dict[str, np.ndarray] = {}
    if q is not None:
        extra["rtklib_q"] = q
    for nm, key in (("age(s)", "age_s"), ("ratio", "ratio")):
        if nm in start:
            extra[key] = col(nm)
    extra.update(cov_off)
    meta["format"] = "rtklib-pos"
    meta["rtklib_time_scale"] = time_scale
    return Solution(
        gps_week=week,
        gps_tow_s=tow,
        r_eb_e=r_eb_e,
        v_eb_e=v_eb_e,
        num_sats=ns,
        mode=mode,
        sd_enu_m=sd_enu,
        sd_v_enu_mps=sd_v_enu,
        extra=extra,
        meta=meta,
    )


# ============================================================================================
# Spirent PVA truth CSV
# ============================================================================================


def _norm_header_name(name: str) -> str:
    return re.sub(r"\s+", " ", name.strip().lower())


def read_spirent_pva(path: str | Path) -> Solution:
    """Read a Spirent SimGEN PVA truth file (``Rover-dynamic_PVA_Spirent.csv``).

    Columns ``Time [s], GpsCycle, GpsWeek, GpsToW [s], Pos ECEF X/Y/Z [m], Vel ECEF X/Y/Z [m/s],
    Roll/Pitch/Yaw [deg]``. The full GPS week is ``1024·GpsCycle + GpsWeek``. Roll, pitch and yaw
    are the simulator's bank, elevation and heading: Euler 3-2-1 angles of the vehicle body
    (FRD) with respect to local NED, yaw from north towards east. ``mode`` is ``truth``.
    """
    p, lines = _read_lines(path)
    return _spirent_from_lines(p, lines)


def _spirent_from_lines(p: Path, lines: list[str]) -> Solution:
    header, header_line, rows, linenos = _split_csv_table(
        p, lines, header_name=_norm_header_name, strip_fields=True
    )
    assert header is not None  # _read_lines rejects empty files
    idx = {nm: j for j, nm in enumerate(header)}

    def find(*cands: str, required: bool = True) -> int | None:
        for c in cands:
            if c in idx:
                return idx[c]
        if required:
            raise InputFileError(p, f"missing column {cands[0]!r}", header_line)
        return None

    def col(j: int, nm: str) -> np.ndarray:
        return _to_float_column(p, nm, [r[j] for r in rows], linenos)

    j_week = find("gpsweek")
    j_cycle = find("gpscycle", required=False)
    j_tow = find("gpstow [s]", "gpstow")
    week = _to_int_column(p, "GpsWeek", [r[j_week] for r in rows], linenos, None)
    if j_cycle is not None:
        cyc = _to_int_column(p, "GpsCycle", [r[j_cycle] for r in rows], linenos, None)
        week = np.where(week < 1024, week + 1024 * cyc, week)
    tow = col(j_tow, "GpsToW [s]")
    r = (
        np.column_stack(
            [col(find(f"pos ecef {a} [m]"), f"Pos ECEF {a.upper()} [m]") for a in "xyz"]
        )
        if rows
        else np.zeros((0, 3))
    )
    jv = [find(f"vel ecef {a} [m/s]", required=False) for a in "xyz"]
    v = (
        np.column_stack([col(j, f"Vel ECEF {a} [m/s]") for j, a in zip(jv, "XYZ", strict=True)])
        if rows and all(j is not None for j in jv)
        else None
    )
    ja = [find(f"{a} [deg]", required=False) for a in ("roll", "pitch", "yaw")]
    rpy = (
        np.radians(np.column_stack([col(j, nm) for j, nm in zip(ja, _ATT_COLUMNS, strict=True)]))
        if rows and all(j is not None for j in ja)
        else None
    )
    j_time = find("time [s]", required=False)
    extra = {"sim_time_s": col(j_time, "Time [s]")} if j_time is not None and rows else {}
    week, tow = _normalise_week_tow(week, tow)
    return Solution(
        gps_week=week,
        gps_tow_s=tow,
        r_eb_e=r,
        v_eb_e=v,
        mode="truth",
        rpy_rad=rpy,
        extra=extra,
        meta={"format": "spirent-pva"},
    )


# ============================================================================================
# Dispatch
# ============================================================================================


def _sniff(path: Path, lines: list[str]) -> str:
    for line in lines:
        s = line.strip()
        if not s:
            continue
        if s.startswith("%"):
            return "rtklib"
        if s.startswith("#"):
            continue
        low = s.lower()
        if "gpstow" in low and "pos ecef x" in low:
            return "spirent-pva"
        names = {f.strip() for f in s.split(",")}
        if "gps_tow_s" in names:
            return "solution-csv"
        break
    raise InputFileError(
        path,
        "unrecognised solution/truth format (expected a tightnav solution CSV, an RTKLIB .pos "
        "or a Spirent PVA CSV)",
        1,
    )


def read_solution(path: str | Path) -> Solution:
    """Read a solution or truth file of any supported format, recognised by its content: a
    tightnav solution CSV, an RTKLIB .pos file (:func:`read_rtklib_pos`) or a Spirent PVA
    truth CSV (:func:`read_spirent_pva`); plain or gzip-compressed. ``meta['format']`` of an
    RTKLIB or Spirent file says which it was.

    Raises InputFileError naming the file (and line) for a file of none of these formats or
    a malformed row."""
    p, lines = _read_lines(path)
    kind = _sniff(p, lines)
    if kind == "rtklib":
        return _rtklib_from_lines(p, lines)
    if kind == "spirent-pva":
        return _spirent_from_lines(p, lines)
    return _solution_csv_from_lines(p, lines)


#: The same reader (:func:`read_solution`), under the name the evaluator uses for references.
read_truth = read_solution


def solution_quality(sol: Solution) -> np.ndarray | None:
    """The RTKLIB quality flag Q (1 fix … 6 ppp; 0: none) of each row of ``sol``: the
    ``.pos`` file's own (``extra['rtklib_q']``), else from the mode names
    (:data:`RTKLIB_Q_MODES`: ``rtk-fix`` 1 … ``ppp`` 6; other modes 0); None when no row has
    one."""
    q = sol.extra.get("rtklib_q") if sol.extra else None
    if q is not None:
        return np.asarray(q, dtype=np.int64)
    by_mode = {m: k for k, m in RTKLIB_Q_MODES.items()}
    out = np.array([by_mode.get(str(m), 0) for m in np.asarray(sol.mode)], dtype=np.int64)
    return out if np.any(out > 0) else None
