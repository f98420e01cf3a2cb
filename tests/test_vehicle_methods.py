"""The vehicle data's own rules (thrust, mass flow, burning, own inertia, end of the analysed flight), the one
clamped interpolant, and the shared modal results of ``rocketflex.structure.build``.

Closed forms and their sources:

* Thrust of a rocket engine at ambient pressure ``p_a``: ``F = F_vac - p_a A_e`` (the pressure-thrust term of
  the thrust equation, Sutton & Biblarz, *Rocket Propulsion Elements*, 9th ed., eq. 2-14 and 3-21);
  sea-level pressure ``p_0 = 101325 Pa`` (U.S. Standard Atmosphere 1976, table 1).
* Mass flow ``mdot = F_vac / (g0 Isp_vac)``: the definition of specific impulse (same book, eq. 2-5),
  ``g0 = 9.80665 m/s^2``.
* Own inertia of the engine about its CG from the one about the gimbal: parallel-axis theorem
  ``J_gimbal = J_cg + m arm^2`` (Meriam & Kraige, *Engineering Mechanics: Dynamics*, appendix B).
* End of the analysed flight: the rule of ``Vehicle.t_final`` (``docs/vehicle-format.md``, *flight*).
"""

from __future__ import annotations

import dataclasses as dc

import casadi as ca
import numpy as np
import pytest

from rocketflex.casadi_tools import time_interpolant
from rocketflex.interp import interp_rows
from rocketflex.structure import freefree
from rocketflex.structure.build import (
    beam_model,
    clear_modal_cache,
    modal_cache_info,
    modes_at,
    slice_times,
    tracked_slices,
)
from rocketflex.vehicle.io import load_vehicle
from rocketflex.vehicle.mass import MassModel, PropellantTimeline
from rocketflex.vehicle.schema import DEFAULT_T_FINAL, Engine

G0 = 9.80665     # standard gravity [m/s^2] (ISO 80000-3), written out here on purpose
P0 = 101325.0    # sea-level pressure [Pa] (US76)


def engine(**kw) -> Engine:
    base = dict(name="e", station=20.0, thrust_vac=1.2e6, isp_vac=310.0, exit_area=0.8, mass=900.0,
                mixture_ratio=2.5, inertia_gimbal=1500.0, arm=1.1, ignition_time=2.0, cutoff_time=80.0)
    base.update(kw)
    return Engine(**base)


# ------------------------------------------------------------------------------------------------ engine
def test_thrust_at_sea_level_and_in_vacuum():
    e = engine()
    assert e.thrust(0.0) == 1.2e6
    assert e.thrust(P0) == pytest.approx(1.2e6 - P0 * 0.8, rel=1e-15)          # 1 118 940 N
    p = np.array([0.0, 5.0e4, P0])
    assert np.allclose(e.thrust(p), 1.2e6 - 0.8 * p, rtol=1e-15, atol=0)
    # the same expression on CasADi symbols (the equations of motion): evaluates to the closed form
    ps = ca.SX.sym("p")
    f = ca.Function("thrust", [ps], [e.thrust(ps)])
    assert float(f(P0)) == pytest.approx(1.2e6 - P0 * 0.8, rel=1e-15)
    # the model's sea-level pressure is the standard one the closed form uses
    from rocketflex.aero.atmosphere import us76
    assert float(us76(0.0).pressure) == pytest.approx(P0, rel=1e-9)


def test_mass_flow_is_vacuum_thrust_over_g0_isp_and_drains_the_tank():
    e = engine()
    assert e.mass_flow == pytest.approx(1.2e6 / (G0 * 310.0), rel=1e-15)      # 394.73 kg/s
    # the draining uses it: the one-tank rigid vehicle loses mdot * burn time (single-role feed: all of it)
    v = load_vehicle("rigid-with-engine")
    (eng,), (tank,) = v.engines, v.tanks
    tl = PropellantTimeline(v)
    assert tank.initial_mass - tl.tank_masses(5.0)[0] == pytest.approx(eng.thrust_vac / (G0 * eng.isp_vac) * 5.0,
                                                                      rel=1e-12)


def test_burning_is_from_ignition_until_cutoff():
    e = engine()
    assert not e.burning(1.999) and e.burning(2.0) and e.burning(79.999) and not e.burning(80.0)
    assert isinstance(e.burning(10.0), bool)
    assert list(e.burning(np.array([0.0, 2.0, 50.0, 80.0, 90.0]))) == [False, True, True, False, False]
    v = load_vehicle()
    t = 130.0       # boosters out (cutoff 127 s), the core burns on (to 145 s)
    assert {x.name for x in v.burning_engines(t)} == {x.name for x in v.engines if x.cutoff_time > t}
    assert 0 < len(v.burning_engines(t)) < len(v.engines)


