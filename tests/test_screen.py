"""Screening: the prepared-library file, conformer ensembles, gz input, the ranking, the
command line (prepare and screen), resuming, bad records and the Dask path. Libraries
are a few small molecules embedded from SMILES."""

from __future__ import annotations

import csv
import gzip
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from rdkit import Chem
from rdkit.Chem import AllChem

import surfalign
from surfalign.conformers import PRUNE_RMSD, conformer_groups, generate_conformers
from surfalign.library import FORMAT_VERSION, Library, LibraryError, LibraryWriter
from surfalign.screen import CSV_COLUMNS, Screen

from conftest import DATA, assert_one_line, run_surfalign, surfalign_command

LIBRARY_SMILES = [
    ("toluene", "Cc1ccccc1"),
    ("ethanol", "CCO"),
    ("phenol", "Oc1ccccc1"),
    ("propane", "CCC"),
    ("naphthalene", "c1ccc2ccccc2c1"),
    ("acetamide", "CC(N)=O"),
]


def embedded(smiles, name, seed=7, n_confs=1):
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    params = AllChem.ETKDGv3()
    params.randomSeed = seed
    if n_confs == 1:
        AllChem.EmbedMolecule(mol, params)
    else:
        AllChem.EmbedMultipleConfs(mol, n_confs, params)
    mol.SetProp("_Name", name)
    return mol


def write_sdf(path, mols):
    writer = Chem.SDWriter(str(path))
    for mol in mols:
        for conf in mol.GetConformers():
            writer.write(mol, confId=conf.GetId())
    writer.close()
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """query.sdf (toluene), library.sdf (six molecules, ethanol with 2 conformers) and
    a prepared library.surf of it."""
    d = tmp_path_factory.mktemp("screen")
    query = write_sdf(d / "query.sdf", [embedded("Cc1ccccc1", "query_toluene", seed=3)])
    mols = [embedded(s, n, n_confs=2 if n == "ethanol" else 1) for n, s in LIBRARY_SMILES]
    library = write_sdf(d / "library.sdf", mols)
    surf = d / "library.surf"
    counts = surfalign.prepare_library([str(library)], str(surf), threads=2, chunk=2)
    assert counts["errors"] == 0
    return {"dir": d, "query": query, "library": library, "surf": surf}


# ------------------------------------------------------------------ library file

def test_library_round_trip(files):
    """Every conformer stored with its molecule, and the stored state is the engine's
    prepared surface, the same as preparing the molecule afresh."""
    with Library(str(files["surf"])) as lib:
        assert len(lib) == 7 and lib.n_molecules() == 6
        rows = lib.rows()
        assert [r.name for r in rows][:3] == ["toluene", "ethanol", "ethanol"]
        assert [r.conformer for r in rows][:3] == [0, 0, 1]
        assert [r.index for r in rows][:3] == [0, 1, 2]
        assert [r.molecule for r in rows][:3] == [0, 1, 1]
        assert all(r.source == str(files["library"]) for r in rows)
        assert lib.fingerprint.startswith(f"surfalign {surfalign.__version__};")
        assert lib._file.attrs["format_version"] == FORMAT_VERSION
        row = rows[0]
        restored = row.prepared(lib.options)
    fresh = surfalign.prepare(next(surfalign.read_molecules(files["library"])),
                              keep_surface=False)
    np.testing.assert_array_equal(restored.points, fresh.points)
    np.testing.assert_array_equal(restored.descriptor().point_class,
                                  fresh.descriptor().point_class)
    assert restored.fingerprint == fresh.fingerprint
    assert restored.molecule.n_atoms == fresh.molecule.n_atoms


def test_library_version_checked(files, tmp_path):
    import h5py
    import shutil
    other = tmp_path / "other.surf"
    shutil.copy(files["surf"], other)
    with h5py.File(other, "r+") as f:
        f.attrs["format_version"] = FORMAT_VERSION + 1
    with pytest.raises(LibraryError, match=f"format version {FORMAT_VERSION + 1}"):
        Library(str(other))
    text = tmp_path / "text.surf"
    text.write_text("not hdf5\n")
    with pytest.raises(LibraryError, match="not a surfalign library"):
        Library(str(text))


def test_library_refuses_other_options(files, tmp_path):
    import shutil
    copy = tmp_path / "copy.surf"
    shutil.copy(files["surf"], copy)
    with pytest.raises(LibraryError, match="other options"):
        surfalign.prepare_library([str(files["library"])], str(copy), spacing=3.0)


def test_continuing_a_library_with_other_options_listed_every_option_twice(files, tmp_path):
    """prepare -o LIB.surf with another --spacing printed both fingerprints whole (every
    option, twice, on one line) for a reader to find the one that differs."""
    import shutil
    copy = tmp_path / "copy.surf"
    shutil.copy(files["surf"], copy)
    proc = run_surfalign("prepare", files["library"], "-o", copy, "--spacing", "3",
                         "--quiet")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "(spacing=2); this run prepares with (spacing=3): give the "
                    "same options, a new file, or --overwrite")
    assert "probe_radius" not in proc.stderr


def test_prepare_library_told_a_python_caller_to_give_overwrite(files, tmp_path):
    """prepare_library onto a library of other options or conformers advised "give the
    same --conformers, a new file, or --overwrite": prepare_library has no overwrite
    keyword, and conformers is a keyword there. The Python call's advice is in its own
    words; the command line's stays in its (the test above)."""
    import shutil
    copy = tmp_path / "copy.surf"
    shutil.copy(files["surf"], copy)
    for options, advice in (({"spacing": 3.0}, "give the same options, another output "
                                                "file, or remove this one"),
                            ({"conformers": 2}, "give the same conformers, another output "
                                                "file, or remove this one")):
        with pytest.raises(LibraryError, match=re.escape(advice)) as caught:
            surfalign.prepare_library([str(files["library"])], str(copy), **options)
        assert "--overwrite" not in str(caught.value)
        assert "--conformers" not in str(caught.value)


def test_prepare_said_it_continued_a_library_it_then_refused(files, tmp_path):
    """A library prepared with other options or --conformers: prepare said "LIB exists:
    continuing it" and on the next line that it could not."""
    import shutil
    copy = tmp_path / "copy.surf"
    shutil.copy(files["surf"], copy)
    for option in (["--spacing", "3"], ["--conformers", "2"]):
        proc = run_surfalign("prepare", files["library"], "-o", copy, *option)
        assert proc.returncode == 2
        assert_one_line(proc.stderr, "a new file, or --overwrite")
        assert "continuing" not in proc.stderr


def test_uncommitted_rows_are_dropped(files, tmp_path):
    """Rows written past the committed count (a run killed inside a chunk) are not
    read and are dropped by the next writer."""
    import h5py
    import shutil
    copy = tmp_path / "partial.surf"
    shutil.copy(files["surf"], copy)
    with h5py.File(copy, "r+") as f:
        for name in f["conformers"]:
            f["conformers"][name].resize((9,))
        f["meta/committed"][0] = 5
    with Library(str(copy)) as lib:
        assert len(lib) == 5 and len(lib.rows()) == 5
    fp, opts = Library(str(files["surf"])).fingerprint, Library(str(files["surf"])).options
    with LibraryWriter(str(copy), fp, opts) as w:
        assert w._file["conformers/state"].shape == (5,)


def test_resume_after_interruption(files, tmp_path):
    """A run stopped after its first chunk keeps it; the same call again prepares only
    the rest, and the file equals an uninterrupted run's."""
    out = tmp_path / "resumed.surf"

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        surfalign.prepare_library([str(files["library"])], str(out), chunk=2, progress=stop)
    with Library(str(out)) as lib:
        first = len(lib)
    assert 0 < first < 7
    counts = surfalign.prepare_library([str(files["library"])], str(out), chunk=2)
    assert counts["skipped"] == first and counts["stored_conformers"] == 7
    with Library(str(out)) as a, Library(str(files["surf"])) as b:
        ra, rb = a.rows(), b.rows()
    assert [(r.name, r.index, r.conformer) for r in ra] == \
        [(r.name, r.index, r.conformer) for r in rb]
    for x, y in zip(ra, rb):        # the states differ only in their stage timings
        np.testing.assert_array_equal(x.prepared({}).points, y.prepared({}).points)
        assert x.molblock == y.molblock


def test_a_resumed_prepare_of_a_smiles_library_embedded_every_stored_record_again(tmp_path):
    """A resumed run read every record before asking whether the library held it, so a
    SMILES file was embedded with ETKDG again from its first record (hours for a large
    library); the records the library holds are now passed over unbuilt."""
    smiles = tmp_path / "library.smi"
    smiles.write_text("CCO ethanol\nCCCO propanol\nc1ccccc1O phenol\nCC(=O)N acetamide\n"
                      "CCN ethylamine\n")
    out, whole = tmp_path / "resumed.surf", tmp_path / "whole.surf"
    surfalign.prepare_library([str(smiles)], str(whole), chunk=2, threads=1)

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        surfalign.prepare_library([str(smiles)], str(out), chunk=2, threads=1, progress=stop)
    embedded = []

    def read(path, **reading):
        for record in surfalign.read_molecules(path, **reading):
            embedded.append(getattr(record, "embedded", False))
            yield record

    counts = surfalign.prepare_library([str(smiles)], str(out), chunk=2, threads=1, read=read)
    assert counts["skipped"] == 2 and counts["molecules"] == 3
    assert embedded == [False, False, True, True, True]
    with Library(str(out)) as a, Library(str(whole)) as b:
        assert [(r.name, r.index, r.molblock) for r in a.rows()] == \
            [(r.name, r.index, r.molblock) for r in b.rows()]


def test_a_resumed_prepare_with_conformers_stored_a_molecule_of_several_records_again(
        tmp_path):
    """With --conformers K a library stores a molecule's generated conformers under its
    first record, so its other records are not among those it holds: passed over before
    being read, the first record no longer told a resumed run that the records after it
    (same name, same formula: conformers or DUD-E-style protomers) were its molecule's,
    and each resume stored that molecule again."""
    sdf = write_sdf(tmp_path / "several.sdf", [
        embedded("CCO", "A", n_confs=3), embedded("CCCO", "B"), embedded("CCN", "C", n_confs=2)])
    smiles = tmp_path / "protomers.smi"
    smiles.write_text("CC(=O)O acid\nCC(=O)[O-] acid\nCCN amine\nCC[NH3+] amine\n"
                      "c1ccccc1O phenol\n")
    for path, n_molecules in ((sdf, 3), (smiles, 3)):
        out, whole = tmp_path / f"{path.stem}.surf", tmp_path / f"{path.stem}_whole.surf"
        surfalign.prepare_library([str(path)], str(whole), conformers=2, chunk=1, threads=1)

        def stop(done, total):
            raise KeyboardInterrupt

        with pytest.raises(KeyboardInterrupt):
            surfalign.prepare_library([str(path)], str(out), conformers=2, chunk=1,
                                      threads=1, progress=stop)
        for _ in range(2):              # the rest, then nothing more
            surfalign.prepare_library([str(path)], str(out), conformers=2, chunk=1, threads=1)
        with Library(str(out)) as a, Library(str(whole)) as b:
            assert a.n_molecules() == b.n_molecules() == n_molecules
            assert [(r.name, r.molecule, r.conformer, r.molblock) for r in a.rows()] == \
                [(r.name, r.molecule, r.conformer, r.molblock) for r in b.rows()]


def test_a_resumed_prepare_with_conformers_embedded_the_other_records_of_a_stored_molecule(
        tmp_path):
    """With --conformers K a library stores a molecule under its first record only: a
    resumed run passed over that record unbuilt but embedded each of the records after
    it (DUD-E-style protomers of a SMILES file) before finding their molecule stored.
    They are now passed over before being built, as the first is; a record of the same
    name after another molecule's record that failed to read is a molecule of its own
    (conformer_groups' rule), read and prepared."""
    smiles = tmp_path / "protomers.smi"
    smiles.write_text("CC(=O)O acid\nCC(=O)[O-] acid\nOC(=O)C acid\nC1CC bad\n"
                      "CC(=O)O acid\nCCN amine\nCC[NH3+] amine\n")
    out, whole = tmp_path / "resumed.surf", tmp_path / "whole.surf"
    surfalign.prepare_library([str(smiles)], str(whole), conformers=2, chunk=1, threads=1)

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):      # the first acid stored, then stopped
        surfalign.prepare_library([str(smiles)], str(out), conformers=2, chunk=1,
                                  threads=1, progress=stop)
    built = []

    def read(path, **reading):
        for record in surfalign.read_molecules(path, **reading):
            built.append((record.index, type(record).__name__))
            yield record

    counts = surfalign.prepare_library([str(smiles)], str(out), conformers=2, chunk=1,
                                       threads=1, read=read)
    assert built == [(0, "SkippedRecord"), (1, "SkippedRecord"), (2, "SkippedRecord"),
                     (3, "RecordError"), (4, "Molecule"), (5, "Molecule"), (6, "Molecule")]
    assert counts["skipped"] == 3 and counts["molecules"] == 2
    with Library(str(out)) as a, Library(str(whole)) as b:
        assert a.n_molecules() == b.n_molecules() == 3
        assert [(r.name, r.molecule, r.conformer, r.molblock) for r in a.rows()] == \
            [(r.name, r.molecule, r.conformer, r.molblock) for r in b.rows()]


def test_a_resumed_prepare_given_its_file_by_another_path_stored_every_molecule_again(
        tmp_path, monkeypatch):
    """A library names a record by its file as first given (lib.smi): continued with the
    same file as ./lib.smi or by its absolute path, a run passed over none of it and
    stored every molecule again, each then ranked twice by a screen. The same file is
    now matched to its stored name; from another directory, where the stored name is
    not found and the file's name is the same, the run stops before any work."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "lib.smi").write_text("CCO ethanol\nCCCO propanol\nCCN ethylamine\n")
    surfalign.prepare_library(["lib.smi"], "whole.surf", chunk=1, threads=1)

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        surfalign.prepare_library(["lib.smi"], "lib.surf", chunk=1, threads=1, progress=stop)
    for spelling in ("./lib.smi", str(tmp_path / "lib.smi")):
        surfalign.prepare_library([spelling], "lib.surf", chunk=1, threads=1)
    with Library("lib.surf") as a, Library("whole.surf") as b:
        assert [(r.source, r.name, r.molblock) for r in a.rows()] == \
            [(r.source, r.name, r.molblock) for r in b.rows()]
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    with pytest.raises(LibraryError, match="^../lib.surf holds records of lib.smi, a path "
                                           r"not found from here \(.*\): if ../lib.smi is"):
        surfalign.prepare_library(["../lib.smi"], "../lib.surf", chunk=1, threads=1)
    with Library("../lib.surf") as a:
        assert len(a) == 3


def test_screen_given_one_file_twice_ranked_every_molecule_twice(tmp_path, monkeypatch):
    """The same-file rule lived in prepare_library alone: `surfalign screen q.smi
    two.smi ./two.smi` ranked every molecule twice (align and multi took each probe or
    molecule twice too). Every command's input reading refuses a file given twice now,
    in one line naming both spellings, before any work."""
    from surfalign.files import RepeatedInput
    monkeypatch.chdir(tmp_path)
    (tmp_path / "two.smi").write_text("CCO ethanol\nCCN ethylamine\n")
    (tmp_path / "q.smi").write_text("CCO q\n")
    absolute = str(tmp_path / "two.smi")
    for command, why in (
            (["screen", "q.smi", "two.smi", "./two.smi", "--scores", "s.csv"],
             "each of its molecules would be ranked twice"),
            (["align", "q.smi", "two.smi", "./two.smi", "-o", "a.sdf"],
             "each of its molecules would be read twice"),
            (["multi", "two.smi", "./two.smi", "--json", "m.json", "-o", "m.sdf"],
             "each of its molecules would be read twice"),
            (["prepare", "two.smi", "./two.smi", "-o", "l.surf"],
             "a library holds each record once")):
        proc = run_surfalign(*command)
        assert proc.returncode == 2, proc.stderr
        assert_one_line(proc.stderr, f"surfalign {command[0]}: ./two.smi is given twice "
                                     f"(also as two.smi): {why}")
    assert sorted(os.listdir(tmp_path)) == ["q.smi", "two.smi"]
    with pytest.raises(RepeatedInput, match=f"^{re.escape(absolute)} is given twice"):
        Screen("q.smi", ["two.smi", absolute])
    proc = run_surfalign("align", "two.smi", "two.smi", "-o", "a.sdf", "--quiet")
    assert proc.returncode == 0, proc.stderr    # a reference among the probes: aligned


def test_a_deleted_source_was_taken_for_a_library_prepared_in_another_directory(
        tmp_path, monkeypatch):
    """A library's source not found from here was taken as "prepared in another
    directory" ("continue from the directory the library was prepared in"), even an
    absolute one, which names no other directory: a new file of its name is a new
    input now. A relative one not found still stops (it may be the library's own file
    from elsewhere), saying that it may have been moved or deleted."""
    monkeypatch.chdir(tmp_path)
    for d in ("old", "new"):
        (tmp_path / d).mkdir()
    (tmp_path / "old" / "y.smi").write_text("CCO ethanol\n")
    (tmp_path / "new" / "y.smi").write_text("CCN ethylamine\n")
    surfalign.prepare_library([str(tmp_path / "old" / "y.smi")], "abs.surf", threads=1)
    surfalign.prepare_library(["old/y.smi"], "rel.surf", threads=1)
    (tmp_path / "old" / "y.smi").unlink()
    surfalign.prepare_library(["new/y.smi"], "abs.surf", threads=1, append=True)
    with Library("abs.surf") as lib:
        assert [(r.source, r.name) for r in lib.rows()] == [
            (str(tmp_path / "old" / "y.smi"), "ethanol"), ("new/y.smi", "ethylamine")]
    with pytest.raises(LibraryError, match=r"^rel.surf holds records of old/y.smi, a path "
                                           r"not found from here \(.*moved or deleted\)"):
        surfalign.prepare_library(["new/y.smi"], "rel.surf", threads=1)


def test_prepare_given_one_file_twice_stored_every_molecule_twice_under_one_record(
        tmp_path, monkeypatch):
    """`surfalign prepare a.smi a.smi` (or a.smi ./a.smi: overlapping globs) stored each
    molecule twice under the same file and record index, rows a resumed run and a
    screen cannot tell apart ("6 molecules, 12 conformers", each ranked twice). An input
    given twice is refused before any work."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.smi").write_text("CCO ethanol\nCCN ethylamine\n")
    for second in ("a.smi", "./a.smi"):
        proc = run_surfalign("prepare", "a.smi", second, "-o", "lib.surf")
        assert proc.returncode == 2, proc.stderr
        also = "" if second == "a.smi" else " (also as a.smi)"
        assert_one_line(proc.stderr, f"surfalign prepare: {second} is given twice{also}: "
                                     "a library holds each record once")
        assert not (tmp_path / "lib.surf").exists()


def test_a_library_another_prepare_was_writing_was_called_no_hdf5_file(files, tmp_path):
    """While one `surfalign prepare` wrote LIB.surf, a second (or a screen of it) said
    "not a surfalign library (not an HDF5 file: [Errno 11] Unable to synchronously open
    file) (--overwrite replaces it)": h5py's reason stops before "unable to lock", and
    --overwrite would have unlinked the file the first run was writing. Both now say
    another process has it open, and --overwrite leaves it alone."""
    import h5py
    lib = tmp_path / "lib.surf"
    lib.write_bytes(files["surf"].read_bytes())
    with h5py.File(lib, "r+"):                  # as a prepare writing it holds it
        runs = [run_surfalign("prepare", files["library"], "-o", lib),
                run_surfalign("prepare", files["library"], "-o", lib, "--overwrite"),
                run_surfalign("screen", files["query"], lib, "--scores", tmp_path / "s.csv")]
        if "unable to lock" not in repr(runs[0].stderr) and \
                "another process" not in runs[0].stderr:
            pytest.skip("HDF5 file locking is off here (HDF5_USE_FILE_LOCKING)")
        for proc in runs:
            assert proc.returncode == 2, proc.stderr
            lines = proc.stderr.strip().splitlines()
            assert f"{lib}: cannot open it: another process has it open" in lines[-1], \
                proc.stderr
            assert "--overwrite" not in proc.stderr
    assert lib.read_bytes() == files["surf"].read_bytes()


def test_a_prepare_resumed_while_a_screen_read_the_library_said_another_was_writing_it(
        tmp_path, monkeypatch):
    """A resumed prepare while a screen only read the library said "another process is
    writing it (a `surfalign prepare` still running?)": HDF5's lock cannot tell reading
    from writing, and the message now says what it knows."""
    import h5py
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.smi").write_text("CCO ethanol\n")
    surfalign.prepare_library(["a.smi"], "lib.surf", threads=1)
    with h5py.File("lib.surf", "r"):            # as a screen reading it holds it
        proc = run_surfalign("prepare", "a.smi", "-o", "lib.surf")
    if "another process" not in proc.stderr:
        pytest.skip("HDF5 file locking is off here (HDF5_USE_FILE_LOCKING)")
    assert proc.returncode == 2, proc.stderr
    assert "lib.surf: cannot open it: another process has it open (a `surfalign prepare` " \
        "or `screen` still running?)" in proc.stderr.strip().splitlines()[-1], proc.stderr


