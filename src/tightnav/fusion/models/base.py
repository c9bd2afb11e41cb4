"""The measurement-model protocol of the filter, the row kinds and the lever-arm kinematics.

A measurement model (:class:`MeasurementModel`) is one source of measurements: GNSS
pseudoranges and range rates (:mod:`.pseudorange`), a position/velocity fix
(:mod:`.position_fix`), a zero-velocity update (:mod:`.zupt`), a non-holonomic constraint
(:mod:`.nhc`)… It yields its epochs (receiver time tags, GPS s) and, given the predicted
nominal state (:class:`NavSnapshot`), the linearised rows of one epoch as a
:class:`MeasurementSet` ``(dz, H, R, kind)`` — in the spirit of RTKLIB's one residual function
``(v, H, var)`` and pyins' ``Measurement.compute_matrices``. The engine
(:mod:`tightnav.fusion.engine`) merges the models' epochs, predicts to each, weights the rows
robustly, updates and records; it knows nothing of what the rows mean beyond their
:class:`Kind`: its unit, whether a receiver clock jump shifts all its rows alike (clock-jump
repair) and which innovation summary it belongs to.

Error conventions (:mod:`tightnav.fusion.layout`): ``x = estimate − truth`` for the navigation
states, ``truth − estimate`` for the IMU-error states; ``dz = measured − predicted ≈ H x``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ...earth import OMEGA_IE_E, OMEGA_IE_SKEW
from ..layout import StateLayout

__all__ = [
    "KINDS",
    "EpochOutcome",
    "Kind",
    "MeasurementModel",
    "MeasurementSet",
    "GridEpochs",
    "NavSnapshot",
    "ReceiverEpochs",
    "StateChange",
    "StateReset",
    "antenna_state",
    "cross3",
    "imu_state_from_antenna",
    "kind_code",
    "kinds_with",
    "register_kind",
]


@dataclass(frozen=True)
class Kind:
    """What the engine knows of a row kind."""

    name: str  #: e.g. ``pseudorange``
    code: int  #: the integer stored in :attr:`MeasurementSet.kind`
    unit: str  #: unit of the innovations (``m``, ``m/s``, ``rad/s``)
    #: a receiver clock jump shifts every row of this kind by the same amount (clock repair)
    clock_common: bool = False
    #: the per-epoch innovation summary the rows count in: ``"pr"`` (``innov_rms_pr``),
    #: ``"rr"`` (``innov_rms_rr``) or ``None`` (only in the per-run consistency report)
    summary: str | None = None
    #: rows of this kind are robustly weighted (IAE/M-LS) and gated (KF χ² gate)
    robust: bool = True


#: Every registered kind by code.
KINDS: dict[int, Kind] = {}


def register_kind(
    name: str,
    unit: str,
    *,
    clock_common: bool = False,
    summary: str | None = None,
    robust: bool = True,
) -> int:
    """Register a row kind (once per name; the same call again returns the same code)."""
    for k in KINDS.values():
        if k.name == name:
            if (k.unit, k.clock_common, k.summary, k.robust) != (
                unit,
                clock_common,
                summary,
                robust,
            ):
                raise ValueError(f"row kind {name!r} registered twice with different properties")
            return k.code
    code = len(KINDS)
    KINDS[code] = Kind(name, code, unit, clock_common, summary, robust)
    return code


_FLAGS: dict[tuple[tuple[str, object], ...], np.ndarray] = {}


def kinds_with(**props: object) -> np.ndarray:
    """A lookup table over the kind codes: ``kinds_with(clock_common=True)[ms.kind]`` is the
    mask of the rows of ``ms`` whose kind has those properties (cached; fast per epoch)."""
    key = (*props.items(), ("_n", len(KINDS)))  # the call sites' order: one entry each
    table = _FLAGS.get(key)
    if table is None:
        table = np.array(
            [all(getattr(KINDS[c], p) == v for p, v in props.items()) for c in range(len(KINDS))],
            dtype=bool,
        )
        _FLAGS[key] = table
    return table


def kind_code(name: str) -> int:
    """The code of the registered kind ``name``."""
    for k in KINDS.values():
        if k.name == name:
            return k.code
    raise KeyError(f"no row kind {name!r} (kinds: {', '.join(k.name for k in KINDS.values())})")


@dataclass
class StateReset:
    """States set to given values before an update (e.g. a loosely coupled fix's receiver
    clock, taken from SPP): ``x[index] = value``; their rows and columns of P are replaced by
    ``P_block`` (no correlation with the other states)."""

    index: np.ndarray | slice  #: (k,) state indices, or a slice of them
    value: np.ndarray  #: (k,)
    P_block: np.ndarray  #: (k, k)


@dataclass
class EpochOutcome:
    """What a model's optional ``after_update(k, flt, status)`` hook reports of a recorded
    epoch once the filter has been updated (e.g. an integer ambiguity fix): the row's status,
    and where the row is not the filter's state (a fix conditions it on the integers) its
    navigation state; the differential columns ``ratio``, ``num_fixed``, ``age_s``."""

    status: str
    #: ``(r_eb_e, v_eb_e, C_b_e, P_nav)`` of the row (None: the filter's state)
    nav: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
    ratio: float = math.nan  #: ratio-test statistic (NaN: no search)
    num_fixed: int = 0  #: double-differenced ambiguities fixed
    age_s: float = math.nan  #: age of the base data (s)


@dataclass
class StateChange:
    """A new state layout with the state vector and covariance carried over to it (per-item
    blocks added or removed between epochs, e.g. carrier-phase ambiguities; see
    :meth:`~tightnav.fusion.layout.StateLayout.transfer`), applied before an update."""

    layout: StateLayout
    x: np.ndarray  #: (n,) of ``layout``
    P: np.ndarray  #: (n, n)


@dataclass
class MeasurementSet:
    """Linearised measurements of one epoch: ``dz ≈ H x + noise``, ``noise ~ N(0, R)``."""

    dz: np.ndarray  #: (m,) innovations, measured − predicted (m, m/s, rad/s)
    H: np.ndarray  #: (m, n) Jacobian w.r.t. the error state
    R: np.ndarray  #: (m, m) measurement covariance
    kind: np.ndarray  #: (m,) :class:`Kind` code of each row
    sat: np.ndarray  #: (m,) what each row measures (a satellite id, ``pos_0`` …)
    #: satellites to report as used; None: the distinct ``sat`` of the accepted rows of the
    #: clock-common kinds (pseudoranges)
    num_sats: int | None = None
    #: states set before the update (None: none)
    reset: StateReset | None = None
    #: a new layout, state and covariance taken before the update (and before ``reset``);
    #: ``H`` has the columns of its layout (None: the layout stays)
    state: StateChange | None = None

    @property
    def m(self) -> int:
        """Number of rows."""
        return int(self.dz.shape[0])

    def select(self, keep: np.ndarray) -> MeasurementSet:
        """The rows where ``keep`` is true."""
        keep = np.asarray(keep, dtype=bool)
        return MeasurementSet(
            self.dz[keep],
            self.H[keep],
            self.R[np.ix_(keep, keep)],
            self.kind[keep],
            self.sat[keep],
            self.num_sats,
            self.reset,
            self.state,
        )


@dataclass
class NavSnapshot:
    """The predicted nominal state a model linearises about (read only by convention)."""

    t_gps_s: float  #: time of the state (GPS s)
    r_eb_e: np.ndarray  #: (3,) IMU position (m, ECEF)
    v_eb_e: np.ndarray  #: (3,) IMU velocity (m/s, ECEF)
    C_b_e: np.ndarray  #: (3, 3) body-to-ECEF
    #: (3,) corrected angular rate of the last IMU sample (rad/s, body)
    omega_ib_b: np.ndarray
    #: (3,) corrected specific force of the last IMU sample (m/s², body)
    f_ib_b: np.ndarray
    x: np.ndarray  #: (n,) state vector (clock, drift, ISB … non-zero between updates)
    P: np.ndarray  #: (n, n) covariance
    layout: StateLayout
    #: bias-corrected mean (f_ib_b, omega_ib_b) of the IMU samples ending in (t_a, t_b]
    mean_rates: Callable[[float, float], tuple[np.ndarray, np.ndarray]] = field(repr=False)


class MeasurementModel(Protocol):
    """One source of measurements (module docstring).

    ``name``: short label (``tc``, ``lc``, ``zupt``…); ``status``: the status of an epoch it
    updated (``tc``, ``lc``); ``records``: its epochs are output rows (a GNSS model) — the
    epochs of auxiliary models (ZUPT, NHC) update the state without a row of their own;
    ``clock_tagged``: its tags are receiver-clock times (a GNSS model), from which the engine
    predicts the receiver clock to the next tag. A model may also have
    ``after_update(k, flt, status) -> EpochOutcome | None``, called after each of its
    recorded epochs (status ``ins`` when nothing was accepted) before the row is stored.
    """

    name: str
    status: str
    records: bool
    clock_tagged: bool

    def epoch_tag(self, k: int) -> float | None:
        """Time tag (receiver time, GPS s) of epoch ``k`` (0, 1, …), None after the last."""
        ...

    def state_time(self, k: int, t_tag: float, clock_pred_m: float) -> float:
        """State time (GPS s) of epoch ``k``: the signal reception time for GNSS rows
        (``t_tag − clock_pred_m / c`` with the predicted receiver clock, m)."""
        ...

    def rows(self, k: int, t_tag: float, snap: NavSnapshot) -> MeasurementSet | None:
        """The rows of epoch ``k`` linearised about ``snap``; None when the epoch has none."""
        ...


class GridEpochs:
    """Epochs on the grid of multiples of ``step_s`` GPS s after ``t0_gps_s`` — the clock of
    the auxiliary models and of the output grid: tags in GPS time (not on the receiver
    clock), each epoch's state time its tag."""

    clock_tagged = False

    def __init__(self, step_s: float, t0_gps_s: float) -> None:
        self.step_s = float(step_s)
        self.t0 = math.floor(t0_gps_s / self.step_s) * self.step_s

    def epoch_tag(self, k: int) -> float | None:
        return self.t0 + (k + 1) * self.step_s

    def state_time(self, k: int, t_tag: float, clock_pred_m: float) -> float:
        return t_tag


