"""`surfalign prepare OLD.surf -o NEW.surf` (prepare_library of a .surf): a library's
stored conformers prepared again from their mol blocks, keeping what names them. The
libraries are a few SMILES with --conformers 2 and one SMILES that does not read."""

from __future__ import annotations

import re
import shutil
import struct

import numpy as np
import pytest
from rdkit import Chem
from rdkit.Chem import AllChem

import surfalign
from surfalign.library import Library, row_checksum

from conftest import assert_one_line, run_surfalign

SMILES = "CCO ethanol\nOc1ccccc1 phenol\nC1CC not_a_ring\nCC(N)=O acetamide\n"


@pytest.fixture(scope="module")
def old(tmp_path_factory):
    """old.surf: three molecules of 2 generated conformers each (ethanol may have
    fewer: RMSD pruning) and the stored error of the SMILES that does not read; a
    query (toluene)."""
    d = tmp_path_factory.mktemp("reprepare")
    smi = d / "lib.smi"
    smi.write_text(SMILES)
    surf = d / "old.surf"
    counts = surfalign.prepare_library([str(smi)], str(surf), conformers=2, threads=1)
    assert counts["errors"] == 1 and counts["molecules"] == 3
    query = Chem.AddHs(Chem.MolFromSmiles("Cc1ccccc1"))
    AllChem.EmbedMolecule(query, randomSeed=3)
    query.SetProp("_Name", "toluene")
    return {"dir": d, "smi": smi, "surf": surf, "query": query}


def _rows(path):
    with Library(str(path)) as lib:
        return lib.rows(), lib.errors(), lib.fingerprint, lib.conformers


def _names(rows):
    return [(r.name, r.source, r.index, r.molecule, r.conformer) for r in rows]


def test_a_prepared_again_library_keeps_its_rows_and_is_its_mol_blocks_prepared(old,
                                                                                 tmp_path):
    """Every conformer keeps name, source, record index, molecule and conformer number,
    the stored error is carried over once, and the surfaces are those of the same mol
    blocks written to an SDF and prepared as molecule files: the same points and the
    same screen scores."""
    new = tmp_path / "new.surf"
    errors = []
    counts = surfalign.prepare_library(str(old["surf"]), str(new), threads=1,
                                       on_error=errors.append)
    rows, errs, fp, k = _rows(old["surf"])
    again, again_errs, again_fp, again_k = _rows(new)
    assert counts["conformers"] == len(rows) and counts["errors"] == 1
    assert _names(again) == _names(rows)
    assert errors == errs == again_errs and errs[0].name == "not_a_ring"
    assert again_fp == fp and again_k == k == 2
    # the same mol blocks as an SDF of their own
    sdf = tmp_path / "blocks.sdf"
    with open(sdf, "w") as f:
        for r in rows:
            f.write(r.name + "\n" + r.molblock.split("\n", 1)[1] + "$$$$\n")
    from_sdf = tmp_path / "sdf.surf"
    surfalign.prepare_library(str(sdf), str(from_sdf), threads=1, add_hs=False)
    sdf_rows = _rows(from_sdf)[0]
    assert len(sdf_rows) == len(again)
    for a, b in zip(again, sdf_rows):
        pa, pb = a.prepared({}), b.prepared({})
        np.testing.assert_array_equal(pa.points, pb.points)
        np.testing.assert_array_equal(pa.normals, pb.normals)
        assert a.molblock == b.molblock
    x = surfalign.screen(old["query"], str(new), threads=1)
    y = surfalign.screen(old["query"], str(from_sdf), threads=1)
    assert [(h.name, h.conformer, h.similarity) for h in x if not h.error] == \
        [(h.name, h.conformer, h.similarity) for h in y if not h.error]


