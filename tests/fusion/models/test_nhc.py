"""NHC rows: H against finite differences of the vehicle-frame velocity (misalignment and
lever arm included); the constraint holds for a vehicle moving along its axis."""

from __future__ import annotations

import numpy as np
import pytest

from tightnav.frames import C_e_n, geodetic_to_ecef
from tightnav.fusion.layout import StateLayout
from tightnav.fusion.models.nhc import nhc_rows
from tightnav.rotation import euler321_to_dcm, exp_so3

L_B, LAM_B = np.radians(40.1), np.radians(-105.1)
R0 = np.asarray(geodetic_to_ecef(L_B, LAM_B, 1600.0), dtype=np.float64)
C_N = C_e_n(L_B, LAM_B).T  # NED -> ECEF


@pytest.mark.parametrize("scale_factors", [False, True])
def test_nhc_jacobian_matches_finite_differences(scale_factors) -> None:
    lay = StateLayout(clock=False, scale_factors=scale_factors)
    C_b_n = euler321_to_dcm(0.05, -0.03, 1.2)
    C = C_N @ C_b_n
    v = C @ np.array([12.0, 0.4, -0.2])  # slightly off the body axis: rows not zero
    w = np.array([0.02, -0.01, 0.3])
    C_b_v = euler321_to_dcm(0.01, -0.1, 0.09).T
    l_bp = np.array([-1.2, 0.1, 0.5])
    sd = (0.1, 0.1)
    ms = nhc_rows(v, C, w, C_b_v, l_bp, sd, lay)
    assert ms.m == 2 and np.allclose(ms.R, np.diag([0.01, 0.01]))

    def pred(x):
        # estimate = truth + x: C_hat = (I + [psi x]) C, v_hat = v + dv, w_hat = w + x_bg
        vv = v + x[lay["VEL"]]
        Ch = exp_so3(x[lay["ATT"]]) @ C
        wh = w + x[lay["BG"]]
        if scale_factors:
            wh = wh + w * x[lay["SG"]]
        return -nhc_rows(vv, Ch, wh, C_b_v, l_bp, sd, lay).dz  # the predicted rows

    steps = [1e-5] * 3 + [1e-3] * 3 + [1.0] * 3 + [1e-3] * 3 + [1e-5] * 3
    steps += [1e-3] * 6 if scale_factors else []
    for j in range(lay.n):
        x = np.zeros(lay.n)
        x[j] = steps[j]
        num = -(pred(x) - pred(-x)) / (2 * steps[j])  # dz = 0 − prediction
        np.testing.assert_allclose(ms.H[:, j], num, atol=1e-6, err_msg=f"column {j}")


def test_motion_along_the_vehicle_axis_satisfies_the_constraint() -> None:
    lay = StateLayout(clock=False)
    C = C_N @ euler321_to_dcm(0.0, 0.02, 0.7)
    v = C @ np.array([15.0, 0.0, 0.0])
    ms = nhc_rows(v, C, np.zeros(3), np.eye(3), np.zeros(3), (0.1, 0.1), lay)
    np.testing.assert_allclose(ms.dz, 0.0, atol=1e-12)
