"""RTS smoother of the closed-loop (reset) error-state form against a textbook total-state RTS
smoother on a linear system, where both must agree exactly."""

from __future__ import annotations

import numpy as np

from tightnav.fusion.smoother import apply_smoothed_errors, rts_errors
from tightnav.rotation import euler321_to_dcm


def _textbook(F, Q, H, Rm, x0, P0, zs):
    K, n = len(zs), x0.size
    xf = np.zeros((K, n))
    Pf = np.zeros((K, n, n))
    xp = np.zeros((K, n))
    Pp = np.zeros((K, n, n))  # noqa: E702,E501
    x, P = x0, P0
    for k, z in enumerate(zs):
        if k:
            x, P = F @ x, F @ P @ F.T + Q
        xp[k], Pp[k] = x, P
        S = H @ P @ H.T + Rm
        Kg = P @ H.T @ np.linalg.inv(S)
        x = x + Kg @ (z - H @ x)
        P = (np.eye(n) - Kg @ H) @ P
        xf[k], Pf[k] = x, P
    xs = xf.copy()
    Ps = Pf.copy()  # noqa: E702
    for k in range(K - 2, -1, -1):
        A = Pf[k] @ F.T @ np.linalg.inv(Pp[k + 1])
        xs[k] = xf[k] + A @ (xs[k + 1] - xp[k + 1])
        Ps[k] = Pf[k] + A @ (Ps[k + 1] - Pp[k + 1]) @ A.T
    return xf, xs, Ps


def test_reset_form_equals_textbook_rts() -> None:
    """Constant-acceleration 1D model observed in position: the closed-loop filter keeps a
    nominal propagated with F and feeds back each update; its smoothed errors applied to the
    nominals reproduce the textbook smoother."""
    rng = np.random.default_rng(0)
    dt = 1.0
    F = np.array([[1, dt, 0.5 * dt**2], [0, 1, dt], [0, 0, 1]])
    Q = np.diag([1e-4, 1e-3, 1e-2])
    H = np.array([[1.0, 0.0, 0.0]])
    Rm = np.array([[4.0]])
    truth = np.zeros((60, 3))
    truth[0] = [0, 5, 0.1]
    for k in range(1, 60):
        truth[k] = F @ truth[k - 1] + rng.multivariate_normal(np.zeros(3), Q)
    zs = truth[:, :1] + rng.normal(0, 2.0, (60, 1))
    x0, P0 = np.array([1.0, 4.0, 0.0]), np.diag([10.0, 4.0, 1.0])
    xf, xs, Ps_ref = _textbook(F, Q, H, Rm, x0, P0, zs)

    # closed-loop error-state version: nominal n_k, error e = n − truth, estimate dx of e⁻
    nom = np.zeros((60, 3))
    dx = np.zeros((60, 3))
    Pp = np.zeros((60, 3, 3))  # noqa: E702
    Pu = np.zeros((60, 3, 3))
    Phi = np.zeros((60, 3, 3))  # noqa: E702
    n, P = x0.copy(), P0.copy()
    for k, z in enumerate(zs):
        if k:
            n, P = F @ n, F @ P @ F.T + Q
            Phi[k] = F
        Pp[k] = P
        S = H @ P @ H.T + Rm
        Kg = P @ H.T @ np.linalg.inv(S)
        d = Kg @ (H @ n - z)  # estimate of the error e⁻ = n − truth (dz = z − Hn ≈ −H e)
        n = n - d
        P = (np.eye(3) - Kg @ H) @ P
        dx[k], Pu[k], nom[k] = d, P, n
    np.testing.assert_allclose(nom, xf, atol=1e-10)
    e, Ps = rts_errors(dx, Pu, Pp, Phi)
    np.testing.assert_allclose(nom - e, xs, atol=1e-9)
    np.testing.assert_allclose(Ps, Ps_ref, atol=1e-9)
    # smoothing helps: RMS against truth drops
    assert np.sqrt(np.mean((xs[:, 0] - truth[:, 0]) ** 2)) < np.sqrt(
        np.mean((xf[:, 0] - truth[:, 0]) ** 2)
    )


def test_apply_smoothed_errors_follows_the_feedback_convention() -> None:
    C = euler321_to_dcm(0.1, 0.2, 0.3)[None]
    e = np.zeros((1, 17))
    e[0, 0:3] = [1e-3, -2e-3, 5e-4]
    e[0, 3:6] = [0.1, 0.2, 0.3]
    e[0, 6:9] = [1.0, 2.0, 3.0]
    r, v, C2 = apply_smoothed_errors(np.zeros((1, 3)), np.zeros((1, 3)), C, e)
    np.testing.assert_allclose(r[0], [-1.0, -2.0, -3.0])
    np.testing.assert_allclose(v[0], [-0.1, -0.2, -0.3])
    # (I + [ψ×]) C2 ≈ C: the corrected attitude is the estimate with its error removed
    from tightnav.rotation import skew

    np.testing.assert_allclose((np.eye(3) + skew(e[0, 0:3])) @ C2[0], C[0], atol=1e-5)
    np.testing.assert_allclose(C2[0] @ C2[0].T, np.eye(3), atol=1e-12)
