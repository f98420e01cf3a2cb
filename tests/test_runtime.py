"""BLAS thread control (rocketflex/runtime.py): one thread by default, overridable, restored after a block."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS beside numpy's)

from rocketflex import runtime
from rocketflex.errors import VehicleError

pytestmark = pytest.mark.skipif(not runtime._openblas_controls(), reason="no OpenBLAS library found")


def test_limit_blas_threads_sets_and_restores(monkeypatch):
    monkeypatch.delenv(runtime.BLAS_THREADS_ENV, raising=False)
    before = runtime.current_blas_threads()
    assert len(before) >= 1
    with runtime.limit_blas_threads():                 # the default: one thread
        assert runtime.current_blas_threads() == (1,) * len(before)
    assert runtime.current_blas_threads() == before
    with runtime.limit_blas_threads(None):             # None: unchanged
        assert runtime.current_blas_threads() == before


def test_environment_overrides_the_default(monkeypatch):
    before = runtime.current_blas_threads()
    monkeypatch.setenv(runtime.BLAS_THREADS_ENV, "2")
    assert runtime.blas_threads() == 2
    with runtime.limit_blas_threads():
        assert runtime.current_blas_threads() == (2,) * len(before)
    monkeypatch.setenv(runtime.BLAS_THREADS_ENV, "0")
    assert runtime.blas_threads() is None
    monkeypatch.setenv(runtime.BLAS_THREADS_ENV, "many")
    with pytest.raises(VehicleError, match="ROCKETFLEX_BLAS_THREADS = 'many': expected a number of threads"):
        runtime.blas_threads()
    assert runtime.current_blas_threads() == before


def test_configure_pins_the_process(monkeypatch):
    monkeypatch.delenv(runtime.BLAS_THREADS_ENV, raising=False)
    before = runtime.current_blas_threads()
    try:
        runtime.configure(2)
        assert runtime.current_blas_threads() == (2,) * len(before)
        runtime.configure()
        assert runtime.current_blas_threads() == (1,) * len(before)
        np.linalg.solve(np.eye(3), np.ones(3))       # still works
    finally:
        for (_, put), n in zip(runtime._openblas_controls(), before, strict=True):
            put(n)
