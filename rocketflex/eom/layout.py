"""Signal layout: one name, one unit, one record and one slice for every signal (docs/architecture.md).

Coordinates ``q`` (launch-frame position of the body origin, attitude quaternion body->launch, modal
coordinates, slosh displacements, gimbal angles), speeds ``w`` (body velocity and rates, modal, slosh and
gimbal rates) and accelerations ``a = dw/dt`` (the algebraic variables of the DAE). The linear models replace
the launch-frame position and quaternion by the 3-parameter attitude error ``phi``.

Every signal name is built and parsed in this module and nowhere else. A name is a dotted path whose fields
are fixed by its head (the naming rules of docs/architecture.md, section "Signal layout"); tank, engine and
sensor names sit in the middle of a path and are read from both ends, so they may themselves contain dots.
A :class:`Record` describes a signal: name, unit, kind (``coordinate``, ``speed``, ``acceleration``,
``input``, ``output``, ``generalized_force``, ``controller``), group (``rigid``, ``bend_y``, ..., ``slosh.<tank>``,
``actuator.<engine>``, ``controller``, and for outputs ``flight``, ``forces``, ``structure``, ``sensor.<name>``,
``energy``), plane (``y``: the pitch plane x-y, ``z``: the yaw plane x-z, None where it does not apply),
station [m] where it applies, and, for states, the eigenvalue label it belongs to (a coordinate and its rate
share one: ``rigid.pitch``, ``bend_y.1``, ``slosh.core_lox.1.y``, ``actuator.core_1.pitch``,
``control.pitch``). Eigenvalue labels are parsed by :func:`label_record`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from rocketflex.structure.families import FAMILIES

AXES = ("x", "y", "z")
LATERAL = ("y", "z")                       # slosh directions
GIMBAL_AXES = ("pitch", "yaw")
CHANNELS = ("pitch", "yaw", "roll")        # attitude command channels (inputs delta_cmd.<channel>)
#: body axis each channel rotates about: pitch about z_b (pitch plane x-y), yaw about y_b, roll about x_b
CHANNEL_AXIS = {"pitch": "z", "yaw": "y", "roll": "x"}
CHANNEL_PLANE = {"pitch": "y", "yaw": "z", "roll": None}
FAMILY_PLANE = {"bend_y": "y", "bend_z": "z"}
LOAD_COMPONENTS = ("Mx", "My", "Mz", "N")
#: components of the force-summation loads ``load_fs.<component>.<k>`` (docs/loads.md)
LOAD_FS_COMPONENTS = ("Mx", "My", "Mz", "Vy", "Vz", "N")
#: plane of a load component: a moment about z_b and a shear along y_b lie in the pitch plane x-y
LOAD_PLANE = {"My": "z", "Mz": "y", "Vy": "y", "Vz": "z"}

# record kinds
COORDINATE, SPEED, ACCELERATION = "coordinate", "speed", "acceleration"
INPUT, OUTPUT, GENERALIZED_FORCE, CONTROLLER = "input", "output", "generalized_force", "controller"
# eigenvalue label kinds
RIGID, ELASTIC, SLOSH, ACTUATOR, OTHER = "rigid", "elastic", "slosh", "actuator", "other"

_RIGID_COORDS = {"r_L": ("m", COORDINATE, False), "phi": ("rad", COORDINATE, True),
                 "v_b": ("m/s", SPEED, False), "omega_b": ("rad/s", SPEED, True)}
#: eigenvalue label of the rigid states (attitude error and rate about an axis, body velocity along one)
_RIGID_LABEL = {("phi", "x"): "rigid.roll", ("phi", "y"): "rigid.yaw", ("phi", "z"): "rigid.pitch",
                ("omega_b", "x"): "rigid.roll", ("omega_b", "y"): "rigid.yaw", ("omega_b", "z"): "rigid.pitch",
                ("v_b", "x"): "rigid.axial", ("v_b", "y"): "rigid.pitch", ("v_b", "z"): "rigid.yaw"}
RIGID_LABELS = ("rigid.pitch", "rigid.yaw", "rigid.roll", "rigid.axial", "rigid.position", "rigid.attitude")
_RIGID_LABEL_PLANE = {"rigid.pitch": "y", "rigid.yaw": "z"}
#: scalar outputs: unit-independent plane
_FLIGHT_PLANE = {"alpha": "y", "q_alpha": "y", "beta": "z", "q_beta": "z"}


def plane_of_axis(axis: str, angular: bool) -> str | None:
    """Plane of a body-axis component: a translation along y (a rotation about z) lies in the pitch plane x-y."""
    if axis not in LATERAL:
        return None
    if angular:
        return "y" if axis == "z" else "z"
    return axis


# ------------------------------------------------------------------------------------------------- records
@dataclass(frozen=True)
class Record:
    """What a signal is: see the module docstring. ``label`` is the eigenvalue label of a state (None else),
    ``quantity`` the name without its indices (``disp``, ``load.My``, ``force.aero``, ``eta``), ``axis`` the
    body axis (or gimbal axis, channel, slosh direction) it refers to, ``index`` an output-station number."""

    name: str
    unit: str
    kind: str
    group: str
    plane: str | None = None
    station: float | None = None
    label: str | None = None
    quantity: str = ""
    axis: str | None = None
    index: int | None = None


@dataclass(frozen=True)
class LabelRecord:
    """An eigenvalue label, parsed.

    ``base`` is the state label it names (``bend_y.1``), ``ordinal`` > 1 marks a further root of the same
    states (``rigid.pitch.2``); ``kind`` is rigid, elastic, slosh, actuator, controller or other;
    ``family``/``index`` the elastic family and mode number.

    Attributes
    ----------
    label : str
        The label parsed (:func:`label_record`).
    base : str
        The state label it names, without the ordinal.
    kind : str
        ``"rigid"``, ``"elastic"``, ``"slosh"``, ``"actuator"``, ``"controller"`` or ``"other"``.
    group : str
        The group of states (rigid, the elastic family, ``slosh.<tank>``, ``actuator.<engine>``, ...).
    plane : str or None
        ``"y"`` (pitch plane x-y), ``"z"`` (yaw plane x-z) or None (no plane: roll, torsion, axial).
    family : str or None
        Elastic family (``bend_y``, ...), None for other kinds.
    index : int or None
        Mode number within the family.
    ordinal : int
        1 for the first root of the states, 2, 3, ... for further ones.
    """

    label: str
    base: str
    kind: str
    group: str
    plane: str | None = None
    family: str | None = None
    index: int | None = None
    ordinal: int = 1


# ------------------------------------------------------------------------------------------------- builders
def mode_name(family: str, index: int) -> str:
    """A modal coordinate (an entry of :attr:`Layout.modes`): ``bend_y.1``."""
    return f"{family}.{int(index)}"


def slosh_mode_name(tank: str, k: int) -> str:
    """A slosh analog mode of a tank (an entry of :attr:`Layout.slosh`): ``core_lox.1``."""
    return f"{tank}.{int(k)}"


def slosh_tank(slosh_mode: str) -> str:
    """The tank of a slosh analog mode ``<tank>.<k>``."""
    return slosh_mode.rsplit(".", 1)[0]


def eta_name(mode: str, rate: bool = False) -> str:
    return ("eta_dot." if rate else "eta.") + mode


def slosh_name(slosh_mode: str, direction: str, rate: bool = False) -> str:
    return f"{'slosh_dot' if rate else 'slosh'}.{slosh_mode}.{direction}"


def delta_name(engine: str, axis: str, rate: bool = False) -> str:
    return f"{'delta_dot' if rate else 'delta'}.{engine}.{axis}"


def acceleration_name(speed: str) -> str:
    return "acc." + speed


def controller_state_name(channel: str, i: int) -> str:
    """State ``i`` of the controller of one channel: ``controller.pitch.0``."""
    return f"controller.{channel}.{int(i)}"


def controller_state_names(channel: str, n: int) -> tuple[str, ...]:
    return tuple(controller_state_name(channel, i) for i in range(int(n)))


def law_state_names(n: int) -> tuple[str, ...]:
    """States of a feedback law that does not name its own (``controller.0``, ...; label ``control``)."""
    return tuple(f"controller.{i}" for i in range(int(n)))


def command_name(channel: str) -> str:
    return f"delta_cmd.{channel}"


def gust_name(axis: str) -> str:
    return f"wind_gust.{axis}"


def force_name(source: str, axis: str) -> str:
    return f"force.{source}.{axis}"


def moment_name(source: str, axis: str) -> str:
    return f"moment.{source}.{axis}"


def generalized_force_name(label: str) -> str:
    """Generalized-force row of a modal (``bend_y.1``) or slosh (``slosh.core_lox.1.y``) coordinate label."""
    return "Q." + label


def slosh_elastic_name(slosh_mode: str, direction: str) -> str:
    return f"slosh_elastic.{slosh_mode}.{direction}"


def disp_name(axis: str, k: int) -> str:
    return f"disp.{axis}.{int(k)}"


def rot_name(axis: str, k: int) -> str:
    return f"rot.{axis}.{int(k)}"


def load_name(component: str, k: int) -> str:
    return f"load.{component}.{int(k)}"


def load_fs_name(component: str, k: int) -> str:
    """Force-summation internal load ``component`` (LOAD_FS_COMPONENTS) at output station k (docs/loads.md)."""
    return f"load_fs.{component}.{int(k)}"


def sensor_name(sensor: str, axis: str) -> str:
    return f"sensor.{sensor}.{axis}"


def att_err_name(axis: str) -> str:
    return f"att_err.{axis}"


def rate_name(axis: str) -> str:
    return f"omega_b.{axis}"


def current_mode_labels(modes) -> tuple[str, ...]:
    """Eigenvalue labels of the modal coordinates at one time slice: each mode (a tracked
    :class:`rocketflex.structure.basis.Mode`) named after the family carrying most of its kinetic energy at that
    slice (``energy_shares``; its tracked family when they are unknown) and its frequency rank within that
    family. Through a veering a tracked coordinate keeps its name (``eta.booster.2``) while the mode it stands
    for becomes, say, the third pitch bending mode: its roots are then labelled ``bend_y.3``."""
    fams = []
    for m in modes:
        sh = getattr(m, "energy_shares", None) or {}
        fams.append(max(FAMILIES, key=lambda f: (sh.get(f, 0.0), -FAMILIES.index(f))) if sh else m.family)
    out = [""] * len(fams)
    for fam in dict.fromkeys(fams):
        members = sorted((j for j, f in enumerate(fams) if f == fam), key=lambda j: (modes[j].omega, modes[j].index))
        for rank, j in enumerate(members, start=1):
            out[j] = mode_name(fam, rank)
    return tuple(out)


def root_label(base: str, ordinal: int = 1) -> str:
    """Eigenvalue label of the ``ordinal``-th root (1-based) of a state label: ``rigid.pitch``, ``rigid.pitch.2``."""
    return base if ordinal <= 1 else f"{base}.{int(ordinal)}"


def python_control_name(name: str) -> str:
    """The python-control signal name of a rocketflex signal ('.' is reserved there): '.' -> '_'."""
    return name.replace(".", "_")


# ------------------------------------------------------------------------------------------------- matching
def matches(name: str, pattern: str) -> bool:
    """``pattern`` is a name, or a path prefix: ``"sensor."`` (ending in '.') or ``"eta"`` (a whole field)
    selects every name below it."""
    if name == pattern:
        return True
    prefix = pattern if pattern.endswith(".") else pattern + "."
    return name.startswith(prefix)


def select(names: Iterable[str], patterns: Iterable[str]) -> list[int]:
    """Indices of ``names`` matching any pattern (:func:`matches`), in pattern order, without repeats."""
    names = list(names)
    out: list[int] = []
    for pat in patterns:
        out += [i for i, n in enumerate(names) if matches(n, pat) and i not in out]
    return out


def is_prefix_pattern(pattern: str) -> bool:
    """A pattern that selects a subtree (``"sensor."``) rather than one name."""
    return pattern.endswith(".")


def prefix(name: str, depth: int, sep: str = ".") -> str:
    """The first ``depth`` fields of a dotted name (``prefix("eta.bend_y.1", 2) == "eta.bend_y"``)."""
    return sep.join(name.split(sep)[:depth])


def names_under(names: Iterable[str], head: str) -> list[str]:
    """Names with exactly this head path (``names_under(names, "att_err")`` -> ``att_err.x`` ...)."""
    return [n for n in names if matches(n, head)]


def pick(records: Iterable[Record], **fields) -> list[int]:
    """Indices of the records whose attributes have the given values: ``pick(records, quantity="disp", axis="y")``
    selects the lateral displacements in the pitch plane, ``pick(records, kind="speed")`` the speeds.

    A field given as None selects the records without it (``plane=None``: neither plane)."""
    return [i for i, r in enumerate(records) if all(getattr(r, k) == v for k, v in fields.items())]


def slosh_output_pairs(names: Iterable[str]) -> list[tuple[str, int, int]]:
    """The slosh displacement outputs in both lateral directions: ``(slosh mode, index of .y, index of .z)`` for
    every mode whose ``slosh.<tank>.<k>.y`` and ``.z`` outputs are both in ``names`` (its tank:
    :func:`slosh_tank`)."""
    names = list(names)
    index = {n: i for i, n in enumerate(names)}
    out = []
    for i, n in enumerate(names):
        f = _fields(n)
        if f[0] == "slosh" and len(f) >= 4 and f[-1] == "y":
            mode = ".".join(f[1:-1])
            j = index.get(slosh_name(mode, "z"))
            if j is not None:
                out.append((mode, i, j))
    return out


def slosh_parameter_name(slosh_mode: str, field: str) -> str:
    """A packed model parameter of a slosh analog mode: ``slosh.core_lox.1.zeta`` (``m``, ``c``, ``A``,
    ``k_per_a``, ``L``, ``zeta``)."""
    return f"slosh.{slosh_mode}.{field}"


def slosh_damping_parameters(names: Iterable[str]) -> list[str]:
    """The damping ratios (``slosh.<tank>.<k>.zeta``) among packed parameter names, in their order."""
    out = []
    for n in names:
        f = _fields(n)
        if f[0] == "slosh" and len(f) >= 4 and f[-1] == "zeta" and f[-2].isdigit():
            out.append(n)
    return out


# ------------------------------------------------------------------------------------------------- parsing
def _fields(name: str) -> list[str]:
    return name.split(".")


def state_record(name: str, unit: str | None = None) -> Record:
    """The record of a state, speed, acceleration, linear-model or controller state name (unknown names get
    kind ``other``, their own name as group and label, no plane)."""
    f = _fields(name)
    head = f[0]
    rec = None
    if head == "acc" and len(f) > 1:
        r = state_record(name[4:])
        unit = r.unit[:-2] + "/s^2" if r.unit.endswith("/s") else r.unit + "/s"      # the speed's unit per s
        rec = dataclasses.replace(r, name=name, unit=unit, kind=ACCELERATION)
    elif head in _RIGID_COORDS and len(f) == 2 and f[1] in AXES:
        u, kind, angular = _RIGID_COORDS[head]
        label = _RIGID_LABEL.get((head, f[1]), "rigid.position")
        rec = Record(name, u, kind, RIGID, plane_of_axis(f[1], angular) if head != "r_L" else None, None, label,
                     head, f[1])
    elif head == "q" and len(f) == 2 and f[1] in "0123":
        rec = Record(name, "-", COORDINATE, RIGID, None, None, "rigid.attitude", "q", f[1])
    elif head in ("eta", "eta_dot") and len(f) == 3 and f[1] in FAMILIES and f[2].isdigit():
        rate = head == "eta_dot"
        rec = Record(name, "m/s" if rate else "m", SPEED if rate else COORDINATE, f[1], FAMILY_PLANE.get(f[1]), None,
                     mode_name(f[1], int(f[2])), head, None)
    elif head in ("slosh", "slosh_dot") and len(f) >= 4 and f[-1] in LATERAL and f[-2].isdigit():
        rate = head == "slosh_dot"
        tank = ".".join(f[1:-2])
        rec = Record(name, "m/s" if rate else "m", SPEED if rate else COORDINATE, "slosh." + tank, f[-1], None,
                     "slosh." + ".".join(f[1:]), head, f[-1])
    elif head in ("delta", "delta_dot") and len(f) >= 3 and f[-1] in GIMBAL_AXES:
        rate = head == "delta_dot"
        engine = ".".join(f[1:-1])
        rec = Record(name, "rad/s" if rate else "rad", SPEED if rate else COORDINATE, "actuator." + engine,
                     CHANNEL_PLANE[f[-1]], None, "actuator." + ".".join(f[1:]), head, f[-1])
    elif head == "controller" and len(f) in (2, 3):
        channel = f[1] if f[1] in CHANNELS else None
        rec = Record(name, "-", CONTROLLER, CONTROLLER, CHANNEL_PLANE.get(channel), None,
                     "control." + channel if channel else "control", "controller", channel)
    if rec is None:
        rec = Record(name, unit or "", OTHER, name, None, None, name, name, None)
    if unit is not None and unit != rec.unit:
        rec = dataclasses.replace(rec, unit=unit)
    return rec


def input_record(name: str) -> Record:
    f = _fields(name)
    if f[0] == "delta_cmd" and len(f) == 2 and f[1] in CHANNELS:
        return Record(name, "rad", INPUT, CONTROLLER, CHANNEL_PLANE[f[1]], None, None, "delta_cmd", f[1])
    if f[0] == "wind_gust" and len(f) == 2 and f[1] in AXES:
        return Record(name, "m/s", INPUT, "flight", plane_of_axis(f[1], False), None, None, "wind_gust", f[1])
    return Record(name, "", OTHER, name)


def output_record(name: str, unit: str = "", stations=None, sensor_stations: Mapping[str, float] | None = None
                  ) -> Record:
    """The record of a model output (names as built by the model, units as given). ``stations`` are the output
    stations [m] (``disp``/``rot``/``load`` index them), ``sensor_stations`` the sensors' stations by name."""
    f = _fields(name)
    head, n = f[0], len(f)

    def station(k):
        return float(stations[k]) if stations is not None and 0 <= k < len(stations) else None

    if n == 1 or name in ("energy.kinetic", "energy.potential"):
        group = "energy" if head == "energy" else "flight"
        return Record(name, unit, OUTPUT, group, _FLIGHT_PLANE.get(name), None, None, name)
    if head in ("force", "moment") and n >= 3 and f[-1] in AXES:
        return Record(name, unit, OUTPUT, "forces", plane_of_axis(f[-1], head == "moment"), None, None,
                      head + "." + ".".join(f[1:-1]), f[-1])
    if head == "Q" and n >= 2:
        r = state_record("eta." + name[2:]) if f[1] != "slosh" else state_record(name[2:])
        if r.kind != OTHER:
            return Record(name, unit, GENERALIZED_FORCE, r.group, r.plane, None, r.label, "Q", r.axis)
    if head in ("slosh", "slosh_elastic") and n >= 4 and f[-1] in LATERAL and f[-2].isdigit():
        r = state_record("slosh." + ".".join(f[1:]))
        return Record(name, unit, OUTPUT, r.group, r.plane, None, r.label if head == "slosh" else None, head, f[-1])
    if head in ("disp", "rot") and n == 3 and f[1] in AXES and f[2].isdigit():
        k = int(f[2])
        return Record(name, unit, OUTPUT, "structure", plane_of_axis(f[1], head == "rot"), station(k), None, head,
                      f[1], k)
    if head == "load" and n == 3 and f[1] in LOAD_COMPONENTS and f[2].isdigit():
        k = int(f[2])
        plane = {"My": "z", "Mz": "y"}.get(f[1])
        return Record(name, unit, OUTPUT, "structure", plane, station(k), None, "load." + f[1], None, k)
    if head == "load_fs" and n == 3 and f[1] in LOAD_FS_COMPONENTS and f[2].isdigit():
        k = int(f[2])
        return Record(name, unit, OUTPUT, "structure", LOAD_PLANE.get(f[1]), station(k), None, "load_fs." + f[1],
                      None, k)
    if head == "sensor" and n >= 3 and f[-1] in AXES:
        sensor = ".".join(f[1:-1])
        angular = unit == "rad/s"
        st = None if sensor_stations is None else sensor_stations.get(sensor)
        return Record(name, unit, OUTPUT, "sensor." + sensor, plane_of_axis(f[-1], angular),
                      None if st is None else float(st), None, "sensor", f[-1])
    if head in ("att_err", "omega_b") and n == 2 and f[1] in AXES:
        return Record(name, unit, OUTPUT, RIGID, plane_of_axis(f[1], True), None, None, head, f[1])
    return Record(name, unit, OTHER, name)


