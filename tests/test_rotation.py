"""Tests of tightnav.rotation: seed worked examples, SciPy cross-checks and property tests.

Independent truth: the seed's printed matrices (section 3), ``scipy.linalg.expm``,
``scipy.spatial.transform.Rotation`` and ``scipy.linalg.polar``. Property tests use seeded
random arrays (hypothesis is not installed in the venv).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm, polar
from scipy.spatial.transform import Rotation

from tightnav import rotation as R

RNG_SEED = 20240409


def rng() -> np.random.Generator:
    return np.random.default_rng(RNG_SEED)


def random_quats(n: int, gen: np.random.Generator) -> np.ndarray:
    q = gen.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def random_dcms(n: int, gen: np.random.Generator) -> np.ndarray:
    return Rotation.from_quat(random_quats(n, gen)).as_matrix()


def assert_rotation(C: np.ndarray, tol: float = 1e-13) -> None:
    C = np.asarray(C)
    eye = np.broadcast_to(np.eye(3), C.shape)
    np.testing.assert_allclose(np.swapaxes(C, -1, -2) @ C, eye, atol=tol)
    np.testing.assert_allclose(np.linalg.det(C), 1.0, atol=tol)


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# --- seed worked examples (section 3) -------------------------------------------------------------

SEED_CB2N_321 = np.array(
    [[0.4924, -0.4568, 0.7408], [0.5868, 0.8029, 0.1050], [-0.6428, 0.3830, 0.6634]]
)
SEED_CB2N_312 = np.array(
    [[0.2462, -0.6634, 0.7066], [0.7934, 0.5567, 0.2462], [-0.5567, 0.5000, 0.6634]]
)
SEED_V = np.array([0.6096, 0.5747, 0.3260])
SEED_EXP_V = np.array(
    [[0.7960, -0.1201, 0.5932], [0.4475, 0.7767, -0.4432], [-0.4075, 0.6183, 0.6721]]
)


def test_seed_euler321_example() -> None:
    # z 50 deg, then y 40 deg, then x 30 deg
    C = R.euler321_to_dcm(np.radians(30.0), np.radians(40.0), np.radians(50.0))
    np.testing.assert_allclose(C, SEED_CB2N_321, atol=1e-4)
    np.testing.assert_allclose(C, _rz(np.radians(50)) @ _ry(np.radians(40)) @ _rx(np.radians(30)))
    roll, pitch, yaw = R.dcm_to_euler321(C)
    np.testing.assert_allclose(np.degrees([roll, pitch, yaw]), [30.0, 40.0, 50.0], atol=1e-12)


def test_seed_euler312_example() -> None:
    # z 50 deg, then x 30 deg, then y 40 deg; roll is about x, pitch about y, yaw about z
    C = R.euler312_to_dcm(np.radians(30.0), np.radians(40.0), np.radians(50.0))
    np.testing.assert_allclose(C, SEED_CB2N_312, atol=1e-4)
    np.testing.assert_allclose(C, _rz(np.radians(50)) @ _rx(np.radians(30)) @ _ry(np.radians(40)))
    roll, pitch, yaw = R.dcm_to_euler312(C)
    np.testing.assert_allclose(np.degrees([roll, pitch, yaw]), [30.0, 40.0, 50.0], atol=1e-12)


def test_seed_exp_example_and_convention() -> None:
    """exp([V x]) with the seed's skew and (1 - cos v)/v^2 reproduces the printed R."""
    C = R.exp_so3(SEED_V)
    np.testing.assert_allclose(C, SEED_EXP_V, atol=1e-4)
    np.testing.assert_allclose(C, expm(R.skew(SEED_V)), atol=1e-14)
    # the slide's typo (last term over |v| instead of |v|^2) does not reproduce the printed R
    K = R.skew(SEED_V)
    v = np.linalg.norm(SEED_V)
    typo = np.eye(3) + np.sin(v) / v * K + (1 - np.cos(v)) / v * (K @ K)
    assert np.abs(typo - SEED_EXP_V).max() > 1e-2
    # nor does the transposed convention expm(-[V x])
    assert np.abs(expm(-K) - SEED_EXP_V).max() > 1e-1


