"""The filter's state layout: named blocks of the error-state vector, and index arrays for the
compiled kernels.

Every index into the state vector ``x`` and the covariance ``P`` comes from here; no other
module writes a bare state number. The blocks, in state order (0-based)::

    ATT   3  attitude error δψ (rad), ECEF axes:  Ĉ_b^e = (I + [δψ×]) C_b^e
    VEL   3  velocity error δv = v̂ − v (m/s), ECEF
    POS   3  position error δr = r̂ − r (m), ECEF
    BA    3  accelerometer bias correction (m/s²):   b_a = b̂_a + x[BA]
    BG    3  gyro bias correction (rad/s):            b_g = b̂_g + x[BG]
    SA    3  accelerometer scale-factor correction (optional): s_a = ŝ_a + x[SA]
    SG    3  gyro scale-factor correction (optional):          s_g = ŝ_g + x[SG]
    CLK   1  receiver clock c·dt_rx of the reference clock system (m), a total value
    CLKD  1  receiver clock drift c·ddt_rx (m/s), a total value
    ISB_s 1  inter-system bias of clock system ``s`` w.r.t. the reference (m), a total value
    …        per-item blocks added and removed between epochs (e.g. carrier ambiguities
             ``AMB_G05_L1``), total values, appended at the end

The navigation and IMU-error blocks (ATT … SG) are *errors* fed back after every update and
zero in between (:attr:`StateLayout.error_mask`); the clock, ISB and per-item blocks are the
estimates themselves. ATT, VEL and POS always come first (``NAV`` = the first 9 states) in
the layout of an INS filter; a GNSS-only filter (``ins=False``, e.g. the RTK filter of
:mod:`tightnav.fusion.rtk`) has no ATT/BA/BG blocks and declares its own (``POS``, ``VEL``)
as the first ``extra`` blocks, all total values.

Kernels receive :attr:`StateLayout.kernel_index`, the start index of each fixed block in the
order of :data:`KERNEL_BLOCKS` (−1 where a block is absent), instead of constants.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ATT",
    "BA",
    "BG",
    "KERNEL_BLOCKS",
    "NAV",
    "POS",
    "VEL",
    "Block",
    "StateLayout",
]

#: The navigation blocks, always the first nine states.
ATT = slice(0, 3)
VEL = slice(3, 6)
POS = slice(6, 9)
NAV = slice(0, 9)
#: The bias blocks, always right after the navigation blocks.
BA = slice(9, 12)
BG = slice(12, 15)

#: Fixed blocks in the order of :attr:`StateLayout.kernel_index`.
KERNEL_BLOCKS = ("ATT", "VEL", "POS", "BA", "BG", "SA", "SG", "CLK", "CLKD")
#: Blocks that are errors of the nominal state (fed back, then zero).
ERROR_BLOCKS = ("ATT", "VEL", "POS", "BA", "BG", "SA", "SG")


@dataclass(frozen=True)
class Block:
    """A named block of consecutive states."""

    name: str
    start: int
    size: int

    @property
    def slice(self) -> slice:
        """The block's slice of the state vector."""
        return slice(self.start, self.start + self.size)


