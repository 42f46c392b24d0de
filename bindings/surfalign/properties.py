"""Stage 3, properties: what the nearest atoms say about each surface point.

Per atom (RDKit): a class as bit flags, a partial charge and a Crippen logP
contribution. Per surface point: the class of its nearest atom (the engine's
`nearest_atom`, by distance to the atom's van der Waals sphere), the electrostatic
potential, a molecular lipophilicity potential and the shape index of the surface there.
The matching stage (engine) compares points by these; see docs/method.md, "Properties".

Atom classes (`DONOR` ... `POLAR_H`, combinable). Polar features first:
- donor, acceptor: RDKit's feature definitions (`BaseFeatures.fdef`, families Donor and
  Acceptor), plus anionic O and S (carboxylate, phenolate) and aromatic o as
  acceptors (the fdef lines meant for them are spelt `Atomtype`, which RDKit skips),
  minus organic fluorine (the fdef's "HalogenAcceptor": too weak an acceptor to decide
  a pose). A hydrogen on a donor is also a donor: on the surface the donor is mostly
  its hydrogen.
- cation, anion: a formal charge, or the ionisable groups of BaseFeatures.fdef
  (PosIonizable: basic aliphatic amines, guanidines; NegIonizable: [C,S](=[O,S,P])-[OH]
  acids) except imidazole, whose pKa (about 7) leaves it mostly neutral, plus neutral
  unsubstituted amidines (`[NH2]C(=[NH])[#6]`, pKa about 11, as in benzamidine), which
  the fdef lacks. Only the N and O atoms of a group carry the flag, not its central C.
  Opposite charges on bonded atoms (nitro, N-oxide) are a neutral group, not ions.
  Hydrogens on a cationic atom are cationic too.
Then, only for heavy atoms without a polar feature (so that a pyridine N, an acceptor,
is never taken for an apolar aromatic point):
- aromatic: RDKit aromatic atoms, and the hydrogens on aromatic carbons.
- apolar: carbon, halogens (F Cl Br I), sulfur bound to neither O nor N (thioethers,
  thiophene), and hydrogens bound to carbon.
- polar H: hydrogens bound to N, O or S.
Other atoms (a tertiary amide N, a sulfonyl S, P) get no class: they match any point.
Without an RDKit molecule (PQR, XYZR) only what elements and distances say is known:
C and halogens apolar, H polar when its nearest heavy atom is N, O or S (within 1.3 Å),
apolar otherwise; N and O get no donor/acceptor flag then.

Scalar fields at a point p (Å, atoms i at a_i, r_i = |p - a_i|):
- potential: Coulomb with the distance-dependent dielectric eps(r) = 4 r, the usual
  cheap stand-in for solvent screening in ligand electrostatics:
  phi(p) = 332.06 / 4 * sum_i q_i / r_i^2 in kcal/(mol e). Charges are the file's
  (MOL2, PQR) when it has them, else Gasteiger's (RDKit).
- lipophilicity: the molecular lipophilicity potential of Fauchère et al. (1988),
  MLP(p) = sum_i f_i exp(-r_i), with f_i the Crippen-Wildman atomic logP contributions
  (RDKit's `_CalcCrippenContribs`, hydrogens included). Without an RDKit molecule a
  per-element Crippen value stands in.
- shape index (Koenderink & van Doorn 1992), here with the sign that makes a convex cap
  +1: S = (2/pi) atan2(k1 + k2, k1 - k2), k1 >= k2 the principal curvatures (positive
  where the surface bulges outwards), so +1 is a dome (atom cap), 0 a saddle (the
  toroidal seams between atoms), -1 a cup (concave re-entrant patches). The curvatures
  come from the surface mesh: the Weingarten map W (dn = W dx in the tangent plane) is
  fitted by weighted least squares to the normal differences of the mesh vertices
  within `curvature_radius` of the point (Gaussian weights), W's eigenvalues are k1, k2.
  Without a mesh, the surface points' own normals are used the same way.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .chem import Molecule

# Point and atom class bit flags (the engine's point_class).
DONOR, ACCEPTOR, CATION, ANION, AROMATIC, APOLAR, POLAR_H = 1, 2, 4, 8, 16, 32, 64
POLAR_FEATURES = DONOR | ACCEPTOR | CATION | ANION
CLASS_NAMES = {DONOR: "donor", ACCEPTOR: "acceptor", CATION: "cation", ANION: "anion",
               AROMATIC: "aromatic", APOLAR: "apolar", POLAR_H: "polar_h"}

COULOMB = 332.0636          # kcal Å / (mol e²)
DIELECTRIC_SLOPE = 4.0      # eps(r) = 4 r
HALOGENS = {"F", "Cl", "Br", "I"}
POLAR_HEAVY = {"N", "O", "S"}

# Crippen-Wildman (1999) values of each element's commonest type, for molecules that
# come without bonds (PQR, XYZR): C1 aliphatic C, H1 hydrocarbon H, N1 primary amine,
# O2 alcohol, S1 aliphatic S, P, and the halogens.
CRIPPEN_BY_ELEMENT = {"C": 0.1441, "H": 0.1230, "N": -1.0190, "O": -0.2893, "S": 0.6482,
                      "P": 0.8612, "F": 0.4202, "Cl": 0.6895, "Br": 0.8456, "I": 0.8857}

_FEATURE_FACTORY = None
_AMIDINE = None


def _feature_factory():
    global _FEATURE_FACTORY
    if _FEATURE_FACTORY is None:
        from rdkit import RDConfig
        from rdkit.Chem import ChemicalFeatures
        _FEATURE_FACTORY = ChemicalFeatures.BuildFeatureFactory(
            os.path.join(RDConfig.RDDataDir, "BaseFeatures.fdef"))
    return _FEATURE_FACTORY


@dataclass
class AtomProperties:
    """Per atom of a Molecule (all atoms, hydrogens included, in the Molecule's order)."""

    flags: np.ndarray           # (n,) int32, class bit flags
    charges: np.ndarray         # (n,) float64, e
    logp: np.ndarray            # (n,) float64, Crippen contributions
    charge_source: str          # "file", "gasteiger" or "none"
    perceived: bool             # False when only elements were known (no RDKit chemistry)


def atom_properties(molecule: Molecule) -> AtomProperties:
    """Classes, charges and logP contributions of every atom of a Molecule."""
    elements = molecule.elements
    n = molecule.n_atoms
    mol = molecule.mol
    if mol is not None and mol.GetNumAtoms() == n:
        try:
            return _perceived(molecule, mol)
        except Exception:       # noqa: BLE001 - unsanitised records: fall back to elements
            pass
    flags = _element_flags(elements, molecule.xyz)
    logp = np.array([CRIPPEN_BY_ELEMENT.get(e, 0.0) for e in elements], dtype=np.float64)
    if molecule.charges is not None and len(molecule.charges) == n:
        charges, source = np.asarray(molecule.charges, dtype=np.float64), "file"
    else:
        charges, source = np.zeros(n), "none"
    return AtomProperties(flags=flags, charges=_finite(charges), logp=logp,
                          charge_source=source, perceived=False)


def _perceived(molecule: Molecule, mol) -> AtomProperties:
    from rdkit import Chem
    from rdkit.Chem import rdMolDescriptors, rdPartialCharges

    global _AMIDINE
    if _AMIDINE is None:
        _AMIDINE = Chem.MolFromSmarts("[NX3;H2;+0]-[CX3](=[NX2;H1;+0])-[#6]")

    n = mol.GetNumAtoms()
    flags = np.zeros(n, dtype=np.int32)
    atoms = list(mol.GetAtoms())
    # polar features first
    for atom in atoms:
        i, element = atom.GetIdx(), atom.GetSymbol()
        charge = atom.GetFormalCharge()
        # a charge paired with an opposite one on a neighbour is a way of drawing a
        # neutral group (nitro, N-oxide, azide), not an ion
        paired = any(a.GetFormalCharge() * charge < 0 for a in atom.GetNeighbors())
        if charge > 0 and not paired:
            flags[i] |= CATION
        elif charge < 0 and not paired:
            flags[i] |= ANION
        if element in ("O", "S") and ((charge < 0 and not paired)
                                      or (element == "O" and atom.GetIsAromatic())):
            flags[i] |= ACCEPTOR
    for feature in _feature_factory().GetFeaturesForMol(mol):
        family, ids = feature.GetFamily(), feature.GetAtomIds()
        if family == "Donor":
            bit = DONOR
        elif family == "Acceptor":
            bit = ACCEPTOR
        elif family == "PosIonizable" and feature.GetType() != "Imidazole":
            bit = CATION
        elif family == "NegIonizable":
            bit = ANION
        else:
            continue
        # acid and guanidine groups list their carbon; the charge sits on N and O. An
        # organic fluorine is too weak an acceptor to count (the fdef lists some).
        ids = [k for k in ids if atoms[k].GetSymbol() not in ("C", "F")]
        flags[ids] |= bit
    for match in mol.GetSubstructMatches(_AMIDINE):
        flags[[match[0], match[2]]] |= CATION
    # then what is not polar: aromatic, apolar
    for atom in atoms:
        i, element = atom.GetIdx(), atom.GetSymbol()
        if element == "H" or flags[i] & POLAR_FEATURES:
            continue
        if atom.GetIsAromatic():
            flags[i] |= AROMATIC
        if element == "C" or element in HALOGENS or (
                element == "S" and not any(a.GetSymbol() in ("O", "N") for a in
                                           atom.GetNeighbors())):
            flags[i] |= APOLAR
    for atom in atoms:
        if atom.GetAtomicNum() != 1:
            continue
        heavy = [a for a in atom.GetNeighbors()]
        if not heavy:
            continue
        parent = heavy[0]
        i, p = atom.GetIdx(), parent.GetIdx()
        if parent.GetSymbol() in POLAR_HEAVY:
            flags[i] |= POLAR_H | (flags[p] & (DONOR | CATION | ANION))
        else:
            flags[i] |= APOLAR | (flags[p] & AROMATIC)
    if molecule.charges is not None and len(molecule.charges) == n:
        charges, source = np.asarray(molecule.charges, dtype=np.float64), "file"
    else:
        work = Chem.Mol(mol)
        rdPartialCharges.ComputeGasteigerCharges(work, nIter=12, throwOnParamFailure=False)
        charges = np.array([a.GetDoubleProp("_GasteigerCharge") for a in work.GetAtoms()])
        source = "gasteiger"
    logp = np.array([c[0] for c in rdMolDescriptors._CalcCrippenContribs(mol)],
                    dtype=np.float64)
    return AtomProperties(flags=flags, charges=_finite(charges), logp=_finite(logp),
                          charge_source=source, perceived=True)


def _finite(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64).copy()
    a[~np.isfinite(a)] = 0.0    # Gasteiger gives NaN for elements it has no parameters for
    return a


def _element_flags(elements, xyz: np.ndarray) -> np.ndarray:
    flags = np.zeros(len(elements), dtype=np.int32)
    heavy = np.array([e != "H" for e in elements])
    heavy_idx = np.flatnonzero(heavy)
    for i, e in enumerate(elements):
        if e == "C" or e in HALOGENS:
            flags[i] = APOLAR
        elif e in ("N", "O"):
            # no bonds, so no telling donor from acceptor: either (as surfalign-engine)
            flags[i] = DONOR | ACCEPTOR
        elif e == "H":
            flags[i] = APOLAR
            if len(heavy_idx):
                d = np.linalg.norm(xyz[heavy_idx] - xyz[i], axis=1)
                k = int(np.argmin(d))
                if d[k] < 1.3 and elements[heavy_idx[k]] in POLAR_HEAVY:
                    flags[i] = POLAR_H
    return flags


# --------------------------------------------------------------------------- points

def _distances(points: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    d2 = ((points[:, None, :] - xyz[None, :, :]) ** 2).sum(axis=-1)
    return np.sqrt(d2)


def electrostatic_potential(points: np.ndarray, xyz: np.ndarray,
                            charges: np.ndarray) -> np.ndarray:
    """phi = 332.06 sum_i q_i / (4 r_i · r_i), kcal/(mol e), at each point (m, 3)."""
    r = np.maximum(_distances(points, xyz), 0.5)    # points lie on the SES, r >= ~1 Å
    return (COULOMB / DIELECTRIC_SLOPE) * (charges[None, :] / (r * r)).sum(axis=1)


def lipophilicity_potential(points: np.ndarray, xyz: np.ndarray,
                            logp: np.ndarray) -> np.ndarray:
    """Fauchère's MLP = sum_i f_i exp(-r_i) at each point (m, 3)."""
    return (logp[None, :] * np.exp(-_distances(points, xyz))).sum(axis=1)


def shape_index(points: np.ndarray, normals: np.ndarray, sample_xyz: np.ndarray,
                sample_normals: np.ndarray, radius: float = 1.5,
                chunk: int = 512) -> np.ndarray:
    """Shape index at each point from the normals of the surface samples around it
    (mesh vertices, or the points themselves): +1 convex cap, 0 saddle, -1 concave cup.

    The Weingarten map W (2x2 symmetric, in the tangent plane of the point's normal) is
    fitted to dn ≈ W dx over the samples within `radius` (Å), weighted by a Gaussian of
    width radius / 2."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = _unit(np.asarray(normals, dtype=np.float64).reshape(-1, 3))
    sample_xyz = np.asarray(sample_xyz, dtype=np.float64).reshape(-1, 3)
    sample_normals = _unit(np.asarray(sample_normals, dtype=np.float64).reshape(-1, 3))
    n = len(points)
    e1, e2 = _tangent_frame(normals)
    sigma2 = (0.5 * radius) ** 2
    sq = (sample_xyz * sample_xyz).sum(1)
    sums = np.zeros((n, 6))     # s11 s12 s22 r1 r2 r3 of the normal equations
    for start in range(0, n, chunk):
        p = points[start:start + chunk]
        d2 = (p * p).sum(1)[:, None] + sq[None, :] - 2.0 * p @ sample_xyz.T
        rows, cols = np.nonzero(d2 < radius * radius)   # the sparse neighbour pairs
        i = rows + start
        dx = sample_xyz[cols] - points[i]
        dn = sample_normals[cols] - normals[i]
        w = np.exp(-(dx * dx).sum(1) / (2.0 * sigma2))
        x1, x2 = (dx * e1[i]).sum(1), (dx * e2[i]).sum(1)
        n1, n2 = (dn * e1[i]).sum(1), (dn * e2[i]).sum(1)
        terms = np.stack([x1 * x1, x1 * x2, x2 * x2, x1 * n1, x2 * n1 + x1 * n2,
                          x2 * n2], axis=1) * w[:, None]
        for k in range(6):
            sums[:, k] += np.bincount(i, weights=terms[:, k], minlength=n)
    s11, s12, s22 = sums[:, 0], sums[:, 1], sums[:, 2]
    m = np.zeros((n, 3, 3))
    m[:, 0, 0], m[:, 0, 1] = s11, s12
    m[:, 1, 0], m[:, 1, 1], m[:, 1, 2] = s12, s11 + s22, s12
    m[:, 2, 1], m[:, 2, 2] = s12, s22
    m += 1e-9 * np.eye(3)[None]
    a, b, c = np.linalg.solve(m, sums[:, 3:, None])[..., 0].T
    half_trace, diff = 0.5 * (a + c), np.sqrt(0.25 * (a - c) ** 2 + b * b)
    k1, k2 = half_trace + diff, half_trace - diff
    return (2.0 / np.pi) * np.arctan2(k1 + k2, k1 - k2)


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    return v / np.where(norm > 0, norm, 1.0)


def _tangent_frame(n: np.ndarray):
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = _unit(np.cross(n, helper))
    e2 = np.cross(n, e1)
    return e1, e2


@dataclass
class PointProperties:
    point_class: np.ndarray     # (n,) int32 bit flags of the nearest atom
    potential: np.ndarray       # (n,) kcal/(mol e)
    lipophilicity: np.ndarray   # (n,) Fauchère MLP, logP units
    shape_index: np.ndarray     # (n,) in [-1, 1]


def point_properties(atoms: AtomProperties, xyz: np.ndarray, points: np.ndarray,
                     normals: np.ndarray, nearest_atom: np.ndarray, *,
                     mesh_vertices: Optional[np.ndarray] = None,
                     mesh_normals: Optional[np.ndarray] = None,
                     curvature_radius: float = 1.5) -> PointProperties:
    """The properties of surface points (m, 3) with their normals and nearest atoms.

    A nearest_atom of -1 (unknown) becomes the atom with the nearest centre.
    mesh_vertices, mesh_normals: the surface mesh the shape index is fitted on; without
    them the points themselves are used, and curvature_radius must then span a few
    point spacings (e.g. 1.6 d)."""
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    nearest = np.asarray(nearest_atom, dtype=np.int64).reshape(-1).copy()
    unknown = (nearest < 0) | (nearest >= len(xyz))
    if unknown.any():
        nearest[unknown] = np.argmin(_distances(points[unknown], xyz), axis=1)
    if mesh_vertices is None:
        mesh_vertices, mesh_normals = points, normals
    return PointProperties(
        point_class=atoms.flags[nearest].astype(np.int32),
        potential=electrostatic_potential(points, xyz, atoms.charges),
        lipophilicity=lipophilicity_potential(points, xyz, atoms.logp),
        shape_index=shape_index(points, normals, mesh_vertices, mesh_normals,
                                radius=curvature_radius))


def class_names(flags: int) -> list:
    """['donor', 'polar_h'] for flags = DONOR | POLAR_H."""
    return [name for bit, name in CLASS_NAMES.items() if flags & bit]