def test_seed_rotation_vector_example() -> None:
    """Seed: axis [0, 0, 1], 90 deg."""
    C = R.exp_so3(np.array([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(C, _rz(np.pi / 2), atol=1e-15)
    np.testing.assert_allclose(C @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)


# --- skew -----------------------------------------------------------------------------------------


def test_skew_cross_product_and_inverse() -> None:
    g = rng()
    a = g.normal(size=(50, 3))
    b = g.normal(size=(50, 3))
    K = R.skew(a)
    assert K.shape == (50, 3, 3)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", K, b), np.cross(a, b), atol=1e-14)
    np.testing.assert_array_equal(K, -np.swapaxes(K, 1, 2))
    np.testing.assert_array_equal(R.unskew(K), a)
    np.testing.assert_array_equal(R.skew(a[0]), K[0])
    # seed layout
    np.testing.assert_array_equal(R.skew([1.0, 2.0, 3.0]), [[0, -3, 2], [3, 0, -1], [-2, 1, 0]])
    # unskew of a general matrix is the vector of its antisymmetric part
    M = g.normal(size=(3, 3))
    np.testing.assert_allclose(R.skew(R.unskew(M)), 0.5 * (M - M.T), atol=1e-15)


def test_shape_errors() -> None:
    with pytest.raises(ValueError):
        R.skew([1.0, 2.0])
    with pytest.raises(ValueError):
        R.unskew(np.eye(2))
    with pytest.raises(ValueError):
        R.quat_to_dcm([1.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        R.quat_normalize([0.0, 0.0, 0.0, 0.0])


# --- exp / log ------------------------------------------------------------------------------------


def test_exp_matches_expm_and_scipy() -> None:
    g = rng()
    phi = g.normal(size=(200, 3)) * g.uniform(0, 3.2, size=(200, 1))
    C = R.exp_so3(phi)
    ref = Rotation.from_rotvec(phi).as_matrix()
    np.testing.assert_allclose(C, ref, atol=1e-14)
    for i in range(0, 200, 40):
        np.testing.assert_allclose(C[i], expm(R.skew(phi[i])), atol=1e-13)
        np.testing.assert_allclose(R.exp_so3(phi[i]), C[i], atol=0)
    assert_rotation(C)
    np.testing.assert_array_equal(R.rodrigues(phi), C)


@pytest.mark.parametrize("theta", [0.0, 1e-12, 1e-8, 9.99999e-5, 1e-4, 1.00001e-4, 1e-3, 0.1])
def test_exp_small_angle_accuracy(theta: float) -> None:
    axis = np.array([0.3, -0.5, 0.8])
    axis /= np.linalg.norm(axis)
    phi = theta * axis
    C = R.exp_so3(phi)
    # exact reference from the closed form with well-conditioned trig (no cancellation)
    K = R.skew(axis)
    ref = np.eye(3) + np.sin(theta) * K + 2.0 * np.sin(theta / 2) ** 2 * (K @ K)
    np.testing.assert_allclose(C, ref, atol=2e-16)
    assert_rotation(C, tol=5e-16)


def test_exp_continuous_at_branch_points() -> None:
    """No jump at the 1e-4 series threshold or at the seed's 1e-8 threshold."""
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    for t0 in (1e-8, 1e-4):
        below = R.exp_so3(axis * t0 * (1 - 1e-9))
        above = R.exp_so3(axis * t0 * (1 + 1e-9))
        # derivative of C w.r.t. theta is ~1, so the step in theta is 2e-9 * t0
        assert np.abs(above - below).max() < 2.5e-9 * t0 + 3e-16
    # agrees with the seed's first-order branch I + [alpha x] at 1e-8 to rounding
    alpha = axis * 1e-8
    np.testing.assert_allclose(R.rodrigues(alpha), np.eye(3) + R.skew(alpha), atol=1e-16)


def test_log_round_trip_random() -> None:
    g = rng()
    C = random_dcms(500, g)
    phi = R.log_so3(C)
    assert np.all(np.linalg.norm(phi, axis=1) <= np.pi + 1e-15)
    np.testing.assert_allclose(R.exp_so3(phi), C, atol=2e-15)
    ref = Rotation.from_matrix(C).as_rotvec()
    np.testing.assert_allclose(phi, ref, atol=1e-13)
    # log(exp(phi)) = phi inside the ball of radius pi
    phi2 = g.normal(size=(500, 3))
    phi2 *= (g.uniform(0, np.pi - 1e-6, size=500) / np.linalg.norm(phi2, axis=1))[:, None]
    np.testing.assert_allclose(R.log_so3(R.exp_so3(phi2)), phi2, atol=1e-13)


@pytest.mark.parametrize("theta", [0.0, 1e-15, 1e-12, 1e-9, 1e-8, 1e-6, 1e-4, 1e-3])
def test_log_near_zero(theta: float) -> None:
    axis = np.array([-0.2, 0.9, 0.4])
    axis /= np.linalg.norm(axis)
    phi = R.log_so3(R.exp_so3(theta * axis))
    np.testing.assert_allclose(phi, theta * axis, rtol=1e-12, atol=1e-22)


@pytest.mark.parametrize("delta", [0.0, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3])
def test_log_near_pi(delta: float) -> None:
    g = rng()
    for axis in [*np.eye(3), *g.normal(size=(5, 3))]:
        axis = axis / np.linalg.norm(axis)
        theta = np.pi - delta
        C = R.exp_so3(theta * axis)
        phi = R.log_so3(C)
        np.testing.assert_allclose(np.linalg.norm(phi), theta, atol=2e-15)
        np.testing.assert_allclose(R.exp_so3(phi), C, atol=2e-15)
        if delta > 0:  # away from exactly pi the axis sign is determined
            np.testing.assert_allclose(phi, theta * axis, atol=1e-14)
        else:
            assert min(np.abs(phi - theta * axis).max(), np.abs(phi + theta * axis).max()) < 1e-14


# --- Euler angles ---------------------------------------------------------------------------------


def random_euler(n: int, gen: np.random.Generator, middle_max: float) -> tuple:
    a = gen.uniform(-np.pi, np.pi, n)
    b = gen.uniform(-middle_max, middle_max, n)
    c = gen.uniform(-np.pi, np.pi, n)
    return a, b, c


def test_euler321_against_scipy_and_round_trip() -> None:
    g = rng()
    roll, pitch, yaw = random_euler(300, g, np.pi / 2 - 1e-6)
    C = R.euler321_to_dcm(roll, pitch, yaw)
    assert C.shape == (300, 3, 3)
    ref = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll])).as_matrix()
    np.testing.assert_allclose(C, ref, atol=1e-15)
    assert_rotation(C)
    r2, p2, y2 = R.dcm_to_euler321(C)
    np.testing.assert_allclose(r2, roll, atol=1e-9)  # 1/cos(pitch) amplification near +-90 deg
    np.testing.assert_allclose(p2, pitch, atol=1e-9)
    np.testing.assert_allclose(y2, yaw, atol=1e-9)
    np.testing.assert_allclose(R.euler321_to_dcm(r2, p2, y2), C, atol=1e-15)
    # well away from gimbal lock the angles themselves come back to rounding
    m = np.abs(pitch) < 1.4
    got = np.column_stack([r2, p2, y2])[m]
    np.testing.assert_allclose(got, np.column_stack([roll, pitch, yaw])[m], atol=1e-14)


def test_euler321_single_returns_floats_and_matches_vectorised() -> None:
    C = R.euler321_to_dcm(0.1, -0.2, 2.5)
    assert C.shape == (3, 3)
    out = R.dcm_to_euler321(C)
    assert all(isinstance(x, float) for x in out)
    np.testing.assert_allclose(out, [0.1, -0.2, 2.5], atol=1e-15)


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-13, -np.pi / 2 + 1e-14])
def test_euler321_gimbal_lock(pitch: float) -> None:
    for roll, yaw in [(0.3, 1.0), (-2.0, -3.0), (0.0, 0.5)]:
        C = R.euler321_to_dcm(roll, pitch, yaw)
        r2, p2, y2 = R.dcm_to_euler321(C)
        assert abs(p2 - pitch) < 1e-6
        np.testing.assert_allclose(R.euler321_to_dcm(r2, p2, y2), C, atol=1e-12)


