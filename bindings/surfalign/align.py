"""Pairwise alignment: a probe molecule placed onto a reference by matching their surface
points (Baum & Hege 2006, §2.2; the engine's alignment stage, see
engine/include/surfalign/alignment.hpp).

    import surfalign
    ref = surfalign.prepare(reference_mol)            # mesh + points + properties, reusable
    for a in surfalign.align(ref, probe_mol, top=3):   # default: the best pose
        print(a.rank, a.score, a.rmsd, a.n_matched)
        pose = a.aligned_mol()                        # an RDKit Mol in the reference frame

`prepare` builds what the matcher compares (a `PreparedMolecule`: the SES mesh, uniform
points on it, and per point the class and fields of `surfalign.properties`); it is the
expensive step, so prepare a molecule once and align it many times (it pickles). Matching
options are the engine's, by the engine's names; their defaults live in the engine only
(`align_defaults()`).
"""

from __future__ import annotations

import itertools
import math
import os
import time
from dataclasses import dataclass, field
from typing import Iterator, Optional, Union

import numpy as np

from . import _engine
from .chem import (InputError, Molecule, RecordError, is_rdkit_mol, mol_from_state,
                   mol_state)
from .properties import AtomProperties, PointProperties, atom_properties
from .points import check_known
from .surface import Surface

# How heavy atoms are typed for the starts (the engine's rule, surfalign/properties.hpp).
ATOM_TYPINGS = tuple(_engine.atom_typings())

# Poses returned per probe by align(), Aligner and the CLI's --top: the best one. (The
# engine's top_k default serves its own callers, which mostly ask for several.)
DEFAULT_TOP = 1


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


def prepare_defaults() -> dict:
    """The preparation options (surface, points, properties) and their defaults, from
    the engine (surfalign/prepare.hpp, the only place they are set). Three differ on
    purpose from the stages' own (`surface_defaults()`, `points.uniform_points`): a
    coarser mesh (vertex_density) and a farthest-point start (init) with a tighter
    tolerance, because the preparation needs even points fast, not the mesh's area;
    prepare.hpp gives the reasons, uniform_points how to get the same points there."""
    return dict(_engine.prepare_defaults())


