"""Rows between the epochs of a smoothed solution, at the IMU rate.

The RTS smoother (:mod:`tightnav.fusion.smoother`) gives states at the GNSS epochs only. Between
two smoothed epochs ``k`` and ``k+1`` the rows here are the strapdown integration of the IMU
increments from epoch ``k``'s smoothed state with its smoothed biases
(:func:`tightnav.ins.mechanization.integrate_increments_nb`), and the closure — the difference
at ``t_{k+1}`` between that integration and epoch ``k+1``'s smoothed state — spread linearly
over the interval: ``r += f·Δr``, ``v += f·Δv``, ``C ← exp(f·[Δψ×]) C`` with ``f = (t − t_k) /
(t_{k+1} − t_k)``, so that the rows join both smoothed epochs exactly. Over 1 s of MEMS data the
closure is millimetres to centimetres.

Covariances between the epochs are interpolated linearly between the two smoothed epoch
covariances (the true smoothed covariance bulges slightly between updates: the sigmas of these
rows are a little optimistic in the middle of an interval). Biases, clock and drift are those of
epoch ``k``; the rows have status :data:`~tightnav.fusion.recorder.STATUS_PREDICTED` (mode
``ins`` in the solution CSV).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..frames import C_e_n, ecef_to_geodetic
from ..imu.buffer import ImuBuffer
from ..imu.data import ImuData
from ..ins.mechanization import integrate_increments_nb
from ..options import Options
from ..rotation import euler321_to_dcm, exp_so3, log_so3
from .kernels import interval_increments_nb
from .recorder import (
    COLUMNS,
    STATUS_PREDICTED,
    TcSolution,
    finish_rows,
    held_columns,
    new_rows,
    solution_arrays,
)

__all__ = ["densify"]


def _C_b_e(sol: TcSolution, k: int) -> np.ndarray:
    L, lam, _ = ecef_to_geodetic(sol.r_eb_e[k])
    return C_e_n(float(L), float(lam)).T @ euler321_to_dcm(*sol.rpy_rad[k])


def _interval_rows(
    sol: TcSolution, k: int, imu: ImuBuffer, options: Options, every: int
) -> dict[str, np.ndarray] | None:
    """The raw rows strictly between epochs ``k`` and ``k+1`` (None when there are none)."""
    t_a, t_b = float(sol.t_gps_s[k]), float(sol.t_gps_s[k + 1])
    if not imu.extend_to(t_b):
        return None
    imu.release_before(t_a)
    b_g = np.ascontiguousarray(sol.gyro_bias_radps[k], dtype=np.float64)
    b_a = np.ascontiguousarray(sol.accel_bias_mps2[k], dtype=np.float64)
    s_g, s_a = (np.nan_to_num(getattr(sol, n)[k]) for n in ("gyro_scale", "accel_scale"))
    a, u, d, end = interval_increments_nb(imu.t, imu.dt, imu.a, imu.u, b_g, b_a, s_g, s_a, t_a, t_b)
    m = d.shape[0]
    if m < 2:
        return None
    r = np.array(sol.r_eb_e[k], dtype=np.float64)
    v = np.array(sol.v_eb_e[k], dtype=np.float64)
    C = _C_b_e(sol, k)
    prev = np.zeros(7)
    out_r, out_v, out_C = np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3, 3))
    integrate_increments_nb(
        r, v, C, prev, a, u, d, options.filter.coning_sculling, True, out_r, out_v, out_C
    )
    # closure to the next smoothed epoch, spread linearly over the interval
    dr = sol.r_eb_e[k + 1] - r
    dv = sol.v_eb_e[k + 1] - v
    dpsi = log_so3(_C_b_e(sol, k + 1) @ C.T)
    half = 0.5 * float(np.median(d))
    keep = np.flatnonzero(end < t_b - half)[::every]
    if keep.size == 0:
        return None
    f = (end[keep] - t_a) / (t_b - t_a)
    n = keep.size
    rows = new_rows(n, sol.isb_m.shape[1])
    rows["t_gps_s"] = end[keep]
    rows["t_rx_gps_s"] = end[keep]
    rows["r_eb_e"] = out_r[keep] + f[:, None] * dr
    rows["v_eb_e"] = out_v[keep] + f[:, None] * dv
    rows["C_b_e"] = exp_so3(f[:, None] * dpsi) @ out_C[keep]
    for name in held_columns():  # biases, clocks …: epoch k's
        rows[name] = np.repeat(getattr(sol, name)[k : k + 1], n, axis=0)
    assert sol.P_nav is not None
    rows["P_nav"] = (1.0 - f)[:, None, None] * sol.P_nav[k] + f[:, None, None] * sol.P_nav[k + 1]
    rows["status"][:] = STATUS_PREDICTED
    return rows


def _epoch_row(sol: TcSolution, k: int) -> dict[str, np.ndarray]:
    """Epoch ``k`` of ``sol`` as a raw row (attitude matrix and covariance restored)."""
    raw = {c.name for c in COLUMNS if c.stage == "raw"} - {"P_nav"}
    row = {name: a[k : k + 1] for name, a in solution_arrays(sol).items() if name in raw}
    row["C_b_e"] = _C_b_e(sol, k)[None]
    assert sol.P_nav is not None
    row["P_nav"] = sol.P_nav[k : k + 1]
    return row


def densify(
    sol: TcSolution,
    imu: ImuData | ImuBuffer,
    options: Options,
    *,
    every: int = 1,
    row_sink: Callable[[TcSolution], None] | None = None,
    block_epochs: int = 60,
) -> TcSolution:
    """The epochs of ``sol`` (smoothed, with ``P_nav``: ``run_tc(..., smoother=True,
    store_covariance=True)``) and rows at every ``every``-th IMU sample between them (module
    docstring), in time order. ``imu``: the record the solution was computed from, whole or
    as an :class:`~tightnav.imu.buffer.ImuBuffer` over a new stream of it. With ``row_sink``
    the rows are handed over in blocks of ``block_epochs`` intervals and only the epochs are
    returned; otherwise everything is returned.
    """
    if sol.P_nav is None:
        raise ValueError("densify needs the epoch covariances: store_covariance=True")
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    buf = imu if isinstance(imu, ImuBuffer) else ImuBuffer(imu)
    lever = np.asarray(options.imu.lever_arm_m, dtype=np.float64)
    parts: list[TcSolution] = []
    pending: list[dict[str, np.ndarray]] = []

    def flush() -> None:
        if not pending:
            return
        raw = {key: np.concatenate([p[key] for p in pending]) for key in pending[0]}
        finish_rows(raw, lever)
        block = TcSolution(**raw, clock_systems=sol.clock_systems, smoothed=sol.smoothed)  # type: ignore[arg-type]
        pending.clear()
        if row_sink is not None:
            row_sink(block)
        else:
            parts.append(block)

    for k in range(sol.n):
        pending.append(_epoch_row(sol, k))
        if k + 1 < sol.n:
            rows = _interval_rows(sol, k, buf, options, every)
            if rows is not None:
                pending.append(rows)
        if (k + 1) % block_epochs == 0:
            flush()
    flush()
    if row_sink is not None:
        return sol
    if not parts:
        return sol
    merged = {
        key: np.concatenate([getattr(p, key) for p in parts]) for key in solution_arrays(parts[0])
    }
    return TcSolution(**merged, clock_systems=sol.clock_systems, smoothed=sol.smoothed)  # type: ignore[arg-type]
