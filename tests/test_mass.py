"""Mass properties and propellant draining (``rocketflex.vehicle.mass``), checked against independent sums.

Closed forms and their sources:

* Mass flow of an engine ``mdot = F_vac / (g0 Isp_vac)``: the definition of specific impulse
  (Sutton & Biblarz, *Rocket Propulsion Elements*, 9th ed., ch. 2 and 3), ``g0 = 9.80665 m/s^2``.
* Parallel-axis (Huygens-Steiner) theorem for the inertia tensor,
  ``J_O = J_G + m (|d|^2 E - d d^T)``, and the moments of a solid cylinder of radius ``r`` and height ``h``
  (``J_axis = m r^2 / 2``, ``J_lateral = m (3 r^2 + h^2) / 12``) and of a slender uniform rod
  (``m L^2 / 12`` about its centre): Meriam & Kraige, *Engineering Mechanics: Dynamics*, appendix B and
  table D/4. The rotary (section) inertia of a beam adds ``int rho I ds`` to the lateral moment
  (Timoshenko & Young, *Vibration Problems in Engineering*, rotary-inertia correction).
* The draining rules (mixture-ratio split, single-role feed, ``drain_order``, ties in proportion to the
  initial loads, starvation) are the documented ones: ``docs/vehicle-format.md``, section *Draining*.
* Body axes: ``x_b = s_ref - s`` (``docs/vehicle-format.md``, *Conventions*); azimuth from +y toward +z.

Every reference value below is computed in this file from the vehicle data; nothing is taken from
``rocketflex.vehicle.mass.combine``.

Tolerances: rel 1e-12 (and atol 1e-12 m, 1e-9 max|J|) compare two summations of the same 34 parts (default
vehicle) in a different order: the rounding error of an n-term sum of one sign is at most (n - 1) u sum|x_i|
(u = 1.1e-16; Higham, *Accuracy and Stability of Numerical Algorithms*, 2002, sec. 4.2), 3.7e-15 for n = 34, so
1e-12 is 270x that bound (measured <= 8.5e-16); the inertia about the CG is a difference of origin moments 9x
larger (Steiner: M s_cg^2 = 4.2e8 against max|J| = 4.7e7 kg m^2), bound 3.3e-14 of max|J| against atol 1e-9.
rel 1e-9 .. 1e-10 on the drained mass compare with quadrature (epsabs 1e-6 kg on ~1e5 kg) and are 1e5x above
their measured 1e-15.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
from scipy.integrate import quad

from rocketflex.errors import VehicleError
from rocketflex.vehicle.io import load_vehicle
from rocketflex.vehicle.mass import MassModel, PropellantTimeline
from rocketflex.vehicle.schema import Engine, Segment, Tank, Vehicle

G0 = 9.80665  # standard gravity [m/s^2] (ISO 80000-3), written out here on purpose


# ---------------------------------------------------------------------------------------------- helpers
def mdot(e) -> float:
    """Propellant mass flow of an engine from its data (definition of specific impulse)."""
    return e.thrust_vac / (G0 * e.isp_vac)


def burn_time(e, t: float) -> float:
    """Seconds engine ``e`` has burnt by time ``t`` (it burns for ignition <= t < cutoff)."""
    return min(max(t - e.ignition_time, 0.0), e.cutoff_time - e.ignition_time)


def yz(radius: float, azimuth_deg: float) -> tuple[float, float]:
    a = math.radians(azimuth_deg)
    return radius * math.cos(a), radius * math.sin(a)


def simple_tank_masses(v: Vehicle, t: float) -> dict[str, float]:
    """Liquid per tank for vehicles where every engine draws each role from exactly one tank.

    Then tank k loses ``share_role(e) * mdot_e * burn_time(e, t)`` for every engine e it feeds, with
    ``share = r/(1+r)`` (oxidizer) and ``1/(1+r)`` (fuel).
    """
    out = {}
    for tk in v.tanks:
        drawn = 0.0
        for e in v.engines:
            if e.name not in tk.engines:
                continue
            roles = [o.role for o in v.tanks if e.name in o.engines]
            assert roles.count(tk.role) == 1, "helper assumes one tank per role per engine"
            r = e.mixture_ratio
            share = r / (1 + r) if tk.role == "oxidizer" else 1 / (1 + r)
            drawn += share * mdot(e) * burn_time(e, t)
        equivalent_length = tk.length - (2.0 * tk.dome_height / 3.0 if tk.shape == "domed" else 0.0)
        m0 = tk.fill * tk.density * math.pi * tk.radius**2 * equivalent_length
        out[tk.name] = m0 - drawn
    return out


def reference_parts(v: Vehicle, t: float) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(mass, position (station, y, z), own principal inertia (xx, yy, zz)) of every item, from the data."""
    parts = []
    for seg in v.segments:
        m = seg.mass_per_length * seg.length
        polar = (seg.polar_inertia_per_length if seg.polar_inertia_per_length is not None
                 else seg.mass_per_length * (0.25 * (seg.diameter + seg.diameter_aft)) ** 2) * seg.length
        lateral = m * seg.length**2 / 12 + seg.rotary_inertia_per_length * seg.length
        parts.append((m, np.array([0.5 * (seg.start + seg.end), 0, 0]), np.array([polar, lateral, lateral])))
    for p in v.point_masses:
        parts.append((p.mass, np.array([p.station, 0, 0]), np.array(p.inertia, float)))
    boosters = {b.name: b for b in v.boosters}
    for b in v.boosters:
        parts.append((b.dry_mass, np.array([b.dry_cg_station, *yz(b.radial_offset, b.azimuth_deg)]),
                      np.array(b.dry_inertia, float)))
    for e in v.engines:
        y, z = yz(e.radial_offset, e.azimuth_deg)
        if e.body != "core":
            by, bz = yz(boosters[e.body].radial_offset, boosters[e.body].azimuth_deg)
            y, z = y + by, z + bz
        own = e.inertia_gimbal - e.mass * e.arm**2          # about the engine CG (parallel axis)
        parts.append((e.mass, np.array([e.station + e.arm, y, z]), np.array([0.0, own, own])))
    liquid = simple_tank_masses(v, t)
    for tk in v.tanks:
        m = liquid[tk.name]
        if m <= 0:
            continue
        h = m / (tk.density * math.pi * tk.radius**2)
        bottom = tk.end - (tk.dome_height / 3.0 if tk.shape == "domed" else 0.0)   # equal-volume cylinder
        y, z = (0.0, 0.0) if tk.body == "core" else yz(boosters[tk.body].radial_offset,
                                                       boosters[tk.body].azimuth_deg)
        r2 = tk.radius**2
        parts.append((m, np.array([bottom - h / 2, y, z]),
                      np.array([m * r2 / 2, m * (3 * r2 + h * h) / 12, m * (3 * r2 + h * h) / 12])))
    return parts