@dataclass(eq=False)    # equal to itself, hashable: == of its arrays would raise
class PreparedMolecule:
    """A molecule with everything the matcher needs, in the molecule's own frame: the
    engine's PreparedSurface (read-only arrays) with the molecule and its perception."""

    molecule: Molecule
    prepared: object            # surfalign._engine.PreparedSurface
    atoms: AtomProperties       # the per-atom chemistry it was prepared from
    parameters: dict            # the preparation options (prepare_defaults() names)
    seconds: dict               # wall time per step: perception, surface, points, properties
    source_mol: object = None   # the RDKit Mol given to prepare(), untouched
    conf_id: int = -1           # its conformer that was prepared
    # CPU seconds of the same steps, of the thread that did them (what the work cost,
    # whatever else the machine ran)
    cpu_seconds: dict = field(default_factory=dict)
    _surface: Optional[Surface] = field(default=None, repr=False, compare=False)

    @property
    def name(self) -> str:
        return self.molecule.name

    @property
    def points(self) -> np.ndarray:         # (n, 3) uniform SES points, Å
        return self.prepared.descriptor.points

    @property
    def normals(self) -> np.ndarray:        # (n, 3) outward unit normals
        return self.prepared.descriptor.normals

    @property
    def nearest_atom(self) -> np.ndarray:   # (n,) int32, atom index in molecule
        return self.prepared.nearest_atom

    @property
    def cell_area(self) -> np.ndarray:      # (n,) Å², each point's share of the surface
        return self.prepared.descriptor.point_area

    @property
    def heavy_atoms(self) -> np.ndarray:    # (m,) int32: indices of the heavy atoms
        return self.prepared.heavy_atoms

    @property
    def atom_type(self) -> np.ndarray:      # (m,) int32 codes for the starts
        return self.prepared.descriptor.atom_type

    @property
    def fingerprint(self) -> str:
        return self.prepared.descriptor.fingerprint

    @property
    def fields(self) -> PointProperties:
        d = self.prepared.descriptor
        return PointProperties(point_class=d.point_class, potential=d.potential,
                               lipophilicity=d.lipophilicity, shape_index=d.shape_index)

    @property
    def surface(self) -> Optional[Surface]:
        """The SES mesh (None when prepared with keep_surface=False)."""
        p = self.prepared
        if self._surface is None and len(p.faces):
            self._surface = Surface(
                vertices=p.vertices, normals=p.vertex_normals, faces=p.faces,
                nearest_atom=p.mesh_nearest_atom, min_angles=p.min_angles, area=p.area,
                volume=p.volume, components=p.components, cavities=p.cavities,
                cavity_volume=p.cavity_volume, closed_manifold=p.closed_manifold,
                grid_spacing=p.grid_spacing, max_abs_distance=p.max_abs_distance,
                probe_radius=self.parameters["probe_radius"],
                vertex_density=self.parameters["vertex_density"],
                seconds=self.seconds["surface"], atom_xyz=p.descriptor.ses_atoms,
                atom_radii=p.descriptor.ses_radii)   # the atoms it was built from
        return self._surface

    def surface_at(self, vertex_density: float) -> Surface:
        """The SES of the atoms this molecule's surface was built from (all, or with
        surface_hydrogens=False the heavy atoms and unbonded H: descriptor.ses_atoms)
        meshed again at another density, as a page shows it; its nearest atoms are the
        input's, as the preparation's are."""
        from .surface import atoms_surface
        d = self.prepared.descriptor
        return atoms_surface(d.ses_atoms, d.ses_radii, self.prepared.surface_atoms,
                             probe_radius=self.parameters["probe_radius"],
                             vertex_density=vertex_density)

    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def area(self) -> float:
        return float(self.cell_area.sum())

    def __repr__(self) -> str:
        return (f"PreparedMolecule({self.name!r}, {self.molecule.n_atoms} atoms, "
                f"{self.n_points} points, area {self.area:.1f} Å², spacing "
                f"{self.parameters.get('spacing')} Å)")

    def descriptor(self):
        """The engine's SurfaceDescriptor (what the Aligner takes), read-only."""
        return self.prepared.descriptor

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_surface"] = None         # rebuilt on demand
        state["source_mol"] = mol_state(self.source_mol)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state, source_mol=mol_from_state(state["source_mol"]))


def heavy_atom_types(molecule: Molecule, atoms: AtomProperties,
                     typing: str = "pharmacophore") -> tuple:
    """(indices of heavy atoms, their int32 type codes) under one of ATOM_TYPINGS (the
    engine's rule)."""
    return _engine.heavy_atom_types(list(molecule.elements),
                                    np.ascontiguousarray(atoms.flags, dtype=np.int32), typing)


def molecule_of(item):
    """The Molecule of a PreparedMolecule, anything else as it is: for the functions
    that take either and need the record (its atoms, name, source and index)."""
    return item.molecule if isinstance(item, PreparedMolecule) else item


def _as_molecule(mol, conf_id: int = -1) -> tuple:
    """(Molecule, the RDKit Mol given or None) of one conformer."""
    if isinstance(mol, Molecule):
        if conf_id != -1:
            raise ValueError("conf_id applies to an RDKit Mol, not to a Molecule (one "
                             "conformer)")
        return mol, None
    if is_rdkit_mol(mol):
        from rdkit import Chem
        if conf_id != -1:
            ids = [c.GetId() for c in mol.GetConformers()]
            if conf_id not in ids:
                raise ValueError(f"the molecule has no conformer {conf_id} (its conformer "
                                 f"ids: {', '.join(map(str, ids)) or 'none'})")
            one = Chem.Mol(mol, False, conf_id)     # a copy with that conformer only
        else:
            one = mol
        return Molecule.from_rdkit(one), mol
    if isinstance(mol, RecordError):    # a failed record of read_molecules: say its error
        raise InputError(mol)
    raise not_a_molecule(mol)


