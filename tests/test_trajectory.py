"""Nominal point-mass ascent (``rocketflex.guidance.trajectory.nominal_trajectory``).

Closed forms and their sources:

* Ideal rocket equation (Tsiolkovsky): with no gravity and no drag, thrust along the velocity and a
  constant exhaust velocity ``c = F/mdot = g0 Isp`` on an interval, ``v(t) - v(t_a) = c ln(m(t_a)/m(t))``
  (Sutton & Biblarz, *Rocket Propulsion Elements*, 9th ed., ch. 4). With several engines of different
  Isp the flows are constant between ignitions and cutoffs, so the formula applies piecewise with
  ``c = sum F / sum mdot`` of the burning engines.
* Mass flow ``mdot = F_vac / (g0 Isp_vac)`` (ibid., ch. 2); thrust ``F = F_vac - p_amb A_exit`` (ibid., ch. 3).
* Axial (specific) force along the body axis ``a_x = (T - q S C_A(M)) / m`` with ``q = rho V^2 / 2``:
  module docstring of ``rocketflex.guidance.trajectory``; ambient state from the U.S. Standard Atmosphere 1976
  (``rocketflex.aero.atmosphere.us76``, tested against its tables in ``tests/test_atmosphere.py``).
* Pitch program: vertical rise, linear kick, then ``d theta/dt = (gamma - theta)/tau``, ``tau = 3 s``
  (zero-angle-of-attack gravity turn): module docstring of ``rocketflex.guidance.trajectory``.

Masses are recomputed here from the vehicle data (lift-off mass = sum of every item and initial load;
engines drain ``mdot`` while ``ignition <= t < cutoff``), not taken from ``MassModel``.

Tolerances: rel 1e-12 on mass, thrust and axial acceleration compare sums over <= 8 engines and tanks computed
in another order: <= 7 u = 7.8e-16 plus a quotient (measured <= 8.1e-16); the rocket equation (rtol 1e-6) and
the finite-difference rates (atol 2e-4, 2e-3) rest on the integrator's and the 0.5 s grid's errors (see the
comments at the assertions and docs/testing.md).
"""

from __future__ import annotations

import dataclasses as dc
import math
from pathlib import Path

import numpy as np
import pytest

from rocketflex.aero.atmosphere import us76
from rocketflex.aero.tables import AxialForceTable
from rocketflex.guidance.trajectory import RELAX_TIME, nominal_trajectory

G0 = 9.80665


def mdot(e) -> float:
    return e.thrust_vac / (G0 * e.isp_vac)


def burning(v, t: float):
    return [e for e in v.engines if e.ignition_time <= t < e.cutoff_time]


def liftoff_mass(v) -> float:
    m = sum(s.mass_per_length * s.length for s in v.segments) + sum(p.mass for p in v.point_masses)
    m += sum(b.dry_mass for b in v.boosters) + sum(e.mass for e in v.engines)
    for tk in v.tanks:
        eq = tk.length - (2 * tk.dome_height / 3 if tk.shape == "domed" else 0.0)
        m += tk.fill * tk.density * math.pi * tk.radius**2 * eq
    return m


def mass_at(v, t) -> np.ndarray:
    """Exact mass timeline from the data (no tank runs dry on these vehicles: the draining is linear)."""
    t = np.asarray(t, dtype=float)
    used = sum(mdot(e) * np.clip(t - e.ignition_time, 0.0, e.cutoff_time - e.ignition_time) for e in v.engines)
    return liftoff_mass(v) - used


def rocket_equation_speed(v, times: np.ndarray) -> np.ndarray:
    """Piecewise Tsiolkovsky speed from rest: c ln(m_a / m(t)) on each interval of constant burning set."""
    events = sorted({0.0, float(times[-1])} | {e.ignition_time for e in v.engines} | {e.cutoff_time for e in v.engines})
    events = [x for x in events if x <= times[-1]]
    out = np.zeros_like(times)
    v_a = 0.0
    for a, b in zip(events[:-1], events[1:], strict=True):
        eng = burning(v, 0.5 * (a + b))
        q = sum(mdot(e) for e in eng)
        c = sum(e.thrust_vac for e in eng) / q if q > 0 else 0.0
        sel = (times > a) & (times <= b)
        out[sel] = v_a + c * np.log(mass_at(v, a) / mass_at(v, times[sel]))
        v_a = v_a + c * math.log(mass_at(v, a) / mass_at(v, b))
    return out


def vacuum(v, **pitch):
    pp = dc.replace(v.flight.pitch_program, **pitch)
    return dc.replace(v, flight=dc.replace(v.flight, gravity=False, atmosphere=False, pitch_program=pp))


# `vehicle` (the default vehicle) and the other shared fixtures: tests/conftest.py


@pytest.fixture(scope="module")
def traj(vehicle):
    return nominal_trajectory(vehicle)


