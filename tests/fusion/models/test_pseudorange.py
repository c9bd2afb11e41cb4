"""TC measurement model: H against finite differences of the predicted pseudoranges and
range rates (lever arm and gyro scale factors included), the lever-arm kinematics and the
seed's R."""

from __future__ import annotations

import numpy as np
import pytest

from tightnav.constants import C_MPS
from tightnav.frames import C_e_enu, geodetic_to_ecef
from tightnav.fusion.layout import StateLayout
from tightnav.fusion.models.base import antenna_state
from tightnav.fusion.models.pseudorange import (
    KIND_PSEUDORANGE,
    KIND_RANGE_RATE,
    elevation_gain,
    isb_columns,
    tc_measurements,
)
from tightnav.gnss.observables import EpochMeasurements
from tightnav.options import Options
from tightnav.rotation import exp_so3, skew

L_B, LAM_B = np.radians(48.78), np.radians(9.18)
R0 = np.asarray(geodetic_to_ecef(L_B, LAM_B, 320.0), dtype=np.float64)
C0 = exp_so3(np.array([0.1, -0.2, 2.0]))
V0 = np.array([10.0, -15.0, 2.0])
W0 = np.array([0.05, -0.1, 0.4])
LEVER = np.array([1.2, -0.4, -1.5])


def _epoch(n_sat: int = 6) -> EpochMeasurements:
    rng = np.random.default_rng(5)
    C = C_e_enu(L_B, LAM_B)
    el = np.radians(rng.uniform(15, 80, n_sat))
    az = rng.uniform(0, 2 * np.pi, n_sat)
    u_enu = np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=1)
    r_sat = R0 + 2.2e7 * (u_enu @ C)
    v_sat = rng.normal(0, 2000.0, (n_sat, 3))
    z = np.zeros(n_sat)
    return EpochMeasurements(
        t_rx_gps_s=0.0,
        sat=np.array([f"G{i + 1:02d}" for i in range(n_sat - 2)] + ["E01", "E02"]),
        system=np.array(["G"] * (n_sat - 2) + ["E", "E"]),
        pseudorange_m=z.copy(),
        range_rate_mps=z.copy(),
        r_ej_e=r_sat,
        v_ej_e=v_sat,
        dt_sv_s=z,
        ddt_sv_sps=z,
        el_rad=el,
        az_rad=az,
        cn0_dbhz=np.full(n_sat, 40.0),
        iono_m=z,
        tropo_m=z,
        sv_var_m2=z,
    )


G = StateLayout(("G",))


def _predict(meas, r, v, C, w, x, isb_col, cfg, lay=G):
    """Predicted pseudoranges and range rates (measurements set to 0: dz = −prediction)."""
    ms = tc_measurements(meas, r, v, C, w, x, isb_col, cfg, lay)
    return -ms.dz, ms


