"""The still (ZUPT/ZARU) detector, tightnav.ins.still.

Synthetic records (always run) check each statistic against what it is built to see, the
judging rules, the noise floor, the batch/single-window agreement and the simulated drive; the
real logs in ../shared/data (skipped when absent) check the figures of scripts/still_eval.py:
the rtklibexplorer car (idling engine, 14 mg accelerometer error), the static VN-310, the
hand-placed Xsens of imu_tk and the static ADIS16405.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tightnav.errors import ConfigError
from tightnav.imu.buffer import ImuBuffer
from tightnav.imu.data import ImuData
from tightnav.ins.alignment import detect_motion
from tightnav.ins.still import (
    StillDetector,
    StillOptions,
    is_still,
    still_mask,
    still_statistics,
    window_stats,
)
from tightnav.sim.scenario import with_bounce
from tightnav.units import accel_noise_psd_m2ps3

T0 = 1.4e9
DT = 0.01
RATE = 100


def _rest(
    n: int = 3000, seed: int = 0, vib: bool = True, vrw_mps_sqrt_h: float = 0.05
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rates of a car-mounted IMU at rest with the engine idling, at 100 Hz: gravity read
    1.3 % high (|f| = 9.93 m/s², not 9.80), the drive's gyro biases, and a 25 Hz vibration of
    0.7 / 2.6 / 0.06 deg/s and 0.13 m/s² RMS with 13 Hz and 3 Hz parts."""
    rng = np.random.default_rng(seed)
    t = T0 + DT * np.arange(1, n + 1)
    f = np.tile([1.154, 0.302, -9.862], (n, 1))
    w = np.tile(np.radians([0.002, -0.072, 0.175]), (n, 1))
    if vib:
        s25 = np.sin(2 * np.pi * 25.3 * t)[:, None]
        s13 = np.sin(2 * np.pi * 12.7 * t + 1.0)[:, None]
        s3 = np.sin(2 * np.pi * 3.1 * t + 2.0)[:, None]
        w += np.radians(np.sqrt(2) * (s25 * [0.6, 2.4, 0.05] + s13 * [0.3, 1.0, 0.03]))
        w += np.radians(0.02) * s3
        f += 0.13 * np.sqrt(2) * (0.9 * s25 + 0.4 * s13) * np.array([0.4, 0.4, 1.0])
    w += rng.normal(0.0, math.radians(0.0038) * math.sqrt(RATE), (n, 3))
    f += rng.normal(0.0, vrw_mps_sqrt_h / 60.0 * math.sqrt(RATE), (n, 3))
    return t, w, f


def _imu(t: np.ndarray, w: np.ndarray, f: np.ndarray) -> ImuData:
    return ImuData(t, w, f, nominal_dt_s=DT)


def _arrays(imu: ImuData) -> tuple[np.ndarray, ...]:
    a, u = imu.increments()
    return imu.t_gps_s, imu.dt_s, a, u


# --------------------------------------------------------------------------------------------
# what each statistic sees
# --------------------------------------------------------------------------------------------


def test_idling_engine_with_a_gravity_offset_is_still():
    t, w, f = _rest()
    imu = _imu(t, w, f)
    assert np.linalg.norm(f.mean(0)) == pytest.approx(9.93, abs=0.01)  # not 9.80
    assert np.degrees(w[:, 1].std()) > 2.5  # the vibration the fixed-threshold rule meets
    s = still_statistics(imu)
    m = s.is_still()
    # the first 1.9 s are not judged (two windows, each covered to 90 %), all after is still
    assert not s.judged[t < t[0] + 1.88].any() and s.judged[t >= t[0] + 1.9].all()
    assert m[s.judged].all()
    # with margins: the statistics are well under the thresholds
    g, th, v, df = StillOptions().thresholds()
    assert np.nanmax(s.gyro_mean_radps) < 0.25 * g  # 0.19 deg/s of bias
    assert np.nanmax(s.angle_wander_rad) < 0.4 * th  # vibration integrates to ~0.03 deg
    assert np.nanmax(s.vel_wander_mps) < 0.3 * v
    assert np.nanmax(s.f_change_mps2) < 0.4 * df
    # alignment.detect_motion's fixed per-sample thresholds call the same record moving
    assert detect_motion(imu).mean() > 0.99