def not_a_molecule(obj) -> TypeError:
    """The error of a function that takes one molecule (prepare, generate_conformers)
    given something else."""
    hint = ""
    if isinstance(obj, (str, os.PathLike)):     # align(ref, "probes.sdf")
        hint = (": a file is read with surfalign.read_molecule(path) (its first record) or "
                "read_molecules(path) (every record)")
    return TypeError(f"expected a PreparedMolecule, Molecule or RDKit Mol, not "
                     f"{type(obj).__name__}{hint}")


def _check_options(options: dict) -> dict:
    defaults = prepare_defaults()
    check_known(options, defaults, "unknown preparation option(s)")
    return {**defaults, **options}


def _perceive(mol, conf_id: int):
    """(Molecule, source Mol, AtomProperties, engine input tuple, (wall, CPU seconds))."""
    t0, c0 = time.perf_counter(), time.thread_time()
    molecule, source_mol = _as_molecule(mol, conf_id)
    atoms = atom_properties(molecule)
    c = np.ascontiguousarray
    inputs = (c(molecule.xyz, dtype=np.float64).reshape(-1, 3),
              c(molecule.radii, dtype=np.float64), list(molecule.elements),
              c(atoms.flags, dtype=np.int32), c(atoms.charges, dtype=np.float64),
              c(atoms.logp, dtype=np.float64))
    return molecule, source_mol, atoms, inputs, (time.perf_counter() - t0,
                                                 time.thread_time() - c0)


def _prepared(perceived, surface, parameters: dict, conf_id: int) -> PreparedMolecule:
    molecule, source_mol, atoms, _, (seconds, cpu) = perceived
    return PreparedMolecule(molecule=molecule, prepared=surface, atoms=atoms,
                            parameters=parameters,
                            seconds={"perception": seconds, **surface.seconds},
                            source_mol=source_mol, conf_id=conf_id,
                            cpu_seconds={"perception": cpu, **surface.cpu_seconds})


def prepare(mol, *, conf_id: int = -1, **options) -> PreparedMolecule:
    """Mesh, points and properties of a molecule (Molecule or RDKit Mol with a 3D
    conformer; an RDKit Mol is read as `Molecule.from_rdkit` reads it: hydrogens added).

    RDKit perceives the atoms (classes, charges, logP contributions); the engine's
    prepare does the rest. conf_id: which conformer of an RDKit Mol (-1: the default
    one, as in RDKit). options: the engine's, by name, defaults in prepare_defaults():
    probe_radius (Å), vertex_density (mesh vertices per Å²), surface_hydrogens (False:
    the surface of the heavy atoms only), spacing (Å between points, the paper's d),
    point_density, curvature_radius, atom_typing (one of ATOM_TYPINGS), keep_surface,
    threads, and the points stage's. Raises ValueError/RuntimeError (from
    the engine) or InputError. A PreparedMolecule is returned as it is, if the options
    given are those it was prepared with (else ValueError: it is not prepared again)."""
    if isinstance(mol, PreparedMolecule):
        return _as_prepared(mol, conf_id, options)
    parameters = _check_options(options)
    perceived = _perceive(mol, conf_id)
    surface = _engine.prepare(*perceived[3], **options)
    return _prepared(perceived, surface, parameters, conf_id)


def _as_prepared(mol: PreparedMolecule, conf_id: int, options: dict) -> PreparedMolecule:
    """mol, when what was asked of it is what it holds: the same preparation options
    (but threads and keep_surface, which say how it was made: library.stored_options)
    and no other conformer."""
    from .library import stored_options
    if conf_id not in (-1, mol.conf_id):
        which = "its default conformer" if mol.conf_id == -1 else f"conformer {mol.conf_id}"
        raise ValueError(f"{mol.name!r} is prepared ({which}): conf_id {conf_id} applies "
                         "to the RDKit Mol it was prepared from")
    _check_options(options)
    for k, v in sorted(stored_options(options).items()):
        if mol.parameters.get(k) != v:
            raise ValueError(f"{mol.name!r} was prepared with {k}={mol.parameters.get(k)!r},"
                             f" not {v!r}: prepare its molecule again with these options")
    return mol