def sensor_of(name: str) -> str | None:
    """The sensor name of a ``sensor.<name>.<axis>`` output (None for other names)."""
    r = output_record(name)
    return r.group[len("sensor."):] if r.quantity == "sensor" else None


def label_record(label: str) -> LabelRecord:
    """Parse an eigenvalue label (``rigid.pitch``, ``bend_y.1``, ``slosh.<tank>.<k>.<y|z>``,
    ``actuator.<engine>.<pitch|yaw>``, ``control.<channel>``, each optionally followed by ``.<ordinal>``)."""
    f = _fields(label)
    base, ordinal = label, 1

    def split_ordinal(n_base: int):
        if len(f) == n_base + 1 and f[-1].isdigit():
            return ".".join(f[:-1]), int(f[-1])
        return label, 1

    if f[0] == "rigid" and len(f) in (2, 3) and "rigid." + f[1] in RIGID_LABELS:
        base, ordinal = split_ordinal(2)
        if len(f) == 2 or base != label:
            return LabelRecord(label, base, RIGID, RIGID, _RIGID_LABEL_PLANE.get(base), ordinal=ordinal)
    if f[0] in FAMILIES and len(f) in (2, 3) and f[1].isdigit():
        base, ordinal = split_ordinal(2)
        if len(f) == 2 or base != label:
            return LabelRecord(label, base, ELASTIC, f[0], FAMILY_PLANE.get(f[0]), f[0], int(f[1]), ordinal)
    if f[0] == "slosh" and len(f) >= 4:
        if f[-1] in LATERAL and f[-2].isdigit():
            return LabelRecord(label, label, SLOSH, "slosh." + ".".join(f[1:-2]), f[-1])
        if len(f) >= 5 and f[-1].isdigit() and f[-2] in LATERAL and f[-3].isdigit():
            return LabelRecord(label, ".".join(f[:-1]), SLOSH, "slosh." + ".".join(f[1:-3]), f[-2], ordinal=int(f[-1]))
    if f[0] == "actuator" and len(f) >= 3:
        if f[-1] in GIMBAL_AXES:
            return LabelRecord(label, label, ACTUATOR, "actuator." + ".".join(f[1:-1]), CHANNEL_PLANE[f[-1]])
        if len(f) >= 4 and f[-1].isdigit() and f[-2] in GIMBAL_AXES:
            return LabelRecord(label, ".".join(f[:-1]), ACTUATOR, "actuator." + ".".join(f[1:-2]),
                               CHANNEL_PLANE[f[-2]], ordinal=int(f[-1]))
    if f[0] == "control":
        channel = f[1] if len(f) > 1 and f[1] in CHANNELS else None
        n_base = 2 if channel else 1
        if len(f) == n_base or (len(f) == n_base + 1 and f[-1].isdigit()):
            base, ordinal = split_ordinal(n_base)
            return LabelRecord(label, base, CONTROLLER, CONTROLLER, CHANNEL_PLANE.get(channel), ordinal=ordinal)
    return LabelRecord(label, label, OTHER, label)


