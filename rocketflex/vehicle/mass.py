"""Propellant draining and mass properties against time of flight.

Draining. Each burning engine draws the mass flow ``mdot = T_vac / (g0 Isp_vac)`` (independent of
altitude), split between oxidizer and fuel by its mixture ratio ``r``: ``r/(1+r)`` and ``1/(1+r)``.
Among the tanks of one role that feed an engine, those with the lowest ``drain_order`` that still hold
liquid drain first; ties share the flow in proportion to their initial loads (so they empty together).
The flows are piecewise constant between events (ignition, cutoff, a tank running dry), so the tank masses
are piecewise linear in time and are integrated exactly, event to event.

Mass properties. Parts: beam segments (mass per length on the axis, polar and rotary inertia per length),
point masses, booster dry masses and engines at their radial offsets, and the liquid of each tank as a
frozen (solid) column settled at the aft end of its equivalent cylinder. This is the "frozen-liquid"
budget of a mass-properties engineer; the dynamic model replaces each liquid by its slosh analog
(same mass and centre of mass, smaller pitch inertia, no spin inertia; docs/structure.md section 2,
docs/slosh.md).
The inertia tensor is about the instantaneous CG, in body axes (x forward, x_b = s_ref - s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rocketflex.errors import VehicleError
from rocketflex.interp import interp_rows
from rocketflex.vehicle.schema import G0, Tank, Vehicle


@dataclass(frozen=True)
class Part:
    """One mass item: mass [kg], CG position in (station, y, z) [m], inertia about its own CG [kg m^2].

    Attributes
    ----------
    name : str
        The item's name in the vehicle description (``"segment"`` for an unnamed beam segment).
    kind : str
        ``"segment"``, ``"point_mass"``, ``"booster"`` (dry mass), ``"engine"`` or ``"liquid"``.
    mass : float
        Mass [kg].
    position : tuple of float
        CG position ``(station, y, z)`` [m]: station aft from the nose tip, ``y``, ``z`` lateral in body axes.
    inertia : tuple of float
        Principal moments ``(I_xx, I_yy, I_zz)`` about the item's own CG, body axes [kg m^2].
    """

    name: str
    kind: str
    mass: float
    position: tuple[float, float, float]
    inertia: tuple[float, float, float]


@dataclass(frozen=True)
class MassProperties:
    """Mass properties at one time: mass [kg], CG station [m], CG lateral offset (y, z) [m], inertia [kg m^2].

    Attributes
    ----------
    time : float
        Time of flight [s].
    mass : float
        Total mass [kg].
    cg_station : float
        Station of the centre of gravity [m], measured aft from the nose tip.
    cg_offset : tuple of float
        Lateral CG offset ``(y, z)`` from the core axis [m], body axes.
    inertia : (3, 3) ndarray
        Inertia tensor about the CG in body axes (x forward, ``x_b = s_ref - s``) [kg m^2].
    parts : tuple of Part
        The mass items summed (frozen-liquid budget).
    """

    time: float
    mass: float
    cg_station: float
    cg_offset: tuple[float, float]
    inertia: np.ndarray        # (3, 3) about the CG, body axes
    parts: tuple[Part, ...]

    @property
    def principal_moments(self) -> tuple[float, float, float]:
        """The diagonal ``(I_xx, I_yy, I_zz)`` of :attr:`inertia` [kg m^2] (roll, pitch, yaw moments)."""
        return tuple(float(v) for v in np.diag(self.inertia))


def radial_position(radius: float, azimuth_deg: float) -> tuple[float, float]:
    """(y, z) of a point at ``radius`` from the axis at ``azimuth_deg`` (from +y toward +z)."""
    a = math.radians(azimuth_deg)
    return radius * math.cos(a), radius * math.sin(a)


class PropellantTimeline:
    """Exact piecewise-linear liquid mass of every tank against time."""

    def __init__(self, vehicle: Vehicle):
        self.vehicle = vehicle
        self.times, self.masses = _integrate_draining(vehicle)

    def tank_masses(self, t) -> np.ndarray:
        """Liquid mass of each tank [kg] at time(s) t: shape (n_tanks,) or (len(t), n_tanks)."""
        t = np.asarray(t, dtype=float)
        if self.masses.shape[1] == 0:
            return np.zeros(t.shape + (0,))
        return interp_rows(t, self.times, self.masses)

    def tank_flows(self, t: float) -> np.ndarray:
        """Mass flow out of each tank [kg/s] at time t (right-continuous; zero outside the timeline)."""
        # the timeline runs to the last cutoff (or t_final): nothing burns before 0 or from its end on
        if not self.times[0] <= t < self.times[-1]:
            return np.zeros(self.masses.shape[1])
        k = min(int(np.searchsorted(self.times, t, side="right") - 1), len(self.times) - 2)
        dt = self.times[k + 1] - self.times[k]
        return -(self.masses[k + 1] - self.masses[k]) / dt if dt > 0 else np.zeros(self.masses.shape[1])


def _flows(vehicle: Vehicle, masses: np.ndarray, t: float) -> np.ndarray:
    tanks = vehicle.tanks
    flow = np.zeros(len(tanks))
    for e in vehicle.burning_engines(t):
        roles = {tk.role for tk in tanks if e.name in tk.engines}
        shares = {"oxidizer": e.mixture_ratio / (1 + e.mixture_ratio), "fuel": 1 / (1 + e.mixture_ratio)}
        if len(roles) == 1:                        # single-role feed (monopropellant-like): all of the flow
            shares = {r: 1.0 for r in roles}
        for role, share in shares.items():
            feeding = [i for i, tk in enumerate(tanks) if e.name in tk.engines and tk.role == role and masses[i] > 0]
            if not feeding:
                continue
            first = min(tanks[i].drain_order for i in feeding)
            active = [i for i in feeding if tanks[i].drain_order == first]
            load = sum(tanks[i].initial_mass for i in active)
            for i in active:
                flow[i] += e.mass_flow * share * tanks[i].initial_mass / load
    return flow


def _integrate_draining(vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    tanks = vehicle.tanks
    masses = np.array([tk.initial_mass for tk in tanks], dtype=float).reshape(len(tanks))
    events = sorted({0.0} | {e.ignition_time for e in vehicle.engines} | {e.cutoff_time for e in vehicle.engines})
    # to the last cutoff, or further to an analysed flight that outlasts the burn (never shorter: the tanks'
    # state after every cutoff is part of the timeline)
    t_end = max(vehicle.burn_end or 0.0, vehicle.flight.t_final or 0.0)
    times, history = [0.0], [masses.copy()]
    t = 0.0
    while t < t_end:
        flow = _flows(vehicle, masses, t)
        t_next = min([ev for ev in events if ev > t] + [t_end])
        with np.errstate(divide="ignore"):
            dry = np.where(flow > 0, masses / np.where(flow > 0, flow, 1.0), np.inf)
        if np.min(dry, initial=np.inf) < t_next - t:
            i = int(np.argmin(dry))
            t_next = t + dry[i]
            masses = np.maximum(masses - flow * (t_next - t), 0.0)
            masses[i] = 0.0
            _check_not_starved(vehicle, masses, t_next, i)
        else:
            masses = np.maximum(masses - flow * (t_next - t), 0.0)
        t = t_next
        times.append(t)
        history.append(masses.copy())
    return np.array(times), np.array(history)


def _check_not_starved(vehicle: Vehicle, masses: np.ndarray, t: float, emptied: int) -> None:
    tank = vehicle.tanks[emptied]
    for e in vehicle.engines:
        if e.name in tank.engines and t < e.cutoff_time - 1e-9 and e.burning(t):
            left = [i for i, tk in enumerate(vehicle.tanks)
                    if e.name in tk.engines and tk.role == tank.role and masses[i] > 0]
            if not left:
                raise VehicleError(f"tanks[{emptied}].fill", tank.fill,
                                   f"enough {tank.role} for engine '{e.name}' until its cutoff at "
                                   f"{e.cutoff_time:g} s (tank '{tank.name}' runs dry at {t:.2f} s)")


def liquid_height(tank: Tank, mass: float) -> float:
    """Height of the settled liquid in the tank's equivalent flat-bottom cylinder [m]."""
    return mass / (tank.density * math.pi * tank.radius**2)


