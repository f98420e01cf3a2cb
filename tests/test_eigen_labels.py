"""Acceptance test of the eigenvalue labels (docs/theory-linear.md section 8, docs/architecture.md "Signal
layout") on the default vehicle, full rigid-elastic-slosh model, at lift-off, max q and burnout (the report's
key times: burnout = end of the nominal burn - 1 s):

* every label of a root with Im >= 0 is unique, in ``rf.eigenmodes`` and in the ``linearize`` and ``margins``
  command tables (issue: ``actuator.core_2.pitch`` x2, ``slosh.b4_fuel.1.y`` x3, torsion.1 at 144 s called
  ``slosh.b1_fuel.1.z``);
* the two members of a degenerate y/z pair (the two planes of an axisymmetric vehicle: bending, actuators, core
  tanks) each carry their own plane;
* every elastic root continues the free-free mode its label names: frequency within ``FREQ_RTOL`` of that mode
  of ``rf.modes_at(vehicle, t)`` with the matching mass model, and the labelled coordinate's participation
  dominant. The coupled model carries the sloshing masses as separate lateral degrees of freedom, which is
  ``modes_at(..., slosh=True)`` for the bending, torsion and booster families; axially the liquid moves with its
  tank, which no ``modes_at`` mass model is exactly (``slosh=False`` also puts the sloshing masses laterally into
  the beam and the boosters): the axial roots are compared with both, the nearer one counting.

References are independent of the labelling: the free-free modes of the beam model at the same time, and the
eigenvalue degeneracy itself.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import rocketflex as rf
from rocketflex.eom import layout as lay

#: the coupled roots differ from the free-free modes by the aerodynamic and geometric (axial-load) stiffness, the
#: gimbal and slosh coupling and the interpolation between modal slices: measured at most 1.74 % (axial.2 at
#: max q; bend_y.3 at max q 1.3 %, bend_y.2 at burnout 1.07 %); the roots the tracked coordinate names
#: mislabel are 12 % away (booster.2 at 15.50 Hz against 13.86 Hz at max q, torsion.2 at 31.67 Hz against
#: 28.32 Hz at burnout)
FREQ_RTOL = 0.03
#: free-free modes computed per family (enough for every label of the model at the three times)
FREE_FREE_COUNTS = {"bend_y": 6, "bend_z": 6, "torsion": 4, "axial": 4, "booster": 8}
#: roots closer than this (relative) are degenerate pairs: the planes of the axisymmetric vehicle split its
#: pairs by at most 4.1e-4 here (at lift-off, by the cross wind at low speed)
DEGENERATE_RTOL = 1e-3
#: the own-plane share of each member of a degenerate y/z pair (measured >= 0.993)
PLANE_SHARE = 0.9


@pytest.fixture(scope="module")
def vehicle():
    return rf.load_vehicle()


@pytest.fixture(scope="module")
def model(default_full):
    """``rf.build_model(vehicle)``, the default vehicle's full model (tests/conftest.py: shared read-only)."""
    return default_full


@pytest.fixture(scope="module")
def cases(model):
    traj = model.trajectory
    times = {"lift-off": 0.0, "max q": float(traj.time_of_max_q), "burnout": float(traj.times[-1]) - 1.0}
    return {key: rf.linearize(model, t) for key, t in times.items()}


def upper(modes):
    return [m for m in modes if m.eigenvalue.imag >= 0]


def duplicates(labels):
    return sorted({x for x in labels if list(labels).count(x) > 1})


def shares(lm):
    """(eigenvalues in ``np.linalg.eig`` order, labels of the labeller, label groups, shares labels x roots)."""
    from rocketflex.analysis.labels import label_modes, participation

    lam, vec = np.linalg.eig(lm.A)
    mode_labels = getattr(lm, "mode_labels", None)
    labels = label_modes(lam, vec, lm.states, mode_labels=mode_labels)
    groups, _, S = participation(lam, vec, lm.states, mode_labels)
    return lam, labels, groups, S


