"""surface_hydrogens=False (surfalign/prepare.hpp): the surface of the heavy atoms only,
each H's charge and logP folded into its heavy atom, every atom index still the
input's; through the Python API, `surfalign align/prepare/screen` and surfalign-engine."""

import json
import pickle

import numpy as np
import pytest
from rdkit import Chem
from rdkit.Chem import AllChem

import surfalign
from surfalign import _engine
from surfalign.properties import DONOR, POLAR_H, atom_properties
from conftest import assert_one_line, run_engine, run_surfalign

HEAVY = {"surface_hydrogens": False}


def embedded(smiles, name=None, seed=7):
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    params = AllChem.ETKDGv3()
    params.randomSeed = seed
    assert AllChem.EmbedMolecule(mol, params) == 0
    mol.SetProp("_Name", name or smiles)
    return mol


def write_sdf(path, mols):
    writer = Chem.SDWriter(str(path))
    for mol in mols:
        writer.write(mol)
    writer.close()
    return path


def preparation_s_points(surface):
    """Points on `surface` by uniform_points' recipe for prepare()'s (its options)."""
    prep = surfalign.prepare_defaults()
    return surface.points(prep["spacing"], init=prep["init"], tolerance=prep["tolerance"],
                          over_relaxation=prep["over_relaxation"], seed=prep["seed"],
                          max_iterations=prep["relaxation_iterations"])


def is_h(prepared, indices):
    elements = np.array(prepared.molecule.elements)
    return elements[np.asarray(indices)] == "H"


def test_surface_hydrogens_is_an_engine_option_default_on():
    assert surfalign.prepare_defaults()["surface_hydrogens"] is True
    assert "heavy atoms only" in _engine.prepare_option_help()["surface_hydrogens"]
    assert "surface_hydrogens=true" in _engine.fingerprint()
    assert "surface_hydrogens=false" in _engine.fingerprint(surface_hydrogens=False)


def test_heavy_only_indices_are_the_input_atoms_and_the_rest_unchanged():
    mol = embedded("OCc1ccccc1N")          # H on O, N, C, interleaved with the heavy atoms
    mol = Chem.RenumberAtoms(mol, list(reversed(range(mol.GetNumAtoms()))))  # H first
    everything = surfalign.prepare(mol)
    heavy = surfalign.prepare(mol, **HEAVY)
    assert is_h(everything, everything.nearest_atom).any()
    for indices in (heavy.nearest_atom, heavy.prepared.mesh_nearest_atom):
        assert len(indices) and not is_h(heavy, indices).any()
        assert indices.min() >= 0 and indices.max() < heavy.molecule.n_atoms
    # the surface atoms, each named by its input index (in the canonical order the
    # surface is built in, not the input's)
    np.testing.assert_array_equal(np.sort(heavy.prepared.surface_atoms), heavy.heavy_atoms)
    np.testing.assert_array_equal(np.sort(everything.prepared.surface_atoms),
                                  np.arange(everything.molecule.n_atoms))
    np.testing.assert_array_equal(np.asarray(everything.descriptor().ses_atoms),
                                  everything.molecule.xyz[everything.prepared.surface_atoms])
    # what is indexed by atom, or is of the heavy atoms, is what it was
    np.testing.assert_array_equal(heavy.heavy_atoms, everything.heavy_atoms)
    np.testing.assert_array_equal(heavy.atom_type, everything.atom_type)
    np.testing.assert_array_equal(heavy.descriptor().atom_xyz, everything.descriptor().atom_xyz)
    np.testing.assert_array_equal(heavy.prepared.atom_class, everything.prepared.atom_class)
    assert heavy.molecule.n_atoms == everything.molecule.n_atoms
    # the mesh's atoms, for points put onto the exact SES, are the ones it was built from
    np.testing.assert_array_equal(heavy.surface.atom_xyz,
                                  heavy.molecule.xyz[heavy.prepared.surface_atoms])
    assert heavy.area < everything.area
    assert heavy.parameters["surface_hydrogens"] is False
    again = pickle.loads(pickle.dumps(heavy))
    np.testing.assert_array_equal(again.prepared.surface_atoms, heavy.prepared.surface_atoms)


