"""The progress display: a bar on a terminal, ten plain lines elsewhere, never a negative ETA."""

from __future__ import annotations

import io
import re

from quadsim.progress import Progress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_one_plain_line_per_tenth():
    out = io.StringIO()
    p = Progress(10.0, unit="s", desc="simulating trot", delay=0.0, stream=out)
    for k in range(1, 41):
        p.update(k * 0.25)
    p.close()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert [int(re.search(r"(\d+)%", line).group(1)) for line in lines] == list(range(10, 101, 10))
    assert lines[-1].startswith("simulating trot: 100% (10 of 10 s")


def test_a_short_job_shows_nothing_on_a_log():
    out = io.StringIO()
    p = Progress(10.0, unit="s", desc="x", delay=60.0, stream=out)
    p.update(5.0)
    p.update(10.0)
    p.close()
    assert out.getvalue() == ""


def test_a_terminal_gets_a_bar_whose_eta_is_never_negative():
    out = _Tty()
    p = Progress(2.0, unit="s", desc="simulating trot", delay=0.0, stream=out)
    for done in (0.5, 1.0, 2.0, 2.5):  # overshoot is clamped to the total
        p.update(done)
    p.close()
    text = out.getvalue()
    assert "simulating trot: 100%" in text and "2.00/2.00 s" in text
    assert "-" not in re.sub(r"simulating trot", "", text.split("|")[-1])


def test_disabled_shows_nothing():
    out = _Tty()
    p = Progress(2.0, unit="s", desc="x", enabled=False, delay=0.0, stream=out)
    p.update(2.0)
    p.close()
    assert out.getvalue() == ""
