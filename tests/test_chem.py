"""Reading molecules (surfalign.chem): each format on small fixtures named for what they
catch, per-record errors that never stop the other records, names, radii, hydrogens."""

import textwrap

import numpy as np
import pytest
from rdkit import Chem
from rdkit.Chem import AllChem

import surfalign
from conftest import DATA, assert_one_line, run_engine, run_surfalign, shared_path
from surfalign import InputError, Molecule, RecordError, read_molecule, read_molecules
from surfalign.radii import VDW_RADII


def records(name, **options):
    return list(read_molecules(DATA / name, **options))


def only_error(name, **options):
    result = records(name, **options)
    assert len(result) == 1 and isinstance(result[0], RecordError), result
    return result[0]


def test_bondi_radii_of_the_issue():
    bondi = {"H": 1.20, "C": 1.70, "N": 1.55, "O": 1.52, "S": 1.80, "F": 1.47, "Cl": 1.75,
             "Br": 1.85, "P": 1.80, "I": 1.98}
    for element, radius in bondi.items():
        assert VDW_RADII[element] == radius
    assert VDW_RADII["B"] == 1.92 and VDW_RADII["Se"] == 1.90   # Mantina 2009, Bondi 1964
    assert "Fe" not in VDW_RADII        # no agreed van der Waals radius: an error, not a guess


# SDF -----------------------------------------------------------------------------------

def test_sdf_record_rdkit_cannot_sanitise_is_skipped_and_named():
    first, middle, last = records("middle_record_bad_valence.sdf")
    assert isinstance(first, Molecule) and first.name == "ethanol" and first.index == 0
    assert isinstance(middle, RecordError)
    assert middle.index == 1 and middle.name == "pentavalent_nitrogen"
    assert "sanitise" in middle.message and "valence" in middle.message
    assert str(middle).startswith(f"{DATA / 'middle_record_bad_valence.sdf'} record 2 "
                                  "(pentavalent_nitrogen): ")
    assert isinstance(last, Molecule) and last.name == "phenol" and last.index == 2


def test_sdf_record_that_quoted_surfalign_s_note_in_another_field_was_read_unsanitised(
        tmp_path):
    """The note surfalign writes of a record it read unsanitised was looked for anywhere
    in the record: a user's record that could not be sanitised and quoted the note in a
    comment field was read as if surfalign had written it. Only its surfalign_note field
    counts."""
    from surfalign.chem import UNSANITISED_NOTE
    block = (DATA / "middle_record_bad_valence.sdf").read_text().split("$$$$\n")[1]
    assert "pentavalent_nitrogen" in block
    quoted = tmp_path / "quoted.sdf"
    quoted.write_text(block.rstrip("\n") + f"\n>  <comment>\n{UNSANITISED_NOTE}\n\n$$$$\n")
    (record,) = records(quoted)
    assert isinstance(record, RecordError) and "sanitise" in record.message
    noted = tmp_path / "noted.sdf"
    noted.write_text(block.rstrip("\n") +
                     f"\n>  <surfalign_note>  (1) \n{UNSANITISED_NOTE}\n\n$$$$\n")
    (record,) = records(noted)
    assert isinstance(record, Molecule) and "could not sanitise" in record.warnings[0]


def test_sdf_keeps_hydrogens_of_the_file_and_gives_bondi_radii():
    mol = records("middle_record_bad_valence.sdf")[0]
    assert mol.n_atoms == 9 and mol.hydrogens_added == 0
    assert mol.elements == ("C", "C", "O", "H", "H", "H", "H", "H", "H")
    assert mol.radii.tolist() == [1.70, 1.70, 1.52] + [1.20] * 6
    assert mol.xyz.dtype == np.float64 and mol.xyz.shape == (9, 3)
    assert mol.xyz.flags["C_CONTIGUOUS"] and mol.radii.flags["C_CONTIGUOUS"]
    assert mol.mol is not None and mol.mol.GetNumAtoms() == 9
    # the coordinates are the file's, unchanged
    ref = Chem.MolFromMolFile(str(DATA / "middle_record_bad_valence.sdf"), removeHs=False)
    assert np.allclose(mol.xyz, ref.GetConformer().GetPositions())


def test_missing_hydrogens_are_added_with_coordinates():
    (mol,) = records("ethanol_no_hydrogens.sdf")
    assert mol.n_atoms == 9 and mol.hydrogens_added == 6
    h = mol.xyz[[i for i, e in enumerate(mol.elements) if e == "H"]]
    heavy = mol.xyz[[i for i, e in enumerate(mol.elements) if e != "H"]]
    d = np.linalg.norm(h[:, None] - heavy[None], axis=-1).min(axis=1)
    assert np.all((d > 0.9) & (d < 1.2))           # bonded, real 3D positions
    (kept,) = records("ethanol_no_hydrogens.sdf", add_hs=False)
    assert kept.n_atoms == 3 and kept.hydrogens_added == 0


def test_untitled_records_are_named_after_the_file_from_1():
    names = [(r.name, r.index) for r in records("untitled_records.sdf")]
    assert names == [("untitled_records_1", 0), ("untitled_records_2", 1)]


def test_bug_untitled_mol_file_was_named_after_the_file_with_1(tmp_path):
    # a .mol file holds one molecule: x0091_B.mol is x0091_B (as the engine names a
    # PQR), while the untitled records of an SDF stay numbered
    block = (DATA / "middle_record_bad_valence.sdf").read_text().split("$$$$")[0]
    path = tmp_path / "x0091_B.mol"
    path.write_text("\n" + block.split("\n", 1)[1])
    (mol,) = read_molecules(path)
    assert mol.name == "x0091_B"


def test_2d_drawing_is_refused_with_a_hint_and_embedded_on_request():
    error = only_error("flat_2d.sdf")
    assert error.index == 0 and error.name == "aspirin_2d_drawing"
    assert "2D" in error.message and "use embed=True" in error.message
    (mol,) = records("flat_2d.sdf", embed=True)
    assert mol.embedded and mol.n_atoms == 21 and mol.hydrogens_added == 8
    assert np.ptp(mol.xyz[:, 2]) > 0.5
    (again,) = records("flat_2d.sdf", embed=True)
    assert np.array_equal(mol.xyz, again.xyz)      # fixed seed: the same conformer


WATER_3D_IN_PLANE = """water
     RDKit          3D

  3  2  0  0  0  0  0  0  0  0999 V2000
   -0.0008    0.3668    0.0000 O   0  0  0  0  0  0  0  0  0  0  0  0
   -0.8119   -0.1837    0.0000 H   0  0  0  0  0  0  0  0  0  0  0  0
    0.8127   -0.1831    0.0000 H   0  0  0  0  0  0  0  0  0  0  0  0
  1  2  1  0
  1  3  1  0
M  END
$$$$
"""


