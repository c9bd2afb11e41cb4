"""ECEF strapdown mechanization: reference vs compiled loop, rest and dynamic truth, streaming API.

Truth is built here from the ECEF-frame kinematics, independent of the mechanization: a body at
rest senses ``f_ib_b = -C_e_b g(r)`` and ``omega_ib_b = C_e_b omega_ie`` exactly. A moving body
(:class:`CircleTruth`) moves on a horizontal circle in the tangent plane of a fixed origin (with a
slow vertical oscillation) while rolling and pitching sinusoidally, its yaw following the velocity
direction. r, v, a, C_b_e and omega_eb_b are closed-form functions of time; the IMU outputs are

    omega_ib_b = omega_eb_b + C_e_b omega_ie_e
    f_ib_b     = C_e_b (a_eb_e + 2 Omega_ie v_eb_e - g(r_eb_e))      (Groves 5.36 rearranged)

and their interval integrals (increments) come from 8-point Gauss-Legendre quadrature.
"""

from __future__ import annotations

import numpy as np
import pytest

from tightnav.earth import OMEGA_IE_E, gravity_ecef
from tightnav.frames import C_e_n, geodetic_to_ecef
from tightnav.imu.data import ImuData
from tightnav.ins.mechanization import (
    NavState,
    Strapdown,
    gravity_ecef_numba,
    integrate,
    nav_equations_ecef,
    run_ins,
    split_increment,
)
from tightnav.rotation import euler321_to_dcm, exp_so3, log_so3, skew


class CircleTruth:
    def __init__(
        self,
        lat_rad: float = np.radians(45.0),
        lon_rad: float = np.radians(10.0),
        h_m: float = 100.0,
        radius_m: float = 200.0,
        speed_mps: float = 20.0,
        roll_amp_rad: float = np.radians(10.0),
        roll_hz: float = 0.05,
        pitch_amp_rad: float = np.radians(5.0),
        pitch_hz: float = 0.03,
        climb_amp_m: float = 5.0,
        climb_hz: float = 0.01,
    ) -> None:
        self.r0 = geodetic_to_ecef(lat_rad, lon_rad, h_m)
        self.C_t_e = C_e_n(lat_rad, lon_rad).T  # tangent (NED at origin) to ECEF, constant
        self.R = radius_m
        self.w = speed_mps / radius_m
        self.ra, self.rw = roll_amp_rad, 2 * np.pi * roll_hz
        self.pa, self.pw = pitch_amp_rad, 2 * np.pi * pitch_hz
        self.za, self.zw = climb_amp_m, 2 * np.pi * climb_hz

    def euler(self, t):
        phi = self.ra * np.sin(self.rw * t + 0.3)
        theta = self.pa * np.sin(self.pw * t)
        psi = self.w * t
        dphi = self.ra * self.rw * np.cos(self.rw * t + 0.3)
        dtheta = self.pa * self.pw * np.cos(self.pw * t)
        dpsi = np.full_like(t, self.w)
        return phi, theta, psi, dphi, dtheta, dpsi

    def pva(self, t):
        """r_eb_e, v_eb_e, a_eb_e (N, 3) and C_b_e (N, 3, 3), omega_eb_b (N, 3)."""
        t = np.asarray(t, dtype=np.float64)
        R, w = self.R, self.w
        wt = w * t
        z = -self.za * np.sin(self.zw * t)
        p = np.stack([R * np.sin(wt), R * (1 - np.cos(wt)), z], axis=-1)
        v = np.stack(
            [R * w * np.cos(wt), R * w * np.sin(wt), -self.za * self.zw * np.cos(self.zw * t)], -1
        )
        a = np.stack(
            [
                -R * w * w * np.sin(wt),
                R * w * w * np.cos(wt),
                self.za * self.zw**2 * np.sin(self.zw * t),
            ],
            -1,
        )
        r_e = self.r0 + p @ self.C_t_e.T
        v_e = v @ self.C_t_e.T
        a_e = a @ self.C_t_e.T
        phi, theta, psi, dphi, dtheta, dpsi = self.euler(t)
        C_b_t = euler321_to_dcm(phi, theta, psi)
        C_b_e = self.C_t_e @ C_b_t
        sp, cp = np.sin(phi), np.cos(phi)
        st, ct = np.sin(theta), np.cos(theta)
        w_eb_b = np.stack(
            [dphi - dpsi * st, dtheta * cp + dpsi * sp * ct, -dtheta * sp + dpsi * cp * ct], -1
        )
        return r_e, v_e, a_e, C_b_e, w_eb_b

    def rates(self, t):
        """Instantaneous omega_ib_b (rad/s) and f_ib_b (m/s^2) at times t."""
        r, v, a, C, w_eb_b = self.pva(t)
        C_e_b = np.swapaxes(C, -1, -2)
        w_ib_b = w_eb_b + C_e_b @ OMEGA_IE_E
        cor = 2.0 * np.cross(OMEGA_IE_E, v)
        f_e = a + cor - gravity_ecef(r)
        f_b = np.einsum("nij,nj->ni", C_e_b, f_e)
        return w_ib_b, f_b

    def increments(self, t_edges, nodes: int = 8):
        """dtheta, dvel (N, 3) over the intervals between consecutive t_edges (N+1,)."""
        x, wq = np.polynomial.legendre.leggauss(nodes)
        a, b = t_edges[:-1], t_edges[1:]
        half = 0.5 * (b - a)
        tq = (0.5 * (a + b))[:, None] + half[:, None] * x[None, :]
        w_ib, f = self.rates(tq.ravel())
        w_ib = w_ib.reshape(tq.shape + (3,))
        f = f.reshape(tq.shape + (3,))
        dth = np.einsum("q,nqk->nk", wq, w_ib) * half[:, None]
        dv = np.einsum("q,nqk->nk", wq, f) * half[:, None]
        return dth, dv


