"""The demonstration worker pool: every worker up before the first job, a signal while they are made
acted on once all exist, a shutdown of bounded length."""

from __future__ import annotations

import functools
import operator
import os
import signal
import time
from pathlib import Path

import pytest

from adaptformer.data import workers
from adaptformer.data.workers import WorkerPool, signals_deferred
from conftest import live_processes

needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")


@pytest.fixture(autouse=True)
def python_ctrl_c():
    """Python's own Ctrl-C handler, as a terminal gives it: a process started in the background by a
    shell without job control inherits SIGINT ignored, and these tests are about what a Ctrl-C does."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_a_signal_in_a_deferred_block_is_acted_on_when_it_ends():
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            reached.append(True)  # not cut short here
    assert reached == [True]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_the_workers_are_ready_before_the_first_job_and_results_keep_their_order():
    """start() returns once each worker ran its warm-up and said so; imap's results are in job order."""
    pool = WorkerPool(2, stall_timeout=120, fn=operator.neg, warm_up=functools.partial(time.sleep, 1.0))
    try:
        t = time.monotonic()
        pool.start()
        assert time.monotonic() - t >= 1.0 and len(pool.workers) == 2
        assert all(p.is_alive() for p, _ in pool.workers)
        assert list(pool.imap(range(7))) == [0, -1, -2, -3, -4, -5, -6]
    finally:
        pool.close(now=False)
    assert not pool.workers


@needs_proc
def test_ctrl_c_while_the_workers_are_made_reaches_every_worker(monkeypatch):
    """A Ctrl-C that arrives while the first worker is being made is raised once both exist, so close()
    ends them all (none is left half-started, out of its reach)."""
    real = workers._WorkerProcess.start
    made = []

    def start(self):
        real(self)
        made.append(self.pid)
        if len(made) == 1:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)

    monkeypatch.setattr(workers._WorkerProcess, "start", start)
    pool = WorkerPool(2, stall_timeout=120, fn=operator.neg)
    try:
        with pytest.raises(KeyboardInterrupt):
            pool.start()
        assert len(made) == 2 and all(p.pid is not None for p, _ in pool.workers)
    finally:
        pool.close(now=True)
    time.sleep(0.2)
    assert not set(made) & set(live_processes())


@needs_proc
def test_a_worker_that_does_not_end_when_asked_is_killed_after_the_timeout(monkeypatch):
    monkeypatch.setattr(workers, "SHUTDOWN_TIMEOUT", 0.5)
    pool = WorkerPool(2, stall_timeout=120, fn=operator.neg)
    pool.start()
    pids = [p.pid for p, _ in pool.workers]
    os.kill(pids[0], signal.SIGSTOP)  # cannot read the request to end
    t = time.monotonic()
    pool.close(now=False)
    assert time.monotonic() - t < 0.5 + workers.KILL_TIMEOUT
    time.sleep(0.2)
    assert not set(pids) & set(live_processes())