def test_a_slow_turn_is_not_still():
    t, w, f = _rest()
    rate = math.radians(2.0)  # 90 deg in 45 s
    w[:, 2] += rate
    s = still_statistics(_imu(t, w, f))
    assert not s.is_still().any()
    assert np.nanmin(s.gyro_mean_radps) > 1.9 * StillOptions().gyro_mean_max_radps
    # a gyro bias estimate is removed from the mean rate: 0.8 deg/s of known bias on top of
    # the turn-free record is still
    t, w, f = _rest()
    w[:, 0] += math.radians(0.8)
    bias = np.radians([0.8, -0.07, 0.175])
    assert still_statistics(_imu(t, w, f), gyro_bias_radps=bias).gyro_mean_radps[-1] < 1e-3


@pytest.mark.parametrize(("accel_mps2", "freq_hz", "still"), [(0.05, 1.8, 1.0), (0.25, 1.8, 0.0)])
def test_a_walking_bounce_is_not_still(accel_mps2, freq_hz, still):
    """A vertical bounce of 0.25 m/s² at 1.8 Hz (walking: 1-3 m/s²) is motion in every window;
    0.05 m/s² is below the velocity threshold (0.005 m/s RMS)."""
    t, w, f = _rest(vib=False)
    f[:, 2] += accel_mps2 * np.sin(2 * np.pi * freq_hz * t + 0.3)
    s = still_statistics(_imu(t, w, f))
    assert s.is_still()[s.judged].mean() == still
    if still == 0.0:
        assert np.nanmin(s.vel_wander_mps) > 1.2 * StillOptions().vel_wander_max_mps


def test_rocking_is_seen_in_the_angle():
    """A 0.3 deg pitch rocking at 1.5 Hz (a car on its springs) is motion."""
    t, w, f = _rest()
    amp, om = math.radians(0.3), 2 * np.pi * 1.5
    w[:, 1] += amp * om * np.cos(om * t)
    s = still_statistics(_imu(t, w, f))
    assert not s.is_still().any()
    assert np.nanmin(s.angle_wander_rad) > 1.2 * StillOptions().angle_wander_max_rad


def test_a_steady_acceleration_from_rest():
    """Rolling off the brake at a steady 0.3 m/s² (reached in 0.2 s): the onset shows in the
    velocity wander for one window (moving from 0.16 s after it), the changed mean specific
    force in the next (to 1.93 s: until the window before holds less than 1/6 of rest); after
    that a steady acceleration is a constant specific force, which no window statistic can
    tell from rest (the GNSS speed or the filter's velocity must)."""
    t, w, f = _rest()
    t_go = t[0] + 15.0
    go = t > t_go
    f[go, 0] += 0.3 * np.clip((t[go] - t_go) / 0.2, 0.0, 1.0)  # 0.2 s jerk to 0.3 m/s²
    s = still_statistics(_imu(t, w, f))
    m = s.is_still()
    assert m[(t > t[0] + 2.0) & (t <= t_go)].all()
    assert not m[(t > t_go + 0.2) & (t <= t_go + 1.9)].any()
    # without the specific-force change, from one window after the onset it would be still
    no_df = StillOptions(f_change_max_mps2=1e3)
    assert s.is_still(no_df)[(t > t_go + 1.1) & (t <= t_go + 1.9)].all()
    # and after two windows of steady acceleration the IMU alone is fooled (at 0.6 m/s here)
    assert m[t > t_go + 2.0].all()
    # the GNSS speed gate rules it out
    speed = np.where(go, 0.3 * np.maximum(t - t_go - 0.1, 0.0), 0.0)
    mg = still_mask(_imu(t, w, f), gnss_speed_mps=speed)
    assert not mg[t > t_go + 1.1].any()


# --------------------------------------------------------------------------------------------
# rules, noise floor, API
# --------------------------------------------------------------------------------------------