def test_heavy_only_is_the_heavy_atoms_prepared_alone_bit_for_bit():
    """The same heavy atoms given without H, each with its H's charge and logP added
    (in input order, as the engine adds them), prepare to the same arrays, bit for bit."""
    mol = embedded("CC(=O)Nc1ccc(O)cc1")
    molecule = surfalign.Molecule.from_rdkit(mol)
    atoms = atom_properties(molecule)
    c = np.ascontiguousarray
    xyz, radii, elements = c(molecule.xyz, dtype=float), c(molecule.radii, dtype=float), \
        list(molecule.elements)
    flags, charges, logp = c(atoms.flags, dtype=np.int32), c(atoms.charges, dtype=float), \
        c(atoms.logp, dtype=float)
    heavy = [i for i, e in enumerate(elements) if e != "H"]
    slot = {a: k for k, a in enumerate(heavy)}
    q, f = [float(charges[i]) for i in heavy], [float(logp[i]) for i in heavy]
    for atom in mol.GetAtoms():     # RDKit's bonds: each H is near its own atom
        if atom.GetSymbol() == "H":
            (parent,) = [n.GetIdx() for n in atom.GetNeighbors()]
            q[slot[parent]] += float(charges[atom.GetIdx()])
            f[slot[parent]] += float(logp[atom.GetIdx()])
    a = _engine.prepare(xyz, radii, elements, flags, charges, logp, **HEAVY)
    b = _engine.prepare(c(xyz[heavy]), c(radii[heavy]), [elements[i] for i in heavy],
                        c(flags[heavy]), np.array(q), np.array(f))
    for key in ("points", "normals", "point_class", "potential", "lipophilicity",
                "shape_index", "point_area", "ses_atoms", "ses_radii", "atom_xyz",
                "atom_type"):
        x, y = np.asarray(getattr(a.descriptor, key)), np.asarray(getattr(b.descriptor, key))
        assert x.tobytes() == y.tobytes(), key
    assert a.faces.tobytes() == b.faces.tobytes()
    np.testing.assert_array_equal(a.nearest_atom, np.array(heavy)[b.nearest_atom])
    # and the molecule's net charge is where it was: folded, not dropped
    assert sum(q) == pytest.approx(float(np.sum(charges)), abs=1e-12)


@pytest.mark.parametrize("smiles, donor", [("CO", "O"), ("CN", "N")])
def test_polar_hydrogen_s_place_is_a_donor_point_of_its_heavy_atom(smiles, donor):
    mol = embedded(smiles)
    xyz = mol.GetConformer().GetPositions()
    d = next(a for a in mol.GetAtoms() if a.GetSymbol() == donor)
    h = next(n for n in d.GetNeighbors() if n.GetSymbol() == "H")
    direction = xyz[h.GetIdx()] - xyz[d.GetIdx()]
    direction /= np.linalg.norm(direction)

    def along(prepared):
        rays = prepared.points - xyz[d.GetIdx()]
        return int(np.argmax(rays @ direction / np.linalg.norm(rays, axis=1)))
    heavy = surfalign.prepare(mol, **HEAVY)
    i = along(heavy)
    assert heavy.nearest_atom[i] == d.GetIdx()
    assert heavy.fields.point_class[i] & DONOR
    everything = surfalign.prepare(mol)
    assert everything.fields.point_class[along(everything)] & POLAR_H


def test_molecule_of_hydrogens_only_keeps_them():
    """H2 has no heavy atom to fold into: kept, it prepares as with hydrogens."""
    mol = Chem.AddHs(Chem.MolFromSmiles("[H][H]"), explicitOnly=True)
    conf = Chem.Conformer(2)
    conf.SetAtomPosition(1, (0.74, 0.0, 0.0))
    mol.AddConformer(conf)
    a, b = surfalign.prepare(mol), surfalign.prepare(mol, **HEAVY)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(b.prepared.surface_atoms, [0, 1])


