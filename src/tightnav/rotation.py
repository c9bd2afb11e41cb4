"""Rotations: skew-symmetric matrices, SO(3) exp/log (Rodrigues), Euler angles, quaternions.

Conventions (the same as the seed's section 3 and Groves' book):

- A direction cosine matrix (DCM) ``C_b_n`` maps coordinates resolved in frame b to frame n:
  ``v_n = C_b_n @ v_b``. It is proper orthogonal (``C^T C = I``, ``det C = +1``).
- Elementary matrices (seed, section 3; right-handed, "active"):
  ``R_x(a) = [[1, 0, 0], [0, cos a, -sin a], [0, sin a, cos a]]``,
  ``R_y(a) = [[cos a, 0, sin a], [0, 1, 0], [-sin a, 0, cos a]]``,
  ``R_z(a) = [[cos a, -sin a, 0], [sin a, cos a, 0], [0, 0, 1]]``.
- **Euler 321** (z-y-x, aerospace / Groves): ``C_b_n = R_z(yaw) R_y(pitch) R_x(roll)``; this is the
  transpose of Groves' ``Euler_to_CTM`` (which returns ``C_n_b``).
- **Euler 312** (z-x-y): ``C_b_n = R_z(yaw) R_x(roll) R_y(pitch)``. The angle names keep their
  axes in both sequences: ``roll`` is about x, ``pitch`` about y, ``yaw`` about z; only the
  order of the rotations differs.
- **Rotation vector** ``phi`` (rad): ``exp_so3(phi) = expm([phi x])``, the rotation by
  ``|phi|`` about the unit axis ``phi / |phi|``, right-hand rule. ``log_so3`` is its inverse with
  ``|phi|`` in ``[0, pi]``.
- **Quaternions** are Hamilton, scalar first, ``q = [q0, q1, q2, q3]``. The quaternion ``q_b_n``
  represents ``C_b_n``: ``(0, v_n) = q_b_n * (0, v_b) * conj(q_b_n)``, and products compose like
  matrices: ``quat_to_dcm(quat_multiply(p, q)) == quat_to_dcm(p) @ quat_to_dcm(q)``.
  Functions that return a quaternion return a unit quaternion with ``q0 >= 0`` where the
  docstring says "canonical".

Angles are in radians. Every function takes a single vector ``(3,)`` / matrix ``(3, 3)`` /
quaternion ``(4,)`` and, vectorised, stacks of them ``(..., 3)`` / ``(..., 3, 3)`` / ``(..., 4)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import ConfigError

__all__ = [
    "mounting_matrix",
    "dcm_to_euler312",
    "dcm_to_euler321",
    "dcm_to_quat",
    "euler312_to_dcm",
    "euler321_to_dcm",
    "euler321_to_quat",
    "exp_so3",
    "log_so3",
    "orthonormalize",
    "quat_conjugate",
    "quat_multiply",
    "quat_normalize",
    "quat_to_dcm",
    "quat_to_euler321",
    "quat_to_rotvec",
    "rodrigues",
    "rotvec_to_quat",
    "skew",
    "unskew",
]

#: Below this rotation angle (rad) the exp/log coefficients use their Taylor series.
_SMALL_ANGLE_RAD = 1e-4
#: Below this value of cos(middle angle) the Euler extraction treats the DCM as gimbal-locked.
_GIMBAL_LOCK_COS = 1e-12


def _vec3(v: np.ndarray) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape[-1:] != (3,):
        raise ValueError(f"expected shape (..., 3), got {a.shape}")
    return a


def _mat3(M: np.ndarray) -> np.ndarray:
    a = np.asarray(M, dtype=np.float64)
    if a.shape[-2:] != (3, 3):
        raise ValueError(f"expected shape (..., 3, 3), got {a.shape}")
    return a


def _quat(q: np.ndarray) -> np.ndarray:
    a = np.asarray(q, dtype=np.float64)
    if a.shape[-1:] != (4,):
        raise ValueError(f"expected shape (..., 4), got {a.shape}")
    return a


def _rows(r0: list, r1: list, r2: list) -> np.ndarray:
    """Assemble (..., 3, 3) from three rows of three broadcastable arrays."""
    b = np.broadcast_arrays(*r0, *r1, *r2)
    return np.stack(b, axis=-1).reshape(b[0].shape + (3, 3))


# --- skew-symmetric matrices ----------------------------------------------------------------------


def skew(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix ``[v x]`` (seed's ``Skew_symmetric``) so that ``skew(a) @ b = a x b``.

    ``v``: (..., 3) in any unit; returns (..., 3, 3) in the same unit.
    """
    v = _vec3(v)
    if v.shape == (3,):  # one vector: no broadcasting machinery
        x, y, z = v.tolist()
        return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]], dtype=np.float64)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = np.zeros_like(x)
    return _rows([zero, -z, y], [z, zero, -x], [-y, x, zero])