def test_batch_and_single_window_agree():
    t, w, f = _rest(seed=3)
    w[1500:, 2] += math.radians(3.0) * np.sin(np.linspace(0, 3, 1500))  # some motion
    f[2000:, 0] += np.linspace(0, 0.5, 1000)
    imu = _imu(t, w, f)
    s = still_statistics(imu)
    m = s.is_still()
    arrays = _arrays(imu)
    for k in range(0, imu.n, 37):
        ws = window_stats(*arrays, float(t[k]))
        assert (ws is not None) == s.judged[k]
        assert is_still(*arrays, float(t[k])) == m[k]
        if ws is not None:
            got = (ws.gyro_mean_radps, ws.angle_wander_rad, ws.vel_wander_mps, ws.f_change_mps2)
            want = (
                s.gyro_mean_radps[k],
                s.angle_wander_rad[k],
                s.vel_wander_mps[k],
                s.f_change_mps2[k],
            )
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
            assert ws.n_samples == 100 and ws.duration_s == pytest.approx(1.0)


def test_detector_on_the_filters_buffer():
    t, w, f = _rest(seed=4)
    imu = _imu(t, w, f).as_increments()
    chunks = [imu.slice(slice(i, i + 700)) for i in range(0, imu.n, 700)]
    buf = ImuBuffer(iter(chunks))
    det = StillDetector()
    for te in (t[0] + 1.5, t[0] + 2.5, t[0] + 10.0, t[-1], t[-1] + 0.5):
        buf.extend_to(te)
        assert (
            det(buf, te) == is_still(buf.t, buf.dt, buf.a, buf.u, te) == (t[0] + 2.0 <= te <= t[-1])
        )
    assert not det(buf, t[-1], gnss_speed_mps=0.5)
    assert det(buf, t[-1], gnss_speed_mps=float("nan"))
    det.gyro_bias_radps = np.radians([0.002, -0.072, 0.175])
    s = det.stats(buf, t[-1])
    # 0.19 deg/s of bias removed; what is left is the 12.7 Hz vibration's part-cycle
    assert s is not None and s.gyro_mean_radps < math.radians(0.03)


def test_windows_that_cannot_be_judged():
    t, w, f = _rest(n=1000)
    imu = _imu(t, w, f)
    arrays = _arrays(imu)
    assert window_stats(*arrays, t[0] + 1.0) is None  # no window before
    assert window_stats(*arrays, t[-1] + 0.1) is None  # data stop before t_end
    assert window_stats(*arrays, t[-1] + 0.012) is not None  # between two samples
    # a 0.1 s gap (10 samples lost)
    keep = np.ones(imu.n, bool)
    keep[500:510] = False
    gap = imu.slice(keep)
    s = still_statistics(gap)
    tg = gap.t_gps_s
    t_gap = t[510]  # end of the gap's sample interval
    hit = (tg >= t_gap) & (tg < t_gap + 2.0)
    assert not s.judged[hit].any() and s.judged[tg >= t_gap + 2.0].all()
    assert window_stats(*_arrays(gap), t_gap + 0.5) is None
    # coverage: a window of samples 20 ms apart covers only half of its length when its
    # interval lengths say 10 ms (dt inconsistent with t: not judged)
    tt, dd, a, u = arrays
    assert window_stats(tt[::2], dd[::2], a[::2], u[::2], tt[-1]) is None


def test_centred_windows():
    t, w, f = _rest(n=1000)
    imu = _imu(t, w, f)
    s = still_statistics(imu, centred=True)
    assert not s.judged[(t < t[0] + 1.38) | (t > t[-1] - 0.49)].any()
    assert s.is_still()[(t > t[0] + 1.5) & (t < t[-1] - 0.5)].all()


