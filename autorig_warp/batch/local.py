"""A pool of long-lived worker processes on this machine.

Each worker is a fresh interpreter (the ``spawn`` start method: a forked
copy of a driver that has initialised Warp or holds threads is not safe),
imports the stages and loads the Warp kernels once, then fits mesh after
mesh. The pool keeps each worker to one mesh at a time, so it knows when
each started: a worker past the time limit is killed and replaced, and one
that dies (a crash, the OS's out-of-memory killer) is recorded and replaced;
the batch goes on either way.

A standard ``ProcessPoolExecutor`` cannot do this: it cannot stop one task,
and a dead worker breaks the whole pool.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
import warnings
from collections import deque
from multiprocessing.connection import wait

from .work import restore_after_kill

__all__ = ["LocalPool", "default_jobs"]

#: A pool whose workers keep dying before they are ready gives up after this many.
MAX_START_FAILURES = 3


def default_jobs() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _die_with_parent(parent: int) -> None:
    """Ask Linux to kill this worker when the driver dies, however it dies, so
    no orphan goes on writing into the batch folder."""
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: an orphan stops at its next read of the closed pipe
    if os.getppid() != parent:  # the driver died before prctl took hold
        os._exit(1)


def _worker_main(conn, settings: dict, parent: int) -> None:
    # Ctrl-C reaches the whole process group: the driver decides, workers wait
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)
    # a bad file's numpy warnings, once per mesh of thousands, would bury the
    # progress; what went wrong is in its row
    warnings.simplefilter("ignore")
    from .work import fit_one, warm_up, worker_id

    warm_up(settings.get("device", "cpu"))
    conn.send(("ready", worker_id()))
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            _exit_now(conn)
        name, path, folder = task
        row = fit_one(path, folder, settings)
        try:
            conn.send(("done", name, row))
        except (BrokenPipeError, OSError):
            return


def _exit_now(conn) -> None:
    """End an idle worker at once. Between meshes it holds nothing unwritten
    (each folder is complete and its row sent before the next task is read),
    so the interpreter's orderly shutdown, which with Warp, SciPy and their
    allocations loaded takes about 0.3 s, would only delay the driver that
    waits for it at the end of every batch."""
    import sys

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    conn.close()
    os._exit(0)


class _Worker:
    def __init__(self, ctx, settings: dict):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, settings, os.getpid()), daemon=True)
        self.t_start = time.perf_counter()
        self.proc.start()
        child.close()
        self.id = f"pid {self.proc.pid}"
        self.ready = False
        self.task = None
        self.deadline = None

    def stop(self, kill: bool = False) -> None:
        if not kill:
            try:
                self.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            self.proc.join(2.0)
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join()
        self.conn.close()


class LocalPool:
    """Run tasks on ``jobs`` worker processes.

    Parameters
    ----------
    settings : dict
        Sent to each worker once (see :func:`~autorig_warp.batch.work.fit_one`).
    jobs : int
        Number of worker processes.
    timeout : float, optional
        Seconds one mesh may take, from the moment its worker receives it.

    Attributes
    ----------
    startup_s : list of float
        Seconds from starting each worker to its being ready (interpreter,
        imports, Warp kernels), replacements included.
    unreported : deque of (task, row)
        Meshes that finished but were not yielded when the run was stopped
        (Ctrl-C): the driver records them too.
    """

    def __init__(self, settings: dict, *, jobs: int, timeout: float | None = None):
        self.settings = settings
        self.jobs = int(jobs)
        self.timeout = timeout
        self.startup_s = []
        self.unreported = deque()
        self._ctx = mp.get_context("spawn")
        self._failed_starts = 0

    def close(self) -> None:
        """Nothing to release: :meth:`run` stops its workers when it ends."""

    def run(self, tasks):
        """Yield ``(task, row)`` as each task finishes, in the order they finish.

        ``tasks`` are ``(name, path, folder)`` tuples. Interrupting the
        generator (Ctrl-C, ``close()``) kills the workers and removes the
        folders they were building.
        """
        pending = deque(tasks)
        workers = [_Worker(self._ctx, self.settings) for _ in range(min(self.jobs, len(pending)))]
        try:
            while pending or any(w.task for w in workers):
                for w in workers:
                    if w.ready and w.task is None and pending:
                        w.task = pending.popleft()
                        w.conn.send(w.task)
                        w.deadline = time.monotonic() + self.timeout if self.timeout else None
                deadlines = [w.deadline for w in workers if w.deadline is not None]
                wait_s = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
                wait([w.conn for w in workers] + [w.proc.sentinel for w in workers], timeout=wait_s)
                finished = []
                for i, w in enumerate(workers):
                    finished += self._drain(w)
                    if not w.proc.is_alive():
                        finished += self._died(w)
                    elif w.deadline is not None and time.monotonic() > w.deadline:
                        finished.append((w.task, self._timed_out_row(w)))
                    else:
                        continue
                    w.stop(kill=True)
                    if w.task is not None:
                        restore_after_kill(w.task[2])
                    # a replacement pays the start-up again; only when there is work for it
                    workers[i] = _Worker(self._ctx, self.settings) if pending else None
                workers = [w for w in workers if w is not None]
                self.unreported.extend(finished)
                while self.unreported:
                    yield self.unreported.popleft()
        finally:
            for w in workers:
                self.unreported.extend(self._drain(w))  # finished while the driver was being stopped
                busy = w.task
                w.stop(kill=busy is not None)
                if busy is not None:
                    restore_after_kill(busy[2])

    def _drain(self, w: _Worker) -> list:
        done = []
        while True:
            try:
                if not w.conn.poll():
                    break
                msg = w.conn.recv()
            except (EOFError, OSError):
                break
            if msg[0] == "ready":
                w.ready, w.id = True, msg[1]
                self.startup_s.append(time.perf_counter() - w.t_start)
                self._failed_starts = 0
            elif msg[0] == "done":
                done.append((w.task, msg[2]))
                w.task = w.deadline = None
        return done

    def _died(self, w: _Worker) -> list:
        code = w.proc.exitcode
        if not w.ready:
            self._failed_starts += 1
            if self._failed_starts >= MAX_START_FAILURES:
                raise RuntimeError(f"batch worker processes exit before they are ready (exit code {code}); "
                                   "run one `autorig fit MESH` to see why")
        if w.task is None:
            return []
        if code is not None and code < 0:
            sig = signal.Signals(-code).name
            why = f"killed by {sig}" + (" (the OS stops a process that runs out of memory so)" if sig == "SIGKILL" else "")
        else:
            why = f"exited with code {code}"
        row = {"name": w.task[0], "input": w.task[1], "status": "failed", "worker": w.id,
               "reason": f"the worker process died while fitting it: {why}", "timings_s": {}, "joint_error": None}
        return [(w.task, row)]

    def _timed_out_row(self, w: _Worker) -> dict:
        return {"name": w.task[0], "input": w.task[1], "status": "timed_out", "worker": w.id,
                "reason": f"took longer than the limit of {self.timeout:g} s; its worker was stopped",
                "timings_s": {"total": float(self.timeout)}, "joint_error": None}

