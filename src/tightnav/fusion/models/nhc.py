"""Non-holonomic constraint (NHC) of a wheeled vehicle: no sideways and no vertical velocity.

A car's wheels do not slip sideways and it does not leave the road, so at the point ``p`` of
the vehicle without side slip (the rear-axle centre, ``point_m`` from the IMU, body FRD) the
velocity in the vehicle frame v (forward, right, down; ``C_b_v = C(misalignment_rpy_deg)``,
the IMU body frame's attitude in the vehicle frame — zero when the mounting already maps the
IMU onto the vehicle axes) has zero y and z components. Rows of kind ``nhc`` (m/s), two per
epoch, on a fixed grid of ``rate_hz`` while the speed is above ``min_speed_mps``::

    v_p^v = C_b^v (C_e^b v_eb^e + ω_ib^b × l_bp^b),     z = 0 − v_p^v[y, z]

With ``Ĉ_b^e = (I + [δψ×]) C_b^e``, ``v̂ = v + δv`` and ``ω̂ = ω + x_bg`` the innovation
linearises as ``dz ≈ H x`` with (rows y, z of)

    H[VEL] = −C_b^v C_e^b,   H[ATT] = −C_b^v C_e^b [v̂×],   H[BG] = C_b^v [l×]

(Earth-rate terms of the lever arm neglected: < 1e-4 m/s). Violations of the constraint (side
slip in a fast turn, suspension travel) are correlated in time: the rate and sigmas are
deliberately modest (``[nhc]`` options).
"""

from __future__ import annotations

import numpy as np

from ...options import Options
from ...rotation import euler321_to_dcm, skew
from ..layout import StateLayout
from .base import GridEpochs, MeasurementSet, NavSnapshot, cross3, register_kind

__all__ = ["KIND_NHC", "NhcModel", "nhc_rows"]

KIND_NHC = register_kind("nhc", "m/s")


def nhc_rows(
    v_eb_e: np.ndarray,
    C_b_e: np.ndarray,
    omega_ib_b: np.ndarray,
    C_b_v: np.ndarray,
    l_bp_b: np.ndarray,
    sd_mps: tuple[float, float],
    layout: StateLayout,
) -> MeasurementSet:
    """The two NHC rows (module docstring) for the nominal velocity ``v_eb_e`` (m/s, ECEF),
    attitude ``C_b_e``, corrected angular rate ``omega_ib_b`` (rad/s), vehicle frame ``C_b_v``,
    the IMU → point lever arm ``l_bp_b`` (m) and the lateral/vertical sigmas (m/s)."""
    C_e_b = C_b_e.T
    v_b = C_e_b @ v_eb_e + cross3(omega_ib_b, l_bp_b)
    v_v = C_b_v @ v_b
    M = C_b_v @ C_e_b
    H = np.zeros((2, layout.n))
    H[:, layout["VEL"]] = -M[1:3]
    H[:, layout["ATT"]] = -(M @ skew(v_eb_e))[1:3]
    H_bg = (C_b_v @ skew(l_bp_b))[1:3]
    H[:, layout["BG"]] = H_bg
    if layout.scale_factors:
        H[:, layout["SG"]] = H_bg * np.asarray(omega_ib_b)[None, :]
    return MeasurementSet(
        dz=-v_v[1:3],
        H=H,
        R=np.diag(np.square(sd_mps)),
        kind=np.full(2, KIND_NHC),
        sat=np.array(["nhc_y", "nhc_z"]),
        num_sats=0,
    )


class NhcModel(GridEpochs):
    """NHC updates on a grid of ``nhc.rate_hz`` from ``t0_gps_s`` (module docstring)."""

    name = "nhc"
    status = "nhc"
    records = False

    def __init__(self, options: Options, layout: StateLayout, t0_gps_s: float) -> None:
        o = options.nhc
        super().__init__(1.0 / o.rate_hz, t0_gps_s)
        self.layout = layout
        self.C_b_v = euler321_to_dcm(*np.radians(o.misalignment_rpy_deg))
        self.l_bp_b = np.array(o.point_m, dtype=np.float64)
        self.sd = (o.lateral_sd_mps, o.vertical_sd_mps)
        self.min_speed = o.min_speed_mps

    def rows(self, k: int, t_tag: float, snap: NavSnapshot) -> MeasurementSet | None:
        if float(np.linalg.norm(snap.v_eb_e)) < self.min_speed:
            return None
        return nhc_rows(
            snap.v_eb_e,
            snap.C_b_e,
            snap.omega_ib_b,
            self.C_b_v,
            self.l_bp_b,
            self.sd,
            snap.layout,  # the filter's layout now (per-item blocks come and go)
        )