def plane_partner(label: str) -> str | None:
    """The label of the same mode in the other plane (``bend_y.2`` <-> ``bend_z.2``, ``slosh.<tank>.1.y`` <->
    ``.z``, ``actuator.<engine>.pitch`` <-> ``.yaw``, ``rigid.pitch`` <-> ``rigid.yaw``); None without a plane."""
    r = label_record(label)
    if r.plane is None or r.ordinal != 1:
        return None
    f = _fields(label)
    if r.kind == ELASTIC:
        return mode_name({"bend_y": "bend_z", "bend_z": "bend_y"}[r.family], r.index)
    if r.kind == RIGID:
        return {"rigid.pitch": "rigid.yaw", "rigid.yaw": "rigid.pitch"}[label]
    if r.kind == SLOSH:
        return ".".join([*f[:-1], {"y": "z", "z": "y"}[f[-1]]])
    if r.kind == ACTUATOR:
        return ".".join([*f[:-1], {"pitch": "yaw", "yaw": "pitch"}[f[-1]]])
    return None


def label_selected(label: str, selectors: Iterable[str]) -> bool:
    """Whether an eigenvalue label is one of ``selectors``: a label kind (``"elastic"``, ``"slosh"``, ...), an
    elastic family (``"bend_y"``), or a label prefix (``"bend_z."``, ``"bend_"``)."""
    r = label_record(label)
    sel = tuple(selectors)
    return r.kind in sel or r.family in sel or label.startswith(sel)


