"""From a Vehicle at a time of flight to its finite-element beam model and modal time slices.

Mass bookkeeping (docs/structure.md, section 2, "The vehicle's beam model"):

* beam segments: distributed mass, rotary and polar inertia per length;
* point masses on the axis, with their inertias;
* core engines: a point mass at the gimbal node with a rigid arm to the engine CG (gimbal locked for the
  modes); booster engines belong to their booster's rigid body;
* each core tank's liquid: laterally the analog's fixed mass m0 at its station with the analog's pitch
  inertia and no polar inertia; axially the whole liquid (m0 plus every slosh mass at its station).
  With ``slosh=False`` (the rigid and rigid-elastic variants) the slosh masses are frozen at their rest
  stations and enter laterally too;
* boosters: one rigid body each, with dry mass, engine and the fixed masses of its tanks (the booster's
  slosh masses are dynamic degrees of freedom relative to the booster, or frozen in it with slosh=False).

Shared modal results. The modes of one vehicle at one time depend only on the vehicle, the time, the modes per
family, the slosh flag and the apparent axial acceleration (the mass model is the vehicle's own
:class:`~rocketflex.vehicle.mass.MassModel`). :func:`modes_at` and :func:`tracked_slices` (so also
:func:`modal_slices` and every model built by :func:`rocketflex.eom.model.build_model`) therefore keep their
results in a small per-process cache keyed on exactly these inputs (the vehicle is a frozen, hashable dataclass
compared by value; of a vehicle with imported modes, which holds only the paths of its modal files, also the size
and modification time of each file, so that a file rewritten in the same process is read again), and a report, a
study or a command that asks for the same modes again gets the same objects without a new eigen solve. The
results are shared, so they are read-only: the arrays of
:class:`~rocketflex.structure.basis.ModalBasis`, :class:`~rocketflex.structure.tracking.ModalSlices`,
:class:`~rocketflex.structure.model.BeamFE` and the slosh models are not writeable, and the few Python containers
inside (a mode's ``energy_shares``) must not be changed either. A call with a mass model of another kind or
vehicle is computed and not kept. :func:`clear_modal_cache` empties the cache, :func:`modal_cache_info` counts
its hits, :func:`rocketflex.structure.freefree.solve_count` the eigen solves. Warnings a computation issued are
issued again when its result is reused.
"""

from __future__ import annotations

import os
import threading
import warnings
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from rocketflex.errors import VehicleError
from rocketflex.slosh.tanks import TankState, tank_states
from rocketflex.structure.assembly import booster_mechanisms
from rocketflex.structure.basis import ModalBasis
from rocketflex.structure.families import generalized_mass_unit
from rocketflex.structure.freefree import free_free_modes
from rocketflex.structure.mesh import MERGE_FRACTION, refine_nodes
from rocketflex.structure.model import AttachmentFE, BeamFE, PointMassFE, RigidBodyFE
from rocketflex.structure.slices import free_free_slices
from rocketflex.structure.tracking import ModalSlices
from rocketflex.vehicle.mass import MassModel, Part, combine, radial_position
from rocketflex.vehicle.schema import Vehicle

DEFAULT_MODES = {"bend_y": 4, "bend_z": 4, "torsion": 2, "axial": 2, "booster": 3}


def point_mass_items(vehicle: Vehicle, tanks: tuple[TankState, ...], slosh: bool
                     ) -> list[tuple[str, PointMassFE]]:
    """The core's lumped masses, tagged ``point:<name>``, ``engine:<name>``, ``fixed:<tank>``, ``slosh:<tank>:<k>``.

    The finite-element model lumps all of them; the equations of motion take the gimballed engines and (with
    slosh) the slosh masses out as bodies of their own and keep the rest as structure particles.
    """
    items: list[tuple[str, PointMassFE]] = []
    for p in vehicle.point_masses:
        items.append((f"point:{p.name}",
                      PointMassFE(p.station, p.mass, p.mass, 0.5 * (p.inertia[1] + p.inertia[2]), p.inertia[0])))
    for e in vehicle.engines:
        if e.body != "core":
            continue
        y, z = radial_position(e.radial_offset, e.azimuth_deg)
        items.append((f"engine:{e.name}",
                      PointMassFE(e.station, e.mass, e.mass, e.inertia_cg, 0.0, offset=(-e.arm, y, z))))
    for ts in tanks:
        if ts.tank.body != "core":
            continue
        m = ts.model
        items.append((f"fixed:{ts.name}",
                      PointMassFE(ts.fixed_station, m.fixed_mass, m.fixed_mass, m.fixed_inertia, 0.0)))
        for k, (mn, sn) in enumerate(zip(m.slosh_masses, ts.slosh_stations, strict=True)):
            items.append((f"slosh:{ts.name}:{k + 1}",
                          PointMassFE(float(sn), 0.0 if slosh else float(mn), float(mn), 0.0, 0.0)))
    return items


