"""What an alignment looks like: the matched surface regions as colours, the molecules
as sticks, and the files made of them (coloured PLY meshes, a CSV of the points).

Matched regions. Each surface point owns the mesh vertices nearest to it (its cell,
nearly the geodesic Voronoi cell the points stage relaxed). A matched pair (reference
point i, probe point j) gets one colour, the same on both surfaces, from a rainbow
along the reference's longest axis: the colours run from one end of the reference to
the other, so a glance at two pictures tells which part of the probe sits on which
part of the reference. Unmatched cells stay grey. `match_colors` gives the colours
per point; `vertex_colors` spreads them over a mesh.

The HTML page (`surfalign.html`) and the PNG picture (`surfalign.pictures`) are drawn
from the same colours and sticks.
"""

from __future__ import annotations

import csv
import dataclasses
from typing import Iterable, Optional

import numpy as np

# SDF_PROPERTIES and without_surfalign_properties are the pose's (align), given here too
from .align import (SDF_PROPERTIES, Alignment, apply_transform,  # noqa: F401
                    without_surfalign_properties)
from .files import AtomicFile
from .properties import POLAR_HEAVY, class_names
from .style import REFERENCE_CARBON, UNMATCHED, element_color, rainbow



# ---------------------------------------------------------------- matched regions

def as_alignments(alignments) -> list:
    """The alignments a page or picture shows, as a list: one Alignment (align(...)[0])
    is a list of one, and a generator is taken once."""
    return [alignments] if isinstance(alignments, Alignment) else list(alignments)


