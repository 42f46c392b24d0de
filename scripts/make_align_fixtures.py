#!/usr/bin/env python3
"""Writes the small alignment fixtures of tests/test_align.py into tests/data/align/,
from SMILES with RDKit (ETKDG, fixed seeds). Committed; run again only to change them
(and then remake tests/data/reference/align_regression.json with
`tests/test_align.py --make-reference`, see there).

    .venv/bin/python scripts/make_align_fixtures.py
"""

from pathlib import Path

import numpy as np
from rdkit import Chem
from rdkit.Chem import AllChem
from rdkit.Geometry import Point3D

OUT = Path(__file__).resolve().parent.parent / "tests" / "data" / "align"

REFERENCE = ("hydroxybenzyl_acetamide", "CC(=O)NCc1ccc(O)cc1")
ANALOGUE = ("fluorobenzyl_acetamide", "CC(=O)NCc1ccc(F)cc1")
PARENT = ("indole_benzylamide", "O=C(NCc1ccccc1)c1ccc2[nH]ccc2c1")
REGRESSION = [("phenol", "Oc1ccccc1"), ("toluene", "Cc1ccccc1"),
              ("benzoic_acid", "OC(=O)c1ccccc1"), ("aniline", "Nc1ccccc1")]

# A record RDKit cannot sanitise: a five-valent carbon, written by hand.
BAD_VALENCE = """pentavalent_carbon
  hand-written

  6  5  0  0  0  0  0  0  0  0999 V2000
    0.0000    0.0000    0.0000 C   0  0  0  0  0  0  0  0  0  0  0  0
    1.5000    0.0000    0.0000 C   0  0  0  0  0  0  0  0  0  0  0  0
   -0.5000    1.4000    0.0000 C   0  0  0  0  0  0  0  0  0  0  0  0
   -0.5000   -0.7000    1.2000 C   0  0  0  0  0  0  0  0  0  0  0  0
   -0.5000   -0.7000   -1.2000 C   0  0  0  0  0  0  0  0  0  0  0  0
   -1.5000    0.0000    0.0000 C   0  0  0  0  0  0  0  0  0  0  0  0
  1  2  1  0
  1  3  1  0
  1  4  1  0
  1  5  1  0
  1  6  1  0
M  END
"""


def embed(name, smiles, seed=42):
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    params = AllChem.ETKDGv3()
    params.randomSeed = seed
    assert AllChem.EmbedMolecule(mol, params) == 0, name
    AllChem.MMFFOptimizeMolecule(mol)
    mol.SetProp("_Name", name)
    return mol


def moved(mol, seed, name):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    out = Chem.Mol(mol)
    conf = out.GetConformer()
    xyz = conf.GetPositions() @ q.T + rng.normal(scale=4.0, size=3)
    for i, p in enumerate(xyz):
        conf.SetAtomPosition(i, Point3D(*map(float, p)))
    out.SetProp("_Name", name)
    return out


def ring_fragment(parent, name):
    """The indole ring system and its carbonyl, cut from the parent with the parent's
    coordinates; the cut bond (carbonyl C - amide N) is capped with H."""
    patt = Chem.MolFromSmarts("O=C(N)c1ccc2[nH]ccc2c1")
    match = parent.GetSubstructMatch(patt)
    keep = set(match) - {match[2]}          # all but the amide N
    for i in list(keep):
        keep |= {n.GetIdx() for n in parent.GetAtomWithIdx(i).GetNeighbors()
                 if n.GetAtomicNum() == 1}
    rw = Chem.RWMol(parent)
    xyz = parent.GetConformer().GetPositions()
    c, n = match[1], match[2]
    h = rw.AddAtom(Chem.Atom(1))
    rw.AddBond(c, h, Chem.BondType.SINGLE)
    d = xyz[n] - xyz[c]
    rw.GetConformer().SetAtomPosition(h, Point3D(*map(float, xyz[c] + 1.09 * d /
                                                       np.linalg.norm(d))))
    for idx in sorted(set(range(parent.GetNumAtoms())) - keep, reverse=True):
        rw.RemoveAtom(idx)
    frag = rw.GetMol()
    Chem.SanitizeMol(frag)
    frag.SetProp("_Name", name)
    return frag


def write(path, mols, extra=""):
    with open(path, "w") as f:
        for m in mols:
            if isinstance(m, str):
                f.write(m + "$$$$\n")
            else:
                f.write(Chem.MolToMolBlock(m) + "$$$$\n")
    print("written", path)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    ref = embed(*REFERENCE)
    write(OUT / "reference_hydroxybenzyl_acetamide.sdf", [ref])
    write(OUT / "probes_moved_copy_bad_valence_analogue.sdf",
          [moved(ref, 5, "hydroxybenzyl_acetamide_moved"), BAD_VALENCE, embed(*ANALOGUE)])
    parent = embed(*PARENT)
    write(OUT / "parent_and_indole_fragment.sdf",
          [parent, ring_fragment(parent, "indole_carbaldehyde_fragment")])
    write(OUT / "regression_benzenes.sdf", [embed(n, s) for n, s in REGRESSION])


if __name__ == "__main__":
    main()
