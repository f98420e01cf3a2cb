"""NASTRAN results as imported modes (docs/modal-import.md, section 6), through pyNastran.

Skipped without pyNastran (the optional extra ``rocketflex[nastran]``, which needs numpy < 2); `.ci/run` runs this
file in a venv of its own with ``pip install -e '.[nastran,test]'``. pyNastran 1.4.1's OP2 writer stores single
precision and no eigenvalue table, so what a written OP2 gives back is the float32 rounding of its input
(relative 6e-8): the tolerances below are derived from that, not the 1e-8 of the CSV round trip.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("pyNastran")

from test_imported import STATIONS, beam_modes  # noqa: E402

from rocketflex import load_vehicle  # noqa: E402
from rocketflex.cli import main  # noqa: E402
from rocketflex.structure.basis import ModalBasis, Mode  # noqa: E402
from rocketflex.structure.nastran import write_nastran_modes  # noqa: E402

#: float32 keeps 24 bits: a relative rounding of 2^-24 = 6e-8 per value; a frequency from the stored eigenvalue
#: omega^2 carries half of it, the Hermite mapping and the energy-share normalisation a few roundings more
FLOAT32 = 2.0 ** -24


def _beam_basis() -> ModalBasis:
    modes = beam_modes(STATIONS)
    return ModalBasis(modes=tuple(Mode("axial", j + 1, 2 * math.pi * m["hz"], 0.0, m["gm"])
                                  for j, m in enumerate(modes)),
                      nodes=STATIONS, shapes=np.stack([m["rows"] for m in modes]))


def _vehicle(tmp_path, op2: str, bdf: str, liquid: str = "removed") -> str:
    from importlib import resources

    text = resources.files("rocketflex.data").joinpath("uniform_beam.toml").read_text()
    text += (f'\n[modes]\nslices = [{{ time = 0.0, file = "{op2}", bdf = "{bdf}", format = "nastran", '
             f'liquid = "{liquid}" }}]\n')
    path = tmp_path / "beam.toml"
    path.write_text(text)
    return str(path)


def test_closed_form_beam_from_op2(tmp_path, capsys):
    """The closed-form uniform beam written as OP2 + BDF with pyNastran: `rocketflex modes` lists the closed-form
    frequencies to 4 float32 roundings, every mode classified into its family by energy share."""
    write_nastran_modes(_beam_basis(), tmp_path / "beam.op2", tmp_path / "beam.bdf")
    assert main(["modes", _vehicle(tmp_path, "beam.op2", "beam.bdf"), "--json"]) == 0
    fam = json.loads(capsys.readouterr().out)["families"]
    modes = beam_modes(STATIONS)
    expect = {"bend_y": modes[:6:2], "bend_z": modes[1:6:2], "axial": modes[6::2], "torsion": modes[7::2]}
    for name, ms in expect.items():
        assert len(fam[name]) == len(ms)
        for g, m in zip(fam[name], ms, strict=True):
            assert g["frequency_hz"] == pytest.approx(m["hz"], rel=4 * FLOAT32)


def test_default_vehicle_round_trip_through_op2(tmp_path):
    """The default vehicle's own modes exported as OP2/BDF slices (`export_modes(..., fmt="nastran")`) and imported
    back: coupled-model eigenvalues at max q, rigid-elastic and rigid-elastic-slosh, within 1e-6 max(|lambda|,
    1 rad/s) of the own model's. The float32 rounding of shapes and eigenvalues (6e-8) is what differs; measured
    1.9e-8 and 2.7e-8 (printed), so the bound leaves a factor 37 for other platforms' rounding."""
    from rocketflex.analysis.linearize import linearize
    from rocketflex.eom.model import coupled_model
    from rocketflex.guidance.trajectory import nominal_trajectory
    from rocketflex.structure.imported import export_modes

    v = load_vehicle()
    traj = nominal_trajectory(v)
    t = float(traj.time_of_max_q)
    times = [t - 10.0, t, t + 10.0]
    export_modes(v, tmp_path / "own.toml", times=times, fmt="nastran")
    w = load_vehicle(tmp_path / "own.toml")
    assert {s.format for s in w.modes.slices} == {"nastran"}
    for variant in ("rigid-elastic", "rigid-elastic-slosh"):
        ev = [np.linalg.eigvals(linearize(coupled_model(x, variant, traj, times=times), t).A) for x in (v, w)]
        gap = max(np.min(np.abs(b - x)) / max(abs(x), 1.0) for a, b in (ev, ev[::-1]) for x in a)
        print(variant, "largest relative eigenvalue change", gap)
        assert gap <= 1e-6, (variant, gap)


def test_missing_grid_is_one_line_error(tmp_path, capsys):
    """A bulk-data grid without an eigenvector names the OP2 and the grid."""
    write_nastran_modes(_beam_basis(), tmp_path / "beam.op2", tmp_path / "beam.bdf")
    extra = "GRID      999999              3.      0.      0.\nENDDATA"
    text = (tmp_path / "beam.bdf").read_text().replace("ENDDATA", extra)
    (tmp_path / "more.bdf").write_text(text)
    assert main(["modes", _vehicle(tmp_path, "beam.op2", "more.bdf")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "beam.op2" in err and "grid 999999" in err, err


def _write_punch(basis: ModalBasis, path) -> None:
    """The punch layout of NASTRAN (rocketflex/structure/nastran.py, read_punch): E13.6 values, sequence numbers."""
    T = np.array([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])          # body axes in basic, axis = "x"
    lines = ["$TITLE   = CLOSED-FORM BEAM", "$EIGENVECTOR", "$REAL OUTPUT", "$SUBCASE ID =           1"]
    for j, om in enumerate(basis.omegas):
        lines.append(f"$EIGENVALUE = {om * om:15.7E}  MODE = {j + 1:6d}")
        for i in range(basis.nodes.size):
            t, r = basis.shapes[j, i, :3] @ T, basis.shapes[j, i, 3:] @ T
            lines.append(f"{i + 1:10d}{'G':>8s}" + "".join(f"{x:18.6E}" for x in t))         # I10, A8, 3E18.6
            lines.append(f"{'-CONT-':<18s}" + "".join(f"{x:18.6E}" for x in r))
    assert max(map(len, lines)) <= 72
    path.write_text("".join(f"{ln:<72s}{k + 1:8d}\n" for k, ln in enumerate(lines)))


def test_closed_form_beam_from_punch(tmp_path, capsys):
    """The closed-form beam as a NASTRAN punch file (7 significant digits per value, eigenvalues 8): `rocketflex
    modes` lists the closed-form frequencies to 1e-7 (the E15.7 eigenvalue: 5e-8 relative, half in frequency)."""
    basis = _beam_basis()
    write_nastran_modes(basis, tmp_path / "beam.op2", tmp_path / "beam.bdf")       # the grids
    _write_punch(basis, tmp_path / "beam.pch")
    text = open(_vehicle(tmp_path, "beam.pch", "beam.bdf")).read().replace('format = "nastran"', 'format = "punch"')
    (tmp_path / "punch.toml").write_text(text)
    assert main(["modes", str(tmp_path / "punch.toml"), "--json"]) == 0
    fam = json.loads(capsys.readouterr().out)["families"]
    modes = beam_modes(STATIONS)
    expect = {"bend_y": modes[:6:2], "bend_z": modes[1:6:2], "axial": modes[6::2], "torsion": modes[7::2]}
    for name, ms in expect.items():
        assert [g["frequency_hz"] for g in fam[name]] == pytest.approx([m["hz"] for m in ms], rel=1e-7)
