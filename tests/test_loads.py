"""Internal loads by force summation (rocketflex/eom/contributions/loads.py, docs/loads.md) and the loads envelope.

- a rigid uniform beam driven by a gimballed end thrust: the shear, bending moment and axial load along it have
  closed forms given its rigid accelerations (docs/loads.md, "Closed forms");
- the whole vehicle balances: at a station aft of every mass and force the loads vanish;
- on the default vehicle in a quasi-static pull-up at max q, force summation and the mode-displacement loads
  converge to the same bending moment as bending modes are added, force summation with fewer modes;
- the exact Jacobian of the new outputs against central differences.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from scipy.optimize import fsolve

from rocketflex.eom.model import build_model
from rocketflex.vehicle.io import load_vehicle


def _outputs(model, t, x, u=None):
    u = np.zeros(model.n_u) if u is None else u
    a = model.accelerations(t, x, u)
    return dict(zip(model.output_names, np.array(model.outputs(t, x, a, u)).ravel(), strict=True)), a


def _beam_with_end_thrust():
    """rigid-with-engine (a uniform 20 m, 3000 kg/m body) with its engine's gimbal moved to the aft end and its
    tank nearly empty (0.025 kg of a 1e-3 kg/m^3 liquid, 4e-7 of the mass): a uniform beam pushed at its end."""
    v = load_vehicle("rigid-with-engine")
    return dc.replace(v, tanks=(dc.replace(v.tanks[0], density=1e-3),),
                      engines=(dc.replace(v.engines[0], station=20.0, isp_vac=1e7, cutoff_time=2.0),),
                      flight=dc.replace(v.flight, t_final=1.0))


def test_uniform_beam_under_end_thrust_matches_closed_form():
    """Forward of a cut at x_c (body x, nose at x_n), with the rigid lateral acceleration a_y(x) = a_0 + w x
    (a_0 = dv_y/dt + (omega x v)_y, w = d omega_z/dt) and mass per length mu, rotary inertia per length j:
    V_y = -mu int a_y dx, M_z = -mu int (x - x_c) a_y dx - j w (x_n - x_c), N = -mu (x_n - x_c) a_x
    (docs/loads.md). The engine (its gimbal at the aft end) is aft of every cut, the tank's 0.025 kg are left
    out of the closed form: relative error bound 1e-6 (the tank is 4e-7 of the mass; measured 4.2e-7)."""
    v = _beam_with_end_thrust()
    stations = np.linspace(0.0, 19.5, 14)
    model = build_model(v, "rigid", output_stations=stations, times=[0.0])
    L = model.layout
    x = model.initial_state(0.0)
    x[L.states.index("delta.engine.pitch")] = 0.05
    y, a = _outputs(model, 0.0, x)
    a_x, a_0, w = a[L.accelerations.index("acc.v_b.x")], a[L.accelerations.index("acc.v_b.y")], \
        a[L.accelerations.index("acc.omega_b.z")]
    assert abs(w) > 0.1 and abs(a_0) > 1.0                  # the gimbal does load the beam laterally
    mu = v.segments[0].mass_per_length
    seg = v.segments[0]
    j = seg.rotary_inertia_per_length if getattr(seg, "rotary_inertia_per_length", None) is not None else 0.0
    s_ref = model.s_ref
    x_n = s_ref                                               # the nose, station 0
    for k, s in enumerate(stations):
        x_c = s_ref - s
        ln = x_n - x_c
        v_y = -mu * (a_0 * ln + w * (x_n**2 - x_c**2) / 2)
        m_z = -mu * (a_0 * ln**2 / 2 + w * (ln**3 / 3 + x_c * ln**2 / 2)) - j * w * ln
        n_x = -mu * ln * a_x
        scale_v, scale_m = mu * 20 * abs(a_0), mu * 20**2 * abs(a_0)
        assert y[f"load_fs.Vy.{k}"] == pytest.approx(v_y, abs=1e-6 * scale_v)
        assert y[f"load_fs.Mz.{k}"] == pytest.approx(m_z, abs=1e-6 * scale_m)
        assert y[f"load_fs.N.{k}"] == pytest.approx(n_x, abs=1e-6 * mu * 20 * a_x)
        assert abs(y[f"load_fs.Vz.{k}"]) + abs(y[f"load_fs.My.{k}"]) < 1e-6 * scale_m


def test_steady_thrust_axial_load_is_thrust_times_mass_fraction():
    """Ungimballed steady thrust in vacuum: N(s) = -T m_fwd(s) / m_total (compression), docs/loads.md."""
    v = _beam_with_end_thrust()
    stations = np.array([0.0, 5.0, 10.0, 15.0, 19.9])
    model = build_model(v, "rigid", output_stations=stations, times=[0.0])
    y, _ = _outputs(model, 0.0, model.initial_state(0.0))
    m_total = y["mass"]
    thrust = v.engines[0].thrust_vac
    mu = v.segments[0].mass_per_length
    for k, s in enumerate(stations):
        assert y[f"load_fs.N.{k}"] == pytest.approx(-thrust * mu * s / m_total, rel=1e-6, abs=1e-6 * thrust)
        assert abs(y[f"load_fs.Mz.{k}"]) < 1e-9 * thrust


def _pull_up(vehicle, n_bend: int, t: float = 60.0, alpha_deg: float = 4.0):
    """The default vehicle at t (near max q) at alpha in the pitch plane, in quasi-static elastic equilibrium:
    eta solved with eta_dot = eta_ddot = 0 together with the rigid and gimbal accelerations."""
    counts = {"bend_y": n_bend, "bend_z": n_bend, "torsion": 1, "axial": 2, "booster": 0}
    model = build_model(vehicle, "rigid-elastic", n_modes=counts, times=[t])
    L = model.layout
    x = model.initial_state(t)
    iv = [L.states.index("v_b.x"), L.states.index("v_b.y")]
    speed = np.hypot(*x[iv])
    al = np.radians(alpha_deg)
    x[iv] = speed * np.cos(al), -speed * np.sin(al)
    u = np.zeros(model.n_u)
    ie = [i for i, n in enumerate(L.states.names) if n.startswith("eta.")]
    iae = [i for i, n in enumerate(L.accelerations.names) if n.startswith("acc.eta_dot.")]
    other = [i for i in range(model.n_a) if i not in iae]

    def unpack(z):
        xx, a = x.copy(), np.zeros(model.n_a)
        xx[ie], a[other] = z[:len(ie)], z[len(ie):]
        return xx, a

    def residual(z):
        return np.array(model.residual(t, *unpack(z), u)).ravel()

    z = fsolve(residual, np.zeros(len(ie) + len(other)), xtol=1e-12)
    xx, a = unpack(z)
    y = dict(zip(model.output_names, np.array(model.outputs(t, xx, a, u)).ravel(), strict=True))
    k = range(len(model.output_stations))
    return np.array([y[f"load.Mz.{i}"] for i in k]), np.array([y[f"load_fs.Mz.{i}"] for i in k])


@pytest.fixture(scope="module")
def pull_up_loads(default_vehicle):
    return {n: _pull_up(default_vehicle, n) for n in (1, 2, 4, 8, 16)}


def test_both_methods_converge_to_one_bending_moment(pull_up_loads):
    """Reference: force summation with 16 bending modes per plane. Measured (docs/loads.md): force summation is
    within 2.4 % of the peak |M_z| with 1 mode, 0.62 % with 2, 0.25 % with 4, 0.011 % with 8; mode displacement
    85 %, 33 %, 20 %, 7.7 %, and 4.4 % with 16. Asserted: both errors shrink as modes are added (monotone over
    1, 2, 4, 8, 16), force summation is below 1 % from 2 modes on (measured 0.62 %) and below the mode-displacement
    error at every count, and mode displacement with 16 modes lies within 5 % of force summation (measured 4.4 %:
    its slow tail is the curvature of the truncated modes)."""
    ref = pull_up_loads[16][1]
    peak = np.abs(ref).max()
    err_md = {n: np.abs(md - ref).max() / peak for n, (md, _) in pull_up_loads.items()}
    err_fs = {n: np.abs(fs - ref).max() / peak for n, (_, fs) in pull_up_loads.items()}
    counts = sorted(pull_up_loads)
    assert all(err_md[a] > err_md[b] for a, b in zip(counts, counts[1:], strict=False))
    assert all(err_fs[a] > err_fs[b] for a, b in zip(counts[:-1], counts[1:-1], strict=False))
    assert all(err_fs[n] < err_md[n] for n in counts[:-1])
    assert all(err_fs[n] < 0.01 for n in counts if n >= 2)
    assert err_md[16] < 0.05


def test_loads_vanish_aft_of_everything():
    """At the aft end, aft of every mass and force (the gimbal at 19 m, vacuum), the sum is the rigid-body
    balance of the whole vehicle. Forces: zero to round-off (the force terms are exact); moments: zero for the
    rigid vehicle, and for the elastic one a remainder of second order in the elastic coordinates (the products
    eta x eta_ddot that docs/loads.md leaves out): scaling eta, eta_dot, sigma by 1/10 must shrink it by more
    than 30 (first order: 10, second order: 100; measured 108)."""
    v = load_vehicle("rigid-with-engine")
    v = dc.replace(v, segments=tuple(dc.replace(s, ei_y=5e9, ei_z=5e9, gj=5e9, ea=1e11) for s in v.segments))
    thrust = v.engines[0].thrust_vac

    def aft_loads(variant, eps):
        model = build_model(v, variant, output_stations=[v.length], times=[0.0])
        L = model.layout
        x = model.initial_state(0.0)
        x[L.states.index("delta.engine.pitch")] = 0.05
        x[L.states.index("omega_b.z")] = 0.1
        x[L.states.index("omega_b.x")] = 0.05
        rng = np.random.default_rng(1)
        for name in L.states.names:
            if name.startswith(("eta.", "eta_dot.", "slosh.", "slosh_dot.")):
                x[L.states.index(name)] = eps * rng.standard_normal()
        y, _ = _outputs(model, 0.0, x)
        return np.array([y[f"load_fs.{c}.0"] for c in ("Vy", "Vz", "N")]), \
            np.array([y[f"load_fs.{c}.0"] for c in ("Mx", "My", "Mz")])

    f_r, m_r = aft_loads("rigid-slosh", 1e-2)
    assert np.abs(f_r).max() < 1e-9 * thrust and np.abs(m_r).max() < 1e-9 * thrust * v.length
    f_1, m_1 = aft_loads("rigid-elastic-slosh", 1e-3)
    f_2, m_2 = aft_loads("rigid-elastic-slosh", 1e-4)
    assert np.abs(np.concatenate([f_1, f_2])).max() < 1e-9 * thrust
    assert np.abs(m_1).max() > 30 * np.abs(m_2).max()


def test_force_summation_jacobian_matches_finite_differences():
    """d load_fs / d(x, a) exactly (CasADi) against central differences (step 1e-6 relative): agreement within 1e-5
    of each row's largest entry (measured 1.9e-7, the round-off of differencing loads of order 1e6 N with a small
    step; a wrong derivative term would be of order 1)."""
    import casadi as ca

    v = load_vehicle("rigid-with-engine")
    v = dc.replace(v, segments=tuple(dc.replace(s, ei_y=5e9, ei_z=5e9, gj=5e9, ea=1e11) for s in v.segments))
    model = build_model(v, "rigid-elastic-slosh", output_stations=[3.0, 10.0, 17.0], times=[0.0])
    idx = [i for i, n in enumerate(model.output_names) if n.startswith("load_fs.")]
    f = model.output_subset(idx)
    x0 = model.initial_state(0.0)
    rng = np.random.default_rng(2)
    x0 = x0 + 1e-2 * rng.standard_normal(len(x0)) * (np.abs(x0) < 1e3)
    u0 = np.zeros(model.n_u)
    a0 = model.accelerations(0.0, x0, u0)
    p0 = model.parameters_at(0.0)
    xs, as_ = ca.MX.sym("x", len(x0)), ca.MX.sym("a", len(a0))
    yv = f(0.0, xs, as_, u0, p0)
    jac = ca.Function("j", [xs, as_], [ca.jacobian(yv, ca.vertcat(xs, as_))])
    J = np.array(jac(x0, a0))
    z0 = np.concatenate([x0, a0])
    h = 1e-6
    fd = np.zeros_like(J)
    for i in range(len(z0)):
        zp, zm = z0.copy(), z0.copy()
        step = h * max(1.0, abs(z0[i]))
        zp[i] += step
        zm[i] -= step
        yp = np.array(f(0.0, zp[:len(x0)], zp[len(x0):], u0, p0)).ravel()
        ym = np.array(f(0.0, zm[:len(x0)], zm[len(x0):], u0, p0)).ravel()
        fd[:, i] = (yp - ym) / (2 * step)
    scale = np.abs(J).max(axis=1, keepdims=True) + 1.0
    assert np.abs(J - fd).max() / scale.max() < 1e-5
    assert np.all(np.abs(J - fd) <= 1e-5 * scale)


def _synthetic_flight():
    """A SimulationResult with known load histories at 3 stations: M_y, M_z, V_y, V_z, N as given functions
    of time, so that the envelope's maxima and their times are known exactly."""
    from rocketflex.analysis.simulate import SimulationResult

    t = np.linspace(0.0, 10.0, 101)
    names, cols = [], []
    for k in range(3):
        amp = 1e5 * (k + 1)
        for comp, val in (("Mx", 0 * t), ("My", amp * np.sin(t)), ("Mz", amp * np.cos(t)),
                          ("Vy", 1e3 * (k + 1) * np.exp(-(t - 2 * k - 3) ** 2)), ("Vz", 0 * t),
                          ("N", -1e6 * (k + 1) * t / 10 + 1e4)):
            names.append(f"load_fs.{comp}.{k}")
            cols.append(val)
        names += [f"load.My.{k}", f"load.Mz.{k}"]
        cols += [0.5 * amp * np.sin(t), 0 * t]
    names += ["dynamic_pressure", "alpha_total", "q_alpha", "airspeed"]
    cols += [3e4 * np.exp(-(t - 6) ** 2), 0.05 + 0 * t, 0 * t, np.where(t < 1.0, 0.0, 300.0)]
    y = np.stack(cols, axis=1)
    z = np.zeros((len(t), 0))
    return SimulationResult(t, z, z, z, y, (), (), (), tuple(names), tuple("" for _ in names), variant="synthetic")


