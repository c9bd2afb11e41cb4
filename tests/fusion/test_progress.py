"""The epoch loop's progress bar (:mod:`tightnav.fusion.progress`) on its own; its use by
``run_tc(progress=True)`` is tested in test_engine.py."""

from __future__ import annotations

import io
import sys

import pytest

from tightnav.fusion.progress import ProgressBar, progress_bar


class _FakeTty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_no_bar_unless_enabled_on_a_terminal() -> None:
    assert progress_bar(False, "tc", _FakeTty()) is None
    assert progress_bar(True, "tc", io.StringIO()) is None  # a pipe or file: nothing
    closed = io.StringIO()
    closed.close()
    with pytest.raises(ValueError):
        closed.isatty()
    assert progress_bar(True, "tc", closed) is None  # a closed stream: nothing, no error
    assert isinstance(progress_bar(True, "tc", _FakeTty()), ProgressBar)


def test_built_in_bar_redraws_every_percent(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "tqdm", None)  # the built-in bar, not tqdm's
    st = _FakeTty()
    bar = progress_bar(True, "lc", st)
    assert bar is not None
    bar.start(296)
    assert bar.step == 3 and bar.next_at == 3  # ceil(296 / 100)
    done = 0
    for j in range(1, 297):
        if j >= bar.next_at:
            bar.update(j)
            done += 1
    bar.close(296)
    text = st.getvalue()
    assert text.endswith("\n") and text.count("\n") == 1
    assert text.count("\r") == done + 2 == 100  # start, 98 updates (3, 6, …, 294), close
    first, last = text.split("\r")[1], text.rstrip("\n").split("\r")[-1]
    assert first.startswith("lc [" + "." * ProgressBar.WIDTH + "]") and "  0% 0/296" in first
    assert last.startswith("lc [" + "#" * ProgressBar.WIDTH + "]") and "100% 296/296" in last
    mid = text.split("\r")[51]  # the 50th update: 150 of 296 epochs, 51 %
    assert " 51% 150/296" in mid and "s left" in mid


def test_tqdm_bar_when_installed() -> None:
    pytest.importorskip("tqdm")
    st = _FakeTty()
    bar = progress_bar(True, "tc", st)
    assert bar is not None
    bar.start(10)
    bar.update(4)
    bar.close(10)
    assert "10/10" in st.getvalue()
