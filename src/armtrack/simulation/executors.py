"""Where many runs go: local processes, or a Dask cluster.

Both executors apply one task (a picklable function, e.g. a study's
:func:`armtrack.study.runner.run_chunk`, a comparison's :func:`armtrack.compare.runner.run_chunk`
or the empirical region's chunk of initial states) to the same items (chunks fixed by the
caller) and yield each result as it finishes, in whatever order; the caller stores them;
``session()`` keeps one pool (or one Dask client) for several ``map`` calls in a row. They
know nothing of what a task simulates, so the analysis and every application above it share
them. Every worker
simulates with one thread (one BLAS thread, one Pinocchio thread), so the numbers never depend
on the executor or the number of workers.

* :class:`LocalExecutor` — a pool of ``workers`` processes (default: every core this process
  may use), started with ``spawn``; the workers ignore SIGINT, and on Ctrl-C the parent
  terminates them, so only the chunks in flight are lost. ``workers=1`` runs the tasks in this
  process, one after the other (no pool to start; a debugger or a part registered at run time
  sees them).
* :class:`DaskExecutor` — ``dask.distributed``: a :class:`~distributed.Client` connected to
  ``scheduler`` (``tcp://host:8786``) or to a :class:`~distributed.LocalCluster` of
  ``workers`` processes on 127.0.0.1. Each chunk is one task. A worker keeps the robots it
  loaded (:data:`armtrack.study.runner._CACHE`), so it loads each robot once.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import uuid
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from armtrack._validation import integer
from armtrack.errors import ConfigError
from armtrack.simulation.scheduler import CONNECT_TIMEOUT, check_scheduler

EXECUTORS = ("local", "dask")
#: environment of the worker processes: one thread per numerical library
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: memory of one worker process (bytes): Python with numpy, Pinocchio, pandas and a robot
#: loaded (about 200 MiB resident, measured), rounded up
WORKER_BYTES = 256 * 2**20


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


class LocalExecutor:
    """``workers`` local processes (default: all cores; never more than ``tasks``)."""

    name = "local"

    def __init__(self, workers: int | None = None, tasks: int | None = None) -> None:
        self.workers = worker_count(workers, tasks=tasks)
        self.in_process = workers is not None and worker_count(workers) == 1  # asked for one: this process

    def describe(self) -> dict[str, object]:
        return {"executor": self.name, "workers": self.workers}

    def map(self, task: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``task(item)`` for every item, yielded as they finish."""
        with self.session(len(items)) as session:
            yield from session.map(task, items)

    @contextlib.contextmanager
    def session(self, most: int | None = None) -> Iterator[_PoolSession | _InProcessSession]:
        """One pool of processes for several :meth:`map` calls in a row (e.g. the two phases of a
        comparison), started once; ``most``: no more processes than that many items."""
        if self.in_process:
            yield _InProcessSession()
            return
        n = self.workers if most is None else min(self.workers, max(1, most))
        with _environment(SINGLE_THREAD_ENV):
            pool = multiprocessing.get_context("spawn").Pool(n, _ignore_sigint)
        try:
            yield _PoolSession(pool)
            pool.close()
        finally:  # normal end, Ctrl-C or an error: no worker outlives the call
            pool.terminate()
            pool.join()


