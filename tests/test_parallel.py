"""pipeline.parallel.forked_map: the stages' closed loops side by side, same results for any worker count."""

from __future__ import annotations

import os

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
