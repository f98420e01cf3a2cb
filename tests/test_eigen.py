"""Tests of rocketflex.analysis.eigen against hand values and independently built systems.

Reference values are computed here from closed forms (roots of ``m s^2 + c s + k``, the characteristic
polynomial ``det(s^2 M + s C + K)`` by polynomial products), not from the module, so that an error in the
module's algebra, its conventions or its tracking makes these tests fail.

Tolerances: rtol 1e-14 / 1e-15 and atol 1e-15 on ``modal_properties`` bound the two or three rounded operations
(|lambda|, a division by 2 pi) of each value, <= 3 u = 3.3e-16 (measured <= 1.4e-16); rtol 1e-10 .. 1e-12 on
eigen-solutions of 2-DOF systems with condition numbers <= 10 sit 1e3x above their measured 1e-14.
"""

import numpy as np
import pytest

from rocketflex.analysis import eigen
from rocketflex.analysis.eigen import (
    coordinate_shares,
    correlation_matrix,
    eig_first_order,
    first_order,
    label_eigenvectors,
    modal_properties,
    prefix_groups,
    track,
)
from rocketflex.errors import AnalysisError

# --------------------------------------------------------------------------------------- modal properties


def test_modal_properties_of_damped_oscillator_roots():
    """lambda = -zeta w_n +- i w_n sqrt(1 - zeta^2): f = f_n sqrt(1 - zeta^2), damping ratio zeta."""
    wn, zeta = 2 * np.pi * 3.0, 0.05
    lam = np.array([-zeta * wn + 1j * wn * np.sqrt(1 - zeta**2), -zeta * wn - 1j * wn * np.sqrt(1 - zeta**2)])
    f, z = modal_properties(lam)
    np.testing.assert_allclose(f, 3.0 * np.sqrt(1 - zeta**2), rtol=1e-14)
    np.testing.assert_allclose(z, zeta, rtol=1e-14)


def test_modal_properties_unstable_and_neutral_roots():
    f, z = modal_properties([0.3 + 0.4j, 5j, -5j])
    np.testing.assert_allclose(z, [-0.6, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(f, np.array([0.4, 5.0, 5.0]) / (2 * np.pi), rtol=1e-15)


def test_modal_properties_real_root_convention_is_exact():
    """A real root has frequency 0 and damping ratio exactly -sign(s) (the JSON contract); 0 for s = 0."""
    f, z = modal_properties(np.array([2.0, -1e-300, -7.5, 0.0], dtype=complex))
    assert f.tolist() == [0.0, 0.0, 0.0, 0.0]
    assert z.tolist() == [-1.0, 1.0, 1.0, 0.0]


def test_modal_properties_keeps_shape():
    lam = np.array([[-1 + 1j, 2.0], [0.0, -3j]])
    f, z = modal_properties(lam)
    assert f.shape == z.shape == (2, 2)
    assert z[0, 1] == -1.0 and z[1, 0] == 0.0


# ------------------------------------------------------------------------------------------ first order


def test_first_order_one_dof_matches_hand_matrix():
    A = first_order([[2.0]], [[0.4]], [[8.0]])
    np.testing.assert_allclose(A, [[0.0, 1.0], [-4.0, -0.2]])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)), np.sort_complex(np.roots([2.0, 0.4, 8.0])))


def test_first_order_roots_are_roots_of_the_characteristic_polynomial():
    """Non-symmetric 2-DOF: every root of A solves det(s^2 M + s C + K) = 0 (built by polynomial products)."""
    M = np.array([[2.0, 0.3], [0.1, 1.5]])
    C = np.array([[0.2, -0.1], [0.4, 0.05]])
    K = np.array([[5.0, 1.0], [-2.0, 3.0]])
    entry = [[np.array([M[i, j], C[i, j], K[i, j]]) for j in range(2)] for i in range(2)]
    char = np.polysub(np.polymul(entry[0][0], entry[1][1]), np.polymul(entry[0][1], entry[1][0]))
    lam, vecs = eig_first_order(M, C, K)
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(np.roots(char)), rtol=1e-10)
    for k in range(4):  # eigenvectors are [phi, lambda phi] with (lambda^2 M + lambda C + K) phi = 0
        phi = vecs[:2, k]
        np.testing.assert_allclose(vecs[2:, k], lam[k] * phi, atol=1e-12)
        np.testing.assert_allclose((lam[k] ** 2 * M + lam[k] * C + K) @ phi, 0.0, atol=1e-10)
        assert np.isclose(np.linalg.norm(vecs[:, k]), 1.0)
        assert abs(phi[np.argmax(np.abs(phi))].imag) < 1e-15 and phi[np.argmax(np.abs(phi))].real > 0


