"""Filter configuration of the tightly coupled filter (:class:`FilterConfig`) and the
datasheet conversions of its noise values.

The state layout is :mod:`tightnav.fusion.layout`; Φ, Q and the covariance propagation are
:mod:`tightnav.fusion.dynamics`. :func:`block_psds` and :func:`block_initial_sds` give a
configuration's PSD and initial sigma per state block.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..imu.errors import (
    accel_bias_psd_m2ps5,
    accel_noise_psd_m2ps3,
    accel_rrw_psd_m2ps5,
    deg_h_to_radps,
    gyro_bias_psd_rad2ps3,
    gyro_noise_psd_rad2ps,
    gyro_rrw_psd_rad2ps3,
    mg_to_mps2,
)

__all__ = [
    "ELEVATION_WEIGHTINGS",
    "METHODS",
    "FilterConfig",
    "bias_sd_si",
    "block_initial_sds",
    "block_psds",
    "psds_from_datasheet",
    "systems_order",
]

METHODS = ("kf", "iae", "mls")
ELEVATION_WEIGHTINGS = ("seed", "sin", "sin2", "equal")


@dataclass(frozen=True)
class FilterConfig:
    """Options of the tightly coupled filter (SI units; names carry them).

    Noise densities (PSDs) are those of the seed's ``TC_KF_config``; :func:`psds_from_datasheet`
    converts datasheet values. Defaults are Groves' example values for a tactical-grade IMU and
    a TCXO clock (``gyro_noise_psd`` = (0.02 deg/√h)², ``accel_noise_psd`` = (200 µg/√Hz)², …),
    except that the measurement sigmas follow the issue (3 m, 0.1 m/s). The clock PSDs (TCXO:
    0.01 m²/s phase, 0.04 m²/s³ frequency) bound a real receiver's: on the Septentrio data of
    ``../shared/data/matrtklib-static`` the SPP drift changes by at most 3e-4 m²/s³ per second
    over 60 s (``tests/gnss/test_spp.py::test_real_receiver_clock_drift_below_the_default_psd``;
    the former default 1 m²/s³ gave standardised range-rate innovations of 0.2).
    """

    # process noise
    gyro_noise_psd_rad2ps: float = (0.02 * math.pi / 180.0 / 60.0) ** 2
    accel_noise_psd_m2ps3: float = (200e-6 * 9.80665) ** 2
    accel_bias_psd_m2ps5: float = 1.0e-7
    gyro_bias_psd_rad2ps3: float = 2.0e-12
    clock_phase_psd_m2ps: float = 0.01
    clock_freq_psd_m2ps3: float = 0.04
    isb_psd_m2ps: float = 1.0e-4
    # initial uncertainties (1 sigma)
    init_att_sd_rad: tuple[float, float, float] = tuple(np.radians([1.0, 1.0, 1.0]))  # type: ignore[assignment]
    init_vel_sd_mps: float = 0.1
    init_pos_sd_m: float = 10.0
    init_accel_bias_sd_mps2: float = 1000e-6 * 9.80665
    init_gyro_bias_sd_radps: float = 10.0 * math.pi / 180.0 / 3600.0
    init_clock_sd_m: float = 10.0
    init_clock_drift_sd_mps: float = 0.1
    init_isb_sd_m: float = 10.0
    # measurements
    pseudorange_sd_m: float = 3.0
    range_rate_sd_mps: float = 0.1
    #: "seed": σ² · 1/(2 sin el) below 30°; "sin": σ²/sin² el; "sin2": σ²(1 + 1/sin² el); "equal"
    elevation_weighting: str = "seed"
    cn0_weighting: bool = False  #: σ² · 10^((cn0_ref − C/N0)/10) where C/N0 < cn0_ref
    cn0_ref_dbhz: float = 45.0
    use_range_rate: bool = True
    #: lever arm from the IMU to the antenna, body FRD (m)
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # robust estimation
    method: str = "kf"  #: "kf" | "iae" | "mls"
    k0: float = 1.5  #: IGG-III: full weight up to k0 (standardised)
    k1: float = 4.0  #: IGG-III: zero weight beyond k1
    mls_iterations: int = 3
    #: classic KF: reject a measurement whose z²/(HPHᵀ+R) exceeds this (χ²₁ quantile);
    #: None = no gate (the seed's classic KF)
    chi2_gate: float | None = None
    # receiver clock jumps
    clock_jump_repair: bool = True
    #: a common pseudorange innovation larger than this (m) is a clock jump candidate
    clock_jump_threshold_m: float = 1000.0
    #: time between covariance propagations (s); the GNSS interval is cut into steps this long
    propagation_interval_s: float = 0.1
    coning_sculling: bool = True
    systems: tuple[str, ...] = field(default=("G",))

    def __post_init__(self) -> None:
        object.__setattr__(self, "systems", tuple(self.systems))
        object.__setattr__(
            self,
            "init_att_sd_rad",
            tuple(float(x) for x in np.broadcast_to(self.init_att_sd_rad, 3)),
        )
        object.__setattr__(self, "lever_arm_m", tuple(float(x) for x in self.lever_arm_m))
        if len(self.lever_arm_m) != 3:
            raise ConfigError("lever_arm_m: expected 3 values (body FRD, m)")
        if self.method not in METHODS:
            raise ConfigError(f"method: {self.method!r} is not one of {', '.join(METHODS)}")
        if self.elevation_weighting not in ELEVATION_WEIGHTINGS:
            raise ConfigError(
                f"elevation_weighting: {self.elevation_weighting!r} is not one of "
                + ", ".join(ELEVATION_WEIGHTINGS)
            )
        if not 0.0 < self.k0 < self.k1:
            raise ConfigError(f"k0 ({self.k0}) and k1 ({self.k1}) need 0 < k0 < k1")
        if self.pseudorange_sd_m <= 0 or self.range_rate_sd_mps <= 0:
            raise ConfigError("pseudorange_sd_m and range_rate_sd_mps must be positive")
        if self.chi2_gate is not None and self.chi2_gate <= 0:
            raise ConfigError("chi2_gate must be positive (or None)")
        if self.propagation_interval_s <= 0:
            raise ConfigError("propagation_interval_s must be positive")
        for name in (
            "gyro_noise_psd_rad2ps",
            "accel_noise_psd_m2ps3",
            "accel_bias_psd_m2ps5",
            "gyro_bias_psd_rad2ps3",
            "clock_phase_psd_m2ps",
            "clock_freq_psd_m2ps3",
            "isb_psd_m2ps",
        ):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must not be negative")

    @property
    def lever_arm(self) -> np.ndarray:
        """Lever arm IMU → antenna, body FRD (m), as an array."""
        return np.array(self.lever_arm_m, dtype=np.float64)


def psds_from_datasheet(
    gyro_arw_deg_sqrt_h: float,
    accel_vrw_mps_sqrt_h: float,
    gyro_bias_instability_deg_h: float = 0.0,
    accel_bias_instability_mg: float = 0.0,
    bias_corr_time_s: float = 300.0,
    gyro_rrw_deg_h_sqrt_h: float = 0.0,
    accel_rrw_mps2_sqrt_h: float = 0.0,
) -> dict[str, float]:
    """Filter PSDs (the :class:`FilterConfig` field names) from datasheet values.

    White noise from ARW/VRW; the bias random walks from the Gauss–Markov bias instability
    (``2σ²/T`` with correlation time ``bias_corr_time_s``) plus the rate random walk.
    """
    return {
        "gyro_noise_psd_rad2ps": float(gyro_noise_psd_rad2ps(gyro_arw_deg_sqrt_h)),
        "accel_noise_psd_m2ps3": float(accel_noise_psd_m2ps3(accel_vrw_mps_sqrt_h)),
        "gyro_bias_psd_rad2ps3": float(
            gyro_bias_psd_rad2ps3(gyro_bias_instability_deg_h, bias_corr_time_s)
            + gyro_rrw_psd_rad2ps3(gyro_rrw_deg_h_sqrt_h)
        ),
        "accel_bias_psd_m2ps5": float(
            accel_bias_psd_m2ps5(accel_bias_instability_mg, bias_corr_time_s)
            + accel_rrw_psd_m2ps5(accel_rrw_mps2_sqrt_h)
        ),
    }


def bias_sd_si(gyro_bias_sd_deg_h: float, accel_bias_sd_mg: float) -> dict[str, float]:
    """Initial bias sigmas in the :class:`FilterConfig` field names from deg/h and mg."""
    return {
        "init_gyro_bias_sd_radps": float(deg_h_to_radps(gyro_bias_sd_deg_h)),
        "init_accel_bias_sd_mps2": float(mg_to_mps2(accel_bias_sd_mg)),
    }


def block_psds(config: FilterConfig) -> dict[str, float]:
    """The process-noise PSD of each state block (names of
    :class:`~tightnav.fusion.layout.StateLayout`; ``ATT``: gyro noise, ``VEL``: accelerometer
    noise) for :func:`~tightnav.fusion.dynamics.process_noise_rate`."""
    return {
        "ATT": config.gyro_noise_psd_rad2ps,
        "VEL": config.accel_noise_psd_m2ps3,
        "BA": config.accel_bias_psd_m2ps5,
        "BG": config.gyro_bias_psd_rad2ps3,
        "CLK": config.clock_phase_psd_m2ps,
        "CLKD": config.clock_freq_psd_m2ps3,
        "ISB": config.isb_psd_m2ps,
    }


def block_initial_sds(config: FilterConfig) -> dict[str, float | tuple[float, ...]]:
    """The initial 1σ of each state block for
    :func:`~tightnav.fusion.dynamics.initial_covariance`."""
    return {
        "ATT": config.init_att_sd_rad,
        "VEL": config.init_vel_sd_mps,
        "POS": config.init_pos_sd_m,
        "BA": config.init_accel_bias_sd_mps2,
        "BG": config.init_gyro_bias_sd_radps,
        "CLK": config.init_clock_sd_m,
        "CLKD": config.init_clock_drift_sd_mps,
        "ISB": config.init_isb_sd_m,
    }


def systems_order(systems: Sequence[str]) -> tuple[str, ...]:
    """Clock systems in state order (reference first); QZSS shares the GPS clock."""
    from ..gnss.spp import clock_systems

    return clock_systems(tuple(systems))
