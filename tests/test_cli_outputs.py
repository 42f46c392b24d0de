"""The output rules every subcommand keeps, each test named after the defect it catches:
an output name says what it holds, an existing file is never replaced without
--overwrite (refused before any work), nothing is written or claimed when nothing was
readable, no empty, truncated or temporary file is left by a failed, killed or
size-limited run, what was done to the reference is said, and RDKit's own messages
reach stderr only as one line of ours."""

import os
import re
import resource
import signal
import subprocess
import time

import pytest
from rdkit import Chem

from surfalign import _engine

from conftest import DATA, assert_one_line, run_surfalign, strict_json, surfalign_command

ALIGN = DATA / "align"
REFERENCE = ALIGN / "reference_hydroxybenzyl_acetamide.sdf"
GOOD = ALIGN / "regression_benzenes.sdf"
EARLIER = "an earlier result\n"

needs_alignment = pytest.mark.skipif(not hasattr(_engine, "align_surfaces"),
                                     reason="this build of the engine has no alignment stage")


def lines(text):
    return [line for line in text.splitlines() if line.strip()]


def everything_in(directory):
    return sorted(str(p.relative_to(directory)) for p in directory.rglob("*"))


# --------------------------------------------------- -o with a name that is not SDF

@needs_alignment
@pytest.mark.parametrize("name", ["out.mol2", "out.pdb", "out", "out.sdf.txt"])
def test_out_name_that_is_not_sdf_is_refused_with_the_extensions_written(tmp_path, name):
    proc = run_surfalign("align", REFERENCE, GOOD, "-o", tmp_path / name, "--json",
                         tmp_path / "a.json")
    assert proc.returncode == 2 and proc.stdout == ""
    (line,) = lines(proc.stderr)
    assert f"cannot write {tmp_path / name}: the file written is SDF; give a name ending " \
           "in .sdf or .sd" in line
    assert everything_in(tmp_path) == []


# ------------------------------------- an existing output is refused unless --overwrite

def _align(d, flag, target):
    return ["align", REFERENCE, REFERENCE, flag, target]


def _multi(d, flag, target):
    """multi on the reference and the small benzenes (one file given twice is refused),
    the other output beside the one tested."""
    outputs = {"-o": d / "multi_out.sdf", "--json": d / "multi_out.json"}
    outputs[flag] = target
    return ["multi", REFERENCE, GOOD, *[x for k, v in outputs.items() for x in (k, v)]]


# (subcommand arguments given the output directory, the file that exists beforehand)
EXISTING_OUTPUTS = {
    "align -o": (lambda d: _align(d, "-o", d / "out.sdf"), "out.sdf"),
    "align --json": (lambda d: _align(d, "--json", d / "a.json"), "a.json"),
    "align --html": (lambda d: _align(d, "--html", d / "v.html"), "v.html"),
    "align --png": (lambda d: _align(d, "--png", d / "v.png"), "v.png"),
    "align --points-csv": (lambda d: _align(d, "--points-csv", d / "p.csv"), "p.csv"),
    "align --ply-dir probe": (lambda d: _align(d, "--ply-dir", d / "m"),
                              "m/hydroxybenzyl_acetamide_pose1.ply"),
    "align --ply-dir reference": (lambda d: _align(d, "--ply-dir", d / "m"),
                                  "m/hydroxybenzyl_acetamide_reference.ply"),
    "surface --json": (lambda d: ["surface", DATA / "one_atom.xyzr", "--json", d / "s.json"],
                       "s.json"),
    "surface --mesh-out": (lambda d: ["surface", DATA / "one_atom.xyzr", "--json",
                                      d / "s.json", "--mesh-out", d / "m"], "m/one_atom.ply"),
    "points --json": (lambda d: ["points", DATA / "one_atom.xyzr", "--json", d / "p.json"],
                      "p.json"),
    "points --points-out": (lambda d: ["points", DATA / "one_atom.xyzr", "--json",
                                       d / "p.json", "--points-out", d / "c"],
                            "c/one_atom.csv"),
    "points --png": (lambda d: ["points", DATA / "one_atom.xyzr", "--json", d / "p.json",
                                "--png", d / "g"], "g/one_atom.png"),
    "demo --out": (lambda d: ["demo", "--out", d / "demo"], "demo/alignment.html"),
    "multi -o": (lambda d: _multi(d, "-o", d / "m.sdf"), "m.sdf"),
    "multi --json": (lambda d: _multi(d, "--json", d / "m.json"), "m.json"),
    "multi --html": (lambda d: _multi(d, "--html", d / "m.html"), "m.html"),
    "multi --png": (lambda d: _multi(d, "--png", d / "m.png"), "m.png"),
}


