"""Mesh extremes (issue 16, item 6): what double precision cannot resolve is refused at load or is an error, never
a silently wrong mode.

Cause (measured, see rocketflex.structure.freefree.strain_energy_quotients): the assembled stiffness of an element
of length h is of size EI/h^3 while a smooth mode's energy is of size omega^2, so the rounding of the low
eigenvalues grows as (L/h)^4; the solver's eigenvalue (factorised from the assembled matrices) has that floor, the
element-wise strain energy of the same shape only (L/h)^2. On the uniform beam at 5,000 elements bend 1 came out
at 5.60116 Hz from the solver and 5.5952873 Hz from its strain energy (closed form 5.5952872 Hz).
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest

from rocketflex.errors import AnalysisError, VehicleError
from rocketflex.structure.build import beam_model, modes_at
from rocketflex.structure.freefree import EIGENVALUE_RTOL, free_free_modes, strain_energy_quotients
from rocketflex.structure.mesh import MERGE_FRACTION, refine_beam
from rocketflex.vehicle.io import load_vehicle
from rocketflex.vehicle.schema import MAX_BEAM_ELEMENTS, MIN_SEGMENT_FRACTION

BEND = {"bend_y": 1, "bend_z": 0, "torsion": 0, "axial": 0, "booster": 0}


def uniform_bend1_hz() -> float:
    """Closed form of the free-free uniform beam (rocketflex/data/uniform_beam.toml): (4.7300 / L)^2 sqrt(EI/m)."""
    return (4.730040745 / 30.0) ** 2 * math.sqrt(2.0e9 / 1000.0) / (2 * math.pi)


def test_strain_energy_quotient_is_the_eigenvalue_on_an_ordinary_mesh():
    v = load_vehicle("default")
    basis = modes_at(v, 0.0)
    rq = strain_energy_quotients(beam_model(v, 0.0), basis)
    lam = np.array([m.omega**2 for m in basis.modes])
    np.testing.assert_allclose(rq, lam, rtol=EIGENVALUE_RTOL / 100)       # measured 1.2e-10


def test_too_fine_a_mesh_is_an_analysis_error_not_a_wrong_mode():
    """3,000 elements: bend 1 off by about 1e-4 from the solver (growth (L/h)^4), caught by the energy check."""
    v = load_vehicle("uniform-beam")
    beam = refine_beam(beam_model(v, 0.0), max_length=30.0 / 3000)
    with pytest.raises(AnalysisError, match=r"bend_y 1 at .* Hz from the eigen-solver is 5\.5952\d* Hz by its "
                                            r"strain energy") as err:
        free_free_modes(beam, BEND)
    assert "\n" not in str(err.value)
    assert uniform_bend1_hz() == pytest.approx(5.5952872, rel=1e-7)


@pytest.mark.parametrize("h", [1e-6, 1e-12])
def test_tiny_element_is_an_analysis_error(h):
    """A 1 um first element (bend 3 off by 9 %) and a 1e-12 m one (no eigenpair converged at all)."""
    v = load_vehicle("uniform-beam")
    beam = refine_beam(beam_model(v, 0.0), extra_stations=[h], merge_tol=0.0)
    assert np.diff(beam.nodes).min() == pytest.approx(h)
    with pytest.raises(AnalysisError, match="double precision"):
        free_free_modes(beam, 3)


@pytest.mark.parametrize("n", [20_000, 100_000, 1_000_000, 1_000_000_000])
def test_too_many_beam_elements_is_a_load_error(tmp_path, n):
    path = tmp_path / "v.toml"
    text = load_vehicle.__globals__["resources"].files("rocketflex.data").joinpath("uniform_beam.toml").read_text()
    path.write_text(text.replace("beam_elements = 100", f"beam_elements = {n}"))
    with pytest.raises(VehicleError, match=rf"beam_elements = {n}: expected at most {MAX_BEAM_ELEMENTS} elements"):
        load_vehicle(path)


def test_max_beam_elements_is_resolved():
    """At the cap the uniform beam's modes pass the energy check and bend 1 is the closed form."""
    v = dc.replace(load_vehicle("uniform-beam"), beam_elements=MAX_BEAM_ELEMENTS)
    basis = modes_at(v, 0.0, n_per_family=BEND)
    assert basis.modes[0].omega / (2 * math.pi) == pytest.approx(uniform_bend1_hz(), rel=1e-6)


@pytest.mark.parametrize("h", [1e-3, 1e-6, 1e-12])
def test_segment_shorter_than_a_twentieth_element_is_a_load_error(h):
    """1 mm, 1 um and 1e-12 m first segments on the default vehicle (50 m, 120 elements: a 20.8 mm floor)."""
    v = load_vehicle("default")
    s0 = v.segments[0]
    first = dc.replace(s0, end=h, diameter_end=s0.diameter)
    with pytest.raises(VehicleError, match=r"segments\[0\]\.end = .*: expected a segment of at least 0\.0208 m"):
        dc.replace(v, segments=(first, dc.replace(s0, start=h)) + v.segments[1:])


def test_segment_floor_is_the_merge_fraction():
    assert MIN_SEGMENT_FRACTION == MERGE_FRACTION


def test_dense_solution_that_cannot_fit_is_refused_before_allocating(monkeypatch):
    from rocketflex import runtime

    beam = beam_model(load_vehicle("uniform-beam"), 0.0)
    monkeypatch.setattr(runtime, "available_memory", lambda: 1_000_000)        # 1 MB
    with pytest.raises(AnalysisError, match=r"the dense eigen-solution of 606 DOFs needs about 0\.0147 GB"):
        free_free_modes(beam, 2, method="dense")
