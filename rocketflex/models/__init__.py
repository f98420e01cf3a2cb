"""Reduced models beside the coupled one: the four-degree-of-freedom flutter model (flutter4)."""
