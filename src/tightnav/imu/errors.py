"""IMU error model (the seed's section 2), shared by the simulator and the calibration tools.

Measurement model per sensor triad (gyro ``g``, accelerometer ``a``), as in the seed:

    ``W = K_g (I + S_g) omega + b_g + noise``,  ``A = K_a (I + S_a) f + b_a + noise``

with ``K = diag(1 + scale_ppm · 1e-6)`` the scale factors and ``S`` the misalignment
(non-orthogonality) matrices with zero diagonal (rad; the seed's ``S_xy`` is row x, column y).
The bias ``b`` is the sum of

- a constant (turn-on) bias (``gyro_bias_deg_h``, ``accel_bias_mg``),
- a first-order Gauss–Markov "bias instability" with steady-state standard deviation
  ``*_bias_instability_*`` and correlation time ``*_bias_corr_time_s``
  (``b_k = exp(−dt/T) b_{k−1} + w_k``, ``var w = sigma² (1 − exp(−2 dt/T))``),
- a rate random walk (``*_rrw_*``: ``b_k = b_{k−1} + w_k``, ``var w = K² dt``),

plus white noise of density ``gyro_arw_deg_sqrt_h`` / ``accel_vrw_mps_sqrt_h`` (angle/velocity
random walk). Increments (``dtheta = ∫ W dt``, ``dvel = ∫ A dt``) receive the bias times the
interval, white noise of standard deviation ``N sqrt(dt)`` (``N`` in rad/√s or m/s/√s), and then
optional quantisation: the running sum of the output is rounded to the LSB
(``gyro_quantization_rad``, ``accel_quantization_mps``), so the quantisation error does not
accumulate (quantisation noise: Allan slope −1, ``Q = LSB / sqrt(12)``).

All values are per axis (x, y, z of the FRD body); a scalar means the same on every axis.
Units are the datasheet units in the field names; SI inside. ``1 mg = 9.80665e-3 m/s²``.

A note on "bias instability": datasheets quote the Allan-deviation floor ``B`` (``sigma_min =
0.664 B`` for flicker noise). A Gauss–Markov process with steady-state ``sigma`` and correlation
time ``T`` has its Allan-deviation maximum of about ``0.62 sigma`` near ``tau = 1.9 T``; so
``sigma ≈ B`` (the convention used here) gives a floor of the right size over a decade of tau.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from .data import ImuData

__all__ = [
    "G0_MPS2",
    "PRESETS",
    "ImuErrorModel",
    "accel_bias_psd_m2ps5",
    "accel_noise_psd_m2ps3",
    "accel_rrw_psd_m2ps5",
    "apply",
    "arw_from_psd_deg_sqrt_h",
    "deg_h_to_radps",
    "filter_psds",
    "gyro_bias_psd_rad2ps3",
    "gyro_noise_psd_rad2ps",
    "gyro_rrw_psd_rad2ps3",
    "mg_to_mps2",
    "preset",
    "randomized",
    "rrw_from_psd_deg_h_sqrt_h",
    "vrw_from_psd_mps_sqrt_h",
]

# the unit conversions live in tightnav.units (options and the simulator use them too)
from ..units import (  # noqa: E402
    G0_MPS2,
    accel_bias_psd_m2ps5,
    accel_noise_psd_m2ps3,
    accel_rrw_psd_m2ps5,
    arw_from_psd_deg_sqrt_h,
    deg_h_to_radps,
    gyro_bias_psd_rad2ps3,
    gyro_noise_psd_rad2ps,
    gyro_rrw_psd_rad2ps3,
    mg_to_mps2,
    rrw_from_psd_deg_h_sqrt_h,
    vrw_from_psd_mps_sqrt_h,
)

_DEG = math.pi / 180.0


# --- the model ------------------------------------------------------------------------------------


def _vec3(name: str, v: object) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(3, float(a))
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"ImuErrorModel.{name}: expected a finite scalar or 3 values, got {v!r}")
    return a


def _mis(name: str, v: object) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.ndim == 0:
        a = float(a) * (np.ones((3, 3)) - np.eye(3))
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise ValueError(f"ImuErrorModel.{name}: expected a 3x3 matrix, got shape {a.shape}")
    if np.any(np.diag(a) != 0.0):
        raise ValueError(f"ImuErrorModel.{name}: the diagonal must be zero (scale is separate)")
    return a


_VEC_FIELDS = (
    "gyro_bias_deg_h",
    "accel_bias_mg",
    "gyro_scale_ppm",
    "accel_scale_ppm",
    "gyro_arw_deg_sqrt_h",
    "accel_vrw_mps_sqrt_h",
    "gyro_bias_instability_deg_h",
    "accel_bias_instability_mg",
    "gyro_rrw_deg_h_sqrt_h",
    "accel_rrw_mps2_sqrt_h",
    "gyro_quantization_rad",
    "accel_quantization_mps",
)
_NONNEG = _VEC_FIELDS[4:]


@dataclass(frozen=True, eq=False)
class ImuErrorModel:
    """IMU errors in datasheet units (module docstring). Scalars broadcast to the three axes;
    a scalar misalignment sets every off-diagonal element."""

    gyro_bias_deg_h: np.ndarray | float = 0.0  #: constant gyro bias b_g (deg/h)
    accel_bias_mg: np.ndarray | float = 0.0  #: constant accelerometer bias b_a (mg)
    gyro_scale_ppm: np.ndarray | float = 0.0  #: K_g − 1 (ppm)
    accel_scale_ppm: np.ndarray | float = 0.0  #: K_a − 1 (ppm)
    gyro_misalignment_rad: np.ndarray | float = 0.0  #: S_g, 3×3 with zero diagonal (rad)
    accel_misalignment_rad: np.ndarray | float = 0.0  #: S_a, 3×3 with zero diagonal (rad)
    gyro_arw_deg_sqrt_h: np.ndarray | float = 0.0  #: angle random walk (deg/√h)
    accel_vrw_mps_sqrt_h: np.ndarray | float = 0.0  #: velocity random walk (m/s/√h)
    gyro_bias_instability_deg_h: np.ndarray | float = 0.0  #: Gauss–Markov sigma (deg/h)
    gyro_bias_corr_time_s: float = 300.0  #: Gauss–Markov correlation time (s)
    accel_bias_instability_mg: np.ndarray | float = 0.0  #: Gauss–Markov sigma (mg)
    accel_bias_corr_time_s: float = 300.0  #: Gauss–Markov correlation time (s)
    gyro_rrw_deg_h_sqrt_h: np.ndarray | float = 0.0  #: rate random walk (deg/h/√h)
    accel_rrw_mps2_sqrt_h: np.ndarray | float = 0.0  #: accel. rate random walk (m/s²/√h)
    gyro_quantization_rad: np.ndarray | float = 0.0  #: LSB of the angle increment (rad)
    accel_quantization_mps: np.ndarray | float = 0.0  #: LSB of the velocity increment (m/s)
    name: str = "custom"
    meta: dict[str, str] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        for nm in _VEC_FIELDS:
            object.__setattr__(self, nm, _vec3(nm, getattr(self, nm)))
        for nm in _NONNEG:
            if np.any(getattr(self, nm) < 0.0):
                raise ValueError(f"ImuErrorModel.{nm}: must not be negative")
        for nm in ("gyro_misalignment_rad", "accel_misalignment_rad"):
            object.__setattr__(self, nm, _mis(nm, getattr(self, nm)))
        for nm in ("gyro_bias_corr_time_s", "accel_bias_corr_time_s"):
            if not float(getattr(self, nm)) > 0.0:
                raise ValueError(f"ImuErrorModel.{nm}: must be positive")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ImuErrorModel):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            for f in fields(self)
            if f.name != "meta"
        )

    __hash__ = None  # type: ignore[assignment]

    # -- SI views --

    def gyro_matrix(self) -> np.ndarray:
        """``K_g (I + S_g)`` (3×3)."""
        return np.diag(1.0 + 1e-6 * self.gyro_scale_ppm) @ (np.eye(3) + self.gyro_misalignment_rad)

    def accel_matrix(self) -> np.ndarray:
        """``K_a (I + S_a)`` (3×3)."""
        return np.diag(1.0 + 1e-6 * self.accel_scale_ppm) @ (
            np.eye(3) + self.accel_misalignment_rad
        )

    def to_dict(self) -> dict[str, object]:
        """Plain dict (lists for arrays) with the unit-suffixed field names, e.g. for JSON/TOML."""
        out: dict[str, object] = {}
        for f in fields(self):
            if f.name == "meta":
                continue
            v = getattr(self, f.name)
            out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> ImuErrorModel:
        """Inverse of :meth:`to_dict`; an unknown key raises ``ValueError`` naming it."""
        names = {f.name for f in fields(cls)} - {"meta"}
        for k in d:
            if k not in names:
                raise ValueError(f"unknown IMU error-model key {k!r}")
        return cls(**d)  # type: ignore[arg-type]


def filter_psds(model: ImuErrorModel) -> dict[str, np.ndarray | float]:
    """Continuous-time noise densities of ``model`` for a Kalman filter's process noise.

    Keys: ``gyro_noise_psd_rad2ps``, ``accel_noise_psd_m2ps3`` (white noise),
    ``gyro_bias_psd_rad2ps3``, ``accel_bias_psd_m2ps5`` (Gauss–Markov driving noise
    ``2 sigma²/T`` plus the rate random walk), ``gyro_bias_corr_time_s``,
    ``accel_bias_corr_time_s``; per axis (3,).
    """
    return {
        "gyro_noise_psd_rad2ps": gyro_noise_psd_rad2ps(model.gyro_arw_deg_sqrt_h),
        "accel_noise_psd_m2ps3": accel_noise_psd_m2ps3(model.accel_vrw_mps_sqrt_h),
        "gyro_bias_psd_rad2ps3": gyro_bias_psd_rad2ps3(
            model.gyro_bias_instability_deg_h, model.gyro_bias_corr_time_s
        )
        + gyro_rrw_psd_rad2ps3(model.gyro_rrw_deg_h_sqrt_h),
        "accel_bias_psd_m2ps5": accel_bias_psd_m2ps5(
            model.accel_bias_instability_mg, model.accel_bias_corr_time_s
        )
        + accel_rrw_psd_m2ps5(model.accel_rrw_mps2_sqrt_h),
        "gyro_bias_corr_time_s": float(model.gyro_bias_corr_time_s),
        "accel_bias_corr_time_s": float(model.accel_bias_corr_time_s),
    }


# --- presets --------------------------------------------------------------------------------------


def _grade(
    name: str,
    *,
    gb: float,
    ab: float,
    gs: float,
    as_: float,
    gm: float,
    am: float,
    arw: float,
    vrw: float,
    gbi: float,
    abi: float,
    gt: float,
    at: float,
    grrw: float,
    arrw: float,
    gq: float = 0.0,
    aq: float = 0.0,
    source: str = "",
) -> ImuErrorModel:
    """A preset with the constant errors set to +m, −m, +m on x, y, z (m = typical magnitude)
    and the misalignment to an alternating pattern of magnitude ``gm``/``am``."""
    sgn = np.array([1.0, -1.0, 1.0])
    pat = np.array([[0.0, 1.0, -1.0], [-1.0, 0.0, 1.0], [1.0, -1.0, 0.0]])
    return ImuErrorModel(
        gyro_bias_deg_h=gb * sgn,
        accel_bias_mg=ab * sgn,
        gyro_scale_ppm=gs * sgn,
        accel_scale_ppm=as_ * sgn,
        gyro_misalignment_rad=gm * pat,
        accel_misalignment_rad=am * pat,
        gyro_arw_deg_sqrt_h=arw,
        accel_vrw_mps_sqrt_h=vrw,
        gyro_bias_instability_deg_h=gbi,
        gyro_bias_corr_time_s=gt,
        accel_bias_instability_mg=abi,
        accel_bias_corr_time_s=at,
        gyro_rrw_deg_h_sqrt_h=grrw,
        accel_rrw_mps2_sqrt_h=arrw,
        gyro_quantization_rad=gq,
        accel_quantization_mps=aq,
        name=name,
        meta={"source": source},
    )


#: Named IMU grades with typical published values (uncalibrated turn-on errors included).
#: Sources: Groves (2013), 2nd ed., sections 4.4.1–4.4.3 and tables 4.1/4.2 (bias, scale-factor
#: and noise ranges per grade); and representative datasheets per grade, named in each ``meta``.
PRESETS: dict[str, ImuErrorModel] = {
    # Smartphone/consumer MEMS (InvenSense MPU-6050/ICM-20602, Bosch BMI160 class): gyro noise
    # ~0.005 deg/s/√Hz = 0.3 deg/√h, accel noise ~300 µg/√Hz = 0.18 m/s/√h, uncalibrated
    # zero-rate offset tenths of deg/s, zero-g offset tens of mg, sensitivity tolerance ~1 %,
    # cross-axis ~1-2 %; Groves: consumer gyro bias > 100 deg/h, accel bias > 10 mg.
    "consumer-mems": _grade(
        "consumer-mems",
        gb=1000.0,
        ab=30.0,
        gs=5000.0,
        as_=5000.0,
        gm=5e-3,
        am=5e-3,
        arw=0.3,
        vrw=0.18,
        gbi=20.0,
        abi=0.2,
        gt=100.0,
        at=100.0,
        grrw=10.0,
        arrw=3e-3,
        source="MPU-6050/ICM-20602/BMI160 datasheets; Groves 4.4",
    ),
    # Industrial MEMS (Analog Devices ADIS16465/ADIS16490, Xsens MTi-class): ARW 0.1-0.3 deg/√h,
    # in-run bias stability 1-5 deg/h, VRW 0.03-0.05 m/s/√h, accel stability ~5-30 µg after
    # factory calibration (residual bias ~mg, misalignment ~0.05 deg = 1e-3 rad).
    "industrial-mems": _grade(
        "industrial-mems",
        gb=50.0,
        ab=2.0,
        gs=500.0,
        as_=500.0,
        gm=1e-3,
        am=1e-3,
        arw=0.15,
        vrw=0.04,
        gbi=3.0,
        abi=0.02,
        gt=300.0,
        at=300.0,
        grrw=1.0,
        arrw=3e-4,
        source="ADIS16465/ADIS16490 datasheets; Groves 4.4",
    ),
    # Tactical grade (Honeywell HG1700/HG1930, FOG KVH 1750 class): gyro bias 1-10 deg/h,
    # ARW 0.05-0.3 deg/√h, accel bias ~1 mg, VRW ~0.03 m/s/√h, scale factor 100-300 ppm.
    "tactical": _grade(
        "tactical",
        gb=1.0,
        ab=1.0,
        gs=150.0,
        as_=300.0,
        gm=1e-4,
        am=1e-4,
        arw=0.1,
        vrw=0.03,
        gbi=0.3,
        abi=0.05,
        gt=600.0,
        at=600.0,
        grrw=0.1,
        arrw=1e-4,
        source="HG1700/HG1930, KVH 1750 datasheets; Groves 4.4",
    ),
    # Navigation grade (ring-laser gyro, Honeywell HG9900 / iXblue class): gyro bias
    # ~0.003 deg/h, ARW ~0.002 deg/√h, accel bias ~25 µg, VRW ~6e-4 m/s/√h, scale 5-100 ppm,
    # misalignment a few arcsec; output quantisation 2e-7 rad and 1e-6 m/s per LSB (below the
    # white noise at 1 s, as for a dithered RLG with a fine output word).
    "navigation": _grade(
        "navigation",
        gb=0.003,
        ab=0.025,
        gs=5.0,
        as_=50.0,
        gm=1e-5,
        am=1e-5,
        arw=0.002,
        vrw=6e-4,
        gbi=0.001,
        abi=0.005,
        gt=3600.0,
        at=3600.0,
        grrw=1e-4,
        arrw=1e-5,
        gq=2e-7,
        aq=1e-6,
        source="HG9900 datasheet; Groves 4.4",
    ),
}


def preset(name: str) -> ImuErrorModel:
    """The preset ``name`` (one of :data:`PRESETS`); ``ValueError`` lists the names otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown IMU preset {name!r}; one of {', '.join(PRESETS)}") from None


