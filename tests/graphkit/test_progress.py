"""Progress bars: drawn on a terminal only, never when piped or quiet."""

import io
import sys

from graphkit import progress as gp


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_bar_only_on_a_terminal_and_not_when_quiet(monkeypatch):
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    assert gp.progress_bar(3) is None  # piped
    monkeypatch.setattr(sys, "stderr", _Terminal())
    assert gp.progress_bar(3, quiet=True) is None
    bar = gp.progress_bar(3, "bins")
    assert bar is not None
    bar.advance()
    bar.close()


def test_the_step_of_a_hidden_bar_does_nothing(monkeypatch):
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    with gp.progress(5, "scenes") as step:
        for i in range(5):
            step(i)
    assert sys.stderr.getvalue() == ""
