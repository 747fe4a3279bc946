"""The CLI's progress bar is drawn from the first progress report on, never before an error."""

from __future__ import annotations

import pytest

from acbins.cli import console as C


def test_no_bar_is_drawn_when_the_work_fails_before_reporting(monkeypatch):
    with C.console.capture() as cap:
        with pytest.raises(RuntimeError), C.progress_callback("render") as tick:
            assert tick is not None
            raise RuntimeError("the source folder is empty")
    assert "eta" not in cap.get() and "render" not in cap.get()


def test_the_bar_starts_and_stops_with_the_reports():
    with C.console.capture() as cap:
        with C.progress_callback("render") as tick:
            tick(1, 4, "")
            tick(4, 4, "2 views/s")
    assert "render" in cap.get() and "4/4" in cap.get()
    with C.progress_callback("label", disable=True) as none:
        assert none is None


def test_counts_take_the_noun_in_the_right_number():
    assert C.count(1, "object") == "1 object"
    assert [C.count(n, "view") for n in (0, 2)] == ["0 views", "2 views"]
