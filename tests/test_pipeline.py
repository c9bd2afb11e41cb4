"""Configuration-driven runs (:mod:`tightnav.pipeline`): the IMU file streamed in chunks."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from tightnav import pipeline
from tightnav.cli import main
from tightnav.config import load_config
from tightnav.io.solution import read_solution_csv


def _simulation(root: Path) -> Path:
    """The example simulation in ``root`` (`tightnav example simulate-drive`)."""
    ex = root / "examples"
    assert main(["example", "simulate-drive", "--out", str(ex)]) == 0
    text = (ex / "run_tc.toml").read_text().replace('format = ["csv", "kml"]', 'format = ["csv"]')
    (ex / "run_tc.toml").write_text(text)
    assert main(["simulate", str(ex / "simulate_drive.toml"), "--out", str(ex / "sim_out")]) == 0
    return ex


@pytest.fixture(scope="module")
def example(tmp_path_factory) -> Path:
    return _simulation(tmp_path_factory.mktemp("pipeline"))


def test_streamed_imu_equals_one_chunk(example: Path, monkeypatch, capsys) -> None:
    """The example run with the IMU file read in chunks of 1000 lines: the same solution as in
    one chunk, holding a fraction of the samples; the summary says how many."""
    cfg = load_config(example / "run_tc.toml")
    monkeypatch.setattr(pipeline, "IMU_CHUNK_ROWS", 10**7)
    whole = pipeline.run(cfg, example / "whole.csv")
    monkeypatch.setattr(pipeline, "IMU_CHUNK_ROWS", 1000)
    part = pipeline.run(cfg, example / "part.csv")
    a, b = read_solution_csv(example / "whole.csv"), read_solution_csv(example / "part.csv")
    np.testing.assert_array_equal(a.r_eb_e, b.r_eb_e)
    np.testing.assert_array_equal(a.rpy_rad, b.rpy_rad)
    m = re.search(r"held at most: (\d+) of (\d+) read", part.summary())
    assert m is not None, part.summary()
    n_held, n_read = int(m.group(1)), int(m.group(2))
    # the drive starts with 60 s at rest and a moving alignment: the start search's head
    # doubles from 60 s to 120 s (12 000 samples), then about two chunks are held
    assert n_read > 50_000 and n_held <= 12_000 + 2 * 1000, m.group(0)
    m1 = re.search(r"held at most: (\d+) of (\d+) read", whole.summary())
    assert m1 is not None and int(m1.group(1)) == int(m1.group(2)) == n_read


def test_imu_gap_is_reported(example: Path, capsys) -> None:
    """0.5 s of IMU rows removed from the file: bridged and said, with where and how long."""
    imu_csv = example / "sim_out" / "imu.csv"
    lines = imu_csv.read_text().splitlines(keepends=True)
    head = next(i for i, ln in enumerate(lines) if not ln.startswith("#")) + 1
    k = head + 30_000
    gap_csv = example / "sim_out" / "imu_gap.csv"
    gap_csv.write_text("".join(lines[:k] + lines[k + 50 :]))
    text = (example / "run_tc.toml").read_text().replace("sim_out/imu.csv", "sim_out/imu_gap.csv")
    (example / "run_gap.toml").write_text(text)
    res = pipeline.run(load_config(example / "run_gap.toml"), example / "gap.csv")
    gaps = [ln for ln in res.lines if "IMU gap" in ln]
    assert len(gaps) == 1 and "0.510 s" in gaps[0] and "bridged" in gaps[0], res.summary()
    assert any("1 gaps longer than" in ln for ln in res.lines), res.summary()


def test_truth_gives_the_error_table_and_plot(example: Path) -> None:
    """``[output] truth``: the seed's error table in the summary (and the errors PNG with
    plots), the same figures as ``tightnav evaluate`` of the written file."""
    from tightnav.evaluate import evaluate_files

    pytest.importorskip("matplotlib")
    text = (example / "run_tc.toml").read_text() + "plots = true\n"
    (example / "run_truth.toml").write_text(text)
    cfg = load_config(example / "run_truth.toml")
    assert cfg.output.truth == example / "sim_out" / "truth.csv"
    res = pipeline.run(cfg, example / "truth_run.csv")
    out = res.summary()
    assert "against" in out and "hRMS" in out
    row = next(ln for ln in out.splitlines() if ln.startswith("tc-mls"))
    ref = evaluate_files(example / "truth_run.csv", truth_path=cfg.output.truth)
    assert f"{ref.rms_h_m:.4f}" in row
    assert res.files["plot_errors"].read_bytes()[:4] == b"\x89PNG"


def test_bad_imu_line_mid_run_is_a_one_line_error(example: Path, capsys) -> None:
    """A malformed IMU line far into the file (met while the filter runs, in a later chunk):
    exit 2, one line naming the file and line, no traceback."""
    imu_csv = example / "sim_out" / "imu.csv"
    lines = imu_csv.read_text().splitlines(keepends=True)
    k = 40_000
    fields = lines[k].split(",")
    fields[3] = "nan"
    bad = example / "sim_out" / "imu_bad.csv"
    bad.write_text("".join(lines[:k] + [",".join(fields)] + lines[k + 1 :]))
    text = (example / "run_tc.toml").read_text().replace("sim_out/imu.csv", "sim_out/imu_bad.csv")
    (example / "run_bad.toml").write_text(text)
    capsys.readouterr()
    code = main(["run", str(example / "run_bad.toml")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert f"imu_bad.csv:{k + 1}" in err and "not a finite number" in err, err


def test_imu_rate_rows_are_written_block_by_block(example: Path) -> None:
    """``rate_hz = "imu"``: the CSV gets every row as the filter finishes it (written block by
    block), the run keeps the epochs; the summary says how many rows of each."""
    text = (example / "run_tc.toml").read_text().replace("rate_hz = 1.0", 'rate_hz = "imu"')
    (example / "run_fast.toml").write_text(text)
    res = pipeline.run(load_config(example / "run_fast.toml"), example / "fast.csv")
    written = read_solution_csv(example / "fast.csv")
    m = re.search(r"(\d+) rows written, (\d+) of them INS-predicted", res.summary())
    assert m is not None, res.summary()
    assert int(m.group(1)) == written.gps_tow_s.size > 50_000
    n_epochs = int(m.group(1)) - int(m.group(2))
    assert len(res.solution) == n_epochs and 500 < n_epochs < 620  # moving from ~62 s
    assert int(np.count_nonzero(written.mode == "tc")) == n_epochs


def test_compare_variants_table(example: Path, capsys) -> None:
    """``tightnav compare``: every variant run and written, the seed's table against the
    configuration's truth; the filters far better than SPP; mistakes are one-line errors."""
    out = example / "cmp"
    code = main(["compare", str(example / "run_tc.toml"), "--variants", "spp,lc-kf,tc-kf,tc-mls",
                 "--out-dir", str(out)])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0, text
    lines = text.splitlines()
    i = next(i for i, ln in enumerate(lines) if ln.startswith("solution") and "max-e" in ln)
    rows = {ln.split()[0]: ln.split() for ln in lines[i + 1 : i + 5]}
    assert set(rows) == {"spp", "lc-kf", "tc-kf", "tc-mls"}
    hrms = {k: float(v[10]) for k, v in rows.items()}
    assert hrms["tc-mls"] < 0.6 * hrms["spp"] and hrms["lc-kf"] < 0.6 * hrms["spp"]
    for v in rows:
        assert (out / f"solution_tc_{v}.csv").exists()
    # velocity and attitude against the simulation's truth: the filters' attitude within 1°
    j = next(i for i, ln in enumerate(lines) if "rms-roll" in ln)
    att = {ln.split()[0]: ln.split() for ln in lines[j + 1 : j + 5]}
    assert att["spp"][5] == "-" and float(att["tc-kf"][7]) < 1.0
    assert main(["compare", str(example / "run_tc.toml"), "--variants", "tc-xyz"]) == 2
    assert "tc-xyz" in capsys.readouterr().err