def test_skipped_records_group_by_their_formula_as_read_ones_do():
    from surfalign.chem import SkippedRecord, heavy_formula
    read = surfalign.Molecule.from_rdkit(embedded("CCO", "a"))
    read.source, read.index = "x.sdf", 2
    other = surfalign.Molecule.from_rdkit(embedded("CCN", "a"))
    other.source, other.index = "x.sdf", 3
    ethanol = heavy_formula(read.elements)
    records = [SkippedRecord("x.sdf", 0, "a", ethanol), SkippedRecord("x.sdf", 1, "a", ethanol),
               read, other]
    groups = list(conformer_groups(records))
    assert [(g.index, g.skipped, len(g.molecules)) for g in groups] == [(0, 2, 1), (3, 0, 1)]


def test_resume_after_kill(files, tmp_path):
    """SIGKILL after two chunks were written (no clean-up at all): the second run of
    `surfalign prepare` continues the file and ends with every molecule once."""
    out = tmp_path / "killed.surf"
    script = textwrap.dedent(f"""
        import os, signal, surfalign
        calls = []
        def progress(done, total):
            calls.append(done)
            if len(calls) == 2:
                os.kill(os.getpid(), signal.SIGKILL)
        surfalign.prepare_library([{str(files['library'])!r}], {str(out)!r}, chunk=2,
                                  progress=progress)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL
    with Library(str(out)) as lib:
        assert len(lib) == 5            # toluene, ethanol (2 conformers); phenol, propane
    proc = run_surfalign("prepare", files["library"], "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "continuing" in proc.stderr and "records already stored" in proc.stdout
    with Library(str(out)) as lib:
        rows = lib.rows()
    assert [r.name for r in rows] == ["toluene", "ethanol", "ethanol", "phenol", "propane",
                                      "naphthalene", "acetamide"]


# ------------------------------------------------------------------ conformers, input

def test_conformer_groups_are_consecutive_same_name():
    mols = [surfalign.Molecule.from_rdkit(embedded("CCO", n)) for n in "aaba"]
    for k, m in enumerate(mols):
        m.source, m.index = "x.sdf", k
    groups = list(conformer_groups(mols))
    assert [(g.name, len(g.molecules), g.index) for g in groups] == \
        [("a", 2, 0), ("b", 1, 2), ("a", 1, 3)]


def test_records_sharing_a_name_but_not_their_atoms_were_merged_as_conformers(tmp_path):
    """Three compounds all named "same" (ethanol, propanol, ethylamine) were taken for
    conformers of one molecule: screen scored one row and dropped the other two."""
    mols = [embedded(s, "same") for s in ("CCO", "CCCO", "CCN")]
    conformers = [embedded("CCO", "ethanol", n_confs=2)]
    library = write_sdf(tmp_path / "same_name.sdf", mols + conformers)
    records = list(surfalign.read_molecules(str(library)))
    groups = list(conformer_groups(records))
    assert [(g.name, g.index, len(g.molecules)) for g in groups] == \
        [("same", 0, 1), ("same", 1, 1), ("same", 2, 1), ("ethanol", 3, 2)]
    query = write_sdf(tmp_path / "query.sdf", [embedded("CCO", "query", seed=3)])
    result = surfalign.screen(str(query), str(library), threads=1)
    assert sorted(h.index for h in result.hits) == [0, 1, 2, 3]
    assert sorted(h.n_conformers for h in result.hits) == [1, 1, 1, 2]


def test_generate_conformers_k_of_2_5_raised_rdkit_s_argument_error():
    """generate_conformers checked k by hand (k < 1) where every other whole-number
    argument has whole_number: 2.5 reached RDKit's EmbedMultipleConfs (a Boost.Python
    signature dump), "3" a str-int comparison. Now the API's one check, before any work."""
    molecule = surfalign.Molecule.from_rdkit(embedded("CCO", "ethanol"))
    for k in (2.5, "3"):
        with pytest.raises(TypeError, match=f"^k must be a whole number, not {k!r}$"):
            generate_conformers(molecule, k)
    with pytest.raises(ValueError, match="^k must be at least 1, not 0$"):
        generate_conformers(molecule, 0)
    assert len(generate_conformers(molecule, np.int64(2))) >= 1


def test_generate_conformers_seeded_and_pruned():
    molecule = surfalign.Molecule.from_rdkit(embedded("CCCCCCOc1ccccc1", "hexyl"))
    a = generate_conformers(molecule, 6)
    b = generate_conformers(molecule, 6)
    assert 2 <= len(a) <= 6
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.xyz, y.xyz)
    heavy = [Chem.RemoveHs(x.mol) for x in a]
    for i in range(len(heavy)):
        for j in range(i):
            assert AllChem.GetBestRMS(heavy[i], heavy[j]) >= PRUNE_RMSD - 1e-6
    rigid = surfalign.Molecule.from_rdkit(embedded("c1ccccc1", "benzene"))
    assert len(generate_conformers(rigid, 5)) == 1     # pruning: one distinct conformer
    assert all(c.name == "hexyl" and c.embedded for c in a)


def _etkdg_at_its_bound(seconds):
    """What RDKit's EmbedMultipleConfs answers when its time bound stops it: [-1], every
    conformer built by then dropped (measured: cyclosporin, 10 conformers, timeout 1 s),
    after `seconds`, the whole of chem.EMBED_TIMEOUT in these tests."""
    def embed(mol, numConfs, params):
        time.sleep(seconds)
        mol.RemoveAllConformers()
        return [-1]
    return embed


@pytest.mark.parametrize("timed_out", [True, False])
def test_conformers_k_at_the_embedding_bound_lost_the_molecule(monkeypatch, timed_out):
    """A molecule whose ETKDG embedding reached chem.EMBED_TIMEOUT (or failed) got no
    conformers: generate_conformers raised, and `--conformers K` dropped the molecule
    from prepare and screen. RDKit keeps none of a stopped call's conformers, so the
    molecule is now its one conformer as read, as without K, with a note saying so."""
    from surfalign import chem
    from surfalign.conformers import generation_notes
    molecule = surfalign.Molecule.from_rdkit(embedded("CCCCCCOc1ccccc1", "hexyl"))
    monkeypatch.setattr(chem, "EMBED_TIMEOUT", 0.05 if timed_out else 30.0)
    monkeypatch.setattr(chem.AllChem, "EmbedMultipleConfs",
                        _etkdg_at_its_bound(0.06 if timed_out else 0.0))
    (kept,) = generate_conformers(molecule, 5)
    np.testing.assert_array_equal(kept.xyz, molecule.xyz)
    assert (kept.name, kept.index, kept.embedded) == ("hexyl", molecule.index, False)
    why = "ETKDG reached its 0.05 s bound, and RDKit keeps none of the conformers of a " \
        "call it stops" if timed_out else "ETKDG failed (embedding failed)"
    note = f"none of 5 conformers generated: {why}; the coordinates as read are its one " \
        "conformer"
    assert kept.warnings == molecule.warnings + (note,)
    assert generation_notes(molecule, [kept]) == [f"{molecule.source} record 1 (hexyl): {note}"]


def test_cli_conformers_k_at_the_embedding_bound_keeps_the_molecule_with_a_note(tmp_path):
    """`prepare` and `screen` with --conformers K (and --query-conformers K) on molecules
    whose embedding reaches the bound: each is kept as read, one conformer, and said in
    a note naming its record; the run succeeds."""
    library = write_sdf(tmp_path / "lib.sdf", [embedded("CCO", "ethanol"),
                                               embedded("Oc1ccccc1", "phenol")])
    query = write_sdf(tmp_path / "query.sdf", [embedded("Cc1ccccc1", "toluene", seed=3)])
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {os.path.dirname(__file__)!r})
        from surfalign import chem
        from test_screen import _etkdg_at_its_bound
        chem.EMBED_TIMEOUT = 0.05
        chem.AllChem.EmbedMultipleConfs = _etkdg_at_its_bound(0.06)
        from surfalign.cli import main
        sys.exit(main(sys.argv[1:]))
        """)

    def run(*args):
        return subprocess.run([sys.executable, "-c", script, *map(str, args)],
                              capture_output=True, text=True, timeout=300)

    note = ("none of 3 conformers generated: ETKDG reached its 0.05 s bound, and RDKit "
            "keeps none of the conformers of a call it stops; the coordinates as read are "
            "its one conformer")
    surf = tmp_path / "lib.surf"
    proc = run("prepare", library, "-o", surf, "--conformers", 3, "--threads", 1)
    assert proc.returncode == 0, proc.stderr
    assert f"surfalign: {library} record 1 (ethanol): {note}" in proc.stderr.splitlines()
    assert f"surfalign: {library} record 2 (phenol): {note}" in proc.stderr.splitlines()
    with Library(str(surf)) as lib:
        assert (len(lib), lib.n_molecules()) == (2, 2)
    scores = tmp_path / "scores.csv"
    proc = run("screen", query, library, "--conformers", 3, "--query-conformers", 3,
               "--scores", scores, "--threads", 1)
    assert proc.returncode == 0, proc.stderr
    said = proc.stderr.splitlines()
    assert f"surfalign: query {query} record 1 (toluene): {note}" in said
    assert f"surfalign: {library} record 2 (phenol): {note}" in said
    with open(scores) as f:
        assert sorted(row["name"] for row in csv.DictReader(f)) == ["ethanol", "phenol"]


def _force_field_energies(conformers, uff=False):
    """Energy of each generated conformer (hydrogens included) on the field
    minimize=True relaxes on: MMFF94s without its Coulomb term, or UFF."""
    out = []
    for c in conformers:
        mol = Chem.Mol(c.mol)
        if uff:
            ff = AllChem.UFFGetMoleculeForceField(mol)
        else:
            props = AllChem.MMFFGetMoleculeProperties(mol, mmffVariant="MMFF94s")
            props.SetMMFFEleTerm(False)
            ff = AllChem.MMFFGetMoleculeForceField(mol, props)
        out.append(ff.CalcEnergy())
    return np.array(out)


def test_generate_conformers_minimize_relaxes_the_etkdg_embedding():
    """Generated conformers are ETKDG's own geometry (the embedding, unchanged); with
    minimize=True the same embedding relaxed on MMFF94s, and seeded all the same."""
    from surfalign.chem import EMBED_SEED, embed_conformers
    molecule = surfalign.Molecule.from_rdkit(embedded("CC(=O)Nc1ccc(OCCCN)cc1", "amide"))
    relaxed = generate_conformers(molecule, 3, minimize=True)
    raw = generate_conformers(molecule, 3)
    assert relaxed and raw and not any(c.warnings for c in relaxed)
    molh = Chem.AddHs(Chem.Mol(molecule.mol), addCoords=True)
    ids, _ = embed_conformers(molh, 3, seed=EMBED_SEED, prune_rmsd=PRUNE_RMSD)
    assert len(ids) == len(raw)
    for cid, c in zip(ids, raw):
        np.testing.assert_allclose(c.xyz, molh.GetConformer(cid).GetPositions(), atol=1e-4)
    # each relaxed conformer sits lower on the force field than the embedding it came
    # from (the first of each is the same embedding: pruning keeps the first)
    e_relaxed, e_raw = _force_field_energies(relaxed), _force_field_energies(raw)
    assert e_relaxed[0] < e_raw[0] - 1.0
    assert e_relaxed.max() < e_raw.max()
    assert {len(c.elements) for c in relaxed} == {molecule.n_atoms}
    again = generate_conformers(molecule, 3, minimize=True)
    for x, y in zip(relaxed, again):
        np.testing.assert_array_equal(x.xyz, y.xyz)        # seeded: the same ensemble


def test_conformers_without_mmff_parameters_are_relaxed_with_uff_and_say_so():
    from rdkit.Chem import rdForceFieldHelpers
    mol = embedded("OB(O)c1ccccc1CCO", "boronic")           # MMFF94 has no boron
    assert not rdForceFieldHelpers.MMFFHasAllMoleculeParams(mol)
    molecule = surfalign.Molecule.from_rdkit(mol)
    relaxed = generate_conformers(molecule, 2, minimize=True)
    raw = generate_conformers(molecule, 2)
    assert all("UFF" in " ".join(c.warnings) for c in relaxed)
    assert not any(c.warnings for c in raw)
    e_relaxed = _force_field_energies(relaxed, uff=True)
    assert e_relaxed[0] < _force_field_energies(raw, uff=True)[0]


# A DUD-E fabp4 decoy (ZINC55392567): a cage whose stereocentres no geometry satisfies;
# ETKDG retried it for hours and `surfalign prepare --conformers 10` of the set never
# finished.
UNEMBEDDABLE_CAGE = ("C#C[C@@]1([O-])[C@@H]2[C@]34[C@H]1[C@@H](c1ccccc1)N(CN([C@H]2c1ccccc1)"
                     "[C@@H]3c1ccccc1)[C@@H]4c1ccccc1")


def test_conformers_of_an_unembeddable_cage_stop_at_the_time_bound(monkeypatch):
    from surfalign import chem
    monkeypatch.setattr(chem, "EMBED_TIMEOUT", 2.0)
    mol = Chem.MolFromSmiles(UNEMBEDDABLE_CAGE)
    AllChem.Compute2DCoords(mol)
    conf = mol.GetConformer()           # a record's own coordinates: not flat, never used
    for i in range(mol.GetNumAtoms()):
        p = conf.GetAtomPosition(i)
        conf.SetAtomPosition(i, (p.x, p.y, 0.1 * (i % 3)))
    molecule = surfalign.Molecule.from_rdkit(mol, "ZINC55392567", add_hs=False)
    try:
        conformers = generate_conformers(molecule, 10)
    except surfalign.InputError as error:
        assert "within 2 s" in str(error) and "ZINC55392567" in str(error)
    else:                       # what was found within the bound is kept
        assert 1 <= len(conformers) <= 10


def test_gz_input_reads_as_plain(files, tmp_path):
    for name in ("library.sdf",):
        plain = files["library"]
        gz = tmp_path / (name + ".gz")
        gz.write_bytes(gzip.compress(plain.read_bytes()))
        a = list(surfalign.read_molecules(plain))
        b = list(surfalign.read_molecules(gz))
        assert [m.name for m in a] == [m.name for m in b]
        np.testing.assert_array_equal(a[3].xyz, b[3].xyz)
    smi = tmp_path / "two.smi.gz"
    smi.write_bytes(gzip.compress(b"CCO ethanol\nc1ccccc1 benzene\n"))
    assert [m.name for m in surfalign.read_molecules(smi)] == ["ethanol", "benzene"]
    mol2 = tmp_path / "two.mol2.gz"
    mol2.write_bytes(gzip.compress((DATA / "two_records.mol2").read_bytes()))
    assert len(list(surfalign.read_molecules(mol2))) == 2
    broken = tmp_path / "broken.sdf.gz"
    broken.write_bytes(gzip.compress(plain.read_bytes())[:-30])
    records = list(surfalign.read_molecules(broken))
    assert isinstance(records[-1], surfalign.RecordError) and records[-1].index is None


# ------------------------------------------------------------------ ranking

def test_screen_ranks_by_similarity(files):
    result = surfalign.screen(str(files["query"]), str(files["library"]), top=3, threads=2)
    hits = result.hits
    assert [h.rank for h in hits] == list(range(1, 7))
    sims = [h.similarity for h in hits]
    assert sims == sorted(sims, reverse=True)
    assert hits[0].name == "toluene" and hits[0].similarity > 0.8
    ethanol = next(h for h in hits if h.name == "ethanol")
    assert ethanol.n_conformers == 2 and ethanol.conformer in (0, 1)
    assert [h.pose is not None for h in hits] == [True] * 3 + [False] * 3
    pose = hits[0].mol()
    assert float(pose.GetProp("surfalign_similarity")) == pytest.approx(hits[0].similarity,
                                                                        abs=1e-6)


def test_hit_mol_lacked_the_screen_rank_and_conformers_the_cli_writes(files, tmp_path):
    """Hit.mol() (a notebook's hit) had the scores but not surfalign_screen_rank,
    surfalign_conformer and surfalign_query_conformer, which HITS.sdf has: the same
    hit was two different records."""
    result = surfalign.screen(str(files["query"]), str(files["library"]), top=2, threads=1)
    out = tmp_path / "hits.sdf"
    proc = run_surfalign("screen", files["query"], files["library"], "-o", out,
                         "--top", "2", "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    written = list(Chem.SDMolSupplier(str(out), removeHs=False))
    for hit, record in zip(result.top(2), written):
        mol = hit.mol()
        assert mol.GetProp("surfalign_screen_rank") == str(hit.rank)
        assert mol.GetProp("surfalign_conformer") == str(hit.conformer)
        assert mol.GetProp("surfalign_query_conformer") == str(hit.query_conformer)
        assert mol.GetPropsAsDict() == record.GetPropsAsDict()
    assert result.hits[-1].mol() is None and result.hits[-1].sdf_block() is None


def test_screen_ranks_by_tversky_when_asked(files):
    """rank_by_tversky (a fragment library against a larger query) ranks the library by
    the probe-weighted score, chooses each molecule's conformer by it and keeps the
    poses of the best by it; the default ranks by similarity."""
    by_tversky = surfalign.screen(str(files["query"]), str(files["library"]), top=3,
                                  threads=2, rank_by_tversky=True)
    hits = by_tversky.hits
    assert [h.rank for h in hits] == list(range(1, 7))
    tversky = [h.tversky for h in hits]
    assert tversky == sorted(tversky, reverse=True)
    assert [h.pose is not None for h in hits] == [True] * 3 + [False] * 3
    assert float(hits[0].mol().GetProp("surfalign_tversky")) == \
        pytest.approx(hits[0].tversky, abs=1e-6)
    # each molecule's best conformer by tversky: ethanol's two aligned alone
    ethanol = next(h for h in hits if h.name == "ethanol")
    records = [m for m in surfalign.read_molecules(files["library"]) if m.name == "ethanol"]
    query = next(surfalign.read_molecules(files["query"]))
    each = [surfalign.align(query, m, rank_by_tversky=True)[0].tversky for m in records]
    assert ethanol.tversky == pytest.approx(max(each), abs=1e-9)
    # the small molecules a toluene covers wholly score higher by tversky than by
    # similarity, so the two rankings differ
    by_similarity = surfalign.screen(str(files["query"]), str(files["library"]), threads=2)
    assert [h.name for h in by_similarity.hits] != [h.name for h in hits]


def test_best_conformer_is_the_best_alignment(files):
    """A molecule's score is the maximum over its conformers of aligning each alone."""
    result = surfalign.screen(str(files["query"]), str(files["library"]), threads=1)
    ethanol = next(h for h in result.hits if h.name == "ethanol")
    records = [m for m in surfalign.read_molecules(files["library"]) if m.name == "ethanol"]
    query = next(surfalign.read_molecules(files["query"]))
    each = [surfalign.align(query, m)[0].similarity for m in records]
    assert ethanol.similarity == pytest.approx(max(each), abs=1e-9)
    assert ethanol.conformer == int(np.argmax(each))


def test_surf_library_same_ranking_as_file(files):
    a = surfalign.screen(str(files["query"]), str(files["library"]), threads=2)
    b = surfalign.screen(str(files["query"]), str(files["surf"]), threads=1)
    assert [(h.name, h.conformer) for h in a] == [(h.name, h.conformer) for h in b]
    np.testing.assert_allclose([h.similarity for h in a], [h.similarity for h in b],
                               atol=1e-12)


@pytest.mark.parametrize("library", ["library", "surf"])
def test_two_threads_chunk_by_chunk_rank_and_pose_as_one_thread(files, library):
    """Two threads align the next chunk while the one before is finished (its poses
    chosen against the screen's top after the chunks before it): a chunk per molecule
    gives the ranking, best conformers and poses of the one-thread run."""
    runs = [surfalign.screen(str(files["query"]), str(files[library]), top=2, chunk=1,
                             threads=t) for t in (1, 2)]
    one, two = ([(h.name, h.rank, h.conformer, h.similarity, h.pose) for h in r.hits]
                for r in runs)
    assert one == two
    assert sum(pose is not None for *_, pose in two) == 2


def test_a_two_thread_screen_stopped_after_two_chunks_ranks_what_was_done(files):
    """Stopping a screen (a notebook's break, Ctrl-C) while the next chunk is queued
    keeps the chunks finished, ranked, and drops the chunk still being aligned."""
    run = Screen(str(files["query"]), str(files["surf"]), top=3, chunk=1, threads=2)
    chunks = run.run()
    done = [next(chunks), next(chunks)]
    chunks.close()              # as a broken loop, or Ctrl-C, leaves it
    result = run.result()
    assert not result.complete
    assert sorted(h.name for h in result.hits) == sorted(h.name for c in done
                                                         for h in c.hits)
    assert [h.rank for h in result.hits] == [1, 2]


@pytest.mark.parametrize("stop", [KeyboardInterrupt, OSError])
def test_two_threads_lost_the_chunk_being_aligned_when_reading_the_next_one_stopped(
        files, stop):
    """Two threads read the next chunk while the one before is aligned: when that read
    stopped (Ctrl-C, a file that cannot be read on), the chunk being aligned was
    dropped, which one thread had finished and given. It is now given first."""
    # one conformer each: a molecule's chunk is complete when the next record is read
    molecules = list({m.name: m for m in surfalign.read_molecules(str(files["library"]))
                      if m.name != "ethanol"}.values())[:3]

    def read(path, **reading):
        yield from molecules
        raise stop("stopped while reading")
    runs = []
    for threads in (1, 2):
        run = Screen(str(files["query"]), str(files["library"]), chunk=1, threads=threads,
                     read=read)
        done = []
        with pytest.raises(stop):
            for chunk in run.run():
                done.append(chunk)
        runs.append([(h.name, h.similarity) for c in done for h in c.hits])
    assert len(runs[0]) == 2      # the third's group was never complete
    assert runs[1] == runs[0]


@pytest.mark.parametrize("threads", ["1", "2"])
def test_read_error_of_the_next_chunk_was_reported_with_the_chunk_before(files, tmp_path,
                                                                        threads):
    """On two threads the next chunk is read while the one before is aligned: the read
    errors of its records were said before the chunk before's own errors (with its
    results, as if of it). Each chunk's read errors now come with it
    (ChunkResult.read_errors), in library order on any number of threads."""
    import h5py
    damaged = tmp_path / "damaged.surf"
    damaged.write_bytes(files["surf"].read_bytes())
    with h5py.File(damaged, "r+") as f:
        names = [n.decode() if isinstance(n, bytes) else n for n in f["conformers/name"][:]]
        phenol = names.index("phenol")      # its stored surface damaged: its chunk's error
        state = bytearray(f["conformers/state"][phenol])
        state[len(state) // 2] ^= 0xFF
        f["conformers/state"][phenol] = np.frombuffer(bytes(state), np.uint8)
    # the molecule after it, propane: rows that cannot be read, a read error of its chunk
    propane = names.index("propane")
    assert propane == phenol + 1
    with Library(damaged) as lib:
        block = lib.rows(propane, propane + 1)[0].molblock.encode()
    data = bytearray(damaged.read_bytes())
    at = data.find(block)
    assert at > 0 and data.find(block, at + 1) < 0
    data[at + len("propane") + 3] = 0xFF
    damaged.write_bytes(bytes(data))
    proc = run_surfalign("screen", files["query"], damaged, "--scores", tmp_path / "s.csv",
                         "--chunk", "1", "--threads", threads, "--quiet")
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2, proc.stderr
    assert f"(phenol): conformer 0: its prepared surface in the library {damaged} does " \
        "not read back" in lines[0], proc.stderr
    assert f"damaged library: conformers {propane + 1}-{propane + 1} cannot be read" \
        in lines[1], proc.stderr


def _broken_read_runs(files, n_read: int, scheduler=None):
    """A Screen, chunk 1, reading the library's first n_read molecules (one conformer
    each) and then an I/O error; the chunks it gave before raising."""
    molecules = list({m.name: m for m in surfalign.read_molecules(str(files["library"]))
                      if m.name != "ethanol"}.values())[:n_read]

    def read(path, **reading):
        yield from molecules
        raise OSError(5, "Input/output error")
    run = Screen(str(files["query"]), str(files["library"]), chunk=1, read=read,
                 **({"scheduler": scheduler} if scheduler else {"threads": 2}))
    done = []
    with pytest.raises(OSError):
        for chunk in run.run():
            done.append(chunk)
    # the last molecule's group is never complete (the read raises before the record
    # after it): the chunks before it are given, its own is not read
    assert sorted(h.name for c in done for h in c.hits) == \
        sorted(m.name for m in molecules[:-1])
    last = molecules[-2]
    assert run.read_stopped_at == (
        f"reading library chunk {n_read}, after molecule {n_read - 1}, {last.source} record "
        f"{last.index + 1} ({last.name})")
    assert [h.rank for h in run.result().hits] == list(range(1, n_read))


def _cli_screen_reading_through(files, tmp_path, reader: str, *args, quiet=True):
    """`surfalign screen QUERY LIBRARY --scores s.csv --quiet ARGS` (without --quiet
    when not quiet), run in a subprocess whose library records pass through `reader`,
    the source of a generator function broken(records)."""
    script = textwrap.dedent("""
        import sys
        import surfalign
        from surfalign.cli import main, screen
        """) + textwrap.dedent(reader) + textwrap.dedent(f"""
        def noted_reader(reporter):
            def read(path, **reading):
                records = surfalign.read_molecules(path, **reading)
                return records if path != {str(files["library"])!r} else broken(records)
            return read
        screen.noted_reader = noted_reader
        sys.exit(main(["screen", {str(files["query"])!r}, {str(files["library"])!r},
                       "--scores", {str(tmp_path / "s.csv")!r},
                       *{(["--quiet"] if quiet else []) + [str(a) for a in args]!r}]))
        """)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)


def test_a_chunk_that_cannot_be_read_was_not_named_and_a_cluster_lost_the_chunks_before(
        files, tmp_path):
    """A read that raises (an I/O error) part way: the message named neither the chunk
    that could not be read nor where; the CLI now says "reading library chunk N, after
    molecule M, FILE record I (name)", and the chunks before it are given whole, also
    from a Dask cluster (which lost the chunk it had finished and those in flight)."""
    _broken_read_runs(files, 3)
    # the command line's one line names it
    proc = _cli_screen_reading_through(files, tmp_path, """
        def broken(records):
            for k, record in enumerate(records):
                if k == 4:
                    raise OSError(5, "Input/output error")
                yield record
        """, "--chunk", "1", "--threads", "2")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0] == ("surfalign screen: error: reading library chunk 3, after molecule 2, "
                        f"{files['library']} record 2 (ethanol): [Errno 5] Input/output "
                        "error"), proc.stderr
    assert "stopped after 2 library molecules" in lines[-1], proc.stderr
    with open(tmp_path / "s.csv", newline="") as f:
        assert sorted(r["name"] for r in csv.DictReader(f)) == ["ethanol", "toluene"]


    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        _broken_read_runs(files, 3, client)


