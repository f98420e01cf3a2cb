"""Fixtures shared by several test files (the reference problems themselves are plain factories in
tests/problems.py).

Sharing rules: a vehicle is a frozen dataclass of tuples, so the default vehicle is loaded once per session (a
test that needs another built-in vehicle loads it, in about 1 ms). A model is shared (session scope) only where
several files build the identical model and use it read-only (CoupledModel is frozen; what it caches, its
mass-matrix Function and the linearisation Functions of rocketflex.analysis.linearize, are the same Functions a
fresh model builds). A test that checks a cache, the pickling or freezing of a model, or times a cold build
builds its own model. The shared models come from tests/problems.py's ``shared_model`` (one per process, that
is per xdist worker, and per vehicle and variant, built on first use), so that the files a worker runs build
each default-vehicle model, and its lean-linearisation Function, once (docs/testing.md); with ``shared_models``
the commands a test runs get them too (and a vehicle's model that several of its commands build is built once).

The suite evaluates CasADi Functions in the virtual machine: compiling the full model to C takes minutes
(docs/performance.md); tests/test_compiled.py compares the two backends on a small model.
"""

from __future__ import annotations

import os

import pytest

import rocketflex.eom.model as eom_model
from rocketflex.vehicle.io import load_vehicle

from problems import shared_build, shared_model

# read when a Function is built, so setting it here (before any test runs) covers the whole session
os.environ.setdefault("ROCKETFLEX_BACKEND", "vm")


@pytest.fixture(scope="session")
def default_vehicle():
    """The built-in default vehicle (rocketflex/data/default_vehicle.toml), loaded once per session."""
    return load_vehicle("default")


@pytest.fixture(scope="session")
def vehicle(default_vehicle):
    """The default vehicle under the short name most files use (a file may define its own ``vehicle``)."""
    return default_vehicle


@pytest.fixture(scope="session")
def default_rigid(default_vehicle):
    """The default vehicle's rigid model with the default modal slices and nominal trajectory, read-only
    (tests/test_linearize.py, tests/test_report_truth.py, tests/test_eom.py, tests/test_hold.py,
    tests/test_lean_linearize.py)."""
    return shared_model(default_vehicle, "rigid")


@pytest.fixture(scope="session")
def default_full(default_vehicle):
    """The default vehicle's full (rigid-elastic-slosh) model, every build option at its default, read-only
    (tests/test_lean_linearize.py, tests/test_eigen_labels.py, tests/test_margins.py; the same object as the
    default build of tests/test_docs_commands.py's commands in that worker)."""
    return shared_model(default_vehicle, "rigid-elastic-slosh")


@pytest.fixture(scope="session")
def default_model(default_vehicle):
    """``default_model(variant)``: the default vehicle's model of that variant, every build option at its
    default, read-only (the same objects as ``default_rigid`` and ``default_full``; tests/test_lean_linearize.py
    takes every variant, tests/test_linearize.py the rigid-elastic one, tests/test_margins.py the rigid-slosh
    one)."""
    return lambda variant: shared_model(default_vehicle, variant)


@pytest.fixture
def shared_models(monkeypatch):
    """For the commands, studies and reports a test runs: their default-option model builds (``build_model(vehicle,
    variant)``) return tests/problems.py's ``shared_model`` (the same objects as the fixtures above), any other
    build is a fresh one (``shared_build``). For a module-scoped fixture, the same with ``pytest.MonkeyPatch``
    (tests/test_report.py)."""
    monkeypatch.setattr(eom_model, "build_model", shared_build)
    return shared_build


#: the files that take longest (about 20 s and more in a 2-worker run, docs/testing.md), in the order the workers get
#: them. xdist's loadfile hands out whole files in collection order (pyproject.toml: --no-loadscope-reorder; its
#: default is the most tests first), two to each worker at the start (the 1st and 3rd to one, the 2nd and 4th to the
#: other) and then one to whichever finishes a file. The longest start first so that the short files fill both
#: workers' ends (longest processing time first), and test_report.py goes with test_studies.py to one worker, where
#: the quick report reuses the studies' shared models and flights (rocketflex.studies.nominal_flight's cache).
LONG_FILES = (
    "test_studies.py", "test_eom.py", "test_report.py", "test_residualize.py", "test_imported.py",
    "test_lean_linearize.py", "test_docs_commands.py", "test_one_flutter_routine.py", "test_parallel.py",
    "test_flights.py", "test_linearize.py", "test_margins.py", "test_interrupts.py", "test_sweep_boundaries.py",
    "test_eigen_labels.py", "test_studies_flight.py", "test_requirements.py",
)


def pytest_collection_modifyitems(items):
    """The files of LONG_FILES first, in its order; the others after them in their collection order, and the tests
    of each file in theirs (a stable sort on the file)."""
    rank = {name: i for i, name in enumerate(LONG_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(LONG_FILES)))