def test_euler312_against_scipy_and_round_trip() -> None:
    g = rng()
    pitch, roll, yaw = random_euler(300, g, np.pi / 2 - 1e-6)  # roll is the middle angle of 312
    C = R.euler312_to_dcm(roll, pitch, yaw)
    ref = Rotation.from_euler("ZXY", np.column_stack([yaw, roll, pitch])).as_matrix()
    np.testing.assert_allclose(C, ref, atol=1e-15)
    assert_rotation(C)
    r2, p2, y2 = R.dcm_to_euler312(C)
    np.testing.assert_allclose(R.euler312_to_dcm(r2, p2, y2), C, atol=1e-15)
    m = np.abs(roll) < 1.4
    np.testing.assert_allclose(r2[m], roll[m], atol=1e-14)
    np.testing.assert_allclose(p2[m], pitch[m], atol=1e-14)
    np.testing.assert_allclose(y2[m], yaw[m], atol=1e-14)


@pytest.mark.parametrize("roll", [np.pi / 2, -np.pi / 2])
def test_euler312_gimbal_lock(roll: float) -> None:
    for pitch, yaw in [(0.3, 1.0), (-2.0, -3.0)]:
        C = R.euler312_to_dcm(roll, pitch, yaw)
        r2, p2, y2 = R.dcm_to_euler312(C)
        assert abs(r2 - roll) < 1e-6
        assert p2 == 0.0
        np.testing.assert_allclose(R.euler312_to_dcm(r2, p2, y2), C, atol=1e-12)