def clusters(values, rtol):
    """Index sets of values chained by |a - b| <= rtol |a| (sets of two or more)."""
    out, seen = [], set()
    for i in range(len(values)):
        if i in seen:
            continue
        group, todo = {i}, [i]
        while todo:
            a = todo.pop()
            for b in range(len(values)):
                if b not in group and abs(values[a] - values[b]) <= rtol * abs(values[a]):
                    group.add(b)
                    todo.append(b)
        seen |= group
        if len(group) > 1:
            out.append(sorted(group))
    return out


@pytest.mark.parametrize("key", ["lift-off", "max q", "burnout"])
def test_eigenvalue_labels_are_unique(cases, key):
    modes = rf.eigenmodes(cases[key])
    labels = [m.label for m in upper(modes)]
    assert len(labels) == len(cases[key].states) - sum(m.eigenvalue.imag < 0 for m in modes)
    assert not duplicates(labels), (key, duplicates(labels))


@pytest.mark.parametrize("key", ["lift-off", "max q", "burnout"])
def test_degenerate_pairs_carry_their_plane(model, cases, key):
    """A cluster of degenerate roots holds as many pitch-plane (yaw-plane) roots as its eigenvectors carry
    pitch-plane (yaw-plane) participation in sum (a sum that does not depend on the basis chosen in a degenerate
    eigenspace), and the labels of ``rf.eigenmodes`` say so; the labeller puts each member of a labelled y/z pair
    into its own plane."""
    lm = cases[key]
    mode_labels = getattr(lm, "mode_labels", None) or {}
    lam, vec = np.linalg.eig(lm.A)
    p = (vec * np.linalg.pinv(vec, rcond=1e-12).T).real
    state_plane = np.array([lay.label_plane(mode_labels.get(lay.state_label(n), lay.state_label(n))) or ""
                            for n in lm.states])
    modes = [m for m in rf.eigenmodes(lm) if m.eigenvalue.imag >= 0]
    unused = list(range(lam.size))
    cols = []
    for m in modes:                                     # the same eig of the same A: equal eigenvalues
        k = next(k for k in unused if lam[k] == m.eigenvalue)
        unused.remove(k)
        cols.append(k)
    separable = []
    for c in clusters([m.eigenvalue for m in modes], DEGENERATE_RTOL):
        n_y = p[state_plane == "y"][:, [cols[i] for i in c]].sum()
        n_z = p[state_plane == "z"][:, [cols[i] for i in c]].sum()
        if min(round(n_y), round(n_z)) < 1 or abs(n_y - round(n_y)) > 0.1 or abs(n_z - round(n_z)) > 0.1:
            continue                  # not a set of y/z pairs (e.g. booster tanks moving radially or tangentially)
        planes = [lay.label_plane(modes[i].label) for i in c]
        assert (planes.count("y"), planes.count("z")) == (round(n_y), round(n_z)), \
            (key, [modes[i].label for i in c], n_y, n_z)
        separable += [modes[i].label for i in c]
    bending = {f"bend_{d}.{i}" for d in "yz" for i in range(1, 5)}
    actuators = {lay.label_record(lay.state_label(lay.delta_name(g, d))).base for g in model.layout.gimbals
                 for d in lay.GIMBAL_AXES}
    assert bending | actuators <= set(separable), (key, sorted(separable))
    # the labeller's own vectors: each member of a degenerate labelled y/z pair in its own plane
    lam, labels, groups, S = shares(lm)
    plane = np.array([lay.label_plane(g) or "" for g in groups])
    y, z = S[plane == "y"].sum(axis=0), S[plane == "z"].sum(axis=0)
    at = {x: k for k, x in enumerate(labels) if lam[k].imag >= 0}
    pairs = []
    for x, k in at.items():
        other = lay.plane_partner(x)
        j = at.get(other)
        if j is None or lay.label_plane(x) != "y" or abs(lam[k] - lam[j]) > DEGENERATE_RTOL * abs(lam[k]):
            continue
        if y[k] + y[j] < PLANE_SHARE or z[k] + z[j] < PLANE_SHARE:
            continue                  # not a y/z pair (members of a multiplet of booster tanks)
        pairs.append((x, min(y[k], z[j]), abs(lam[k] - lam[j]) / abs(lam[k])))
        assert y[k] >= PLANE_SHARE and z[j] >= PLANE_SHARE, (key, x, other, y[k], z[k], y[j], z[j])
    print(f"\n{key}: {len(separable)} roots in degenerate y/z clusters; {len(pairs)} labelled pairs, least "
          f"own-plane share {min(q[1] for q in pairs):.4f}, largest split {max(q[2] for q in pairs):.2e}")
    assert {q[0] for q in pairs} >= {x for x in bending | actuators if lay.label_plane(x) == "y"}


