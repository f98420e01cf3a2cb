"""Reference problems shared by several test files: plain factories, no pytest (tests/conftest.py holds the
fixtures that share them).

Every factory builds its vehicle afresh from a built-in vehicle (rocketflex/data) on each call; vehicles are
frozen dataclasses, so a caller cannot change what another one gets. Each docstring says what the problem is,
which tests use it and where its reference numbers come from.

Import as ``from problems import ...``: pytest puts tests/ on sys.path (no __init__.py, "prepend" import mode),
and so does running a test file as a script (tests/test_model_assembly.py's snapshot tool).
"""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
from scipy.linalg import eig

from rocketflex.eom.model import build_model
from rocketflex.vehicle.io import load_vehicle
from rocketflex.vehicle.schema import Damping, Engine, Tank, Wind

rep = dataclasses.replace
"""``dataclasses.replace``, short: the vehicle variants below are nested replacements."""

NO_DAMPING = Damping(0.0, 0.0, 0.0, 0.0, 0.0)
"""Structural damping of every family set to zero."""


# ------------------------------------------------------------------------------------------------ variants
def conservative(vehicle):
    """The vehicle with zero structural and slosh damping (tests/test_eom.py: conservation of energy and momentum,
    free vibration against the modal basis)."""
    return rep(vehicle, damping=NO_DAMPING, tanks=tuple(rep(t, damping_ratio=0.0) for t in vehicle.tanks))


def windless(vehicle, *, gravity: bool | None = None):
    """The vehicle without wind (and with gravity switched on or off if ``gravity`` is given): the frozen flight
    conditions of the closed-form aerodynamic roots (tests/test_eom.py, tests/test_linearize.py, gravity off) and
    the windless nominal trajectory of the reduced flutter model (tests/test_flutter4.py)."""
    flight = rep(vehicle.flight, wind=Wind())
    if gravity is not None:
        flight = rep(flight, gravity=gravity)
    return rep(vehicle, flight=flight)


def pendulum_vehicle():
    """rigid-with-tank with its pendulum slosh tank undamped: a pendulum on a free rigid body under thrust in
    vacuum, whose lateral frequency has the closed form of docs/theory.md ("Pendulum on a free rigid body under
    thrust"; docs/theory-linear.md sec. 4 in other notation). Used by tests/test_eom.py (linearised and simulated
    at t = 0) and tests/test_linearize.py (the slosh eigenvalue at t = 5 s)."""
    v = load_vehicle("rigid-with-tank")
    return rep(v, tanks=(rep(v.tanks[0], damping_ratio=0.0),))


def flexible_tank_vehicle(*, fast_drain: bool = True):
    """rigid-with-tank made flexible (EI 5e9, GJ 2e9 N m^2, EA 1e10 N: bending, torsion and axial modes in the tens
    of Hz) with its pendulum slosh tank; with ``fast_drain`` its engine's Isp is 1000 s, so 1.6 t of water drains
    in 20 s and two modal slices differ.

    Used by tests/test_eom.py (production kinetic energy against the particle-sum reference, two slices) and, with
    ``fast_drain=False`` (the built-in engine), by tests/test_model_assembly.py's snapshot case
    ``pendulum/elastic-slosh``. No reference number of its own: the tests compare two formulations on it."""
    v = load_vehicle("rigid-with-tank")
    seg = rep(v.segments[0], ei_y=5e9, ei_z=5e9, gj=2e9, ea=1e10)
    engines = (rep(v.engines[0], isp_vac=1000.0),) if fast_drain else v.engines
    return rep(v, segments=(seg,), engines=engines)


def small_vehicle():
    """rigid-with-engine made flexible (first bending near 8 Hz; 16 beam elements, 8 strips: cheap), flying in air
    with gravity, crossflow lift and a 10 m/s side wind (an angle of attack to trim). The Monte Carlo vehicle of
    tests/test_parallel.py, also swept by tests/test_one_flutter_routine.py; no reference number of its own (the
    tests compare executors, knobs and routes to the same linear model on it)."""
    v = load_vehicle("rigid-with-engine")
    segs = tuple(rep(s, ei_y=2e9, ei_z=2e9, gj=2e9, ea=1e11) for s in v.segments)
    return rep(v, segments=segs, beam_elements=16, aero=rep(v.aero, cylinder_cn_alpha_per_length=0.05, strips=8),
               flight=rep(v.flight, atmosphere=True, gravity=True, wind=Wind(speed=(10.0, 10.0))))


# ------------------------------------------------------------------------------------------------ shared models
_SHARED_MODELS: dict = {}


def shared_model(vehicle, variant: str = "rigid-elastic-slosh"):
    """``build_model(vehicle, variant)`` with every option at its default, built once per process (per xdist
    worker) and shared read-only: by tests/conftest.py's default-vehicle model fixtures and by the tests that hand
    it to a command in place of the command's own build (tests/test_docs_commands.py). Keyed on the vehicle's data
    (vehicles are frozen, hashable dataclasses: equal data, the same model). Models are frozen, and the
    linearisation Functions rocketflex.analysis.linearize caches on them are the ones a fresh model builds, so
    sharing saves the build (about 3 s for the full default model) and the lean-linearisation Function (about
    26 s with the default outputs, docs/testing.md). A test that checks a cache, the pickling or freezing of a
    model, or times a cold build calls ``build_model`` itself."""
    key = (vehicle, variant)
    if key not in _SHARED_MODELS:
        _SHARED_MODELS[key] = build_model(vehicle, variant)
    return _SHARED_MODELS[key]