def reference_station(vehicle: Vehicle, mass_model: MassModel | None = None) -> float:
    """Body-frame origin station: the vehicle's ``s_ref`` or its lift-off CG."""
    if vehicle.s_ref is not None:
        return vehicle.s_ref
    return (mass_model or MassModel(vehicle)).at(0.0).cg_station


def merge_tolerance(vehicle: Vehicle) -> float:
    """Stations closer than this become one node: :data:`MERGE_FRACTION` of the nominal element length."""
    return MERGE_FRACTION * vehicle.length / vehicle.beam_elements


def core_nodes(vehicle: Vehicle, extra: list[float]) -> np.ndarray:
    """Core node stations: the segment ends, then the ``extra`` stations in order of priority, then subdivision.

    Segment ends are always nodes (the element properties are constant per element).  An extra station within
    :func:`merge_tolerance` of a node or of an earlier extra station is not made a node (docs/structure.md,
    section 2): its items stay at their exact station and reach the nearby node through the shape functions.
    """
    length = vehicle.length
    base = np.unique(np.concatenate([[s.start for s in vehicle.segments], [length]]))
    return refine_nodes(base, list(dict.fromkeys(float(s) for s in extra)), length / vehicle.beam_elements,
                        merge_tol=merge_tolerance(vehicle))


def beam_model(vehicle: Vehicle, t: float, axial_accel: float = 0.0, slosh: bool = True,
               mass_model: MassModel | None = None, tanks: tuple[TankState, ...] | None = None) -> BeamFE:
    """The finite-element model of ``vehicle`` at time ``t`` (see the module docstring for the masses)."""
    mm = mass_model or MassModel(vehicle)
    tanks = tanks if tanks is not None else tank_states(vehicle, t, axial_accel, mm)
    s_ref = reference_station(vehicle, mm)
    points = [pm for _, pm in point_mass_items(vehicle, tanks, slosh)]
    booster_parts: dict[str, list[Part]] = {b.name: [] for b in vehicle.boosters}
    for ts in tanks:
        m = ts.model
        if ts.tank.body != "core":
            y, z = ts.position_yz
            booster_parts[ts.tank.body].append(
                Part(ts.name, "liquid", m.fixed_mass, (ts.fixed_station, y, z),
                     (0.0, m.fixed_inertia, m.fixed_inertia)))
            if not slosh:
                for mn, sn in zip(m.slosh_masses, ts.slosh_stations, strict=True):
                    booster_parts[ts.tank.body].append(Part(ts.name, "slosh", float(mn), (float(sn), y, z), (0, 0, 0)))
    boosters = []
    for b in vehicle.boosters:
        y, z = radial_position(b.radial_offset, b.azimuth_deg)
        parts = [Part(b.name, "booster", b.dry_mass, (b.dry_cg_station, y, z), b.dry_inertia)]
        for e in vehicle.engines:
            if e.body == b.name:
                ey, ez = radial_position(e.radial_offset, e.azimuth_deg)
                parts.append(Part(e.name, "engine", e.mass, (e.cg_station, y + ey, z + ez),
                                  (0.0, e.inertia_cg, e.inertia_cg)))
        mp = combine(tuple(parts + booster_parts[b.name]))
        inertia = np.diag(mp.inertia)
        atts = tuple(AttachmentFE(a.station, a.stiffness, 0.5 * _core_diameter(vehicle, a.station),
                                  a.rotational_stiffness) for a in b.attachments)
        boosters.append(RigidBodyFE(b.name, mp.mass, (inertia[0], inertia[1], inertia[2]), mp.cg_station,
                                    b.radial_offset, b.azimuth_deg, atts))
    # nodes at time-invariant stations only, so every time slice has the same mesh (MAC tracking); the
    # moving liquid masses are distributed to the nodes by the element shape functions.  Order = priority
    # when two stations merge: load entries (engines, booster joints) first, the reference station last
    # (it is only a number in the equations, never looked up as a node).
    extra = [e.station for e in vehicle.engines if e.body == "core"]
    extra += [a.station for b in vehicle.boosters for a in b.attachments]
    extra += [p.station for p in vehicle.point_masses]
    extra += [t.start for t in vehicle.tanks if t.body == "core"] + [t.end for t in vehicle.tanks if t.body == "core"]
    extra += [s.station for s in vehicle.sensors] + [s_ref]
    nodes = core_nodes(vehicle, extra)
    seg_props = _element_properties(vehicle, nodes)
    beam = BeamFE(nodes=nodes, point_masses=tuple(points), boosters=tuple(boosters), s_ref=s_ref, **seg_props)
    _check_connected(vehicle, beam)
    return beam


