"""External modal data as the vehicle's modes (docs/modal-import.md, issue 13): the CSV path end to end.

* round trip: the default vehicle's own beam modes exported (``export_modes``) and imported back give the same
  coupled-model eigenvalues at max q for all four variants;
* a uniform free-free beam whose modes come from the closed form (Euler-Bernoulli bending, axial and torsion
  rods) gives the closed-form frequencies through ``rocketflex modes``, with unlabelled modes classified by
  their energy shares;
* bad files give one-line errors naming the file and what is wrong.
"""

from __future__ import annotations

import csv
import json
import math
import os

import numpy as np
import pytest

from rocketflex import load_vehicle
from rocketflex.analysis.linearize import linearize
from rocketflex.cli import main
from rocketflex.eom.model import VARIANTS, coupled_model
from rocketflex.guidance.trajectory import nominal_trajectory
from rocketflex.structure.imported import export_modes
from rocketflex.structure.modal_csv import CSV_COLUMNS

L, MPL, EI, EA, GJ, IP = 30.0, 1000.0, 2.0e9, 5.0e9, 1.0e9, 1000.0      # rocketflex/data/uniform_beam.toml
BETA_L = (4.730040744862704, 7.853204624095838, 10.995607838001671)       # free-free roots of cos cosh = 1


