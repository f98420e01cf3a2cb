"""Analyses of a coupled model: simulation, linearisation, stability and flutter sweeps, loads, dispersions."""
