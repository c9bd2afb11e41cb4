"""The compiled kernels of the filter's prediction (:mod:`tightnav.fusion.kernels`) against
plain NumPy forms."""

from __future__ import annotations

import numpy as np

from tightnav.fusion.kernels import block_bounds_nb, interval_increments_nb


def test_compiled_interval_increments() -> None:
    """kernels.interval_increments_nb (the prediction's increments over (t_a, t_b]) against a
    plain overlap computation: every sample's share of the interval, bias-corrected, and with
    scale factors ``(A − b dt) / (1 + s)``."""
    rng = np.random.default_rng(11)
    n = 50
    dt = rng.uniform(0.008, 0.012, n)
    t = 100.0 + np.cumsum(dt)
    A = rng.normal(0.0, 1e-3, (n, 3))
    U = rng.normal(0.0, 1e-1, (n, 3))
    b_g, b_a = np.array([1e-4, -2e-4, 3e-4]), np.array([0.01, -0.02, 0.03])
    cases = [(100.0, 100.3), (t[3] - 0.002, t[3] - 0.001), (t[5], t[9]), (t[40], 200.0)]
    cases += [tuple(np.sort(rng.uniform(99.9, t[-1] + 0.1, 2))) for _ in range(20)]
    s_g, s_a = np.array([1e-3, -2e-3, 5e-4]), np.array([-1e-3, 3e-3, 2e-4])
    z = np.zeros(3)
    for t_a, t_b in cases:
        a, u, d, end = interval_increments_nb(t, dt, A, U, b_g, b_a, z, z, t_a, t_b)
        a_s, u_s, _, _ = interval_increments_nb(t, dt, A, U, b_g, b_a, s_g, s_a, t_a, t_b)
        np.testing.assert_allclose(a_s, a / (1.0 + s_g), rtol=1e-14, atol=1e-20)
        np.testing.assert_allclose(u_s, u / (1.0 + s_a), rtol=1e-14, atol=1e-20)
        lo = np.maximum(t - dt, t_a)
        hi = np.minimum(t, t_b)
        share = np.clip(hi - lo, 0.0, None)
        k = share > 1e-12  # (t − dt of a sample is its predecessor's t only to rounding)
        frac = share[k] / dt[k]
        np.testing.assert_allclose(d, share[k], atol=1e-12)
        np.testing.assert_allclose(end, hi[k], atol=1e-12)
        np.testing.assert_allclose(a, (A[k] - b_g * dt[k, None]) * frac[:, None], atol=1e-15)
        np.testing.assert_allclose(u, (U[k] - b_a * dt[k, None]) * frac[:, None], atol=1e-15)
        if d.size:
            for step in (0.1, 0.05, 1.0):
                bounds = block_bounds_nb(end, t_a, step)
                # the NumPy form the filter used before: blocks of about ``step`` s
                n_blk = max(1, round((end[-1] - t_a) / step))
                edges = np.searchsorted(end - t_a, step * np.arange(1, n_blk) - 1e-9) + 1
                ref = np.unique(np.concatenate([[0], np.clip(edges, 1, d.size), [d.size]]))
                np.testing.assert_array_equal(bounds, ref)


def _mls_gains_numpy(dz, H, P, R, fixed, k0, k1, iterations):  # noqa: ANN001, ANN202
    """The M-LS gain iteration written with the NumPy functions of :mod:`tightnav.fusion.robust`
    (the reference of the compiled one)."""
    from tightnav.fusion import robust

    gains = np.ones(dz.size)
    for _ in range(iterations):
        use = gains < robust.REJECTED_GAIN
        if use.sum() == 0:
            break
        v, _ = robust.mls_standardised_residuals(
            dz[use], H[use], P, robust.weighted_R(R, gains, use)
        )
        new = gains.copy()
        new[use] = gains[use] * robust.igg3_gain(v, k0, k1)
        new = np.minimum(new, robust.REJECTED_GAIN)
        new[fixed] = 1.0
        if np.allclose(new, gains):
            break
        gains = new
    return gains