@pytest.mark.parametrize("output", list(EXISTING_OUTPUTS))
def test_existing_output_never_replaced_silently_refused_before_any_work(tmp_path, output):
    if output.startswith("align") and not hasattr(_engine, "align_surfaces"):
        pytest.skip("this build of the engine has no alignment stage")
    make_args, existing = EXISTING_OUTPUTS[output]
    target = tmp_path / existing
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(EARLIER)
    before = everything_in(tmp_path)
    proc = run_surfalign(*make_args(tmp_path))
    assert proc.returncode == 2 and proc.stdout == "", proc.stderr
    (line,) = lines(proc.stderr)
    assert f"cannot write {target}: it exists" in line and "--overwrite" in line, line
    assert target.read_text() == EARLIER
    assert everything_in(tmp_path) == before        # refused before any work
    proc = run_surfalign(*make_args(tmp_path), "--overwrite")
    assert proc.returncode == 0, proc.stderr
    assert target.read_bytes() != EARLIER.encode()
    assert not [p for p in everything_in(tmp_path) if p.endswith(".tmp")]


# ----------------------------------------------------------- what is done to the reference

@needs_alignment
def test_hydrogens_added_to_the_reference_said_and_in_the_json(tmp_path):
    reference = DATA / "ethanol_no_hydrogens.sdf"
    proc = run_surfalign("align", reference, reference, "--json", tmp_path / "a.json")
    assert proc.returncode == 0, proc.stderr
    said = [l for l in lines(proc.stderr) if l.startswith(f"surfalign: reference {reference}")]
    assert len(said) == 1 and "6 hydrogens added with 3D coordinates" in said[0], proc.stderr
    record = strict_json((tmp_path / "a.json").read_text())["reference"]
    assert record["hydrogens_added"] == 6 and record["n_atoms"] == 9
    assert record["only_first_record_used"] is False
    proc = run_surfalign("align", reference, reference, "--json", tmp_path / "b.json",
                         "--no-add-hs")
    assert strict_json((tmp_path / "b.json").read_text())["reference"]["hydrogens_added"] == 0
    assert "reference" not in proc.stderr


@needs_alignment
def test_reference_file_of_several_records_says_only_the_first_is_used(tmp_path):
    reference = ALIGN / "parent_and_indole_fragment.sdf"
    proc = run_surfalign("align", reference, GOOD, "--json", tmp_path / "a.json")
    assert proc.returncode == 0, proc.stderr
    (line,) = [l for l in lines(proc.stderr) if "reference" in l]
    assert line == (f"surfalign: reference {reference} record 1 (indole_benzylamide): the "
                    "file holds more records; only this first one is used")
    record = strict_json((tmp_path / "a.json").read_text())["reference"]
    assert record["only_first_record_used"] is True and record["name"] == "indole_benzylamide"


# ---------------------------------------------------------------- no readable probe

@needs_alignment
def test_no_readable_probe_exit_2_nothing_written_nothing_claimed(tmp_path):
    proc = run_surfalign("align", REFERENCE, DATA / "empty.sdf", DATA / "flat_2d.sdf",
                         "-o", tmp_path / "out.sdf", "--json", tmp_path / "a.json",
                         "--html", tmp_path / "v.html", "--png", tmp_path / "v.png",
                         "--points-csv", tmp_path / "p.csv", "--ply-dir", tmp_path / "m")
    assert proc.returncode == 2
    assert proc.stdout == ""                        # no table, no "aligned: <file>"
    said = lines(proc.stderr)
    assert len(said) == 3 and said[-1] == ("surfalign align: no readable probe (2 errors "
                                           "above): nothing written")
    assert everything_in(tmp_path) == ["m"]         # the directory checked, left empty