def _check_connected(vehicle: Vehicle, beam: BeamFE) -> None:
    """A booster whose joints leave it a free motion (zero-frequency mode) is a vehicle error naming it."""
    _raise_mechanisms(vehicle, dict(booster_mechanisms(beam)))


def check_booster_joints(vehicle: Vehicle) -> None:
    """Raise :class:`VehicleError` if a booster's joints leave it a free motion, from the geometry alone.

    The same test as :func:`beam_model` makes (:func:`~rocketflex.structure.assembly.booster_mechanisms`: the
    null space of the booster's stiffness against a fixed core), made when the file is loaded
    (:func:`rocketflex.vehicle.io.load_vehicle`) so that ``check`` rejects such a vehicle. The null space depends
    on the joints' positions and springs only, not on the booster's mass or CG (a rigid body's kinematics), so
    the booster's dry CG stands for its CG here.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.

    Raises
    ------
    VehicleError
        On ``boosters[i].attachments[0].rotational_stiffness`` of the first free booster.
    """
    if not vehicle.boosters:
        return
    boosters = tuple(
        RigidBodyFE(b.name, b.dry_mass, (1.0, 1.0, 1.0), b.dry_cg_station, b.radial_offset, b.azimuth_deg,
                    tuple(AttachmentFE(a.station, a.stiffness, 0.5 * _core_diameter(vehicle, a.station),
                                       a.rotational_stiffness) for a in b.attachments))
        for b in vehicle.boosters)
    geometry = type("BoosterGeometry", (), {"s_ref": 0.0, "boosters": boosters})   # what booster_mechanisms reads
    _raise_mechanisms(vehicle, dict(booster_mechanisms(geometry)))


def _raise_mechanisms(vehicle: Vehicle, mech: dict[str, int]) -> None:
    if not mech:
        return
    i, b = next((i, b) for i, b in enumerate(vehicle.boosters) if b.name in mech)
    others = [n for n in mech if n != b.name]
    also = f" (also {', '.join(repr(n) for n in others)})" if others else ""
    raise VehicleError(
        f"boosters[{i}].attachments[0].rotational_stiffness", b.attachments[0].rotational_stiffness,
        f"a non-zero axial component at one of the joints of booster {b.name!r}{also}: with point joints only "
        f"it can turn freely about the line through them ({mech[b.name]} zero-frequency motion)")


def _core_diameter(vehicle: Vehicle, s: float) -> float:
    for seg in vehicle.segments:
        if seg.start <= s <= seg.end:
            w = (s - seg.start) / seg.length
            return (1 - w) * seg.diameter + w * seg.diameter_aft
    return vehicle.segments[-1].diameter_aft


def _element_properties(vehicle: Vehicle, nodes: np.ndarray) -> dict[str, np.ndarray]:
    mids = 0.5 * (nodes[:-1] + nodes[1:])
    index = np.searchsorted([s.end for s in vehicle.segments], mids)
    index = np.clip(index, 0, len(vehicle.segments) - 1)
    segs = [vehicle.segments[i] for i in index]
    return {
        "mass_per_length": np.array([s.mass_per_length for s in segs]),
        "ei_y": np.array([s.ei_y for s in segs]),
        "ei_z": np.array([s.ei_z for s in segs]),
        "gj": np.array([s.gj for s in segs]),
        "ea": np.array([s.ea for s in segs]),
        "rotary_inertia_per_length": np.array([s.rotary_inertia_per_length for s in segs]),
        "polar_inertia_per_length": np.array([s.polar_inertia for s in segs]),
    }


