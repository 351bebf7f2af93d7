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
  terminates them, so only the chunks in flight are lost.
* :class:`DaskExecutor` — ``dask.distributed``: a :class:`~distributed.Client` connected to
  ``scheduler`` (``tcp://host:8786``) or to a :class:`~distributed.LocalCluster` of
  ``workers`` processes on 127.0.0.1. Each chunk is one task. A worker keeps the robots it
  loaded (:data:`armtrack.study.runner._CACHE`), so it loads each robot once.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from armtrack._validation import integer
from armtrack.errors import ConfigError

EXECUTORS = ("local", "dask")
#: environment of the worker processes: one thread per numerical library
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


class LocalExecutor:
    """``workers`` local processes (default: all cores)."""

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = available_cores() if workers is None else _workers(workers)

    def describe(self) -> dict[str, object]:
        return {"executor": self.name, "workers": self.workers}

    def map(self, task: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``task(item)`` for every item, yielded as they finish."""
        with self.session(len(items)) as session:
            yield from session.map(task, items)

    @contextmanager
    def session(self, most: int | None = None) -> Iterator[_PoolSession]:
        """One pool of processes for several :meth:`map` calls in a row (e.g. the two phases of a
        comparison), started once; ``most``: no more processes than that many items."""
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
    """A Dask cluster: ``scheduler`` address, or a local cluster of ``workers`` processes."""

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None) -> None:
        if scheduler is not None and workers is not None:
            raise ConfigError(
                "--scheduler and --workers contradict each other: --scheduler uses the workers of an existing "
                "cluster, --workers starts a local one"
            )
        self.scheduler = scheduler
        self.workers = None if scheduler is not None else (available_cores() if workers is None else _workers(workers))

    def describe(self) -> dict[str, object]:
        return {"executor": self.name, "workers": self.workers, "scheduler": self.scheduler}

    def map(self, task: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``task(item)`` for every item, one Dask task each, yielded as they finish."""
        with self.session() as session:
            yield from session.map(task, items)

    @contextmanager
    def session(self, most: int | None = None) -> Iterator[_ClientSession]:
        """One client (and local cluster) for several :meth:`map` calls in a row."""
        with self._client() as client:
            yield _ClientSession(client)

    @contextmanager
    def _client(self):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - the study extra is missing
            raise ConfigError("--executor dask needs dask.distributed: pip install 'armtrack[study]'") from exc
        if self.scheduler is not None:
            try:
                client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise ConfigError(
                    f"--scheduler {self.scheduler}: cannot connect ({exc}); start one with `dask scheduler` and "
                    "`dask worker ADDRESS`, or use --workers N for a local cluster"
                ) from exc
            with client:
                yield client
            return
        with _environment(SINGLE_THREAD_ENV), LocalCluster(
            n_workers=self.workers, threads_per_worker=1, processes=True, host="127.0.0.1", protocol="tcp",
            dashboard_address=None, silence_logs=40,
        ) as cluster, Client(cluster) as client:  # fmt: skip
            yield client


class _PoolSession:
    """:meth:`LocalExecutor.session`: ``map`` on the session's pool."""

    def __init__(self, pool: Any) -> None:
        self.pool = pool

    def map(self, task: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``task(item)`` for every item, yielded as they finish."""
        yield from self.pool.imap_unordered(task, items)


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


def make_executor(name: str, *, workers: int | None = None, scheduler: str | None = None):
    """The executor ``name`` (``"local"`` or ``"dask"``)."""
    if name == "local":
        if scheduler is not None:
            raise ConfigError("--scheduler applies to --executor dask")
        return LocalExecutor(workers)
    if name == "dask":
        return DaskExecutor(workers, scheduler)
    raise ConfigError(f"--executor must be one of {', '.join(EXECUTORS)}, got {name!r}")


def _workers(n: object) -> int:
    return integer(n, "--workers", minimum=1, expected="a whole number ≥ 1", whole_floats=False)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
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
