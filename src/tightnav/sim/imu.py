"""IMU sensor simulator: exact IMU of a trajectory plus the errors of :mod:`tightnav.imu.errors`.

- :func:`simulate_imu` — a :class:`~tightnav.sim.trajectory.Trajectory` (or an exact
  :class:`~tightnav.imu.data.ImuData`) and an :class:`~tightnav.imu.errors.ImuErrorModel` (or a
  preset name) to a measured IMU record, reproducible from an integer seed;
- :func:`write_simulated_imu` — the record as the canonical IMU CSV with the model and seed in
  its provenance lines;
- :func:`simulate_from_config` — the engine of ``tightnav simulate CONFIG.toml --out DIR``:
  trajectory (segments or a PVA file), IMU errors, truth CSV and IMU CSV.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..imu.data import ImuData
from ..imu.errors import PRESETS, ImuErrorModel, apply, preset, randomized
from ..options import check_number, limits
from .trajectory import (
    DEFAULT_T0_GPS_S,
    Accelerate,
    Climb,
    Segment,
    Start,
    Static,
    Stop,
    Straight,
    Trajectory,
    Turn,
    Wobble,
    build_trajectory,
    exact_imu,
    trajectory_from_file,
)

__all__ = [
    "SEGMENT_TYPES",
    "segments_from_config",
    "simulate_from_config",
    "simulate_from_toml",
    "simulate_imu",
    "write_simulated_imu",
]


def simulate_imu(
    source: Trajectory | ImuData,
    model: ImuErrorModel | str,
    seed: int | np.random.Generator | None = None,
    rate_hz: float = 100.0,
    randomize_constants: bool = False,
) -> ImuData:
    """Simulated IMU measurements (FRD, increments) of ``source`` with the errors of ``model``.

    ``source``: a trajectory (its exact IMU at ``rate_hz`` Hz is computed first) or an exact
    :class:`ImuData`. ``model``: an error model or a preset name (:data:`PRESETS`). ``seed``:
    integer (or numpy Generator) for every random number, so the same seed gives the same record.
    With ``randomize_constants`` the biases, scale factors and misalignments are drawn from
    normal distributions with the model's values as standard deviations (before the noise).
    ``meta`` records the model name, the seed and the drawn constants (JSON).
    """
    m = preset(model) if isinstance(model, str) else model
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    exact = exact_imu(source, rate_hz) if isinstance(source, Trajectory) else source
    if randomize_constants:
        m = randomized(m, rng)
    out = apply(exact, m, rng)
    out.meta["imu_error_model"] = m.name
    out.meta["imu_error_model_json"] = json.dumps(m.to_dict(), separators=(",", ":"))
    if not isinstance(seed, np.random.Generator):
        out.meta["seed"] = str(seed)
    return out


def write_simulated_imu(path: str | Path, imu: ImuData) -> None:
    """Write ``imu`` as the canonical IMU CSV (:func:`tightnav.imu.io.write_imu_csv`), with the
    simulator's provenance (error model as JSON, seed) as ``#`` comment lines."""
    from ..imu.io import write_imu_csv

    prov = ["generator: tightnav.sim.imu.simulate_imu"]
    for k in ("imu_error_model", "seed", "imu_error_model_json"):
        if k in imu.meta:
            prov.append(f"{k}: {imu.meta[k]}")
    write_imu_csv(path, imu, prov)


# --- configuration (TOML tables as dicts) ---------------------------------------------------------

#: Segment ``type`` names of a config and their dataclasses.
SEGMENT_TYPES: dict[str, type] = {
    "straight": Straight,
    "static": Static,
    "turn": Turn,
    "climb": Climb,
    "accelerate": Accelerate,
    "decelerate": Accelerate,
    "stop": Stop,
}


