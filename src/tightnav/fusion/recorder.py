"""The filter's output: the row columns declared once (:data:`COLUMNS`), the storage of the
rows, the derived columns, :class:`TcSolution` and the status values.

Every output row of a run — a recorded epoch, an INS row between epochs — is written by
:func:`record` from the filter's :class:`~tightnav.fusion.filter.OutputState` into an
:class:`OutputRows` block (:data:`ROWS_BLOCK` rows); :func:`finish_rows` derives the antenna
position, Euler angles and local-frame sigmas of a block at once. :data:`COLUMNS` declares each
column once — name, per-row shape, unit, meaning, its solution-CSV name (extra columns with a
unit suffix), the state block whose smoothed error corrects it, and whether rows between two
epochs hold its value — and everything else reads that declaration: the block storage, the
:class:`TcSolution` fields, the smoother's corrections (:func:`apply_smoothed`), the rows
between smoothed epochs (:mod:`tightnav.fusion.densify`) and the CSV columns
(:meth:`TcSolution.to_solution`). SI units inside: GPS s, m, m/s, rad.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, make_dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..frames import C_e_enu, C_e_n, ecef_to_geodetic
from ..imu.buffer import ImuBuffer
from ..rotation import dcm_to_euler321
from ..units import G0_MPS2
from . import robust
from .kernels import innovation_summary_nb
from .layout import ATT, POS, VEL, StateLayout
from .models.base import KINDS, kinds_with

if TYPE_CHECKING:
    from .filter import OutputState

__all__ = [
    "COLUMNS",
    "ROWS_BLOCK",
    "STATUS_DGPS",
    "STATUS_IMU_END",
    "STATUS_INS",
    "STATUS_LC",
    "STATUS_PREDICTED",
    "STATUS_RTK_FIX",
    "STATUS_RTK_FLOAT",
    "STATUS_TC",
    "UPDATED_STATUSES",
    "Column",
    "OutputRows",
    "TcSolution",
    "apply_smoothed",
    "euler_jacobian",
    "finish_rows",
    "new_rows",
    "output_times_fn",
    "record",
]

STATUS_TC = "tc"  #: updated with GNSS measurements (tightly coupled)
STATUS_LC = "lc"  #: updated with a position/velocity fix (loosely coupled)
STATUS_INS = "ins"  #: no usable measurement: INS only
#: tightly coupled against a base (``gnss.differential``): double-differenced code and
#: Doppler (``dgps``), plus carrier phase with the ambiguities float (``rtk-float``) or fixed
#: to integers (``rtk-fix``) — the modes of the GNSS-only filter (:mod:`tightnav.fusion.rtk`)
STATUS_DGPS = "dgps"
STATUS_RTK_FLOAT = "rtk-float"
STATUS_RTK_FIX = "rtk-fix"
#: the statuses of an updated epoch (a solution row's ``mode``; every other row is ``ins``)
UPDATED_STATUSES = (STATUS_TC, STATUS_LC, STATUS_DGPS, STATUS_RTK_FLOAT, STATUS_RTK_FIX)
STATUS_IMU_END = "imu-end"  #: IMU data ended before the epoch (not output)
#: a row between GNSS epochs (``output_rate_hz`` of :func:`~tightnav.fusion.engine.run_tc`):
#: the INS prediction
STATUS_PREDICTED = "predicted"


#: deg/h per rad/s and m/s² per mg: the CSV carries the biases in datasheet units
DEG_H_PER_RADPS = 180.0 / math.pi * 3600.0
MG_MPS2 = 1e-3 * G0_MPS2


@dataclass(frozen=True)
class Column:
    """One output column (module docstring)."""

    name: str  #: attribute of :class:`TcSolution` (and key of a row block)
    shape: tuple[int | str, ...]  #: per row; ``"isb"``: one per ISB state
    unit: str
    doc: str
    #: ``"raw"``: recorded per row; ``"derived"``: computed per block by :func:`finish_rows`;
    #: ``"internal"``: recorded, used by :func:`finish_rows` and dropped
    stage: str = "raw"
    dtype: str = "f8"
    #: extra solution-CSV column(s): a name, or a pattern with ``{axis}`` (x, y, z),
    #: ``{system}`` (the clock system of each ISB) or ``{pair}`` (ne, eu, un); None: not an
    #: extra column
    csv: str | None = None
    #: factor from the stored value to the CSV's unit (e.g. 1e6 for ppm)
    csv_scale: float = 1.0
    #: the state block whose smoothed error is added (``ISB``: the ISB states)
    smooth_block: str | None = None
    #: rows between two epochs hold the earlier epoch's value (biases, clocks, …)
    held: bool = False
    #: written to the CSV only when some value is finite / non-empty (e.g. scale factors)
    optional: bool = False
    #: written to the CSV exactly when that (optional) column is
    optional_with: str | None = None


#: Every column of the output rows, declared once (module docstring).
COLUMNS: tuple[Column, ...] = (
    Column("t_gps_s", (), "s", "time of the state (signal reception time), GPS s"),
    Column("t_rx_gps_s", (), "s", "receiver time tag of the epoch (other rows: the state time)"),
    Column("r_eb_e", (3,), "m", "IMU position, ECEF"),
    Column("v_eb_e", (3,), "m/s", "IMU velocity, ECEF"),
    Column("C_b_e", (3, 3), "", "body-to-ECEF attitude", stage="internal"),
    Column(
        "accel_bias_mps2",
        (3,),
        "m/s²",
        "accelerometer bias estimate",
        csv="accel_bias_{axis}_mg",
        csv_scale=1.0 / MG_MPS2,
        smooth_block="BA",
        held=True,
    ),
    Column(
        "gyro_bias_radps",
        (3,),
        "rad/s",
        "gyro bias estimate",
        csv="gyro_bias_{axis}_deg_h",
        csv_scale=DEG_H_PER_RADPS,
        smooth_block="BG",
        held=True,
    ),
    Column(
        "accel_scale",
        (3,),
        "",
        "accelerometer scale-factor estimate (NaN: not estimated)",
        csv="accel_scale_{axis}_ppm",
        csv_scale=1e6,
        smooth_block="SA",
        held=True,
        optional=True,
    ),
    Column(
        "gyro_scale",
        (3,),
        "",
        "gyro scale-factor estimate (NaN: not estimated)",
        csv="gyro_scale_{axis}_ppm",
        csv_scale=1e6,
        smooth_block="SG",
        held=True,
        optional=True,
    ),
    Column(
        "clock_m",
        (),
        "m",
        "receiver clock of the reference system",
        csv="clock_m",
        smooth_block="CLK",
        held=True,
    ),
    Column(
        "clock_drift_mps",
        (),
        "m/s",
        "receiver clock drift",
        csv="clock_drift_mps",
        smooth_block="CLKD",
        held=True,
    ),
    Column(
        "isb_m",
        ("isb",),
        "m",
        "ISBs of the other clock systems",
        csv="isb_{system}_m",
        smooth_block="ISB",
        held=True,
    ),
    Column("P_nav", (9, 9), "", "covariance of the ATT, VEL, POS errors (ECEF)"),
    Column("num_sats", (), "", "satellites with an accepted measurement", dtype="i8"),
    Column("num_rejected", (), "", "measurement rows rejected (gate / zero weight)", dtype="i8"),
    Column(
        "status",
        (),
        "",
        "tc / lc / dgps / rtk-float / rtk-fix (updated), ins (coasting), predicted "
        "(between epochs)",
        dtype="U10",
    ),
    Column(
        "ratio",
        (),
        "",
        "ratio-test statistic of the ambiguity search (TC-RTK; NaN: no search)",
        csv="ratio",
        optional=True,
    ),
    Column(
        "num_fixed",
        (),
        "",
        "double-differenced ambiguities fixed (TC-RTK)",
        dtype="i8",
        csv="num_fixed",
        optional_with="ratio",
    ),
    Column(
        "age_s",
        (),
        "s",
        "age of the base data (TC against a base; NaN: none)",
        csv="age_s",
        optional=True,
    ),
    Column(
        "event",
        (),
        "",
        "what a supervisor did at the row: reset (integrity), heading (aligned); empty: none",
        dtype="U10",
        csv="event",
        optional=True,
    ),
    Column(
        "innov_rms_pr",
        (),
        "",
        "RMS standardised innovation of the 'pr' kinds "
        "(pseudoranges, positions); ~1 when consistent, NaN without an update",
    ),
    Column("innov_rms_rr", (), "", "the same for the 'rr' kinds (range rates, velocities)"),
    Column("innov_max_abs", (), "", "largest |standardised innovation| of the epoch"),
    Column(
        "num_downweighted",
        (),
        "",
        "rows down-weighted, not rejected, by the robust weighting",
        dtype="i8",
    ),
    Column("r_ea_e", (3,), "m", "antenna position, ECEF", stage="derived"),
    Column("rpy_rad", (3,), "rad", "roll, pitch, yaw w.r.t. NED", stage="derived"),
    Column("sd_enu_m", (3,), "m", "position sigmas east, north, up", stage="derived"),
    Column(
        "cov_enu_m2",
        (3,),
        "m²",
        "position covariances north-east, east-up, up-north (RTKLIB's off-diagonals)",
        stage="derived",
        csv="cov_{pair}_m2",
    ),
    Column("sd_v_enu_mps", (3,), "m/s", "velocity sigmas east, north, up", stage="derived"),
    Column("sd_att_ned_rad", (3,), "rad", "attitude-error sigmas about N, E, D", stage="derived"),
    Column("sd_rpy_rad", (3,), "rad", "sigmas of roll, pitch, yaw (first order)", stage="derived"),
)
_BY_NAME = {c.name: c for c in COLUMNS}
#: The covariance pairs of ``cov_enu_m2`` (east/north/up letters), in its order.
_COV_PAIRS = ("ne", "eu", "un")
_RAW = tuple(c for c in COLUMNS if c.stage in ("raw", "internal"))
_DERIVED = tuple(c for c in COLUMNS if c.stage == "derived")
#: The summary kinds of :data:`~tightnav.fusion.models.base.KINDS` per innovation column.
_SUMMARIES = (("innov_rms_pr", "pr"), ("innov_rms_rr", "rr"))


def _shape(c: Column, n: int, n_isb: int) -> tuple[int, ...]:
    return (n, *(n_isb if s == "isb" else s for s in c.shape))  # type: ignore[misc]


def new_rows(n: int, n_isb: int) -> dict[str, np.ndarray]:
    """A block of ``n`` raw rows (the raw and internal columns), empty (NaN, 0 or "")."""
    out = {}
    for c in _RAW:
        fill: Any = np.nan if c.dtype == "f8" else (0 if c.dtype == "i8" else "")
        out[c.name] = np.full(_shape(c, n, n_isb), fill, dtype=c.dtype)
    return out


def _solution_fields() -> list[tuple[str, Any, Any]]:
    """The fields of :class:`TcSolution`: the columns (minus internal), then the run facts."""
    cols = [(c.name, np.ndarray) for c in COLUMNS if c.stage != "internal" and c.name != "P_nav"]
    return [
        *cols,
        ("clock_systems", tuple, field(default=())),
        ("clock_jumps", list, field(default_factory=list)),
        ("imu_gaps", list, field(default_factory=list)),
        ("P_nav", object, field(default=None)),
        ("smoothed", bool, field(default=False)),
        ("events", list, field(default_factory=list)),
        ("report", object, field(default=None)),
        ("n_starved", int, field(default=0)),
        ("filled_columns", tuple, field(default=())),
    ]


def _n(self: Any) -> int:
    """Number of output rows."""
    return int(self.t_gps_s.shape[0])


def _to_solution(self: Any, point: str = "imu") -> object:
    """The rows as a :class:`tightnav.io.solution.Solution` (the solution-CSV contract):
    position of the IMU (``point="imu"``) or of the antenna (``"antenna"``), velocity of the
    IMU, attitude, sigmas, satellites used, ``mode`` = the status of an updated row
    (:data:`UPDATED_STATUSES`: ``tc``, ``lc``, ``dgps``, ``rtk-float``, ``rtk-fix``) or
    ``ins``, and the columns declared with a CSV name (:data:`COLUMNS`: clock, drift, biases,
    scale factors, ISBs; ratio, num_fixed, age_s against a base) as extra columns."""
    from ..io.solution import Solution
    from ..time import SECONDS_PER_WEEK

    if point not in ("imu", "antenna"):
        raise ValueError(f"point must be 'imu' or 'antenna', got {point!r}")
    week = np.floor(self.t_gps_s / SECONDS_PER_WEEK).astype(np.int64)
    extra: dict[str, np.ndarray] = {}
    written: set[str] = set()
    for c in COLUMNS:
        if c.csv is None:
            continue
        a = getattr(self, c.name)
        filled = c.name in self.filled_columns  # the run's models fill it: in every block
        if c.optional and not filled:
            if not (np.isfinite(a).any() if a.dtype.kind == "f" else (a != "").any()):
                continue
        if c.optional_with is not None and c.optional_with not in written:
            continue
        written.add(c.name)
        if "{axis}" in c.csv:
            for i, ax in enumerate("xyz"):
                extra[c.csv.format(axis=ax)] = a[:, i] * c.csv_scale
        elif "{pair}" in c.csv:
            for i, pair in enumerate(_COV_PAIRS):
                extra[c.csv.format(pair=pair)] = a[:, i] * c.csv_scale
        elif "{system}" in c.csv:
            for i, s in enumerate(self.clock_systems[1:]):
                extra[c.csv.format(system=s)] = a[:, i] * c.csv_scale
        else:
            extra[c.csv] = a * c.csv_scale if c.csv_scale != 1.0 else a
    mode = np.where(np.isin(self.status, UPDATED_STATUSES), self.status, "ins")
    return Solution(
        gps_week=week,
        gps_tow_s=self.t_gps_s - week * SECONDS_PER_WEEK,
        r_eb_e=self.r_eb_e if point == "imu" else self.r_ea_e,
        v_eb_e=self.v_eb_e,
        num_sats=self.num_sats,
        mode=mode,
        rpy_rad=self.rpy_rad,
        sd_enu_m=self.sd_enu_m,
        sd_v_enu_mps=self.sd_v_enu_mps,
        sd_rpy_rad=self.sd_rpy_rad,
        extra=extra,
    )


#: Output rows of the filter (arrays of length E, one per row; fields from :data:`COLUMNS`),
#: with the run's facts: ``clock_systems`` (reference first), ``clock_jumps`` ((t_rx, shift
#: m) repaired), ``imu_gaps`` ((start, end) GPS s bridged inside the processed span),
#: ``P_nav`` ((E, 9, 9) or None), ``smoothed`` (the rows are RTS-smoothed) and ``events``
#: ((t_rx, description) of what the supervisors did: heading alignment, resets), ``report``
#: (:class:`~tightnav.fusion.integrity.InnovationReport`: the standardised innovations per
#: row kind), ``n_starved`` (epochs whose robust weights were starved) and
#: ``filled_columns`` (optional columns the run's models fill: written in every block, e.g.
#: ``ratio`` of a TC-RTK run, so that the CSV blocks of one run have the same columns).
TcSolution = make_dataclass(
    "TcSolution",
    _solution_fields(),
    namespace={"n": property(_n), "to_solution": _to_solution, "__module__": __name__},
)
TcSolution.__doc__ = "Output rows of the filter; fields declared by :data:`COLUMNS`."


def solution_arrays(sol: Any) -> dict[str, np.ndarray]:
    """The per-row arrays of a :class:`TcSolution` (the columns it holds)."""
    return {
        c.name: getattr(sol, c.name)
        for c in COLUMNS
        if c.stage != "internal" and getattr(sol, c.name, None) is not None
    }


#: Output rows per block of :class:`OutputRows`.
ROWS_BLOCK = 4096


class OutputRows:
    """The output rows of a run, stored in blocks of :data:`ROWS_BLOCK`.

    ``keep_raw`` (the smoother needs the raw states and covariances of every epoch): blocks
    are kept as stored and finished at the end; otherwise each full block is finished at once
    (:func:`finish_rows`: antenna position, Euler angles, sigmas) and its 9×9 covariances dropped
    unless ``keep_P`` — about 0.4 kB per row, whatever the output rate. With ``sink`` every
    finished block is passed to it and only its epoch rows are kept (not the
    :data:`STATUS_PREDICTED` ones), so that IMU-rate output needs no memory per row.
    """

    def __init__(
        self,
        n_isb: int,
        lever_arm: np.ndarray,
        keep_raw: bool,
        keep_P: bool,
        sink: Callable[[dict[str, np.ndarray]], None] | None = None,
    ) -> None:
        if keep_raw and sink is not None:
            raise ValueError("rows for a sink are finished block by block: not with keep_raw")
        self._sink = sink
        self._n_isb = n_isb
        self._lever = lever_arm
        self._keep_raw = keep_raw
        self._keep_P = keep_P
        self._blocks: list[dict[str, np.ndarray]] = []
        self._cur = new_rows(ROWS_BLOCK, n_isb)
        self._j = 0
        self.n = 0

    def slot(self) -> tuple[dict[str, np.ndarray], int]:
        """The block and row index to store the next row in (then :meth:`commit`)."""
        if self._j == ROWS_BLOCK:
            self._close()
        return self._cur, self._j

    def commit(self) -> None:
        self._j += 1
        self.n += 1

    def _close(self) -> None:
        part = {k: v[: self._j] for k, v in self._cur.items()}
        if not self._keep_raw:
            finish_rows(part, self._lever)
            if not self._keep_P:
                del part["P_nav"]
            if self._sink is not None:
                if self._j:
                    self._sink(part)
                keep = part["status"] != STATUS_PREDICTED
                part = {k: v[keep] for k, v in part.items()}
        self._blocks.append(part)
        self._cur = new_rows(ROWS_BLOCK, self._n_isb)
        self._j = 0

    def result(self) -> dict[str, np.ndarray]:
        """All rows, concatenated (raw when ``keep_raw``, else finished)."""
        self._close()
        return {k: np.concatenate([b[k] for b in self._blocks]) for k in self._blocks[0]}


def output_times_fn(
    rate: float | str | None, imu: ImuBuffer
) -> Callable[[float, float], np.ndarray] | None:
    """The times of the rows between epochs for ``output_rate_hz`` (see
    :func:`~tightnav.fusion.engine.run_tc`): a function of (t_a, t_b) GPS s giving the times
    strictly inside, at least half an IMU interval from both ends; None for epochs only."""
    if rate is None:
        return None
    if rate == "imu":

        def at_samples(t_a: float, t_b: float) -> np.ndarray:
            m = 0.5 * imu.nominal_dt_s
            i0 = int(np.searchsorted(imu.t, t_a + m, side="right"))
            i1 = int(np.searchsorted(imu.t, t_b - m, side="left"))
            return imu.t[i0:i1]

        return at_samples
    if isinstance(rate, str) or not float(rate) > 0.0:
        raise ValueError(f"output_rate_hz must be a positive number or 'imu', got {rate!r}")
    step = 1.0 / float(rate)

    def on_grid(t_a: float, t_b: float) -> np.ndarray:
        m = 0.5 * imu.nominal_dt_s
        k0 = math.floor((t_a + m) / step) + 1
        k1 = math.ceil((t_b - m) / step) - 1
        return np.arange(k0, k1 + 1) * step if k1 >= k0 else np.zeros(0)

    return on_grid


def record(
    out: dict[str, np.ndarray],
    j: int,
    st: OutputState,
    t_tag: float,
    n_used: int,
    n_rej: int,
    status: str,
) -> None:
    """Store the filter's output state ``st`` as row ``j`` of the block ``out``
    (:meth:`OutputRows.slot`): the raw columns of :data:`COLUMNS`, the receiver tag ``t_tag``
    (GPS s), satellites used ``n_used``, rows rejected ``n_rej``, ``status`` and the summaries
    of the last update's standardised innovations. The derived columns are computed per block
    by :func:`finish_rows`."""
    out["t_gps_s"][j] = st.t_gps_s
    out["t_rx_gps_s"][j] = t_tag
    out["r_eb_e"][j] = st.r_eb_e
    out["v_eb_e"][j] = st.v_eb_e
    out["C_b_e"][j] = st.C_b_e
    out["accel_bias_mps2"][j] = st.accel_bias_mps2
    out["gyro_bias_radps"][j] = st.gyro_bias_radps
    if st.accel_scale is not None:
        out["accel_scale"][j] = st.accel_scale
        out["gyro_scale"][j] = st.gyro_scale
    if st.clock_m is not None:
        out["clock_m"][j] = st.clock_m
        out["clock_drift_mps"][j] = st.clock_drift_mps
        out["isb_m"][j] = st.isb_m
    out["P_nav"][j] = st.P_nav
    out["num_sats"][j] = n_used
    out["num_rejected"][j] = n_rej
    out["status"][j] = status
    v = st.innov
    if v is not None and v.size:
        g = st.gains
        rms, mx, n_down = innovation_summary_nb(
            v, st.innov_kind, _summary_table(), _NO_GAINS if g is None else g,
            robust.REJECTED_GAIN,
        )  # fmt: skip
        for (key, _), r in zip(_SUMMARIES, rms.tolist(), strict=True):
            if not math.isnan(r):
                out[key][j] = r
        out["innov_max_abs"][j] = mx
        if g is not None:
            out["num_downweighted"][j] = n_down


_NO_GAINS = np.zeros(0)
_SUMMARY_TABLES: dict[int, np.ndarray] = {}


def _summary_table() -> np.ndarray:
    """The kind-code tables of :data:`_SUMMARIES` stacked (G, kinds), per number of registered
    kinds (:func:`~tightnav.fusion.models.base.kinds_with`)."""
    n = len(KINDS)
    t = _SUMMARY_TABLES.get(n)
    if t is None:
        t = _SUMMARY_TABLES[n] = np.stack([kinds_with(summary=grp) for _, grp in _SUMMARIES])
    return t


def finish_rows(out: dict[str, np.ndarray], lever_arm: np.ndarray) -> None:
    """The derived columns of :data:`COLUMNS` (antenna position, Euler angles, local-frame
    sigmas) of all stored rows at once; the internal columns are dropped."""
    r, C = out["r_eb_e"], out.pop("C_b_e")
    E = r.shape[0]
    if E == 0:
        for c in _DERIVED:
            out[c.name] = np.zeros(_shape(c, 0, 0))
        return
    out["r_ea_e"] = r + np.einsum("eij,j->ei", C, lever_arm)
    L, lam, _ = ecef_to_geodetic(r)
    Cen = C_e_n(L, lam)
    Cenu = C_e_enu(L, lam)
    rpy = np.stack(dcm_to_euler321(Cen @ C), axis=-1).reshape(E, 3)
    out["rpy_rad"] = rpy
    P = out["P_nav"]

    def local_sd(R: np.ndarray, blk: slice) -> np.ndarray:
        Pl = R @ P[:, blk, blk] @ np.swapaxes(R, 1, 2)
        return np.sqrt(np.abs(np.diagonal(Pl, axis1=1, axis2=2)))

    out["sd_enu_m"] = local_sd(Cenu, POS)
    P_enu = Cenu @ P[:, POS, POS] @ np.swapaxes(Cenu, 1, 2)
    out["cov_enu_m2"] = np.stack([P_enu[:, 1, 0], P_enu[:, 0, 2], P_enu[:, 2, 1]], axis=-1)
    out["sd_v_enu_mps"] = local_sd(Cenu, VEL)
    out["sd_att_ned_rad"] = local_sd(Cen, ATT)
    J = euler_jacobian(rpy) @ Cen  # ∂rpy/∂δψ^e
    out["sd_rpy_rad"] = local_sd(J, ATT)


def apply_smoothed(
    sol: dict[str, np.ndarray], e: np.ndarray, layout: StateLayout
) -> None:  # fmt: skip
    """Add the smoothed errors ``e`` (rows × n) of the state blocks to the columns declared
    with a ``smooth_block`` (biases, scale factors, clock, drift, ISBs), in place; the
    navigation states are corrected by :func:`tightnav.fusion.smoother.apply_smoothed_errors`.
    """
    for c in COLUMNS:
        b = c.smooth_block
        if b is None:
            continue
        if b == "ISB":
            if layout.has_clock:
                sol[c.name] = sol[c.name] + e[:, layout.isb]
        elif b in layout:
            blk = e[:, layout[b]]
            sol[c.name] = sol[c.name] + (blk[:, 0] if c.shape == () else blk)


def held_columns() -> tuple[str, ...]:
    """The columns whose value rows between two epochs hold (:attr:`Column.held`)."""
    return tuple(c.name for c in COLUMNS if c.held)


def euler_jacobian(rpy: np.ndarray) -> np.ndarray:
    """∂(roll, pitch, yaw)/∂δψ^n for ``C_b_n → exp([δψ^n ×]) C_b_n`` at Euler 321 angles
    ``rpy`` (..., 3); returns (..., 3, 3).

    ``δψ^n = M δ(rpy)`` with the columns of ``M`` the roll axis ``R_z(ψ) R_y(θ) e_x``, the pitch
    axis ``R_z(ψ) e_y`` and the yaw axis ``e_z``; returns ``M⁻¹`` (pseudo-inverse at ±90° pitch).
    """
    rpy = np.asarray(rpy, dtype=np.float64)
    th, ps = rpy[..., 1], rpy[..., 2]
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    M = np.zeros(rpy.shape[:-1] + (3, 3))
    M[..., 0, 0], M[..., 1, 0], M[..., 2, 0] = ct * cp, ct * sp, -st
    M[..., 0, 1], M[..., 1, 1] = -sp, cp
    M[..., 2, 2] = 1.0
    # det M = cos θ: the inverse where it is not near 0, the pseudo-inverse there
    regular = np.abs(ct) > 1e-9
    if regular.all():
        return np.linalg.inv(M)
    out = np.linalg.pinv(M)
    out[regular] = np.linalg.inv(M[regular])
    return out
