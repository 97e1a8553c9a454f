"""The one executor of the studies: many items, serially, in worker processes or on Dask.

:meth:`Executor.run` calls ``fn(item)`` for every item and hands each result
to ``on_done(index, result)`` in the calling process, as results arrive.
The caller never sees the pool:

- Ctrl-C (KeyboardInterrupt in the calling process) cancels what has not
  started; with processes the items already running finish and are
  delivered; then KeyboardInterrupt is raised again.
- A worker that dies (killed, out of memory: ``BrokenProcessPool``, or Dask's
  ``KilledWorker``) loses the items it and the pool still held: each is handed
  to ``on_lost(index, reason)`` and the run ends normally with the others.
- Worker processes ignore SIGINT (the calling process decides) and exit when
  the calling process dies, even by ``kill -9`` (``PR_SET_PDEATHSIG`` on
  Linux, and a watch of the parent's pid everywhere).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Any, Callable, Sequence, TextIO

from uvservo.errors import ConfigError

__all__ = ["Executor", "chunks", "dask_distributed", "held_signals"]


def dask_distributed():
    """The ``distributed`` module; ConfigError naming the extra to install when it is missing."""
    try:
        import distributed
    except ImportError:
        raise ConfigError(
            "--scheduler and --dask need Dask distributed, which is not installed: pip install 'uvservo[dask]'"
        ) from None
    return distributed


def chunks(items: list, size: int, workers: int = 1) -> list[list]:
    """``items`` in order, in chunks of at most ``size``, smaller toward the end.

    No chunk holds more than an eighth of what is left per worker, so that
    ``workers`` finish together (the last chunks hold one item each).
    """
    out, i = [], 0
    while i < len(items):
        n = max(1, min(size, (len(items) - i) // (8 * workers)))
        out.append(items[i : i + n])
        i += n
    return out


def _watch_parent(parent: int) -> None:  # pragma: no cover - runs in the worker processes
    """Worker initializer: leave Ctrl-C to the calling process, and die with it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            PR_SET_PDEATHSIG = 1
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before the signal was asked for
        os._exit(1)

    def watch() -> None:
        import time

        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="uvservo-parent-watch", daemon=True).start()


class Executor:
    """Where the items of a study run.

    Parameters
    ----------
    workers : int
        Processes (``ProcessPoolExecutor``) when above 1, or the workers of a
        Dask ``LocalCluster`` with ``dask_local``. 1 runs in this process.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``) to run on.
    dask_local : bool
        Run on a ``distributed.LocalCluster`` of ``workers`` processes.
    stream : text file, optional
        Where the Dask connection is reported (default standard error).

    Raises
    ------
    ConfigError
        ``workers`` below 1, both Dask choices, or Dask asked for and not installed.
    """

    def __init__(self, workers: int = 1, scheduler: str | None = None, dask_local: bool = False, stream: TextIO | None = None):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError(f"--workers takes a number of processes >= 1; got {workers}")
        if scheduler is not None and dask_local:
            raise ConfigError("give either --scheduler ADDRESS or --dask local, not both")
        if scheduler is not None or dask_local:
            dask_distributed()  # a missing install fails before anything runs
        self.workers, self.scheduler, self.dask_local = workers, scheduler, dask_local
        self.stream = stream

    @property
    def parallel(self) -> bool:
        return self.scheduler is not None or self.dask_local or self.workers > 1

    def describe(self) -> str:
        """Where the items run, in words."""
        if self.scheduler is not None:
            return f"Dask scheduler {self.scheduler}"
        if self.dask_local:
            return f"Dask LocalCluster, {self.workers} worker(s)"
        return f"{self.workers} process(es)" if self.workers > 1 else "this process"

    def run(self, fn: Callable[[Any], Any], items: Sequence[Any], on_done: Callable[[int, Any], None],
            on_lost: Callable[[int, str], None] | None = None) -> None:
        """``fn(item)`` for every item; ``on_done(i, result)`` as each arrives, ``on_lost(i, reason)`` for lost ones.

        ``fn`` and the items must pickle when the executor is parallel.
        Exceptions raised by ``fn`` (other than a dying worker) propagate.
        """
        if not items:
            return
        if self.scheduler is not None or self.dask_local:
            self._dask(fn, items, on_done, on_lost)
        elif self.workers > 1 and len(items) > 1:
            self._processes(fn, items, on_done, on_lost)
        else:
            for i, item in enumerate(items):
                on_done(i, fn(item))

    def _processes(self, fn, items, on_done, on_lost) -> None:
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        pool = ProcessPoolExecutor(max_workers=min(self.workers, len(items)), initializer=_watch_parent, initargs=(os.getpid(),))
        futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        taken: set = set()
        try:
            try:
                for future in as_completed(futures):
                    result = future.result()
                    taken.add(future)
                    on_done(futures[future], result)
            except BrokenProcessPool as err:
                lost = sorted(i for f, i in futures.items() if f not in taken)
                reason = f"a worker process died before its result came back ({err})"
                for f, i in futures.items():  # what finished before the pool broke is kept
                    if f not in taken and f.done() and not f.cancelled() and f.exception() is None:
                        taken.add(f)
                        on_done(i, f.result())
                        lost.remove(i)
                for i in lost:
                    if on_lost is None:
                        raise
                    on_lost(i, reason)
        except KeyboardInterrupt:
            for f in futures:
                f.cancel()
            pool.shutdown(wait=True)  # the items already running finish, and are kept
            for f, i in futures.items():
                if f not in taken and f.done() and not f.cancelled() and f.exception() is None:
                    on_done(i, f.result())
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def _dask(self, fn, items, on_done, on_lost) -> None:
        import logging

        distributed = dask_distributed()
        stream = self.stream or sys.stderr
        cluster = None
        if self.scheduler is None:
            cluster = distributed.LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR
            )
            client = distributed.Client(cluster)
            print(f"Dask LocalCluster of {self.workers} worker process(es)", file=stream, flush=True)
        else:
            try:
                client = distributed.Client(self.scheduler, timeout=10)
            except (OSError, TimeoutError, ValueError) as err:
                raise ConfigError(f"--scheduler {self.scheduler}: cannot connect to the Dask scheduler ({err})") from None
            print(f"Dask scheduler {self.scheduler}", file=stream, flush=True)
        killed = getattr(distributed, "KilledWorker", None) or getattr(distributed.scheduler, "KilledWorker")
        try:
            futures = [client.submit(fn, item, pure=False) for item in items]
            index = {f.key: i for i, f in enumerate(futures)}
            try:
                for future in distributed.as_completed(futures):
                    try:
                        result = future.result()
                    except killed as err:
                        if on_lost is None:
                            raise
                        on_lost(index[future.key], f"the Dask worker running it died ({err})")
                        continue
                    on_done(index[future.key], result)
            except KeyboardInterrupt:
                client.cancel(futures)
                raise
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


class held_signals:
    """A block that SIGINT, SIGTERM and SIGHUP do not cut short: they are noted in :attr:`received`.

    Used around the final writes of a study, so that the files are complete
    whatever arrives; the caller then reports the interruption. Outside the
    main thread (where handlers cannot be set) it holds nothing.
    """

    SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))

    def __init__(self):
        self.received: int | None = None
        self._previous: dict = {}

    def _note(self, signum, frame) -> None:
        self.received = signum

    def __enter__(self) -> "held_signals":
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                try:
                    self._previous[s] = signal.signal(s, self._note)
                except (OSError, ValueError):
                    pass
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
