"""Process-wide runtime settings that are no part of the physics: the size of the BLAS thread pool.

rocketflex's linear algebra is small and dense (49 x 49 mass-matrix solves, the eigen solver's skinny
products, a few hundred states in the linear analyses). For such sizes OpenBLAS threading is slower than one
thread, and it degrades badly when another process occupies a core (measured 2-8x on a 2-core machine, see
docs/performance.md). So the command line and the analyses run the BLAS in **one thread** by default:

* ``ROCKETFLEX_BLAS_THREADS=N`` overrides the default (``N`` >= 1 threads; ``0`` leaves the libraries'
  own setting, e.g. ``OPENBLAS_NUM_THREADS``, alone);
* :func:`limit_blas_threads` sets it for a block and restores the previous setting on exit;
* :func:`configure` sets it for the rest of the process (the CLI calls it once at start).

The control is through the OpenBLAS libraries loaded in the process (numpy's and scipy's, found in
``/proc/self/maps``; Linux only, a no-op elsewhere or for another BLAS, whose pools the thread variables of
:data:`rocketflex.analysis.parallel.THREAD_VARIABLES` size before it loads).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
from collections.abc import Iterator

from rocketflex.errors import VehicleError

#: environment variable overriding the default number of BLAS threads (0: leave the libraries' setting)
BLAS_THREADS_ENV = "ROCKETFLEX_BLAS_THREADS"
#: the default: one thread (small dense linear algebra, see the module docstring)
DEFAULT_BLAS_THREADS = 1

_OPENBLAS_API = (
    ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
    ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
    ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
    ("openblas_get_num_threads", "openblas_set_num_threads"),
)


def blas_threads() -> int | None:
    """The configured number of BLAS threads: ``$ROCKETFLEX_BLAS_THREADS`` or 1; None for "leave alone" (0)."""
    text = os.environ.get(BLAS_THREADS_ENV, "").strip()
    if not text:
        return DEFAULT_BLAS_THREADS
    try:
        n = int(text)
    except ValueError:
        n = -1
    if n < 0:
        raise VehicleError(BLAS_THREADS_ENV, text, "a number of threads >= 1, or 0 to leave the BLAS setting alone")
    return n or None


@functools.cache
def _library_controls(path: str) -> tuple:
    """(get, set) thread-count functions of the OpenBLAS library at ``path``, or ()."""
    try:
        lib = ctypes.CDLL(path)
    except OSError:
        return ()
    for get, put in _OPENBLAS_API:
        if hasattr(lib, get) and hasattr(lib, put):
            return getattr(lib, get), getattr(lib, put)
    return ()


def _openblas_controls() -> tuple:
    """(get, set) thread-count functions of the OpenBLAS libraries loaded in this process now (Linux only;
    read anew at each call, since numpy and scipy each load their own library when first imported)."""
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower() and ".so" in ln})
    except OSError:
        return ()
    return tuple(c for c in (_library_controls(p) for p in paths if os.path.isfile(p)) if c)


def current_blas_threads() -> tuple[int, ...]:
    """The thread count of each OpenBLAS library loaded in this process (empty where none is found)."""
    return tuple(int(get()) for get, _ in _openblas_controls())


@contextlib.contextmanager
def limit_blas_threads(n: int | None = -1) -> Iterator[None]:
    """Set the number of OpenBLAS threads for a block (default: :func:`blas_threads`; ``None``: unchanged).

    The setting is process-wide and restored on exit; it is a no-op where the libraries cannot be found.
    """
    n = blas_threads() if n == -1 else n
    ctl = _openblas_controls() if n is not None else ()
    old = []
    try:
        for get, put in ctl:
            old.append((put, int(get())))
            put(int(n))
        yield
    finally:
        for put, v in old:
            put(v)


def configure(n: int | None = -1) -> None:
    """Set the number of OpenBLAS threads for the rest of the process (default: :func:`blas_threads`), after
    loading numpy's and scipy's libraries (each wheel brings its own)."""
    n = blas_threads() if n == -1 else n
    if n is not None:
        import numpy  # noqa: F401
        import scipy.linalg  # noqa: F401

        for _, put in _openblas_controls():
            put(int(n))


# ------------------------------------------------------------------------------------------------ memory
#: measured peak memory of building the coupled model and its residual's Jacobian (the VM path of ``simulate``,
#: bench/scale.py, docs/performance.md "Scale") above the 90 MB of a process with rocketflex imported: 30, 51, 120,
#: 256 and 402 MB for 1, 2, 4, 6 and 8 elastic modes per family on the default vehicle (5 to 40 modes in all)
MODEL_MEMORY_AT_30_MODES = 256e6
#: growth exponent of that memory in the number of elastic modes: the measured local exponents are 0.8, 1.2, 1.9
#: and 1.6; 2 (the mass matrix's modal couplings grow as the square of the modes) bounds them
MODEL_MEMORY_EXPONENT = 2.0
#: memory of the process before the build [bytes] (measured 90 MB)
BASE_MEMORY = 100e6
#: factor on the estimate before it is compared with the memory available: the extrapolation beyond the measured
#: points and the integrator's own working memory
MEMORY_MARGIN = 2.0


def available_memory() -> int | None:
    """Memory the kernel can give this process without swapping.

    Returns
    -------
    int or None
        ``MemAvailable`` of ``/proc/meminfo`` [bytes]; None where it cannot be read (not Linux).
    """
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def model_memory_estimate(n_elastic_modes: int) -> float:
    """Estimated peak memory of building a coupled model and its residual's Jacobian.

    From the measured growth (:data:`MODEL_MEMORY_AT_30_MODES`, :data:`MODEL_MEMORY_EXPONENT`), without the margin.

    Parameters
    ----------
    n_elastic_modes : int
        Elastic modes in all families together.

    Returns
    -------
    float
        Peak memory of the process [bytes].
    """
    return BASE_MEMORY + MODEL_MEMORY_AT_30_MODES * (max(n_elastic_modes, 1) / 30.0) ** MODEL_MEMORY_EXPONENT


def require_memory(needed: float, what: str) -> None:
    """Raise :class:`~rocketflex.errors.AnalysisError` up front if ``needed`` bytes times :data:`MEMORY_MARGIN`
    exceed :func:`available_memory` (nothing is checked where that is unknown).

    Parameters
    ----------
    needed : float
        Estimated peak memory [bytes].
    what : str
        What needs it, for the message ("the coupled model with 500 elastic modes").
    """
    from rocketflex.errors import AnalysisError

    avail = available_memory()
    if avail is not None and needed * MEMORY_MARGIN > avail:
        raise AnalysisError(f"{what} needs about {needed / 1e9:.3g} GB (estimated from the measured growth, "
                            f"docs/performance.md 'Scale'; with the margin {MEMORY_MARGIN:g}x "
                            f"{needed * MEMORY_MARGIN / 1e9:.3g} GB), more than the {avail / 1e9:.3g} GB available")