def test_html_view_of_a_heavy_only_molecule_showed_the_surface_with_hydrogens():
    """The page's coarse mesh (a molecule prepared with keep_surface=False, or too fine a
    mesh) was built again from every atom, so a heavy-only molecule was drawn with the H
    surface its points do not lie on. It is the surface of the atoms the points lie on,
    its nearest atoms the input's."""
    from surfalign.html import _DisplayMeshes
    mol = embedded("CCCCCC")                    # hexane: 14 H over 6 C
    for heavy in (surfalign.prepare(mol, keep_surface=False, **HEAVY),
                  surfalign.prepare(mol, **HEAVY)):
        shown = _DisplayMeshes(vertices=300).get(heavy)
        assert shown.n_vertices < 1.3 * 300 * 2
        # the heavy atoms' surface (the points' area), not the larger one with H
        assert shown.area == pytest.approx(heavy.area, rel=0.05)
        assert len(shown.nearest_atom) and not is_h(heavy, shown.nearest_atom).any()
    everything = surfalign.prepare(mol)
    assert everything.area > 1.1 * heavy.area
    shown = _DisplayMeshes(vertices=300).get(everything)
    assert shown.area == pytest.approx(everything.area, rel=0.05)
    assert is_h(everything, shown.nearest_atom).any()


def test_surface_at_the_preparation_s_density_gives_prepare_s_heavy_only_points():
    """uniform_points' recipe for prepare's points holds for a heavy-only preparation
    on the mesh PreparedMolecule.surface_at builds (of the heavy atoms)."""
    prep = surfalign.prepare_defaults()
    heavy = surfalign.prepare(embedded("CC(=O)Nc1ccc(O)cc1"), **HEAVY)
    surface = heavy.surface_at(prep["vertex_density"])
    np.testing.assert_array_equal(surface.faces, heavy.surface.faces)
    points = preparation_s_points(surface)
    assert np.array_equal(points.positions, heavy.points)
    np.testing.assert_array_equal(points.nearest_atom, heavy.nearest_atom)


def test_aligning_across_the_option_is_refused():
    mol = embedded("CCO")
    with pytest.raises(ValueError, match="prepared with different options"):
        surfalign.align(surfalign.prepare(mol), surfalign.prepare(mol, **HEAVY))
    assert surfalign.align(surfalign.prepare(mol, **HEAVY), surfalign.prepare(mol, **HEAVY))


# ---- the command lines ----------------------------------------------------------------

@pytest.fixture(scope="module")
def sdfs(tmp_path_factory):
    d = tmp_path_factory.mktemp("heavy")
    return {"query": write_sdf(d / "query.sdf", [embedded("Cc1ccccc1O", "cresol")]),
            "library": write_sdf(d / "library.sdf", [
                embedded("Oc1ccccc1", "phenol"), embedded("CCO", "ethanol"),
                embedded("Nc1ccccc1C", "toluidine")])}


def test_cli_align_no_surface_hydrogens(sdfs, tmp_path):
    docs = {}
    for flag in ("--surface-hydrogens", "--no-surface-hydrogens"):
        out = tmp_path / f"{flag}.json"
        proc = run_surfalign("align", sdfs["query"], sdfs["library"], flag, "--json", out,
                             "--quiet")
        assert proc.returncode == 0, proc.stderr
        docs[flag] = json.loads(out.read_text())
    on, off = docs["--surface-hydrogens"], docs["--no-surface-hydrogens"]
    assert on["parameters"]["surface_hydrogens"] is True
    assert off["parameters"]["surface_hydrogens"] is False
    assert off["reference"]["n_points"] < on["reference"]["n_points"]
    assert [r["name"] for r in off["results"]] == ["phenol", "ethanol", "toluidine"]


def test_cli_prepare_and_screen_keep_the_library_s_choice(sdfs, tmp_path):
    surf = tmp_path / "heavy.surf"
    proc = run_surfalign("prepare", sdfs["library"], "-o", surf, "--no-surface-hydrogens",
                         "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    with surfalign.Library(str(surf)) as lib:
        assert "surface_hydrogens=false" in lib.fingerprint
        assert not lib.options["surface_hydrogens"]
    # screened with its own choice (not given), and with it given
    for given in ((), ("--no-surface-hydrogens",)):
        scores = tmp_path / f"scores{len(given)}.csv"
        proc = run_surfalign("screen", sdfs["query"], surf, "--scores", scores, *given,
                             "--threads", "1", "--quiet")
        assert proc.returncode == 0, proc.stderr
        assert len(scores.read_text().splitlines()) == 4
    # the other choice is refused, in one line, before any work
    proc = run_surfalign("screen", sdfs["query"], surf, "--scores", tmp_path / "x.csv",
                         "--surface-hydrogens", "--threads", "1")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "prepared with surface_hydrogens=False")
    # and a library prepared one way is not continued the other
    proc = run_surfalign("prepare", sdfs["library"], "-o", surf, "--threads", "1")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "surface_hydrogens")