def test_smoothed_rows_at_the_imu_rate(example: Path) -> None:
    """``smoother = true`` with ``rate_hz = "imu"``: the smoothed epochs and rows between them
    from the smoothed states (module fusion.densify), written block by block; more accurate
    than the forward rows at the same rate."""
    from tightnav.evaluate import evaluate_files

    base = (example / "run_tc.toml").read_text().replace("rate_hz = 1.0", 'rate_hz = "imu"')
    base = base.replace('format = ["csv", "kml"]', 'format = ["csv"]')
    rms = {}
    for smooth in ("false", "true"):
        name = f"dense_{smooth}"
        (example / f"{name}.toml").write_text(
            base.replace("smoother = false", f"smoother = {smooth}")
        )
        res = pipeline.run(load_config(example / f"{name}.toml"), example / f"{name}.csv")
        if smooth == "true":
            assert "smoothed rows between the epochs" in res.summary()
        table = evaluate_files(example / f"{name}.csv", truth_path=example / "sim_out/truth.csv")
        assert table.n_evaluated > 50_000
        rms[smooth] = table.rms_h_m
    print(
        f"\n[figure] IMU-rate rows: forward hRMS {rms['false']:.3f} m, smoothed {rms['true']:.3f} m"
    )
    assert rms["true"] < 0.8 * rms["false"]


