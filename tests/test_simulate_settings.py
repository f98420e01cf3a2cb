"""Integrator settings of rocketflex.analysis.simulate (docs/performance.md): the automatic step cap follows the BDF
order IDAS is limited to (``integrator_options["max_order"]``), and a bad order is a one-line argument error."""

from __future__ import annotations

import pytest

from rocketflex.analysis.simulate import bdf_instability_band, simulate, step_cap
from rocketflex.eom.model import build_model
from rocketflex.errors import ArgumentError

from problems import small_vehicle


@pytest.fixture(scope="module")
def flexible():
    return build_model(small_vehicle(), "rigid-elastic", times=[0.0, 4.0])


def test_step_cap_follows_the_order_limit(flexible):
    """max_order 1 or 2: A-stable, no cap; 3 and 4: the band of that order (for lightly damped modes its lower edge
    lies below BDF5's: BDF3 at zeta 0.5 % is unstable from h omega = 0.28, BDF5 from 0.75, so the cap is smaller);
    default: BDF5's."""
    span = (0.0, 0.3)
    caps = {q: step_cap(flexible, span, order=q) for q in (3, 4, 5)}
    assert bdf_instability_band(0.01, 2) is None and 0 < caps[3] < caps[4] < caps[5]
    for order, expected in ((4, caps[4]), (3, caps[3]), (2, None), (1, None), (None, caps[5]), (5, caps[5])):
        opts = {} if order is None else {"max_order": order}
        r = simulate(flexible, span[1], dt=0.1, integrator_options=opts)
        assert r.ok, r.status
        assert r.info["max_step"] == expected, (order, r.info["max_step"], expected)
        assert r.info["max_order"] == (order or 5)


@pytest.mark.parametrize("order", [0, 6, 2.5, "2", True])
def test_bad_max_order_is_an_argument_error(flexible, order):
    with pytest.raises(ArgumentError, match="max_order"):
        simulate(flexible, 0.2, dt=0.1, integrator_options={"max_order": order})


def test_a_failed_calc_ic_repeats_the_call_without_it(flexible, monkeypatch):
    """IDACalcIC can fail on values that are consistent already (its line search: a dispersed whole-burn flight
    of the default vehicle at 120 s and 127 s, and this small model's calls of 3 intervals, docs/performance.md).
    Such a call is repeated once without it, from x' evaluated at the (consistent) state, instead of being split
    into one call per output interval: 0.9 s in calls of 3 intervals take 3 calls, also when a call is made to
    fail in IDACalcIC, ``info["calc_ic_retries"]`` counts the repeats, and the history is that of the undisturbed
    run to within the integration error: both are compared to an rtol 1e-12 reference and the disturbed run's error
    stays within 3x the undisturbed one's (the two differ only in how the first step of one call starts)."""
    import numpy as np

    from rocketflex.analysis import simulate as sim

    kw = {"dt": 0.1, "chunk": 3, "rtol": 1e-8, "atol": 1e-8}
    plain = simulate(flexible, 0.9, **kw)
    ref = simulate(flexible, 0.9, dt=0.1, chunk=3, rtol=1e-12, atol=1e-12)
    built = sim._Run.integrator
    failed = []

    def failing_once(self, n_steps):
        integ = built(self, n_steps)
        if self.k != 3 or failed:               # the second call (from t = 0.3 s) fails once in IDACalcIC
            return integ

        def call(**_kwargs):
            failed.append(self.grid[self.k])
            raise RuntimeError('.../idas_interface.cpp:620: IDACalcIC returned "IDA_LINESEARCH_FAIL". Consult '
                               'IDAS documentation.')
        return type("Failing", (), {"__call__": lambda _s, **kw_: call(**kw_), "stats": integ.stats})()

    monkeypatch.setattr(sim._Run, "integrator", failing_once)
    again = simulate(flexible, 0.9, **kw)
    assert plain.ok and again.ok and failed == [pytest.approx(0.3)], (again.status, failed)
    assert plain.info["integrator_calls"] == again.info["integrator_calls"] == 3
    assert again.info["calc_ic_retries"] >= 1
    assert np.array_equal(again.times, plain.times)
    scale = np.max(np.abs(ref.states), axis=0) + 1e-300
    err_plain = np.max(np.abs(plain.states - ref.states) / scale)
    err_again = np.max(np.abs(again.states - ref.states) / scale)
    assert err_again <= 3 * err_plain + 1e-12, (err_again, err_plain)