class MassModel:
    """Mass properties of a vehicle at any time of flight.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle; its propellant timeline (exact piecewise-linear draining) is integrated on construction.
    """

    def __init__(self, vehicle: Vehicle):
        self.vehicle = vehicle
        self.timeline = PropellantTimeline(vehicle)

    @cached_property
    def _fixed_parts(self) -> tuple[Part, ...]:
        v = self.vehicle
        parts = []
        for seg in v.segments:
            m = seg.mass_per_length * seg.length
            rot = seg.rotary_inertia_per_length * seg.length + m * seg.length**2 / 12
            parts.append(Part(seg.name or "segment", "segment", m, (0.5 * (seg.start + seg.end), 0.0, 0.0),
                              (seg.polar_inertia * seg.length, rot, rot)))
        for p in v.point_masses:
            parts.append(Part(p.name, "point_mass", p.mass, (p.station, 0.0, 0.0), p.inertia))
        boosters = {b.name: b for b in v.boosters}
        for b in v.boosters:
            y, z = radial_position(b.radial_offset, b.azimuth_deg)
            parts.append(Part(b.name, "booster", b.dry_mass, (b.dry_cg_station, y, z), b.dry_inertia))
        for e in v.engines:
            y, z = radial_position(e.radial_offset, e.azimuth_deg)
            if e.body != "core":
                by, bz = radial_position(boosters[e.body].radial_offset, boosters[e.body].azimuth_deg)
                y, z = y + by, z + bz
            parts.append(Part(e.name, "engine", e.mass, (e.cg_station, y, z), (0.0, e.inertia_cg, e.inertia_cg)))
        return tuple(parts)

    def tank_position(self, tank: Tank) -> tuple[float, float]:
        """Lateral position of a tank's axis: its body's radial offset.

        Parameters
        ----------
        tank : Tank
            A tank of the vehicle.

        Returns
        -------
        tuple of float
            ``(y, z)`` of the axis of the tank's body [m] (``(0, 0)`` for a core tank).
        """
        if tank.body == "core":
            return 0.0, 0.0
        b = next(b for b in self.vehicle.boosters if b.name == tank.body)
        return radial_position(b.radial_offset, b.azimuth_deg)

    def liquid_parts(self, t: float) -> tuple[Part, ...]:
        """The liquid of each tank that is not empty, as a frozen column settled at the aft end.

        Parameters
        ----------
        t : float
            Time of flight [s].

        Returns
        -------
        tuple of Part
            One ``"liquid"`` part per non-empty tank, in input order: mass [kg], CG at the middle of the
            settled column of its equivalent cylinder [m], solid-cylinder inertia about its CG [kg m^2].
        """
        parts = []
        for tank, m in zip(self.vehicle.tanks, self.timeline.tank_masses(t), strict=True):
            if m <= 0:
                continue
            h = liquid_height(tank, m)
            y, z = self.tank_position(tank)
            r2 = tank.radius**2
            parts.append(Part(tank.name, "liquid", float(m), (tank.bottom_station - h / 2, y, z),
                              (0.5 * m * r2, m * (3 * r2 + h * h) / 12, m * (3 * r2 + h * h) / 12)))
        return tuple(parts)

    def at(self, t: float) -> MassProperties:
        """Mass properties at time ``t`` [s] (frozen-liquid budget).

        Parameters
        ----------
        t : float
            Time of flight [s].

        Returns
        -------
        MassProperties
            Mass [kg], CG [m] and inertia about the CG in body axes [kg m^2].
        """
        parts = self._fixed_parts + self.liquid_parts(t)
        return combine(parts, t)

    def mass(self, t) -> np.ndarray:
        """Total mass at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like
            Time(s) of flight [s].

        Returns
        -------
        ndarray
            Total mass [kg], of the shape of ``t``.
        """
        fixed = sum(p.mass for p in self._fixed_parts)
        return fixed + np.sum(self.timeline.tank_masses(t), axis=-1)

    @property
    def dry_mass(self) -> float:
        """Mass of everything but the liquid propellant [kg]."""
        return sum(p.mass for p in self._fixed_parts)


