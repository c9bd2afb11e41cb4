"""Speed of the compiled strapdown loop: IMU samples per second on one core (after warm-up).

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/bench_mechanization.py [N]``. Prints figures only
(no assertions); the goal of the issue is >= 1,000,000 samples/s.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from tightnav.earth import OMEGA_IE_E, gravity_ecef
from tightnav.frames import C_e_n, geodetic_to_ecef
from tightnav.imu.data import ImuData
from tightnav.ins.mechanization import Strapdown, run_ins
from tightnav.rotation import euler321_to_dcm


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2_000_000
    dt = 0.01
    L, lam, h = np.radians(45.0), np.radians(10.0), 100.0
    r0 = geodetic_to_ecef(L, lam, h)
    C0 = C_e_n(L, lam).T @ euler321_to_dcm(0.1, -0.2, 1.0)
    rng = np.random.default_rng(0)
    w = C0.T @ OMEGA_IE_E + rng.normal(0.0, 0.01, (n, 3))
    f = -C0.T @ gravity_ecef(r0) + rng.normal(0.0, 0.1, (n, 3))
    t = dt * np.arange(1, n + 1)
    imu = ImuData(t, dtheta_rad=w * dt, dvel_mps=f * dt)
    a, u = imu.increments()
    d = imu.dt_s

    # warm-up (compilation or cache load)
    t_c = time.perf_counter()
    run_ins(imu.slice(slice(0, 10)), r0, np.zeros(3), C0, 0.0)
    print(f"warm-up (compile / cache load): {time.perf_counter() - t_c:.2f} s")

    def best(fn, reps=3):
        times = []
        for _ in range(reps):
            t1 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t1)
        return min(times)

    for cs in (False, True):
        for precise in (False, True):
            sd = Strapdown(r0, np.zeros(3), C0, 0.0, coning_sculling=cs, precise=precise)
            tb = best(lambda sd=sd: sd.propagate_block(a, u, d))
            tr = best(
                lambda cs=cs, pr=precise: run_ins(imu, r0, np.zeros(3), C0, 0.0, cs, None, pr)
            )
            print(
                f"coning_sculling={cs!s:5} precise={precise!s:5}: "
                f"propagate_block {n / tb / 1e6:6.2f} M samples/s, "
                f"run_ins (stores every state) {n / tr / 1e6:6.2f} M samples/s"
            )


if __name__ == "__main__":
    main()
