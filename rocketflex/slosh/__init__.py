"""Propellant slosh: the equivalent mechanical analogs and the state of the liquid in every tank."""
