"""Output files (surfalign.files) and the stderr reporter of the command line."""

import io
import json
import os

import pytest

from surfalign import RecordError
from surfalign.cli._common import BatchNotes, Reporter
from surfalign.files import (OutputError, UniqueNames, atomic_path, check_output_file,
                            refuse_existing,
                             prepare_output_dir, safe_file_stem, write_json)


def test_atomic_path_leaves_nothing_when_the_writer_fails(tmp_path):
    target = tmp_path / "out.json"
    with pytest.raises(RuntimeError):
        with atomic_path(str(target)) as tmp:
            with open(tmp, "w") as f:
                f.write("half a fi")
            raise RuntimeError("crash while writing")
    assert os.listdir(tmp_path) == []


def test_bug_output_into_a_missing_directory_named_the_temporary_file(tmp_path):
    # the Python API (write_alignment_html, Surface.write_ply) said
    # "No such file or directory: '.../.view.html.ng1ud2yn.tmp'"
    target = tmp_path / "missing" / "view.html"
    with pytest.raises(FileNotFoundError) as info:
        with atomic_path(str(target)):
            pass
    assert info.value.filename == str(target) and ".tmp" not in str(info.value)


def test_atomic_path_replaces_only_when_complete(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    write_json(str(target), {"a": 1.5, "b": float("nan")})
    assert json.loads(target.read_text()) == {"a": 1.5, "b": None}   # no NaN in JSON
    assert os.listdir(tmp_path) == ["out.json"]
    assert oct(target.stat().st_mode & 0o777) != oct(0o600)          # not mkstemp's mode


def test_check_output_file(tmp_path):
    check_output_file(str(tmp_path / "new.json"))
    check_output_file("-")
    with pytest.raises(OutputError, match="does not exist"):
        check_output_file(str(tmp_path / "missing" / "x.json"))
    with pytest.raises(OutputError, match="is a directory"):
        check_output_file(str(tmp_path))
    assert os.listdir(tmp_path) == []          # the check leaves no file behind
    (tmp_path / "old.json").write_text("earlier")
    with pytest.raises(OutputError, match="old.json: it exists; give a new name or "
                                          "--overwrite"):
        check_output_file(str(tmp_path / "old.json"))
    check_output_file(str(tmp_path / "old.json"), overwrite=True)
    with pytest.raises(OutputError, match=r"out.mol2: the file written is SDF; give a name "
                                          r"ending in .sdf or .sd"):
        check_output_file(str(tmp_path / "out.mol2"), extensions=(".sdf", ".sd"))
    check_output_file(str(tmp_path / "OUT.SDF"), extensions=(".sdf", ".sd"))


def test_bug_output_under_a_file_said_the_directory_does_not_exist(tmp_path):
    # -o notes.txt/out.sdf, where notes.txt is a file: "directory notes.txt does not
    # exist" sent the user looking for a missing directory
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="notes.txt is a file, not a directory"):
        check_output_file(str(tmp_path / "notes.txt" / "out.sdf"))
    with pytest.raises(OutputError, match="directory .*missing does not exist"):
        check_output_file(str(tmp_path / "missing" / "out.sdf"))


def test_prepare_output_dir(tmp_path):
    prepare_output_dir(str(tmp_path / "a" / "b"))
    assert (tmp_path / "a" / "b").is_dir()
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputError, match="not a directory"):
        prepare_output_dir(str(tmp_path / "f"))


@pytest.mark.parametrize("name, stem", [
    ("aspirin", "aspirin"), ("E:RA2468", "E_RA2468"), ("../../etc/passwd", "etc_passwd"),
    ("iron diaqua", "iron_diaqua"), ("", "molecule"), ("...", "molecule"),
    ("a" * 200, "a" * 80),
])
def test_safe_file_stem(name, stem):
    assert safe_file_stem(name) == stem


def test_output_file_names_lost_their_non_ascii_letters():
    """A molecule named "phénol ü" was written as ph_nol.png: every letter outside ASCII
    became "_". Letters of any script are kept, composed (NFC), and a long name is cut
    to what a file name holds (255 bytes) in UTF-8, not only in characters."""
    assert safe_file_stem("phénol ü") == "phénol_ü"
    assert safe_file_stem("e\u0301") == "\u00e9" and safe_file_stem("β-alanine") == "β-alanine"
    assert safe_file_stem("丙" * 100) == "丙" * 66


def test_unique_names_never_reuse_and_earlier_files_refused(tmp_path):
    (tmp_path / "x.ply").write_text("earlier")
    names = UniqueNames(str(tmp_path), ".ply")
    paths = [names.path(n) for n in ("x", "x", "y", "y")]
    assert [os.path.basename(p) for p in paths] == ["x.ply", "x_2.ply", "y.ply", "y_2.ply"]
    with pytest.raises(OutputError, match="x.ply: it exists"):
        refuse_existing(paths)
    refuse_existing(paths, overwrite=True)
    refuse_existing(paths[1:])


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_only_on_a_terminal_and_cleared_before_an_error():
    tty = FakeTerminal()
    reporter = Reporter(stream=tty)
    reporter.progress(0, 4, "aspirin")
    reporter.error(RecordError("a.sdf", 1, "bad", "no atoms"))
    reporter.progress(2, 4, "caffeine")
    reporter.done()
    text = tty.getvalue()
    assert "1/4 aspirin" in text and "3/4 caffeine" in text
    assert "\r\033[Ksurfalign: a.sdf record 2 (bad): no atoms\n" in text
    assert text.endswith("\r\033[K")
    quiet, pipe = FakeTerminal(), io.StringIO()
    Reporter(quiet=True, stream=quiet).progress(0, 4, "aspirin")
    Reporter(stream=pipe).progress(0, 4, "aspirin")
    assert quiet.getvalue() == pipe.getvalue() == ""


def test_progress_of_a_screen_said_121_of_120_after_its_last_chunk():
    """A screen and a prepare say their progress after each chunk, done, where align
    says it before each record; the line numbered the one "being worked on" as done + 1,
    so the last chunk showed 121/120 (and prepare 58/57). It is never past the total."""
    tty = FakeTerminal()
    reporter = Reporter(stream=tty)
    reporter.progress(64, 120, "chunk one")
    reporter.progress(120, 120, "last")
    text = tty.getvalue()
    assert "65/120 chunk one" in text and "120/120 last" in text and "121/120" not in text


def test_rdkit_messages_of_batches_in_flight_are_one_note_per_batch_naming_the_records():
    class Log:
        lines = []
    pipe = io.StringIO()
    notes = BatchNotes(Reporter(stream=pipe), Log, batch=4, total=10,
                       where="records {first}-{last} of the probes")
    Log.lines += ["Explicit valence", "Can't kekulize"]     # while records 1-8 were taken
    for k in range(4):
        notes.after(k, 8)
    for k in range(4, 8):                                    # nothing new: no note
        notes.after(k, 10)
    Log.lines += ["unclosed ring"]
    for k in range(8, 10):                                   # the last, partial batch
        notes.after(k, 10)
    assert pipe.getvalue().splitlines() == [
        "surfalign: records 1-8 of the probes: RDKit: Explicit valence (and 1 more)",
        "surfalign: records 9-10 of the probes: RDKit: unclosed ring"]

