"""The one place for CasADi plumbing: named Functions, free-symbol checks, smooth helpers, interpolants, and
the compiled evaluation path (C code generation with a persistent cache, :func:`compiled`; docs/performance.md).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
import weakref
from collections.abc import Sequence
from pathlib import Path

import casadi as ca
import numpy as np


def function(name: str, inputs: dict[str, ca.SX], outputs: dict[str, ca.SX], *, cse: bool = False) -> ca.Function:
    """A named ``casadi.Function`` with named inputs/outputs; refuses free symbols."""
    opts = {"cse": cse} if cse else {}
    f = ca.Function(name, list(inputs.values()), list(outputs.values()), list(inputs), list(outputs), opts)
    if f.has_free():
        raise ValueError(f"casadi Function {name!r} has free symbols: {f.get_free()}")
    return f


def smooth_norm(v, eps: float):
    return ca.sqrt(ca.dot(v, v) + eps * eps)


def quat_to_dcm(q) -> ca.SX:
    """Rotation matrix (body -> launch) of the scalar-first quaternion q (not assumed unit)."""
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)),
        ca.horzcat(2 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2 * (q2 * q3 - q0 * q1)),
        ca.horzcat(2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3),
    )


def quat_rate(q, omega, gain: float = 0.0):
    """dq/dt = 1/2 q (x) (0, omega) + gain (1 - |q|^2) q (norm-stabilising term)."""
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    wx, wy, wz = omega[0], omega[1], omega[2]
    dq = 0.5 * ca.vertcat(-q1 * wx - q2 * wy - q3 * wz,
                          q0 * wx + q2 * wz - q3 * wy,
                          q0 * wy - q1 * wz + q3 * wx,
                          q0 * wz + q1 * wy - q2 * wx)
    return dq + gain * (1 - ca.dot(q, q)) * q


def quat_multiply(a, b):
    a0, a1, a2, a3 = a[0], a[1], a[2], a[3]
    b0, b1, b2, b3 = b[0], b[1], b[2], b[3]
    return ca.vertcat(a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
                      a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                      a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
                      a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


def quat_conj(q):
    return ca.vertcat(q[0], -q[1], -q[2], -q[3])


def time_interpolant(name: str, times: np.ndarray, values: np.ndarray) -> ca.Function:
    """Piecewise-linear interpolant in time of tabulated values -> Function(t) -> (n,), clamped.

    ``values`` has one row per time: shape (n_times,) (a scalar schedule) or (n_times, n). Beyond the first
    and last time the end values are held, exactly as :func:`rocketflex.interp.interp_rows` does numerically.
    Used for the modal time slices (linear in time, C0 in t, neglecting dPhi/dt; docs/theory.md) and for
    gain schedules and program rates. The Function evaluates on SX and MX arguments.
    An MX Function around one interpolant call (on SX arguments it becomes a call node): 3x faster per
    evaluation than an SX Function, whose one output instruction per value (14,485 for the default vehicle's
    data) cost more than the interpolation itself (docs/performance.md).
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float).reshape(len(times), -1)
    if len(times) == 1:
        times = np.array([times[0], times[0] + 1.0])
        values = np.vstack([values, values])
    t = ca.MX.sym("t")
    table = ca.interpolant(name + "_table", "linear", [times], values.ravel(order="C"))
    tc = ca.fmin(ca.fmax(t, float(times[0])), float(times[-1]))
    return ca.Function(name, [t], [table(tc)], ["t"], ["value"])


# ----------------------------------------------------------------------------------------------------
# Compiled evaluation: C code generation, a persistent cache of shared libraries, the VM fallback
# ----------------------------------------------------------------------------------------------------
#: the evaluation backends: "auto" (the compiled library where the cache already holds it, else the VM: never
#: compiles), "compiled" (generated C, compiled once per Function structure and cached) or "vm" (CasADi's
#: virtual machine). "auto" is the default: a first compile costs minutes per model structure (docs/performance.md,
#: docs/decisions.md), more than one flight or one linearisation gains from it
BACKENDS = ("auto", "compiled", "vm")
DEFAULT_BACKEND = "auto"
#: environment variables: the default backend, and the folder of the compiled-Function cache
BACKEND_ENV = "ROCKETFLEX_BACKEND"
CACHE_ENV = "ROCKETFLEX_CACHE"
#: C compiler flags. Measured with gcc 12 on the default vehicle's residual (59,650 instructions) and its
#: Jacobian (418,820; before common-subexpression elimination), docs/performance.md: -O1 compiles them in 27 s +
#: 169 s of CPU and runs them in 58 and 210 us; -O0 compiles in 14 s + 102 s (but needs 7.5 GB of memory for the
#: Jacobian) and runs them 3x and 6x slower; -O2 compiles the residual in 145 s and runs it 13 % slower
CFLAGS = ("-O1",)
#: CasADi code-generation options: ``avoid_stack`` keeps the work vector off the stack (the residual's
#: 60,000-instruction body would overflow it) and makes gcc's register allocation cheap
CODEGEN_OPTIONS = {"avoid_stack": True, "with_header": False}
#: version of the cached library layout (part of the cache key: bump to invalidate old entries)
CACHE_FORMAT = 1