def prepare_batch(threads: int) -> int:
    """Molecules handed to the engine at once on `threads` cores (0: every core), the
    engine's rule (surfalign/prepare.hpp, which surfalign-engine batches by too): for
    prepare_stream's batches and the command line's work in flight."""
    return _engine.prepare_batch(thread_count(threads))    # its checks, then its rule


# The largest whole number the engine takes (its options and counts are C ints), as the
# bindings say it: the Python side refuses a larger one in words, where the bindings
# would take it for an argument of the wrong type.
ENGINE_INT_MAX = _engine.INT_MAX
ENGINE_INT_MIN = -ENGINE_INT_MAX - 1


def thread_count(threads) -> int:
    """The threads a `threads` option means (the engine's rule: itself when > 0, else
    one per core), a whole number checked first: the engine's binding would say only
    'incompatible function arguments' of a '2' or 1.5. The engine takes a C long long
    and refuses any count beyond its bound in its own words; only a Python int beyond
    even that is asked as the largest it takes, and the number given put back into its
    message."""
    n = whole_number("threads", threads)
    try:
        return _engine.thread_count(min(max(n, -1), _engine.LLONG_MAX))
    except ValueError as e:
        if n <= _engine.LLONG_MAX:
            raise
        raise ValueError(str(e).replace(str(_engine.LLONG_MAX), str(n), 1)) from None


def prepare_stream(mols, *, conf_id: int = -1, threads: int = 0,
                   **options) -> Iterator:
    """prepare() of many molecules, taken from any iterable as they are needed and
    yielded in order: RDKit's perception of a batch (prepare_batch) on this thread
    while the engine prepares the batch before on `threads` cores (0: all) with the GIL
    released, and what the caller does with a batch's results while the engine
    prepares the next. Yields per molecule a PreparedMolecule or the exception
    (TypeError, InputError, ValueError, RuntimeError) of one that could not be
    prepared; the others go on. The results do not depend on the number of threads.
    Unknown options raise TypeError at the call, before any molecule is taken."""
    parameters = _check_options({**options, "threads": threads})
    return _stream(iter(mols), conf_id, threads, parameters, options)


def _stream(mols, conf_id: int, threads: int, parameters: dict, options: dict):
    from concurrent.futures import ThreadPoolExecutor
    batch = prepare_batch(threads)

    def perceive() -> tuple:
        """The next batch: its entries (perceived here) and the positions of those that
        go to the engine."""
        entries, todo = [], []
        for mol in itertools.islice(mols, batch):
            try:
                if isinstance(mol, PreparedMolecule):   # as prepare() takes it
                    entries.append(_as_prepared(mol, conf_id, options))
                    continue
                entries.append(_perceive(mol, conf_id))
                todo.append(len(entries) - 1)
            except (TypeError, ValueError, RuntimeError) as e:   # InputError: ValueError
                entries.append(e)
        return entries, todo

    def engine(entries, todo):
        return _engine.prepare_many([entries[i][3] for i in todo], threads=threads, **options)

    def finish(entries, todo, surfaces) -> list:
        for i, surface in zip(todo, surfaces):
            entries[i] = surface if isinstance(surface, Exception) else \
                _prepared(entries[i], surface, parameters, conf_id)
        return entries

    entries, todo = perceive()
    if len(entries) < batch:                # one batch: nothing to overlap
        yield from finish(entries, todo, engine(entries, todo))
        return
    with ThreadPoolExecutor(max_workers=1) as background:
        running = (entries, todo, background.submit(engine, entries, todo))
        while running is not None:
            entries, todo = perceive()      # while the engine prepares the batch before
            done = finish(running[0], running[1], running[2].result())
            running = (entries, todo, background.submit(engine, entries, todo)) \
                if entries else None
            yield from done


