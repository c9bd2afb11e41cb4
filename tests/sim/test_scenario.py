"""tightnav.sim.scenario: the simulated drive's pieces agree with its trajectory and options."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from tightnav.constants import C_MPS
from tightnav.errors import ConfigError
from tightnav.frames import C_e_enu, ecef_to_geodetic, geodetic_to_ecef
from tightnav.imu.errors import ImuErrorModel, filter_psds, preset
from tightnav.sim.gnss import Outage
from tightnav.sim.scenario import (
    DRIVE_LEVER_ARM_M,
    DRIVE_T0_GPS_S,
    SAMPLE_NAV_PATHS,
    DriveScenario,
    mems_drive,
)
from tightnav.sim.trajectory import Straight, Turn, exact_imu

T0 = DRIVE_T0_GPS_S
SHORT = (Straight(20), Turn(20, 90, bank_deg=5), Straight(20))  # 60 s


@cache
def _drive() -> DriveScenario:
    return mems_drive()


@cache
def _short(**kw) -> DriveScenario:
    return mems_drive(SHORT, **kw)


def test_gnss_truth_is_the_antenna_through_the_lever_arm() -> None:
    sc = _drive()
    sim, traj = sc.sim, sc.trajectory
    lever = np.array(DRIVE_LEVER_ARM_M)
    assert sim.t_gps_s[0] == T0 + 2.0 and sim.t_gps_s[-1] == T0 + 298.0
    np.testing.assert_array_equal(np.diff(sim.t_gps_s), 1.0)
    # position: body position plus C_b_e l. sim.r_ea_e is at the true reception time, the
    # tag minus the receiver clock (~0.1 ms), moved there with the velocity; taken back to
    # the tags (whole seconds, exact in float64; a trajectory evaluated at t_true would carry
    # its ±0.1 µs rounding, µm at 15 m/s)
    clk = sim.clock_bias_s[:, None]
    assert np.all(np.abs(clk) < 1e-3)
    r_a = sim.r_ea_e + sim.v_ea_e * clk
    r, _, _, C, _ = traj.evaluate(sim.t_gps_s)
    np.testing.assert_allclose(
        np.einsum("nji,nj->ni", C, r_a - r), np.broadcast_to(lever, r.shape), atol=1e-6
    )
    np.testing.assert_allclose(np.linalg.norm(r_a - r, axis=1), np.linalg.norm(lever), atol=1e-6)
    # velocity at the tags: the derivative of the antenna position (central differences; a
    # step of 2⁻⁶ s keeps the times exact in float64, the Hermite interpolant's jerk term is
    # h²/6 · |j| < 1e-4 m/s)
    h = 2.0**-6

    def antenna(t):
        rr, _, _, CC, _ = traj.evaluate(t)
        return rr + CC @ lever

    v_fd = (antenna(sim.t_gps_s + h) - antenna(sim.t_gps_s - h)) / (2 * h)
    np.testing.assert_allclose(sim.v_ea_e, v_fd, atol=1e-4)
    # the lever arm matters: the turns rotate it (up to |ω| |l| ≈ 0.1 m/s off the body velocity)
    v_body = traj.evaluate(sim.t_gps_s)[1]
    assert 0.05 < np.abs(sim.v_ea_e - v_body).max() < 0.2


def test_spp_follows_the_antenna_truth_and_observables_the_epochs() -> None:
    sc = _drive()
    assert sc.gobs.n_epochs == sc.sim.n_epochs == 297
    np.testing.assert_allclose(sc.gobs.t_rx_gps_s, sc.sim.t_gps_s, atol=1e-6)
    assert set(np.unique(sc.gobs.system)) == {"G", "E"}
    ok = sc.spp.valid
    assert ok.mean() > 0.99
    L, lam, _ = ecef_to_geodetic(sc.sim.r_ea_e[0])
    e = (sc.spp.r_ea_e[ok] - sc.sim.r_ea_e[ok]) @ C_e_enu(L, lam).T
    h_rms = float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))
    assert 1.0 < h_rms < 6.0, h_rms  # 3 m pseudorange noise, 12–14 satellites
    assert sc.spp is sc.spp  # solved once


def test_imu_is_the_trajectory_with_the_model_errors() -> None:
    ideal = mems_drive(SHORT, imu_model=ImuErrorModel(name="ideal"))
    ref = exact_imu(ideal.trajectory, 100.0)
    np.testing.assert_array_equal(ideal.imu.t_gps_s, ref.t_gps_s)
    np.testing.assert_allclose(ideal.imu.dtheta_rad, ref.dtheta_rad, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ideal.imu.dvel_mps, ref.dvel_mps, rtol=0, atol=1e-15)
    assert ideal.imu.n == 6000 and ideal.imu.t_gps_s[-1] == pytest.approx(T0 + 60.0, abs=1e-6)
    # the preset: 50 deg/h turn-on gyro bias on top of the exact increments
    mems = _short()
    assert mems.model == preset("industrial-mems")
    b_deg_h = np.degrees((mems.imu.dtheta_rad - ref.dtheta_rad).mean(axis=0) / 0.01) * 3600.0
    np.testing.assert_allclose(b_deg_h, [50.0, -50.0, 50.0], atol=10.0)
    # modelled errors only: scale factors and misalignments gone, biases kept
    m = _short(modelled_errors_only=True).model
    assert np.all(m.gyro_scale_ppm == 0.0) and np.all(m.accel_misalignment_rad == 0.0)
    np.testing.assert_array_equal(m.gyro_bias_deg_h, preset("industrial-mems").gyro_bias_deg_h)
    # seeded: the same record again, another with another seed
    again = mems_drive(SHORT)
    np.testing.assert_array_equal(again.imu.dvel_mps, mems.imu.dvel_mps)
    np.testing.assert_array_equal(again.sim.pseudorange_m, mems.sim.pseudorange_m)
    other = mems_drive(SHORT, imu_seed=5, gnss_seed=6)
    assert not np.array_equal(other.imu.dvel_mps, mems.imu.dvel_mps)
    assert not np.allclose(other.sim.pr_noise_m, mems.sim.pr_noise_m, equal_nan=True)


def test_outliers_outages_clock_jumps_and_isb_are_simulated() -> None:
    sc = mems_drive(
        SHORT,
        outliers=0.1,
        clock_jumps=((T0 + 30.0, 1e-3),),
        outages=(Outage(T0 + 10.0, T0 + 19.0, 2), (T0 + 40.0, T0 + 44.0, 0)),
        isb_m={"E": 25.0},
    )
    sim = sc.sim
    cfg = sim.config
    assert cfg.outlier_fraction == 0.1 and cfg.isb_m == {"E": 25.0} and cfg.seed == 4
    # outliers of 20–100 m on about 10 % of the tracked pseudoranges
    bad = sim.outlier_m != 0.0
    assert 0.05 < bad.sum() / sim.tracked.sum() < 0.15
    assert np.all((np.abs(sim.outlier_m[bad]) >= 20.0) & (np.abs(sim.outlier_m[bad]) <= 100.0))
    # the outages: 2 satellites, then none (epochs without observations)
    n_trk = sim.tracked.sum(axis=1)
    w2 = (sim.t_gps_s >= T0 + 10.0) & (sim.t_gps_s <= T0 + 19.0)
    w0 = (sim.t_gps_s >= T0 + 40.0) & (sim.t_gps_s <= T0 + 44.0)
    assert np.all(n_trk[w2] == 2) and np.all(n_trk[w0] == 0) and n_trk[~(w2 | w0)].min() > 8
    gobs = sc.gobs
    n_rows = np.array([gobs.sat[gobs.rows(k)].size for k in range(gobs.n_epochs)])
    k = np.searchsorted(sim.t_gps_s, gobs.t_rx_gps_s)
    np.testing.assert_allclose(gobs.t_rx_gps_s, sim.t_gps_s[k], atol=1e-6)
    np.testing.assert_array_equal(n_rows, n_trk[k])
    # the 1 ms clock jump from the first tag at or after T0 + 30 s
    np.testing.assert_array_equal(sim.clock_jump_s, np.where(sim.t_gps_s >= T0 + 30.0, 1e-3, 0.0))


def test_with_gnss_keeps_the_imu_and_trajectory() -> None:
    sc = _short()
    jumped = sc.with_gnss(clock_jumps=((T0 + 30.0, 1e-3),))
    assert jumped.imu is sc.imu and jumped.trajectory is sc.trajectory and jumped.nav is sc.nav
    assert jumped.sim.config.clock_jumps == ((T0 + 30.0, 1e-3),)
    assert sc.sim.config.clock_jumps == ()
    # the same clock otherwise (same seed): 1 ms more from the first tag at or after T0 + 30 s
    late = jumped.sim.t_gps_s >= T0 + 30.0
    d_clk = jumped.sim.clock_bias_s - sc.sim.clock_bias_s
    np.testing.assert_allclose(d_clk, np.where(late, 1e-3, 0.0), rtol=0, atol=1e-15)
    # pseudoranges c·1 ms longer (less the range change over the 1 ms earlier reception)
    d = jumped.sim.pseudorange_m - sc.sim.pseudorange_m
    np.testing.assert_allclose(d[~late][sc.sim.tracked[~late]], 0.0, atol=1e-6)
    np.testing.assert_allclose(d[late][sc.sim.tracked[late]], C_MPS * 1e-3, atol=1.0)
    # an inter-system bias: in the Galileo pseudoranges only
    isb = sc.with_gnss(isb_m={"E": 25.0})
    d = isb.sim.pseudorange_m - sc.sim.pseudorange_m
    is_e = np.char.startswith(sc.sim.sats.astype(str), "E")
    trk = sc.sim.tracked
    assert np.any(trk & is_e[None]) and np.any(trk & ~is_e[None])
    np.testing.assert_allclose(d[trk & is_e[None]], 25.0, atol=1e-6)
    np.testing.assert_allclose(d[trk & ~is_e[None]], 0.0, atol=1e-6)
    with pytest.raises(ValueError, match="systems"):
        sc.with_gnss(systems=("G",))


def test_filter_options_match_the_model_and_the_simulation() -> None:
    sc = _short(pseudorange_sd_m=2.0, doppler_sd_mps=0.05, lever_arm_m=(0.1, 0.0, -0.5))
    o = sc.filter_options("iae", chi2_gate=9.0)
    psd = filter_psds(preset("industrial-mems"))
    for name in (
        "gyro_noise_psd_rad2ps",
        "accel_noise_psd_m2ps3",
        "gyro_bias_psd_rad2ps3",
        "accel_bias_psd_m2ps5",
    ):
        assert getattr(o.imu, name) == float(psd[name][0]), name
    # independent numbers: the industrial-MEMS ARW of 0.15 deg/√h (rad²/s)
    assert o.imu.gyro_noise_psd_rad2ps == pytest.approx((np.radians(0.15) / 60.0) ** 2, rel=1e-12)
    assert o.filter.pseudorange_sd_m == 2.0 and o.filter.range_rate_sd_mps == 0.05
    assert o.imu.lever_arm_m == (0.1, 0.0, -0.5) and o.gnss.systems == ("G", "E")
    assert o.gnss is sc.options
    assert o.filter.method == "iae" and o.filter.chi2_gate == 9.0
    assert o.imu.init_gyro_bias_sd_radps == pytest.approx(np.radians(100.0 / 3600.0))
    with pytest.raises(ConfigError, match="no_such_option: no such option"):
        sc.filter_options(no_such_option=1)


def test_nav_given_as_paths_or_data() -> None:
    sc = _short()
    by_path = mems_drive(SHORT, nav=SAMPLE_NAV_PATHS)
    by_data = mems_drive(SHORT, nav=sc.nav)
    assert by_data.nav is sc.nav
    for other in (by_path, by_data):
        np.testing.assert_array_equal(other.sim.pseudorange_m, sc.sim.pseudorange_m)
    with pytest.raises(ValueError, match="lever_arm_m"):
        mems_drive(SHORT, lever_arm_m=(1.0, 2.0))


def test_base_station_files_and_header(tmp_path) -> None:
    """A base 3.6 km from the start (DEFAULT_BASE_OFFSET_ENU_M): static, the rover's epochs,
    its own clock and noise; its RINEX file states its exact position as APPROX POSITION; the
    rover file has the carrier phase with the slips asked for; with_gnss keeps the base."""
    from tightnav.gnss.rinex.obs import read_obs
    from tightnav.io.solution import read_truth
    from tightnav.sim.scenario import DEFAULT_BASE_OFFSET_ENU_M, rtk_drive

    sc = mems_drive(SHORT, carrier_phase=True, base=True, slips=[("G05", T0 + 30, 5, False)])
    b = sc.base_sim
    assert b is not None and sc.base_gobs is not None
    np.testing.assert_array_equal(b.t_gps_s, sc.sim.t_gps_s)
    assert np.ptp(b.r_ea_e, axis=0).max() == 0.0  # static
    start = np.asarray(geodetic_to_ecef(np.radians(48.78), np.radians(9.18), 320.0)).reshape(3)
    np.testing.assert_allclose(
        C_e_enu(np.radians(48.78), np.radians(9.18)) @ (sc.base_r_e - start),
        DEFAULT_BASE_OFFSET_ENU_M, atol=1e-6,
    )  # fmt: skip
    assert abs(b.clock_bias_s[0] - sc.sim.clock_bias_s[0]) > 1e-4
    assert not np.allclose(b.pr_noise_m[:, 0], sc.sim.pr_noise_m[:, 0], equal_nan=True)
    assert [s.sat for s in sc.sim.slip_log] == ["G05"] and b.slip_log == ()
    files = sc.write_files(tmp_path).files
    assert files is not None
    base_obs = read_obs(files["base"])
    np.testing.assert_allclose(base_obs.header.approx_position_m, sc.base_r_e, atol=1e-4)
    assert base_obs.header.marker_name == "BASE" and base_obs.n_epochs == b.n_epochs
    rover_obs = read_obs(files["rover"])
    assert "L1C" in rover_obs.header.obs_types["G"]
    truth = read_truth(files["truth"])
    r, *_ = sc.trajectory.evaluate(truth.t_gps_s[:3])
    np.testing.assert_allclose(truth.r_eb_e[:3], r, atol=1e-3)
    with pytest.raises(ValueError, match="write the files first"):
        sc.run_options()
    o = sc.write_files(tmp_path / "again").run_options("lc", differential="phase")
    assert o.gnss.base_obs == tmp_path / "again" / "base.obs" and o.filter.mode == "lc"
    assert o.gnss.base_position_ecef_m == pytest.approx(tuple(sc.base_r_e), abs=1e-9)
    assert o.rtk.phase_sd_m == pytest.approx(0.01 * C_MPS / 1575.42e6)  # 0.01 cycle of L1
    assert o.filter.elevation_weighting == "equal"  # the noise of mems_drive's default
    again = sc.with_gnss(seed=9)
    assert again.base_sim is not None and again.files is None
    np.testing.assert_array_equal(again.base_r_e, sc.base_r_e)
    # the benchmark drive: 3 mm phase, 0.3 m code at zenith, a 30 s outage, slips, a base
    rd = rtk_drive(300.0)
    assert rd.trajectory.duration_s == pytest.approx(300.0)
    cfg = rd.sim.config
    assert cfg.carrier_phase_sd_cycles * C_MPS / rd.sim.freq_hz[0] == pytest.approx(0.003)
    assert cfg.pseudorange_sd_m == 0.3 and cfg.noise_elevation_model == "sin"
    dark = ~rd.sim.tracked.any(axis=1)
    assert dark.sum() == 30 and rd.base_sim.tracked.any(axis=1).all()
    assert any(s.flagged for s in rd.sim.slip_log) and any(not s.flagged for s in rd.sim.slip_log)