# ---------------------------------------------------------------------------------------------- phases
def test_vertical_rise_then_kick_then_gravity_turn(vehicle, traj):
    prog = vehicle.flight.pitch_program
    tv, tk = prog.vertical_time, prog.vertical_time + prog.kick_duration        # 10 s, 22 s
    t = traj.times
    rise = t <= tv
    # vertical rise: no attitude, no downrange motion, climbing
    assert np.all(traj.pitch[rise] == 0.0), f"pitch during the vertical rise: {np.abs(traj.pitch[rise]).max()}"
    assert np.all(traj.downrange[rise] == 0.0) and np.all(traj.velocity[rise, 1] == 0.0)
    assert np.all(np.diff(traj.altitude[rise]) > 0)
    # kick: linear in time to kick_angle_deg at the kick end
    kick = (t >= tv) & (t <= tk)
    expected = math.radians(prog.kick_angle_deg) * (t[kick] - tv) / prog.kick_duration
    np.testing.assert_allclose(traj.pitch[kick], expected, rtol=0, atol=1e-9)
    # gravity turn: the attitude relaxes onto the flight path, which gravity bends monotonically
    after = t >= tk
    dtheta = np.gradient(traj.pitch, t)
    relax = (traj.flight_path - traj.pitch) / RELAX_TIME
    inner = after & (t > tk + 1) & (t < t[-1] - 1)
    # derived: np.gradient on the 0.5 s output grid is off by dt^2/6 |theta'''| <= 6.3e-5 rad/s (|theta'''| <= 1.5e-3;
    # measured 6.1e-5): 2e-4 is 3.2x that bound, while the relaxation rate itself reaches 1e-2 rad/s
    np.testing.assert_allclose(dtheta[inner], relax[inner], rtol=0, atol=2e-4)
    assert np.all(np.diff(traj.flight_path[after]) > 0)
    alpha = np.degrees(traj.pitch - traj.flight_path)
    assert np.abs(alpha[t >= tk + 10]).max() < 2.5                  # small angle of attack in the turn
    assert 55.0 < math.degrees(traj.flight_path[-1]) < 70.0


def test_vertical_rise_obeys_newton(vehicle, traj):
    """dV/dt = a_x - g while the vehicle climbs vertically (no normal force at zero angle of attack)."""
    t = traj.times
    sel = (t >= 1.0) & (t <= 9.5)
    dvdt = np.gradient(traj.speed, t)
    np.testing.assert_allclose(dvdt[sel], traj.axial_accel[sel] - G0, rtol=0, atol=2e-3)


def test_max_dynamic_pressure_between_30_and_80_s(traj):
    assert 30.0 <= traj.time_of_max_q <= 80.0
    assert 2.0e4 < traj.dynamic_pressure.max() < 8.0e4          # a typical max-q of 20-80 kPa
    assert traj.time_of_max_q == pytest.approx(63.5, abs=3.0)


# ---------------------------------------------------------------------------------------------- forces
def test_axial_acceleration_is_thrust_minus_drag_over_mass(vehicle, traj):
    ca = AxialForceTable(np.array(vehicle.aero.axial_mach), np.array(vehicle.aero.axial_ca))
    s_ref = vehicle.aero.reference_area
    for k in range(0, len(traj.times), 7):
        t, h, speed = float(traj.times[k]), float(traj.altitude[k]), float(traj.speed[k])
        atm = us76(h)
        thrust = sum(e.thrust_vac - float(atm.pressure) * e.exit_area for e in burning(vehicle, t))
        q = 0.5 * float(atm.density) * speed**2
        drag = q * s_ref * float(ca.evaluate(speed / float(atm.speed_of_sound)))
        m = float(mass_at(vehicle, t))
        assert traj.mass[k] == pytest.approx(m, rel=1e-12)
        assert traj.thrust[k] == pytest.approx(thrust, rel=1e-12, abs=1e-6)
        assert traj.dynamic_pressure[k] == pytest.approx(q, rel=1e-9, abs=1e-9)
        assert traj.axial_accel[k] == pytest.approx((thrust - drag) / m, rel=1e-9, abs=1e-9)


