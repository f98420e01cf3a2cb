"""Executors for sweeps and Monte Carlo runs: in-process, local processes, or a Dask distributed cluster.

Every analysis that fans out (``rocketflex.analysis.stability.sweep``, :mod:`rocketflex.analysis.dispersion`) takes any
:class:`concurrent.futures.Executor`. :func:`executor` makes one:

* ``workers=None`` or ``1``: :class:`SerialExecutor`, in this process (no pickling, easiest to debug);
* ``workers=N``: a :class:`ProcessPool` (a :class:`~concurrent.futures.ProcessPoolExecutor` that can be started
  again after a worker process died) of N spawned processes whose BLAS/OpenMP pools are pinned to one thread
  (``OMP_NUM_THREADS`` and friends are set before the worker imports numpy), so that N workers use N cores and
  every worker computes bit-for-bit what a single-threaded process computes;
* ``scheduler="tcp://host:8786"``: the ``concurrent.futures`` executor of a ``dask.distributed.Client``
  connected to that scheduler (start the workers with ``--nthreads 1`` and the same thread variables set, see
  ``docs/monte-carlo.md``). Dask is imported only then.

:func:`map_ordered` submits one task per item and returns the results in input order, whatever order they
finish in. A worker process that dies (killed, out of memory, a crash in native code) loses no item: on a
:class:`ProcessPool` the pool is started again and every unfinished item resubmitted; a Dask cluster reschedules
the tasks of a lost worker itself. An item whose worker dies more than :data:`ALLOWED_FAILURES` times is given up
(``on_lost``). docs/dispersed-flights.md, "Lost workers".
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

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


#: worker deaths an item may be running in before it is given up: a worker can die for a reason of its own (the
#: out-of-memory killer choosing it, an operator's kill, a lost node), so an item is run again in a fresh process;
#: an item whose worker dies on every one of 1 + 3 attempts is the cause (a crash or memory exhaustion of its own)
#: and another attempt would cost a worker start and a model build for the same end. 3 is the default of Dask's
#: ``distributed.scheduler.allowed-failures``, so that an item is given up after the same number of deaths on a
#: local pool and on a Dask cluster (docs/dispersed-flights.md, "Lost workers").
ALLOWED_FAILURES = 3


class WorkerLost(RocketflexError):
    """An item whose worker process died more than :data:`ALLOWED_FAILURES` times (Dask: ``KilledWorker``)."""


_SLOT: list = []                         # in a pool worker: (shared array, index of this worker's (pid, task) pair)


def _pool_worker(slots) -> None:
    """:class:`ProcessPool` initializer: pin the thread pools and claim a (pid, task) pair of ``slots``."""
    _single_thread_worker()
    with slots.get_lock():
        for k in range(0, len(slots), 2):
            if slots[k] == 0:
                slots[k], slots[k + 1] = os.getpid(), -1
                _SLOT[:] = [slots, k]
                break


def _tracked(task: int, fn: Callable, args: tuple, kwargs: dict):
    """Run ``fn`` in a pool worker with ``task`` written in the worker's pair while it runs (who died running what)."""
    if not _SLOT:
        return fn(*args, **kwargs)
    slots, k = _SLOT
    slots[k + 1] = task
    try:
        return fn(*args, **kwargs)
    finally:
        slots[k + 1] = -1


def _how(exitcode: int | None) -> str:
    if exitcode is None:
        return "still running"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