def nearest_index(queries: np.ndarray, points: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """(m,) int64: for each query row, the index of the nearest row of points."""
    q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.full(len(q), -1, dtype=np.int64)
    out = np.empty(len(q), dtype=np.int64)
    pp = (p * p).sum(axis=1)
    for start in range(0, len(q), chunk):
        block = q[start:start + chunk]
        d2 = pp[None, :] - 2.0 * block @ p.T
        out[start:start + chunk] = np.argmin(d2, axis=1)
    return out


def _long_axis(points: np.ndarray) -> np.ndarray:
    """Unit vector of the largest extent, its sign fixed by the third moment so that
    the same molecule in any pose gets the same colours."""
    centred = points - points.mean(axis=0)
    _, vectors = np.linalg.eigh(np.cov(centred.T) if len(points) > 2 else np.eye(3))
    axis = vectors[:, -1]
    if np.sum((centred @ axis) ** 3) < 0:
        axis = -axis
    return axis


@dataclasses.dataclass
class MatchColors:
    """Per surface point an RGB colour (grey when unmatched) and whether it is matched,
    for the reference and the probe of one alignment."""

    reference: np.ndarray          # (n_ref, 3)
    probe: np.ndarray              # (n_probe, 3)
    reference_matched: np.ndarray  # (n_ref,) bool
    probe_matched: np.ndarray      # (n_probe,) bool


def reference_point_colors(reference) -> np.ndarray:
    """(n_ref, 3) RGB: the colour each point of a prepared reference gives the pairs it
    is matched in, from its place along the reference's longest axis. The same in every
    alignment onto this reference: a reference mesh in these colours is the key to the
    colours of every probe placed on it."""
    ref_points = np.asarray(reference.points, dtype=np.float64).reshape(-1, 3)
    if len(ref_points) == 0:
        return np.zeros((0, 3))
    s = ref_points @ _long_axis(ref_points)
    lo, hi = float(s.min()), float(s.max())
    return rainbow((s - lo) / max(hi - lo, 1e-9))


def match_colors(alignment: Alignment) -> MatchColors:
    """The colours of the matched pairs of an alignment (see the module's text)."""
    n_ref, n_probe = alignment.reference.n_points, alignment.probe.n_points
    ref_rgb = np.tile(UNMATCHED, (n_ref, 1))
    probe_rgb = np.tile(UNMATCHED, (n_probe, 1))
    ref_on = np.zeros(n_ref, dtype=bool)
    probe_on = np.zeros(n_probe, dtype=bool)
    pairs = np.asarray(alignment.matched, dtype=np.int64).reshape(-1, 2)
    if len(pairs):
        rgb = reference_point_colors(alignment.reference)[pairs[:, 0]]
        ref_rgb[pairs[:, 0]] = rgb
        probe_rgb[pairs[:, 1]] = rgb
        ref_on[pairs[:, 0]] = True
        probe_on[pairs[:, 1]] = True
    return MatchColors(ref_rgb, probe_rgb, ref_on, probe_on)


def vertex_colors(vertices: np.ndarray, points: np.ndarray,
                  point_rgb: np.ndarray) -> np.ndarray:
    """(nv, 3) RGB: each vertex in the colour of its nearest point (same frame)."""
    return np.asarray(point_rgb)[nearest_index(vertices, points)]


def region_colors(alignment: Alignment, reference_surface, placed_probe_surface,
                  colors: Optional[MatchColors] = None) -> tuple:
    """(reference vertex RGB, probe vertex RGB): the matched regions on a reference mesh
    and on a probe mesh already moved into the reference frame (any resolution: each
    vertex takes its nearest point's colour)."""
    colors = colors or match_colors(alignment)
    return (vertex_colors(reference_surface.vertices, alignment.reference.points,
                          colors.reference),
            vertex_colors(placed_probe_surface.vertices, alignment.aligned_points(),
                          colors.probe))


def to_uint8(rgb: np.ndarray) -> np.ndarray:
    return np.clip(np.round(np.asarray(rgb) * 255.0), 0, 255).astype(np.uint8)


def moved_surface(surface, transform: np.ndarray):
    """A copy of a Surface moved by a 4x4 rigid transform (vertices and normals)."""
    transform = np.asarray(transform, dtype=np.float64)
    return dataclasses.replace(
        surface, vertices=apply_transform(transform, surface.vertices),
        normals=np.asarray(surface.normals, dtype=np.float64) @ transform[:3, :3].T,
        _points={})


# ---------------------------------------------------------------- sticks

def bonds(molecule) -> np.ndarray:
    """(m, 2) atom index pairs: the RDKit bonds, or for PQR/XYZR input heavy atoms closer
    than their covalent radii plus 0.45 Å and each H to the heavy atom the engine bonds it
    to (_engine.bonded_heavy_atoms), so a picture shows the polar H the engine types."""
    mol = molecule.mol
    if mol is not None and mol.GetNumAtoms() == molecule.n_atoms:
        pairs = [(b.GetBeginAtomIdx(), b.GetEndAtomIdx()) for b in mol.GetBonds()]
        return np.array(pairs, dtype=np.int64).reshape(-1, 2)
    from rdkit.Chem import GetPeriodicTable
    from . import _engine
    table = GetPeriodicTable()

    def covalent(element):
        try:
            return table.GetRcovalent(element)
        except RuntimeError:
            return 0.75
    elements = list(molecule.elements)
    heavy = np.array([e != "H" for e in elements], dtype=bool)
    r = np.array([covalent(e) if e != "X" else 0.75 for e in elements])
    xyz = np.ascontiguousarray(molecule.xyz, dtype=np.float64).reshape(-1, 3)
    d = np.linalg.norm(xyz[:, None, :] - xyz[None, :, :], axis=2)
    close = (d < r[:, None] + r[None, :] + 0.45) & heavy[:, None] & heavy[None, :]
    i, j = np.nonzero(np.triu(close, k=1))
    parent = _engine.bonded_heavy_atoms(elements, xyz)
    h = np.flatnonzero(parent >= 0)
    pairs = np.concatenate([np.column_stack([i, j]), np.column_stack([parent[h], h])])
    return pairs.astype(np.int64).reshape(-1, 2)


def shown_atoms(molecule, pairs: np.ndarray) -> np.ndarray:
    """(n,) bool: heavy atoms and the hydrogens on N, O or S (polar H) are shown."""
    elements = molecule.elements
    shown = np.array([e != "H" for e in elements], dtype=bool)
    for i, j in pairs:
        for h, other in ((i, j), (j, i)):
            if elements[h] == "H" and elements[other] in POLAR_HEAVY:
                shown[h] = True
    if not shown.any():
        shown[:] = True
    return shown


def atom_colors(molecule, carbon) -> np.ndarray:
    return np.array([element_color(e, carbon) for e in molecule.elements],
                    dtype=np.float64).reshape(-1, 3)


@dataclasses.dataclass
class Sticks:
    """Half-bond segments of a molecule: each bond cut in the middle, each half in its
    atom's colour; lone atoms as points."""

    segments: np.ndarray    # (s, 2, 3)
    colors: np.ndarray      # (s, 3)
    atoms: np.ndarray       # (a, 3) atoms without a shown bond
    atom_colors: np.ndarray  # (a, 3)
    carbon: tuple = REFERENCE_CARBON


def sticks(molecule, xyz: Optional[np.ndarray] = None, carbon=REFERENCE_CARBON) -> Sticks:
    """The sticks of molecule at coordinates xyz (default: its own)."""
    xyz = np.asarray(molecule.xyz if xyz is None else xyz, dtype=np.float64)
    pairs = bonds(molecule)
    shown = shown_atoms(molecule, pairs)
    pairs = pairs[shown[pairs[:, 0]] & shown[pairs[:, 1]]] if len(pairs) else pairs
    colors = atom_colors(molecule, carbon)
    mid = 0.5 * (xyz[pairs[:, 0]] + xyz[pairs[:, 1]])
    segments = np.concatenate([np.stack([xyz[pairs[:, 0]], mid], axis=1),
                               np.stack([xyz[pairs[:, 1]], mid], axis=1)])
    seg_colors = np.concatenate([colors[pairs[:, 0]], colors[pairs[:, 1]]])
    bonded = np.zeros(len(xyz), dtype=bool)
    bonded[pairs.ravel()] = True
    lone = shown & ~bonded
    return Sticks(segments.reshape(-1, 2, 3), seg_colors.reshape(-1, 3), xyz[lone],
                  colors[lone], tuple(carbon))


# ---------------------------------------------------------------- files

def reference_mesh_colors(reference) -> np.ndarray:
    """(nv, 3) uint8: the reference's mesh in `reference_point_colors`, each vertex in
    its nearest point's colour (the one reference PLY of `align --ply-dir`)."""
    surface = reference.surface
    if surface is None:
        raise ValueError("the reference was prepared without its surface "
                         "(keep_surface=False): no mesh to write")
    return to_uint8(vertex_colors(surface.vertices, reference.points,
                                  reference_point_colors(reference)))


def write_colored_meshes(alignment: Alignment, probe_path: str,
                         reference_path: Optional[str] = None,
                         colors: Optional[MatchColors] = None) -> None:
    """The probe mesh in the reference frame as binary PLY with per-vertex colours
    marking the matched regions, and with `reference_path` the reference mesh coloured
    alike (both written atomically)."""
    ref_surface, probe_surface = alignment.reference.surface, alignment.probe.surface
    if ref_surface is None or probe_surface is None:
        raise ValueError("the molecules were prepared without their surfaces "
                         "(keep_surface=False): no meshes to write")
    moved = moved_surface(probe_surface, alignment.transform)
    ref_rgb, probe_rgb = region_colors(alignment, ref_surface, moved, colors)
    if reference_path:
        ref_surface.write_ply(reference_path, to_uint8(ref_rgb))
    moved.write_ply(probe_path, to_uint8(probe_rgb))


def sdf_block(alignment: Alignment, reference_name: str, notes: Optional[list] = None) -> str:
    """One SD record of the probe placed in the reference frame with its scores as SD
    properties (Alignment.sd_properties: surfalign_similarity, surfalign_tversky, their
    terms, surfalign_score, _rmsd, _matched, _rank, and surfalign_reference =
    reference_name), as sd_record writes it."""
    return sd_record(alignment.aligned_mol(reference_name), notes)


def sd_record(mol, notes: Optional[list] = None) -> str:
    """One SD record of mol (its properties set on it), checked by reading it back with
    RDKit: a record that reads back only unsanitised (its input did too) carries
    surfalign_note = UNSANITISED_NOTE, which is also appended to `notes`, and surfalign
    reads it back as it read the input. Otherwise the note on the chemistry it was read
    with (chem.CHEMISTRY_NOTE: a PDB that gave no bond orders), if any, is its
    surfalign_note: the pose's bonds are no more sure than the input's."""
    from rdkit import Chem
    from .chem import CHEMISTRY_NOTE, UNSANITISED_NOTE, rdkit_messages
    if mol.HasProp(CHEMISTRY_NOTE):
        mol.SetProp("surfalign_note", mol.GetProp(CHEMISTRY_NOTE))
    with rdkit_messages():              # the failed attempts say nothing on stderr
        text = _sd_text(mol)
        if Chem.MolFromMolBlock(text, sanitize=True, removeHs=False) is None:
            mol.SetProp("surfalign_note", UNSANITISED_NOTE)
            text = _sd_text(mol)
            if notes is not None:
                notes.append(UNSANITISED_NOTE)
    return text


def _sd_text(mol) -> str:
    import io
    from rdkit import Chem
    for kekulize in (True, False):      # unsanitised records may not kekulize
        text = io.StringIO()
        writer = Chem.SDWriter(text)
        writer.SetKekulize(kekulize)
        try:
            writer.write(mol)
            writer.close()
            return text.getvalue()
        except (RuntimeError, ValueError, Chem.KekulizeException):
            continue
    raise RuntimeError("RDKit cannot write the aligned molecule as SDF")


# source and index (0-based record index) name the probe's record: two probes of one
# name would otherwise share their rows
POINT_COLUMNS = ["probe", "source", "index", "rank", "molecule", "point", "x", "y", "z", "nx", "ny", "nz",
                 "class", "potential", "lipophilicity", "shape_index", "atom_index",
                 "atom_element", "partner", "pair_distance"]


def point_rows(alignment: Alignment) -> Iterable[list]:
    """Rows of POINT_COLUMNS for one alignment: every reference point, then every probe
    point in the reference frame, each with its match partner (the other molecule's
    point index, empty when unmatched) and the pair's distance in Å."""
    pairs = np.asarray(alignment.matched, dtype=np.int64).reshape(-1, 2)
    ref, probe = alignment.reference, alignment.probe
    ref_xyz = np.asarray(ref.points, dtype=np.float64)
    probe_xyz = alignment.aligned_points()
    probe_normals = np.asarray(probe.normals, dtype=np.float64) \
        @ np.asarray(alignment.transform)[:3, :3].T
    partner = {"reference": np.full(len(ref_xyz), -1), "probe": np.full(len(probe_xyz), -1)}
    partner["reference"][pairs[:, 0]] = pairs[:, 1]
    partner["probe"][pairs[:, 1]] = pairs[:, 0]
    for role, prepared, xyz, normals, other in (
            ("reference", ref, ref_xyz, ref.normals, probe_xyz),
            ("probe", probe, probe_xyz, probe_normals, ref_xyz)):
        fields = prepared.fields
        elements = prepared.molecule.elements
        for k in range(len(xyz)):
            j = int(partner[role][k])
            atom = int(prepared.nearest_atom[k])
            yield [probe.name, probe.molecule.source, probe.molecule.index, alignment.rank,
                   role, k,
                   *(f"{v:.4f}" for v in xyz[k]), *(f"{v:.4f}" for v in normals[k]),
                   "+".join(class_names(int(fields.point_class[k]))),
                   f"{fields.potential[k]:.4f}", f"{fields.lipophilicity[k]:.4f}",
                   f"{fields.shape_index[k]:.4f}", atom,
                   elements[atom] if 0 <= atom < len(elements) else "",
                   "" if j < 0 else j,
                   "" if j < 0 else f"{np.linalg.norm(xyz[k] - other[j]):.4f}"]


class PointsCsv(AtomicFile):
    """A CSV of the points of many alignments (POINT_COLUMNS), written under a temporary
    name and renamed into place by commit() (see `surfalign.files.AtomicFile`)."""

    def __init__(self, path: str):
        super().__init__(path, newline="")
        self._writer = csv.writer(self.file)
        self._writer.writerow(POINT_COLUMNS)

    def add(self, alignment: Alignment) -> None:
        self._writer.writerows(point_rows(alignment))


__all__ = ["MatchColors", "POINT_COLUMNS", "PointsCsv", "SDF_PROPERTIES", "sdf_block", "Sticks", "bonds", "match_colors",
           "moved_surface", "nearest_index", "point_rows", "reference_mesh_colors",
           "reference_point_colors", "region_colors", "sticks",
           "vertex_colors", "without_surfalign_properties", "write_colored_meshes"]