def test_a_cluster_lost_every_chunk_it_had_sent_when_the_library_failed_while_filling(files):
    """The Dask path sends up to 2 chunks per worker thread before it takes results; a
    read that failed while those were being sent dropped every chunk sent, where the
    local screen gives them (a library that breaks in its first chunks gave nothing)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        _broken_read_runs(files, 2, client)          # fails reading the second of two


def _interrupted_runs(files, n_read: int, scheduler=None, threads: int = 1):
    """The names of the chunks a Screen (chunk 1) gave before a Ctrl-C that came while
    reading the library's molecule n_read + 1 (one conformer each); on a cluster, once
    every task it was sent had finished there."""
    molecules = list({m.name: m for m in surfalign.read_molecules(str(files["library"]))
                      if m.name != "ethanol"}.values())[:n_read]

    def read(path, **reading):
        yield from molecules
        deadline = time.monotonic() + 120
        while scheduler is not None and time.monotonic() < deadline and \
                any(f.status != "finished" for f in scheduler.futures.values()):
            time.sleep(0.02)
        raise KeyboardInterrupt
    run = Screen(str(files["query"]), str(files["library"]), chunk=1, read=read,
                 **({"scheduler": scheduler} if scheduler else {"threads": threads}))
    done = []
    with pytest.raises(KeyboardInterrupt):
        for chunk in run.run():
            done.append(chunk)
    assert [h.rank for h in run.result().hits] == list(range(1, len(done) + 1))
    return sorted(h.name for c in done for h in c.hits)


def test_ctrl_c_while_a_cluster_was_sent_its_first_chunks_lost_those_it_had_finished(files):
    """The Dask path sends up to 2 chunks per worker thread before it takes results: a
    Ctrl-C while those were being sent (reading the library) dropped every chunk sent,
    finished or not, and one later gave only the chunk just taken, dropping others the
    cluster had finished. Every chunk finished is now given at any moment, as a local
    screen gives every chunk read before the one being read."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        # 2: while sending the first two chunks; 4: while reading the chunk after them
        for n_read in (2, 4):
            expected = sorted(m for m in _interrupted_runs(files, n_read, threads=1))
            assert len(expected) == n_read - 1      # the last molecule's is never read
            assert _interrupted_runs(files, n_read, threads=2) == expected
            assert _interrupted_runs(files, n_read, client) == expected


def test_ctrl_c_just_after_a_cluster_s_chunk_was_taken_gave_that_chunk_twice(tmp_path):
    """The Dask path took a chunk's result, then struck its future off those in flight:
    a Ctrl-C between the two gave that chunk twice (as the one taken and as one the
    cluster had finished). The future taken is what is tracked now: a Ctrl-C at any
    line of the loop that takes the results gives no chunk twice."""
    import inspect
    distributed = pytest.importorskip("distributed")
    from surfalign.screen import _dask_chunks
    library = tmp_path / "lib.smi"
    library.write_text("CCO ethanol\nCCN ethylamine\nCCC propane\n")
    query = surfalign.Molecule.from_rdkit(embedded("CCO", "q"))
    code = _dask_chunks.__code__
    source, first = inspect.getsourcelines(_dask_chunks)
    start = first + next(i for i, line in enumerate(source) if "for future in pending:" in line)
    end = first + next(i for i, line in enumerate(source) if "except KeyboardInterrupt:" in line)
    struck = set()                  # the lines a Ctrl-C came at
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        for line in range(start + 1, end):
            def trace(frame, event, arg, line=line):
                if frame.f_code is not code:
                    return None

                def local(frame, event, arg):
                    if event == "line" and frame.f_lineno == line:
                        sys.settrace(None)
                        struck.add(line)
                        raise KeyboardInterrupt
                    return local
                return local
            run = Screen(query, str(library), chunk=1, scheduler=client)
            done = []
            sys.settrace(trace)
            try:
                for chunk in run.run():
                    done.append(chunk)
            except KeyboardInterrupt:
                pass
            finally:
                sys.settrace(None)
            names = [h.name for c in done for h in c.hits]
            assert len(names) == len(set(names)), (line, names)
    taking = first + next(i for i, text in enumerate(source) if "del sent[future]" in text)
    assert taking in struck and len(struck) >= 5, sorted(struck)


def test_query_conformers_of_an_xyzr_query_asked_for_the_library_as_sdf(files, tmp_path):
    """--query-conformers of a query without bonds (XYZR) was refused with "give the
    library as SDF, MOL2 or SMILES": the library was not what lacked them."""
    xyzr = tmp_path / "atom.xyzr"
    xyzr.write_text("0 0 0 1.7\n")
    proc = run_surfalign("screen", xyzr, files["library"], "--query-conformers", "2",
                         "--scores", tmp_path / "s.csv")
    assert proc.returncode == 2 and not (tmp_path / "s.csv").exists()
    assert_one_line(proc.stderr, f"query {xyzr} record 1 (atom): conformers need bonds: "
                                 "give the molecule as SDF, MOL2 or SMILES")


def test_conformers_beyond_what_etkdg_can_hold_were_an_internal_overflow_error(files,
                                                                             tmp_path):
    """--conformers 99999999999 (prepare, screen) stopped with "internal error:
    OverflowError: bad numeric conversion" from RDKit, and 10**8 would fill the memory:
    K is bounded (conformers.MAX_CONFORMERS) where it is given, on the command line and
    in the API, before any work."""
    from surfalign.conformers import MAX_CONFORMERS
    big = str(10**11)
    for command in (["screen", files["query"], files["library"], "--scores",
                     tmp_path / "s.csv", "--conformers", big],
                    ["screen", files["query"], files["library"], "--scores",
                     tmp_path / "s.csv", "--query-conformers", big],
                    ["prepare", files["library"], "-o", tmp_path / "l.surf",
                     "--conformers", big]):
        proc = run_surfalign(*command)
        assert proc.returncode == 2, proc.stderr
        assert_one_line(proc.stderr, f"must be at most {MAX_CONFORMERS}, got {big}")
    assert os.listdir(tmp_path) == []
    mol = surfalign.Molecule.from_rdkit(embedded("CCO", "ethanol"))
    for call in (lambda: surfalign.generate_conformers(mol, 10**11),
                 lambda: surfalign.screen(mol, [mol], conformers=MAX_CONFORMERS + 1),
                 lambda: surfalign.prepare_library([str(files["library"])],
                                                   str(tmp_path / "l.surf"),
                                                   conformers=10**11)):
        with pytest.raises(ValueError, match=f"must be at most {MAX_CONFORMERS}, not"):
            call()
    assert not (tmp_path / "l.surf").exists()


def test_query_conformers_take_the_best(files):
    q = embedded("Cc1ccccc1", "query_toluene", seed=3)
    one = surfalign.screen(q, str(files["surf"]))
    two = surfalign.screen([q, embedded("CCO", "second")], str(files["surf"]))
    assert two.n_query_conformers == 2
    for h2 in two.hits:
        h1 = next(h for h in one.hits if h.name == h2.name)
        assert h2.similarity >= h1.similarity - 1e-12
    ethanol = next(h for h in two.hits if h.name == "ethanol")
    assert ethanol.query_conformer == 1


def test_bad_records_reported_rest_ranked(files, tmp_path):
    text = files["library"].read_text()
    blocks = text.split("$$$$\n")
    bad = blocks[3].replace("V2000", "V2000", 1).split("\n")
    bad[4] = "    nan    0.0000    0.0000 C   0  0  0  0  0  0  0  0  0  0  0  0"
    blocks.insert(4, "\n".join(["broken"] + bad[1:]))
    path = tmp_path / "with_bad.sdf"
    path.write_text("$$$$\n".join(blocks))
    result = surfalign.screen(str(files["query"]), str(path))
    assert any(e.name == "broken" for e in result.errors)
    ranked = [h for h in result.hits if h.rank is not None]
    assert {h.name for h in ranked} >= {n for n, _ in LIBRARY_SMILES}


# ------------------------------------------------------------------ Dask

def test_dask_local_cluster_same_ranking(files):
    distributed = pytest.importorskip("distributed")
    local = surfalign.screen(str(files["query"]), str(files["library"]), chunk=2, top=3)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = surfalign.screen(str(files["query"]), str(files["library"]), chunk=2,
                                  top=3, scheduler=client)
        by_address = surfalign.screen(str(files["query"]), str(files["surf"]), chunk=2,
                                      top=3, scheduler=cluster.scheduler_address)
    for other in (remote, by_address):
        assert [(h.rank, h.name, h.conformer) for h in other] == \
            [(h.rank, h.name, h.conformer) for h in local]
        np.testing.assert_allclose([h.similarity for h in other],
                                   [h.similarity for h in local], atol=1e-12)
        assert [h.pose is not None for h in other] == [h.pose is not None for h in local]


def test_missing_dask_is_one_line(files, tmp_path):
    script = ("import sys; sys.modules['distributed'] = None\n"
              "from surfalign.cli import main\n"
              f"sys.exit(main(['screen', {str(files['query'])!r}, {str(files['surf'])!r}, "
              f"'--scores', {str(tmp_path / 's.csv')!r}, '--scheduler', 'tcp://127.0.0.1:1']))")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "dask.distributed", "pip install")


def test_cli_screen_scheduler_address_that_is_not_one_is_one_line(files, tmp_path):
    """--scheduler with no port stopped with an internal error (Dask's ValueError), and
    a cluster the screen could not reach was said twice."""
    pytest.importorskip("distributed")
    scores = tmp_path / "s.csv"
    proc = run_surfalign("screen", files["query"], files["surf"], "--scores", scores,
                         "--scheduler", "nonsense")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "'nonsense' is not a Dask scheduler address",
                    "nothing written")
    assert not scores.exists()


# ------------------------------------------------------------------ command line

def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_cli_prepare_and_screen(files, tmp_path):
    gz = tmp_path / "library.sdf.gz"
    gz.write_bytes(gzip.compress(files["library"].read_bytes()))
    surf = tmp_path / "lib.surf"
    proc = run_surfalign("prepare", gz, "-o", surf, "--threads", "2")
    assert proc.returncode == 0, proc.stderr
    assert "6 molecules, 7 conformers added" in proc.stdout
    hits, scores = tmp_path / "hits.sdf", tmp_path / "scores.csv"
    proc = run_surfalign("screen", files["query"], surf, "-o", hits, "--scores", scores,
                         "--top", "2", "--threads", "2")
    assert proc.returncode == 0, proc.stderr
    rows = read_csv(scores)
    assert list(rows[0]) == list(CSV_COLUMNS)
    assert [int(r["rank"]) for r in rows] == list(range(1, 7))
    assert rows[0]["name"] == "toluene"
    assert [float(r["similarity"]) for r in rows] == \
        sorted((float(r["similarity"]) for r in rows), reverse=True)
    poses = [m for m in Chem.SDMolSupplier(str(hits), removeHs=False)]
    assert [p.GetProp("_Name") for p in poses] == [r["name"] for r in rows[:2]]
    assert poses[0].GetProp("surfalign_screen_rank") == "1"
    assert float(poses[0].GetProp("surfalign_similarity")) == \
        pytest.approx(float(rows[0]["similarity"]), abs=1e-5)
    assert not (tmp_path / "scores.csv.partial").exists()
    # the same from the molecule file (prepared on the fly) ranks the same
    scores2 = tmp_path / "scores2.csv"
    proc = run_surfalign("screen", files["query"], gz, "--scores", scores2)
    assert proc.returncode == 0, proc.stderr
    assert [r["name"] for r in read_csv(scores2)] == [r["name"] for r in rows]
    # the output rule: nothing is replaced without --overwrite, before any work
    before = scores.read_bytes()
    proc = run_surfalign("screen", files["query"], surf, "--scores", scores)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "exists", "--overwrite")
    assert scores.read_bytes() == before


def test_cli_screen_rank_by_tversky(files, tmp_path):
    scores = tmp_path / "scores.csv"
    proc = run_surfalign("screen", files["query"], files["surf"], "--scores", scores,
                         "--rank-by-tversky", "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    rows = read_csv(scores)
    assert [int(r["rank"]) for r in rows] == list(range(1, 7))
    assert [float(r["tversky"]) for r in rows] == \
        sorted((float(r["tversky"]) for r in rows), reverse=True)


def test_cli_screen_explicit_default_probe_against_a_library_of_another_is_refused(
        files, tmp_path):
    """`--probe 1.4` (the default value, given) against a .surf prepared at 1.2 was
    taken for "not given" and silently screened at the library's 1.2."""
    library = tmp_path / "lib.smi"
    library.write_text("CCO ethanol\nc1ccccc1C toluene\n")
    surf = tmp_path / "probe12.surf"
    assert surfalign.prepare_library([str(library)], str(surf), threads=1,
                                     probe_radius=1.2)["errors"] == 0
    default = surfalign.prepare_defaults()["probe_radius"]
    proc = run_surfalign("screen", files["query"], surf, "--scores", tmp_path / "a.csv",
                         "--probe", str(default), "--threads", "1")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "prepared with probe_radius=1.2")
    proc = run_surfalign("screen", files["query"], surf, "--scores", tmp_path / "b.csv",
                         "--threads", "1")
    assert proc.returncode == 0, proc.stderr


def test_screen_query_above_max_atoms_is_refused_as_the_library_is(tmp_path):
    """--max-atoms refused library records but not the query: a protein given as the
    query was prepared and screened (seconds per alignment, meaningless)."""
    query = write_sdf(tmp_path / "query.sdf", [embedded("Cc1ccccc1", "query_toluene")])
    library = tmp_path / "lib.smi"
    library.write_text("CCO ethanol\n")            # 9 atoms; the query 15
    proc = run_surfalign("screen", query, library, "--scores", tmp_path / "a.csv",
                         "--max-atoms", "12", "--threads", "1")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "query ", "record 1 (query_toluene): 15 atoms",
                    "more than --max-atoms 12")
    assert not (tmp_path / "a.csv").exists()
    with pytest.raises(surfalign.InputError, match="more than max_atoms=12"):
        surfalign.screen(str(query), str(library), max_atoms=12, threads=1)
    proc = run_surfalign("screen", query, library, "--scores", tmp_path / "b.csv",
                         "--max-atoms", "15", "--threads", "1")
    assert proc.returncode == 0, proc.stderr


def test_screen_query_list_of_files_is_read_with_the_screen_s_reading_options(tmp_path):
    """A query given as a list of files (its conformers) was read with the default
    reading options, whatever the screen was given: here max_atoms was ignored."""
    query = write_sdf(tmp_path / "query.sdf", [embedded("Cc1ccccc1", "query_toluene")])
    small = tmp_path / "small.smi"
    small.write_text("CCO ethanol\n")              # 9 atoms; the toluene 15
    with pytest.raises(surfalign.InputError, match="query_toluene.*more than max_atoms=12"):
        surfalign.screen([str(small), str(query)], str(small), max_atoms=12, threads=1)
    result = surfalign.screen([str(small), str(query)], str(small), max_atoms=15, threads=1)
    assert result.n_query_conformers == 2


