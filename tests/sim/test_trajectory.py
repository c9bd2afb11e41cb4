"""Tests of tightnav.sim.trajectory: segment and PVA trajectories, and their exact IMU.

The exact IMU is checked by integrating it back with strapdown integrators: a test-local
ECEF integrator written here from the seed's Nav_equations_ECEF (plus two-sample coning/sculling
and mid-interval gravity, so that its own error is far below the 1 cm bound), and the project's
``tightnav.ins.mechanization.run_ins`` when it is importable.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from tightnav.constants import OMEGA_IE_RADPS, WGS84_A_M, WGS84_GM_M3PS2, WGS84_J2
from tightnav.earth import gravity_ecef
from tightnav.errors import InputFileError
from tightnav.frames import C_e_n, ecef_to_geodetic, radii_of_curvature
from tightnav.rotation import log_so3
from tightnav.sim.trajectory import (
    Accelerate,
    Climb,
    Start,
    Static,
    Stop,
    Straight,
    Turn,
    Wobble,
    build_trajectory,
    exact_imu,
    figure_eight,
    read_groves_profile,
    trajectory_from_file,
)

# --- a test-local strapdown integrator (seed's Nav_equations_ECEF + coning/sculling) -------------


def _gravity(r):
    x, y, z = r
    m2 = x * x + y * y + z * z
    m = math.sqrt(m2)
    zs = 5.0 * z * z / m2
    k = 1.5 * WGS84_J2 * WGS84_A_M**2 / m2
    c = -WGS84_GM_M3PS2 / (m2 * m)
    w2 = OMEGA_IE_RADPS**2
    return np.array(
        [
            c * (x + k * (1.0 - zs) * x) + w2 * x,
            c * (y + k * (1.0 - zs) * y) + w2 * y,
            c * (z + k * (3.0 - zs) * z),
        ]
    )


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def integrate_local(r0, v0, C0, dtheta, dvel, dt):
    """Groves ECEF mechanization on increments; returns positions (N+1, 3) and final C_b_e."""
    n = dtheta.shape[0]
    r, v, C = r0.copy(), v0.copy(), C0.copy()
    out = np.empty((n + 1, 3))
    out[0] = r
    W = np.array([0.0, 0.0, OMEGA_IE_RADPS])
    a_ie = OMEGA_IE_RADPS * dt
    ce, se = math.cos(a_ie), math.sin(a_ie)
    C_earth = np.array([[ce, se, 0.0], [-se, ce, 0.0], [0.0, 0.0, 1.0]])
    half_earth = 0.5 * _skew(np.array([0.0, 0.0, a_ie]))
    I3 = np.eye(3)
    a_prev, u_prev = dtheta[0], dvel[0]
    for k in range(n):
        a, u = dtheta[k], dvel[k]
        ac = a + np.cross(a_prev, a) / 12.0  # coning
        uc = u + (np.cross(a_prev, u) + np.cross(u_prev, a)) / 12.0  # sculling
        a_prev, u_prev = a, u
        th = math.sqrt(ac @ ac)
        A = _skew(ac)
        A2 = A @ A
        if th > 1e-8:
            s1 = math.sin(th) / th
            c1 = (1.0 - math.cos(th)) / th**2
            c2 = (1.0 - s1) / th**2
        else:
            s1, c1, c2 = 1.0, 0.5, 1.0 / 6.0
        C_new_old = I3 + s1 * A + c1 * A2
        ave_C = C @ (I3 + c1 * A + c2 * A2) - half_earth @ C
        dv_e = ave_C @ uc
        g = _gravity(r + 0.5 * dt * v)
        v_pred = v + dv_e + dt * (g - 2.0 * np.cross(W, v))
        v_new = v + dv_e + dt * (g - np.cross(W, v + v_pred))
        r = r + 0.5 * dt * (v + v_new)
        v = v_new
        C = C_earth @ C @ C_new_old
        out[k + 1] = r
    return out, C


def integrate_fast(tr, imu):
    """Positions at the IMU time tags: the project's compiled run_ins when importable (fast),
    else the test-local integrator."""
    try:
        from tightnav.ins.mechanization import run_ins
    except ImportError:
        return integrate_local(
            tr.r_eb_e[0], tr.v_eb_e[0], tr.C_b_e[0], imu.dtheta_rad, imu.dvel_mps, 0.01
        )[0]
    out = run_ins(imu, tr.r_eb_e[0], tr.v_eb_e[0], tr.C_b_e[0], tr.t_gps_s[0], coning_sculling=True)
    return out.r_eb_e


# --- trajectories used below ---------------------------------------------------------------------

START = Start(lat_deg=45.0, lon_deg=7.0, height_m=300.0, heading_deg=30.0)


def all_axes_segments():
    """Circles, figure-eights, climbs and descents, accelerations, a stop: 600 s."""
    return [
        Static(10.0),
        Accelerate(20.0, 15.0),
        Turn(30.0, 90.0, bank_deg=10.0),
        Climb(30.0, 5.0),
        *figure_eight(40.0, 15.0),
        Turn(60.0, 360.0, bank_deg=20.0),
        Climb(40.0, -4.0),
        Turn(50.0, -270.0, bank_deg=-10.0),
        Accelerate(20.0, 10.0),
        *figure_eight(60.0, 25.0),
        Climb(40.0, 6.0),
        Turn(60.0, 180.0, 10.0),
        Stop(20.0),
        Static(20.0),
    ]


@pytest.fixture(scope="module")
def all_axes():
    tr = build_trajectory(all_axes_segments(), START, 100.0, wobble=Wobble(3.0, 2.0, 1.5))
    return tr, exact_imu(tr, 100.0)


# --- the interpolant --------------------------------------------------------------------------


def test_interpolant_derivatives_are_consistent(all_axes):
    tr, _ = all_axes
    tau = tr.t_rel_s[:-1:7] + 0.0037
    h = 1e-3  # all stencil points stay inside one node interval (polynomial pieces)
    r, v, a, C, w = tr.evaluate_rel(tau)
    ev = [tr.evaluate_rel(tau + k * h) for k in (-2, -1, 1, 2)]

    def d5(j):  # 5-point first derivative: exact for polynomials up to degree 4
        return (ev[0][j] - 8 * ev[1][j] + 8 * ev[2][j] - ev[3][j]) / (12 * h)

    # v is a quartic in time on each interval: exact up to rounding (~1e-9 m / h for r)
    assert np.abs(d5(0) - v).max() < 1e-5
    assert np.abs(d5(1) - a).max() < 1e-10
    w_fd = log_so3(np.swapaxes(ev[1][3], -1, -2) @ ev[2][3]) / (2 * h)
    assert np.abs(w_fd - w).max() < 1e-6  # second-order difference: |w"| h^2 / 6
    # smooth between nodes: the acceleration a quarter into each interval agrees with the cubic
    # through the four neighbouring node accelerations (wiggles from inconsistent nodes, e.g.
    # node times rounded to 0.2 us at 25 m/s, would show up here at 0.3 m/s^2; the floor is the
    # 1e-9 m rounding of ECEF positions, ~4e-5 m/s^2)
    i = np.arange(1, tr.n - 2)
    aq = tr.evaluate_rel(tr.t_rel_s[i] + 0.0025)[2]
    x = 0.25
    lag = [-x * (x - 1) * (x - 2) / 6, (x + 1) * (x - 1) * (x - 2) / 2]
    lag += [-(x + 1) * x * (x - 2) / 2, (x + 1) * x * (x - 1) / 6]
    A = tr.a_eb_e
    ai = lag[0] * A[i - 1] + lag[1] * A[i] + lag[2] * A[i + 1] + lag[3] * A[i + 2]
    assert np.abs(aq - ai).max() < 5e-4
    assert np.median(np.abs(aq - ai)) < 1e-4
    # exact at the nodes
    r0, v0, a0, C0, w0 = tr.evaluate_rel(tr.t_rel_s[::97])
    assert np.abs(r0 - tr.r_eb_e[::97]).max() < 1e-8
    assert np.abs(C0 - tr.C_b_e[::97]).max() < 1e-14
    assert np.abs(w0 - tr.omega_eb_b[::97]).max() < 1e-14


def test_segment_end_states(all_axes):
    tr, _ = all_axes
    rpy = np.rad2deg(tr.rpy_rad())
    v_n = tr.v_eb_n()
    ends = np.cumsum([s.duration_s for s in all_axes_segments()])
    idx = np.round(ends * 100).astype(int)
    # after Accelerate(20, +15): 15 m/s, level; heading 30 deg
    k = idx[1]
    assert np.linalg.norm(v_n[k]) == pytest.approx(15.0, abs=1e-9)
    speed = np.linalg.norm(v_n, axis=1)
    assert speed[idx[-2]] == pytest.approx(0.0, abs=1e-12)  # after Stop
    assert speed[idx[-1]] == pytest.approx(0.0, abs=1e-12)
    # velocity heading (not affected by wobble) after the first 90 deg turn: 120 deg
    hd = np.rad2deg(np.arctan2(v_n[:, 1], v_n[:, 0]))
    assert hd[idx[2]] == pytest.approx(120.0, abs=1e-9)
    # the body yaw follows the heading up to the wobble (1.5 deg amplitude)
    assert abs(rpy[idx[2], 2] - 120.0) < 1.6


def test_climb_height_gain_matches_quadrature():
    T, ramp, gam, spd = 30.0, 4.0, 5.0, 20.0
    tr = build_trajectory([Climb(T, gam, ramp_s=ramp)], Start(30.0, 0.0, 0.0, 0.0, spd), 100.0)
    _, _, h = ecef_to_geodetic(tr.r_eb_e)

    def w(t):  # the plateau window, written independently
        if t < ramp:
            x = t / ramp
        elif t > T - ramp:
            x = (T - t) / ramp
        else:
            return 1.0
        return 6 * x**5 - 15 * x**4 + 10 * x**3

    expect, _ = quad(lambda t: spd * math.sin(math.radians(gam) * w(t)), 0, T, points=[4, 26])
    assert h[-1] == pytest.approx(expect, abs=1e-7)
    assert expect == pytest.approx(45.6, abs=0.5)


def test_straight_north_matches_ode_solution():
    spd, T = 50.0, 200.0
    tr = build_trajectory([Straight(T)], Start(60.0, 10.0, 100.0, 0.0, spd), 10.0)
    L, lam, h = ecef_to_geodetic(tr.r_eb_e[-1])

    def rhs(t, y):
        R_N, _ = radii_of_curvature(y[0])
        return [spd / (R_N + 100.0)]

    sol = solve_ivp(rhs, (0, T), [math.radians(60.0)], rtol=1e-13, atol=1e-15)
    assert (L - sol.y[0, -1]) * 6.4e6 == pytest.approx(0.0, abs=1e-6)
    assert lam == pytest.approx(math.radians(10.0), abs=1e-15)
    assert h == pytest.approx(100.0, abs=1e-7)


def test_segment_validation():
    with pytest.raises(ValueError, match="Static"):
        build_trajectory([Static(10.0)], Start(0.0, 0.0, 0.0, speed_mps=5.0))
    with pytest.raises(ValueError, match="ramp_s"):
        build_trajectory([Turn(10.0, 90.0, ramp_s=6.0)], START)
    with pytest.raises(ValueError, match="negative"):
        build_trajectory([Accelerate(10.0, -5.0)], Start(0.0, 0.0, 0.0, speed_mps=2.0))


# --- the exact IMU ------------------------------------------------------------------------------


def test_exact_imu_at_rest_is_gravity_and_earth_rate():
    tr = build_trajectory([Static(5.0)], Start(51.0, -1.0, 80.0, heading_deg=40.0), 10.0)
    imu = exact_imu(tr, 100.0)
    # rates from the exact 0.01 s intervals (diff of absolute float GPS seconds is rounded)
    w, f = imu.dtheta_rad / 0.01, imu.dvel_mps / 0.01
    C_e_b = tr.C_b_e[0].T
    assert np.abs(f - C_e_b @ -gravity_ecef(tr.r_eb_e[0])).max() < 1e-12
    assert np.abs(w - C_e_b @ np.array([0, 0, OMEGA_IE_RADPS])).max() < 1e-16
    # the Earth rate seen by a level body: north component Omega cos L, down -Omega sin L
    L = math.radians(51.0)
    C_n_b = tr.C_b_n()[0].T
    w_n = C_n_b.T @ w[0]
    assert w_n == pytest.approx([OMEGA_IE_RADPS * math.cos(L), 0, -OMEGA_IE_RADPS * math.sin(L)])
    assert imu.n == 500 and imu.dt_s[0] == pytest.approx(0.01)


def test_exact_imu_level_turn_physics():
    spd, rate_dps = 20.0, 6.0
    T = 60.0
    segs = [Turn(T, rate_dps * (T - 2.0), ramp_s=2.0)]
    tr = build_trajectory(segs, Start(0.0, 0.0, 0.0, 0.0, spd), 100.0)
    imu = exact_imu(tr, 100.0)
    w, f = imu.dtheta_rad / 0.01, imu.dvel_mps / 0.01
    mid = slice(1000, 5000)  # constant-rate part
    # centripetal acceleration to the right, gravity up, yaw rate about z (+ Earth and transport
    # rates, < 1e-4 rad/s and 2e-3 m/s² here)
    assert np.abs(w[mid, 2] - math.radians(rate_dps)).max() < 1e-4
    assert np.abs(f[mid, 1] - spd * math.radians(rate_dps)).max() < 3e-3
    assert np.abs(f[mid, 2] + 9.78).max() < 0.01


def test_quadrature_converged(all_axes):
    tr, imu = all_axes
    sub = tr.resample(tr.t_rel_s[:2001])
    a = exact_imu(sub, 100.0)
    b = exact_imu(sub, 100.0, n_gauss=12)
    assert np.abs(a.dtheta_rad - b.dtheta_rad).max() < 1e-16
    assert np.abs(a.dvel_mps - b.dvel_mps).max() < 1e-14
    # a node grid finer than the IMU (pieces summed per IMU interval) gives the same increments
    assert np.abs(a.dvel_mps - imu.dvel_mps[:2000]).max() < 1e-13


def test_imu_rate_differs_from_node_rate(all_axes):
    tr, imu = all_axes
    imu50 = exact_imu(tr, 50.0)
    assert np.abs(imu50.dtheta_rad - imu.dtheta_rad.reshape(-1, 2, 3).sum(1)).max() < 1e-15
    assert np.abs(imu50.dvel_mps - imu.dvel_mps.reshape(-1, 2, 3).sum(1)).max() < 1e-12


def test_all_axes_motion_is_rich(all_axes):
    tr, imu = all_axes
    w, f = imu.rates()
    assert tr.duration_s == pytest.approx(600.0)
    # every body axis rotates by more than 0.05 rad/s at some time, the height changes
    assert np.all(np.abs(w).max(axis=0) > 0.05)
    _, _, h = ecef_to_geodetic(tr.r_eb_e)
    assert h.max() - h.min() > 50.0


def test_exact_imu_integrates_back_local_integrator(all_axes):
    tr, imu = all_axes
    pos, C = integrate_local(
        tr.r_eb_e[0], tr.v_eb_e[0], tr.C_b_e[0], imu.dtheta_rad, imu.dvel_mps, 0.01
    )
    err = np.linalg.norm(pos - tr.r_eb_e, axis=1)
    print(f"local integrator: max position error {err.max():.2e} m over 600 s at 100 Hz")
    assert err.max() < 0.01
    assert np.abs(log_so3(C.T @ tr.C_b_e[-1])).max() < 1e-6


def test_exact_imu_integrates_back_run_ins(all_axes):
    mech = pytest.importorskip("tightnav.ins.mechanization")
    tr, imu = all_axes
    out = mech.run_ins(
        imu, tr.r_eb_e[0], tr.v_eb_e[0], tr.C_b_e[0], tr.t_gps_s[0], coning_sculling=True
    )
    err = np.linalg.norm(out.r_eb_e - tr.r_eb_e, axis=1)
    print(f"run_ins: max position error {err.max():.2e} m over 600 s at 100 Hz")
    assert err.max() < 0.01
    assert np.linalg.norm(out.v_eb_e - tr.v_eb_e, axis=1).max() < 1e-4


# --- PVA files ------------------------------------------------------------------------------------


def test_spirent_pva_trajectory(shared_data):
    path = shared_data / "spirent-rose" / "Rover-dynamic_PVA_Spirent.csv"
    if not path.exists():
        pytest.skip("Spirent PVA file absent")
    from tightnav.io.solution import read_truth

    sol = read_truth(path)
    tr = trajectory_from_file(path)
    assert tr.n == len(sol.gps_tow_s)
    assert float(tr.meta["max_position_residual_m"]) < 2e-3  # file positions: 1e-4..1e-3 m
    assert np.abs(tr.rpy_rad() - sol.rpy_rad)[:, :2].max() < 1e-9
    dyaw = np.angle(np.exp(1j * (tr.rpy_rad()[:, 2] - sol.rpy_rad[:, 2])))
    assert np.abs(dyaw).max() < 1e-9
    imu = exact_imu(tr, 100.0)
    pos = integrate_fast(tr, imu)
    ref = tr.evaluate_rel(0.01 * np.arange(1, imu.n + 1))[0]
    err = np.linalg.norm(pos[1:] - ref, axis=1)
    print(f"Spirent PVA, 600 s: integrated back within {err.max():.2e} m")
    assert err.max() < 0.01


def test_groves_profile_trajectory(shared_data):
    path = shared_data / "groves-profiles" / "Profile_3.csv"
    if not path.exists():
        pytest.skip("Groves profiles absent")
    raw = np.loadtxt(path, delimiter=",")
    tr = trajectory_from_file(path, t0_gps_s=1.3e9)
    L, lam, h = tr.llh()
    assert np.abs(np.rad2deg(L) - raw[:, 1]).max() * 1.1e5 < 2e-3  # metres
    assert np.abs(h - raw[:, 3]).max() < 2e-3
    v_n = np.einsum("nij,nj->ni", C_e_n(L, lam), tr.v_eb_e)
    assert np.abs(v_n - raw[:, 4:7]).max() < 1e-3
    imu = exact_imu(tr, 100.0)
    pos = integrate_fast(tr, imu)
    err = np.linalg.norm(pos - tr.r_eb_e, axis=1)
    print(f"Groves profile 3 (aircraft, 418 s): integrated back within {err.max():.2e} m")
    assert err.max() < 0.01


def test_groves_profile_bad_line(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("0,50,0,10,0,0,0,0,0,0\n0.01,50,0,10,0,0,0,0,0\n")
    with pytest.raises(InputFileError) as e:
        read_groves_profile(p)
    assert e.value.line == 2


def test_coordinated_turn_has_no_side_force():
    """Bank = atan(v psi_dot / g) to the right in a right turn: the specific force stays in the
    body x-z plane (f_y ~ 0) and |f| = sqrt(g² + (v psi_dot)²)."""
    spd, rate = 30.0, math.radians(5.0)
    T, ramp = 40.0, 4.0
    from tightnav.earth import gravity_ned

    g = float(gravity_ned(math.radians(10.0), 0.0)[2])
    bank = math.degrees(math.atan(spd * rate / g))
    segs = [Turn(T, math.degrees(rate) * (T - ramp), bank_deg=bank, ramp_s=ramp)]
    tr = build_trajectory(segs, Start(10.0, 20.0, 0.0, 0.0, spd), 100.0)
    f = exact_imu(tr, 100.0).dvel_mps / 0.01
    mid = slice(800, 3200)
    assert np.abs(f[mid, 1]).max() < 1e-3  # Coriolis (2 Omega v ~ 4e-3 m/s², mostly vertical)
    assert np.linalg.norm(f[mid], axis=1) == pytest.approx(math.hypot(g, spd * rate), abs=5e-3)
    assert np.rad2deg(tr.rpy_rad()[2000, 0]) == pytest.approx(bank, abs=1e-9)
