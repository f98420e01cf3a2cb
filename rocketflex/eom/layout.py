"""Signal layout: one name, one unit and one slice for every state, input and output.

Coordinates ``q`` (launch-frame position of the body origin, attitude quaternion body->launch, modal
coordinates, slosh displacements, gimbal angles), speeds ``w`` (body velocity and rates, modal, slosh and
gimbal rates) and accelerations ``a = dw/dt`` (the algebraic variables of the DAE).
"""

from __future__ import annotations

from dataclasses import dataclass, field

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class Signals:
    """An ordered list of named signals with units."""

    names: tuple[str, ...]
    units: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def indices(self, prefix: str) -> list[int]:
        return [i for i, n in enumerate(self.names) if n == prefix or n.startswith(prefix + ".")]

    def __add__(self, other: Signals) -> Signals:
        return Signals(self.names + other.names, self.units + other.units)


def _sig(pairs) -> Signals:
    pairs = list(pairs)
    return Signals(tuple(p[0] for p in pairs), tuple(p[1] for p in pairs))


@dataclass(frozen=True)
class Layout:
    """Names and slices of the model's variables."""

    modes: tuple[str, ...]           # e.g. "bend_y.1"
    slosh: tuple[str, ...]           # e.g. "core_lox.1" (each with a y and a z coordinate)
    gimbals: tuple[str, ...]         # gimballed engine names (pitch and yaw each)
    coords: Signals = field(init=False)
    speeds: Signals = field(init=False)
    inputs: Signals = field(init=False)

    def __post_init__(self):
        c = [(f"r_L.{a}", "m") for a in AXES] + [(f"q.{i}", "-") for i in range(4)]
        c += [(f"eta.{m}", "m") for m in self.modes]
        c += [(f"slosh.{s}.{d}", "m") for s in self.slosh for d in "yz"]
        c += [(f"delta.{g}.{d}", "rad") for g in self.gimbals for d in ("pitch", "yaw")]
        w = [(f"v_b.{a}", "m/s") for a in AXES] + [(f"omega_b.{a}", "rad/s") for a in AXES]
        w += [(f"eta_dot.{m}", "m/s") for m in self.modes]
        w += [(f"slosh_dot.{s}.{d}", "m/s") for s in self.slosh for d in "yz"]
        w += [(f"delta_dot.{g}.{d}", "rad/s") for g in self.gimbals for d in ("pitch", "yaw")]
        u = [(f"delta_cmd.{a}", "rad") for a in ("pitch", "yaw", "roll")]
        u += [(f"wind_gust.{a}", "m/s") for a in AXES]
        object.__setattr__(self, "coords", _sig(c))
        object.__setattr__(self, "speeds", _sig(w))
        object.__setattr__(self, "inputs", _sig(u))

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
        return Signals(tuple("acc." + n for n in self.speeds.names), tuple(u + "/s" for u in self.speeds.units))

    # slices into the coordinate vector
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