def _table(cfg: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    v = cfg.get(key, {})
    if not isinstance(v, dict):
        raise ConfigError(f"{where}{key}: expected a table")
    return v


def _build(cls: type, d: dict[str, Any], where: str) -> Any:
    import dataclasses

    names = {f.name for f in dataclasses.fields(cls)}
    for k in d:
        if k not in names:
            raise ConfigError(f"{where}: unknown key {k!r} (allowed: {', '.join(sorted(names))})")
    try:
        return cls(**d)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{where}: {e}") from None


def segments_from_config(items: list[dict[str, Any]]) -> list[Segment]:
    """Segments from a list of tables ``{type = "turn", duration_s = 30, angle_deg = 90, …}``.

    ``decelerate`` takes a positive ``delta_speed_mps`` and slows down by it.
    """
    if not isinstance(items, list) or not items:
        raise ConfigError("trajectory.segments: expected a non-empty list of tables")
    out: list[Segment] = []
    for i, it in enumerate(items):
        where = f"trajectory.segments[{i}]"
        if not isinstance(it, dict) or "type" not in it:
            raise ConfigError(f"{where}: expected a table with a 'type'")
        d = dict(it)
        kind = str(d.pop("type")).lower()
        if kind not in SEGMENT_TYPES:
            raise ConfigError(f"{where}.type: {kind!r} is not one of {', '.join(SEGMENT_TYPES)}")
        if kind == "decelerate" and "delta_speed_mps" in d:
            d["delta_speed_mps"] = -abs(float(d["delta_speed_mps"]))
        out.append(_build(SEGMENT_TYPES[kind], d, where))
    return out


def _rate(table: dict[str, Any], key: str, where: str, default: float) -> float:
    """``table[key]`` (default ``default``) checked as a simulator rate (Hz)."""
    return check_number(where, table.get(key, default), limits("sim_rate_hz"))


def _trajectory_from_config(tcfg: dict[str, Any], base: Path) -> Trajectory:
    rate = _rate(tcfg, "rate_hz", "trajectory.rate_hz", 100.0)
    allowed = {"rate_hz", "start", "segments", "wobble", "pva_file", "t0_gps_s"}
    for k in tcfg:
        if k not in allowed:
            raise ConfigError(
                f"trajectory: unknown key {k!r} (allowed: {', '.join(sorted(allowed))})"
            )
    if ("pva_file" in tcfg) == ("segments" in tcfg):
        raise ConfigError("trajectory: give exactly one of 'segments' or 'pva_file'")
    if "pva_file" in tcfg:
        p = Path(str(tcfg["pva_file"]))
        p = p if p.is_absolute() else base / p
        if not p.exists():
            raise ConfigError(f"trajectory.pva_file: no such file {p}")
        return trajectory_from_file(p, rate, float(tcfg.get("t0_gps_s", DEFAULT_T0_GPS_S)))
    s = dict(_table(tcfg, "start", "trajectory."))
    if "gps_week" in s or "gps_tow_s" in s:
        s["t_gps_s"] = float(s.pop("gps_week", 0)) * 604800.0 + float(s.pop("gps_tow_s", 0.0))
    start = _build(Start, s, "trajectory.start")
    wob = None
    if "wobble" in tcfg:
        wob = _build(Wobble, _table(tcfg, "wobble", "trajectory."), "trajectory.wobble")
    segments = segments_from_config(tcfg["segments"])
    for i, seg in enumerate(segments):  # before any node is allocated
        check_number(
            f"trajectory.segments[{i}].duration_s", seg.duration_s, limits("sim_duration_s")
        )
    total = float(sum(seg.duration_s for seg in segments))
    check_number("trajectory.segments (total duration_s)", total, limits("sim_duration_s"))
    try:
        return build_trajectory(segments, start, rate, wob)
    except ValueError as e:
        raise ConfigError(f"trajectory: {e}") from None


def _model_from_config(icfg: dict[str, Any]) -> ImuErrorModel:
    name = icfg.get("preset")
    errs = _table(icfg, "errors", "imu.")
    if name is not None:
        if name not in PRESETS:
            raise ConfigError(f"imu.preset: {name!r} is not one of {', '.join(PRESETS)}")
        d = PRESETS[name].to_dict()
    else:
        d = ImuErrorModel().to_dict()
    for k, v in errs.items():
        if k not in d or k == "name":
            raise ConfigError(f"imu.errors: unknown key {k!r}")
        d[k] = v
    if errs:
        d["name"] = f"{name or 'custom'} (modified)"
    try:
        return ImuErrorModel.from_dict(d)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"imu.errors: {e}") from None


