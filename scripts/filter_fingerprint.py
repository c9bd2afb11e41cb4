"""Fingerprint of the filter's outputs, to show that a refactoring changes no figure.

Runs a fixed set of filter configurations on the seeded simulated drive
(:func:`tightnav.sim.scenario.mems_drive`) and on the shipped sample (``tightnav demo``), and
saves every output array of each run to an ``.npz`` file; ``--compare`` loads an earlier file
and prints, per run and array, whether they are bit-identical and the largest relative
difference otherwise (``|a − b| / max(|b|, 1e-300)`` over the finite values; NaN patterns must
match)::

    python scripts/filter_fingerprint.py --save /tmp/before.npz
    (change the code)
    python scripts/filter_fingerprint.py --compare /tmp/before.npz

Exit status 1 when any array differs by more than ``--rtol`` (default 1e-9) or changed shape.

``--scale column`` divides each difference by the largest magnitude of its column instead
(``|a − b| / max over the epochs of |b|``, per trailing index: per state, per axis, per
satellite…): a change of arithmetic that is right to the last bits (another order of the sums,
another solve) moves every figure by ~1e-16 of the magnitudes it is made of, and a figure that
crosses zero (a roll angle of 1e-5 rad in a column of ±0.05 rad, a bias near 0) then shows a
large relative difference that says nothing; its difference on the scale of its column does.
``--new FILE`` compares a saved fingerprint instead of running the cases again.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from tightnav.fusion.engine import run_lc, run_tc
from tightnav.sim.scenario import DRIVE_T0_GPS_S, mems_drive

T0 = DRIVE_T0_GPS_S


def _config(sc, method: str = "kf", **kw):  # noqa: ANN001, ANN202
    """The filter options of the scenario (the one place that builds them here)."""
    return sc.filter_options(method, **kw)


def _arrays(sol) -> dict[str, np.ndarray]:  # noqa: ANN001
    out = {}
    for name in sorted(vars(sol)):
        v = getattr(sol, name)
        if isinstance(v, np.ndarray):
            out[name] = v
        elif name in ("clock_jumps", "imu_gaps") and v:
            out[name] = np.asarray(v, dtype=np.float64)
    return out


def cases() -> dict[str, Callable[[], dict[str, np.ndarray]]]:
    """Run name -> function returning the run's output arrays."""
    sc = mems_drive(modelled_errors_only=True)
    sc_mems = mems_drive()
    sc_out = sc.with_gnss(outlier_fraction=0.05)
    sc_jump = sc.with_gnss(clock_jumps=((T0 + 100.0, 1e-3), (T0 + 200.5, -1e-3)))
    sc_two = sc.with_gnss(outages=((T0 + 120.0, T0 + 180.0, 2),))

    def tc(scn, method="kf", **kw):  # noqa: ANN001, ANN202
        def f() -> dict[str, np.ndarray]:
            run_kw = {k: kw.pop(k) for k in list(kw) if k in _RUN_KW}
            cfg = _config(scn, method, **kw)
            return _arrays(run_tc(scn.gobs, scn.nav, scn.imu, cfg, **run_kw))

        return f

    def lc(scn, method="kf", **kw):  # noqa: ANN001, ANN202
        def f() -> dict[str, np.ndarray]:
            run_kw = {k: kw.pop(k) for k in list(kw) if k in _RUN_KW}
            cfg = _config(scn, method, **kw)
            return _arrays(run_lc(scn.gobs, scn.nav, scn.imu, cfg, spp=scn.spp, **run_kw))

        return f

    return {
        "tc_kf": tc(sc, "kf", store_covariance=True),
        "tc_kf_full_mems": tc(sc_mems, "kf"),
        "tc_kf_outliers_gate": tc(sc_out, "kf", chi2_gate=10.83),
        "tc_iae_outliers": tc(sc_out, "iae"),
        "tc_mls_outliers": tc(sc_out, "mls"),
        "tc_clock_jumps": tc(sc_jump, "kf"),
        "tc_two_sats": tc(sc_two, "mls"),
        "tc_smoothed": tc(sc, "kf", smoother=True),
        "tc_10hz": tc(sc, "kf", output_rate_hz=10.0),
        "lc_kf": lc(sc, "kf", store_covariance=True),
        "lc_mls_outliers": lc(sc_out, "mls"),
        "lc_smoothed": lc(sc, "kf", smoother=True),
        "lc_two_sats_imu_rate": lc(sc_two, "kf", output_rate_hz="imu"),
        "demo": _demo,
        "run_tc_mls_10hz": lambda: _pipeline(method="mls", rate_hz=10.0),
        "run_lc_smoothed": lambda: _pipeline(mode="lc", smoother=True),
        "run_tc_static_align": lambda: _pipeline(alignment="static", static_s=50.0),
    }


