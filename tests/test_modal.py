"""Tests of modal bases: interpolation, MAC, tracking across slices, interpolation in time, CSV exchange.

References: [Allemang] R. J. Allemang, "The modal assurance criterion - twenty years of use and abuse",
Sound and Vibration 37(8), 2003 (MAC definition ``|a^T b|^2 / ((a^T a)(b^T b))``, optionally
mass-weighted).  The Hermite interpolation and its sign convention are those of
``rocketflex.structure.elements.shape_functions`` (cubic Hermite polynomials, ``th_z = -du_y/ds``, ``th_y = du_z/ds``).

Tolerances: atol 1e-14 / 1e-15 on the Hermite interpolation of O(1) nodal values (rigid rotations of 0.02 .. 0.03
rad: values <= 0.1) bound the rounding of four shape-function products, <= 8 u |value| = 9e-17 (measured <= 1.4e-17);
MAC thresholds (0.9 for the same mode, < 0.5 for a lost correspondence) are Allemang's consistency criterion, not
tolerances (measured 0.955 .. 0.978 and 0.30).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rocketflex.structure import (
    AttachmentFE,
    BeamFE,
    ModalBasis,
    ModalSlices,
    Mode,
    PointMassFE,
    RigidBodyFE,
    assemble,
    free_free_modes,
    mac,
    read_modal_csv,
    track_modes,
    write_modal_csv,
)


def vehicle(n_el=40, mass_scale=1.0, tank=1.0) -> BeamFE:
    """Small core + 2 boosters; ``tank`` scales a propellant-like mass distribution over the aft half."""
    nodes = np.linspace(0.0, 20.0, n_el + 1)
    mid = 0.5 * (nodes[1:] + nodes[:-1])
    m = mass_scale * (50.0 + tank * 150.0 * (mid > 10.0))
    bs = tuple(
        RigidBodyFE(f"b{i}", 300.0, (20.0, 2000.0, 2000.0), 15.0, 1.5, 90.0 + 180.0 * i,
                    (AttachmentFE(11.0, (5e6, 5e6, 5e6), 0.7, (2e6, 0.0, 0.0)),
                     AttachmentFE(19.0, (5e6, 5e6, 5e6), 0.7)))
        for i in range(2)
    )
    return BeamFE(nodes=nodes, mass_per_length=m, ei_y=4.0e7, ei_z=5.0e7, gj=3.0e7, ea=2.0e9,
                  rotary_inertia_per_length=2.0, polar_inertia_per_length=8.0, s_ref=5.0,
                  point_masses=(PointMassFE(1.0, 80.0, 80.0, 4.0, 2.0),), boosters=bs)


@pytest.fixture(scope="module")
def basis() -> ModalBasis:
    return free_free_modes(vehicle(), {"bend_y": 3, "bend_z": 3, "torsion": 2, "axial": 2, "booster": 2},
                           damping={"bend_y": 0.01, "bend_z": 0.01})


# --------------------------------------------------------------------------------------------------
# Interpolation
# --------------------------------------------------------------------------------------------------
def test_displacement_and_rotation_at_nodes_equal_nodal_values(basis):
    d = basis.displacement(basis.nodes)
    r = basis.rotation(basis.nodes)
    np.testing.assert_allclose(d, basis.shapes[:, :, :3], rtol=0, atol=1e-14)
    np.testing.assert_allclose(r, basis.shapes[:, :, 3:], rtol=0, atol=1e-14)


def test_rotation_is_derivative_of_displacement_with_convention_sign(basis):
    """``th_z = du_y/dx = -du_y/ds`` and ``th_y = -du_z/dx = +du_z/ds`` by central differences of the
    interpolated displacement (with ``x = s_ref - s``)."""
    s = np.linspace(0.3, 19.7, 53)
    h = 1e-5
    dp, dm = basis.displacement(s + h), basis.displacement(s - h)
    duds = (dp - dm) / (2 * h)
    rot = basis.rotation(s)
    scale = np.abs(rot).max()
    np.testing.assert_allclose(rot[..., 2], -duds[..., 1], atol=1e-6 * scale)
    np.testing.assert_allclose(rot[..., 1], duds[..., 2], atol=1e-6 * scale)
    # body-x derivative: x = s_ref - s  =>  du/dx = -du/ds
    x = basis.s_ref - s
    dudx = (basis.displacement(basis.s_ref - (x + h)) - basis.displacement(basis.s_ref - (x - h))) / (2 * h)
    np.testing.assert_allclose(rot[..., 2], dudx[..., 1], atol=1e-6 * scale)
    np.testing.assert_allclose(rot[..., 1], -dudx[..., 2], atol=1e-6 * scale)


def test_interpolation_of_rigid_rotation_is_exact():
    """A rigid rotation (u_y = theta_z x, u_z = -theta_y x) is reproduced exactly between nodes."""
    nodes = np.array([0.0, 1.0, 2.5, 4.0])
    s_ref = 1.3
    x = s_ref - nodes
    thz, thy = 0.02, -0.03
    sh = np.zeros((1, 4, 6))
    sh[0, :, 1], sh[0, :, 5] = thz * x, thz
    sh[0, :, 2], sh[0, :, 4] = -thy * x, thy
    b = ModalBasis((Mode("bend_y", 1, 1.0, 0.0, 1.0),), nodes, sh, s_ref=s_ref)
    s = np.linspace(0, 4, 17)
    np.testing.assert_allclose(b.displacement(s)[0, :, 1], thz * (s_ref - s), atol=1e-15)
    np.testing.assert_allclose(b.displacement(s)[0, :, 2], -thy * (s_ref - s), atol=1e-15)
    np.testing.assert_allclose(b.rotation(s)[0, :, 2], thz, atol=1e-14)
    np.testing.assert_allclose(b.rotation(s)[0, :, 1], thy, atol=1e-14)
    with pytest.raises(ValueError, match="outside"):
        b.displacement([4.5])


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-2, 2), min_size=4, max_size=4), st.floats(0.0, 1.0))
def test_axial_and_torsion_interpolation_linear(c, xi):
    nodes = np.array([0.0, 2.0])
    sh = np.zeros((1, 2, 6))
    sh[0, :, 0] = c[:2]
    sh[0, :, 3] = c[2:]
    b = ModalBasis((Mode("axial", 1, 1.0, 0.0, 1.0),), nodes, sh)
    s = 2.0 * xi
    assert b.displacement(s)[0, 0, 0] == pytest.approx((1 - xi) * c[0] + xi * c[1], abs=1e-12)
    assert b.rotation(s)[0, 0, 0] == pytest.approx((1 - xi) * c[2] + xi * c[3], abs=1e-12)


# --------------------------------------------------------------------------------------------------
# Basis utilities
# --------------------------------------------------------------------------------------------------
def test_family_select_and_matrices(basis):
    ys = basis.family("bend_y")
    assert len(ys) == 3 and np.all(np.diff(basis.omegas[ys]) > 0)
    assert [basis.modes[j].index for j in ys] == [1, 2, 3]
    sub = basis.select({"bend_y": 2, "booster": 1})
    assert sub.families.count("bend_y") == 2 and sub.families.count("booster") == 1 and sub.n_modes == 3
    np.testing.assert_allclose(sub.frequencies_hz("bend_y"), basis.frequencies_hz("bend_y")[:2])
    with pytest.raises(ValueError):
        basis.select({"bend_y": 9})
    Kq = basis.stiffness_matrix()
    np.testing.assert_allclose(np.diag(Kq), basis.generalized_masses * basis.omegas**2)
    Cq = basis.damping_matrix()
    assert Cq[ys[0], ys[0]] == pytest.approx(2 * 0.01 * basis.omegas[ys[0]] * basis.generalized_masses[ys[0]])
    assert basis.shapes.flags.writeable is False


def test_mac_properties(basis):
    """MAC [Allemang]: 1 on the diagonal for identical sets; with the FE mass matrix the off-diagonal terms of
    M-orthogonal modes vanish; scale and sign invariant."""
    _, M, _ = assemble(vehicle())
    v = basis.dof_vectors()
    m = mac(v, v, M)
    np.testing.assert_allclose(np.diag(m), 1.0, atol=1e-12)
    assert np.abs(m - np.diag(np.diag(m))).max() < 1e-10
    np.testing.assert_allclose(mac(-3.0 * v[:2], v[:2]), mac(v[:2], v[:2]), atol=1e-14)
    assert mac(basis, basis).shape == (basis.n_modes, basis.n_modes)
    assert mac(np.zeros((1, v.shape[1])), v).max() == 0.0


# --------------------------------------------------------------------------------------------------
# Tracking and slices
# --------------------------------------------------------------------------------------------------
N_REQ = {"bend_y": 3, "bend_z": 3, "torsion": 2, "axial": 2, "booster": 2}


def test_track_modes_restores_shuffled_and_sign_flipped_slice():
    """Slice 2 (mass +4 % and a different tank fill) is shuffled and sign-flipped on purpose; tracking
    restores the order, family indices and signs of slice 1, with MAC >= 0.9."""
    b0 = free_free_modes(vehicle(), N_REQ)
    b1 = free_free_modes(vehicle(mass_scale=1.04, tank=0.9), N_REQ)
    rng = np.random.default_rng(7)
    perm = rng.permutation(b1.n_modes)
    signs = rng.choice([-1.0, 1.0], size=b1.n_modes)
    signs[0] = -1.0
    scrambled = b1.take(perm, signs)
    tracked, macs = track_modes([b0, scrambled])
    t1 = tracked[1]
    assert t1.families == b0.families
    assert [m.index for m in t1.modes] == [m.index for m in b0.modes]
    assert np.all(macs[1] >= 0.9), macs[1]
    np.testing.assert_allclose(macs[0], 1.0)
    # identity: tracked slice equals the unscrambled one (same sign rule -> same signs)
    np.testing.assert_allclose(t1.shapes, b1.shapes, atol=1e-12)
    np.testing.assert_allclose(t1.omegas, b1.omegas)
    corr = np.einsum("ij,ij->i", b0.dof_vectors(), t1.dof_vectors())
    assert np.all(corr > 0)
    # the shuffle really was a shuffle
    assert not np.allclose(scrambled.shapes, b1.shapes)


def _synthetic(omegas, order, signs, fam="bend_y") -> ModalBasis:
    nodes = np.linspace(0.0, 1.0, 5)
    base = np.zeros((3, 5, 6))
    base[0, :, 1] = [1, 0.5, 0, -0.5, -1]
    base[1, :, 1] = [1, -1, -1, -1, 1]
    base[2, :, 1] = [0, 1, 0, -1, 0]
    shapes = base[list(order)] * np.asarray(signs, float)[:, None, None]
    modes = tuple(Mode(fam, i + 1, w, 0.01, 1.0 + i, {}) for i, w in enumerate(omegas))
    return ModalBasis(modes, nodes, shapes)


def test_track_modes_follows_shapes_through_a_frequency_crossing():
    """Within a family, identity follows the shape (max MAC), not the frequency order."""
    a = _synthetic([1.0, 2.0, 3.0], [0, 1, 2], [1, 1, 1])
    b = _synthetic([1.1, 2.2, 2.9], [1, 0, 2], [1, -1, 1])    # modes 1 and 2 crossed, one sign flipped
    tracked, macs = track_modes([a, b])
    np.testing.assert_allclose(tracked[1].shapes, a.shapes)
    np.testing.assert_allclose(tracked[1].omegas, [2.2, 1.1, 2.9])
    assert [m.index for m in tracked[1].modes] == [1, 2, 3]
    np.testing.assert_allclose(macs[1], 1.0)
    with pytest.raises(ValueError, match="per family"):
        track_modes([a, _synthetic([1.0, 2.0, 3.0], [0, 1, 2], [1, 1, 1], fam="bend_z")])


def test_modal_slices_interpolation():
    """Linear interpolation of frequencies, masses and shapes; clamped outside; exact at slice times."""
    times = [0.0, 10.0, 20.0]
    bases = [free_free_modes(vehicle(tank=f), N_REQ) for f in (1.0, 0.7, 0.4)]
    sl = ModalSlices.from_bases(times, bases)
    assert sl.mac_with_previous.min() >= 0.9
    assert sl.omegas.shape == (3, bases[0].n_modes)
    # propellant depletion raises frequencies
    ys = sl.bases[0].family("bend_y")
    assert np.all(sl.omegas[2, ys] > sl.omegas[0, ys])
    mid = sl.at(15.0)
    np.testing.assert_allclose(mid.omegas, 0.5 * (sl.bases[1].omegas + sl.bases[2].omegas))
    np.testing.assert_allclose(mid.generalized_masses,
                               0.5 * (sl.bases[1].generalized_masses + sl.bases[2].generalized_masses))
    np.testing.assert_allclose(mid.shapes, 0.5 * (sl.bases[1].shapes + sl.bases[2].shapes))
    np.testing.assert_allclose(mid.booster_shapes, 0.5 * (sl.bases[1].booster_shapes + sl.bases[2].booster_shapes))
    assert mid.families == sl.bases[0].families
    np.testing.assert_allclose(sl.at(10.0).omegas, sl.bases[1].omegas)
    assert sl.at(-5.0) is sl.bases[0] and sl.at(99.0) is sl.bases[-1]
    with pytest.raises(ValueError, match="increasing"):
        ModalSlices(np.array([0.0, 0.0, 1.0]), sl.bases, sl.mac_with_previous)
    moved = np.linspace(0.0, 20.0, 41)
    moved[5] += 0.01
    other = free_free_modes(dataclasses.replace(vehicle(), nodes=moved), N_REQ)
    with pytest.raises(ValueError, match="nodes"):
        track_modes([bases[0], other])


# --------------------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------------------
def test_csv_round_trip(tmp_path, basis):
    p = tmp_path / "modes.csv"
    write_modal_csv(basis, p)
    back = read_modal_csv(p, s_ref=basis.s_ref)
    assert back.families == basis.families
    assert [m.index for m in back.modes] == [m.index for m in basis.modes]
    np.testing.assert_array_equal(back.nodes, basis.nodes)
    np.testing.assert_array_equal(back.shapes, basis.shapes)
    np.testing.assert_array_equal(back.booster_shapes, basis.booster_shapes)
    np.testing.assert_allclose(back.omegas, basis.omegas, rtol=1e-15)
    np.testing.assert_array_equal(back.generalized_masses, basis.generalized_masses)
    np.testing.assert_array_equal(back.damping_ratios, basis.damping_ratios)
    assert back.booster_names == basis.booster_names
    np.testing.assert_array_equal(back.booster_stations, basis.booster_stations)
    header = p.read_text().splitlines()[0].split(",")
    assert header[:12] == ["mode_id", "family", "frequency_hz", "generalized_mass", "damping_ratio", "station",
                           "u_x", "u_y", "u_z", "th_x", "th_y", "th_z"]


def _minimal_csv(rows: list[str], header="mode_id,family,frequency_hz,generalized_mass,damping_ratio,station,"
                                        "u_x,u_y,u_z,th_x,th_y,th_z") -> str:
    return "\n".join([header, *rows]) + "\n"


GOOD = ["1,bend_y,2.5,10,0.01,0.0,0,1,0,0,0,-0.1", "1,bend_y,2.5,10,0.01,1.0,0,-1,0,0,0,-0.1",
        "2,axial,9.0,20,0.02,1.0,-1,0,0,0,0,0", "2,axial,9.0,20,0.02,0.0,1,0,0,0,0,0"]


def test_csv_minimal_layout_reads(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text(_minimal_csv(GOOD))
    b = read_modal_csv(p)
    assert b.families == ("bend_y", "axial") and b.n_boosters == 0
    np.testing.assert_allclose(b.frequencies_hz(), [2.5, 9.0])
    np.testing.assert_allclose(b.shapes[1, :, 0], [1.0, -1.0])   # rows re-sorted by station
    assert b.modes[0].energy_shares == {}


@pytest.mark.parametrize(
    ("rows", "header", "row", "col"),
    [
        (GOOD, "mode_id,family,frequency_hz,generalized_mass,damping_ratio,station,u_x,u_y,u_z,th_x,th_y", 1,
         "th_z"),
        ([GOOD[0], "1,bend_y,2.5,10,0.01,1.0,0,abc,0,0,0,-0.1"], None, 3, "u_y"),
        ([GOOD[0], "1,bend_q,2.5,10,0.01,1.0,0,1,0,0,0,-0.1"], None, 3, "family"),
        ([GOOD[0], "1,bend_y,2.6,10,0.01,1.0,0,1,0,0,0,-0.1"], None, 3, "frequency_hz"),
        ([GOOD[0], "1,bend_y,2.5,10,0.01,0.0,0,1,0,0,0,-0.1"], None, 3, "station"),
        ([GOOD[0], "1,bend_y,2.5,-1,0.01,1.0,0,1,0,0,0,-0.1"], None, 3, "generalized_mass"),
        ([GOOD[0], "1,bend_y,2.5,10,0.01,1.0,0,nan,0,0,0,-0.1"], None, 3, "u_y"),
        ([GOOD[0], "1.5,bend_y,2.5,10,0.01,1.0,0,1,0,0,0,-0.1"], None, 3, "mode_id"),
        ([GOOD[0], "1,bend_y,2.5,10,0.01,1.0,0,1,0,0,0"], None, 3, "<row>"),
        (GOOD[:3], None, 4, "station"),
    ],
)
def test_bad_csv_raises_with_file_row_column(tmp_path, rows, header, row, col):
    p = tmp_path / "bad.csv"
    p.write_text(_minimal_csv(rows) if header is None else _minimal_csv(rows, header))
    with pytest.raises(ValueError) as exc:
        read_modal_csv(p)
    msg = str(exc.value)
    assert str(p) in msg and f"row {row}," in msg and f"column '{col}'" in msg, msg


def test_modal_basis_validation():
    with pytest.raises(ValueError, match="shapes"):
        ModalBasis((Mode("axial", 1, 1.0, 0.0, 1.0),), np.array([0.0, 1.0]), np.zeros((1, 3, 6)))
    with pytest.raises(ValueError, match="family"):
        ModalBasis((Mode("wobble", 1, 1.0, 0.0, 1.0),), np.array([0.0, 1.0]), np.zeros((1, 2, 6)))
    assert Mode("bend_y", 2, 2 * math.pi, 0.0, 1.0).frequency_hz == pytest.approx(1.0)


def test_free_free_slices_pipeline_tracks_through_depletion():
    """Propellant depletion in 4 slices: the tracked slices keep the requested modes of slice 0, with
    MAC >= 0.9 between neighbours, consistent signs, and frequencies rising as mass drops."""
    from rocketflex.structure import free_free_slices

    fills = [1.0, 0.8, 0.6, 0.4]
    sl = free_free_slices([0.0, 1.0, 2.0, 3.0], [vehicle(tank=f) for f in fills], N_REQ)
    ref = sl.bases[0]
    assert {f: len(ref.family(f)) for f in N_REQ} == N_REQ
    assert all(b.families == ref.families for b in sl.bases)
    assert sl.mac_with_previous.min() >= 0.9
    for a, b in zip(sl.bases[:-1], sl.bases[1:], strict=True):
        assert np.all(np.einsum("ij,ij->i", a.dof_vectors(), b.dof_vectors()) > 0)
    ys = ref.family("bend_y")
    assert np.all(np.diff(sl.omegas[:, ys], axis=0) > 0)


def test_free_free_slices_adaptive_refinement_follows_fast_changes():
    """Two slices far apart (tank full -> empty) lose the correspondence (MAC ~ 0.3, with a warning);
    bisecting with ``beam_at`` inserts intermediate slices, keeps the requested times and raises the
    smallest MAC between neighbours."""
    import warnings

    from rocketflex.structure import free_free_slices

    times = [0.0, 10.0]
    beams = [vehicle(tank=1.0), vehicle(tank=0.0)]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        coarse = free_free_slices(times, beams, N_REQ)
    assert coarse.mac_with_previous.min() < 0.5
    assert any("MAC" in str(w.message) for w in rec)
    fine = free_free_slices(times, beams, N_REQ, beam_at=lambda t: vehicle(tank=1.0 - t / 10.0))
    assert fine.times.size > 2 and set(times) <= set(fine.times.tolist())
    assert fine.mac_with_previous.min() > 0.8 > coarse.mac_with_previous.min()
    assert all(b.families == fine.bases[0].families for b in fine.bases)
