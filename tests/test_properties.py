"""Per-atom chemistry and per-point fields (surfalign.properties) on small molecules
embedded from SMILES: what a chemist would call each atom, and the sign and size of the
fields where the answer is obvious."""

import numpy as np
import pytest
from rdkit import Chem
from rdkit.Chem import AllChem

import surfalign
from surfalign import properties as P


def embedded(smiles, seed=7):
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    params = AllChem.ETKDGv3()
    params.randomSeed = seed
    assert AllChem.EmbedMolecule(mol, params) == 0
    return surfalign.Molecule.from_rdkit(mol, name=smiles)


def atom_flags(smiles):
    molecule = embedded(smiles)
    return molecule, P.atom_properties(molecule)


def test_classes_of_known_atoms():
    # 4-aminobutanoic acid as zwitterion, benzamide, fluorobenzene
    molecule, props = atom_flags("[NH3+]CCCC(=O)[O-]")
    f = props.flags
    assert f[0] & P.CATION and f[0] & P.DONOR and not f[0] & P.APOLAR
    assert f[1] & P.APOLAR and not f[1] & (P.DONOR | P.ACCEPTOR | P.AROMATIC)
    assert f[5] & P.ACCEPTOR and f[5] & P.ANION        # C=O of the carboxylate
    assert f[6] & P.ACCEPTOR and f[6] & P.ANION        # O-: an acceptor RDKit's fdef misses
    assert not f[4] & P.ANION                          # the carboxylate carbon is not
    mol = molecule.mol
    for atom in mol.GetAtoms():
        if atom.GetAtomicNum() != 1:
            continue
        parent = atom.GetNeighbors()[0]
        if parent.GetSymbol() == "N":                  # ammonium H: polar, donor, cation
            assert f[atom.GetIdx()] & P.POLAR_H and f[atom.GetIdx()] & P.DONOR
            assert f[atom.GetIdx()] & P.CATION
        else:                                          # C-bound H: apolar only
            assert f[atom.GetIdx()] == P.APOLAR


def test_aromatic_amide_halogen():
    molecule, props = atom_flags("NC(=O)c1ccc(F)cc1")
    f = props.flags
    assert f[0] & P.DONOR and not f[0] & P.CATION      # amide N: donor, not basic
    assert f[2] & P.ACCEPTOR and not f[2] & P.ANION
    ring = [a.GetIdx() for a in molecule.mol.GetAtoms() if a.GetIsAromatic()]
    assert len(ring) == 6 and all(f[i] & P.AROMATIC and f[i] & P.APOLAR for i in ring)
    assert f[7] & P.APOLAR                             # F
    polar_h = [a.GetIdx() for a in molecule.mol.GetAtoms()
               if a.GetAtomicNum() == 1 and a.GetNeighbors()[0].GetSymbol() == "N"]
    assert len(polar_h) == 2 and all(f[i] & P.POLAR_H and f[i] & P.DONOR for i in polar_h)


def test_imidazole_is_not_charged_but_amidine_guanidine_amine_are():
    _, props = atom_flags("c1c[nH]cn1")
    assert not (props.flags & (P.CATION | P.ANION)).any()
    _, props = atom_flags("NC(=N)c1ccccc1")            # benzamidine, neutral SMILES
    assert props.flags[0] & P.CATION and props.flags[2] & P.CATION
    assert not props.flags[1] & P.CATION
    _, props = atom_flags("NC(=N)NCC")                 # guanidine
    assert props.flags[0] & P.CATION and not props.flags[1] & P.CATION
    _, props = atom_flags("CCN")                       # primary amine, neutral SMILES
    assert props.flags[2] & P.CATION and props.flags[2] & P.DONOR
    _, props = atom_flags("c1ccccc1N")                 # aniline: not basic
    assert not props.flags[6] & P.CATION


def test_gasteiger_unless_the_file_has_charges():
    molecule = embedded("CCO")
    props = P.atom_properties(molecule)
    assert props.charge_source == "gasteiger"
    assert props.charges[2] < -0.3 and abs(props.charges.sum()) < 1e-6
    molecule.charges = np.linspace(-0.5, 0.5, molecule.n_atoms)
    props = P.atom_properties(molecule)
    assert props.charge_source == "file"
    assert np.allclose(props.charges, molecule.charges)


def test_crippen_contributions_sum_to_logp():
    from rdkit.Chem import Crippen
    molecule = embedded("c1ccccc1CCO")
    props = P.atom_properties(molecule)
    assert props.logp.sum() == pytest.approx(Crippen.MolLogP(molecule.mol), abs=1e-6)


