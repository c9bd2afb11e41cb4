"""Run configuration: a TOML file mapped key for key onto the options tree
(:class:`tightnav.options.Options`; ``tightnav run CONFIG.toml``).

Each TOML section is a section of the tree (``[gnss]``, ``[imu]``, ``[init]``, ``[filter]``,
``[output]``) and each key one of its options, with the same name, unit and default
(:mod:`tightnav.options` declares them once, with their limits); a few options may instead be
given in datasheet units (:data:`tightnav.options.ALIASES`: ``gyro_arw_deg_sqrt_h`` for
``gyro_noise_psd_rad2ps``, … — not both forms of one option). Every problem is a one-line
:class:`~tightnav.errors.ConfigError` naming the key (``filter.method: 'xyz' is not one of kf,
iae, mls``), or an :class:`~tightnav.errors.InputFileError` naming the file (and the line of a
TOML syntax error). Paths are relative to the configuration file's folder; input files must
exist. ``filter.chi2_gate = false`` switches the gate off. ``[imu.mapping]`` is the IMU file's
layout as the fields of :class:`tightnav.options.ImuMapping` (``comment = false``: no comment
marker); ``gnss.fixes`` is read as ``gnss.solution``, its earlier name.

Example (units in the names; :func:`schema` prints every key with its default)::

    [gnss]
    obs = "rover.obs"                     # RINEX observation file (required)
    nav = ["rover.nav"]                   # navigation file(s) (required)
    systems = ["G", "E"]
    elevation_mask_deg = 10.0
    iono = "klobuchar"                    # klobuchar | off | iono-free
    [imu]
    file = "imu.csv"                      # required for lc/tc
    lever_arm_m = [0.0, 0.0, -0.5]        # IMU -> antenna, body FRD
    gyro_arw_deg_sqrt_h = 0.3             # or gyro_noise_psd_rad2ps
    accel_vrw_mps_sqrt_h = 0.1
    gyro_bias_instability_deg_h = 10.0
    accel_bias_instability_mg = 0.1
    gyro_bias_sd_deg_h = 50.0             # initial bias uncertainty
    accel_bias_sd_mg = 3.0
    [init]
    alignment = "moving"                  # auto | moving | static | given
    [filter]
    mode = "tc"                           # spp | lc | tc
    method = "mls"                        # kf | iae | mls
    pseudorange_sd_m = 3.0
    [output]
    file = "solution.csv"
    rate_hz = 1.0                         # [every GNSS epoch]; or "imu"
    truth = "truth.csv"                   # error table against a reference
"""

from __future__ import annotations

import sys
from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .options import ALIASES, RATE_HZ_LIMITS, ImuOptions, Options, check_number, sections
from .tomlfile import read_toml

__all__ = [
    "RunConfig",
    "apply_overrides",
    "load_config",
    "load_imu_options",
    "parse_config",
    "schema",
]

#: A configuration is an :class:`~tightnav.options.Options` (read from a file: ``path`` set).
RunConfig = Options

#: Options whose file must exist (inputs); ``output.file`` is created.
_INPUT_FILES = {
    ("gnss", "obs"),
    ("gnss", "nav"),
    ("gnss", "solution"),
    ("gnss", "base_obs"),
    ("imu", "file"),
    ("imu", "calibration"),
    ("imu", "timetag"),
    ("output", "truth"),
}


def _keys(sec: str) -> dict[str, Any]:
    """The option fields of section ``sec`` by name."""
    return {f.name: f for f in fields(sections()[sec]) if f.metadata}


def _path(sec: str, key: str, v: Any, base: Path) -> Path:
    if not isinstance(v, str) or not v:
        raise ConfigError(f"{sec}.{key}: expected a file name (string)")
    p = Path(v)
    p = p if p.is_absolute() else base / p
    if (sec, key) in _INPUT_FILES and not p.is_file():
        raise ConfigError(f"{sec}.{key}: file not found: {p}")
    return p


#: Deprecated ``[output]`` booleans, folded into ``output.format`` with a notice on stderr.
_DEPRECATED_FORMAT_KEYS = ("kml", "geojson")


def _fold_deprecated_formats(table: dict[str, Any]) -> dict[str, Any]:
    """``[output] kml = true`` / ``geojson = true`` (the keys before ``format``) as formats."""
    old = [k for k in _DEPRECATED_FORMAT_KEYS if k in table]
    if not old:
        return table
    t = dict(table)
    fmts = t.get("format", ["csv"])
    if not isinstance(fmts, list):
        return {k: v for k, v in t.items() if k not in old}  # format's own check reports it
    fmts = list(fmts)
    for k in old:
        v = t.pop(k)
        if not isinstance(v, bool):
            raise ConfigError(f"output.{k}: expected true or false, got {type(v).__name__}")
        if v and k not in fmts:
            fmts.append(k)
    t["format"] = fmts
    listed = ", ".join(f'"{f}"' for f in fmts)
    print(
        f"tightnav: note: output.{' and output.'.join(old)} will go away; write "
        f"format = [{listed}] in [output]",
        file=sys.stderr,
    )
    return t