def label_kind(label: str) -> str:
    return label_record(label).kind


def label_plane(label: str) -> str | None:
    return label_record(label).plane


def label_pattern(labels: Iterable[str]) -> str:
    """A pattern naming several labels: their common leading fields, then ``*`` if they differ further
    (``actuator.core_1.pitch``, ``actuator.core_2.pitch`` -> ``actuator.*``)."""
    parts = [_fields(x) for x in labels]
    if not parts:
        return "*"
    common = []
    for col in zip(*parts, strict=False):
        if len(set(col)) > 1:
            break
        common.append(col[0])
    if len(common) == min(len(p) for p in parts):
        return ".".join(common) or "*"
    return ".".join([*common, "*"])


# ------------------------------------------------------------------------------------------------- measurements
def measurements(channel: str, sensors=None) -> dict[str, dict[str, float]]:
    """Output rows ``{"attitude": {name: weight}, "rate": {name: weight}}`` a controller of ``channel`` reads.

    Default: the rigid attitude error ``att_err.<axis>`` and rate ``omega_b.<axis>`` about the channel's axis.
    ``sensors``: a rate-gyro name (its ``sensor.<gyro>.<axis>`` output) or output name for the rate, a
    ``{name: weight}`` blend for the rate, or ``{"attitude": ..., "rate": ...}`` with either form each; a gyro
    name is expanded to its output about the channel's axis.
    """
    axis = CHANNEL_AXIS[channel]
    spec = {"attitude": {att_err_name(axis): 1.0}, "rate": {rate_name(axis): 1.0}}
    if sensors is None:
        return spec
    if isinstance(sensors, str):
        sensors = {"rate": {sensors: 1.0}}
    elif not ({"attitude", "rate"} & set(sensors)):
        sensors = {"rate": dict(sensors)}
    for key in ("attitude", "rate"):
        if key in sensors:
            v = sensors[key]
            spec[key] = {v: 1.0} if isinstance(v, str) else {k: float(w) for k, w in dict(v).items()}
    return spec


