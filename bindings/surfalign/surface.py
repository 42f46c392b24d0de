"""Stage 1, surface: the exact solvent-excluded surface of a molecule as a triangle mesh.

A thin layer over the engine's `ses_mesh` (a closed, oriented 2-manifold whose vertices
lie on the exact SES; see engine/include/surfalign/surface.hpp): `ses_surface` takes a
`Molecule` (or coordinates and radii) and returns a `Surface` holding the arrays and the
figures the command line reports. Options keep the engine's names.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from . import _engine
from .chem import InputError, Molecule, RecordError, is_rdkit_mol
from .files import atomic_path
from .points import SurfacePoints, check_known, uniform_points

# The engine's defaults, the one place they are set: the surface stage's probe radius and
# mesh density (surfalign/surface.hpp; the preparation meshes coarser, prepare.hpp) and
# the point spacing.
_DEFAULTS = {**_engine.prepare_defaults(), **_engine.surface_defaults()}


@dataclass(eq=False)    # equal to itself, hashable: == of its arrays would raise
class Surface:
    vertices: np.ndarray        # (nv, 3) float64, Å
    normals: np.ndarray         # (nv, 3) outward unit normals
    faces: np.ndarray           # (nf, 3) int32, counter-clockwise seen from outside
    nearest_atom: np.ndarray    # (nv,) int32: atom whose vdW sphere is nearest
    min_angles: np.ndarray      # (nf,) smallest angle of each triangle, degrees
    area: float                 # Å², of this mesh
    volume: float               # Å³, enclosed by it
    components: int             # outer components kept
    cavities: int               # interior cavities found (and removed)
    cavity_volume: float        # Å³, their total volume
    closed_manifold: bool
    grid_spacing: float         # Å, of the polygonisation grid
    max_abs_distance: float     # Å, largest |exact SES distance| over the vertices
    probe_radius: float
    vertex_density: float
    seconds: float              # wall time of the mesh
    # the atoms it was built from (centres, radii), so points can go onto the exact SES
    atom_xyz: Optional[np.ndarray] = field(default=None, repr=False, compare=False)
    atom_radii: Optional[np.ndarray] = field(default=None, repr=False, compare=False)
    # uniform point sets on this mesh by their options (see points()), made once each
    _points: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_triangles(self) -> int:
        return len(self.faces)

    def __repr__(self) -> str:
        return (f"Surface({self.n_vertices} vertices, {self.n_triangles} triangles, area "
                f"{self.area:.1f} Å², volume {self.volume:.1f} Å³, "
                f"{'closed manifold' if self.closed_manifold else 'NOT a closed manifold'})")

    def min_angle_stats(self) -> dict:
        """Smallest, 1st and 5th percentile and median of the triangles' minimum angles
        (degrees); numpy's linear percentiles, as surfalign-engine reports them."""
        a = np.asarray(self.min_angles, dtype=np.float64)
        if a.size == 0:
            return {"min": None, "p01": None, "p05": None, "median": None}
        p01, p05, median = np.percentile(a, [1, 5, 50])
        return {"min": float(a.min()), "p01": float(p01), "p05": float(p05),
                "median": float(median)}

    def points(self, spacing: float = _DEFAULTS["spacing"], *, point_density=None,
               **engine_options) -> SurfacePoints:
        """Uniform points on this mesh (`surfalign.points.uniform_points`: spacing in Å,
        or point_density in points per Å², and the engine's options), computed once per
        set of options and kept with the surface for the stages that reuse them. The
        options default to the points stage's (METIS start, its own tolerance), not to
        the preparation's (farthest-point start, tighter tolerance: prepare_defaults());
        uniform_points says why they differ and how to get prepare's points."""
        key = (None if point_density is not None else float(spacing), point_density,
               tuple(sorted(engine_options.items())))
        if key not in self._points:
            self._points[key] = uniform_points(self, spacing, point_density=point_density,
                                               **engine_options)
        return self._points[key]

    def write_ply(self, path: str, colors: Optional[np.ndarray] = None) -> None:
        """Binary PLY (vertex x y z nx ny nz [red green blue], face vertex_indices),
        written atomically. colors: (nv, 3) uint8 or None."""
        if colors is None:
            colors = np.zeros((0, 3), dtype=np.uint8)
        colors = np.ascontiguousarray(colors, dtype=np.uint8)
        with atomic_path(path) as tmp:
            _engine.write_ply(tmp, np.ascontiguousarray(self.vertices, dtype=np.float64),
                              np.ascontiguousarray(self.normals, dtype=np.float64),
                              np.ascontiguousarray(self.faces, dtype=np.int32), colors)


