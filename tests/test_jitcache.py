"""The compile notice of a cold Numba cache (tightnav.jitcache)."""

from __future__ import annotations

import importlib
import io
import sys
from pathlib import Path

import pytest

from tightnav import jitcache


def test_cold_until_the_kernel_is_compiled(tmp_path: Path, monkeypatch) -> None:
    """A module with a cached kernel in a fresh folder: cold, then warm after one call."""
    pytest.importorskip("numba")
    (tmp_path / "tn_kernel_probe.py").write_text(
        "from numba import njit\n\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("tn_kernel_probe")
    try:
        assert jitcache.cold_modules(["tn_kernel_probe"]) == ["tn_kernel_probe"]
        monkeypatch.setitem(jitcache.COMMAND_KERNELS, "probe", ("tn_kernel_probe",))
        err = io.StringIO()
        assert jitcache.compile_notice("probe", err) is True
        assert err.getvalue() == jitcache.NOTICE + "\n"
        assert mod.twice(21) == 42  # compiles and writes the cache
        assert list((tmp_path / "__pycache__").glob("tn_kernel_probe.twice-*.nbi"))
        assert jitcache.cold_modules(["tn_kernel_probe"]) == []
        err = io.StringIO()
        assert jitcache.compile_notice("probe", err) is False and err.getvalue() == ""
    finally:
        sys.modules.pop("tn_kernel_probe", None)


def test_commands_without_kernels_and_failures_say_nothing(monkeypatch) -> None:
    err = io.StringIO()
    assert jitcache.compile_notice("spp", err) is False
    assert jitcache.compile_notice(None, err) is False

    def broken(names):
        raise AttributeError("numba internals changed")

    monkeypatch.setattr(jitcache, "cold_modules", broken)
    assert jitcache.compile_notice("run", err) is False and err.getvalue() == ""


def test_the_cli_gives_the_notice_on_stderr(monkeypatch, capsys, tmp_path: Path) -> None:
    from tightnav.cli import main

    monkeypatch.setattr(jitcache, "cold_modules", lambda names: list(names))
    code = main(["ins", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "o.csv"),
                 "--init-llh", "48,9,300", "--init-att-deg", "0,0,0"])  # fmt: skip
    out = capsys.readouterr()
    assert code == 2 and out.err.splitlines()[0] == jitcache.NOTICE
    assert jitcache.NOTICE not in out.out


@pytest.mark.slow
def test_compile_command_warms_every_command(tmp_path: Path) -> None:
    """`tightnav compile` in an empty Numba cache: every kernel module of COMMAND_KERNELS has
    its cache afterwards, so a later run gives no notice (separate interpreters: Numba reads
    NUMBA_CACHE_DIR when it starts)."""
    import os
    import subprocess

    pytest.importorskip("numba")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    src = str(Path(jitcache.__file__).resolve().parents[1])
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    modules = sorted({m for ms in jitcache.COMMAND_KERNELS.values() for m in ms})
    probe = f"from tightnav.jitcache import cold_modules; print(cold_modules({modules!r}))"
    before = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
    assert before.stdout.strip() == repr(modules)
    cli = "import sys; from tightnav.cli import main; sys.exit(main())"
    p = subprocess.run(
        [sys.executable, "-c", cli, "compile"], env=env, capture_output=True, text=True
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.startswith("kernels compiled and cached in ")
    after = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
    assert after.stdout.strip() == "[]"
