"""A pool of planning processes with a bounded queue, deadlines and replacement of lost workers.

Planning holds the GIL, so it runs in worker processes (started from a ``forkserver`` that never
plans, so each worker starts with OMPL untouched). One dispatcher thread hands jobs to idle
workers and collects their answers. Every job ends in exactly one call of its ``done`` callback:
the reply's JSON bytes, or a ``PlanningError``:

- every place (workers + queue) is taken: ``busy`` for the client holding the most places
  (see fair_queue.py): at once from ``submit`` if that is the newcomer, else for that client's
  newest queued job;
- a worker overruns its job's deadline, crashes or is killed: ``internal`` with what happened,
  and a fresh worker takes its place;
- the pool closes with jobs still pending or running: ``internal`` ("shutting down");
- the job is canceled (``cancel``): ``internal`` ("canceled"), at once; a worker running it is
  killed and replaced, so the place is free again without waiting for the solve to end.

Seeds: OMPL takes a seed only in a process that has not planned yet, so a seeded job goes to a
worker that has never planned; when none is idle, an idle used one is replaced by a fresh one.
"""

from __future__ import annotations

import logging
import os
import selectors
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.limits import SIMPLIFY_MAX_TIME
from planner_service.protocol.requests import PlanRequest
from planner_service.service.fair_queue import FairQueue, biggest_holder
from planner_service.service.mapstore import MapHandle

log = logging.getLogger("planner_service.service.workers")

# Beyond its time limit a job may take this long (simplification, interpolation, process hops).
DEADLINE_GRACE = 3.0


@dataclass
class Job:
    request: PlanRequest
    handle: MapHandle
    done: Callable[[bytes | PlanningError], None]
    client: str = "anonymous"  # who asked (fair_queue.py shares the places among clients)
    submitted: float = field(default_factory=time.monotonic)

    @property
    def budget(self) -> float:
        return self.request.time_limit + (SIMPLIFY_MAX_TIME if self.request.simplify else 0.0) + DEADLINE_GRACE


def worker_main(conn) -> None:
    """The loop of one worker process: a job in, JSON bytes or an error out."""
    from ompl import util as ou

    from planner_service.planning.pipeline import plan
    from planner_service.service.mapstore import open_map

    ou.setLogLevel(ou.LogLevel.LOG_ERROR)
    maps: dict[str, tuple[int, object]] = {}
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        request, handle = message
        try:
            cached = maps.get(handle.name)
            if cached is None or cached[0] != handle.generation or \
                    not all(cached[1].has_clearance(unknown_is_free) for unknown_is_free in handle.fields):
                maps[handle.name] = (handle.generation, open_map(handle))
            occupancy_map = maps[handle.name][1]
            reply = plan(request, {handle.name: occupancy_map}, in_this_process=True).reply
            conn.send(("ok", reply.to_json()))
        except PlanningError as e:
            conn.send(("error", e.code.value, e.message))
        except Exception as e:  # noqa: BLE001 - a bug must come back as `internal`, not kill the worker
            log.exception("planning failed")
            conn.send(("error", ErrorCode.INTERNAL.value, f"planning failed: {type(e).__name__}: {e}"))


class Worker:
    def __init__(self, context, index: int):
        self.index = index
        self.conn, child = context.Pipe()
        self.process = context.Process(target=worker_main, args=(child,), name=f"planner-worker-{index}",
                                       daemon=True)
        self.process.start()
        child.close()
        self.job: Job | None = None
        self.deadline = 0.0
        self.pristine = True

    @property
    def pid(self) -> int:
        return self.process.pid

    def give(self, job: Job) -> None:
        self.job = job
        self.deadline = time.monotonic() + job.budget
        self.pristine = False
        self.conn.send((job.request, job.handle))

    def stop(self, kill: bool = False) -> None:
        if kill:
            self.process.kill()
        else:
            try:
                self.conn.send(None)
            except OSError:
                pass
        self.process.join(timeout=2.0)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=2.0)
        self.conn.close()