def test_noise_floor_from_the_sensor_psds():
    # a noisy accelerometer (VRW 1.2 m/s/√h): its velocity wander at rest is 0.014 m/s RMS,
    # above the fixed 0.01 m/s; with its PSD given, the threshold is 3 x 0.014 m/s
    t, w, f = _rest(vib=False, vrw_mps_sqrt_h=1.2)
    imu = _imu(t, w, f)
    q = float(accel_noise_psd_m2ps3(1.2))
    o = StillOptions(accel_noise_psd_m2ps3=q)
    g, th, v, df = o.thresholds()
    assert v == pytest.approx(3.0 * math.sqrt(q / 2.0)) and v > 3.0 * 0.0135
    assert df == pytest.approx(3.0 * math.sqrt(6.0 * q))
    assert (g, th) == StillOptions().thresholds()[:2]
    s = still_statistics(imu)
    judged = s.judged
    # the noise-only RMS the floor is built on, measured
    assert np.sqrt(np.mean(s.vel_wander_mps[judged] ** 2)) == pytest.approx(
        math.sqrt(q / 2.0), rel=0.1
    )
    assert s.is_still()[judged].mean() < 0.3
    assert s.is_still(o)[judged].mean() > 0.995
    # gyro: a mean-rate floor of 3 sqrt(3 q / T)
    og = StillOptions(gyro_noise_psd_rad2ps=1e-4)
    assert og.thresholds()[0] == pytest.approx(3.0 * math.sqrt(3e-4))
    assert og.thresholds(4.0)[0] == pytest.approx(max(math.radians(1.0), 3.0 * math.sqrt(3e-4 / 4)))


def test_gnss_speed_gate_in_the_batch():
    t, w, f = _rest(n=600)
    imu = _imu(t, w, f)
    speed = np.full(imu.n, np.nan)
    speed[400:] = 0.31
    speed[500:] = 0.29
    m = still_mask(imu, gnss_speed_mps=speed)
    assert m[200:400].all() and not m[400:500].any() and m[500:].all()
    with pytest.raises(ValueError, match="gnss_speed_mps"):
        still_mask(imu, gnss_speed_mps=speed[:10])


def test_options_are_checked():
    for kw in (
        {"window_s": 0.0},
        {"vel_wander_max_mps": -1.0},
        {"f_change_max_mps2": float("nan")},
        {"gyro_noise_psd_rad2ps": -1e-9},
        {"min_coverage": 1.5},
        {"noise_factor": True},
    ):
        with pytest.raises(ConfigError):
            StillOptions(**kw)
    with pytest.raises(ValueError, match="gyro_bias_radps"):
        StillDetector(gyro_bias_radps=[0.0, 0.0])


# --------------------------------------------------------------------------------------------
# a simulated drive: stops, slow constant speeds, slow turns
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("model", ["industrial-mems", "consumer-mems"])
def test_simulated_drive(model):
    """Figures of scripts/still_eval.py: recall 0.875 (2 s lost per stop), IMU-only precision
    0.49 (the ideal simulator's constant speeds and accelerations look like rest), 0.98 with
    the SPP speed (Doppler 0.03 m/s) and 0.99 with a 0.5 m/s² walking bounce; slow turns are
    never still."""
    from tightnav.sim.scenario import STOP_AND_GO_SEGMENTS, STOP_AND_GO_START, mems_drive

    sc = mems_drive(
        STOP_AND_GO_SEGMENTS,
        STOP_AND_GO_START,
        imu_model=model,
        doppler_sd_mps=0.03,
        imu_seed=11,
        gnss_seed=12,
    )
    imu = sc.imu
    t = imu.t_gps_s
    _, v, _, _, w = sc.trajectory.evaluate(t)
    speed = np.linalg.norm(v, axis=1)
    rate = np.linalg.norm(w, axis=1)
    truth = speed < 0.005
    slow = (speed > 0.4) & (speed < 1.6)
    slow_straight = slow & (rate < 1e-4)
    slow_turn = slow & (rate > math.radians(2.0))
    assert slow_straight.sum() > 2500 and slow_turn.sum() > 2500

    def score(m):
        tp = np.count_nonzero(m & truth)
        return tp / truth.sum(), tp / m.sum()

    m = still_mask(imu)
    recall, precision = score(m)
    assert recall > 0.85
    assert m[slow_turn].sum() == 0
    # the physics: constant velocity in a straight line is invisible to an IMU
    assert m[slow_straight].mean() > 0.6 and precision < 0.6
    spp = sc.spp
    k = np.searchsorted(spp.t_gps_s, t, side="right") - 1
    g = np.where(k >= 0, np.linalg.norm(spp.v_ea_e[np.maximum(k, 0)], axis=1), np.nan)
    mg = still_mask(imu, gnss_speed_mps=g)
    recall_g, precision_g = score(mg)
    assert recall_g > 0.85 and precision_g > 0.96
    assert mg[slow].sum() == 0
    assert speed[mg].max() < 0.3  # the end of a stop's steady braking, below the gate
    mb = still_mask(with_bounce(imu, speed, 0.5))
    recall_b, precision_b = score(mb)
    assert recall_b > 0.85 and precision_b > 0.98
    assert speed[mb].max() < 0.03  # the first tenths of a second of a smooth start