def gyro_blend(channel: str, gyros: Mapping[str, float]) -> dict[str, float]:
    """``{output name: weight}`` of a rate-gyro blend about the channel's axis (rigid ``omega_b`` when empty)."""
    axis = CHANNEL_AXIS[channel]
    if not gyros:
        return {rate_name(axis): 1.0}
    return {sensor_name(g, axis): float(w) for g, w in gyros.items()}


# ------------------------------------------------------------------------------------------------- outputs
@dataclass
class OutputBuilder:
    """Collects the model outputs in order: ``add(name, unit, expr)`` records each with its :class:`Record`."""

    stations: tuple = ()
    sensor_stations: dict = field(default_factory=dict)
    names: list = field(default_factory=list)
    units: list = field(default_factory=list)
    exprs: list = field(default_factory=list)
    records: list = field(default_factory=list)

    def add(self, name: str, unit: str, expr) -> None:
        self.names.append(name)
        self.units.append(unit)
        self.exprs.append(expr)
        self.records.append(output_record(name, unit, self.stations, self.sensor_stations))


# ------------------------------------------------------------------------------------------------- layout
@dataclass(frozen=True)
class Signals:
    """An ordered list of named signals with units (and their records)."""

    names: tuple[str, ...]
    units: tuple[str, ...]
    records: tuple[Record, ...] = ()

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def indices(self, prefix: str) -> list[int]:
        return [i for i, n in enumerate(self.names) if matches(n, prefix)]

    def record(self, name: str) -> Record:
        if self.records:
            return self.records[self.names.index(name)]
        return state_record(name)

    def pick(self, **fields) -> list[int]:
        """Indices of the signals whose records have the given field values (see :func:`pick`)."""
        return pick(self.records if self.records else map(state_record, self.names), **fields)

    def __add__(self, other: Signals) -> Signals:
        complete = len(self.records) == len(self.names) and len(other.records) == len(other.names)
        return Signals(self.names + other.names, self.units + other.units,
                       self.records + other.records if complete else ())