def combine(parts: tuple[Part, ...], t: float = 0.0) -> MassProperties:
    """Total mass, CG and inertia about the CG (body axes) of a set of parts."""
    m = np.array([p.mass for p in parts])
    pos = np.array([p.position for p in parts])        # (station, y, z)
    total = float(m.sum())
    cg = (m[:, None] * pos).sum(axis=0) / total
    # body axes: x_b = s_ref - s, so the x offset from the CG is -(s - s_cg)
    d = pos - cg
    d[:, 0] *= -1.0
    inertia = np.zeros((3, 3))
    for p, mi, di in zip(parts, m, d, strict=True):
        inertia += np.diag(p.inertia) + mi * (np.dot(di, di) * np.eye(3) - np.outer(di, di))
    return MassProperties(t, total, float(cg[0]), (float(cg[1]), float(cg[2])), inertia, parts)


@dataclass(frozen=True, eq=False)
class MassTable:
    """Frozen-liquid mass properties sampled over the burn (``rocketflex mass``).

    Parameters
    ----------
    times : (n,) ndarray
        Times of flight [s], increasing.
    mass : (n,) ndarray
        Total mass [kg].
    cg_station : (n,) ndarray
        Station of the centre of gravity [m], measured aft from the nose.
    inertia : (n, 3) ndarray
        Moments of inertia ``I_xx`` (roll), ``I_yy``, ``I_zz`` about the CG in body axes [kg m^2] (the diagonal of
        :attr:`MassProperties.inertia`).

    Attributes
    ----------
    times, mass, cg_station, inertia
        As the parameters.
    """

    times: np.ndarray
    mass: np.ndarray
    cg_station: np.ndarray
    inertia: np.ndarray

    #: unit of each :meth:`to_dataframe` column
    UNITS = {"time_s": "s", "mass_kg": "kg", "cg_station_m": "m", "ixx_kgm2": "kg m^2", "iyy_kgm2": "kg m^2",
             "izz_kgm2": "kg m^2"}

    def to_dict(self) -> dict:
        """The ``mass --json`` layout (docs/cli.md).

        Returns
        -------
        dict
            ``times`` [s], ``mass_kg`` [kg], ``cg_station_m`` [m] (lists of floats) and ``inertia_kgm2``
            (a list of ``[I_xx, I_yy, I_zz]`` [kg m^2] per time).
        """
        return {"times": [float(t) for t in self.times], "mass_kg": [float(m) for m in self.mass],
                "cg_station_m": [float(s) for s in self.cg_station],
                "inertia_kgm2": [[float(v) for v in row] for row in self.inertia]}

    def to_dataframe(self):
        """The table as a pandas DataFrame, one row per time.

        Returns
        -------
        pandas.DataFrame
            Columns ``time_s``, ``mass_kg``, ``cg_station_m``, ``ixx_kgm2``, ``iyy_kgm2``, ``izz_kgm2`` (units
            in the names and in ``attrs["units"]``).
        """
        import pandas as pd

        df = pd.DataFrame({"time_s": self.times, "mass_kg": self.mass, "cg_station_m": self.cg_station,
                           "ixx_kgm2": self.inertia[:, 0], "iyy_kgm2": self.inertia[:, 1],
                           "izz_kgm2": self.inertia[:, 2]})
        df.attrs["units"] = dict(self.UNITS)
        return df