@pytest.mark.parametrize("key", ["lift-off", "max q", "burnout"])
def test_elastic_roots_continue_their_free_free_modes(vehicle, model, cases, key):
    lm = cases[key]
    lam, _, groups, S = shares(lm)
    free = {sl: {f"{m.family}.{m.index}": m.frequency_hz
                 for m in rf.modes_at(vehicle, lm.time, n_per_family=FREE_FREE_COUNTS, slosh=sl).modes}
            for sl in (True, False)}
    elastic = [m for m in rf.eigenmodes(lm) if m.eigenvalue.imag > 0 and lay.label_kind(m.label) == lay.ELASTIC]
    assert len(elastic) == len(model.layout.modes)          # one labelled root per modal coordinate
    worst = (0.0, "")
    for m in elastic:
        r = lay.label_record(m.label)
        models = (True, False) if r.family == "axial" else (True,)
        f = m.frequency_hz
        f_ff = min((free[sl][r.base] for sl in models if r.base in free[sl]), key=lambda x: abs(f / x - 1.0),
                   default=None)
        assert f_ff is not None, (key, m.label)
        rel = f / f_ff - 1.0
        worst = max(worst, (abs(rel), m.label))
        assert abs(rel) <= FREQ_RTOL, (key, m.label, f, f_ff)
        k = int(np.argmin(np.abs(lam - m.eigenvalue)))
        assert r.base in groups, (key, m.label)
        g = groups.index(r.base)
        assert S[g, k] > 0.5 and S[g, k] == S[:, k].max(), (key, m.label, S[g, k])
    print(f"\n{key} (t = {lm.time:g} s): worst frequency deviation {worst[0]:.4f} ({worst[1]})")