# ------------------------------------------ no empty, truncated or temporary file left

@needs_alignment
def test_no_empty_sdf_after_a_run_without_a_pose(tmp_path):
    # a chloride has no surface chemistry in common with the acetamide: no pose at all
    proc = run_surfalign("align", REFERENCE, DATA / "one_atom_chloride.sdf", "-o",
                         tmp_path / "out.sdf", "--points-csv", tmp_path / "p.csv", "--json",
                         tmp_path / "a.json")
    doc = strict_json((tmp_path / "a.json").read_text())
    if any(r["alignments"] for r in doc["results"]):
        pytest.skip("the chloride matched this time: the case needs a run without a pose")
    assert proc.returncode == 0
    assert f"no pose to write: {tmp_path / 'out.sdf'} (-o) not written" in proc.stderr
    assert everything_in(tmp_path) == ["a.json"]
    assert doc["outputs"]["sdf"] is None and doc["outputs"]["points_csv"] is None
    assert "aligned:" not in proc.stdout


def _start(args, **kwargs):
    return subprocess.Popen([*surfalign_command(), *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs)


@needs_alignment
def test_sigterm_mid_run_leaves_no_temporary_or_partial_file(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    probes = [GOOD] * 6                             # long enough to be stopped mid-run
    proc = _start(["align", REFERENCE, *probes, "-o", out / "aligned.sdf", "--points-csv",
                   out / "points.csv", "--json", out / "a.json", "--ply-dir", out / "m"])
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if list((out / "m").glob("*pose1.ply")):
            break                                   # the run is writing: stop it now
        time.sleep(0.05)
    if proc.poll() is not None:
        pytest.skip("the run ended before it could be stopped")
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, (proc.returncode, stderr)
    assert lines(stderr)[-1] == "surfalign: terminated" and "Traceback" not in stderr
    left = everything_in(out)
    assert not [p for p in left if p.endswith(".tmp") or ".surfalign-check." in p], left
    for name in ("aligned.sdf", "points.csv", "a.json"):
        assert name not in left, (name, left, stderr)   # never half a file
    for ply in (out / "m").glob("*.ply"):           # meshes finished before the signal
        assert ply.stat().st_size > 0


@needs_alignment
def test_file_size_limit_leaves_no_truncated_or_empty_output(tmp_path):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
    proc = _start(["align", REFERENCE, GOOD, "-o", tmp_path / "aligned.sdf", "--points-csv",
                   tmp_path / "points.csv", "--json", tmp_path / "a.json"], preexec_fn=limit)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 2, stderr
    (line,) = lines(stderr)
    assert line.startswith("surfalign align: cannot write: File too large"), line
    assert everything_in(tmp_path) == []            # nothing half-written, no .tmp
    assert stdout == ""


@pytest.mark.parametrize("command", ["surface", "points"])
def test_file_size_limit_mesh_csv_png_never_left_truncated(tmp_path, command):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (10_000, 10_000))
    outputs = {"surface": ["--mesh-out", tmp_path / "m"],
               "points": ["--points-out", tmp_path / "c", "--png", tmp_path / "g"]}[command]
    proc = _start([command, DATA / "ethanol.pdb", "--json", tmp_path / "out.json", *outputs],
                  preexec_fn=limit)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 1, stderr              # the record failed, said in one line
    (line,) = lines(stderr)
    assert line.startswith(f"surfalign: {DATA / 'ethanol.pdb'} record 1 (ethanol): ")
    doc = strict_json((tmp_path / "out.json").read_text())
    assert doc["molecules"] == [] and len(doc["errors"]) == 1
    left = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert not [p for p in left if p.name.endswith(".tmp")], left
    for p in left:                                   # whatever is there is whole
        if p.suffix == ".csv":
            text = p.read_text()
            assert text.endswith("\n") and len(text.splitlines()) > 1
        assert p.suffix != ".ply" and p.suffix != ".png", p   # over the limit: not written


# ------------------------------------------------------------- SDF and RDKit's messages

@needs_alignment
def test_sdf_of_an_unsanitisable_input_reads_back_and_rdkit_says_nothing_raw(tmp_path):
    probe = DATA / "cyclopentadienyl_unkekulizable.mol2"
    out = tmp_path / "out.sdf"
    proc = run_surfalign("align", REFERENCE, probe, GOOD, "-o", out)
    assert proc.returncode == 0, proc.stderr
    # every stderr line is ours: none of RDKit's "[hh:mm:ss] ..." lines
    for line in lines(proc.stderr):
        assert line.startswith("surfalign") and not re.match(r"\[\d\d:", line), proc.stderr
    (note,) = [l for l in lines(proc.stderr) if "sanitize=False" in l]
    assert note.startswith(f"surfalign: {probe} record 1 (cyclopentadienyl): RDKit reads this")
    raw = list(Chem.SDMolSupplier(str(out), removeHs=False, sanitize=False))
    sanitised = list(Chem.SDMolSupplier(str(out), removeHs=False))
    assert len(raw) == 5 and all(m is not None for m in raw)
    for unsanitised, mol in zip(raw, sanitised):
        if mol is None:                              # said in the record itself
            assert unsanitised.GetProp("_Name") == "cyclopentadienyl"
            assert "sanitize=False" in unsanitised.GetProp("surfalign_note")
        else:
            assert not mol.HasProp("surfalign_note")
    assert sum(m is None for m in sanitised) == 1


@needs_alignment
def test_surfalign_refused_its_own_sdf_of_an_input_it_read_unsanitised(tmp_path):
    """A MOL2 record RDKit cannot sanitise is read as it is; its aligned pose was
    written with its aromatic bonds and the note that it reads only unsanitised, and
    then surfalign itself refused that SDF record ("RDKit cannot sanitise it"). A
    record that carries the note is read as its input was, its aromatic atoms flagged
    as the MOL2 types had them: aligned onto its own input it scores 1 on every term,
    colour included."""
    import json
    probe = DATA / "cyclopentadienyl_unkekulizable.mol2"
    out = tmp_path / "out.sdf"
    assert run_surfalign("align", REFERENCE, probe, "-o", out).returncode == 0
    assert "surfalign_note" in out.read_text()
    report = tmp_path / "again.json"
    proc = run_surfalign("align", probe, out, "--json", report)
    assert proc.returncode == 0, proc.stderr
    assert "cannot sanitise" not in proc.stderr
    (result,) = json.loads(report.read_text())["results"]
    best = result["alignments"][0]
    for term in ("similarity", "surface_similarity", "volume_similarity",
                 "colour_similarity"):
        assert best[term] > 0.99, (term, best[term])


@needs_alignment
@pytest.mark.parametrize("command", ["multi", "screen"])
def test_multi_and_screen_wrote_a_record_read_unsanitised_without_the_note(command, tmp_path):
    """multi wrote its SD records without the note align writes of a record that reads
    back only unsanitised, so surfalign refused its own multi output; screen wrote the
    note into HITS.sdf but said nothing on stderr. Both now write and say it, and every
    record reads back."""
    import surfalign
    from surfalign.chem import UNSANITISED_NOTE
    probe = DATA / "cyclopentadienyl_unkekulizable.mol2"
    out = tmp_path / "out.sdf"
    args = ([probe, GOOD, "--json", tmp_path / "m.json"] if command == "multi"
            else [REFERENCE, probe, GOOD, "--top", "10"])
    proc = run_surfalign(command, *args, "-o", out)
    assert proc.returncode == 0, proc.stderr
    said = [line for line in lines(proc.stderr) if UNSANITISED_NOTE in line]
    assert len(said) == 1 and f"{probe} record 1 (cyclopentadienyl)" in said[0], proc.stderr
    back = list(surfalign.read_molecules(str(out)))
    assert back and not [r for r in back if isinstance(r, surfalign.RecordError)]
    assert "cyclopentadienyl" in [r.name for r in back]


# ------------------------------------------------------------------------------ help

def _options(parser):
    """(subcommand, action) of every option of every subcommand but the engine's
    matching options (their words are the engine's option table's)."""
    import argparse
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        engine = {id(a) for g in p._action_groups if g.title == "matching options"
                  for a in g._group_actions}
        for action in p._actions:
            if action.option_strings and action.dest != "help" and id(action) not in engine:
                yield name, action


def test_help_every_option_says_what_it_does_and_its_default():
    from surfalign.cli import build_parser
    options = list(_options(build_parser()))
    assert len(options) > 30
    for name, action in options:
        words = action.help or ""
        assert len(words.split()) >= 4, (name, action.option_strings)
        assert "default" in words or "required" in words, (name, action.option_strings)
        if action.type is not None and action.default is not None and \
                not isinstance(action.default, bool):
            assert f"{action.default:g}" in words, (name, action.option_strings, words)
    for name, action in options:                    # lengths and densities have a unit
        if action.dest in ("spacing", "probe_radius", "vertex_density", "point_density"):
            assert "Å" in action.help, (name, action.dest)


def test_help_paragraphs_wrapped_and_matching_defaults_said_above_them():
    for command in ("surface", "points", "align", "multi", "demo"):
        proc = run_surfalign(command, "--help")
        assert proc.returncode == 0
        assert max(len(line) for line in proc.stdout.splitlines()) <= 90, command
    text = run_surfalign("align", "--help").stdout
    heading = text.index("matching options:")
    assert "the default shown with each" in text[heading:heading + 200]
    assert "(shown below)" not in text


def test_python_api_defaults_equal_the_command_line_defaults():
    import inspect
    import surfalign
    from surfalign.cli import build_parser
    align_args = build_parser().parse_args(["align", "r.sdf", "p.sdf"])
    signature = inspect.signature(surfalign.align).parameters
    assert align_args.top == signature["top"].default == 1
    assert inspect.signature(surfalign.Aligner).parameters["top"].default == 1
    # the preparation defaults are the engine's, read by prepare(), align() and the CLI
    prep = surfalign.prepare_defaults()
    assert align_args.spacing == prep["spacing"]
    assert align_args.probe_radius == prep["probe_radius"]
    assert align_args.vertex_density == prep["vertex_density"]
    # `surfalign surface` meshes at the surface stage's density (ses_surface's), `points`
    # places the points align uses: the preparation's mesh and point options
    surface = inspect.signature(surfalign.ses_surface).parameters
    args = build_parser().parse_args(["surface", "x.sdf", "--json", "x.json"])
    assert args.probe_radius == surface["probe_radius"].default
    assert args.vertex_density == surface["vertex_density"].default
    args = build_parser().parse_args(["points", "x.sdf", "--json", "x.json"])
    assert args.probe_radius == prep["probe_radius"]
    assert args.vertex_density == prep["vertex_density"]
    assert args.init == prep["init"] and args.max_iterations == prep["relaxation_iterations"]


def test_json_written_as_the_readme_says_on_request(tmp_path):
    """surface and points refused to run without --json (surfalign-engine never asked
    for it): without it they print their table and write no file, as align does."""
    for command, column in (("surface", "area/Å²"), ("points", "nn mean/Å")):
        proc = run_surfalign(command, DATA / "one_atom.xyzr", cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert column in proc.stdout and "one_atom" in proc.stdout
        assert everything_in(tmp_path) == []
    if hasattr(_engine, "align_surfaces"):
        proc = run_surfalign("align", REFERENCE, REFERENCE, "-o", tmp_path / "out.sdf",
                             cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert everything_in(tmp_path) == ["out.sdf"]


def test_a_surf_library_given_as_the_screen_s_query_was_told_it_is_read_by_screen(tmp_path):
    """`surfalign screen LIB.surf ...` was refused with "a .surf library of `surfalign
    prepare` is read by `surfalign screen`", the command just run: the hint now says
    where in it (its LIBRARY, not its query)."""
    lib = tmp_path / "library.surf"
    lib.write_bytes(b"\x89HDF\r\n\x1a\n")
    sdf = DATA / "ethanol_no_hydrogens.sdf"
    proc = run_surfalign("screen", lib, sdf, "--scores", tmp_path / "s.csv")
    assert proc.returncode == 2 and not (tmp_path / "s.csv").exists()
    assert_one_line(proc.stderr, f"query {lib}: unknown file type '.surf'",
                    "is the LIBRARY of `surfalign screen QUERY LIB.surf`, never its query")


def test_an_output_named_gz_was_written_as_plain_text(tmp_path):
    """`--scores scores.csv.gz` or `--json align.json.gz` wrote plain text under a gzip
    name, which zcat, pandas and surfalign's own readers then refuse as not gzip (an
    SDF output was refused only for its ending): a .gz output is refused, before any
    work."""
    sdf = DATA / "ethanol_no_hydrogens.sdf"
    for command in (["screen", sdf, sdf, "--scores", tmp_path / "s.csv.gz"],
                    ["align", sdf, sdf, "--json", tmp_path / "a.json.GZ"],
                    ["surface", sdf, "--json", tmp_path / "s.json.gz"]):
        proc = run_surfalign(*command)
        assert proc.returncode == 2, proc.stderr
        assert_one_line(proc.stderr, "surfalign writes it uncompressed; give a name "
                                     "without .gz")
    assert os.listdir(tmp_path) == []


def test_a_scores_table_named_tsv_was_written_as_csv(tmp_path):
    """`screen --scores s.tsv` and `align --points-csv p.txt` wrote comma-separated
    text under another kind's name, where -o, --html, --png and a .surf are held to
    their endings: a CSV output is held to .csv, before any work."""
    sdf = DATA / "ethanol_no_hydrogens.sdf"
    for command, path in ((["screen", sdf, sdf, "--scores"], tmp_path / "s.tsv"),
                          (["align", sdf, sdf, "--points-csv"], tmp_path / "p.txt")):
        proc = run_surfalign(*command, path)
        assert proc.returncode == 2, proc.stderr
        assert_one_line(proc.stderr, f"cannot write {path}: the file written is CSV; give "
                                     "a name ending in .csv")
    assert os.listdir(tmp_path) == []


def test_align_listed_every_file_written_but_its_json_record(tmp_path):
    """align's summary named the SDF, the page and the picture written, not the --json
    record; it names it now."""
    sdf = DATA / "ethanol_no_hydrogens.sdf"
    js = tmp_path / "align.json"
    proc = run_surfalign("align", sdf, sdf, "-o", tmp_path / "a.sdf", "--json", js)
    assert proc.returncode == 0, proc.stderr
    assert f"aligned:  {tmp_path / 'a.sdf'}" in proc.stdout
    assert f"record:   {js}" in proc.stdout


def test_bug_a_surf_library_given_to_align_said_only_unknown_file_type(tmp_path):
    # the user who prepared a library and aligns it was told the type is unknown,
    # not where a .surf is read
    lib = tmp_path / "library.surf"
    lib.write_bytes(b"\x89HDF\r\n\x1a\n")
    proc = run_surfalign("align", DATA / "ethanol_no_hydrogens.sdf", lib, "-o",
                         tmp_path / "out.sdf")
    assert proc.returncode == 2
    assert "unknown file type '.surf'" in proc.stderr and "surfalign screen" in proc.stderr
    assert not (tmp_path / "out.sdf").exists()


def test_bug_two_outputs_of_one_name_lost_the_first(tmp_path):
    # align -o x.sdf --json x.sdf wrote the poses, then the JSON over them (exit 0);
    # surface --json m --mesh-out m made the directory and then failed after the work
    ref = DATA / "ethanol_no_hydrogens.sdf"
    same = tmp_path / "x.sdf"
    proc = run_surfalign("align", ref, ref, "-o", same, "--json", same)
    assert proc.returncode == 2
    assert "given for two outputs" in proc.stderr and not same.exists()
    mesh = tmp_path / "m"
    proc = run_surfalign("surface", ref, "--json", mesh, "--mesh-out", mesh)
    assert proc.returncode == 2
    assert "given for two outputs" in proc.stderr and not mesh.exists()
    # two directories may be one: the CSVs and the pictures do not collide
    both = tmp_path / "both"
    proc = run_surfalign("points", ref, "--json", tmp_path / "p.json", "--points-out", both,
                         "--png", both)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.suffix for p in both.iterdir()) == [".csv", ".png"]


@pytest.mark.parametrize("args", [
    ["surface", "{mol}", "--json", "-", "--mesh-out", "-"],
    ["points", "{mol}", "--json", "-", "--png", "-"],
    ["align", "{mol}", "{mol}", "-o", "x.sdf", "--ply-dir", "-"],
    ["demo", "--out", "-"],
])
def test_bug_an_output_directory_given_as_dash_made_a_directory_named_dash(tmp_path, args):
    # '-' means standard output; as --mesh-out, --png DIR, --ply-dir or demo --out it
    # made a directory called '-' and filled it
    mol = str(DATA / "ethanol_no_hydrogens.sdf")
    proc = subprocess.run([*surfalign_command(), *(a.format(mol=mol) for a in args)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 2
    assert "needs a name, not '-'" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_misspelt_option_pointed_at_the_program_s_help_and_not_the_one_meant(tmp_path):
    """`surfalign screen Q L --spacng 1` said "unrecognized arguments: --spacng 1 (see
    surfalign --help)": the program's help, not the command's, and not --spacing. The
    command's parser says it, with the option it likely meant."""
    proc = run_surfalign("screen", "q.sdf", "l.sdf", "--spacng", "1")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "surfalign screen: error: unrecognized arguments: --spacng 1; "
                                 "did you mean --spacing? (see surfalign screen --help)")
    proc = run_surfalign("align", "a.sdf", "b.sdf", "--frobnicate")
    assert_one_line(proc.stderr, "unrecognized arguments: --frobnicate (see surfalign align "
                                 "--help)")


@pytest.mark.parametrize("command, directory", [("surface", "--mesh-out"),
                                                ("points", "--points-out")])
def test_surface_and_points_printed_no_summary_though_quiet_says_there_is_one(
        tmp_path, command, directory):
    """surface and points printed nothing on stdout, where --quiet's help says the
    default shows the summary and align, multi, screen and demo print one. Now a row per
    molecule and the files written; nothing with --quiet, and with --json - the JSON
    alone."""
    from rdkit.Chem import AllChem
    sdf = tmp_path / "two.sdf"
    with Chem.SDWriter(str(sdf)) as writer:
        for name, smiles in (("ethanol", "CCO"), ("phenol", "Oc1ccccc1")):
            mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
            assert AllChem.EmbedMolecule(mol, randomSeed=7) == 0
            mol.SetProp("_Name", name)
            writer.write(mol)
    js, out = tmp_path / "out.json", tmp_path / "out"
    proc = run_surfalign(command, sdf, "--json", js, directory, out)
    assert proc.returncode == 0, proc.stderr
    doc = strict_json(js.read_text())
    rows = {line.split()[0]: line.split() for line in lines(proc.stdout)}
    for rec in doc["molecules"]:
        row = rows[rec["name"]]
        if command == "surface":
            assert row[1:] == [f"{rec['area']:.1f}", f"{rec['volume']:.1f}",
                               str(rec["n_vertices"]), str(rec["n_triangles"]), "yes"]
        else:
            assert row[1:3] == [str(rec["n_points"]), f"{rec['nn_distance_mean']:.2f}"]
    assert rows["record:"] == ["record:", str(js)]
    assert rows["meshes:" if command == "surface" else "points:"][1] == str(out)

    quiet = run_surfalign(command, sdf, "--json", tmp_path / "quiet.json", "--quiet")
    assert quiet.returncode == 0 and quiet.stdout == "", quiet.stdout
    piped = run_surfalign(command, sdf, "--json", "-")
    assert piped.returncode == 0, piped.stderr
    assert [m["name"] for m in strict_json(piped.stdout)["molecules"]] == ["ethanol", "phenol"]


@pytest.mark.parametrize("command, directory, suffix", [("points", "--points-out", ".csv"),
                                                         ("surface", "--mesh-out", ".ply")])
def test_json_named_as_a_molecules_own_file_was_overwritten_by_it(tmp_path, command,
                                                                   directory, suffix):
    """`points one.sdf --points-out . --json one.csv` (a molecule named one) wrote the
    molecule's CSV and then the JSON to the same path, exit 0 and no word (a fuzzing
    run's): the run now stops before any work, naming both."""
    clash = tmp_path / f"one_atom{suffix}"
    proc = run_surfalign(command, DATA / "one_atom.xyzr", directory, tmp_path,
                         "--json", clash)
    assert proc.returncode == 2, proc.stderr
    assert_one_line(proc.stderr, f"cannot write {clash}: it is also the file {clash} of "
                                 "one_atom; give it another name")
    assert everything_in(tmp_path) == []