def test_a_library_prepared_again_without_surface_hydrogens_is_screened_with_it(old,
                                                                               tmp_path):
    new = tmp_path / "heavy.surf"
    surfalign.prepare_library(str(old["surf"]), str(new), threads=1,
                              surface_hydrogens=False)
    rows, _, fp, _ = _rows(old["surf"])
    again, _, again_fp, _ = _rows(new)
    assert again_fp != fp
    with Library(str(new)) as lib:
        assert lib.options["surface_hydrogens"] is False
    assert _names(again) == _names(rows)
    assert all(a.n_points < r.n_points for a, r in zip(again, rows))
    hits = surfalign.screen(old["query"], str(new), threads=1)
    assert all(h.similarity > 0 for h in hits if not h.error)


def test_preparing_a_library_again_resumes_after_an_interruption(old, tmp_path):
    """Stopped after its first chunk, the same call continues; the rows are an
    uninterrupted run's and the old library's error is reported once in all."""
    new = tmp_path / "resumed.surf"
    errors = []

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        surfalign.prepare_library(str(old["surf"]), str(new), chunk=1, threads=1,
                                  progress=stop, on_error=errors.append)
    first = len(Library(str(new)))
    rows = _rows(old["surf"])[0]
    assert 0 < first < len(rows)
    counts = surfalign.prepare_library(str(old["surf"]), str(new), chunk=1, threads=1,
                                       on_error=errors.append)
    assert counts["skipped"] == first
    again, again_errs, _, _ = _rows(new)
    assert _names(again) == _names(rows) and len(errors) == len(again_errs) == 1
    counts = surfalign.prepare_library(str(old["surf"]), str(new), on_error=errors.append)
    assert counts["conformers"] == 0 and counts["errors"] == 0 and len(errors) == 1


def test_cli_prepare_of_a_surf_refuses_conformers_other_inputs_and_itself(old, tmp_path):
    out = tmp_path / "new.surf"
    for args, words in (((old["surf"], "--conformers", "2"), "--conformers"),
                        ((old["surf"], old["smi"]), "on its own"),
                        ((old["surf"],), "cannot be the output")):
        target = old["surf"] if words == "cannot be the output" else out
        proc = run_surfalign("prepare", *args, "-o", target)
        assert proc.returncode == 2, proc.stderr
        assert_one_line(proc.stderr, str(old["surf"]), words)
        assert not out.exists()
    with pytest.raises(ValueError, match="conformers"):
        surfalign.prepare_library(str(old["surf"]), str(out), conformers=3)


def _stale(old, path, fingerprint: bool):
    """A copy of old.surf as an earlier build wrote it: every state of the state
    version before this build's, and (fingerprint) an earlier surfalign's fingerprint."""
    import h5py
    shutil.copy(old["surf"], path)
    with h5py.File(path, "r+") as f:
        states = f["conformers/state"]
        for i in range(states.shape[0]):
            state = np.asarray(states[i], dtype=np.uint8).tobytes()
            (version,) = struct.unpack("<I", state[:4])
            states[i] = np.frombuffer(struct.pack("<I", version - 1) + state[4:], np.uint8)
            # the earlier build wrote its rows' checksums of what it wrote
            block = f["conformers/molblock"][i]
            f["conformers/checksum"][i] = row_checksum(
                block.decode() if isinstance(block, bytes) else block,
                struct.pack("<I", version - 1) + state[4:])
        if fingerprint:
            rest = f.attrs["fingerprint"].split("; ", 1)[1]
            f.attrs["fingerprint"] = "surfalign 0.0.9; " + rest
    return path


def _query_file(old, tmp_path):
    query = tmp_path / "query.sdf"
    with Chem.SDWriter(str(query)) as w:
        w.write(old["query"])
    return query


