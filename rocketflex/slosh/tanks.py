"""The liquid in every tank at a time of flight: fill height, slosh analog, fixed mass, all by station.

Heights from :mod:`rocketflex.slosh.analogs` are measured up from the bottom of the tank's equivalent flat-bottom
cylinder (``Tank.bottom_station``); stations are ``bottom_station - height``. Tanks with a user
``slosh_table`` take their first-mode parameters from it (interpolated in fill fraction) instead of the
cylinder theory; their fixed mass and its location follow from conservation of mass and centre of mass
(liquid CG at half the fill height), and the fixed mass's pitch inertia from the frozen column minus the
slosh mass's share about the liquid CG, clipped at zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rocketflex.slosh.analogs import SloshModel, cylinder_slosh, smooth_wall_damping
from rocketflex.vehicle.mass import MassModel, liquid_height
from rocketflex.vehicle.schema import G0, Tank, Vehicle

#: unit of each column of :meth:`TankState.to_dataframe` and :meth:`SloshSummary.to_dataframe`
SLOSH_UNITS = {"tank": "-", "mode": "-", "frequency_hz": "Hz", "slosh_mass_kg": "kg", "station_m": "m",
               "pendulum_length_m": "m", "hinge_station_m": "m", "damping_ratio": "-", "radius_m": "m",
               "fill_height_m": "m", "liquid_mass_kg": "kg", "axial_accel_mps2": "m/s^2", "fixed_mass_kg": "kg",
               "fixed_mass_station_m": "m"}


@dataclass(frozen=True)
class TankState:
    """One tank's liquid at one time, with its slosh analog located by station.

    Parameters
    ----------
    tank : Tank
        The tank's description.
    index : int
        Position of the tank in ``vehicle.tanks``.
    liquid_mass : float
        Liquid in the tank [kg].
    fill_height : float
        Height of the settled liquid in the tank's equivalent flat-bottom cylinder [m].
    axial_accel : float
        Apparent axial acceleration the analog was built for [m/s^2] (as given; the analog clips it at 0).
    model : SloshModel
        The slosh analog: per mode frequency [rad/s], slosh mass [kg], heights and pendulum length [m], damping
        ratio [-]; the fixed mass [kg] and its height [m].
    position_yz : tuple of float
        Lateral position of the tank axis (booster tanks) [m].

    Attributes
    ----------
    name : str
        The tank's name.
    slosh_stations, hinge_stations : ndarray
        Stations of the slosh masses at rest and of the pendulum hinges [m], per mode.
    fixed_station, liquid_cg_station : float
        Stations of the fixed (non-sloshing) mass and of the liquid's centre of gravity [m].
    """

    tank: Tank
    index: int
    liquid_mass: float
    fill_height: float
    axial_accel: float
    model: SloshModel
    position_yz: tuple[float, float]     # lateral position of the tank axis (booster tanks) [m]

    @property
    def name(self) -> str:
        """The tank's name."""
        return self.tank.name

    def station(self, height) -> np.ndarray:
        """Station of a height in the tank's equivalent cylinder: ``bottom_station - height``.

        Parameters
        ----------
        height : float or array_like
            Height(s) above the bottom of the equivalent flat-bottom cylinder [m].

        Returns
        -------
        ndarray
            Station(s) [m], measured aft from the nose tip.
        """
        return self.tank.bottom_station - np.asarray(height)

    @property
    def slosh_stations(self) -> np.ndarray:
        """Stations of the slosh masses at rest [m]."""
        return self.station(self.model.slosh_heights)

    @property
    def hinge_stations(self) -> np.ndarray:
        """Stations of the pendulum hinges [m], per mode."""
        return self.station(self.model.hinge_heights)

    @property
    def fixed_station(self) -> float:
        """Station of the fixed (non-sloshing) mass [m]."""
        return float(self.station(self.model.fixed_height))

    @property
    def liquid_cg_station(self) -> float:
        """Station of the liquid's centre of gravity (half the fill height) [m]."""
        return float(self.station(self.fill_height / 2))

    def mode_dicts(self) -> list[dict]:
        """The slosh modes as dicts (the ``modes`` list of :meth:`to_dict`).

        Returns
        -------
        list of dict
            Per slosh mode ``{frequency_hz [Hz], slosh_mass_kg [kg], station_m [m], pendulum_length_m [m],
            hinge_station_m [m], damping_ratio [-]}``.
        """
        m = self.model
        return [{"frequency_hz": float(m.frequencies_hz[k]), "slosh_mass_kg": float(m.slosh_masses[k]),
                 "station_m": float(self.slosh_stations[k]), "pendulum_length_m": float(m.pendulum_lengths[k]),
                 "hinge_station_m": float(self.hinge_stations[k]), "damping_ratio": float(m.damping_ratios[k])}
                for k in range(len(m.slosh_masses))]

    def to_dict(self) -> dict:
        """The tank's entry of ``slosh --json`` (docs/cli.md).

        Returns
        -------
        dict
            ``name``, ``radius_m`` [m], ``fill_height_m`` [m], ``liquid_mass_kg`` [kg], ``axial_accel_mps2``
            [m/s^2], ``modes`` (:meth:`mode_dicts`), ``fixed_mass_kg`` [kg], ``fixed_mass_station_m`` [m].
        """
        return {"name": self.name, "radius_m": float(self.tank.radius), "fill_height_m": float(self.fill_height),
                "liquid_mass_kg": float(self.liquid_mass), "axial_accel_mps2": float(self.axial_accel),
                "modes": self.mode_dicts(), "fixed_mass_kg": float(self.model.fixed_mass),
                "fixed_mass_station_m": self.fixed_station}

    def to_dataframe(self):
        """The tank as a pandas DataFrame, one row per slosh mode.

        Returns
        -------
        pandas.DataFrame
            Columns ``tank``, ``mode`` (1-based) and the :meth:`mode_dicts` columns, then the tank's
            ``radius_m``, ``fill_height_m``, ``liquid_mass_kg``, ``axial_accel_mps2``, ``fixed_mass_kg`` and
            ``fixed_mass_station_m`` repeated (units in the names and in ``attrs["units"]``).
        """
        import pandas as pd

        tank = {k: v for k, v in self.to_dict().items() if k not in ("name", "modes")}
        rows = [{"tank": self.name, "mode": k, **md, **tank} for k, md in enumerate(self.mode_dicts(), 1)]
        df = pd.DataFrame(rows, columns=list(SLOSH_UNITS))
        df.attrs["units"] = dict(SLOSH_UNITS)
        return df