# --------------------------------------------------------------------------------------------
# real logs (../shared/data)
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def car(shared_data):
    from tightnav.imu.timetag import read_imu_with_timetag
    from tightnav.io.solution import read_rtklib_pos

    d = shared_data / "rtklibexplorer-drive"
    imu, _ = read_imu_with_timetag(
        d / "imu_1934.csv", d / "imu_1934.csv.tag", mounting="BRU", time_offset_s=-0.235
    )
    sol = read_rtklib_pos(d / "gnss_1934_sf.pos")
    # reference speed: the .pos velocities lag the positions by ~0.13 s; 3-epoch median
    ts = sol.t_gps_s - 0.13
    spd = np.linalg.norm(sol.v_eb_e, axis=1)
    med = np.median(np.stack([np.r_[spd[0], spd[:-1]], spd, np.r_[spd[1:], spd[-1]]]), axis=0)
    ref = np.interp(imu.t_gps_s, ts, med, left=np.nan, right=np.nan)
    return imu, ref


@pytest.mark.shared
def test_real_car_stops(car):
    imu, ref_speed = car
    t = imu.t_gps_s
    ok = np.isfinite(ref_speed)
    ref = ok & (ref_speed < 0.05)
    # the stops: 34 s at the start, then 9 s, 3.5 s and 18 s (and a 0.26 s pause before it)
    d = np.diff(np.concatenate([[0], ref.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    runs = [(t[a] - t[0], t[b - 1] - t[0]) for a, b in zip(starts, ends, strict=True)]
    durations = [b - a for a, b in runs]
    assert len(runs) == 5
    np.testing.assert_allclose(durations, [34.23, 9.05, 3.55, 0.26, 17.89], atol=0.05)
    m = still_mask(imu) & ok
    tp = np.count_nonzero(m & ref)
    recall, precision = tp / ref.sum(), tp / m.sum()
    assert recall == pytest.approx(0.80, abs=0.02)
    assert precision > 0.997  # 0.999: 5 samples at the end of the first stop (0.056 m/s)
    assert np.nanmax(ref_speed[m]) < 0.06
    # every stop of at least 3 s is found
    for a, b in runs:
        if b - a >= 3.0:
            sel = (t - t[0] >= a) & (t - t[0] <= b)
            assert m[sel].mean() > 0.3
    # the old fixed-threshold rule finds no rest in the idling start
    assert not (~detect_motion(imu))[t < t[0] + 30.0].any()


@pytest.mark.shared
def test_real_car_margins(car):
    """How near the car's motion comes to the thresholds: crawling (0.1-1.5 m/s) stays 2.5x
    above one of them, a smooth road at 8.6 m/s 1.4x; the still windows sit at 0.34 (median)."""
    imu, ref_speed = car
    s = still_statistics(imu)
    thr = StillOptions().thresholds()
    stats = (s.gyro_mean_radps, s.angle_wander_rad, s.vel_wander_mps, s.f_change_mps2)
    score = np.max(np.stack([x / y for x, y in zip(stats, thr, strict=True)]), axis=0)
    crawl = s.judged & (ref_speed > 0.1) & (ref_speed <= 1.5)
    fast = s.judged & (ref_speed > 1.5)
    still = s.judged & (ref_speed < 0.05)
    assert crawl.sum() > 1000  # 11 s
    assert score[crawl].min() > 2.3
    assert score[fast].min() > 1.3
    assert np.median(score[still]) < 0.4
    # the idle vibration: 2.6 deg/s RMS on one gyro axis, integrated to hundredths of a degree
    w, f = imu.rates()
    idle = imu.t_gps_s < imu.t_gps_s[0] + 10.0
    assert np.degrees(w[idle, 1].std()) > 2.5
    assert np.degrees(np.nanmedian(s.angle_wander_rad[idle])) < 0.05


def _vn310(shared_data):
    from tightnav.imu.io import ImuMapping, read_imu_mapped

    ax = ("X", "Y", "Z")
    m = ImuMapping(
        time="GpsTow [s]",
        week_column="Time::GpsWeek",  # the full week; "GpsWeek" counts within a 1024-week cycle
        time_format="gps_tow",
        header=True,
        delimiter=",",
        gyro=tuple(f"IMU::UncompGyro::{c} [rad/s]" for c in ax),
        accel=tuple(f"IMU::UncompAccel::{c} [m/s^2]" for c in ax),
    )
    imu, _ = read_imu_mapped(shared_data / "vn310-reachm2-static" / "vn310-imu.csv", m)
    return imu


@pytest.mark.shared
def test_real_static_vn310(shared_data):
    imu = _vn310(shared_data)
    assert imu.n == 1638 and imu.t_gps_s[0] == pytest.approx(2268 * 604800 + 385980.7787)
    s = still_statistics(imu)
    # all of it is still, wherever it can be judged ...
    assert s.is_still()[s.judged].all()
    g, th, v, df = StillOptions().thresholds()
    assert np.nanmax(s.gyro_mean_radps) < 0.12 * g  # the uncompensated gyro bias, 0.11 deg/s
    assert np.nanmax(s.vel_wander_mps) < 0.05 * v
    # ... which is 88 %: the first 2 s and the 2 s after a 0.285 s gap at 10.3 s are not judged
    k = np.flatnonzero(imu.dt_s > 0.03)
    assert k.size == 1 and imu.dt_s[k[0]] == pytest.approx(0.285, abs=0.001)
    assert s.judged.mean() == pytest.approx(0.882, abs=0.005)


@pytest.mark.shared
def test_real_hand_placed_xsens_poses(shared_data):
    d = shared_data / "imu-tk-xsens"
    acc = np.loadtxt(d / "xsens_acc.mat")
    gyr = np.loadtxt(d / "xsens_gyro.mat")
    t = acc[:, 0]
    f = (acc[:, 1:] - 32768.0) / 415.0  # imu_tk's example scale (405-425 counts per m/s²)
    w = (gyr[:, 1:] - 32768.0) / 4770.0
    w -= w[t < t[0] + 50.0].mean(axis=0)  # the initial 50 s static
    m = still_mask(ImuData(t, w, f, nominal_dt_s=0.01))
    d_ = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    dur = (np.flatnonzero(d_ == -1) - np.flatnonzero(d_ == 1)) * 0.01
    # 38 rests of at least 1 s (the initial one 50.6 s): imu_tk's example has >= 35 poses
    assert 36 <= np.count_nonzero(dur >= 1.0) <= 40
    assert dur[0] > 48.0


@pytest.mark.shared
def test_real_static_adis16405(shared_data):
    # the first 1000 s of the 2.8 h record; uncalibrated gyro bias 0.65 deg/s in norm
    x = np.loadtxt(
        shared_data / "adis16405" / "adis16405_imu1.csv.gz",
        delimiter=",",
        skiprows=1,
        max_rows=100_000,
    )
    imu = ImuData(x[:, 0], np.radians(x[:, 1:4]), x[:, 4:7] * 9.80665, nominal_dt_s=0.01)
    s = still_statistics(imu)
    assert s.is_still()[s.judged].mean() > 0.999
    assert math.degrees(np.nanmedian(s.gyro_mean_radps)) == pytest.approx(0.65, abs=0.05)
