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


def test_euler_jacobian_batch_inverse_and_pseudo_inverse_at_90_deg_pitch() -> None:
    """A batch with rows at ±90° pitch: those take the pseudo-inverse, the others the
    inverse — the pseudo-inverse's figures to rounding (1e-12)."""
    rng = np.random.default_rng(4)
    rpy = rng.uniform(-1.5, 1.5, (40, 3))
    rpy[[3, 17], 1] = [np.pi / 2, -np.pi / 2]
    J = euler_jacobian(rpy)
    th, ps = rpy[:, 1], rpy[:, 2]
    M = np.zeros((40, 3, 3))
    M[:, 0, 0], M[:, 1, 0], M[:, 2, 0] = (
        np.cos(th) * np.cos(ps),
        np.cos(th) * np.sin(ps),
        -np.sin(th),
    )
    M[:, 0, 1], M[:, 1, 1], M[:, 2, 2] = -np.sin(ps), np.cos(ps), 1.0
    np.testing.assert_allclose(J, np.linalg.pinv(M), atol=1e-12)
    assert np.all(np.isfinite(J))


def test_columns_declared_once_drive_the_solution_and_the_csv(tmp_path) -> None:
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
    P_pos = np.array([[4.0, 1.0, -0.5], [1.0, 9.0, 2.0], [-0.5, 2.0, 16.0]])  # ECEF, m²
    raw["P_nav"][:, 6:9, 6:9] = P_pos
    raw["t_gps_s"][:] = 1.4e9 + np.arange(4)
    raw["clock_m"][:] = 12.5
    raw["gyro_bias_radps"][:] = np.radians([10.0, -2.5, 0.25]) / 3600.0
    raw["accel_bias_mps2"][:] = np.array([2.0, -0.5, 0.05]) * 9.80665e-3
    finish_rows(raw, np.array([0.0, 0.0, -1.0]))
    sol = TcSolution(**raw, clock_systems=("G", "E", "C"))
    s = sol.to_solution()
    csv = {c.csv for c in COLUMNS if c.csv}
    assert "clock_m" in csv and "isb_{system}_m" in csv
    assert set(s.extra) >= {"clock_m", "isb_E_m", "isb_C_m", "gyro_bias_z_deg_h", "accel_bias_z_mg"}
    np.testing.assert_array_equal(s.extra["clock_m"], 12.5)
    # biases in datasheet units: deg/h and mg, named so
    np.testing.assert_allclose(s.extra["gyro_bias_y_deg_h"], -2.5, rtol=1e-12)
    np.testing.assert_allclose(s.extra["gyro_bias_z_deg_h"], 0.25, rtol=1e-12)
    np.testing.assert_allclose(s.extra["accel_bias_x_mg"], 2.0, rtol=1e-12)
    np.testing.assert_allclose(s.extra["accel_bias_z_mg"], 0.05, rtol=1e-12)
    from tightnav.io.solution import read_solution_csv, write_solution_csv

    write_solution_csv(tmp_path / "s.csv", s)
    text = (tmp_path / "s.csv").read_text().splitlines()
    header = text[0].split(",")
    row = dict(zip(header, text[1].split(","), strict=True))
    assert row["gyro_bias_z_deg_h"] == "0.2500" and row["accel_bias_z_mg"] == "0.0500"
    assert "gyro_bias_z_radps" not in header
    # the position covariance in ENU: sigmas and RTKLIB's off-diagonals (hand-written ENU axes)
    from tightnav.frames import ecef_to_geodetic

    L, lam, _ = ecef_to_geodetic(np.array([4157161.1, 671329.2, 4774767.0]))
    east = [-np.sin(lam), np.cos(lam), 0.0]
    north = [-np.sin(L) * np.cos(lam), -np.sin(L) * np.sin(lam), np.cos(L)]
    up = [np.cos(L) * np.cos(lam), np.cos(L) * np.sin(lam), np.sin(L)]
    C = np.array([east, north, up])
    P_enu = C @ P_pos @ C.T
    np.testing.assert_allclose(s.sd_enu_m[0] ** 2, np.diag(P_enu), rtol=1e-12)
    np.testing.assert_allclose(
        [s.extra["cov_ne_m2"][0], s.extra["cov_eu_m2"][0], s.extra["cov_un_m2"][0]],
        [P_enu[1, 0], P_enu[0, 2], P_enu[2, 1]],
        rtol=0,
        atol=1e-12,
    )
    back = read_solution_csv(tmp_path / "s.csv")
    np.testing.assert_allclose(back.extra["gyro_bias_x_deg_h"], 10.0)
    np.testing.assert_allclose(sol.r_ea_e - sol.r_eb_e, [[0.0, 0.0, -1.0]] * 4)


def test_differential_columns_and_modes_in_every_block() -> None:
    """TC-RTK rows: the statuses dgps / rtk-float / rtk-fix are the solution's modes (predicted
    rows ins), and ratio, num_fixed, age_s are written exactly when the run's models fill them —
    also in a block without any update (the CSV is streamed block by block)."""
    from tightnav.fusion.recorder import TcSolution, finish_rows, new_rows

    def block(status: list[str], filled: tuple[str, ...]) -> object:
        raw = new_rows(len(status), 0)
        raw["r_eb_e"][:] = [4157161.1, 671329.2, 4774767.0]
        raw["C_b_e"][:] = np.eye(3)
        raw["P_nav"][:] = np.eye(9)
        raw["status"][:] = status
        raw["t_gps_s"][:] = 1.4e9 + np.arange(len(status))
        finish_rows(raw, np.zeros(3))
        return TcSolution(**raw, filled_columns=filled).to_solution()

    filled = ("ratio", "num_fixed", "age_s")
    s = block(["rtk-fix", "rtk-float", "dgps", "predicted", "ins"], filled)
    assert s.mode.tolist() == ["rtk-fix", "rtk-float", "dgps", "ins", "ins"]
    quiet = block(["predicted", "predicted"], filled)  # no update at all in this block
    assert {"ratio", "num_fixed", "age_s"} <= set(quiet.extra) and set(quiet.extra) == set(s.extra)
    assert not {"ratio", "num_fixed", "age_s"} & set(block(["tc"], ()).extra)  # plain TC