DT = 0.01
N600 = 60_000  # 600 s at 100 Hz


def _rest_imu(L, lam, h, rpy, n=N600, dt=DT, t0=1.3e9):
    r = geodetic_to_ecef(L, lam, h)
    C_b_e = C_e_n(L, lam).T @ euler321_to_dcm(*rpy)
    f = -C_b_e.T @ gravity_ecef(r)
    w = C_b_e.T @ OMEGA_IE_E
    t = t0 + dt * np.arange(1, n + 1)
    return r, C_b_e, ImuData(t, np.tile(w, (n, 1)), np.tile(f, (n, 1)))


def test_numba_gravity_matches_earth_module():
    rng = np.random.default_rng(1)
    r = rng.normal(size=(200, 3)) * 7e6
    np.testing.assert_allclose(gravity_ecef_numba(r), gravity_ecef(r), rtol=1e-14, atol=1e-15)
    assert np.all(gravity_ecef_numba(np.zeros(3)) == 0.0)


def test_reference_single_step_known_values():
    # pure rotation about body z with no Earth-rate error: attitude increment = exp(alpha)
    r = geodetic_to_ecef(0.3, 0.2, 10.0)
    C0 = C_e_n(0.3, 0.2).T
    w = np.array([0.0, 0.0, 0.5])
    f = -C0.T @ gravity_ecef(r)
    r1, v1, C1 = nav_equations_ecef(0.01, r, C0, np.zeros(3), f, w)
    a_ie = OMEGA_IE_E[2] * 0.01
    C_Earth = exp_so3(np.array([0.0, 0.0, -a_ie]))
    np.testing.assert_allclose(C1, C_Earth @ C0 @ exp_so3(w * 0.01), atol=1e-15)
    # small-angle branch (|alpha| <= 1e-8): C_new_old = I + [alpha x]
    w_small = np.array([1e-7, 0.0, 0.0])
    _, _, C2 = nav_equations_ecef(0.01, r, C0, np.zeros(3), f, w_small)
    np.testing.assert_allclose(C0.T @ C_Earth.T @ C2, np.eye(3) + skew(w_small * 0.01), atol=1e-15)


