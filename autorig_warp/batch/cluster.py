"""The same batch on a Dask cluster (``dask.distributed``, the optional
``cluster`` extra).

The driver keeps two meshes per worker thread submitted (one running, one
queued to hide the round trip), and submits the next each time one
finishes: the rows stream back into the manifest as they come. Each task
sends an event when it starts on its thread, and the mesh's clock starts
then, so the per-mesh time limit means the same as on the local pool. A mesh past its limit is recorded
as timed out and its worker is restarted by its nanny (a thread cannot be
stopped otherwise); meshes that were running on it are run again elsewhere.
Each worker gets the allocation thresholds glibc settles on in a plain
process (mmap above 32 MiB, trim above 64 MiB) before its warm-up
(:func:`restore_malloc`): with the 64 KiB trim threshold a nanny's
environment sets, a mesh took 1.3-1.7 times as long inside a worker as on
the local pool.

Workers run the same code on the same paths: ``autorig_warp`` (and its
dependencies) installed on every worker, the inputs and the batch folder on
a file system they all see under the same path.
"""

from __future__ import annotations

import ctypes
import heapq
import os
import queue
import secrets
import threading
import time
from collections import deque

from distributed.diagnostics.plugin import WorkerPlugin

from .work import fit_one, restore_after_kill, warm_up, worker_id

__all__ = ["DaskRunner", "WarpWarmUp", "connect", "restore_malloc"]

# seconds each worker spent warming up, kept in the worker process
_WARM = {}
# the event a task sends when it starts
_STARTED = "autorig-fit-started"
# glibc's mallopt parameters (malloc.h), and the ceiling of its dynamic mmap
# threshold on 64-bit systems (DEFAULT_MMAP_THRESHOLD_MAX)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_MAX = 32 << 20


def restore_malloc() -> bool:
    """Set the allocation thresholds glibc settles on in a plain process
    (fixed at 32 MiB / 64 MiB), where its environment fixed a lower one.

    A Dask nanny starts its worker with ``MALLOC_TRIM_THRESHOLD_=65536``
    (``distributed.nanny.pre-spawn-environ``, so that freed memory shows in
    its memory reports at once). Setting any threshold turns off glibc's
    dynamic one (``mallopt(3)``, "M_MMAP_THRESHOLD"), so every array above
    128 KiB is then a fresh ``mmap`` whose pages the kernel faults in and
    zeroes again: a fit allocates and frees its voxel grids and weight arrays
    mesh after mesh, and on this machine that cost 85-105 ms of system time
    a mesh (10 ms without), about a quarter of a mesh's time
    (``benchmarks/bench_batch.py --compare``). The thresholds set here are
    where glibc's dynamic ones settle after large blocks were freed (mmap
    above 32 MiB, trim above twice that), what a local pool's worker gets.

    Returns
    -------
    bool
        True where it set them: a threshold was in the environment and the C
        library has ``mallopt`` (glibc; elsewhere nothing is done).
    """
    if not any(k in os.environ for k in ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_")):
        return False  # the dynamic thresholds are on
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX)) and bool(
        mallopt(_M_TRIM_THRESHOLD, 2 * _MMAP_THRESHOLD_MAX))


def connect(scheduler: str):
    """A :class:`distributed.Client` on a running scheduler (``tcp://HOST:8786``)."""
    from distributed import Client

    from ..errors import InputError

    # A client that registers while the scheduler is busy with other streams
    # (a worker being restarted, as after a timed-out mesh) can read a batch
    # of two messages where its handshake expects one and fail an assert
    # inside distributed (seen here about once in 15 runs of the Dask test);
    # a second try finds the scheduler settled. A scheduler that is not there
    # fails with OSError/TimeoutError at once, which is not retried.
    for attempt in range(3):
        try:
            return Client(scheduler, timeout=30)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        except AssertionError:
            if attempt == 2:
                raise InputError(f"the Dask scheduler at {scheduler} did not complete the client handshake "
                                 "(3 tries)") from None
            time.sleep(0.5 * (attempt + 1))


class WarpWarmUp(WorkerPlugin):
    """Load the Warp kernels once per worker process (and again in a worker
    that restarts), off its event loop: a long compile must not stop its
    heartbeats; and first give the worker glibc's dynamic allocation
    thresholds back (:func:`restore_malloc`)."""

    name = "autorig-warm-up"

    def __init__(self, device: str = "cpu"):
        self.device = device

    async def setup(self, worker):
        import asyncio

        _WARM["malloc_restored"] = restore_malloc()
        seconds = await asyncio.get_running_loop().run_in_executor(None, warm_up, self.device)
        _WARM["seconds"] = seconds


