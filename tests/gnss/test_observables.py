"""The per-epoch GNSS record (the seed's TC record): corrected pseudorange, range rate from
Doppler, satellite states, elevation/azimuth — checked against the Spirent simulator's truth
and against independent formulas."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tightnav.constants import C_MPS, OMEGA_IE_RADPS
from tightnav.errors import ConfigError
from tightnav.gnss.observables import (
    ObservableOptions,
    build_observables,
    correct_epoch,
    light_time_factor,
    line_of_sight,
    range_rate,
)
from tightnav.gnss.rinex.nav import read_nav
from tightnav.gnss.rinex.obs import read_obs

SAMPLE = Path(__file__).resolve().parents[2] / "src" / "tightnav" / "data" / "sample"
ROSE = SAMPLE / "spirent_rose"
SPIRENT_RX_E = np.array([-481819.31349724, 5507219.95375401, 3170373.73538364])


def test_options_are_validated() -> None:
    with pytest.raises(ConfigError, match="systems"):
        ObservableOptions(systems=("X",))
    with pytest.raises(ConfigError, match="iono"):
        ObservableOptions(iono="nequick")
    with pytest.raises(ConfigError, match="mapping"):
        ObservableOptions(tropo_mapping="gmf")


def test_exact_sagnac_matches_linearised_form() -> None:
    """The exact rotation form agrees with the usual first-order correction
    ω(x_s y_r − y_s x_r)/c to well below a millimetre."""
    rng = np.random.default_rng(1)
    r_rx = np.array([-3817681.4, 3562840.0, 3650158.4])
    dirs = rng.normal(size=(50, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    r_sat = r_rx + dirs * 2.2e7
    los = line_of_sight(r_rx, r_sat)
    lin = (
        np.linalg.norm(r_sat - r_rx, axis=1)
        + OMEGA_IE_RADPS * (r_sat[:, 0] * r_rx[1] - r_sat[:, 1] * r_rx[0]) / C_MPS
    )
    assert np.abs(los.range_m - lin).max() < 1e-4
    assert np.allclose(np.linalg.norm(los.u_as_e, axis=1), 1.0)


def test_range_rate_is_the_derivative_of_range() -> None:
    """Groves (8.45) with the light-time factor against a numerical derivative of the range a
    receiver measures: at each reception time t the satellite at its transmit time t − τ(t)
    (τ iterated, Sagnac rotation included), both moving linearly over ±0.5 s."""
    r_sat = np.array([[15483892.8, -426898.7, 21422541.6]])
    r_rx = np.array([4157161.1, 671329.2, 4774767.0])
    v_rx = np.array([-3.9, -0.6, 3.4])
    # a satellite receding fast along the line of sight (2.5 km/s, more than a real one) makes
    # the light-time term ρ̇·(u·v_j)/c large: 2 cm/s here, ≤ 3 mm/s for real satellites
    u0 = (r_sat[0] - r_rx) / np.linalg.norm(r_sat[0] - r_rx)
    v_sat = (2500.0 * u0 + 0.3 * np.array([903.3, 2604.6, -577.6]))[None, :]
    rr = range_rate(line_of_sight(r_rx, r_sat, v_sat), r_rx, v_rx)

    tau0 = float(line_of_sight(r_rx, r_sat).range_m[0]) / C_MPS  # r_sat: transmit at t = 0

    def rho(dt: float) -> float:
        tau = tau0
        for _ in range(8):  # transmit time t − τ: the satellite there, range to the receiver
            los = line_of_sight(r_rx + v_rx * dt, r_sat + v_sat * (dt - tau + tau0))
            tau = float(los.range_m[0]) / C_MPS
        return float(los.range_m[0])

    numeric = (rho(0.5) - rho(-0.5)) / 1.0
    assert rr[0] == pytest.approx(numeric, abs=2e-5)
    # without the factor the derivative is missed by ρ̇·(u·v_j)/c
    los = line_of_sight(r_rx, r_sat, v_sat)
    plain = rr[0] / float(light_time_factor(los)[0])
    assert abs(plain - numeric) > 0.01


def test_record_fields_on_the_sample() -> None:
    """The TC record of one epoch has every field of the seed's list, one entry per
    satellite, with satellite clocks applied in the corrected pseudorange."""
    obs = read_obs(ROSE / "rover.obs")
    nav = read_nav([ROSE / "RINEX_GN_Spirent.23N", ROSE / "RINEX_EN_Spirent.23L"])
    opt = ObservableOptions(systems=("G", "E"), iono="off", tropo="off", elevation_mask_deg=0)
    gobs = build_observables(obs, nav, opt)
    assert gobs.n_epochs == obs.n_epochs == 601
    rec = correct_epoch(gobs, 0, nav, obs.header.approx_position_m, opt)
    assert rec.n == 19
    for name in ("pseudorange_m", "range_rate_mps", "el_rad", "az_rad", "cn0_dbhz"):
        assert getattr(rec, name).shape == (rec.n,)
    assert rec.r_ej_e.shape == rec.v_ej_e.shape == (rec.n, 3)
    assert set(rec.system) == {"G", "E"}
    assert np.all(np.isfinite(rec.range_rate_mps)) and np.all(rec.cn0_dbhz > 40)
    np.testing.assert_allclose(
        rec.pseudorange_m, gobs.pseudorange_raw_m[gobs.rows(0)] + C_MPS * rec.dt_sv_s
    )
    # no atmosphere simulated: corrected pseudorange = geometric range (receiver clock 0)
    los = line_of_sight(obs.header.approx_position_m, rec.r_ej_e)
    assert np.abs(rec.pseudorange_m - los.range_m).max() < 0.05  # approx position of the header
    # masks: a 30° mask removes the low satellites
    high = correct_epoch(
        gobs,
        0,
        nav,
        obs.header.approx_position_m,
        ObservableOptions(systems=("G", "E"), elevation_mask_deg=30.0),
    )
    assert 0 < high.n < rec.n and np.all(high.el_rad >= np.radians(30.0))


@pytest.mark.shared
def test_spirent_record_against_simulator_truth(shared_data: Path, spirent_sat_data) -> None:
    """Iono/tropo-free Spirent static run: corrected pseudorange = range (simulator receiver
    clock is zero) to 1 mm; range rate from Doppler against Groves (8.45) at the true static
    position; elevation and azimuth within 0.005° of the file."""
    d = shared_data / "spirent-static-4h"
    nav = read_nav(sorted(d.glob("Spirent_RINEX_*.23?")))
    obs = read_obs(d / "Iono-none_tropo-none" / "Spirent_RINEX_MO.obs")
    truth = spirent_sat_data("Iono-none_tropo-none")
    opt = ObservableOptions(systems=("G", "J"), iono="off", tropo="off", elevation_mask_deg=0)
    gobs = build_observables(obs, nav, opt)
    n_checked = 0
    worst = dict(pr=0.0, rr=0.0, el=0.0, az=0.0)
    for k in range(gobs.n_epochs):
        rec = correct_epoch(gobs, k, nav, SPIRENT_RX_E, opt)
        t = rec.t_rx_gps_s
        los = line_of_sight(SPIRENT_RX_E, rec.r_ej_e, rec.v_ej_e)
        model_rr = range_rate(los, SPIRENT_RX_E, np.zeros(3))
        for i, sat in enumerate(rec.sat):
            m = np.flatnonzero((truth["sat"] == sat) & (np.abs(truth["t_rx_gps_s"] - t) < 1e-3))
            if m.size != 1:
                continue
            j = m[0]
            n_checked += 1
            worst["pr"] = max(worst["pr"], abs(rec.pseudorange_m[i] - truth["range"][j]))
            worst["rr"] = max(worst["rr"], abs(rec.range_rate_mps[i] - model_rr[i]))
            worst["el"] = max(worst["el"], abs(np.degrees(rec.el_rad[i] - truth["el"][j])))
            daz = np.angle(np.exp(1j * (rec.az_rad[i] - truth["az"][j])))
            worst["az"] = max(worst["az"], abs(np.degrees(daz)))
    print(f"\n[figure] Spirent record vs truth over {n_checked} satellite-epochs: {worst}")
    assert n_checked > 400
    assert worst["pr"] < 1e-3
    # Doppler printed to 1 mHz = 0.2 mm/s; measured 0.7 mm/s with the light-time factor
    # (without it up to ~3 mm/s)
    assert worst["rr"] < 1.5e-3
    assert worst["el"] < 0.005 and worst["az"] < 0.005


def test_broadcast_variance_is_the_ura_of_the_ephemeris_used() -> None:
    obs = read_obs(ROSE / "rover.obs")
    nav = read_nav([ROSE / "RINEX_GN_Spirent.23N", ROSE / "RINEX_EN_Spirent.23L"])
    gobs = build_observables(obs, nav, ObservableOptions(systems=("G", "E")))
    from tightnav.gnss.ephemeris import select_ephemeris

    k = 7
    sl = gobs.rows(k)
    idx = select_ephemeris(nav, list(gobs.sat[sl]), float(gobs.t_tx_gps_s[sl][0]))
    for s, i, var in zip(gobs.sat[sl], idx, gobs.sv_var_m2[sl], strict=True):
        acc = nav.kepler[s[0]].sv_accuracy_m[i]
        assert var == pytest.approx(acc**2)
    assert np.all(gobs.sv_var_m2 > 0)


def test_epoch_ranges_and_row_selection() -> None:
    obs = read_obs(ROSE / "rover.obs")
    nav = read_nav([ROSE / "RINEX_GN_Spirent.23N", ROSE / "RINEX_EN_Spirent.23L"])
    gobs = build_observables(obs, nav, ObservableOptions(systems=("G", "E")))
    part = gobs.epochs(10, 20)
    assert part.n_epochs == 10 and part.epoch_start[0] == 0
    np.testing.assert_array_equal(part.sat[part.rows(3)], gobs.sat[gobs.rows(13)])
    keep = gobs.system == "G"
    keep[gobs.rows(5)] = False  # epoch 5 left empty
    sel = gobs.select_rows(keep)
    assert sel.n_epochs == gobs.n_epochs
    assert sel.rows(5).stop == sel.rows(5).start
    for k in (0, 6, 600):
        np.testing.assert_array_equal(
            sel.sat[sel.rows(k)], gobs.sat[gobs.rows(k)][keep[gobs.rows(k)]]
        )
    np.testing.assert_array_equal(sel.pseudorange_raw_m, gobs.pseudorange_raw_m[keep])


def _with_l2(obs, iono_l1_m: np.ndarray):
    """The sample's GPS observations with an L1 ionospheric delay (per satellite) added and a
    synthetic L2
    code consistent with it and with the broadcast TGD (P2 = P1 + γ·I + (γ − 1)·c·TGD)."""
    from dataclasses import replace

    from tightnav.gnss import ephemeris

    nav = read_nav([ROSE / "RINEX_GN_Spirent.23N", ROSE / "RINEX_EN_Spirent.23L"])
    gamma = (1575.42e6 / 1227.60e6) ** 2
    types = list(obs.header.obs_types["G"])
    v = obs.values["G"].copy()
    p1 = v[:, :, types.index("C1C")]
    tgd = np.zeros_like(p1)
    for j, sat in enumerate(obs.sats["G"]):
        t = obs.t_gps_s - 0.07
        st = ephemeris.satellite_states(nav, np.full(t.shape, sat), t)
        tgd[:, j] = st.tgd_s
    p2 = p1 + gamma * iono_l1_m + (gamma - 1.0) * C_MPS * tgd
    v[:, :, types.index("C1C")] = p1 + iono_l1_m
    values = dict(obs.values)
    values["G"] = np.concatenate([v, p2[:, :, None]], axis=2)
    header = replace(obs.header, obs_types={**obs.header.obs_types, "G": [*types, "C2W"]})
    return replace(obs, header=header, values=values), nav


def test_iono_free_combination_removes_the_ionosphere() -> None:
    """GPS L1 with 3–10 m of ionosphere (different per satellite) and a consistent synthetic
    L2: the iono-free SPP equals
    the iono-free-of-ionosphere single-frequency one (the TGD handled: the combination has the
    clock's own reference), and the single-frequency solution without a model is off."""
    from tightnav.gnss.spp import SppOptions, solve_spp

    obs = read_obs(ROSE / "rover.obs")
    iono = 3.0 + 1.4 * (np.arange(len(obs.sats["G"])) % 6)
    dual, nav = _with_l2(obs, iono)
    ref_opt = ObservableOptions(systems=("G",), iono="off", tropo="off")
    if_opt = ObservableOptions(systems=("G",), iono="iono-free", tropo="off")
    ref = solve_spp(build_observables(obs, nav, ref_opt), nav, SppOptions(observables=ref_opt))
    g_if = build_observables(dual, nav, if_opt)
    assert set(g_if.code2) == {"C2W"}
    np.testing.assert_allclose(g_if.pr_noise_var_factor, 8.87, atol=0.01)
    res = solve_spp(g_if, nav, SppOptions(observables=if_opt))
    ok = ref.valid & res.valid
    assert ok.mean() > 0.95
    # sub-mm: the transmit time is estimated from P1 with its delay (≤ 33 ns, 0.1 mm of orbit)
    assert np.abs(res.r_ea_e[ok] - ref.r_ea_e[ok]).max() < 1e-3
    bad = solve_spp(build_observables(dual, nav, ref_opt), nav, SppOptions(observables=ref_opt))
    assert np.linalg.norm(bad.r_ea_e[ok] - ref.r_ea_e[ok], axis=1).mean() > 5.0


def test_iono_free_on_single_frequency_data_says_what_is_missing() -> None:
    obs = read_obs(ROSE / "rover.obs")
    nav = read_nav([ROSE / "RINEX_GN_Spirent.23N", ROSE / "RINEX_EN_Spirent.23L"])
    gobs = build_observables(obs, nav, ObservableOptions(systems=("G", "E"), iono="iono-free"))
    assert gobs.sat.size == 0
    for s in ("G", "E"):
        key = next(k for k in gobs.skipped if k.startswith(f"{s}: none of the second-frequency"))
        assert gobs.skipped[key] == int(np.isfinite(obs.get(s, "C1C")).sum())


@pytest.mark.shared
@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"exclude_sats": ("G05", "E11", "R99")},
        {"iono": "iono-free", "systems": ("G", "E", "C", "J", "R")},
        {"systems": ("G", "R", "E")},
    ],
)
def test_observables_built_chunk_by_chunk_equal_the_whole_file(
    shared_data: Path, tmp_path: Path, monkeypatch, kw: dict
) -> None:
    """ObservablesBuilder over ObsStream's chunks (a small chunk size forced), joined: the
    arrays, the skipped counts (satellite lists of all chunks) and the carrier-phase columns of
    build_observables on the file read whole; a copy of the file 6 h later follows it (no
    valid ephemeris there). Joined consuming the parts: the same arrays, the parts emptied."""
    from dataclasses import fields

    from tightnav.gnss.observables import GnssOptions, ObservablesBuilder
    from tightnav.gnss.rinex import obs as obs_mod

    d = shared_data / "matrtklib-static"
    text = (d / "rover.obs").read_text()
    eoh = text.index("\n", text.index("END OF HEADER")) + 1
    later = "".join(  # the epochs 6 h later
        ln[:13] + f"{int(ln[13:15]) + 6:2d}" + ln[15:] if ln.startswith(">") else ln
        for ln in text[eoh:].splitlines(keepends=True)
    )
    path = tmp_path / "rover_twice.obs"
    path.write_text(text + later)
    nav = read_nav(d / "base.nav")
    opt = GnssOptions(**kw)
    whole = build_observables(read_obs(path), nav, opt)
    assert whole.skipped  # something was skipped
    with monkeypatch.context() as m:
        m.setattr(obs_mod, "STREAM_CHUNK_BYTES", 150_000)
        builder = ObservablesBuilder(nav, opt)
        with obs_mod.ObsStream(path) as stream:
            assert stream.chunked
            parts = [builder.add(c) for c in stream]
    assert len(parts) > 5
    kept = builder.join(parts)
    joined = builder.join(parts, consume=True)  # the parts' columns taken as they are joined
    assert all(p.sat is None and p.r_ej_e is None for p in parts)
    for f in fields(whole):
        if isinstance(getattr(kept, f.name), np.ndarray):
            np.testing.assert_array_equal(getattr(joined, f.name), getattr(kept, f.name))
    assert joined.skipped == whole.skipped and list(joined.skipped) == list(whole.skipped)
    # GLONASS orbits are integrated with equal RK4 steps over the rows of one call, their
    # number set by the row farthest from its ephemeris time: a chunk's steps differ from
    # the whole file's, the states by far less than a millimetre
    glo = whole.system == "R"
    for f in fields(whole):
        a, b = getattr(joined, f.name), getattr(whole, f.name)
        if f.name in ("r_ej_e", "v_ej_e"):
            np.testing.assert_array_equal(a[~glo], b[~glo], err_msg=f.name)
            tol = 1e-3 if f.name == "r_ej_e" else 1e-6
            np.testing.assert_allclose(a[glo], b[glo], rtol=0, atol=tol, err_msg=f.name)
        elif isinstance(b, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            assert a == b, f.name
