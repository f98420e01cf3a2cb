"""Optimal pitch manoeuvres (rocketflex.design.optimal) on a planar rigid-slosh model with its first bending mode.

Test vehicle: the built-in ``rigid-with-engine`` (20 m, one gimballed engine, vacuum, no gravity) made flexible
(EI 1e8 N m^2: first pitch bending mode 1.5 Hz), its tank 60 % full with a sloshing spring-mass (0.69 Hz at
the thrust acceleration) and a 10 Hz actuator. Only the first ``bend_y`` mode (pitch plane) is kept.

1. The coupled problem converges from the default start, respects every bound at every node and collocation
   point, and its command replayed through ``simulate`` reproduces the optimiser's states at the nodes.
2. Closed form: the rigid model with a light engine is a double integrator theta'' = b delta; the minimum of
   int delta^2 dt that turns it by dtheta in T at rest is delta = 6 dtheta/(b T^2) (1 - 2 t/T) (a linear
   command, exactly representable by the piecewise-linear program).
3. An impossible request (20 deg in 1 s with an 8 deg gimbal: the bang-bang bound is b lim T^2/4 = 7.7 deg)
   returns success = False with IPOPT's status, and raises one line with ``raise_on_failure``.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest

from rocketflex.design.optimal import pitch_manoeuvre
from rocketflex.eom.model import build_model
from rocketflex.errors import RocketflexError, VehicleError
from rocketflex.vehicle.io import load_vehicle

PLANAR_ONE_MODE = {"bend_y": 1, "bend_z": 0, "torsion": 0, "axial": 0}


def flexible_slosh_vehicle(light_engine: bool = False):
    v = load_vehicle("rigid-with-engine")
    seg = dc.replace(v.segments[0], ei_y=1e8, ei_z=1e8)
    tank = dc.replace(v.tanks[0], fill=0.6, damping_ratio=0.02)
    eng = dc.replace(v.engines[0], actuator=dc.replace(v.engines[0].actuator, frequency_hz=10.0))
    if light_engine:
        eng = dc.replace(eng, mass=1.0, arm=0.0, inertia_gimbal=0.0)
    return dc.replace(v, segments=(seg,), tanks=(tank,), engines=(eng,))


@pytest.fixture(scope="module")
def coupled():
    model = build_model(flexible_slosh_vehicle(), "rigid-elastic-slosh", n_modes=PLANAR_ONE_MODE, times=[0.0, 10.0])
    sol = pitch_manoeuvre(model, np.radians(3.0), 2.5, t0=0.0, x0=model.initial_state(0.0), n_intervals=20,
                          degree=5, slosh_bound=0.0025)
    return model, sol


def test_coupled_manoeuvre_converges_from_default_start(coupled):
    _, sol = coupled
    print(f"\n{sol.message()}; {sol.solve_time_s:.1f} s")
    assert sol.success, sol.message()
    assert sol.return_status == "Solve_Succeeded"
    assert abs(sol.terminal_error[0]) < 1e-8 and abs(sol.terminal_error[1]) < 1e-8
    assert abs(sol.theta[-1] - np.radians(3.0)) < 1e-8


def test_bounds_hold_at_every_node_and_collocation_point(coupled):
    model, sol = coupled
    names = sol.state_names
    x = sol.point_states
    lim = np.radians(8.0)                                   # the actuator's angle limit (rigid-with-engine)
    rate = np.radians(50.0)
    # IPOPT may end outside a bound by its bound_relax_factor (1e-8 relative) plus constr_viol_tol (1e-8 on the
    # scaled slosh constraint): <= 2e-8 relative, so 1e-7 is 5x that (measured: inside, 1.8e-6 below the bound)
    tol = 1e-7
    assert np.max(np.abs(sol.command)) <= lim * (1 + tol)
    assert np.max(np.abs(x[:, names.index("delta.engine.pitch")])) <= lim * (1 + tol)
    assert np.max(np.abs(x[:, names.index("delta_dot.engine.pitch")])) <= rate * (1 + tol)
    slosh = x[:, [i for i, n in enumerate(names) if n.startswith("slosh.")]]
    print(f"\npeak slosh {np.max(np.abs(slosh)) * 1000:.3f} mm (bound 2.5 mm)")
    assert np.max(np.abs(slosh)) <= 0.0025 * (1 + tol)
    assert sol.bound_violation <= tol
    # the slosh bound is active: without it the optimum sloshes more (measured 1.8e-6 below the bound: 55x)
    assert np.max(np.abs(slosh)) > 0.0025 * (1 - 1e-4)


def test_replay_through_simulate_matches_the_optimiser(coupled):
    """simulate (IDAS, rtol 1e-9) with the optimal command against the collocation states at the nodes.

    Tolerance: 0.5 % of each state's excursion over the manoeuvre (attitude, rates, bending, slosh, gimbal angle)
    and 1 % for the gimbal rate. These are the collocation's own discretisation errors at h = 0.125 s, degree 5:
    the least resolved dynamics are the actuator's (zeta wn h = 5.5) transients at each slope change of the
    piecewise-linear command and the bending mode (omega h = 1.2) (measured: 0.35 % of the gimbal-rate
    excursion, 0.2 % for the bending and slosh rates, below 0.1 % for the coordinates; at h = 0.19 s the bending
    rate's error grows to 1.2 %). Measured again on a second stack: 0.35 % (gimbal rate), 0.17 % / 0.18 %
    (bending / slosh rates), 0.09 % (gimbal angle): 2.8x below the tolerances at worst.
    """
    model, sol = coupled
    rep = sol.replay(model)
    assert rep.ok, rep.status
    assert np.allclose(rep.times, sol.times, atol=1e-9)
    worst = {}
    for i, name in enumerate(sol.state_names):
        span = np.ptp(sol.states[:, i])
        if span < 1e-7:                  # out-of-plane states: numerical noise only
            continue
        err = np.max(np.abs(rep.states[:, i] - sol.states[:, i])) / span
        worst[name] = err
        assert err < (0.01 if name.startswith("delta_dot.") else 5e-3), (name, err)
    print("\nreplay error / excursion: " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    # the replayed manoeuvre reaches the target attitude
    q = rep.states[-1, 3:7]
    assert abs(2 * np.arctan2(q[3], q[0]) - np.radians(3.0)) < 1e-3 * np.radians(3.0)


@pytest.fixture(scope="module")
def rigid_light():
    """The rigid model with a light engine (the double integrator's vehicle), shared by the failure tests."""
    return build_model(flexible_slosh_vehicle(light_engine=True), "rigid", times=[0.0, 10.0])


def _rigid_minimum_energy(actuator_hz: float):
    v = flexible_slosh_vehicle(light_engine=True)
    e = v.engines[0]
    v = dc.replace(v, engines=(dc.replace(e, actuator=dc.replace(e.actuator, frequency_hz=actuator_hz)),))
    model = build_model(v, "rigid", times=[0.0, 10.0])
    x0 = model.initial_state(0.0)
    sol = pitch_manoeuvre(model, np.radians(2.0), 4.0, t0=0.0, x0=x0, n_intervals=20, slosh_weight=0.0,
                          moment_weight=0.0, rate_weight=0.0, command_weight=1.0, free_end_commands=True)
    assert sol.success, sol.message()
    i_d = model.layout.sl_delta.start
    eps = 1e-5
    acc = []
    for s in (1.0, -1.0):            # gimbal and command moved together: the actuator stays at rest
        x = x0.copy()
        x[i_d] = s * eps
        u = np.zeros(model.n_u)
        u[0] = s * eps
        acc.append(model.accelerations(0.0, x, u)[5])
    return sol, (acc[0] - acc[1]) / (2 * eps)


def test_rigid_minimum_energy_matches_double_integrator_closed_form():
    """theta'' = b delta: min int delta^2 dt with theta(T) = dtheta, rates zero at both ends gives
    delta(t) = 6 dtheta / (b T^2) (1 - 2 t/T) and int delta^2 dt = 12 dtheta^2 / (b^2 T^3). b is the model's
    d(omega_z dot)/d(delta) from M a = f. The model differs from the double integrator by its actuator (lag
    2 zeta/wn: 22 ms at 10 Hz, 5.6 ms at 40 Hz, against T = 4 s) and sin(delta) ~ delta (1e-6): the optimum
    approaches the closed form as the actuator lag goes to zero, at first order in the lag."""
    dtheta, T, lim = np.radians(2.0), 4.0, np.radians(8.0)
    errors = {}
    for hz in (10.0, 40.0):
        sol, b = _rigid_minimum_energy(hz)
        j_closed = 12 * dtheta**2 / (b**2 * T**3) / (T * lim**2)    # the objective: time average of (delta/lim)^2
        errors[hz] = sol.objective / j_closed - 1
        closed = 6 * dtheta / (b * T**2) * (1 - 2 * (sol.times - sol.t0) / T)
        dev = np.abs(sol.command - closed)[2:-2] / np.max(np.abs(closed))    # two intervals from each end: the
        print(f"\n{hz:g} Hz actuator: b = {b:.4f} 1/s^2, objective {errors[hz]:+.2%} from the closed form, "
              f"interior command within {np.max(dev):.2%} of its peak")                 # lag's boundary layers
        if hz == 40.0:
            assert np.max(dev) < 0.03
    # first order in the lag (deterministic to IPOPT's tol 1e-6): 2.85 % at 10 Hz predicts 0.71 % at 40 Hz
    # (measured 0.80 %, the command's deviation 1.03 %); 1.2 % and 3 % are 1.5x and 2.9x the measured values, and
    # the ratio 3.6 (asked > 2; 4 for an exactly linear dependence) is the trend itself
    assert 0 < errors[40.0] < 0.012
    assert errors[40.0] < errors[10.0] / 2          # first order in the lag: 4x faster actuator, ~3-4x closer


def test_impossible_manoeuvre_reports_failure_without_traceback(rigid_light):
    model = rigid_light
    sol = pitch_manoeuvre(model, np.radians(20.0), 1.0, t0=0.0, x0=model.initial_state(0.0), n_intervals=10,
                          max_iter=150)
    print(f"\n{sol.message()}")
    assert not sol.success
    assert sol.return_status in ("Infeasible_Problem_Detected", "Restoration_Failed", "Maximum_Iterations_Exceeded",
                                 "Search_Direction_Becomes_Too_Small")
    assert sol.iterations > 0 and np.isfinite(sol.constraint_violation) and sol.constraint_violation > 1e-6
    with pytest.raises(RocketflexError) as err:
        pitch_manoeuvre(model, np.radians(20.0), 1.0, t0=0.0, x0=model.initial_state(0.0), n_intervals=10,
                        max_iter=150, raise_on_failure=True)
    assert "\n" not in str(err.value) and sol.return_status in str(err.value)


def test_bad_requests_are_one_line_errors(rigid_light):
    model = rigid_light
    for kwargs in ({"duration": -1.0}, {"n_intervals": 1}, {"duration": float("nan")}):
        args = {"delta_theta": 0.01, "duration": 1.0, **kwargs}
        with pytest.raises(VehicleError):
            pitch_manoeuvre(model, args.pop("delta_theta"), args.pop("duration"), t0=0.0, **args)
    no_gimbal = build_model(load_vehicle("rigid-with-tank"), "rigid", times=[0.0, 10.0])
    with pytest.raises(VehicleError, match="gimballed"):
        pitch_manoeuvre(no_gimbal, 0.01, 1.0, t0=0.0)