def tank_model(tank: Tank, liquid_mass: float, axial_accel: float) -> SloshModel:
    """Slosh analog of one tank's liquid (cylinder theory or the user table)."""
    h = max(liquid_height(tank, liquid_mass), 1e-6 * tank.radius)
    a = max(axial_accel, 0.0)
    if tank.slosh_table is None:
        zeta = tank.damping_ratio
        if zeta is None and a <= 0:     # the correlation diverges at zero g: evaluate it at 1 g
            zeta = [smooth_wall_damping(tank.radius, h, G0, tank.kinematic_viscosity, mode=k)
                    for k in range(1, tank.slosh_modes + 1)]
        return cylinder_slosh(tank.radius, h, tank.density, a, n_modes=tank.slosh_modes, kind=tank.slosh_model,
                              kinematic_viscosity=tank.kinematic_viscosity, damping_ratio=zeta)
    tab = tank.slosh_table
    fill = liquid_mass / tank.capacity
    frac = float(np.interp(fill, tab.fill, tab.mass_fraction))
    length = float(np.interp(fill, tab.fill, tab.pendulum_length))
    height = float(np.interp(fill, tab.fill, tab.height))
    zeta = tank.damping_ratio if tank.damping_ratio is not None else float(np.interp(fill, tab.fill, tab.damping_ratio))
    m1 = frac * liquid_mass
    m0 = liquid_mass - m1
    omega = math.sqrt(a / length)
    bob = height                                   # rest height of the slosh mass (the bob, for a pendulum)
    h0 = (liquid_mass * h / 2 - m1 * bob) / m0 if m0 > 0 else h / 2
    r2 = tank.radius**2
    solid = liquid_mass * (3 * r2 + h * h) / 12
    inertia0 = max(solid - m1 * (bob - h / 2) ** 2 - m0 * (h0 - h / 2) ** 2, 0.0)
    return SloshModel(kind=tank.slosh_model, liquid_mass=liquid_mass, fill_height=h, radius=tank.radius,
                      axial_accel=a, frequencies=np.array([omega]), slosh_masses=np.array([m1]),
                      slosh_heights=np.array([bob]), pendulum_lengths=np.array([length]),
                      hinge_heights=np.array([bob + length]), spring_stiffness_per_accel=np.array([m1 / length]),
                      damping_ratios=np.array([zeta]), fixed_mass=m0, fixed_height=h0, fixed_inertia=inertia0)