def simulate_from_config(
    config: dict[str, Any],
    out_dir: str | Path,
    base_dir: str | Path | None = None,
    config_path: str | Path | None = None,
) -> dict[str, Path]:
    """Run a simulation described by ``config`` (a parsed TOML document) into ``out_dir``.

    Keys: ``seed`` (int); ``[trajectory]`` with ``rate_hz`` (node rate) and either
    ``segments = [{type = "straight" | "static" | "turn" | "climb" | "accelerate" |
    "decelerate" | "stop", duration_s = …, …}]`` with ``[trajectory.start]`` (``lat_deg``,
    ``lon_deg``, ``height_m``, ``heading_deg``, ``speed_mps``, ``gps_week`` + ``gps_tow_s`` or
    ``t_gps_s``) and optional ``[trajectory.wobble]``, or ``pva_file`` (relative to
    ``base_dir``); ``[imu]`` with ``preset``, ``rate_hz``, ``randomize_constants`` and
    ``[imu.errors]`` overriding model fields; ``[output]`` with ``truth_rate_hz`` (default 10)
    and ``imu_file`` / ``truth_file`` names. Writes ``truth.csv`` (solution CSV, mode
    ``truth``, with attitude) and ``imu.csv`` (canonical IMU CSV); returns their paths.
    Problems with the config raise :class:`ConfigError` naming the key, and so does an
    output that is one of the inputs (``config_path``, the PVA file, the navigation files) or
    another output (:func:`tightnav.io.paths.check_outputs`), before anything is written.
    """
    from ..io.paths import check_outputs
    from ..io.solution import make_provenance, write_solution_csv

    allowed = {"seed", "trajectory", "imu", "output", "gnss"}
    for k in config:
        if k not in allowed:
            raise ConfigError(f"unknown key {k!r} (allowed: {', '.join(sorted(allowed))})")
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    seed = config.get("seed", 0)
    if not isinstance(seed, int):
        raise ConfigError("seed: expected an integer")
    traj = _trajectory_from_config(_table(config, "trajectory", ""), base)
    icfg = _table(config, "imu", "")
    for k in icfg:
        if k not in {"preset", "rate_hz", "randomize_constants", "errors"}:
            raise ConfigError(f"imu: unknown key {k!r}")
    model = _model_from_config(icfg)
    imu_rate = _rate(icfg, "rate_hz", "imu.rate_hz", 100.0)
    ocfg = _table(config, "output", "")
    for k in ocfg:
        if k not in {"truth_rate_hz", "imu_file", "truth_file"}:
            raise ConfigError(f"output: unknown key {k!r}")
    out = Path(out_dir)
    imu_path = out / str(ocfg.get("imu_file", "imu.csv"))
    truth_path = out / str(ocfg.get("truth_file", "truth.csv"))
    outputs = {"output.imu_file": imu_path, "output.truth_file": truth_path}
    tcfg = _table(config, "trajectory", "")
    inputs: dict[str, Any] = {"config": config_path}
    if "pva_file" in tcfg:
        inputs["trajectory.pva_file"] = base / str(tcfg["pva_file"])
    if "gnss" in config:
        gcfg = _table(config, "gnss", "")
        outputs["gnss.obs_file"] = out / str(gcfg.get("obs_file", "gnss.obs"))
        if "base" in gcfg:
            bcfg = _table(gcfg, "base", "gnss.")
            outputs["gnss.base.obs_file"] = out / str(bcfg.get("obs_file", "base.obs"))
        navs = gcfg.get("nav", [])
        inputs["gnss.nav"] = [base / str(n) for n in (navs if isinstance(navs, list) else [navs])]
    check_outputs(outputs, inputs)
    out.mkdir(parents=True, exist_ok=True)
    imu = simulate_imu(traj, model, seed, imu_rate, bool(icfg.get("randomize_constants", False)))
    write_simulated_imu(imu_path, imu)
    truth_rate = _rate(ocfg, "truth_rate_hz", "output.truth_rate_hz", 10.0)
    step = 1.0 / truth_rate
    n = int(np.floor(traj.duration_s / step + 1e-6))
    truth = traj.resample(step * np.arange(n + 1))
    prov = make_provenance("simulate")
    prov["imu_error_model"] = model.name
    prov["seed"] = str(seed)
    write_solution_csv(truth_path, truth.to_solution("truth"), prov)
    paths = {"imu": imu_path, "truth": truth_path}
    if "gnss" in config:
        paths |= _simulate_gnss_from_config(
            _table(config, "gnss", ""), traj, outputs["gnss.obs_file"], base, seed,
            outputs.get("gnss.base.obs_file"),
        )  # fmt: skip
    return paths