class StateLayout:
    """Ordered named blocks of the error state (module docstring).

    ``clock_systems``: the receiver clock systems, reference first (one ISB block per further
    system); empty for a filter without clock states. ``scale_factors``: add the SA and SG
    blocks. ``extra``: further ``(name, size)`` blocks appended after the ISBs. ``ins``:
    False for a filter without strapdown (no ATT, VEL, POS, BA, BG blocks of its own).
    """

    def __init__(
        self,
        clock_systems: Sequence[str] = ("G",),
        *,
        scale_factors: bool = False,
        clock: bool = True,
        extra: Sequence[tuple[str, int]] = (),
        ins: bool = True,
    ) -> None:
        self.clock_systems = tuple(clock_systems) if clock else ()
        self.scale_factors = bool(scale_factors)
        self.ins = bool(ins)
        if scale_factors and not ins:
            raise ValueError("scale-factor states need an INS layout")
        names: list[tuple[str, int]] = []
        if ins:
            names += [("ATT", 3), ("VEL", 3), ("POS", 3), ("BA", 3), ("BG", 3)]
        if self.scale_factors:
            names += [("SA", 3), ("SG", 3)]
        if clock:
            names += [("CLK", 1), ("CLKD", 1)]
            names += [(f"ISB_{s}", 1) for s in self.clock_systems[1:]]
        names += [(str(n), int(k)) for n, k in extra]
        blocks: dict[str, Block] = {}
        i = 0
        for name, size in names:
            if name in blocks:
                raise ValueError(f"state block {name!r} given twice")
            if size < 1:
                raise ValueError(f"state block {name!r}: size {size} < 1")
            blocks[name] = Block(name, i, size)
            i += size
        self._blocks = blocks
        self._slices = {name: b.slice for name, b in blocks.items()}
        self.n = i
        self._extra = tuple((str(n), int(k)) for n, k in extra)
        #: start of each block of :data:`KERNEL_BLOCKS` (−1: absent), int64
        self.kernel_index = np.array(
            [blocks[b].start if b in blocks else -1 for b in KERNEL_BLOCKS], dtype=np.int64
        )
        mask = np.zeros(self.n, dtype=bool)
        for b in ERROR_BLOCKS if ins else ():  # a GNSS-only filter holds total values
            if b in blocks:
                mask[blocks[b].slice] = True
        #: True for the states that are errors of the nominal state (fed back, then zero)
        self.error_mask = mask

    # -- lookup --------------------------------------------------------------------------------

    def __contains__(self, name: object) -> bool:
        return name in self._blocks

    def __getitem__(self, name: str) -> slice:
        """The slice of block ``name`` (KeyError naming the blocks when absent)."""
        try:
            return self._slices[name]
        except KeyError:
            raise KeyError(f"no state block {name!r} (blocks: {', '.join(self._blocks)})") from None

    def index(self, name: str) -> int:
        """The first state index of block ``name``."""
        return self[name].start

    @property
    def blocks(self) -> tuple[Block, ...]:
        """All blocks in state order."""
        return tuple(self._blocks.values())

    @property
    def has_clock(self) -> bool:
        """True when the layout has receiver clock states."""
        return "CLK" in self._blocks

    @property
    def clock(self) -> slice:
        """The clock, drift and ISB states (a slice; empty without a clock)."""
        if not self.has_clock:
            return slice(self.n, self.n)
        return slice(self.index("CLK"), self.index("CLKD") + 1 + len(self.clock_systems) - 1)

    @property
    def isb(self) -> slice:
        """The ISB states of the clock systems after the reference, in their order."""
        if not self.has_clock:
            return slice(self.n, self.n)
        a = self.index("CLKD") + 1
        return slice(a, a + len(self.clock_systems) - 1)

    def isb_index(self, system: str) -> int:
        """State index of the ISB of clock system ``system`` (−1 for the reference system)."""
        if not self.clock_systems or system == self.clock_systems[0]:
            return -1
        return self.index(f"ISB_{system}")

    # -- blocks that come and go -----------------------------------------------------------------

    @property
    def extra_blocks(self) -> tuple[str, ...]:
        """The names of the ``extra`` blocks, in state order: those :meth:`with_blocks` can
        remove (in an INS layout the per-item blocks, e.g. ambiguities)."""
        return tuple(n for n, _ in self._extra)

    def with_blocks(
        self, add: Sequence[tuple[str, int]] = (), remove: Sequence[str] = ()
    ) -> StateLayout:
        """A new layout with the per-item blocks ``add`` appended and ``remove`` dropped (only
        blocks beyond the fixed ones can be removed)."""
        base = {b.name for b in self.blocks} - {n for n, _ in self._extra}
        for name in remove:
            if name in base:
                raise ValueError(f"state block {name!r} is fixed and cannot be removed")
            if name not in self._blocks:
                raise KeyError(f"no state block {name!r}")
        drop = set(remove)
        extra = [(n, k) for n, k in self._extra if n not in drop] + list(add)
        return StateLayout(
            self.clock_systems or ("G",),
            scale_factors=self.scale_factors,
            clock=self.has_clock,
            extra=extra,
            ins=self.ins,
        )

    def transfer(
        self, x: np.ndarray, P: np.ndarray, new: StateLayout, init_var: dict[str, float]
    ) -> tuple[np.ndarray, np.ndarray]:
        """``x`` and ``P`` of this layout carried over to ``new``: blocks of both keep their
        values and covariances (cross terms included); a block only in ``new`` starts at 0 with
        variance ``init_var[name]`` and no correlation."""
        xn = np.zeros(new.n)
        Pn = np.zeros((new.n, new.n))
        old_idx: list[int] = []
        new_idx: list[int] = []
        for b in new.blocks:
            if b.name in self._blocks:
                old_idx.extend(
                    range(self._blocks[b.name].start, self._blocks[b.name].start + b.size)
                )
                new_idx.extend(range(b.start, b.start + b.size))
            else:
                if b.name not in init_var:
                    raise KeyError(f"transfer: no initial variance for new block {b.name!r}")
                Pn[b.slice, b.slice] = np.eye(b.size) * init_var[b.name]
        o = np.array(old_idx, dtype=np.int64)
        m = np.array(new_idx, dtype=np.int64)
        xn[m] = x[o]
        Pn[np.ix_(m, m)] = P[np.ix_(o, o)]
        return xn, Pn

    def __repr__(self) -> str:
        return "StateLayout(" + ", ".join(f"{b.name}:{b.size}" for b in self.blocks) + ")"
