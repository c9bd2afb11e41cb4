"""State layout, filter configuration and time propagation of the tightly coupled filter.

The error-state vector (the seed's 17 states, Groves' ``TC_KF_Epoch``) with inter-system biases
appended (0-based indices)::

    0:3    ATT   attitude error δψ (rad), ECEF axes:  Ĉ_b^e = (I + [δψ×]) C_b^e
    3:6    VEL   velocity error δv = v̂ − v (m/s), ECEF
    6:9    POS   position error δr = r̂ − r (m), ECEF
    9:12   BA    accelerometer bias correction (m/s²): b_a = b̂_a + x[BA]
    12:15  BG    gyro bias correction (rad/s):          b_g = b̂_g + x[BG]
    15     CLK   receiver clock offset c·dt_rx of the reference clock system (m), a total value
    16     CLKD  receiver clock drift c·ddt_rx (m/s), a total value
    17+i   ISB   inter-system bias of the (i+1)-th clock system w.r.t. the reference (m), total

The clock systems are :func:`tightnav.gnss.spp.clock_systems` of the configured systems (QZSS
shares the GPS clock); the first one is the reference and gets no ISB state. As in the seed the
navigation and bias parts are *errors* that are fed back after every update (closed loop:
``C ← (I − [δψ×]) C``, ``v ← v − δv``, ``r ← r − δr``, ``b ← b + x_b``) and are zero after it;
the clock and ISB parts are the estimates themselves (``x⁻[CLK] = x⁺[CLK] + τ·x⁺[CLKD]``).

Propagation (the seed's sections 6.1, 6.2, 6.4): the first-order transition matrix
``Φ ≈ I + F τ`` with

- ``Φ[ATT, ATT] = I − Ω_ie τ``, ``Φ[ATT, BG] = Ĉ_b^e τ``,
- ``Φ[VEL, ATT] = −τ [Ĉ_b^e f̂_ib^b ×]`` (F21), ``Φ[VEL, VEL] = I − 2 Ω_ie τ``,
  ``Φ[VEL, POS] = −τ · 2 ĝ / r_eS^e · r̂ᵀ / |r̂|`` (F23, gravity gradient with the geocentric
  radius of the ellipsoid at the latitude), ``Φ[VEL, BA] = Ĉ_b^e τ``,
- ``Φ[POS, VEL] = I τ``, ``Φ[CLK, CLKD] = τ``;

the process noise ``Q' = diag(S_g τ I, S_a τ I, 0, S_ba τ I, S_bg τ I, S_φ τ, S_f τ, S_isb τ)``
and the covariance propagation ``P⁻ = Φ (P⁺ + Q'/2) Φᵀ + Q'/2``.

Compiled forms for compiled callers (the filter's prediction kernel,
:func:`tightnav.fusion.kernels.predict_blocks_nb`): :func:`transition_nb` (the one compiled Φ),
:func:`propagate_covariance_nb` and :func:`covariance_step_nb` (the two together).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..constants import OMEGA_IE_RADPS
from ..earth import OMEGA_IE_SKEW, gravity_ecef
from ..errors import ConfigError
from ..frames import ecef_to_geodetic, geocentric_radius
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
    "ATT",
    "BA",
    "BG",
    "CLK",
    "CLKD",
    "ELEVATION_WEIGHTINGS",
    "METHODS",
    "N_BASE",
    "POS",
    "VEL",
    "FilterConfig",
    "bias_sd_si",
    "covariance_step",
    "covariance_step_nb",
    "gravity_gradient_terms",
    "initial_covariance",
    "isb_index",
    "n_states",
    "propagate_clock",
    "propagate_covariance",
    "propagate_covariance_nb",
    "psds_from_datasheet",
    "q_prime",
    "systems_order",
    "transition_matrix",
    "transition_nb",
]

ATT = slice(0, 3)
VEL = slice(3, 6)
POS = slice(6, 9)
BA = slice(9, 12)
BG = slice(12, 15)
CLK = 15
CLKD = 16
#: Number of states without inter-system biases (the seed's 17).
N_BASE = 17

METHODS = ("kf", "iae", "mls")
ELEVATION_WEIGHTINGS = ("seed", "sin", "sin2", "equal")


def n_states(n_clock_systems: int) -> int:
    """Number of states for ``n_clock_systems`` receiver clocks (one reference + ISBs)."""
    return N_BASE + max(int(n_clock_systems) - 1, 0)


def isb_index(i_system: int) -> int:
    """State index of the inter-system bias of clock system ``i_system`` (≥ 1)."""
    if i_system < 1:
        raise ValueError("the reference clock system (index 0) has no ISB state")
    return N_BASE + i_system - 1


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


def initial_covariance(config: FilterConfig, n_clock_systems: int) -> np.ndarray:
    """Diagonal initial covariance P₀ from the configured sigmas."""
    n = n_states(n_clock_systems)
    sd = np.zeros(n)
    sd[ATT] = config.init_att_sd_rad
    sd[VEL] = config.init_vel_sd_mps
    sd[POS] = config.init_pos_sd_m
    sd[BA] = config.init_accel_bias_sd_mps2
    sd[BG] = config.init_gyro_bias_sd_radps
    sd[CLK] = config.init_clock_sd_m
    sd[CLKD] = config.init_clock_drift_sd_mps
    sd[N_BASE:] = config.init_isb_sd_m
    return np.diag(sd**2)


def gravity_gradient_terms(r_eb_e: np.ndarray) -> tuple[np.ndarray, float]:
    """``(g_e (3,) m/s², r_eS^e m)``: gravity and geocentric radius at ``r_eb_e`` (m) for F23.

    Both change negligibly over a GNSS interval (1e-6 relative per 10 m), so a filter may
    evaluate them once per interval and pass them to :func:`transition_matrix`.
    """
    r = np.asarray(r_eb_e, dtype=np.float64)
    L_b, _, _ = ecef_to_geodetic(r)
    return gravity_ecef(r), float(geocentric_radius(L_b))


def _skew3(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def transition_matrix(
    tau_s: float,
    C_b_e: np.ndarray,
    f_ib_b: np.ndarray,
    r_eb_e: np.ndarray,
    n: int = N_BASE,
    gravity_terms: tuple[np.ndarray, float] | None = None,
) -> np.ndarray:
    """The seed's first-order transition matrix Φ (n × n) over ``tau_s`` (s).

    ``C_b_e`` (3, 3) and ``r_eb_e`` (m) are the estimates at the start of the interval,
    ``f_ib_b`` (m/s², FRD) the bias-corrected specific force over it (module docstring).
    ``gravity_terms``: :func:`gravity_gradient_terms` precomputed (default: at ``r_eb_e``).
    """
    r = np.asarray(r_eb_e, dtype=np.float64)
    C = np.asarray(C_b_e, dtype=np.float64)
    g, r_eS = gravity_gradient_terms(r) if gravity_terms is None else gravity_terms
    Phi = np.eye(n)
    Ct = C * tau_s
    Phi[ATT, ATT] -= OMEGA_IE_SKEW * tau_s
    Phi[ATT, BG] = Ct
    Phi[VEL, ATT] = -tau_s * _skew3(C @ np.asarray(f_ib_b, dtype=np.float64))
    Phi[VEL, VEL] -= 2.0 * OMEGA_IE_SKEW * tau_s
    rn = math.sqrt(float(r @ r))
    Phi[VEL, POS] = (-2.0 * tau_s / (r_eS * rn)) * np.outer(g, r)
    Phi[VEL, BA] = Ct
    Phi[POS, VEL] = np.eye(3) * tau_s
    Phi[CLK, CLKD] = tau_s
    return Phi


def q_prime(config: FilterConfig, tau_s: float, n: int = N_BASE) -> np.ndarray:
    """The seed's process noise Q' (n × n, diagonal) over ``tau_s`` (s)."""
    q = np.zeros(n)
    q[ATT] = config.gyro_noise_psd_rad2ps * tau_s
    q[VEL] = config.accel_noise_psd_m2ps3 * tau_s
    q[BA] = config.accel_bias_psd_m2ps5 * tau_s
    q[BG] = config.gyro_bias_psd_rad2ps3 * tau_s
    q[CLK] = config.clock_phase_psd_m2ps * tau_s
    q[CLKD] = config.clock_freq_psd_m2ps3 * tau_s
    q[N_BASE:] = config.isb_psd_m2ps * tau_s
    return np.diag(q)


def propagate_covariance(P: np.ndarray, Phi: np.ndarray, Q_prime: np.ndarray) -> np.ndarray:
    """``P⁻ = Φ (P + Q'/2) Φᵀ + Q'/2`` (the seed's 4.1), symmetrised."""
    half = 0.5 * Q_prime
    Pm = Phi @ (P + half) @ Phi.T + half
    return 0.5 * (Pm + Pm.T)


@njit(cache=True)
def transition_nb(
    n: int,
    tau: float,
    C: np.ndarray,
    f_b: np.ndarray,
    r: np.ndarray,
    g: np.ndarray,
    r_eS: float,
    w_ie: float,
) -> np.ndarray:
    """Compiled :func:`transition_matrix`: the seed's first-order Φ (n × n) over ``tau`` (s).

    ``C`` = Ĉ_b^e (3, 3) and ``r`` = r̂_eb^e (m) at the start of the step, ``f_b`` the
    bias-corrected specific force over it (m/s², FRD), ``g`` gravity (m/s², ECEF) and ``r_eS``
    the geocentric radius of the ellipsoid (m) there (:func:`gravity_gradient_terms`), ``w_ie``
    the Earth rate (rad/s). The one compiled Φ: of the covariance step
    (:func:`covariance_step_nb`) and of the smoother's epoch transition.
    """
    Phi = np.eye(n)
    # ATT/ATT: I − Ω_ie τ, VEL/VEL: I − 2 Ω_ie τ; Ω_ie = [[0, −w, 0], [w, 0, 0], [0, 0, 0]]
    Phi[0, 1] += w_ie * tau
    Phi[1, 0] -= w_ie * tau
    Phi[3, 4] += 2.0 * w_ie * tau
    Phi[4, 3] -= 2.0 * w_ie * tau
    fe0 = C[0, 0] * f_b[0] + C[0, 1] * f_b[1] + C[0, 2] * f_b[2]
    fe1 = C[1, 0] * f_b[0] + C[1, 1] * f_b[1] + C[1, 2] * f_b[2]
    fe2 = C[2, 0] * f_b[0] + C[2, 1] * f_b[1] + C[2, 2] * f_b[2]
    # VEL/ATT: −τ [Ĉ f ×]
    Phi[3, 1] = tau * fe2
    Phi[3, 2] = -tau * fe1
    Phi[4, 0] = -tau * fe2
    Phi[4, 2] = tau * fe0
    Phi[5, 0] = tau * fe1
    Phi[5, 1] = -tau * fe0
    rn = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    k = -2.0 * tau / (r_eS * rn)
    for i in range(3):
        for j in range(3):
            Phi[i, 12 + j] = C[i, j] * tau  # ATT/BG
            Phi[3 + i, 9 + j] = C[i, j] * tau  # VEL/BA
            Phi[3 + i, 6 + j] = k * g[i] * r[j]  # VEL/POS: gravity gradient
        Phi[6 + i, 3 + i] = tau  # POS/VEL
    Phi[CLK, CLKD] = tau
    return Phi


@njit(cache=True)
def propagate_covariance_nb(
    P: np.ndarray, Phi: np.ndarray, q_rate: np.ndarray, tau: float
) -> np.ndarray:
    """Compiled :func:`propagate_covariance` with a diagonal Q' = ``q_rate`` · ``tau``:
    ``P⁻ = Φ (P + Q'/2) Φᵀ + Q'/2``, symmetrised. ``q_rate``: the diagonal of Q' per second
    (the PSDs, per state), ``tau`` (s)."""
    n = P.shape[0]
    A = P.copy()
    for i in range(n):
        A[i, i] += 0.5 * q_rate[i] * tau
    B = Phi @ A @ Phi.T
    for i in range(n):
        B[i, i] += 0.5 * q_rate[i] * tau
    return 0.5 * (B + B.T)


@njit(cache=True)
def covariance_step_nb(
    P: np.ndarray,
    tau: float,
    C: np.ndarray,
    f_b: np.ndarray,
    r: np.ndarray,
    g: np.ndarray,
    r_eS: float,
    q_rate: np.ndarray,
    w_ie: float,
) -> np.ndarray:
    """Compiled :func:`covariance_step` (the seed's P⁻ = Φ(P + Q'/2)Φᵀ + Q'/2 over ``tau`` s)
    for compiled callers: ``C`` = C_b_e, ``f_b`` specific force (m/s²), ``r`` position (m),
    ``g`` gravity (m/s²) and ``r_eS`` geocentric radius (m) there, ``q_rate`` the diagonal of
    Q' per second, ``w_ie`` Earth rate (rad/s). Returns the new P (:func:`transition_nb`,
    then :func:`propagate_covariance_nb`)."""
    Phi = transition_nb(P.shape[0], tau, C, f_b, r, g, r_eS, w_ie)
    return propagate_covariance_nb(P, Phi, q_rate, tau)


def covariance_step(
    P: np.ndarray,
    tau_s: float,
    C_b_e: np.ndarray,
    f_ib_b: np.ndarray,
    r_eb_e: np.ndarray,
    gravity_terms: tuple[np.ndarray, float],
    q_rate: np.ndarray,
) -> np.ndarray:
    """Compiled ``P⁻ = Φ (P + Q'/2) Φᵀ + Q'/2`` with the seed's Φ (same numbers as
    :func:`transition_matrix` + :func:`q_prime` + :func:`propagate_covariance`).

    ``q_rate``: the diagonal of ``q_prime(config, 1.0, n)`` (PSDs per state).
    """
    g, r_eS = gravity_terms
    return covariance_step_nb(
        np.ascontiguousarray(P, dtype=np.float64),
        float(tau_s),
        np.ascontiguousarray(C_b_e, dtype=np.float64),
        np.ascontiguousarray(f_ib_b, dtype=np.float64),
        np.ascontiguousarray(r_eb_e, dtype=np.float64),
        np.ascontiguousarray(g, dtype=np.float64),
        float(r_eS),
        np.ascontiguousarray(q_rate, dtype=np.float64),
        OMEGA_IE_RADPS,
    )


def propagate_clock(x: np.ndarray, tau_s: float) -> None:
    """Clock part of the state prediction in place: ``clk += τ · drift`` (the seed's 6.3)."""
    x[CLK] += tau_s * x[CLKD]


def systems_order(systems: Sequence[str]) -> tuple[str, ...]:
    """Clock systems in state order (reference first); QZSS shares the GPS clock."""
    from ..gnss.spp import clock_systems

    return clock_systems(tuple(systems))
