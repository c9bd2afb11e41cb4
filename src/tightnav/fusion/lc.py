"""Loosely coupled measurement model: GNSS (SPP) antenna position and velocity.

The same interface as :mod:`tightnav.fusion.tc`: one :class:`~tightnav.fusion.tc.MeasurementSet`
``(dz, H, R)`` per epoch for the current nominal (INS) state, with the error conventions of
:mod:`tightnav.fusion.states` (``x = estimate − truth``; ``Ĉ_b^e = (I + [δψ×]) C_b^e``).

With the antenna at ``r_ea = r_eb + C l`` and ``v_ea = v_eb + C (ω × l) − Ω C l``
(:func:`tightnav.fusion.tc.antenna_state`), the innovations ``dz = measured − predicted``
linearise as ``dz ≈ H x`` with

- position rows: ``H[POS] = −I``, ``H[ATT] = [(Ĉ l)×]``;
- velocity rows: ``H[VEL] = −I``, ``H[ATT] = [(Ĉ (ω × l))×] − Ω_ie [(Ĉ l)×]``,
  ``H[BG] = Ĉ [l×]``.

The receiver clock is not observed by these measurements (SPP has solved it already).

``C_e_m`` expresses the rows in another frame m (``dz → C dz``, ``H → C H``, ``R → C R Cᵀ``
per block), e.g. the local ENU frame in which an SPP solution states its sigmas: the filter
(:func:`tightnav.fusion.engine.run_lc`) uses ENU rows so that ``R`` is diagonal and the robust
weighting standardises east, north and up separately.
"""

from __future__ import annotations

import numpy as np

from ..earth import OMEGA_IE_SKEW
from ..rotation import skew
from .states import ATT, BG, POS, VEL
from .tc import KIND_PSEUDORANGE, KIND_RANGE_RATE, MeasurementSet, antenna_state

__all__ = ["KIND_POSITION", "KIND_VELOCITY", "lc_measurements"]

#: Row kinds of a loosely coupled set (position rows reuse the pseudorange code, velocity rows
#: the range-rate code, so that robust weighting treats them alike).
KIND_POSITION = KIND_PSEUDORANGE
KIND_VELOCITY = KIND_RANGE_RATE


def lc_measurements(
    r_eb_e: np.ndarray,
    v_eb_e: np.ndarray,
    C_b_e: np.ndarray,
    omega_ib_b: np.ndarray,
    l_ba_b: np.ndarray,
    r_ea_meas_e: np.ndarray,
    cov_r_e: np.ndarray,
    n_states: int,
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
    r_ea, v_ea = antenna_state(r_eb_e, v_eb_e, C_b_e, omega_ib_b, l)
    Cl = C_b_e @ l
    use_v = v_ea_meas_e is not None and cov_v_e is not None and np.all(np.isfinite(v_ea_meas_e))
    m = 6 if use_v else 3
    H = np.zeros((m, n_states))
    dz = np.zeros(m)
    R = np.zeros((m, m))
    H[0:3, POS] = -np.eye(3)
    H[0:3, ATT] = skew(Cl)
    dz[0:3] = np.asarray(r_ea_meas_e, dtype=np.float64) - r_ea
    R[0:3, 0:3] = cov_r_e
    if use_v:
        H[3:6, VEL] = -np.eye(3)
        H[3:6, ATT] = skew(C_b_e @ np.cross(omega_ib_b, l)) - OMEGA_IE_SKEW @ skew(Cl)
        H[3:6, BG] = C_b_e @ skew(l)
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