def test_cli_multi_no_surface_hydrogens_prepares_every_molecule_heavy_only(sdfs, tmp_path):
    """`surfalign multi` takes the flag as align does (no test ran it): every molecule
    of the scheme is prepared without H surfaces."""
    out = tmp_path / "multi.json"
    proc = run_surfalign("multi", sdfs["library"], "--no-surface-hydrogens", "--json", out,
                         "-o", tmp_path / "aligned.sdf",
                         "--threads", "1", "--quiet")
    assert proc.returncode == 0, proc.stderr
    parameters = json.loads(out.read_text())["parameters"]
    assert parameters["surface_hydrogens"] is False
    assert parameters["preparation"]["surface_hydrogens"] is False


def similarities(scores):
    """{name: similarity} of a screen's scores CSV."""
    import csv
    with open(scores) as f:
        return {row["name"]: float(row["similarity"]) for row in csv.DictReader(f)}


def test_cli_screen_of_a_molecule_file_without_surface_hydrogens(sdfs, tmp_path):
    """The test only counted the CSV's lines, which a screen that ignored the flag gave
    too: the scores are those of the Python screen with surface_hydrogens=False, and
    not the default's."""
    got = {}
    for given in ((), ("--no-surface-hydrogens",)):
        scores = tmp_path / f"scores{len(given)}.csv"
        proc = run_surfalign("screen", sdfs["query"], sdfs["library"], "--scores", scores,
                             *given, "--threads", "1", "--quiet")
        assert proc.returncode == 0, proc.stderr
        got[given] = similarities(scores)
    heavy = got[("--no-surface-hydrogens",)]
    assert sorted(heavy) == ["ethanol", "phenol", "toluidine"]
    api = surfalign.screen(str(sdfs["query"]), str(sdfs["library"]), threads=1, **HEAVY)
    assert heavy == pytest.approx({h.name: h.similarity for h in api.hits}, abs=1e-6)
    assert heavy != pytest.approx(got[()], abs=1e-6)


def test_engine_no_surface_hydrogens_prepares_as_python_does(engine, tmp_path):
    from test_prepare import DESCRIPTOR_ARRAYS, write_pqr
    paths = [write_pqr(tmp_path / f"m{i}.pqr", embedded(s))
             for i, s in enumerate(("CC(=O)Nc1ccc(O)cc1", "OCCc1ccccc1"))]
    out, desc = tmp_path / "a.json", tmp_path / "descriptors.json"
    proc = run_engine(engine, "align", *paths, "--no-surface-hydrogens", "--json", out,
                      "--descriptors", desc)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(out.read_text())["parameters"]["surface_hydrogens"] is False
    native = json.loads(desc.read_text())
    for path, record in zip(paths, native):
        python = surfalign.prepare(surfalign.read_molecule(path), **HEAVY).descriptor()
        assert "surface_hydrogens=false" in record["fingerprint"]
        assert record["fingerprint"] == python.fingerprint
        for key in DESCRIPTOR_ARRAYS:
            a = np.asarray(getattr(python, key), dtype=np.float64)
            b = np.asarray(record[key], dtype=np.float64).reshape(a.shape)
            assert np.allclose(a, b, rtol=0, atol=1e-9), key
    proc = run_engine(engine, "align", *paths, "--surface-hydrogens",
                      "--no-surface-hydrogens")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "not both")
    assert "--[no-]surface-hydrogens" in run_engine(engine, "align", "--help").stdout