def _sig(records) -> Signals:
    records = tuple(records)
    return Signals(tuple(r.name for r in records), tuple(r.unit for r in records), records)


@dataclass(frozen=True)
class Layout:
    """Names, records and slices of the model's variables."""

    modes: tuple[str, ...]           # e.g. "bend_y.1"
    slosh: tuple[str, ...]           # e.g. "core_lox.1" (each with a y and a z coordinate)
    gimbals: tuple[str, ...]         # gimballed engine names (pitch and yaw each)
    coords: Signals = field(init=False)
    speeds: Signals = field(init=False)
    inputs: Signals = field(init=False)

    def __post_init__(self):
        c = [f"r_L.{a}" for a in AXES] + [f"q.{i}" for i in range(4)]
        c += [eta_name(m) for m in self.modes]
        c += [slosh_name(s, d) for s in self.slosh for d in LATERAL]
        c += [delta_name(g, d) for g in self.gimbals for d in GIMBAL_AXES]
        w = [f"v_b.{a}" for a in AXES] + [f"omega_b.{a}" for a in AXES]
        w += [eta_name(m, True) for m in self.modes]
        w += [slosh_name(s, d, True) for s in self.slosh for d in LATERAL]
        w += [delta_name(g, d, True) for g in self.gimbals for d in GIMBAL_AXES]
        u = [command_name(ch) for ch in CHANNELS] + [gust_name(a) for a in AXES]
        object.__setattr__(self, "coords", _sig(state_record(n) for n in c))
        object.__setattr__(self, "speeds", _sig(state_record(n) for n in w))
        object.__setattr__(self, "inputs", _sig(input_record(n) for n in u))

    @property
    def n_modes(self) -> int:
        return len(self.modes)

    @property
    def n_slosh(self) -> int:
        return 2 * len(self.slosh)

    @property
    def n_gimbal(self) -> int:
        return 2 * len(self.gimbals)

    @property
    def states(self) -> Signals:
        """Differential states of the simulation: coordinates then speeds."""
        return self.coords + self.speeds

    @property
    def accelerations(self) -> Signals:
        return _sig(state_record(acceleration_name(n)) for n in self.speeds.names)

    @property
    def linear_states(self) -> Signals:
        """States of the linear models: attitude error phi, the other coordinates, the speeds."""
        phi = [state_record(f"phi.{a}") for a in AXES]
        return _sig(phi + list(self.coords.records[7:]) + list(self.speeds.records))

    # slices into the coordinate vector
    @property
    def sl_position(self) -> slice:
        return slice(0, 3)

    @property
    def sl_quaternion(self) -> slice:
        return slice(3, 7)

    @property
    def sl_eta(self) -> slice:
        return slice(7, 7 + self.n_modes)

    @property
    def sl_slosh(self) -> slice:
        return slice(7 + self.n_modes, 7 + self.n_modes + self.n_slosh)

    @property
    def sl_delta(self) -> slice:
        s = 7 + self.n_modes + self.n_slosh
        return slice(s, s + self.n_gimbal)

    def sl(self, group: str) -> slice:
        """Slice of a group of signals in its own vector, also when the group is empty.

        Coordinates ``r_L``, ``q``, ``eta``, ``slosh``, ``delta``; speeds (and the rows of the residual and of the
        generalized forces) ``v_b``, ``omega_b``, ``eta_dot``, ``slosh_dot``, ``delta_dot``; inputs ``delta_cmd``,
        ``wind_gust``.
        """
        n, ns, ng = self.n_modes, self.n_slosh, self.n_gimbal
        vectors = ((("r_L", 3), ("q", 4), ("eta", n), ("slosh", ns), ("delta", ng)),
                   (("v_b", 3), ("omega_b", 3), ("eta_dot", n), ("slosh_dot", ns), ("delta_dot", ng)),
                   (("delta_cmd", 3), ("wind_gust", 3)))
        for groups in vectors:
            start = 0
            for name, size in groups:
                if name == group:
                    return slice(start, start + size)
                start += size
        raise KeyError(f"no signal group {group!r} in the layout")

    def block(self, name: str, within: str = "states") -> slice:
        """Slice of a coordinate or speed group (see :meth:`sl`) in the ``states`` (x), ``coords`` or ``speeds``
        vector."""
        coord = ("r_L", "q", "eta", "slosh", "delta")
        speed = ("v_b", "omega_b", "eta_dot", "slosh_dot", "delta_dot")
        if name in coord and within in ("states", "coords"):
            return self.sl(name)
        if name in speed and within in ("states", "speeds"):
            sl = self.sl(name)
            off = len(self.coords) if within == "states" else 0
            return slice(sl.start + off, sl.stop + off)
        raise KeyError(f"no block {name!r} in the {within} vector")

    # lookups
    def record(self, name: str) -> Record:
        """Record of a state, acceleration or input of this layout."""
        for sig in (self.coords, self.speeds, self.inputs):
            if name in sig.names:
                return sig.record(name)
        return state_record(name)

    def slosh_tank(self, slosh_mode: str) -> str:
        return slosh_tank(slosh_mode)

    def output_records(self, names, units, stations=None, sensor_stations=None) -> tuple[Record, ...]:
        """Records of the model outputs ``names`` (see :func:`output_record`)."""
        return tuple(output_record(n, u, stations, sensor_stations) for n, u in zip(names, units, strict=True))


# ------------------------------------------------------------------------------------------------- lookups
def model_output_records(model) -> tuple[Record, ...]:
    """Records of a coupled model's outputs: its output names and units, with the stations of its output
    points and of its sensors."""
    sensors = {s.name: s.station for s in model.vehicle.sensors}
    return model.layout.output_records(model.output_names, model.output_units, model.output_stations, sensors)


def group_of(name: str) -> str:
    """Coarse group of a state name (``rigid``, ``bend_y``, ``slosh.<tank>``, ``actuator.<engine>``, ...)."""
    return state_record(name).group


def state_label(name: str) -> str:
    """Eigenvalue label of a state (coordinate and its rate share it): ``eta.bend_y.1`` -> ``bend_y.1``."""
    return state_record(name).label


def plane_of(name: str) -> str | None:
    """Plane of a state name (``y``: pitch plane, ``z``: yaw plane, None: neither)."""
    return state_record(name).plane