def test_compiled_mls_gains_match_numpy() -> None:
    """kernels.mls_gains_nb against the same iteration from robust's NumPy functions, on
    problems with outliers (rejected and down-weighted rows), correlated R and fixed rows;
    when it says its last update is the one with the final gains (``done``, converged on the
    diagonal path, where the rows whose gains changed are re-weighted in place), that update
    is kalman_update_gains_nb's with them to rounding (1e-10 of the state's sigma and of P)."""
    from tightnav.fusion.kernels import kalman_update_gains_nb, mls_gains_nb
    from tightnav.fusion.robust import REJECTED_GAIN

    rng = np.random.default_rng(5)
    n_down = n_rej = n_done = 0
    for trial in range(40):
        m, n = int(rng.integers(4, 30)), 17
        H = rng.standard_normal((m, n))
        A = rng.standard_normal((n, n))
        P = A @ A.T * 0.1 + np.eye(n)
        R = np.diag(rng.uniform(0.5, 9.0, m))
        if trial % 4 == 3:  # correlated rows
            B = rng.standard_normal((m, m)) * 0.1
            R = R + B @ B.T
        dz = H @ rng.standard_normal(n) * 0.1 + rng.standard_normal(m) * np.sqrt(np.diag(R))
        bad = rng.choice(m, size=min(3, m - 3), replace=False)
        dz[bad] += rng.choice([-1.0, 1.0], bad.size) * rng.uniform(5.0, 80.0, bad.size)
        fixed = np.zeros(m, dtype=bool)
        if trial % 5 == 4:
            fixed[0] = True
        for iterations in (0, 1, 3, 10):
            want = _mls_gains_numpy(dz, H, P, R, fixed, 1.5, 4.0, iterations)
            got, dx, Pn, done = mls_gains_nb(
                dz, H, P, R, fixed, 1.5, 4.0, iterations, REJECTED_GAIN
            )
            np.testing.assert_allclose(got, want, rtol=1e-9)
            if done:
                n_done += 1
                x0 = rng.standard_normal(n)
                xs, Ps = kalman_update_gains_nb(x0, P, H, dz, R, got, REJECTED_GAIN)
                assert np.max(np.abs(x0 + dx - xs) / np.sqrt(np.diag(P))) < 1e-10
                assert np.max(np.abs(Pn - Ps)) < 1e-10 * np.max(np.abs(P))
            assert np.array_equal(got == REJECTED_GAIN, want == REJECTED_GAIN)
            if iterations == 10:
                n_rej += int((got == REJECTED_GAIN).sum())
                n_down += int(((got > 1.0) & (got < REJECTED_GAIN)).sum())
    # both branches of the IGG-III gain exercised, and converged updates handed back
    assert n_rej >= 5 and n_down >= 5 and n_done >= 10, (n_rej, n_down, n_done)


def test_compiled_gain_weighted_update_matches_weighted_R() -> None:
    """kernels.kalman_update_gains_nb (rows selected and inflated inside) against the batch
    Kalman update of the rows kept with robust.weighted_R's covariance: identical figures for
    a full R; for a diagonal R (updated one row at a time) the same to rounding (1e-12 of the
    state's sigma and of the covariance); the prior back when every row is rejected."""
    from tightnav.fusion import robust
    from tightnav.fusion.kernels import kalman_update_gains_nb, kalman_update_nb

    rng = np.random.default_rng(8)
    for trial in range(20):
        m, n = int(rng.integers(3, 25)), 17
        H = rng.standard_normal((m, n))
        A = rng.standard_normal((n, n))
        P = A @ A.T * 0.1 + np.eye(n)
        R = np.diag(rng.uniform(0.5, 9.0, m))
        if trial % 3 == 2:
            B = rng.standard_normal((m, m)) * 0.1
            R = R + B @ B.T
        x, dz = rng.standard_normal(n), rng.standard_normal(m)
        gains = np.ones(m)
        if trial % 2:
            gains[rng.choice(m, 2, replace=False)] = [3.5, robust.REJECTED_GAIN]
        use = gains < robust.REJECTED_GAIN
        want = kalman_update_nb(
            x, P, np.ascontiguousarray(H[use]), dz[use], robust.weighted_R(R, gains, use)
        )
        got = kalman_update_gains_nb(x, P, H, dz, R, gains, robust.REJECTED_GAIN)
        if trial % 3 == 2:  # full R: the batch path itself
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
        else:
            sd = np.sqrt(np.diag(P))
            assert np.max(np.abs(got[0] - want[0]) / sd) < 1e-12
            assert np.max(np.abs(got[1] - want[1])) < 1e-12 * np.max(np.abs(P))
            np.testing.assert_array_equal(got[1], got[1].T)
    rej = np.full(m, robust.REJECTED_GAIN)
    xo, Po = kalman_update_gains_nb(x, P, H, dz, R, rej, robust.REJECTED_GAIN)
    np.testing.assert_array_equal(xo, x)
    np.testing.assert_array_equal(Po, P)