def _warm_seconds():
    return _WARM.get("seconds")


def _dask_task(key: str, path: str, folder: str, settings: dict) -> dict:
    from distributed import get_worker

    worker = get_worker()
    worker.log_event(_STARTED, key)  # the driver's clock for this mesh starts now
    row = fit_one(path, folder, settings)
    row["worker"] = f"{worker.address} ({worker_id()})"
    return row


class _Deadlines:
    """Each running task's deadline, in a heap: O(log n) per mesh, however
    many are in flight. A task run again (its worker was restarted) starts
    again; the older deadline is then stale and skipped."""

    def __init__(self, timeout: float | None):
        self.timeout = timeout
        self.heap, self.latest = [], {}

    def started(self, when: float, key: str) -> None:
        if self.timeout:
            self.latest[key] = when + self.timeout
            heapq.heappush(self.heap, (when + self.timeout, key))

    def finished(self, key: str) -> None:
        self.latest.pop(key, None)  # its heap entry is now stale

    def _drop_stale(self) -> None:
        while self.heap and self.latest.get(self.heap[0][1]) != self.heap[0][0]:
            heapq.heappop(self.heap)

    def wait_s(self) -> float:
        self._drop_stale()
        return min(1.0, max(0.01, self.heap[0][0] - time.monotonic())) if self.heap else 1.0

    def expired(self) -> list:
        now, keys = time.monotonic(), []
        self._drop_stale()
        while self.heap and self.heap[0][0] < now:
            keys.append(heapq.heappop(self.heap)[1])
            del self.latest[keys[-1]]
            self._drop_stale()
        return keys