def test_first_order_solves_with_mass_never_inverts(monkeypatch):
    def no_inverse(*_a, **_k):
        raise AssertionError("np.linalg.inv must not be used")

    monkeypatch.setattr(np.linalg, "inv", no_inverse)
    first_order(np.diag([1.0, 2.0]), np.zeros((2, 2)), np.eye(2))


def test_first_order_errors():
    with pytest.raises(AnalysisError, match="singular"):
        first_order(np.zeros((2, 2)), np.eye(2), np.eye(2))
    with pytest.raises(ValueError, match="shape"):
        first_order(np.eye(2), np.eye(3), np.eye(2))
    with pytest.raises(ValueError, match="non-finite"):
        first_order(np.eye(2), np.eye(2), [[np.nan, 0], [0, 1]])


# --------------------------------------------------------------------------------------------- labels


def test_label_by_largest_share():
    V = np.array([[1.0, 0.1, 0.0], [0.5, 1.0, 0.0], [0.2, -0.9, 2.0j]])
    assert label_eigenvectors(V, ["a", "b", "c"]) == ["a", "b", "c"]
    names, shares = coordinate_shares(V, ["a", "b", "c"])
    np.testing.assert_allclose(shares[:, 0], np.array([1.0, 0.25, 0.04]) / 1.29)
    np.testing.assert_allclose(shares.sum(axis=0), 1.0)


def test_label_groups_by_prefix_and_mapping():
    names = ["eta.bend_y.1", "eta.bend_y.2", "eta.torsion.1", "slosh.lox.1.y"]
    v = np.array([0.6, 0.6, 0.8, 0.1])  # 0.72 in bend_y together, 0.64 in torsion: grouping changes the label
    assert label_eigenvectors(v, names) == ["eta.torsion.1"]
    assert label_eigenvectors(v, names, groups=prefix_groups(2)) == ["eta.bend_y"]
    assert label_eigenvectors(v, names, groups={"bending": ["eta.bend_y"], "torsion": "eta.torsion"}) == ["bending"]
    assert label_eigenvectors(v, names, groups=prefix_groups(1)) == ["eta"]


def test_label_uses_displacement_half_with_n_q():
    """[phi, lambda phi] with a large |lambda|: the velocity half would otherwise decide the label."""
    v = np.array([1.0, 0.5, 0.1, 3.0])
    assert label_eigenvectors(v, ["a", "b"], n_q=2) == ["a"]
    assert label_eigenvectors(v, ["a", "b", "a_dot", "b_dot"]) == ["b_dot"]
    with pytest.raises(ValueError, match="coordinate names"):
        label_eigenvectors(v, ["a", "b"])


def test_correlation_matrix_is_scale_invariant():
    a = np.array([[1.0, 0.0], [1.0j, 1.0]])
    b = a * np.array([3.0 * np.exp(0.7j), -0.1])
    np.testing.assert_allclose(np.diag(correlation_matrix(a, b)), 1.0)
    assert correlation_matrix([[1.0], [0.0]], [[0.0], [1.0]])[0, 0] == 0.0


# -------------------------------------------------------------------------------------------- tracking


def _shuffled_solves(systems, seed=0):
    """Roots and eigenvectors of each system in a random order per point (LAPACK's own order is often
    already consistent for small smooth systems, which would let a broken tracker pass)."""
    rng = np.random.default_rng(seed)
    eigs, vecs = [], []
    for M, C, K in systems:
        lam, vec = eig_first_order(M, C, K)
        perm = rng.permutation(lam.size)
        eigs.append(lam[perm])
        vecs.append(vec[:, perm])
    return eigs, vecs


