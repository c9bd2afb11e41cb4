"""Loosely coupled model: a GNSS antenna position and velocity fix (e.g. SPP's) as measurements.

One :class:`~tightnav.fusion.models.base.MeasurementSet` ``(dz, H, R)`` per epoch for the
current nominal (INS) state, with the error conventions of :mod:`tightnav.fusion.layout`
(``x = estimate − truth``; ``Ĉ_b^e = (I + [δψ×]) C_b^e``). Row kinds ``position`` (m) and
``velocity`` (m/s).

With the antenna at ``r_ea = r_eb + C l`` and ``v_ea = v_eb + C (ω × l) − Ω C l``
(:func:`~tightnav.fusion.models.base.antenna_state`), the innovations ``dz = measured −
predicted`` linearise as ``dz ≈ H x`` with

- position rows: ``H[POS] = −I``, ``H[ATT] = [(Ĉ l)×]``;
- velocity rows: ``H[VEL] = −I``, ``H[ATT] = [(Ĉ (ω × l))×] − Ω_ie [(Ĉ l)×]``,
  ``H[BG] = Ĉ [l×]``.

The receiver clock is not observed by these measurements (SPP has solved it already).

``C_e_m`` expresses the rows in another frame m (``dz → C dz``, ``H → C H``, ``R → C R Cᵀ``
per block), e.g. the local ENU frame in which an SPP solution states its sigmas:
:class:`PositionFixModel` uses ENU rows so that ``R`` is diagonal and the robust weighting
standardises east, north and up separately.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ...constants import C_MPS
from ...earth import OMEGA_IE_SKEW
from ...errors import DataError
from ...frames import C_e_enu, C_e_n, ecef_to_geodetic
from ...gnss.spp import SppOptions, SppResult
from ...io.solution import Solution, solution_quality
from ...options import Options
from ...rotation import skew
from ..layout import StateLayout
from .base import (
    MeasurementSet,
    NavSnapshot,
    StateReset,
    antenna_state,
    cross3,
    register_kind,
)

__all__ = [
    "KIND_POSITION",
    "KIND_VELOCITY",
    "FixLookup",
    "Fixes",
    "PositionFixModel",
    "lc_measurements",
    "lc_spp_options",
]

KIND_POSITION = register_kind("position", "m", summary="pr")
KIND_VELOCITY = register_kind("velocity", "m/s", summary="rr")

#: Status of an epoch updated with a position/velocity fix (loosely coupled).
STATUS_LC = "lc"


def lc_measurements(
    r_eb_e: np.ndarray,
    v_eb_e: np.ndarray,
    C_b_e: np.ndarray,
    omega_ib_b: np.ndarray,
    l_ba_b: np.ndarray,
    r_ea_meas_e: np.ndarray,
    cov_r_e: np.ndarray,
    layout: StateLayout,
    v_ea_meas_e: np.ndarray | None = None,
    cov_v_e: np.ndarray | None = None,
    C_e_m: np.ndarray | None = None,
) -> MeasurementSet:
    """Position (and velocity, when given and finite) measurement rows of one epoch.

    ``r_ea_meas_e`` (3,) m and ``v_ea_meas_e`` (3,) m/s are the GNSS antenna solution in ECEF,
    ``cov_r_e``/``cov_v_e`` (3, 3) their covariances (m², m²/s²); the nominal IMU state is
    ``r_eb_e``, ``v_eb_e``, ``C_b_e`` with the bias-corrected rate ``omega_ib_b`` (rad/s) and
    the lever arm ``l_ba_b`` (body FRD, IMU → antenna, m). ``C_e_m`` (3, 3): rows in frame m
    instead of ECEF (module docstring); ``sat`` then names them ``pos_0..2``/``vel_0..2``.
    """
    l = np.asarray(l_ba_b, dtype=np.float64)
    A, V, P_, BG = (layout[b] for b in ("ATT", "VEL", "POS", "BG"))
    r_ea, v_ea = antenna_state(r_eb_e, v_eb_e, C_b_e, omega_ib_b, l)
    Cl = C_b_e @ l
    use_v = v_ea_meas_e is not None and cov_v_e is not None and np.all(np.isfinite(v_ea_meas_e))
    m = 6 if use_v else 3
    H = np.zeros((m, layout.n))
    dz = np.zeros(m)
    R = np.zeros((m, m))
    H[0:3, P_] = -np.eye(3)
    H[0:3, A] = skew(Cl)
    dz[0:3] = np.asarray(r_ea_meas_e, dtype=np.float64) - r_ea
    R[0:3, 0:3] = cov_r_e
    if use_v:
        H[3:6, V] = -np.eye(3)
        H[3:6, A] = skew(C_b_e @ cross3(omega_ib_b, l)) - OMEGA_IE_SKEW @ skew(Cl)
        H[3:6, BG] = C_b_e @ skew(l)
        if layout.scale_factors:
            H[3:6, layout["SG"]] = (C_b_e @ skew(l)) * np.asarray(omega_ib_b)[None, :]
        dz[3:6] = np.asarray(v_ea_meas_e, dtype=np.float64) - v_ea
        R[3:6, 3:6] = cov_v_e
    kind = np.array([KIND_POSITION] * 3 + [KIND_VELOCITY] * (m - 3))
    axes = "xyz"
    if C_e_m is not None:
        T = np.zeros((m, m))
        for b in range(m // 3):
            T[3 * b : 3 * b + 3, 3 * b : 3 * b + 3] = C_e_m
        dz, H, R = T @ dz, T @ H, T @ R @ T.T
        R = 0.5 * (R + R.T)
        axes = "012"
    sat = np.array([f"pos_{a}" for a in axes] + [f"vel_{a}" for a in axes][: m - 3])
    return MeasurementSet(dz=dz, H=H, R=R, kind=kind, sat=sat)


def lc_spp_options(options: Options) -> SppOptions:
    """The SPP options a loosely coupled run solves with when no SPP result is given: the
    filter's pseudorange and range-rate sigmas, its elevation weighting, no extra code-bias
    variance — so that the SPP covariance is already in the filter's measurement units (scale
    1)."""
    return SppOptions(
        observables=options.gnss,
        weighting=options.filter.elevation_weighting,
        pseudorange_sd_m=options.filter.pseudorange_sd_m,
        doppler_sd_mps=options.filter.range_rate_sd_mps,
        code_bias_sd_m=0.0,
    )


@dataclass
class Fixes:
    """Position (and velocity) fixes of the GNSS antenna, one per epoch (arrays of length E).

    From SPP (:meth:`from_spp`) or from a solution file (:meth:`from_solution`: an RTKLIB
    ``.pos``, a solution CSV …, read by :func:`tightnav.io.solution.read_solution`).
    """

    t_tag: np.ndarray  #: (E,) receiver time tag (GPS s; a file's solution time)
    t_fix: np.ndarray  #: (E,) time of the fix (GPS s)
    r_ea_e: np.ndarray  #: (E, 3) antenna position (m, ECEF)
    sd_enu_m: np.ndarray  #: (E, 3) its sigmas east, north, up (m)
    v_ea_e: np.ndarray  #: (E, 3) antenna velocity (m/s, ECEF); NaN: none
    sd_v_enu_mps: np.ndarray  #: (E, 3) its sigmas (m/s); NaN: none
    num_sats: np.ndarray  #: (E,) satellites of the fix (−1: unknown)
    valid: np.ndarray  #: (E,) usable fix (finite position, positive sigmas)
    note: str = ""  #: what a quality filter left out (:meth:`from_solution`)

    @property
    def n(self) -> int:
        """Number of epochs."""
        return int(self.t_tag.shape[0])

    @classmethod
    def from_spp(cls, spp: SppResult) -> Fixes:
        """The fixes of an SPP result (valid where SPP is, with finite positive sigmas)."""
        valid = (
            spp.valid
            & np.all(np.isfinite(spp.r_ea_e), axis=1)
            & np.all(np.isfinite(spp.sd_enu_m) & (spp.sd_enu_m > 0.0), axis=1)
        )
        return cls(
            spp.t_rx_gps_s, spp.t_gps_s, spp.r_ea_e, spp.sd_enu_m, spp.v_ea_e,
            spp.sd_v_enu_mps, np.asarray(spp.num_sats), valid,
        )  # fmt: skip

    @classmethod
    def from_solution(
        cls,
        sol: Solution,
        default_sd_m: float = 1.0,
        *,
        quality: Sequence[int] | None = None,
        sd_scale: Sequence[float] | None = None,
        sd_floor_m: Sequence[float] | None = None,
        source: object = "solution",
    ) -> Fixes:
        """The fixes of a solution table (its positions are taken as the antenna's; sigmas
        ``sd_enu_m`` where given, else ``default_sd_m``; velocities where given, with their
        sigmas or 0.1 m/s).

        Per quality flag Q (:func:`~tightnav.io.solution.solution_quality`: the ``.pos``
        file's, or from a CSV's modes): ``quality`` keeps only the epochs of these Q values
        (the others stay in the table as not valid; ``note`` counts them); the position sigmas
        of an epoch of Q = k are multiplied by ``sd_scale[k − 1]`` and then raised to at least
        ``sd_floor_m[k − 1]`` (m). ``source`` names the file in messages (DataError when a
        quality is asked for and the file has none, or no epoch is left).
        """
        n = len(sol)
        t = sol.t_gps_s
        sd = sol.sd_enu_m if sol.sd_enu_m is not None else np.full((n, 3), default_sd_m)
        q = solution_quality(sol)
        keep = np.ones(n, dtype=bool)
        note = ""
        if quality is not None:
            if q is None:
                raise DataError(
                    f"{source}: no quality flag (RTKLIB Q or a mode such as rtk-fix) to select "
                    f"Q in {list(quality)}"
                )
            keep = np.isin(q, np.asarray(list(quality), dtype=np.int64))
            counts = ", ".join(f"Q={k}: {int(np.sum(q == k))}" for k in np.unique(q[~keep]))
            note = f"quality filter Q in {list(quality)}: {int(keep.sum())} of {n} epochs kept" + (
                f" (left out {counts})" if counts else ""
            )
            if not keep.any():
                raise DataError(f"{source}: no epoch of quality Q in {list(quality)} ({note})")
        if q is not None and (sd_scale is not None or sd_floor_m is not None):
            scale = np.ones(7) if sd_scale is None else np.r_[1.0, np.asarray(sd_scale, float)]
            floor = np.zeros(7) if sd_floor_m is None else np.r_[0.0, np.asarray(sd_floor_m)]
            qi = np.where((q >= 1) & (q <= 6), q, 0)
            sd = np.maximum(sd * scale[qi][:, None], floor[qi][:, None])
        v = sol.v_eb_e if sol.v_eb_e is not None else np.full((n, 3), np.nan)
        sd_v = sol.sd_v_enu_mps
        if sd_v is None:
            sd_v = np.where(np.isfinite(v), 0.1, np.nan)
        valid = np.all(np.isfinite(sol.r_eb_e), axis=1) & np.all(np.isfinite(sd) & (sd > 0), axis=1)
        ns = sol.num_sats if sol.num_sats is not None else np.full(n, -1)
        out = cls(t, t, sol.r_eb_e, sd, v, sd_v, np.asarray(ns), valid & keep)
        out.note = note
        return out

    def course(self, k: int) -> tuple[float, float] | None:
        """(course over ground, rad from north; horizontal speed, m/s) of fix ``k``'s
        velocity; None when it has none."""
        v = self.v_ea_e[k]
        if not np.all(np.isfinite(v)):
            return None
        L, lam, _ = ecef_to_geodetic(self.r_ea_e[k])
        v_n = C_e_n(float(L), float(lam)) @ v
        return math.atan2(v_n[1], v_n[0]), math.hypot(v_n[0], v_n[1])

    def without(self, mask: np.ndarray) -> Fixes:
        """The same fixes with the epochs of ``mask`` made invalid (simulated outages)."""
        return replace(self, valid=self.valid & ~np.asarray(mask, dtype=bool))


class FixLookup:
    """The GNSS fix of an epoch by its receiver tag — from a :class:`Fixes` table, or solved
    on demand (SPP of the epoch's chunk of :data:`~tightnav.gnss.spp.SPP_CHUNK_EPOCHS` epochs,
    the last chunk kept) so that a run that never needs one pays nothing.

    :meth:`get` returns ``(fixes, i, spp)``: the table holding the fix, its index, and the SPP
    result it came from (None for a file's fixes), or None when the epoch has no valid fix.
    """

    def __init__(
        self,
        fixes: Fixes | None = None,
        spp: SppResult | None = None,
        gobs: object | None = None,
        nav: object | None = None,
        spp_options: SppOptions | None = None,
    ) -> None:
        if fixes is None and spp is not None:
            fixes = Fixes.from_spp(spp)
        if fixes is None and (gobs is None or nav is None or spp_options is None):
            raise ValueError("FixLookup: give fixes, an SPP result, or observables to solve")
        self._fixes, self._spp = fixes, spp
        self._gobs, self._nav, self._opt = gobs, nav, spp_options
        self._chunk: tuple[int, Fixes, SppResult] | None = None

    def get(self, t_tag: float) -> tuple[Fixes, int, SppResult | None] | None:
        """The valid fix tagged ``t_tag`` (within 1 ms), or None."""
        if self._fixes is not None:
            fx, spp = self._fixes, self._spp
        else:
            from ...gnss.spp import SPP_CHUNK_EPOCHS, solve_spp

            tags = self._gobs.t_rx_gps_s  # type: ignore[union-attr]
            k = int(np.searchsorted(tags, t_tag - 1e-6))
            if k >= tags.shape[0]:
                return None
            a = (k // SPP_CHUNK_EPOCHS) * SPP_CHUNK_EPOCHS
            if self._chunk is None or self._chunk[0] != a:
                b = min(a + SPP_CHUNK_EPOCHS, tags.shape[0])
                res = solve_spp(self._gobs.epochs(a, b), self._nav, self._opt)  # type: ignore[union-attr, arg-type]
                self._chunk = (a, Fixes.from_spp(res), res)
            _, fx, spp = self._chunk
        i = int(np.searchsorted(fx.t_tag, t_tag - 1e-6))
        if i >= fx.n or abs(fx.t_tag[i] - t_tag) > 1e-3 or not fx.valid[i]:
            return None
        return fx, i, spp


class PositionFixModel:
    """Position and velocity fixes of the GNSS antenna as measurements (module docstring).

    ``fixes``: :class:`Fixes` (from SPP or a solution file); ``k_r``, ``k_v``: factors on their
    sigmas. For SPP fixes (``spp`` given, :meth:`for_spp`) the sigmas ``sd_enu_m``,
    ``sd_v_enu_mps`` were computed with SPP's own a-priori sigmas; they are scaled to the
    filter's::

        R_pos = diag((k_ρ · sd_enu)²),   k_ρ = σ_ρ,filter / √(σ_ρ,spp² + σ_bias,spp²)
        R_vel = diag((k_ρ̇ · sd_v_enu)²), k_ρ̇ = σ_ρ̇,filter / σ_D,spp

    in ENU (i.e. ``C_enu_e R C_e_enu`` in ECEF), with ``σ_ρ,filter = filter.pseudorange_sd_m``,
    ``σ_ρ̇,filter = filter.range_rate_sd_mps`` and the SPP options' ``pseudorange_sd_m``,
    ``code_bias_sd_m`` and ``doppler_sd_mps`` (the elevation-independent part of SPP's
    a-priori variances). With :func:`lc_spp_options` both factors are 1.

    Epochs without a valid fix (``SppResult.valid`` false, non-finite position or sigmas) have
    no rows (INS only). The receiver clock is not a measurement here: with SPP fixes and clock
    states, the clock and ISB states take SPP's values at every valid epoch (their covariance
    reset to the initial sigmas, :class:`~tightnav.fusion.models.base.StateReset`) and are
    otherwise predicted with the drift. The epoch's state time is the fix's time. ``num_sats``
    is the fix's number of satellites.
    """

    name = "lc"
    status = STATUS_LC
    records = True
    clock_tagged = True

    def __init__(
        self,
        fixes: Fixes,
        options: Options,
        layout: StateLayout,
        *,
        k_r: float = 1.0,
        k_v: float = 1.0,
        spp: SppResult | None = None,
        P_clock0: np.ndarray | None = None,
    ) -> None:
        self.fixes, self.options, self.layout = fixes, options, layout
        self.spp = spp
        self._k_r, self._k_v = k_r, k_v
        self.valid = fixes.valid
        self._P_clk0 = P_clock0
        self._lever = options.lever_arm
        self._clock_idx: np.ndarray | None = None
        self._isb_of: list[tuple[np.ndarray | None, int]] = []

    @classmethod
    def for_spp(
        cls,
        spp: SppResult,
        spp_options: SppOptions,
        options: Options,
        layout: StateLayout,
        P_clock0: np.ndarray,
        outages: np.ndarray | None = None,
    ) -> PositionFixModel:
        """The model of SPP fixes with the sigma scaling of the class docstring and the SPP
        clock kept in the clock states; ``outages``: epochs to leave out (simulated)."""
        k_r = options.filter.pseudorange_sd_m / math.hypot(
            spp_options.pseudorange_sd_m, spp_options.code_bias_sd_m
        )
        k_v = options.filter.range_rate_sd_mps / spp_options.doppler_sd_mps
        fixes = Fixes.from_spp(spp)
        if outages is not None:
            fixes = fixes.without(outages)
        return cls(fixes, options, layout, k_r=k_r, k_v=k_v, spp=spp, P_clock0=P_clock0)

    @property
    def n_epochs(self) -> int:
        """Number of epochs."""
        return self.fixes.n

    @property
    def epoch_tags(self) -> np.ndarray:
        """Receiver time tags of all epochs (GPS s)."""
        return self.fixes.t_tag

    def epoch_tag(self, k: int) -> float | None:
        return float(self.fixes.t_tag[k]) if k < self.n_epochs else None

    def state_time(self, k: int, t_tag: float, clock_pred_m: float) -> float:
        return float(self.fixes.t_fix[k]) if self.valid[k] else t_tag - clock_pred_m / C_MPS

    def _clock_reset(self, k: int, x: np.ndarray) -> StateReset | None:
        """The clock and ISB states set to SPP's values (the drift and ISBs kept where SPP has
        none)."""
        lay, spp = self.layout, self.spp
        if not lay.has_clock or spp is None or self._P_clk0 is None:
            return None
        if self._clock_idx is None:
            c = lay.clock
            self._clock_idx = np.arange(c.start, c.stop)
            self._isb_of = [
                (spp.isb_m.get(s), lay.isb_index(s) - c.start) for s in lay.clock_systems[1:]
            ]
        idx = self._clock_idx
        val = x[idx].copy()
        sl = lay.clock
        val[0] = spp.clock_m[k]
        d = spp.clock_drift_mps[k]
        if d == d:  # finite (NaN where SPP had no Doppler)
            val[1] = d
        for v, j in self._isb_of:
            if v is not None and v[k] == v[k]:
                val[j] = v[k]
        return StateReset(sl, val, self._P_clk0)

    def rows(self, k: int, t_tag: float, snap: NavSnapshot) -> MeasurementSet | None:
        if not self.valid[k]:
            return None
        fx, cfg = self.fixes, self.options
        r_m = fx.r_ea_e[k]
        L, lam, _ = ecef_to_geodetic(r_m)
        Cenu = C_e_enu(float(L), float(lam))
        cov_r = Cenu.T @ np.diag((self._k_r * fx.sd_enu_m[k]) ** 2) @ Cenu
        v_m = fx.v_ea_e[k]
        sd_v = fx.sd_v_enu_mps[k]
        has_v = cfg.filter.use_range_rate and bool(
            np.all(np.isfinite(v_m)) and np.all(np.isfinite(sd_v) & (sd_v > 0.0))
        )
        cov_v = Cenu.T @ np.diag((self._k_v * sd_v) ** 2) @ Cenu if has_v else None
        ms = lc_measurements(
            snap.r_eb_e,
            snap.v_eb_e,
            snap.C_b_e,
            snap.omega_ib_b,
            self._lever,
            r_m,
            cov_r,
            snap.layout,  # the filter's layout of the moment
            v_m if has_v else None,
            cov_v,
            C_e_m=Cenu,
        )
        ms.num_sats = int(fx.num_sats[k])
        ms.reset = self._clock_reset(k, snap.x)
        return ms