def unskew(M: np.ndarray) -> np.ndarray:
    """Vector of the antisymmetric part of ``M`` (..., 3, 3): the exact inverse of :func:`skew`.

    For a matrix that is not skew-symmetric it returns the vector of ``(M - M^T) / 2``.
    """
    M = _mat3(M)
    return 0.5 * np.stack(
        [
            M[..., 2, 1] - M[..., 1, 2],
            M[..., 0, 2] - M[..., 2, 0],
            M[..., 1, 0] - M[..., 0, 1],
        ],
        axis=-1,
    )


# --- exponential and logarithm maps ---------------------------------------------------------------


def exp_so3(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrix ``expm([phi x])`` of rotation vector(s) ``phi`` (rad), Rodrigues' formula.

    ``C = I + sin|phi|/|phi| [phi x] + (1 - cos|phi|)/|phi|^2 [phi x]^2`` (seed section 4.1.3 /
    Groves (5.73); the seed's section-3 slide divides the last term by ``|phi|``, a typo).
    Below ``|phi| = 1e-4`` rad both coefficients come from their Taylor series (error < 1e-27),
    so the map is smooth through ``phi = 0``; it is exact for ``phi = 0``.
    ``rotvec``: (..., 3); returns (..., 3, 3).
    """
    phi = _vec3(rotvec)
    th2 = np.einsum("...i,...i->...", phi, phi)
    th = np.sqrt(th2)
    small = th < _SMALL_ANGLE_RAD
    th_safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0 + th2 * th2 / 120.0, np.sin(th_safe) / th_safe)
    half = 0.5 * th_safe
    b = np.where(
        small, 0.5 - th2 / 24.0 + th2 * th2 / 720.0, 0.5 * (np.sin(half) / half) ** 2
    )  # (1 - cos th)/th^2 written without cancellation
    K = skew(phi)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def rodrigues(alpha: np.ndarray) -> np.ndarray:
    """Seed's name for :func:`exp_so3`: DCM ``C_new_old`` of an attitude increment ``alpha`` (rad).

    Identical to ``exp_so3(alpha)``; the seed's ``|alpha| < 1e-8`` branch ``I + [alpha x]`` is
    replaced by the Taylor series, which agrees with it to 1e-16 there.
    """
    return exp_so3(alpha)


def log_so3(C: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of DCM(s) ``C`` (..., 3, 3), with ``|phi|`` in ``[0, pi]``.

    Goes through Shepperd's quaternion extraction, so it is accurate near 0 (no ``arccos`` of a
    number close to 1) and near ``pi`` (no division by ``sin|phi|``). At exactly ``pi`` the
    sign of the axis is arbitrary (both signs give the same ``C``). ``C`` should be
    orthonormal; a slightly perturbed ``C`` gives the rotation vector of its nearby quaternion.
    """
    return quat_to_rotvec(dcm_to_quat(C))


# --- Euler angles ---------------------------------------------------------------------------------


def euler321_to_dcm(
    roll: np.ndarray | float, pitch: np.ndarray | float, yaw: np.ndarray | float
) -> np.ndarray:
    """Body-to-navigation DCM ``C_b_n = R_z(yaw) R_y(pitch) R_x(roll)`` (z-y-x sequence), rad.

    Rotating the nav axes first by ``yaw`` about z, then by ``pitch`` about the new y, then by
    ``roll`` about the new x gives the body axes. Arrays broadcast; returns (..., 3, 3).
    """
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    sy, cy = np.sin(yaw), np.cos(yaw)
    return _rows(
        [cp * cy, -cr * sy + sr * sp * cy, sr * sy + cr * sp * cy],
        [cp * sy, cr * cy + sr * sp * sy, -sr * cy + cr * sp * sy],
        [-sp, sr * cp, cr * cp],
    )


def dcm_to_euler321(
    C_b_n: np.ndarray,
) -> tuple[np.ndarray | float, np.ndarray | float, np.ndarray | float]:
    """Euler 321 angles ``(roll, pitch, yaw)`` (rad) of ``C_b_n`` (..., 3, 3).

    Inverse of :func:`euler321_to_dcm`: roll and yaw in ``[-pi, pi]``, pitch in
    ``[-pi/2, pi/2]``. At gimbal lock (``cos(pitch) < 1e-12``) roll is set to 0 and yaw
    carries the whole rotation about the vertical, so the angles still reproduce ``C_b_n``.
    Returns floats for a single matrix, arrays otherwise.
    """
    C = _mat3(C_b_n)
    cp = np.hypot(C[..., 0, 0], C[..., 1, 0])
    pitch = np.arctan2(-C[..., 2, 0], np.hypot(C[..., 2, 1], C[..., 2, 2]))
    lock = cp < _GIMBAL_LOCK_COS
    roll = np.where(lock, 0.0, np.arctan2(C[..., 2, 1], C[..., 2, 2]))
    yaw = np.where(
        lock,
        np.arctan2(-C[..., 0, 1], C[..., 1, 1]),
        np.arctan2(C[..., 1, 0], C[..., 0, 0]),
    )
    return _out3(roll, pitch, yaw)


def euler312_to_dcm(
    roll: np.ndarray | float, pitch: np.ndarray | float, yaw: np.ndarray | float
) -> np.ndarray:
    """Body-to-navigation DCM ``C_b_n = R_z(yaw) R_x(roll) R_y(pitch)`` (z-x-y sequence), rad.

    ``roll`` is about x, ``pitch`` about y, ``yaw`` about z (same names as in the 321 case); the
    rotations are applied yaw first, then roll about the new x, then pitch about the new y.
    Arrays broadcast; returns (..., 3, 3).
    """
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    sy, cy = np.sin(yaw), np.cos(yaw)
    return _rows(
        [cy * cp - sy * sr * sp, -sy * cr, cy * sp + sy * sr * cp],
        [sy * cp + cy * sr * sp, cy * cr, sy * sp - cy * sr * cp],
        [-cr * sp, sr, cr * cp],
    )


def dcm_to_euler312(
    C_b_n: np.ndarray,
) -> tuple[np.ndarray | float, np.ndarray | float, np.ndarray | float]:
    """Euler 312 angles ``(roll, pitch, yaw)`` (rad) of ``C_b_n`` (..., 3, 3).

    Inverse of :func:`euler312_to_dcm`: roll (about x, the middle rotation) in
    ``[-pi/2, pi/2]``, pitch and yaw in ``[-pi, pi]``. At gimbal lock (``cos(roll) < 1e-12``)
    pitch is set to 0 and yaw carries the rotation. Floats for a single matrix.
    """
    C = _mat3(C_b_n)
    cr = np.hypot(C[..., 0, 1], C[..., 1, 1])
    roll = np.arctan2(C[..., 2, 1], np.hypot(C[..., 2, 0], C[..., 2, 2]))
    lock = cr < _GIMBAL_LOCK_COS
    pitch = np.where(lock, 0.0, np.arctan2(-C[..., 2, 0], C[..., 2, 2]))
    yaw = np.where(
        lock,
        np.arctan2(C[..., 1, 0], C[..., 0, 0]),
        np.arctan2(-C[..., 0, 1], C[..., 1, 1]),
    )
    return _out3(roll, pitch, yaw)


def _out3(
    a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray | float, np.ndarray | float, np.ndarray | float]:
    if np.ndim(a) == 0:
        return float(a), float(b), float(c)
    return a, b, c


# --- quaternions ----------------------------------------------------------------------------------


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p * q`` of quaternions (..., 4), scalar first; broadcasts."""
    p = _quat(p)
    q = _quat(q)
    p0, pv = p[..., 0], p[..., 1:]
    q0, qv = q[..., 0], q[..., 1:]
    s = p0 * q0 - np.einsum("...i,...i->...", pv, qv)
    v = p0[..., None] * qv + q0[..., None] * pv + np.cross(pv, qv)
    return np.concatenate([s[..., None], v], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate ``[q0, -q1, -q2, -q3]`` of quaternion(s) (..., 4); the inverse of a unit one."""
    q = _quat(q)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) ``q / |q|`` (..., 4), sign kept; ValueError for a zero/non-finite q."""
    q = _quat(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0.0) or not np.all(np.isfinite(n)):
        raise ValueError("cannot normalise a zero or non-finite quaternion")
    return q / n


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """DCM (..., 3, 3) represented by quaternion(s) ``q`` (..., 4): ``C(q_b_n) = C_b_n``.

    ``q`` need not be unit: the homogeneous formula divided by ``|q|^2`` gives the rotation of
    ``q / |q|`` (a proper rotation for any non-zero ``q``).
    """
    q = _quat(q)
    q0, q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    n2 = q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3
    s = 1.0 / n2
    return _rows(
        [
            (q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3) * s,
            2.0 * (q1 * q2 - q0 * q3) * s,
            2.0 * (q1 * q3 + q0 * q2) * s,
        ],
        [
            2.0 * (q1 * q2 + q0 * q3) * s,
            (q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3) * s,
            2.0 * (q2 * q3 - q0 * q1) * s,
        ],
        [
            2.0 * (q1 * q3 - q0 * q2) * s,
            2.0 * (q2 * q3 + q0 * q1) * s,
            (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * s,
        ],
    )


def dcm_to_quat(C: np.ndarray) -> np.ndarray:
    """Canonical unit quaternion (..., 4) of DCM(s) ``C`` (..., 3, 3), Shepperd's method.

    Picks the largest of ``1 + tr C`` and ``1 + 2 C_kk - tr C`` (each is 4x a squared component)
    so that the divisor is never small; accurate for all rotations including 180 deg. The result
    is normalised and has ``q0 >= 0``.
    """
    C = _mat3(C)
    shape = C.shape[:-2]
    M = C.reshape(-1, 3, 3)
    c00, c11, c22 = M[:, 0, 0], M[:, 1, 1], M[:, 2, 2]
    tr = c00 + c11 + c22
    cand = np.stack([1.0 + tr, 1.0 + 2.0 * c00 - tr, 1.0 + 2.0 * c11 - tr, 1.0 + 2.0 * c22 - tr])
    k = np.argmax(cand, axis=0)
    big = 0.5 * np.sqrt(np.maximum(np.max(cand, axis=0), 0.0))  # >= 0.5 for a rotation
    f = 0.25 / big
    d21 = M[:, 2, 1] - M[:, 1, 2]
    d02 = M[:, 0, 2] - M[:, 2, 0]
    d10 = M[:, 1, 0] - M[:, 0, 1]
    s01 = M[:, 0, 1] + M[:, 1, 0]
    s02 = M[:, 0, 2] + M[:, 2, 0]
    s12 = M[:, 1, 2] + M[:, 2, 1]
    q = np.empty((M.shape[0], 4))
    sel = [
        np.stack([big, d21 * f, d02 * f, d10 * f], axis=-1),
        np.stack([d21 * f, big, s01 * f, s02 * f], axis=-1),
        np.stack([d02 * f, s01 * f, big, s12 * f], axis=-1),
        np.stack([d10 * f, s02 * f, s12 * f, big], axis=-1),
    ]
    for i in range(4):
        m = k == i
        q[m] = sel[i][m]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q *= np.where(q[:, :1] < 0.0, -1.0, 1.0)
    return q.reshape(shape + (4,))


def rotvec_to_quat(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[cos(th/2), sin(th/2) phi/th]`` of rotation vector(s) ``phi`` (rad).

    ``th = |phi|``; small angles use the Taylor series of ``sin(th/2)/th``. Consistent with
    :func:`exp_so3`: ``quat_to_dcm(rotvec_to_quat(phi)) == exp_so3(phi)``. (..., 3) -> (..., 4).
    """
    phi = _vec3(rotvec)
    th2 = np.einsum("...i,...i->...", phi, phi)
    th = np.sqrt(th2)
    small = th < _SMALL_ANGLE_RAD
    th_safe = np.where(small, 1.0, th)
    k = np.where(small, 0.5 - th2 / 48.0 + th2 * th2 / 3840.0, np.sin(0.5 * th_safe) / th_safe)
    return np.concatenate([np.cos(0.5 * th)[..., None], k[..., None] * phi], axis=-1)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, ``|phi|`` in ``[0, pi]``) of quaternion(s) (..., 4).

    ``q`` is normalised first and replaced by ``-q`` where ``q0 < 0`` (same rotation), then
    ``th = 2 atan2(|q_v|, q0)``, accurate at every angle. (..., 4) -> (..., 3).
    """
    q = quat_normalize(q)
    q = q * np.where(q[..., :1] < 0.0, -1.0, 1.0)
    q0, qv = q[..., 0], q[..., 1:]
    n = np.linalg.norm(qv, axis=-1)
    th = 2.0 * np.arctan2(n, q0)
    small = n < 1e-8  # then q0 = 1 to double precision and th / n = 2 / q0 (1 - n^2/3 + ...)
    scale = np.where(small, 2.0 / np.where(small, q0, 1.0), th / np.where(small, 1.0, n))
    return scale[..., None] * qv


def euler321_to_quat(
    roll: np.ndarray | float, pitch: np.ndarray | float, yaw: np.ndarray | float
) -> np.ndarray:
    """Unit quaternion ``q_b_n = q_z(yaw) * q_y(pitch) * q_x(roll)`` of Euler 321 angles (rad).

    Represents the same rotation as :func:`euler321_to_dcm`. Arrays broadcast; returns (..., 4).
    The sign is not canonicalised (``q0`` may be negative for angles beyond +-pi).
    """
    sr, cr = np.sin(0.5 * np.asarray(roll)), np.cos(0.5 * np.asarray(roll))
    sp, cp = np.sin(0.5 * np.asarray(pitch)), np.cos(0.5 * np.asarray(pitch))
    sy, cy = np.sin(0.5 * np.asarray(yaw)), np.cos(0.5 * np.asarray(yaw))
    parts = np.broadcast_arrays(
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )
    return np.stack(parts, axis=-1).astype(np.float64)


def quat_to_euler321(
    q: np.ndarray,
) -> tuple[np.ndarray | float, np.ndarray | float, np.ndarray | float]:
    """Euler 321 angles ``(roll, pitch, yaw)`` (rad) of quaternion(s) ``q_b_n`` (..., 4).

    Same ranges and gimbal-lock rule as :func:`dcm_to_euler321` (computed through the DCM).
    """
    return dcm_to_euler321(quat_to_dcm(q))


# --- re-orthonormalisation ------------------------------------------------------------------------


def orthonormalize(C: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (Frobenius norm) to ``C`` (..., 3, 3): ``U V^T`` of its SVD.

    The sign of the last singular direction is flipped where needed so that ``det = +1``.
    Use it to remove the drift that accumulates in a DCM updated by many products.
    """
    C = _mat3(C)
    U, _, Vt = np.linalg.svd(C)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0.0, 1.0, d)
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