def test_cli_screen_bad_record_exit_1(files, tmp_path):
    path = tmp_path / "lib.smi"
    path.write_text("CCO ethanol\nC1CC bad_ring\nc1ccccc1C toluene\n")
    scores = tmp_path / "s.csv"
    # --quiet: the SMILES' embedding and hydrogens are notes; the error is still said
    proc = run_surfalign("screen", files["query"], path, "--scores", scores, "--quiet")
    assert proc.returncode == 1, proc.stderr
    assert "bad_ring" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    rows = read_csv(scores)
    assert [(r["name"], r["rank"]) for r in rows] == \
        [("toluene", "1"), ("ethanol", "2"), ("bad_ring", "")]
    assert "SMILES" in rows[2]["error"]


@pytest.mark.parametrize("threads", ["1", "2"])
def test_cli_screen_interrupted_writes_what_was_done(files, tmp_path, threads):
    """SIGINT during a screen (one molecule per chunk, slowed by conformer generation;
    on two threads with the next chunk queued): SCORES.csv and HITS.sdf are written,
    ranked, for the molecules done; no .partial."""
    lib = tmp_path / "many.smi"
    lib.write_text("".join(f"{'C' * (3 + k % 5)}O{'C' * (k % 4)} m{k}\n" for k in range(60)))
    scores, hits = tmp_path / "s.csv", tmp_path / "h.sdf"
    from conftest import surfalign_command
    proc = subprocess.Popen([*surfalign_command(), "screen", str(files["query"]), str(lib),
                             "--scores", str(scores), "-o", str(hits), "--chunk", "1",
                             "--conformers", "3", "--threads", threads],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            # Ctrl-C as in a shell: a Dask cluster started by an earlier
                            # test leaves this process ignoring SIGINT, which a child
                            # would inherit
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    partial = tmp_path / "s.csv.partial"
    import time
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if partial.exists() and len(partial.read_text().splitlines()) >= 3:
            break
        time.sleep(0.1)
    # RDKit's ETKDG takes over SIGINT while it embeds and, when the signal lands just as
    # it finishes, drops it without a word (README, Limitations): like a user, press
    # Ctrl-C again while the run goes on
    while proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=0.5)
        except subprocess.TimeoutExpired:
            pass
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (proc.returncode, err)
    rows = read_csv(scores)
    assert 2 <= len(rows) < 60
    assert [int(r["rank"]) for r in rows] == list(range(1, len(rows) + 1))
    assert not partial.exists()
    assert len(list(Chem.SDMolSupplier(str(hits)))) >= 2
    assert "interrupted" in err


def test_cli_screen_interrupted_before_any_molecule_was_scored_said_nothing(files, tmp_path):
    """Ctrl-C (or SIGTERM) before the first chunk was done exited 130 (143) without a
    word: neither that it was interrupted nor that nothing was written."""
    proc = _cli_screen_reading_through(files, tmp_path, """
        def broken(records):
            raise KeyboardInterrupt
            yield
        """)
    assert proc.returncode == 130, proc.stderr
    assert_one_line(proc.stderr, "surfalign screen: interrupted before any library "
                                 "molecule was scored: nothing written")
    assert os.listdir(tmp_path) == []


def test_a_partial_file_left_by_a_killed_screen_was_refused_as_if_the_user_named_it(
        files, tmp_path):
    """A screen killed outright (SIGKILL) leaves SCORES.csv.partial; the next run was
    refused with "cannot write s.csv.partial: it exists; give a new name", a file the
    user never named. It now says what the file is and what to do with it."""
    (tmp_path / "s.csv.partial").write_text("rank,name\n")
    proc = run_surfalign("screen", files["query"], files["library"], "--scores",
                         tmp_path / "s.csv")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, f"cannot write {tmp_path / 's.csv'}: "
                                 f"{tmp_path / 's.csv.partial'} exists, the unranked rows "
                                 "of a screen killed before it could rank them")
    assert os.listdir(tmp_path) == ["s.csv.partial"]


def test_cli_prepare_bad_record_reported_stored_and_not_retried(tmp_path):
    lib = tmp_path / "lib.smi"
    lib.write_text("CCO ethanol\nC1CC bad_ring\nCCC propane\n")
    surf = tmp_path / "lib.surf"
    proc = run_surfalign("prepare", lib, "-o", surf, "--quiet")
    assert proc.returncode == 1
    assert_one_line(proc.stderr, "record 2 (bad_ring)", "SMILES")
    with Library(str(surf)) as l:
        assert [r.name for r in l.rows()] == ["ethanol", "propane"]
        (error,) = l.errors()
        assert error.index == 1 and error.name == "bad_ring"
    proc = run_surfalign("prepare", lib, "-o", surf)       # continued: nothing to do
    assert proc.returncode == 0, proc.stderr               # no failure of this run's
    assert "3 records already stored" in proc.stdout
    assert "bad_ring" not in proc.stderr                   # not tried or reported again


def test_prepare_of_an_unkekulizable_record_printed_rdkit_s_raw_message(tmp_path):
    """Storing the mol block of a record read unsanitised printed RDKit's
    "Can't kekulize mol" as a line of its own, naming neither file nor record."""
    surf = tmp_path / "lib.surf"
    source = DATA / "cyclopentadienyl_unkekulizable.mol2"
    proc = run_surfalign("prepare", source, "-o", surf)
    assert proc.returncode == 0, proc.stderr
    assert all(f"{source} record 1" in line for line in proc.stderr.splitlines())
    with Library(str(surf)) as lib:
        (row,) = lib.rows()
        assert Chem.MolFromMolBlock(row.molblock, sanitize=False).GetNumAtoms() == 10


def test_library_row_of_a_record_read_unsanitised_lost_its_aromatic_atoms(tmp_path):
    """A library row's mol block of a MOL2 record read unsanitised keeps its aromatic
    bonds, but read back unsanitised its atoms were not aromatic, as the MOL2 types had
    them: a library prepared again from the rows, and the hits' molecules, had other
    classes than the record. They are flagged as the record's were."""
    import surfalign
    surf = tmp_path / "lib.surf"
    source = DATA / "cyclopentadienyl_unkekulizable.mol2"
    assert run_surfalign("prepare", source, "-o", surf).returncode == 0
    (record,) = surfalign.read_molecules(str(source))
    with Library(str(surf)) as lib:
        (row,) = lib.rows()
        _, mol = row.record()
    aromatic = [a.GetIsAromatic() for a in record.mol.GetAtoms()]
    assert any(aromatic)
    assert [a.GetIsAromatic() for a in mol.GetAtoms()] == aromatic


@pytest.mark.parametrize("command", ["align", "screen"])
def test_matching_option_out_of_range_was_blamed_on_the_reference_or_an_internal_error(
        command, tmp_path):
    """--d-max 0 was said by align as a fault of the reference record ("reference x.sdf
    record 1 (q): d_max must be ...") after reading it, and by screen as an "internal
    error" in the middle of the run. It is a usage error, said before any work."""
    query = write_sdf(tmp_path / "q.sdf", [embedded("CCO", "q")])
    library = write_sdf(tmp_path / "lib.sdf", [embedded("CCC", "propane")])
    for option in (["--d-max", "0"], ["--clique-min", "2"]):
        proc = run_surfalign(command, query, library, *option)
        assert proc.returncode == 2, proc.stderr
        name = option[0][2:].replace("-", "_")
        assert_one_line(proc.stderr, f"surfalign {command}: {name} must be")
        assert "reference" not in proc.stderr and "internal error" not in proc.stderr


@pytest.mark.parametrize("command", ["prepare", "screen"])
def test_prepare_and_screen_did_not_say_that_hydrogens_were_added(command, tmp_path):
    """align, multi, surface and points say once per file that hydrogens were added (or
    coordinates embedded, or a record read unsanitised), as the README promises;
    prepare and screen, which read their files themselves, said none of it."""
    bare = tmp_path / "no_hydrogens.sdf"
    mol = Chem.RemoveHs(embedded("CC(=O)Oc1ccccc1C(=O)O", "aspirin"))
    with Chem.SDWriter(str(bare)) as w:
        w.write(mol)
    smiles = tmp_path / "lib.smi"
    smiles.write_text("CCO ethanol\nCCC propane\n")
    unkekulizable = DATA / "cyclopentadienyl_unkekulizable.mol2"
    inputs = [bare, smiles, unkekulizable]
    if command == "prepare":
        proc = run_surfalign("prepare", *inputs, "-o", tmp_path / "lib.surf")
    else:
        query = write_sdf(tmp_path / "q.sdf", [embedded("CCO", "q")])
        proc = run_surfalign("screen", query, *inputs)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert f"surfalign: {bare}: hydrogens added with 3D coordinates to the molecule " \
        "(--no-add-hs keeps the file as it is)" in lines
    assert f"surfalign: {smiles}: 2 of 2 records embedded in 3D with ETKDG (fixed seed)" \
        in lines
    assert any(line.startswith(f"surfalign: {unkekulizable} record 1 (cyclopentadienyl): "
                               "RDKit could not sanitise it") for line in lines)


def test_cli_prepare_of_a_library_of_one_conformer_is_stored(files, tmp_path):
    """A chunk of exactly one conformer (a one-molecule library, or the last chunk of
    one) stopped prepare with an internal error: h5py read the one state as 2-D."""
    lib = tmp_path / "one.smi"
    lib.write_text("CCO ethanol\n")
    surf = tmp_path / "one.surf"
    proc = run_surfalign("prepare", lib, "-o", surf)
    assert proc.returncode == 0, proc.stderr
    with Library(str(surf)) as l:
        (row,) = l.rows()
        assert row.name == "ethanol" and row.n_points > 0
        assert len(row.surface().descriptor.points) == row.n_points


def test_screen_of_a_library_file_keeps_its_bad_records_as_rows_of_the_scores(files, tmp_path):
    """A record prepare could not prepare is stored as an error; screening the .surf
    left it out of the scores while screening the molecule file gave it a row (one row
    per library molecule, failed ones last without a rank). A bad conformer beside good
    ones of its molecule is only reported, in both."""
    lib = tmp_path / "lib.smi"
    lib.write_text("CCO ethanol\nC1CC bad_ring\nCCC propane\n")
    surf = tmp_path / "lib.surf"
    surfalign.prepare_library([str(lib)], str(surf))
    from_file = surfalign.screen(str(files["query"]), str(lib))
    from_surf = surfalign.screen(str(files["query"]), str(surf))
    for result in (from_file, from_surf):
        assert [(h.name, h.rank) for h in result.hits][-1] == ("bad_ring", None)
        assert [h.name for h in result.hits if h.rank] == \
            [h.name for h in from_file.hits if h.rank]
        assert [e.name for e in result.errors] == ["bad_ring"]
    failed = from_surf.hits[-1]
    assert failed.index == 1 and "SMILES" in failed.error
    conformers = tmp_path / "conformers.sdf"
    ethanol = embedded("CCO", "ethanol", n_confs=2)
    write_sdf(conformers, [ethanol])
    text = conformers.read_text().split("$$$$\n")
    lines = text[1].split("\n")
    lines[4] = "    nan    0.0000    0.0000 C   0  0  0  0  0  0  0  0  0  0  0  0"
    text[1] = "\n".join(lines)
    conformers.write_text("$$$$\n".join(text))
    surf2 = tmp_path / "conformers.surf"
    surfalign.prepare_library([str(conformers)], str(surf2))
    result = surfalign.screen(str(files["query"]), str(surf2))
    assert [(h.name, h.rank) for h in result.hits] == [("ethanol", 1)]
    assert len(result.errors) == 1


def test_cli_prepare_and_screen_refuse_what_is_not_a_library(files, tmp_path):
    not_lib = tmp_path / "x.surf"
    not_lib.write_text("hello\n")
    proc = run_surfalign("prepare", files["library"], "-o", not_lib)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "not a surfalign library", "--overwrite")
    assert not_lib.read_text() == "hello\n"
    import h5py
    import shutil
    old = tmp_path / "old.surf"
    shutil.copy(files["surf"], old)
    with h5py.File(old, "r+") as f:
        f.attrs["format_version"] = 0
    proc = run_surfalign("screen", files["query"], old, "--scores", tmp_path / "s.csv")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "format version 0", "prepare the library again")
    proc = run_surfalign("prepare", files["library"], "-o", tmp_path / "lib.txt")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, ".surf")


def _interrupt_soon(seconds=0.3):
    import threading
    import time

    def fire():
        time.sleep(seconds)
        os.kill(os.getpid(), signal.SIGINT)
    threading.Thread(target=fire, daemon=True).start()


LONG_CHAIN = "C" * 24 + "O" + "C" * 24 + "N" + "C" * 16


def test_ctrl_c_during_conformer_generation_stops_the_run():
    """RDKit's embedding catches SIGINT itself and returns no conformer: that must stop
    the run as Ctrl-C, not be taken for a molecule ETKDG cannot embed."""
    molecule = surfalign.Molecule.from_rdkit(embedded("C" * 12 + "O" + "C" * 12, "chain"))
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _interrupt_soon()
        with pytest.raises(KeyboardInterrupt):
            generate_conformers(molecule, 300)
    finally:
        signal.signal(signal.SIGINT, previous)


def test_ctrl_c_during_smiles_embedding_stops_the_run(tmp_path):
    path = tmp_path / "chain.smi"
    path.write_text("".join(f"{LONG_CHAIN} chain{k}\n" for k in range(200)))
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _interrupt_soon()
        with pytest.raises(KeyboardInterrupt):
            for record in surfalign.read_molecules(path):
                assert not isinstance(record, surfalign.RecordError), record
    finally:
        signal.signal(signal.SIGINT, previous)


# ------------------------------------------------------------------ bugs found in review

def _damaged_gzip(text: bytes) -> bytes:
    """A gzip file whose deflate stream is damaged a little way in (zlib.error when read,
    not the OSError or EOFError of a truncated file)."""
    data = bytearray(gzip.compress(text, compresslevel=9))
    for k in range(40, min(len(data) - 10, 60)):
        data[k] ^= 0xFF
    return bytes(data)


def test_corrupt_gz_library_is_one_line_error(files, tmp_path):
    """A damaged .gz raised zlib.error, which escaped every reader's error handling: the
    screen ended as an internal error naming no file."""
    lines = "".join(f"{'C' * (2 + k % 6)}O m{k}\n" for k in range(200)).encode()
    broken = tmp_path / "broken.smi.gz"
    broken.write_bytes(_damaged_gzip(lines))
    records = list(surfalign.read_molecules(broken))
    assert isinstance(records[-1], surfalign.RecordError) and records[-1].index is None
    assert "broken.smi.gz" in str(records[-1])
    scores = tmp_path / "s.csv"
    proc = run_surfalign("screen", files["query"], broken, "--scores", scores)
    assert proc.returncode in (1, 2), proc.stderr
    assert "Traceback" not in proc.stderr and "internal error" not in proc.stderr
    assert "broken.smi.gz" in proc.stderr
    assert not (tmp_path / "s.csv.partial").exists()


def test_screen_of_unnamed_rdkit_mols_keeps_them_apart(files):
    """surfalign.screen(query, [mol, mol, ...]) took unnamed RDKit Mols (all
    "molecule_1", index 0) for conformers of one molecule."""
    mols = [embedded(s, n) for n, s in LIBRARY_SMILES[:3]]
    for mol in mols:
        mol.ClearProp("_Name")
    result = surfalign.screen(files["query"], mols)
    assert len(result.hits) == 3
    assert sorted(h.index for h in result.hits) == [0, 1, 2]
    assert len({h.name for h in result.hits}) == 3
    assert all(h.n_conformers == 1 for h in result.hits)


def test_bug_screen_of_a_library_that_no_record_of_could_be_read_wrote_scores_of_errors(
        files, tmp_path):
    # the failed records' rows made the result look non-empty: exit 1, a SCORES.csv of
    # errors alone and an empty HITS.sdf; nothing readable is exit 2 with nothing written
    path = tmp_path / "bad.smi"
    path.write_text("C1CC bad_ring\nC(C)(C)(C)(C)C pentavalent\n")
    hits, scores = tmp_path / "hits.sdf", tmp_path / "scores.csv"
    proc = run_surfalign("screen", files["query"], path, "-o", hits, "--scores", scores)
    assert proc.returncode == 2, proc.stderr
    assert "no readable library molecule" in proc.stderr
    assert sorted(os.listdir(tmp_path)) == ["bad.smi"]


def test_bug_screen_top_0_with_hits_sdf_wrote_an_empty_sdf(files, tmp_path):
    # --top 0 asks for the scores alone: an -o that could hold no pose is a usage error
    # before any work, and the scores alone are still written without -o
    hits, scores = tmp_path / "hits.sdf", tmp_path / "scores.csv"
    proc = run_surfalign("screen", files["query"], files["library"], "--top", "0",
                         "-o", hits, "--scores", scores)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "--top 0", str(hits))
    assert not hits.exists() and not scores.exists()
    proc = run_surfalign("screen", files["query"], files["library"], "--top", "0",
                         "--scores", scores)
    assert proc.returncode == 0, proc.stderr
    assert len(read_csv(scores)) == len(LIBRARY_SMILES) and not hits.exists()


def test_bug_prepare_of_no_readable_record_left_a_surf_that_a_second_run_continued(
        tmp_path):
    # the .surf of errors alone stayed behind (exit 2 said "nothing readable"), and the
    # same command with --embed then skipped the drawing as already stored
    drawing = tmp_path / "drawing.sdf"
    drawing.write_text(Chem.MolToMolBlock(Chem.MolFromSmiles("CC(=O)Oc1ccccc1C(=O)O")))
    surf = tmp_path / "lib.surf"
    proc = run_surfalign("prepare", drawing, "-o", surf)
    assert proc.returncode == 2 and "nothing written" in proc.stderr, proc.stderr
    assert not surf.exists()
    proc = run_surfalign("prepare", drawing, "-o", surf, "--embed")
    assert proc.returncode == 0, proc.stderr
    with Library(str(surf)) as lib:
        assert len(lib) == 1


@pytest.mark.parametrize("option", [{"conformers": -1}, {"chunk": 0}, {"threads": -1}])
def test_bug_prepare_library_took_negative_conformers_and_chunk_0(files, tmp_path, option):
    # conformers=-1 and chunk=0 were taken as they came (a library written as if 0 and
    # 1 had been given) where screen refuses them: a ValueError before the file exists
    surf = tmp_path / "lib.surf"
    with pytest.raises(ValueError, match=next(iter(option))):
        surfalign.prepare_library([str(files["library"])], str(surf), **option)
    assert not surf.exists()