def randomized(model: ImuErrorModel, rng: np.random.Generator) -> ImuErrorModel:
    """A copy whose constant errors (biases, scale factors, misalignments) are drawn from zero-mean
    normal distributions with the absolute values of ``model``'s as standard deviations (per
    element); noise parameters are kept."""

    def draw(a: np.ndarray) -> np.ndarray:
        return rng.standard_normal(a.shape) * np.abs(a)

    return replace(
        model,
        gyro_bias_deg_h=draw(model.gyro_bias_deg_h),
        accel_bias_mg=draw(model.accel_bias_mg),
        gyro_scale_ppm=draw(model.gyro_scale_ppm),
        accel_scale_ppm=draw(model.accel_scale_ppm),
        gyro_misalignment_rad=draw(model.gyro_misalignment_rad),
        accel_misalignment_rad=draw(model.accel_misalignment_rad),
        name=f"{model.name} (randomized)",
    )


# --- applying the model ---------------------------------------------------------------------------


def _gauss_markov(
    n: int, dt: np.ndarray, sigma: np.ndarray, T: float, rng: np.random.Generator
) -> np.ndarray:
    """(n, 3) first-order Gauss–Markov sequence with steady-state ``sigma`` (3,), stationary from
    the first sample: ``b_k = phi_k b_{k-1} + w_k``, ``phi_k = exp(-dt_k/T)``."""
    out = np.zeros((n, 3))
    if n == 0 or not np.any(sigma > 0.0):
        return out
    b0 = rng.standard_normal(3) * sigma
    d = float(np.median(dt))
    if np.all(np.abs(dt - d) <= 1e-3 * d):  # regular sampling: one linear filter
        from scipy.signal import lfilter

        phi = math.exp(-d / T)
        w = rng.standard_normal((n, 3)) * (math.sqrt(1.0 - phi * phi) * sigma)
        return lfilter([1.0], [1.0, -phi], w, axis=0, zi=(phi * b0)[None, :])[0]
    phi = np.exp(-dt / T)
    w = rng.standard_normal((n, 3)) * (np.sqrt(1.0 - phi * phi)[:, None] * sigma)
    b = b0
    for k in range(n):
        b = phi[k] * b + w[k]
        out[k] = b
    return out