def test_without_chemistry_elements_decide():
    molecule = embedded("CCO")
    bare = surfalign.Molecule(name="bare", source="-", index=0, xyz=molecule.xyz,
                              radii=molecule.radii, elements=molecule.elements)
    props = P.atom_properties(bare)
    assert not props.perceived and props.charge_source == "none"
    hydroxyl_h = [i for i, a in enumerate(molecule.mol.GetAtoms())
                  if a.GetAtomicNum() == 1 and a.GetNeighbors()[0].GetSymbol() == "O"]
    assert props.flags[hydroxyl_h[0]] == P.POLAR_H
    assert props.flags[0] == P.APOLAR


def test_pqr_nitrogen_and_oxygen_are_polar_as_in_the_engine():
    # without bonds N and O may be donor or acceptor; they were classless in Python
    # while surfalign-engine called them polar, so the two CLIs matched differently
    molecule = embedded("CCO")
    bare = surfalign.Molecule(name="bare", source="-", index=0, xyz=molecule.xyz,
                              radii=molecule.radii, elements=molecule.elements)
    oxygen = molecule.elements.index("O")
    assert P.atom_properties(bare).flags[oxygen] == P.DONOR | P.ACCEPTOR


def surface_fields(molecule):
    # the engine's fields at dense points (1 Å apart), so that every group has some
    prepared = surfalign.prepare(molecule, spacing=1.0)
    return prepared, prepared.atoms, prepared.fields


def near(prepared, atoms):
    return np.isin(prepared.nearest_atom, list(atoms))


def test_potential_negative_at_carboxylate_positive_at_ammonium():
    molecule = embedded("[NH3+]CCCCCCC(=O)[O-]")
    surface, props, fields = surface_fields(molecule)
    mol = molecule.mol
    ammonium = {0} | {a.GetIdx() for a in mol.GetAtomWithIdx(0).GetNeighbors()
                      if a.GetAtomicNum() == 1}
    carboxylate = {8, 9}
    assert fields.potential[near(surface, ammonium)].mean() > 5.0
    assert fields.potential[near(surface, carboxylate)].mean() < -5.0
    # the class of a point is its nearest atom's
    assert np.all(fields.point_class[near(surface, carboxylate)] & P.ANION)


def test_lipophilicity_higher_at_phenyl_than_at_hydroxyl():
    molecule = embedded("OCCCc1ccccc1")
    surface, props, fields = surface_fields(molecule)
    mol = molecule.mol
    ring = {a.GetIdx() for a in mol.GetAtoms() if a.GetIsAromatic()}
    ring |= {n.GetIdx() for i in list(ring) for n in mol.GetAtomWithIdx(i).GetNeighbors()
             if n.GetAtomicNum() == 1}
    hydroxyl = {0} | {a.GetIdx() for a in mol.GetAtomWithIdx(0).GetNeighbors()
                      if a.GetAtomicNum() == 1}
    assert fields.lipophilicity[near(surface, ring)].mean() > \
        fields.lipophilicity[near(surface, hydroxyl)].mean() + 0.1


def test_shape_index_sphere_is_a_cap_and_molecule_has_saddles_and_cups():
    sphere = surfalign.ses_surface(np.zeros((1, 3)), np.array([1.7]))
    s = P.shape_index(sphere.vertices[::7], sphere.normals[::7], sphere.vertices,
                      sphere.normals)
    assert s.min() > 0.99
    molecule = embedded("c1ccccc1C(C)(C)C")
    surface, _, fields = surface_fields(molecule)
    assert fields.shape_index.max() > 0.9          # atom caps
    assert fields.shape_index.min() < -0.3         # re-entrant (concave) patches
    assert np.all(np.abs(fields.shape_index) <= 1.0)


def test_shape_index_pose_invariant():
    molecule = embedded("CC(=O)Nc1ccc(O)cc1")
    surface = surfalign.ses_surface(molecule)
    idx = np.arange(0, surface.n_vertices, 25)
    s0 = P.shape_index(surface.vertices[idx], surface.normals[idx], surface.vertices,
                       surface.normals)
    q, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))
    moved = surface.vertices @ q.T + [4.0, -2.0, 7.0]
    s1 = P.shape_index(moved[idx], surface.normals[idx] @ q.T, moved, surface.normals @ q.T)
    assert np.allclose(s0, s1, atol=1e-8)


def test_polar_aromatic_atoms_are_not_apolar():
    # a pyridine N is an acceptor, not an aromatic (apolar-like) point; its carbons are
    molecule, props = atom_flags("c1ccncc1")
    f = props.flags
    assert f[3] & P.ACCEPTOR and not f[3] & (P.AROMATIC | P.APOLAR)
    assert all(f[i] & P.AROMATIC and f[i] & P.APOLAR for i in (0, 1, 2, 4, 5))


def test_nitro_is_no_ion_fluorine_no_acceptor_thioether_apolar():
    _, props = atom_flags("CSc1ccc(F)cc1[N+](=O)[O-]")
    f = props.flags
    assert not (f & (P.CATION | P.ANION)).any()
    assert f[1] == P.APOLAR                           # thioether S
    assert f[6] == P.APOLAR                           # aryl F