def test_cli_both_surface_hydrogens_flags_ran_with_the_last_where_the_engine_refuses(sdfs,
                                                                                    tmp_path):
    """`surfalign align --surface-hydrogens --no-surface-hydrogens` ran heavy-only (argparse
    keeps the last) where surfalign-engine refuses the two together; so did every
    --[no-]NAME matching flag. Both front ends refuse them, in one line, exit 2."""
    for flags in (("--surface-hydrogens", "--no-surface-hydrogens"),
                  ("--no-match-classes", "--match-classes")):
        proc = run_surfalign("align", sdfs["query"], sdfs["library"], *flags, "--json",
                             tmp_path / "a.json")
        assert proc.returncode == 2
        on = flags[0] if not flags[0].startswith("--no-") else flags[1]
        assert_one_line(proc.stderr, f"give {on} or --no-{on[2:]}, not both")
        assert not (tmp_path / "a.json").exists()
    # the same flag twice, or one of them, is not a contradiction
    proc = run_surfalign("align", sdfs["query"], sdfs["library"], "--no-surface-hydrogens",
                         "--no-surface-hydrogens", "--json", tmp_path / "b.json", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "b.json").read_text())["parameters"][
        "surface_hydrogens"] is False


# ---- the points commands and the surface stage (they lacked the option) ---------------

def test_ses_surface_lacked_surface_hydrogens():
    """ses_surface(mol, surface_hydrogens=False) is the heavy-atom surface prepare()
    meshes, nearest atoms by the molecule's indices, so its points (with the
    preparation's point options) are prepare()'s heavy-only points; bare coordinates
    have no elements to tell the hydrogens by, and say so."""
    prep = surfalign.prepare_defaults()
    molecule = surfalign.Molecule.from_rdkit(embedded("OCc1ccccc1N"))
    heavy = surfalign.prepare(molecule, **HEAVY)
    surface = surfalign.ses_surface(molecule, vertex_density=prep["vertex_density"], **HEAVY)
    np.testing.assert_array_equal(surface.faces, heavy.surface.faces)
    np.testing.assert_array_equal(surface.nearest_atom, heavy.prepared.mesh_nearest_atom)
    points = preparation_s_points(surface)
    assert np.array_equal(points.positions, heavy.points)
    np.testing.assert_array_equal(points.nearest_atom, heavy.nearest_atom)
    assert surfalign.ses_surface(molecule).area > surface.area
    with pytest.raises(TypeError, match="needs the atoms' elements"):
        surfalign.ses_surface(molecule.xyz, molecule.radii, **HEAVY)


def test_surface_atom_indices_took_elements_of_another_length():
    """The engine's surface_atom_indices, public since the points commands ask it, took
    one element for three atoms with the hydrogens on (every atom) and with them off
    said bonded_heavy_atoms' message: now both say its own, as prepare() says it."""
    xyz = np.array([[0.0, 0, 0], [0.96, 0, 0], [3.0, 0, 0]])
    for hydrogens in (True, False):
        with pytest.raises(ValueError, match=r"^surface_atom_indices: 1 elements for 3 "
                                             r"atoms \(one per atom, or none\)$"):
            _engine.surface_atom_indices(["O"], xyz, hydrogens)
    assert list(_engine.surface_atom_indices(["O", "H", "C"], xyz, False)) == [0, 2]
    assert list(_engine.surface_atom_indices([], xyz, False)) == [0, 1, 2]


def test_a_thiol_s_h_was_taken_for_a_stray_h_and_kept_in_the_heavy_atom_surface():
    """The bonded-H rule's 1.3 Å cutoff is shorter than an S-H bond (1.34 Å as RDKit
    embeds it), so a thiol's H was bonded to no heavy atom: it stayed in the heavy-atom
    surface with its own charge, and the element rule (PQR input) called it apolar,
    though it says H on S is polar. Cysteine-like ligands (glutathione, captopril) carry
    one."""
    mol = embedded("CC(S)C(=O)O")
    molecule = surfalign.Molecule.from_rdkit(mol)
    thiol_h = next(n.GetIdx() for a in mol.GetAtoms() if a.GetSymbol() == "S"
                   for n in a.GetNeighbors() if n.GetSymbol() == "H")
    heavy = surfalign.prepare(molecule, **HEAVY)
    assert thiol_h not in np.asarray(heavy.prepared.surface_atoms)
    assert not is_h(heavy, heavy.prepared.surface_atoms).any()
    atom_class, _ = _engine.element_chemistry(list(molecule.elements), molecule.xyz)
    assert atom_class[thiol_h] == POLAR_H


