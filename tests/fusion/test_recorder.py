"""The output rows of the filter (:mod:`tightnav.fusion.recorder`)."""

from __future__ import annotations

import numpy as np

from tightnav.fusion.recorder import euler_jacobian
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


def test_columns_declared_once_drive_the_solution_and_the_csv() -> None:
    """TcSolution's row fields, a new row block and the CSV extras all come from COLUMNS."""
    from dataclasses import fields

    from tightnav.fusion.recorder import COLUMNS, TcSolution, finish_rows, new_rows

    names = {f.name for f in fields(TcSolution)}
    for c in COLUMNS:
        assert (c.name in names) == (c.stage != "internal"), c.name
    raw = new_rows(4, 2)
    assert raw["isb_m"].shape == (4, 2) and raw["status"].dtype.kind == "U"
    assert set(raw) == {c.name for c in COLUMNS if c.stage in ("raw", "internal")}
    raw["r_eb_e"][:] = [4157161.1, 671329.2, 4774767.0]
    raw["C_b_e"][:] = np.eye(3)
    raw["P_nav"][:] = np.eye(9)
    raw["t_gps_s"][:] = 1.4e9 + np.arange(4)
    raw["clock_m"][:] = 12.5
    finish_rows(raw, np.array([0.0, 0.0, -1.0]))
    sol = TcSolution(**raw, clock_systems=("G", "E", "C"))
    s = sol.to_solution()
    csv = {c.csv for c in COLUMNS if c.csv}
    assert "clock_m" in csv and "isb_{system}_m" in csv
    assert set(s.extra) >= {"clock_m", "isb_E_m", "isb_C_m", "gyro_bias_z_radps"}
    np.testing.assert_array_equal(s.extra["clock_m"], 12.5)
    np.testing.assert_allclose(sol.r_ea_e - sol.r_eb_e, [[0.0, 0.0, -1.0]] * 4)