def reference_properties(v: Vehicle, t: float):
    """Mass, CG (station, y, z) and inertia about the CG in body axes, via the origin and Steiner's theorem."""
    parts = reference_parts(v, t)
    total = sum(m for m, _, _ in parts)
    first = sum(m * p for m, p, _ in parts)
    cg = first / total
    eye = np.eye(3)
    j_origin = np.zeros((3, 3))
    for m, p, own in parts:
        d = np.array([-p[0], p[1], p[2]])             # body axes about station 0: x_b = -s
        j_origin += np.diag(own) + m * (d @ d * eye - np.outer(d, d))
    c = np.array([-cg[0], cg[1], cg[2]])
    j_cg = j_origin - total * (c @ c * eye - np.outer(c, c))   # Steiner, from the origin back to the CG
    return total, cg, j_cg


def without_booster(v: Vehicle, name: str) -> Vehicle:
    """The vehicle with one booster (and its tanks and engine) removed: no symmetry left."""
    return dc.replace(v, boosters=tuple(b for b in v.boosters if b.name != name),
                      tanks=tuple(t for t in v.tanks if t.body != name),
                      engines=tuple(e for e in v.engines if e.body != name))


@pytest.fixture(scope="module")
def default():
    return load_vehicle()


@pytest.fixture(scope="module")
def asymmetric(default):
    return without_booster(default, "booster_2")


TIMES = [0.0, 13.7, 60.0, 126.5, 127.0, 140.0, 145.0]