class DaskExecutor:
    """A Dask cluster: ``scheduler`` address (checked when the executor is made, see
    :func:`~armtrack.simulation.scheduler.check_scheduler`), or a local cluster of ``workers``
    processes (never more than ``tasks``)."""

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None, tasks: int | None = None) -> None:
        if scheduler is not None and workers is not None:
            raise ConfigError(
                "--scheduler and --workers contradict each other: --scheduler uses the workers of an existing "
                "cluster, --workers starts a local one"
            )
        self.scheduler = None if scheduler is None else check_scheduler(scheduler)
        self.workers = None if scheduler is not None else worker_count(workers, tasks=tasks)

    def describe(self) -> dict[str, object]:
        return {"executor": self.name, "workers": self.workers, "scheduler": self.scheduler}

    def map(self, task: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``task(item)`` for every item, one Dask task each, yielded as they finish."""
        with self.session() as session:
            yield from session.map(task, items)

    @contextlib.contextmanager
    def session(self, most: int | None = None) -> Iterator[_ClientSession]:
        """One client (and local cluster) for several :meth:`map` calls in a row."""
        with self._client() as client:
            yield _ClientSession(client)

    @contextlib.contextmanager
    def _client(self):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - the study extra is missing
            raise ConfigError("--executor dask needs dask.distributed: pip install 'armtrack[study]'") from exc
        if self.scheduler is not None:
            try:
                client = Client(self.scheduler, timeout=f"{CONNECT_TIMEOUT:g}s")
            except (OSError, TimeoutError) as exc:
                raise ConfigError(
                    f"--scheduler {self.scheduler}: cannot connect ({exc}); start one with `dask scheduler` and "
                    "`dask worker ADDRESS`, or use --workers N for a local cluster"
                ) from exc
            with client:
                yield client
            return
        # silence_logs: the workers' own log lines, down to the heartbeat error a worker logs when the
        # scheduler closes first; a task's error reaches the client as its future's exception
        with _environment(SINGLE_THREAD_ENV), LocalCluster(
            n_workers=self.workers, threads_per_worker=1, processes=True, host="127.0.0.1", protocol="tcp",
            dashboard_address=None, silence_logs=logging.CRITICAL,
        ) as cluster, Client(cluster) as client:  # fmt: skip
            yield client


class _PoolSession:
    """:meth:`LocalExecutor.session`: ``map`` on the session's pool."""

    def __init__(self, pool: Any) -> None:
        self.pool = pool

    def map(self, task: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``task(item)`` for every item, yielded as they finish."""
        yield from self.pool.imap_unordered(task, items)


class _InProcessSession:
    """:meth:`LocalExecutor.session` of one worker: ``map`` in this process, in order."""

    def map(self, task: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``task(item)`` for every item, one after the other."""
        for item in items:
            yield task(item)


class _ClientSession:
    """:meth:`DaskExecutor.session`: ``map`` on the session's client, one Dask task per item."""

    def __init__(self, client: Any) -> None:
        self.client = client

    def map(self, task: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``task(item)`` for every item, yielded as they finish."""
        from distributed import as_completed

        prefix = f"armtrack-{uuid.uuid4().hex[:12]}"  # keys unique within the client, across maps
        futures = [self.client.submit(task, item, key=f"{prefix}-{i}", pure=False) for i, item in enumerate(items)]
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            self.client.cancel(futures)


def make_executor(name: str, *, workers: int | None = None, scheduler: str | None = None, tasks: int | None = None):
    """The executor ``name`` (``"local"`` or ``"dask"``) for ``tasks`` tasks (None: unknown).

    Everything is checked here, before the caller creates any file: the worker count (see
    :func:`worker_count`) and the scheduler's address, which must answer as a Dask scheduler.
    """
    if name == "local":
        if scheduler is not None:
            raise ConfigError("--scheduler applies to --executor dask")
        return LocalExecutor(workers, tasks)
    if name == "dask":
        return DaskExecutor(workers, scheduler, tasks)
    raise ConfigError(f"--executor must be one of {', '.join(EXECUTORS)}, got {name!r}")


def worker_count(n: object, *, tasks: int | None = None, what: str = "--workers") -> int:
    """The number of worker processes to start for ``n`` asked (``None``: every core): never
    more than ``tasks`` (a worker without a task only costs its start), and refused when
    ``n`` processes of :data:`WORKER_BYTES` each would not fit in the memory available.

    Raises:
        ConfigError: ``n`` is not a whole number ≥ 1, or too many to fit, naming how many would.
    """
    n = available_cores() if n is None else integer(n, what, minimum=1, expected="a whole number ≥ 1",
                                                     whole_floats=False)  # fmt: skip
    start = n if tasks is None else max(1, min(n, tasks))
    free = available_memory()
    if free is not None and start * WORKER_BYTES > free:
        fits = max(1, int(free // WORKER_BYTES))
        raise ConfigError(
            f"{what} {n}: {start} worker processes need about {start * WORKER_BYTES / 2**30:.3g} GiB "
            f"({WORKER_BYTES / 2**20:.0f} MiB each) and this machine has {free / 2**30:.3g} GiB available; "
            f"at most {fits} fit (this machine has {available_cores()} cores)"
        )
    return start


def available_memory() -> int | None:
    """Bytes of memory available to new processes (Linux's ``MemAvailable``), None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):  # pragma: no cover - not POSIX
        return None


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _environment(values: dict[str, str]):
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
