"""pipeline.parallel.forked_map: the stages' closed loops side by side, same results for any worker count."""

from __future__ import annotations

import os
import re
import time

import pytest

from pipeline.parallel import forked_map


def _square_and_pid(x):
    return x * x, os.getpid()


def _fail_on_three(x):
    if x == 3:
        raise ValueError(f"job {x} failed")
    return x


@pytest.mark.parametrize("workers", [1, 2, 5])
def test_results_come_back_in_job_order_for_any_worker_count(workers):
    out = forked_map(_square_and_pid, range(7), workers)
    assert [v for v, _ in out] == [x * x for x in range(7)]
    pids = {p for _, p in out}
    if workers == 1 or (os.cpu_count() or 1) == 1:
        assert pids == {os.getpid()}  # one worker: no fork at all
    else:
        assert os.getpid() not in pids  # the jobs ran in forked workers


def test_a_failing_job_raises_its_own_error_in_the_caller():
    with pytest.raises(ValueError, match="job 3 failed"):
        forked_map(_fail_on_three, range(5), 2)


def test_no_jobs_is_an_empty_list():
    assert forked_map(_square_and_pid, [], 2) == []


def _slow_square(x):
    time.sleep(0.25)  # longer than the bar's refresh interval, so each finished job is drawn
    return x * x


class _Terminal:
    """A stand-in stderr that says it is a terminal and keeps what is written to it."""

    def __init__(self):
        self.text = ""

    def isatty(self):
        return True

    def write(self, s):
        self.text += s

    def flush(self):
        pass


@pytest.mark.parametrize("workers", [1, 2])
def test_the_progress_bar_counts_every_job_on_a_terminal_and_is_silent_otherwise(monkeypatch, capsys, workers):
    assert forked_map(_square_and_pid, range(4), workers, progress="closed loops")[3][0] == 9
    assert capsys.readouterr().err == ""  # stderr is not a terminal here: nothing drawn
    terminal = _Terminal()
    monkeypatch.setattr("sys.stderr", terminal)
    out = forked_map(_slow_square, range(4), workers, progress="closed loops")
    assert out == [0, 1, 4, 9]
    assert "closed loops" in terminal.text and "0/4" in terminal.text
    assert re.search(r"closed loops: +\d+%\|[^|]*\| [1-4]/4", terminal.text), terminal.text  # finished jobs counted