# --- quaternions ----------------------------------------------------------------------------------


def test_quat_to_dcm_matches_scipy_and_vector_rotation() -> None:
    g = rng()
    q = random_quats(300, g)
    C = R.quat_to_dcm(q)
    ref = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # SciPy is scalar-last
    np.testing.assert_allclose(C, ref, atol=1e-15)
    assert_rotation(C)
    v = g.normal(size=(300, 3))
    qv = np.column_stack([np.zeros(300), v])
    rotated = R.quat_multiply(R.quat_multiply(q, qv), R.quat_conjugate(q))
    np.testing.assert_allclose(rotated[:, 0], 0.0, atol=1e-14)
    np.testing.assert_allclose(rotated[:, 1:], np.einsum("nij,nj->ni", C, v), atol=1e-14)
    # non-unit quaternions give the rotation of q/|q|
    np.testing.assert_allclose(R.quat_to_dcm(3.7 * q), C, atol=1e-15)


def test_quat_multiply_composes_like_matrices() -> None:
    g = rng()
    p = random_quats(100, g)
    q = random_quats(100, g)
    pq = R.quat_multiply(p, q)
    np.testing.assert_allclose(np.linalg.norm(pq, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(R.quat_to_dcm(pq), R.quat_to_dcm(p) @ R.quat_to_dcm(q), atol=1e-15)
    # Hamilton units: i j = k, j k = i, k i = j, i i = -1
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    np.testing.assert_array_equal(R.quat_multiply(i, j), k)
    np.testing.assert_array_equal(R.quat_multiply(j, k), i)
    np.testing.assert_array_equal(R.quat_multiply(k, i), j)
    np.testing.assert_array_equal(R.quat_multiply(i, i), [-1.0, 0.0, 0.0, 0.0])
    # q * conj(q) = identity
    np.testing.assert_allclose(
        R.quat_multiply(p, R.quat_conjugate(p)), np.tile([1.0, 0, 0, 0], (100, 1)), atol=1e-15
    )


def test_quat_normalize() -> None:
    q = np.array([[2.0, 0.0, 0.0, 0.0], [-1.0, 1.0, 1.0, 1.0]])
    np.testing.assert_allclose(R.quat_normalize(q), [[1, 0, 0, 0], [-0.5, 0.5, 0.5, 0.5]])
    with pytest.raises(ValueError):
        R.quat_normalize(np.array([[1.0, 0, 0, 0], [0.0, 0, 0, 0]]))


def test_dcm_to_quat_round_trip_and_canonical() -> None:
    g = rng()
    q = random_quats(500, g)
    q *= np.sign(q[:, :1])
    back = R.dcm_to_quat(R.quat_to_dcm(q))
    np.testing.assert_allclose(back, q, atol=1e-15)
    assert np.all(back[:, 0] >= 0.0)
    np.testing.assert_allclose(R.dcm_to_quat(R.quat_to_dcm(q[7])), q[7], atol=1e-15)


@pytest.mark.parametrize("axis", [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1.0, -1.0, 2.0]])
def test_dcm_to_quat_half_turn(axis: list) -> None:
    """Shepperd's branches: 180 deg rotations have q0 = 0 and need the diagonal branches."""
    u = np.asarray(axis) / np.linalg.norm(axis)
    for theta in (np.pi, np.pi - 1e-10, np.pi - 1e-6):
        C = R.exp_so3(theta * u)
        q = R.dcm_to_quat(C)
        np.testing.assert_allclose(R.quat_to_dcm(q), C, atol=1e-15)
        np.testing.assert_allclose(abs(q[0]), np.cos(theta / 2), atol=1e-15)
        np.testing.assert_allclose(np.abs(q[1:]), np.sin(theta / 2) * np.abs(u), atol=1e-15)


def test_rotvec_quat_consistency() -> None:
    g = rng()
    phi = g.normal(size=(300, 3))
    phi *= (g.uniform(0, np.pi - 1e-6, size=300) / np.linalg.norm(phi, axis=1))[:, None]
    phi[:5] *= 1e-9  # small-angle branch
    q = R.rotvec_to_quat(phi)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(R.quat_to_dcm(q), R.exp_so3(phi), atol=1e-15)
    ref = Rotation.from_rotvec(phi).as_quat()[:, [3, 0, 1, 2]]
    np.testing.assert_allclose(q * np.sign(q[:, :1]), ref * np.sign(ref[:, :1]), atol=1e-15)
    np.testing.assert_allclose(R.quat_to_rotvec(q), phi, rtol=1e-13, atol=1e-17)
    # -q is the same rotation: same rotation vector
    np.testing.assert_allclose(R.quat_to_rotvec(-q), phi, rtol=1e-13, atol=1e-17)


def test_quat_to_rotvec_identity_and_half_turn() -> None:
    np.testing.assert_array_equal(R.quat_to_rotvec([1.0, 0, 0, 0]), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(R.quat_to_rotvec([0.0, 0, 0, 1.0]), [0, 0, np.pi], atol=1e-15)
    np.testing.assert_allclose(R.quat_to_rotvec([-0.0, 0, 0, -1.0]), [0, 0, -np.pi], atol=1e-15)


def test_euler321_quaternion() -> None:
    g = rng()
    roll, pitch, yaw = random_euler(300, g, np.pi / 2 - 1e-3)
    q = R.euler321_to_quat(roll, pitch, yaw)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(R.quat_to_dcm(q), R.euler321_to_dcm(roll, pitch, yaw), atol=1e-15)
    r2, p2, y2 = R.quat_to_euler321(q)
    got = np.column_stack([r2, p2, y2])
    np.testing.assert_allclose(got, np.column_stack([roll, pitch, yaw]), atol=1e-12)
    # seed example through quaternions
    q1 = R.euler321_to_quat(np.radians(30), np.radians(40), np.radians(50))
    np.testing.assert_allclose(R.quat_to_dcm(q1), SEED_CB2N_321, atol=1e-4)


# --- orthonormalize -------------------------------------------------------------------------------


def test_orthonormalize() -> None:
    g = rng()
    C = random_dcms(50, g)
    noisy = C + 1e-6 * g.normal(size=C.shape)
    O = R.orthonormalize(noisy)
    assert_rotation(O, tol=1e-14)
    assert np.abs(O - C).max() < 1e-5
    for i in range(
        0, 50, 10
    ):  # nearest orthogonal matrix = unitary factor of the polar decomposition
        U, _ = polar(noisy[i])
        np.testing.assert_allclose(O[i], U, atol=1e-14)
    np.testing.assert_allclose(R.orthonormalize(C), C, atol=1e-15)
    # a reflection comes back as a proper rotation
    Rf = np.diag([1.0, 1.0, -1.0]) @ C[0]
    assert_rotation(R.orthonormalize(Rf), tol=1e-14)
