"""Aerodynamics: atmosphere, wind, aerodynamic tables and the vehicle's aero strips."""