def test_sequential_update_matches_batch() -> None:
    """kernels._sequential_update_nb (uncorrelated rows one at a time, sparse rows as the TC
    rows are) against the batch kalman_update_nb with R = diag(r·gains): the same correction
    and covariance to rounding, δzᵀS⁻¹δz as the batch's; False for a non-positive S."""
    from tightnav.fusion.kernels import _sequential_update_nb, kalman_update_nb

    rng = np.random.default_rng(21)
    for _ in range(30):
        m, n = int(rng.integers(1, 30)), int(rng.integers(9, 20))
        H = rng.standard_normal((m, n)) * (rng.random((m, n)) < 0.5)
        A = rng.standard_normal((n, n))
        P = A @ A.T * 0.1 + np.eye(n) * rng.uniform(0.01, 100.0)
        r = rng.uniform(0.01, 9.0, m)
        gains = np.where(rng.random(m) < 0.2, rng.uniform(1.0, 50.0, m), 1.0)
        gains[rng.random(m) < 0.1] = 1e8
        dz = rng.standard_normal(m) * 3.0
        use = gains < 1e8
        dx, Pn, chi2, ok = _sequential_update_nb(P, H, dz, r, gains, 1e8)
        assert ok
        if not use.any():
            np.testing.assert_array_equal(dx, np.zeros(n))
            np.testing.assert_array_equal(Pn, P)
            continue
        Hu = np.ascontiguousarray(H[use])
        Ru = np.diag(r[use] * gains[use])
        xw, Pw = kalman_update_nb(np.zeros(n), P, Hu, dz[use], Ru)
        sd = np.sqrt(np.diag(P))
        assert np.max(np.abs(dx - xw) / sd) < 1e-11
        assert np.max(np.abs(Pn - Pw)) < 1e-11 * np.max(np.abs(P))
        S = Hu @ P @ Hu.T + Ru
        want = dz[use] @ np.linalg.solve(S, dz[use])
        assert abs(chi2 - want) < 1e-10 * max(want, 1.0)
    _, _, _, ok = _sequential_update_nb(-np.eye(3), np.eye(3), np.ones(3), np.ones(3) * 0.5,
                                        np.ones(3), 1e8)  # fmt: skip
    assert not ok


def test_compiled_mean_rates() -> None:
    """kernels.mean_rates_nb against the sums of the samples ending in (t_a, t_b]: at least
    one sample (the one ending after t_a), corrected ``(mean − b) / (1 + s)``."""
    from tightnav.fusion.kernels import mean_rates_nb

    rng = np.random.default_rng(3)
    n = 40
    dt = rng.uniform(0.008, 0.012, n)
    t = 10.0 + np.cumsum(dt)
    A, U = rng.normal(0.0, 1e-3, (n, 3)), rng.normal(0.0, 1e-1, (n, 3))
    b_g, b_a = np.array([1e-4, -2e-4, 3e-4]), np.array([0.01, -0.02, 0.03])
    s_g, s_a = np.array([1e-3, -2e-3, 5e-4]), np.array([-1e-3, 3e-3, 2e-4])
    for t_a, t_b in [(t[4] - 1e-6, t[4]), (t[2], t[9]), (t[10] + 1e-4, t[10] + 2e-4), (0.0, 99.0)]:
        f, w = mean_rates_nb(t, dt, A, U, b_g, b_a, s_g, s_a, t_a, t_b)
        k = (t > t_a) & (t <= t_b)
        if not k.any():
            k = np.flatnonzero(t > t_a)[:1]
        T = dt[k].sum()
        np.testing.assert_allclose(f, (U[k].sum(axis=0) / T - b_a) / (1.0 + s_a), rtol=1e-13)
        np.testing.assert_allclose(w, (A[k].sum(axis=0) / T - b_g) / (1.0 + s_g), rtol=1e-13)