class ProcessPool(Executor):
    """A :class:`~concurrent.futures.ProcessPoolExecutor` of ``workers`` spawned processes that :func:`map_ordered`
    can start again after a worker died (:meth:`restart`). Made by :func:`executor`, which sets the single-thread
    environment the workers inherit.

    Each task is run through :func:`_tracked`, which keeps, in an array shared with the workers, the task each
    worker is running: after a break the task of the dead worker is known exactly, and the other workers' tasks are
    not blamed.

    Parameters
    ----------
    workers : int
        Number of worker processes.

    Attributes
    ----------
    pool : concurrent.futures.ProcessPoolExecutor
        The current pool (a new one after each :meth:`restart`).
    restarts : int
        How many times the pool was started again.
    """

    def __init__(self, workers: int):
        self.workers = int(workers)
        self.restarts = 0
        self._ctx = multiprocessing.get_context("spawn")
        self._ids = itertools.count()
        self._start()

    def _start(self) -> None:
        self._slots = self._ctx.Array("q", 2 * self.workers)          # (pid, task) per worker, zero: unclaimed
        self._tasks: dict[int, Future] = {}
        self.pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=self._ctx, initializer=_pool_worker,
                                        initargs=(self._slots,))

    def submit(self, fn, /, *args, **kwargs) -> Future:
        task = next(self._ids)
        future = self.pool.submit(_tracked, task, fn, args, kwargs)
        self._tasks[task] = future
        future.add_done_callback(functools.partial(self._forget, task))
        return future

    def _forget(self, task: int, future: Future) -> None:
        # a task that returned is no worker's death: its future (and result) is not kept here
        if not future.cancelled() and future.exception() is None:
            self._tasks.pop(task, None)

    def restart(self) -> list[tuple[int, int | None, Future | None]]:
        """End the broken pool and start a new one.

        Returns
        -------
        list of (int, int or None, Future or None)
            The workers that died of their own (pid, exit code, the future of the task it was running or None when
            it was between tasks); the other workers, ended by the broken pool with SIGTERM, are not listed. Empty
            when no worker can be named (e.g. all ended by SIGTERM).
        """
        processes = dict(getattr(self.pool, "_processes", None) or {})
        self.pool.shutdown(wait=True, cancel_futures=True)       # a broken pool has ended and joined its workers
        running = {self._slots[k]: self._slots[k + 1] for k in range(0, len(self._slots), 2) if self._slots[k]}
        dead = []
        for pid, proc in processes.items():
            code = proc.exitcode
            if code is None or code in (0, -signal.SIGTERM):
                continue
            task = running.get(pid, -1)
            dead.append((pid, code, self._tasks.get(task) if task >= 0 else None))
        self.restarts += 1
        self._start()
        return dead

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self.pool.shutdown(wait=wait, cancel_futures=cancel_futures)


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
        A :class:`SerialExecutor`, a :class:`ProcessPool` or the Dask client's executor.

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
    with _single_thread_environment():
        pool = ProcessPool(workers)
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


def terminate(pool: ProcessPoolExecutor | ProcessPool) -> None:
    """End the worker processes of ``pool`` now (SIGTERM, then SIGKILL after :data:`TERMINATE_GRACE` s), pending
    tasks cancelled; the pool's own shutdown then returns at once."""
    import time

    pool = pool.pool if isinstance(pool, ProcessPool) else pool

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


def _is_killed_worker(err: BaseException) -> bool:
    """Dask's ``KilledWorker`` (a task whose workers died more than ``allowed-failures`` times), without importing
    distributed."""
    return type(err).__name__ == "KilledWorker" and type(err).__module__ == "distributed.scheduler"


