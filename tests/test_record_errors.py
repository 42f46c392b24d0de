"""Which failed records a run reports: a screen of a .surf library the ones its molecule
file gives, a screen stopped part way those of what it screened, and `surfalign
prepare` (its exit status) those of its own run. Each test writes its own small SDF."""

import pytest
from rdkit import Chem
from rdkit.Chem import AllChem

import surfalign
from surfalign.screen import Screen

from conftest import run_surfalign


def _record(smiles: str, name: str) -> str:
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    assert AllChem.EmbedMolecule(mol, randomSeed=7) == 0
    mol.SetProp("_Name", name)
    return Chem.MolToMolBlock(mol) + "$$$$\n"


def _unreadable(name: str) -> str:
    """A record RDKit cannot read (an element 'Xx'), named `name`."""
    return _record("CCN", name).replace(" N ", " Xx", 1)


def _write(path, *records):
    path.write_text("".join(records))
    return path


def _failed(result) -> list:
    return [(h.name, h.index) for h in result.hits if h.error]


def _errors(result) -> list:
    return sorted((e.name, e.index) for e in result.errors)


@pytest.mark.parametrize("conformers", [0, 2])
def test_a_failed_record_named_as_a_molecule_elsewhere_lost_its_row_screening_a_surf(
        tmp_path, conformers):
    """A .surf library's stored errors were told from its molecules' failed conformer
    records by name: a record that failed, named as a molecule stored further up the
    file (not consecutive: a molecule of its own, as the file's screen ranks it), had no
    row in the scores, though still an error. Screening the library now gives the rows
    screening its file gives: a failed record right after its molecule's, of its name,
    is of that molecule (no row); one after another molecule is a molecule that
    failed."""
    library = _write(tmp_path / "lib.sdf", _record("CCO", "twin"), _unreadable("twin"),
                     _record("CCC", "propane"), _unreadable("twin"))
    query = _write(tmp_path / "query.sdf", _record("CCCO", "propanol"))
    surf = tmp_path / "lib.surf"
    counts = surfalign.prepare_library([str(library)], str(surf), conformers=conformers,
                                       threads=1)
    assert counts["errors"] == 2
    direct = surfalign.screen(str(query), str(library), conformers=conformers, threads=1)
    prepared = surfalign.screen(str(query), str(surf), threads=1)
    assert _failed(direct) == [("twin", 3)]
    assert _failed(prepared) == _failed(direct)
    assert _errors(prepared) == _errors(direct) == [("twin", 1), ("twin", 3)]


def test_a_molecule_whose_records_all_failed_was_a_row_per_record_screening_a_surf(tmp_path):
    """Two consecutive failed records of one name are one molecule (conformer_groups),
    one row of its file's scores; a .surf library of it gave a row per record."""
    library = _write(tmp_path / "lib.sdf", _record("CCC", "propane"), _unreadable("bad"),
                     _unreadable("bad"), _record("CCO", "ethanol"))
    query = _write(tmp_path / "query.sdf", _record("CCCO", "propanol"))
    surf = tmp_path / "lib.surf"
    surfalign.prepare_library([str(library)], str(surf), threads=1)
    direct = surfalign.screen(str(query), str(library), threads=1)
    prepared = surfalign.screen(str(query), str(surf), threads=1)
    assert _failed(direct) == _failed(prepared) == [("bad", 1)]
    assert _errors(prepared) == _errors(direct) == [("bad", 1), ("bad", 2)]


@pytest.mark.parametrize("surf", [False, True])
def test_a_two_thread_screen_stopped_early_reported_errors_of_the_chunk_read_ahead(
        tmp_path, surf):
    """Two threads read the next chunk while one is aligned: a Screen stopped after two
    chunks had, in result().errors, the failed records of the chunk read ahead, which
    it never screened nor gave as hits (one thread had none). Its errors are now those
    of the chunks it gave, on any number of threads; read_errors_left() still has the
    others."""
    library = _write(tmp_path / "lib.sdf", _record("CCO", "ethanol"),
                     _record("CCC", "propane"), _unreadable("broken"),
                     _record("CCCC", "butane"))
    query = _write(tmp_path / "query.sdf", _record("CCCO", "propanol"))
    if surf:
        library_path = tmp_path / "lib.surf"
        surfalign.prepare_library([str(library)], str(library_path), threads=1)
    else:
        library_path = library
    for threads in (1, 2):
        run = Screen(str(query), str(library_path), chunk=1, threads=threads)
        chunks = run.run()
        given = [next(chunks), next(chunks)]
        chunks.close()              # as a broken loop leaves it
        result = run.result()
        assert [h.name for c in given for h in c.hits] == \
            [h.name for h in result.hits] == ["ethanol", "propane"]
        assert result.errors == [], threads
    full = surfalign.screen(str(query), str(library_path), chunk=1, threads=2)
    assert _errors(full) == [("broken", 2)]


def test_a_continued_prepare_exited_1_for_errors_an_earlier_run_stored(tmp_path):
    """`surfalign prepare` adding a file to a library with an earlier run's failed
    records exited 1 with "0 errors" said of its own records: the status now says this
    run's failures, as its --help says; the summary still counts what the library
    holds. A run that skips every record (all stored) has none of its own either."""
    first = _write(tmp_path / "first.sdf", _record("CCO", "ethanol"), _unreadable("bad"))
    second = _write(tmp_path / "second.sdf", _record("CCC", "propane"))
    surf = tmp_path / "lib.surf"
    proc = run_surfalign("prepare", first, "-o", surf, "--threads", "1")
    assert proc.returncode == 1, proc.stderr
    proc = run_surfalign("prepare", second, "-o", surf, "--threads", "1", "--append")
    assert proc.returncode == 0, proc.stderr
    assert f"{surf}: 1 molecule, 1 conformer added, 0 errors; 2 conformers and 1 error " \
        "in all" in proc.stdout
    proc = run_surfalign("prepare", first, "-o", surf, "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    assert "2 records already stored, 0 errors" in proc.stdout
    proc = run_surfalign("prepare", first, second, "-o", tmp_path / "new.surf",
                         "--threads", "1")
    assert proc.returncode == 1, proc.stderr
    help_text = run_surfalign("prepare", "--help").stdout
    assert "1 some records failed in this run" in " ".join(help_text.split())


def test_the_hydrogens_note_counted_a_record_that_failed(tmp_path):
    """`align Q bad.smi`, the second SMILES unreadable, said "2 of 3 records" got
    hydrogens and were embedded: the record that failed got neither and has its own
    line, so the count is of the records read."""
    query = _write(tmp_path / "q.sdf", _record("Cc1ccccc1", "toluene"))
    smiles = tmp_path / "bad.smi"
    smiles.write_text("CCO ethanol\nC1CC(( broken\nc1ccccc1O phenol\n")
    proc = run_surfalign("align", query, smiles, "-o", tmp_path / "out.sdf",
                         "--threads", "1")
    assert proc.returncode == 1, proc.stderr
    assert "record 2 (broken)" in proc.stderr and "Traceback" not in proc.stderr
    assert f"{smiles}: 2 of 2 records embedded in 3D" in proc.stderr, proc.stderr
    assert "of 3 records" not in proc.stderr, proc.stderr
