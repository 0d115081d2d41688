"""Independent cases on a Dask cluster: an embedded ``LocalCluster`` or an existing scheduler.

A design study is many independent :func:`~gearpd_jax.simulate` cases. :func:`connect` gives a
``dask.distributed`` client: ``workers=N`` starts a ``LocalCluster`` of N single-threaded worker
processes on this machine; ``scheduler="tcp://host:8786"`` joins a running cluster (``dask
scheduler`` and ``dask worker`` processes on other machines, or one that ``dask-jobqueue``
started on SLURM / PBS; every worker needs this package, at the same version, installed).
:func:`as_completed` runs one task per item and yields results as they finish, so the caller
(the client process, the only writer of its output file) can append each row at once.

A worker that dies mid-task costs that task a re-run on another worker: the scheduler
reschedules it (up to ``distributed.scheduler.allowed-failures`` times, 3 by default), and
since only finished results are written, nothing is lost and nothing written twice.

Every task first calls :func:`worker_setup`: JAX's float64 mode as the client has it, the
XLA:CPU flag, and the persistent compilation cache (``GEARPD_CACHE_DIR`` or the default; where
the workers share a file system, a program compiled by one is read by the others).

``dask[distributed]`` is an optional dependency: ``pip install -e '.[cluster]'``.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging

INSTALL_HINT = "pip install -e '.[cluster]' (or pip install 'dask[distributed]')"
#: How long joining an existing scheduler may take before the address is reported unreachable, s.
CONNECT_TIMEOUT_S = 5


def check_options(workers=None, scheduler=None, *, workers_flag: str = "workers",
                  scheduler_flag: str = "scheduler") -> bool:
    """Validate the cluster options before anything runs; True when a cluster is asked for.

    Raises:
        ValueError: naming the option: ``workers`` not a positive integer, both given, or
            ``dask.distributed`` not installed (with the command that installs it).
    """
    if workers is None and scheduler is None:
        return False
    if workers is not None and scheduler is not None:
        raise ValueError(f"{workers_flag}: give {workers_flag} (a local cluster) or "
                         f"{scheduler_flag} (an existing one), not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"{workers_flag}: expected a positive number of worker processes, "
                         f"got {workers!r}")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise ValueError(f"{scheduler_flag}: expected a scheduler address such as "
                         f"tcp://host:8786, got {scheduler!r}")
    if importlib.util.find_spec("distributed") is None:
        flag = workers_flag if workers is not None else scheduler_flag
        raise ValueError(f"{flag}: needs dask.distributed, which is not installed: {INSTALL_HINT}")
    return True


@contextlib.contextmanager
def connect(workers=None, scheduler=None, *, client=None, workers_flag: str = "workers",
            scheduler_flag: str = "scheduler"):
    """A ``distributed.Client``: on a new ``LocalCluster`` of ``workers`` single-threaded
    processes (closed on exit), or on the cluster at ``scheduler`` (left running on exit), or the
    caller's connected ``client`` (left open); None when none of the three is given (the caller
    runs its cases itself).

    Raises:
        ValueError: as :func:`check_options`, ``client`` given with ``workers`` or
            ``scheduler``, or ``scheduler`` unreachable within :data:`CONNECT_TIMEOUT_S` seconds
            (naming the option and the address).
    """
    wanted = check_options(workers, scheduler, workers_flag=workers_flag,
                           scheduler_flag=scheduler_flag)
    if client is not None or not wanted:
        if client is not None and wanted:
            raise ValueError("client: give a connected client or workers / scheduler, not both")
        yield client
        return
    from distributed import Client, LocalCluster  # noqa: PLC0415 (optional dependency)

    cluster = None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as err:
            raise ValueError(f"{scheduler_flag}: cannot reach a Dask scheduler at {scheduler!r} "
                             f"within {CONNECT_TIMEOUT_S} s ({type(err).__name__}: "
                             f"{str(err).splitlines()[0] if str(err) else 'no answer'})") from None
    else:
        # the scheduler's HTTP server on a free port: a second command's cluster on this
        # machine does not collide with the first's on 8787
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def worker_setup(x64: bool) -> None:
    """What a worker process needs before its first JAX computation (idempotent): float64 mode
    as the client has it, the XLA:CPU flag, and the persistent compilation cache."""
    from gearpd_jax.xla_flags import enable_compilation_cache, setup_jax  # noqa: PLC0415

    setup_jax(x64=x64)
    enable_compilation_cache()


def as_completed(client, fn, items, **kwargs):
    """Submit ``fn(item, **kwargs)`` for each item, one task each; yield ``(index, result)`` in
    the order the tasks finish. A task's exception is raised here, in the client."""
    from distributed import as_completed as _as_completed  # noqa: PLC0415

    futures = {client.submit(fn, item, pure=False, **kwargs): i for i, item in enumerate(items)}
    try:
        for fut in _as_completed(futures):
            yield futures[fut], fut.result()
    finally:
        for fut in futures:
            fut.cancel()
