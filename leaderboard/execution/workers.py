"""A pool of worker processes that outlives what goes wrong in them.

Unlike ``concurrent.futures.ProcessPoolExecutor``, where one worker that dies breaks the
whole pool and a hung task can never be stopped, each :class:`WorkerPool` worker is watched
on its own: a task past its deadline gets its worker killed, a worker that dies (``os._exit``,
a crash, the OOM killer) fails only its current task, and either way a fresh worker takes its
place. Workers ignore Ctrl-C (the main process handles it and stops them) and end with the
main process, even when that is killed with ``kill -9``
(:func:`~leaderboard.sandbox.host.die_with_parent`).

The pool is driven by its owner's event loop: :meth:`WorkerPool.waitables` lists what to
``multiprocessing.connection.wait`` on, :meth:`WorkerPool.collect` turns what became ready
(and the deadlines that passed) into results and hands queued tasks to idle workers.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

from leaderboard.sandbox.confine import kill_tree, not_dumpable
from leaderboard.sandbox.host import close_hosts, die_with_parent, mp_context, remove_scratch

__all__ = ["WorkerPool"]

Outcome = tuple[str, Any]
#: Extra seconds the pool waits past a task's timeout before it kills the worker, so that the
#: worker's own, more precise report of a policy that ran out of time arrives first.
KILL_GRACE_S = 2.0


def _worker_main(conn: Connection, fn: Callable[..., Outcome], parent_pid: int, path: list[str]) -> None:
    die_with_parent(parent_pid)
    not_dumpable()  # it holds the env: no process of its user may read or write its memory
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to handle
    sys.path[:] = path
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    while True:
        try:
            item = conn.recv()
        except (EOFError, OSError):
            item = None
        if item is None:
            close_hosts()  # the policies' processes, their descendants and scratch folders
            os._exit(0)
        key, args = item
        try:
            outcome = fn(*args)
        except BaseException as err:  # SystemExit, KeyboardInterrupt: the task fails, the worker goes on
            outcome = ("error", f"{type(err).__name__}: {err}")
        try:
            conn.send((key, outcome))
        except (OSError, ValueError):
            os._exit(1)


@dataclass
class _Worker:
    process: Any
    conn: Connection
    key: Hashable | None = None
    deadline: float = float("inf")
    started: float = field(default=0.0)


class WorkerPool:
    """Up to ``size`` persistent worker processes running ``fn(*args) -> (status, payload)``.

    Args:
        size: Number of workers (started as tasks arrive).
        fn: The task function (module-level, so that it also works where processes are spawned).
        timeout: Seconds a task may run before its worker is killed (``None``: no limit).
    """

    def __init__(self, size: int, fn: Callable[..., Outcome], timeout: float | None) -> None:
        if size < 1:
            raise ValueError(f"size={size!r} is invalid: expected an integer >= 1")
        self.size, self.fn, self.timeout = size, fn, timeout
        self._ctx = mp_context()
        self._workers: list[_Worker] = []
        self._queue: deque[tuple[Hashable, tuple[Any, ...]]] = deque()

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def pending(self) -> int:
        """Tasks queued or running."""
        return len(self._queue) + sum(1 for w in self._workers if w.key is not None)

    def submit(self, key: Hashable, *args: Any) -> None:
        """Queue ``fn(*args)``; its result comes back from :meth:`collect` under ``key``."""
        self._queue.append((key, args))
        self._dispatch()

    def _start(self) -> _Worker:
        self._ctx = mp_context()  # flushes this process's output first
        conn, child = self._ctx.Pipe()
        # Not daemonic: a worker starts the processes of third-party policies.
        process = self._ctx.Process(
            target=_worker_main, args=(child, self.fn, os.getpid(), list(sys.path)), name="leaderboard-worker"
        )
        process.start()
        child.close()
        return _Worker(process, conn)

    def _dispatch(self) -> None:
        self._workers = [w for w in self._workers if w.key is not None or w.process.is_alive()]
        while self._queue:
            idle = next((w for w in self._workers if w.key is None), None)
            if idle is None:
                if len(self._workers) >= self.size:
                    return
                idle = self._start()
                self._workers.append(idle)
            key, args = self._queue.popleft()
            try:
                idle.conn.send((key, args))
            except (OSError, ValueError):  # died while idle: replace it and retry the task
                self._retire(idle)
                self._queue.appendleft((key, args))
                continue
            now = time.monotonic()
            idle.key, idle.started = key, now
            idle.deadline = now + self.timeout + KILL_GRACE_S if self.timeout is not None else float("inf")

    def waitables(self) -> list[Any]:
        """The connections and process sentinels of the busy workers."""
        busy = [w for w in self._workers if w.key is not None]
        return [w.conn for w in busy] + [w.process.sentinel for w in busy]

    def next_timeout(self) -> float | None:
        """Seconds until the nearest deadline of a running task (``None``: none)."""
        deadlines = [w.deadline for w in self._workers if w.key is not None and w.deadline < float("inf")]
        return max(min(deadlines) - time.monotonic(), 0.0) if deadlines else None

    def _retire(self, worker: _Worker) -> None:
        if worker.process.is_alive():
            # With its policy hosts and whatever they started, which would outlive a plain kill.
            kill_tree(worker.process.pid)
        worker.process.join(5)
        remove_scratch(worker.process.pid)
        worker.conn.close()
        if worker in self._workers:
            self._workers.remove(worker)

    def collect(self, ready: Any) -> list[tuple[Hashable, Outcome]]:
        """Results of the tasks that finished, died or ran out of time; then dispatch queued ones."""
        ready, now, results = set(ready), time.monotonic(), []
        for worker in [w for w in self._workers if w.key is not None]:
            key = worker.key
            if worker.conn in ready or worker.process.sentinel in ready:
                try:
                    if worker.conn.poll():
                        done_key, outcome = worker.conn.recv()
                        worker.key = None
                        results.append((done_key, outcome))
                        continue
                except (EOFError, OSError):
                    pass
                worker.process.join(5)
                code = worker.process.exitcode
                how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                results.append((key, ("error", f"its worker process died ({how}); the worker was replaced")))
                self._retire(worker)
            elif now >= worker.deadline:
                self._retire(worker)
                results.append(
                    (
                        key,
                        (
                            "error",
                            f"the episode did not finish within the episode timeout of {self.timeout:g} s; its "
                            "worker process was stopped (raise --episode-timeout if it needs longer)",
                        ),
                    )
                )
        self._dispatch()
        return results

    def close(self) -> None:
        """Stop every worker (asked first, killed if it does not stop within a second)."""
        for worker in self._workers:
            try:
                worker.conn.send(None)
            except (OSError, ValueError):
                pass
        end = time.monotonic() + 1.0
        for worker in list(self._workers):
            worker.process.join(max(end - time.monotonic(), 0.0))
            self._retire(worker)
        self._workers = []
        self._queue.clear()
