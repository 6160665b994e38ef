"""Study progress: tqdm on a terminal, plain lines in a log (issue 22: a library where one does the job)."""

from __future__ import annotations

import io

from ehservo.study.progress import PROGRESS_LOG_INTERVAL, Progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_plain_lines_and_the_final_count() -> None:
    log = io.StringIO()
    bar = Progress(10, "montecarlo", stream=log)
    bar.update(0)
    assert log.getvalue() == ""  # "0 done" says nothing
    for _ in range(10):
        bar.update(1)
    bar.close()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and lines[-1].startswith("montecarlo: 10/10 runs")
    assert len(lines) <= 2 + int(1.0 / PROGRESS_LOG_INTERVAL)  # the first line and the last one


def test_a_terminal_gets_a_tqdm_bar() -> None:
    term = _Terminal()
    bar = Progress(4, "sweep", stream=term)
    for _ in range(4):
        bar.update(1)
    bar.close()
    text = term.getvalue()
    assert "\r" in text and "sweep" in text and "4/4" in text and "run/s" in text


def test_disabled_prints_nothing_and_still_counts() -> None:
    term = _Terminal()
    bar = Progress(3, "batch", stream=term, enabled=False)
    bar.update(2)
    bar.close()
    assert term.getvalue() == "" and bar.done == 2