_MOUNT_AXES = {
    "F": (0, 1.0),
    "B": (0, -1.0),
    "R": (1, 1.0),
    "L": (1, -1.0),
    "D": (2, 1.0),
    "U": (2, -1.0),
}


def mounting_matrix(mounting: str | Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """C_s_b: the 3×3 rotation from sensor axes to FRD body axes (``v_b = C_s_b @ v_s``).

    Args:
        mounting: three letters giving the vehicle direction of the sensor x, y and z axes
            (F/B forward/back, R/L right/left, D/U down/up), e.g. ``"FRD"`` (identity),
            ``"FLU"``, ``"RFU"``; or a 3×3 matrix C_s_b (orthonormal, determinant +1).

    Raises:
        ConfigError: not a right-handed axis triple or not a rotation matrix.
    """
    if isinstance(mounting, str):
        code = mounting.strip().upper()
        if len(code) != 3 or any(c not in _MOUNT_AXES for c in code):
            raise ConfigError(
                f"mounting {mounting!r}: give three letters from F/B, R/L, D/U (e.g. FLU)"
            )
        C = np.zeros((3, 3))
        for col, c in enumerate(code):
            row, sign = _MOUNT_AXES[c]
            C[row, col] = sign
        if sorted(_MOUNT_AXES[c][0] for c in code) != [0, 1, 2]:
            raise ConfigError(f"mounting {mounting!r}: two sensor axes point along one body axis")
        if np.linalg.det(C) < 0:
            raise ConfigError(
                f"mounting {mounting!r} is left-handed; flip an axis with a negative scale"
            )
        return C
    try:
        C = np.asarray(mounting, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"mounting: {mounting!r} is neither a letter code nor a matrix") from None
    if C.shape != (3, 3) or not np.all(np.isfinite(C)):
        raise ConfigError(f"mounting matrix: shape {C.shape}, expected 3x3 finite numbers")
    if not np.allclose(C @ C.T, np.eye(3), atol=1e-6) or np.linalg.det(C) <= 0:
        raise ConfigError("mounting matrix C_s_b is not a rotation (orthonormal, det +1)")
    return C