def ses_surface(molecule, radii=None, *, probe_radius: float = _DEFAULTS["probe_radius"],
                vertex_density: float = _DEFAULTS["vertex_density"],  # 20, surface.hpp
                surface_hydrogens: bool = _DEFAULTS["surface_hydrogens"],
                **engine_options) -> Surface:
    """The SES mesh of a Molecule, or of coordinates (n, 3) with radii (n,), in Å.

    probe_radius in Å, vertex_density in vertices per Å² (the paper's 20).
    surface_hydrogens=False: the SES of the heavy atoms only (an H bonded to none
    stays), the atoms prepare() meshes with that option (surfalign/prepare.hpp), so its
    points (Surface.points) are prepare()'s; nearest_atom still indexes the molecule's
    atoms. It needs the elements: a Molecule (or RDKit Mol), not bare coordinates.
    Further keyword options go to the engine's `ses_mesh` unchanged (remesh_iterations,
    unbias, max_offset, threads; `surfalign._engine.surface_defaults()` lists them);
    their defaults are the engine's own, documented in surfalign/surface.hpp.
    Raises ValueError for input the engine refuses (empty, non-finite, radius <= 0,
    options out of range) and RuntimeError if the mesh cannot be built."""
    # the binding's keywords (surface_defaults): nanobind's own TypeError names no option
    check_known(engine_options, _engine.surface_defaults(), "ses_surface: unknown option(s)")
    xyz, radii, elements = _atoms(molecule, radii, "ses_surface")
    if surface_hydrogens:
        return atoms_surface(xyz, radii, None, probe_radius=probe_radius,
                             vertex_density=vertex_density, **engine_options)
    if elements is None:
        raise TypeError("ses_surface: surface_hydrogens=False needs the atoms' elements "
                        "to tell the hydrogens: give a Molecule, not coordinates")
    index = _engine.surface_atom_indices(elements, xyz, False)
    return atoms_surface(xyz[index], radii[index], index, probe_radius=probe_radius,
                         vertex_density=vertex_density, **engine_options)


def atoms_surface(xyz, radii, index, *, probe_radius: float, vertex_density: float,
                  **engine_options) -> Surface:
    """The SES mesh of some of a molecule's atoms (xyz, radii: those atoms; index: their
    indices in the molecule, None when they are all of it, in order), its nearest atoms
    by the molecule's indices, as prepare() gives them: ses_surface's mesh and
    PreparedMolecule.surface_at's."""
    xyz = np.ascontiguousarray(xyz, dtype=np.float64).reshape(-1, 3)
    radii = np.ascontiguousarray(radii, dtype=np.float64).reshape(-1)
    t0 = time.perf_counter()
    # index: an atom refused is named by the molecule's number, and a symmetric
    # molecule's frame takes the atoms in the molecule's order (surfalign/surface.hpp)
    m = _engine.ses_mesh(xyz, radii, probe_radius=probe_radius,
                         vertex_density=vertex_density,
                         input_index=[] if index is None else [int(i) for i in index],
                         **engine_options)
    seconds = time.perf_counter() - t0
    nearest = np.asarray(m["nearest_atom"])
    if index is not None:
        index = np.asarray(index)
        known = (nearest >= 0) & (nearest < len(index))
        nearest = np.where(known, index[np.where(known, nearest, 0)], nearest)
    return Surface(
        vertices=np.asarray(m["vertices"]), normals=np.asarray(m["normals"]),
        faces=np.asarray(m["faces"]), nearest_atom=nearest,
        min_angles=np.asarray(m["min_angles"]),
        area=float(m["area"]), volume=float(m["volume"]),
        components=int(m["components"]), cavities=int(m["cavities"]),
        cavity_volume=float(m["cavity_volume"]),
        closed_manifold=bool(m["closed_manifold"]),
        grid_spacing=float(m["grid_spacing"]),
        max_abs_distance=float(m["max_abs_distance"]),
        probe_radius=float(probe_radius), vertex_density=float(vertex_density),
        seconds=seconds, atom_xyz=xyz, atom_radii=radii)


def ses_signed_distance(molecule, points, radii=None, *, probe_radius: float = 1.4):
    """The exact SES signed distance (Å; > 0 on the solvent side) at each point (m, 3)."""
    xyz, radii, _ = _atoms(molecule, radii, "ses_signed_distance")
    return _engine.ses_signed_distance(
        xyz, radii, float(probe_radius),
        np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3))


def _atoms(molecule, radii, function: str) -> tuple:
    """(xyz (n, 3), radii (n,)) float64 and the elements (a list; None for bare
    coordinates) of a Molecule, or of coordinates with radii. A RecordError (a record
    read_molecules could not read) raises its own message as InputError, as prepare()
    does, not a complaint about missing radii. An RDKit Mol is read as prepare() reads
    it (Molecule.from_rdkit), a PreparedMolecule is its molecule."""
    from .align import molecule_of
    if isinstance(molecule, RecordError):
        raise InputError(molecule)
    molecule = molecule_of(molecule)
    if is_rdkit_mol(molecule):
        molecule = Molecule.from_rdkit(molecule)
    elements = None
    if isinstance(molecule, Molecule):
        if radii is not None:
            raise TypeError("radii come with the Molecule; pass them only with coordinates")
        xyz, radii, elements = molecule.xyz, molecule.radii, list(molecule.elements)
    else:
        if radii is None:
            raise TypeError(f"{function}(xyz, radii): radii are needed with coordinates "
                            "(or give a Molecule of surfalign.read_molecules)")
        xyz = molecule
    return (np.ascontiguousarray(xyz, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(radii, dtype=np.float64).reshape(-1), elements)
