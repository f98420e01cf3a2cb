"""Fixtures shared by several test files (the reference problems themselves are plain factories in
tests/problems.py).

Sharing rules: a vehicle is a frozen dataclass of tuples, so the default vehicle is loaded once per session (a
test that needs another built-in vehicle loads it, in about 1 ms). A model is shared (session scope) only where
several files build the identical model and use it read-only (CoupledModel is frozen; what it caches, its
mass-matrix Function and the linearisation Functions of rocketflex.analysis.linearize, are the same Functions a
fresh model builds). A test that checks a cache, the pickling or freezing of a model, or times a cold build
builds its own model. The shared models come from tests/problems.py's ``shared_model`` (one per process, that
is per xdist worker, and per vehicle and variant, built on first use), so that the files a worker runs build
each default-vehicle model, and its lean-linearisation Function, once (docs/testing.md).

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


#: seconds per file on the 2-core CI machine (one worker each; docs/testing.md), for the files that take more than
#: about 20 s: xdist's loadfile hands out whole files in collection order (pyproject.toml: --no-loadscope-reorder),
#: and the longest starting first lets the short files fill the two workers' ends (longest processing time first)
FILE_SECONDS = {
    "test_studies.py": 153, "test_eom.py": 146, "test_residualize.py": 125, "test_report.py": 95,
    "test_imported.py": 81, "test_linearize.py": 75, "test_docs_commands.py": 71, "test_lean_linearize.py": 65,
    "test_one_flutter_routine.py": 62, "test_parallel.py": 57, "test_flights.py": 42, "test_margins.py": 38,
    "test_sweep_boundaries.py": 35, "test_eigen_labels.py": 32, "test_interrupts.py": 29,
    "test_margins_out.py": 29, "test_studies_flight.py": 23, "test_figures.py": 21,
}


def pytest_collection_modifyitems(items):
    """The files of FILE_SECONDS first, the longest first; the others after them in their collection order, and the
    tests of each file in theirs (a stable sort on the file)."""
    items.sort(key=lambda item: -FILE_SECONDS.get(item.path.name, 0))