def _rotated_system(p, scale=1.0, damping=0.02):
    """M = I, K = Q diag(1 + p, 2 - p) Q^T scale: uncoupled frequencies cross at p = 0.5, fixed shapes Q."""
    c, s = np.cos(0.4), np.sin(0.4)
    Q = np.array([[c, -s], [s, c]])
    K = scale * Q @ np.diag([1.0 + p, 2.0 - p]) @ Q.T
    C = damping * np.sqrt(scale) * np.eye(2)
    return np.eye(2), C, K, Q


@pytest.mark.parametrize("scale", [1.0, 1e-4, 1e4])
def test_track_follows_modes_through_a_frequency_crossing(scale):
    """Two modes of different (orthogonal) shapes exchange frequency order at p = 0.5.

    At scale 1e-4 (|lambda| ~ 0.01) the conjugate members of each pair have correlations near 1, so the
    assignment between conjugates relies on the proximity fallback; at 1e4 the velocity half dominates.
    """
    params = np.linspace(0.0, 1.0, 40)  # does not hit p = 0.5, where K is a multiple of I (any basis is valid)
    eigs, vecs = _shuffled_solves(_rotated_system(p, scale)[:3] for p in params)
    E, W, corr = track(eigs, vecs, params=params)
    Q = _rotated_system(0.0)[3]
    k_mode = {0: lambda p: 1.0 + p, 1: lambda p: 2.0 - p}
    # columns 0/1: the mode of shape Q[:, 0] (lower at p = 0); columns 2/3: shape Q[:, 1]
    for cols, shape, mode in (((0, 1), Q[:, 0], 0), ((2, 3), Q[:, 1], 1)):
        for j in cols:
            for k in range(params.size):
                phi = W[k, :2, j]
                assert abs(np.vdot(shape, phi)) / np.linalg.norm(phi) > 0.999
            w_undamped = np.sqrt(scale * k_mode[mode](params))
            # derived: C = 0.02 sqrt(scale) I gives zeta = 0.01/sqrt(k) <= 0.01, so |Im lambda| = w sqrt(1 - zeta^2)
            # is below the undamped w by zeta^2/2 <= 5e-5 (measured 5.0e-5 at k = 1); 2e-4 is 4x that, and the other
            # mode's frequency, 0.86 % away at the grid point nearest the crossing, is 43x outside
            np.testing.assert_allclose(np.abs(E[:, j].imag), w_undamped, rtol=2e-4)
        np.testing.assert_allclose(E[:, cols[1]], np.conj(E[:, cols[0]]), rtol=1e-12)
        assert np.all(E[:, cols[0]].imag > 0)
    assert corr.min() > 0.99
    # sorting by frequency alone would swap the shapes after the crossing: the test above can fail
    naive = np.sort(np.abs(np.array(eigs).imag), axis=1)
    assert not np.allclose(naive[-1, 0], np.abs(E[-1, 0].imag))


def test_track_proximity_fallback_follows_straight_lines_when_shapes_are_identical():
    """All eigenvectors equal (every correlation 1): the linear prediction decides, through a crossing."""
    p = np.linspace(0.0, 1.0, 11)
    lines = np.stack([(0.2 + p) * 1j, (1.0 - p) * 1j, -0.5 + 0 * p], axis=1)
    v = np.ones((3, 3))
    rng = np.random.default_rng(1)
    eigs = [row[rng.permutation(3)] for row in lines]
    E, _, _ = track(eigs, [v] * p.size, params=p, sort_first=False)
    order = [int(np.argmin(np.abs(lines[0] - e))) for e in E[0]]
    np.testing.assert_allclose(E, lines[:, order], atol=1e-15)


def _typical_section(V, a=-0.2, x_theta=0.1, mu=20.0, r2=0.24, sigma=0.4):
    """Hodges & Pierce (2011) sec. 5.2 typical section, steady aerodynamics, in (h/b, theta), tau = w_theta t."""
    M = np.array([[1.0, x_theta], [x_theta, r2]])
    K = np.array([[sigma**2, 2 * V**2 / mu], [0.0, r2 - 2 * V**2 * (0.5 + a) / mu]])
    return M, np.zeros((2, 2)), K