@pytest.mark.parametrize("scale_factors", [False, True])
def test_H_matches_finite_differences_with_lever_arm(scale_factors) -> None:
    meas = _epoch()
    cfg = Options().with_(lever_arm_m=tuple(LEVER), systems=("G", "E"))
    lay = StateLayout(("G", "E"), scale_factors=scale_factors)
    n = lay.n
    isb_col = isb_columns(lay, meas.system)
    clk = lay.index("CLK")
    x0 = np.zeros(n)
    x0[clk], x0[clk + 1], x0[clk + 2] = 3000.0, 50.0, 7.0
    h0, ms = _predict(meas, R0, V0, C0, W0, x0, isb_col, cfg, lay)
    H = ms.H
    assert ms.m == 2 * meas.n
    steps = [1e-3] * 3 + [1e-1] * 3 + [10.0] * 3 + [0.0] * 3 + [1e-3] * 3
    steps += ([0.0] * 3 + [1e-2] * 3 if scale_factors else []) + [1.0] * 3
    for j in range(n):
        if steps[j] == 0.0:  # accelerometer biases/scale factors do not enter the rows
            assert np.all(H[:, j] == 0.0)
            continue

        def truth(s: float, j=j):
            x = np.zeros(n)
            x[j] = s
            r = R0 - x[lay["POS"]]
            v = V0 - x[lay["VEL"]]
            C = exp_so3(-x[lay["ATT"]]) @ C0
            w = W0 - x[lay["BG"]]  # the truth's rate (module test of test_dynamics)
            if scale_factors:
                w = w - W0 * x[lay["SG"]]
            xc = x0.copy()
            xc[lay.clock] += x[lay.clock]
            return _predict(meas, r, v, C, w, xc, isb_col, cfg, lay)[0]

        num = (truth(steps[j]) - truth(-steps[j])) / (2 * steps[j])
        pr, rr = ms.kind == KIND_PSEUDORANGE, ms.kind == KIND_RANGE_RATE
        # pseudorange rows exact to linearisation; range-rate rows neglect the position
        # dependence of the line of sight (~|v_rel|/ρ ≈ 1e-4 per metre)
        np.testing.assert_allclose(H[pr, j], num[pr], atol=1e-5, err_msg=f"pr col {j}")
        tol = 5e-4 if j in range(0, 9) else 1e-5  # ATT moves the antenna too
        np.testing.assert_allclose(H[rr, j], num[rr], atol=tol, err_msg=f"rr col {j}")
    # the lever arm really enters: attitude columns are non-zero
    assert np.abs(H[:, lay["ATT"]]).max() > 0.5
    isb = lay.isb_index("E")
    assert np.all(H[: meas.n][meas.system == "E", isb] == 1.0)
    assert np.all(H[: meas.n - 2, isb] == 0.0)


def test_prediction_without_lever_arm_is_range_plus_clock() -> None:
    meas = _epoch()
    cfg = Options()
    x = np.zeros(17)
    x[G.index("CLK")] = 100.0
    h, ms = _predict(meas, R0, V0, C0, W0, x, np.full(meas.n, -1), cfg)
    # exact Sagnac: rotate the satellite by ω τ
    d = meas.r_ej_e - R0
    rho0 = np.linalg.norm(d, axis=1)
    th = 7.2921151467e-5 * rho0 / C_MPS
    rs = meas.r_ej_e.copy()
    rs[:, 0] = np.cos(th) * meas.r_ej_e[:, 0] + np.sin(th) * meas.r_ej_e[:, 1]
    rs[:, 1] = -np.sin(th) * meas.r_ej_e[:, 0] + np.cos(th) * meas.r_ej_e[:, 1]
    rho = np.linalg.norm(rs - R0, axis=1)
    np.testing.assert_allclose(h[: meas.n], rho + 100.0, atol=1e-3)
    assert np.abs(rho - rho0).max() > 1.0  # Sagnac is metres, so the check means something


def test_antenna_state_lever_arm_kinematics() -> None:
    r_a, v_a = antenna_state(R0, V0, C0, W0, LEVER)
    np.testing.assert_allclose(r_a, R0 + C0 @ LEVER)
    # numerical: antenna position over a short time with the body rotating at W0 (inertial)
    om = 7.2921151467e-5
    Cdot = C0 @ skew(W0) - skew(np.array([0, 0, om])) @ C0
    v_num = V0 + Cdot @ LEVER
    np.testing.assert_allclose(v_a, v_num, atol=1e-10)


