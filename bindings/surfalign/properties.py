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
the engine's `element_chemistry` rule (surfalign/properties.hpp), the same one
surfalign-engine applies to its PQR input.

The per-point fields (class of the nearest atom, electrostatic potential, Fauchère
lipophilicity potential, shape index) are computed by the engine's `prepare`; their
formulas are documented in engine/include/surfalign/properties.hpp.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from . import _engine
from .chem import Molecule

# Point and atom class bit flags (the engine's PointClass).
_BITS = _engine.point_class_bits()
DONOR, ACCEPTOR, CATION, ANION = (_BITS[k] for k in ("donor", "acceptor", "cation", "anion"))
AROMATIC, APOLAR, POLAR_H = (_BITS[k] for k in ("aromatic", "apolar", "polar_h"))
POLAR_FEATURES = DONOR | ACCEPTOR | CATION | ANION
CLASS_NAMES = {DONOR: "donor", ACCEPTOR: "acceptor", CATION: "cation", ANION: "anion",
               AROMATIC: "aromatic", APOLAR: "apolar", POLAR_H: "polar_h"}

# The element groups of the classes, the engine's (element_chemistry's) for both paths.
HALOGENS = frozenset(_engine.halogens())
POLAR_HEAVY = frozenset(_engine.polar_hydrogen_parents())

_FEATURE_FACTORY = None
_FAMILIES = ("Donor", "Acceptor", "PosIonizable", "NegIonizable")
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
    flags, logp = _engine.element_chemistry(list(elements),
                                            np.ascontiguousarray(molecule.xyz, dtype=np.float64))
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
    # Only the four families used, one call each: matching all eight families of the
    # fdef (the hydrophobe patterns above all) took most of the perception's time.
    factory = _feature_factory()
    features = [f for family in _FAMILIES for f in factory.GetFeaturesForMol(
        mol, includeOnly=family)]
    for feature in features:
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


@dataclass
class PointProperties:
    """Per point of a prepared surface (views onto the engine's arrays)."""

    point_class: np.ndarray     # (n,) int32 bit flags of the nearest atom
    potential: np.ndarray       # (n,) kcal/(mol e)
    lipophilicity: np.ndarray   # (n,) Fauchère MLP, logP units
    shape_index: np.ndarray     # (n,) in [-1, 1]


def shape_index(points, normals, sample_xyz, sample_normals, radius: float = None):
    """The engine's shape index at each point (m, 3) from the samples' normals within
    radius (Å; default the engine's curvature_radius): +1 cap, 0 saddle, -1 cup."""
    c = np.ascontiguousarray
    if radius is None:
        radius = _engine.prepare_defaults()["curvature_radius"]
    return _engine.shape_index(c(points, dtype=np.float64).reshape(-1, 3),
                               c(normals, dtype=np.float64).reshape(-1, 3),
                               c(sample_xyz, dtype=np.float64).reshape(-1, 3),
                               c(sample_normals, dtype=np.float64).reshape(-1, 3), float(radius))


def class_names(flags: int) -> list:
    """['donor', 'polar_h'] for flags = DONOR | POLAR_H."""
    return [name for bit, name in CLASS_NAMES.items() if flags & bit]
