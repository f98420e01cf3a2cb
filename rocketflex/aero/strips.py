"""A vehicle's aerodynamic strips: stations, normal-force slope per strip against Mach, axial force.

The body is cut into ``aero.strips`` equal strips over its length (independent of the beam nodes). Each
strip carries C_N_alpha_j (per rad, referred to S_ref) and acts at its load centroid on the core axis.

* ``slender-body``: Munk's theory on the *total* cross-section of the vehicle, S(s) = core + boosters, so
  the booster noses load the strips they span (applied on the core axis at the same station: the booster's
  own elastic/booster-mode motion does not change its aerodynamic load - a documented simplification). The
  booster bases, like the vehicle base, carry no negative lift (separated base flow). Mach-independent.
* ``table``: the user's dC_N/ds(s, M), integrated over each strip (trapezoid on a fine grid) at every
  table Mach, then smooth in Mach (monotone cubic, :class:`rocketflex.aero.tables.SmoothTable`).

A uniform ``cylinder_cn_alpha_per_length`` (viscous crossflow, per metre) is added to either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rocketflex.aero.tables import AxialForceTable, SmoothTable, strip_cn_alpha
from rocketflex.vehicle.schema import Vehicle


def reference_area(vehicle: Vehicle) -> float:
    if vehicle.aero.reference_area is not None:
        return vehicle.aero.reference_area
    d = max(s.diameter_aft for s in vehicle.segments)
    return math.pi * d * d / 4


def area_profile(vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """(stations, equivalent diameters) of the total cross-section: sqrt(d_core^2 + sum d_booster^2)."""
    st = [0.0]
    for seg in vehicle.segments:
        st += [seg.start, seg.end]
    for b in vehicle.boosters:
        st += [b.start, b.start + b.nose_length]
    st = np.unique(np.array(st))
    length = vehicle.length
    # core: piecewise linear per segment (steps at segment joints are repeated stations)
    stations, diam = [], []
    for seg in vehicle.segments:
        inner = st[(st >= seg.start) & (st <= seg.end)]
        for s in inner:
            w = (s - seg.start) / seg.length
            stations.append(s)
            diam.append((1 - w) * seg.diameter + w * seg.diameter_aft)
    stations = np.array(stations)
    d2 = np.array(diam) ** 2
    for b in vehicle.boosters:
        ramp = np.clip((stations - b.start) / max(b.nose_length, 1e-9), 0.0, 1.0)
        d2 = d2 + (b.diameter * ramp) ** 2 * (stations <= length)
    return stations, np.sqrt(d2)


@dataclass(frozen=True)
class AeroStrips:
    """Aerodynamic strips of a vehicle."""

    edges: np.ndarray          # (k + 1,) strip edges [m]
    stations: np.ndarray       # (k,) load centroid of each strip [m]
    mach: np.ndarray           # (nm,) Mach nodes of the strip table
    cn_alpha: np.ndarray       # (nm, k) C_N_alpha of each strip [1/rad], referred to reference_area
    reference_area: float
    axial: AxialForceTable

    @property
    def table(self) -> SmoothTable:
        return SmoothTable(self.mach, self.cn_alpha, "pchip", "strip_cn_alpha")

    def cn_alpha_at(self, mach: float) -> np.ndarray:
        return self.table.evaluate(mach)

    def total(self, mach: float = 0.5) -> float:
        return float(np.sum(self.cn_alpha_at(mach)))

    def center_of_pressure(self, mach: float = 0.5) -> float:
        c = self.cn_alpha_at(mach)
        return float(c @ self.stations / c.sum())


def aero_strips(vehicle: Vehicle) -> AeroStrips:
    """The strips of ``vehicle`` (see the module docstring)."""
    aero = vehicle.aero
    length = vehicle.length
    edges = np.linspace(0.0, length, aero.strips + 1)
    sref = reference_area(vehicle)
    width = np.diff(edges)
    fine = np.linspace(0.0, length, 40 * aero.strips + 1)
    if aero.normal_force == "slender-body":
        ps, pd = area_profile(vehicle)
        loads = strip_cn_alpha(edges, ps, pd, sref)
        fine_loads = strip_cn_alpha(fine, ps, pd, sref)
        mach = np.array([0.0])
        cn = loads[None, :]
        centroid = _centroids(edges, fine, fine_loads)
    else:
        tab = aero.table
        mach = np.array(tab.mach)
        rows = np.array(tab.cn_alpha_per_length)
        f = np.array([np.interp(fine, tab.stations, r, left=0.0, right=0.0) for r in rows])
        seg = 0.5 * (f[:, 1:] + f[:, :-1]) * np.diff(fine)[None, :]
        cn = np.array([_bin(edges, fine, row) for row in seg])
        centroid = _centroids(edges, fine, seg.mean(axis=0))
    crossflow = aero.cylinder_cn_alpha_per_length * width
    mid = 0.5 * (edges[:-1] + edges[1:])
    total = cn + crossflow[None, :]
    base = cn.mean(axis=0)
    stations = np.where(np.abs(base) + crossflow > 0, (base * centroid + crossflow * mid)
                        / np.where(np.abs(base) + crossflow > 0, base + crossflow, 1.0), mid)
    axial = AxialForceTable(np.array(aero.axial_mach), np.array(aero.axial_ca))
    return AeroStrips(edges, stations, mach, total, sref, axial)


def _bin(edges: np.ndarray, fine: np.ndarray, fine_loads: np.ndarray) -> np.ndarray:
    mids = 0.5 * (fine[1:] + fine[:-1])
    idx = np.clip(np.searchsorted(edges, mids) - 1, 0, len(edges) - 2)
    return np.bincount(idx, weights=fine_loads, minlength=len(edges) - 1)


def _centroids(edges: np.ndarray, fine: np.ndarray, fine_loads: np.ndarray) -> np.ndarray:
    mids = 0.5 * (fine[1:] + fine[:-1])
    load = _bin(edges, fine, fine_loads)
    moment = _bin(edges, fine, fine_loads * mids)
    centre = 0.5 * (edges[1:] + edges[:-1])
    return np.where(np.abs(load) > 1e-14, moment / np.where(np.abs(load) > 1e-14, load, 1.0), centre)


def total_cn_alpha(vehicle: Vehicle, mach: float = 0.5) -> float:
    """Total normal-force slope C_N_alpha [1/rad] of the vehicle, referred to its reference area."""
    return aero_strips(vehicle).total(mach)