@pytest.mark.parametrize("precise", [False, True])
@pytest.mark.parametrize("cs_input", ["rates", "increments"])
def test_compiled_loop_matches_numpy_reference(precise, cs_input):
    """3000 steps of the dynamic truth's IMU: compiled == reference to 1e-9 relative."""
    T = CircleTruth()
    n = 3000
    te = np.arange(n + 1) * DT
    dth, dv = T.increments(te)
    r, v, _, C, _ = T.pva(te[:1])
    imu = ImuData(te[1:], dtheta_rad=dth, dvel_mps=dv)
    if cs_input == "rates":
        imu = imu.as_rates()
    tr = run_ins(imu, r[0], v[0], C[0], 0.0, precise=precise)
    w, f = imu.rates()
    rr, vv, CC = r[0], v[0], C[0]
    for k in range(n):
        rr, vv, CC = nav_equations_ecef(DT, rr, CC, vv, f[k], w[k], precise=precise)
        if k in (0, 99, n - 1):
            print(
                f"step {k + 1}: |dr| {np.linalg.norm(tr.r_eb_e[k + 1] - rr):.1e} m, "
                f"|dv| {np.linalg.norm(tr.v_eb_e[k + 1] - vv):.1e} m/s, "
                f"|dC| {np.abs(tr.C_b_e[k + 1] - CC).max():.1e}"
            )
            # relative: position to its displacement scale, velocity to speed, DCM entries
            dr = np.linalg.norm(tr.r_eb_e[k + 1] - rr)
            assert dr <= 1e-9 * np.linalg.norm(rr - r[0]) + 1e-9
            assert np.linalg.norm(tr.v_eb_e[k + 1] - vv) <= 1e-9 * np.linalg.norm(vv)
            assert np.abs(tr.C_b_e[k + 1] - CC).max() <= 1e-9
    assert tr.t_gps_s[-1] == pytest.approx(te[-1], abs=1e-12)


@pytest.mark.parametrize(
    "rpy_deg",
    [(0.0, 0.0, 0.0), (0.0, 0.0, 137.0), (25.0, -40.0, 300.0), (-170.0, 80.0, 45.0)],
)
@pytest.mark.parametrize("precise", [False, True])
def test_rest_600s_stays_put(rpy_deg, precise):
    """Error-free IMU at rest: |dr| < 1 mm and |dv| < 1e-5 m/s after 600 s at 100 Hz."""
    L, lam, h = np.radians(47.3), np.radians(-122.2), 250.0
    r, C_b_e, imu = _rest_imu(L, lam, h, np.radians(rpy_deg))
    tr = run_ins(imu, r, np.zeros(3), C_b_e, imu.t_gps_s[0] - DT, precise=precise)
    dr = np.linalg.norm(tr.r_eb_e - r, axis=1).max()
    dv = np.linalg.norm(tr.v_eb_e, axis=1).max()
    datt = np.linalg.norm(log_so3(tr.C_b_e[-1] @ C_b_e.T))
    print(f"rest {rpy_deg} precise={precise}: dr {dr:.2e} m, dv {dv:.2e} m/s, datt {datt:.1e} rad")
    assert tr.t_gps_s.shape == (N600 + 1,)
    assert dr < 1e-3
    assert dv < 1e-5
    assert datt < 1e-9


def _dynamic_run(T, cs, precise, n=N600):
    te = np.arange(n + 1) * DT
    dth, dv = T.increments(te)
    imu = ImuData(te[1:], dtheta_rad=dth, dvel_mps=dv)
    r, v, _, C, _ = T.pva(te)
    tr = run_ins(imu, r[0], v[0], C[0], 0.0, coning_sculling=cs, precise=precise)
    er = np.linalg.norm(tr.r_eb_e - r, axis=1)
    ev = np.linalg.norm(tr.v_eb_e - v, axis=1)
    ea = np.linalg.norm(log_so3(np.swapaxes(C, 1, 2) @ tr.C_b_e), axis=-1)
    return er, ev, ea


@pytest.mark.slow
def test_dynamic_yaw_turn_600s():
    """Constant-rate level turn (20 m/s, R 200 m, 45 deg N): Groves' form within 0.01 m."""
    T = CircleTruth(roll_amp_rad=0.0, pitch_amp_rad=0.0, climb_amp_m=0.0)
    er, ev, ea = _dynamic_run(T, cs=False, precise=False)
    print(f"yaw turn, Groves: final {er[-1]:.2e} m, max dv {ev.max():.2e}, datt {ea.max():.1e}")
    assert er[-1] < 0.01
    er, ev, ea = _dynamic_run(T, cs=True, precise=True)
    print(f"yaw turn, cs+precise: final {er[-1]:.2e} m, max dv {ev.max():.2e}, datt {ea.max():.1e}")
    assert er.max() < 1e-3