def test_bug_3d_record_lying_in_the_plane_z_0_was_refused_as_a_2d_drawing(tmp_path):
    # RDKit writes every molecule of 2-3 atoms (water, HCN, an ion pair) with z = 0;
    # the header says 3D, so it is read, and a 2D header (or none) is still refused
    path = tmp_path / "water.sdf"
    path.write_text(WATER_3D_IN_PLANE)
    (water,) = read_molecules(path)
    assert isinstance(water, Molecule) and water.n_atoms == 3 and not water.embedded
    assert Molecule.from_rdkit(Chem.MolFromMolBlock(WATER_3D_IN_PLANE, removeHs=False))
    for header in ("     RDKit          2D", "     RDKit"):
        path.write_text(WATER_3D_IN_PLANE.replace("     RDKit          3D", header))
        (error,) = read_molecules(path)
        assert isinstance(error, RecordError) and "2D" in error.message


def test_bug_molfiles_concatenated_without_dollars_lost_every_record_but_the_first(
        tmp_path):
    # `cat a.mol b.mol > pair.sdf`: RDKit read the first molfile and dropped the others
    # without a word; each is now a record, with a note on the one that had no $$$$
    from rdkit.Chem import AllChem
    blocks = []
    for smiles in ("CCO", "CCN", "CCC"):
        mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
        AllChem.EmbedMolecule(mol, randomSeed=1)
        blocks.append(Chem.MolToMolBlock(mol))
    path = tmp_path / "pair.sdf"
    path.write_text(blocks[0] + blocks[1] + "> <note>\nvalue\n\n$$$$\n" + blocks[2])
    result = list(read_molecules(path))
    assert all(isinstance(r, Molecule) for r in result), result
    assert [(r.index, r.n_atoms) for r in result] == [(0, 9), (1, 10), (2, 11)]
    assert [bool(r.warnings) for r in result] == [False, True, False]
    assert "$$$$" in result[1].warnings[0]


def _sd_block(smiles, name, seed=1):
    """One SD record (with its $$$$) of a molecule embedded from SMILES."""
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    AllChem.EmbedMolecule(mol, randomSeed=seed)
    mol.SetProp("_Name", name)
    return Chem.MolToMolBlock(mol) + "$$$$\n"


def test_an_empty_sdf_record_shifted_the_indices_of_the_records_after_it(tmp_path):
    """`$$$$` right after `$$$$` (a record a writer left empty) was passed over without a
    word, and every record after it was reported one lower than RDKit's SDMolSupplier
    (suppl[i], len) and a count of $$$$ lines number it, which count the empty record.
    It is now that record's error; a blank line after the last $$$$ is no record, to
    RDKit neither; count_records counts what is read."""
    from surfalign.chem import count_records
    a, b, c = (_sd_block(s, n) for s, n in (("CCO", "a"), ("CCN", "b"), ("CCC", "c")))
    path = tmp_path / "gap.sdf"
    path.write_text(a + "$$$$\n" + b + "\n$$$$\n" + c + "\n")
    result = list(read_molecules(path))
    supplier = Chem.SDMolSupplier(str(path), removeHs=False)
    assert len(result) == len(supplier) == count_records(path) == 5
    for record, k in zip(result, range(len(supplier))):
        mol = supplier[k]
        assert record.index == k
        if mol is None:
            assert isinstance(record, RecordError) and record.name is None
            assert str(record) == f"{path} record {k + 1}: an empty record: no molfile " \
                                  "before its $$$$ line"
        else:
            assert isinstance(record, Molecule) and record.name == mol.GetProp("_Name")
    assert [r.index for r in result if isinstance(r, RecordError)] == [1, 3]
    # a file that starts with one, and one of $$$$ lines alone (no SDF at all)
    first = tmp_path / "first.sdf"
    first.write_text("$$$$\n" + a)
    assert [(r.index, type(r).__name__) for r in read_molecules(first)] == \
        [(0, "RecordError"), (1, "Molecule")]
    assert count_records(first) == 2
    only = tmp_path / "only.sdf"
    only.write_text("$$$$\n$$$$\n")
    (error,) = read_molecules(only)
    assert error.index is None and "not an SDF/MOL file" in error.message


def test_nan_coordinates_are_named():
    error = only_error("nan_coords.sdf")
    assert error.name == "ethanol_nan" and "NaN or infinite coordinates" in error.message


def test_record_without_atoms():
    assert only_error("no_atoms.sdf").message == "no atoms"


def test_one_atom_molecule_is_valid():
    (mol,) = records("one_atom_chloride.sdf")
    assert mol.n_atoms == 1 and mol.elements == ("Cl",) and mol.radii.tolist() == [1.75]
    (sphere,) = records("one_atom.xyzr")
    assert sphere.n_atoms == 1 and sphere.radii.tolist() == [1.70]


@pytest.mark.parametrize("name, fragment", [
    ("empty.sdf", "empty file"),
    ("not_a_molecule.sdf", "not an SDF/MOL file"),
    ("unknown_extension.xyz", "unknown file type '.xyz'"),
])
def test_file_level_errors(name, fragment):
    error = only_error(name)
    assert error.index is None and fragment in error.message
    assert str(error) == f"{DATA / name}: {error.message}"


def test_bug_a_directory_given_as_input_was_an_unknown_file_type(tmp_path):
    (tmp_path / "ligands.sdf").mkdir()
    for directory in (tmp_path, tmp_path / "ligands.sdf"):
        (error,) = read_molecules(directory)
        assert isinstance(error, RecordError) and "a directory" in error.message


