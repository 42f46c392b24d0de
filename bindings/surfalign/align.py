"""Pairwise alignment: a probe molecule placed onto a reference by matching their surface
points (Baum & Hege 2006, §2.2; the engine's alignment stage, see
engine/include/surfalign/alignment.hpp).

    import surfalign
    ref = surfalign.prepare(reference_mol)            # mesh + points + properties, reusable
    for a in surfalign.align(ref, probe_mol, top=3):
        print(a.rank, a.score, a.rmsd, a.n_matched)
        pose = a.aligned_mol()                        # an RDKit Mol in the reference frame

`prepare` builds what the matcher compares (a `PreparedMolecule`: the SES mesh, uniform
points on it, and per point the class and fields of `surfalign.properties`); it is the
expensive step, so prepare a molecule once and align it many times (it pickles). Matching
options are the engine's, by the engine's names; their defaults live in the engine only
(`align_defaults()`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional, Union

import numpy as np

from . import _engine
from .chem import Molecule
from .properties import AtomProperties, PointProperties, atom_properties, point_properties
from .surface import Surface, ses_surface

# How heavy atoms are typed for the starts' correspondence graph (atoms correspond when
# their codes are equal). "pharmacophore": element group (C; N/O; S/P; halogen; other) +
# donor/acceptor/charge/aromatic bits, so an amide N may stand for an amide O but an
# aromatic C never for an sp3 C. On the PKA pairs it placed more ligands than plain
# elements (0.47 against 0.42) or than adding ring membership or hybridisation (0.44-0.45),
# and it leaves fewer, better cliques than "any" (every atom matches every atom).
ATOM_TYPINGS = ("pharmacophore", "element", "any")


def _has_engine() -> bool:
    return hasattr(_engine, "align_surfaces")


def _need_engine():
    if not _has_engine():
        raise RuntimeError("this build of surfalign has no alignment engine "
                           "(surfalign._engine.align_surfaces is missing); rebuild with "
                           "`make install`")


def align_defaults() -> dict:
    """The matching options and their defaults, from the engine (the only place they
    are set)."""
    _need_engine()
    return dict(_engine.align_defaults())


@dataclass
class PreparedMolecule:
    """A molecule with everything the matcher needs, in the molecule's own frame."""

    molecule: Molecule
    points: np.ndarray          # (n, 3) uniform SES points, Å
    normals: np.ndarray         # (n, 3) outward unit normals
    nearest_atom: np.ndarray    # (n,) int32, atom index in molecule
    cell_area: np.ndarray       # (n,) Å², each point's share of the surface
    atoms: AtomProperties
    fields: PointProperties
    heavy_atoms: np.ndarray     # (m,) int32: indices of the heavy atoms in molecule
    atom_type: np.ndarray       # (m,) int32 codes for the starts
    surface: Optional[Surface]  # the mesh (None when prepared with keep_surface=False)
    parameters: dict            # spacing, probe_radius, vertex_density, atom_typing
    seconds: dict               # wall time per step: surface, points, properties
    source_mol: object = None   # the RDKit Mol given to prepare(), untouched
    _descriptor: Optional[dict] = field(default=None, repr=False, compare=False)

    @property
    def name(self) -> str:
        return self.molecule.name

    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def area(self) -> float:
        return float(self.cell_area.sum())

    def descriptor(self) -> dict:
        """The engine's SurfaceDescriptor as a dict of C-contiguous arrays."""
        if self._descriptor is None:
            c = np.ascontiguousarray
            self._descriptor = {
                "points": c(self.points, dtype=np.float64),
                "normals": c(self.normals, dtype=np.float64),
                "point_class": c(self.fields.point_class, dtype=np.int32),
                "potential": c(self.fields.potential, dtype=np.float64),
                "lipophilicity": c(self.fields.lipophilicity, dtype=np.float64),
                "shape_index": c(self.fields.shape_index, dtype=np.float64),
                "atom_xyz": c(self.molecule.xyz[self.heavy_atoms], dtype=np.float64)
                .reshape(-1, 3),
                "atom_type": c(self.atom_type, dtype=np.int32),
            }
        return self._descriptor

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_descriptor"] = None      # rebuilt on demand
        return state


def heavy_atom_types(molecule: Molecule, atoms: AtomProperties,
                     typing: str = "pharmacophore") -> tuple:
    """(indices of heavy atoms, their int32 type codes) under one of ATOM_TYPINGS."""
    from .properties import ACCEPTOR, ANION, AROMATIC, CATION, DONOR
    elements = molecule.elements
    heavy = np.array([i for i, e in enumerate(elements) if e != "H"], dtype=np.int32)
    if len(heavy) == 0:                  # e.g. H2: every atom counts
        heavy = np.arange(len(elements), dtype=np.int32)
    if typing == "any":
        return heavy, np.zeros(len(heavy), dtype=np.int32)
    if typing == "element":
        return heavy, np.array([_element_code(elements[i]) for i in heavy], dtype=np.int32)
    if typing != "pharmacophore":
        raise ValueError(f"atom_typing must be one of {', '.join(ATOM_TYPINGS)}, "
                         f"not '{typing}'")
    group = {"C": 1, "N": 2, "O": 2, "S": 3, "P": 3, "F": 4, "Cl": 4, "Br": 4, "I": 4}
    codes = []
    for i in heavy:
        f = int(atoms.flags[i])
        code = group.get(elements[i], 5)
        code |= (bool(f & AROMATIC) << 3) | (bool(f & DONOR) << 4) \
            | (bool(f & ACCEPTOR) << 5) | (bool(f & (CATION | ANION)) << 6)
        codes.append(code)
    return heavy, np.array(codes, dtype=np.int32)


