"""The output rows of the filter (:mod:`tightnav.fusion.solution`)."""

from __future__ import annotations

import numpy as np

from tightnav.fusion.solution import euler_jacobian
from tightnav.rotation import dcm_to_euler321, euler321_to_dcm, exp_so3


def test_euler_jacobian_matches_finite_differences() -> None:
    rpy = np.array([0.3, -0.5, 2.0])
    C = euler321_to_dcm(*rpy)
    J = euler_jacobian(rpy)
    for i in range(3):
        d = np.zeros(3)
        d[i] = 1e-6
        p = np.array(dcm_to_euler321(exp_so3(d) @ C))
        m = np.array(dcm_to_euler321(exp_so3(-d) @ C))
        np.testing.assert_allclose(J[:, i], (p - m) / 2e-6, atol=1e-6)