# ----------------------------------------------------------------------------------------------- modes
def modes_at(vehicle: Vehicle, t: float = 0.0, n_per_family: dict[str, int] | None = None, slosh: bool = True,
             mass_model: MassModel | None = None, axial_accel: float = 0.0) -> ModalBasis:
    """Free-free modal basis of ``vehicle`` at time ``t``.

    Shared (see "Shared modal results" in the module docstring): a second call with the same vehicle, time,
    modes per family, ``slosh`` and ``axial_accel`` returns the first call's basis without solving again.
    Treat it as read-only (its arrays are).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    t : float
        Time of flight [s] (sets the propellant loads).
    n_per_family : dict of str to int, optional
        Modes kept per family (``bend_y``, ``bend_z``, ``torsion``, ``axial``, ``booster``); default
        :data:`DEFAULT_MODES` (the booster family only on a vehicle with boosters).
    slosh : bool
        True (default): the slosh masses are taken out of the beam (the rigid-elastic-slosh model's basis);
        False: the liquid is frozen into it (the rigid-elastic model's basis).
    mass_model : MassModel, optional
        The vehicle's mass model, if already built.
    axial_accel : float
        Apparent axial acceleration [m/s^2] of the tanks' slosh analogs (:func:`rocketflex.tank_states`).

    Returns
    -------
    ModalBasis
        Free-free elastic modes (circular frequencies [rad/s], shapes per unit modal coordinate [m, rad]).
    """
    counts = mode_counts(vehicle, n_per_family)
    key = (vehicle, float(t), tuple(counts.items()), bool(slosh), float(axial_accel), modal_files_signature(vehicle))

    def compute() -> ModalBasis:
        if vehicle.modes is not None and sum(counts.values()):       # external modes (docs/modal-import.md)
            from rocketflex.structure.imported import imported_slices

            mm = mass_model or MassModel(vehicle)
            return imported_slices(vehicle, [t], counts, slosh,
                                   lambda tt: beam_model(vehicle, tt, axial_accel, slosh, mm),
                                   merge_tolerance(vehicle)).at(float(t))
        return _basis(beam_model(vehicle, t, axial_accel, slosh, mass_model), counts, vehicle)

    return _MODES.get(key, compute, _shared_mass_model(vehicle, mass_model))


def mode_counts(vehicle: Vehicle, n_per_family: dict[str, int] | None = None) -> dict[str, int]:
    """Modes per family, without the booster family on a vehicle that has no boosters."""
    counts = dict(DEFAULT_MODES if n_per_family is None else n_per_family)
    if not vehicle.boosters:
        counts.pop("booster", None)
    return counts


def slice_times(vehicle: Vehicle, n: int = 16, t_final: float | None = None) -> np.ndarray:
    """``n`` times spread over ``[0, t_final]`` (default :attr:`Vehicle.t_final`), plus 1 ms before every engine
    cutoff inside it (the last slice of each burn)."""
    t_end = t_final or vehicle.t_final
    times = set(np.linspace(0.0, t_end, n).round(9))
    times |= {e.cutoff_time - 1e-3 for e in vehicle.engines if 0 < e.cutoff_time < t_end}
    return np.array(sorted(times))


def modal_slices(vehicle: Vehicle, times=None, n_per_family: dict[str, int] | None = None, slosh: bool = True,
                 mass_model: MassModel | None = None) -> ModalSlices:
    """Modes at time slices over the burn, tracked by MAC so each keeps its identity and sign.

    Intervals where a mode changes fast (veering, e.g. booster modes as the boosters empty) are bisected
    with extra slices until every mode's MAC with its predecessor is at least 0.9 (see
    :func:`rocketflex.structure.slices.free_free_slices`); the result's ``times`` include those slices.
    Shared like :func:`tracked_slices`.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    times : array_like, optional
        Slice times [s]; default :func:`slice_times` (16 over the flight plus one before each cutoff).
    n_per_family : dict of str to int, optional
        Modes kept per family; default :data:`DEFAULT_MODES`.
    slosh : bool
        True (default): slosh masses out of the beam; False: liquid frozen into it (as :func:`modes_at`).
    mass_model : MassModel, optional
        The vehicle's mass model, if already built.

    Returns
    -------
    ModalSlices
        Tracked modal bases at the (possibly refined) slice times [s].
    """
    return tracked_slices(vehicle, times, n_per_family, slosh, mass_model)[0]


