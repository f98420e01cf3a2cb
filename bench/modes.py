"""Benchmark: free-free modes of the default vehicle (not a test).

1. ``modal_slices(v, times=np.linspace(0, 145, 20))``: 20 time slices, eigen solutions plus MAC tracking.
2. Cost growth with the number of core beam elements (``beam_elements`` = 50, 100, 200, 400, 800 via
   ``dataclasses.replace``): one slice (``modes_at(v, 0.0)``).

Every time is also given as a ratio to one dense ``scipy.linalg.eigh(A, B)`` (all eigenpairs) of a random
symmetric positive-definite pair of the same size as the assembled FE matrices, measured in this process, so
the numbers carry over between machines. ``free_free_modes`` uses a dense solver below 400 DOFs and its
shift-invert block Lanczos solver above (``method="auto"``).

Run: ``python bench/modes.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import time

import numpy as np
import scipy
import scipy.linalg as sla

import rocketflex as rf
from rocketflex.structure.assembly import assemble
from rocketflex.structure.build import beam_model

ELEMENTS = (50, 100, 200, 400, 800)


def best_of(fn, repeat: int) -> float:
    """Smallest wall time of ``repeat`` calls [s] (the least disturbed by other processes)."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def fe_size(vehicle, t: float = 0.0) -> int:
    K, _, _ = assemble(beam_model(vehicle, t))
    return K.shape[0]


_DENSE_CACHE: dict[int, float] = {}


def dense_eigh_time(n: int, repeat: int) -> float:
    """Time of one dense generalized ``eigh`` of a random SPD pair of size n (cached per size)."""
    if n not in _DENSE_CACHE:
        rng = np.random.default_rng(n)
        X, Y = rng.standard_normal((n, n)), rng.standard_normal((n, n))
        A = X @ X.T + n * np.eye(n)
        B = Y @ Y.T + n * np.eye(n)
        _DENSE_CACHE[n] = best_of(lambda: sla.eigh(A, B), repeat if n < 2000 else 1)
    return _DENSE_CACHE[n]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="repetitions per timing (best is kept); default 3")
    args = ap.parse_args()
    rep = max(1, args.repeat)

    v = rf.load_vehicle()
    print(f"rocketflex modes benchmark: vehicle '{v.name}', {os.cpu_count()} CPUs, python {platform.python_version()}, "
          f"numpy {np.__version__}, scipy {scipy.__version__}")
    print("ratio = time / one dense scipy.linalg.eigh(A, B) of a random SPD pair of the FE size (same process)\n")

    # ---- 1. 20 time slices ---------------------------------------------------------------------------------
    times = np.linspace(0.0, 145.0, 20)
    n = fe_size(v)
    mm = rf.MassModel(v)
    t_slices = best_of(lambda: rf.modal_slices(v, times=times, mass_model=mm), rep)
    n_out = len(rf.modal_slices(v, times=times, mass_model=mm).times)     # with the slices refinement inserts
    t_one = best_of(lambda: rf.modes_at(v, 0.0, mass_model=mm), rep)
    t_dense = dense_eigh_time(n, rep)
    print(f"1. modal_slices of the default vehicle ({v.beam_elements} elements, {n} DOFs), 20 slices over 0-145 s "
          f"({n_out} after refinement)")
    print(f"   {'':<28}{'time [s]':>10}{'ratio':>10}")
    print(f"   {'20 slices (tracked, refined)':<28}{t_slices:>10.3f}{t_slices / t_dense:>10.2f}")
    print(f"   {'per output slice':<28}{t_slices / n_out:>10.4f}{t_slices / n_out / t_dense:>10.2f}")
    print(f"   {'modes_at(v, 0) alone':<28}{t_one:>10.4f}{t_one / t_dense:>10.2f}")
    print(f"   {'dense eigh, n = ' + str(n):<28}{t_dense:>10.4f}{1.0:>10.2f}\n")

    # ---- 2. growth with the number of elements ---------------------------------------------------------------
    print("2. one slice, modes_at(v, 0.0), against beam_elements (dense solver below 400 DOFs, Lanczos above)")
    head = (f"   {'elements':>8}{'DOFs':>7}{'solver':>9}{'model [s]':>11}{'modes [s]':>11}{'dense eigh [s]':>16}"
            f"{'ratio':>9}{'growth p':>10}")
    print(head)
    print("   " + "-" * (len(head) - 3))
    prev = None
    for n_el in ELEMENTS:
        vn = dataclasses.replace(v, beam_elements=n_el)
        mmn = rf.MassModel(vn)
        ndof = fe_size(vn)
        t_model = best_of(lambda vn=vn, mmn=mmn: assemble(beam_model(vn, 0.0, mass_model=mmn)), rep)
        t_modes = best_of(lambda vn=vn, mmn=mmn: rf.modes_at(vn, 0.0, mass_model=mmn), rep)
        t_d = dense_eigh_time(ndof, rep)
        growth = "" if prev is None else f"{math.log(t_modes / prev[1]) / math.log(ndof / prev[0]):10.2f}"
        solver = "dense" if ndof < 400 else "lanczos"
        print(f"   {n_el:>8}{ndof:>7}{solver:>9}{t_model:>11.4f}{t_modes:>11.4f}{t_d:>16.4f}{t_modes / t_d:>9.3f}"
              f"{growth}")
        prev = (ndof, t_modes)
    print("\n   growth p: local exponent of time ~ DOFs^p between rows (a dense eigh grows with p ~ 3)")


if __name__ == "__main__":
    main()
