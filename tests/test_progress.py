"""The progress bar: tqdm on a terminal, silent elsewhere, one bar for nested work."""

from __future__ import annotations

import io
import re

from rrr_drake.progress import Progress


class FakeTerminal(io.StringIO):
    """A stream that says it is a terminal (what tqdm writes is kept as text)."""

    def isatty(self) -> bool:
        return True


def test_silent_when_not_a_terminal():
    stream = io.StringIO()
    with Progress(10, "work", file=stream) as bar:
        bar.update(10)
    assert stream.getvalue() == ""
    assert bar.done == 10 and not bar.enabled


def test_bar_on_a_terminal_reaches_the_total():
    stream = FakeTerminal()
    with Progress(4, "work", file=stream) as bar:
        for _ in range(6):  # updates past the total are not counted
            bar.update()
    text = stream.getvalue()
    assert "work" in text and "0/4" in text
    assert bar.done == 4
    # tqdm redraws one line with carriage returns and clears it at the end (leave=False)
    assert "\n" not in text and text.endswith("\r")


def test_enabled_overrides_the_terminal_test():
    stream = FakeTerminal()
    with Progress(3, "quiet", enabled=False, file=stream) as bar:
        bar.update(3)
    assert stream.getvalue() == ""


def test_nested_progress_is_the_outer_bars_sub_description():
    stream = FakeTerminal()
    with Progress(2, "report", file=stream) as outer:
        with Progress(5, "allocate") as inner:
            inner.update(5)
        outer.update()
        with Progress(3, "simulate") as inner:
            inner.update(1)
        outer.update()
    text = stream.getvalue()
    assert "allocate 0/5" in text and "simulate 0/3" in text  # shown when each opens
    assert "allocate 5/5" in text  # and when it completes
    # one bar: every redraw is of the "report" line, none starts another description
    draws = [d for d in text.split("\r") if d.strip()]
    assert draws and all(d.startswith("report") for d in draws), draws
    assert not re.search(r"\x1b\[\d*A", text)  # no cursor moves to a second line


def test_inner_after_outer_closed_opens_its_own_bar():
    stream = FakeTerminal()
    with Progress(1, "first", file=stream) as a:
        a.update()
    with Progress(1, "second", file=stream) as b:
        b.update()
    assert "second" in stream.getvalue()


def test_close_twice_and_zero_total():
    bar = Progress(0, "empty", file=FakeTerminal())
    assert bar.total == 1
    bar.close()
    bar.close()