def _section(sec: str, table: Any, base: Path) -> dict[str, Any]:
    """The keyword arguments of section ``sec`` from its TOML table (aliases converted, paths
    resolved); the values are checked when the section is built."""
    if not isinstance(table, dict):
        raise ConfigError(f"{sec}: expected a table")
    if sec == "output":
        table = _fold_deprecated_formats(table)
    if sec == "gnss" and "fixes" in table:  # the earlier name of gnss.solution
        if "solution" in table:
            raise ConfigError("gnss: give solution or fixes (its earlier name), not both")
        table = {("solution" if k == "fixes" else k): v for k, v in table.items()}
    known = _keys(sec)
    aliases = {k: v for (s, k), v in ALIASES.items() if s == sec}
    for k in table:
        if k not in known and k not in aliases:
            allowed = ", ".join(sorted([*known, *aliases]))
            raise ConfigError(f"{sec}: unknown key {k!r} (allowed: {allowed})")
    kw: dict[str, Any] = {}
    for k, v in table.items():
        if k in aliases:
            target, convert = aliases[k]
            if target in table:
                raise ConfigError(f"{sec}: give {k} or {target}, not both")
            meta = known[target].metadata
            vals = v if isinstance(v, list) else [v]
            lo = meta["lo"]
            sign = {**meta, "lo": None if lo is None else 0.0, "hi": None, "unit": ""}
            sign["lo_open"] = lo is not None and (meta["lo_open"] or lo > 0.0)
            for x in vals:  # the alias obeys the sign rule of its option
                check_number(f"{sec}.{k}", x, sign)
            try:
                kw[target] = convert(v, table)
            except (TypeError, ValueError):  # e.g. a list where the alias takes one number
                raise ConfigError(f"{sec}.{k}: cannot use {v!r} (see tightnav options)") from None
            conv = kw[target] if isinstance(kw[target], tuple) else (kw[target],)
            for x in conv:  # and, converted, the limits of its option (declared once there)
                try:
                    check_number(f"{sec}.{target}", x, meta)
                except ConfigError as exc:
                    raise ConfigError(f"{sec}.{k}: {v} is outside the limits of {exc}") from None
            continue
        f = known[k]
        kind = f.metadata["kind"]
        if kind == "file":
            kw[k] = _path(sec, k, v, base)
        elif kind == "files":
            vs = v if isinstance(v, list) else [v]
            if not vs:
                raise ConfigError(f"{sec}.{k}: give at least one file")
            kw[k] = tuple(_path(sec, k, x, base) for x in vs)
        elif k == "chi2_gate" and isinstance(v, bool):
            if v:
                raise ConfigError("filter.chi2_gate: give the threshold (e.g. 10.83) or false")
            kw[k] = None
        elif (
            sec == "output"
            and k == "rate_hz"
            and isinstance(v, int | float)
            and not isinstance(v, bool)
        ):
            kw[k] = check_number("output.rate_hz", v, {**f.metadata, **RATE_HZ_LIMITS})
        elif isinstance(v, list):
            kw[k] = tuple(v)
        else:
            kw[k] = v
    return kw


def parse_config(
    doc: dict[str, Any], path: Path, *, pending: dict[str, Path] | None = None
) -> Options:
    """Validate a parsed TOML document; ``path`` is the file it came from (for relative paths).
    ``pending``: ``"section.key" -> path`` of files that a step before the run makes (the
    simulation of a Monte-Carlo run): they replace the document's values, unchecked for
    existence."""
    base = path.parent
    secs = sections()
    if pending:
        doc = {s: (dict(t) if isinstance(t, dict) else t) for s, t in doc.items()}
        for key in pending:
            sec, _, name = key.partition(".")
            if isinstance(doc.get(sec), dict):
                doc[sec].pop(name, None)
    for k in doc:
        if k not in secs:
            raise ConfigError(f"unknown section or key {k!r} (allowed: {', '.join(sorted(secs))})")
    if "gnss" not in doc:
        raise ConfigError("gnss: missing section [gnss]")
    kw = {s: _section(s, doc.get(s, {}), base) for s in secs}
    for key, p in (pending or {}).items():
        sec, _, name = key.partition(".")
        kw[sec][name] = p
    kw["output"].setdefault("file", base / "solution.csv")
    built = {s: secs[s](**kw[s]) for s in secs}
    opts = Options(**built, path=path)  # type: ignore[arg-type]
    _check_tree(opts)
    return opts


