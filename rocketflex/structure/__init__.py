"""Structural model of the vehicle: core beam finite elements, boosters, free-free modes, modal slices.

One module per step (theory note: ``docs/structure.md``):

* :mod:`~rocketflex.structure.model` -- model description (beam, point masses, boosters, attachments);
* :mod:`~rocketflex.structure.mesh` -- node insertion, subdivision and merging;
* :mod:`~rocketflex.structure.elements` -- Hermite and linear element matrices, interpolation ``N(s)``;
* :mod:`~rocketflex.structure.assembly` -- ``K``, ``M``, DOF bookkeeping, rigid-body modes, mechanisms;
* :mod:`~rocketflex.structure.lanczos` -- shift-invert block Lanczos eigensolver;
* :mod:`~rocketflex.structure.freefree` -- free-free modes (dense or Lanczos), OpenBLAS thread control;
* :mod:`~rocketflex.structure.diagnose` -- the error for an elastic mode at the zero level;
* :mod:`~rocketflex.structure.families` -- energy shares, degenerate groups, normalisation rule;
* :mod:`~rocketflex.structure.basis` -- :class:`ModalBasis` and its interpolation;
* :mod:`~rocketflex.structure.tracking` -- MAC, mode tracking, :class:`ModalSlices`;
* :mod:`~rocketflex.structure.slices` -- modes of a sequence of time slices;
* :mod:`~rocketflex.structure.modal_csv` -- CSV exchange;
* :mod:`~rocketflex.structure.build` -- from a vehicle to its beam model and cached modal results.
"""

from .assembly import DofInfo, assemble, rigid_body_modes
from .basis import DOF_NAMES, ModalBasis, Mode
from .elements import hermite_element, shape_functions
from .families import FAMILIES, energy_shares, normalisation_factor
from .freefree import free_free_modes, limit_blas_threads
from .mesh import refine_beam, refine_nodes
from .modal_csv import CSV_COLUMNS, read_modal_csv, write_modal_csv
from .model import AttachmentFE, BeamFE, PointMassFE, RigidBodyFE
from .slices import free_free_slices
from .tracking import ModalSlices, mac, track_modes

__all__ = [
    "AttachmentFE",
    "BeamFE",
    "CSV_COLUMNS",
    "DOF_NAMES",
    "DofInfo",
    "FAMILIES",
    "ModalBasis",
    "ModalSlices",
    "Mode",
    "PointMassFE",
    "RigidBodyFE",
    "assemble",
    "energy_shares",
    "free_free_modes",
    "free_free_slices",
    "hermite_element",
    "limit_blas_threads",
    "mac",
    "normalisation_factor",
    "read_modal_csv",
    "refine_beam",
    "refine_nodes",
    "rigid_body_modes",
    "shape_functions",
    "track_modes",
    "write_modal_csv",
]