class ReceiverEpochs:
    """Epochs of a GNSS model over observables ``self.gobs``
    (:class:`~tightnav.gnss.observables.GnssObservables`): its receiver time tags (GPS s);
    the model gives its own :meth:`state_time`."""

    gobs: Any

    @property
    def n_epochs(self) -> int:
        """Number of epochs of the observables."""
        return int(self.gobs.n_epochs)

    @property
    def epoch_tags(self) -> np.ndarray:
        """Receiver time tags of all epochs (GPS s)."""
        return self.gobs.t_rx_gps_s

    def epoch_tag(self, k: int) -> float | None:
        return float(self.gobs.t_rx_gps_s[k]) if k < self.gobs.n_epochs else None


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b``; written out in plain floats for two 3-vectors (np.cross is slow on those)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != (3,) or b.shape != (3,):
        return np.cross(a, b)
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def antenna_state(
    r_eb_e: np.ndarray,
    v_eb_e: np.ndarray,
    C_b_e: np.ndarray,
    omega_ib_b: np.ndarray,
    l_ba_b: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Antenna position (m) and velocity (m/s), ECEF, from the IMU state and the lever arm
    ``l_ba_b`` (body FRD, m); ``omega_ib_b`` (rad/s) the bias-corrected angular rate::

        r_ea^e = r_eb^e + C_b^e l,   v_ea^e = v_eb^e + C_b^e (ω_ib^b × l) − Ω_ie^e C_b^e l
    """
    Cl = C_b_e @ l_ba_b
    r_ea = r_eb_e + Cl
    v_ea = v_eb_e + C_b_e @ cross3(omega_ib_b, l_ba_b) - OMEGA_IE_SKEW @ Cl
    return r_ea, v_ea


def imu_state_from_antenna(
    r_ea_e: np.ndarray,
    v_ea_e: np.ndarray,
    C_b_e: np.ndarray,
    omega_ib_b: np.ndarray,
    l_ba_b: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`antenna_state`: IMU position (m) and velocity (m/s), ECEF, from the
    antenna's, ``r_eb = r_ea − C l``, ``v_eb = v_ea − C (ω_eb^b × l)`` with the body's rate
    relative to the Earth ``ω_eb^b = ω_ib^b − C_e^b ω_ie^e`` (the same as antenna_state's
    ``C (ω_ib × l) − Ω_ie C l``)."""
    w_eb = omega_ib_b - C_b_e.T @ OMEGA_IE_E
    r_eb = np.asarray(r_ea_e, dtype=np.float64) - C_b_e @ l_ba_b
    v_eb = np.asarray(v_ea_e, dtype=np.float64) - C_b_e @ np.cross(w_eb, l_ba_b)
    return r_eb, v_eb