def _check_tree(opts: Options) -> None:
    """The checks across sections of a built configuration (a file's or with overrides)."""
    g, mode = opts.gnss, opts.filter.mode
    if g.solution is not None:
        if mode != "lc":
            raise ConfigError(f'gnss.solution: only with filter.mode = "lc" (mode is {mode!r})')
    else:
        if g.obs is None:
            raise ConfigError("gnss.obs: missing (required)")
        if not g.nav and not str(g.obs).lower().endswith(".ubx"):  # a UBX log has its own
            raise ConfigError("gnss.nav: missing (required)")
    f = opts.filter
    if f.iono_residual_sd_factor > 0.0:
        why = None
        if mode != "tc" or g.differential != "none":
            why = "tc on pseudoranges (filter.mode tc, gnss.differential none)"
        elif g.iono != "klobuchar":
            why = f'gnss.iono = "klobuchar" (it is {g.iono!r})'
        elif f.smoother:
            why = "no smoother (the states come and go with the satellites)"
        if why is not None:
            raise ConfigError(f"filter.iono_residual_sd_factor: only with {why}")
    if g.differential != "none":
        if mode not in ("lc", "tc"):
            raise ConfigError(
                f'gnss.differential: only with filter.mode = "lc" or "tc" (mode is {mode!r}; '
                "modes dgps and rtk are differential already)"
            )
        if g.solution is not None:
            raise ConfigError("gnss.differential: not with gnss.solution (its fixes are given)")
    if mode in ("dgps", "rtk") or g.differential != "none":
        if g.base_obs is None:
            why = f"mode {mode}" if mode in ("dgps", "rtk") else f"differential {g.differential}"
            raise ConfigError(f"gnss.base_obs: missing (required for {why})")
        if mode in ("dgps", "rtk"):
            return
    elif g.base_obs is not None:
        raise ConfigError(
            f'gnss.base_obs: only with filter.mode = "dgps" or "rtk", or gnss.differential '
            f'"code" or "phase" (mode is {mode!r})'
        )
    if mode != "spp" and opts.imu.file is None:
        raise ConfigError("imu.file: missing (required for filter.mode lc and tc)")


def apply_overrides(opts: Options, changes: dict[str, Any], base: Path) -> Options:
    """``opts`` with the options of ``changes`` (``"section.key" -> value`` as a TOML file
    would give it: the aliases of :data:`~tightnav.options.ALIASES`, lists, file names
    relative to the folder ``base``) replaced, checked key for key as when a configuration
    file is read (:func:`parse_config`; ``tightnav batch`` runs)."""
    secs = sections()
    per: dict[str, dict[str, Any]] = {}
    for key, v in changes.items():
        sec, _, name = key.partition(".")
        if not name:
            raise ConfigError(f"{key}: give the option as section.key (e.g. gnss.{key})")
        if sec not in secs:
            raise ConfigError(f"{key}: unknown section {sec!r} (allowed: {', '.join(secs)})")
        per.setdefault(sec, {})[name] = v
    flat: dict[str, Any] = {}
    for sec, table in per.items():
        if sec == "imu" and "bias_corr_time_s" not in table:  # what the aliases convert with
            table = {**table, "bias_corr_time_s": opts.imu.bias_corr_time_s}
        flat |= {f"{sec}.{k}": v for k, v in _section(sec, table, base).items()}
    new = opts.with_(flat)
    _check_tree(new)
    return new


def load_config(path: str | Path, *, pending: dict[str, Path] | None = None) -> Options:
    """Read and validate a run configuration TOML file (``pending``: as in
    :func:`parse_config`)."""
    p = Path(path)
    return parse_config(read_toml(p), p, pending=pending)


def load_imu_options(path: str | Path, **changes: Any) -> ImuOptions:
    """The ``[imu]`` section (with ``[imu.mapping]``) of a TOML file — a run configuration or
    a file with only that section; other sections are ignored. ``changes``: options set over
    the file's (e.g. ``file=...`` from the command line). Checked as in a run."""
    p = Path(path)
    doc = read_toml(p)
    if "imu" not in doc:
        raise ConfigError(f"imu: {p} has no [imu] section")
    kw = _section("imu", doc["imu"], p.parent)
    kw.update({k: v for k, v in changes.items() if v is not None})
    return ImuOptions(**kw)


def schema() -> str:
    """Every section and key with its default, unit, choices or limits and meaning (and the
    datasheet aliases)."""
    from .options import ImuMapping

    lines: list[str] = []
    tables: dict[str, Any] = {s: c for s, c in sections().items()}
    tables["imu.mapping"] = ImuMapping  # the IMU file's layout, a table inside [imu]
    for sec, cls in tables.items():
        lines.append(f"[{sec}]")
        for name, f in {f.name: f for f in fields(cls) if f.metadata}.items():
            m = f.metadata
            default = f.default if f.default is not MISSING else {}
            if isinstance(default, tuple):
                default = list(default)
            if isinstance(default, Path):
                default = str(default)
            unit = f" [{m['unit']}]" if m["unit"] else ""
            choices = f" ({' | '.join(m['choices'])})" if m["choices"] else ""
            if m["lo"] is not None and m["hi"] is not None:  # the plausibility limits
                lo_b, hi_b = "(" if m["lo_open"] else "[", ")" if m["hi_open"] else "]"
                choices += f" in {lo_b}{m['lo']:g}, {m['hi']:g}{hi_b}"
            lines.append(f"  {name} = {default!r}{unit}{choices}  {m['doc']}".rstrip())
        for (s, k), (target, _) in ALIASES.items():
            if s == sec:
                lines.append(f"  {k}: datasheet form of {target}")
    return "\n".join(lines)
