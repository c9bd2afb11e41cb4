"""The error-state filter's steps around a layout that changes between epochs (per-item blocks
such as carrier-phase ambiguities): identity transition and no process noise for those blocks,
the navigation part propagated exactly as without them, cross-covariances carried, and a
navigation reset that drops them."""

from __future__ import annotations

import numpy as np

from tightnav.cli import SAMPLE_DIR
from tightnav.fusion.filter import ErrorStateFilter
from tightnav.fusion.initial import InitialState
from tightnav.fusion.layout import StateLayout
from tightnav.fusion.models.base import StateChange
from tightnav.imu.errors import preset
from tightnav.options import Options
from tightnav.sim.imu import simulate_imu
from tightnav.sim.trajectory import trajectory_from_file


def _filter() -> tuple[ErrorStateFilter, float]:
    traj = trajectory_from_file(SAMPLE_DIR / "Rover-dynamic_PVA_Spirent.csv")
    imu = simulate_imu(traj, preset("tactical"), seed=2, rate_hz=100.0)
    t0 = float(imu.t_gps_s[0]) + 10.0
    r, v, _, C, _ = traj.evaluate(np.array([t0]))
    init = InitialState(t_gps_s=t0, r_eb_e=r[0], v_eb_e=v[0], C_b_e=C[0])
    return ErrorStateFilter(Options(), StateLayout(clock=False), init, imu), t0


def test_blocks_added_between_epochs_have_no_dynamics_and_leave_the_rest_unchanged() -> None:
    ref, t0 = _filter()
    flt, _ = _filter()
    lay = flt.layout
    new = lay.with_blocks(add=[("AMB_G05_1C", 1), ("AMB_E11_1C", 1)])
    x, P = lay.transfer(flt.x, flt.P, new, {"AMB_G05_1C": 4.0, "AMB_E11_1C": 9.0})
    x[new.index("AMB_G05_1C")] = 12.0
    P[new.index("AMB_G05_1C"), lay["POS"]] = P[lay["POS"], new.index("AMB_G05_1C")] = 0.5
    flt.apply_state_change(StateChange(new, x, P))
    assert flt.n == flt.layout.n == lay.n + 2 and flt.Phi.shape == (flt.n, flt.n)
    P_before = flt.P.copy()
    for f in (flt, ref):
        assert f.predict_to(t0 + 1.0)
    n = lay.n
    # the navigation and IMU-error part propagates as without the blocks
    np.testing.assert_allclose(flt.P[:n, :n], ref.P, rtol=1e-12, atol=1e-15)
    # identity transition, no process noise: the blocks' own (co)variances stay, the value too
    a, b = new.index("AMB_G05_1C"), new.index("AMB_E11_1C")
    np.testing.assert_array_equal(flt.P[a:, a:], P_before[a:, a:])
    assert flt.x[a] == 12.0 and flt.P[b, b] == 9.0
    # the cross-covariance with the position follows the navigation errors (Φ row of POS)
    assert np.allclose(flt.P[lay["POS"], a], 0.5) and np.abs(flt.P[lay["VEL"], a]).max() < 0.1
    # a navigation reset (the integrity monitor's, with the covariance of the start) drops them
    P0 = ref.P.copy()
    flt.reset_navigation(ref.sd.r_eb_e, ref.sd.v_eb_e, P0, None, 0.1)
    assert flt.layout.n == n and not flt.layout.extra_blocks and flt.P.shape == (n, n)
    assert flt.predict_to(t0 + 2.0)


def test_extra_blocks_are_the_removable_ones() -> None:
    lay = StateLayout(clock=False).with_blocks(add=[("AMB_G05_1C", 1)])
    assert lay.extra_blocks == ("AMB_G05_1C",)
    assert StateLayout(clock=False, ins=False, extra=[("POS", 3)]).extra_blocks == ("POS",)