def tank_states(vehicle: Vehicle, t: float, axial_accel: float, mass_model: MassModel | None = None
                ) -> tuple[TankState, ...]:
    """Every tank's liquid and slosh analog at time ``t`` under apparent axial acceleration ``axial_accel``.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    t : float
        Time of flight [s] (sets the liquid masses).
    axial_accel : float
        Apparent axial acceleration [m/s^2] (thrust and drag over mass; the analog clips it at 0).
    mass_model : MassModel, optional
        The vehicle's mass model, if already built.

    Returns
    -------
    tuple of TankState
        One per tank, in ``vehicle.tanks`` order (an empty tank keeps a trace of liquid, 1e-6 of its
        capacity).
    """
    mm = mass_model or MassModel(vehicle)
    masses = mm.timeline.tank_masses(t)
    out = []
    for i, (tank, m) in enumerate(zip(vehicle.tanks, masses, strict=True)):
        m = max(float(m), 1e-6 * tank.capacity)       # an empty tank keeps a trace of liquid (no zero divisions)
        out.append(TankState(tank, i, m, liquid_height(tank, m), axial_accel, tank_model(tank, m, axial_accel),
                             mm.tank_position(tank)))
    return tuple(out)


@dataclass(frozen=True)
class SloshSummary:
    """The slosh analog of every tank at one time of flight, on the nominal ascent (``rocketflex slosh``).

    Parameters
    ----------
    time : float
        Time of flight [s].
    tanks : tuple of TankState
        Every tank, in ``vehicle.tanks`` order, its analog built for the nominal ascent's apparent axial
        acceleration at ``time`` (each ``TankState.axial_accel``, m/s^2).

    Attributes
    ----------
    time, tanks
        As the parameters.
    """

    time: float
    tanks: tuple[TankState, ...]

    def to_dict(self) -> dict:
        """The ``slosh --json`` layout (docs/cli.md).

        Returns
        -------
        dict
            ``time`` [s] and ``tanks``, one :meth:`TankState.to_dict` per tank.
        """
        return {"time": float(self.time), "tanks": [ts.to_dict() for ts in self.tanks]}

    def to_dataframe(self):
        """The analogs as a pandas DataFrame, one row per tank and slosh mode.

        Every tank has at least one mode.

        Returns
        -------
        pandas.DataFrame
            Columns as :meth:`TankState.to_dataframe`; ``attrs``: ``units`` (per column) and ``time_s``.
        """
        import pandas as pd

        frames = [ts.to_dataframe() for ts in self.tanks]
        df = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=list(SLOSH_UNITS))
        df.attrs.update(units=dict(SLOSH_UNITS), time_s=float(self.time))
        return df


def slosh_summary(vehicle: Vehicle, t: float, mass_model: MassModel | None = None) -> SloshSummary:
    """Every tank's slosh analog at time ``t`` under the nominal ascent's apparent axial acceleration.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    t : float
        Time of flight [s].
    mass_model : MassModel, optional
        The vehicle's mass model, if already built.

    Returns
    -------
    SloshSummary
        Every tank's analog: frequencies [Hz], slosh masses [kg], stations [m], damping ratios [-].
    """
    from rocketflex.guidance.trajectory import nominal_trajectory

    traj = nominal_trajectory(vehicle)
    a_x = float(np.interp(t, traj.times, traj.axial_accel))
    return SloshSummary(float(t), tank_states(vehicle, t, a_x, mass_model))