class _Run:
    """The state of one :func:`map_ordered`: results kept as they arrive, worker deaths counted per item."""

    def __init__(self, fn, items, ex, bar, description, on_result, on_lost, label):
        self.fn, self.items, self.ex, self.bar = fn, items, ex, bar
        self.description, self.on_result, self.on_lost = description, on_result, on_lost
        self.label = (lambda i: f"item {i}") if label is None else (lambda i: label(items[i]))
        self.results: list = [None] * len(items)
        self.done = [False] * len(items)
        self.deaths = [0] * len(items)
        self.unnamed = 0                 # breaks where no dead worker could be named

    def deliver(self, i: int, result) -> None:
        self.results[i], self.done[i] = result, True
        if self.on_result is not None:
            self.on_result(i, result)
        if self.bar is not None:
            self.bar.update(1)

    def lose(self, i: int, reason: str) -> None:
        if self.on_lost is None:
            raise WorkerLost(f"{self.description}, {self.label(i)}: {reason}")
        self.deliver(i, self.on_lost(self.items[i], reason))

    def round(self, todo: list[int]) -> bool:
        """Submit ``todo``, collect what finishes; True when a worker died (the pool is broken)."""
        from concurrent.futures import as_completed

        futures: dict = {}
        self.futures = futures
        broken = False
        restartable = isinstance(self.ex, ProcessPool)
        serial = isinstance(self.ex, SerialExecutor)
        try:
            for i in todo:
                try:
                    f = self.ex.submit(self.fn, self.items[i])
                except BrokenProcessPool:
                    if not restartable:
                        raise
                    broken = True        # a worker died while the items were being submitted: the rest next round
                    break
                if serial:               # it ran at submission: delivered now, so that on_result has saved it
                    broken |= self.collect(f, i, restartable)    # before the next item starts (Ctrl-C keeps it)
                else:
                    futures[f] = i
            for f in as_completed(futures):
                broken |= self.collect(f, futures[f], restartable)
        except BaseException:
            for f in futures:
                f.cancel()
            raise
        return broken

    def collect(self, f, i: int, restartable: bool) -> bool:
        """Deliver the finished future ``f`` of item ``i``; True when its worker's pool broke."""
        err = f.exception()
        if err is None:
            self.deliver(i, f.result())
        elif restartable and isinstance(err, BrokenProcessPool):
            return True                  # every other future ends at once (result or the same error): collect them
        elif _is_killed_worker(err):
            first = str(err).splitlines()[0] if str(err) else ""
            self.lose(i, "its worker process died more than allowed-failures times while running it "
                         f"(Dask KilledWorker: {first})")
        else:
            raise err
        return False

    def recover(self) -> None:
        """After a break: a new pool, a death counted for the item of each dead worker, one line on stderr."""
        dead = self.ex.restart()
        named = []
        for pid, code, future in dead:
            i = self.futures.get(future) if future is not None else None
            if i is not None and not self.done[i]:
                self.deaths[i] += 1
            named.append((pid, code, i))
        if not any(i is not None for _, _, i in named):
            self.unnamed += 1
        given_up = [i for i in range(len(self.items)) if not self.done[i] and self.deaths[i] > ALLOWED_FAILURES]
        todo = sum(1 for d in self.done if not d) - len(given_up)
        who = "; ".join(f"worker process {pid} died ({_how(code)})" + ("" if i is None else f" running {self.label(i)}")
                        for pid, code, i in named) or "a worker process died"
        note = f", {', '.join(map(self.label, given_up))} given up" if given_up else ""
        if self.unnamed > ALLOWED_FAILURES:
            raise WorkerLost(f"{self.description}: {who}; worker processes died {self.unnamed} times while running "
                             "no item (a failing start-up or processes being killed): not started again")
        print(f"rocketflex: {self.description}: {who}; pool of {self.ex.workers} processes started again, "
              f"{todo} unfinished items resubmitted{note}", file=sys.stderr, flush=True)
        for i in given_up:
            code = next((c for _, c, j in named if j == i), None)
            n = self.deaths[i]
            self.lose(i, f"its worker process died {n} time{'s' if n > 1 else ''} while running it "
                         f"(last: {_how(code)})")


def map_ordered(fn: Callable, items: Iterable, executor: Executor | None = None, *, progress: bool | None = False,
                description: str = "tasks", on_result: Callable | None = None,
                on_lost: Callable | None = None, label: Callable | None = None) -> list:
    """``[fn(item) for item in items]`` on ``executor`` (default in-process), results in input order.

    Every item is submitted at once (the executor queues them); ``progress`` shows a tqdm bar as they finish
    (when tqdm is installed); ``on_result(i, result)`` is called in this process once per item as it finishes
    (e.g. to save it; in-process, before the next item starts, so that an interrupt loses no finished item).
    The first failed task's exception is raised after the others are cancelled.

    A worker that dies loses no item. On a :class:`ProcessPool` (what :func:`executor` gives for N processes) a
    new pool is started and every item not yet returned is resubmitted (results already received are kept), with
    one line on stderr naming the dead worker; on a Dask cluster the scheduler reschedules the lost tasks itself.
    An item whose worker died more than :data:`ALLOWED_FAILURES` times while running it (Dask: ``KilledWorker``)
    is given up: its result is ``on_lost(item, reason)``, or without ``on_lost`` :class:`WorkerLost` is raised.
    The items are computed by fresh processes in the same way, so the results are the same with and without a
    lost worker. A plain ``ProcessPoolExecutor`` is not started again (its ``BrokenProcessPool`` is raised).
    ``label(item)`` names an item in these messages (default ``"item i"``, its position in ``items``).
    """
    items = list(items)
    ex = SerialExecutor() if executor is None else executor
    from rocketflex import progress as progress_

    bar = progress_.bar(total=len(items), desc=description, unit="task", progress=progress)
    run = _Run(fn, items, ex, bar, description, on_result, on_lost, label)
    try:
        todo = list(range(len(items)))
        while todo:
            if run.round(todo):
                run.recover()
            todo = [i for i in range(len(items)) if not run.done[i]]
    finally:
        if bar is not None:
            bar.close()
    return run.results