@pytest.mark.parametrize("fingerprint", [False, True])
def test_a_library_of_an_earlier_state_version_is_refused_and_prepared_again(old, tmp_path,
                                                                            fingerprint):
    """A library of an earlier build (states of another state version; with or without
    another fingerprint): screen refuses it in one line naming the command that
    prepares it again; that command reads only its mol blocks and keeps every row's
    names, and the new library screens."""
    stale = _stale(old, tmp_path / "stale.surf", fingerprint)
    query = _query_file(old, tmp_path)
    proc = run_surfalign("screen", query, stale, "--scores", tmp_path / "s.csv")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, f"prepare {stale} -o NEW.surf")
    new = tmp_path / "new.surf"
    proc = run_surfalign("prepare", stale, "-o", new)
    assert proc.returncode == 1, proc.stderr        # the carried-over error
    assert re.search(r"not_a_ring", proc.stderr)
    assert _names(_rows(new)[0]) == _names(_rows(old["surf"])[0])
    proc = run_surfalign("screen", query, new, "--scores", tmp_path / "s.csv", "--overwrite")
    # the error row of not_a_ring, said as stored: no failure of the screen (exit 0)
    assert proc.returncode == 0, proc.stderr
    assert_one_line(proc.stderr, "not_a_ring", f"(stored when {new} was prepared)")


def test_bug_screen_of_a_library_of_another_state_version_was_an_internal_error(old,
                                                                                 tmp_path):
    """A library whose fingerprint is this build's but whose states are of another
    state version (the layout changes within a release) passed screen's checks and
    stopped the run on its first molecule as "internal error: ValueError: a
    PreparedSurface pickled with state version ...", and `prepare` appended rows of
    this build's state version to it. Both now refuse it before any work, naming the
    library and the command that prepares it again."""
    stale = _stale(old, tmp_path / "stale.surf", fingerprint=False)
    with pytest.raises(ValueError, match=rf"^{re.escape(str(stale))} holds prepared "
                                         r"surfaces this surfalign cannot read \(.*state "
                                         rf"version.*\); .*surfalign.prepare_library\("
                                         rf"{re.escape(repr(str(stale)))}, 'NEW.surf'\)$"):
        surfalign.screen(old["query"], str(stale), threads=1)
    proc = run_surfalign("prepare", old["smi"], "-o", stale, "--conformers", "2")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "cannot read", f"prepare {stale} -o NEW.surf")


def test_preparing_again_reads_the_library_a_molecule_at_a_time_and_restores_no_state(
        old, tmp_path, monkeypatch):
    """With one molecule's rows read at a time the molecules come out whole and in
    order, and no stored state is restored or even read on the way."""
    from surfalign import library

    def no_state(row):
        raise AssertionError("a state was restored")

    monkeypatch.setattr(library, "_READ_ROWS", 1)
    monkeypatch.setattr(library.LibraryRow, "surface", no_state)
    new = tmp_path / "new.surf"
    surfalign.prepare_library(str(old["surf"]), str(new), threads=1, chunk=2)
    with Library(str(new)) as lib:
        again = lib.rows(states=False)
    assert _names(again) == _names(_rows(old["surf"])[0])


def test_cli_prepare_of_a_surf_opened_the_old_library_four_times(old, tmp_path, monkeypatch):
    """`surfalign prepare OLD.surf -o NEW` opened OLD.surf four times (the command's
    check, prepare_library's, its rows', its errors'): now the command's check (a file
    that is no library stops the run before an output is replaced) and one open that
    reads conformers, rows and errors; the new library is the same."""
    import h5py
    from surfalign.cli import main
    opened = []
    real = h5py.File

    def counting(name, *args, **kwargs):
        opened.append(str(name))
        return real(name, *args, **kwargs)

    monkeypatch.setattr(h5py, "File", counting)
    new = tmp_path / "new.surf"
    assert main(["prepare", str(old["surf"]), "-o", str(new), "--threads", "1",
                 "--quiet"]) == 1          # the old library's stored error, carried
    assert opened.count(str(old["surf"])) == 2
    again, errors, _, k = _rows(new)
    rows, old_errors, _, old_k = _rows(old["surf"])
    assert _names(again) == _names(rows) and len(errors) == len(old_errors) == 1
    assert k == old_k == 2


