r"""The rigid specific force of the applied loads along the body axis.

    a_x = (F_thrust,x + F_aero,axial) / m_total

It sets the geometric stiffness of the axial load (module structure) and the slosh spring stiffness (module
slosh). It is taken from the applied loads, never from the unknown accelerations, so that the residual stays
linear in the accelerations (docs/eom.md); gravity does not load the vehicle (free fall is unloaded).
"""

from __future__ import annotations

from rocketflex.eom.context import Context
from rocketflex.eom.contributions.aero import axial_force
from rocketflex.eom.contributions.engines import thrust


def axial_accel(ctx: Context):
    """a_x [m/s^2] (module docstring)."""
    m_total = ctx.P["m_total"][0]
    return (ctx.once(thrust).force[0] + ctx.once(axial_force).force[0]) / m_total