def test_seed_elevation_rule_in_R() -> None:
    el = np.radians([10.0, 29.0, 30.0, 60.0])
    g = elevation_gain(el)
    np.testing.assert_allclose(
        g, [1 / (2 * np.sin(np.radians(10))), 1 / (2 * np.sin(np.radians(29))), 1, 1]
    )
    meas = _epoch()
    meas.el_rad = el[np.array([0, 1, 2, 3, 3, 0])]
    cfg = Options().with_(pseudorange_sd_m=2.0, range_rate_sd_mps=0.2)
    _, ms = _predict(meas, R0, V0, C0, W0, np.zeros(17), np.full(meas.n, -1), cfg)
    gs = elevation_gain(meas.el_rad)
    np.testing.assert_allclose(np.diag(ms.R)[: meas.n], 4.0 * gs)
    np.testing.assert_allclose(np.diag(ms.R)[meas.n :], 0.04 * gs**2)
    cn = Options().with_(cn0_weighting=True, cn0_ref_dbhz=45.0, elevation_weighting="equal")
    _, ms2 = _predict(meas, R0, V0, C0, W0, np.zeros(17), np.full(meas.n, -1), cn)
    np.testing.assert_allclose(np.diag(ms2.R)[: meas.n], 9.0 * 10**0.5)
    # missing Doppler: no range-rate row
    meas.range_rate_mps[2] = np.nan
    _, ms3 = _predict(meas, R0, V0, C0, W0, np.zeros(17), np.full(meas.n, -1), cfg)
    assert ms3.m == 2 * meas.n - 1
    assert ms3.select(ms3.kind == KIND_PSEUDORANGE).m == meas.n


def test_iono_free_noise_factor_in_R() -> None:
    """Ionosphere-free pseudoranges: their variance is the configured one times the
    combination's factor g² + (1 − g)² (the range-rate rows keep theirs)."""
    meas = _epoch()
    f1, f2 = 1575.42e6, 1227.60e6
    g = f1**2 / (f1**2 - f2**2)
    meas.pr_var_factor = np.full(meas.n, g**2 + (1 - g) ** 2)
    cfg = Options().with_(pseudorange_sd_m=1.0, range_rate_sd_mps=0.1, elevation_weighting="equal")
    _, ms = _predict(meas, R0, V0, C0, W0, np.zeros(17), np.full(meas.n, -1), cfg)
    np.testing.assert_allclose(np.diag(ms.R)[: meas.n], 8.87, atol=0.01)  # (2.98 m)²
    np.testing.assert_allclose(np.diag(ms.R)[meas.n :], 0.01)


def test_sin_elevation_rules() -> None:
    """``sin``: variance 1/sin² el (a σ/sin el noise), ``sin2``: 1 + 1/sin² el, for the
    pseudorange and the range rate alike (floored at sin el = 0.05)."""
    el = np.radians([90.0, 30.0, 10.0, 1.0])
    s2 = np.clip(np.sin(el), 0.05, 1.0) ** 2
    np.testing.assert_allclose(elevation_gain(el, "sin"), 1.0 / s2)
    np.testing.assert_allclose(elevation_gain(el, "sin2"), 1.0 + 1.0 / s2)
    meas = _epoch()
    meas.el_rad = el[np.array([0, 1, 2, 3, 0, 1])]
    cfg = Options().with_(pseudorange_sd_m=2.0, range_rate_sd_mps=0.1, elevation_weighting="sin")
    _, ms = _predict(meas, R0, V0, C0, W0, np.zeros(17), np.full(meas.n, -1), cfg)
    g = 1.0 / np.clip(np.sin(meas.el_rad), 0.05, 1.0) ** 2
    np.testing.assert_allclose(np.diag(ms.R)[: meas.n], 4.0 * g)
    np.testing.assert_allclose(np.diag(ms.R)[meas.n :], 0.01 * g)


