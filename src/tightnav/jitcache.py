"""Whether Numba's on-disk cache already holds the compiled kernels of a command.

The strapdown and filter kernels are compiled with ``cache=True``: the first run compiles them
and writes Numba's cache (an index file ``*.nbi`` and data files ``*.nbc`` per kernel, beside
the source or in Numba's user cache folder), later runs load them. :func:`compile_notice` looks
for those index files — where Numba itself will look for them — before a command runs, and
says on stderr that the kernels are being compiled when a kernel module has none: a notice,
so that a first run does not look hung. It never fails a command.

:func:`warm_cache` (``tightnav compile``) compiles them ahead, once per install: it runs the
paths of the commands of :data:`COMMAND_KERNELS` (tightly coupled with each robust method and
with the smoother, loosely coupled, INS only) on a short simulated drive, so that Numba writes
its cache with the signatures the commands use, and no later run compiles.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Iterable
from typing import TextIO

__all__ = ["COMMAND_KERNELS", "cold_modules", "compile_notice", "warm_cache"]

_FILTER = ("tightnav.ins.mechanization", "tightnav.fusion.kernels", "tightnav.fusion.dynamics")
#: The modules with compiled kernels each command runs.
COMMAND_KERNELS: dict[str, tuple[str, ...]] = {
    "ins": ("tightnav.ins.mechanization",),
    "run": _FILTER,
    "compare": _FILTER,
    "demo": _FILTER,
    "batch": _FILTER,
}

#: What the notice says.
NOTICE = "tightnav: compiling kernels (once, 30-60 s; `tightnav compile` does it ahead)"


def _index_paths(module_name: str) -> list[str]:
    """The cache index files of the cached Numba dispatchers of a module."""
    from numba.core.registry import CPUDispatcher

    mod = importlib.import_module(module_name)
    out = []
    for v in vars(mod).values():
        if isinstance(v, CPUDispatcher):
            cache_file = getattr(getattr(v, "_cache", None), "_cache_file", None)
            path = getattr(cache_file, "_index_path", None)
            if path:
                out.append(str(path))
    return out


def cold_modules(module_names: Iterable[str]) -> list[str]:
    """The modules (by name) with cached kernels none of which has its cache index file."""
    cold = []
    for name in module_names:
        paths = _index_paths(name)
        if paths and not any(os.path.exists(p) for p in paths):
            cold.append(name)
    return cold


def compile_notice(command: str | None, stream: TextIO | None = None) -> bool:
    """Print :data:`NOTICE` on ``stream`` (stderr) when a kernel module of ``command``
    (:data:`COMMAND_KERNELS`) has no compiled cache yet; returns whether it did. Any problem
    in looking (a Numba without these internals) means no notice."""
    modules = COMMAND_KERNELS.get(command or "")
    if not modules:
        return False
    try:
        cold = cold_modules(modules)
    except Exception:  # a notice only: never in the way of the command
        return False
    if cold:
        print(NOTICE, file=stream or sys.stderr, flush=True)
    return bool(cold)


def warm_cache() -> list[str]:
    """Compile (or load from Numba's cache) the kernels of every command of
    :data:`COMMAND_KERNELS` by running their paths on a 40 s simulated drive (module
    docstring); returns the kernel modules that still have no cache index afterwards (empty
    when all were written; not empty when the cache folder cannot be written)."""
    from .fusion.engine import run_lc, run_tc
    from .ins.mechanization import run_ins
    from .sim.scenario import mems_drive
    from .sim.trajectory import Straight, Turn

    sc = mems_drive((Straight(15.0), Turn(15.0, 90.0, bank_deg=5.0), Straight(10.0)))
    for method in ("kf", "iae", "mls"):
        run_tc(sc.gobs, sc.nav, sc.imu, sc.filter_options(method))
    opt = sc.filter_options("kf")
    run_tc(sc.gobs, sc.nav, sc.imu, opt, smoother=True)
    run_lc(sc.gobs, sc.nav, sc.imu, opt)
    tr = sc.trajectory
    run_ins(sc.imu, tr.r_eb_e[0], tr.v_eb_e[0], tr.C_b_e[0], float(tr.t_gps_s[0]))
    run_ins(sc.imu, tr.r_eb_e[0], tr.v_eb_e[0], tr.C_b_e[0], float(tr.t_gps_s[0]), True)
    modules = sorted({m for ms in COMMAND_KERNELS.values() for m in ms})
    return cold_modules(modules)
