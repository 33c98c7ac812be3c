"""The shared progress display: bar, ETA text, TTY redraws and log lines."""

from __future__ import annotations

import io

from base.progress import LOG_INTERVAL_S, Progress, eta_text, render_bar


class FakeTTY(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_bar_and_eta_text():
    assert render_bar(0, 4, 8) == "[--------]"
    assert render_bar(1, 4, 8) == "[##------]"
    assert render_bar(4, 4, 8) == "[########]"
    assert render_bar(0, 0, 4) == "[####]"  # nothing to do is done
    assert render_bar(9, 4, 4) == "[####]"  # past the total: no wider than its column
    assert eta_text(9, 1.5) == "ETA 6s"
    assert eta_text(3, 0.0) == "ETA ?"


def test_line_format_eta_and_done_line(clock):
    p = Progress("render", 4, stream=io.StringIO())
    assert p.line() == "render       [------------------------] 0/4  0.00/s  ETA ?"
    clock.now += 2.0
    p.update(1)
    assert p.line() == "render       [######------------------] 1/4  0.50/s  ETA 6s"
    clock.now += 6.0
    p.update(4)
    assert p.line() == "render       [########################] 4/4  0.50/s  8.0s"


def test_tty_redraws_one_line_in_place(clock):
    stream = FakeTTY()
    with Progress("verify", 0, stream=stream) as p:
        assert p.tty
        clock.now += 1.0
        p.update(1, 2)  # a total learnt on the way
        clock.now += 0.1
        p.update(2)  # redrawn at once: a terminal needs no interval
    text = stream.getvalue()
    assert text.count("\r") == 2 and text.count("\033[K") == 2 and text.endswith("\033[K\n")
    first, second = text.split("\r")[1:]
    assert first.startswith("verify       [############------------] 1/2  1.00/s  ETA 1s")
    assert second.startswith("verify       [########################] 2/2") and "1.1s" in second


def test_logs_get_a_line_per_interval_and_the_done_line(clock):
    stream = io.StringIO()  # not a TTY
    with Progress("shards", 10, stream=stream) as p:
        assert not p.tty
        for _ in range(9):
            clock.now += LOG_INTERVAL_S / 3
            p.advance()
        clock.now += 0.1
        p.advance()  # the last one is logged whatever the interval
    lines = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue() and "\033" not in stream.getvalue()
    assert [line.split()[2] for line in lines] == ["3/10", "6/10", "9/10", "10/10"]
    assert lines[0].endswith("ETA 12s") and lines[-1].endswith("15.1s")


def test_interval_is_a_parameter(clock):
    stream = io.StringIO()
    p = Progress("render", 10, stream=stream, interval_s=1.0)
    for _ in range(4):
        clock.now += 0.5
        p.advance()
    assert [line.split()[2] for line in stream.getvalue().splitlines()] == ["2/10", "4/10"]


def test_resumed_count_rate_and_eta_go_by_this_session(clock):
    p = Progress("render", 20, done=10, stream=io.StringIO())
    assert p.line().endswith("10/20  0.00/s  ETA ?")
    clock.now += 2.0
    p.advance()
    assert p.session_done == 1
    assert p.line().endswith("11/20  0.50/s  ETA 18s")


def test_disabled_writes_nothing(clock):
    stream = FakeTTY()
    with Progress("render", 2, stream=stream, enabled=False) as p:
        p.update(2)
    assert stream.getvalue() == ""