def _element_code(element: str) -> int:
    from rdkit.Chem import GetPeriodicTable
    try:
        return GetPeriodicTable().GetAtomicNumber(element)
    except RuntimeError:
        return 0


def _as_molecule(mol) -> tuple:
    """(Molecule, the RDKit Mol given or None)."""
    if isinstance(mol, Molecule):
        return mol, None
    from rdkit import Chem
    if isinstance(mol, Chem.Mol):
        return Molecule.from_rdkit(mol), mol
    raise TypeError(f"expected a PreparedMolecule, Molecule or RDKit Mol, not "
                    f"{type(mol).__name__}")


def prepare(mol, spacing: float = 2.0, probe: float = 1.4, *, vertex_density: float = 20.0,
            atom_typing: str = "pharmacophore", curvature_radius: float = 1.5,
            keep_surface: bool = True, point_options: Optional[dict] = None,
            ) -> PreparedMolecule:
    """Mesh, points and properties of a molecule (Molecule or RDKit Mol with a 3D
    conformer; an RDKit Mol is read as `Molecule.from_rdkit` reads it: hydrogens added).

    spacing: approximate distance between surface points, Å (the paper's d; 2 Å gives
    ~139 points on tipranavir). probe: solvent probe radius, Å. vertex_density: mesh
    vertices per Å². point_options: extra keywords of `Surface.points` (the points
    stage's engine options). atom_typing: one of ATOM_TYPINGS, for the starts.
    Raises ValueError/RuntimeError (from the engine) or InputError."""
    if isinstance(mol, PreparedMolecule):
        return mol
    molecule, source_mol = _as_molecule(mol)
    t0 = time.perf_counter()
    surface = ses_surface(molecule, probe_radius=probe, vertex_density=vertex_density)
    t1 = time.perf_counter()
    pts = surface.points(spacing=spacing, **(point_options or {}))
    t2 = time.perf_counter()
    atoms = atom_properties(molecule)
    fields = point_properties(atoms, molecule.xyz, pts.positions, pts.normals,
                              pts.nearest_atom, mesh_vertices=surface.vertices,
                              mesh_normals=surface.normals,
                              curvature_radius=curvature_radius)
    heavy, types = heavy_atom_types(molecule, atoms, atom_typing)
    t3 = time.perf_counter()
    return PreparedMolecule(
        molecule=molecule, points=pts.positions, normals=pts.normals,
        nearest_atom=np.asarray(pts.nearest_atom, dtype=np.int32),
        cell_area=np.asarray(pts.cell_area), atoms=atoms, fields=fields,
        heavy_atoms=heavy, atom_type=types, surface=surface if keep_surface else None,
        parameters={"spacing": spacing, "probe_radius": probe,
                    "vertex_density": vertex_density, "atom_typing": atom_typing,
                    "curvature_radius": curvature_radius},
        seconds={"surface": t1 - t0, "points": t2 - t1, "properties": t3 - t2},
        source_mol=source_mol)