def test_engine_inertia_about_its_cg_is_the_parallel_axis_rule():
    e = engine()
    assert e.inertia_cg == pytest.approx(1500.0 - 900.0 * 1.1**2, rel=1e-15)      # 411 kg m^2
    # an inertia_gimbal given as m arm^2 up to rounding (accepted by the check) is a point mass, not negative
    assert engine(inertia_gimbal=900.0 * 1.1**2 * (1 - 1e-12)).inertia_cg == 0.0
    # the mass model and the beam model take the engine's own inertia from it
    v = load_vehicle("rigid-with-engine")
    (eng,) = v.engines
    part = next(p for p in MassModel(v).at(0.0).parts if p.kind == "engine")
    assert part.inertia == (0.0, 3000.0 - 2000.0 * 1.0**2, 3000.0 - 2000.0 * 1.0**2)
    pm = next(p for p in beam_model(v, 0.0).point_masses if p.mass_lateral == eng.mass)
    assert pm.inertia_lateral == 1000.0


# ------------------------------------------------------------------------------------------------ vehicle
def test_end_of_the_analysed_flight_rule():
    d = load_vehicle()                                    # boosters cut off at 127 s, the core at 145 s
    v = dc.replace(d, flight=dc.replace(d.flight, t_final=None))
    assert v.burn_end == max(e.cutoff_time for e in v.engines) == 145.0 == v.t_final
    assert v.gimballed_burn_end == max(e.cutoff_time for e in v.engines if e.gimballed) == 145.0
    boosters_only = dc.replace(v, engines=tuple(dc.replace(e, gimballed=False) for e in v.engines))
    assert boosters_only.gimballed_burn_end is None
    given = dc.replace(v, flight=dc.replace(v.flight, t_final=60.0))
    assert given.t_final == 60.0 and given.burn_end == 145.0
    bare = load_vehicle("beam-with-tank")                 # no engines
    assert bare.burn_end is None and bare.gimballed_burn_end is None and bare.t_final == 10.0
    assert dc.replace(bare, flight=dc.replace(bare.flight, t_final=None)).t_final == DEFAULT_T_FINAL
    # the analyses use it: the default slices end there
    assert slice_times(v)[-1] == v.t_final
    assert slice_times(given)[-1] == 60.0


# ------------------------------------------------------------------------------------------------ interpolant
def test_interp_rows_is_columnwise_np_interp_clamped():
    xp = np.array([0.0, 1.0, 3.0])
    table = np.array([[0.0, 10.0], [2.0, 10.0], [6.0, -2.0]])
    assert np.allclose(interp_rows(2.0, xp, table), [4.0, 4.0], rtol=0, atol=1e-15)
    assert np.array_equal(interp_rows(-5.0, xp, table), table[0])                 # held, not extrapolated
    assert np.array_equal(interp_rows(9.0, xp, table), table[-1])
    x = np.array([[-1.0, 0.5], [2.5, 7.0]])
    out = interp_rows(x, xp, table)
    assert out.shape == (2, 2, 2)
    for j in range(2):
        assert np.array_equal(out[..., j], np.interp(x, xp, table[:, j]))
    assert interp_rows(0.5, xp, np.zeros((3, 0))).shape == (0,)
    assert interp_rows(0.5, xp, table[:, 0]).shape == ()
    with pytest.raises(ValueError, match="3 abscissae"):
        interp_rows(0.5, xp, table[:2])


def test_casadi_interpolant_clamps_like_the_numeric_one():
    xp = np.array([0.0, 1.0, 3.0])
    table = np.array([[0.0, 10.0], [2.0, 10.0], [6.0, -2.0]])
    f = time_interpolant("f", xp, table)
    g = time_interpolant("g", xp, table[:, 0])                           # a scalar schedule
    t = ca.MX.sym("t")                                                  # also on MX (the optimal command)
    h = ca.Function("h", [t], [time_interpolant("h", xp, table[:, 1])(t)])
    for x in (-4.0, 0.0, 0.5, 2.0, 3.0, 8.0):
        assert np.allclose(np.asarray(f(x)).ravel(), interp_rows(x, xp, table), rtol=0, atol=1e-14)
        assert float(g(x)) == pytest.approx(float(interp_rows(x, xp, table[:, 0])), abs=1e-14)
        assert float(h(x)) == pytest.approx(float(interp_rows(x, xp, table[:, 1])), abs=1e-14)


# ------------------------------------------------------------------------------------------------ modal cache
COUNTS = {"bend_y": 2, "bend_z": 1}


