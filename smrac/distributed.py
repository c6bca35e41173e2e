"""Sweeps on a Dask cluster: one task per chunk, each chunk's rows streamed back as it finishes.

:func:`dask_runner` is a :data:`smrac.results.Runner` (``smrac sweep --scheduler``
or ``--workers``). Each chunk of the sweep is one task, ``run_chunk(sweep, first,
end)`` on a worker: one compiled batch on that worker's threads, so the kernel's
own loop is the unit of work, and Dask only moves the :class:`~smrac.sweep.Sweep`
in (about 2 kB pickled) and the chunk's rows out (about 10 kB per 100 scenarios).
The rows are yielded in the order the chunks finish, and
:func:`smrac.results.run_sweep` writes each chunk at once as its own part.

Compiled once, loaded once per worker: a worker is a long-lived process and
keeps the kernels it has loaded, so only its first chunk of each controller
family pays for importing smrac and loading the kernels from numba's on-disk
cache. Measured with ``smrac bench --sweep`` on this shared 2-core machine: 2.9
to 3.9 s for the first chunk (of one scenario) on two fresh workers at once,
then about 0.65 s for each chunk of 250 scenarios of 2 s (0.3 s of it building
the scenarios' systems). A compile, 20 to 50 s here, happens only where the
cache is stale (smrac._jit drops it when any smrac source changes), and then in
every fresh worker at once.

Threads: a chunk runs on the threads Dask gives it. A worker started with
``--nthreads 1`` (what ``--workers N`` does: one process per core, which also
gives each chunk's set-up of its scenarios, Python, a core of its own) runs one
chunk at a time on its one thread. When every worker has the resource
``smrac-chunk=1`` (``dask worker --nthreads T --resources smrac-chunk=1``), each
runs one chunk at a time on all its T threads; otherwise Dask runs T chunks at a
time on a worker, one thread each, as more would oversubscribe its cores.

A worker that dies loses only the chunks it was running, or had finished and
not yet sent: the scheduler gives them to another worker. A chunk is given up,
as a :class:`~smrac.errors.ClusterError`, only when ``allowed-failures + 1``
workers (4, Dask's default ``distributed.scheduler.allowed-failures`` being 3)
have died running it. A part is written only when a chunk's rows have arrived
whole, so the table ends complete with each scenario once. Tasks are not also
retried on an exception (``retries=``): an exception from
:func:`~smrac.sweep.run_chunk` is deterministic (a scenario's own ConfigError is
already a row), so it would only fail again. A scheduler that is lost (a chunk
cancelled, or its result's connection closed) stops the sweep with a
:class:`~smrac.errors.ClusterError`, as does a chunk given up; the parts written
stay, for ``--resume``. An exception the chunk itself raised on its worker is
raised as it is.

The cluster's workers need the same smrac installed (and, for a ``file:PATH``
force source, the file at the same path).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import weakref
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import CancelledError
from typing import TYPE_CHECKING, Any

from smrac.batch import default_threads
from smrac.errors import ClusterError, ConfigError
from smrac.sweep import Columns, Sweep, run_chunk

if TYPE_CHECKING:
    from distributed import Client, LocalCluster

__all__ = ["CONNECT_TIMEOUT_S", "INSTALL", "RESOURCE", "WORKER_TIMEOUT_S", "DaskRunner", "chunk_threads", "connect",
           "dask_runner", "local_cluster", "run_on"]

INSTALL = "pip install 'smrac[dask]'"
#: How long to wait for a scheduler to answer [s] (a scheduler answers in milliseconds; a wrong address
#: should not take Dask's own 30 s to say so).
CONNECT_TIMEOUT_S = 5.0
#: How long to wait for a scheduler's first worker [s]: a worker started with the sweep imports smrac first.
WORKER_TIMEOUT_S = 30.0
#: A worker resource: a worker that has ``smrac-chunk=1`` runs one chunk at a time on all its threads.
RESOURCE = "smrac-chunk"
_CLOSE_TIMEOUT_S = 10.0
_KEPT = "the chunks done are kept: rerun with --resume"
#: The local scheduler's HTTP endpoint (health, metrics): loopback, any free port. The dashboard stays
#: off (LocalCluster's ``dashboard_address=None``), and the endpoint would otherwise take port 8787, or
#: warn and take another when that is in use.
_HTTP = "127.0.0.1:0"


def _import_distributed(field: str, value: object) -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigError(field, value, f"needs Dask, which is not installed: {INSTALL}") from None
    return distributed


def _check_address(address: str) -> None:
    """ConfigError unless ``address`` is a Dask address with a host and a port (no connection yet)."""
    from distributed.comm import get_address_host_port, parse_address
    from distributed.comm.registry import get_backend

    try:
        scheme, _ = parse_address(address)
        get_backend(scheme)
        host, port = get_address_host_port(address)
    except ValueError as exc:
        raise ConfigError("scheduler", address, f"is not a scheduler address like tcp://HOST:PORT ({exc})") from None
    if not host or not 0 < port < 65536:
        raise ConfigError("scheduler", address, "is not a scheduler address like tcp://HOST:PORT")


def connect(address: str, timeout: float = CONNECT_TIMEOUT_S, worker_timeout: float = WORKER_TIMEOUT_S) -> Client:
    """A client of the scheduler at ``address`` that has at least one worker.

    ConfigError, one line, when the address is malformed, when no scheduler answers within
    ``timeout`` seconds, or when no worker has joined it ``worker_timeout`` seconds later.
    """
    distributed = _import_distributed("scheduler", address)
    _check_address(address)
    try:
        client = distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, asyncio.TimeoutError):  # one class from Python 3.11 on
        raise ConfigError("scheduler", address, f"no Dask scheduler answered within {timeout:g} s") from None
    try:
        client.wait_for_workers(1, timeout=worker_timeout)
    except (OSError, TimeoutError, asyncio.TimeoutError):
        client.close(timeout=_CLOSE_TIMEOUT_S)
        raise ConfigError("scheduler", address, f"has no worker (none joined within {worker_timeout:g} s)") from None
    return client


def local_cluster(workers: int, threads_per_worker: int = 1) -> LocalCluster:
    """A cluster of ``workers`` processes of ``threads_per_worker`` threads on this machine.

    Everything binds to the loopback interface: the scheduler, the workers and the
    scheduler's HTTP endpoint, with the dashboard off (a ``dashboard_address`` of ``:0``
    would bind that endpoint to every interface). The workers leave Ctrl-C to this
    process (:mod:`smrac._dask_worker`). A script that calls this needs the
    ``if __name__ == "__main__":`` guard: the workers are spawned processes, which
    import the main module.
    """
    distributed = _import_distributed("workers", workers)
    if workers < 1:
        raise ConfigError("workers", workers, "must be at least 1")
    if threads_per_worker < 1:
        raise ConfigError("threads_per_worker", threads_per_worker, "must be at least 1")
    extra: dict[str, Any] = {"resources": {RESOURCE: 1}} if threads_per_worker > 1 else {}
    cluster: LocalCluster = distributed.LocalCluster(
        n_workers=workers, threads_per_worker=threads_per_worker, processes=True, host="127.0.0.1",
        dashboard_address=None, scheduler_kwargs={"dashboard_address": _HTTP}, preload=["smrac._dask_worker"],
        **extra)
    return cluster


def chunk_threads(nthreads: int, slots: float | None) -> int:
    """The threads of one chunk on a worker of ``nthreads`` threads.

    ``slots``: the worker's :data:`RESOURCE`, when the chunks ask for it (at most that many
    run at once, sharing the threads); None when they do not (Dask runs a chunk per thread).
    """
    if slots is None:
        return 1
    return max(1, nthreads // max(1, min(nthreads, math.floor(slots))))


def _run_chunk_here(sweep: Sweep, first: int, end: int, restricted: bool) -> Columns:
    """The task: chunk ``first .. end − 1`` on the threads this worker gives a chunk."""
    from distributed import get_worker

    state = get_worker().state
    slots = state.total_resources.get(RESOURCE, 1) if restricted else None
    return run_chunk(sweep, first, end, threads=chunk_threads(state.nthreads, slots))


def run_on(client: Client, sweep: Sweep, todo: Sequence[int],
           progress: Callable[[int], None] | None = None) -> Iterator[tuple[int, Columns]]:
    """The chunks numbered ``todo`` as tasks on ``client``'s cluster, yielded as each one's rows arrive.

    ``progress(n)`` is told of each finished chunk's n scenarios. The chunks not yet
    yielded are cancelled when the iteration stops early (an error, Ctrl-C, ``close()``).
    """
    from distributed import as_completed

    spans = sweep.chunks()
    tag = sweep.digest()[:12]
    workers = list(client.scheduler_info()["workers"].values())
    # The resource is asked for only when every worker has it: a task that asks for it runs nowhere else.
    resources = {RESOURCE: 1} if workers and all(RESOURCE in w.get("resources", {}) for w in workers) else None
    pending = {k: client.submit(_run_chunk_here, sweep, *spans[k], resources is not None,
                                key=f"smrac-chunk-{tag}-{k}", resources=resources) for k in todo}
    chunk_of = {future.key: k for k, future in pending.items()}
    try:
        completed = as_completed(list(pending.values()), loop=client.loop)
        while True:
            try:
                future = next(completed)
            except StopIteration:
                break
            except OSError as exc:  # the connection to the scheduler closed while waiting (CommClosedError)
                raise ClusterError(f"the connection to the Dask scheduler was lost ({_why(exc)}); {_KEPT}") from None
            k = chunk_of[future.key]
            first, end = spans[k]
            rows = _rows(future, f"chunk {k} (scenarios {first} to {end - 1})")
            del pending[k]
            future.release()  # its rows leave the worker's memory
            if progress is not None:
                progress(end - first)
            yield k, rows
    finally:
        if pending:
            with contextlib.suppress(OSError):  # best effort: the scheduler may be gone
                client.cancel(list(pending.values()))


def _rows(future: Any, where: str) -> Columns:
    """The rows of a finished chunk's ``future``; ClusterError when the cluster failed it (``where``
    names the chunk). An exception raised by the chunk itself on its worker is raised as it is."""
    from distributed import KilledWorker

    try:
        rows: Columns = future.result()
    except KilledWorker as exc:
        raise ClusterError(f"{where} was given up after {exc.allowed_failures + 1} workers died running it "
                           f"(Dask's allowed-failures); {_KEPT}") from None
    except CancelledError as exc:  # the scheduler is gone (or the chunk was cancelled by hand)
        why = getattr(exc, "reason", None) or "cancelled"
        raise ClusterError(f"{where} was lost on the cluster ({why}); {_KEPT}") from None
    except Exception as exc:
        if future.status == "error":  # the task raised it: the chunk's own exception, not the cluster's
            raise
        # its result could not be fetched: the connection closed (CommClosedError), the scheduler is gone
        raise ClusterError(f"{where} was lost on the cluster ({_why(exc)}); {_KEPT}") from None
    return rows


def _why(exc: BaseException) -> str:
    """``exc`` in one short line."""
    text = " ".join(f"{type(exc).__name__}: {exc}".split())
    return text if len(text) <= 160 else text[:157] + "..."


class DaskRunner:
    """A :data:`~smrac.results.Runner` on a Dask cluster, holding its client until its one sweep ends.

    Connecting happens here, so that a bad address fails before the sweep touches the
    disk. The client, and the cluster when this runner started it, are closed when the
    sweep's iteration ends for any reason (finished, an error, Ctrl-C), or when the
    runner is dropped unused, or at exit.
    """

    def __init__(self, client: Client, cluster: LocalCluster | None = None) -> None:
        self.client = client
        self.cluster = cluster
        self._close = weakref.finalize(self, _close, client, cluster)

    @property
    def closed(self) -> bool:
        return not self._close.alive

    def __call__(self, sweep: Sweep, todo: Sequence[int],
                 progress: Callable[[int], None] | None) -> Iterator[tuple[int, Columns]]:
        if self.closed:
            raise RuntimeError("this Dask runner has run its sweep and closed its client; make another")
        try:
            yield from run_on(self.client, sweep, todo, progress)
        finally:
            self.close()

    def close(self) -> None:
        """Close the client, and the cluster if this runner started it (idempotent)."""
        self._close()


def _close(client: Client, cluster: LocalCluster | None) -> None:
    # Best effort: after Ctrl-C the workers of a local cluster have had the signal too, and a
    # cluster half gone must not hide why the sweep stopped.
    with contextlib.suppress(Exception):
        client.close(timeout=_CLOSE_TIMEOUT_S)
    if cluster is not None:
        with contextlib.suppress(Exception):
            cluster.close(timeout=_CLOSE_TIMEOUT_S)


def dask_runner(scheduler: str | None = None, workers: int | None = None, threads_per_worker: int = 1,
                connect_timeout: float = CONNECT_TIMEOUT_S) -> DaskRunner:
    """A runner of sweeps on Dask: the cluster at ``scheduler``, or a new local one of ``workers`` processes.

    With neither, a local cluster of one process per ``threads_per_worker`` cores.
    ``threads_per_worker`` applies to a local cluster only; the workers of a running
    cluster keep the threads they were started with. ConfigError (one line) when Dask is
    not installed, when the scheduler does not answer (within ``connect_timeout`` seconds)
    or has no worker, or when the arguments conflict.
    """
    if scheduler is not None and workers is not None:
        raise ConfigError("workers", workers, "starts a local cluster: give it or a scheduler, not both")
    if scheduler is not None:
        return DaskRunner(connect(scheduler, connect_timeout))
    if workers is None:
        workers = max(1, default_threads() // max(1, threads_per_worker))
    cluster = local_cluster(workers, threads_per_worker)
    try:
        from distributed import Client

        client = Client(cluster, set_as_default=False)
    except BaseException:
        cluster.close(timeout=_CLOSE_TIMEOUT_S)
        raise
    return DaskRunner(client, cluster)
