"""surfalign: align drug-sized molecules by matching uniform points on their
solvent-excluded surfaces (after Baum & Hege, CompLife 2006).

    import surfalign
    for record in surfalign.read_molecules("ligands.sdf"):
        if isinstance(record, surfalign.RecordError):
            print(record)
            continue
        surface = surfalign.ses_surface(record, probe_radius=1.4, vertex_density=20.0)
        print(record.name, surface.area, surface.volume, surface.closed_manifold)
"""

from .align import (Aligner, Alignment, PreparedMolecule, align, align_defaults, apply_transform,
                    prepare, prepare_defaults, prepare_many, prepare_stream, score)
from .multi import MultipleAlignment, multi, multi_defaults
from .chem import InputError, Molecule, RecordError, read_molecule, read_molecules
from .conformers import conformer_groups, generate_conformers
from .library import Library, LibraryError, prepare_library
from .screen import Hit, Screen, ScreenResult, screen
from .points import SurfacePoints, farthest_point_sample, uniform_points
from .surface import Surface, ses_signed_distance, ses_surface
from .tables import to_pandas
from . import html, views   # pages, colours and files of alignments

# The one version number is pyproject.toml's, compiled into the engine by the build
# (importlib.metadata would find the same, but importing it was a third of the time of
# `surfalign --help`).
from ._engine import __version__

__all__ = [
    "Aligner", "Alignment", "PreparedMolecule", "align", "align_defaults", "apply_transform",
    "prepare", "prepare_defaults", "prepare_many", "prepare_stream", "score",
    "MultipleAlignment", "multi", "multi_defaults",
    "Hit", "Library", "LibraryError", "Screen", "ScreenResult", "conformer_groups",
    "generate_conformers", "prepare_library", "screen",
    "InputError", "Molecule", "RecordError", "Surface", "__version__", "read_molecule",
    "read_molecules", "ses_signed_distance", "ses_surface",
    "SurfacePoints", "farthest_point_sample", "uniform_points", "to_pandas",
]