def mass_table(vehicle: Vehicle, step: float = 5.0, mass_model: MassModel | None = None) -> MassTable:
    """Mass properties every ``step`` seconds from lift-off to the end of the burn, and at every engine cutoff.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    step : float
        Sampling interval [s]; the end of the burn (:attr:`Vehicle.t_final`) and each engine cutoff up to it are added.
    mass_model : MassModel, optional
        The vehicle's mass model, if already built.

    Returns
    -------
    MassTable
        Time [s], mass [kg], CG station [m] and principal inertia [kg m^2] at each sample.
    """
    mm = mass_model or MassModel(vehicle)
    t_end = vehicle.t_final
    times = np.unique(np.concatenate([np.arange(0.0, t_end, step), [t_end],
                                      [e.cutoff_time for e in vehicle.engines if e.cutoff_time <= t_end]]))
    props = [mm.at(float(t)) for t in times]
    return MassTable(times=times.astype(float), mass=np.array([p.mass for p in props], dtype=float),
                     cg_station=np.array([p.cg_station for p in props], dtype=float),
                     inertia=np.array([np.diag(p.inertia) for p in props], dtype=float).reshape(len(props), 3))


def check_lift_off(vehicle: Vehicle, mass_model: MassModel | None = None) -> None:
    """Raise :class:`VehicleError` if a vehicle that flies under gravity cannot lift off the pad.

    The nominal ascent (:mod:`rocketflex.guidance.trajectory`) holds the vehicle on the pad until its thrust
    exceeds its weight, so that engines may ignite in sequence. This check asks that this happen at an
    ignition: at some ignition time ``t_i`` the engines burning then give, at the pad's ambient pressure, a
    thrust above the weight ``m(t_i) g0`` (thrust-to-weight > 1). A vehicle below that either never leaves the
    pad or leaves it only after burning on it for a while, which is no flight the models describe (they took
    the first as a flight to -58 km, issue 16). Every engine burning at lift-off must also give a positive thrust
    at the pad (``thrust_vac > p_pad exit_area``): the linear nozzle law gives a negative thrust otherwise.

    Vehicles with ``flight.gravity = false`` (the free-beam, tank and engine validation cases) are not
    checked: nothing holds them down or pulls them back, and a vehicle without engines is legitimate there.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    mass_model : MassModel, optional
        Its mass model, if already built.

    Raises
    ------
    VehicleError
        On ``engines`` (none, with gravity), on an engine's ``exit_area`` (negative thrust at the pad) or on
        the ``thrust_vac`` of the first engine burning at the best ignition (thrust-to-weight <= 1).
    """
    if not vehicle.flight.gravity:
        return
    if not vehicle.engines:
        raise VehicleError("engines", (), "at least one engine: with flight.gravity = true a vehicle without "
                           "thrust falls from the pad (flight.gravity = false for a structural or slosh case)")
    if vehicle.flight.atmosphere:
        from rocketflex.aero.atmosphere import us76

        p_pad = float(us76(vehicle.flight.launch_altitude).pressure)
    else:
        p_pad = 0.0
    try:
        mm = mass_model or MassModel(vehicle)
    except VehicleError:             # starvation: the drain model's own error, raised by the analyses that use it
        return
    best = None
    for t in sorted({e.ignition_time for e in vehicle.engines}):
        burning = vehicle.burning_engines(t)
        for e in burning:
            if e.thrust(p_pad) <= 0:
                i = vehicle.engines.index(e)
                raise VehicleError(f"engines[{i}].exit_area", e.exit_area,
                                   f"at most thrust_vac / p_pad = {e.thrust_vac / p_pad:.6g} m^2: the thrust "
                                   f"thrust_vac - p exit_area must be positive at the pad's {p_pad:.0f} Pa")
        thrust = sum(e.thrust(p_pad) for e in burning)
        weight = float(mm.mass(t)) * G0
        if best is None or thrust / weight > best[0]:
            best = (thrust / weight, t, thrust, weight, burning)
        if thrust > weight:
            return
    ratio, t, thrust, weight, burning = best
    i = vehicle.engines.index(burning[0])
    raise VehicleError(f"engines[{i}].thrust_vac", burning[0].thrust_vac,
                       f"enough thrust to lift off: at t = {t:g} s the burning engines give {thrust / 1e3:.4g} kN "
                       f"at the pad against a weight of {weight / 1e3:.4g} kN (thrust-to-weight {ratio:.3g}, "
                       f"expected > 1)")