class WorkerPool:
    def __init__(self, size: int, queue_limit: int, on_change: Callable[[], None] | None = None):
        from planner_service.planning.seeding import fresh_context

        self.context = fresh_context()
        self.size = size
        self.queue_limit = queue_limit
        self.on_change = on_change or (lambda: None)
        self._lock = threading.Lock()
        self._pending: FairQueue[Job] = FairQueue()
        self._next_index = 0
        self._selector = selectors.DefaultSelector()  # kept, not rebuilt at every wait
        self._wake_r, self._wake_w = os.pipe()
        self._selector.register(self._wake_r, selectors.EVENT_READ, None)
        self._workers = [self._new_worker() for _ in range(size)]
        self._closing = False
        self._thread = threading.Thread(target=self._run, name="planner-dispatcher", daemon=True)
        self._thread.start()

    def _new_worker(self) -> Worker:
        self._next_index += 1
        worker = Worker(self.context, self._next_index)
        self._selector.register(worker.conn, selectors.EVENT_READ, worker)
        self._selector.register(worker.process.sentinel, selectors.EVENT_READ, worker)
        return worker

    # ---------------------------------------------------------------- public

    def submit(self, job: Job) -> None:
        refused = None
        with self._lock:
            if self._closing:
                raise PlanningError(ErrorCode.BUSY, "the service is shutting down")
            running = [w.job.client for w in self._workers if w.job is not None]
            if len(running) + len(self._pending) >= self.size + self.queue_limit:
                loser = biggest_holder(running, self._pending, job.client)
                busy = PlanningError(ErrorCode.BUSY, f"all {self.size} workers are busy and {len(self._pending)} "
                                                     f"requests are queued; client {loser!r} holds the most of "
                                                     "them: try again")
                if loser == job.client:
                    raise busy
                refused = (self._pending.pop_newest(loser), busy)
            self._pending.push(job)
        if refused is not None:
            self._finish(*refused)
        self._wake()

    def cancel(self, job: Job) -> bool:
        """Stop a job waiting or running; False if it had already ended (or the pool is closing,
        which ends every job itself)."""
        with self._lock:
            if self._closing:
                return False
            running = next((w for w in self._workers if w.job is job), None)
            if running is not None:
                running.job = None
                self._replace(running, kill=True)
            elif not self._pending.remove(job):
                return False
        self._finish(job, PlanningError(ErrorCode.INTERNAL, "canceled"))
        self._wake()
        return True

    def stats(self) -> dict:
        with self._lock:
            return {"workers": self.size, "busy": sum(w.job is not None for w in self._workers),
                    "queued": len(self._pending), "worker_pids": [w.pid for w in self._workers]}

    def close(self, grace: float = 1.0) -> None:
        """Finish what runs within ``grace`` seconds, fail the rest, stop the workers (once: a
        second call does nothing)."""
        with self._lock:
            if self._closing:
                return
            self._closing = True
            pending = self._pending.drain()
        for job in pending:
            self._finish(job, PlanningError(ErrorCode.INTERNAL, "the service is shutting down"))
        end = time.monotonic() + grace
        while time.monotonic() < end and any(w.job is not None for w in self._workers):
            time.sleep(0.02)
        self._wake()
        self._thread.join(timeout=2.0)
        with self._lock:
            workers = list(self._workers)
        for w in workers:
            if w.job is not None:
                job, w.job = w.job, None
                self._finish(job, PlanningError(ErrorCode.INTERNAL, "the service is shutting down"))
            w.stop(kill=True)
        self._selector.close()
        os.close(self._wake_r)
        os.close(self._wake_w)

    # ---------------------------------------------------------------- dispatcher

    def _wake(self) -> None:
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass

    def _run(self) -> None:
        while True:
            with self._lock:
                if self._closing and not any(w.job for w in self._workers):
                    return
                assigned = self._assign()
                deadline = min((w.deadline for w in self._workers if w.job is not None),
                               default=time.monotonic() + 1.0)
            if assigned:
                self.on_change()
            ready = set()
            for key, _ in self._selector.select(max(0.0, deadline - time.monotonic())):
                if key.data is None:
                    os.read(self._wake_r, 4096)
                else:
                    ready.add(key.fileobj)
            self._collect(ready)

    def _assign(self) -> bool:
        """Hand pending jobs to idle workers (called with the lock held); True if any was."""
        assigned = False
        while len(self._pending) and not self._closing:
            job = self._pending.peek()
            idle = [w for w in self._workers if w.job is None]
            if not idle:
                break
            if job.request.seed is not None:
                fresh = [w for w in idle if w.pristine]
                if not fresh:
                    self._replace(idle[0])
                    continue
                worker = fresh[0]
            else:
                used = [w for w in idle if not w.pristine]
                worker = (used or idle)[0]
            self._pending.pop()
            try:
                worker.give(job)
                assigned = True
            except OSError:
                worker.job = None
                self._pending.push_front(job)
                self._replace(worker)
        return assigned

    def _collect(self, ready) -> None:
        now = time.monotonic()
        finished: list[tuple[Job, bytes | PlanningError]] = []
        with self._lock:
            for w in list(self._workers):
                if w.job is not None and w.conn in ready:
                    try:
                        message = w.conn.recv()
                    except (EOFError, OSError):
                        message = None
                    if message is not None:
                        finished.append((w.job, message[1] if message[0] == "ok"
                                         else PlanningError(message[1], message[2])))
                        w.job = None
                        continue
                if w.process.sentinel in ready and not w.process.is_alive():
                    if w.job is not None:
                        finished.append((w.job, PlanningError(
                            ErrorCode.INTERNAL, f"the planning worker died (exit code {w.process.exitcode}) "
                                                f"during this request; it has been replaced")))
                        w.job = None
                    self._replace(w)
                elif w.job is not None and now > w.deadline:
                    finished.append((w.job, PlanningError(
                        ErrorCode.INTERNAL, f"planning overran its deadline of {w.job.budget:.1f} s; "
                                            f"the worker was stopped and replaced")))
                    w.job = None
                    self._replace(w, kill=True)
            if finished:
                self._assign()  # the freed workers start their next jobs before the replies go out
        for job, result in finished:
            self._finish(job, result)
        if finished:
            self.on_change()

    def _replace(self, worker: Worker, kill: bool = False) -> None:
        """Swap a worker for a fresh one (called with the lock held)."""
        self._selector.unregister(worker.conn)
        self._selector.unregister(worker.process.sentinel)
        i = self._workers.index(worker)
        self._workers[i] = self._new_worker()
        threading.Thread(target=worker.stop, kwargs={"kill": kill}, daemon=True).start()

    @staticmethod
    def _finish(job: Job, result: bytes | PlanningError) -> None:
        try:
            job.done(result)
        except Exception:  # noqa: BLE001 - one bad callback must not stop the dispatcher
            log.exception("a job's done callback failed")
