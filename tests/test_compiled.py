"""The compiled evaluation path (rocketflex.casadi_tools.compiled) and the integrator settings of simulate.

* the generated C evaluates the rigid model's residual, its Jacobian and the outputs as the virtual machine does:
  the same instructions in the same order, compiled without reassociation (gcc -O1, no -ffast-math), so to a few
  units in the last place; the data vector p is an input of the library, not baked into it (two data vectors);
* a closed-loop flight agrees between the backends within the error scale IDAS controls;
* the cache: a second request (also from an unpickled model, as in a worker process) loads the library without
  compiling, keyed by the structure; no compiler: one warning and the VM;
* the step cap: BDF5's instability band for a lightly damped mode as quoted in issue 14, BDF1-2 A-stable;
* no integrator restart inside a horizon of up to CHUNK_TIME.

The small model is the rigid variant (2,642 residual instructions, compiled with its Jacobian in ~10 s): the C
path is generic, the full model takes minutes to compile (docs/performance.md) and is measured by
bench/simulate.py instead.
"""

from __future__ import annotations

import math
import pickle
import warnings

import numpy as np
import pytest

from rocketflex import casadi_tools as ct
from rocketflex.analysis.simulate import (
    CHUNK_TIME,
    bdf_instability_band,
    modal_frequencies,
    simulate,
    step_cap,
)
from rocketflex.design.hold import attitude_hold
from rocketflex.eom.model import build_model
from rocketflex.vehicle.io import load_vehicle

