"""Executors for sweeps and Monte Carlo runs: in-process, local processes, or a Dask distributed cluster.

Every analysis that fans out (``rocketflex.analysis.stability.sweep``, :mod:`rocketflex.analysis.dispersion`) takes any
:class:`concurrent.futures.Executor`. :func:`executor` makes one:

* ``workers=None`` or ``1``: :class:`SerialExecutor`, in this process (no pickling, easiest to debug);
* ``workers=N``: a :class:`~concurrent.futures.ProcessPoolExecutor` of N spawned processes whose BLAS/OpenMP
  pools are pinned to one thread (``OMP_NUM_THREADS`` and friends are set before the worker imports numpy), so
  that N workers use N cores and every worker computes bit-for-bit what a single-threaded process computes;
* ``scheduler="tcp://host:8786"``: the ``concurrent.futures`` executor of a ``dask.distributed.Client``
  connected to that scheduler (start the workers with ``--nthreads 1`` and the same thread variables set, see
  ``docs/monte-carlo.md``). Dask is imported only then.

:func:`map_ordered` submits one task per item and returns the results in input order, whatever order they
finish in.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor

from rocketflex.errors import RocketflexError, VehicleError

#: environment variables that size the BLAS / OpenMP thread pools of numpy, scipy and CasADi's linear algebra
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
                    "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


class SerialExecutor(Executor):
    """A ``concurrent.futures.Executor`` that runs each task in the calling process, at submission."""

    def __init__(self):
        self._shutdown = False

    def submit(self, fn, /, *args, **kwargs) -> Future:
        if self._shutdown:
            raise RuntimeError("cannot submit to a shut-down SerialExecutor")
        future: Future = Future()
        try:
            result = fn(*args, **kwargs)
        except Exception as err:              # delivered through the future, like any executor (Ctrl-C is not)
            future.set_exception(err)
        else:
            future.set_result(result)
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._shutdown = True


def _single_thread_worker() -> None:
    """Process-pool initializer: pin the thread pools (the variables are inherited; this repeats them)."""
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"


@contextlib.contextmanager
def _single_thread_environment() -> Iterator[None]:
    """Set the thread variables to 1 while the pool lives: spawned workers inherit them before numpy loads."""
    old = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    os.environ.update({name: "1" for name in THREAD_VARIABLES})
    try:
        yield
    finally:
        for name, value in old.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _dask_client(scheduler: str, timeout: float):
    try:
        from dask.distributed import Client
    except ImportError:
        raise RocketflexError("a Dask scheduler needs dask.distributed: pip install 'dask[distributed]'") from None
    try:
        return Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise RocketflexError(f"cannot connect to the Dask scheduler at {scheduler!r}: {reason}") from None


@contextlib.contextmanager
def executor(workers: int | None = None, scheduler: str | None = None, *, processes: bool | None = None,
             timeout: float = 10.0) -> Iterator[Executor]:
    """An executor for :func:`map_ordered` (see the module docstring); shut down when the block ends.

    Parameters
    ----------
    workers : int or None, optional
        None or 1 -> in-process; N > 1 -> N local processes (spawn context, single-threaded BLAS).
    scheduler : str or None, optional
        Address of a running Dask scheduler (``tcp://host:port``); ``workers`` is then ignored (the cluster has
        its own).
    processes : bool or None, optional
        True gives a process pool even for one worker (a single-threaded-BLAS reference), False forbids more
        than one worker.
    timeout : float
        How long to wait for the scheduler [s].

    Yields
    ------
    concurrent.futures.Executor
        A :class:`SerialExecutor`, a ``ProcessPoolExecutor`` or the Dask client's executor.

    Raises
    ------
    VehicleError
        For a bad scheduler address or worker count.
    """
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise VehicleError("scheduler", scheduler, "a Dask scheduler address such as 'tcp://127.0.0.1:8786'")
        client = _dask_client(scheduler.strip(), timeout)
        try:
            yield client.get_executor()
        finally:
            client.close()
        return
    if processes is False and workers not in (None, 1):
        raise VehicleError("workers", workers, "1 (in-process execution was asked for)")
    if (workers is None or workers == 1) and not processes:
        ex = SerialExecutor()
        try:
            yield ex
        finally:
            ex.shutdown()
        return
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise VehicleError("workers", workers, "a positive integer number of worker processes")
    workers = 1 if workers is None else workers
    ctx = multiprocessing.get_context("spawn")
    with _single_thread_environment():
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_single_thread_worker)
        try:
            yield pool
        except BaseException:
            # the block ends early (an error, Ctrl-C, SIGTERM turned into an exception by rocketflex.signals): the
            # running tasks are not waited for, their processes are ended with the pool
            terminate(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


#: s: how long a worker is given to end after SIGTERM before it is killed (a worker inside a CasADi call ends at once;
#: the margin covers a loaded machine)
TERMINATE_GRACE = 5.0


def terminate(pool: ProcessPoolExecutor) -> None:
    """End the worker processes of ``pool`` now (SIGTERM, then SIGKILL after :data:`TERMINATE_GRACE` s), pending
    tasks cancelled; the pool's own shutdown then returns at once."""
    import time

    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            proc.terminate()
    deadline = time.monotonic() + TERMINATE_GRACE
    for proc in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)


def map_ordered(fn: Callable, items: Iterable, executor: Executor | None = None, *, progress: bool | None = False,
                description: str = "tasks", on_result: Callable | None = None) -> list:
    """``[fn(item) for item in items]`` on ``executor`` (default in-process), results in input order.

    Every item is submitted at once (the executor queues them); ``progress`` shows a tqdm bar as they finish
    (when tqdm is installed); ``on_result(i, result)`` is called in this process as each one finishes (e.g. to
    save it). The first failed task's exception is raised after the others are cancelled.
    """
    items = list(items)
    ex = SerialExecutor() if executor is None else executor
    futures = [ex.submit(fn, item) for item in items]
    index = {id(f): i for i, f in enumerate(futures)}
    results: list = [None] * len(futures)
    from rocketflex import progress as progress_

    bar = progress_.bar(total=len(futures), desc=description, unit="task", progress=progress)
    from concurrent.futures import as_completed

    try:
        for f in as_completed(futures):
            i = index[id(f)]
            results[i] = f.result()
            if on_result is not None:
                on_result(i, results[i])
            if bar is not None:
                bar.update(1)
    except BaseException:
        for f in futures:
            f.cancel()
        raise
    finally:
        if bar is not None:
            bar.close()
    return results
