"""Output paths checked before anything is written: no command overwrites a file it reads,
and no two outputs of one command are the same file.

Every command that writes (``run``, ``compare``, ``spp``, ``ins``, ``evaluate --json``,
``allan --json/--plot``, ``calibrate --out``, ``simulate --out``) calls :func:`check_outputs`
with its outputs and its inputs, each under the name the user knows it by (the option or
configuration key). Two paths are the same file when they resolve to the same absolute path
or, both existing, :func:`os.path.samefile` says so (a hard link, a symbolic link, a
case-insensitive file system).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path

from ..errors import ConfigError

__all__ = ["check_outputs", "same_file"]

PathLike = str | Path
PathSpec = PathLike | Iterable[PathLike] | None


def same_file(a: PathLike, b: PathLike) -> bool:
    """Whether the paths ``a`` and ``b`` name the same file (module docstring)."""
    pa, pb = Path(a), Path(b)
    try:
        if pa.exists() and pb.exists():
            return os.path.samefile(pa, pb)
    except OSError:
        pass
    return pa.resolve() == pb.resolve()


def _named(paths: Mapping[str, PathSpec]) -> list[tuple[str, Path]]:
    out: list[tuple[str, Path]] = []
    for name, spec in paths.items():
        if spec is None:
            continue
        items = [spec] if isinstance(spec, str | Path) else list(spec)
        out += [(name, Path(p)) for p in items]
    return out


def check_outputs(outputs: Mapping[str, PathSpec], inputs: Mapping[str, PathSpec]) -> None:
    """Raise :class:`~tightnav.errors.ConfigError` when an output is one of the inputs or two
    outputs are the same file. ``outputs``/``inputs``: name (option or key) -> a path, several
    paths, or None (not used)."""
    outs, ins = _named(outputs), _named(inputs)
    for k, (name, path) in enumerate(outs):
        for in_name, in_path in ins:
            if same_file(path, in_path):
                raise ConfigError(
                    f"{name}: {path} is the input {in_name} ({in_path}); refusing to overwrite "
                    "an input, choose another output name"
                )
        for other_name, other in outs[:k]:
            if same_file(path, other):
                raise ConfigError(
                    f"{name}: {path} is also the output {other_name}; give the outputs "
                    "different names"
                )