def test_a_library_of_another_format_version_was_told_to_be_prepared_again_by_prepare(
        old, tmp_path):
    """A library of another format version was refused with "prepare the library again
    with this version (surfalign prepare)", which `surfalign prepare OLD.surf` itself
    refuses (only a library of this format reads back): it names the molecule files.
    Refused before any output is created, by the command and by prepare_library."""
    import h5py
    from surfalign.library import LibraryError
    stale = tmp_path / "v0.surf"
    shutil.copy(old["surf"], stale)
    with h5py.File(stale, "r+") as f:
        f.attrs["format_version"] = 0
    new = tmp_path / "new.surf"
    proc = run_surfalign("prepare", stale, "-o", new)
    assert proc.returncode == 2, proc.stderr
    assert_one_line(proc.stderr, str(stale), "format version 0",
                    "from its molecule files (surfalign prepare FILES -o NEW.surf)")
    assert "(surfalign prepare)" not in proc.stderr
    with pytest.raises(LibraryError, match="from its molecule files"):
        surfalign.prepare_library(str(stale), str(new))
    assert not new.exists()


def test_prepare_library_of_a_surf_that_is_no_library_creates_no_output(tmp_path):
    """A .surf input that is not a library (or is missing) is refused by prepare_library
    before the output is created: the one open of the old library comes first."""
    from surfalign.library import LibraryError
    bad = tmp_path / "bad.surf"
    bad.write_text("hello\n")
    new = tmp_path / "new.surf"
    for path, words in ((bad, "not a surfalign library"), (tmp_path / "gone.surf",
                                                            "no such file")):
        with pytest.raises(LibraryError, match=words):
            surfalign.prepare_library(str(path), str(new))
        assert not new.exists()


def test_the_advice_to_prepare_a_library_again_left_out_the_options_that_differ(old,
                                                                                tmp_path):
    """A library refused for its options was to be prepared again "with these
    options: surfalign prepare OLD.surf -o NEW.surf", a command that prepares with the
    defaults, not with the --spacing or --no-surface-hydrogens the run asked for; and a
    Python caller was given that shell command. The advice now carries every option
    not at its default, as flags on the command line and as keywords in Python."""
    from surfalign.library import prepare_again
    surf = str(old["surf"])
    assert prepare_again(surf, {"spacing": 2.5, "surface_hydrogens": False,
                                "probe_radius": 1.4}, "cli") == \
        f"surfalign prepare {surf} -o NEW.surf --spacing 2.5 --no-surface-hydrogens"
    assert prepare_again(surf, {"spacing": 2.5}, "python") == \
        f"surfalign.prepare_library({surf!r}, 'NEW.surf', spacing=2.5)"
    query = _query_file(old, tmp_path)
    proc = run_surfalign("screen", query, surf, "--spacing", "2.5",
                         "--scores", tmp_path / "s.csv")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, f"prepare {surf} -o NEW.surf --spacing 2.5")
    with pytest.raises(ValueError, match=re.escape(
            f"surfalign.prepare_library({surf!r}, 'NEW.surf', spacing=2.5)")):
        surfalign.screen(str(query), surf, spacing=2.5, threads=1)
    proc = run_surfalign("prepare", old["smi"], "-o", surf, "--no-surface-hydrogens")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, f"prepare {surf} -o NEW.surf --no-surface-hydrogens")
    # what the advice says does what it says: the library it makes screens so
    new = tmp_path / "NEW.surf"
    proc = run_surfalign("prepare", surf, "-o", new, "--spacing", "2.5", "--quiet")
    assert proc.returncode in (0, 1), proc.stderr
    proc = run_surfalign("screen", query, new, "--spacing", "2.5", "--scores",
                         tmp_path / "s2.csv")
    assert proc.returncode in (0, 1) and "prepared with" not in proc.stderr, proc.stderr
