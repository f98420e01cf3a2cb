"""The contributions to the coupled equations of motion, one module per physical effect.

Each is a function of the shared :class:`rocketflex.eom.context.Context` returning a
:class:`rocketflex.eom.context.Contribution` (kinetic energy, potential energy, generalized forces, loads by
output source); :mod:`rocketflex.eom.assemble` sums them into Lagrange's equations and the outputs.

- ``structure``: the beam, point masses, fixed liquid, locked engines, boosters; modal and geometric stiffness;
- ``engines``: gimballed engine bodies and the thrust of every engine;
- ``slosh``: slosh particles and their springs and dampers;
- ``aero``: strip normal forces and the axial force;
- ``axial``: the rigid specific force of the applied loads (geometric stiffness, slosh stiffness);
- ``gravity``: gravity on every mass element and its potential;
- ``actuators``: the gimbal rows (driven coordinates) and the command mixing;
- ``loads``: the internal loads by force summation at the output stations (docs/loads.md);
- ``outputs``: every output signal.
"""
