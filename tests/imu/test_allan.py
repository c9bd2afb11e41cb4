"""Allan variance: estimator vs allantools, EDF/CI, noise fit on simulated and published data."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tightnav.imu.allan import (
    AXES,
    AllanResult,
    allan_analysis,
    averaging_factors,
    equivalent_dof,
    fit_noise_model,
    format_table,
    overlapping_adev,
    plot,
    run_allan,
)
from tightnav.imu.data import ImuData

DEG = math.pi / 180.0


def flicker_noise(rng: np.random.Generator, n: int, rate_hz: float, h_m1: float) -> np.ndarray:
    """Flicker (1/f) rate noise with one-sided PSD h_m1/f, by FFT shaping of white noise.

    Generated over twice the length (lowest frequency 1/(2T)) and cut to n samples.
    """
    n2 = 2 * n
    f = np.fft.rfftfreq(n2, 1.0 / rate_hz)
    psd = np.zeros_like(f)
    psd[1:] = h_m1 / f[1:]
    # E|Y_k|² = S(f_k)·n2·rate/2 gives a one-sided periodogram of expectation S (numpy's irfft
    # carries the 1/n2)
    spec = np.sqrt(psd * n2 * rate_hz / 4.0) * (
        rng.normal(size=f.size) + 1j * rng.normal(size=f.size)
    )
    spec[-1] = spec[-1].real * math.sqrt(2.0)
    return np.fft.irfft(spec, n=n2)[:n]


def simulate(seed: int, n: int, rate_hz: float, *, arw=0.0, bias_inst=0.0, rrw=0.0) -> np.ndarray:
    """White rate noise (N, unit/√s), flicker with B = sqrt(π·h₋₁), rate random walk (K)."""
    rng = np.random.default_rng(seed)
    y = arw * math.sqrt(rate_hz) * rng.normal(size=n)
    if rrw:
        y += np.cumsum(rrw / math.sqrt(rate_hz) * rng.normal(size=n))
    if bias_inst:
        y += flicker_noise(rng, n, rate_hz, bias_inst**2 / math.pi)
    return y


# --------------------------------------------------------------------------------------------
# estimator
# --------------------------------------------------------------------------------------------


def test_oadev_equals_allantools():
    allantools = pytest.importorskip("allantools")
    rng = np.random.default_rng(7)
    n, rate = 60_000, 200.0
    y = np.column_stack(
        [
            0.02 + 1e-3 * rng.normal(size=n),  # white, with a bias
            -9.8 + np.cumsum(1e-5 * rng.normal(size=n)) + 1e-3 * rng.normal(size=n),
            flicker_noise(rng, n, rate, 1e-6),
        ]
    )
    cur = overlapping_adev(y, rate)
    user_taus = [0.005, 0.0123, 0.1, 0.77, 3.0, 29.9, 140.0]
    cur2 = overlapping_adev(y[:, 0], rate, taus=user_taus)
    assert cur2.adev.shape == cur2.tau_s.shape == (len(user_taus),)
    for j in range(3):
        tau, ad, _, nn = allantools.oadev(y[:, j], rate=rate, data_type="freq", taus=cur.tau_s)
        np.testing.assert_allclose(tau, cur.tau_s, rtol=1e-15)
        np.testing.assert_allclose(cur.adev[:, j], ad, rtol=1e-9, atol=0)
        np.testing.assert_array_equal(cur.n_terms, nn)
    tau, ad, _, _ = allantools.oadev(y[:, 0], rate=rate, data_type="freq", taus=user_taus)
    np.testing.assert_allclose(cur2.tau_s, tau, rtol=1e-15)
    np.testing.assert_allclose(cur2.adev, ad, rtol=1e-9, atol=0)


def test_white_noise_adev_exact_expectation():
    # discrete white noise of sd s: AVAR(m) = s²/m exactly in expectation; 4e5 samples → <1 %
    rng = np.random.default_rng(1)
    s, rate = 0.3, 50.0
    y = s * rng.normal(size=400_000)
    cur = overlapping_adev(y, rate, taus=[0.02, 0.2, 2.0])
    np.testing.assert_allclose(cur.adev, s / np.sqrt(cur.m), rtol=0.01)


def test_default_tau_grid():
    m = averaging_factors(1_000_000)
    assert m[0] == 1 and m[-1] == 100_000
    assert np.all(np.diff(m) > 0)
    assert 100 <= m.size <= 105
    r = m[1:] / m[:-1]
    assert r[-20:].std() < 0.01 * r[-20:].mean()  # log-spaced at the long end
    assert np.array_equal(averaging_factors(500), np.arange(1, 51))  # fewer integers than 100
    cur = overlapping_adev(np.random.default_rng(0).normal(size=20_000), 100.0)
    np.testing.assert_allclose(cur.tau_s, cur.m / 100.0)
    assert cur.tau_s[-1] == pytest.approx(20.0)  # a tenth of the 200 s record
    tau, adev, edf, lo, hi = cur  # iterable as the five arrays
    assert np.all(lo < adev) and np.all(adev < hi) and np.all(edf >= 1)


def test_edf_matches_allantools_simple():
    allantools = pytest.importorskip("allantools")
    n = 10_000  # rate samples → 10_001 phase points
    for alpha in (2, 1, 0, -1, -2):
        for m in (1, 2, 7, 100, 1000, 4000):
            ref = allantools.edf_simple(n + 1, m, alpha)
            assert equivalent_dof(n, m, alpha) == pytest.approx(max(ref, 1.0), rel=1e-12)
    with pytest.raises(ValueError):
        equivalent_dof(n, 3, 5)
    # a noise type per τ, for 1-D and 2-D input
    y = np.random.default_rng(2).normal(size=(n, 2))
    alphas = np.array([2, 0, -1, -2])
    c1 = overlapping_adev(y[:, 0], 1.0, taus=[1, 10, 100, 1000], alpha=alphas)
    c2 = overlapping_adev(y, 1.0, taus=[1, 10, 100, 1000], alpha=alphas)
    ref = [equivalent_dof(n, m, a) for m, a in zip(c1.m, alphas, strict=True)]
    np.testing.assert_allclose(c1.edf, ref, rtol=1e-15)
    np.testing.assert_allclose(c2.edf, np.column_stack([ref, ref]), rtol=1e-15)


def test_confidence_interval_quantiles_and_coverage():
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(5)
    n, reps, s = 4000, 600, 1.0
    y = s * rng.normal(size=(n, reps))
    cur = overlapping_adev(y, 1.0, taus=[5.0, 50.0, 400.0])
    edf = cur.edf[:, 0]
    lo_ref = cur.adev[:, 0] * np.sqrt(edf / stats.chi2.ppf(0.5 + 0.682689492137 / 2, edf))
    hi_ref = cur.adev[:, 0] * np.sqrt(edf / stats.chi2.ppf(0.5 - 0.682689492137 / 2, edf))
    np.testing.assert_allclose(cur.ci_low[:, 0], lo_ref, rtol=1e-10)
    np.testing.assert_allclose(cur.ci_high[:, 0], hi_ref, rtol=1e-10)
    truth = s / np.sqrt(cur.m)[:, None]  # discrete white noise
    covered = ((cur.ci_low <= truth) & (truth <= cur.ci_high)).mean(axis=1)
    # 1σ intervals from the white-FM EDF cover the truth about 68 % of the time
    assert np.all(np.abs(covered - 0.683) < 0.07), covered


def test_bad_input():
    with pytest.raises(ValueError, match="NaN"):
        overlapping_adev(np.array([1.0, np.nan, 2.0, 3.0]), 1.0)
    with pytest.raises(ValueError, match="rate_hz"):
        overlapping_adev(np.ones(10), 0.0)
    with pytest.raises(ValueError, match="averaging time"):
        overlapping_adev(np.ones(10), 1.0, taus=[100.0])
    with pytest.raises(ValueError, match=r"\(N, 6\)"):
        allan_analysis(np.ones((100, 4)), 10.0)
    with pytest.raises(ValueError, match="rate_hz"):
        allan_analysis(np.ones((100, 6)))


# --------------------------------------------------------------------------------------------
# noise model fit
# --------------------------------------------------------------------------------------------


def test_fit_exact_model_curve():
    # the fit reproduces the coefficients of a noise-free model curve
    q, n, b, k, r = 2e-6, 3e-4, 2e-5, 4e-7, 3e-9
    tau = np.geomspace(0.005, 2e4, 120)
    avar = (
        3 * q**2 / tau**2
        + n**2 / tau
        + 2 * math.log(2) / math.pi * b**2
        + k**2 * tau / 3
        + r**2 * tau**2 / 2
    )
    fit = fit_noise_model(tau, np.sqrt(avar), edf=np.full(tau.size, 50.0))
    np.testing.assert_allclose([fit.q, fit.n, fit.b, fit.k, fit.r], [q, n, b, k, r], rtol=1e-7)
    assert fit.rms_rel_residual < 1e-10
    # terms not allowed stay 0, the others absorb the curve
    fit3 = fit_noise_model(tau, np.sqrt(avar), terms="NBK")
    assert fit3.q == 0 and fit3.r == 0 and fit3.n > 0


def test_sim_white_and_rate_random_walk():
    # 1e6 samples at 10 Hz (27.8 h): N = 1e-3 rad/√s, K = 5.5e-4 rad/s/√s (crossover τ ≈ 10 s)
    arw, rrw, rate = 1e-3, 5.5e-4, 10.0
    y = simulate(3, 1_000_000, rate, arw=arw, rrw=rrw)
    fit = allan_analysis((np.column_stack([y, y, y]), None), rate).axes["gyro_x"].fit
    print(f"N {fit.n / arw - 1:+.4f}  K {fit.k / rrw - 1:+.4f}")
    assert fit.n == pytest.approx(arw, rel=0.10)
    assert fit.k == pytest.approx(rrw, rel=0.10)


def test_sim_white_and_flicker_bias_instability():
    # 1e6 samples at 10 Hz: N = 1e-3 rad/√s, flicker h₋₁ = B²/π with B = 1.5e-3 rad/s
    # (flat ADEV 0.664·B = N at τ ≈ 1 s)
    arw, bi, rate = 1e-3, 1.5e-3, 10.0
    y = simulate(11, 1_000_000, rate, arw=arw, bias_inst=bi)
    res = allan_analysis((None, np.column_stack([y, y, y])), rate)
    fit = res.axes["accel_x"].fit
    print(f"N {fit.n / arw - 1:+.4f}  B {fit.b / bi - 1:+.4f}")
    assert fit.n == pytest.approx(arw, rel=0.10)
    assert fit.b == pytest.approx(bi, rel=0.10)
    # little spurious RRW: its AVAR at T/10 = 1e4 s below 25 % of the flicker AVAR
    assert fit.k**2 * 1e4 / 3 < 0.25 * (2 * math.log(2) / math.pi) * bi**2


def test_sim_arw_bias_instability_and_rrw_together():
    # 2e6 samples at 10 Hz (55.6 h): white → flicker at τ ≈ 1 s, flicker → RRW at τ ≈ 300 s.
    # Over seeds 100…119: N and B always within 2 %, K within 10 % for 17 of 20 (RMS 5.5 %): the
    # RRW region has few degrees of freedom; the two-term simulations above are tighter (≤ 3.6 %).
    arw, bi, rrw, rate = 1e-3, 1.5e-3, 1e-4, 10.0
    y = simulate(2, 2_000_000, rate, arw=arw, bias_inst=bi, rrw=rrw)
    res = allan_analysis((np.column_stack([y, y, y]), None), rate)
    ax = res.axes["gyro_x"]
    fit = ax.fit
    print(f"N {fit.n / arw - 1:+.4f}  B {fit.b / bi - 1:+.4f}  K {fit.k / rrw - 1:+.4f}")
    assert fit.n == pytest.approx(arw, rel=0.10)
    assert fit.b == pytest.approx(bi, rel=0.10)
    assert fit.k == pytest.approx(rrw, rel=0.10)
    tau = ax.curve.tau_s
    true = np.sqrt(arw**2 / tau + 2 * math.log(2) / math.pi * bi**2 + rrw**2 * tau / 3)
    assert np.max(np.abs(fit.model_adev(tau) / true - 1)) < 0.06
    # the CIs use the noise type of the dominant term: flicker in the middle, RRW at the end
    assert ax.fit.dominant_alpha(np.array([0.01, 30.0, 2e4])).tolist() == [0, -1, -2]


def test_white_noise_no_spurious_terms():
    # 2000 s of white gyro noise at 100 Hz, ARW 0.5 °/√h, 5 seeds × 3 axes. Before the term test
    # the fit kept a spurious K, B or R of more than 10 % of the true AVAR somewhere on the
    # fitted τ range on 48 of 120 axes (seeds 1000…1039; K up to 19 °/h/√h); with it, 2 of 120
    # (both a small B), none with K or R.
    rate, n = 100.0, 200_000
    arw = 0.5 * DEG / 60.0  # rad/√s
    spurious = 0
    for seed in range(5):
        w = arw * math.sqrt(rate) * np.random.default_rng(1000 + seed).normal(size=(n, 3))
        res = allan_analysis((w, None), rate)
        for ax in res.sensor_axes("gyro"):
            fit, tau = ax.fit, ax.curve.tau_s
            assert fit.n == pytest.approx(arw, rel=0.10)
            assert fit.k == 0 and fit.r == 0
            share = fit.term_avar(tau)[:, [0, 2]].max(axis=0) / (arw**2 / tau).min()
            spurious += int(np.any(share > 0.1))
            d = ax.to_dict()
            assert d["rrw_deg_h_sqrt_h"] == 0 and d["rrw_deg_h_sqrt_h_ci"] is None
            lo, hi = d["arw_deg_sqrt_h_ci"]
            assert lo < d["arw_deg_sqrt_h"] < hi  # 1σ interval
            assert abs(d["arw_deg_sqrt_h"] - 0.5) < 3.5 * d["arw_deg_sqrt_h_sd"]
            assert "N" in d["terms_identified"] and d["term_test"]["p_values"]["N"] < 1e-6
    assert spurious <= 1
    text = format_table(res)
    assert "bias_corr_time_s = 300 s" in text
    cfg = res.filter_config()
    assert cfg["bias_corr_time_s"] == 300.0
    assert json.loads(res.to_json())["bias_corr_time_s"] == 300.0


def test_term_ci_and_gm_psd():
    # three-term simulation: the identified terms' CIs cover the truth; the GM PSD is 2B²/T
    arw, bi, rate = 1e-3, 1.5e-3, 10.0
    y = simulate(11, 1_000_000, rate, arw=arw, bias_inst=bi)
    res = allan_analysis((np.column_stack([y, y, y]), None), rate, bias_corr_time_s=600.0)
    fit = res.axes["gyro_x"].fit
    assert set(fit.identified) >= {"N", "B"} and fit.k == 0
    for j, truth in ((1, arw), (2, bi)):
        assert fit.ci_low[j] < truth * 1.02 and truth * 0.98 < fit.ci_high[j]
        assert 0 < fit.sd[j] < 0.05 * truth
    cfg = res.filter_config()
    b_si = cfg["gyro_bias_instability_deg_h"] * DEG / 3600
    assert cfg["gyro_bias_gm_psd_rad2ps3"] == pytest.approx(2 * b_si**2 / 600.0, rel=1e-12)
    assert "T = bias_corr_time_s = 600 s" in format_table(res)


def test_run_config_block_pastes_into_a_run_config(tmp_path: Path):
    """The printed ``[imu]`` block is valid run-config TOML whose PSDs are the fit's: white
    noise N², bias states 2B²/T with the stated T."""
    from tightnav.config import load_config

    rate, n = 100.0, 400_000
    rng = np.random.default_rng(8)
    w = (0.3 * DEG / 60.0) * math.sqrt(rate) * rng.normal(size=(n, 3))
    f = (0.05 / 60.0) * math.sqrt(rate) * rng.normal(size=(n, 3)) + [0.0, 0.0, -9.81]
    res = allan_analysis((w, f), rate, bias_corr_time_s=120.0)
    block = res.run_config_toml()
    assert block in format_table(res)
    for name in ("obs.rnx", "nav.rnx", "imu.csv"):
        (tmp_path / name).write_text("x\n")
    toml = f'[gnss]\nobs = "obs.rnx"\nnav = ["nav.rnx"]\n{block}file = "imu.csv"\n'
    (tmp_path / "run.toml").write_text(toml)
    imu = load_config(tmp_path / "run.toml").imu
    cfg = res.filter_config()
    assert imu.gyro_noise_psd_rad2ps == pytest.approx(cfg["gyro_noise_psd_rad2ps"], rel=1e-5)
    assert imu.accel_noise_psd_m2ps3 == pytest.approx(cfg["accel_noise_psd_m2ps3"], rel=1e-5)
    assert imu.gyro_bias_psd_rad2ps3 == pytest.approx(cfg["gyro_bias_gm_psd_rad2ps3"], rel=1e-5)
    assert imu.accel_bias_psd_m2ps5 == pytest.approx(cfg["accel_bias_gm_psd_m2ps5"], rel=1e-5)


def test_units_and_filter_config(tmp_path: Path):
    # a record whose gyro has N = 0.5 °/√h exactly and whose accel has N = 0.1 m/s/√h
    rate, n = 100.0, 400_000
    rng = np.random.default_rng(4)
    arw_g = 0.5 * DEG / 60.0  # rad/√s
    vrw_a = 0.1 / 60.0  # m/s/√s
    w = arw_g * math.sqrt(rate) * rng.normal(size=(n, 3))
    f = vrw_a * math.sqrt(rate) * rng.normal(size=(n, 3)) + [0.0, 0.0, -9.8]
    imu = ImuData(1e9 + np.arange(1, n + 1) / rate, w, f)
    # white noise only: N is a 1-parameter fit (2 % covers the 5 % model-error floor's loss of
    # efficiency on 4e5 samples)
    res = allan_analysis(imu, terms="N")
    assert res.rate_hz == pytest.approx(rate)
    assert res.meta["n_irregular_intervals"] == 0
    for name in AXES:
        d = res.axes[name].to_dict()
        if name.startswith("gyro"):
            assert d["arw_deg_sqrt_h"] == pytest.approx(0.5, rel=0.02)
            assert d["arw_rad_sqrt_s"] == pytest.approx(arw_g, rel=0.02)
            assert d["noise_psd_rad2ps"] == pytest.approx(d["arw_rad_sqrt_s"] ** 2, rel=1e-12)
            assert d["bias_instability_deg_h"] == 0.0
        else:
            assert d["vrw_mps_sqrt_h"] == pytest.approx(0.1, rel=0.02)
            assert d["noise_psd_m2ps3"] == pytest.approx((d["vrw_mps_sqrt_h"] / 60) ** 2, rel=1e-12)
    cfg = res.filter_config()
    assert cfg["gyro_arw_deg_sqrt_h"] == pytest.approx(0.5, rel=0.02)
    assert cfg["accel_vrw_mps_sqrt_h"] == pytest.approx(0.1, rel=0.02)
    assert cfg["gyro_noise_psd_rad2ps"] == pytest.approx(
        (cfg["gyro_arw_deg_sqrt_h"] * DEG / 60) ** 2, rel=1e-12
    )
    # datasheet conversions of the other terms (fixed coefficients)
    ax = res.axes["gyro_x"]
    from dataclasses import replace

    one = replace(
        ax, fit=replace(ax.fit, q=DEG / 3600, b=DEG / 3600, k=DEG / 3600 / 60, r=DEG / 3600**2)
    )
    ds = one.datasheet()
    assert ds["quantization_arcsec"] == pytest.approx(1.0)
    assert ds["bias_instability_deg_h"] == pytest.approx(1.0)
    assert ds["rrw_deg_h_sqrt_h"] == pytest.approx(1.0)
    assert ds["rate_ramp_deg_h2"] == pytest.approx(1.0)
    axa = res.axes["accel_x"]
    onea = replace(axa, fit=replace(axa.fit, b=9.80665e-3, k=1 / 60))
    assert onea.datasheet()["bias_instability_mg"] == pytest.approx(1.0)
    assert onea.datasheet()["rrw_mps2_sqrt_h"] == pytest.approx(1.0)


def test_run_allan_outputs(tmp_path: Path):
    rate, n = 50.0, 200_000
    y = np.column_stack([simulate(s, n, rate, arw=2e-4, bias_inst=1e-4) for s in range(6)])
    imu = ImuData(np.arange(n) / rate, y[:, :3], y[:, 3:] + [0, 0, -9.8])
    imu.t_gps_s[1000:] += 0.5  # one gap: counted and warned about
    out_json, out_png = tmp_path / "allan.json", tmp_path / "allan.png"
    has_mpl = True
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        has_mpl = False
    text = run_allan(imu, json_path=out_json, plot_path=out_png if has_mpl else None)
    print(text)
    for row in ("Quantization", "Random Walk", "Bias Instability", "Rate Random Walk", "Rate Ramp"):
        assert sum(ln.startswith(row + " ") for ln in text.splitlines()) == 2  # gyro, accel
    assert "1 sample intervals differ" in text
    d = json.loads(out_json.read_text())
    assert set(d["axes"]) == set(AXES)
    for key in (
        "arw_deg_sqrt_h",
        "bias_instability_deg_h",
        "rrw_deg_h_sqrt_h",
        "quantization_arcsec",
    ):
        assert key in d["axes"]["gyro_y"]
    for key in ("vrw_mps_sqrt_h", "bias_instability_mg", "rrw_mps2_sqrt_h", "rate_ramp_mps3"):
        assert key in d["axes"]["accel_z"]
    for key in (
        "gyro_arw_deg_sqrt_h",
        "accel_vrw_mps_sqrt_h",
        "gyro_bias_instability_deg_h",
        "accel_bias_instability_mg",
    ):
        assert key in d["filter_config"]
    assert len(d["curves"]["tau_s"]) == len(d["curves"]["gyro_x_adev_radps"]) >= 90
    # table values are the fitted ones
    res = allan_analysis(imu)
    gx = res.axes["gyro_x"].datasheet()["arw_deg_sqrt_h"]
    assert d["axes"]["gyro_x"]["arw_deg_sqrt_h"] == pytest.approx(gx, rel=1e-12)
    assert f"{gx:.4g}" in format_table(res).splitlines()[3]
    assert gx == pytest.approx(2e-4 / DEG * 60, rel=0.1)
    if has_mpl:
        assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_png(tmp_path: Path):
    pytest.importorskip("matplotlib")
    rng = np.random.default_rng(0)
    res = allan_analysis((1e-3 * rng.normal(size=(20_000, 3)), None), 100.0)
    assert isinstance(res, AllanResult)
    p = plot(res, tmp_path / "g.png")
    assert p.stat().st_size > 10_000 and p.read_bytes()[:4] == b"\x89PNG"


# --------------------------------------------------------------------------------------------
# real data
# --------------------------------------------------------------------------------------------


@pytest.mark.shared
def test_adis16405_against_datasheet(shared_data: Path):
    path = shared_data / "adis16405" / "adis16405_imu1.csv.gz"
    if not path.exists():
        pytest.skip("adis16405 data absent")
    d = np.loadtxt(path, delimiter=",", skiprows=1)
    rate = 1.0 / np.median(np.diff(d[:, 0]))
    assert rate == pytest.approx(100.0, rel=1e-6) and d.shape[0] == 1_000_000
    res = allan_analysis((d[:, 1:4] * DEG, d[:, 4:7] * 9.80665), rate)
    print()
    print(format_table(res))
    g = [res.axes[f"gyro_{c}"].to_dict() for c in "xyz"]
    a = [res.axes[f"accel_{c}"].to_dict() for c in "xyz"]
    print("datasheet: ARW 2.0 °/√h, bias stability 25 °/h, VRW 0.2 m/s/√h, bias stability 0.2 mg")
    print("ADEV minimum °/h:", [round(x["adev_min_deg_h"], 2) for x in g])
    print("ADEV minimum mg:", [round(x["adev_min_mg"], 3) for x in a])
    for x in g:
        assert 1.0 < x["arw_deg_sqrt_h"] < 4.0
        assert 12.5 < x["bias_instability_deg_h"] < 50.0
    for x in a:
        assert 0.1 < x["vrw_mps_sqrt_h"] < 0.4
        # datasheet 0.2 mg; accel_x's measured ADEV floor is 0.292 mg = 0.664·0.44 mg, which the
        # fit reads as B once no rate random walk is kept (K not significant at 1 % there)
        assert 0.1 < x["bias_instability_mg"] < 0.5
        assert x["bias_instability_mg"] * 0.664 < 1.1 * x["adev_min_mg"]
    for x in g + a:
        print({k: x[k] for k in ("terms_identified", "terms_dropped")}, x["term_test"]["p_values"])


def _read_imu_utils_yaml(path: Path) -> dict[tuple[str, str, str], float]:
    """{(sensor "Gyr"/"Acc", axis "x"/"y"/"z"/"avg", key "gyr_n"…): value} of an imu_utils yaml."""
    out: dict[tuple[str, str, str], float] = {}
    sensor = axis = None
    for line in path.read_text().splitlines():
        s = line.strip()
        if s in ("Gyr:", "Acc:"):
            sensor = s[:-1]
        elif s.endswith("-axis:"):
            axis = s[: -len("-axis:")]
        elif sensor and axis and ":" in s and not s.startswith("unit"):
            key, val = (p.strip() for p in s.split(":", 1))
            out[(sensor, axis, key)] = float(val)
    return out


def _imu_utils_acc_points(tau: np.ndarray, adev: np.ndarray) -> np.ndarray:
    """imu_utils' accelerometer point filter: below τ = 1 s a point that is a new running maximum
    of the AVAR is dropped (FitAllanAcc::checkData)."""
    keep, top = [], 0.0
    for i, (t, v) in enumerate(zip(tau, adev**2, strict=True)):
        if t < 1.0 and top < v:
            top = v
            continue
        keep.append(i)
    return np.array(keep)


@pytest.mark.shared
def test_imu_utils_published_figures(shared_data: Path):
    """imu_utils' yaml 'white noise' n = model ADEV at τ = 1 s and 'random walk' w = minimum of the
    model ADEV over its τ grid (gyro curves in °/h, converted with 57.3 °/rad; accel in m/s²).

    (1) Fitting imu_utils' own fitted curves (data_*_sim_*) reproduces every yaml figure to 1e-6,
        except BMI160's n, which that (later) imu_utils version multiplied by sqrt(rate): n·√(1/τ₀).
    (2) On the measured curves, our fit with imu_utils' criterion (log residuals, unweighted, the
        same accel point filter) reaches a lower or equal loss on every axis; where the losses are
        equal the published figures are reproduced to 1 %, elsewhere imu_utils' Ceres run stopped
        in a local minimum (different figures, by up to ~30 %).
    """
    folder = shared_data / "imu-utils-allan" / "data"
    yamls = sorted(folder.glob("*_imu_param.yaml"))
    if not yamls:
        pytest.skip("imu-utils-allan data absent")
    rows = []
    n_same = 0
    for ypath in yamls:
        dev = ypath.name.removesuffix("_imu_param.yaml")
        ref = _read_imu_utils_yaml(ypath)
        for s, sensor, key in (("gyr", "Gyr", "gyr"), ("acc", "Acc", "acc")):
            tau = np.loadtxt(folder / f"data_{dev}_{s}_t.txt")
            conv = 1.0 / (57.3 * 3600.0) if s == "gyr" else 1.0
            for ax in "xyz":
                n_ref, w_ref = ref[(sensor, ax, f"{key}_n")], ref[(sensor, ax, f"{key}_w")]
                sim = np.loadtxt(folder / f"data_{dev}_sim_{s}_{ax}.txt")
                fs = fit_noise_model(tau, sim)
                n_sim = math.sqrt(fs.model_avar(1.0)) * conv
                w_sim = float(fs.model_adev(tau).min()) * conv
                if dev == "BMI160":
                    n_sim *= math.sqrt(1.0 / tau[0])
                assert n_sim == pytest.approx(n_ref, rel=1e-6), (dev, s, ax)
                assert w_sim == pytest.approx(w_ref, rel=1e-6), (dev, s, ax)
                meas = np.loadtxt(folder / f"data_{dev}_{s}_{ax}.txt")
                k = _imu_utils_acc_points(tau, meas) if s == "acc" else np.arange(tau.size)
                f = fit_noise_model(tau[k], meas[k], model_error=0.0, loss="log")
                loss_ours = float(np.sum(np.log(f.model_avar(tau[k]) / meas[k] ** 2) ** 2))
                loss_theirs = float(np.sum(np.log(sim[k] ** 2 / meas[k] ** 2) ** 2))
                assert loss_ours <= loss_theirs * (1 + 1e-6), (dev, s, ax)
                n_ours = math.sqrt(f.model_avar(1.0)) * conv
                w_ours = float(f.model_adev(tau).min()) * conv
                if dev == "BMI160":
                    n_ours *= math.sqrt(1.0 / tau[0])
                if loss_ours > 0.99 * loss_theirs:  # the same minimum
                    n_same += 1
                    assert n_ours == pytest.approx(n_ref, rel=0.01), (dev, s, ax)
                    assert w_ours == pytest.approx(w_ref, rel=0.01), (dev, s, ax)
                # our default (statistically weighted) fit: pure white-noise coefficient N
                fd = fit_noise_model(tau, meas)
                n_default = fd.n * conv * (math.sqrt(1.0 / tau[0]) if dev == "BMI160" else 1.0)
                rows.append(
                    (dev, s, ax, n_ref, n_ours / n_ref - 1, w_ours / w_ref - 1, loss_ours,
                     loss_theirs, n_default / n_ref - 1)
                )  # fmt: skip
    print("\ndev    s   ax  n_yaml      dn_log   dw_log  loss_ours loss_iu  dN_default")
    for r in rows:
        print(
            f"{r[0]:6s} {r[1]} {r[2]}  {r[3]:.4e} {r[4]:+.3f}   {r[5]:+.3f}  "
            f"{r[6]:8.3f} {r[7]:8.3f}  {r[8]:+.3f}"
        )
    print(f"same minimum as imu_utils on {n_same} of {len(rows)} axes")
    assert len(rows) == 36 and n_same >= 5
    # typical agreement of the white-noise figure with the same criterion
    assert np.median(np.abs([r[4] for r in rows])) < 0.05


def test_run_allan_from_file_and_increments(tmp_path: Path):
    from tightnav.imu.io import write_imu_csv

    rate, n = 100.0, 100_000
    y = np.column_stack([simulate(s, n, rate, arw=3e-4, rrw=1e-5) for s in range(6)])
    imu = ImuData(1.4e9 + np.arange(1, n + 1) / rate, y[:, :3], y[:, 3:] + [0, 0, -9.8])
    path = tmp_path / "imu.csv"
    write_imu_csv(path, imu)
    out_json = tmp_path / "a.json"
    text = run_allan(path, json_path=out_json)
    assert "100000 IMU samples" in text and "Rate Random Walk" in text
    d = json.loads(out_json.read_text())
    ref = allan_analysis(imu)
    inc = allan_analysis(imu.as_increments())  # increments give the same rates, same result
    for name in AXES:
        assert d["axes"][name]["fit_rms_rel_residual"] == pytest.approx(
            ref.axes[name].fit.rms_rel_residual, rel=1e-9
        )
        np.testing.assert_allclose(inc.axes[name].curve.adev, ref.axes[name].curve.adev, rtol=1e-12)
    assert d["rate_hz"] == pytest.approx(rate, rel=1e-9)
    # an explicit rate overrides the time tags (and the intervals then count as irregular)
    assert allan_analysis(imu, 50.0).meta["n_irregular_intervals"] == n - 1