class DaskRunner:
    """Run tasks on a Dask cluster; the same interface as
    :class:`~autorig_warp.batch.local.LocalPool`.

    Parameters
    ----------
    settings : dict
    client : distributed.Client
    timeout : float, optional
    owns_client : bool
        Close ``client`` at the end (fit_many made it from ``scheduler=``).

    Attributes
    ----------
    startup_s : list of float
        Warm-up seconds of each worker (imports and Warp kernels; the
        worker processes were started by whoever started the cluster).
    unreported : list of (task, row)
        Meshes that finished but were not yielded when the run was stopped.
    timeline : dict
        Per mesh name, ``time.monotonic()`` of its ``submit``, its ``start``
        on the worker (the worker's clock, same machine assumed) and its
        ``result`` reaching the driver; ``"(run)"``: the run's start and the
        end of the workers' warm-up. For profiling (``bench_batch --compare``).
    """

    def __init__(self, settings: dict, *, client, timeout: float | None = None, owns_client: bool = False):
        self.settings = settings
        self.client = client
        self.owns_client = owns_client
        self.timeout = timeout
        self.startup_s = []
        self.unreported = []
        self._restarts = []
        self.timeline = {}

    def close(self) -> None:
        """Close the client when this runner made it (``scheduler=``)."""
        if self.owns_client:
            self.client.close()

    def _threads(self) -> int:
        return max(1, sum(self.client.nthreads().values()))

    def run(self, tasks):
        """Yield ``(task, row)`` as each task finishes."""
        client = self.client
        self.timeline["(run)"] = {"submit": time.monotonic()}
        self._warm_workers()
        self.timeline["(run)"]["start"] = time.monotonic()  # the workers are warm
        # both filled from the client's threads: futures that finished (their
        # done callbacks) and (time, key) of tasks that started (their events)
        finished, started = queue.Queue(), queue.Queue()
        client.subscribe_topic(_STARTED, lambda event: started.put((time.monotonic(), event[1], event[0])))
        names = {}
        pending, inflight, by_key = deque(tasks), {}, {}
        clock = _Deadlines(self.timeout)
        threads, checked = self._threads(), time.monotonic()
        try:
            while pending or inflight:
                if time.monotonic() - checked > 2.0:  # workers may join or leave
                    threads, checked = self._threads(), time.monotonic()
                # one task queued per thread beyond those running hides the round trip
                while pending and len(inflight) < 2 * threads:
                    task = pending.popleft()
                    key = f"autorig-fit-{task[0]}-{secrets.token_hex(4)}"
                    fut = client.submit(_dask_task, key, *task[1:], self.settings, pure=False, key=key)
                    inflight[fut], by_key[key], names[key] = task, fut, task[0]
                    self.timeline[task[0]] = {"submit": time.monotonic()}
                    fut.add_done_callback(finished.put)
                for task, row in self._next_rows(inflight, by_key, clock, finished, started, names):
                    self.timeline.setdefault(task[0], {})["result"] = time.monotonic()
                    yield task, row
        finally:
            self._drain_finished(inflight, finished)
            for thread in self._restarts:  # a cluster left mid-restart logs errors when it closes
                thread.join(60.0)
            client.unsubscribe_topic(_STARTED)
            # a running task cannot be stopped from here; it finishes its own
            # folder (or cleans it up) and the next run redoes it, unrecorded
            client.cancel(list(inflight))

    def _drain_finished(self, inflight: dict, finished: queue.Queue) -> None:
        """Keep the rows of meshes that finished while the driver was being stopped."""
        while True:
            try:
                fut = finished.get_nowait()
            except queue.Empty:
                return
            task = inflight.pop(fut, None)
            if task is not None and fut.status == "finished":
                self.unreported.append((task, fut.result()))

    def _next_rows(self, inflight: dict, by_key: dict, clock, finished: queue.Queue, started: queue.Queue,
                   names: dict) -> list:
        """Wait (at most a second, so Ctrl-C is seen) for tasks to finish or
        to pass their limit; the rows of those."""
        while True:
            try:
                when, key, stamp = started.get_nowait()
            except queue.Empty:
                break
            clock.started(when, key)
            # the worker's own clock (time.time()), on the driver's monotonic scale
            self.timeline.setdefault(names.get(key), {})["start"] = stamp - time.time() + time.monotonic()
        done = []
        try:
            done.append(finished.get(timeout=clock.wait_s()))
            while True:
                done.append(finished.get_nowait())
        except queue.Empty:
            pass
        rows = []
        for fut in done:
            task = inflight.pop(fut, None)  # None: one already recorded as timed out
            if task is not None:
                by_key.pop(fut.key, None)
                clock.finished(fut.key)
                rows.append((task, self._row(fut, task)))
        for key in clock.expired():
            fut = by_key.pop(key, None)
            if fut is not None and fut in inflight:
                task = inflight.pop(fut)
                rows.append((task, self._stop(fut, task)))
        return rows

    def _warm_workers(self) -> None:
        from ..errors import InputError

        try:
            self.client.wait_for_workers(1, timeout=120)
        except TimeoutError:
            raise InputError("the Dask cluster has no worker (waited 120 s); start some with "
                             "`dask worker SCHEDULER_ADDRESS`") from None
        try:
            self.client.register_plugin(WarpWarmUp(self.settings.get("device", "cpu")))
        except Exception as exc:  # noqa: BLE001  (whatever a worker raised, as the cluster reports it)
            raise InputError(f"the Dask workers cannot run autorig_warp ({type(exc).__name__}: {exc}); install "
                             "the same autorig_warp[cluster] on every worker") from None
        self.startup_s = [s for s in self.client.run(_warm_seconds).values() if s is not None]

    def _row(self, fut, task) -> dict:
        if fut.status == "finished":
            return fut.result()
        try:
            exc = fut.exception()
            why = f"{type(exc).__name__}: {exc}"
        except Exception as err:  # a cancelled future has no exception to give
            why = type(err).__name__
        return {"name": task[0], "input": task[1], "status": "failed", "worker": None, "timings_s": {},
                "joint_error": None, "reason": f"the cluster could not run it ({why}); a worker process died?"}

    def _restart(self, workers: list) -> None:
        try:
            self.client.restart_workers(workers, raise_for_error=False)
        except Exception:  # noqa: BLE001  (a worker without a nanny cannot be restarted; the batch goes on)
            pass

    def _stop(self, fut, task) -> dict:
        """A timed-out mesh: restart the worker running it (by its nanny)."""
        where = [w for w, keys in self.client.processing().items() if fut.key in keys]
        self.client.cancel([fut])
        if where:
            # in the background: the restart waits for the new worker, the other meshes need not
            thread = threading.Thread(target=self._restart, args=(where,), daemon=True)
            thread.start()
            self._restarts.append(thread)
        restore_after_kill(task[2])
        return {"name": task[0], "input": task[1], "status": "timed_out", "worker": where[0] if where else None,
                "reason": f"took longer than the limit of {self.timeout:g} s; its worker was restarted",
                "timings_s": {"total": float(self.timeout)}, "joint_error": None}
