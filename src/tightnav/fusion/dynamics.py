"""Time propagation of the error state: Φ and Q assembled from the state layout's blocks.

The error-state vector is that of :class:`tightnav.fusion.layout.StateLayout` (the seed's 17
states, Groves' ``TC_KF_Epoch``, with optional scale factors, ISBs and per-item blocks).
Propagation (the seed's sections 6.1, 6.2, 6.4): the first-order transition matrix
``Φ ≈ I + F τ`` with

- ``Φ[ATT, ATT] = I − Ω_ie τ``, ``Φ[ATT, BG] = Ĉ_b^e τ``,
- ``Φ[VEL, ATT] = −τ [Ĉ_b^e f̂_ib^b ×]`` (F21), ``Φ[VEL, VEL] = I − 2 Ω_ie τ``,
  ``Φ[VEL, POS] = −τ · 2 ĝ / r_eS^e · r̂ᵀ / |r̂|`` (F23, gravity gradient with the geocentric
  radius of the ellipsoid at the latitude), ``Φ[VEL, BA] = Ĉ_b^e τ``,
- ``Φ[POS, VEL] = I τ``, ``Φ[CLK, CLKD] = τ``;
- with scale-factor states (the IMU model ``ω̃ = (I + diag s_g) ω + b_g``, the same for the
  accelerometers; corrected samples ``(ω̃ − b̂_g) / (1 + ŝ_g)`` per axis):
  ``Φ[ATT, SG] = Ĉ_b^e diag(ω̂_ib^b) τ``, ``Φ[VEL, SA] = Ĉ_b^e diag(f̂_ib^b) τ``;

every other block (clock ISBs, per-item blocks) is a random walk (Φ = I). The process noise is
diagonal, ``Q' = diag(S τ)`` with the PSD ``S`` of each block (:func:`process_noise_rate`), and
the covariance propagation ``P⁻ = Φ (P⁺ + Q'/2) Φᵀ + Q'/2``.

Compiled forms for compiled callers (the filter's prediction kernel,
:func:`tightnav.fusion.kernels.predict_blocks_nb`): :func:`transition_nb` (the one compiled Φ),
:func:`propagate_covariance_nb` and :func:`covariance_step_nb` (the two together). They take
the layout's :attr:`~tightnav.fusion.layout.StateLayout.kernel_index` instead of fixed indices.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numba import njit

from ..constants import OMEGA_IE_RADPS
from ..earth import OMEGA_IE_SKEW, gravity_ecef
from ..frames import ecef_to_geodetic, geocentric_radius
from ..options import Options
from .layout import StateLayout

__all__ = [
    "block_initial_sds",
    "block_psds",
    "covariance_step",
    "covariance_step_nb",
    "gravity_gradient_terms",
    "initial_covariance",
    "process_noise_rate",
    "propagate_covariance",
    "propagate_covariance_nb",
    "transition_matrix",
    "transition_nb",
]


def block_psds(options: Options) -> dict[str, float]:
    """The process-noise PSD of each state block of ``options`` (block names of
    :class:`~tightnav.fusion.layout.StateLayout`; ``ATT``: gyro noise, ``VEL``: accelerometer
    noise; ``ISB``: every ISB block) for :func:`process_noise_rate`."""
    i, f = options.imu, options.filter
    return {
        "ATT": i.gyro_noise_psd_rad2ps,
        "VEL": i.accel_noise_psd_m2ps3,
        "BA": i.accel_bias_psd_m2ps5,
        "BG": i.gyro_bias_psd_rad2ps3,
        "SA": i.scale_psd_ppm2ps * 1e-12,
        "SG": i.scale_psd_ppm2ps * 1e-12,
        "CLK": f.clock_phase_psd_m2ps,
        "CLKD": f.clock_freq_psd_m2ps3,
        "ISB": f.isb_psd_m2ps,
    }


def block_initial_sds(options: Options) -> dict[str, float | tuple[float, ...]]:
    """The initial 1σ of each state block of ``options`` for :func:`initial_covariance`."""
    i, f, s = options.imu, options.filter, options.init
    return {
        "ATT": s.init_att_sd_rad,
        "VEL": s.init_vel_sd_mps,
        "POS": s.init_pos_sd_m,
        "BA": i.init_accel_bias_sd_mps2,
        "BG": i.init_gyro_bias_sd_radps,
        "SA": i.init_accel_scale_sd_ppm * 1e-6,
        "SG": i.init_gyro_scale_sd_ppm * 1e-6,
        "CLK": f.init_clock_sd_m,
        "CLKD": f.init_clock_drift_sd_mps,
        "ISB": f.init_isb_sd_m,
    }


def process_noise_rate(layout: StateLayout, psd: Mapping[str, float]) -> np.ndarray:
    """The diagonal of Q' per second (n,): the PSD of each block from ``psd`` (block name ->
    PSD in the block's units² per second; ``ISB`` stands for every ISB block); blocks not named
    get 0 (the navigation blocks' PSDs are the IMU noise: ``ATT`` gyro, ``VEL`` accelerometer).
    """
    q = np.zeros(layout.n)
    for b in layout.blocks:
        key = "ISB" if b.name.startswith("ISB_") else b.name
        if key in psd:
            q[b.slice] = psd[key]
    return q


def initial_covariance(
    layout: StateLayout, sd: Mapping[str, float | tuple[float, ...]]
) -> np.ndarray:
    """Diagonal initial covariance P₀ (n, n) from the 1σ of each block (block name -> one value
    or one per state; ``ISB`` for every ISB block; blocks not named get 0)."""
    s = np.zeros(layout.n)
    for b in layout.blocks:
        key = "ISB" if b.name.startswith("ISB_") else b.name
        if key in sd:
            s[b.slice] = sd[key]
    return np.diag(s**2)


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
    layout: StateLayout,
    omega_ib_b: np.ndarray | None = None,
    gravity_terms: tuple[np.ndarray, float] | None = None,
) -> np.ndarray:
    """The seed's first-order transition matrix Φ (n × n) over ``tau_s`` (s), NumPy reference.

    ``C_b_e`` (3, 3) and ``r_eb_e`` (m) are the estimates at the start of the interval,
    ``f_ib_b`` (m/s², FRD) and ``omega_ib_b`` (rad/s; needed with scale-factor states) the
    corrected specific force and angular rate over it (module docstring).
    ``gravity_terms``: :func:`gravity_gradient_terms` precomputed (default: at ``r_eb_e``).
    """
    r = np.asarray(r_eb_e, dtype=np.float64)
    C = np.asarray(C_b_e, dtype=np.float64)
    f = np.asarray(f_ib_b, dtype=np.float64)
    g, r_eS = gravity_gradient_terms(r) if gravity_terms is None else gravity_terms
    A, V, P_, BA, BG = (layout[b] for b in ("ATT", "VEL", "POS", "BA", "BG"))
    Phi = np.eye(layout.n)
    Ct = C * tau_s
    Phi[A, A] -= OMEGA_IE_SKEW * tau_s
    Phi[A, BG] = Ct
    Phi[V, A] = -tau_s * _skew3(C @ f)
    Phi[V, V] -= 2.0 * OMEGA_IE_SKEW * tau_s
    rn = math.sqrt(float(r @ r))
    Phi[V, P_] = (-2.0 * tau_s / (r_eS * rn)) * np.outer(g, r)
    Phi[V, BA] = Ct
    Phi[P_, V] = np.eye(3) * tau_s
    if "SA" in layout:
        w = np.zeros(3) if omega_ib_b is None else np.asarray(omega_ib_b, dtype=np.float64)
        Phi[V, layout["SA"]] = Ct * f[None, :]
        Phi[A, layout["SG"]] = Ct * w[None, :]
    if layout.has_clock:
        Phi[layout.index("CLK"), layout.index("CLKD")] = tau_s
    return Phi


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
    w_b: np.ndarray,
    r: np.ndarray,
    g: np.ndarray,
    r_eS: float,
    w_ie: float,
    ix: np.ndarray,
) -> np.ndarray:
    """Compiled :func:`transition_matrix`: the seed's first-order Φ (n × n) over ``tau`` (s).

    ``C`` = Ĉ_b^e (3, 3) and ``r`` = r̂_eb^e (m) at the start of the step, ``f_b`` and ``w_b``
    the corrected specific force (m/s²) and angular rate (rad/s) over it (FRD; ``w_b`` only
    enters with scale-factor states), ``g`` gravity (m/s², ECEF) and ``r_eS`` the geocentric
    radius of the ellipsoid (m) there (:func:`gravity_gradient_terms`), ``w_ie`` the Earth rate
    (rad/s), ``ix`` the layout's ``kernel_index``. The one compiled Φ: of the covariance step
    (:func:`covariance_step_nb`) and of the smoother's epoch transition.
    """
    a, v, p, ba, bg, sa, sg, clk, clkd = (
        ix[0],
        ix[1],
        ix[2],
        ix[3],
        ix[4],
        ix[5],
        ix[6],
        ix[7],
        ix[8],
    )
    Phi = np.eye(n)
    # ATT/ATT: I − Ω_ie τ, VEL/VEL: I − 2 Ω_ie τ; Ω_ie = [[0, −w, 0], [w, 0, 0], [0, 0, 0]]
    Phi[a, a + 1] += w_ie * tau
    Phi[a + 1, a] -= w_ie * tau
    Phi[v, v + 1] += 2.0 * w_ie * tau
    Phi[v + 1, v] -= 2.0 * w_ie * tau
    fe0 = C[0, 0] * f_b[0] + C[0, 1] * f_b[1] + C[0, 2] * f_b[2]
    fe1 = C[1, 0] * f_b[0] + C[1, 1] * f_b[1] + C[1, 2] * f_b[2]
    fe2 = C[2, 0] * f_b[0] + C[2, 1] * f_b[1] + C[2, 2] * f_b[2]
    # VEL/ATT: −τ [Ĉ f ×]
    Phi[v, a + 1] = tau * fe2
    Phi[v, a + 2] = -tau * fe1
    Phi[v + 1, a] = -tau * fe2
    Phi[v + 1, a + 2] = tau * fe0
    Phi[v + 2, a] = tau * fe1
    Phi[v + 2, a + 1] = -tau * fe0
    rn = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    k = -2.0 * tau / (r_eS * rn)
    for i in range(3):
        for j in range(3):
            Phi[a + i, bg + j] = C[i, j] * tau  # ATT/BG
            Phi[v + i, ba + j] = C[i, j] * tau  # VEL/BA
            Phi[v + i, p + j] = k * g[i] * r[j]  # VEL/POS: gravity gradient
            if sa >= 0:
                Phi[v + i, sa + j] = C[i, j] * tau * f_b[j]  # VEL/SA
                Phi[a + i, sg + j] = C[i, j] * tau * w_b[j]  # ATT/SG
        Phi[p + i, v + i] = tau  # POS/VEL
    if clk >= 0:
        Phi[clk, clkd] = tau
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
    w_b: np.ndarray,
    r: np.ndarray,
    g: np.ndarray,
    r_eS: float,
    q_rate: np.ndarray,
    w_ie: float,
    ix: np.ndarray,
) -> np.ndarray:
    """Compiled :func:`covariance_step` (the seed's P⁻ = Φ(P + Q'/2)Φᵀ + Q'/2 over ``tau`` s)
    for compiled callers: ``C`` = C_b_e, ``f_b`` specific force (m/s²), ``w_b`` angular rate
    (rad/s), ``r`` position (m), ``g`` gravity (m/s²) and ``r_eS`` geocentric radius (m) there,
    ``q_rate`` the diagonal of Q' per second, ``w_ie`` Earth rate (rad/s), ``ix`` the layout's
    kernel index. Returns the new P (:func:`transition_nb`, then
    :func:`propagate_covariance_nb`)."""
    Phi = transition_nb(P.shape[0], tau, C, f_b, w_b, r, g, r_eS, w_ie, ix)
    return propagate_covariance_nb(P, Phi, q_rate, tau)


def covariance_step(
    P: np.ndarray,
    tau_s: float,
    C_b_e: np.ndarray,
    f_ib_b: np.ndarray,
    r_eb_e: np.ndarray,
    gravity_terms: tuple[np.ndarray, float],
    q_rate: np.ndarray,
    layout: StateLayout,
    omega_ib_b: np.ndarray | None = None,
) -> np.ndarray:
    """Compiled ``P⁻ = Φ (P + Q'/2) Φᵀ + Q'/2`` with the seed's Φ (same numbers as
    :func:`transition_matrix` + :func:`propagate_covariance` with ``Q' = diag(q_rate τ)``).

    ``q_rate``: :func:`process_noise_rate` of the layout (PSDs per state).
    """
    g, r_eS = gravity_terms
    w = np.zeros(3) if omega_ib_b is None else omega_ib_b
    return covariance_step_nb(
        np.ascontiguousarray(P, dtype=np.float64),
        float(tau_s),
        np.ascontiguousarray(C_b_e, dtype=np.float64),
        np.ascontiguousarray(f_ib_b, dtype=np.float64),
        np.ascontiguousarray(w, dtype=np.float64),
        np.ascontiguousarray(r_eb_e, dtype=np.float64),
        np.ascontiguousarray(g, dtype=np.float64),
        float(r_eS),
        np.ascontiguousarray(q_rate, dtype=np.float64),
        OMEGA_IE_RADPS,
        layout.kernel_index,
    )