def test_modes_at_solves_once_and_shares_a_read_only_basis():
    v = load_vehicle("beam-with-tank")
    clear_modal_cache()
    n0 = freefree.solve_count()
    a = modes_at(v, 4.0, COUNTS, slosh=False, axial_accel=3.0)
    assert freefree.solve_count() == n0 + 1
    b = modes_at(load_vehicle("beam-with-tank"), 4.0, dict(COUNTS), slosh=False,
                 mass_model=MassModel(v), axial_accel=3.0)           # an equal vehicle and its own mass model
    assert b is a and freefree.solve_count() == n0 + 1
    assert modal_cache_info()["modes_at"] == {"hits": 1, "misses": 1, "entries": 1}
    assert not a.shapes.flags.writeable and not a.nodes.flags.writeable
    # any other input is another basis: slosh flag, time, counts, acceleration, a changed vehicle
    for other in (dict(t=4.0, slosh=True, axial_accel=3.0), dict(t=5.0, slosh=False, axial_accel=3.0),
                  dict(t=4.0, slosh=False, axial_accel=0.0)):
        assert modes_at(v, other["t"], COUNTS, slosh=other["slosh"], axial_accel=other["axial_accel"]) is not a
    assert modes_at(v, 4.0, {"bend_y": 2}, slosh=False, axial_accel=3.0) is not a
    heavier = dc.replace(v, tanks=(dc.replace(v.tanks[0], fill=0.9),))
    c = modes_at(heavier, 4.0, COUNTS, slosh=False, axial_accel=3.0)
    assert c.omegas[0] < a.omegas[0]
    assert freefree.solve_count() == n0 + 6
    # a recomputation from scratch gives the identical numbers
    clear_modal_cache()
    fresh = modes_at(v, 4.0, COUNTS, slosh=False, axial_accel=3.0)
    assert fresh is not a and np.array_equal(fresh.shapes, a.shapes) and np.array_equal(fresh.omegas, a.omegas)


def test_tracked_slices_are_shared_for_the_same_acceleration_values():
    v = load_vehicle("beam-with-tank")
    clear_modal_cache()
    times = [0.0, 5.0, 10.0]
    n0 = freefree.solve_count()
    s1, b1, t1 = tracked_slices(v, times, COUNTS, True, None, lambda t: 2.0 + 0.1 * t)
    solves = freefree.solve_count() - n0
    assert solves >= len(times)
    s2, b2, t2 = tracked_slices(v, times, COUNTS, True, MassModel(v), lambda t: 2.0 + t / 10.0)
    assert freefree.solve_count() - n0 == solves                     # same values at every probed time: shared
    assert s2 is s1 and all(x is y for x, y in zip(b1 + t1, b2 + t2, strict=True)) and b2 is not b1
    # another acceleration history is another result (the slosh model follows it)
    s3, _, t3 = tracked_slices(v, times, COUNTS, True, None, lambda t: 4.0)
    assert s3 is not s1 and freefree.solve_count() - n0 == 2 * solves
    assert [tk[0].axial_accel for tk in t3] == [4.0] * len(s3.times)
    # a mass model of another kind is computed and not kept
    class Heavier(MassModel):
        pass
    tracked_slices(v, times, COUNTS, True, Heavier(v), lambda t: 2.0 + 0.1 * t)
    assert freefree.solve_count() - n0 == 3 * solves
    assert modal_cache_info()["tracked_slices"]["entries"] == 2
    assert not s1.times.flags.writeable and not b1[0].nodes.flags.writeable
    assert not t1[0][0].model.frequencies.flags.writeable


def test_no_modes_requested_is_the_empty_basis_without_a_solve():
    v = load_vehicle()
    beam = beam_model(v, 30.0)
    zero = {k: 0 for k in ("bend_y", "bend_z", "torsion", "axial", "booster")}
    solved = freefree.free_free_modes(beam, zero, damping=v.damping.as_dict())
    clear_modal_cache()
    n0 = freefree.solve_count()
    empty = modes_at(v, 30.0, zero)
    assert freefree.solve_count() == n0
    assert empty.n_modes == solved.n_modes == 0
    for name in ("nodes", "shapes", "booster_shapes", "booster_stations"):
        assert np.array_equal(getattr(empty, name), getattr(solved, name)), name
    assert (empty.s_ref, empty.booster_names) == (solved.s_ref, solved.booster_names)


def test_a_shared_result_issues_its_warnings_again():
    v = dc.replace(load_vehicle("uniform-beam"), beam_elements=4)      # 4 elements: 4 axial modes at most
    clear_modal_cache()
    n0 = freefree.solve_count()
    for _ in range(2):
        with pytest.warns(RuntimeWarning, match="only 4 of 6 requested 'axial' modes"):
            basis = modes_at(v, 0.0, {"axial": 6})
    assert freefree.solve_count() == n0 + 1 and len(basis.family("axial")) == 4