def _bending(n: int, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Free-free bending mode ``n`` (1-based): shape, slope d/ds, omega [rad/s]."""
    b = BETA_L[n - 1] / L
    bl = BETA_L[n - 1]
    sig = (math.cosh(bl) - math.cos(bl)) / (math.sinh(bl) - math.sin(bl))
    w = np.cosh(b * s) + np.cos(b * s) - sig * (np.sinh(b * s) + np.sin(b * s))
    dw = b * (np.sinh(b * s) - np.sin(b * s) - sig * (np.cosh(b * s) + np.cos(b * s)))
    return w, dw, b * b * math.sqrt(EI / MPL)


def beam_modes(stations) -> list[dict]:
    """Closed-form modes of the uniform beam: family label, frequency [Hz], generalized mass, rows."""
    s = np.asarray(stations, float)
    fine = np.linspace(0.0, L, 20001)
    out = []
    for n in (1, 2, 3):
        w, dw, om = _bending(n, s)
        wf = _bending(n, fine)[0]
        c = 1.0 / float(np.abs(wf).max())
        y = (c * wf) ** 2
        gm = float(MPL * np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(fine)))    # trapezoid (numpy 1 and 2)
        for plane in ("y", "z"):
            rows = np.zeros((s.size, 6))
            if plane == "y":
                rows[:, 1], rows[:, 5] = c * w, -c * dw         # th_z = -du_y/ds
            else:
                rows[:, 2], rows[:, 4] = c * w, c * dw          # th_y = +du_z/ds
            out.append({"family": "", "hz": om / (2 * math.pi), "gm": gm, "rows": rows})
    for n in (1, 2):
        k = n * math.pi / L
        rows = np.zeros((s.size, 6))
        rows[:, 0] = np.cos(k * s)
        out.append({"family": "axial", "hz": k * math.sqrt(EA / MPL) / (2 * math.pi), "gm": MPL * L / 2, "rows": rows})
        rows = np.zeros((s.size, 6))
        rows[:, 3] = np.cos(k * s)
        out.append({"family": "torsion", "hz": k * math.sqrt(GJ / IP) / (2 * math.pi), "gm": IP * L / 2,
                    "rows": rows})
    return out


def write_csv(path, modes, stations) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for j, m in enumerate(modes, 1):
            for s, r in zip(stations, m["rows"], strict=True):
                w.writerow([j, m["family"], repr(m["hz"]), repr(m["gm"]), 0.0, repr(float(s)),
                            *(repr(float(x)) for x in r)])


def beam_vehicle(tmp_path, slices: list[tuple[float, str]], liquid: str = "removed") -> str:
    """The uniform-beam vehicle file with a [modes] table of the given (time, csv file) slices."""
    from importlib import resources

    text = resources.files("rocketflex.data").joinpath("uniform_beam.toml").read_text()
    text += "\n[modes]\nslices = [\n" + "".join(
        f'  {{ time = {t!r}, file = "{f}", liquid = "{liquid}" }},\n' for t, f in slices) + "]\n"
    path = tmp_path / "beam.toml"
    path.write_text(text)
    return str(path)


STATIONS = np.linspace(0.0, L, 61)


# ----------------------------------------------------------------------------------------------- round trip
def test_round_trip_default_vehicle_all_variants(tmp_path):
    """Own modes exported to CSV and imported give the own coupled model's eigenvalues at max q: each
    eigenvalue within 1e-8 max(|lambda|, 1 rad/s) of one of the other model (measured: 5e-15 of the spectral
    radius), for the four variants. Three slices around max q keep the test short (the same code path as the
    full export: `rocketflex modes --export FILE.toml`)."""
    v = load_vehicle()
    traj = nominal_trajectory(v)
    t = float(traj.time_of_max_q)
    times = [t - 10.0, t, t + 10.0]
    export_modes(v, tmp_path / "own.toml", times=times)
    w = load_vehicle(tmp_path / "own.toml")
    assert w.modes is not None and {s.liquid for s in w.modes.slices} == {"frozen", "removed"}
    for variant in VARIANTS:
        ev = [np.linalg.eigvals(linearize(coupled_model(x, variant, traj, times=times), t, outputs=()).A)
              for x in (v, w)]
        assert ev[0].size == ev[1].size
        for a, b in (ev, ev[::-1]):
            gap = np.array([np.min(np.abs(b - x)) / max(abs(x), 1.0) for x in a])
            assert gap.max() <= 1e-8, (variant, gap.max())


# ----------------------------------------------------------------------------------------------- closed form
def test_closed_form_beam_through_modes_command(tmp_path, capsys):
    """The closed-form uniform beam, bending modes unlabelled: `rocketflex modes` lists the closed-form frequencies
    (passed through to 1e-12) with the families the energy shares give, and generalized masses of the vehicle's
    mass matrix within 5e-3 of the closed form: 61 stations mapped onto 100 elements, the axial and torsion
    shapes interpolated linearly between stations 0.5 m apart (measured 2.4e-3 for axial.2, bending 4e-6)."""
    modes = beam_modes(STATIONS)
    write_csv(tmp_path / "m.csv", modes, STATIONS)
    assert main(["modes", beam_vehicle(tmp_path, [(0.0, "m.csv")]), "--json"]) == 0
    fam = json.loads(capsys.readouterr().out)["families"]
    expect = {"bend_y": [m for m in modes[:6:2]], "bend_z": [m for m in modes[1:6:2]],
              "axial": modes[6::2], "torsion": modes[7::2]}
    for name, ms in expect.items():
        got = fam[name]
        assert [g["index"] for g in got] == list(range(1, len(ms) + 1))
        for g, m in zip(got, ms, strict=True):
            assert g["frequency_hz"] == pytest.approx(m["hz"], rel=1e-12)
            assert g["generalized_mass"] == pytest.approx(m["gm"], rel=5e-3)


# ----------------------------------------------------------------------------------------------- bad files
def _error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    return err


def test_bad_modal_files_one_line_errors(tmp_path, capsys):
    modes = beam_modes(STATIONS)
    cases = {}
    write_csv(tmp_path / "short.csv", [dict(m, rows=m["rows"][:21]) for m in modes], STATIONS[:21])
    cases["short.csv"] = "stations missing"
    mixed = [dict(m) for m in modes]
    mixed[2] = dict(mixed[2], rows=mixed[2]["rows"] + mixed[0]["rows"])
    write_csv(tmp_path / "mixed.csv", mixed, STATIONS)
    cases["mixed.csv"] = "not orthogonal"
    write_csv(tmp_path / "khz.csv", [dict(m, hz=m["hz"] * 2000 / modes[0]["hz"]) for m in modes], STATIONS)
    cases["khz.csv"] = "frequency"
    write_csv(tmp_path / "gm.csv", [dict(m, gm=1e-9) for m in modes], STATIONS)
    cases["gm.csv"] = "generalized mass"
    for command in ("modes", "check"):         # `check` reads the [modes] files as `modes` does
        for name, what in cases.items():
            err = _error(capsys, [command, beam_vehicle(tmp_path, [(0.0, name)])])
            assert name in err and what in err, (command, err)
        # a mode count that differs between slices
        write_csv(tmp_path / "m.csv", modes, STATIONS)
        write_csv(tmp_path / "fewer.csv", modes[:-1], STATIONS)
        err = _error(capsys, [command, beam_vehicle(tmp_path, [(0.0, "m.csv"), (5.0, "fewer.csv")])])
        assert "fewer.csv" in err and "9 modes" in err and "10" in err, (command, err)
        # a missing file
        err = _error(capsys, [command, beam_vehicle(tmp_path, [(0.0, "absent.csv")])])
        assert "absent.csv" in err and "no such modal file" in err, (command, err)
    # a vehicle without the mass model a variant needs: an error where that variant is built, not at `check`
    err = _error(capsys, ["modes", beam_vehicle(tmp_path, [(0.0, "m.csv")], liquid="frozen")])
    assert "liquid = 'removed'" in err, err
    assert main(["check", beam_vehicle(tmp_path, [(0.0, "m.csv"), (5.0, "m.csv")], liquid="frozen")]) == 0
    assert "ok: 2 modal slice file(s) read and checked" in capsys.readouterr().out


def test_nastran_without_pynastran_is_one_line_error(tmp_path, capsys):
    """A `format = "nastran"` slice in an install without pyNastran (the default one: the extra needs numpy < 2)."""
    import importlib.util

    if importlib.util.find_spec("pyNastran") is not None:
        pytest.skip("pyNastran is installed (tests/test_nastran.py covers the format)")
    text = open(beam_vehicle(tmp_path, [(0.0, "m.op2")])).read()
    path = tmp_path / "nastran.toml"
    path.write_text(text.replace('file = "m.op2"', 'file = "m.op2", format = "nastran", bdf = "m.bdf"'))
    for command in ("modes", "check"):
        err = _error(capsys, [command, str(path)])
        assert "m.op2" in err and "need pyNastran" in err and "rocketflex[nastran]" in err, (command, err)


def test_modes_export_toml_lists_the_same_modes(tmp_path, capsys):
    """`rocketflex modes VEHICLE --export FILE.toml` writes a vehicle that imports its own modes: `rocketflex modes`
    on it prints the same modes (frequencies to 1e-12, generalized masses to 1e-12) at a time between slices."""
    out = tmp_path / "ub.toml"
    assert main(["modes", "uniform-beam", "--export", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out and (tmp_path / "ub-removed-00.csv").is_file()
    lists = []
    for vehicle in ("uniform-beam", str(out)):
        assert main(["modes", vehicle, "--json", "--time", "3.3"]) == 0
        lists.append(json.loads(capsys.readouterr().out)["families"])
    for fam, own in lists[0].items():
        assert len(lists[1][fam]) == len(own)
        for a, b in zip(own, lists[1][fam], strict=True):
            assert b["index"] == a["index"]
            assert b["frequency_hz"] == pytest.approx(a["frequency_hz"], rel=1e-12)
            assert b["generalized_mass"] == pytest.approx(a["generalized_mass"], rel=1e-12)


def test_slices_tracked_by_mac(tmp_path):
    """Two slices whose files list the modes in another order and with flipped signs: tracking by MAC gives every
    slice the first slice's order, labels and signs (identical physics: identical shapes to 1e-12)."""
    from rocketflex.structure.build import modes_at

    modes = beam_modes(STATIONS)
    write_csv(tmp_path / "a.csv", modes, STATIONS)
    perm = [dict(m, rows=-m["rows"]) for m in reversed(modes)]
    write_csv(tmp_path / "b.csv", perm, STATIONS)
    v = load_vehicle(beam_vehicle(tmp_path, [(0.0, "a.csv"), (5.0, "b.csv")]))
    a, b = modes_at(v, 0.0), modes_at(v, 5.0)
    assert [m.label for m in a.modes] == [m.label for m in b.modes]
    np.testing.assert_allclose(b.shapes, a.shapes, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.omegas, a.omegas, rtol=1e-12)


def test_closed_form_beam_rigid_elastic_eigenvalues(tmp_path):
    """The imported closed-form beam in the rigid-elastic model (vacuum, no gravity, no engines: the modes do not
    couple): every mode gives the eigenvalue -zeta omega + i omega sqrt(1 - zeta^2) of its closed-form omega and the
    vehicle's damping ratio, within 1e-12 omega (measured 1e-15: the model's modal stiffness is omega^2 times the
    generalized mass its inertia uses)."""
    from rocketflex.eom.model import build_model

    modes = beam_modes(STATIONS)
    write_csv(tmp_path / "m.csv", modes, STATIONS)
    v = load_vehicle(beam_vehicle(tmp_path, [(0.0, "m.csv")], liquid="frozen"))
    model = build_model(v, "rigid-elastic", n_modes={"bend_y": 3, "bend_z": 3, "axial": 2, "torsion": 2})
    ev = np.linalg.eigvals(linearize(model, 5.0, outputs=()).A)
    for m in modes:
        om, zeta = 2 * math.pi * m["hz"], v.damping.as_dict()[m["family"] or "bend_y"]
        target = complex(-zeta * om, om * math.sqrt(1 - zeta * zeta))
        assert np.min(np.abs(ev - target)) <= 1e-12 * om, m


# ----------------------------------------------------------------------------------------------- degenerate pairs
def _unlabelled_csv(basis, path) -> None:
    """``basis`` as a modal CSV whose modes carry no family (classified on import, docs/modal-import.md, section 4)."""
    from rocketflex.structure.modal_csv import write_modal_csv

    write_modal_csv(basis, path)
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    col = rows[0].index("family")
    for r in rows[1:]:
        r[col] = ""
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)


