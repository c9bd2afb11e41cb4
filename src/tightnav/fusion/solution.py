"""The filter's output: status values, :class:`TcSolution` and the storage of its rows.

The epoch loop (:func:`tightnav.fusion.engine.run_tc` / ``run_lc``) stores the raw state of
each output row with :func:`store_row` into an :class:`OutputRows` (blocks of
:data:`ROWS_BLOCK` rows); :func:`finish_rows` derives the antenna position, Euler angles and
local-frame sigmas of a block at once (:func:`euler_jacobian` for the roll/pitch/yaw sigmas);
:func:`output_times_fn` gives the times of the rows between GNSS epochs (``output_rate_hz``).
SI units: GPS s, m, m/s, rad.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..frames import C_e_enu, C_e_n, ecef_to_geodetic
from ..imu.buffer import ImuBuffer
from ..rotation import dcm_to_euler321
from . import robust
from .layout import ATT, POS, VEL
from .models.base import KINDS

if TYPE_CHECKING:
    from .filter import ErrorStateFilter

__all__ = [
    "ROWS_BLOCK",
    "STATUS_IMU_END",
    "STATUS_INS",
    "STATUS_LC",
    "STATUS_PREDICTED",
    "STATUS_TC",
    "OutputRows",
    "TcSolution",
    "euler_jacobian",
    "finish_rows",
    "output_times_fn",
    "store_row",
]

STATUS_TC = "tc"  #: updated with GNSS measurements (tightly coupled)
STATUS_LC = "lc"  #: updated with an SPP position/velocity (loosely coupled)
STATUS_INS = "ins"  #: no usable measurement: INS only
STATUS_IMU_END = "imu-end"  #: IMU data ended before the epoch (not output)
#: a row between GNSS epochs (``output_rate_hz`` of :func:`~tightnav.fusion.engine.run_tc`):
#: the INS prediction
STATUS_PREDICTED = "predicted"


@dataclass
class TcSolution:
    """Per-epoch output of the filter (arrays of length E)."""

    t_gps_s: np.ndarray  #: time of the state (signal reception time), GPS s
    t_rx_gps_s: np.ndarray  #: receiver time tag of the epoch (predicted rows: the state time)
    r_eb_e: np.ndarray  #: (E, 3) IMU position (m)
    v_eb_e: np.ndarray  #: (E, 3) IMU velocity (m/s)
    r_ea_e: np.ndarray  #: (E, 3) antenna position (m)
    rpy_rad: np.ndarray  #: (E, 3) roll, pitch, yaw w.r.t. NED
    accel_bias_mps2: np.ndarray  #: (E, 3)
    gyro_bias_radps: np.ndarray  #: (E, 3)
    clock_m: np.ndarray  #: (E,) receiver clock of the reference system (m)
    clock_drift_mps: np.ndarray  #: (E,)
    isb_m: np.ndarray  #: (E, n_sys − 1) ISBs of the other clock systems (m)
    sd_enu_m: np.ndarray  #: (E, 3) position sigmas east, north, up
    sd_v_enu_mps: np.ndarray  #: (E, 3)
    sd_att_ned_rad: np.ndarray  #: (E, 3) attitude-error sigmas about north, east, down
    sd_rpy_rad: np.ndarray  #: (E, 3) sigmas of roll, pitch, yaw (first order)
    num_sats: np.ndarray  #: (E,) satellites with an accepted pseudorange
    num_rejected: np.ndarray  #: (E,) measurement rows rejected (gate / zero weight)
    #: (E,) STATUS_TC / STATUS_LC (updated), STATUS_INS (coasting) or STATUS_PREDICTED (a row
    #: between epochs, with ``output_rate_hz``)
    status: np.ndarray
    #: (E,) RMS of the standardised pseudorange innovations ``δz / √diag(H P⁻ Hᵀ + R)`` of
    #: the epoch (nominal R, every row before robust weighting; LC: of the position rows);
    #: ~1 for a consistent filter, NaN without an update. Always of the forward pass.
    innov_rms_pr: np.ndarray
    #: (E,) the same for the range-rate rows (LC: the velocity rows)
    innov_rms_rr: np.ndarray
    #: (E,) largest |standardised innovation| of the epoch over all rows (NaN: no update)
    innov_max_abs: np.ndarray
    #: (E,) rows down-weighted but not rejected by the robust weighting (gain > 1)
    num_downweighted: np.ndarray
    clock_systems: tuple[str, ...] = ()
    clock_jumps: list[tuple[float, float]] = field(default_factory=list)  #: (t_rx, shift m)
    #: IMU gaps (start, end GPS s) inside the processed span: intervals longer than 1.5 times
    #: the nominal (or median) sample interval, bridged at the rates of the sample that ends
    #: the gap (for increments, those over its nominal interval: the samples were lost)
    imu_gaps: list[tuple[float, float]] = field(default_factory=list)
    P_nav: np.ndarray | None = None  #: (E, 9, 9) covariance of ATT, VEL, POS errors (ECEF)
    #: True when the rows are the RTS-smoothed states (states, biases, clocks and sigmas)
    smoothed: bool = False

    @property
    def n(self) -> int:
        """Number of output epochs."""
        return int(self.t_gps_s.shape[0])

    def to_solution(self, point: str = "imu") -> object:
        """The epochs as a :class:`tightnav.io.solution.Solution` (the solution-CSV contract):
        position of the IMU (``point="imu"``) or of the antenna (``"antenna"``), velocity of
        the IMU, attitude, sigmas, satellites used, ``mode`` = ``tc``, ``lc`` or ``ins``, and
        the clock, drift, biases and ISBs as extra columns."""
        from ..io.solution import Solution
        from ..time import SECONDS_PER_WEEK

        if point not in ("imu", "antenna"):
            raise ValueError(f"point must be 'imu' or 'antenna', got {point!r}")
        week = np.floor(self.t_gps_s / SECONDS_PER_WEEK).astype(np.int64)
        extra: dict[str, np.ndarray] = {
            "clock_m": self.clock_m,
            "clock_drift_mps": self.clock_drift_mps,
        }
        for i, ax in enumerate("xyz"):
            extra[f"accel_bias_{ax}_mps2"] = self.accel_bias_mps2[:, i]
            extra[f"gyro_bias_{ax}_radps"] = self.gyro_bias_radps[:, i]
        for i, s in enumerate(self.clock_systems[1:]):
            extra[f"isb_{s}_m"] = self.isb_m[:, i]
        return Solution(
            gps_week=week,
            gps_tow_s=self.t_gps_s - week * SECONDS_PER_WEEK,
            r_eb_e=self.r_eb_e if point == "imu" else self.r_ea_e,
            v_eb_e=self.v_eb_e,
            num_sats=self.num_sats,
            mode=np.where(np.isin(self.status, (STATUS_TC, STATUS_LC)), self.status, "ins"),
            rpy_rad=self.rpy_rad,
            sd_enu_m=self.sd_enu_m,
            sd_v_enu_mps=self.sd_v_enu_mps,
            sd_rpy_rad=self.sd_rpy_rad,
            extra=extra,
        )


def _out_arrays(E: int, n_isb: int) -> dict[str, np.ndarray]:
    nan3 = lambda: np.full((E, 3), np.nan)  # noqa: E731
    d = {
        "t_gps_s": np.full(E, np.nan),
        "t_rx_gps_s": np.full(E, np.nan),
        "r_eb_e": nan3(),
        "v_eb_e": nan3(),
        "C_b_e": np.full((E, 3, 3), np.nan),
        "accel_bias_mps2": nan3(),
        "gyro_bias_radps": nan3(),
        "clock_m": np.full(E, np.nan),
        "clock_drift_mps": np.full(E, np.nan),
        "isb_m": np.full((E, n_isb), np.nan),
        "P_nav": np.full((E, 9, 9), np.nan),
        "num_sats": np.zeros(E, dtype=np.int64),
        "num_rejected": np.zeros(E, dtype=np.int64),
        "status": np.full(E, "", dtype="U10"),
        "innov_rms_pr": np.full(E, np.nan),
        "innov_rms_rr": np.full(E, np.nan),
        "innov_max_abs": np.full(E, np.nan),
        "num_downweighted": np.zeros(E, dtype=np.int64),
    }
    return d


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
        self._cur = _out_arrays(ROWS_BLOCK, n_isb)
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
        self._cur = _out_arrays(ROWS_BLOCK, self._n_isb)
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


def store_row(
    out: dict[str, np.ndarray],
    j: int,
    flt: ErrorStateFilter,
    t_tag: float,
    n_used: int,
    n_rej: int,
    status: str,
) -> None:
    """Store the raw state of the filter ``flt`` as row ``j`` of the block ``out``
    (:meth:`OutputRows.slot`): state time and receiver tag ``t_tag`` (GPS s), position (m),
    velocity (m/s), C_b_e, biases (m/s², rad/s), clock (m), drift (m/s), ISBs (m), the 9×9
    navigation covariance, satellites used ``n_used``, rows rejected ``n_rej``, ``status`` and
    the summaries of the last update's standardised innovations. The derived outputs (antenna
    position, Euler angles, sigmas) are computed per block by :func:`finish_rows`."""
    sd = flt.sd
    lay = flt.layout
    out["t_gps_s"][j] = sd.t_gps_s
    out["t_rx_gps_s"][j] = t_tag
    out["r_eb_e"][j] = sd.r_eb_e
    out["v_eb_e"][j] = sd.v_eb_e
    out["C_b_e"][j] = sd.C_b_e
    out["accel_bias_mps2"][j] = flt.b_a
    out["gyro_bias_radps"][j] = flt.b_g
    if lay.has_clock:
        out["clock_m"][j] = flt.x[lay.index("CLK")]
        out["clock_drift_mps"][j] = flt.x[lay.index("CLKD")]
        out["isb_m"][j] = flt.x[lay.isb]
    out["P_nav"][j] = flt.P[:9, :9]
    out["num_sats"][j] = n_used
    out["num_rejected"][j] = n_rej
    out["status"][j] = status
    v = flt.last_innov
    if v is not None and v.size:
        kind = flt.last_kind
        for key, group in (("innov_rms_pr", "pr"), ("innov_rms_rr", "rr")):
            vk = v[np.isin(kind, [c for c, kd in KINDS.items() if kd.summary == group])]
            if vk.size:
                out[key][j] = math.sqrt(float(vk @ vk) / vk.size)
        out["innov_max_abs"][j] = float(np.abs(v).max())
        g = flt.last_gains
        if g is not None:
            out["num_downweighted"][j] = int(
                np.count_nonzero((g > 1.0) & (g < robust.REJECTED_GAIN))
            )


def finish_rows(out: dict[str, np.ndarray], lever_arm: np.ndarray) -> None:
    """Antenna position, Euler angles and local-frame sigmas of all stored epochs at once."""
    r, C = out["r_eb_e"], out.pop("C_b_e")
    E = r.shape[0]
    if E == 0:
        for k in ("r_ea_e", "rpy_rad", "sd_enu_m", "sd_v_enu_mps", "sd_att_ned_rad", "sd_rpy_rad"):
            out[k] = np.zeros((0, 3))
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
    out["sd_v_enu_mps"] = local_sd(Cenu, VEL)
    out["sd_att_ned_rad"] = local_sd(Cen, ATT)
    J = euler_jacobian(rpy) @ Cen  # ∂rpy/∂δψ^e
    out["sd_rpy_rad"] = local_sd(J, ATT)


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
    return np.linalg.pinv(M)