@pytest.mark.slow
def test_dynamic_all_axes_600s_needs_coning_sculling():
    """Turn + 10 deg roll / 5 deg pitch oscillation + climb: within 0.01 m with coning/sculling.

    Without the compensation the two-sample errors of the rolling/pitching motion accumulate to
    several cm (asserted > 0.01 m, so the test shows the compensation is what makes it pass).
    """
    T = CircleTruth()
    er0, _, _ = _dynamic_run(T, cs=False, precise=False)
    er1, ev1, ea1 = _dynamic_run(T, cs=True, precise=False)
    er2, ev2, ea2 = _dynamic_run(T, cs=True, precise=True)
    print(f"all axes: plain {er0[-1]:.2e} m, cs {er1[-1]:.2e} m, cs+precise {er2[-1]:.2e} m")
    assert er0[-1] > 0.01
    assert er1[-1] < 0.01
    assert er2.max() < 1e-3 and ev2.max() < 1e-5 and ea2.max() < 1e-8


def test_split_increment_adds_up():
    a = np.array([0.1, -0.2, 0.3])
    u = np.array([1.0, 2.0, -3.0])
    (a1, u1), (a2, u2) = split_increment(a, u, 0.3)
    np.testing.assert_allclose(a1, 0.3 * a)
    np.testing.assert_array_equal(a1 + a2, a)
    np.testing.assert_array_equal(u1 + u2, u)
    with pytest.raises(ValueError):
        split_increment(a, u, 1.5)


def test_streaming_blocks_and_epoch_splits_match_one_run():
    """Propagating to GNSS epochs that fall inside IMU intervals == one uninterrupted run.

    With constant rates (body at rest) a linear split is exact, so stopping at 0.005 s offsets
    must not change the result beyond rounding.
    """
    L, lam, h = np.radians(30.0), np.radians(120.0), 50.0
    r, C_b_e, imu = _rest_imu(L, lam, h, np.radians([5.0, 3.0, 60.0]), n=2000)
    imu = imu.as_increments()
    t0 = imu.t_gps_s[0] - DT
    whole = integrate(NavState(t0, r, np.zeros(3), C_b_e), imu, coning_sculling=True)
    sd = Strapdown(r, np.zeros(3), C_b_e, t0, coning_sculling=True)
    epochs = t0 + np.arange(1, 20) * 1.0 + 0.0047  # not on IMU sample boundaries
    for te in epochs:
        sd.propagate_to(imu, te)
        assert sd.t_gps_s == pytest.approx(te, abs=1e-9)
    sd.propagate_to(imu, imu.t_gps_s[-1])
    assert sd.t_gps_s == pytest.approx(imu.t_gps_s[-1], abs=1e-9)
    np.testing.assert_allclose(sd.r_eb_e, whole.r_eb_e[-1], atol=1e-6)
    np.testing.assert_allclose(sd.v_eb_e, whole.v_eb_e[-1], atol=1e-9)
    np.testing.assert_allclose(sd.C_b_e, whole.C_b_e[-1], atol=1e-12)


def test_streaming_dynamic_split_close_to_uninterrupted():
    """Dynamic truth, epochs every 1 s at a 0.3-interval offset: split error stays sub-mm."""
    T = CircleTruth()
    n = 2000
    te = np.arange(n + 1) * DT
    dth, dv = T.increments(te)
    imu = ImuData(te[1:], dtheta_rad=dth, dvel_mps=dv)
    r, v, _, C, _ = T.pva(te)
    sd = Strapdown(r[0], v[0], C[0], 0.0, coning_sculling=True)
    for k in range(1, 20):
        sd.propagate_to(imu, k + 0.003)
    sd.propagate_to(imu, te[-1])
    assert np.linalg.norm(sd.r_eb_e - r[-1]) < 1e-3
    # step() and propagate_block() agree with each other
    a = Strapdown(r[0], v[0], C[0], 0.0)
    b = Strapdown(r[0], v[0], C[0], 0.0)
    for k in range(50):
        a.step(dth[k], dv[k], DT)
    b.propagate_block(dth[:50], dv[:50], np.full(50, DT))
    np.testing.assert_array_equal(a.r_eb_e, b.r_eb_e)
    np.testing.assert_array_equal(a.C_b_e, b.C_b_e)
    assert a.t_gps_s == pytest.approx(b.t_gps_s)


