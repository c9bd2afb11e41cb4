"""The compiled per-epoch corrections (tightnav.gnss.epoch_kernels) against the NumPy
functions they compile: line_of_sight, elevation_azimuth_from_los, atmospheric_delays."""

from __future__ import annotations

import numpy as np
import pytest

from tightnav.constants import C_MPS, F_B1I_HZ, F_L1_HZ, F_L5_HZ
from tightnav.frames import geodetic_to_ecef
from tightnav.gnss import epoch_kernels as ek
from tightnav.gnss.corrections import day_of_year
from tightnav.gnss.observables import (
    atmospheric_delays,
    elevation_azimuth_from_los,
    line_of_sight,
)
from tightnav.gnss.rinex.nav import NavData
from tightnav.options import GnssOptions

GPSA = np.array([1.1176e-08, 7.4506e-09, -5.9605e-08, -5.9605e-08])
GPSB = np.array([9.0112e04, 0.0, -1.9661e05, -6.5536e04])
BDSA = np.array([1.4901e-08, 2.2352e-07, -1.7881e-06, 2.6822e-06])
BDSB = np.array([1.2698e05, -3.2768e05, 1.9661e05, 6.5536e05])


def _sky(rng: np.random.Generator, r_rx: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """``m`` satellites at GNSS orbit radius around (and some below the horizon of) r_rx."""
    d = rng.standard_normal((m, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    up = r_rx / np.linalg.norm(r_rx)
    d[: m // 2] += 1.2 * up  # most above the horizon
    d /= np.linalg.norm(d, axis=1)[:, None]
    r_ej = r_rx + d * rng.uniform(2.0e7, 2.6e7, (m, 1))
    v_ej = rng.standard_normal((m, 3)) * 3000.0
    return r_ej, v_ej


@pytest.mark.parametrize("tropo", ["niell", "cosz", "none"])
@pytest.mark.parametrize("iono", ["klobuchar", "off", "iono-free"])
def test_correct_epoch_kernel_matches_numpy(iono: str, tropo: str) -> None:
    """Receivers north and south, at sea level, on a mountain, in the air and far from the
    Earth; GPS, Galileo (L1 and E5a) and BeiDou satellites, with and without the BeiDou and the
    GPS coefficients: every output within 1e-12 of the NumPy functions (scaled by the size of
    the quantity: the same operations, in the same order, on the same libm)."""
    rng = np.random.default_rng(7)
    t0 = 1_357_221_600.0  # 2023-01-08 10:00 GPS
    opt = GnssOptions(
        iono=iono,
        tropo="off" if tropo == "none" else "saastamoinen",
        tropo_mapping="niell" if tropo == "none" else tropo,
    )
    n_checked = 0
    for lat, h in ((48.7, 300.0), (-33.9, 20.0), (5.0, 4500.0), (70.0, -150.0),
                   (45.0, 12_000.0), (10.0, 2.0e5)):  # fmt: skip
        for iono_coef in ({"GPSA": GPSA, "GPSB": GPSB, "BDSA": BDSA, "BDSB": BDSB},
                          {"GPSA": GPSA, "GPSB": GPSB}, {}):  # fmt: skip
            r_rx = np.asarray(geodetic_to_ecef(np.radians(lat), np.radians(9.1), h))
            m = 14
            r_ej, v_ej = _sky(rng, r_rx, m)
            system = np.array(list("GGGGEEEECCCCGE"))
            freq = np.where(system == "C", F_B1I_HZ, F_L1_HZ)
            freq[-1] = F_L5_HZ
            pr_raw = rng.uniform(2.0e7, 2.6e7, m)
            dt_sv = rng.normal(0.0, 1e-4, m)
            dop = rng.normal(0.0, 3000.0, m)
            ddt = rng.normal(0.0, 1e-11, m)
            t = t0 + rng.uniform(0.0, 86400.0 * 200)
            nav = NavData(iono={k: v.copy() for k, v in iono_coef.items()})

            los = line_of_sight(r_rx, r_ej, v_ej)
            el, az, L, lam, hh = elevation_azimuth_from_los(r_rx, los.u_as_e)
            i_np, t_np = atmospheric_delays(nav, system, freq, t, L, lam, hh, el, az, opt)
            pr_np = pr_raw + C_MPS * dt_sv - i_np - t_np
            rr_np = -dop * C_MPS / freq + C_MPS * ddt

            mode_t = {"niell": ek.TROPO_NIELL, "cosz": ek.TROPO_COSZ, "none": ek.TROPO_NONE}
            got = ek.correct_epoch_nb(
                r_rx, r_ej, v_ej, pr_raw, dt_sv, dop, freq, ddt, system == "C", t,
                ek.IONO_KLOBUCHAR if iono == "klobuchar" else ek.IONO_NONE,
                iono_coef.get("GPSA", np.zeros(0)), iono_coef.get("GPSB", np.zeros(0)),
                iono_coef.get("BDSA", np.zeros(0)), iono_coef.get("BDSB", np.zeros(0)),
                mode_t[tropo], day_of_year(t), ek.NIELL_TABLES,
            )  # fmt: skip
            for g, w, scale in zip(
                got,
                (el, az, i_np, t_np, pr_np, rr_np),
                (1.0, 1.0, 1.0, 1.0, 2.6e7, 1e3),
                strict=True,
            ):
                assert np.max(np.abs(g - w)) <= 1e-12 * scale, (lat, h, sorted(iono_coef))
            n_checked += int((got[2] > 0).sum() + (got[3] > 0).sum())
            rng_nb, u_nb, r_rot, v_rot = ek.los_nb(r_rx, r_ej, v_ej)
            np.testing.assert_allclose(rng_nb, los.range_m, rtol=1e-15)
            np.testing.assert_allclose(u_nb, los.u_as_e, rtol=0, atol=1e-15)
            np.testing.assert_allclose(r_rot, los.r_ej_rx_e, rtol=1e-15)
            np.testing.assert_allclose(v_rot, los.v_ej_rx_e, rtol=1e-13, atol=1e-9)
    if iono == "klobuchar" or tropo != "none":
        assert n_checked > 50  # delays were computed, not only zeros compared