def test_bug_records_before_the_break_of_a_truncated_gz_were_lost(tmp_path):
    # a .gz cut short (a download or copy that stopped) lost every record of its first
    # 64 kB, or all of a smaller file, although they decompress: the first read of the
    # file, or the next one, failed before its lines were given
    import gzip
    rng = np.random.default_rng(1)       # names that do not compress away: many blocks
    smiles = "".join(f"CO m{k}_" + rng.bytes(60).hex() + "\n" for k in range(300)).encode()
    packed = gzip.compress(smiles)
    assert len(smiles) < 1 << 16        # all of it within the first read of old
    path = tmp_path / "cut.smi.gz"
    path.write_bytes(packed[:len(packed) * 2 // 3])
    result = list(read_molecules(path, add_hs=False))
    *records, last = result
    assert isinstance(last, RecordError) and last.index is None
    assert "cannot read the rest of the file" in last.message
    assert len(records) > 50
    assert [r.name.split("_")[0] for r in records] == [f"m{k}" for k in range(len(records))]


def test_a_truncated_gz_did_not_say_after_which_record_reading_stopped(tmp_path):
    """A .gz cut short gave its records up to the break and "cannot read the rest of
    the file", without saying where the rest begins; it now names the last record read,
    numbered as every message numbers records."""
    import gzip
    blocks = [_sd_block(s, "", seed=1) for s in ("CCO", "c1ccccc1O", "CC(=O)N")]
    text = "".join(f"mol{k + 1}" + blocks[k % 3] for k in range(300))
    packed = gzip.compress(text.encode())
    path = tmp_path / "cut.sdf.gz"
    path.write_bytes(packed[:len(packed) // 2])
    *records, last = read_molecules(path, add_hs=False)
    assert len(records) > 10 and all(isinstance(r, Molecule) for r in records), records
    assert [r.index for r in records] == list(range(len(records)))
    n = len(records)
    assert isinstance(last, RecordError) and last.index is None
    assert last.message.startswith(f"cannot read the rest of the file after record {n} "
                                   f"(mol{n}): not a valid gzip file"), last.message
    # nothing of it read whole: said so, not after a record
    small = tmp_path / "small.pdb.gz"
    rows = "".join(f"HETATM{k + 1:5d}  C   LIG A   1    {k % 97:8.3f}{k % 89:8.3f}"
                   f"{k % 83:8.3f}  1.00  0.00           C\n" for k in range(3000))
    packed = gzip.compress(rows.encode())
    small.write_bytes(packed[:len(packed) // 2])
    (error,) = read_molecules(small)
    assert error.message.startswith("cannot read the rest of the file before any record "
                                    "was read: "), error.message


def test_a_truncated_gz_lost_the_whole_records_of_the_read_that_failed(tmp_path):
    """A .gz cut short lost every record its last read had decompressed: read() gathers
    several of gzip's reads into one and gives nothing when one fails, so record 28 of
    a cut actives.mol2.gz was dropped though whole, and a small cut .smi.gz (all of it
    one read) was "cannot read the file" with nothing kept. Every line gzip can still
    decompress is read: as many records as the decompressed text holds whole."""
    import gzip
    import zlib
    text = "".join(f"{'C' * (1 + k % 5)}O mol{k + 1}\n" for k in range(300))
    packed = gzip.compress(text.encode())
    for name, cut in (("big.smi.gz", len(packed) * 2 // 3), ("small.smi.gz", 150)):
        path = tmp_path / name
        path.write_bytes(packed[:cut])
        readable = zlib.decompressobj(16 + zlib.MAX_WBITS).decompress(packed[:cut])
        whole = readable[:readable.rfind(b"\n") + 1].count(b"\n")
        records = list(read_molecules(path))
        assert len(records) >= whole + 1 and isinstance(records[-1], RecordError)
        assert records[whole - 1].name == f"mol{whole}", (name, whole)
        assert "cannot read the rest of the file after record" in records[-1].message


def test_missing_file():
    (error,) = read_molecules(DATA / "no_such_file.sdf")
    assert error.index is None and "cannot read the file" in error.message


def test_read_molecule_raises_input_error():
    with pytest.raises(InputError, match="2D coordinates"):
        read_molecule(DATA / "flat_2d.sdf")
    assert read_molecule(DATA / "one_atom_chloride.sdf").name == "chloride"


# MOL2 ----------------------------------------------------------------------------------

def test_mol2_multi_record_with_partial_charges():
    ethanol, phenol = records("two_records.mol2")
    assert (ethanol.name, ethanol.index, ethanol.n_atoms) == ("ethanol", 0, 9)
    assert (phenol.name, phenol.index, phenol.n_atoms) == ("phenol", 1, 13)
    assert ethanol.charges is not None and ethanol.charges[2] == pytest.approx(-0.3967)


def test_mol2_that_rdkit_cannot_sanitise_is_read_as_it_is_with_a_warning():
    (mol,) = records("cyclopentadienyl_unkekulizable.mol2")
    assert mol.n_atoms == 10 and mol.hydrogens_added == 0
    assert mol.warnings and "sanitise" in mol.warnings[0]
    assert mol.charges is None                      # NO_CHARGES


# PDB, PQR, XYZR ------------------------------------------------------------------------

def test_pdb_title_from_compnd_and_hydrogens_kept():
    (mol,) = records("ethanol.pdb")
    assert mol.name == "ethanol" and mol.n_atoms == 9 and mol.hydrogens_added == 0


def test_element_without_radius_is_named():
    error = only_error("unknown_element_iron.pdb")
    assert error.name == "iron diaqua"
    assert "no van der Waals radius for element Fe" in error.message


def test_pqr_radii_and_charges_come_from_the_file():
    (water,) = records("water_charges_radii.pqr")
    assert water.name == "water_charges_radii"       # one record: the file's name
    assert water.elements == ("O", "H", "H")
    assert water.radii.tolist() == [1.7682, 0.2245, 0.2245]
    assert water.charges.tolist() == [-0.834, 0.417, 0.417]
    assert water.mol is None


def test_pqr_models_and_coordinates_that_run_together():
    first, second = records("two_models_fused_columns.pqr")
    assert (first.name, second.name) == ("two_models_fused_columns_1",
                                         "two_models_fused_columns_2")
    assert first.elements == ("C", "Cl") and first.charges.tolist() == [0.0, -0.1]
    assert second.xyz.tolist() == [[-100.0, -100.0, 0.0], [-101.75, -100.0, 0.0]]


def test_pqr_numeric_chain_id_without_charge_was_read_with_residue_number_as_x(tmp_path,
                                                                            engine):
    """A chain ID that is a digit and no charge give the ten fields of a record without a
    chain: the Python reader took the residue number (5) for x, z for the charge, and
    read the molecule; surfalign-engine, which checks the fields against the PDB columns
    31-54, refused it. Both now read a PQR line by the engine's one rule."""
    path = tmp_path / "numeric_chain_no_charge.pqr"
    path.write_text("REMARK chain 1, the charge left out\n"
                    "ATOM      1  C1  LIG 1   5       1.000   2.000   3.000  1.7000\n"
                    "ATOM      2  O1  LIG 1   5       2.400   2.000   3.000  1.5200\n")
    (error,) = read_molecules(path)
    assert isinstance(error, RecordError) and error.index == 0
    assert error.message.startswith("line 2: expected x y z charge radius")
    assert "x y z = 5 1 2 but the PDB columns 31-54 hold 1 2 3" in error.message
    native = run_engine(engine, "surface", path, "--json", tmp_path / "native.json")
    assert native.returncode == 2
    assert_one_line(native.stderr, f"{path}:2: {error.message[len('line 2: '):]}")
    # the command line: one line naming file and line (then that nothing was written)
    proc = run_surfalign("surface", path, "--json", tmp_path / "python.json")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    said, closing = proc.stderr.strip().splitlines()
    assert said == f"surfalign: {path} record 1 (numeric_chain_no_charge): {error.message}"
    assert closing.endswith("nothing written")


def test_pqr_error_in_a_later_model_named_a_line_of_its_model_not_of_the_file(tmp_path):
    """A bad record's line was counted in its model's text (the header lines, without
    MODEL), so "line 2" for the sixth line of the file."""
    path = tmp_path / "second_model_bad.pqr"
    path.write_text("REMARK two models\nMODEL        1\n"
                    "ATOM      1  C1  LIG A   1       0.000   0.000   0.000  0.0000 1.7000\n"
                    "ENDMDL\nMODEL        2\n"
                    "ATOM      1  C1  LIG A   1       0.000   0.000   0.000  1.7000\n"
                    "ENDMDL\n")
    first, second = read_molecules(path)
    assert isinstance(first, Molecule) and first.n_atoms == 1
    assert isinstance(second, RecordError) and second.index == 1
    assert second.message.startswith("line 6: expected x y z charge radius")


def test_a_pqr_lost_its_header_name_to_a_generator_read_twice(tmp_path):
    """The PQR reader gave the model's lines to the title rule as a generator, which its
    COMPND pass used up: the HEADER fallback saw nothing and the molecule was named
    after the file, unlike the same lines read as PDB."""
    text = ("HEADER    LIGAND FROM DOCKING\n"
            "ATOM      1  C1  LIG A   1       0.000   0.000   0.000  0.0000 1.7000\n"
            "ATOM      2  O1  LIG A   1       1.400   0.000   0.000 -0.4000 1.5200\n")
    path = tmp_path / "hdr.pqr"
    path.write_text(text)
    (pqr,) = read_molecules(path)
    assert pqr.name == "LIGAND FROM DOCKING"


@pytest.mark.parametrize("mark", ["\x0c", "\x85", "\u2028"])
def test_an_sdf_or_mol2_title_with_a_form_feed_was_cut_into_two_lines(tmp_path, mark):
    """The SDF and MOL2 readers split a record's text with str.splitlines, which also
    ends a line at a form feed, \\x85 or \\u2028: a title holding one became two lines,
    and the record failed ("Counts line too short") though RDKit reads it."""
    mol = Chem.AddHs(Chem.MolFromSmiles("CCO"))
    AllChem.EmbedMolecule(mol, randomSeed=7)
    title = f"eth{mark}anol"
    mol.SetProp("_Name", title)
    sdf = tmp_path / "title.sdf"
    sdf.write_text(Chem.MolToMolBlock(mol) + "$$$$\n", encoding="utf-8")
    mol2 = tmp_path / "title.mol2"
    mol2.write_text("@<TRIPOS>MOLECULE\n" + title + "\n 9 8 0 0 0\nSMALL\nNO_CHARGES\n\n"
                    "@<TRIPOS>ATOM\n" + "".join(
                        f"{k + 1:>7} {a.GetSymbol()}{k + 1:<4} {x:>10.4f} {y:>10.4f} {z:>10.4f} "
                        f"{a.GetSymbol() if a.GetSymbol() == 'H' else a.GetSymbol() + '.3':<5}"
                        "    1 LIG  0.0000\n"
                        for k, (a, (x, y, z)) in enumerate(
                            zip(mol.GetAtoms(), mol.GetConformer().GetPositions())))
                    + "@<TRIPOS>BOND\n" + "".join(
                        f"{k + 1:>6} {b.GetBeginAtomIdx() + 1:>5} {b.GetEndAtomIdx() + 1:>5} 1\n"
                        for k, b in enumerate(mol.GetBonds())), encoding="utf-8")
    for path in (sdf, mol2):
        (record,) = read_molecules(path)
        assert isinstance(record, Molecule), record
        assert record.name == title and record.n_atoms == 9


def test_xyzr_radius_1_7_with_an_underscore_was_read_as_17(tmp_path):
    """Python's float() takes "1_7" for 17 (digit grouping); surfalign-engine refused the
    line. XYZR lines too are read by the engine's one rule now."""
    path = tmp_path / "underscore.xyzr"
    path.write_text("0 0 0 1.7\n1.5 0 0 1_7\n")
    (error,) = read_molecules(path)
    assert isinstance(error, RecordError)
    assert error.message == "line 2: expected 4 numbers (x y z radius), found '1.5 0 0 1_7'"


def test_overlapping_atoms_are_refused():
    error = only_error("overlapping_atoms.xyzr")
    assert "atoms 1 and 2 are on top of each other" in error.message
    assert "0.050 Å" in error.message


def test_xyzr_lines_that_are_not_numbers(tmp_path):
    path = tmp_path / "bad.xyzr"
    path.write_text("0 0 0 1.7\n1.5 0 0\n")
    (error,) = read_molecules(path)
    assert error.index == 0
    assert "line 2: expected 4 numbers (x y z radius), found 3 fields" in error.message


# SMILES --------------------------------------------------------------------------------

def test_smiles_file_embedded_with_fixed_seed():
    ethanol, bad, phenol = records("three_smiles_one_bad.smi")
    assert ethanol.name == "ethanol" and ethanol.embedded and ethanol.n_atoms == 9
    assert isinstance(bad, RecordError) and bad.index == 1 and bad.name == "unclosed_ring"
    assert phenol.name == "phenol" and phenol.index == 2 and phenol.n_atoms == 13
    again = records("three_smiles_one_bad.smi")[2]
    assert np.array_equal(phenol.xyz, again.xyz)
    heavy_only = records("three_smiles_one_bad.smi", add_hs=False)[2]
    assert heavy_only.n_atoms == 7 and heavy_only.elements.count("H") == 0


# RDKit Mol and shared data -------------------------------------------------------------

def test_molecule_from_rdkit_mol():
    mol = Chem.MolFromSmiles("CCN")
    with pytest.raises(InputError, match="no coordinates"):
        Molecule.from_rdkit(mol, "ethylamine")
    m = Molecule.from_rdkit(mol, "ethylamine", embed=True)
    assert m.n_atoms == 10 and m.name == "ethylamine"


def test_every_ses_reference_sdf_and_pqr_agree():
    folder = shared_path("ses_reference", "molecules")
    for sdf in sorted(folder.glob("*.sdf")):
        (from_sdf,) = read_molecules(sdf)
        (from_pqr,) = read_molecules(sdf.with_suffix(".pqr"))
        assert from_sdf.name == from_pqr.name == sdf.stem
        assert from_sdf.hydrogens_added == 0
        assert np.allclose(from_sdf.xyz, from_pqr.xyz, atol=1e-3)
        assert np.allclose(from_sdf.radii, from_pqr.radii)       # both Bondi


def test_ccdc_ligands_all_read():
    folder = shared_path("ccdc_protein_ligand_complexes_2025_ligands", "ligands")
    files = sorted(folder.glob("*.mol2"))
    results = [r for f in files for r in read_molecules(f)]
    assert len(results) == len(files) == 486
    assert all(isinstance(r, Molecule) for r in results)
    unsanitised = [r for r in results if r.warnings]
    assert len(unsanitised) == 10                    # as the data set's README says


def test_smiles_of_a_salt_was_embedded_with_its_ion_inside_the_anion(tmp_path):
    """ETKDG embeds each fragment of a SMILES with '.' on its own about the origin:
    sodium acetate got its Na+ 0.7 Å from an acetate atom (a surface of no molecule),
    two benzenes were refused as "atoms on top of each other". A record of several
    fragments to embed keeps its largest (the first of equals), with a warning naming
    what was left out; one fragment is embedded as before."""
    from surfalign.conformers import generate_conformers
    smi = tmp_path / "salts.smi"
    smi.write_text("CC(=O)[O-].[Na+] sodium_acetate\nc1ccccc1.c1ccccc1 two_benzenes\n"
                   "Cl.OC(=O)c1ccccc1 benzoic_acid_hcl\nCC(=O)[O-] acetate\n")
    salt, pair, hcl, alone = read_molecules(str(smi))
    for record, heavy, left_out in ((salt, 4, "[Na+]"), (pair, 6, "c1ccccc1"),
                                    (hcl, 9, "Cl")):
        assert isinstance(record, Molecule) and record.embedded, record
        assert sum(e != "H" for e in record.elements) == heavy
        assert record.warnings == (f"kept the largest of 2 fragments ({heavy} heavy "
                                   f"atoms); left out: {left_out}",)
        assert len(Chem.GetMolFrags(record.mol)) == 1
    assert "Na" not in salt.elements
    assert isinstance(alone, Molecule) and alone.embedded and alone.warnings == ()
    # a 3D record of a salt is read as the file places it; its generated conformers
    # are its largest fragment's, as a SMILES record's (test_a_3d_salt_with_conformers_...)
    mol = Chem.AddHs(Chem.MolFromSmiles("CC(=O)[O-].[Na+]"))
    conf = Chem.Conformer(mol.GetNumAtoms())
    for i in range(mol.GetNumAtoms()):
        conf.SetAtomPosition(i, (1.5 * i, 0.3 * (i % 2), 0.2 * (i % 3)))
    mol.AddConformer(conf, assignId=True)
    molecule = Molecule.from_rdkit(mol, "sodium_acetate_3d")
    assert "Na" in molecule.elements
    (conformer,) = generate_conformers(molecule, 3)
    assert "Na" not in conformer.elements and conformer.embedded
    assert conformer.warnings == ("kept the largest of 2 fragments (4 heavy atoms); "
                                  "left out: [Na+]",)


def test_an_rdkit_mol_without_coordinates_was_told_to_use_the_cli_s_embed_option():
    with pytest.raises(InputError, match=r"no coordinates: use Molecule.from_rdkit\(mol, "
                                         r"embed=True\) or AllChem.EmbedMolecule"):
        surfalign.prepare(Chem.MolFromSmiles("CCO"))
    assert Molecule.from_rdkit(Chem.MolFromSmiles("CCO"), embed=True).n_atoms == 9


def test_comparing_two_molecules_raised_the_truth_value_of_an_array_is_ambiguous():
    """The dataclasses holding arrays compared them with ==, so `a == b`, `b in [a]`
    raised numpy's ValueError, and they were unhashable; they compare (and hash) as
    objects."""
    from rdkit.Chem import AllChem
    mol = Chem.AddHs(Chem.MolFromSmiles("CCO"))
    AllChem.EmbedMolecule(mol, randomSeed=5)
    a, b = Molecule.from_rdkit(mol), Molecule.from_rdkit(mol)
    assert a == a and a != b and b not in [a] and len({a, b}) == 2
    prepared = surfalign.prepare(a)
    (pose,) = surfalign.align(prepared, b)
    assert prepared != surfalign.prepare(b) and {pose: 1}[pose] == 1
    assert prepared.surface != surfalign.ses_surface(a)


def _drawing_of_ethanol(tmp_path):
    """ethanol as a 2D drawing (a molfile with the 2D flag, all z = 0), from its SMILES."""
    from rdkit.Chem import AllChem
    mol = Chem.MolFromSmiles("CCO")
    AllChem.Compute2DCoords(mol)
    mol.SetProp("_Name", "ethanol_drawing")
    path = tmp_path / "ethanol_drawing.sdf"
    path.write_text(Chem.MolToMolBlock(mol) + "$$$$\n")
    return mol, path


def test_python_read_of_a_2d_record_advised_the_cli_s_embed_option(tmp_path):
    """read_molecules, Molecule.from_rdkit and prepare told a Python caller to "use
    --embed", an option of the command line; from Python the advice is the keyword
    (embed=True, max_atoms=...), while `surfalign` keeps its options' names."""
    mol, path = _drawing_of_ethanol(tmp_path)
    (error,) = read_molecules(path)
    assert "2D coordinates (all z = 0): use embed=True" in error.message, error.message
    assert "--" not in error.message
    (big,) = read_molecules(path, embed=True, max_atoms=3)
    assert "more than max_atoms=3" in big.message and "raise max_atoms" in big.message
    assert "--" not in big.message
    for call in (Molecule.from_rdkit, surfalign.prepare):
        with pytest.raises(InputError, match=r"use Molecule.from_rdkit\(mol, embed=True\)") \
                as caught:
            call(mol)
        assert "--" not in str(caught.value)
    proc = run_surfalign("surface", path, "--json", tmp_path / "out.json")
    assert "2D coordinates (all z = 0): use --embed to build" in proc.stderr, proc.stderr
    proc = run_surfalign("surface", path, "--embed", "--max-atoms", "3", "--json",
                         tmp_path / "out2.json")
    assert "more than --max-atoms 3" in proc.stderr and "raise --max-atoms" in proc.stderr


def _embedded_block(smiles: str, name: str) -> str:
    from rdkit.Chem import AllChem
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    AllChem.EmbedMolecule(mol, randomSeed=1)
    mol.SetProp("_Name", name)
    return Chem.MolToMolBlock(mol)


def test_last_sd_value_without_a_line_end_or_blank_line_gained_the_dollar_terminator(
        tmp_path):
    # The reader splits at $$$$ and gives RDKit each block with "$$$$\n" after it: a
    # file whose last line has no line end read its value as '7$$$$', a writer that
    # leaves out the blank line before $$$$ as '7\n$$$$', and the poses carried it on.
    block = _embedded_block("CCO", "ethanol")
    no_line_end = tmp_path / "no_line_end.sdf"
    no_line_end.write_text(block + "> <id>\n7")
    no_blank = tmp_path / "no_blank_line.sdf"
    no_blank.write_text((block + "> <id>\n7\n$$$$\n") * 2)
    for path, n in ((no_line_end, 1), (no_blank, 2)):
        result = list(read_molecules(path))
        assert [r.mol.GetProp("id") for r in result] == ["7"] * n, (path, result)
    out = tmp_path / "posed.sdf"
    proc = run_surfalign("align", no_line_end, no_line_end, "-o", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    (posed,) = Chem.SDMolSupplier(str(out))
    assert posed.GetProp("id") == "7"


def test_sdf_record_cut_short_or_of_an_unknown_element_said_post_condition_violation(
        tmp_path):
    # RDKit logs an invariant in a frame of a dozen lines (its kind, the source line,
    # a stack trace) around its one line of reason; the frame's first line was taken
    # for the reason, and a cut record's last atom line was read with the $$$$ on it.
    block = _embedded_block("CCO", "ethanol")
    lines = block.splitlines(keepends=True)
    cut = tmp_path / "cut_in_the_atoms.sdf"
    cut.write_text(block + "$$$$\n" + "".join(lines[:5]) + lines[5][:12])
    first, error = read_molecules(cut)
    assert isinstance(first, Molecule)
    assert error.index == 1 and "Atom line too short" in error.message, error
    assert "$$$$" not in error.message and "Violation" not in error.message
    unknown = tmp_path / "unknown_element.sdf"
    unknown.write_text(block.replace(" O   ", " Zz  ", 1) + "$$$$\n")
    (error,) = read_molecules(unknown)
    assert "Element 'Zz' not found" in error.message, error
    proc = run_surfalign("points", unknown, "--json", tmp_path / "out.json")
    assert "Element 'Zz' not found" in proc.stderr and "Violation" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 2, proc.stderr   # the record, nothing written


def test_pdb_ligand_without_hydrogens_or_bond_orders_was_given_the_hydrogens_of_a_saturated_molecule(
        tmp_path):
    # A HETATM ligand without hydrogens or CONECT records (as cut from a crystal
    # structure) reads with every bond single: paracetamol as a cyclohexane with C-OH,
    # to which 17 hydrogens were added where it has 9, in and around the ring.
    from rdkit.Chem import AllChem
    mol = Chem.AddHs(Chem.MolFromSmiles("CC(=O)Nc1ccc(O)cc1"))
    AllChem.EmbedMolecule(mol, randomSeed=1)
    mol.SetProp("_Name", "paracetamol")
    heavy = Chem.RemoveHs(mol)
    with_conect = Chem.MolToPDBBlock(heavy)      # RDKit repeats a multiple bond's CONECT
    no_conect = "".join(line + "\n" for line in with_conect.splitlines()
                        if not line.startswith("CONECT"))
    bare = tmp_path / "paracetamol_no_conect.pdb"
    bare.write_text(no_conect)
    (read,) = read_molecules(bare)
    assert read.n_atoms == 11 and read.hydrogens_added == 0
    assert read.warnings and "no bond orders" in read.warnings[0], read.warnings
    (kept,) = read_molecules(bare, add_hs=False)     # the bonds are unsure either way
    assert kept.n_atoms == 11 and kept.warnings == read.warnings
    ordered = tmp_path / "paracetamol_conect.pdb"
    ordered.write_text(with_conect)
    (read,) = read_molecules(ordered)
    assert read.n_atoms == 20 and read.hydrogens_added == 9 and not read.warnings


def _pdb_block_of(smiles: str, name: str) -> str:
    """A PDB block (Chem.MolToPDBBlock: CONECT records that repeat a multiple bond) of
    the molecule with its hydrogens, embedded with a fixed seed."""
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    AllChem.EmbedMolecule(mol, randomSeed=1)
    mol.SetProp("_Name", name)
    return Chem.MolToPDBBlock(mol)


def test_pdb_with_hydrogens_and_no_conect_was_read_without_a_note(tmp_path):
    # A PDB with its hydrogens but no CONECT records read with every bond single (the
    # rings saturated, the sulfonyl and carbonyl lost, a C-OH stereocentre where C=O
    # is) and not a word: the note on missing bond orders was said only without
    # hydrogens. Now the bond orders are assigned from the hydrogens and said so, in
    # the note and in a pose's surfalign_note.
    from surfalign.chem import PDB_WITHOUT_BOND_ORDERS, count_records
    from surfalign.views import sd_record
    smiles = "CS(=O)(=O)c1ccc(C(=O)N)cc1"
    expected = Chem.CanonSmiles(smiles)
    full = _pdb_block_of(smiles, "sulfonylbenzamide")
    no_conect = "".join(line + "\n" for line in full.splitlines()
                        if not line.startswith("CONECT"))
    single_conect = []         # CONECT records with each partner once: no multiplicity
    for line in full.splitlines():
        if line.startswith("CONECT"):
            partners = [line[k:k + 5] for k in range(11, len(line), 5)]
            line = line[:11] + "".join(dict.fromkeys(partners))
        single_conect.append(line + "\n")
    for text, stem in ((no_conect, "no_conect"), ("".join(single_conect), "conect_once")):
        path = tmp_path / f"{stem}.pdb"
        path.write_text(text)
        (read,) = read_molecules(path)
        assert Chem.MolToSmiles(Chem.RemoveHs(read.mol)) == expected, stem
        assert not any(a.GetChiralTag() != Chem.ChiralType.CHI_UNSPECIFIED
                       for a in read.mol.GetAtoms()), stem
        assert read.hydrogens_added == 0 and len(read.warnings) == 1, read.warnings
        assert read.warnings[0].startswith(PDB_WITHOUT_BOND_ORDERS)
        assert "DetermineBondOrders" in read.warnings[0]
        assert f"<surfalign_note>  (1) \n{read.warnings[0]}\n" in sd_record(read.mol)
        assert count_records(path) == 1
    # only the polar hydrogens (a docking program's PDB): no bond orders fit, so the
    # bonds stay single, and the note says so
    carbon_h = {a.GetIdx() + 1 for a in Chem.MolFromPDBBlock(full, removeHs=False).GetAtoms()
                if a.GetAtomicNum() == 1 and a.GetNeighbors()[0].GetAtomicNum() == 6}
    polar = tmp_path / "polar_hydrogens.pdb"
    polar.write_text("".join(line + "\n" for line in no_conect.splitlines()
                             if not (line.startswith("HETATM") and int(line[6:11]) in carbon_h)))
    (read,) = read_molecules(polar)
    assert all(b.GetBondType() == Chem.BondType.SINGLE for b in read.mol.GetBonds())
    assert len(read.warnings) == 1 and read.warnings[0].startswith(PDB_WITHOUT_BOND_ORDERS)
    assert "finds none" in read.warnings[0]
    # the command line says it on stderr for the record
    proc = run_surfalign("surface", tmp_path / "no_conect.pdb", "--json", tmp_path / "s.json")
    assert proc.returncode == 0, proc.stderr
    assert f"no_conect.pdb record 1 (sulfonylbenzamide): {PDB_WITHOUT_BOND_ORDERS}" \
        in proc.stderr, proc.stderr
    # single bonds that fill every valence with the hydrogens are the molecule's: no note
    ethanol = tmp_path / "ethanol_no_conect.pdb"
    ethanol.write_text("".join(line + "\n" for line in _pdb_block_of("CCO", "e").splitlines()
                               if not line.startswith("CONECT")))
    (read,) = read_molecules(ethanol)
    assert read.n_atoms == 9 and not read.warnings
    # a PDB that gives its bond orders is read as before, without a note
    ordered = tmp_path / "ordered.pdb"
    ordered.write_text(full)
    (read,) = read_molecules(ordered)
    assert Chem.MolToSmiles(Chem.RemoveHs(read.mol)) == expected and not read.warnings


def test_pdb_of_molecules_separated_by_end_lost_all_but_the_first(tmp_path):
    # Chem.PDBWriter writes several molecules one after another, END after each, no
    # MODEL records; RDKit stops at the first END, so every molecule after the first
    # was lost without a word (and count_records, for a progress line, said nothing).
    from surfalign.chem import count_records
    path = tmp_path / "two_molecules.pdb"
    writer = Chem.PDBWriter(str(path))
    for smiles, name in (("CCO", "ethanol"), ("CC(=O)Nc1ccc(O)cc1", "paracetamol")):
        mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
        AllChem.EmbedMolecule(mol, randomSeed=1)
        mol.SetProp("_Name", name)
        writer.write(mol)
    writer.close()
    assert path.read_text().count("\nEND\n") == 2
    with open(path, "a") as f:
        f.write("REMARK   trailing words after the last END, no molecule\n")
    result = list(read_molecules(path))
    assert [(r.name, r.index, r.n_atoms) for r in result] == \
        [("ethanol", 0, 9), ("paracetamol", 1, 20)], result
    assert all(isinstance(r, Molecule) and not r.warnings for r in result)
    assert Chem.MolToSmiles(Chem.RemoveHs(result[1].mol)) == \
        Chem.CanonSmiles("CC(=O)Nc1ccc(O)cc1")
    assert count_records(path) == 2
    # MODEL records are read as before: one record each
    models = tmp_path / "models.pdb"
    block = _pdb_block_of("CCO", "ethanol")
    atoms = [line for line in block.splitlines(keepends=True) if line.startswith("HETATM")]
    models.write_text("COMPND    ethanol\n" + "".join(
        f"MODEL     {k}\n" + "".join(atoms) + "ENDMDL\n" for k in (1, 2)) + "END\n")
    assert [r.name for r in read_molecules(models)] == ["ethanol", "ethanol"]
    assert count_records(models) == 2


def test_byte_order_mark_went_into_the_first_name_and_utf16_was_called_binary(tmp_path):
    # A Windows editor's UTF-8 byte order mark was read as part of the first record's
    # title ('\ufeffethanol', in every output naming it); a file saved as UTF-16
    # ("Unicode") was "a binary file"; a file of CR line ends named its records with
    # the whole record.
    block = _embedded_block("CCO", "ethanol") + "$$$$\n"
    marked = tmp_path / "marked.sdf"
    marked.write_bytes(b"\xef\xbb\xbf" + (block * 2).encode())
    assert [r.name for r in read_molecules(marked)] == ["ethanol", "ethanol"]
    smiles = tmp_path / "marked.smi"
    smiles.write_bytes(b"\xef\xbb\xbfSMILES name\nCCO ethanol\n")
    assert [r.name for r in read_molecules(smiles)] == ["ethanol"]
    wide = tmp_path / "wide.smi"
    wide.write_text("CCO ethanol\n", encoding="utf-16")
    (error,) = read_molecules(wide)
    assert error.index is None and "UTF-16 text" in error.message and "UTF-8" in error.message
    old_mac = tmp_path / "old_mac.sdf"
    old_mac.write_bytes(block.replace("\n", "\r").encode())
    (mol,) = read_molecules(old_mac)
    assert mol.name == "ethanol" and mol.n_atoms == 9


def test_smiles_header_canonical_smiles_was_read_as_a_bad_first_record(tmp_path):
    # A header of ChEMBL or pandas ("canonical_smiles\tchembl_id") was a record RDKit
    # could not read, every run exit 1 and the records counted from it
    path = tmp_path / "chembl.smi"
    path.write_text("canonical_smiles\tchembl_id\nCCO\tCHEMBL545\nOc1ccccc1\tCHEMBL14060\n")
    result = list(read_molecules(path))
    assert [(r.name, r.index) for r in result] == [("CHEMBL545", 0), ("CHEMBL14060", 1)]
    assert all(isinstance(r, Molecule) for r in result)


def test_a_smiles_tables_further_columns_were_read_into_the_name(tmp_path):
    """`SMILES<TAB>ibuprofen<TAB>CHEMBL521<TAB>206.3` (a table export) was named
    "ibuprofen\tCHEMBL521\t206.3", tabs included, in SCORES.csv and the HITS.sdf title.
    A tab ends the name; a name of several words separated by spaces stays whole."""
    path = tmp_path / "table.smi"
    path.write_text("CC(C)Cc1ccc(cc1)C(C)C(=O)O\tibuprofen\tCHEMBL521\t206.3\n"
                    "CCO ethyl alcohol\n")
    records = list(read_molecules(path))
    assert [(r.name, r.index) for r in records] == [("ibuprofen", 0), ("ethyl alcohol", 1)]


def test_salt_of_two_one_atom_ions_said_1_heavy_atoms(tmp_path):
    # the fragment note counted its heavy atoms by hand: "(1 heavy atoms)"
    smi = tmp_path / "ions.smi"
    smi.write_text("[Na+].[Cl-] sodium_chloride\n")
    (record,) = read_molecules(smi)
    assert record.warnings == ("kept the largest of 2 fragments (1 heavy atom); left "
                               "out: [Cl-]",)


def test_a_gzip_file_named_without_gz_was_said_to_be_a_binary_file(tmp_path):
    """library.sdf that is gzip-compressed (a download kept its contents, not its name)
    was "a binary file, not a molecule file"; the message now says it is gzip and the
    name that reads it."""
    import gzip
    path = tmp_path / "library.sdf"
    path.write_bytes(gzip.compress(b"x\n"))
    (error,) = surfalign.read_molecules(path)
    assert error.message == "gzip-compressed, but not named .gz: name it library.sdf.gz"


def test_a_cxsmiles_extension_was_read_as_the_start_of_the_molecule_s_name(tmp_path):
    """`C[C@H](O)CC |&1:1| butanol` (ChEMBL's enhanced stereo, a CXSMILES extension)
    was read as the SMILES `C[C@H](O)CC` named "|&1:1| butanol": the extension lost, and
    every output named the molecule by it. The extension is now the SMILES' own."""
    path = tmp_path / "cx.smi"
    path.write_text("C[C@H](O)CC |&1:1| butanol\nCC(=O)O |$a;;;$|\nCCO ethanol\n")
    records = list(read_molecules(path))
    assert [r.name for r in records] == ["butanol", "cx_2", "ethanol"]
    assert all(isinstance(r, Molecule) for r in records), records
    groups = records[0].mol.GetStereoGroups()
    assert len(groups) == 1 and str(groups[0].GetGroupType()).endswith("STEREO_AND")


def test_a_name_starting_with_bars_was_taken_for_a_cxsmiles_extension(tmp_path):
    """A name in bars after a SMILES was read as its CXSMILES extension: `CCO |ethanol|
    extra` was a RecordError (RDKit cannot read "CCO |ethanol|"), and `CCCl |x|` lost
    its name (RDKit reads "|x|" and it tells it nothing). A |...| that RDKit cannot
    read, or that leaves the molecule as the bare SMILES', now begins the name."""
    path = tmp_path / "bars.smi"
    path.write_text("CCO |ethanol| extra\nCCCl |x|\nC[C@H](O)CC |&1:1| butanol\n")
    records = list(read_molecules(path))
    assert all(isinstance(r, Molecule) for r in records), records
    assert [r.name for r in records] == ["|ethanol| extra", "|x|", "butanol"]
    assert [Chem.MolToSmiles(Chem.RemoveHs(r.mol)) for r in records[:2]] == ["CCO", "CCCl"]
    assert records[2].mol.GetStereoGroups()



def test_a_comma_separated_smi_said_only_that_rdkit_cannot_read_each_line(tmp_path):
    """A .smi of `CCO,ethanol` lines (a CSV export named .smi) gave "RDKit cannot read
    SMILES 'CCO,ethanol'" for every line, and nothing said why. A .smi file still
    separates the SMILES from the name by whitespace (no CSV reading), but the message
    now says so where what comes before the ',' or ';' reads as SMILES. Its header
    ("smiles,name", "smi;id") is no record, for reading nor for counting."""
    from surfalign.chem import count_records
    path = tmp_path / "export.smi"
    path.write_text("smiles,name\nCCO,ethanol\nc1ccccc1O;phenol\nC1CC,ring\nCCN ethylamine\n")
    result = list(read_molecules(path))
    assert len(result) == count_records(path) == 4
    comma, semicolon, unclosed, good = result
    assert str(comma) == (f"{path} record 1 (export_1): RDKit cannot read SMILES "
                          "'CCO,ethanol': a .smi file separates the SMILES from its name "
                          "by a space or tab, not ','")
    assert semicolon.index == 1 and semicolon.message.endswith("not ';'")
    # "C1CC" does not read: RDKit's own reason, not the separator's
    assert isinstance(unclosed, RecordError) and "space or tab" not in unclosed.message
    assert isinstance(good, Molecule) and (good.index, good.name) == (3, "ethylamine")
    other = tmp_path / "other.smi"
    other.write_text("smi;id\nCCO ethanol\n")
    (record,) = read_molecules(other)
    assert isinstance(record, Molecule) and record.index == 0
    assert count_records(other) == 1


def test_a_space_separated_smiles_table_put_its_columns_into_the_name(tmp_path):
    """A SMILES table with a space-separated header of four columns (SMILES ID MW
    pIC50) named its records "ethanol 46.07 3.2"; and a header with the ID first
    failed as "cannot read SMILES 'ID'" with RDKit's parse error alone. A header of
    more than two columns without a tab separates them by whitespace; one that names
    the SMILES column later says that the SMILES comes first. A two-column header
    keeps names with spaces."""
    table = tmp_path / "table.smi"
    table.write_text("SMILES ID MW pIC50\nCCO ethanol 46.07 3.2\n")
    (record,) = read_molecules(table)
    assert record.name == "ethanol" and record.mol.GetPropsAsDict() == {"MW": 46.07,
                                                                       "pIC50": 3.2}
    pair = tmp_path / "pair.smi"
    pair.write_text("smiles name\nCCO ethyl alcohol\n")
    (record,) = read_molecules(pair)
    assert record.name == "ethyl alcohol"
    swapped = tmp_path / "swapped.smi"
    swapped.write_text("ID\tSMILES\nethanol\tCCO\n")
    first = next(iter(read_molecules(swapped)))
    assert isinstance(first, RecordError)
    assert "a header with the SMILES column not first" in first.message


def test_a_large_smiles_was_embedded_before_its_size_was_refused(tmp_path, monkeypatch):
    """A SMILES of 600 carbons (1,802 atoms with its hydrogens) was embedded by ETKDG,
    minutes and gigabytes, before max_atoms refused it (a fuzzing run's hang): its size
    is now judged before the embedding, hydrogens counted as the record would have
    them, and a molecule within the limit is still embedded."""
    import surfalign.chem as chem
    path = tmp_path / "big.smi"
    path.write_text("C" * 600 + " big\nCCO ethanol\n")
    embedded = []
    real = chem._embed
    monkeypatch.setattr(chem, "_embed", lambda mol, **kw: (embedded.append(mol.GetNumAtoms()),
                                                           real(mol, **kw))[1])
    big, ethanol = read_molecules(str(path), max_atoms=1000)
    assert isinstance(big, RecordError) and big.name == "big"
    assert "1802 atoms (hydrogens included), more than max_atoms=1000" in big.message, big
    assert ethanol.name == "ethanol" and ethanol.n_atoms == 9
    assert embedded == [3]                        # ethanol's heavy atoms alone
    # hydrogens counted only where the record keeps them
    small = tmp_path / "dodecane.smi"
    small.write_text("CCCCCCCCCCCC dodecane\n")
    (refused,) = read_molecules(str(small), max_atoms=20)
    assert isinstance(refused, RecordError) and "38 atoms" in refused.message, refused
    (kept,) = read_molecules(str(small), max_atoms=20, add_hs=False)
    assert kept.n_atoms == 12 and kept.embedded
    assert embedded == [3, 12]


def test_a_negative_mol2_atom_count_ate_gigabytes(tmp_path):
    """A MOL2 record whose counts line gives -1 atoms was handed to RDKit, which sized
    its tables by it and took 6.7 GB in 5 s (a fuzzing run's): the counts are checked
    first, the record is refused on one line and the next one is still read."""
    good = textwrap.dedent("""\
        @<TRIPOS>MOLECULE
        water
         3 2
        SMALL
        NO_CHARGES

        @<TRIPOS>ATOM
         1 O 0.0000 0.0000 0.0000 O.3 1 HOH 0.0
         2 H 0.9572 0.0000 0.0000 H 1 HOH 0.0
         3 H -0.2400 0.9266 0.1000 H 1 HOH 0.0
        @<TRIPOS>BOND
         1 1 2 1
         2 1 3 1
        """)
    bad = good.replace("water\n 3 2", "negative\n -1 0").replace("water", "negative")
    huge = good.replace("water\n 3 2", "huge\n 3000000000 2").replace("water", "huge")
    word = good.replace("water\n 3 2", "word\n three 2").replace("water", "word")
    path = tmp_path / "counts.mol2"
    path.write_text(bad + huge + word + good)
    records = list(read_molecules(str(path)))
    assert [r.name for r in records] == ["negative", "huge", "word", "water"]
    for r, fragment in zip(records, ("gives -1 atoms", "gives 3000000000 atoms",
                                     "gives 'three' atoms, not a whole number")):
        assert isinstance(r, RecordError) and fragment in r.message, r
        assert "\n" not in r.message
    assert records[3].n_atoms == 3