def tracked_slices(vehicle: Vehicle, times=None, n_per_family: dict[str, int] | None = None, slosh: bool = True,
                   mass_model: MassModel | None = None, axial_accel=None
                   ) -> tuple[ModalSlices, list[BeamFE], list[tuple[TankState, ...]]]:
    """Tracked modal slices with the beam model and tank states of every (possibly inserted) slice.

    ``axial_accel`` is a function of time [s] -> apparent axial acceleration [m/s^2] (default 0). Shared (see
    "Shared modal results" in the module docstring): a call with the same vehicle, times, modes per family and
    ``slosh`` whose ``axial_accel`` gives the same values at every time the first call evaluated it returns
    the first call's slices, beams and tank states (new lists of the same read-only objects).
    """
    times = slice_times(vehicle) if times is None else np.atleast_1d(np.asarray(times, dtype=float))
    accel = axial_accel or _no_accel
    counts = mode_counts(vehicle, n_per_family)
    key = (vehicle, tuple(float(t) for t in times), tuple(counts.items()), bool(slosh), modal_files_signature(vehicle))
    probes: dict[float, float] = {}

    def probed(t: float) -> float:
        probes[float(t)] = a = float(accel(t))
        return a

    def compute():
        return _slices(vehicle, times, counts, slosh, mass_model or MassModel(vehicle), probed), tuple(probes.items())

    def same_accel(recorded) -> bool:
        return all(float(accel(t)) == a for t, a in recorded)

    slices, beams, tanks = _SLICES.get(key, compute, _shared_mass_model(vehicle, mass_model), same_accel)
    return slices, list(beams), list(tanks)


def _no_accel(t: float) -> float:
    return 0.0


def _slices(vehicle: Vehicle, times: np.ndarray, counts: dict[str, int], slosh: bool, mm: MassModel, accel):
    states: dict[float, tuple[tuple[TankState, ...], BeamFE]] = {}

    def state_at(t) -> tuple[tuple[TankState, ...], BeamFE]:
        t = float(t)
        if t not in states:          # each slice's tanks and beam are built once (also the inserted ones)
            a = accel(t)
            tanks = tank_states(vehicle, t, a, mm)
            states[t] = (tanks, beam_model(vehicle, t, a, slosh, mm, tanks))
        return states[t]

    if vehicle.modes is not None and sum(counts.values()):           # external modes (docs/modal-import.md)
        from rocketflex.structure.imported import imported_slices

        slices = imported_slices(vehicle, times, counts, slosh, lambda t: state_at(t)[1], merge_tolerance(vehicle))
        done = [state_at(t) for t in slices.times]
        return slices, tuple(b for _, b in done), tuple(tk for tk, _ in done)
    beams = [state_at(t)[1] for t in times]
    if sum(counts.values()) == 0:
        slices = ModalSlices(times, tuple(_basis(b, counts, vehicle) for b in beams), np.ones((len(times), 0)))
    else:
        slices = free_free_slices(times, beams, counts, damping=vehicle.damping.as_dict(),
                                  beam_at=(lambda t: state_at(t)[1]) if len(times) > 1 else None)
    done = [state_at(t) for t in slices.times]
    return slices, tuple(b for _, b in done), tuple(tk for tk, _ in done)


def _basis(beam: BeamFE, counts: dict[str, int], vehicle: Vehicle) -> ModalBasis:
    """The requested modes of ``beam``; none requested (the rigid variants) is the empty basis, without a solve."""
    if sum(counts.values()) == 0:
        nb = len(beam.boosters)
        return ModalBasis(modes=(), nodes=beam.nodes, shapes=np.zeros((0, beam.nodes.size, 6)),
                          booster_shapes=np.zeros((0, nb, 6)), s_ref=beam.s_ref,
                          booster_names=tuple(b.name for b in beam.boosters),
                          booster_stations=np.array([b.cg_station for b in beam.boosters], dtype=float))
    return free_free_modes(beam, counts, damping=vehicle.damping.as_dict())


# ------------------------------------------------------------------------------- shared modal results
def _shared_mass_model(vehicle: Vehicle, mass_model: MassModel | None) -> bool:
    """Whether results may be shared: the mass model is the vehicle's own (a plain MassModel of an equal vehicle)."""
    return mass_model is None or (type(mass_model) is MassModel
                                  and (mass_model.vehicle is vehicle or mass_model.vehicle == vehicle))


