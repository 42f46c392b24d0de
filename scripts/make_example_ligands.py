"""Makes bindings/surfalign/examples/ligands.sdf, the ligands `surfalign demo` runs on.

Two molecules that share part of their structure, as the alignment demo needs:
gefitinib (an EGFR kinase inhibitor) embedded with ETKDG and MMFF-minimised, and its
3-chloro-4-fluoroanilino-quinazoline core cut from that same conformer (hydrogens added
where bonds were cut), then moved by a fixed rigid transform. The transform that puts
the core back onto gefitinib is stored as the SD property `transform_to_gefitinib`
(rotation row by row, then translation, Å), the right answer for an alignment.

Needs only RDKit; the output is committed, so the package never runs this.
usage: python scripts/make_example_ligands.py [OUT.sdf]
"""

import sys
from pathlib import Path

import numpy as np
from rdkit import Chem
from rdkit.Chem import AllChem

GEFITINIB = "COc1cc2ncnc(Nc3ccc(F)c(Cl)c3)c2cc1OCCCN1CCOCC1"
CORE = "Fc1ccc(Nc2ncnc3ccccc23)cc1Cl"
SEED = 0xF00D


def embedded(smiles: str) -> Chem.Mol:
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    params = AllChem.ETKDGv3()
    params.randomSeed = SEED
    if AllChem.EmbedMolecule(mol, params) < 0:
        raise SystemExit(f"cannot embed {smiles}")
    AllChem.MMFFOptimizeMolecule(mol, maxIters=2000)
    return mol


def cut_core(mol: Chem.Mol, core_smiles: str) -> Chem.Mol:
    match = mol.GetSubstructMatch(Chem.MolFromSmiles(core_smiles))
    if not match:
        raise SystemExit("core not found in the ligand")
    keep = set(match)
    keep |= {n.GetIdx() for i in match for n in mol.GetAtomWithIdx(i).GetNeighbors()
             if n.GetAtomicNum() == 1}
    cut = {i for i in match for n in mol.GetAtomWithIdx(i).GetNeighbors()
           if n.GetIdx() not in keep}
    rw = Chem.RWMol(mol)
    for i in cut:
        rw.GetAtomWithIdx(i).SetNoImplicit(False)
        rw.GetAtomWithIdx(i).SetNumExplicitHs(0)
    for i in sorted(set(range(mol.GetNumAtoms())) - keep, reverse=True):
        rw.RemoveAtom(i)
    core = rw.GetMol()
    Chem.SanitizeMol(core)
    return Chem.AddHs(core, addCoords=True)


def rotation(axis, degrees) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    a /= np.linalg.norm(a)
    t = np.radians(degrees)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * k @ k


def main(out: Path) -> None:
    ligand = embedded(GEFITINIB)
    ligand.SetProp("_Name", "gefitinib")
    ligand.SetProp("smiles", Chem.MolToSmiles(Chem.RemoveHs(ligand)))
    core = cut_core(ligand, CORE)
    # move the core away: x' = R x + t; the way back is x = R^T x' - R^T t
    r, t = rotation([1.0, 2.0, 0.5], 110.0), np.array([9.0, -4.0, 3.0])
    conf = core.GetConformer()
    xyz = conf.GetPositions() @ r.T + t
    for i, p in enumerate(xyz):
        conf.SetAtomPosition(i, p.tolist())
    back_r, back_t = r.T, -r.T @ t
    core.SetProp("_Name", "gefitinib_core")
    core.SetProp("smiles", Chem.MolToSmiles(Chem.RemoveHs(core)))
    core.SetProp("transform_to_gefitinib",
                 " ".join(f"{v:.6f}" for v in [*back_r.ravel(), *back_t]))
    with Chem.SDWriter(str(out)) as w:
        for m in (ligand, core):
            m.SetProp("origin", "RDKit ETKDG (seed 0xf00d) + MMFF from SMILES; "
                                "made by scripts/make_example_ligands.py")
            w.write(m)
    print(f"wrote {out}: {ligand.GetNumAtoms()} and {core.GetNumAtoms()} atoms")


if __name__ == "__main__":
    default = Path(__file__).resolve().parent.parent / "bindings/surfalign/examples/ligands.sdf"
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else default)
