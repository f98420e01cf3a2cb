r"""Exchange of modal bases as CSV tables (import of modes computed by another FEM code, export).

One row per station per mode, SI units, body axes and the conventions of docs/structure.md, section 1; the
layout is documented in :func:`read_modal_csv` and docs/structure.md, section 11.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .basis import DOF_NAMES, ModalBasis, Mode
from .families import FAMILIES

__all__ = ["CSV_COLUMNS", "read_modal_csv", "read_modal_table", "write_modal_csv"]


#: Required CSV columns (see :func:`read_modal_csv`).
CSV_COLUMNS: tuple[str, ...] = (
    "mode_id",
    "family",
    "frequency_hz",
    "generalized_mass",
    "damping_ratio",
    "station",
    *DOF_NAMES,
)
_CSV_OPTIONAL: tuple[str, ...] = ("family_index", "body")


def write_modal_csv(basis: ModalBasis, path) -> None:
    """Write a modal basis to CSV (layout documented in :func:`read_modal_csv`).

    Values are written with 17 significant digits, so a round trip is exact.  Energy shares are not
    written.

    Parameters
    ----------
    basis : ModalBasis
    path : str or os.PathLike
    """
    header = list(CSV_COLUMNS) + list(_CSV_OPTIONAL)
    from rocketflex.files import atomic_path

    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for j, m in enumerate(basis.modes):
            head = [j + 1, m.family, repr(m.frequency_hz), repr(m.generalized_mass), repr(m.damping_ratio)]
            for i, s in enumerate(basis.nodes):
                w.writerow(head + [repr(float(s))] + [repr(float(v)) for v in basis.shapes[j, i]]
                           + [m.index, "core"])
            for b, name in enumerate(basis.booster_names):
                w.writerow(head + [repr(float(basis.booster_stations[b]))]
                           + [repr(float(v)) for v in basis.booster_shapes[j, b]] + [m.index, name])


def read_modal_csv(path, s_ref: float = 0.0) -> ModalBasis:
    """Read a modal basis from CSV.

    Layout: a header row, then one row per station per mode.  Required columns (any order):
    ``mode_id, family, frequency_hz, generalized_mass, damping_ratio, station, u_x, u_y, u_z, th_x,
    th_y, th_z``; units SI (Hz, kg, m, rad), components in body axes with the conventions of this
    module.  Optional columns: ``body`` (``core`` -- the default -- or a booster name; booster rows
    give the shape of the booster centre of gravity at ``station`` = its CG station) and
    ``family_index`` (1-based index within the family; default: order of ``mode_id`` within the
    family).  Every mode must list the same core stations (any row order); ``family``,
    ``frequency_hz``, ``generalized_mass``, ``damping_ratio`` and ``family_index`` must be constant
    within a mode.  Modes are ordered by ``mode_id``.

    Parameters
    ----------
    path : str or os.PathLike
    s_ref : float
        Reference station of the body x axis for the returned basis.

    Returns
    -------
    ModalBasis
        With empty :attr:`Mode.energy_shares`.

    Raises
    ------
    ValueError
        On any malformed content; the message names the file, the (1-based) row and the column.
    """
    return read_modal_table(path, s_ref)[0]


def read_modal_table(path, s_ref: float = 0.0, require_family: bool = True) -> tuple[ModalBasis, tuple[bool, ...]]:
    """Read a modal basis from CSV (:func:`read_modal_csv`), optionally with unlabelled modes.

    With ``require_family=False`` an empty ``family`` field (or ``auto``) marks a mode as unlabelled: it is
    returned with the placeholder family ``axial`` and ``False`` in the second result, for the caller to
    classify (:mod:`rocketflex.structure.imported` does it by energy shares).

    Returns
    -------
    basis : ModalBasis
    labelled : tuple of bool
        Per mode, whether the file gave its family.
    """
    path = Path(path)

    def err(row: int, col: str, msg: str) -> ValueError:
        return ValueError(f"{path}: row {row}, column '{col}': {msg}")

    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    col = _header_columns(rows, err)
    per_mode: dict[int, dict] = {}
    for r, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        _add_row(per_mode, r, row, col, err, require_family)
    if not per_mode:
        raise err(2, "<data>", "no data rows")
    return _modal_basis(per_mode, err, s_ref)


def _header_columns(rows: list[list[str]], err) -> dict[str, int]:
    """Column index of each header name; checks the header and that there are data rows."""
    if not rows:
        raise err(1, "<header>", "empty file")
    header = [h.strip() for h in rows[0]]
    for col in CSV_COLUMNS:
        if col not in header:
            raise err(1, col, "required column missing from header")
    unknown = [h for h in header if h not in CSV_COLUMNS and h not in _CSV_OPTIONAL]
    if unknown:
        raise err(1, unknown[0], "unknown column")
    if len(set(header)) != len(header):
        raise err(1, "<header>", "duplicate column names")
    col = {h: i for i, h in enumerate(header)}
    if len(rows) < 2:
        raise err(2, "<data>", "no data rows")
    return col


def _add_row(per_mode: dict[int, dict], r: int, row: list[str], col: dict[str, int], err,
             require_family: bool = True) -> None:
    """Check data row ``r`` and add it to its mode's record in ``per_mode``."""
    if len(row) != len(col):
        raise err(r, "<row>", f"{len(row)} fields, header has {len(col)}")

    def num(name: str) -> float:
        txt = row[col[name]].strip()
        try:
            v = float(txt)
        except ValueError:
            raise err(r, name, f"cannot parse {txt!r} as a number") from None
        if not math.isfinite(v):
            raise err(r, name, f"non-finite value {txt!r}")
        return v

    mid_f = num("mode_id")
    if mid_f != int(mid_f) or mid_f < 0:
        raise err(r, "mode_id", f"not a non-negative integer: {row[col['mode_id']]!r}")
    mid = int(mid_f)
    fam = row[col["family"]].strip()
    if not require_family and fam in ("", "auto"):
        fam = ""
    elif fam not in FAMILIES:
        raise err(r, "family", f"unknown family {fam!r}; expected one of {FAMILIES}")
    f_hz, gm, zeta = num("frequency_hz"), num("generalized_mass"), num("damping_ratio")
    if f_hz < 0:
        raise err(r, "frequency_hz", "negative frequency")
    if gm <= 0:
        raise err(r, "generalized_mass", "generalized mass must be positive")
    if zeta < 0:
        raise err(r, "damping_ratio", "negative damping ratio")
    fidx = None
    if "family_index" in col:
        fi = num("family_index")
        if fi != int(fi) or fi < 1:
            raise err(r, "family_index", "not a positive integer")
        fidx = int(fi)
    body = row[col["body"]].strip() if "body" in col else "core"
    if not body:
        raise err(r, "body", "empty body name")
    station = num("station")
    vals = np.array([num(c) for c in DOF_NAMES])
    scalars = {"family": fam, "frequency_hz": f_hz, "generalized_mass": gm,
               "damping_ratio": zeta, "family_index": fidx}
    if mid not in per_mode:
        per_mode[mid] = {"scalars": scalars, "core": {}, "boost": {}, "row": r}
    else:
        ref = per_mode[mid]["scalars"]
        for key, v in scalars.items():
            if v != ref[key]:
                raise err(r, key, f"value {v!r} differs from earlier rows of mode {mid} ({ref[key]!r})")
    if body == "core":
        if station in per_mode[mid]["core"]:
            raise err(r, "station", f"duplicate station {station!r} for mode {mid}")
        per_mode[mid]["core"][station] = vals
    else:
        if body in per_mode[mid]["boost"]:
            raise err(r, "body", f"duplicate booster {body!r} for mode {mid}")
        per_mode[mid]["boost"][body] = (station, vals, r)