_notes: set[str] = set()
_keys: dict[int, tuple] = {}            # id(Function) -> (weak reference, {options: (Function compiled, key)})
_loaded: dict[str, ca.Function] = {}    # cache key -> loaded external Function


class CompileError(RuntimeError):
    """Code generation or compilation of a Function failed (the caller falls back to the VM)."""


class BackendWarning(RuntimeWarning):
    """The compiled backend is unavailable and CasADi's virtual machine is used instead."""


def _note_once(text: str) -> None:
    """Print ``text`` once per process on stderr (a one-line notice, not an error)."""
    if text not in _notes:
        _notes.add(text)
        print(f"rocketflex: {text}", file=sys.stderr, flush=True)


def vm_fallback(reason: str) -> None:
    """Say once per process (a :class:`BackendWarning`) that the compiled backend falls back to the VM."""
    if reason not in _notes:
        _notes.add(reason)
        warnings.warn(f"{reason}: CasADi Functions run in the virtual machine (backend 'vm', several times slower)",
                      BackendWarning, stacklevel=3)


def cache_dir() -> Path:
    """The compiled-Function cache: ``$ROCKETFLEX_CACHE``, else ``$XDG_CACHE_HOME/rocketflex``, else
    ``~/.cache/rocketflex``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "rocketflex"


@functools.cache
def c_compiler() -> tuple[str, str] | None:
    """(path, version line) of the C compiler (``$CC``, else cc, gcc or clang on the PATH), None if none runs."""
    names = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    for name in names:
        path = shutil.which(name)
        if not path:
            continue
        try:
            out = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30, check=True)
        except (OSError, subprocess.SubprocessError):
            continue
        return path, (out.stdout.splitlines() or [""])[0].strip()
    return None


def resolve_backend(backend: str | None = None) -> str:
    """The backend to use: ``backend``, else ``$ROCKETFLEX_BACKEND``, else :data:`DEFAULT_BACKEND` ("auto"). Where
    no C compiler is available "compiled" falls back to "vm" (with a one-line notice, once) and "auto" is "vm"."""
    name = backend or os.environ.get(BACKEND_ENV) or DEFAULT_BACKEND
    if name not in BACKENDS:
        from rocketflex.errors import VehicleError

        raise VehicleError("backend", name, "one of " + ", ".join(BACKENDS))
    if name != "vm" and c_compiler() is None:
        if name == "compiled":
            vm_fallback("no C compiler found ($CC, cc, gcc, clang)")
        return "vm"
    return name


def is_cached(f: ca.Function, *, jacobian: bool = False, frozen: Sequence[str] = ()) -> bool:
    """Whether :func:`compiled` would load ``f`` (with these options) without compiling: its library is loaded in
    this process or is in the cache folder."""
    if c_compiler() is None:
        return False
    key = _prepared(f, jacobian, frozen)[1]
    return key in _loaded or (cache_dir() / f"{f.name()}-{key}.so").exists()


def use_compiled(backend: str | None, *functions: tuple[ca.Function, bool, Sequence[str]]) -> bool:
    """Whether to evaluate ``functions`` (each ``(f, jacobian, frozen)``, as :func:`compiled` takes them) compiled:
    always on the compiled backend, on "auto" only when every one is already compiled (:func:`is_cached`)."""
    name = resolve_backend(backend)
    if name == "auto":
        return all(is_cached(f, jacobian=j, frozen=fr) for f, j, fr in functions)
    return name == "compiled"


def _with_cse(f: ca.Function) -> ca.Function:
    """``f`` with common subexpressions eliminated (SX Functions; the same values bit for bit: only identical
    operations on identical operands are merged). The default vehicle's residual: 59,650 -> 51,242 instructions,
    its Jacobian 418,820 -> 330,071."""
    if not f.is_a("SXFunction"):
        return f
    args = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    return ca.Function(f.name(), args, f.call(args), list(f.name_in()), list(f.name_out()), {"cse": True})


def _prepared(f: ca.Function, jacobian: bool, frozen: Sequence[str]) -> tuple[ca.Function, str]:
    """(the Function compiled for ``f``, its cache key), once per Function object and options in a process."""
    options = (jacobian, tuple(frozen))
    hit = _keys.get(id(f))
    if hit is not None and hit[0]() is f and options in hit[1]:
        return hit[1][options]
    g = _with_cse(f)
    compiler = c_compiler()
    gen = ca.CodeGenerator(f.name() + ".c", dict(CODEGEN_OPTIONS))
    gen.add(g)
    h = hashlib.sha256(gen.dump().encode())
    h.update(json.dumps({"jacobian": jacobian, "frozen": list(frozen), "casadi": ca.__version__,
                         "compiler": compiler[1] if compiler else "", "cflags": CFLAGS,
                         "codegen": CODEGEN_OPTIONS, "format": CACHE_FORMAT}, sort_keys=True).encode())
    out = (g, h.hexdigest()[:32])
    if hit is None or hit[0]() is not f:
        fid = id(f)
        hit = (weakref.ref(f, lambda _r: _keys.pop(fid, None)), {})
        _keys[fid] = hit
    hit[1][options] = out
    return out


def structure_key(f: ca.Function, *, jacobian: bool = False, frozen: Sequence[str] = ()) -> str:
    """The cache key of ``f`` compiled: a hash of the C code generated for ``f`` (its instructions, sparsity
    patterns and constants; the data it takes as inputs are not part of it), the derivative options, CasADi's
    version, the compiler and its flags. Computed once per Function object in a process.

    Not ``f.serialize()``: that also packs the Function's caches, which change when another Function built on
    the same expression graph is differentiated (measured on the model's outputs after the residual's
    Jacobian), so equal structures would get different keys."""
    return _prepared(f, jacobian, frozen)[1]


def frozen_jacobian(f: ca.Function, frozen: Sequence[str] = ()) -> ca.Function:
    """The Jacobian Function ``jac_<name>`` of an SX Function ``f`` in CasADi's layout (inputs: f's inputs and
    outputs; outputs: one block per (output, input) pair), with the blocks of the ``frozen`` inputs
    structurally zero: the derivative at fixed values of those inputs (e.g. the vehicle data p, which the
    integrator never differentiates; differentiating through it costs 100x the rest, docs/performance.md)."""
    args = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    outs = f.call(args)
    diff = [i for i in range(f.n_in()) if f.name_in(i) not in frozen]
    jac = ca.jacobian(ca.vertcat(*[ca.vec(o) for o in outs]), ca.vertcat(*[ca.vec(args[i]) for i in diff]))
    rows = np.cumsum([0] + [o.numel() for o in outs])
    cols = dict(zip(diff, np.cumsum([0] + [args[i].numel() for i in diff])[:-1], strict=True))
    blocks, names = [], []
    for k, o in enumerate(outs):
        for i in range(f.n_in()):
            n_in = args[i].numel()
            if i in cols:
                blocks.append(jac[int(rows[k]):int(rows[k + 1]), int(cols[i]):int(cols[i]) + n_in])
            else:
                blocks.append(ca.SX(o.numel(), n_in))
            names.append(f"jac_{f.name_out(k)}_{f.name_in(i)}")
    res = [ca.SX.sym("out_" + f.name_out(k), f.sparsity_out(k)) for k in range(f.n_out())]
    return ca.Function("jac_" + f.name(), args + res, blocks,
                       list(f.name_in()) + ["out_" + n for n in f.name_out()], names)


def compiled(f: ca.Function, *, jacobian: bool = False, frozen: Sequence[str] = ()) -> ca.Function:
    """``f`` as generated C in a shared library, loaded with ``casadi.external``.

    The library comes from the persistent cache (:func:`cache_dir`, keyed by :func:`structure_key`) and is
    compiled on first use, once per structure, after common-subexpression elimination (the same values bit for
    bit). The compiler runs in a temporary folder under a lock and the library is moved into place, so concurrent
    processes are safe and a crash leaves no half-written entry.

    Parameters
    ----------
    f : casadi.Function
        An SX Function (the model's ``residual_p``, ``outputs_p``).
    jacobian : bool
        Also generate ``jac_<name>`` (:func:`frozen_jacobian`), so that the library can be differentiated once
        (derivatives of the derivative are not available); without it the Function has no derivatives.
    frozen : sequence of str
        Inputs declared non-differentiable (``is_diff_in``): their Jacobian blocks are structurally zero.

    Returns
    -------
    casadi.Function
        The external Function, with ``f``'s inputs and outputs.

    Raises
    ------
    CompileError
        If there is no C compiler, or the compilation or the loading fails.
    """
    compiler = c_compiler()
    if compiler is None:
        raise CompileError("no C compiler found ($CC, cc, gcc, clang)")
    g, key = _prepared(f, jacobian, frozen)
    if key in _loaded:
        return _loaded[key]
    folder = cache_dir()
    lib = folder / f"{f.name()}-{key}.so"
    if not lib.exists():
        _build(g, lib, compiler[0], jacobian, frozen)
    opts = {"is_diff_in": [f.name_in(i) not in frozen for i in range(f.n_in())]} if frozen else {}
    try:
        ext = ca.external(f.name(), str(lib), opts)
    except RuntimeError as err:
        raise CompileError(f"cannot load {lib}: {str(err).strip().splitlines()[-1]}") from None
    _loaded[key] = ext
    return ext


def on_backend(f: ca.Function, backend: str | None = None) -> tuple[ca.Function, str]:
    """``(f on the backend, the backend used)``: :func:`compiled` (without derivatives) on the compiled backend
    (:func:`resolve_backend`; on "auto" where its library is cached, :func:`use_compiled`), falling back to ``f``
    itself in the VM with one warning (:func:`vm_fallback`) if the compilation fails."""
    if use_compiled(backend, (f, False, ())):
        try:
            return compiled(f), "compiled"
        except CompileError as err:
            vm_fallback(str(err))
    return f, "vm"


def _build(f: ca.Function, lib: Path, cc: str, jacobian: bool, frozen: Sequence[str]) -> None:
    """Generate and compile ``f`` (and its frozen Jacobian) into ``lib``, under a lock on the entry."""
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CompileError(f"cannot create the cache folder {lib.parent}: {err}") from None
    with _locked(lib.with_suffix(".lock")):
        if lib.exists():                      # another process compiled it while we waited
            return
        what = f"{f.name()} ({f.n_instructions():,} instructions{' and its Jacobian' if jacobian else ''})"
        _note_once(f"compiling {what} to C "
                   f"once for this model structure; it takes ~{_compile_estimate(f, jacobian)} of CPU and is "
                   f"cached in {lib.parent} (backend 'vm', e.g. ROCKETFLEX_BACKEND=vm, skips it)")
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(dir=lib.parent, prefix=".build-") as tmp:
            src = Path(tmp) / f"{f.name()}.c"
            gen = ca.CodeGenerator(src.name, dict(CODEGEN_OPTIONS))
            gen.add(f)
            if jacobian:
                gen.add(_with_cse(frozen_jacobian(f, frozen)))
            text = gen.dump()
            src.write_text(text)
            out = Path(tmp) / lib.name
            cmd = [cc, "-shared", "-fPIC", *CFLAGS, str(src), "-o", str(out), "-lm"]
            try:
                run = subprocess.run(cmd, capture_output=True, text=True)
            except OSError as err:
                raise CompileError(f"cannot run {cc}: {err}") from None
            if run.returncode != 0:
                last = (run.stderr.strip().splitlines() or ["(no message)"])[-1]
                raise CompileError(f"{cc} failed on {f.name()}: {last}")
            meta = {"function": f.name(), "instructions": f.n_instructions(), "jacobian": jacobian,
                    "frozen": list(frozen), "casadi": ca.__version__, "compiler": c_compiler()[1],
                    "cflags": list(CFLAGS), "compile_seconds": round(time.perf_counter() - t0, 1)}
            lib.with_suffix(".json").write_text(json.dumps(meta, indent=2))
            os.replace(out, lib)


def _compile_estimate(f: ca.Function, jacobian: bool) -> str:
    """A rough compile time from the instruction count of ``f``: gcc -O1 took 27 s of CPU for the default
    vehicle's 59,650-instruction residual and 170 s more for its Jacobian (docs/performance.md)."""
    seconds = f.n_instructions() * (3.3e-3 if jacobian else 4.5e-4)
    return f"{seconds / 60:.0f} min" if seconds > 90 else f"{seconds:.0f} s"


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive lock on ``path`` (POSIX ``flock``; no lock where it is unavailable)."""
    try:
        import fcntl
    except ImportError:                       # Windows: concurrent compiles are redundant work, not an error
        yield
        return
    with open(path, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