def test_envelope_holds_each_maximum_and_its_time(tmp_path):
    """Resultant |M| = hypot(M_y, M_z) is amp at every time (first sample wins), |V| peaks at t = 2k + 3,
    compression 1e6 (k + 1) - 1e4 at t = 10, tension 1e4 at t = 0, q alpha peaks at t = 6 and is NaN below the
    angle-of-attack airspeed gate (the first second, at zero airspeed); the files the
    simulate command writes read back with those numbers."""
    import json

    import pandas as pd

    from rocketflex.analysis.loads import loads_envelope, write_envelope

    res = _synthetic_flight()
    env = loads_envelope(res, [0.0, 5.0, 10.0])
    amp = 1e5 * np.arange(1, 4)
    np.testing.assert_allclose(env.max_moment, amp, rtol=1e-12)
    np.testing.assert_allclose(env.max_moment_modal, 0.5 * amp * np.abs(np.sin(res.times)).max(), rtol=1e-12)
    np.testing.assert_allclose(env.time_max_shear, [3.0, 5.0, 7.0])
    np.testing.assert_allclose(env.max_compression, 1e6 * np.arange(1, 4) - 1e4)
    np.testing.assert_allclose(env.time_max_compression, 10.0)
    np.testing.assert_allclose(env.max_tension, 1e4)
    assert env.times[np.nanargmax(env.q_alpha)] == pytest.approx(6.0)
    assert np.isnan(env.q_alpha[env.times < 1.0]).all() and np.isfinite(env.q_alpha[env.times >= 1.0]).all()
    assert "LoadsEnvelope(synthetic, 3 stations" in repr(env)
    write_envelope(res, [0.0, 5.0, 10.0], tmp_path)
    df = pd.read_csv(tmp_path / "loads_envelope.csv")
    np.testing.assert_allclose(df["max_compression_n"], env.max_compression)
    np.testing.assert_allclose(df["station_m"], [0.0, 5.0, 10.0])
    q = pd.read_csv(tmp_path / "q_alpha.csv")
    assert q["q_alpha_pa_rad"].max() == pytest.approx(3e4 * 0.05)
    d = json.loads((tmp_path / "loads_envelope.json").read_text())
    assert d["units"]["max_moment_nm"] == "N m" and d["station_of_max_moment_m"] == 10.0
    assert (tmp_path / "loads_envelope.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="4 output stations"):
        loads_envelope(res, [0.0, 1.0, 2.0, 3.0])
