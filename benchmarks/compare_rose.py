"""The seed's comparison table on the Spirent "rose" with a simulated IMU: one ``tightnav
compare`` of every variant (SPP, DGNSS, RTK, LC and TC, LC and TC on RTK).

Usage (from the repository root)::

    PYTHONPATH=src .venv/bin/python benchmarks/compare_rose.py [--out DIR] [--variants a,b,…]
        [--code-sd-m 0.5] [--phase-sd-m 0.003] [--doppler-sd-mps 0.05] [--seed 7]

What it does (../shared/data/spirent-rose; the script says so and stops when it is absent):

1. an industrial-MEMS IMU at 100 Hz simulated from the rover's 10 Hz PVA truth
   (``tightnav simulate`` with ``[trajectory] pva_file``; the truth is the antenna, so the
   lever arm is zero);
2. copies of the rover and base RINEX files (``iono-none_tropo-none``: no atmosphere, no
   noise) with white noise added to every pseudorange (``--code-sd-m``), carrier phase
   (``--phase-sd-m``, as a distance) and Doppler (``--doppler-sd-mps``, as a range rate), the
   same sigma at every elevation, drawn from one seeded generator;
3. a run configuration (mode tc, ``[gnss] differential = "phase"`` against the base at its
   header position, which is exact in these simulator files) and ``tightnav compare`` on it
   with the variants asked (default: every variant :data:`tightnav.pipeline.VARIANTS` has),
   against the exact truth.

Prints the command's table; asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

ROSE = REPO.parent / "shared" / "data" / "spirent-rose"
OBS_KINDS = {"C": "code", "L": "phase", "D": "doppler"}


def noisy_copy(src: Path, dst: Path, sd: dict[str, float], rng: np.random.Generator) -> None:
    """``src`` written to ``dst`` with white noise of ``sd`` (m, m, m/s per C/L/D type)."""
    from tightnav.constants import C_MPS, F_L1_HZ
    from tightnav.gnss.observables import code_frequency_hz
    from tightnav.gnss.rinex.obs import read_obs
    from tightnav.gnss.rinex.obs_writer import write_obs_data

    obs = read_obs(src)
    for s, vals in obs.values.items():
        for j, code in enumerate(obs.header.obs_types[s]):
            kind = OBS_KINDS.get(code[0])
            if kind is None:
                continue
            f = code_frequency_hz(np.array([s]), np.array([code]), np.array([F_L1_HZ]))[0]
            scale = 1.0 if kind == "code" else f / C_MPS  # phase in cycles, Doppler in Hz
            noise = sd[kind] * scale * rng.standard_normal(vals.shape[:2])
            vals[:, :, j] += noise  # NaN stays NaN
    write_obs_data(dst, obs)


def main() -> int:
    from tightnav.cli import main as tightnav
    from tightnav.pipeline import VARIANTS

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/tightnav_compare_rose"))
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--code-sd-m", type=float, default=0.5)
    ap.add_argument("--phase-sd-m", type=float, default=0.003)
    ap.add_argument("--doppler-sd-mps", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args()
    if not ROSE.is_dir():
        print(f"{ROSE} is absent: nothing to compare")
        return 0
    out = a.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "sim.toml").write_text(
        f'seed = {a.seed}\n[trajectory]\npva_file = "{ROSE / "Rover-dynamic_PVA_Spirent.csv"}"\n'
        '[imu]\npreset = "industrial-mems"\nrate_hz = 100.0\n[output]\ntruth_rate_hz = 10.0\n'
    )
    if not (out / "sim" / "imu.csv").exists():
        code = tightnav(["simulate", str(out / "sim.toml"), "--out", str(out / "sim")])
        if code:
            return code
    rng = np.random.default_rng(a.seed)
    sd = {"code": a.code_sd_m, "phase": a.phase_sd_m, "doppler": a.doppler_sd_mps}
    folder = ROSE / "iono-none_tropo-none"
    for name in ("Rover-dynamic_MO_Spirent.obs", "Base-static_MO_Spirent.obs"):
        noisy_copy(folder / name, out / name, sd, rng)
    cfg = out / "run.toml"
    cfg.write_text(
        f"""[gnss]
obs = "Rover-dynamic_MO_Spirent.obs"
base_obs = "Base-static_MO_Spirent.obs"
base_position_ecef_m = [4157177.0658, 671230.4766, 4774767.0311]
differential = "phase"
nav = ["{ROSE / "RINEX_GN_Spirent.23N"}", "{ROSE / "RINEX_EN_Spirent.23L"}"]
systems = ["G", "E"]
iono = "off"
tropo = "off"
elevation_mask_deg = 10.0

[imu]
file = "sim/imu.csv"
lever_arm_m = [0.0, 0.0, 0.0]
gyro_arw_deg_sqrt_h = 0.15
accel_vrw_mps_sqrt_h = 0.04
gyro_bias_instability_deg_h = 3.0
accel_bias_instability_mg = 0.02
gyro_bias_sd_deg_h = 100.0
accel_bias_sd_mg = 5.0

[init]
alignment = "moving"

[filter]
mode = "tc"
method = "kf"
pseudorange_sd_m = {max(a.code_sd_m, 0.1)}
range_rate_sd_mps = {max(a.doppler_sd_mps, 0.01)}
elevation_weighting = "equal"

[output]
file = "out/sol.csv"
rate_hz = 1.0
truth = "{ROSE / "Rover-dynamic_PVA_Spirent.csv"}"
"""
    )
    return tightnav(["compare", str(cfg), "--variants", a.variants])


if __name__ == "__main__":
    sys.exit(main())