def test_cli_points_lacked_no_surface_hydrogens(sdfs, tmp_path):
    """`surfalign points --no-surface-hydrogens` places the points `surfalign align
    --no-surface-hydrogens` aligns by (prepare()'s, of the heavy atoms), with either
    start (--init metis too); the two flags together are one usage error."""
    (molecule,) = surfalign.read_molecules(str(sdfs["query"]))
    for init in ("farthest_point", "metis"):
        out = tmp_path / f"{init}.json"
        proc = run_surfalign("points", sdfs["query"], "--no-surface-hydrogens", "--init",
                             init, "--json", out, "--quiet")
        assert proc.returncode == 0, proc.stderr
        doc = json.loads(out.read_text())
        assert doc["parameters"]["surface_hydrogens"] is False
        (record,) = doc["molecules"]
        heavy = surfalign.prepare(molecule, init=init, **HEAVY)
        np.testing.assert_allclose(record["points"], heavy.points, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(record["atom_index"], heavy.nearest_atom)
        assert not is_h(heavy, record["atom_index"]).any()
    proc = run_surfalign("points", sdfs["query"], "--json", tmp_path / "all.json", "--quiet")
    assert proc.returncode == 0, proc.stderr
    everything = json.loads((tmp_path / "all.json").read_text())
    assert everything["parameters"]["surface_hydrogens"] is True
    assert everything["molecules"][0]["area"] > record["area"]
    proc = run_surfalign("points", sdfs["query"], "--surface-hydrogens",
                         "--no-surface-hydrogens", "--json", tmp_path / "both.json")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "not both")


def test_engine_points_lacked_no_surface_hydrogens(engine, tmp_path):
    """surfalign-engine points took no --no-surface-hydrogens though it prepares its
    points as align does: now it does, and gives the Python prepare()'s heavy-only
    points."""
    from test_prepare import write_pqr
    path = write_pqr(tmp_path / "m.pqr", embedded("OCCc1ccccc1"))
    out = tmp_path / "points.json"
    proc = run_engine(engine, "points", path, "--no-surface-hydrogens", "--json", out)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert doc["parameters"]["surface_hydrogens"] is False
    python = surfalign.prepare(surfalign.read_molecule(path), **HEAVY)
    (record,) = doc["molecules"]
    assert np.allclose(record["points"], python.points, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(record["atom_index"], python.nearest_atom)
    assert "--[no-]surface-hydrogens" in run_engine(engine, "points", "--help").stdout
    proc = run_engine(engine, "points", path, "--surface-hydrogens", "--no-surface-hydrogens")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "not both")


def test_cli_surface_lacked_no_surface_hydrogens(sdfs, tmp_path):
    """`surfalign surface` meshed every atom although ses_surface() and every command
    that prepares take --no-surface-hydrogens: its mesh of the heavy atoms is the one
    `align --no-surface-hydrogens` aligns on, and the JSON says which it is."""
    (molecule,) = surfalign.read_molecules(str(sdfs["query"]))
    docs = {}
    for flag in ("--surface-hydrogens", "--no-surface-hydrogens"):
        out = tmp_path / f"{flag}.json"
        proc = run_surfalign("surface", sdfs["query"], flag, "--json", out, "--quiet")
        assert proc.returncode == 0, proc.stderr
        docs[flag] = json.loads(out.read_text())
    heavy = surfalign.ses_surface(molecule, surface_hydrogens=False)
    assert docs["--no-surface-hydrogens"]["parameters"]["surface_hydrogens"] is False
    assert docs["--surface-hydrogens"]["parameters"]["surface_hydrogens"] is True
    (record,) = docs["--no-surface-hydrogens"]["molecules"]
    assert record["area"] == pytest.approx(heavy.area, rel=1e-12)
    assert record["area"] < docs["--surface-hydrogens"]["molecules"][0]["area"]
