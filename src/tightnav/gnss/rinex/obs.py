"""Fast reader of RINEX observation files, versions 2.10/2.11 and 3.02–3.05.

:func:`read_obs` returns an :class:`ObsData`: one float64 array per satellite system of shape
``(n_epoch, n_sat, n_type)`` (NaN where a value is absent), with loss-of-lock (LLI) and signal
strength (SSI) indicators in int8 arrays of the same shape, and epoch time tags converted to GPS
time in seconds since the GPS epoch (``t_gps_s``).

Speed comes from never calling ``float()`` per field: the satellite records of a system are
padded to a fixed width, viewed as a ``(n_record, n_type, 16)`` byte matrix, and every F14.3 field
is decoded at once with NumPy (digit accumulation over the 14 columns). The result is bit-for-bit
the value Python's ``float()`` gives for the same text (the integer mantissa is exact in float64
and a single division by a power of ten is correctly rounded).

Units are those of the file: pseudorange (C) in metres, carrier phase (L) in cycles, Doppler (D)
in Hz, signal strength (S) as written (usually dB-Hz). ``SYS / SCALE FACTOR`` (RINEX 3) and
``OBS SCALE FACTOR`` (RINEX 2) are applied, so the values are always in those units.

Time tags: a file whose time system is GPS, GAL, QZS or IRN is taken as GPS time; BDT is shifted
by +14 s; GLO — which in RINEX means UTC (RINEX 2.11 §8.1.1, RINEX 3 table A2) — is converted
with the leap-second table of :mod:`tightnav.time`.

Bad input never ends in a traceback: every problem raises
:class:`~tightnav.errors.InputFileError` naming the file (and line where known), or is skipped
and counted in :attr:`ObsData.warnings`:

- unreadable satellite record (garbage line, bad field, unknown system): the record is skipped;
- unreadable epoch line: the epoch is skipped (RINEX 3 resynchronises at the next ``>`` line,
  RINEX 2 at the next line that has the layout of an epoch line); an InputFileError is raised only
  when nothing can be read at all;
- incomplete last epoch (truncated file): dropped with the warning
  ``truncated last epoch at line N dropped``;
- an epoch with 0 satellites (flag 0/1) is **kept** as an epoch with no observations (its rows are
  all NaN), so that the time tags of the receiver are preserved;
- epoch flags 2–5 (event records: their lines are recorded in :attr:`ObsData.events`), flag 6
  (cycle-slip records: their lines are skipped; they are not epochs).

Memory: a plain or gzip RINEX 2 or 3 file of more than twice :data:`STREAM_CHUNK_BYTES` of
text, or a Hatanaka file (plain or gzip) of more than half of it, is read (and decompressed:
Hatanaka through the ``crx2rnx`` program of the ``hatanaka`` package, piped) and parsed in
chunks of whole epochs of about that size, the scale factors and ``keep_codes`` applied to
each chunk, so the text of the whole file is never held (a gzip file's compressed bytes are).
:class:`ObsStream` gives the chunks one by one (what SPP and the filter runs consume);
:func:`read_obs` joins them, the same result as reading the file whole — except that the
order of the counted warnings may differ when a file has several kinds of damage.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ... import time as _time
from ...errors import InputFileError, TightnavError
from ._open import read_rinex_bytes

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["ObsData", "ObsHeader", "ObsStream", "read_obs"]

_SP = 32  # ord(" ")
_F_WIDTH = 16  # one observation: F14.3 value, I1 LLI, I1 SSI
_V2_LINE = 80  # RINEX 2: five observations per 80-character line
_MAX_LISTED = 10  # line numbers listed in one warning
#: Bytes of a plain RINEX 3 file parsed at once (module docstring: files above twice this size)
STREAM_CHUNK_BYTES = 8 << 20


@dataclass
class ObsHeader:
    """Header of a RINEX observation file.

    Attributes:
        path: file name as given to :func:`read_obs`.
        version: RINEX format version, e.g. 3.04.
        file_system: satellite system letter of the file ('M' mixed, 'G', 'R', 'E', ...).
        marker_name: MARKER NAME ('' when absent).
        approx_position_m: APPROX POSITION XYZ, ECEF (3,) in metres, or None when absent.
        antenna_delta_hen_m: ANTENNA: DELTA H/E/N (height, east, north) in metres, or None.
        interval_s: INTERVAL in seconds, or None.
        time_system: time system of the epoch tags: 'GPS', 'GAL', 'BDT', 'GLO' (UTC), 'QZS', 'IRN'.
        leap_seconds: LEAP SECONDS (GPS − UTC, s) as written, or None.
        obs_types: observation codes per system letter, in file order (RINEX 3 'C1C', 'L1C', ...;
            RINEX 2 'C1', 'P2', ... with the same list for each system present).
        glonass_slots: GLONASS SLOT / FRQ #: satellite id ('R01') -> frequency channel k.
        scale_factors: applied scale factors, system -> code -> factor (values were divided).
        time_first_obs_gps_s: TIME OF FIRST OBS converted to GPS seconds, or None.
    """

    path: str
    version: float
    file_system: str
    marker_name: str = ""
    approx_position_m: np.ndarray | None = None
    antenna_delta_hen_m: np.ndarray | None = None
    interval_s: float | None = None
    time_system: str = "GPS"
    leap_seconds: int | None = None
    obs_types: dict[str, list[str]] = field(default_factory=dict)
    glonass_slots: dict[str, int] = field(default_factory=dict)
    scale_factors: dict[str, dict[str, float]] = field(default_factory=dict)
    time_first_obs_gps_s: float | None = None


@dataclass
class ObsData:
    """Observations of a RINEX file, as arrays per satellite system.

    Attributes:
        header: the parsed header.
        t_gps_s: (n_epoch,) epoch time tags, GPS time, seconds since 1980-01-06 00:00:00.
        epoch_flag: (n_epoch,) int8 epoch flag (0 OK, 1 power failure before this epoch).
        clock_offset_s: (n_epoch,) receiver clock offset from the epoch line in seconds, NaN where
            absent.
        sats: system letter -> sorted satellite ids ('G01', ...) observed in the file.
        values: system letter -> (n_epoch, n_sat, n_type) float64 array; axis 1 follows
            ``sats[sys]``, axis 2 follows ``header.obs_types[sys]``; NaN where absent.
        lli: system letter -> int8 loss-of-lock indicators, same shape (0 when blank).
        ssi: system letter -> int8 signal-strength indicators, same shape (0 when blank).
        events: event records (flags 2–5) as (1-based line of the epoch line, flag, text lines).
        warnings: human-readable descriptions of what was skipped, with counts and line numbers.
    """

    header: ObsHeader
    t_gps_s: np.ndarray
    epoch_flag: np.ndarray
    clock_offset_s: np.ndarray
    sats: dict[str, list[str]]
    values: dict[str, np.ndarray]
    lli: dict[str, np.ndarray]
    ssi: dict[str, np.ndarray]
    events: list[tuple[int, int, list[str]]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def n_epochs(self) -> int:
        """Number of observation epochs (flag 0 or 1)."""
        return int(self.t_gps_s.shape[0])

    def get(self, system: str, code: str) -> np.ndarray | None:
        """(n_epoch, n_sat) array of one observable of one system, or None if it is not in the file.

        Columns follow ``sats[system]``. Units as in the file (m, cycles, Hz, dB-Hz).
        """
        types = self.header.obs_types.get(system)
        if types is None or code not in types or system not in self.values:
            return None
        return self.values[system][:, :, types.index(code)]

    def sat_index(self, sat: str) -> int | None:
        """Column of satellite ``sat`` (e.g. 'G05') in the arrays of its system, or None."""
        lst = self.sats.get(sat[:1])
        if not lst or sat not in lst:
            return None
        return lst.index(sat)

    def to_xarray(self) -> xr.Dataset:
        """The observations as an xarray Dataset shaped like georinex's ``load()`` (xarray
        imported here: ``pip install 'tightnav[xarray]'``): dimensions ``time`` (the epochs,
        datetime64 in GPS time — the file's own time for GPS files, as georinex gives it) and
        ``sv`` (the satellite ids of all systems, sorted); one float variable per observation
        code (``C1C``, ``L1C``, ``D1C``, ``S1C`` …, RINEX 2 ``C1``, ``P2`` …), NaN where a
        satellite has no such observation; attributes ``version``, ``rinextype`` (``obs``),
        ``time_system`` (of the file), ``filename``, and ``interval`` (s) and ``position``
        (approximate ECEF, m) when the header gives them. Loss-of-lock and signal-strength
        indicators and the receiver clock offsets are not included."""
        try:
            import xarray as xr
        except ImportError:
            raise ImportError(
                "ObsData.to_xarray needs xarray: pip install 'tightnav[xarray]'"
            ) from None
        svs = sorted(s for lst in self.sats.values() for s in lst)
        col = {s: i for i, s in enumerate(svs)}
        n_t, n_s = self.n_epochs, len(svs)
        data: dict[str, np.ndarray] = {}
        for sys_ in sorted(self.sats):
            if sys_ not in self.values:
                continue
            cols = np.array([col[s] for s in self.sats[sys_]], dtype=np.int64)
            for j, code in enumerate(self.header.obs_types.get(sys_, [])):
                arr = data.setdefault(code, np.full((n_t, n_s), np.nan))
                arr[:, cols] = self.values[sys_][:, :, j]
        # epoch tags to 0.1 µs (RINEX's resolution), whole seconds kept exact
        t = np.asarray(self.t_gps_s, dtype=np.float64)
        whole = np.floor(t)
        frac_100ns = np.round((t - whole) * 1e7).astype(np.int64)
        ns = whole.astype(np.int64) * 10**9 + frac_100ns * 100
        time = np.datetime64("1980-01-06T00:00:00", "ns") + ns.astype("timedelta64[ns]")
        h = self.header
        attrs: dict[str, object] = {
            "version": h.version,
            "rinextype": "obs",
            "time_system": h.time_system,
            "filename": Path(h.path).name,
        }
        if h.interval_s is not None:
            attrs["interval"] = float(h.interval_s)
        if h.approx_position_m is not None:
            attrs["position"] = [float(x) for x in h.approx_position_m]
        return xr.Dataset(
            {code: (("time", "sv"), arr) for code, arr in data.items()},
            coords={"time": time, "sv": np.array(svs)},
            attrs=attrs,
        )


# ---------------------------------------------------------------------------------------------
# Vectorised fixed-width decimal parsing


def _parse_decimal(c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode fixed-width decimal text fields.

    ``c`` is a (m, w) uint8 array, one field per row (blank-padded, e.g. F14.3 or I3). Returns
    ``(value, blank, bad)``: float64 values (NaN for blank or bad), a mask of all-blank fields and
    a mask of fields that are not a plain decimal number (``[sign]digits[.digits]`` surrounded
    by blanks). The value equals ``float(text)`` exactly for up to 15 significant digits.
    """
    m, w = c.shape
    if m == 0:
        e = np.zeros(0, dtype=bool)
        return np.zeros(0), e, e
    d = c - np.uint8(48)  # wraps below '0'
    isd = d <= 9
    sp = c == _SP
    dot = c == 46
    sgn = (c == 45) | (c == 43)
    nonsp = ~sp
    nns = nonsp.sum(axis=1)
    blank = nns == 0
    first = nonsp.argmax(axis=1)
    last = w - 1 - nonsp[:, ::-1].argmax(axis=1)
    rows = np.arange(m)
    ndig = isd.sum(axis=1)
    ndot = dot.sum(axis=1)
    nsgn = sgn.sum(axis=1)
    bad = ~(isd | sp | dot | sgn).all(axis=1)
    bad |= (nns != last - first + 1) & ~blank  # embedded blank
    bad |= (ndig == 0) & ~blank
    bad |= ndot > 1
    bad |= (nsgn > 1) | ((nsgn == 1) & ~sgn[rows, first])
    bad |= ndig > 15
    # integer mantissa of all digits, accumulated column by column (exact in float64)
    mant = np.zeros(m)
    nfrac = np.zeros(m, dtype=np.int64)
    seen_dot = np.zeros(m, dtype=bool)
    df = d.astype(np.float64)
    for k in range(w):
        dk = isd[:, k]
        if not dk.any():
            seen_dot |= dot[:, k]
            continue
        mant = np.where(dk, mant * 10.0 + df[:, k], mant)
        nfrac += dk & seen_dot
        seen_dot |= dot[:, k]
    value = mant / (10.0 ** np.minimum(nfrac, 22))
    value = np.where(c[rows, first] == 45, -value, value)
    value[blank | bad] = np.nan
    return value, blank, bad


def _parse_values(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Decode non-blank (q, w) uint8 decimal fields -> (float64 values, bad mask).

    Fast path: NumPy's C string-to-float cast, once the bytes are known to hold no letters or
    control characters (which would let 'nan', 'inf' or exponents through); anything it rejects
    goes through :func:`_parse_decimal`, which tells which fields are bad.
    """
    q, w = cells.shape
    if q == 0:
        return np.zeros(0), np.zeros(0, dtype=bool)
    if not ((cells > 57) | (cells < 32)).any():
        try:
            v = np.ascontiguousarray(cells).view(f"S{w}").ravel().astype(np.float64)
            return v, np.zeros(q, dtype=bool)
        except ValueError:
            pass
    v, _, bad = _parse_decimal(cells)
    return v, bad


_SP8 = np.uint64(0x2020202020202020)
_SP6 = np.uint64(0x0000202020202020)
_M6 = np.uint64(0x0000FFFFFFFFFFFF)


def _parse_int_col(mat: np.ndarray, a: int, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integer fields in columns a:b of a (m, w) byte matrix -> (int64 value, blank, bad)."""
    v, blank, bad = _parse_decimal(np.ascontiguousarray(mat[:, a:b]))
    bad = bad | (~blank & ((mat[:, a:b] == 46).any(axis=1)))
    out = np.where(blank | bad, 0, np.nan_to_num(v)).astype(np.int64)
    return out, blank, bad


def _parse_obs_fields(
    mat: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Decode an (n, K, 16) byte block of observation fields (F14.3, I1, I1).

    Returns values (n, K) float64 with NaN for blank, LLI and SSI (n, K) int8, and a (n,) mask of
    records with at least one unreadable field.
    """
    n, k, _ = mat.shape
    vals = np.full((n, k), np.nan)
    f = mat[:, :, :14]
    if mat.flags.c_contiguous and np.little_endian:
        words = mat.reshape(n, k * _F_WIDTH).view(np.uint64).reshape(n, k, 2)
        nonblank = (words[:, :, 0] != _SP8) | ((words[:, :, 1] & _M6) != _SP6)
    else:
        nonblank = (f != _SP).any(axis=2)
    cells = f[nonblank]
    v, badc = _parse_values(cells)
    vals[nonblank] = v
    badcell = np.zeros((n, k), dtype=bool)
    badcell[nonblank] = badc
    ind = mat[:, :, 14:16]
    di = ind - np.uint8(48)
    isd = di <= 9
    badind = ~(isd | (ind == _SP))
    ind_val = np.where(isd, di, 0).astype(np.int8)
    badrow = badcell.any(axis=1) | badind.any(axis=(1, 2))
    return vals, ind_val[:, :, 0], ind_val[:, :, 1], badrow


# ---------------------------------------------------------------------------------------------
# Warnings


class _Warnings:
    """Counted warnings by kind, each listing the first few 1-based line numbers."""

    def __init__(self) -> None:
        self._kinds: dict[str, list[int]] = {}
        self._count: dict[str, int] = {}
        self.plain: list[str] = []

    def add(self, kind: str, lines: list[int] | np.ndarray) -> None:
        lines = [int(x) for x in np.asarray(lines).ravel()]
        if not lines:
            return
        lst = self._kinds.setdefault(kind, [])
        lst.extend(lines[: max(0, _MAX_LISTED - len(lst))])
        self._count[kind] = self._count.get(kind, 0) + len(lines)

    def messages(self) -> list[str]:
        out = []
        for kind, lst in self._kinds.items():
            n = self._count[kind]
            where = ", ".join(str(x) for x in lst) + (", ..." if n > len(lst) else "")
            out.append(f"{n} {kind} (line{'s' if n > 1 else ''} {where})")
        return out + self.plain


# ---------------------------------------------------------------------------------------------
# Header


def _float_or_none(s: str) -> float | None:
    try:
        return float(s)
    except ValueError:
        return None


_DEFAULT_TIME_SYSTEM = {"G": "GPS", "R": "GLO", "E": "GAL", "C": "BDT", "J": "QZS", "I": "IRN"}


class _HeaderParser:
    """Accumulates header records; also used for header lines inside event records (flag 4)."""

    def __init__(self, path: str, warn: _Warnings) -> None:
        self.path = path
        self.warn = warn
        self.obs_types: dict[str, list[str]] = {}
        self.types_v2: list[str] | None = None
        self._pending: tuple[str, int] | None = None  # (system or '', expected count)
        self._declared: dict[str, int] = {}
        self._scale_pending: tuple[str, float, int] | None = None
        self.scale_v3: list[tuple[str, float, list[str]]] = []
        self.scale_v2: list[tuple[float, list[str]]] = []
        self.glonass_slots: dict[str, int] = {}
        self.info: dict[str, object] = {}

    def _err(self, lineno: int, msg: str) -> InputFileError:
        return InputFileError(self.path, msg, line=lineno)

    def feed(self, line: str, lineno: int) -> None:
        label = line[60:].strip()
        if label == "SYS / # / OBS TYPES":
            self._obs_types_v3(line, lineno)
        elif label == "# / TYPES OF OBSERV":
            self._obs_types_v2(line, lineno)
        elif label == "SYS / SCALE FACTOR":
            self._scale_v3(line, lineno)
        elif label == "OBS SCALE FACTOR":
            self._scale_factor_v2(line, lineno)
        elif label == "GLONASS SLOT / FRQ #":
            for i in range(8):
                sat = line[4 + 7 * i : 7 + 7 * i]
                k = line[8 + 7 * i : 10 + 7 * i]
                if not sat.strip():
                    break
                try:
                    self.glonass_slots[sat[0] + f"{int(sat[1:3]):02d}"] = int(k)
                except ValueError:
                    self.warn.add("unreadable GLONASS SLOT / FRQ # entries skipped", [lineno])
        elif label == "MARKER NAME":
            self.info["marker_name"] = line[:60].strip()
        elif label == "APPROX POSITION XYZ":
            self.info["approx_position_m"] = self._three(line, lineno, label)
        elif label.startswith("ANTENNA: DELTA H/E/N"):
            self.info["antenna_delta_hen_m"] = self._three(line, lineno, label)
        elif label == "INTERVAL":
            v = _float_or_none(line[:10])
            if v is None:
                self.warn.add("unreadable INTERVAL records ignored", [lineno])
            self.info["interval_s"] = v
        elif label == "LEAP SECONDS":
            try:
                self.info["leap_seconds"] = int(line[:6])
            except ValueError:
                self.warn.add("unreadable LEAP SECONDS records ignored", [lineno])
        elif label == "TIME OF FIRST OBS":
            self.info["time_system_first"] = line[48:51].strip()
            try:
                parts = [int(line[6 * i : 6 * i + 6]) for i in range(5)]
                self.info["time_first"] = (*parts, float(line[30:43]))
            except ValueError:
                self.warn.add("unreadable TIME OF FIRST OBS records ignored", [lineno])

    def _three(self, line: str, lineno: int, label: str) -> np.ndarray | None:
        try:
            return np.array([float(line[14 * i : 14 * i + 14]) for i in range(3)])
        except ValueError:
            self.warn.add(f"unreadable {label} records ignored", [lineno])
            return None

    def _obs_types_v3(self, line: str, lineno: int) -> None:
        sys = line[0]
        if sys != " ":
            try:
                n = int(line[3:6])
            except ValueError:
                raise self._err(lineno, "cannot read the number of observation types") from None
            self.obs_types[sys] = []
            self._declared[sys] = n
            self._pending = (sys, n)
        elif self._pending is None:
            raise self._err(lineno, "SYS / # / OBS TYPES continuation without a system")
        sys, n = self._pending
        self.obs_types[sys].extend(line[7:60].split())
        if len(self.obs_types[sys]) > n:
            raise self._err(lineno, f"more observation types than the {n} declared for {sys}")

    def _obs_types_v2(self, line: str, lineno: int) -> None:
        head = line[:6].strip()
        if head:
            try:
                n = int(head)
            except ValueError:
                raise self._err(lineno, "cannot read the number of observation types") from None
            self.types_v2 = []
            self._pending = ("", n)
        elif self._pending is None or self.types_v2 is None:
            raise self._err(lineno, "# / TYPES OF OBSERV continuation without a count")
        _, n = self._pending
        self.types_v2.extend(line[6:60].split())
        if len(self.types_v2) > n:
            raise self._err(lineno, f"more observation types than the {n} declared")

    def _scale_v3(self, line: str, lineno: int) -> None:
        sys = line[0]
        try:
            if sys != " ":
                factor = float(line[2:6])
                nstr = line[8:10].strip()
                n = int(nstr) if nstr else 0
                self._scale_pending = (sys, factor, n)
                self.scale_v3.append((sys, factor, []))
            elif self._scale_pending is None:
                raise ValueError
        except ValueError:
            self.warn.add("unreadable SYS / SCALE FACTOR records ignored", [lineno])
            return
        self.scale_v3[-1][2].extend(line[10:60].split())

    def _scale_factor_v2(self, line: str, lineno: int) -> None:
        try:
            factor = float(line[:6])
            nstr = line[6:12].strip()
            n = int(nstr) if nstr else 0
        except ValueError:
            self.warn.add("unreadable OBS SCALE FACTOR records ignored", [lineno])
            return
        types = line[12:60].split()[:n] if n else []
        self.scale_v2.append((factor, types))

    def check_complete(self, lineno: int) -> None:
        for sys, types in self.obs_types.items():
            if len(types) != self._declared[sys]:
                raise self._err(
                    lineno, f"{sys}: {len(types)} observation types, {self._declared[sys]} declared"
                )
        if self.types_v2 is not None and self._pending and len(self.types_v2) != self._pending[1]:
            raise self._err(
                lineno, f"{len(self.types_v2)} observation types, {self._pending[1]} declared"
            )


# ---------------------------------------------------------------------------------------------
# Line bookkeeping


class _Lines:
    """The data section as a list of byte lines plus vectorised first-character arrays."""

    def __init__(self, body: bytes, first_lineno: int) -> None:
        if b"\r" in body:
            body = body.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        self.lines: list[bytes] = body.split(b"\n")
        self.final_newline = bool(self.lines) and self.lines[-1] == b""
        if self.final_newline:
            self.lines.pop()
        n = len(self.lines)
        self.n = n
        self.first_lineno = first_lineno
        arr = np.frombuffer(body, dtype=np.uint8)
        nl = np.flatnonzero(arr == 10)
        starts = np.zeros(n, dtype=np.int64)
        starts[1:] = nl[: n - 1] + 1
        ends = np.empty(n, dtype=np.int64)
        ends[: min(n, nl.size)] = nl[:n]
        if nl.size < n:
            ends[n - 1] = arr.size
        self.lens = ends - starts
        top = max(arr.size - 1, 0)
        self.c = [
            np.where(
                self.lens > j, arr[np.minimum(starts + j, top)] if arr.size else 0, _SP
            ).astype(np.uint8)
            for j in range(3)
        ]

    def lineno(self, i: int | np.ndarray) -> int | np.ndarray:
        """1-based file line number of data line index i."""
        return i + self.first_lineno

    def text(self, i: int) -> str:
        return self.lines[i].decode("latin-1").rstrip()

    def matrix(self, idx: np.ndarray, width: int, offset: int = 0) -> np.ndarray:
        """(len(idx), width) uint8 matrix of lines idx from column offset, blank padded."""
        lines = self.lines
        stop = offset + width
        buf = b"".join([lines[i][offset:stop].ljust(width) for i in idx.tolist()])
        return np.frombuffer(buf, dtype=np.uint8).reshape(len(idx), width)


# ---------------------------------------------------------------------------------------------
# Public entry point


def read_obs(path: str | Path, keep_codes: Mapping[str, Collection[str]] | None = None) -> ObsData:
    """Read a RINEX 2.10/2.11 or 3.0x observation file (plain, gzip or Hatanaka-compressed).

    Args:
        path: file name.
        keep_codes: per system letter, the observation codes to keep (others are dropped after
            parsing, to hold less for a long file; ``header.obs_types`` then lists the kept
            ones; a system absent from the mapping keeps all its codes); None keeps all.

    Returns:
        :class:`ObsData` with per-system arrays (units as in the file: m, cycles, Hz, dB-Hz)
        and epoch tags in GPS seconds since the GPS epoch.

    Raises:
        InputFileError: missing/unreadable file, not an observation file, header without
            END OF HEADER or with unreadable observation types, or no readable epoch.
    """
    with ObsStream(path, keep_codes) as stream:
        parts = list(stream)
        if not stream.chunked:
            return parts[0]
        return _join_obs(parts, stream)


class ObsStream:
    """The epochs of a RINEX observation file as a sequence of :class:`ObsData` chunks, for
    a consumer that handles them one by one (:func:`read_obs` joins them).

    A file that is read in chunks (module docstring, ``chunked``) gives one ObsData per chunk
    of whole epochs, in file order: each with the file's header, its own epochs and its own
    satellites (``sats`` of the chunk), and no events or warnings; a file read whole gives
    one ObsData, :func:`read_obs`'s. After the iteration, ``events``, ``warnings`` and
    ``n_epochs`` are those of the whole file (as :func:`read_obs` gives them). Iterate once;
    use as a context manager (or call :meth:`close`) to release the file early.

    Args:
        path: file name.
        keep_codes: as in :func:`read_obs`.

    Raises:
        InputFileError: as :func:`read_obs`, from the iteration.
    """

    def __init__(
        self, path: str | Path, keep_codes: Mapping[str, Collection[str]] | None = None
    ) -> None:
        self.path = str(path)
        self.keep_codes = keep_codes
        self.header: ObsHeader | None = None  #: the file's header (after the first chunk)
        self.events: list[tuple[int, int, list[str]]] = []
        self.warnings: list[str] = []
        self.n_epochs = 0
        self._decompression: list[str] = []
        self._src = path
        self._stream = _open_streamed(path, self._decompression)
        self.chunked = self._stream is not None  #: read in chunks (else one ObsData)
        self._used = False
        self._v2: tuple | None = None  # RINEX 2: the header and _read_v2's state

    def __iter__(self) -> Iterator[ObsData]:
        if self._used:
            raise RuntimeError("an ObsStream is iterated once")
        self._used = True
        try:
            if self._stream is None:
                raw = read_rinex_bytes(self._src, self._decompression)
                obs = _read_obs(raw, self.path, self._decompression, self.keep_codes)
                del raw
                self.header, self.events, self.warnings = obs.header, obs.events, obs.warnings
                self.n_epochs = obs.n_epochs
                box = [obs]
                del obs  # held by the consumer only
                yield box.pop()
            else:
                yield from self._chunks()
        finally:
            self.close()

    def _chunks(self) -> Iterator[ObsData]:
        f = self._stream
        head = _parse_head(_head(f), self.path)
        hp, warn = head.hp, head.warn
        glo: list[str] = []
        t_first = t_last = math.nan
        n_back = 0
        if head.version >= 3.0:
            if not hp.obs_types:
                raise InputFileError(self.path, "header has no SYS / # / OBS TYPES record")
            parts = _v3_parts(f, head.body, head.first_lineno, hp, warn, self.path,
                              self.keep_codes, self.events)  # fmt: skip
        else:
            if not hp.types_v2:
                raise InputFileError(self.path, "header has no # / TYPES OF OBSERV record")
            self._v2 = (head, {})
            kw = {"keep_codes": self.keep_codes, "events": self.events, "state": self._v2[1]}
            parts = _v2_parts(f, head.body, head.first_lineno, hp, warn, self.path,
                              head.file_system, **kw)  # fmt: skip
        for t_parts, flags, clock, sats, values, lli, ssi, obs_types, scale in parts:
            t_gps = _to_gps(t_parts, head.time_system)
            if self.header is None:
                glo = _glo_warning(head, t_parts, t_gps)
                t_first = float(t_gps[0])
            h = self.header
            if h is None or h.obs_types != obs_types or h.scale_factors != scale:
                self.header = head.make_header(self.path, obs_types, scale)
            d = np.diff(np.concatenate([[t_last], t_gps])) if self.n_epochs else np.diff(t_gps)
            n_back += int(np.count_nonzero(d <= 0))
            t_last = float(t_gps[-1])
            self.n_epochs += t_gps.size
            chunk = ObsData(
                header=self.header,
                t_gps_s=t_gps,
                epoch_flag=flags.astype(np.int8),
                clock_offset_s=clock,
                sats=sats,
                values=values,
                lli=lli,
                ssi=ssi,
            )
            del t_parts, flags, clock, sats, values, lli, ssi, t_gps  # held by the consumer only
            box = [chunk]
            del chunk
            yield box.pop()
        if hasattr(f, "finish"):
            f.finish()  # raises when crx2rnx failed; its warnings to the decompression list
        warn.plain.extend(glo)
        warn.plain.extend(self._decompression)
        if self._decompression:
            interval = hp.info.get("interval_s")
            warn.plain.extend(_missing_epochs(t_first, t_last, self.n_epochs, interval))  # type: ignore[arg-type]
        if n_back:
            warn.plain.append(
                f"{n_back} epoch(s) not later than the previous one (kept in file order)"
            )
        self.warnings = warn.messages()

    def close(self) -> None:
        """Release the file (and stop a decompression under way)."""
        if self._stream is not None:
            self._stream.close()

    def __enter__(self) -> ObsStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _join_obs(parts: list[ObsData], stream: ObsStream) -> ObsData:
    """The chunks of a streamed file as one :class:`ObsData` (satellites: the union, sorted
    by PRN as in a whole file; RINEX 2: the systems and observation types of all chunks, as
    read whole); each chunk's arrays are freed once copied."""
    n_ep = sum(p.n_epochs for p in parts)
    header = parts[0].header
    if stream._v2 is None:
        keys = list(parts[0].sats)
        obs_types = parts[-1].header.obs_types
    else:  # as _read_v2 and _read_obs of the whole file
        head, state = stream._v2
        keys = sorted({s for p in parts for s, names in p.sats.items() if names})
        if head.file_system != "M" and head.file_system not in keys:
            keys.append(head.file_system)
        union = _union(state["typesets"])
        full = {sy: list(union) for sy in keys}
        scale = _apply_scale(head.hp, head.version, full, {})
        kc = stream.keep_codes or {}
        obs_types = {sy: [c for c in t if sy not in kc or c in kc[sy]] for sy, t in full.items()}
        header = head.make_header(stream.path, obs_types, scale)
    sats: dict[str, list[str]] = {}
    values: dict[str, np.ndarray] = {}
    lli: dict[str, np.ndarray] = {}
    ssi: dict[str, np.ndarray] = {}
    for sys_ in keys:
        names = sorted({s for p in parts for s in p.sats.get(sys_, [])}, key=lambda x: int(x[1:]))
        col = {s: i for i, s in enumerate(names)}
        types = obs_types[sys_]
        k = len(types)
        values[sys_] = np.full((n_ep, len(names), k), np.nan)
        lli[sys_] = np.zeros((n_ep, len(names), k), dtype=np.int8)
        ssi[sys_] = np.zeros((n_ep, len(names), k), dtype=np.int8)
        e0 = 0
        for p in parts:
            e1 = e0 + p.n_epochs
            idx = np.array([col[s] for s in p.sats.get(sys_, [])], dtype=np.int64)
            if idx.size:
                ptypes = p.header.obs_types[sys_]
                if ptypes == types:
                    at: tuple = (slice(e0, e1), idx)
                else:  # RINEX 2 before a redefinition of the types: fewer columns
                    cols = np.array([types.index(c) for c in ptypes], dtype=np.int64)
                    at = (slice(e0, e1), idx[:, None], cols[None, :])
                values[sys_][at] = p.values[sys_]
                lli[sys_][at] = p.lli[sys_]
                ssi[sys_][at] = p.ssi[sys_]
            for d in (p.values, p.lli, p.ssi):  # copied: free it (peak: one system twice)
                d.pop(sys_, None)
            e0 = e1
        sats[sys_] = names
    return ObsData(
        header=header,
        t_gps_s=np.concatenate([p.t_gps_s for p in parts]),
        epoch_flag=np.concatenate([p.epoch_flag for p in parts]),
        clock_offset_s=np.concatenate([p.clock_offset_s for p in parts]),
        sats=sats,
        values=values,
        lli=lli,
        ssi=ssi,
        events=stream.events,
        warnings=stream.warnings,
    )


@dataclass
class _Head:
    """What :func:`_parse_head` found before the data records."""

    version: float
    file_system: str
    time_system: str
    hp: _HeaderParser
    warn: _Warnings
    first_lineno: int  #: line number of the first data line
    body: bytes  #: the text after the END OF HEADER line

    def make_header(
        self, path: str, obs_types: dict[str, list[str]], scale: dict[str, dict[str, float]]
    ) -> ObsHeader:
        hp = self.hp
        tf = hp.info.get("time_first")
        t_first = None
        if tf is not None:
            t_first = float(_to_gps(tuple(np.array([x]) for x in tf), self.time_system)[0])
        return ObsHeader(
            path=path,
            version=self.version,
            file_system=self.file_system,
            marker_name=str(hp.info.get("marker_name", "")),
            approx_position_m=hp.info.get("approx_position_m"),  # type: ignore[arg-type]
            antenna_delta_hen_m=hp.info.get("antenna_delta_hen_m"),  # type: ignore[arg-type]
            interval_s=hp.info.get("interval_s"),  # type: ignore[arg-type]
            time_system=self.time_system,
            leap_seconds=hp.info.get("leap_seconds"),  # type: ignore[arg-type]
            obs_types=obs_types,
            glonass_slots=hp.glonass_slots,
            scale_factors=scale,
            time_first_obs_gps_s=t_first,
        )


def _parse_head(raw: bytes, spath: str) -> _Head:
    """The header of the text ``raw`` (the whole file or its start)."""
    nl = raw.find(b"\n")
    first = (raw[: nl if nl >= 0 else 200][:200]).decode("latin-1")
    if "RINEX VERSION / TYPE" not in first:
        raise InputFileError(spath, "not a RINEX observation file (no RINEX VERSION / TYPE)", 1)
    version = _float_or_none(first[:9])
    ftype = first[20:21]
    if version is None:
        raise InputFileError(spath, "not a RINEX observation file (unreadable version)", 1)
    if ftype != "O":
        what = first[20:40].strip() or "unknown type"
        raise InputFileError(spath, f"not a RINEX observation file (type '{what}')", 1)
    if not (2.0 <= version < 5.0):
        raise InputFileError(spath, f"unsupported RINEX version {version}", 1)
    pos = raw.find(b"END OF HEADER")
    if pos < 0:
        raise InputFileError(spath, "header has no END OF HEADER record")
    eol = raw.find(b"\n", pos)
    header_bytes = raw[: eol if eol >= 0 else len(raw)]
    body = raw[eol + 1 :] if eol >= 0 else b""
    header_lines = header_bytes.decode("latin-1").replace("\r", "").split("\n")
    warn = _Warnings()
    hp = _HeaderParser(spath, warn)
    for i, line in enumerate(header_lines):
        hp.feed(line, i + 1)
    hp.check_complete(len(header_lines))
    file_system = first[40:41].strip() or "G"
    time_system = str(hp.info.get("time_system_first") or "") or _DEFAULT_TIME_SYSTEM.get(
        file_system, "GPS"
    )
    return _Head(version, file_system, time_system, hp, warn, len(header_lines) + 1, body)


def _glo_warning(head: _Head, t_parts: tuple, t_gps: np.ndarray) -> list[str]:
    """The warning about UTC (GLO) time tags in a GPS-only file, given the first epochs."""
    if not (head.file_system == "G" and head.time_system == "GLO" and t_gps.size):
        return []
    # allowed by RINEX 2.11 (GLO = UTC time tags) but unusual for a GPS-only receiver: the
    # tags are read as UTC, as declared; if they are in fact GPS time every position is off
    leap = float(t_gps[0] - _to_gps(tuple(np.array([x[0]]) for x in t_parts), "GPS")[0])
    return [
        "TIME OF FIRST OBS declares GLO (UTC) time tags in a GPS-only file: read as UTC "
        f"({leap:g} s added for GPS time); if the receiver wrote GPS time, set the time "
        "system to GPS (the SPP residual test will fail)"
    ]


def _read_obs(
    raw: bytes,
    spath: str,
    decompression: list[str],
    keep_codes: Mapping[str, Collection[str]] | None,
) -> ObsData:
    """:func:`read_obs` of the whole text ``raw``."""
    head = _parse_head(raw, spath)
    hp, warn, version = head.hp, head.warn, head.version
    lines = _Lines(head.body, head.first_lineno)
    if version >= 3.0:
        if not hp.obs_types:
            raise InputFileError(spath, "header has no SYS / # / OBS TYPES record")
        res = _read_v3(lines, hp, warn, spath)
    else:
        if not hp.types_v2:
            raise InputFileError(spath, "header has no # / TYPES OF OBSERV record")
        res = _read_v2(lines, hp, warn, spath, head.file_system)
    (t_parts, flags, clock, sats, values, lli, ssi, events, obs_types) = res
    t_gps = _to_gps(t_parts, head.time_system)
    warn.plain.extend(_glo_warning(head, t_parts, t_gps))
    warn.plain.extend(decompression)
    if decompression:
        t_ends = (float(t_gps[0]), float(t_gps[-1])) if t_gps.size else (0.0, 0.0)
        interval = hp.info.get("interval_s")
        warn.plain.extend(_missing_epochs(*t_ends, t_gps.size, interval))  # type: ignore[arg-type]
    if t_gps.size > 1 and np.any(np.diff(t_gps) <= 0):
        bad = int(np.count_nonzero(np.diff(t_gps) <= 0))
        warn.plain.append(f"{bad} epoch(s) not later than the previous one (kept in file order)")
    scale = _apply_scale(hp, version, obs_types, values)
    if keep_codes is not None:
        _select_codes(obs_types, values, lli, ssi, keep_codes)
    return ObsData(
        header=head.make_header(spath, obs_types, scale),
        t_gps_s=t_gps,
        epoch_flag=flags.astype(np.int8),
        clock_offset_s=clock,
        sats=sats,
        values=values,
        lli=lli,
        ssi=ssi,
        events=events,
        warnings=warn.messages(),
    )


def _open_streamed(path: str | Path, decompression: list[str]):  # noqa: ANN202
    """A binary stream of the text of ``path`` for chunked reading when it is a RINEX 3
    observation file, plain or gzip, of more than twice :data:`STREAM_CHUNK_BYTES` of text
    (gzip: as its trailer says), or Hatanaka-compressed (plain or gzip) of more than half
    :data:`STREAM_CHUNK_BYTES` of compressed text (through ``crx2rnx``:
    :class:`~tightnav.gnss.rinex._open.CrxStream`), else None (read whole). Decompression
    warnings go to ``decompression`` as when read whole."""
    from ._open import CrxStream, TextStream, gunzip_pieces

    p = Path(path)
    try:
        if not p.is_file():
            return None
        size = p.stat().st_size
        with open(p, "rb") as f:
            magic = f.read(2)
            f.seek(max(size - 4, 0))
            isize = int.from_bytes(f.read(4), "little")  # gzip: text size (mod 2^32)
        gz = magic == b"\x1f\x8b"
        text_size = isize if gz else size
        if gz:
            with open(p, "rb") as f:
                crx = b"COMPACT RINEX FORMAT" in next(gunzip_pieces(p, f.read(1 << 12), []), b"")
        else:
            with open(p, "rb") as f:
                crx = b"COMPACT RINEX FORMAT" in f.read(200)
        if crx:
            if text_size <= STREAM_CHUNK_BYTES // 2:
                return None
            stream = CrxStream(p, gz, decompression)
        elif text_size <= 2 * STREAM_CHUNK_BYTES:
            return None
        elif gz:
            stream = TextStream(gunzip_pieces(p, p.read_bytes(), decompression))
        else:
            stream = open(p, "rb")  # noqa: SIM115 - closed by ObsStream
    except (OSError, TightnavError, ImportError, AttributeError):
        return None  # the whole-file reader reports it (or decompresses without a pipe)
    first = stream.peek(200)[:200] if isinstance(stream, TextStream) else stream.read(200)
    version = _float_or_none(first[:9].decode("latin-1"))
    if b"COMPACT RINEX FORMAT" in first or first[:2] == b"\x1f\x9d" or not version or version < 2:
        stream.close()  # compress, not RINEX: read whole
        return None
    if not isinstance(stream, TextStream):
        stream.seek(0)
    return stream


def _head(f) -> bytes:  # noqa: ANN001
    """The start of a streamed file: at least through the END OF HEADER line."""
    buf = f.read(1 << 16)
    while True:
        pos = buf.find(b"END OF HEADER")
        if pos >= 0 and buf.find(b"\n", pos) >= 0:
            return buf
        more = f.read(1 << 16)
        if not more:
            return buf
        buf += more


def _missing_epochs(
    t_first: float, t_last: float, n_epochs: int, interval_s: float | None
) -> list[str]:
    """After a lossy decompression: how many epochs the time tags lack at the header's
    INTERVAL between the first and last epoch read (a loss at the very end is not seen)."""
    if interval_s is None or not interval_s > 0 or n_epochs < 2:
        return []
    expected = int(round(float(t_last - t_first) / interval_s)) + 1
    missing = expected - n_epochs
    if missing <= 0:
        return []
    return [
        f"{missing} of {expected} epochs missing between the first and last epoch read "
        f"(at the header INTERVAL of {interval_s:g} s)"
    ]


def _to_gps(parts: tuple[np.ndarray, ...], time_system: str) -> np.ndarray:
    """GPS seconds from (year, month, day, hour, minute, second) arrays in ``time_system``."""
    y, mo, d, h, mi, s = parts
    t = np.asarray(_time.calendar_to_gps_seconds(y, mo, d, h, mi, s), dtype=np.float64)
    t = np.atleast_1d(t)
    if time_system == "BDT":
        return np.asarray(_time.bdt_to_gps(t), dtype=np.float64)
    if time_system == "GLO":  # RINEX 'GLO' time tags are UTC
        return np.asarray(_time.utc_to_gps(t), dtype=np.float64)
    return t


def _apply_scale(
    hp: _HeaderParser,
    version: float,
    obs_types: dict[str, list[str]],
    values: dict[str, np.ndarray],
) -> dict[str, dict[str, float]]:
    """Divide values by the header scale factors; return what was applied."""
    applied: dict[str, dict[str, float]] = {}
    entries: list[tuple[str, float, list[str]]] = list(hp.scale_v3)
    if version < 3.0:
        entries = [(sys, f, t) for f, t in hp.scale_v2 for sys in obs_types]
    for sys, factor, types in entries:
        if sys not in obs_types or factor in (0.0, 1.0):
            continue
        for code in types or obs_types[sys]:
            if code in obs_types[sys]:
                applied.setdefault(sys, {})[code] = factor
                if sys in values:
                    values[sys][:, :, obs_types[sys].index(code)] /= factor
    return applied


# ---------------------------------------------------------------------------------------------
# RINEX 3


def _valid_sat_id(c0: np.ndarray, c1: np.ndarray, c2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Satellite-id check of 'Xnn' (or 'Xn' with a blank) and PRN numbers, vectorised."""
    d1 = c1 - np.uint8(48)
    d2 = c2 - np.uint8(48)
    ok = (c0 >= 65) & (c0 <= 90) & ((d1 <= 9) | (c1 == _SP)) & (d2 <= 9)
    prn = np.where(d1 <= 9, d1, 0).astype(np.int64) * 10 + np.where(d2 <= 9, d2, 0)
    return ok & (prn > 0), prn


def _read_v3(
    lines: _Lines, hp: _HeaderParser, warn: _Warnings, path: str, state: dict | None = None
) -> tuple | None:
    """The records of the RINEX 3 data lines ``lines``. ``state``: None for a whole file; for
    a chunk of whole epochs (:func:`_read_v3_chunked`) a dict carried from chunk to chunk —
    ``final`` (the last chunk), ``short`` (an earlier epoch had fewer records than declared),
    ``first_mk`` (line of the first epoch line) — and None is returned for a chunk without
    an observation epoch."""
    n = lines.n
    c0, c1, c2 = lines.c
    is_mk = c0 == ord(">")
    mk = np.flatnonzero(is_mk)
    if mk.size == 0 and state is not None and (not state["final"] or "first_mk" in state):
        return None  # lines before the first epoch line: ignored, as in a whole file
    if mk.size == 0:
        raise InputFileError(path, "no epoch records ('>' lines) after the header", lines.lineno(0))
    nmk = mk.size
    em = lines.matrix(mk, 56)
    year, yb, ybad = _parse_int_col(em, 2, 6)
    month, mob, mobad = _parse_int_col(em, 7, 9)
    day, db, dbad = _parse_int_col(em, 10, 12)
    hour, hb, hbad = _parse_int_col(em, 13, 15)
    minute, mib, mibad = _parse_int_col(em, 16, 18)
    sec, sb, sbad = _parse_decimal(np.ascontiguousarray(em[:, 18:29]))
    flag, fb, fbad = _parse_int_col(em, 31, 32)
    nsat, nb, nbad = _parse_int_col(em, 32, 35)
    clock, _, clkbad = _parse_decimal(np.ascontiguousarray(em[:, 41:56]))
    time_bad = ybad | mobad | dbad | hbad | mibad | sbad | yb | mob | db | hb | mib | sb
    time_bad |= (month < 1) | (month > 12) | (day < 1) | (day > 31) | (hour > 23) | (minute > 59)
    is_event = (flag >= 2) & (flag <= 5) & ~fb & ~fbad
    mk_bad = fb | fbad | nb | nbad | (flag > 6) | (time_bad & ~is_event)
    flag = np.where(mk_bad, -1, flag)
    nsat = np.where(mk_bad, 0, nsat)

    # block of each line: index of the last marker at or before it (-1 before the first)
    blk = np.cumsum(is_mk) - 1
    idx = np.arange(n)
    nxt = np.append(mk[1:], n)
    blen = nxt - mk - 1
    pos = idx - mk[np.maximum(blk, 0)] - 1  # position inside the block (-1 for markers)
    inblk = (blk >= 0) & ~is_mk
    bflag = np.where(inblk, flag[np.maximum(blk, 0)], -2)
    bn = np.where(inblk, nsat[np.maximum(blk, 0)], 0)
    empty = lines.lens == 0
    systems = np.zeros(256, dtype=bool)
    for s in hp.obs_types:
        systems[ord(s)] = True
    ok_id, prn = _valid_sat_id(c0, c1, c2)
    known_sys = systems[c0]

    is_obs_blk = (bflag == 0) | (bflag == 1)
    # event (2-5) and cycle-slip (6) blocks: the first n lines belong to the record
    special = ((bflag >= 2) & (bflag <= 6)) & (pos < bn)
    cand = is_obs_blk & ok_id & known_sys
    # rank of a candidate satellite line within its block (1-based)
    cum = np.cumsum(cand)
    rank = cum - cum[mk][np.maximum(blk, 0)]  # a marker line is never a candidate
    used = cand & (rank <= bn)
    # incomplete last line of a file that does not end in a newline: truncated
    last_incomplete = False
    if n and not lines.final_newline:
        ll = int(lines.lens[-1])
        last_incomplete = not (ll <= 3 or (ll - 3) % _F_WIDTH in (0, 14, 15))
        if last_incomplete:
            used[-1] = False
    # warnings for lines that belong nowhere
    leftover = ~is_mk & ~used & ~special & ~empty
    if last_incomplete:
        leftover[-1] = False
    unknown = leftover & is_obs_blk & ok_id & ~known_sys
    beyond = leftover & is_obs_blk & cand
    garbage = leftover & ~unknown & ~beyond & ~(bflag == -1)
    warn.add(
        "satellite records of systems not declared in the header skipped",
        lines.lineno(np.flatnonzero(unknown)),
    )
    warn.add(
        "satellite records beyond the epoch's satellite count skipped",
        lines.lineno(np.flatnonzero(beyond)),
    )
    warn.add("unreadable lines skipped", lines.lineno(np.flatnonzero(garbage)))
    warn.add("unreadable epoch lines: epoch skipped", lines.lineno(mk[mk_bad]))

    # epochs kept
    used_cnt = np.bincount(blk[used], minlength=nmk) if used.any() else np.zeros(nmk, np.int64)
    obs_mk = (flag == 0) | (flag == 1)
    keep = obs_mk.copy()
    # The last epoch has fewer records than declared: a truncated file, unless the line is
    # complete and earlier epochs are short as well (a writer that miscounts, e.g. Spirent).
    other_short = bool(np.any(obs_mk[:-1] & (used_cnt[:-1] < nsat[:-1])))
    if state is not None:
        other_short = other_short or state["short"]
        state["short"] = state["short"] or bool(np.any(obs_mk & (used_cnt < nsat)))
        state.setdefault("first_mk", int(lines.lineno(int(mk[0]))))
    final = state is None or state["final"]
    last_short = nmk and obs_mk[-1] and used_cnt[-1] < nsat[-1]
    if final and nmk and obs_mk[-1] and (last_incomplete or (last_short and not other_short)):
        keep[-1] = False
        warn.plain.append(f"truncated last epoch at line {lines.lineno(mk[-1])} dropped")
    short = keep & (used_cnt < nsat)
    warn.add("epochs with fewer satellite records than declared (kept)", lines.lineno(mk[short]))
    # events
    events: list[tuple[int, int, list[str]]] = []
    for k in np.flatnonzero(is_event & ~mk_bad).tolist():
        i0 = int(mk[k])
        cnt = int(min(nsat[k], blen[k]))
        txt = [lines.text(i) for i in range(i0 + 1, i0 + 1 + cnt)]
        if cnt < nsat[k]:
            warn.plain.append(
                f"event record at line {lines.lineno(i0)}: {cnt} of {nsat[k]} lines present"
            )
        if any(t[60:].strip() == "SYS / # / OBS TYPES" for t in txt):
            warn.plain.append(
                f"observation types redefined in the event at line {lines.lineno(i0)}: ignored"
            )
        events.append((int(lines.lineno(i0)), int(flag[k]), txt))

    epoch_of_mk = np.cumsum(keep) - 1
    n_ep = int(keep.sum())
    if n_ep == 0 and state is not None:
        state.setdefault("events", []).extend(events)
        return None
    if n_ep == 0:
        raise InputFileError(path, "no readable observation epoch", lines.lineno(int(mk[0])))
    used &= keep[np.maximum(blk, 0)]
    uidx = np.flatnonzero(used)
    ep_of_line = epoch_of_mk[blk[uidx]]
    t_parts = tuple(a[keep] for a in (year, month, day, hour, minute, np.nan_to_num(sec)))
    clock_k = np.where(clkbad, np.nan, clock)[keep]
    flags = flag[keep]
    sats, values, lli, ssi = _scatter_v3(lines, hp.obs_types, uidx, ep_of_line, c0, prn, n_ep, warn)
    return (t_parts, flags, clock_k, sats, values, lli, ssi, events, dict(hp.obs_types))


def _next_piece(f, buf: bytes, want: int, marker: bytes) -> tuple[bytes, bytes, bool]:  # noqa: ANN001
    """The next piece of a file read in chunks: ``f`` (binary) read on in blocks of
    :data:`STREAM_CHUNK_BYTES` until ``buf`` holds at least ``want`` bytes and a ``marker``;
    returns (the text up to the line end before the last ``marker``, the rest, False), or at
    the end of the file (all of ``buf``, empty, True)."""
    while len(buf) < want or buf.rfind(marker) < 0:
        more = f.read(STREAM_CHUNK_BYTES)
        if not more:
            return buf, b"", True
        buf += more
    cut = buf.rfind(marker) + 1
    return buf[:cut], buf[cut:], False


def _v3_parts(
    f,  # noqa: ANN001 - binary file positioned after the text ``body``
    body: bytes,
    first_lineno: int,
    hp: _HeaderParser,
    warn: _Warnings,
    path: str,
    keep_codes: Mapping[str, Collection[str]] | None,
    events: list,
) -> Iterator[tuple]:
    """:func:`_read_v3` of a file read in chunks of whole epochs (each cut before a ``>``
    line) of about :data:`STREAM_CHUNK_BYTES`, one result per chunk with an observation
    epoch (:func:`_keep`'s tuple and the scale factors applied), ``keep_codes`` applied; the
    event records go to ``events`` as they are met."""
    state: dict = {"final": False, "short": False}
    buf, lineno, n_parts = body, first_lineno, 0
    while True:
        piece, buf, eof = _next_piece(f, buf, STREAM_CHUNK_BYTES, b"\n>")
        state["final"] = eof
        lines = _Lines(piece, lineno)
        lineno += lines.n
        del piece
        res = _read_v3(lines, hp, warn, path, state)
        del lines
        events += state.pop("events", [])
        if res is not None:
            events += res[7]
            obs_types = dict(hp.obs_types)
            scale = _apply_scale(hp, 3.0, obs_types, res[4])
            n_parts += 1
            part = (*_keep(res, obs_types, keep_codes), scale)
            del res
            yield part
            del part
        if eof:
            break
    if not n_parts:
        raise InputFileError(path, "no readable observation epoch", state.get("first_mk"))


def _select_codes(
    obs_types: dict, values: dict, lli: dict, ssi: dict, keep_codes: Mapping[str, Collection[str]]
) -> None:
    """Keep only the observation types of ``keep_codes`` of each system, in place."""
    for sys_, types in list(obs_types.items()):
        if sys_ not in keep_codes or sys_ not in values:
            continue
        cols = [i for i, c in enumerate(types) if c in keep_codes[sys_]]
        obs_types[sys_] = [types[i] for i in cols]
        values[sys_] = np.ascontiguousarray(values[sys_][:, :, cols])
        lli[sys_] = np.ascontiguousarray(lli[sys_][:, :, cols])
        ssi[sys_] = np.ascontiguousarray(ssi[sys_][:, :, cols])


def _keep(res: tuple, obs_types: dict, keep_codes: Mapping[str, Collection[str]] | None) -> tuple:
    """A chunk's result with only the codes of ``keep_codes`` (the observation types last)."""
    t_parts, flags, clock, sats, values, lli, ssi, _, _ = res
    if keep_codes is not None:
        _select_codes(obs_types, values, lli, ssi, keep_codes)
    return t_parts, flags, clock, sats, values, lli, ssi, obs_types


_CHUNK_BYTES = 8_000_000  # size of the byte matrix decoded at once (bounds memory use)


def _parse_records_v3(
    lines: _Lines, li: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Decode the k observations of the RINEX 3 satellite lines li, in chunks."""
    step = max(1, _CHUNK_BYTES // (_F_WIDTH * k))
    parts = []
    for a in range(0, li.size, step):
        sub = li[a : a + step]
        mat = lines.matrix(sub, _F_WIDTH * k, offset=3).reshape(sub.size, k, _F_WIDTH)
        parts.append(_parse_obs_fields(mat))
    if len(parts) == 1:
        return parts[0]
    v, l_, s_, bad = zip(*parts, strict=True)
    return np.concatenate(v), np.concatenate(l_), np.concatenate(s_), np.concatenate(bad)


def _scatter_v3(
    lines: _Lines,
    obs_types: dict[str, list[str]],
    uidx: np.ndarray,
    ep_of_line: np.ndarray,
    c0: np.ndarray,
    prn: np.ndarray,
    n_ep: int,
    warn: _Warnings,
) -> tuple[dict, dict, dict, dict]:
    sats: dict[str, list[str]] = {}
    values: dict[str, np.ndarray] = {}
    lli: dict[str, np.ndarray] = {}
    ssi: dict[str, np.ndarray] = {}
    sys_of = c0[uidx]
    for sys, types in obs_types.items():
        k = len(types)
        sel = np.flatnonzero(sys_of == ord(sys))
        li = uidx[sel]
        ep = ep_of_line[sel]
        if li.size and k:
            v, l_, s_, bad = _parse_records_v3(lines, li, k)
            if bad.any():
                warn.add("satellite records with unreadable fields skipped", lines.lineno(li[bad]))
                good = ~bad
                li, ep, v, l_, s_ = li[good], ep[good], v[good], l_[good], s_[good]
        else:
            v = np.zeros((0, k))
            l_ = s_ = np.zeros((0, k), dtype=np.int8)
            li = li[:0]
            ep = ep[:0]
        p = prn[li]
        uniq = np.unique(p)
        si = np.searchsorted(uniq, p)
        _check_dup(ep, si, uniq.size, li, lines, warn)
        sats[sys] = [f"{sys}{x:02d}" for x in uniq.tolist()]
        values[sys] = np.full((n_ep, uniq.size, k), np.nan)
        lli[sys] = np.zeros((n_ep, uniq.size, k), dtype=np.int8)
        ssi[sys] = np.zeros((n_ep, uniq.size, k), dtype=np.int8)
        values[sys][ep, si] = v
        lli[sys][ep, si] = l_
        ssi[sys][ep, si] = s_
    return sats, values, lli, ssi


def _check_dup(
    ep: np.ndarray, si: np.ndarray, nsat: int, li: np.ndarray, lines: _Lines, warn: _Warnings
) -> None:
    if ep.size < 2:
        return
    key = ep * max(nsat, 1) + si
    order = np.argsort(key, kind="stable")
    ks = key[order]
    dup = np.flatnonzero(ks[1:] == ks[:-1]) + 1
    if dup.size:
        warn.add(
            "duplicate satellite records in one epoch (the later one kept)",
            lines.lineno(li[order[dup]]),
        )


# ---------------------------------------------------------------------------------------------
# RINEX 2


def _epoch_v2(line: bytes) -> tuple | None:
    """Parse a RINEX 2 epoch line; None if the line does not have that layout."""
    if len(line) < 32 or line[28:29] not in b" 0123456":
        return None
    try:
        flag = int(line[28:29]) if line[28:29] != b" " else 0  # blank flag: 0 (OK)
        ns = int(line[29:32])
    except ValueError:
        return None
    head = line[:26]
    if 2 <= flag <= 5 and not head.strip():
        return (None, flag, ns, math.nan)
    if line[0:1] != b" " or any(line[j : j + 1] != b" " for j in (3, 6, 9, 12)):
        return None
    try:
        yy, mo, dd, hh, mi = (int(line[j : j + 3]) for j in (0, 3, 6, 9, 12))
        sec = float(line[15:26])
    except ValueError:
        return None
    if not (1 <= mo <= 12 and 1 <= dd <= 31 and 0 <= hh <= 23 and 0 <= mi <= 59 and sec < 61):
        return None
    year = yy + (1900 if yy >= 80 else 2000) if yy < 100 else yy
    clk = math.nan
    if len(line) > 68:
        c = _float_or_none(line[68:80].decode("latin-1"))
        if c is not None:
            clk = c
    return ((year, mo, dd, hh, mi, sec), flag, ns, clk)


def _record_like_v2(line: bytes) -> bool:
    """Whether ``line`` has the layout of a RINEX 2 observation record line: 16-character
    fields, each blank or an F14.3 value (its point in column 11) with blank or digit LLI/SSI.
    An epoch line, damaged or not, does not (its date fields have no point there)."""
    for a in range(0, len(line.rstrip()), _F_WIDTH):
        fld = line[a : a + _F_WIDTH]
        val = fld[:14]
        if val.strip() and (val[10:11] != b"." or _float_or_none(val.decode("latin-1")) is None):
            return False
        if fld[14:].strip(b" 0123456789"):
            return False
    return True


def _read_v2(
    lines: _Lines,
    hp: _HeaderParser,
    warn: _Warnings,
    path: str,
    fsys: str,
    state: dict | None = None,
) -> tuple | None:
    """The records of the RINEX 2 data lines ``lines``. ``state``: None for a whole file; for
    a chunk (:func:`_v2_parts`) a dict carried from chunk to chunk — ``final`` (the last
    chunk), ``typesets`` and ``cur`` (the observation type sets so far, the one in use),
    ``seen`` (an earlier chunk had an epoch) — to which ``stop`` is set: the first line not
    used, where an epoch begins whose end (or the line after it) is not in the chunk; None is
    returned for a chunk without an observation epoch."""
    L = lines.lines
    n = lines.n
    final = state is None or state["final"]
    typesets: list[list[str]] = state["typesets"] if state else [list(hp.types_v2 or [])]
    cur = state["cur"] if state else 0
    stop = n
    ep_time: list[tuple] = []
    ep_flag: list[int] = []
    ep_clock: list[float] = []
    rec_start: list[int] = []  # first line of each satellite record
    rec_ep: list[int] = []
    rec_sat: list[str] = []
    rec_ts: list[int] = []
    events: list[tuple[int, int, list[str]]] = []
    default_sys = fsys if fsys != "M" else "G"

    def resync(j: int) -> int:
        while j < n and _epoch_v2(L[j]) is None:
            j += 1
        return j

    i = 0
    while i < n:
        line = L[i]
        if not line.strip():
            i += 1
            continue
        ep = _epoch_v2(line)
        if ep is None:
            j = resync(i + 1)
            if j >= n and not final:
                stop = i
                break
            if j >= n and not ep_time and not (state and state["seen"]):
                raise InputFileError(path, "cannot read an epoch line", lines.lineno(i))
            # observation records after the unreadable line: it was an epoch line, and that
            # one epoch is lost; otherwise stray lines between epochs (nothing lost)
            if any(L[x].strip() and _record_like_v2(L[x]) for x in range(i + 1, j)):
                kind = "damaged epoch lines: that epoch skipped (resynchronised at the next one)"
            else:
                kind = "unreadable lines skipped (resynchronised at the next epoch line)"
            warn.add(kind, [lines.lineno(i)])
            i = j
            continue
        tparts, flag, ns, clk = ep
        if not final and i + 1 + ns >= n:  # the record (or the line after it) beyond the chunk
            stop = i
            break
        if 2 <= flag <= 5:
            cnt = min(ns, n - i - 1)
            txt = [lines.text(j) for j in range(i + 1, i + 1 + cnt)]
            if cnt < ns:
                warn.plain.append(
                    f"event record at line {lines.lineno(i)}: {cnt} of {ns} lines present"
                )
            events.append((int(lines.lineno(i)), flag, txt))
            if any(t[60:].strip() == "# / TYPES OF OBSERV" for t in txt):
                sub = _HeaderParser(path, warn)
                for j, t in enumerate(txt):
                    sub.feed(t, int(lines.lineno(i + 1 + j)))
                if sub.types_v2:
                    typesets.append(list(sub.types_v2))
                    cur = len(typesets) - 1
            i += 1 + ns
            continue
        k = len(typesets[cur])
        nl_rec = max(1, -(-k // 5))
        ncont = (ns - 1) // 12 if ns > 0 else 0
        end = i + 1 + ncont + ns * nl_rec
        if not final and end >= n:
            stop = i
            break
        if end > n:
            warn.plain.append(f"truncated last epoch at line {lines.lineno(i)} dropped")
            break
        if end == n and not lines.final_newline and flag != 6:
            last = L[n - 1]
            ll = len(last)
            if ll and ll % _F_WIDTH not in (0, 14, 15):
                warn.plain.append(f"truncated last epoch at line {lines.lineno(i)} dropped")
                break
        satstr = line[32:68].ljust(36)
        for j in range(ncont):
            satstr += L[i + 1 + j][32:68].ljust(36)
        sats = []
        okl = True
        for j in range(ns):
            s = satstr[3 * j : 3 * j + 3].decode("latin-1")
            sy = s[0] if s[0] != " " else default_sys
            try:
                pn = int(s[1:3])
            except ValueError:
                okl = False
                break
            if not sy.isalpha() or pn <= 0:
                okl = False
                break
            sats.append(f"{sy}{pn:02d}")
        # the line after the record must start the next epoch (or be blank / end of file);
        # another observation record there means the satellite count is wrong, anything else
        # (a damaged epoch line) is left to the next turn, which skips just that epoch
        e2 = end
        while e2 < n and not L[e2].strip():
            e2 += 1
        if not final and e2 >= n:
            stop = i
            break
        if not okl or (e2 < n and _epoch_v2(L[e2]) is None and _record_like_v2(L[e2])):
            j = resync(i + 1 + ncont)
            if j >= n and not final:
                stop = i
                break
            warn.add(
                "epochs whose records do not match their satellite list skipped", [lines.lineno(i)]
            )
            i = j
            continue
        if flag != 6:
            e = len(ep_time)
            ep_time.append(tparts)
            ep_flag.append(flag)
            ep_clock.append(clk)
            r0 = i + 1 + ncont
            rec_start.extend(range(r0, r0 + ns * nl_rec, nl_rec))
            rec_ep.extend([e] * ns)
            rec_sat.extend(sats)
            rec_ts.extend([cur] * ns)
        i = end
    if state is not None:
        state.update(cur=cur, stop=stop)
        state["seen"] = state["seen"] or bool(ep_time)
    n_ep = len(ep_time)
    if final and len(typesets) > 1:
        warn.plain.append(f"observation types redefined inside the file: {len(typesets)} sets")
    if n_ep == 0 and state is not None:
        state.setdefault("events", []).extend(events)
        return None
    if n_ep == 0:
        raise InputFileError(path, "no readable observation epoch", lines.lineno(0))
    # observation types: union of all type sets (so far), in order of appearance
    union = _union(typesets)
    ku = len(union)
    starts = np.asarray(rec_start, dtype=np.int64)
    r_ep = np.asarray(rec_ep, dtype=np.int64)
    r_ts = np.asarray(rec_ts, dtype=np.int64)
    nrec = starts.size
    vals = np.full((nrec, ku), np.nan)
    llis = np.zeros((nrec, ku), dtype=np.int8)
    ssis = np.zeros((nrec, ku), dtype=np.int8)
    badr = np.zeros(nrec, dtype=bool)
    for t, ts in enumerate(typesets):
        sel = np.flatnonzero(r_ts == t)
        if not sel.size or not ts:
            continue
        k = len(ts)
        nlr = max(1, -(-k // 5))
        cols = np.array([union.index(x) for x in ts])
        step = max(1, _CHUNK_BYTES // (_V2_LINE * nlr))
        for a in range(0, sel.size, step):
            sub = sel[a : a + step]
            li = (starts[sub, None] + np.arange(nlr)).ravel()
            mat = lines.matrix(li, _V2_LINE).reshape(sub.size, nlr * _V2_LINE)
            mat = np.ascontiguousarray(mat[:, : _F_WIDTH * k]).reshape(sub.size, k, _F_WIDTH)
            v, l_, s_, bad = _parse_obs_fields(mat)
            vals[sub[:, None], cols] = v
            llis[sub[:, None], cols] = l_
            ssis[sub[:, None], cols] = s_
            badr[sub] = bad
    if badr.any():
        warn.add("satellite records with unreadable fields skipped", lines.lineno(starts[badr]))
    good = ~badr
    sat_arr = np.asarray(rec_sat)
    sys_arr = np.asarray([s[0] for s in rec_sat]) if nrec else np.zeros(0, dtype="<U1")
    systems = sorted(set(sys_arr[good].tolist())) if nrec else []
    if fsys != "M" and fsys not in systems:
        systems.append(fsys)
    sats: dict[str, list[str]] = {}
    values: dict[str, np.ndarray] = {}
    lli: dict[str, np.ndarray] = {}
    ssi: dict[str, np.ndarray] = {}
    for sy in systems:
        sel = np.flatnonzero(good & (sys_arr == sy))
        names = sat_arr[sel]
        uniq = np.unique(names)
        si = np.searchsorted(uniq, names)
        ep = r_ep[sel]
        _check_dup(ep, si, uniq.size, starts[sel], lines, warn)
        sats[sy] = uniq.tolist()
        shape = (n_ep, uniq.size, ku)
        values[sy] = np.full(shape, np.nan)
        lli[sy] = np.zeros(shape, dtype=np.int8)
        ssi[sy] = np.zeros(shape, dtype=np.int8)
        values[sy][ep, si] = vals[sel]
        lli[sy][ep, si] = llis[sel]
        ssi[sy][ep, si] = ssis[sel]
    tp = np.asarray([t for t in ep_time], dtype=np.float64)
    t_parts = (
        tp[:, 0].astype(np.int64),
        tp[:, 1].astype(np.int64),
        tp[:, 2].astype(np.int64),
        tp[:, 3].astype(np.int64),
        tp[:, 4].astype(np.int64),
        tp[:, 5],
    )
    obs_types = {sy: list(union) for sy in systems}
    return (
        t_parts,
        np.asarray(ep_flag, dtype=np.int8),
        np.asarray(ep_clock, dtype=np.float64),
        sats,
        values,
        lli,
        ssi,
        events,
        obs_types,
    )


def _union(typesets: list[list[str]]) -> list[str]:
    """The observation types of all type sets, in order of appearance."""
    union: list[str] = []
    for ts in typesets:
        union.extend(t for t in ts if t not in union)
    return union


def _v2_parts(
    f,  # noqa: ANN001 - binary file positioned after the text ``body``
    body: bytes,
    first_lineno: int,
    hp: _HeaderParser,
    warn: _Warnings,
    path: str,
    fsys: str,
    keep_codes: Mapping[str, Collection[str]] | None,
    events: list,
    state: dict,
) -> Iterator[tuple]:
    """:func:`_read_v2` of a file read in chunks of about :data:`STREAM_CHUNK_BYTES` of
    lines; an epoch not complete in a chunk is carried over to the next. One result per chunk
    with an observation epoch (:func:`_keep`'s tuple and the scale factors applied),
    ``keep_codes`` applied; the event records go to ``events``; ``state`` (:func:`_read_v2`'s)
    is filled."""
    state.update(final=False, typesets=[list(hp.types_v2 or [])], cur=0, seen=False)
    buf, lineno, n_parts = body, first_lineno, 0
    want = STREAM_CHUNK_BYTES
    while True:
        piece, buf, eof = _next_piece(f, buf, want, b"\n")
        state["final"] = eof
        lines = _Lines(piece, lineno)
        del piece
        res = _read_v2(lines, hp, warn, path, fsys, state)
        stop = state["stop"]
        events += state.pop("events", [])
        if not eof:
            rest = lines.lines[stop:]
            buf = b"".join(ln + b"\n" for ln in rest) + buf
            # nothing used: a longer chunk (an epoch longer than the chunk)
            want = len(buf) + STREAM_CHUNK_BYTES if stop == 0 else STREAM_CHUNK_BYTES
        lineno += stop
        del lines
        if res is not None:
            events += res[7]
            obs_types = res[8]
            scale = _apply_scale(hp, 2.0, obs_types, res[4])
            n_parts += 1
            part = (*_keep(res, obs_types, keep_codes), scale)
            del res
            yield part
            del part
        if eof:
            break
    if not n_parts:
        raise InputFileError(path, "no readable observation epoch", first_lineno)