@pytest.mark.parametrize("key", ["lift-off", "max q", "burnout"])
def test_cli_linearize_and_margins_tables_have_unique_labels(model, cases, key, capsys, monkeypatch):
    from rocketflex.cli import main

    def built(vehicle, variant="rigid-elastic-slosh", **kw):
        assert vehicle.name == model.vehicle.name and variant == model.variant and not kw
        return model

    monkeypatch.setattr("rocketflex.eom.model.build_model", built)
    t = str(cases[key].time)
    capsys.readouterr()
    assert main(["linearize", "--time", t, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    labels = [e["label"] for e in out["eigenvalues"] if e["imag"] >= 0]
    assert not duplicates(labels), (key, duplicates(labels))
    assert main(["linearize", "--time", t]) == 0
    rows = [ln.split()[0] for ln in capsys.readouterr().out.splitlines()[1:] if ln.startswith("  ")]
    assert len(rows) == len(labels) and not duplicates(rows), (key, duplicates(rows))
    assert main(["margins", "--time", t]) == 0
    table = capsys.readouterr().out.splitlines()
    start = next(i for i, ln in enumerate(table) if ln.startswith("mode")) + 1
    end = next((i for i in range(start, len(table)) if not table[i].strip()), len(table))   # the table ends at a
    rows = [ln.split()[0] for ln in table[start:end]]                                     # blank line (requirements)
    assert rows and not duplicates(rows), (key, duplicates(rows))
    assert main(["margins", "--time", t, "--json"]) == 0
    mg = json.loads(capsys.readouterr().out)
    assert not duplicates([m["label"] for m in mg["modes"]])


def test_report_eigen_table_keeps_planes_apart(model, cases):
    """The report merges only the repeated roots of identical hardware (the eight actuators): every other row
    keeps its unique label (no ``bend_*`` or ``slosh.* (x2)`` rows)."""
    from rocketflex.report import _grouped

    for key, lm in cases.items():
        sel = [m for m in rf.eigenmodes(lm) if m.eigenvalue.imag >= 0 and abs(m.eigenvalue) > 1e-6]
        rows = [label for label, _ in _grouped(sel)]
        assert not duplicates(rows), (key, duplicates(rows))
        merged = [x for x in rows if "*" in x]
        assert merged == [f"actuator.* (×{model.layout.n_gimbal})"], (key, merged)


def test_layout_records_every_signal_of_the_model(model, cases):
    """Every state, acceleration, input and output of the built model parses to a record of a known kind (names
    built by the model and by the layout agree with the layout's parser), with the plane, group and station the
    naming rules give (docs/architecture.md), and the layout's blocks hold what their names say."""
    L = model.layout
    for sig in (L.coords, L.speeds, L.accelerations, L.inputs, L.linear_states):
        assert len(sig.records) == len(sig)
        for r in sig.records:
            parsed = lay.state_record(r.name) if r.kind != lay.INPUT else lay.input_record(r.name)
            assert parsed == r and r.kind != lay.OTHER, r
    assert cases["max q"].states == L.linear_states.names
    for r in L.linear_states.records:               # a state and its label lie in one plane
        assert lay.label_record(r.label).kind != lay.OTHER and lay.label_record(r.label).plane == r.plane, r
    for block, quantity in (("eta", "eta"), ("slosh", "slosh"), ("delta", "delta"), ("v_b", "v_b"),
                            ("omega_b", "omega_b"), ("eta_dot", "eta_dot"), ("slosh_dot", "slosh_dot"),
                            ("delta_dot", "delta_dot")):
        names = L.states.names[L.block(block)]
        assert names and all(L.record(n).quantity == quantity for n in names), block
    records = lay.model_output_records(model)
    assert [r.name for r in records] == list(model.output_names)
    assert not [r.name for r in records if r.kind == lay.OTHER]
    by_name = {r.name: r for r in records}
    for name, plane in (("alpha", "y"), ("beta", "z"), ("q_alpha", "y"), ("att_err.z", "y"), ("omega_b.y", "z"),
                        ("force.aero.y", "y"), ("moment.aero.z", "y"), ("load.Mz.3", "y"), ("load.My.3", "z"),
                        ("disp.y.3", "y"), ("rot.z.3", "y"), ("load.N.3", None), ("force.total.x", None)):
        assert by_name[name].plane == plane, name
    for r in records:
        if r.group == "structure":
            assert r.station == pytest.approx(model.output_stations[r.index]), r
    for s in model.vehicle.sensors:
        for axis, plane in (("y", "z" if s.kind == "rate_gyro" else "y"), ("z", "y" if s.kind == "rate_gyro" else "z")):
            r = by_name[lay.sensor_name(s.name, axis)]
            assert r.station == s.station and r.plane == plane and r.group == "sensor." + s.name, r
    q_rows = [r for r in records if r.kind == lay.GENERALIZED_FORCE]
    assert {r.label for r in q_rows} == {lay.state_label(n) for n in L.coords.names[L.sl_eta]} | \
        {lay.state_label(n) for n in L.coords.names[L.sl_slosh]}
    for channel in ("pitch", "yaw", "roll"):
        for rows in lay.measurements(channel).values():
            assert set(rows) <= set(model.output_names)