def _tc_rows_numpy(meas, r_eb_e, v_eb_e, C_b_e, omega_ib_b, x, isb_col, options, layout, dt_s):
    """The NumPy form of the TC rows that the compiled tc_rows_nb replaced (the reference)."""
    from tightnav.earth import OMEGA_IE_SKEW
    from tightnav.fusion.models.base import cross3
    from tightnav.gnss.observables import light_time_factor, line_of_sight, range_rate

    n = layout.n
    A, V, P_, BG = (layout[b] for b in ("ATT", "VEL", "POS", "BG"))
    clk, clkd = layout.index("CLK"), layout.index("CLKD")
    lev = np.asarray(options.imu.lever_arm_m, dtype=np.float64)
    r_ea, v_ea = antenna_state(r_eb_e, v_eb_e, C_b_e, omega_ib_b, lev)
    r_ea = r_ea - v_ea * dt_s
    los = line_of_sight(r_ea, meas.r_ej_e, meas.v_ej_e)
    u = los.u_as_e
    isb = np.where(isb_col >= 0, x[np.maximum(isb_col, 0)], 0.0)
    pr_pred = los.range_m + x[clk] + isb
    rr_pred = range_rate(los, r_ea, v_ea) + x[clkd]
    Cl = C_b_e @ lev
    H_pr = np.zeros((meas.n, n))
    H_pr[:, P_] = u
    H_pr[:, A] = -u @ skew(Cl)
    H_pr[:, clk] = 1.0
    rows = np.flatnonzero(isb_col >= 0)
    H_pr[rows, isb_col[rows]] = 1.0
    f = options.filter
    gain = elevation_gain(meas.el_rad, f.elevation_weighting)
    if f.cn0_weighting:
        cn0 = np.where(np.isfinite(meas.cn0_dbhz), meas.cn0_dbhz, f.cn0_ref_dbhz)
        gain = gain * 10.0 ** (np.clip(f.cn0_ref_dbhz - cn0, 0.0, None) / 10.0)
    var_pr = f.pseudorange_sd_m**2 * gain
    if meas.pr_var_factor is not None:
        var_pr = var_pr * meas.pr_var_factor
    dz, H, var, sat = [meas.pseudorange_m - pr_pred], [H_pr], [var_pr], [meas.sat]
    ok = np.isfinite(meas.range_rate_mps)
    if f.use_range_rate and ok.any():
        uo = u[ok] * light_time_factor(los)[ok, None]
        w_l = C_b_e @ cross3(omega_ib_b, lev)
        H_rr = np.zeros((int(ok.sum()), n))
        H_rr[:, V] = uo
        H_rr[:, A] = uo @ (OMEGA_IE_SKEW @ skew(Cl) - skew(w_l))
        H_bg = -uo @ C_b_e @ skew(lev)
        H_rr[:, BG] = H_bg
        if layout.scale_factors:
            H_rr[:, layout["SG"]] = H_bg * np.asarray(omega_ib_b)[None, :]
        H_rr[:, clkd] = 1.0
        dz.append(meas.range_rate_mps[ok] - rr_pred[ok])
        H.append(H_rr)
        g_rr = gain[ok] ** 2 if f.elevation_weighting == "seed" else gain[ok]
        var.append(f.range_rate_sd_mps**2 * g_rr)
        sat.append(meas.sat[ok])
    return np.concatenate(dz), np.vstack(H), np.concatenate(var), np.concatenate(sat)


