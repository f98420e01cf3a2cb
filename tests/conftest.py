"""Fixtures shared by several test files (the reference problems themselves are plain factories in
tests/problems.py).

Sharing rules: a vehicle is a frozen dataclass of tuples, so the default vehicle is loaded once per session (a
test that needs another built-in vehicle loads it, in about 1 ms). A model is shared (session scope) only where
several files build the identical model and use it read-only (CoupledModel is frozen; what it caches, its
mass-matrix Function and the linearisation Functions of rocketflex.analysis.linearize, are the same Functions a
fresh model builds). A test that checks a cache, the pickling or freezing of a model, or times a cold build
builds its own model.

The suite evaluates CasADi Functions in the virtual machine: compiling the full model to C takes minutes
(docs/performance.md); tests/test_compiled.py compares the two backends on a small model.
"""

from __future__ import annotations

import os

import pytest

from rocketflex.eom.model import build_model
from rocketflex.vehicle.io import load_vehicle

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
    (tests/test_linearize.py, tests/test_report_truth.py, tests/test_eom.py)."""
    return build_model(default_vehicle, "rigid")