class _Memo:
    """A bounded, least-recently-used memo of modal results, with the warnings each computation issued.

    ``get(key, compute, shared, valid)``: an entry of ``key`` whose recorded inputs pass ``valid`` is returned;
    otherwise ``compute()`` (returning the value, or ``(value, recorded inputs)`` when ``valid`` is given) runs
    and, if ``shared``, is kept. The warnings of the computation are issued again on every return.
    """

    def __init__(self, size: int):
        self.size = size
        self.entries: OrderedDict = OrderedDict()
        self.lock = threading.Lock()
        self.hits = self.misses = 0

    def get(self, key, compute, shared: bool, valid=None):
        if shared:
            with self.lock:
                for recorded, value, caught in self.entries.get(key, ()):
                    if valid is None or valid(recorded):
                        self.entries.move_to_end(key)
                        self.hits += 1
                        _reissue(caught)
                        return value
        with warnings.catch_warnings(record=True) as log:
            warnings.simplefilter("always")
            out = compute()
        value, recorded = out if valid is not None else (out, ())
        caught = tuple((w.message, w.category) for w in log)
        if shared:
            with self.lock:
                self.misses += 1
                self.entries.setdefault(key, []).append((recorded, value, caught))
                del self.entries[key][:-MAX_VARIANTS_PER_KEY]
                self.entries.move_to_end(key)
                while len(self.entries) > self.size:
                    self.entries.popitem(last=False)
        _reissue(caught)
        return value

    def clear(self) -> None:
        with self.lock:
            self.entries.clear()
            self.hits = self.misses = 0


def _reissue(caught) -> None:
    for message, category in caught:
        warnings.warn(message, category, stacklevel=4)


#: bases kept by :func:`modes_at` (about 0.1 MB each on the default vehicle)
MODES_CACHE_SIZE = 64
#: slice sets kept by :func:`tracked_slices` (a few MB each on the default vehicle: four model variants fit)
SLICES_CACHE_SIZE = 8
#: entries kept per key of :func:`tracked_slices` that differ in their axial acceleration
MAX_VARIANTS_PER_KEY = 2
_MODES = _Memo(MODES_CACHE_SIZE)
_SLICES = _Memo(SLICES_CACHE_SIZE)


def modal_files_signature(vehicle) -> tuple:
    """(path, size, modification time [ns]) of every file the vehicle's ``[modes]`` table reads (modal files, NASTRAN
    bulk data, eigenvalue CSVs; None for a missing one), () without one: part of the shared caches' keys (module
    docstring), since the vehicle itself holds only the paths."""
    if vehicle.modes is None:
        return ()
    out = []
    for spec in vehicle.modes.slices:
        for name in (spec.file, spec.bdf, spec.eigenvalues):
            if name:
                try:
                    st = os.stat(name)
                    out.append((str(name), st.st_size, st.st_mtime_ns))
                except OSError:
                    out.append((str(name), None, None))
    return tuple(out)


def clear_modal_cache() -> None:
    """Forget every shared modal result of :func:`modes_at` and :func:`tracked_slices` (and their counts)."""
    _MODES.clear()
    _SLICES.clear()


def modal_cache_info() -> dict[str, dict[str, int]]:
    """Hits, misses (computations kept) and entries of the two shared-result caches of this process."""
    return {name: {"hits": m.hits, "misses": m.misses, "entries": sum(len(v) for v in m.entries.values())}
            for name, m in (("modes_at", _MODES), ("tracked_slices", _SLICES))}


#: ``mass_model`` of a modal basis: how each tank's liquid enters the beam (:func:`beam_model`'s ``slosh``)
MASS_MODELS = {
    "slosh-masses-removed": "slosh masses out of the beam, each tank's fixed mass in it (the slosh masses are "
                            "degrees of freedom of their own): the basis of the rigid-elastic-slosh model",
    "liquid-frozen": "liquid frozen into the beam, slosh masses at rest in it: the basis of the rigid-elastic model",
}

#: families listed first in :meth:`ModesSummary.to_dict` (present even when empty), then the others in basis order
SUMMARY_FAMILIES = ("bend_y", "bend_z", "torsion", "axial")


