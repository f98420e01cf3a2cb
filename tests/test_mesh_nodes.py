"""Nearly coincident stations become one node; a disconnected part is a one-line error that names it.

Issue 11, item 2: a 31 kg tank added far aft of the rigid validation vehicle put the lift-off CG (a node
station) 1.5 mm from a point-mass station; the 1.5 mm element made ``modes``, ``sweep`` and ``flutter`` end in
``RuntimeError: unexpected zero-frequency elastic mode``.  docs/structure.md, section 2, gives the merge
tolerance and its reasons.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.optimize as so

from rocketflex.cli import main
from rocketflex.errors import AnalysisError, VehicleError
from rocketflex.structure.assembly import assemble
from rocketflex.structure.build import beam_model, core_nodes, merge_tolerance, modes_at, reference_station
from rocketflex.structure.freefree import free_free_modes
from rocketflex.structure.mesh import MERGE_FRACTION, refine_nodes
from rocketflex.structure.model import AttachmentFE, BeamFE, PointMassFE, RigidBodyFE
from rocketflex.vehicle.io import BUILTIN, load_vehicle, save_vehicle
from rocketflex.vehicle.mass import MassModel
from rocketflex.vehicle.schema import PointMass, Tank

BOX = 200.0          # kg, equipment box near the CG
GAP = 1.5e-3         # m, lift-off CG forward of the box (the reported case)


def _vehicle(box_station: float):
    """rigid-with-engine with a box near the CG and a 31 kg tank far aft (17.5-17.75 m)."""
    v0 = load_vehicle("rigid-with-engine")
    tank = Tank(name="aft_tank", start=17.5, end=17.75, radius=0.2, role="fuel", density=1000.0, fill=0.987)
    return dataclasses.replace(v0, tanks=v0.tanks + (tank,),
                               point_masses=(PointMass(name="box", station=box_station, mass=BOX),))


def _cg(v) -> float:
    return MassModel(v).at(0.0).cg_station


@pytest.fixture(scope="module")
def pair():
    """The reproducer (CG 1.5 mm forward of the box) and the same vehicle with the box on the CG exactly."""
    s_box = so.brentq(lambda s: _cg(_vehicle(s)) - (s - GAP), 8.0, 9.0, xtol=1e-14)
    s_star = so.brentq(lambda s: _cg(_vehicle(s)) - s, 8.0, 9.0, xtol=1e-14)  # a mass on the CG keeps it there
    v, vr = _vehicle(s_box), _vehicle(s_star)
    assert _cg(v) == pytest.approx(s_box - GAP, abs=1e-12)
    assert _cg(vr) == pytest.approx(s_star, abs=1e-12)
    return v, vr, s_box, s_star


def test_reproducer_gives_the_modes_of_the_coincident_vehicle(pair):
    """The reproducer's modes equal those of the vehicle with the box moved 1.5 mm onto the CG, up to the
    physical effect of that move.

    Before the fix ``modes_at`` raised (1.5 mm element).  The move of the box by ``d`` changes ``omega_j^2`` to
    first order by ``-m (|u_j(s_1)|^2 - |u_j(s_0)|^2) / m_gen,j`` (kinetic energy of the box, Rayleigh quotient),
    computed here from the reference modes (up to 3e-6 relative in omega).  What is left is the change of the
    mesh (the box's node moves with it, and the subdivision next to it by up to 1.5 mm): measured 3.1e-7 at most
    (axial.2, linear bar element), 1e-8 or less for bending; bound 1e-6 (margin 3).  Second-order terms of the
    move are ~ (d / h)^2 of the first-order one, negligible.
    """
    v, vr, s_box, s_star = pair
    beam = beam_model(v, 0.0)
    assert np.min(np.diff(beam.nodes)) >= merge_tolerance(v)
    assert beam.s_ref == _cg(v)                    # the reference station stays exact, node or not
    m, r = modes_at(v), modes_at(vr)
    assert [x.label for x in m.modes] == [x.label for x in r.modes]
    u1 = r.displacement([s_box])[:, 0, :]
    u0 = r.displacement([s_star])[:, 0, :]
    predicted = -0.5 * BOX * (np.sum(u1**2, axis=1) - np.sum(u0**2, axis=1)) / r.generalized_masses
    measured = m.omegas / r.omegas - 1.0
    assert np.abs(measured).max() > 1e-6          # the physical effect is resolved, so the check has teeth
    np.testing.assert_allclose(measured, predicted, rtol=0, atol=1e-6)


def test_merging_moves_no_mass(pair):
    """The box at the dropped station is distributed by the shape functions: the rigid-body mass matrix of the
    merged model equals that of a mesh with a node at every station (exact for any station, docs/structure.md
    section 4), to rounding."""
    v, _, s_box, _ = pair
    beam = beam_model(v, 0.0)
    fine = refine_nodes(beam.nodes, [s_box, beam.s_ref])   # exact duplicates only: nodes at the box and at s_ref
    assert fine.size == beam.nodes.size + 1                # one of the two was merged into the other
    src = np.clip(np.searchsorted(beam.nodes, 0.5 * (fine[1:] + fine[:-1])) - 1, 0, beam.nodes.size - 2)
    props = {k: getattr(beam, k)[src] for k in ("mass_per_length", "ei_y", "ei_z", "gj", "ea",
                                                "rotary_inertia_per_length", "polar_inertia_per_length")}
    unmerged = dataclasses.replace(beam, nodes=fine, **props)
    _, M, info = assemble(beam)
    _, Mu, infou = assemble(unmerged)
    R, Ru = info.rigid_modes, infou.rigid_modes
    np.testing.assert_allclose(R.T @ (M @ R), Ru.T @ (Mu @ Ru), rtol=1e-12, atol=1e-6)


def test_refine_nodes_merge_tolerance_and_priority():
    base = [0.0, 1.0, 3.0]
    # 1.004 is within 0.01 of the existing node 1.0; 2.003 is within 0.01 of the earlier 2.0; 2.0 wins over 1.995
    # in the order given (priority), not in sorted order
    out = refine_nodes(base, [2.0, 1.004, 2.003, 1.995, 2.5], merge_tol=0.01)
    np.testing.assert_array_equal(out, [0.0, 1.0, 2.0, 2.5, 3.0])
    out = refine_nodes(base, [1.995, 2.0], merge_tol=0.01)
    np.testing.assert_array_equal(out, [0.0, 1.0, 1.995, 3.0])
    with pytest.raises(ValueError, match="merge_tol"):
        refine_nodes(base, [2.0], merge_tol=-1.0)


@pytest.mark.parametrize("name", sorted(BUILTIN))
def test_builtin_meshes_unchanged(name):
    """No station of a built-in vehicle is within the merge tolerance of another (closest pair: 1 h, on
    rigid-with-tank), so every mesh, hence every matrix and frequency, is the one of exact-duplicate merging."""
    v = load_vehicle(name)
    beam = beam_model(v, 0.0)
    base = np.unique(np.concatenate([[s.start for s in v.segments], [v.length]]))
    extra = sorted({p.station for p in v.point_masses} | {e.station for e in v.engines if e.body == "core"}
                   | {a.station for b in v.boosters for a in b.attachments}
                   | {t.start for t in v.tanks if t.body == "core"} | {t.end for t in v.tanks if t.body == "core"}
                   | {s.station for s in v.sensors} | {reference_station(v)})
    exact = refine_nodes(base, extra, v.length / v.beam_elements)
    np.testing.assert_array_equal(beam.nodes, exact)
    np.testing.assert_array_equal(core_nodes(v, extra), exact)


# --------------------------------------------------------------------------------------------------
# Disconnected parts
# --------------------------------------------------------------------------------------------------
def _one_line_error(capsys, argv, command):
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc not in (0, None)
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"rocketflex {command}: error: ")
    assert "Traceback" not in err
    return lines[0]


def test_booster_free_to_spin_is_a_one_line_vehicle_error(tmp_path, capsys):
    """Point joints only (no rotational stiffness): the booster turns freely about the line through its joints.
    Before the fix: a ValueError traceback from the eigen solver."""
    v = load_vehicle()
    b0 = v.boosters[0]
    atts = tuple(dataclasses.replace(a, rotational_stiffness=(0.0, 0.0, 0.0)) for a in b0.attachments)
    bad = dataclasses.replace(v, boosters=(dataclasses.replace(b0, attachments=atts),) + v.boosters[1:])
    with pytest.raises(VehicleError, match=rf"boosters\[0\].attachments\[0\].rotational_stiffness.*'{b0.name}'"):
        beam_model(bad, 0.0)
    path = tmp_path / "spin.toml"
    save_vehicle(bad, path)
    for argv, command in ((["modes", str(path)], "modes"), (["flutter", str(path), "--points", "3"], "flutter")):
        line = _one_line_error(capsys, argv, command)
        assert f"booster '{b0.name}'" in line and "rotational_stiffness" in line


def test_nearly_cut_core_is_a_one_line_error_naming_the_stations(tmp_path, capsys):
    """A segment with a stiffness typo (1 N m^2 instead of ~1e10) leaves the core in two nearly free parts."""
    v = load_vehicle()
    segs = list(v.segments)
    i = [s.name for s in segs].index("interstage")
    # since issue 16 the vehicle refuses such a section (below 1e-6 of the core's largest) where it is built ...
    with pytest.raises(VehicleError, match=rf"segments\[{i}\]\.ei_y = 1\.0: expected at least 1e-06 of the core"):
        dataclasses.replace(v, segments=tuple(segs[:i] + [dataclasses.replace(segs[i], ei_y=1.0, ei_z=1.0, gj=1.0)]
                                              + segs[i + 1:]))
    # ... and the modes of a beam model built around that check still name the cut
    beam = beam_model(v, 0.0)
    inside = (beam.nodes[:-1] >= segs[i].start) & (beam.nodes[1:] <= segs[i].end)
    soft = {k: np.where(inside, 1.0, getattr(beam, k)) for k in ("ei_y", "ei_z", "gj")}
    with pytest.raises(AnalysisError) as err:
        free_free_modes(dataclasses.replace(beam, **soft), 2)
    line = str(err.value)
    assert "\n" not in line and f"cut between stations {segs[i].start:g} and {segs[i].end:g} m" in line


def _beam(n_el=40, length=20.0, **kw) -> BeamFE:
    return BeamFE(nodes=np.linspace(0.0, length, n_el + 1), mass_per_length=3000.0, ei_y=1e13, ei_z=1e13,
                  gj=1e13, ea=1e14, rotary_inertia_per_length=0.0, polar_inertia_per_length=3000.0, **kw)


def test_nearly_disconnected_booster_is_named():
    """Springs of 1e-6 N/m are not a mechanism (all directions equally soft) but give booster modes at ~1e-5 Hz,
    below the dense solver's zero level: the error names the booster (and is still a RuntimeError)."""
    soft = (1e-6, 1e-6, 1e-6)
    b = RigidBodyFE("pod", 2000.0, (300.0, 9000.0, 9500.0), 10.0, 2.0, 30.0,
                    (AttachmentFE(6.0, soft, 1.5, soft), AttachmentFE(14.0, soft, 1.5)))
    beam = _beam(20, boosters=(b,), s_ref=10.0)
    with pytest.raises(AnalysisError, match="booster 'pod' moves freely against the core") as err:
        free_free_modes(beam, 2, method="dense")
    assert isinstance(err.value, RuntimeError) and "\n" not in str(err.value)


def test_nearly_cut_core_and_graded_mesh_are_told_apart():
    """A hinge (EI = 1e-3 on one element) is named by its stations; a 1.5 mm element in a stiff beam (the
    reported mesh, built by hand) is named as a grading problem: there the 'zero' mode is the real first
    bending mode (513 Hz) below the dense solver's rounding level (4 kHz)."""
    ei = np.full(40, 1e13)
    ei[30] = 1e-3
    hinge = dataclasses.replace(_beam(), ei_y=ei, ei_z=ei)
    for method in ("dense", "lanczos"):
        with pytest.raises(AnalysisError, match="cut between stations 15 and 15.5 m"):
            free_free_modes(hinge, 2, method=method)
    nodes = np.sort(np.concatenate([np.linspace(0.0, 20.0, 41), [8.5015]]))
    graded = BeamFE(nodes=nodes, mass_per_length=3000.0, ei_y=1e13, ei_z=1e13, gj=1e13, ea=1e14,
                    rotary_inertia_per_length=0.0, polar_inertia_per_length=3000.0,
                    point_masses=(PointMassFE(8.5015, BOX, BOX),), s_ref=8.5)
    graded_msg = rf"badly graded.*element of 0\.0015 m at s = 8\.5 m.*than {MERGE_FRACTION:g} of"
    with pytest.raises(AnalysisError, match=graded_msg):
        free_free_modes(graded, 2, method="dense")
    merged = _beam(point_masses=graded.point_masses, s_ref=8.5)     # the same beam without the 1.5 mm element
    assert free_free_modes(merged, 2, method="dense").frequencies_hz()[0] == pytest.approx(512.9, rel=1e-3)