def prepare_many(mols, *, conf_id: int = -1, threads: int = 0, **options) -> list:
    """prepare() of many molecules (prepare_stream, as a list): one PreparedMolecule per
    molecule, in order, or the exception (TypeError, InputError, ValueError,
    RuntimeError) of one that could not be prepared; the others go on. The result does
    not depend on the number of threads."""
    return list(prepare_stream(mols, conf_id=conf_id, threads=threads, **options))


def apply_transform(transform: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """x -> R x + t for each row of xyz, with transform = [[R, t], [0, 1]]."""
    transform = np.asarray(transform, dtype=np.float64)
    return np.asarray(xyz, dtype=np.float64) @ transform[:3, :3].T + transform[:3, 3]


# A pose's SD properties (Alignment.sd_properties): the final score's terms beside it, as
# a ROCS user reads ShapeTanimoto and ColorTanimoto beside TanimotoCombo: which of shape
# and chemistry a pose's score comes from
SDF_PROPERTIES = ("surfalign_similarity", "surfalign_tversky", "surfalign_surface_similarity",
                  "surfalign_volume_similarity", "surfalign_colour_similarity",
                  "surfalign_score", "surfalign_rmsd", "surfalign_matched", "surfalign_rank",
                  "surfalign_reference")


def without_surfalign_properties(mol):
    """mol without the surfalign_ SD properties its record brought from an earlier run
    (a hits file screened again, an aligned series aligned once more): the ones written
    are this run's, never a second item of one name holding a stale value."""
    for name in list(mol.GetPropNames()):
        if name.startswith("surfalign_"):
            mol.ClearProp(name)
    return mol


@dataclass(eq=False)    # equal to itself, hashable: == of its arrays would raise
class Alignment:
    """One pose of the probe on the reference. transform moves the probe's coordinates
    (x -> R x + t) into the reference frame; matched holds (reference point, probe
    point) index pairs, the corresponding surface regions."""

    rank: int                   # 1 = best, by similarity (by tversky with rank_by_tversky)
    transform: np.ndarray       # (4, 4)
    score: float                # the paper's k/N·exp(−α·rmsd) at transform
    rmsd: float                 # Å, over the matched point pairs
    n_matched: int
    matched: np.ndarray         # (k, 2) int32
    start: int
    start_kind: str
    reference: PreparedMolecule = field(repr=False)
    probe: PreparedMolecule = field(repr=False)
    # the final score: the weighted mean of the surface, volume and colour terms
    # (engine: Alignment, surface_overlap and volume_overlap in surfalign/alignment.hpp)
    similarity: float = 0.0     # symmetric, in [0, 1]: ranks poses and library molecules
    tversky: float = 0.0        # probe-weighted, in [0, 1]: fragment searches
    surface_similarity: float = 0.0   # shared SES area, Tanimoto form
    surface_tversky: float = 0.0
    volume_similarity: float = 0.0    # heavy-atom Gaussian volumes, Tanimoto form
    volume_tversky: float = 0.0
    # donor-like/acceptor-like/aromatic Gaussians; NaN where the final score left the
    # term out (a molecule's chemistry unknown, or neither has a feature)
    colour_similarity: float = 0.0
    colour_tversky: float = 0.0
    probe_coverage: float = 0.0       # fraction of the probe's area on the reference's SES
    reference_coverage: float = 0.0   # fraction of the reference's area on the probe's SES
    # Å, the probe's points in contact to the reference's SES at this pose (NaN: none)
    surface_rmsd: float = float("nan")

    def __repr__(self) -> str:
        return (f"Alignment(rank={self.rank}, {self.probe.name!r} onto "
                f"{self.reference.name!r}, similarity={self.similarity:.3f}, "
                f"tversky={self.tversky:.3f}, score={self.score:.3f}, "
                f"rmsd={self.rmsd:.2f} Å, n_matched={self.n_matched})")

    def aligned_xyz(self) -> np.ndarray:
        """The probe's atom coordinates in the reference frame."""
        return apply_transform(self.transform, self.probe.molecule.xyz)

    def aligned_points(self) -> np.ndarray:
        return apply_transform(self.transform, self.probe.points)

    def sd_properties(self, reference_name: Optional[str] = None) -> dict:
        """The pose's scores as SD properties (SDF_PROPERTIES, name to text), as
        `surfalign align -o` writes them: a term the final score left out (NaN) is not
        given; surfalign_reference is reference_name (default: the reference's name)."""
        scores = (self.similarity, self.tversky, self.surface_similarity,
                  self.volume_similarity, self.colour_similarity, self.score)
        values = (*(None if math.isnan(x) else f"{x:.6f}" for x in scores),
                  f"{self.rmsd:.4f}", str(self.n_matched), str(self.rank),
                  self.reference.name if reference_name is None else reference_name)
        return {k: v for k, v in zip(SDF_PROPERTIES, values) if v is not None}

    def aligned_mol(self, reference_name: Optional[str] = None):
        """An RDKit Mol of the probe in this pose (a copy; the original is untouched),
        with the pose's scores as SD properties (sd_properties: those of `surfalign
        align -o`'s records; reference_name for surfalign_reference, default the
        reference's) in place of any surfalign_ ones its record brought.

        It is the Mol given to prepare() if there was one (its conformer used for the
        surface, moved), else the Molecule's Mol (with the hydrogens the reader added),
        else a Mol of bare atoms for PQR/XYZR input."""
        mol = self.placed_mol()
        for key, value in self.sd_properties(reference_name).items():
            mol.SetProp(key, value)
        return mol

    def placed_mol(self):
        """aligned_mol() without this pose's scores: the probe moved into the reference
        frame, without any surfalign_ SD property (what a caller that gives it scores
        of its own starts from, as MultiMolecule.aligned_mol)."""
        from rdkit import Chem
        from rdkit.Geometry import Point3D
        src = self.probe.source_mol
        if src is not None and src.GetNumConformers():
            mol = Chem.Mol(src)
            conf = mol.GetConformer(self.probe.conf_id)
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
        return without_surfalign_properties(mol)

    def to_dict(self, matched: bool = True) -> dict:
        """The record of the CLI's JSON: which probe onto which reference (the name,
        source file and record index of each: reference_name, reference_source,
        reference_index, probe_*), rank, the final score (similarity, tversky,
        coverages), the paper's score, rmsd, n_matched, transform, matched (and start);
        plain JSON values (surface_rmsd None where no point touches the reference)."""
        from .files import json_safe
        d = {f"{role}_{key}": getattr(getattr(self, role).molecule, key)
             for role in ("reference", "probe") for key in ("name", "source", "index")}
        d |= {"rank": self.rank, "similarity": self.similarity, "tversky": self.tversky,
              **{f"{term}_{form}": getattr(self, f"{term}_{form}")
                 for term in ("surface", "volume", "colour")
                 for form in ("similarity", "tversky")},
              "probe_coverage": self.probe_coverage,
              "reference_coverage": self.reference_coverage, "score": self.score,
              "rmsd": self.rmsd, "surface_rmsd": self.surface_rmsd,
              "n_matched": self.n_matched,
              "transform": [[float(v) for v in row] for row in self.transform],
              "start": self.start, "start_kind": self.start_kind}
        if matched:
            d["matched"] = self.matched.tolist()
        return json_safe(d)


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


def lower_bound(minimum: int) -> str:
    """How a whole number's lower bound is said ("0 or more", "at least 1"), by the
    Python checks and the command line's alike."""
    return "0 or more" if minimum == 0 else f"at least {minimum}"


def whole_number(name: str, value, minimum: Optional[int] = None,
                 maximum: Optional[int] = None) -> int:
    """value as an int, if it is one (an int or numpy integer); a float or a string is a
    TypeError naming the argument, not rounded or parsed quietly, and with `minimum`
    (`maximum`) a smaller (larger) number is a ValueError naming it. `name` is the
    argument as the caller wrote it (pose_top, not the engine's top_k): the one check
    of every whole-number argument of the API."""
    import operator
    try:
        number = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be a whole number, not {value!r}") from None
    if minimum is not None and number < minimum:
        raise ValueError(f"{name} must be {lower_bound(minimum)}, not {number}")
    if maximum is not None and number > maximum:
        raise ValueError(f"{name} must be at most {maximum}, not {number}")
    return number


def whole_numbers(**checks) -> dict:
    """name=(value, minimum[, maximum]) per whole-number argument of a call: {name: the
    number}, in the order given, each checked by whole_number (minimum None: any), so a
    call says its first bad argument before any work."""
    return {name: whole_number(name, *check) for name, check in checks.items()}


def _engine_options(options: dict, top: Optional[int], top_name: str = "top") -> dict:
    """The matching options checked, with the number of poses (the engine's top_k) from
    the caller's argument `top_name`."""
    check_known(options, align_defaults(), "unknown alignment option(s)")
    if "top_k" in options:
        # two names for one number, of which `top` silently won
        raise TypeError(f"the number of poses is {top_name}=K here, not the engine's top_k")
    opts = dict(options)
    if top is not None:
        opts["top_k"] = whole_number(top_name, top, 1, ENGINE_INT_MAX)
    return opts


def _alignments(results, reference: PreparedMolecule, probe: PreparedMolecule) -> list:
    out = []
    for rank, r in enumerate(results, 1):
        matched = np.asarray(r["matched"], dtype=np.int32).reshape(-1, 2)
        out.append(Alignment(
            rank=rank, transform=np.asarray(r["transform"], dtype=np.float64).reshape(4, 4),
            score=float(r["score"]), rmsd=float(r["rmsd"]), n_matched=int(r["n_matched"]),
            matched=matched, start=int(r.get("start", -1)),
            start_kind=str(r.get("start_kind", "")), reference=reference, probe=probe,
            similarity=float(r.get("similarity", 0.0)), tversky=float(r.get("tversky", 0.0)),
            **{f"{term}_{form}": float(r.get(f"{term}_{form}", 0.0))
               for term in ("surface", "volume", "colour") for form in ("similarity", "tversky")},
            probe_coverage=float(r.get("probe_coverage", 0.0)),
            reference_coverage=float(r.get("reference_coverage", 0.0)),
            surface_rmsd=float(r["surface_rmsd"])))
    return out


PrepareInput = Union[PreparedMolecule, Molecule, object]


def _split_options(options: dict) -> tuple:
    """(preparation options, matching options) of one keyword set; the two engine
    tables share no name."""
    prep_names = set(prepare_defaults())
    return ({k: v for k, v in options.items() if k in prep_names},
            {k: v for k, v in options.items() if k not in prep_names})


class Aligner:
    """One reference, many probes: the engine's Aligner keeps the reference's search
    structures between calls. options: the preparation options (prepare_defaults(),
    used for the probes that are not prepared yet; none given: the reference's own)
    and the matching options
    (align_defaults()); top: the number of poses at most, those the final score
    ranks (as the CLI's --top). many_probes:
    also set up the reference's SES query cells once (the same results, to the bit;
    about a dozen alignments' time and some tens of MB), worth it for tens of prepared
    probes or more, as a screen's query."""

    def __init__(self, reference: PrepareInput, *, top: int = DEFAULT_TOP,
                 conf_id: int = -1, many_probes: bool = False, **options):
        _need_engine()
        prep, matching = _split_options(options)
        self.reference = prepare(reference, conf_id=conf_id, **prep)
        self.prepare_options = prep
        self.options = _engine_options(matching, top)
        self._engine = _engine.Aligner(self.reference.descriptor(),
                                       many_probes=bool(many_probes), **self.options)

    def align(self, probe: PrepareInput, *, conf_id: int = -1) -> list:
        """The best distinct alignments of probe (prepared here if it is not yet),
        best first."""
        probe = _prepared_probe(probe, self.reference, self.prepare_options, conf_id)
        return _alignments(self._engine.align(probe.descriptor()), self.reference, probe)

    def score(self, probe: PrepareInput, transform=None, *, conf_id: int = -1):
        """The Alignment of probe where it lies (moved by `transform`, 4x4, when given):
        every score of align()'s poses, with no search and no fit (ROCS's -scoreonly):
        the score of a docked pose, of another tool's overlay, of two crystal ligands in
        their common frame. Its matched pairs are those of one matching at that pose."""
        probe = _prepared_probe(probe, self.reference, self.prepare_options, conf_id)
        pose = np.eye(4) if transform is None else _pose_matrix(transform)
        return _alignments([self._engine.match(probe.descriptor(), pose)], self.reference,
                           probe)[0]


def _prepared_probe(probe: PrepareInput, reference: "PreparedMolecule", prep: dict,
                    conf_id: int) -> "PreparedMolecule":
    """probe prepared for `reference`: with the options given, or, with none given and
    the probe not prepared yet, with the reference's own (a reference prepared with
    spacing=1.0 meets its probes at 1.0, not at the default, which could not be
    compared with it). A probe prepared otherwise is left as it is, for the engine to
    refuse the pair naming both."""
    if not prep and not isinstance(probe, PreparedMolecule):
        from .library import stored_options     # the options that make a surface what it is
        prep = stored_options(reference.parameters)
    return prepare(probe, conf_id=conf_id, **prep)


def _pose_matrix(transform) -> np.ndarray:
    """A pose to score: a rigid motion (a proper rotation and a translation) as a 4x4
    matrix. A scaling or shear would score a molecule that does not exist, and a
    reflection its mirror image, the other enantiomer: both are refused."""
    t = np.asarray(transform, dtype=np.float64)
    if t.shape != (4, 4):
        raise ValueError(f"a transform is a 4x4 matrix, not of shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("the transform is not finite")
    r = t[:3, :3]
    if not (np.allclose(t[3], [0, 0, 0, 1], atol=1e-9) and
            np.allclose(r.T @ r, np.eye(3), atol=1e-6) and np.linalg.det(r) > 0):
        raise ValueError("the transform is not a rigid motion (a rotation, determinant "
                         "+1, and a translation; last row 0 0 0 1): a scaling, shear or "
                         "reflection would score a molecule that does not exist")
    return np.ascontiguousarray(t)


def score(reference: PrepareInput, probe: PrepareInput, transform=None, *,
          reference_conf_id: int = -1, probe_conf_id: int = -1, **options):
    """The Alignment of probe onto reference where the probe lies (moved by `transform`,
    4x4, when given), scored as align() scores its poses, with no search and no fit:
    Aligner.score, for one pair. options: as align() takes them."""
    return Aligner(reference, conf_id=reference_conf_id, **options).score(
        probe, transform, conf_id=probe_conf_id)


def align(reference: PrepareInput, probe: PrepareInput, top: int = DEFAULT_TOP, *,
          reference_conf_id: int = -1, probe_conf_id: int = -1, **options) -> list:
    """The top distinct alignments of probe onto reference, best first (a list of
    `Alignment`; empty when nothing matched). Either may be a PreparedMolecule, a
    Molecule or an RDKit Mol (prepared here; *_conf_id: which conformer, as in RDKit's
    rdMolAlign). top: the number of poses at most, those the final score ranks (as the
    CLI's --top). options: preparation options (spacing, probe_radius, ...; see
    prepare_defaults()) and the engine's matching options (alpha, d_max, ...; see
    align_defaults()). Two molecules prepared with different options are refused."""
    _need_engine()
    prep, matching = _split_options(options)
    ref = prepare(reference, conf_id=reference_conf_id, **prep)
    prb = _prepared_probe(probe, ref, prep, probe_conf_id)
    results = _engine.align_surfaces(ref.descriptor(), prb.descriptor(),
                                     **_engine_options(matching, top))
    return _alignments(results, ref, prb)


__all__ = ["ATOM_TYPINGS", "DEFAULT_TOP", "Aligner", "Alignment", "PreparedMolecule", "align",
           "align_defaults", "apply_transform", "heavy_atom_types", "prepare",
           "prepare_batch", "prepare_defaults", "prepare_many", "prepare_stream", "score"]