# ---------------------------------------------------------------------------------------------- sums of parts
@pytest.mark.parametrize("which", ["default", "asymmetric"])
@pytest.mark.parametrize("t", TIMES)
def test_mass_properties_equal_sum_of_parts(request, which, t):
    v = request.getfixturevalue(which)
    mp = MassModel(v).at(t)
    total, cg, j_ref = reference_properties(v, t)
    assert mp.mass == pytest.approx(total, rel=1e-12)
    assert sum(p.mass for p in mp.parts) == pytest.approx(total, rel=1e-12)
    # first moment M s_cg = sum m_i s_i (and laterally)
    assert mp.mass * mp.cg_station == pytest.approx(total * cg[0], rel=1e-12)
    np.testing.assert_allclose(mp.cg_offset, cg[1:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(mp.inertia, j_ref, rtol=0, atol=1e-9 * np.abs(j_ref).max())


def test_asymmetric_vehicle_has_products_of_inertia(asymmetric):
    """Guards the test above: the variant really exercises the off-diagonal terms and the sign of x_b."""
    mp = MassModel(asymmetric).at(0.0)
    j = mp.inertia
    assert abs(mp.cg_offset[0]) > 1e-3 and abs(mp.cg_offset[1]) > 1e-3
    assert min(abs(j[0, 1]), abs(j[0, 2]), abs(j[1, 2])) > 1e2
    # x-y product by hand: -sum m_i x_i y_i about the CG with x_b = -(s - s_cg)
    _, cg, _ = reference_properties(asymmetric, 0.0)
    jxy = -sum(m * (-(p[0] - cg[0])) * (p[1] - cg[1]) for m, p, _ in reference_parts(asymmetric, 0.0))
    assert j[0, 1] == pytest.approx(jxy, rel=1e-9)


@pytest.mark.parametrize("which", ["default", "asymmetric"])
def test_inertia_symmetric_positive_definite_and_physical(request, which):
    v = request.getfixturevalue(which)
    mm = MassModel(v)
    for t in np.linspace(0.0, 145.0, 30):
        j = mm.at(float(t)).inertia
        np.testing.assert_allclose(j, j.T, rtol=0, atol=1e-12 * np.abs(j).max())
        w = np.linalg.eigvalsh(j)
        assert w[0] > 0, f"t = {t}: inertia not positive definite, eigenvalues {w}"
        # principal moments of a real body obey the triangle inequality J1 + J2 >= J3
        assert w[0] + w[1] >= w[2] * (1 - 1e-12)


# ---------------------------------------------------------------------------------------------- closed forms
def test_uniform_beam_inertia_closed_form():
    v = load_vehicle("uniform-beam")
    seg = v.segments[0]
    m, length = seg.mass_per_length * seg.length, seg.length
    mp = MassModel(v).at(0.0)
    assert mp.mass == pytest.approx(30000.0)
    assert mp.cg_station == pytest.approx(15.0)
    # slender rod about its centre: m L^2 / 12 = 30000 * 900 / 12 = 2.25e6 kg m^2
    np.testing.assert_allclose(np.diag(mp.inertia), [seg.polar_inertia_per_length * length, 2.25e6, 2.25e6],
                               rtol=1e-12)
    # with rotary inertia per length rho I: + rho I L; split into three segments: the same body
    rot = 40.0
    thirds = tuple(dc.replace(seg, start=10.0 * i, end=10.0 * (i + 1), rotary_inertia_per_length=rot, name=f"s{i}")
                   for i in range(3))
    for segments in ((dc.replace(seg, rotary_inertia_per_length=rot),), thirds):
        j = MassModel(dc.replace(v, segments=segments)).at(0.0).inertia
        expected = m * length**2 / 12 + rot * length
        np.testing.assert_allclose(np.diag(j), [seg.polar_inertia_per_length * length, expected, expected],
                                   rtol=1e-12)
        np.testing.assert_allclose(j - np.diag(np.diag(j)), 0.0, atol=1e-6)


def test_beam_with_settled_liquid_column_closed_form():
    """Beam (30 t, 0-30 m) + a 60 % full water cylinder (r 0.95 m, 10-20 m), never drained."""
    v = load_vehicle("beam-with-tank")
    tk = v.tanks[0]
    m_l = 0.6 * 1000.0 * math.pi * 0.95**2 * 10.0          # 17011.7 kg
    h = 6.0                                                 # 60 % of the 10 m cylinder
    s_l = 20.0 - h / 2                                      # settled aft: CG at 17 m
    m_b, s_b = 30000.0, 15.0
    total = m_b + m_l
    s_cg = (m_b * s_b + m_l * s_l) / total
    j_lat = (m_b * 30.0**2 / 12 + m_b * (s_b - s_cg) ** 2
             + m_l * (3 * tk.radius**2 + h**2) / 12 + m_l * (s_l - s_cg) ** 2)
    j_ax = 1000.0 * 30.0 + m_l * tk.radius**2 / 2
    for t in (0.0, 10.0):
        mp = MassModel(v).at(t)
        assert mp.mass == pytest.approx(total, rel=1e-12)
        assert mp.cg_station == pytest.approx(s_cg, rel=1e-12)
        np.testing.assert_allclose(np.diag(mp.inertia), [j_ax, j_lat, j_lat], rtol=1e-12)


# ---------------------------------------------------------------------------------------------- draining
@pytest.mark.parametrize("t", [0.0, 37.0, 100.0, 126.999, 127.0, 140.0, 145.0, 200.0])
def test_propellant_drained_equals_integral_of_engine_flow(default, t):
    """m(0) - m(t) = int_0^t sum_e T_vac,e / (g0 Isp_vac,e) [e burning] dt (quadrature, not the timeline)."""
    mm = MassModel(default)

    def flow(tau: float) -> float:
        return sum(mdot(e) for e in default.engines if e.ignition_time <= tau < e.cutoff_time)

    pts = sorted({e.cutoff_time for e in default.engines} | {e.ignition_time for e in default.engines})
    pts = [p for p in pts if 0 < p < t]
    drained = quad(flow, 0.0, t, points=pts or None, limit=200, epsabs=1e-6)[0] if t > 0 else 0.0
    # 8 engines of 8e5 N / (g0 300 s) = 271.92 kg/s; at 145 s: 4*145 + 4*127 engine-seconds
    if t >= 145.0:
        assert drained == pytest.approx(8.0e5 / (G0 * 300.0) * (4 * 145 + 4 * 127), rel=1e-9)
    tl = mm.timeline
    assert float(np.sum(tl.tank_masses(0.0) - tl.tank_masses(t))) == pytest.approx(drained, rel=1e-9, abs=1e-6)
    assert float(mm.mass(0.0) - mm.mass(t)) == pytest.approx(drained, rel=1e-9, abs=1e-6)
    assert mm.at(0.0).mass - mm.at(t).mass == pytest.approx(drained, rel=1e-9, abs=1e-6)
    # per tank, with the mixture-ratio split
    ref = simple_tank_masses(default, t)
    np.testing.assert_allclose(tl.tank_masses(t), [ref[tk.name] for tk in default.tanks], rtol=1e-12, atol=1e-8)


def _bench_vehicle(tanks, engines, t_final=None) -> Vehicle:
    seg = Segment(start=0.0, end=20.0, mass_per_length=500.0, ei_y=1e10, ei_z=1e10, gj=1e10, ea=1e11,
                  diameter=3.0)
    from rocketflex.vehicle.schema import Flight
    return Vehicle(name="drain-bench", segments=(seg,), tanks=tuple(tanks), engines=tuple(engines),
                   flight=Flight(gravity=False, atmosphere=False, t_final=t_final))


def _engine(**kw) -> Engine:
    args = dict(name="e", station=19.0, thrust_vac=1.0e6, isp_vac=300.0, exit_area=0.0, mass=500.0,
                mixture_ratio=2.0, ignition_time=5.0, cutoff_time=100.0)
    args.update(kw)
    return Engine(**args)


def _tank(name, start, end, role, fill=1.0, order=0, engines=("e",)) -> Tank:
    return Tank(name=name, start=start, end=end, radius=1.4, role=role, density=1000.0, fill=fill,
                engines=engines, drain_order=order)


def _capacity(start, end) -> float:
    return 1000.0 * math.pi * 1.4**2 * (end - start)


def test_drain_order_lowest_first_then_next():
    e = _engine()
    q = mdot(e)                                   # 339.9 kg/s
    ox, fu = q * 2 / 3, q / 3
    # ox_b (order 1) listed first on purpose; ox_a (order 0) must still drain first
    tanks = [_tank("ox_b", 1.0, 6.0, "oxidizer", order=1), _tank("ox_a", 7.0, 9.0, "oxidizer", order=0),
             _tank("fuel", 10.0, 16.0, "fuel")]
    m_b, m_a, m_f = _capacity(1, 6), _capacity(7, 9), _capacity(10, 16)
    assert m_a + m_b > ox * 95 and m_f > fu * 95          # enough for the 95 s burn
    tl = PropellantTimeline(_bench_vehicle(tanks, [e]))
    t_a = 5.0 + m_a / ox                                  # ox_a runs dry (~60.4 s)
    for t in (0.0, 5.0, 20.0, t_a - 1e-6, t_a, 80.0, 100.0, 150.0):
        burnt = min(max(t - 5.0, 0.0), 95.0)
        a = max(m_a - ox * burnt, 0.0)
        b = m_b - max(ox * burnt - m_a, 0.0)
        np.testing.assert_allclose(tl.tank_masses(t), [b, a, m_f - fu * burnt], rtol=1e-10, atol=1e-6)
    np.testing.assert_allclose(tl.tank_flows(20.0), [0.0, ox, fu], rtol=1e-10)
    np.testing.assert_allclose(tl.tank_flows(80.0), [ox, 0.0, fu], rtol=1e-10)
    np.testing.assert_allclose(tl.tank_flows(2.0), 0.0, atol=0)        # before ignition
    np.testing.assert_allclose(tl.tank_flows(120.0), 0.0, atol=0)      # after cutoff
    assert any(abs(x - t_a) < 1e-9 for x in tl.times), "the dry event is a breakpoint of the timeline"


def test_drain_order_ties_share_by_initial_load_and_empty_together():
    ox = mdot(_engine()) * 2 / 3
    tanks = [_tank("ox_1", 1.0, 3.0, "oxidizer", order=2), _tank("ox_2", 4.0, 8.0, "oxidizer", order=2),
             _tank("fuel", 10.0, 17.0, "fuel")]
    m1, m2 = _capacity(1, 3), _capacity(4, 8)
    t_dry = 5.0 + (m1 + m2) / ox                          # ~168 s
    tl = PropellantTimeline(_bench_vehicle(tanks, [_engine(cutoff_time=t_dry - 1.0)]))
    np.testing.assert_allclose(tl.tank_flows(50.0)[:2], [ox * m1 / (m1 + m2), ox * m2 / (m1 + m2)], rtol=1e-10)
    frac = tl.tank_masses(t_dry - 1.0)[:2] / [m1, m2]
    assert frac[0] == pytest.approx(frac[1], rel=1e-10) and 0 < frac[0] < 0.01
    # and running the same engine past t_dry is starvation
    with pytest.raises(VehicleError, match="runs dry"):
        PropellantTimeline(_bench_vehicle(tanks, [_engine(cutoff_time=t_dry + 1.0)]))


def test_single_role_feed_takes_the_whole_flow():
    """An engine fed only by oxidizer tanks draws its whole mdot from them, whatever its mixture ratio."""
    e = _engine(mixture_ratio=2.0, cutoff_time=50.0)
    tanks = [_tank("mono", 2.0, 18.0, "oxidizer")]
    tl = PropellantTimeline(_bench_vehicle(tanks, [e]))
    np.testing.assert_allclose(tl.tank_flows(10.0), [mdot(e)], rtol=1e-12)
    assert float(tl.tank_masses(50.0)[0]) == pytest.approx(_capacity(2, 18) - mdot(e) * 45.0, rel=1e-12)
    # with a fuel tank added, the split applies
    tanks2 = tanks + [_tank("fuel", 0.5, 1.0, "fuel")]
    with pytest.raises(VehicleError, match="fuel"):        # 3.1 t of fuel cannot feed 45 s x 113 kg/s
        PropellantTimeline(_bench_vehicle(tanks2, [e]))
    tanks3 = [_tank("mono", 2.0, 12.0, "oxidizer"), _tank("fuel", 13.0, 18.0, "fuel")]
    tl3 = PropellantTimeline(_bench_vehicle(tanks3, [e]))
    np.testing.assert_allclose(tl3.tank_flows(10.0), [mdot(e) * 2 / 3, mdot(e) / 3], rtol=1e-12)


def test_starvation_is_a_one_line_vehicle_error_and_unfed_tank_never_drains():
    e = _engine(cutoff_time=100.0)
    tanks = [_tank("ox", 1.0, 8.0, "oxidizer", fill=0.4), _tank("fuel", 10.0, 17.0, "fuel"),
             _tank("spare", 18.0, 19.5, "fuel", engines=())]
    with pytest.raises(VehicleError) as err:
        MassModel(_bench_vehicle(tanks, [e]))
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("tanks[0].fill = 0.4") and "'e'" in msg
    # the tank with no engines keeps its load
    tanks[0] = _tank("ox", 1.0, 8.0, "oxidizer", fill=1.0)
    tl = PropellantTimeline(_bench_vehicle(tanks, [e]))
    assert float(tl.tank_masses(100.0)[2]) == pytest.approx(_capacity(18.0, 19.5), rel=1e-12)