@pytest.mark.parametrize("rule", ["seed", "sin", "sin2", "equal"])
def test_compiled_rows_match_the_numpy_form(rule: str) -> None:
    """tc_measurements (one compiled call, pseudorange_nb.tc_rows_nb) against the NumPy form
    it replaced: ISBs, gyro scale factors, C/N0 weighting, missing Dopplers, an iono-free
    noise factor, no range rates; dz within 1e-9 m (of ranges of 2e7 m), H and R within
    1e-12 relative to their largest entry."""
    from dataclasses import replace

    rng = np.random.default_rng(3)
    for trial in range(12):
        lay = StateLayout(("G", "E"), scale_factors=trial % 2 == 1)
        meas = _epoch(9)
        meas = replace(
            meas,
            pseudorange_m=rng.uniform(2.0e7, 2.5e7, 9),
            range_rate_mps=np.where(rng.random(9) < 0.3, np.nan, rng.normal(0, 800.0, 9)),
            cn0_dbhz=np.where(rng.random(9) < 0.2, np.nan, rng.uniform(25.0, 50.0, 9)),
            el_rad=np.radians(rng.uniform(0.5, 89.0, 9)),
            pr_var_factor=rng.uniform(2.0, 9.0, 9) if trial % 3 == 2 else None,
        )
        cfg = Options().with_({
            "imu.lever_arm_m": tuple(LEVER * (trial % 4)),
            "filter.elevation_weighting": rule,
            "filter.cn0_weighting": trial % 2 == 0,
            "filter.use_range_rate": trial != 5,
        })  # fmt: skip
        x = rng.normal(0.0, 1.0, lay.n) * 10.0
        C = exp_so3(rng.normal(0.0, 1.0, 3))
        w = rng.normal(0.0, 0.3, 3)
        isb_col = isb_columns(lay, meas.system)
        dt = float(rng.uniform(-1e-3, 1e-3))
        ms = tc_measurements(meas, R0, V0, C, w, x, isb_col, cfg, lay, dt_s=dt)
        dz, H, var, sat = _tc_rows_numpy(meas, R0, V0, C, w, x, isb_col, cfg, lay, dt)
        assert np.array_equal(ms.sat, sat)
        assert np.array_equal(ms.kind[: meas.n], np.full(meas.n, KIND_PSEUDORANGE))
        assert np.all(ms.kind[meas.n :] == KIND_RANGE_RATE) and ms.m == dz.size
        assert np.max(np.abs(ms.dz - dz)) <= 1e-9
        assert np.max(np.abs(ms.H - H)) <= 1e-12 * np.abs(H).max()
        np.testing.assert_allclose(np.diag(ms.R), var, rtol=1e-12)
        assert np.count_nonzero(ms.R - np.diag(np.diag(ms.R))) == 0


@pytest.mark.slow
def test_iono_error_states_make_the_sigmas_cover_a_correlated_iono_error() -> None:
    """The simulated drive's true ionosphere per satellite is the Klobuchar delay times
    ``1 + 0.5 z`` (``z ~ N(0, 1)``, one per satellite, constant): the residual the receiver
    keeps after Klobuchar is correlated in time, as in real data. As white noise in the
    pseudorange sigma the filter averages it down and reports sigmas that do not cover the
    error (NEES in the hundreds); with one Gauss-Markov state per satellite of sigma 0.5 I
    (``filter.iono_residual_sd_factor``) the errors against the exact truth sit inside the
    reported 2DRMS and the position NEES averaged over six draws of ``z`` is near 3 (one
    draw of a few constant biases is a single sample: its NEES varies from draw to draw)."""
    from dataclasses import replace

    from tightnav.evaluate import position_errors
    from tightnav.fusion.engine import run_tc
    from tightnav.gnss.observables import correct_epoch
    from tightnav.sim.scenario import mems_drive

    sc = mems_drive(pseudorange_sd_m=0.3, gnss_seed=8)
    g = sc.gobs
    iono = np.zeros(g.sat.size)  # the Klobuchar delay of every row at the true antenna
    for k in range(g.n_epochs):
        a, b = int(g.epoch_start[k]), int(g.epoch_start[k + 1])
        if b > a:
            meas = correct_epoch(g, k, sc.nav, sc.sim.r_ea_e[k], sc.options, apply_masks=False)
            row = {s: a + i for i, s in enumerate(g.sat[a:b].tolist())}
            iono[[row[s] for s in meas.sat.tolist()]] = meas.iono_m
    truth = sc.trajectory.to_solution()
    sats = np.unique(g.sat).tolist()
    nees, inside = [], []
    for seed in range(6):
        z = dict(zip(sats, np.random.default_rng(seed).standard_normal(len(sats)), strict=True))
        pr = g.pseudorange_raw_m + 0.5 * np.array([z[s] for s in g.sat.tolist()]) * iono
        gobs = replace(g, pseudorange_raw_m=pr)
        for factor in (0.0, 0.5) if seed == 0 else (0.5,):
            cfg = sc.filter_options("kf", pseudorange_sd_m=0.3, iono_residual_sd_factor=factor)
            tab = position_errors(run_tc(gobs, sc.nav, sc.imu, cfg).to_solution(), truth)
            if factor == 0.0:
                white = (tab.rms_h_m, tab.share_in_2drms, tab.nees_position)
            else:
                nees.append(tab.nees_position)
                inside.append(tab.share_in_2drms)
    print(f"\n[figure] correlated iono error on the simulated drive: white R (hRMS, inside "
          f"2DRMS, NEES) {np.round(white, 3)}; iono states over 6 draws: inside 2DRMS "
          f"{np.round(inside, 3)}, NEES {np.round(nees, 2)}, mean {np.mean(nees):.2f}")  # fmt: skip
    assert white[2] > 50.0 and white[1] < 0.5  # white noise in R: sigmas far too small
    assert min(inside) >= 0.95 and 1.5 < float(np.mean(nees)) < 4.5