# ---------------------------------------------------------------------------------------------- rocket equation
@pytest.mark.parametrize("case", ["gravity-turn-no-kick", "table-constant-30deg", "mixed-isp"])
def test_speed_in_vacuum_without_gravity_is_the_rocket_equation(vehicle, case):
    if case == "gravity-turn-no-kick":
        v = vacuum(vehicle, kick_angle_deg=0.0)
    elif case == "table-constant-30deg":
        v = vacuum(vehicle, kind="table", time=(0.0, 145.0), pitch_deg=(30.0, 30.0))
    else:  # boosters at a higher Isp: the exhaust velocity changes at the booster cutoff (127 s)
        v = vacuum(vehicle, kick_angle_deg=0.0)
        v = dc.replace(v, engines=tuple(dc.replace(e, isp_vac=330.0) if e.body != "core" else e
                                        for e in v.engines))
    tr = nominal_trajectory(v)
    ref = rocket_equation_speed(v, tr.times)
    assert ref[-1] > 3000.0
    np.testing.assert_allclose(tr.speed, ref, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(tr.mass, mass_at(v, tr.times), rtol=1e-12)
    # no atmosphere: a_x = sum T_vac / m
    ax = [sum(e.thrust_vac for e in burning(v, t)) / mass_at(v, t) for t in tr.times]
    np.testing.assert_allclose(tr.axial_accel, ax, rtol=1e-12)
    if case == "table-constant-30deg":          # the velocity keeps the attitude's direction
        np.testing.assert_allclose(tr.flight_path[1:], math.radians(30.0), atol=1e-9)


# ---------------------------------------------------------------------------------------------- pad and ground
def test_vehicle_is_held_on_the_pad_until_thrust_exceeds_weight(vehicle):
    """Core engines igniting at 5 s: the boosters alone (4 x 709 kN) cannot lift 418 t, so it waits on the pad."""
    prog = dc.replace(vehicle.flight.pitch_program, vertical_time=15.0)
    v = dc.replace(vehicle, engines=tuple(dc.replace(e, ignition_time=5.0) if e.body == "core" else e
                                          for e in vehicle.engines),
                   flight=dc.replace(vehicle.flight, pitch_program=prog))
    tr = nominal_trajectory(v)
    held = tr.times <= 5.0
    assert np.all(tr.altitude[held] == 0.0) and np.all(tr.speed[held] == 0.0)
    assert np.all(np.diff(tr.altitude[tr.times >= 5.0]) > 0)             # lifts off at ignition, then climbs
    # after lift-off the vertical rise obeys dV/dt = a_x - g
    sel = (tr.times >= 6.0) & (tr.times <= 14.5)
    np.testing.assert_allclose(np.gradient(tr.speed, tr.times)[sel], tr.axial_accel[sel] - G0, atol=2e-3)


def test_ascent_that_falls_back_is_a_one_line_analysis_error(vehicle):
    """Core ignition at 10 s with the kick still at 10-22 s: the turn is flown too slowly and dives into the ground."""
    from rocketflex.errors import AnalysisError

    v = dc.replace(vehicle, engines=tuple(dc.replace(e, ignition_time=10.0) if e.body == "core" else e
                                          for e in vehicle.engines))
    with pytest.raises(AnalysisError, match="falls back below the launch pad") as err:
        nominal_trajectory(v)
    assert "\n" not in str(err.value)


def test_coast_past_ground_impact_stops_with_a_clear_error_and_never_hangs(tmp_path):
    """Issue 16, item 5: the vehicle-format example with t_final = 360 s coasts down after its 175 s cutoff and
    reaches the ground at 344 s. Its velocity passes the downward vertical on the way (vy changes sign with
    vx < 0), where atan2 jumps by 2 pi: unwrapped, the attitude law chattered and the solver never returned."""
    import re
    import time

    from rocketflex.errors import AnalysisError
    from rocketflex.vehicle.io import load_vehicle

    doc = (Path(__file__).resolve().parents[1] / "docs" / "vehicle-format.md").read_text()
    block = re.findall(r"^```toml\n(.*?)^```", doc, flags=re.MULTILINE | re.DOTALL)[0]
    path = tmp_path / "v.toml"
    path.write_text(block.replace("t_final = 175.0", "t_final = 2000.0"))
    v = load_vehicle(path)
    start = time.perf_counter()
    with pytest.raises(AnalysisError, match=r"reaches the ground at t = 344\.\d s, after its last engine cutoff "
                                            r"at 175 s: t_final = 2000 s is past ground impact") as err:
        nominal_trajectory(v)
    assert "\n" not in str(err.value)
    assert time.perf_counter() - start < 30.0          # 1.2 s measured; before the fix it never returned
    # up to just before impact the coast is tabulated, through the vertical passage of the velocity
    tr = nominal_trajectory(v, t_final=340.0)
    assert tr.altitude[-1] > 1.0e4 and tr.velocity[-1, 0] < 0


def test_stalled_integration_is_an_error_not_a_hang(vehicle, monkeypatch):
    """The evaluation budget bounds any integration that stalls (here: a budget below what the ascent needs)."""
    from rocketflex.errors import AnalysisError
    from rocketflex.guidance import trajectory

    monkeypatch.setattr(trajectory, "MIN_EVALUATIONS", 10)
    monkeypatch.setattr(trajectory, "EVALUATIONS_PER_SECOND", 1)
    with pytest.raises(AnalysisError, match="stalled at t = "):
        nominal_trajectory(vehicle)


def test_vehicle_that_never_lifts_off_is_an_error(vehicle):
    """Issue 16, item 4, for a vehicle built in Python (a file is refused at load): a third of the thrust stays on
    the pad, which the nominal ascent used to return as a flight at altitude 0."""
    from rocketflex.errors import AnalysisError

    weak = dc.replace(vehicle, engines=tuple(dc.replace(e, thrust_vac=e.thrust_vac / 3) for e in vehicle.engines))
    with pytest.raises(AnalysisError, match="never leaves the launch pad"):
        nominal_trajectory(weak, t_final=20.0)
