"""TC-DGNSS and TC-RTK (fusion.models.differential) on the Spirent "rose" rover and its static
base 2 km away (../shared/data/spirent-rose, GPS + Galileo, no atmosphere), against the exact
truth Rover-dynamic_PVA_Spirent.csv.

Both receivers get white noise: 3 mm on the carrier phase, 0.3–3 m on the pseudoranges (a
sigma drawn per measurement) and 0.05 m/s on the Doppler range rates; the IMU is simulated
from the 10 Hz truth (industrial MEMS preset with all its errors, 100 Hz). Asserted: the fix
rate, horizontal/vertical RMS of the fixed epochs at the mm-to-cm level (and not worse than
the GNSS-only RTK of :mod:`tightnav.fusion.rtk` on the same data), no fixed epoch more than
10 cm off, the errors against the reported sigmas as ``tightnav evaluate`` checks them, the
INS bridging 30 s outages with an immediate re-fix, and unflagged cycle slips found by the
INS-aided test. The shipped sample is run through ``tightnav run`` in tests/test_cli.py.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

from tightnav.evaluate import position_errors
from tightnav.fusion.engine import initial_state_from_spp, run_tc_differential
from tightnav.fusion.recorder import STATUS_RTK_FIX
from tightnav.fusion.rtk import run_rtk
from tightnav.gnss.differential import base_residuals, to_epochs
from tightnav.gnss.observables import build_observables, needed_codes
from tightnav.gnss.rinex.nav import read_nav
from tightnav.gnss.rinex.obs import read_obs
from tightnav.gnss.spp import SppOptions, solve_spp
from tightnav.imu.errors import filter_psds, preset
from tightnav.io.results import solution_from_rtk
from tightnav.io.solution import read_truth
from tightnav.options import Options
from tightnav.sim.imu import simulate_imu
from tightnav.sim.trajectory import trajectory_from_file

pytestmark = [pytest.mark.shared, pytest.mark.slow]

BASE_ECEF = np.array((4157177.06580187, 671230.476590636, 4774767.03105544))
#: the code sigma of both filters: the RMS of the added noise (0.3–3 m uniform) per receiver
GNSS = Options().with_(
    {"gnss.systems": ("G", "E"), "gnss.iono": "off", "gnss.tropo": "off", "rtk.code_sd_m": 1.8}
)
LAM_OF = 299_792_458.0


@dataclass
class Rose:
    nav: object
    rover: object
    base: object
    truth: object
    traj: object
    imu: object
    cfg: Options


def _noisy(path, nav, rng):  # noqa: ANN001, ANN202
    g = build_observables(
        read_obs(path, keep_codes=needed_codes(GNSS.gnss, phase=True)), nav, GNSS.gnss
    )
    n = g.sat.size
    lam = LAM_OF / g.freq_hz
    g.pseudorange_raw_m = g.pseudorange_raw_m + rng.uniform(0.3, 3.0, n) * rng.standard_normal(n)
    g.phase_cyc = g.phase_cyc + 0.003 / lam * rng.standard_normal(n)
    g.doppler_hz = g.doppler_hz + 0.05 / lam * rng.standard_normal(n)
    return g


@pytest.fixture(scope="module")
def rose(shared_data) -> Rose:
    d = shared_data / "spirent-rose"
    nav = read_nav([d / "RINEX_GN_Spirent.23N", d / "RINEX_EN_Spirent.23L"])
    rng = np.random.default_rng(11)
    rover = _noisy(d / "iono-none_tropo-none" / "Rover-dynamic_MO_Spirent.obs", nav, rng)
    base = _noisy(d / "iono-none_tropo-none" / "Base-static_MO_Spirent.obs", nav, rng)
    traj = trajectory_from_file(d / "Rover-dynamic_PVA_Spirent.csv")
    model = preset("industrial-mems")
    imu = simulate_imu(traj, model, seed=1, rate_hz=100.0)
    psd = filter_psds(model)
    cfg = GNSS.with_({"filter.mode": "tc", "gnss.differential": "phase"}).with_(
        gyro_noise_psd_rad2ps=float(psd["gyro_noise_psd_rad2ps"][0]),
        accel_noise_psd_m2ps3=float(psd["accel_noise_psd_m2ps3"][0]),
        gyro_bias_psd_rad2ps3=float(psd["gyro_bias_psd_rad2ps3"][0]),
        accel_bias_psd_m2ps5=float(psd["accel_bias_psd_m2ps5"][0]),
        init_gyro_bias_sd_radps=2 * np.radians(np.abs(model.gyro_bias_deg_h).max() / 3600.0),
        init_accel_bias_sd_mps2=2 * np.abs(model.accel_bias_mg).max() * 9.80665e-3,
        init_att_sd_rad=(np.radians(2.0), np.radians(2.0), np.radians(5.0)),
    )
    return Rose(nav, rover, base, read_truth(d / "Rover-dynamic_PVA_Spirent.csv"), traj, imu, cfg)


def _base_on_rover(r: Rose, rover, opt: Options):  # noqa: ANN001, ANN202
    ro = opt.rtk
    grid = base_residuals(r.base, r.nav, BASE_ECEF, opt.gnss, ro.doppler_slip_cyc, ro.max_gap_s)
    return to_epochs(grid, rover.t_rx_gps_s, ro.max_age_s)


def _tc(r: Rose, cfg: Options, rover=None):  # noqa: ANN001, ANN202
    rover = r.rover if rover is None else rover
    be, age = _base_on_rover(r, rover, cfg)
    spp = solve_spp(rover, r.nav, SppOptions(observables=cfg.gnss, weighting="equal"))
    init = initial_state_from_spp(rover, r.nav, r.imu, cfg.with_(alignment="moving"), spp=spp)
    sol, rep = run_tc_differential([rover], r.nav, [be], age, r.imu, cfg, spp, init=init)
    return sol, rep


def _hv(e: np.ndarray) -> tuple[float, float]:
    return float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))), float(
        np.sqrt(np.mean(e[:, 2] ** 2))
    )


def test_tc_rtk_fixes_at_mm_level_consistently_and_beats_gnss_only_rtk(rose: Rose) -> None:
    sol, rep = _tc(rose, rose.cfg)
    s = sol.to_solution()
    fixed = np.asarray(s.mode) == "rtk-fix"
    tab = position_errors(s, rose.truth)
    tab_fix = position_errors(s.subset(fixed), rose.truth)
    h, v = _hv(tab_fix.e_enu_m)
    wrong = int((np.linalg.norm(tab_fix.e_enu_m, axis=1) > 0.10).sum())
    # the GNSS-only RTK on the same noisy data
    gopt = GNSS.with_({"filter.mode": "rtk"})
    be, age = _base_on_rover(rose, rose.rover, gopt)
    g = solution_from_rtk(run_rtk(rose.rover, rose.nav, be, age, BASE_ECEF, gopt))
    g_fixed = np.asarray(g.mode) == "rtk-fix"
    gh, gv = _hv(position_errors(g.subset(g_fixed), rose.truth).e_enu_m)
    print(
        f"\n[figure] noisy rose TC-RTK: {fixed.sum()} of {rep.epochs} updated epochs fixed, "
        f"first fix after {rep.t_first_fix - rep.t_first:.0f} s, fixed hRMS {h * 1e3:.1f} mm "
        f"vRMS {v * 1e3:.1f} mm, wrong fixes {wrong}; all rows: inside 2DRMS "
        f"{tab.share_in_2drms:.1%}, NEES {tab.nees_position:.2f}; GNSS-only RTK: "
        f"{g_fixed.sum()} of {len(g)} fixed, fixed hRMS {gh * 1e3:.1f} mm vRMS {gv * 1e3:.1f} mm"
    )
    assert fixed.sum() >= 0.98 * rep.epochs and rep.epochs >= 590
    assert wrong == 0
    assert h < 0.01 and v < 0.015
    assert h <= 1.2 * gh and v <= 1.2 * gv
    # the reported sigmas: a consistent filter has 95–98 % inside 2DRMS and a NEES near 3
    assert 0.9 <= tab.share_in_2drms <= 1.0 and 1.0 < tab.nees_position < 6.0
    assert not rep.slips  # a clean record: no false slip


def test_tc_dgnss_is_sub_metre_and_its_rows_are_dgps(rose: Rose) -> None:
    sol, rep = _tc(rose, rose.cfg.with_({"gnss.differential": "code"}))
    s = sol.to_solution()
    dg = np.asarray(s.mode) == "dgps"
    h, v = _hv(position_errors(s.subset(dg), rose.truth).e_enu_m)
    gopt = GNSS.with_({"filter.mode": "dgps"})
    be, age = _base_on_rover(rose, rose.rover, gopt)
    g = solution_from_rtk(run_rtk(rose.rover, rose.nav, be, age, BASE_ECEF, gopt))
    gh, gv = _hv(position_errors(g, rose.truth).e_enu_m)
    print(
        f"\n[figure] noisy rose TC-DGNSS: {dg.sum()} dgps rows, hRMS {h:.3f} m vRMS {v:.3f} m; "
        f"GNSS-only DGNSS {len(g)} rows, hRMS {gh:.3f} m vRMS {gv:.3f} m"
    )
    assert dg.sum() >= 590 and rep.fixed == 0 and h < gh and v < gv


def test_outages_are_bridged_by_the_ins_and_refixed_at_once(rose: Rose) -> None:
    cfg = rose.cfg.with_(
        {"gnss.outage_s": 30.0, "gnss.outage_every_s": 200.0, "gnss.outage_first_s": 100.0,
         "rtk.fix_and_hold": True}
    )  # fmt: skip
    sol, _ = _tc(rose, cfg)
    t, st = sol.t_gps_s, sol.status
    e = position_errors(sol.to_solution(), rose.truth).e_enu_m
    mask = cfg.gnss.outage_mask(rose.rover.t_rx_gps_s)
    tags = rose.rover.t_rx_gps_s
    ends = tags[1:][mask[:-1] & ~mask[1:]]
    assert ends.size == 3
    fixed = st == STATUS_RTK_FIX
    for te in ends:
        during = (t > te - 31.0) & (t < te - 0.5)
        assert np.all(st[during] == "ins") and during.sum() >= 29
        refix = t[(t >= te - 1e-6) & fixed][0] - te
        worst = float(np.abs(e[during]).max())
        first = float(np.linalg.norm(e[np.argmax(t >= te - 1e-6)]))
        print(
            f"\n[figure] outage of 30 s ending at +{te - tags[0]:.0f} s: INS-only error up to "
            f"{worst:.2f} m; re-fixed {refix:.1f} s after it, error then {first * 1e3:.1f} mm"
        )
        assert refix <= 2.0 and first < 0.02
    assert int((np.linalg.norm(e[fixed], axis=1) > 0.10).sum()) == 0


def test_unflagged_slips_are_found_by_the_ins_aided_test(rose: Rose) -> None:
    g = rose.rover
    ep = np.repeat(np.arange(g.n_epochs), np.diff(g.epoch_start))
    t_row = g.t_rx_gps_s[ep] - g.t_rx_gps_s[0]
    slipped = g.phase_cyc.copy()
    slipped += 1.0 * ((g.sat == "G05") & (t_row >= 200.0))  # one cycle: below the Doppler test
    slipped += -3.0 * ((g.sat == "E05") & (t_row >= 400.0))
    rover = replace(g, phase_cyc=slipped)
    sol, rep = _tc(rose, rose.cfg.with_({"rtk.doppler_slip_cyc": 0.0}), rover=rover)
    e = position_errors(sol.to_solution(), rose.truth).e_enu_m
    fixed = sol.status == STATUS_RTK_FIX
    wrong = int((np.linalg.norm(e[fixed], axis=1) > 0.10).sum())
    print(f"\n[figure] injected slips G05 +1, E05 −3 cycles: detected {rep.slips_by}, {rep.slips}; "
          f"{fixed.sum()} fixed, wrong fixes {wrong}")  # fmt: skip
    assert rep.slips_by.get("ins", 0) >= 2 and {"G05", "E05"} <= set(rep.slips)
    assert wrong == 0 and fixed.sum() >= 0.98 * rep.epochs
    off, rep_off = _tc(
        rose, rose.cfg.with_({"rtk.doppler_slip_cyc": 0.0, "rtk.ins_slip_gate": 0.0}), rover
    )
    e_off = position_errors(off.to_solution(), rose.truth).e_enu_m
    f_off = off.status == STATUS_RTK_FIX
    worst = np.abs(e_off[f_off]).max() * 1e3
    print(f"[figure] the same without the INS-aided test: slips {rep_off.slips_by}, "
          f"{f_off.sum()} fixed, worst fixed error {worst:.0f} mm")  # fmt: skip
    assert not rep_off.slips_by  # no other detector sees these slips


@pytest.mark.parametrize("min_lock", [1, 3])
def test_a_gap_longer_than_max_gap_restarts_the_ambiguities(rose: Rose, min_lock: int) -> None:
    """70 s outages (beyond ``rtk.max_gap_s`` = 60 s): every ambiguity starts again from the
    code after each; the re-fix takes at most a few epochs and no fix is wrong, whether an
    ambiguity may take part in a fix from its first epoch (``rtk.ar_min_lock_epochs = 1``, the
    default) or from its third (an earlier version fixed 3 m off with 1, from a single epoch
    right after a gap)."""
    cfg = rose.cfg.with_(
        {"gnss.outage_s": 70.0, "gnss.outage_every_s": 300.0, "gnss.outage_first_s": 100.0,
         "rtk.ar_min_lock_epochs": min_lock}
    )  # fmt: skip
    sol, rep = _tc(rose, cfg)
    e = position_errors(sol.to_solution(), rose.truth).e_enu_m
    fixed = sol.status == STATUS_RTK_FIX
    mask = cfg.gnss.outage_mask(rose.rover.t_rx_gps_s)
    ends = rose.rover.t_rx_gps_s[1:][mask[:-1] & ~mask[1:]]
    refix = [float(sol.t_gps_s[(sol.t_gps_s >= te - 1e-6) & fixed][0] - te) for te in ends]
    wrong = int((np.linalg.norm(e[fixed], axis=1) > 0.10).sum())
    print(f"\n[figure] 70 s outages, ar_min_lock_epochs {min_lock}: {rep.restarts} restarts, "
          f"re-fixed after {refix} s, wrong fixes {wrong}")  # fmt: skip
    assert rep.restarts == 2 and len(refix) == 2 and max(refix) <= 5.0 and wrong == 0


@pytest.mark.parametrize(("mode", "hold"), [("tc", False), ("tc", True), ("lc", False)])
def test_tc_rtk_on_the_real_septentrio_pair_with_a_static_imu(
    shared_data, tmp_path, mode: str, hold: bool
) -> None:
    """Real GNSS: the MatRTKLIB Septentrio rover and base 1 m apart (../shared/data/
    matrtklib-static, L1 G+E+C+J, mask 15°), with an industrial-MEMS IMU simulated at rest at
    ``rover_position.txt`` for 330 s (the GNSS covers 300 of them), levelled statically with the
    heading unknown and ZUPT on, through ``tightnav run`` (mode tc, differential phase). The
    fixed rows sit within millimetres of the surveyed point (GNSS-only RTK there: median
    1.1 mm; RTKLIB 1.0 mm) inside their reported 2DRMS. The 20 s of IMU after the last GNSS
    epoch: with fix-and-hold the INS carries the fixed position on (mm); without it, the float
    filter's own state is what coasts (about 10 cm off: the continuous-AR float solution).
    The same files with ``mode = "lc"``: the RTK fixes as the LC measurements (rows ``lc``)."""
    from tightnav.config import load_config
    from tightnav.frames import C_e_enu, geodetic_to_ecef
    from tightnav.pipeline import run
    from tightnav.sim.imu import simulate_from_config

    d = shared_data / "matrtklib-static"
    lat, lon, h = (float(v) for v in (d / "rover_position.txt").read_text().split())
    base = ", ".join((d / "base_position.txt").read_text().split())
    sim = {
        "seed": 5,
        "trajectory": {
            "rate_hz": 10.0,
            "segments": [{"type": "static", "duration_s": 330.0}],
            "start": {"lat_deg": lat, "lon_deg": lon, "height_m": h, "heading_deg": 30.0,
                      "gps_week": 2320, "gps_tow_s": 116390.0},  # 10 s before the first epoch
        },
        "imu": {"preset": "industrial-mems", "rate_hz": 100.0},
    }  # fmt: skip
    simulate_from_config(sim, tmp_path / "sim")
    (tmp_path / "run.toml").write_text(
        f'[gnss]\nobs = "{d / "rover.obs"}"\nbase_obs = "{d / "base.obs"}"\n'
        f'base_position_llh = [{base}]\nnav = ["{d / "base.nav"}"]\ndifferential = "phase"\n'
        'systems = ["G", "E", "C", "J"]\nelevation_mask_deg = 15.0\n'
        '[imu]\nfile = "sim/imu.csv"\ngyro_arw_deg_sqrt_h = 0.15\naccel_vrw_mps_sqrt_h = 0.04\n'
        "gyro_bias_instability_deg_h = 3.0\naccel_bias_instability_mg = 0.02\n"
        "gyro_bias_sd_deg_h = 100.0\naccel_bias_sd_mg = 5.0\n"
        f'[init]\nalignment = "static"\n[rtk]\nfix_and_hold = {str(hold).lower()}\n'
        f'[filter]\nmode = "{mode}"\n[zupt]\nenabled = true\n[output]\nfile = "sol.csv"\n'
    )
    res = run(load_config(tmp_path / "run.toml"), command="test")
    s = res.solution
    m = np.asarray(s.mode)
    L, lam = np.radians(lat), np.radians(lon)
    r0 = np.asarray(geodetic_to_ecef(L, lam, h)).reshape(3)
    figures = []
    for kind in ("rtk-fix" if mode == "tc" else "lc", "ins"):
        e = (s.r_eb_e[m == kind] - r0) @ C_e_enu(L, lam).T
        sd = s.sd_enu_m[m == kind]
        dh = np.hypot(e[:, 0], e[:, 1])
        inside = float(np.mean(dh <= 2.0 * np.hypot(sd[:, 0], sd[:, 1])))
        figures.append((int((m == kind).sum()), float(np.median(dh)), float(dh.max()), inside))
    (n_fix, med, worst, inside), (n_ins, med_ins, worst_ins, _) = figures
    print(
        f"\n[figure] real Septentrio pair, {mode.upper()}-RTK with a static simulated IMU "
        f"(hold {hold}): "
        f"{n_fix} of 300 epochs fixed, horizontal from rover_position.txt median "
        f"{med * 1e3:.2f} mm max {worst * 1e3:.2f} mm, inside 2DRMS {inside:.1%}; {n_ins} INS rows "
        f"after the GNSS: median {med_ins * 1e3:.1f} mm"
    )
    assert n_fix == 300 and med < 3e-3 and worst < 1e-2 and inside >= 0.95
    assert n_ins == 20
    if hold or mode == "lc":
        assert worst_ins < 0.02
