"""Worker processes for demonstration generation: ``WorkerPool`` runs a job function in ``n`` spawned
processes, one job each at a time over a pipe, results in job order.

Every worker is started, and has answered that it is ready, before the first job is sent; a Ctrl-C or
SIGTERM that arrives while the workers are made is acted on once all of them exist, so no worker is
ever left half-started and out of reach; ``close`` ends them within a bounded time.

This module imports no torch, so ``adaptformer demos`` starts fast.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import types
from typing import Any, Callable, Iterable, Iterator

WAIT_SLICE = 0.5  # seconds: how long the parent's wait for a worker lasts before it looks at signals
SHUTDOWN_TIMEOUT = 5.0  # seconds the workers asked to end have, together, before they are killed
KILL_TIMEOUT = 5.0  # seconds a killed worker has to be reaped


class WorkerError(RuntimeError):
    """A worker process died or stopped answering."""


@contextlib.contextmanager
def signals_deferred():
    """Ctrl-C (SIGINT) and SIGTERM received inside the block are acted on when it ends, each by the
    handler that was in place before it (in the main thread; elsewhere the block changes nothing)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    old = {s: signal.signal(s, lambda signum, frame: received.append(signum))
           for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        for s in dict.fromkeys(received):
            signal.raise_signal(s)  # the restored handler: KeyboardInterrupt, the caller's SIGTERM handler


def _worker_init() -> None:
    """In each worker: Ctrl-C (SIGINT, sent to the whole terminal process group) and SIGTERM are the
    parent's to handle, which stops the workers (no traceback from each); its stdout goes nowhere."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)


class _WorkerProcess(mp.get_context("spawn").Process):
    """A spawned worker (a fresh interpreter: no lock of the parent's threads, torch's or Lightning's,
    is inherited in whatever state a fork would copy). It starts with SIGINT blocked (then ignored),
    from its first instruction, and without the parent's main script: spawn would otherwise run the
    caller's script again in each worker (a script without ``if __name__ == "__main__"`` would
    generate demonstrations in every worker); the workers need nothing of it."""

    def start(self):
        main = sys.modules["__main__"]
        # SIGINT blocked (not ignored) in this thread while the worker is made: the worker inherits
        # the blocked mask through fork and exec, so it never sees Ctrl-C, while a Ctrl-C that arrives
        # meanwhile stays pending here (or goes to another thread) and still stops the parent
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        sys.modules["__main__"] = types.ModuleType("__main__")
        try:
            super().start()
        finally:
            sys.modules["__main__"] = main
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _serve(conn, fn: Callable[[Any], Any], warm_up: Callable[[], None] | None) -> None:
    """A worker's loop: ``warm_up()`` and "ready" to the parent, then a job from the parent and ``fn``
    of it back (or the exception it raised), until the parent sends None or goes away."""
    _worker_init()
    try:
        if warm_up is not None:
            warm_up()
        conn.send(("ready", None))
    except Exception as e:  # a warm-up that failed: the parent raises it
        with contextlib.suppress(Exception):
            conn.send(("error", RuntimeError(f"{type(e).__name__}: {e}")))
        return
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        try:
            reply = ("ok", fn(job))
        except Exception as e:  # the parent raises it, with its own type and message
            reply = ("error", e)
        try:
            conn.send(reply)
        except Exception as e:  # an exception that does not pickle: its text
            conn.send(("error", RuntimeError(f"{type(e).__name__}: {e}")))


class WorkerPool:
    """``n`` spawned worker processes running ``fn`` (a module-level function, so it pickles), one job
    each at a time over a pipe; results in job order. No threads: Ctrl-C or SIGTERM in the parent stops
    it wherever it is, and ``close`` ends the workers without waiting on any queue or pool thread.
    ``warm_up`` (module-level too) runs once in each worker before it says it is ready (imports)."""

    def __init__(self, n: int, stall_timeout: float, fn: Callable[[Any], Any],
                 warm_up: Callable[[], None] | None = None):
        self.context = mp.get_context("spawn")
        self.n, self.window = n, 2 * n  # jobs dispatched and not yet consumed, at most
        self.stall_timeout = stall_timeout
        self.fn, self.warm_up = fn, warm_up
        self.workers: list[tuple[mp.Process, Any]] = []  # (process, the parent's end of its pipe)
        self.busy: dict = {}  # the parent's end of a worker's pipe -> sequence number of its job

    def start(self) -> None:
        """Start the ``n`` workers and wait until each has said it is ready. A Ctrl-C or SIGTERM while
        they are made is raised once every one of them exists (so ``close`` reaches them all); one
        during the wait is raised at once. A worker that dies, or no answer for ``stall_timeout``
        seconds, is a ``WorkerError``."""
        from multiprocessing import resource_tracker
        from multiprocessing.connection import wait

        if self.workers:
            return
        with signals_deferred():
            # the tracker first: launching it unblocks SIGINT (its own SIG_BLOCK / SIG_UNBLOCK), which
            # would undo the block _WorkerProcess.start holds while the first worker is made
            resource_tracker.ensure_running()
            for _ in range(self.n):
                parent, child = self.context.Pipe()
                p = _WorkerProcess(target=_serve, args=(child, self.fn, self.warm_up), daemon=True)
                self.workers.append((p, parent))
                p.start()
                child.close()
        waiting = {conn for _, conn in self.workers}
        while waiting:
            sentinels = {p.sentinel: p for p, _ in self.workers}
            ready = self._wait(wait, [*waiting, *sentinels])
            for r in ready:
                if r in waiting:
                    try:
                        status, value = r.recv()
                    except (EOFError, OSError):
                        continue  # its process died: its sentinel says so
                    if status == "error":
                        raise value
                    waiting.discard(r)
            self._raise_if_dead([sentinels[r] for r in ready if r in sentinels])

    def imap(self, jobs: Iterable) -> Iterator:
        """Results of ``jobs`` (read lazily), in order; an exception raised by a job is raised here,
        a worker that died, or no result for ``stall_timeout`` seconds, is a ``WorkerError``."""
        from multiprocessing.connection import wait

        self.start()
        jobs = iter(jobs)
        idle = [conn for _, conn in self.workers]
        busy = self.busy
        done: dict = {}  # sequence number -> ("ok", value) | ("error", exception)
        sent = consumed = 0
        exhausted = False
        while True:
            while idle and not exhausted and sent - consumed < self.window:
                job = next(jobs, None)
                if job is None:
                    exhausted = True
                    break
                conn = idle.pop()
                conn.send(job)
                busy[conn], sent = sent, sent + 1
            if consumed in done:
                status, value = done.pop(consumed)
                consumed += 1
                if status == "error":
                    raise value
                yield value
                continue
            if not busy:
                return
            sentinels = {p.sentinel: p for p, _ in self.workers}
            ready = self._wait(wait, [*busy, *sentinels])
            for r in ready:
                if r in busy:
                    try:
                        done[busy[r]] = r.recv()
                    except (EOFError, OSError):
                        continue  # its process died: its sentinel says so (below, or the next wait)
                    del busy[r]
                    idle.append(r)
            self._raise_if_dead([sentinels[r] for r in ready if r in sentinels])

    def _raise_if_dead(self, dead: list) -> None:
        if dead:
            for p in dead:
                p.join(KILL_TIMEOUT)
            raise WorkerError(f"a demonstration worker process died (exit code {self._exit_code(dead)}); "
                              f"rerun with --workers 1 to see the error")

    def _wait(self, wait, conns) -> list:
        """The ready ones of conns, waiting in slices of at most WAIT_SLICE seconds: a Ctrl-C or SIGTERM
        the kernel hands to another thread of this process (tqdm's monitor, say) does not wake this
        one's wait, and Python runs the handler only when the wait returns. No answer for
        ``stall_timeout`` seconds is a ``WorkerError``."""
        t0 = time.monotonic()
        while True:
            left = self.stall_timeout - (time.monotonic() - t0)
            if left <= 0:
                raise WorkerError(f"no demonstration worker answered for {self.stall_timeout:.0f} s; "
                                  f"rerun with --workers 1")
            ready = wait(conns, timeout=min(WAIT_SLICE, left))
            if ready:
                return ready

    @staticmethod
    def _exit_code(dead) -> int | str:
        codes = [p.exitcode for p in dead if p.exitcode is not None]
        return codes[0] if codes else "unknown"

    def close(self, now: bool) -> None:
        """Stop the workers: the idle ones asked to end, the others (an episode nobody will read) and,
        with ``now`` (an error, Ctrl-C, SIGTERM), all of them killed at once. Those asked that have not
        ended after SHUTDOWN_TIMEOUT seconds are killed too; a Ctrl-C or SIGTERM meanwhile is acted on
        after, so the shutdown is neither cut short nor longer than about SHUTDOWN_TIMEOUT + KILL_TIMEOUT."""
        with signals_deferred():
            for p, conn in self.workers:
                asked = False
                if not now and conn not in self.busy:
                    try:
                        conn.send(None)
                        asked = True
                    except (OSError, ValueError):
                        pass
                if not asked and p.pid is not None:
                    p.kill()
            deadline = time.monotonic() + SHUTDOWN_TIMEOUT
            for p, _ in self.workers:
                if p.pid is not None:
                    p.join(max(0.0, deadline - time.monotonic()))
            for p, _ in self.workers:
                if p.pid is not None and p.is_alive():  # did not end when asked: ended here
                    p.kill()
            deadline = time.monotonic() + KILL_TIMEOUT
            for p, conn in self.workers:
                if p.pid is not None:
                    p.join(max(0.0, deadline - time.monotonic()))
                conn.close()
            self.workers, self.busy = [], {}