def mass_model_name(slosh: bool) -> str:
    """The :data:`MASS_MODELS` key of the modal basis built with ``slosh`` (as ``modes_at(..., slosh=slosh)``)."""
    return "slosh-masses-removed" if slosh else "liquid-frozen"


@dataclass(frozen=True, eq=False)
class ModesSummary:
    """The free-free modes of a vehicle at one time of flight, per family (``rocketflex modes``).

    Parameters
    ----------
    time : float
        Time of flight [s].
    basis : ModalBasis
        The modal basis (:func:`modes_at`).
    mass_model : str
        How the liquid enters the beam, a key of :data:`MASS_MODELS`: ``"slosh-masses-removed"`` (the
        rigid-elastic-slosh model's basis) or ``"liquid-frozen"`` (the rigid-elastic model's).

    Attributes
    ----------
    time, basis, mass_model
        As the parameters.
    description : str
        The sentence of :data:`MASS_MODELS` for ``mass_model``.

    Notes
    -----
    Per mode: ``frequency_hz`` [Hz], ``damping_ratio`` [-] (fraction of critical), ``generalized_mass`` in
    ``generalized_mass_unit`` (kg for shapes scaled to a peak translation of 1 m, kg m^2 for torsion, scaled to
    a peak twist of 1 rad; docs/structure.md, section 8).
    """

    time: float
    basis: ModalBasis
    mass_model: str

    #: unit of each :meth:`to_dataframe` column (``generalized_mass``: the row's ``generalized_mass_unit``)
    UNITS = {"family": "-", "index": "-", "frequency_hz": "Hz", "damping_ratio": "-",
             "generalized_mass": "generalized_mass_unit", "generalized_mass_unit": "-"}

    @property
    def description(self) -> str:
        """How the liquid enters the beam, in words (:data:`MASS_MODELS`)."""
        return MASS_MODELS[self.mass_model]

    def _rows(self) -> dict[str, list[dict]]:
        families: dict[str, list[dict]] = {f: [] for f in SUMMARY_FAMILIES}
        for m in self.basis.modes:
            families.setdefault(m.family, []).append(
                {"index": int(m.index), "frequency_hz": float(m.omega / (2 * np.pi)),
                 "damping_ratio": float(m.damping_ratio), "generalized_mass": float(m.generalized_mass),
                 "generalized_mass_unit": generalized_mass_unit(m.family)})
        return families

    def to_dict(self) -> dict:
        """The ``modes --json`` layout (docs/cli.md).

        Returns
        -------
        dict
            ``time`` [s]; ``families``: family name -> list of ``{index, frequency_hz [Hz], damping_ratio [-],
            generalized_mass, generalized_mass_unit}`` in basis order (``bend_y``, ``bend_z``, ``torsion``,
            ``axial`` always present, then any other family); ``mass_model``.
        """
        return {"time": float(self.time), "families": self._rows(), "mass_model": self.mass_model}

    def to_dataframe(self):
        """The modes as a pandas DataFrame, one row per mode in :meth:`to_dict` order.

        Returns
        -------
        pandas.DataFrame
            Columns ``family``, ``index``, ``frequency_hz`` [Hz], ``damping_ratio`` [-], ``generalized_mass``
            (in the row's ``generalized_mass_unit``), ``generalized_mass_unit``. ``attrs``: ``units`` (per
            column), ``time_s`` and ``mass_model``.
        """
        import pandas as pd

        rows = [{"family": fam, **md} for fam, mds in self._rows().items() for md in mds]
        df = pd.DataFrame(rows, columns=list(self.UNITS))
        df.attrs.update(units=dict(self.UNITS), time_s=float(self.time), mass_model=self.mass_model)
        return df


def modes_summary(vehicle: Vehicle, t: float, slosh: bool = True, mass_model: MassModel | None = None
                  ) -> ModesSummary:
    """Free-free modes of ``vehicle`` at time ``t``, per family.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    t : float
        Time of flight [s].
    slosh : bool
        True (default): the slosh masses are taken out of the beam (the rigid-elastic-slosh model's basis);
        False: they are frozen into it (the rigid-elastic model's basis).
    mass_model : MassModel, optional
        The vehicle's mass model, if already built.

    Returns
    -------
    ModesSummary
        The modes per family: frequency [Hz], damping ratio [-], generalized mass [kg or kg m^2].
    """
    return ModesSummary(float(t), modes_at(vehicle, t, slosh=slosh, mass_model=mass_model), mass_model_name(slosh))
