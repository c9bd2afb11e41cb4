"""Zero-velocity (ZUPT) and zero-angular-rate (ZARU) updates while the IMU is still.

On a grid of ``zupt.rate_hz`` the model asks a still detector about the IMU window of
``zupt.window_s`` ending there (:class:`tightnav.ins.still.StillDetector`: IMU data only, no
state); when still and the filter's own speed is at most ``zupt.max_speed_mps`` (an IMU
cannot tell a constant velocity from rest), the rows are

- ``zupt`` (m/s, 3 rows): the IMU velocity is zero, ``z = 0 − v̂_eb^e``, ``H[VEL] = −I``,
  ``R = σ_v² I`` (``velocity_sd_mps``);
- ``zaru`` (rad/s, 3 rows, with ``zaru = true``): the body turns with the Earth only; the
  mean corrected gyro rate over the samples since the previous ZUPT epoch (non-overlapping
  windows, so that repeated updates carry independent noise) against the Earth rate in body
  axes, ``z = Ĉ_e^b ω_ie^e − ω̂̄``, ``H[BG] = −I`` (``ω̂ = ω + x_bg``; with gyro scale-factor
  states also ``H[SG] = −diag(ω̂̄)``), ``R = (σ_floor² + s²/N) I`` per axis with ``s`` the
  samples' standard deviation (vibration of an idling engine is not mistaken for bias).

The rows are robustly weighted like any other (a detector false alarm in slow motion is a large
innovation).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ...earth import OMEGA_IE_E
from ...imu.buffer import ImuBuffer
from ...options import Options
from ..layout import StateLayout
from .base import GridEpochs, MeasurementSet, NavSnapshot, register_kind

__all__ = ["KIND_ZARU", "KIND_ZUPT", "ZuptModel"]

KIND_ZUPT = register_kind("zupt", "m/s")
KIND_ZARU = register_kind("zaru", "rad/s")


class ZuptModel(GridEpochs):
    """ZUPT/ZARU on a grid of ``zupt.rate_hz`` from ``t0_gps_s`` (module docstring).

    ``imu``: the filter's IMU buffer (the detector reads its samples); ``still``: the still
    detector, ``still(t_end) -> bool`` for the window ending at ``t_end`` (GPS s).
    """

    name = "zupt"
    status = "zupt"
    records = False

    def __init__(
        self,
        options: Options,
        layout: StateLayout,
        imu: ImuBuffer,
        t0_gps_s: float,
        still: Callable[[float], bool],
    ) -> None:
        o = options.zupt
        super().__init__(1.0 / o.rate_hz, t0_gps_s)
        self.layout, self.imu, self.still = layout, imu, still
        self.sd_v = o.velocity_sd_mps
        self.zaru = o.zaru
        self.sd_w = o.angular_rate_sd_radps
        self.max_speed = o.max_speed_mps
        #: updates made (ZUPT epochs)
        self.n_updates = 0

    def wants(self, k: int, t_tag: float) -> bool:
        """Whether the IMU is still over the window ending at ``t_tag``."""
        return bool(self.still(t_tag))

    def _mean_rate(
        self, t_a: float, t_b: float, snap: NavSnapshot
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mean corrected angular rate (rad/s) of the samples ending in (t_a, t_b] and the
        variance of that mean per axis (rad²/s²)."""
        b = self.imu
        i0 = int(np.searchsorted(b.t, t_a, side="right"))
        i1 = int(np.searchsorted(b.t, t_b, side="right"))
        w_mean = snap.mean_rates(t_a, t_b)[1]
        if i1 - i0 >= 2:
            w = b.a[i0:i1] / b.dt[i0:i1, None]
            var = w.var(axis=0, ddof=1) / (i1 - i0)
        else:
            var = np.zeros(3)
        return w_mean, var

    def rows(self, k: int, t_tag: float, snap: NavSnapshot) -> MeasurementSet | None:
        if float(np.linalg.norm(snap.v_eb_e)) > self.max_speed:
            return None  # the filter knows it moves: constant velocity looks still to an IMU
        lay = snap.layout  # the filter's layout now (per-item blocks come and go)
        n = lay.n
        H = [np.zeros((3, n))]
        H[0][:, lay["VEL"]] = -np.eye(3)
        dz = [-snap.v_eb_e]
        var = [np.full(3, self.sd_v**2)]
        kind = [np.full(3, KIND_ZUPT)]
        if self.zaru:
            w_mean, var_mean = self._mean_rate(t_tag - self.step_s, t_tag, snap)
            H_w = np.zeros((3, n))
            H_w[:, lay["BG"]] = -np.eye(3)
            if lay.scale_factors:
                H_w[:, lay["SG"]] = -np.diag(w_mean)
            H.append(H_w)
            dz.append(snap.C_b_e.T @ OMEGA_IE_E - w_mean)
            var.append(self.sd_w**2 + var_mean)
            kind.append(np.full(3, KIND_ZARU))
        self.n_updates += 1
        m = sum(len(d) for d in dz)
        return MeasurementSet(
            dz=np.concatenate(dz),
            H=np.vstack(H),
            R=np.diag(np.concatenate(var)),
            kind=np.concatenate(kind),
            sat=np.array(["zupt_x", "zupt_y", "zupt_z", "zaru_x", "zaru_y", "zaru_z"][:m]),
            num_sats=0,
        )