def _quantize(x: np.ndarray, lsb: np.ndarray) -> np.ndarray:
    """Round the running sums of ``x`` (n, 3) to ``lsb`` (3,) per axis; return the differences."""
    out = x.copy()
    for j in range(3):
        if lsb[j] > 0.0:
            c = np.round(np.cumsum(x[:, j]) / lsb[j]) * lsb[j]
            out[:, j] = np.diff(c, prepend=0.0)
    return out


def apply(imu_exact: ImuData, model: ImuErrorModel, rng: np.random.Generator) -> ImuData:
    """Apply ``model`` to an error-free IMU record; returns the same representation as the input.

    Works on increments (rates are converted with each sample's interval ``dt_s``):
    ``dtheta = K_g (I + S_g) dtheta_true + b_g dt + n_g`` with
    ``b_g = b_const + b_GM,k + b_RRW,k`` and ``n_g ~ N(0, ARW² dt)`` (ARW in rad/√s), the same for
    the accelerometers, then quantisation of the running sums to the LSB. ``rng`` supplies all
    random numbers (numpy ``Generator``; same seed → same output). ``meta`` records the model.
    """
    dtheta, dvel = imu_exact.increments()
    dt = imu_exact.dt_s
    if imu_exact.n and not np.all(dt > 0.0):
        raise ValueError("apply: sample intervals must be positive")
    n = imu_exact.n
    sq = np.sqrt(dt)[:, None]
    dtc = dt[:, None]

    def sensor(
        x: np.ndarray,
        M: np.ndarray,
        b_const: np.ndarray,
        white: np.ndarray,
        gm_sigma: np.ndarray,
        gm_T: float,
        rrw: np.ndarray,
        lsb: np.ndarray,
    ) -> np.ndarray:
        y = x @ M.T
        bias = np.broadcast_to(b_const, (n, 3)).copy()
        bias += _gauss_markov(n, dt, gm_sigma, gm_T, rng)
        if np.any(rrw > 0.0):
            bias += np.cumsum(rng.standard_normal((n, 3)) * sq * rrw[None, :], axis=0)
        y = y + bias * dtc
        if np.any(white > 0.0):
            y = y + rng.standard_normal((n, 3)) * sq * white[None, :]
        return _quantize(y, lsb)

    rad_h = _DEG / 3600.0
    mg = 1e-3 * G0_MPS2
    g_out = sensor(
        dtheta,
        model.gyro_matrix(),
        model.gyro_bias_deg_h * rad_h,
        model.gyro_arw_deg_sqrt_h * _DEG / 60.0,
        model.gyro_bias_instability_deg_h * rad_h,
        float(model.gyro_bias_corr_time_s),
        model.gyro_rrw_deg_h_sqrt_h * rad_h / 60.0,
        model.gyro_quantization_rad,
    )
    a_out = sensor(
        dvel,
        model.accel_matrix(),
        model.accel_bias_mg * mg,
        model.accel_vrw_mps_sqrt_h / 60.0,
        model.accel_bias_instability_mg * mg,
        float(model.accel_bias_corr_time_s),
        model.accel_rrw_mps2_sqrt_h / 60.0,
        model.accel_quantization_mps,
    )
    meta = dict(imu_exact.meta)
    meta["imu_error_model"] = model.name
    out = ImuData(
        imu_exact.t_gps_s,
        dtheta_rad=g_out,
        dvel_mps=a_out,
        temp_c=imu_exact.temp_c,
        nominal_dt_s=imu_exact.nominal_dt_s,
        meta=meta,
    )
    return out if imu_exact.is_increments else out.as_rates()