def _simulate_gnss_from_config(
    gcfg: dict[str, Any],
    traj: Trajectory,
    obs_path: Path,
    base: Path,
    seed: int,
    base_path: Path | None = None,
) -> dict[str, Path]:
    """The ``[gnss]`` table: ``nav`` (file or list, relative to the config), ``rate_hz``
    (default 1), ``lever_arm_m`` (IMU → antenna, body FRD, default 0), ``obs_file`` (default
    ``gnss.obs``), ``[gnss.base]`` (a static base station: ``position_llh`` = [lat °, lon °,
    height m], ``seed`` (default seed + 1000), ``obs_file`` (default ``base.obs``); the
    rover's signals and noise, its own clock, no faults:
    :func:`tightnav.sim.gnss.base_config`); every other key is a
    :class:`~tightnav.sim.gnss.GnssSimConfig` field. Returns ``obs`` (and ``base``) paths."""
    import dataclasses

    from ..frames import geodetic_to_ecef
    from ..gnss.rinex.nav import read_nav
    from .gnss import GnssSimConfig, base_config, simulate_gnss, write_rinex

    own = {"nav", "rate_hz", "lever_arm_m", "obs_file", "base"}
    fields = {f.name for f in dataclasses.fields(GnssSimConfig)}
    for k in gcfg:
        if k not in own | fields:
            raise ConfigError(f"gnss: unknown key {k!r}")
    if "nav" not in gcfg:
        raise ConfigError("gnss: missing key 'nav' (broadcast navigation file(s))")
    navs = gcfg["nav"] if isinstance(gcfg["nav"], list) else [gcfg["nav"]]
    nav = read_nav([base / str(n) for n in navs])
    kwargs: dict[str, Any] = {
        k: (tuple(tuple(x) if isinstance(x, list) else x for x in v) if isinstance(v, list) else v)
        for k, v in gcfg.items()
        if k in fields
    }
    kwargs.setdefault("seed", seed)
    try:
        cfg = GnssSimConfig(**kwargs)
    except TypeError as e:
        raise ConfigError(f"gnss: {e}") from None
    rate = _rate(gcfg, "rate_hz", "gnss.rate_hz", 1.0)
    lever = np.asarray(gcfg.get("lever_arm_m", [0.0, 0.0, 0.0]), dtype=np.float64)
    if lever.shape != (3,):
        raise ConfigError("gnss.lever_arm_m: expected three numbers (body FRD, m)")
    n = int(np.floor(traj.duration_s * rate + 1e-6))
    tau = np.arange(n + 1) / rate
    r, v, _, C_b_e, w_eb_b = traj.evaluate_rel(tau)
    r_a = r + np.einsum("nij,j->ni", C_b_e, lever)
    v_a = v + np.einsum("nij,nj->ni", C_b_e, np.cross(w_eb_b, lever))
    b_llh = None
    if "base" in gcfg:
        bcfg = _table(gcfg, "base", "gnss.")
        for k in bcfg:
            if k not in {"position_llh", "seed", "obs_file"}:
                raise ConfigError(f"gnss.base: unknown key {k!r}")
        b_llh = bcfg.get("position_llh")
        if (
            not isinstance(b_llh, list)
            or len(b_llh) != 3
            or not all(isinstance(x, (int, float)) for x in b_llh)
            or not (-90.0 <= b_llh[0] <= 90.0 and -1e4 < b_llh[2] < 1e5)
        ):
            raise ConfigError(
                "gnss.base.position_llh: expected [latitude deg, longitude deg, height m]"
            )
        b_seed = bcfg.get("seed", seed + 1000)
        if not isinstance(b_seed, int):
            raise ConfigError("gnss.base.seed: expected an integer")
    t = traj.t_gps_s[0] + tau
    sim = simulate_gnss(nav, t, r_a, v_a, cfg)
    out = {"obs": write_rinex(obs_path, sim)}
    if b_llh is not None and base_path is not None:
        r_b = np.asarray(
            geodetic_to_ecef(np.radians(b_llh[0]), np.radians(b_llh[1]), float(b_llh[2])),
            dtype=np.float64,
        ).reshape(3)
        b_sim = simulate_gnss(nav, t, r_b, None, base_config(cfg, b_seed))
        out["base"] = write_rinex(base_path, b_sim, marker_name="BASE")
    return out


def simulate_from_toml(path: str | Path, out_dir: str | Path) -> dict[str, Path]:
    """:func:`simulate_from_config` on a TOML file; relative paths in it are relative to the
    file's folder. A missing or malformed file raises :class:`InputFileError` (with the line of
    a TOML syntax error)."""
    from ..tomlfile import read_toml

    p = Path(path)
    cfg = read_toml(p)
    return simulate_from_config(cfg, out_dir, base_dir=p.parent, config_path=p)
