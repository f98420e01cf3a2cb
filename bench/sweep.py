"""Benchmark: a speed sweep of the full default model against the bare eigen-solve cost.

Prints (measured in this process):
1. the time to linearise N speed points (exact Jacobian blocks for all points in one CasADi ``map`` call, then
   batched numeric elimination of the accelerations) plus ``numpy.linalg.eig`` of the N matrices, divided by
   the time of the bare ``numpy.linalg.eig`` of the same N matrices (target <= 1.5);
2. the extra cost of labelling and tracking the modes (``rocketflex.analysis.eigen.track``);
3. exact against central finite-difference linearisation: time ratio and the largest relative error of A.

Usage: python bench/sweep.py [--points 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import rocketflex as rf
from rocketflex.analysis.eigen import normalize_eigenvectors, track
from rocketflex.analysis.linearize import _select, assemble, linear_function, state_labels
from rocketflex.analysis.stability import label_modes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=2000)
    args = ap.parse_args()
    n = args.points
    model = rf.build_model(rf.load_vehicle(), "rigid-elastic-slosh")
    op = rf.operating_point(model)
    fn = linear_function(model, _select(model, ("alpha", "beta", "att_err.", "omega_b.")))   # as sweep() uses
    nc = len(model.layout.coords)
    v_air = op.x[nc:nc + 3]
    speeds = np.linspace(10.0, 3 * np.linalg.norm(v_air), n)
    X = np.repeat(op.x[:, None], n, axis=1)
    X[nc:nc + 3, :] = v_air[:, None] / np.linalg.norm(v_air) * speeds[None, :]
    t0 = time.perf_counter()
    acc = np.stack([model.accelerations(op.time, X[:, k], op.u) for k in range(n)], axis=1)
    t_acc = time.perf_counter() - t0
    mapped = fn.map(n)
    t0 = time.perf_counter()
    out = mapped(op.time, X, acc, np.repeat(op.u[:, None], n, axis=1), np.repeat(op.p[:, None], n, axis=1))
    t_blocks = time.perf_counter() - t0
    blocks = []
    for b, f_out in zip(out, fn.name_out(), strict=True):
        rows = fn.size1_out(f_out)
        arr = np.array(b).reshape(rows, n, -1).transpose(1, 0, 2)      # point k: columns k*cols .. (k+1)*cols
        blocks.append(arr)
    t0 = time.perf_counter()
    A = assemble(blocks)[0]
    t_assemble = time.perf_counter() - t0
    t0 = time.perf_counter()
    lam, vec = np.linalg.eig(A)
    t_eig = time.perf_counter() - t0
    t0 = time.perf_counter()
    np.linalg.eig(A)
    t_bare = time.perf_counter() - t0
    t0 = time.perf_counter()
    vecs = [normalize_eigenvectors(vec[k]) for k in range(n)]
    track(list(lam), vecs, params=speeds)
    names = state_labels(model)
    for k in range(n):
        label_modes(lam[k], vec[k], names)
    t_track = time.perf_counter() - t0
    total = t_acc + t_blocks + t_assemble + t_eig
    print(f"{n} speed points, {A.shape[1]} states")
    print(f"  reference accelerations {t_acc:.2f} s, Jacobian blocks (map) {t_blocks:.2f} s, "
          f"elimination {t_assemble:.2f} s, eig {t_eig:.2f} s")
    print(f"  (linearise + eig) / bare eig = {total / t_bare:.1f} (target <= 1.5)")
    print(f"  labelling and tracking: {t_track:.2f} s = {t_track / t_bare:.2f} x bare eig")

    # exact against central finite differences at one point (accelerations through the residual)
    rf.linearize(model, op)                 # builds (and caches) the Jacobian Function once
    t0 = time.perf_counter()
    lm = rf.linearize(model, op)
    t_exact = time.perf_counter() - t0
    t0 = time.perf_counter()
    A_fd = finite_difference_A(model, op)
    t_fd = time.perf_counter() - t0
    err = np.max(np.abs(A_fd - lm.A)) / np.max(np.abs(lm.A))
    print(f"exact linearisation {t_exact:.3f} s (Jacobian Function already built), "
          f"central finite differences {t_fd:.2f} s: ratio FD/exact = {t_fd / t_exact:.2f}; "
          f"max |A_fd - A| / max |A| = {err:.2e}")


def finite_difference_A(model, op, h: float = 1e-6) -> np.ndarray:
    """A by central differences of the reduced dynamics (same attitude-error map as the exact one)."""
    from rocketflex.casadi_tools import quat_multiply

    L = model.layout
    nc = len(L.coords)
    nq = 3 + nc - 7
    nz = nq + len(L.speeds)
    xdot = model.xdot_p

    def f(z):
        phi = z[0:3]
        dq = np.concatenate([[np.sqrt(1 - phi @ phi / 4)], phi / 2])
        q = np.array(quat_multiply(op.x[3:7], dq)).ravel()
        x = np.concatenate([op.x[0:3], q, op.x[7:nc] + z[3:nq], op.x[nc:] + z[nq:]])
        a = model.accelerations(op.time, x, op.u)
        xd = np.array(xdot(op.time, x, a, op.u, op.p)).ravel()
        qref_conj = np.concatenate([[op.x[3]], -op.x[4:7]])
        phidot = 2 * np.array(quat_multiply(qref_conj, xd[3:7])).ravel()[1:4]
        return np.concatenate([phidot, xd[7:nc], a])

    A = np.zeros((nz, nz))
    for i in range(nz):
        e = np.zeros(nz)
        e[i] = h
        A[:, i] = (f(e) - f(-e)) / (2 * h)
    return A


if __name__ == "__main__":
    main()