def test_run_ins_starts_inside_an_interval_and_outputs_attitude():
    L, lam, h = np.radians(10.0), np.radians(20.0), 0.0
    rpy = np.radians([1.0, 2.0, 3.0])
    r, C_b_e, imu = _rest_imu(L, lam, h, rpy, n=500)
    t0 = imu.t_gps_s[10] + 0.004  # start mid-interval
    tr = run_ins(imu, r, np.zeros(3), C_b_e, t0)
    assert tr.t_gps_s[0] == t0
    assert tr.t_gps_s[1] == imu.t_gps_s[11]
    assert tr.t_gps_s.shape[0] == 500 - 11 + 1
    roll, pitch, yaw = tr.rpy()
    np.testing.assert_allclose(roll, rpy[0], atol=1e-9)
    np.testing.assert_allclose(pitch, rpy[1], atol=1e-9)
    np.testing.assert_allclose(yaw, rpy[2], atol=1e-9)
    np.testing.assert_allclose(tr.v_eb_n(), 0.0, atol=1e-8)
    L1, _, h1 = tr.geodetic()
    np.testing.assert_allclose(L1, L, atol=1e-12)
    np.testing.assert_allclose(h1, h, atol=1e-4)
    with pytest.raises(ValueError, match="before the IMU data start"):
        run_ins(imu, r, np.zeros(3), C_b_e, imu.t_gps_s[0] - 1.0)
    # a state time after the data: nothing to integrate, only the initial row
    tr = run_ins(imu, r, np.zeros(3), C_b_e, imu.t_gps_s[-1] + 1.0)
    assert tr.t_gps_s.shape == (1,)


def test_truth_generator_is_self_consistent():
    """The truth's omega_eb_b and v match finite differences of its own C_b_e and r."""
    T = CircleTruth()
    t = np.array([3.0, 17.0, 123.4])
    h = 1e-4
    r_p, v_p, _, C_p, _ = T.pva(t + h)
    r_m, v_m, _, C_m, _ = T.pva(t - h)
    r, v, a, C, w = T.pva(t)
    Cdot = (C_p - C_m) / (2 * h)
    W = np.swapaxes(C, 1, 2) @ Cdot
    np.testing.assert_allclose(
        0.5 * (W - np.swapaxes(W, 1, 2))[:, [2, 0, 1], [1, 2, 0]], w, atol=1e-7
    )
    h = 1e-3  # ECEF positions are ~6e6 m: a larger step keeps rounding below 1e-6 m/s
    r_p, v_p, _, _, _ = T.pva(t + h)
    r_m, v_m, _, _, _ = T.pva(t - h)
    np.testing.assert_allclose((r_p - r_m) / (2 * h), v, atol=1e-5)
    np.testing.assert_allclose((v_p - v_m) / (2 * h), a, atol=1e-5)


def test_coning_motion_compensation():
    """Roll and pitch oscillating at 1 Hz, 3 deg, 0.3 rad out of phase (elliptical coning), 60 s.

    Uncompensated, the non-commuting rotations drift the attitude (~1e-4 rad) and the position
    (~5 cm); the two-sample coning/sculling correction removes > 99.9% of both.
    """
    T = CircleTruth(
        roll_amp_rad=np.radians(3.0), roll_hz=1.0, pitch_amp_rad=np.radians(3.0), pitch_hz=1.0
    )
    er0, _, ea0 = _dynamic_run(T, cs=False, precise=True, n=6000)
    er1, _, ea1 = _dynamic_run(T, cs=True, precise=True, n=6000)
    print(f"coning: att {ea0[-1]:.1e} -> {ea1[-1]:.1e} rad, pos {er0[-1]:.1e} -> {er1[-1]:.1e} m")
    assert ea0[-1] > 3e-5
    assert ea1[-1] < 1e-3 * ea0[-1]
    assert er1[-1] < 1e-3 and er1[-1] < 0.01 * er0[-1]