@pytest.mark.parametrize("systems,iono", [(("G", "E"), "klobuchar"), (("G",), "klobuchar"),
                                          (("G", "E"), "iono-free")])  # fmt: skip
def test_one_call_epochs_match_the_corrected_measurements_path(systems, iono) -> None:
    """PseudorangeModel's rows in one compiled call (pseudorange_nb.tc_epoch_nb) against the
    two-step path (correct_epoch, its masks and the system selection, then tc_measurements):
    the same rows, bit for bit, over the simulated drive's epochs — an elevation mask of 15°
    and a C/N0 mask that drop satellites, Galileo left out, the iono-free combination (its
    noise factor per satellite), a second call for the same epoch after a clock shift."""
    from tightnav.fusion.engine import filter_layout
    from tightnav.fusion.filter import ErrorStateFilter
    from tightnav.fusion.initial import initial_state_from_spp
    from tightnav.fusion.models.pseudorange import PseudorangeModel
    from tightnav.gnss.observables import ObservableOptions
    from tightnav.sim.scenario import mems_drive

    sc = mems_drive()
    if iono == "iono-free":
        sc = sc.with_gnss(
            second_frequency=True, options=ObservableOptions(systems=systems, iono="iono-free")
        )
        assert sc.gobs.pr_var_factor is not None
    cfg = sc.filter_options("kf").with_({
        "gnss.systems": systems, "gnss.elevation_mask_deg": 15.0, "gnss.cn0_mask_dbhz": 42.0,
        "imu.lever_arm_m": (0.3, -0.2, -1.1),
    })  # fmt: skip
    init = initial_state_from_spp(sc.gobs, sc.nav, sc.imu, cfg)
    lay = filter_layout(cfg)
    flt = ErrorStateFilter(cfg, lay, init, sc.imu)
    fast = PseudorangeModel(sc.gobs, sc.nav, cfg, lay)
    slow = PseudorangeModel(sc.gobs, sc.nav, cfg, lay)
    tags = sc.gobs.t_rx_gps_s
    n_rows = n_dropped = 0
    for k in range(1, sc.gobs.n_epochs, 7):
        if not flt.predict_to(float(tags[k])):
            break
        flt.x[lay.index("CLK")] = 120.0 + k  # a clock state, and a second call after a shift
        for shift in (0.0, 35.0):
            flt.x[lay.index("CLK")] += shift
            snap = flt.snapshot()
            a = fast._rows_compiled(k, float(tags[k]), snap)
            b = slow._rows_with_iono_states(k, float(tags[k]), snap)
            assert (a is None) == (b is None)
            if a is None:
                continue
            for name in ("dz", "H", "R", "kind", "sat"):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
            n_rows += a.m
        n_dropped += int(sc.gobs.epoch_start[k + 1] - sc.gobs.epoch_start[k]) - int(
            np.count_nonzero(a.kind == KIND_PSEUDORANGE) if a is not None else 0
        )
    assert n_rows > 500 and n_dropped > 20, (n_rows, n_dropped)