_RUN_KW = ("store_covariance", "smoother", "output_rate_hz")


_SIM_DIR: list[Path] = []


def _sim_dir() -> Path:
    """The example set simulate-drive (`tightnav example`) simulated once into a temporary
    folder."""
    if not _SIM_DIR:
        from tightnav.cli import main as cli
        from tightnav.example import write_example

        d = Path(tempfile.mkdtemp(prefix="fingerprint_"))
        write_example("simulate-drive", d)
        with contextlib.redirect_stdout(io.StringIO()):
            rc = cli(["simulate", str(d / "simulate_drive.toml"), "--out", str(d / "sim_out")])
        if rc not in (0, None):
            raise SystemExit("simulate failed")
        _SIM_DIR.append(d)
    return _SIM_DIR[0]


def _pipeline(
    mode: str = "tc",
    method: str = "kf",
    rate_hz: float | None = None,
    smoother: bool = False,
    alignment: str = "moving",
    static_s: float = 60.0,
) -> dict[str, np.ndarray]:
    """``tightnav run`` of the example run_tc.toml's settings with changes; the CSV read back."""
    from tightnav.config import load_config
    from tightnav.io.solution import read_solution_csv
    from tightnav.pipeline import run

    d = _sim_dir()
    text = (d / "run_tc.toml").read_text()
    text = text.replace('mode = "tc"', f'mode = "{mode}"').replace(
        'method = "mls"', f'method = "{method}"'
    )
    text = text.replace("smoother = false", f"smoother = {str(smoother).lower()}")
    text = text.replace("rate_hz = 1.0", f"rate_hz = {rate_hz}" if rate_hz else "")
    text = text.replace('alignment = "moving"', f'alignment = "{alignment}"\nstatic_s = {static_s}')
    text = text.replace('format = ["csv", "kml"]', 'format = ["csv"]')
    cfg_path = d / f"run_{mode}_{method}_{rate_hz}_{smoother}_{alignment}.toml"
    cfg_path.write_text(text)
    res = run(load_config(cfg_path), d / "out.csv", command="fingerprint")
    s = read_solution_csv(d / "out.csv")
    lines = [ln.replace(str(d), "<dir>") for ln in res.lines]
    lines = [ln for ln in lines if not ln.endswith(" s") and not ln.startswith("wrote")]
    out = {"r": s.r_eb_e, "v": s.v_eb_e, "tow": s.gps_tow_s, "summary_lines": np.array(lines)}
    for name in ("rpy_rad", "sd_enu_m", "sd_v_enu_mps", "sd_rpy_rad"):
        if getattr(s, name) is not None:
            out[name] = getattr(s, name)
    for name, col in s.extra.items():
        if np.asarray(col).dtype.kind in "fi":
            out[f"extra.{name}"] = np.asarray(col, dtype=np.float64)
    return out