needs_cc = pytest.mark.skipif(ct.c_compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def rigid():
    return build_model(load_vehicle("default"), "rigid")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A private compiled-Function cache for this module (the user's cache is left alone)."""
    folder = tmp_path_factory.mktemp("rocketflex-cache")
    mp = pytest.MonkeyPatch()
    mp.setenv(ct.CACHE_ENV, str(folder))
    yield folder
    mp.undo()


def _state(model, t, seed):
    rng = np.random.default_rng(seed)
    x = model.initial_state(t) + 1e-2 * rng.standard_normal(model.n_x)
    return x, rng.standard_normal(model.n_a), 1e-2 * rng.standard_normal(model.n_u)


@needs_cc
def test_compiled_functions_equal_the_vm_to_round_off(rigid, cache):
    """Residual, its Jacobian in (t, x, a, u) and the outputs, at two flight times (two data vectors p): the
    compiled library against the VM within 4 ulp of the largest entry (measured: identical), and the residual's
    Jacobian block in p structurally zero (frozen: the integrator never differentiates through the data)."""
    res_c = ct.compiled(rigid.residual_p, jacobian=True, frozen=("p",))
    out_c = ct.compiled(rigid.outputs_p)
    jac_vm = ct.frozen_jacobian(rigid.residual_p, ("p",))
    jac_c = res_c.jacobian()
    assert not res_c.is_diff_in(4) and res_c.is_diff_in(1)
    assert jac_c.nnz_out(4) == 0 and jac_vm.nnz_out(4) == 0
    eps = np.finfo(float).eps
    for t, seed in ((10.0, 1), (70.0, 2)):
        x, a, u = _state(rigid, t, seed)
        p = rigid.parameters_at(t)
        pairs = [(res_c(t, x, a, u, p), rigid.residual_p(t, x, a, u, p)),
                 (out_c(t, x, a, u, p), rigid.outputs_p(t, x, a, u, p))]
        r = rigid.residual_p(t, x, a, u, p)
        pairs += list(zip(jac_c(t, x, a, u, p, r), jac_vm(t, x, a, u, p, r), strict=True))
        for got, want in pairs:
            got, want = np.array(got), np.array(want)
            np.testing.assert_allclose(got, want, rtol=0, atol=4 * eps * max(1.0, float(np.max(np.abs(want)))))
    # p is an input: the two flight times' data give different residuals from the same library
    x, a, u = _state(rigid, 10.0, 1)
    assert not np.allclose(np.array(res_c(10.0, x, a, u, rigid.parameters_at(10.0))),
                           np.array(res_c(10.0, x, a, u, rigid.parameters_at(70.0))))


@needs_cc
def test_backends_fly_the_same_trajectory(rigid, cache):
    """5 s of closed-loop flight at max q, rtol = atol = 1e-8: the compiled and VM runs agree in every state within
    rtol |x| + atol, the weighted error scale IDAS controls per step. Not bitwise: the residuals agree to round-off
    (test above), but the Jacobians come from different graphs (the VM's expanded DAE, the compiled residual's own
    derivative code), so IDAS's Newton iterates differ by round-off. Measured: 0.002 of the bound, both runs with
    the same number of steps (491); where the step sequences part (rtol 1e-10: 1010 and 1023 steps), the runs
    differ by their global errors, 20x this scale, as two runs of one backend with different tolerances would."""
    hold = attitude_hold(rigid)
    rtol = atol = 1e-8
    runs = {b: simulate(rigid, 65.0, t0=60.0, dt=0.05, feedback=hold, rtol=rtol, atol=atol, backend=b)
            for b in ("compiled", "vm")}
    assert runs["compiled"].info["backend"] == "compiled" and runs["vm"].info["backend"] == "vm"
    a, b = runs["compiled"], runs["vm"]
    assert a.ok and b.ok and a.times.shape == b.times.shape
    ratio = np.abs(a.states - b.states) / (rtol * np.abs(b.states) + atol)
    print(f"\nlargest difference / (rtol |x| + atol): {np.max(ratio):.1e}; steps {a.info['integrator_steps']}, "
          f"{b.info['integrator_steps']}")
    assert np.max(ratio) < 1.0


@needs_cc
def test_cache_is_keyed_by_structure_and_survives_pickling(rigid, cache, monkeypatch):
    """The library is compiled once: a second request in the same process returns it, and the model sent through
    pickle (a worker process) finds the same cache entry without compiling; the key does not change with the
    differentiation of another Function on the same graph (the serialized form would)."""
    ct.compiled(rigid.residual_p, jacobian=True, frozen=("p",))
    key = ct.structure_key(rigid.residual_p, jacobian=True, frozen=("p",))
    assert (cache / f"residual_p-{key}.so").is_file()
    clone = pickle.loads(pickle.dumps(rigid))
    ct.frozen_jacobian(clone.outputs_p, ("p",))          # touches the clone's graph
    monkeypatch.setattr(ct, "_loaded", {})
    monkeypatch.setattr(ct, "_keys", {})

    def no_compile(*args, **kwargs):
        raise AssertionError("compiled again")

    monkeypatch.setattr(ct, "_build", no_compile)
    assert ct.structure_key(clone.residual_p, jacobian=True, frozen=("p",)) == key
    f = ct.compiled(clone.residual_p, jacobian=True, frozen=("p",))
    x, a, u = _state(rigid, 30.0, 3)
    p = rigid.parameters_at(30.0)
    np.testing.assert_array_equal(np.array(f(30.0, x, a, u, p)), np.array(rigid.residual_p(30.0, x, a, u, p)))
    # a different derivative request is a different library
    assert ct.structure_key(clone.residual_p) != key


@needs_cc
def test_two_structures_with_one_name_in_one_process(rigid, cache):
    """Two models' libraries both export ``residual_p``: each external resolves its own (dlopen is local)."""
    other = build_model(load_vehicle("rigid-with-engine"), "rigid")
    assert ct.structure_key(other.residual_p) != ct.structure_key(rigid.residual_p)
    for model in (rigid, other):
        f = ct.compiled(model.residual_p)
        x, a, u = _state(model, 5.0, 4)
        p = model.parameters_at(5.0)
        np.testing.assert_array_equal(np.array(f(5.0, x, a, u, p)), np.array(model.residual_p(5.0, x, a, u, p)))


@needs_cc
def test_auto_uses_a_cached_library_and_never_compiles(rigid, tmp_path, monkeypatch):
    """"auto" (the default): with an empty cache the VM, and nothing compiled; once the structure is compiled
    (backend "compiled"), the compiled library. The rigid model's outputs Function stands for any."""
    monkeypatch.setenv(ct.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(ct, "_loaded", {})
    monkeypatch.delenv(ct.BACKEND_ENV, raising=False)
    f = rigid.outputs_p
    assert ct.resolve_backend() == "auto"

    def no_compile(*args, **kwargs):
        raise AssertionError("auto compiled")

    with monkeypatch.context() as m:
        m.setattr(ct, "_build", no_compile)
        g, used = ct.on_backend(f)
        assert (g, used) == (f, "vm") and not ct.is_cached(f)
    g, used = ct.on_backend(f, "compiled")
    assert used == "compiled" and ct.is_cached(f)
    monkeypatch.setattr(ct, "_loaded", {})                  # a new process: the library is only on disk
    monkeypatch.setattr(ct, "_build", no_compile)
    g, used = ct.on_backend(f)
    assert used == "compiled"
    x, a, u = _state(rigid, 30.0, 5)
    p = rigid.parameters_at(30.0)
    np.testing.assert_array_equal(np.array(g(30.0, x, a, u, p)), np.array(f(30.0, x, a, u, p)))


def test_no_compiler_falls_back_to_the_vm_with_one_warning(monkeypatch):
    monkeypatch.setattr(ct, "c_compiler", lambda: None)
    monkeypatch.setattr(ct, "_notes", set())
    with pytest.warns(ct.BackendWarning, match="no C compiler"):
        assert ct.resolve_backend("compiled") == "vm"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert ct.resolve_backend("compiled") == "vm"       # once per process
    assert ct.resolve_backend("vm") == "vm"
    assert ct.resolve_backend("auto") == "vm"                # without a compiler, silently
    with pytest.raises(ct.CompileError, match="no C compiler"):
        ct.compiled(ct.function("f", {"x": ct.ca.SX.sym("x")}, {"y": ct.ca.SX.sym("x") * 0}))


def test_unknown_backend_is_one_line_error(capsys):
    from rocketflex import cli
    from rocketflex.errors import VehicleError

    with pytest.raises(VehicleError, match=r"backend = 'fast': expected one of auto, compiled, vm"):
        ct.resolve_backend("fast")
    assert cli.BACKENDS == ct.BACKENDS
    assert cli.main(["simulate", "--backend", "fast"]) == 2
    assert capsys.readouterr().err.strip() == ("rocketflex simulate: error: --backend = 'fast': expected one of "
                                               "auto, compiled, vm")


def test_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(ct.CACHE_ENV, str(tmp_path / "rf"))
    assert ct.cache_dir() == tmp_path / "rf"
    monkeypatch.delenv(ct.CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert ct.cache_dir() == tmp_path / "xdg" / "rocketflex"


# ------------------------------------------------------------------------------------------------ step cap
def test_bdf5_instability_band_matches_issue_14():
    """BDF5 on a mode of damping ratio 0.5 % is unstable for 0.75 < h omega < 9.35 (issue 14, quoted to two
    and three digits); BDF1 and BDF2 are A-stable (no band); the band shrinks with damping."""
    lo, hi = bdf_instability_band(0.005, 5)
    assert lo == pytest.approx(0.75, abs=0.005) and hi == pytest.approx(9.35, abs=0.005)
    assert bdf_instability_band(0.005, 1) is None and bdf_instability_band(0.005, 2) is None
    lo2, hi2 = bdf_instability_band(0.05, 5)
    assert lo2 > lo and hi2 < hi
    # at the band's edges the largest root of the characteristic polynomial crosses the unit circle
    d = complex(-0.005, np.sqrt(1 - 0.005**2))
    coeffs = [137 / 60, -5, 5, -10 / 3, 5 / 4, -1 / 5]           # BDF5: sum_j nabla^j / j, in powers of xi
    for s, unstable in ((0.99 * lo, False), (1.01 * lo, True), (0.99 * hi, True), (1.01 * hi, False)):
        c = np.array(coeffs, dtype=complex)
        c[0] -= s * d
        assert (np.max(np.abs(np.roots(c))) > 1) == unstable


def _band_by_scan(zeta: float, order: int) -> tuple[float, float] | None:
    """Reference for the boundary-locus band: the largest root of the characteristic polynomial scanned over h
    omega in [1e-3, 1e3] (2001 geometric points) and each edge bisected 60 times (to 1e-18 of its bracket)."""
    coeffs = np.zeros(order + 1, dtype=complex)
    for j in range(1, order + 1):
        for i in range(j + 1):
            coeffs[i] += (-1) ** i * math.comb(j, i) / j
    d = complex(-zeta, np.sqrt(1 - zeta**2))

    def unstable(s):
        c = coeffs.copy()
        c[0] -= s * d
        return np.max(np.abs(np.roots(c))) > 1

    s = np.geomspace(1e-3, 1e3, 2001)
    bad = np.flatnonzero([unstable(v) for v in s])
    if not len(bad):
        return None

    def edge(lo, hi, unstable_hi):
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if unstable(mid) == unstable_hi else (mid, hi)
        return 0.5 * (lo + hi)

    return edge(s[bad[0] - 1], s[bad[0]], True), edge(s[bad[-1]], s[bad[-1] + 1], False)


@pytest.mark.parametrize(("zeta", "order"), [(0.001, 5), (0.0123, 5), (0.3, 5), (0.9, 5), (0.005, 4), (0.2, 4),
                                             (0.005, 3), (0.1, 3)])
def test_instability_band_by_boundary_locus_matches_a_root_scan(zeta, order):
    """The boundary-locus band (crossings of the ray h lambda with the image of the unit circle) is the band a
    brute-force scan of the characteristic roots finds, to 1e-10: the two agree to 1.9e-12 at worst over orders
    3-5 and zeta 0 to 0.9 (measured), the scan's own edges being converged far below that; None where the scan finds
    no unstable step (zeta 0.9 for BDF5, 0.1 for BDF3)."""
    ref, band = _band_by_scan(zeta, order), bdf_instability_band(zeta, order)
    assert (ref is None) == (band is None)
    if ref is not None:
        assert band == pytest.approx(ref, rel=1e-10)


def test_step_cap_is_below_the_band_of_every_mode():
    """The cap of a model with two modes per bending family: below the band lo(zeta)/omega of every mode over the
    slices of the span, on the edge of one; a span inside one slice interval takes its two slices; the rigid
    variant has none."""
    model = build_model(load_vehicle("default"), "rigid-elastic",
                        n_modes={"bend_y": 2, "bend_z": 2, "torsion": 1, "axial": 1, "booster": 1},
                        times=[0.0, 60.0, 120.0])
    times, omega, zeta = modal_frequencies(model)
    n = len(times)                         # the given times and the cutoffs
    assert n >= 3 and omega.shape == (n, model.layout.n_modes) and np.all(omega > 0) and np.all(zeta > 0)
    lo = np.array([[bdf_instability_band(round(z, 6))[0] for z in row] for row in zeta])
    mid = 0.5 * (times[1] + times[2])
    for span, rows in ((None, list(range(n))), ((times[0], times[1]), [0, 1]), ((times[1], times[1]), [1]),
                       ((mid, mid + 1e-3), [1, 2]), ((times[1] - 1.0, mid), [0, 1, 2])):
        cap = step_cap(model, span)
        assert np.all(cap * omega[rows] <= lo[rows] * (1 + 1e-12))
        assert np.any(np.isclose(cap * omega[rows], lo[rows], rtol=1e-12))
    assert step_cap(build_model(load_vehicle("default"), "rigid")) is None


def test_one_integrator_call_per_horizon(rigid):
    """A horizon of CHUNK_TIME is integrated in one IDAS call (no restart), a longer one in ceil(T / CHUNK_TIME)."""
    hold = attitude_hold(rigid)
    one = simulate(rigid, 60.0 + CHUNK_TIME, t0=60.0, dt=0.1, feedback=hold)
    assert one.ok and one.info["integrator_calls"] == 1
    two = simulate(rigid, 60.0 + 1.5 * CHUNK_TIME, t0=60.0, dt=0.1, feedback=hold)
    assert two.ok and two.info["integrator_calls"] == 2


def test_integrator_failure_inside_a_call_keeps_the_history_up_to_it(rigid):
    """A residual that turns NaN at t = 35.05 s (a gust input of NaN from then on) makes IDAS fail inside a
    20 s call: the run ends with the failing output interval named, and the history up to 35.0 s equals a run
    that ends there (the part the failed call had passed is integrated again in one call)."""
    import casadi as ca

    t = ca.MX.sym("t")
    nan_after = ca.Function("u", [t], [ca.vertcat(ca.MX.zeros(rigid.n_u - 1),
                                                  ca.if_else(t > 35.05, np.nan, 0.0))])
    hold = attitude_hold(rigid)
    res = simulate(rigid, 45.0, t0=30.0, dt=0.1, feedback=hold, inputs=nan_after)
    # the NaN is the input's, so the status names it (issue 16) instead of IDAS's failure
    assert res.status.startswith(f"failed: non-finite input {rigid.layout.inputs.names[-1]} = nan from inputs at "
                                 "t = 35.100 s"), res.status
    assert res.t_end == pytest.approx(35.0, abs=1e-9) and np.all(np.isfinite(res.states))
    free = simulate(rigid, 35.0, t0=30.0, dt=0.1, feedback=hold)
    assert free.ok and free.times.shape == res.times.shape
    np.testing.assert_array_equal(free.states, res.states)