def _modal_basis(per_mode: dict[int, dict], err, s_ref: float) -> tuple[ModalBasis, tuple[bool, ...]]:
    """The basis of the parsed modes, ordered by ``mode_id``; checks that all modes list the same stations."""
    mids = sorted(per_mode)
    first = per_mode[mids[0]]
    nodes = np.array(sorted(first["core"]))
    if nodes.size < 2:
        raise err(2, "station", "fewer than two core stations")
    bnames = list(first["boost"])
    bstations = np.array([first["boost"][n][0] for n in bnames])
    shapes = np.empty((len(mids), nodes.size, 6))
    bshapes = np.empty((len(mids), len(bnames), 6))
    modes = []
    labelled: list[bool] = []
    counters: dict[str, int] = {}
    for j, mid in enumerate(mids):
        d = per_mode[mid]
        if set(d["core"]) != set(nodes.tolist()):
            raise err(d["row"], "station",
                      f"mode {mid} (first row {d['row']}) does not list the same core stations as mode {mids[0]}")
        if set(d["boost"]) != set(bnames):
            raise err(d["row"], "body",
                      f"mode {mid} (first row {d['row']}) does not list the same boosters as mode {mids[0]}")
        for i, s in enumerate(nodes):
            shapes[j, i] = d["core"][s]
        for b, name in enumerate(bnames):
            st, vals, r = d["boost"][name]
            if st != bstations[b]:
                raise err(r, "station", f"booster {name!r} station differs between modes")
            bshapes[j, b] = vals
        sc = d["scalars"]
        counters[sc["family"]] = counters.get(sc["family"], 0) + 1
        idx = sc["family_index"] if sc["family_index"] is not None else counters[sc["family"]]
        labelled.append(bool(sc["family"]))
        modes.append(Mode(family=sc["family"] or "axial", index=idx, omega=2.0 * math.pi * sc["frequency_hz"],
                          damping_ratio=sc["damping_ratio"], generalized_mass=sc["generalized_mass"],
                          energy_shares={}))
    return (ModalBasis(modes=tuple(modes), nodes=nodes, shapes=shapes, booster_shapes=bshapes, s_ref=s_ref,
                       booster_names=tuple(bnames), booster_stations=bstations), tuple(labelled))