def test_bug_truncated_surf_was_called_not_an_hdf5_file(files, tmp_path):
    # a library whose copy was cut short was "not a surfalign library (not an HDF5
    # file: Unable to synchronously open file)": the user would doubt the file's kind
    data = files["surf"].read_bytes()
    cut = tmp_path / "cut.surf"
    cut.write_bytes(data[:len(data) // 2])
    proc = run_surfalign("screen", files["query"], cut, "--scores", tmp_path / "s.csv")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "cut.surf: truncated", f"of its {len(data)}")
    assert not (tmp_path / "s.csv").exists()


def test_screen_of_a_library_with_a_damaged_row_stopped_with_an_internal_error_or_crashed(
        files, tmp_path):
    # a row whose stored surface was damaged after it was written (cut short, or a byte
    # of its shape index changed) stopped the screen with "internal error: ValueError:
    # truncated PreparedSurface state" and nothing written, or crashed it (segfault);
    # it is now that record's error and every other molecule is ranked
    import shutil
    import struct
    import h5py
    damaged = tmp_path / "damaged.surf"
    shutil.copy(files["surf"], damaged)
    with h5py.File(damaged, "r+") as f:
        # a library from before the rows' checksums, which would say so first: the
        # state's own checks are what such a library has
        del f["conformers/checksum"]
        names = [n.decode() if isinstance(n, bytes) else n for n in f["conformers/name"][:]]
        states = f["conformers/state"]
        # not the first row: that one is restored to check the library's state version
        phenol, naphthalene = names.index("phenol"), names.index("naphthalene")
        state = bytes(states[phenol])
        states[phenol] = np.frombuffer(state[:len(state) // 2], np.uint8)
        # the shape index's place in the state (bindings/prepare.cpp, visit): version,
        # then five per-point arrays, each its count and values, before it
        state = bytearray(states[naphthalene])
        offset = 4
        for size in (24, 24, 4, 8, 8):
            offset += 8 + struct.unpack_from("<Q", state, offset)[0] * size
        struct.pack_into("<d", state, offset + 8, 6.188576609512949e133)
        states[naphthalene] = np.frombuffer(bytes(state), np.uint8)
    scores = tmp_path / "scores.csv"
    proc = run_surfalign("screen", files["query"], damaged, "--scores", scores, "--quiet")
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2, proc.stderr
    assert f"(phenol): conformer 0: its prepared surface in the library {damaged} does " \
        "not read back (truncated PreparedSurface state)" in lines[0], lines[0]
    assert "(naphthalene): conformer 0: the probe: the shape index of point 0 is " \
        "6.189e+133, outside [-1, 1]" in lines[1], lines[1]
    with open(scores, newline="") as f:
        rows = list(csv.DictReader(f))
    ranked = [r["name"] for r in rows if r["rank"]]
    assert sorted(ranked) == ["acetamide", "ethanol", "propane", "toluene"], rows
    assert {r["name"] for r in rows if not r["rank"]} == {"phenol", "naphthalene"}


def test_an_internal_error_mid_screen_left_scores_partial_to_refuse_the_next_run(
        files, tmp_path):
    # SCORES.csv.partial is to be left only by a process killed outright; a bug that
    # ended the run part way (here: the second chunk raises) left it, and the same
    # command run again then stopped at once: "SCORES.csv.partial: it exists"
    script = textwrap.dedent("""
        import importlib, sys
        screening = importlib.import_module("surfalign.screen")
        real, calls = screening._stage, []
        def second_chunk_fails(*args, **kwargs):
            calls.append(1)
            if len(calls) > 1:
                raise TypeError("a bug")
            return real(*args, **kwargs)
        screening._stage = second_chunk_fails
        from surfalign.cli import main
        sys.exit(main(sys.argv[1:]))
        """)
    scores = tmp_path / "scores.csv"
    args = ["screen", str(files["query"]), str(files["surf"]), "--scores", str(scores),
            "--chunk", "2", "--threads", "1", "--quiet"]
    proc = subprocess.run([sys.executable, "-c", script, *args], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 2 and "internal error: TypeError: a bug" in proc.stderr
    assert not list(tmp_path.iterdir()), list(tmp_path.iterdir())
    proc = run_surfalign(*args)
    assert proc.returncode == 0, proc.stderr
    assert scores.exists() and not (tmp_path / "scores.csv.partial").exists()


def _surf_with_changed_bytes(files, tmp_path, change) -> tuple:
    """A copy of the library whose phenol row had change(mol block, state) applied in
    place (same lengths): (its path, the phenol row's index)."""
    import shutil
    import h5py
    damaged = tmp_path / "damaged.surf"
    shutil.copy(files["surf"], damaged)
    with h5py.File(damaged, "r+") as f:
        g = f["conformers"]
        names = [n.decode() if isinstance(n, bytes) else n for n in g["name"][:]]
        k = names.index("phenol")
        block = g["molblock"][k]
        block = block.decode() if isinstance(block, bytes) else block
        block, state = change(block, bytearray(g["state"][k]))
        g["molblock"][k] = block
        g["state"][k] = np.frombuffer(bytes(state), np.uint8)
    return damaged, k


def test_a_byte_changed_in_a_stored_point_was_screened_as_if_whole(files, tmp_path):
    """A byte of a stored point's coordinate changed after the library was written: the
    state restored (the value is a finite number) and the molecule was aligned and
    ranked on a surface it does not have. The row's checksum now makes it that record's
    error, and the rest are ranked."""
    def change(block, state):
        state[4 + 8 + 3] ^= 0x10        # version, count, then the first point's x
        return block, state
    damaged, _ = _surf_with_changed_bytes(files, tmp_path, change)
    with Library(damaged) as lib:
        row = next(r for r in lib.rows() if r.name == "phenol")
    row.checksum = None                 # without the check the state restores
    assert row.surface().descriptor.points.shape[0] == row.n_points
    scores = tmp_path / "scores.csv"
    proc = run_surfalign("screen", files["query"], damaged, "--scores", scores, "--quiet")
    assert proc.returncode == 1, proc.stderr
    assert_one_line(proc.stderr, "(phenol): conformer 0: its prepared surface in the "
                    f"library {damaged} does not read back (its checksum does not match its mol block "
                    "and state): the library is damaged")
    with open(scores, newline="") as f:
        ranked = sorted(r["name"] for r in csv.DictReader(f) if r["rank"])
    assert ranked == sorted(n for n, _ in LIBRARY_SMILES if n != "phenol")


def test_a_digit_changed_in_a_stored_mol_block_was_written_as_the_hit(files, tmp_path):
    """A digit of a stored atom's coordinate changed after the library was written:
    the mol block read, and the hit was written with an atom moved. The checksum, which
    covers the mol block too, now refuses the row."""
    def change(block, state):
        lines = block.split("\n")
        x = lines[4][:10].strip()        # the first atom's x
        digit = "1" if x[-1] != "1" else "2"
        lines[4] = lines[4][:9] + digit + lines[4][10:]
        return "\n".join(lines), state
    damaged, _ = _surf_with_changed_bytes(files, tmp_path, change)
    result = surfalign.screen(str(files["query"]), str(damaged), threads=1)
    phenol = next(h for h in result.hits if h.name == "phenol")
    assert phenol.rank is None and "checksum does not match" in phenol.error
    assert len([h for h in result.hits if h.rank]) == len(LIBRARY_SMILES) - 1


def _screened_without_column(files, tmp_path, column: str):
    """old.surf: the fixture's library as written before `column` of /conformers was
    added (the column deleted), after checking that it screens as the library does."""
    import shutil
    import h5py
    old = tmp_path / "old.surf"
    shutil.copy(files["surf"], old)
    with h5py.File(old, "r+") as f:
        del f[f"conformers/{column}"]
    a = surfalign.screen(str(files["query"]), str(files["surf"]), threads=1)
    b = surfalign.screen(str(files["query"]), str(old), threads=1)
    assert [(h.name, h.similarity) for h in a.hits] == [(h.name, h.similarity) for h in b.hits]
    return old


def test_a_library_from_before_checksums_reads_screens_and_takes_more_rows(files, tmp_path):
    """A library written before rows had checksums (no checksum column) still opens,
    screens as before and is appended to (the new rows without checksums: one rule per
    file)."""
    old = _screened_without_column(files, tmp_path, "checksum")
    more = tmp_path / "more.smi"
    more.write_text("CCCl chloroethane\n")
    counts = surfalign.prepare_library([str(more)], str(old), threads=1, append=True)
    assert counts["errors"] == 0
    with Library(old) as lib:
        assert lib.n_molecules() == len(LIBRARY_SMILES) + 1
        assert all(r.checksum is None for r in lib.rows())
        assert "checksum" not in lib._file["conformers"]


def test_rows_an_older_build_appended_to_a_library_with_checksums_raised_index_error(
        files, tmp_path):
    """An older build of the same release appends rows without extending the checksum
    column: reading them raised IndexError (the column shorter than the rows), and the
    next append would have padded the column with zeros, failing every such row. They
    now read unchecked, and later rows get no checksum, so none is ever another row's."""
    import shutil
    import h5py
    lib = tmp_path / "mixed.surf"
    shutil.copy(files["surf"], lib)
    with h5py.File(lib, "r+") as f:       # as the older build leaves it: 2 rows unsummed
        n = f["conformers/checksum"].shape[0]
        f["conformers/checksum"].resize((n - 2,))
    with Library(lib) as l:
        rows = l.rows()
    assert len(rows) == n and [r.checksum is None for r in rows][-3:] == [False, True, True]
    result = surfalign.screen(str(files["query"]), str(lib), threads=1)
    assert not result.errors and all(h.rank for h in result.hits)
    more = tmp_path / "more.smi"
    more.write_text("CCCl chloroethane\n")
    assert surfalign.prepare_library([str(more)], str(lib), threads=1, append=True)["errors"] == 0
    with Library(lib) as l:
        assert len(l) == n + 1 and l._file["conformers/checksum"].shape[0] == n - 2
        l.rows()[-1].surface()


def test_preparing_again_from_a_library_took_a_damaged_mol_block_and_blessed_it(
        files, tmp_path):
    """Preparing a library again from a .surf (new options) read its mol blocks without
    their checksums, so a damaged one was prepared and written with a new, valid
    checksum. Its row is now that record's error."""
    def change(block, state):
        lines = block.split("\n")
        digit = "1" if lines[4][9] != "1" else "2"
        lines[4] = lines[4][:9] + digit + lines[4][10:]
        return "\n".join(lines), state
    damaged, _ = _surf_with_changed_bytes(files, tmp_path, change)
    again = tmp_path / "again.surf"
    errors = []
    counts = surfalign.prepare_library(str(damaged), str(again), threads=1,
                                       on_error=errors.append, surface_hydrogens=False)
    assert counts["errors"] == 1 and "checksum does not match" in errors[0].message
    with Library(again) as l:
        assert "phenol" not in {r.name for r in l.rows()}


def test_screen_of_a_library_damaged_in_its_mol_blocks_was_an_internal_error_and_stopped(
        files, tmp_path):
    # rows HDF5 or UTF-8 cannot decode (a byte of a mol block changed) stopped the screen
    # with "internal error: UnicodeDecodeError" (or HDF5's words, naming no file); the
    # rows are now one error naming the library and them, and the rest are screened
    with Library(files["surf"]) as lib:
        rows = lib.rows()
    k = [row.name for row in rows].index("propane")
    data = bytearray(files["surf"].read_bytes())
    at = data.find(rows[k].molblock.encode())
    assert at > 0 and data.find(rows[k].molblock.encode(), at + 1) < 0
    data[at + len("propane") + 3] = 0xFF
    damaged = tmp_path / "damaged.surf"
    damaged.write_bytes(bytes(data))
    scores = tmp_path / "scores.csv"
    proc = run_surfalign("screen", files["query"], damaged, "--scores", scores, "--chunk",
                         "1", "--quiet")
    assert proc.returncode == 1, proc.stderr
    assert_one_line(proc.stderr, f"{damaged}: damaged library: conformers {k + 1}-{k + 1} "
                    "cannot be read (text that is not UTF-8", "prepare it again from its "
                    "molecule files")
    with open(scores, newline="") as f:
        ranked = sorted(r["name"] for r in csv.DictReader(f) if r["rank"])
    assert ranked == sorted(n for n, _ in LIBRARY_SMILES if n != "propane")


def test_prepare_of_a_record_with_a_nul_in_its_name_stopped_with_an_internal_error(
        files, tmp_path):
    # HDF5 keeps text up to a NUL and h5py refuses to store one with a NUL inside: a
    # record named with one (past the first 64 kB, which would make the file "binary")
    # stopped `surfalign prepare` with "internal error: ValueError: VLEN strings do not
    # support embedded NULLs". It is refused in one line naming it, the rest prepared,
    # and the refusal is stored (the NUL spelled out) and screened as a failed row.
    ethanol, nul, amine = (embedded(smi, name) for smi, name in
                           (("CCO", "ethanol"), ("CCCO", "prop\0anol"), ("CCN", "ethylamine")))
    ethanol.SetProp("padding", "x" * 70000)
    src = tmp_path / "nul.sdf"
    with open(src, "w") as f:
        for mol in (ethanol, nul, amine):
            f.write(Chem.MolToMolBlock(mol))
            f.write("".join(f">  <{k}>\n{mol.GetProp(k)}\n\n" for k in mol.GetPropNames()))
            f.write("$$$$\n")
    assert [m.name for m in surfalign.read_molecules(src)][1] == "prop\0anol"
    surf = tmp_path / "nul.surf"
    proc = run_surfalign("prepare", src, "-o", surf, "--quiet")
    assert proc.returncode == 1, proc.stderr
    assert_one_line(proc.stderr, f"{src} record 2 (prop\\0anol): a NUL character in its "
                    "name or mol block")
    with Library(surf) as lib:
        assert [r.name for r in lib.rows()] == ["ethanol", "ethylamine"]
        (error,) = lib.errors()
        assert (error.index, error.name) == (1, "prop\\0anol")
    scores = tmp_path / "s.csv"
    proc = run_surfalign("screen", files["query"], surf, "--scores", scores, "--quiet")
    assert proc.returncode == 0, proc.stderr        # stored by prepare: not this run's
    assert_one_line(proc.stderr, "record 2 (prop\\0anol): a NUL character",
                    f"(stored when {surf} was prepared)")
    assert "damaged" not in proc.stderr
    with open(scores, newline="") as f:
        assert sorted((r["name"], bool(r["rank"])) for r in csv.DictReader(f)) == [
            ("ethanol", True), ("ethylamine", True), ("prop\\0anol", False)]


def test_bug_screen_query_file_of_several_molecules_used_the_first_without_a_word(
        files, tmp_path):
    # align says that only its reference's first record is used; screen took the first
    # molecule of a query file of several silently
    query = write_sdf(tmp_path / "two.sdf", [embedded("Cc1ccccc1", "toluene", seed=3),
                                             embedded("Oc1ccccc1", "phenol")])
    proc = run_surfalign("screen", query, files["library"], "--scores", tmp_path / "s.csv")
    assert proc.returncode == 0, proc.stderr
    assert "holds more molecules; only the first (toluene" in proc.stderr
    proc = run_surfalign("screen", files["query"], files["library"], "--scores",
                         tmp_path / "s2.csv")
    assert proc.returncode == 0 and "more molecules" not in proc.stderr


@pytest.mark.parametrize("command", ["prepare", "screen"])
def test_nothing_readable_said_1_errors_above(command, tmp_path):
    """prepare and screen counted one failed record as "(1 errors above)"; the count's
    wording is now one rule for every command."""
    empty = tmp_path / "empty.sdf"
    empty.write_text("")
    args = ["-o", tmp_path / "lib.surf"] if command == "prepare" else []
    query = [write_sdf(tmp_path / "q.sdf", [embedded("CCO", "q")])] if command == "screen" \
        else []
    proc = run_surfalign(command, *query, empty, *args)
    assert proc.returncode == 2, proc.stderr
    assert "(1 error above): nothing written" in proc.stderr


def test_query_conformers_put_the_hits_far_from_the_query_s_frame(tmp_path):
    """--query-conformers K replaced the query by ETKDG conformers built about the
    origin, so the hits were placed there, not on the query record given (a crystal
    ligand in its pocket): they lay 20 Å off it. A hit on a generated conformer is now
    moved with that conformer's superposition onto the record; the scores stay those of
    the conformers as generated."""
    query_mol = embedded("Cc1ccc(CC(=O)N)cc1", "query", seed=3)
    conf = query_mol.GetConformer()
    shift = np.array([20.0, -15.0, 8.0])              # a record far from the origin
    for i, p in enumerate(conf.GetPositions() + shift):
        conf.SetAtomPosition(i, p.tolist())
    query = write_sdf(tmp_path / "query.sdf", [query_mol])
    library = write_sdf(tmp_path / "lib.sdf", [embedded("Cc1ccccc1", "toluene")])
    result = surfalign.screen(str(query), str(library), query_conformers=3, threads=1)
    (hit,) = result.hits
    centre = conf.GetPositions().mean(axis=0)
    placed = hit.mol().GetConformer().GetPositions().mean(axis=0)
    assert np.linalg.norm(placed - centre) < 3.0, (placed, centre)
    # the generated conformers, and so their scores, are those of the query record
    # moved to the origin, where ETKDG builds: only their hits' frame follows the record
    at_origin = Chem.Mol(query_mol)
    for i, p in enumerate(conf.GetPositions() - shift):
        at_origin.GetConformer().SetAtomPosition(i, p.tolist())
    here, there = (Screen(q, str(library), query_conformers=3, threads=1)
                   for q in (str(query), at_origin))
    assert len(here.query) == len(there.query) > 1
    assert [p.molecule.xyz.tolist() for p in here.query[1:]] == \
        [p.molecule.xyz.tolist() for p in there.query[1:]]


@pytest.mark.parametrize("command", ["screen", "align", "multi"])
def test_a_record_from_an_earlier_run_kept_its_stale_surfalign_properties(command,
                                                                           tmp_path):
    """A hits file screened again wrote surfalign_screen_rank, _conformer and
    _query_conformer twice per record, the first holding the earlier run's values
    (RDKit reads the last, other readers the first); align and multi kept an earlier
    run's properties beside their own."""
    query = write_sdf(tmp_path / "q.sdf", [embedded("Cc1ccccc1", "q", seed=3)])
    mols = [embedded("Cc1ccccc1C", "xylene"), embedded("CCc1ccccc1", "ethylbenzene")]
    for mol in mols:
        for name, value in (("surfalign_screen_rank", "7"), ("surfalign_conformer", "5"),
                            ("surfalign_score_to_pivot", "0.123"), ("surfalign_note", "x")):
            mol.SetProp(name, value)
        mol.SetProp("activity", "12 nM")          # the chemist's own: kept
    earlier = write_sdf(tmp_path / "earlier_hits.sdf", mols)
    out = tmp_path / "out.sdf"
    args = {"screen": ["screen", query, earlier, "-o", out],
            "align": ["align", query, earlier, "-o", out],
            "multi": ["multi", earlier, "-o", out, "--json", tmp_path / "m.json"]}[command]
    proc = run_surfalign(*args, "--quiet")
    assert proc.returncode == 0, proc.stderr
    for block in out.read_text().split("$$$$")[:-1]:
        names = [line.split("<")[1].split(">")[0] for line in block.splitlines()
                 if line.startswith(">")]
        assert len(names) == len(set(names)), names
        assert "activity" in names
        assert "surfalign_note" not in names
        if command != "multi":
            assert "surfalign_score_to_pivot" not in names
    values = {m.GetProp("_Name"): m.GetPropsAsDict() for m in
              Chem.SDMolSupplier(str(out), removeHs=False)}
    for props in values.values():
        assert props.get("surfalign_screen_rank", 1) != 7
        assert props.get("surfalign_conformer", 0) != 5


def test_protonation_states_sharing_a_name_stay_one_molecule(tmp_path):
    """The rule that splits compounds sharing a name must not split what DUD-E writes as
    one: a compound's protonation states (other hydrogens, charges) and tautomers, in
    another atom order, under its name."""
    acid = embedded("CC(=O)O", "acetic")
    anion = embedded("CC(=O)[O-]", "acetic")
    reordered = Chem.RenumberAtoms(acid, list(reversed(range(acid.GetNumAtoms()))))
    reordered.SetProp("_Name", "acetic")
    library = write_sdf(tmp_path / "states.sdf", [acid, anion, reordered])
    groups = list(conformer_groups(surfalign.read_molecules(str(library))))
    assert [(g.name, len(g.molecules)) for g in groups] == [("acetic", 3)]


def test_prepare_and_screen_summaries_said_1_molecules(tmp_path):
    """A library of one molecule: "lib.surf: 1 molecules, 1 conformers added, 0 errors;
    1 conformers in all" and "1 molecules ranked, 1 conformers"."""
    library = write_sdf(tmp_path / "one.sdf", [embedded("CCO", "ethanol")])
    surf = tmp_path / "one.surf"
    proc = run_surfalign("prepare", library, "-o", surf)
    assert proc.returncode == 0, proc.stderr
    assert f"{surf}: 1 molecule, 1 conformer added, 0 errors; 1 conformer in all" \
        in proc.stdout
    proc = run_surfalign("screen", library, surf)
    assert proc.returncode == 0, proc.stderr
    assert "(1 conformer); 1 molecule ranked, 1 conformer in " in proc.stdout


def test_a_library_given_as_a_generator_lost_its_first_molecule():
    query = embedded("c1ccccc1CC(=O)O", "query")
    library = [embedded("c1ccccc1CCO", "a"), embedded("CCCCO", "b"), embedded("Cc1cccnc1", "c")]
    from_list = surfalign.screen(query, library, threads=1)
    from_generator = surfalign.screen(query, (m for m in library), threads=1)
    assert sorted(h.name for h in from_generator.hits) == ["a", "b", "c"]
    assert [(h.name, h.similarity) for h in from_generator.hits] == \
        [(h.name, h.similarity) for h in from_list.hits]


def test_prepared_molecules_or_one_mol_as_the_library_were_a_type_error():
    query = embedded("c1ccccc1CC(=O)O", "query")
    library = [embedded("c1ccccc1CCO", "a"), embedded("CCCCO", "b")]
    expected = [(h.name, h.similarity) for h in surfalign.screen(query, library, threads=1)]
    prepared = surfalign.screen(query, [surfalign.prepare(m) for m in library], threads=1)
    assert [(h.name, h.similarity) for h in prepared] == expected and not prepared.errors
    assert prepared.hits[0].mol().GetNumAtoms() == library[0].GetNumAtoms()
    (one,) = surfalign.screen(query, library[1], threads=1).hits
    assert (one.name, one.similarity) == expected[1]
    for bad, words in ((3, "not int"), ([library[0], 5], "int (item 1)"),
                       (["x.sdf", library[0]], "not files and molecules in one list")):
        with pytest.raises(TypeError, match=re.escape(words)):
            surfalign.screen(query, bad)


def test_generate_conformers_of_an_rdkit_mol_was_an_attribute_error():
    smiles_mol = Chem.MolFromSmiles("CCCCO")         # no conformer, no hydrogens
    conformers = generate_conformers(smiles_mol, 3)
    assert 1 <= len(conformers) <= 3 and all(c.n_atoms == 15 for c in conformers)
    prepared = surfalign.prepare(embedded("CCCCO", "butanol"))
    assert [c.xyz.tolist() for c in generate_conformers(prepared, 2)] == \
        [c.xyz.tolist() for c in generate_conformers(prepared.molecule, 2)]
    with pytest.raises(TypeError, match="not str"):
        generate_conformers("CCCCO", 2)


def test_hit_to_dict_was_not_json_where_no_point_was_fitted():
    import dataclasses
    query = embedded("c1ccccc1CC(=O)O", "query")
    result = surfalign.screen(query, [embedded("CCCCO", "butanol")], threads=1)
    hits = [dataclasses.replace(h, surface_rmsd=float("nan")) for h in result.hits]
    (record,) = [json.loads(json.dumps(h.to_dict(), allow_nan=False)) for h in hits]
    assert record["name"] == "butanol" and record["rank"] == 1
    assert record["surface_rmsd"] is None and record["similarity"] > 0


def test_scores_csv_left_surface_rmsd_empty_for_every_hit_the_volume_ascent_placed(files, tmp_path):
    """surface_rmsd was the fit's, and a pose the volume ascent moved after the fit has
    none, so the column was empty for most hits; it is read at the pose reported."""
    out, scores = tmp_path / "hits.sdf", tmp_path / "scores.csv"
    proc = run_surfalign("screen", files["query"], files["surf"], "-o", out, "--scores", scores,
                         "--threads", 1)
    assert proc.returncode == 0, proc.stderr
    with open(scores, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["rank"]]
    assert len(rows) == len(LIBRARY_SMILES)
    assert all(0.0 < float(r["surface_rmsd"]) < surfalign.align_defaults()["contact_tolerance"]
               for r in rows)


def test_a_mol_of_the_library_that_could_not_be_read_was_left_out_of_the_hits():
    """A Mol without coordinates was only in errors, so the hits after it no longer
    had their place in the list as Hit.order; it is a failed hit, as a bad record of a
    library file is."""
    query = embedded("c1ccccc1CC(=O)O", "query")
    flat = Chem.MolFromSmiles("CCO")                # no conformer: cannot be prepared
    flat.SetProp("_Name", "flat")
    library = [flat, embedded("CCCCO", "butanol")]
    result = surfalign.screen(query, library, threads=1)
    assert [(h.name, h.order, h.index, h.rank) for h in result.hits] == \
        [("butanol", 1, 1, 1), ("flat", 0, 0, None)]
    assert "no coordinates" in result.hits[1].error and len(result.errors) == 1


def test_running_a_screen_twice_was_a_type_error_comparing_hits():
    from surfalign.screen import Screen
    query = embedded("c1ccccc1CC(=O)O", "query")
    library = [embedded("CCCCO", "butanol"), embedded("Cc1cccnc1", "picoline"),
               embedded("c1ccccc1CCO", "phenylethanol")]
    run = Screen(query, library, threads=1, chunk=1)
    before = run.result()
    assert before.hits == [] and not before.complete
    for _ in run.run():
        break                               # stopped after the first chunk
    stopped = run.result()
    assert [h.name for h in stopped.hits] == ["butanol"] and not stopped.complete
    assert [(h.name, h.rank) for h in run.result().hits] == [("butanol", 1)]
    with pytest.raises(RuntimeError, match="already run"):
        list(run.run())
    assert len(run.result().hits) == 1


def test_prepare_library_of_rdkit_mols_was_a_type_error_about_paths(tmp_path):
    with pytest.raises(TypeError, match="reads molecule files .paths., not a Mol"):
        surfalign.prepare_library([embedded("CCCCO", "butanol")], tmp_path / "lib.surf")
    assert not (tmp_path / "lib.surf").exists()


def test_progress_of_a_library_of_mols_with_conformers_went_past_its_total():
    query = embedded("c1ccccc1CC(=O)O", "query")
    library = [embedded("CCCCO", "butanol", n_confs=3), embedded("Cc1cccnc1", "picoline")]
    calls = []
    surfalign.screen(query, library, threads=1, chunk=1,
                     progress=lambda done, total: calls.append((done, total)))
    n = library[0].GetNumConformers() + 1
    assert calls == [(n - 1, n), (n, n)]


def test_conformer_groups_of_rdkit_mols_was_an_attribute_error():
    with pytest.raises(TypeError, match="records of read_molecules .Molecule, "
                                        "RecordError or SkippedRecord., not a Mol"):
        list(conformer_groups([embedded("CCCCO", "butanol")]))


def test_a_library_of_read_molecules_records_with_a_record_error_was_a_type_error(tmp_path):
    """screen(query, list(read_molecules(path))) with a bad record among them: the
    RecordError is a failed hit that keeps its own file and record, the rest ranked."""
    path = tmp_path / "library.smi"
    path.write_text("CCCCO butanol\nC1=CC=CC=C1C(=O)(=O)(=O) broken\nCc1cccnc1 picoline\n")
    records = list(surfalign.read_molecules(path, embed=True))
    assert isinstance(records[1], surfalign.RecordError)
    result = surfalign.screen(embedded("c1ccccc1CC(=O)O", "query"), records, threads=1)
    assert sorted((h.name, h.rank is None) for h in result.hits) == \
        [("broken", True), ("butanol", False), ("picoline", False)]
    assert result.errors == [records[1]]


def test_a_closed_library_read_as_a_key_error_about_an_invalid_identifier(tmp_path):
    path = write_sdf(tmp_path / "library.sdf", [embedded("CCCCO", "butanol")])
    surfalign.prepare_library([path], tmp_path / "lib.surf")
    with surfalign.Library(tmp_path / "lib.surf") as library:
        assert len(library.rows()) == 1
    for read in (library.rows, library.n_molecules, library.errors, lambda: len(library)):
        with pytest.raises(LibraryError, match=r"lib.surf: the library is closed"):
            read()


def test_a_prepared_query_of_other_options_failed_every_molecule_of_the_screen():
    """screen(prepared_query, library, spacing=3.0) prepared the library at 3 Å and
    reported every molecule as an error against the 2 Å query; the query is refused
    before any work, as prepare() refuses it (and prepare_many gives that error)."""
    query = surfalign.prepare(embedded("c1ccccc1CC(=O)O", "query"))
    spacing = query.parameters["spacing"]
    with pytest.raises(ValueError, match=rf"'query' was prepared with spacing={spacing!r}, "
                                         r"not 3.0"):
        surfalign.screen(query, [embedded("CCCCO", "butanol")], threads=1, spacing=3.0)
    (refused,) = surfalign.prepare_many([query], spacing=3.0)
    assert isinstance(refused, ValueError) and "not 3.0" in str(refused)
    assert surfalign.prepare_many([query], spacing=spacing) == [query]


def test_screen_was_not_exported_so_an_interrupted_notebook_screen_kept_nothing():
    """Ctrl-C in surfalign.screen() raises and returns nothing; surfalign.Screen (not
    exported before) keeps what was done for result()."""
    assert "Screen" in surfalign.__all__
    query = embedded("c1ccccc1CC(=O)O", "query")
    run = surfalign.Screen(query, [embedded("CCCCO", "butanol"), embedded("CCCO", "propanol")],
                           threads=1, chunk=1)
    with pytest.raises(KeyboardInterrupt):
        for _ in run.run():
            raise KeyboardInterrupt         # as Ctrl-C after the first chunk
    result = run.result()
    assert [h.name for h in result.hits] == ["butanol"] and not result.complete


def test_a_misspelt_screen_option_was_said_after_the_query_conformers_were_built(monkeypatch):
    screen_module = sys.modules["surfalign.screen"]     # surfalign.screen is the function
    monkeypatch.setattr(screen_module, "query_conformers_of", lambda *a, **k: pytest.fail(
        "the query was read before the options were checked"))
    with pytest.raises(TypeError, match=r"unknown alignment option\(s\) conformer \(did you "
                                         r"mean conformers\?\);"):
        surfalign.screen(embedded("CCCO", "propanol"), [], conformer=3, query_conformers=5)


def test_prepare_library_worked_out_its_library_options_twice(tmp_path, monkeypatch):
    """prepare_library checked and completed its options with library_options, then
    again inside library_fingerprint; it works them out once and fingerprints those
    (the stored fingerprint is still the one a continuing run must match)."""
    import surfalign.library as library
    calls = []
    real = library.library_options

    def counted(**options):
        calls.append(options)
        return real(**options)
    monkeypatch.setattr(library, "library_options", counted)
    smi = tmp_path / "one.smi"
    smi.write_text("CCO ethanol\n")
    surf = tmp_path / "one.surf"
    surfalign.prepare_library([str(smi)], str(surf), threads=1, spacing=2.5)
    assert calls == [{"spacing": 2.5}]
    with Library(str(surf)) as lib:
        assert lib.fingerprint == library.library_fingerprint(spacing=2.5)


def test_screen_query_conformers_were_generated_through_a_list_of_one_query():
    """Screen built its query's K conformers as query_conformers_of([first], K), a list
    of one query read again and wrapped in a group, where generate_conformers(first, K)
    is the rule; the conformers (and the frames their hits are placed in) are the
    same."""
    from surfalign.chem import Molecule
    from surfalign.screen import Screen
    mol = embedded("CC(=O)Nc1ccc(O)cc1", "paracetamol")
    from surfalign.conformers import generated_beside
    run = Screen(mol, [mol], query_conformers=3, threads=1)
    record = Molecule.from_rdkit(mol)
    want = [record] + generated_beside([record], generate_conformers(record, 3))
    assert [p.molecule.xyz.tolist() for p in run.query] == [m.xyz.tolist() for m in want]
    assert len(run.settings.query_frames) == len(want)


def test_screen_of_two_libraries_prepared_differently_blamed_an_option_never_given(tmp_path):
    """Two .surf libraries prepared with other options (one with surface_hydrogens=False)
    were refused as "b.surf was prepared with surface_hydrogens=True, not False: screen
    it with its own options", as if the caller had asked for False: it came from the
    first library. The message names both libraries and each one's value."""
    smi = tmp_path / "two.smi"
    smi.write_text("CCO ethanol\nCCN ethylamine\n")
    heavy, everything = str(tmp_path / "heavy.surf"), str(tmp_path / "all.surf")
    surfalign.prepare_library([str(smi)], heavy, threads=1, surface_hydrogens=False)
    surfalign.prepare_library([str(smi)], everything, threads=1)
    query = embedded("CCCO", "propanol")
    with pytest.raises(ValueError, match=rf"^{re.escape(everything)} was prepared with "
                                         rf"surface_hydrogens=True, {re.escape(heavy)} with "
                                         r"surface_hydrogens=False: screen them apart"):
        surfalign.screen(query, [heavy, everything], threads=1)
    # an option the caller gave is still named as the caller's
    with pytest.raises(ValueError, match=rf"^{re.escape(heavy)} was prepared with "
                                         r"surface_hydrogens=False, not True: screen it"):
        surfalign.screen(query, [heavy], threads=1, surface_hydrogens=True)


def test_prepare_library_wrote_a_library_under_any_name(tmp_path):
    """surfalign.prepare_library(..., 'x.h5') wrote a library that screen then refused
    as "unknown file type '.h5'" (the command line refuses the name before any work);
    the Python call now refuses it as the command line does, and writes nothing."""
    from surfalign.files import OutputError
    smiles = tmp_path / "lib.smi"
    smiles.write_text("CCO ethanol\n")
    for name in ("x.h5", "lib.surf.gz", "lib"):
        with pytest.raises(OutputError, match=f"^cannot write {re.escape(str(tmp_path / name))}: "
                                              "the file written is a prepared library; give a "
                                              "name ending in .surf$"):
            surfalign.prepare_library([str(smiles)], str(tmp_path / name), threads=1)
    assert sorted(os.listdir(tmp_path)) == ["lib.smi"]


def test_a_continued_prepare_of_a_library_with_failed_records_said_0_errors(tmp_path):
    """A second `surfalign prepare` of the same files said "0 errors; 2 conformers in
    all" and exited 0 while the library held the first run's failed record, which every
    screen of it then reports (exit 1). The summary now counts the errors the library
    holds; the status says this run's failures (none: it skipped every record), as
    test_a_continued_prepare_exited_1_for_errors_an_earlier_run_stored has it."""
    lib = tmp_path / "lib.smi"
    lib.write_text("CCO ethanol\nC1CC bad_ring\nCCC propane\n")
    surf = tmp_path / "lib.surf"
    first = run_surfalign("prepare", lib, "-o", surf, "--threads", "1")
    assert first.returncode == 1, first.stderr
    assert f"{surf}: 2 molecules, 2 conformers added, 1 error; 2 conformers in all" \
        in first.stdout
    again = run_surfalign("prepare", lib, "-o", surf, "--threads", "1")
    assert again.returncode == 0, again.stderr
    assert f"{surf}: 0 molecules, 0 conformers added, 3 records already stored, 0 errors; " \
           "2 conformers and 1 error in all" in again.stdout


def test_a_continued_library_took_a_new_file_in_without_a_word(tmp_path):
    """`surfalign prepare other.sdf -o lib.surf` on a library of lib.sdf.gz appended
    other's records with only "lib.surf exists: continuing it" said: a user who meant
    the same molecules under another name got every one stored twice. A library grows
    file by file when asked (--append), and the new file is named as new to it."""
    first, second = tmp_path / "a.smi", tmp_path / "b.smi"
    first.write_text("CCO ethanol\n")
    second.write_text("CCC propane\n")
    surf = tmp_path / "lib.surf"
    assert run_surfalign("prepare", first, "-o", surf, "--threads", "1").returncode == 0
    proc = run_surfalign("prepare", second, "-o", surf, "--threads", "1", "--append")
    assert proc.returncode == 0, proc.stderr
    assert f"{second} is new to {surf}: its records are added to those the library " \
        "holds" in proc.stderr
    again = run_surfalign("prepare", second, "-o", surf, "--threads", "1")
    assert "is new to" not in again.stderr                # continued, not new
    with Library(str(surf)) as lib:
        assert [r.name for r in lib.rows()] == ["ethanol", "propane"]


def test_a_failed_molecules_dict_read_as_scores_of_0(files, tmp_path):
    """Hit.to_dict() of a molecule that could not be scored gave similarity 0.0,
    tversky 0.0, score 0.0 and conformer -1, where SCORES.csv leaves them blank: a
    DataFrame of the hits read the failure as a real score of 0. They are None."""
    lib = tmp_path / "lib.smi"
    lib.write_text("CCO ethanol\nC1CC bad_ring\n")
    result = surfalign.screen(str(files["query"]), str(lib), threads=1)
    good, failed = (h.to_dict() for h in result.hits)
    assert failed["name"] == "bad_ring" and failed["rank"] is None and failed["error"]
    for key in ("conformer", "query_conformer", "similarity", "tversky", "score", "rmsd",
                "surface_rmsd", "probe_coverage", "reference_coverage", "n_matched"):
        assert failed[key] is None, key
        assert good[key] is not None, key
    assert failed["n_conformers"] == 0 and failed["index"] == 1


def test_prepare_library_of_nothing_readable_left_an_empty_library_behind(tmp_path):
    """surfalign.prepare_library(["nosuch.smi"], "x.surf") created x.surf holding
    nothing (the missing file is no record, so not even its error), which a screen then
    refused as "no readable library molecule"; `surfalign prepare` removed such a file,
    the Python call did not. The call now removes a file it created that holds no
    molecule, as the command line did (the rule is the call's now)."""
    out = tmp_path / "x.surf"
    counts = surfalign.prepare_library([str(tmp_path / "nosuch.smi")], str(out), threads=1)
    assert counts["errors"] == 1 and counts["stored_conformers"] == 0
    assert not out.exists()
    bad = tmp_path / "bad.smi"
    bad.write_text("C1CC bad_ring\n")
    counts = surfalign.prepare_library([str(bad)], str(out), threads=1)
    assert counts["errors"] == 1 and not out.exists()
    proc = run_surfalign("prepare", bad, "-o", out)
    assert proc.returncode == 2 and "nothing written" in proc.stderr
    assert not out.exists()


def test_screen_of_a_library_file_that_does_not_exist_returned_no_hits(files, tmp_path):
    """surfalign.screen(query, "nosuch.sdf") returned a ScreenResult of 0 hits and 1
    error where `surfalign screen` exits 2 and an unreadable query raises: a mistyped
    path looked like a library that matched nothing. A library of which nothing is
    read raises InputError naming it; one bad file among readable ones stays an error
    of the result, the rest ranked."""
    missing = str(tmp_path / "nosuch.sdf")
    with pytest.raises(surfalign.InputError, match="nosuch.sdf: cannot read the file"):
        surfalign.screen(str(files["query"]), missing, threads=1)
    with pytest.raises(surfalign.InputError, match=r"\(and 1 more error: .*other.sdf\)"):
        surfalign.screen(str(files["query"]), [missing, str(tmp_path / "other.sdf")],
                         threads=1)
    result = surfalign.screen(str(files["query"]), [str(files["library"]), missing],
                              threads=1)
    assert len(result.top(10)) == len(LIBRARY_SMILES)
    assert [e.source for e in result.errors] == [missing]


def test_a_list_of_smiles_strings_as_the_library_was_read_as_file_names(files):
    """screen(query, ["CCO", "c1ccccc1"]) said "unknown file type 'CCO'" (a name with no
    ending) and nothing else: the strings are read as file names. A name that is no
    file and reads as SMILES is now said to be SMILES, with where SMILES go (a .smi
    file); the command line says the same of `surfalign align ref.sdf CCO`."""
    with pytest.raises(surfalign.InputError) as caught:
        surfalign.screen(str(files["query"]), ["CCO", "c1ccccc1"], threads=1)
    message = str(caught.value)
    assert message.startswith("CCO: unknown file type 'CCO'")
    assert "'CCO' reads as SMILES" in message and ".smi file" in message
    assert "1 more error: c1ccccc1)" in message
    proc = run_surfalign("align", files["query"], "CCO")
    assert proc.returncode == 2 and "'CCO' reads as SMILES" in proc.stderr
    # a name that is neither a file nor SMILES, or a file of no known type, is not
    (errors,) = [list(surfalign.read_molecules(name)) for name in ["ligands"]]
    assert "SMILES" not in errors[0].message


def _records_with_properties(path):
    """An SDF of three molecules: one with a vendor ID and an assay value, one with two
    conformers each with its own energy, one with no SD property at all."""
    mols = [embedded("Cc1ccccc1C", "xylene"), embedded("CCO", "ethanol", n_confs=2),
            embedded("c1ccc2ccccc2c1", "naphthalene")]
    mols[0].SetProp("vendor_id", "Z1234")
    mols[0].SetProp("IC50 (nM)", "12.5")
    with Chem.SDWriter(str(path)) as writer:
        writer.write(mols[0])
        for conf, energy in zip(mols[1].GetConformers(), ("-3.1", "-2.7")):
            mols[1].SetProp("energy", energy)
            writer.write(mols[1], confId=conf.GetId())
        writer.write(mols[2])
    return path


def _hit_properties(path) -> dict:
    """{name: its SD properties other than surfalign's} of a hits file."""
    return {m.GetProp("_Name"): {k: v for k, v in m.GetPropsAsDict().items()
                                 if not k.startswith("surfalign_")}
            for m in Chem.SDMolSupplier(str(path), removeHs=False)}


def test_a_hit_from_a_surf_library_lost_its_records_sd_properties(files, tmp_path):
    """A hit screened from a .surf library was written from the stored mol block
    alone: the vendor ID and assay values of its input record were gone, where the same
    screen of the SDF kept them. The library now stores each conformer's SD properties,
    its hits carry them as the SDF's do (the best conformer's own), and a library
    prepared again from it keeps them."""
    sdf = _records_with_properties(tmp_path / "lib.sdf")
    surf, again = tmp_path / "lib.surf", tmp_path / "again.surf"
    assert surfalign.prepare_library([str(sdf)], str(surf), threads=1)["errors"] == 0
    with Library(surf) as lib:
        stored = [(r.name, r.conformer, r.property_items()) for r in lib.rows()]
    assert stored == [("xylene", 0, [("vendor_id", "Z1234"), ("IC50 (nM)", "12.5")]),
                      ("ethanol", 0, [("energy", "-3.1")]),
                      ("ethanol", 1, [("energy", "-2.7")]), ("naphthalene", 0, [])]
    assert surfalign.prepare_library(str(surf), str(again), threads=1)["errors"] == 0
    written = {}
    for library in (sdf, surf, again):
        out = tmp_path / f"hits_{library.stem}{library.suffix[1:]}.sdf"
        proc = run_surfalign("screen", files["query"], library, "-o", out, "--quiet",
                             "--threads", "1")
        assert proc.returncode == 0, proc.stderr
        written[library] = _hit_properties(out)
    assert written[sdf]["xylene"] == {"vendor_id": "Z1234", "IC50 (nM)": 12.5}
    assert written[sdf]["naphthalene"] == {}
    assert written[surf] == written[sdf] == written[again]
    result = surfalign.screen(str(files["query"]), str(surf), threads=1)
    (xylene,) = [h for h in result.hits if h.name == "xylene"]
    assert xylene.mol().GetProp("vendor_id") == "Z1234"


def test_generated_conformers_in_a_library_carry_their_records_sd_properties(tmp_path):
    """With --conformers K every generated conformer is stored with the SD properties
    of the record it was generated from."""
    sdf = _records_with_properties(tmp_path / "lib.sdf")
    surf = tmp_path / "lib.surf"
    proc = run_surfalign("prepare", sdf, "-o", surf, "--conformers", "3", "--quiet")
    assert proc.returncode == 0, proc.stderr
    with Library(surf) as lib:
        xylene = [r for r in lib.rows(states=False) if r.name == "xylene"]
    assert xylene and all(dict(r.property_items())["vendor_id"] == "Z1234" for r in xylene)


def test_a_library_from_before_the_properties_column_still_reads_and_appends(files,
                                                                            tmp_path):
    """A library written before the properties column (checksums of mol block and
    state alone) opens, verifies, screens as before with hits carrying no SD
    properties of their input, and takes new rows, which store none (the column would
    not be theirs); a row's checksum without properties is what it was before."""
    from surfalign.library import row_checksum
    old = _screened_without_column(files, tmp_path, "properties")
    more = _records_with_properties(tmp_path / "more.sdf")
    assert surfalign.prepare_library([str(more)], str(old), threads=1, append=True)["errors"] == 0
    with Library(old) as lib:
        rows = lib.rows()
        assert "properties" not in lib._file["conformers"]
    assert all(r.properties == "" and r.checksum is not None for r in rows)
    for r in rows:
        r.verify()
        assert r.checksum == row_checksum(r.molblock, r.state)
    assert not rows[-4].record()[1].HasProp("vendor_id")


def test_a_damaged_properties_text_is_that_records_error(files, tmp_path):
    """A row whose stored SD properties were changed after it was written fails its
    checksum: that record's error, every other molecule ranked. Text that is no JSON
    object in a row with no checksum to say so (its surface, which the score rests on,
    is sound) is ranked, and its pose is the record's error, naming the properties."""
    import shutil
    import h5py
    sdf = _records_with_properties(tmp_path / "lib.sdf")
    surf = tmp_path / "lib.surf"
    surfalign.prepare_library([str(sdf)], str(surf), threads=1)
    for damage, words, ranked in (('{"vendor_id": "Z9999", "IC50 (nM)": "12.5"}',
                                   "checksum does not match", 2),
                                  ('{"vendor_id": "Z1234", ',
                                   "cannot write its pose: its SD properties in the library "
                                   f"{tmp_path / 'damaged.surf'} do not read back", 3)):
        damaged = tmp_path / "damaged.surf"
        shutil.copy(surf, damaged)
        with h5py.File(damaged, "r+") as f:
            f["conformers/properties"][0] = damage
            if ranked == 3:
                del f["conformers/checksum"]
        result = surfalign.screen(str(files["query"]), str(damaged), threads=1)
        (error,) = result.errors
        assert error.name == "xylene" and words in error.message, error
        assert len(result.top(10)) == ranked


def test_properties_text_holds_no_nul_and_keeps_the_records_order():
    """HDF5 ends a string at a NUL: the stored text spells one out (JSON's \\u0000), and
    reads back to the value given; the record's order is kept."""
    from surfalign.library import LibraryRow, properties_text
    mol = Chem.MolFromSmiles("CC")
    mol.SetProp("z_first", "a\0b")
    mol.SetProp("a_second", "ünï")
    text = properties_text(mol)
    assert "\0" not in text
    row = LibraryRow(name="x", source="x.sdf", index=0, molecule=0, conformer=0,
                     molblock="", state=b"", n_points=0, seconds=0.0, properties=text)
    assert row.property_items() == [("z_first", "a\0b"), ("a_second", "ünï")]
    assert properties_text(Chem.MolFromSmiles("CC")) == "" and properties_text(None) == ""


def _salt_3d(path):
    """An SDF of sodium benzoate in 3D (the ion placed by the file beside the anion)
    and of toluene."""
    salt = Chem.AddHs(Chem.MolFromSmiles("[O-]C(=O)c1ccccc1"))
    AllChem.EmbedMolecule(salt, randomSeed=5)
    sodium = Chem.RWMol(salt)
    na = sodium.AddAtom(Chem.Atom(11))
    sodium.GetAtomWithIdx(na).SetFormalCharge(1)
    conf = sodium.GetConformer()
    x = np.asarray(conf.GetAtomPosition(0))
    conf.SetAtomPosition(na, (x[0] + 2.4, x[1], x[2]))
    salt = sodium.GetMol()
    Chem.SanitizeMol(salt)
    salt.SetProp("_Name", "sodium benzoate")
    return write_sdf(path, [salt, embedded("Cc1ccccc1", "toluene")])


def test_a_3d_salt_with_conformers_was_dropped_where_its_note_said_it_was_kept(files,
                                                                              tmp_path):
    """With --conformers K a 3D record of several fragments was an error ("no
    conformers: 2 separate fragments ... (without them the record is aligned as the file
    places it)") and was not aligned: an unranked row, as in `prepare`. Its conformers
    are now those of its largest fragment, as a SMILES salt is embedded, with a note
    naming what was left out; the molecule is ranked."""
    lib = _salt_3d(tmp_path / "salts.sdf")
    scores = tmp_path / "s.csv"
    proc = run_surfalign("screen", files["query"], lib, "--conformers", "3", "--scores",
                         scores, "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    assert "sodium benzoate): kept the largest of 2 fragments (9 heavy atoms); left " \
        "out: [Na+]" in proc.stderr
    rows = list(csv.DictReader(open(scores)))
    assert sorted(r["name"] for r in rows if r["rank"]) == ["sodium benzoate", "toluene"]
    surf = tmp_path / "salts.surf"
    proc = run_surfalign("prepare", lib, "-o", surf, "--conformers", "3", "--quiet")
    assert proc.returncode == 0, proc.stderr
    with Library(surf) as l:
        assert l.n_molecules() == 2 and not l.errors()


def test_query_conformers_threw_away_the_query_records_own_conformation(files, tmp_path):
    """--query-conformers K replaced the query by K ETKDG conformers: a crystal
    ligand's bioactive conformation was gone, and on DUD-E FABP4 the AUC fell from
    0.84 to 0.77 (a user's trial). The query keeps its own conformers, first and in
    their own frames, and the generated ones are added, less any within PRUNE_RMSD of
    an own one."""
    from surfalign.chem import Molecule
    from surfalign.conformers import PRUNE_RMSD
    from rdkit.Chem import rdMolAlign
    query = embedded("CC(=O)Nc1ccc(OCCN(C)C)cc1", "query", seed=11)
    run = Screen(query, [query], query_conformers=4, threads=1)
    record = Molecule.from_rdkit(query)
    assert run.query[0].molecule.xyz.tolist() == record.xyz.tolist()
    assert np.allclose(run.settings.query_frames[0], np.eye(4))
    assert 2 <= len(run.query) <= 5
    heavy = Chem.RemoveHs(query)
    for p in run.query[1:]:
        other = Chem.RemoveHs(p.molecule.mol, sanitize=False)
        assert rdMolAlign.GetBestRMS(other, heavy) >= PRUNE_RMSD
    # the record itself in the library is found on the query's own conformation
    result = surfalign.screen(query, [query], query_conformers=4, threads=1)
    (hit,) = result.hits
    assert hit.query_conformer == 0 and hit.similarity > 0.99
    # a query of several fragments has no frame to place generated conformers in
    salt = _salt_3d(tmp_path / "salt.sdf")
    with pytest.raises(surfalign.InputError, match="several fragments"):
        surfalign.screen(str(salt), [query], query_conformers=2, threads=1)
    assert len(surfalign.screen(str(salt), [query], threads=1).hits) == 1


def test_isomers_sharing_a_name_were_merged_into_one_molecule(tmp_path):
    """Five consecutive records all "Untitled": phenylacetic, o-toluic and p-toluic
    acid (each C8H8O2), then L- and D-alanine, were two molecules, the first of three
    "conformers": the heavy-atom formula was the only test, and two compounds were lost
    from the ranking. Records of another constitution (how the heavy atoms are bonded)
    are now molecules of their own, in a screen as in a resumed prepare's skipped
    records; stereoisomers share one constitution, as protonation states do, and stay
    one molecule."""
    smiles = ["OC(=O)Cc1ccccc1", "Cc1ccccc1C(=O)O", "Cc1ccc(cc1)C(=O)O",
              "C[C@H](N)C(=O)O", "C[C@@H](N)C(=O)O"]
    library = write_sdf(tmp_path / "untitled.sdf",
                        [embedded(s, "Untitled", seed=1 + i) for i, s in enumerate(smiles)])
    groups = list(conformer_groups(surfalign.read_molecules(str(library))))
    assert [(g.index, len(g.molecules)) for g in groups] == [(0, 1), (1, 1), (2, 1), (3, 2)]
    result = surfalign.screen(embedded("Cc1ccccc1", "toluene", seed=3), str(library),
                              threads=1)
    assert sorted(h.index for h in result.hits if h.rank) == [0, 1, 2, 3]
    # a resumed prepare passes over the stored records by the same rule
    surf = tmp_path / "untitled.surf"
    assert surfalign.prepare_library([str(library)], str(surf), threads=1)["molecules"] == 4
    counts = surfalign.prepare_library([str(library)], str(surf), threads=1)
    assert counts["molecules"] == 0 and counts["skipped"] == 5
    with Library(surf) as lib:
        assert lib.n_molecules() == 4


def test_heavy_skeleton_ignores_protonation_bond_orders_and_atom_order():
    """One constitution, one skeleton: an acid and its anion, a keto and an enol
    tautomer, the same molecule renumbered; another constitution, another."""
    from surfalign.chem import heavy_skeleton
    def key(smiles, order=None):
        mol = Chem.MolFromSmiles(smiles)
        if order:
            mol = Chem.RenumberAtoms(mol, order(mol.GetNumAtoms()))
        return heavy_skeleton(mol)
    assert key("CC(=O)O") == key("CC(=O)[O-]") == key("CC(=O)O", lambda n: list(range(n))[::-1])
    assert key("CC(=O)C") == key("CC(O)=C")
    assert key("Oc1ccccn1") == key("O=c1cccc[nH]1")
    assert key("OC(=O)Cc1ccccc1") != key("Cc1ccccc1C(=O)O")
    assert key("C[C@H](N)C(=O)O") == key("C[C@@H](N)C(=O)O")
    assert heavy_skeleton(None) is None


def test_saturated_and_aromatic_rings_sharing_a_name_were_one_molecule():
    """The skeleton erased bond orders, so naphthalene and tetralin, cyclohexanone and
    cyclohexanol, phenylacetic and cyclohexylacetic acid, each pair under one name,
    were one molecule (the second dropped); and a deuterated record kept its [2H] atoms
    in the graph, splitting it from its parent. The π bonds now tell saturation apart,
    which protonation states and tautomers share; every hydrogen is left out."""
    from surfalign.chem import heavy_skeleton
    def key(smiles):
        return heavy_skeleton(Chem.AddHs(Chem.MolFromSmiles(smiles)))
    for a, b in (("c1ccc2ccccc2c1", "C1CCc2ccccc2C1"), ("O=C1CCCCC1", "OC1CCCCC1"),
                 ("OC(=O)Cc1ccccc1", "OC(=O)CC1CCCCC1")):
        assert key(a) != key(b), (a, b)
    for a, b in (("CC(=O)O", "CC(=O)[O-]"), ("CC(C)=O", "CC(O)=C"), ("c1ccncc1", "c1cc[nH+]cc1"),
                 ("Cc1ccccc1", "[2H]C([2H])([2H])c1ccccc1"), ("NC(C)=O", "N=C(O)C")):
        assert key(a) == key(b), (a, b)
    library = [embedded(s, "pair", seed=3) for s in ("c1ccc2ccccc2c1", "C1CCc2ccccc2C1")]
    groups = list(conformer_groups(surfalign.Molecule.from_rdkit(m) for m in library))
    assert len(groups) == 2


def test_the_scores_gave_no_way_to_tell_shape_from_chemistry(files, tmp_path):
    """SCORES.csv and HITS.sdf gave the final score alone: a chemist could not see how
    much of a hit's similarity came from shape and how much from its features (ROCS
    gives ShapeTanimoto and ColorTanimoto beside TanimotoCombo). Its three terms are now
    columns and SD properties, and similarity is their weighted mean."""
    weights = surfalign.align_defaults()
    w = [weights[f"{t}_score_weight"] for t in ("surface", "volume", "colour")]
    scores, hits = tmp_path / "s.csv", tmp_path / "h.sdf"
    proc = run_surfalign("screen", files["query"], files["surf"], "--scores", scores,
                         "-o", hits, "--quiet")
    assert proc.returncode == 0, proc.stderr
    rows = [r for r in csv.DictReader(open(scores)) if r["rank"]]
    assert len(rows) == len(LIBRARY_SMILES)
    for r in rows:
        terms = [float(r[f"{t}_similarity"]) for t in ("surface", "volume", "colour")]
        assert all(0.0 <= t <= 1.0 for t in terms)
        mean = sum(x * y for x, y in zip(w, terms)) / sum(w)
        assert float(r["similarity"]) == pytest.approx(mean, abs=2e-6), r
    assert len({r["surface_similarity"] for r in rows}) > 1
    for mol in Chem.SDMolSupplier(str(hits), removeHs=False):
        row = next(r for r in rows if r["name"] == mol.GetProp("_Name"))
        for t in ("surface", "volume", "colour"):
            assert mol.GetProp(f"surfalign_{t}_similarity") == \
                f"{float(row[f'{t}_similarity']):.6f}"


def test_a_surf_library_beside_the_file_it_was_prepared_from_ranked_every_molecule_twice(
        files, tmp_path):
    """`screen ref.sdf lib.surf lib.sdf`, the library beside the file it was prepared
    from, ranked every molecule twice (rank 1 and 2 the same molecule, both of source
    lib.sdf): refuse_repeated compares files given twice, not a file and a library of
    it. It is now refused before any work, as a file given twice is."""
    for library in ([str(files["surf"]), str(files["library"])],
                    [str(files["library"]), str(files["surf"])]):
        with pytest.raises(ValueError, match=r"library.sdf is given beside .*library.surf, "
                                             r"which was prepared from it"):
            surfalign.screen(str(files["query"]), library, threads=1)
    proc = run_surfalign("screen", files["query"], files["surf"], files["library"],
                         "--scores", tmp_path / "s.csv")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "which was prepared from it")
    other = write_sdf(tmp_path / "other.sdf", [embedded("CCN", "ethylamine")])
    result = surfalign.screen(str(files["query"]), [str(files["surf"]), str(other)],
                              threads=1)
    assert len(result.top(10)) == len(LIBRARY_SMILES) + 1


def test_a_surf_beside_its_file_from_another_directory_ranked_each_molecule_twice(
        files, tmp_path):
    """A library prepared from a relative name ("other.sdf"), screened from another
    directory beside its file ("../other.surf ../other.sdf"), ranked each molecule
    twice: the stored name was compared from where the screen ran. It is looked for
    beside the library too, where a library is usually made."""
    write_sdf(tmp_path / "other.sdf", [embedded("CCN", "ethylamine")])
    (tmp_path / "sub").mkdir()
    subprocess.run([*surfalign_command(), "prepare", "other.sdf", "-o", "other.surf",
                    "--quiet"], cwd=tmp_path, check=True, capture_output=True, timeout=300)
    proc = subprocess.run([*surfalign_command(), "screen", str(files["query"]),
                           "../other.surf", "../other.sdf", "--scores", "s.csv"],
                          cwd=tmp_path / "sub", capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "which was prepared from it" in proc.stderr, proc.stderr


def test_a_smiles_tables_columns_after_the_name_were_lost_from_the_hits(files, tmp_path):
    """A tab-separated SMILES table with a header (SMILES, ID, MW, pIC50) named each
    molecule by its ID, and MW and pIC50 were gone from HITS.sdf, where an SDF record's
    properties stay. The header names them as SD properties of the record (an empty
    cell none), so hits keep them, from the file as from its .surf library; without a
    header there are no names, and no properties."""
    table = tmp_path / "table.smi"
    table.write_text("SMILES\tID\tMW\tpIC50\nCc1ccccc1C\txylene\t106.2\t6.1\n"
                     "CCO\tethanol\t46.07\t\n")
    records = list(surfalign.read_molecules(str(table)))
    assert [(r.name, r.mol.GetPropsAsDict()) for r in records] == [
        ("xylene", {"MW": 106.2, "pIC50": 6.1}), ("ethanol", {"MW": 46.07})]
    surf = tmp_path / "table.surf"
    assert surfalign.prepare_library([str(table)], str(surf), threads=1)["errors"] == 0
    for library in (table, surf):
        out = tmp_path / f"hits_{library.suffix[1:]}.sdf"
        proc = run_surfalign("screen", files["query"], library, "-o", out, "--quiet",
                             "--threads", "1")
        assert proc.returncode == 0, proc.stderr
        assert _hit_properties(out)["xylene"] == {"MW": 106.2, "pIC50": 6.1}
    bare = tmp_path / "bare.smi"
    bare.write_text("Cc1ccccc1C\txylene\t106.2\n")
    (record,) = surfalign.read_molecules(str(bare))
    assert record.name == "xylene" and record.mol.GetPropsAsDict() == {}


def test_reading_options_beside_a_surf_library_were_ignored_without_a_word(files,
                                                                          tmp_path):
    """`screen query.sdf lib.surf --max-atoms 5` exited 0 with every molecule ranked:
    the reading options read the query, and a .surf library's molecules were read and
    prepared when it was made, so they do not apply to them. A note says so."""
    proc = run_surfalign("screen", files["query"], files["surf"], "--max-atoms", "50",
                         "--scores", tmp_path / "s.csv")
    assert proc.returncode == 0, proc.stderr
    assert "--max-atoms 50: the query is read so; the .surf library's molecules are as " \
        "they were prepared" in proc.stderr
    proc = run_surfalign("screen", files["query"], files["library"], "--max-atoms", "50",
                         "--scores", tmp_path / "t.csv")
    assert "the .surf library's" not in proc.stderr


def test_a_library_could_not_be_iterated_and_its_len_read_as_molecules(files):
    """`for row in Library(...)` was a TypeError, and len() (the conformers) read
    against a repr of "6 molecules" as a miscount. A library iterates over its
    conformers (LibraryRow) a chunk at a time, and the docstring says what len counts."""
    with Library(str(files["surf"])) as lib:
        rows = list(lib)
        assert len(rows) == len(lib) == lib.n_molecules() + 1     # ethanol's 2 conformers
        assert [r.name for r in rows] == [r.name for rows_ in lib.chunks(2) for r in rows_]
        assert "len" in Library.__doc__ and f"{lib.n_molecules()} molecules" in repr(lib)


def test_a_colour_term_left_out_of_the_score_was_reported_as_0(tmp_path):
    """Cyclohexane against cyclohexane: neither has a feature, so the final score left
    the colour term out ((surface + 0.5·volume) / 1.5), yet SCORES.csv, the SD records
    and to_dict() gave colour_similarity 0.000, and the documented weighted mean of the
    columns did not give similarity. A term left out is now no number: an empty cell,
    no SD property, None, as surface_rmsd where no point touches."""
    query = write_sdf(tmp_path / "q.sdf", [embedded("C1CCCCC1", "cyclohexane", seed=1)])
    library = write_sdf(tmp_path / "lib.sdf", [embedded("C1CCCCC1", "cyclohexane", seed=2),
                                               embedded("c1ccccc1O", "phenol", seed=2)])
    scores, hits = tmp_path / "s.csv", tmp_path / "h.sdf"
    proc = run_surfalign("screen", query, library, "--scores", scores, "-o", hits, "--quiet")
    assert proc.returncode == 0, proc.stderr
    rows = {r["name"]: r for r in csv.DictReader(open(scores))}
    assert rows["cyclohexane"]["colour_similarity"] == ""
    assert rows["phenol"]["colour_similarity"] != ""      # phenol has features: counted
    w = surfalign.align_defaults()
    apolar = rows["cyclohexane"]
    mean = (w["surface_score_weight"] * float(apolar["surface_similarity"]) +
            w["volume_score_weight"] * float(apolar["volume_similarity"])) / \
        (w["surface_score_weight"] + w["volume_score_weight"])
    assert float(apolar["similarity"]) == pytest.approx(mean, abs=2e-6)
    by_name = {m.GetProp("_Name"): m for m in Chem.SDMolSupplier(str(hits), removeHs=False)}
    assert not by_name["cyclohexane"].HasProp("surfalign_colour_similarity")
    assert by_name["phenol"].HasProp("surfalign_colour_similarity")
    result = surfalign.screen(str(query), str(library), threads=1)
    hit = next(h for h in result.hits if h.name == "cyclohexane")
    assert hit.to_dict()["colour_similarity"] is None
    (pose,) = surfalign.align(*(surfalign.read_molecule(str(p)) for p in (query, library)))
    assert np.isnan(pose.colour_similarity) and pose.to_dict()["colour_similarity"] is None


def test_a_list_of_a_files_records_ranked_each_conformer_as_a_molecule(tmp_path):
    """screen(query, "act.mol2") ranked 33 molecules where screen(query,
    list(read_molecules("act.mol2"))) ranked 40, one compound twice: the list's
    records were each a molecule, though conformers.py says one grouping rule serves
    surfalign.screen. Records read from a file are grouped as the file is; Mols made in
    Python stay one molecule each."""
    library = write_sdf(tmp_path / "lib.sdf", [embedded("CCO", "ethanol", n_confs=2),
                                               embedded("CCCO", "propanol")])
    query = embedded("Cc1ccccc1", "toluene", seed=3)
    from_file = surfalign.screen(query, str(library), threads=1)
    from_list = surfalign.screen(query, list(surfalign.read_molecules(str(library))),
                                 threads=1)
    assert [(h.name, h.index, h.n_conformers) for h in from_list.hits] == \
        [(h.name, h.index, h.n_conformers) for h in from_file.hits]
    assert len(from_list.hits) == 2
    mols = [surfalign.Molecule.from_rdkit(embedded("CCO", "same")) for _ in range(2)]
    assert len(surfalign.screen(query, mols, threads=1).hits) == 2


def test_a_screen_result_counted_its_failed_molecules_as_hits_and_said_1_errors(tmp_path):
    """repr(ScreenResult) said "3 hits, 1 errors" of two molecules ranked and one that
    failed: the failed one's row counted as a hit, and "1 errors"; Library and
    MultipleAlignment said "1 errors", "1 regions" alike."""
    lib = tmp_path / "lib.smi"
    lib.write_text("CCO ethanol\nC1CC bad_ring\nCCCO propanol\n")
    result = surfalign.screen(embedded("Cc1ccccc1", "toluene", seed=3), str(lib), threads=1)
    text = repr(result)
    assert "2 molecules ranked, 1 failed, 1 error:" in text, text
    assert "errors" not in text


def test_the_python_screen_of_a_surf_library_said_nothing_of_reading_options(files):
    """screen(query, "lib.surf", embed=True) gave no note where the command line says
    that the reading options read only the query: the rule was the command line's. It
    is the screen's now, in its result's notes, in the caller's words."""
    result = surfalign.screen(str(files["query"]), str(files["surf"]), embed=True,
                              max_atoms=50, threads=1)
    assert "embed=True, max_atoms=50: the query is read so; the .surf library's molecules " \
        "are as they were prepared" in result.notes
    assert not surfalign.screen(str(files["query"]), str(files["surf"]), threads=1).notes


def test_a_smiles_query_got_one_random_conformer_without_advice(tmp_path, files):
    """A SMILES query is one ETKDG conformer, a guess at its bound shape: the screen
    says so and how to score on several (in the front end's own spelling); a query
    given with conformers, or asked for more, gets no such note."""
    smi = tmp_path / "query.smi"
    smi.write_text("Cc1ccccc1 toluene\n")
    result = surfalign.screen(str(smi), str(files["surf"]), threads=1)
    advice = [n for n in result.notes if "a single conformer embedded in 3D by ETKDG" in n]
    assert len(advice) == 1 and "query_conformers=10" in advice[0], result.notes
    more = surfalign.screen(str(smi), str(files["surf"]), threads=1, query_conformers=2)
    assert not any("a single conformer" in n for n in more.notes), more.notes
    given = surfalign.screen(str(files["query"]), str(files["surf"]), threads=1)
    assert not any("a single conformer" in n for n in given.notes), given.notes
    proc = run_surfalign("screen", smi, files["surf"], "--scores", tmp_path / "s.csv",
                         "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    assert "surfalign: query toluene: a single conformer embedded in 3D by ETKDG" in \
        proc.stderr and "--query-conformers 10" in proc.stderr, proc.stderr


def test_interrupted_screen_summary_and_scores_looked_complete(files, tmp_path):
    """A screen stopped by Ctrl-C printed its usual summary ("2 molecules ranked ...")
    and said nothing of SCORES.csv being partial: now the summary says it was
    interrupted and the stderr line names the files that hold only what was done (the
    CSV keeps its columns)."""
    proc = _cli_screen_reading_through(files, tmp_path, """
        def broken(records):
            for k, record in enumerate(records):
                if k == 4:          # toluene and ethanol (its two conformers) done
                    raise KeyboardInterrupt
                yield record
        """, "-o", tmp_path / "h.sdf", "--chunk", "1", "--threads", "1", quiet=False)
    assert proc.returncode == 130, proc.stderr
    first = proc.stdout.splitlines()[0]
    assert "2 molecules ranked" in first and \
        first.endswith("(interrupted: the molecules done before Ctrl-C)"), proc.stdout
    line = proc.stderr.strip().splitlines()[-1]
    assert line == (f"surfalign screen: interrupted after 2 library molecules; "
                    f"{tmp_path / 's.csv'} and {tmp_path / 'h.sdf'} hold only those, ranked "
                    "(the rest of the library was not screened)"), proc.stderr
    with open(tmp_path / "s.csv", newline="") as f:
        reader = csv.reader(f)
        assert tuple(next(reader)) == CSV_COLUMNS and len(list(reader)) == 2


def test_screen_of_a_library_with_a_stored_error_exited_1_though_nothing_failed(
        files, tmp_path):
    """Every screen of a .surf library holding an error stored by `prepare` said it as
    a new error and exited 1 (breaking `set -e`), though nothing failed in that run: it
    is now labelled as stored, keeps its SCORES.csv row and leaves the exit status 0;
    an error of the run itself (a bad record of a molecule file beside it) still exits
    1, and many stored errors are one line."""
    lib = tmp_path / "lib.smi"
    lib.write_text("CCO ethanol\nC1CC bad_ring\nOc1ccccc1 phenol\n")
    surf = tmp_path / "lib.surf"
    surfalign.prepare_library([str(lib)], str(surf))
    proc = run_surfalign("screen", files["query"], surf, "--scores", tmp_path / "s.csv",
                         "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert_one_line(proc.stderr, f"{lib} record 2 (bad_ring): RDKit cannot read SMILES",
                    f"(stored when {surf} was prepared)")
    rows = read_csv(tmp_path / "s.csv")
    assert [(r["name"], r["rank"]) for r in rows][-1] == ("bad_ring", "")
    # an error of this run: exit 1, said as before
    other = tmp_path / "other.smi"
    other.write_text("CCC propane\nC1CC broken\n")
    proc = run_surfalign("screen", files["query"], surf, other, "--scores",
                         tmp_path / "s2.csv", "--quiet")
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert any(line.startswith(f"surfalign: {other} record 2 (broken)") and "stored" not in line
               for line in lines), proc.stderr
    # many stored errors: one line
    many = tmp_path / "many.smi"
    many.write_text("CCO ethanol\n" + "".join(f"C1CC bad{k}\n" for k in range(6)))
    surf = tmp_path / "many.surf"
    surfalign.prepare_library([str(many)], str(surf))
    proc = run_surfalign("screen", files["query"], surf, "--scores", tmp_path / "s3.csv",
                         "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert_one_line(proc.stderr, f"{surf}: 6 errors stored when it was prepared")
    assert len(read_csv(tmp_path / "s3.csv")) == 7


def test_screen_of_an_unfinished_library_gave_no_warning(files, tmp_path):
    """A library whose prepare was interrupted (SIGINT after its first chunks) was
    screened with exit 0, "N molecules ranked", and nothing said of the records never
    prepared: the library now marks each source read to its end, and a screen notes
    the one that was not (the command line and the Python notes) until prepare finishes
    it; a library from before the mark opens and claims nothing."""
    import h5py
    lib = tmp_path / "decoys.smi"
    lib.write_text("".join(f"{'C' * (2 + k)}O m{k}\n" for k in range(6)))
    surf = tmp_path / "lib.surf"

    def stop(done, total):
        if done >= 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        surfalign.prepare_library([str(lib)], str(surf), chunk=2, progress=stop)
    note = (f"{surf}: the prepare of {lib} stopped after record 4 (interrupted?); run "
            "`surfalign prepare` again with the same inputs to finish it")
    proc = run_surfalign("screen", files["query"], surf, "--scores", tmp_path / "s.csv")
    assert proc.returncode == 0, proc.stderr
    assert f"surfalign: {note}" in proc.stderr.splitlines(), proc.stderr
    assert "4 molecules ranked" in proc.stdout
    result = surfalign.screen(str(files["query"]), str(surf))
    assert f"{surf}: the prepare of {lib} stopped after record 4 (interrupted?); call " \
           "surfalign.prepare_library again with the same inputs to finish it" in result.notes
    # an old library, without the mark, says nothing; neither does a finished one
    old = tmp_path / "old.surf"
    import shutil
    shutil.copy(surf, old)
    with h5py.File(old, "r+") as f:
        del f.attrs["sources_read"]
    with Library(str(old)) as opened:
        assert opened.sources_read() == {} and opened.unfinished() == []
    surfalign.prepare_library([str(lib)], str(surf), chunk=2)
    proc = run_surfalign("screen", files["query"], surf, "--scores", tmp_path / "s2.csv")
    assert proc.returncode == 0 and "stopped" not in proc.stderr, proc.stderr
    assert "6 molecules ranked" in proc.stdout


def test_prepare_into_an_existing_library_merged_another_file_silently(tmp_path):
    """A mistyped `prepare other.sdf -o lib.surf` added other's records to a library of
    other files, with a note but exit 1 of its own records' errors only: a file the
    library holds no record of now stops the run before any work (exit 2, the library
    untouched) unless --append; the Python call alike unless append=True. The same
    command again still continues an interrupted run, also of a file it had not begun
    (every input is marked begun when the run starts)."""
    first, second, third = (tmp_path / f"{n}.smi" for n in "abc")
    first.write_text("CCO ethanol\nCCN ethylamine\n")
    second.write_text("CCC propane\n")
    third.write_text("CCCl chloroethane\n")
    surf = tmp_path / "lib.surf"
    assert run_surfalign("prepare", first, "-o", surf, "--threads", "1").returncode == 0
    before = surf.read_bytes()
    proc = run_surfalign("prepare", second, "-o", surf, "--threads", "1")
    assert proc.returncode == 2, proc.stderr
    assert_one_line(proc.stderr, f"{surf} exists and holds the records of {first}, none "
                    f"of {second}: --append adds them to it, --overwrite starts it afresh")
    assert "continuing it" not in proc.stderr
    assert surf.read_bytes() == before
    with pytest.raises(LibraryError, match=r"append=True adds them to it, another output "
                                           r"name starts afresh"):
        surfalign.prepare_library([str(second)], str(surf), threads=1)
    assert surf.read_bytes() == before
    # a run of two files that stopped before its second: the same command continues it
    with Library(str(surf)) as lib:
        fingerprint, options = lib.fingerprint, lib.options
    with LibraryWriter(str(surf), fingerprint, options) as writer:
        writer.mark_sources(begun=[str(third)])
    proc = run_surfalign("prepare", first, third, "-o", surf, "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    counts = surfalign.prepare_library([str(second)], str(surf), threads=1, append=True)
    assert counts["molecules"] == 1
    with Library(str(surf)) as lib:
        assert [r.name for r in lib.rows()] == ["ethanol", "ethylamine", "chloroethane",
                                                "propane"]
        assert lib.unfinished() == []


# ------------------------------------------------------------------ damaged libraries

@pytest.fixture(scope="module")
def tiny_surf(tmp_path_factory):
    """tiny.surf: a library of two molecules (toluene, ethanol), for copies to damage."""
    d = tmp_path_factory.mktemp("tiny")
    sdf = write_sdf(d / "tiny.sdf", [embedded("Cc1ccccc1", "toluene"),
                                     embedded("CCO", "ethanol")])
    surf = d / "tiny.surf"
    counts = surfalign.prepare_library([str(sdf)], str(surf), threads=1)
    assert counts["conformers"] == 2 and counts["errors"] == 0
    return surf


def _damaged_copy(tiny_surf, tmp_path, change):
    """A copy of tiny.surf changed by change(h5py.File) (or, for bytes, change(bytes)
    returning bytes)."""
    import h5py
    damaged = tmp_path / "damaged.surf"
    damaged.write_bytes(tiny_surf.read_bytes())
    if change.__name__.startswith("bytes_"):
        damaged.write_bytes(change(damaged.read_bytes()))
    else:
        with h5py.File(damaged, "r+") as f:
            change(f)
    return damaged


def _set_committed(values):
    def change(f):
        f["meta/committed"][:] = values
    return change


def _set_attribute(name, value):
    def change(f):
        if value is None:
            del f.attrs[name]
        else:
            f.attrs[name] = value
    return change


def bytes_root_btree_signature(data: bytes) -> bytes:
    # the first B-tree node (of the root group's links): "wrong B-tree signature"
    at = data.index(b"TREE")
    return data[:at] + b"XREE" + data[at + 4:]


def _no_meta(f):
    del f["meta"]


@pytest.mark.parametrize("change, says", [
    (_set_committed([99, 0]), "its committed row counts [99, 0] exceed its rows "
                              "(2 conformers, 0 errors)"),
    (_set_committed([3, 99]), "its committed row counts [3, 99] exceed its rows"),
    (_set_committed([-1, -1]), "its committed row counts [-1, -1] are negative"),
    (_no_meta, "it has no meta/committed"),
    (_set_attribute("options", None), "it has no options attribute"),
    (_set_attribute("options", "[1,2]"), "its options attribute is [1, 2], not a JSON object"),
    (_set_attribute("options", "{bad"), "its options attribute is no JSON"),
    (_set_attribute("format_version", "1"), "its format_version attribute is '1', not a "
                                            "whole number"),
    (_set_attribute("conformers", "x"), "its conformers attribute is 'x', not a whole number"),
    (bytes_root_btree_signature, "HDF5 cannot read it ("),
], ids=["committed-past-conformers", "committed-past-errors", "committed-negative",
        "no-meta", "no-options", "options-a-list", "options-not-json",
        "format-version-text", "conformers-text", "byte-damage"])
def test_a_damaged_surf_was_an_internal_error_naming_no_file(tiny_surf, tmp_path, change,
                                                             says):
    """A library damaged in its committed counts, meta group, root attributes or HDF5
    structure stopped screen and prepare with "internal error: IndexError: list index
    out of range" (or a KeyError, ValueError, OSError; or a bare JSON message) naming no
    file. Opening it now says, in one line, which library and what is wrong, for every
    front end (the check is Library's), and prepare leaves no output behind."""
    damaged = _damaged_copy(tiny_surf, tmp_path, change)
    expected = f"{damaged}: not a readable surfalign library: {says}"
    with pytest.raises(LibraryError) as caught:
        Library(str(damaged))
    assert expected in str(caught.value) and "prepare it again" in str(caught.value)
    query = write_sdf(tmp_path / "q.sdf", [embedded("Cc1ccccc1", "q", seed=3)])
    for args in (("screen", query, damaged, "--scores", tmp_path / "s.csv"),
                 ("prepare", damaged, "-o", tmp_path / "new.surf")):
        proc = run_surfalign(*args, "--quiet")
        assert proc.returncode == 2, proc.stderr
        assert_one_line(proc.stderr, expected)
        assert "internal error" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["damaged.surf", "q.sdf"]


def bytes_last_btree_signature(data: bytes) -> bytes:
    # the last B-tree node, of a dataset's chunks: the file opens, its rows do not read
    at = data.rindex(b"TREE")
    return data[:at] + b"XREE" + data[at + 4:]


def test_prepare_of_a_damaged_surf_left_an_empty_library_behind(tiny_surf, tmp_path):
    """`prepare damaged.surf -o new.surf` stopped with an error (exit 2) and left new.surf,
    an empty library, behind; a second run then continued it. A library the call
    created that holds no row when it stops is now removed; one that existed before the
    call is kept."""
    damaged = _damaged_copy(tiny_surf, tmp_path, bytes_last_btree_signature)
    new = tmp_path / "new.surf"
    proc = run_surfalign("prepare", damaged, "-o", new, "--quiet")
    assert proc.returncode == 2, proc.stderr
    assert_one_line(proc.stderr, f"{damaged}: damaged library: conformers 1-2 cannot be read")
    assert not new.exists()
    with pytest.raises(LibraryError, match="cannot be read"):
        surfalign.prepare_library(str(damaged), str(new), threads=1)
    assert not new.exists()
    # an empty library that was there before the call is not this call's to remove
    with Library(str(tiny_surf)) as lib:
        fingerprint, options = lib.fingerprint, lib.options
    LibraryWriter(str(new), fingerprint, options).close()
    with pytest.raises(LibraryError, match="cannot be read"):
        surfalign.prepare_library(str(damaged), str(new), threads=1)
    with Library(str(new)) as lib:
        assert len(lib) == 0


def test_a_damaged_row_was_said_of_its_source_file_not_of_its_library(tiny_surf, tmp_path):
    """A row of a damaged library was reported as "tiny.sdf record 2 (ethanol): conformer
    0: its prepared surface in the library does not read back ...": the record's source
    file, not the library, so of several libraries screened the damaged one was not
    told. The message now names the library too; the scores stay keyed by the record."""
    def change(f):
        state = bytearray(f["conformers/state"][1])
        state[len(state) // 2] ^= 0xFF
        f["conformers/state"][1] = np.frombuffer(bytes(state), np.uint8)
    damaged = _damaged_copy(tiny_surf, tmp_path, change)
    sound = tmp_path / "sound.surf"
    sound.write_bytes(tiny_surf.read_bytes())
    query = write_sdf(tmp_path / "q.sdf", [embedded("Cc1ccccc1", "q", seed=3)])
    scores = tmp_path / "s.csv"
    proc = run_surfalign("screen", query, sound, damaged, "--scores", scores, "--quiet")
    assert proc.returncode == 1, proc.stderr
    assert_one_line(proc.stderr, "record 2 (ethanol): conformer 0: its prepared surface in "
                    f"the library {damaged} does not read back")
    with open(scores, newline="") as f:
        failed = [r for r in csv.DictReader(f) if not r["rank"]]
    assert [(r["name"], r["source"]) for r in failed] == [
        ("ethanol", str(tiny_surf.with_suffix(".sdf")))], failed
    # prepared again, the row is its record's error, said of the library too
    proc = run_surfalign("prepare", damaged, "-o", tmp_path / "new.surf", "--quiet")
    assert f"in the library {damaged} does not read back" in proc.stderr, proc.stderr


def test_append_marks_of_a_respelled_resume_an_old_library_and_a_missing_file(
        tmp_path, monkeypatch):
    """The review of the --append change: a run interrupted before b.smi and resumed as
    ./b.smi stored b's rows but left b.smi marked unfinished for ever; a library from
    before the marks could not be continued by the same command; and a mistyped input
    was told to --append, then marked as read."""
    import h5py
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.smi").write_text("CCO ethanol\nCCN ethylamine\n")
    (tmp_path / "b.smi").write_text("CCC propane\n")
    surfalign.prepare_library(["a.smi"], "lib.surf", threads=1)
    with Library("lib.surf") as lib:
        fingerprint, options = lib.fingerprint, lib.options
    with LibraryWriter("lib.surf", fingerprint, options) as writer:
        writer.mark_sources(begun=["b.smi"])          # as a run stopped before b.smi
    surfalign.prepare_library(["./a.smi", "./b.smi"], "lib.surf", threads=1)
    with Library("lib.surf") as lib:
        assert lib.sources_read() == {"a.smi": True, "b.smi": True}
        assert lib.unfinished() == []
        assert [r.source for r in lib.rows()] == ["a.smi", "a.smi", "b.smi"]
    # a library without the marks: the same command continues it, claiming nothing
    surfalign.prepare_library(["a.smi"], "old.surf", threads=1)
    with h5py.File("old.surf", "r+") as f:
        del f.attrs["sources_read"]
    proc = run_surfalign("prepare", "a.smi", "b.smi", "-o", "old.surf", "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    # a file that does not exist: the reader's error, not --append's advice, no mark
    proc = run_surfalign("prepare", "a.smi", "typo.smi", "-o", "lib.surf", "--threads", "1")
    assert "--append" not in proc.stderr and "typo.smi" in proc.stderr, proc.stderr
    with Library("lib.surf") as lib:
        assert "typo.smi" not in lib.sources_read()


def test_scores_to_standard_output_were_refused(files, tmp_path):
    """`screen Q LIB --scores -` was refused ("needs a file name, not '-'") where
    `--json -` works elsewhere: the ranked rows now go to standard output at the end,
    alone (no summary), the same rows as SCORES.csv, and no .partial file is made."""
    import csv
    import io
    scores = tmp_path / "scores.csv"
    to_file = run_surfalign("screen", files["query"], files["surf"], "--scores", scores,
                            "--threads", "1")
    assert to_file.returncode == 0, to_file.stderr
    proc = subprocess.run([*surfalign_command(), "screen", str(files["query"]),
                           str(files["surf"]), "--scores", "-", "--threads", "1"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.reader(io.StringIO(proc.stdout)))
    assert tuple(rows[0]) == CSV_COLUMNS
    with open(scores, newline="") as f:
        expected = list(csv.reader(f))
    drop = CSV_COLUMNS.index("seconds")
    assert [r[:drop] for r in rows] == [r[:drop] for r in expected]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scores.csv"]