def test_degenerate_pair_rotated_into_the_body_planes(tmp_path):
    """The default vehicle's own modes at max q with every y/z bending pair rotated by 30 deg within its plane
    pair (the arbitrary rotation an axisymmetric FEM returns) and no family labels: the imported modes come out
    planar again (the off-plane translation below 1e-9 of the in-plane one; measured 5.5e-12: the pair's own
    frequencies differ by 1.2e-12, so the energy rotation is exact to about that; before the rotation 0.5 = sin 30
    deg), each pair labelled bend_y and bend_z, and the coupled model (rigid-elastic-slosh at max q) has the
    eigenvalues of the unrotated pair within 1e-8 max(|lambda|, 1 rad/s), the CSV round trip's bound (measured
    2.8e-11)."""
    from dataclasses import replace

    from rocketflex.structure.basis import ModalBasis, Mode
    from rocketflex.structure.build import modes_at
    from rocketflex.vehicle.schema import ImportedModes, ModalSliceFile

    v = load_vehicle()
    traj = nominal_trajectory(v)
    t = float(traj.time_of_max_q)
    own = modes_at(v, t)
    shapes, bshapes, modes = own.shapes.copy(), own.booster_shapes.copy(), list(own.modes)
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    pairs = [(own.family("bend_y")[k], own.family("bend_z")[k]) for k in range(len(own.family("bend_z")))]
    for i, j in pairs:
        assert abs(own.modes[i].omega - own.modes[j].omega) <= 1e-9 * own.modes[i].omega    # degenerate
        shapes[i], shapes[j] = c * own.shapes[i] + s * own.shapes[j], -s * own.shapes[i] + c * own.shapes[j]
        bshapes[i], bshapes[j] = (c * own.booster_shapes[i] + s * own.booster_shapes[j],
                                  -s * own.booster_shapes[i] + c * own.booster_shapes[j])
        for k in (i, j):       # M-orthogonal pair: the rotated generalized mass is c^2 m_i + s^2 m_j
            m = own.modes[k]
            gm = (c * c if k == i else s * s) * own.modes[i].generalized_mass + \
                 (s * s if k == i else c * c) * own.modes[j].generalized_mass
            modes[k] = Mode(m.family, m.index, m.omega, m.damping_ratio, gm)
    rotated = ModalBasis(modes=tuple(modes), nodes=own.nodes, shapes=shapes, booster_shapes=bshapes,
                         s_ref=own.s_ref, booster_names=own.booster_names, booster_stations=own.booster_stations)
    vehicles = []
    for name, basis in (("plain", own), ("rotated", rotated)):
        _unlabelled_csv(basis, tmp_path / f"{name}.csv")
        sl = (ModalSliceFile(time=t, file=str(tmp_path / f"{name}.csv"), liquid="removed"),)
        vehicles.append(replace(v, modes=ImportedModes(slices=sl)))
    got = modes_at(vehicles[1], t)
    for fam, lateral, off in (("bend_y", 1, 2), ("bend_z", 2, 1)):
        assert len(got.family(fam)) == len(pairs)
        for j in got.family(fam):
            u = got.shapes[j]
            assert np.abs(u[:, off]).max() <= 1e-9 * np.abs(u[:, lateral]).max(), (fam, j)
    ev = [np.linalg.eigvals(linearize(coupled_model(x, "rigid-elastic-slosh", traj, times=[t]), t, outputs=()).A)
          for x in vehicles]
    for a, b in (ev, ev[::-1]):
        gap = np.array([np.min(np.abs(b - x)) / max(abs(x), 1.0) for x in a])
        assert gap.max() <= 1e-8, gap.max()


def test_a_rewritten_modal_file_is_read_again(tmp_path):
    """The shared modal caches key an imported-modes vehicle on its files' size and modification time as well as
    on the vehicle (which holds only their paths): the same vehicle built again after its modal file was rewritten
    with other frequencies (here every one scaled by 1.1) has the new modes, not the cached ones."""
    from rocketflex.structure.build import modes_at

    modes = beam_modes(STATIONS)
    write_csv(tmp_path / "m.csv", modes, STATIONS)
    v = load_vehicle(beam_vehicle(tmp_path, [(0.0, "m.csv")]))
    first = np.array(modes_at(v, 0.0).omegas)
    st = (tmp_path / "m.csv").stat()
    write_csv(tmp_path / "m.csv", [m | {"hz": 1.1 * m["hz"]} for m in modes], STATIONS)
    os.utime(tmp_path / "m.csv", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))   # a later write, whatever the clock
    again = np.array(modes_at(v, 0.0).omegas)
    assert again == pytest.approx(1.1 * first, rel=1e-12)
