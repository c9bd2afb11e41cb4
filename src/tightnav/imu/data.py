"""The IMU data type: exact time tags and either rates or increments, in body axes FRD.

Convention (DESIGN.md, Groves): sample ``k`` covers the interval ``(t[k-1], t[k]]`` that ends at
its time tag; rates are the mean over that interval, so ``dtheta[k] = omega[k] · (t[k] − t[k-1])``
and ``dvel[k] = f[k] · (t[k] − t[k-1])``. The first sample's interval length is taken equal to
the second's (``dt_s[0] = dt_s[1]``), or to ``nominal_dt_s`` when it is known. With
``nominal_dt_s`` set, interval lengths within 1 µs of it are taken as exactly nominal (float64 GPS
seconds near 1.4e9 s resolve only ~0.24 µs).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ImuData:
    """IMU samples in FRD body axes (SI units).

    Exactly one representation is stored: rates (``omega_ib_b_radps``, ``f_ib_b_mps2``) or
    increments (``dtheta_rad``, ``dvel_mps``); :meth:`rates` and :meth:`increments` convert.
    """

    t_gps_s: np.ndarray  #: (N,) time tags, GPS seconds (end of each sample interval)
    omega_ib_b_radps: np.ndarray | None = None  #: (N, 3) mean angular rate
    f_ib_b_mps2: np.ndarray | None = None  #: (N, 3) mean specific force
    dtheta_rad: np.ndarray | None = None  #: (N, 3) angle increments
    dvel_mps: np.ndarray | None = None  #: (N, 3) velocity increments
    temp_c: np.ndarray | None = None  #: (N,) temperature
    nominal_dt_s: float | None = None  #: sampling interval when known (e.g. from the file)
    meta: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t_gps_s = np.asarray(self.t_gps_s, dtype=np.float64)
        has_rates = self.omega_ib_b_radps is not None and self.f_ib_b_mps2 is not None
        has_incr = self.dtheta_rad is not None and self.dvel_mps is not None
        if has_rates == has_incr:
            raise ValueError("ImuData needs either both rates or both increments (not both)")
        n = self.t_gps_s.shape[0]
        for name in ("omega_ib_b_radps", "f_ib_b_mps2", "dtheta_rad", "dvel_mps"):
            a = getattr(self, name)
            if a is not None:
                a = np.asarray(a, dtype=np.float64)
                if a.shape != (n, 3):
                    raise ValueError(f"ImuData.{name}: shape {a.shape}, expected ({n}, 3)")
                setattr(self, name, a)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t_gps_s.shape[0])

    @property
    def is_increments(self) -> bool:
        """True when the samples are stored as increments."""
        return self.dtheta_rad is not None

    @property
    def dt_s(self) -> np.ndarray:
        """(N,) length of each sample's interval (s)."""
        n = self.n
        if n == 0:
            return np.zeros(0)
        if n == 1:
            return np.array([self.nominal_dt_s or 0.0])
        d = np.diff(self.t_gps_s)
        if self.nominal_dt_s:
            # GPS seconds near 1.4e9 resolve only ~2.4e-7 s: differences within 1 µs of the
            # nominal interval are that rounding, not jitter, and take the nominal value
            d = np.where(np.abs(d - self.nominal_dt_s) < 1e-6, self.nominal_dt_s, d)
        first = self.nominal_dt_s if self.nominal_dt_s else d[0]
        return np.concatenate([[first], d])

    def rates(self) -> tuple[np.ndarray, np.ndarray]:
        """(omega_ib_b (N, 3) rad/s, f_ib_b (N, 3) m/s²)."""
        if not self.is_increments:
            return self.omega_ib_b_radps, self.f_ib_b_mps2  # type: ignore[return-value]
        dt = self.dt_s[:, None]
        return self.dtheta_rad / dt, self.dvel_mps / dt  # type: ignore[operator]

    def increments(self) -> tuple[np.ndarray, np.ndarray]:
        """(dtheta (N, 3) rad, dvel (N, 3) m/s)."""
        if self.is_increments:
            return self.dtheta_rad, self.dvel_mps  # type: ignore[return-value]
        dt = self.dt_s[:, None]
        return self.omega_ib_b_radps * dt, self.f_ib_b_mps2 * dt  # type: ignore[operator]

    def as_rates(self) -> ImuData:
        """A copy stored as rates."""
        w, f = self.rates()
        return ImuData(
            self.t_gps_s,
            w,
            f,
            temp_c=self.temp_c,
            nominal_dt_s=self.nominal_dt_s,
            meta=dict(self.meta),
        )

    def as_increments(self) -> ImuData:
        """A copy stored as increments."""
        a, v = self.increments()
        return ImuData(
            self.t_gps_s,
            dtheta_rad=a,
            dvel_mps=v,
            temp_c=self.temp_c,
            nominal_dt_s=self.nominal_dt_s,
            meta=dict(self.meta),
        )

    def slice(self, index: slice | np.ndarray) -> ImuData:
        """The samples selected by ``index`` (same representation)."""

        def cut(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[index]

        return ImuData(
            self.t_gps_s[index],
            cut(self.omega_ib_b_radps),
            cut(self.f_ib_b_mps2),
            cut(self.dtheta_rad),
            cut(self.dvel_mps),
            cut(self.temp_c),
            self.nominal_dt_s,
            dict(self.meta),
        )