def test_track_through_coalescence():
    """Undamped steady-aero typical section: two neutral modes coalesce at V_F = 1.8425 and split into
    -sigma +- i w and +sigma +- i w (flutter); the roots then reach the real axis at V = 2.7866.

    Checked: the columns keep their order and conjugate pairing up to the coalescence, the two upper
    columns share one frequency with opposite real parts after it, and every step is as continuous as the
    best possible assignment (sum of |delta lambda| minimal), so no column jumps branch.
    """
    V = np.linspace(0.0, 2.75, 111)
    eigs, vecs = _shuffled_solves(_typical_section(v) for v in V)
    E, _, _ = track(eigs, vecs, params=V)
    before, after = V < 1.8425, (V > 1.8426) & (V < 2.786)
    assert np.all(E[before, 0].imag > 0) and np.all(E[before, 2].imag > E[before, 0].imag)
    np.testing.assert_allclose(E[:, 1], np.conj(E[:, 0]), atol=1e-12)
    np.testing.assert_allclose(E[:, 3], np.conj(E[:, 2]), atol=1e-12)
    np.testing.assert_allclose(E[after, 0].imag, E[after, 2].imag, rtol=1e-9)
    np.testing.assert_allclose(E[after, 0].real, -E[after, 2].real, rtol=1e-9)
    assert np.all(np.abs(E[after, 0].real) > 1e-3)
    from scipy.optimize import linear_sum_assignment

    for k in range(1, V.size):
        d = np.abs(E[k - 1][:, None] - E[k][None, :])
        r, c = linear_sum_assignment(d)
        assert np.abs(E[k] - E[k - 1]).sum() <= d[r, c].sum() + 1e-9


def test_track_conjugate_pairs_stay_paired_through_real_axis_split():
    """1-DOF with stiffness k(p) from 1 to -1: the pair +-i w becomes two real roots; shapes never break."""
    p = np.linspace(0.0, 1.0, 21)
    eigs, vecs = _shuffled_solves(([[1.0]], [[0.1]], [[1.0 - 2.0 * q]]) for q in p)
    E, _, _ = track(eigs, vecs, params=p)
    complex_part = np.abs(E[:, 0].imag) > 0
    np.testing.assert_allclose(E[complex_part, 1], np.conj(E[complex_part, 0]))
    for k in range(p.size):  # every tracked row is the root set of the point
        np.testing.assert_allclose(np.sort_complex(E[k]), np.sort_complex(eigs[k]))


def test_track_keeps_conjugate_pairing_at_an_exact_tie():
    """Two neutral pairs split into the quartet +-s +- i w with all shapes equal: every assignment of an
    upper root to +s or -s is equally close, so only the pairing rule keeps each column's partner its
    conjugate (without it, half of the 24 input orders give mismatched pairs)."""
    import itertools

    prev = np.array([0.5j, -0.5j, 0.7j, -0.7j])
    quartet = np.array([0.05 + 0.6j, 0.05 - 0.6j, -0.05 + 0.6j, -0.05 - 0.6j])
    v = np.ones((4, 4))
    for order in itertools.permutations(range(4)):
        E, _, _ = track([prev, quartet[list(order)]], [v, v], sort_first=False)
        assert E[1, 1] == np.conj(E[1, 0]) and E[1, 3] == np.conj(E[1, 2])
        assert E[1, 0].imag > 0 and E[1, 2].imag > 0


def test_track_validates_input():
    with pytest.raises(ValueError, match="expected"):
        track([np.zeros(2)], [np.zeros((2, 3))])
    with pytest.raises(ValueError, match="parameter"):
        track([np.zeros(1)] * 2, [np.ones((1, 1))] * 2, params=[0.0])


def test_public_names():
    assert set(eigen.__all__) >= {"modal_properties", "first_order", "label_eigenvectors", "track"}
