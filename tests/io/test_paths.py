"""Output paths against inputs (:mod:`tightnav.io.paths`)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tightnav.errors import ConfigError
from tightnav.io.paths import check_outputs, same_file


def test_same_file(tmp_path: Path, monkeypatch) -> None:
    a = tmp_path / "a.csv"
    a.write_text("x")
    monkeypatch.chdir(tmp_path)
    assert same_file("a.csv", a)  # relative and absolute
    assert same_file(tmp_path / "sub" / ".." / "a.csv", a)
    assert not same_file(tmp_path / "b.csv", a)  # b does not exist
    (tmp_path / "link.csv").symlink_to(a)
    assert same_file(tmp_path / "link.csv", a)
    os.link(a, tmp_path / "hard.csv")
    assert same_file(tmp_path / "hard.csv", a)
    (tmp_path / "other.csv").write_text("x")
    assert not same_file(tmp_path / "other.csv", a)


def test_check_outputs(tmp_path: Path) -> None:
    obs, nav = tmp_path / "r.obs", tmp_path / "r.nav"
    for p in (obs, nav):
        p.write_text("data")
    check_outputs({"--out": tmp_path / "sol.csv"}, {"obs": obs, "nav": [nav], "x": None})
    with pytest.raises(ConfigError, match=r"^--out: .*r\.nav is the input nav .*refusing"):
        check_outputs({"--out": nav}, {"obs": obs, "nav": [obs, nav]})
    with pytest.raises(ConfigError, match=r"^--plot: .*also the output --json"):
        check_outputs({"--json": tmp_path / "o", "--plot": tmp_path / "o"}, {"obs": obs})
    assert nav.read_text() == "data"