_BUILD_DEFAULTS = {name: par.default for name, par in inspect.signature(build_model).parameters.items()
                   if par.default is not inspect.Parameter.empty}


def shared_build(vehicle, variant: str = "rigid-elastic-slosh", **options):
    """A stand-in for ``rocketflex.eom.model.build_model`` that the commands and studies a test runs call (the
    ``shared_models`` fixture of tests/conftest.py puts it there): a build with every option at its default
    (omitted, or given as None where the default is None, e.g. ``residualize_above_hz=None`` of ``simulate``) is
    ``shared_model``'s, any other is built afresh by ``build_model``."""
    if all(value is None and _BUILD_DEFAULTS.get(name, 0) is None for name, value in options.items()):
        return shared_model(vehicle, variant)
    return build_model(vehicle, variant, **options)


# ------------------------------------------------------------------------------------------------ Beal
BEAL_PUBLISHED = 109.9
"""Beal (1965), P_cr L^2 / EI of the free-free uniform beam under end follower thrust (Beal, T. R., "Dynamic
stability of a flexible missile under constant and pulsating thrusts", AIAA Journal 3(3), 1965)."""


def beal_vehicle(load: float):
    """Beal's follower-thrust beam: uniform-beam (EI 2e9 N m^2, 30 m, 1 t/m) with a fixed engine at the tail of
    thrust ``load`` EI/L^2, vacuum, no gravity, no damping. The engine (1 kg) must be fed: a 0.8 kg tank at the
    nose, Isp 1e10 s (mass flow 0.02 kg/s); both perturb P_cr by ~3e-5.

    It loses stability by flutter (coalescence of bending modes 1 and 2) at ``load`` = ``BEAL_PUBLISHED``; the
    independent reference here is ``beal_fe_reference`` (109.689), and tests/test_eom.py's bisection on the
    model gives 109.954, 109.770, 109.710, 109.690 with 4, 6, 8, 10 bending modes (test_beal_convergence).
    Used by tests/test_eom.py (the critical thrust), tests/test_sweep_boundaries.py (the stiffness sweep's
    flutter boundary) and tests/test_one_flutter_routine.py (as test_sweep_boundaries.follower_beam)."""
    v = load_vehicle("uniform-beam")
    ei, length = v.segments[0].ei_z, v.length
    tank = Tank(name="feed", start=0.0, end=1.0, radius=0.5, role="oxidizer", density=1.0, fill=1.0,
                engines=("tail",), damping_ratio=0.0)
    engine = Engine(name="tail", station=length, thrust_vac=load * ei / length**2, isp_vac=1e10, exit_area=0.0,
                    mass=1.0, mixture_ratio=1.0, cutoff_time=10.0)
    return rep(v, tanks=(tank,), engines=(engine,), damping=NO_DAMPING)


def beal_fe_reference(n_elements: int = 80) -> float:
    """Beal's problem solved here with an independent Euler-Bernoulli finite-element model (Hermite cubics,
    consistent mass, 6-point Gauss geometric stiffness): EI w'''' + (N w')' + m w_tt = 0 on 0 <= s <= L, free
    ends, axial compression N(s) = P s/L (the inertia load of the beam accelerating at P/(m L)), and the follower
    thrust's lateral component -P w'(L) at the tail: M q'' + (K - P K_G + P F) q = 0 with F the non-symmetric
    follower-load matrix. Flutter: first P at which an elastic eigenvalue leaves the imaginary axis. The same
    code with a clamped root and N = P gives Beck's column, 20.05 EI/L^2. Returns P_cr L^2/EI: 109.689214 with
    80 elements, 109.689198 with 160 (converged to 1.7e-5)."""
    h = 1.0 / n_elements
    nd = 2 * (n_elements + 1)
    K, M, G = np.zeros((nd, nd)), np.zeros((nd, nd)), np.zeros((nd, nd))
    ke = np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                   [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]]) / h**3
    me = h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                             [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    xg, wg = np.polynomial.legendre.leggauss(6)
    for e in range(n_elements):
        i = slice(2 * e, 2 * e + 4)
        K[i, i] += ke
        M[i, i] += me
        for xi, w in zip(0.5 * (xg + 1), 0.5 * wg, strict=True):
            dn = np.array([(-6 * xi + 6 * xi**2) / h, 1 - 4 * xi + 3 * xi**2, (6 * xi - 6 * xi**2) / h,
                           3 * xi**2 - 2 * xi])
            G[i, i] += w * h * (e + xi) * h * np.outer(dn, dn)
    F = np.zeros((nd, nd))
    F[nd - 2, nd - 1] = 1.0

    def unstable(P):
        lam = eig(K - P * G + P * F, M, right=False)      # lam = omega^2
        lam = lam[np.isfinite(lam) & (np.abs(lam) > 1.0)]    # elastic roots (the rigid ones are ~0)
        return bool(np.max(np.abs(lam.imag) / np.abs(lam)) > 1e-9)

    lo, hi = 100.0, 120.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return 0.5 * (lo + hi)