def test_mls_gains_without_positive_definite_S() -> None:
    """A diagonal R whose S = H P Hᵀ + R is not positive definite (a broken covariance): the
    Cholesky path gives up and the general solve gives the same gains as the NumPy form."""
    from tightnav.fusion.kernels import mls_gains_nb
    from tightnav.fusion.robust import REJECTED_GAIN

    rng = np.random.default_rng(2)
    m, n = 6, 17
    H = rng.standard_normal((m, n))
    P = -np.eye(n)  # negative definite
    R = np.diag(np.full(m, 0.5))
    dz = rng.standard_normal(m)
    fixed = np.zeros(m, dtype=bool)
    want = _mls_gains_numpy(dz, H, P, R, fixed, 1.5, 4.0, 3)
    got = mls_gains_nb(dz, H, P, R, fixed, 1.5, 4.0, 3, REJECTED_GAIN)[0]
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_compiled_innovation_summary() -> None:
    """kernels.innovation_summary_nb against the NumPy summaries: RMS per group of kinds (NaN
    for a group without rows), the largest |v| (NaN propagated), the down-weighted rows."""
    from tightnav.fusion.kernels import innovation_summary_nb

    rng = np.random.default_rng(4)
    groups = np.array([[True, False, False, True], [False, True, False, False]])
    for trial in range(10):
        m = int(rng.integers(1, 20))
        v = rng.standard_normal(m) * 3.0
        kind = rng.integers(0, 4 if trial % 3 else 3, m)  # some trials: no row of kind 3
        if trial == 7:
            kind[:] = 2  # no row of either group
        gains = np.where(rng.random(m) < 0.3, rng.uniform(1.0, 5.0, m), 1.0)
        gains[rng.random(m) < 0.1] = 1e12
        rms, mx, n_down = innovation_summary_nb(v, kind, groups, gains, 1e12)
        for g in range(2):
            vk = v[groups[g][kind]]
            want = np.sqrt(vk @ vk / vk.size) if vk.size else np.nan
            np.testing.assert_allclose(rms[g], want, rtol=1e-14)
        assert mx == np.abs(v).max()
        assert n_down == np.count_nonzero((gains > 1.0) & (gains < 1e12))
    v[0] = np.nan
    _, mx, n_down = innovation_summary_nb(v, kind, groups, np.zeros(0), 1e12)
    assert np.isnan(mx) and n_down == 0


def test_masked_max_abs_matches_numpy() -> None:
    """kernels.masked_max_abs_nb against ``numpy.abs(v[table[kind]]).max()``: −1 without a
    flagged row, NaN when a flagged row is NaN (an unflagged NaN ignored)."""
    from tightnav.fusion.kernels import masked_max_abs_nb

    rng = np.random.default_rng(2)
    table = np.array([True, False, True])
    for _ in range(50):
        m = int(rng.integers(0, 12))
        v = rng.normal(0.0, 100.0, m)
        kind = rng.integers(0, 3, m)
        if m and rng.random() < 0.3:
            v[int(rng.integers(0, m))] = np.nan
        rows = table[kind]
        got = masked_max_abs_nb(v, kind, table)
        if not rows.any():
            assert got == -1.0
        else:
            want = float(np.abs(v[rows]).max())
            assert (np.isnan(got) and np.isnan(want)) or got == want


def test_feedback_orthonormalises_like_the_svd() -> None:
    """kernels.feedback_nb against ``r − δr``, ``v − δv``, ``orthonormalize((I − [δψ×]) C)``:
    the same rotation to 1e-14 for corrections up to ~0.5 rad; beyond the Newton–Schulz
    range it returns False and leaves the product, which orthonormalize then finishes (as
    ErrorStateFilter.feedback does) — the same rotation again."""
    from tightnav.fusion.kernels import feedback_nb
    from tightnav.rotation import exp_so3, orthonormalize, skew

    rng = np.random.default_rng(9)
    ix = np.array([0, 3, 6] + [0] * 6, dtype=np.int64)  # ATT, VEL, POS first
    n_fallback = 0
    for trial in range(200):
        x = rng.standard_normal(9) * np.r_[np.full(3, 10 ** rng.uniform(-9, 0.5)), 1.0, 1.0, 1.0,
                                           5.0, 5.0, 5.0]  # fmt: skip
        C0 = exp_so3(rng.standard_normal(3))
        r0, v0 = rng.standard_normal(3) * 1e6, rng.standard_normal(3) * 10
        r, v, C = r0.copy(), v0.copy(), C0.copy()
        ok = feedback_nb(r, v, C, x, ix)
        if not ok:
            n_fallback += 1
            C = orthonormalize(C)
        np.testing.assert_array_equal(r, r0 - x[6:9])
        np.testing.assert_array_equal(v, v0 - x[3:6])
        want = orthonormalize((np.eye(3) - skew(x[0:3])) @ C0)
        assert np.abs(C - want).max() < 1e-14, trial
    assert 0 < n_fallback < 200
