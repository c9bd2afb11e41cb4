"""Integrity of a run: divergence detection with a reset from the GNSS fix, and the per-run
consistency report of the standardised innovations.

:class:`IntegrityMonitor` (a :class:`~tightnav.fusion.engine.Supervisor`) checks the filter
after each recorded epoch (``[integrity]`` options):

- the state and covariance are finite and the covariance's diagonal positive;
- the speed is below ``max_speed_mps`` and the predicted velocity change from the previous
  recorded epoch (the INS's own acceleration, before this epoch's correction) below
  ``max_accel_mps2`` (plausibility; an attitude gone wrong leaks gravity into it);
- the mean squared standardised innovation of the GNSS rows (the ``pr`` and ``rr`` summary
  kinds: pseudoranges, range rates, positions, velocities) over the last ``window_epochs``
  updated epochs is below ``max_nis`` (a filter
  whose prior disagrees with its measurements epoch after epoch has diverged: robust weights
  would otherwise keep rejecting the very measurements that could pull it back), and the
  robust weighting was starved (:func:`~tightnav.fusion.robust.starved_update`) in fewer than
  :data:`STARVED_EPOCHS` of them.

When a check fails and a fix exists at the epoch (SPP or the solution file), the filter is
reset from it (:meth:`~tightnav.fusion.filter.ErrorStateFilter.reset_navigation`): position
and velocity from the fix, roll and pitch kept, the heading from the GNSS course when moving
(else unknown until it moves: the heading aligner is re-armed), the receiver clock from SPP,
the covariance to the initial one. The row's status is ``reset`` and the run's ``events`` say
why. At most one reset per ``window_epochs`` epochs.

:class:`InnovationReport` accumulates, per row kind, the count, RMS and largest magnitude of
the standardised innovations ``δz / √(H P⁻ Hᵀ + R)`` over the run (nominal R, before robust
weighting): about 1 for each kind of a consistent filter.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..options import Options
from .initial import UNKNOWN_HEADING_SD_RAD, course_heading_sd
from .kernels import integrity_figures_nb
from .models.base import KINDS, kinds_with
from .models.position_fix import FixLookup

if TYPE_CHECKING:
    from .filter import ErrorStateFilter
    from .initial import HeadingAligner

__all__ = ["STARVED_EPOCHS", "STATUS_RESET", "InnovationReport", "IntegrityMonitor"]

#: Status of the row at which the filter was reset.
STATUS_RESET = "reset"
#: Starved updates (:func:`~tightnav.fusion.robust.starved_update`) in the window that mean
#: the state, not the measurements, is wrong.
STARVED_EPOCHS = 3


@dataclass
class InnovationReport:
    """Standardised innovations per row kind over a run (module docstring)."""

    _n: dict[str, int] = field(default_factory=dict)
    _sum_sq: dict[str, float] = field(default_factory=dict)
    _max_abs: dict[str, float] = field(default_factory=dict)
    _pending: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list, repr=False)

    def add(self, innov: np.ndarray | None, kind: np.ndarray | None) -> None:
        """Count the standardised innovations ``innov`` of kinds ``kind`` (one update; kept
        and summed in batches: a few µs per update)."""
        if innov is None or kind is None or innov.size == 0:
            return
        self._pending.append((innov, kind))
        if len(self._pending) >= 1024:
            self._flush()

    def _flush(self) -> None:
        if not self._pending:
            return
        innov = np.concatenate([p[0] for p in self._pending])
        kind = np.concatenate([p[1] for p in self._pending])
        self._pending.clear()
        ok = np.isfinite(innov)
        innov, kind = innov[ok], kind[ok]
        if not innov.size:
            return
        n = np.bincount(kind)
        sq = np.bincount(kind, weights=innov * innov)
        a = np.abs(innov)
        for code in np.flatnonzero(n).tolist():
            name = KINDS[code].name
            self._n[name] = self._n.get(name, 0) + int(n[code])
            self._sum_sq[name] = self._sum_sq.get(name, 0.0) + float(sq[code])
            self._max_abs[name] = max(self._max_abs.get(name, 0.0), float(a[kind == code].max()))

    @property
    def n(self) -> dict[str, int]:
        """Rows counted per kind."""
        self._flush()
        return self._n

    @property
    def max_abs(self) -> dict[str, float]:
        """Largest |standardised innovation| per kind."""
        self._flush()
        return self._max_abs

    def rms(self, kind: str) -> float:
        """RMS standardised innovation of ``kind`` (NaN when none)."""
        n = self.n.get(kind, 0)
        return math.sqrt(self._sum_sq[kind] / n) if n else math.nan

    def lines(self) -> list[str]:
        """One line per kind: rows, RMS, largest |value|."""
        return [
            f"{k:<12s} rows {self.n[k]:7d}  RMS {self.rms(k):5.2f}  max {self.max_abs[k]:7.1f}"
            for k in sorted(self.n)
        ]


_NONE = np.zeros(0)
_NO_KIND = np.zeros(0, dtype=np.int64)


def _gnss_summary() -> np.ndarray:
    """Lookup table: the GNSS row kinds (``pr`` and ``rr`` summaries)."""
    return kinds_with(summary="pr") | kinds_with(summary="rr")


class IntegrityMonitor:
    """Divergence detection and reset (module docstring).

    ``fixes``: the GNSS fixes to reset from (SPP's — with its receiver clock — or a solution
    file's), by receiver tag; ``P0``: the initial covariance the reset restores; ``aligner``:
    the heading aligner to re-arm when a reset leaves the heading unknown (or None).
    """

    event = STATUS_RESET

    def __init__(
        self,
        options: Options,
        fixes: FixLookup,
        P0: np.ndarray,
        aligner: HeadingAligner | None = None,
    ) -> None:
        o = options.integrity
        self.options = options
        self.fixes, self.P0, self.aligner = fixes, P0, aligner
        self.max_speed = o.max_speed_mps
        self.max_accel = o.max_accel_mps2
        self.max_nis = o.max_nis
        self.window = o.window_epochs
        self._nis: deque[float] = deque(maxlen=self.window)
        self._starved: deque[bool] = deque(maxlen=self.window)
        self._gnss = _gnss_summary()
        self._vel: slice | None = None  # the layout's VEL block, on the first epoch
        self._prev: tuple[float, np.ndarray] | None = None
        self._quiet = 0
        #: (t_rx GPS s, reason) of every reset
        self.resets: list[tuple[float, str]] = []

    def _reason(self, flt: ErrorStateFilter) -> str | None:
        """Why the filter looks diverged, or None."""
        sd = flt.sd
        t = sd.t_gps_s
        if self._vel is None:
            self._vel = flt.layout["VEL"]
        v_p, t_p = (self._prev[1], self._prev[0]) if self._prev is not None else (_NONE, 0.0)
        # the predicted motion since the previous epoch: the velocity before this epoch's
        # update (a large correction after an outage is no implausible acceleration)
        dv = flt.last_dx[self._vel] if flt.last_dx is not None else _NONE
        v, kind = flt.last_innov, flt.last_kind
        has_innov = v is not None and kind is not None
        fault, speed, acc, nis = integrity_figures_nb(
            flt.P, flt.x, sd.r_eb_e, sd.v_eb_e, t, v_p, t_p, dv,
            v if has_innov else _NONE, kind if has_innov else _NO_KIND, self._gnss,
        )  # fmt: skip
        if fault == 1:
            return "non-finite state or covariance"
        if fault == 2:
            return "covariance lost its positive diagonal"
        if speed > self.max_speed:
            return f"speed {speed:.1f} m/s above integrity.max_speed_mps = {self.max_speed:g}"
        if acc > self.max_accel:
            return (
                f"acceleration {acc:.1f} m/s² above integrity.max_accel_mps2 = {self.max_accel:g}"
            )
        if has_innov:
            if not math.isnan(nis):
                self._nis.append(nis)
            self._starved.append(flt.last_starved)
        n_starved = self._starved.count(True) if flt.last_starved or self._starved else 0
        if n_starved >= STARVED_EPOCHS and self._quiet <= 0:
            return (
                f"robust weights starved in {n_starved} of the last {len(self._starved)} "
                "epochs (the measurements agree with each other, not with the state)"
            )
        if len(self._nis) == self.window and self._quiet <= 0:
            nis = sum(self._nis) / len(self._nis)
            if nis > self.max_nis:
                return (
                    f"standardised innovations {math.sqrt(nis):.1f} RMS over {self.window} "
                    f"epochs (integrity.max_nis = {self.max_nis:g})"
                )
        return None

    def after_epoch(self, flt: ErrorStateFilter, t_tag: float) -> str | None:
        """Check the filter; reset it from the fix of this epoch when it diverged."""
        self._quiet -= 1
        why = self._reason(flt)
        self._prev = (flt.sd.t_gps_s, flt.sd.v_eb_e.copy())
        if why is None:
            return None
        got = self.fixes.get(t_tag)
        if got is None:
            return None  # nothing to reset from: wait for an epoch with a fix
        fx, k, sp = got
        r_a = fx.r_ea_e[k]
        v_a = fx.v_ea_e[k] if np.all(np.isfinite(fx.v_ea_e[k])) else np.zeros(3)
        ini = self.options.init
        motion = fx.course(k)
        course, yaw_sd = None, UNKNOWN_HEADING_SD_RAD
        if motion is not None and motion[1] >= ini.moving_speed_mps:
            course, yaw_sd = motion[0], course_heading_sd(ini, motion[1])
        clock = None
        if sp is not None and np.isfinite(sp.clock_m[k]):
            drift = float(sp.clock_drift_mps[k])
            clock = (
                float(sp.clock_m[k]),
                drift if math.isfinite(drift) else 0.0,
                {s: float(v[k]) for s, v in sp.isb_m.items() if np.isfinite(v[k])},
            )
        flt.reset_navigation(r_a, v_a, self.P0, course, yaw_sd, clock)
        if course is None and self.aligner is not None:
            self.aligner.known = False
        self._nis.clear()
        self._starved.clear()
        self._quiet = self.window
        self._prev = (flt.sd.t_gps_s, flt.sd.v_eb_e.copy())
        self.resets.append((t_tag, why))
        heading = (
            f"heading from the course {math.degrees(course):.0f} deg"
            if course is not None
            else "heading unknown until it moves"
        )
        return f"reset from the GNSS fix ({why}); {heading}"