def apply_transform(transform: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """x -> R x + t for each row of xyz, with transform = [[R, t], [0, 1]]."""
    transform = np.asarray(transform, dtype=np.float64)
    return np.asarray(xyz, dtype=np.float64) @ transform[:3, :3].T + transform[:3, 3]


@dataclass
class Alignment:
    """One pose of the probe on the reference. transform moves the probe's coordinates
    (x -> R x + t) into the reference frame; matched holds (reference point, probe
    point) index pairs, the corresponding surface regions."""

    rank: int                   # 1 = best
    transform: np.ndarray       # (4, 4)
    score: float
    rmsd: float                 # Å, over the matched point pairs
    n_matched: int
    matched: np.ndarray         # (k, 2) int32
    start: int
    start_kind: str
    reference: PreparedMolecule = field(repr=False)
    probe: PreparedMolecule = field(repr=False)

    def aligned_xyz(self) -> np.ndarray:
        """The probe's atom coordinates in the reference frame."""
        return apply_transform(self.transform, self.probe.molecule.xyz)

    def aligned_points(self) -> np.ndarray:
        return apply_transform(self.transform, self.probe.points)

    def aligned_mol(self):
        """An RDKit Mol of the probe in this pose (a copy; the original is untouched).

        It is the Mol given to prepare() if there was one (its conformer used for the
        surface, moved), else the Molecule's Mol (with the hydrogens the reader added),
        else a Mol of bare atoms for PQR/XYZR input."""
        from rdkit import Chem
        from rdkit.Geometry import Point3D
        src = self.probe.source_mol
        if src is not None and src.GetNumConformers():
            mol = Chem.Mol(src)
            conf = mol.GetConformer()
            xyz = apply_transform(self.transform, conf.GetPositions())
            keep = conf.GetId()
            for other in [c.GetId() for c in mol.GetConformers() if c.GetId() != keep]:
                mol.RemoveConformer(other)
        else:
            mol = self.probe.molecule.mol
            if mol is not None:
                mol = Chem.Mol(mol)
            else:
                mol = _bare_mol(self.probe.molecule)
            conf = mol.GetConformer()
            xyz = self.aligned_xyz()
        for i, (x, y, z) in enumerate(xyz):
            conf.SetAtomPosition(i, Point3D(float(x), float(y), float(z)))
        mol.SetProp("_Name", self.probe.name)
        return mol

    def to_dict(self, matched: bool = True) -> dict:
        """The record of the CLI's JSON: rank, score, rmsd, n_matched, transform,
        matched (and start)."""
        d = {"rank": self.rank, "score": self.score, "rmsd": self.rmsd,
             "n_matched": self.n_matched,
             "transform": [[float(v) for v in row] for row in self.transform],
             "start": self.start, "start_kind": self.start_kind}
        if matched:
            d["matched"] = self.matched.tolist()
        return d


def _bare_mol(molecule: Molecule):
    from rdkit import Chem
    rw = Chem.RWMol()
    conf = Chem.Conformer(molecule.n_atoms)
    for i, element in enumerate(molecule.elements):
        atom = Chem.Atom(element if element != "X" else "*")
        atom.SetNoImplicit(True)
        rw.AddAtom(atom)
    rw.AddConformer(conf, assignId=True)
    return rw.GetMol()


def _engine_options(options: dict, top: Optional[int]) -> dict:
    defaults = align_defaults()
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise TypeError(f"unknown alignment option(s) {', '.join(unknown)}; the engine "
                        f"knows {', '.join(sorted(defaults))}")
    opts = dict(options)
    if top is not None:
        opts["top_k"] = int(top)
    return opts


def _alignments(results, reference: PreparedMolecule, probe: PreparedMolecule) -> list:
    out = []
    for rank, r in enumerate(results, 1):
        matched = np.asarray(r["matched"], dtype=np.int32).reshape(-1, 2)
        out.append(Alignment(
            rank=rank, transform=np.asarray(r["transform"], dtype=np.float64).reshape(4, 4),
            score=float(r["score"]), rmsd=float(r["rmsd"]), n_matched=int(r["n_matched"]),
            matched=matched, start=int(r.get("start", -1)),
            start_kind=str(r.get("start_kind", "")), reference=reference, probe=probe))
    return out


PrepareInput = Union[PreparedMolecule, Molecule, object]

# Poses kept per probe unless asked: the best one, as ROCS and rdShapeAlign give. The one
# default of align(), Aligner and `surfalign align --top` (the engine's own top_k is for
# its native command line).
DEFAULT_TOP = 1


class Aligner:
    """One reference, many probes: the engine's Aligner keeps the reference's search
    structures between calls. options: the engine's (see align_defaults())."""

    def __init__(self, reference: PrepareInput, *, spacing: float = 2.0,
                 probe_radius: float = 1.4, top: Optional[int] = DEFAULT_TOP, **options):
        _need_engine()
        self.prepare_options = {"spacing": spacing, "probe": probe_radius}
        self.reference = prepare(reference, **self.prepare_options)
        self.options = _engine_options(options, top)
        self._engine = _engine.Aligner(self.reference.descriptor(), **self.options)

    def align(self, probe: PrepareInput) -> list:
        """The best distinct alignments of probe (prepared here if it is not yet),
        best first."""
        probe = prepare(probe, **self.prepare_options)
        return _alignments(self._engine.align(probe.descriptor()), self.reference, probe)


def align(reference: PrepareInput, probe: PrepareInput, top: int = DEFAULT_TOP, *,
          spacing: float = 2.0, probe_radius: float = 1.4, **options) -> list:
    """The top distinct alignments of probe onto reference, best first (a list of
    `Alignment`; empty when nothing matched). Either may be a PreparedMolecule, a
    Molecule or an RDKit Mol (prepared here with spacing and probe_radius).
    options: the engine's matching options (alpha, d_max, ...; see align_defaults())."""
    _need_engine()
    ref = prepare(reference, spacing, probe_radius)
    prb = prepare(probe, spacing, probe_radius)
    results = _engine.align_surfaces(ref.descriptor(), prb.descriptor(),
                                     **_engine_options(options, top))
    return _alignments(results, ref, prb)


__all__ = ["ATOM_TYPINGS", "Aligner", "Alignment", "DEFAULT_TOP", "PreparedMolecule", "align",
           "align_defaults", "apply_transform", "heavy_atom_types", "prepare"]