def _bad_imu_config(example: Path, name: str) -> Path:
    """``rate_hz = "imu"`` (rows streamed block by block) on an IMU file with a malformed line
    at 40 000, met after thousands of rows have been written."""
    imu_csv = example / "sim_out" / "imu.csv"
    lines = imu_csv.read_text().splitlines(keepends=True)
    fields = lines[40_000].split(",")
    fields[3] = "nan"
    bad = example / "sim_out" / "imu_bad_stream.csv"
    bad.write_text("".join(lines[:40_000] + [",".join(fields)] + lines[40_001:]))
    text = (example / "run_tc.toml").read_text().replace("rate_hz = 1.0", 'rate_hz = "imu"')
    text = text.replace("sim_out/imu.csv", "sim_out/imu_bad_stream.csv")
    cfg = example / name
    cfg.write_text(text)
    return cfg


def test_failure_mid_run_keeps_the_previous_output(example: Path, capsys) -> None:
    """A bad IMU line met while rows are streamed to the CSV: exit 2, the previous output is
    byte-identical, no partial or temporary file is left, and the message says so."""
    cfg = _bad_imu_config(example, "run_bad_stream.toml")
    out = example / "kept" / "sol.csv"
    out.parent.mkdir()
    previous = b"# an earlier run\nmode\nkept\n"
    out.write_bytes(previous)
    capsys.readouterr()
    code = main(["run", str(cfg), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    assert "imu_bad_stream.csv:40001" in err and err.endswith("; previous sol.csv kept"), err
    assert out.read_bytes() == previous
    assert sorted(p.name for p in out.parent.iterdir()) == ["sol.csv"]


def test_internal_error_mid_run_writes_nothing(example: Path, monkeypatch, capsys) -> None:
    """An exception thrown after some blocks have been written (injected into the writer):
    exit 3, no CSV at all where there was none (no well-formed partial file)."""
    from tightnav.io import solution

    real_write = solution.SolutionCsvWriter.write

    def failing_write(self, sol) -> None:
        if self.n_rows > 5000:
            raise RuntimeError("injected")
        real_write(self, sol)

    monkeypatch.setattr(solution.SolutionCsvWriter, "write", failing_write)
    text = (example / "run_tc.toml").read_text().replace("rate_hz = 1.0", 'rate_hz = "imu"')
    (example / "run_inject.toml").write_text(text)
    out = example / "inject" / "sol.csv"
    capsys.readouterr()
    code = main(["run", str(example / "run_inject.toml"), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 3, err
    assert "RuntimeError: injected; sol.csv not written" in err, err
    assert list(out.parent.iterdir()) == []


def test_output_point_antenna(example: Path) -> None:
    """``[output] point = "antenna"``: every row's position is the IMU's moved by the lever arm
    (IMU → antenna, body FRD) through the row's attitude; velocity and attitude unchanged."""
    from tightnav.frames import C_e_n, ecef_to_geodetic
    from tightnav.rotation import euler321_to_dcm

    text = (example / "run_tc.toml").read_text()
    (example / "run_ant.toml").write_text(
        text.replace("[output]\n", '[output]\npoint = "antenna"\n')
    )
    cfg = load_config(example / "run_ant.toml")
    assert cfg.output.point == "antenna"
    pipeline.run(load_config(example / "run_tc.toml"), example / "imu_point.csv")
    pipeline.run(cfg, example / "ant_point.csv")
    imu, ant = (
        read_solution_csv(example / "imu_point.csv"),
        read_solution_csv(example / "ant_point.csv"),
    )
    np.testing.assert_array_equal(imu.v_eb_e, ant.v_eb_e)
    np.testing.assert_array_equal(imu.rpy_rad, ant.rpy_rad)
    L, lam, _ = ecef_to_geodetic(imu.r_eb_e)
    C_b_n = euler321_to_dcm(imu.rpy_rad[:, 0], imu.rpy_rad[:, 1], imu.rpy_rad[:, 2])
    C_b_e = np.swapaxes(C_e_n(L, lam), -1, -2) @ C_b_n
    lever = np.array(cfg.imu.lever_arm_m)
    expect = imu.r_eb_e + C_b_e @ lever
    # the CSV prints millimetres and 1e-6 degrees: 1e-6° × 1.3 m is 2e-8 m
    np.testing.assert_allclose(ant.r_eb_e, expect, atol=2e-3)
    d = np.linalg.norm(ant.r_eb_e - imu.r_eb_e, axis=1)
    np.testing.assert_allclose(d, np.linalg.norm(lever), atol=2e-3)


def test_lc_on_rtk_fixes_and_the_compare_rows(tmp_path: Path) -> None:
    """``filter.mode = "lc"`` with ``gnss.differential = "phase"``: the RTK filter's fixes as the
    LC measurements (rows keep the lc status; the summary counts the fix kinds), through
    ``compare`` with the ``rtk`` and ``lc-rtk`` variants, on 5 minutes of the simulated RTK
    drive. At the rows updated by a fix, once the heading has converged (from the first turn,
    60 s: before it the ~1° heading error of the moving alignment moves the 1.2 m lever arm
    by ~2 cm) and outside the 10 s after the outage, the IMU position is within 10 mm RMS of
    the exact trajectory horizontally and vertically: the RTK fixes are 6–10 mm (their test in
    tests/fusion/test_rtk.py), the fix time tag is the rover's clock reading (1–2 mm along
    the track at 15–20 m/s), and the filter averages the fix noise with the IMU's prediction.
    Variants that need a base without one, and tc-rtk (not built yet), are one-line errors."""
    from dataclasses import replace

    from tightnav.config import _check_tree
    from tightnav.errors import ConfigError
    from tightnav.io.solution import read_solution_csv
    from tightnav.sim.scenario import rtk_drive

    sc = rtk_drive(300.0, tmp_path / "drive")
    cfg = sc.run_options("lc", differential="phase", **{"output.format": ("csv",)})
    _check_tree(cfg)  # a valid configuration: lc + differential phase + base_obs
    res = pipeline.compare(cfg, ["spp", "rtk", "lc-rtk"], out_dir=tmp_path / "cmp")
    assert set(res.tables) == {"spp", "rtk", "lc-rtk"}
    text = res.summary()
    assert "lever arm" in text  # spp/rtk rows are the antenna's, lc-rtk's the IMU's
    sol = read_solution_csv(res.files["lc-rtk"])
    modes = np.asarray(sol.mode)
    assert set(modes) == {"lc", "ins"} and (modes == "ins").sum() >= 29  # the 30 s outage
    dark = sc.sim.t_gps_s[~sc.sim.tracked.any(axis=1)]
    t = sol.t_gps_s
    lc = (modes == "lc") & (t >= sc.t_start_gps_s + 60.0)
    lc &= ~((t > dark[0]) & (t < dark[-1] + 10.0))
    assert lc.sum() > 180
    r, *_ = sc.trajectory.evaluate(t[lc])
    from tightnav.frames import C_e_enu, ecef_to_geodetic

    L, lam, _ = ecef_to_geodetic(r[0])
    e = (sol.r_eb_e[lc] - r) @ C_e_enu(float(L), float(lam)).T
    assert np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)) < 0.010
    assert np.sqrt(np.mean(e[:, 2] ** 2)) < 0.010
    # the run's own summary: how many fixes of which kind
    one = pipeline.run(cfg, tmp_path / "lc.csv", progress=False)
    line = next(ln for ln in one.lines if ln.startswith("lc fixes from rtk"))
    n_fix = int(line.split("rtk-fix ")[1].split(",")[0])
    assert n_fix >= 0.98 * int(sc.sim.tracked.any(axis=1).sum()), line
    # DGNSS fixes (differential "code"): dgps rows only, the lc status kept
    dg = pipeline.run(replace(cfg, gnss=replace(cfg.gnss, differential="code")),
                      tmp_path / "lcd.csv", progress=False)  # fmt: skip
    line = next(ln for ln in dg.lines if ln.startswith("lc fixes from dgps"))
    assert "rtk-fix 0, rtk-float 0, dgps " in line, line
    assert set(np.asarray(dg.solution.mode)) == {"lc", "ins"}
    # no base: a one-line error naming the variants and the key
    nobase = replace(cfg, gnss=replace(cfg.gnss, base_obs=None, differential="none"))
    with pytest.raises(ConfigError, match="gnss.base_obs: the variants rtk, lc-rtk need"):
        pipeline.compare(nobase, ["spp", "rtk", "lc-rtk"], out_dir=tmp_path / "x")
    with pytest.raises(ConfigError, match="gnss.base_obs: dgps needs a base station"):
        pipeline.compare(nobase, ["dgps"], out_dir=tmp_path / "x")


def test_tc_solves_spp_only_where_it_needs_a_fix(example: Path, monkeypatch) -> None:
    """A TC run does not solve SPP at every epoch, only where the filter needs a fix (the
    start, the heading, a reset): far fewer epochs solved than read, the summary says so,
    and the solution is the one of a run given the SPP of every epoch, bit for bit."""
    from tightnav.fusion import initial
    from tightnav.gnss import spp as spp_mod

    cfg = load_config(example / "run_tc.toml")
    solved: list[int] = []
    real_solve = spp_mod.solve_spp

    def counting(gobs, *a, **k):  # noqa: ANN001, ANN002, ANN003, ANN202
        solved.append(int(gobs.n_epochs))
        return real_solve(gobs, *a, **k)

    # where SPP is solved: by the start search (initial) and on demand (FixLookup, spp_mod)
    monkeypatch.setattr(spp_mod, "solve_spp", counting)
    monkeypatch.setattr(initial, "solve_spp", counting)
    lazy = pipeline.run(cfg, example / "lazy.csv")
    n_read = int(re.search(r"(\d+) epochs read", lazy.summary()).group(1))  # type: ignore[union-attr]
    assert "SPP not solved per epoch" in lazy.summary()
    # the start search on the first 60 s of IMU, then 120 s (the drive starts at rest): one
    # chunk of epochs solved, not again for the longer head
    print(f"\n[figure] TC run: SPP solved for {sum(solved)} of {n_read} epochs ({solved})")
    assert 0 < sum(solved) < n_read / 4, (sum(solved), n_read)

    real_files = spp_mod.run_spp_files

    def solving(*a, **k):  # noqa: ANN002, ANN003, ANN202
        return real_files(*a, **{**k, "solve": True})

    monkeypatch.setattr(spp_mod, "run_spp_files", solving)
    every = pipeline.run(cfg, example / "every.csv")
    assert "solutions: " in every.summary()
    a, b = read_solution_csv(example / "lazy.csv"), read_solution_csv(example / "every.csv")
    np.testing.assert_array_equal(a.r_eb_e, b.r_eb_e)
    np.testing.assert_array_equal(a.rpy_rad, b.rpy_rad)
    np.testing.assert_array_equal(a.sd_enu_m, b.sd_enu_m)