def _demo() -> dict[str, np.ndarray]:
    from tightnav.demo import run_demo
    from tightnav.io.solution import read_solution_csv

    out: dict[str, np.ndarray] = {}
    with tempfile.TemporaryDirectory() as d:
        run_demo(d)
        for p in sorted(Path(d).glob("demo_*.csv")):
            s = read_solution_csv(p)
            out[f"{p.stem}.r"] = s.r_eb_e
            if s.rpy_rad is not None:
                out[f"{p.stem}.rpy"] = s.rpy_rad
            if s.sd_enu_m is not None:
                out[f"{p.stem}.sd_enu"] = s.sd_enu_m
    return out


def _compare(
    new: dict[str, np.ndarray], old: np.lib.npyio.NpzFile, rtol: float, scale: str = "value"
) -> bool:
    ok = True
    keys = sorted(set(new) | set(old.files))
    worst: dict[str, float] = {}
    for k in keys:
        run = k.split("/")[0]
        if k not in new or k not in old.files:
            print(f"  {k}: only in {'old' if k in old.files else 'new'}")
            ok = False
            continue
        a, b = new[k], old[k]
        if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
            print(f"  {k}: shape/dtype {a.shape} {a.dtype} vs {b.shape} {b.dtype}")
            ok = False
            continue
        if a.dtype.kind not in "fc":
            same = bool(np.array_equal(a, b))
            worst[run] = max(worst.get(run, 0.0), 0.0 if same else np.inf)
            if not same:
                print(f"  {k}: values differ")
                ok = False
            continue
        if not np.array_equal(np.isnan(a), np.isnan(b)):
            print(f"  {k}: NaN pattern differs")
            ok = False
            worst[run] = np.inf
            continue
        f = np.isfinite(b)
        if scale == "column" and b.ndim >= 1 and b.shape[0] > 0:
            mag = np.where(f, np.abs(b), 0.0)  # NaN/inf entries do not set the scale
            ref = np.broadcast_to(mag.max(axis=0), b.shape)
        else:
            ref = np.abs(b)
        rel = float(np.max(np.abs(a[f] - b[f]) / np.maximum(ref[f], 1e-300), initial=0.0))
        worst[run] = max(worst.get(run, 0.0), rel)
        if rel > rtol:
            print(f"  {k}: max relative difference {rel:.3e}")
            ok = False
    for run, w in worst.items():
        print(f"{run:24s} " + ("bit-identical" if w == 0.0 else f"max rel. diff {w:.3e}"))
    return ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--save", type=Path, help="write the fingerprint to this .npz")
    g.add_argument("--compare", type=Path, help="compare with this earlier .npz")
    ap.add_argument("--rtol", type=float, default=1e-9)
    ap.add_argument("--only", help="comma-separated run names")
    ap.add_argument(
        "--scale",
        choices=("value", "column"),
        default="value",
        help="relative to each value (default) or to the largest magnitude of its column",
    )
    ap.add_argument("--new", type=Path, help="with --compare: a saved fingerprint, not a run")
    args = ap.parse_args(argv)
    if args.new is not None:
        if args.compare is None:
            ap.error("--new needs --compare")
        saved = np.load(args.new)
        return 0 if _compare({k: saved[k] for k in saved.files}, np.load(args.compare),
                             args.rtol, args.scale) else 1  # fmt: skip
    todo = cases()
    if args.only:
        todo = {k: v for k, v in todo.items() if k in args.only.split(",")}
    new: dict[str, np.ndarray] = {}
    for name, f in todo.items():
        for k, v in f().items():
            new[f"{name}/{k}"] = v
        print(f"ran {name}", file=sys.stderr)
    if args.save:
        np.savez_compressed(args.save, **new)
        print(f"saved {len(new)} arrays of {len(todo)} runs to {args.save}")
        return 0
    old = np.load(args.compare)
    if args.only:
        keep = {k for k in old.files if k.split("/")[0] in todo}
        old = {k: old[k] for k in keep}  # type: ignore[assignment]

        class _D(dict):
            files = sorted(keep)

        old = _D(old)  # type: ignore[assignment]
    return 0 if _compare(new, old, args.rtol, args.scale) else 1


if __name__ == "__main__":
    sys.exit(main())
