"""Scale (issue 16, "Scale, stated and bounded"): a model that cannot fit in memory is refused before it is built,
from the measured growth (rocketflex.runtime, docs/performance.md "Scale")."""

from __future__ import annotations

import pytest

from rocketflex import runtime
from rocketflex.eom.model import build_model
from rocketflex.errors import AnalysisError
from rocketflex.structure import build
from rocketflex.vehicle.io import load_vehicle


def test_estimate_reproduces_the_measured_points_within_the_margin():
    """bench/scale.py: 120, 141, 210, 346 and 492 MB peaks for 5, 10, 20, 30 and 40 elastic modes (90 MB of them
    before the build); the estimate is within 0.75 and the margin times each."""
    for modes, peak_mb in ((5, 120), (10, 141), (20, 210), (30, 346), (40, 492)):
        est = runtime.model_memory_estimate(modes) / 1e6
        assert peak_mb * 0.75 <= est <= runtime.MEMORY_MARGIN * peak_mb, (modes, est, peak_mb)


def test_model_too_large_for_memory_is_refused_before_the_modes(monkeypatch):
    """100 modes per family (500 in all): about 71 GB by the estimate, refused with one line before any eigen-solve;
    the eigen-solver is stubbed to fail the test if it is reached."""
    v = load_vehicle("default")
    monkeypatch.setattr(runtime, "available_memory", lambda: 16 * 2**30)

    def no_modes(*args, **kwargs):
        raise AssertionError("modes computed before the memory check")

    monkeypatch.setattr(build, "free_free_slices", no_modes)
    with pytest.raises(AnalysisError, match=r"the coupled model with 500 elastic modes needs about 71\.\d GB") as err:
        build_model(v, n_modes={f: 100 for f in ("bend_y", "bend_z", "torsion", "axial", "booster")})
    assert "\n" not in str(err.value) and "more than the 17.2 GB available" in str(err.value)


def test_unknown_available_memory_checks_nothing(monkeypatch):
    monkeypatch.setattr(runtime, "available_memory", lambda: None)
    runtime.require_memory(1e30, "anything")
