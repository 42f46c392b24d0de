"""The native executable `surfalign-engine`, run as a subprocess on the small fixtures in
tests/data/engine/: the JSON contract (the same record as `surfalign surface`), exit
codes, one-line errors, and the PLY it writes."""

import math
import shutil
import subprocess
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from conftest import (assert_one_line, engine, run_engine, run_with_json,  # noqa: F401
                      strict_json)

DATA = Path(__file__).parent / "data" / "engine"

# Closed forms for the analytic fixtures (probe 1.4, r = 1.7; ses_reference values).
SPHERE_AREA, SPHERE_VOLUME = 4 * math.pi * 1.7**2, 4 / 3 * math.pi * 1.7**3
TWO_D3_AREA, TWO_D3_VOLUME = 66.078, 42.3467  # two atoms 3.0 Å apart
TWO_D2_AREA, TWO_D2_VOLUME = 57.0424, 37.0896  # two atoms 2.0 Å apart
TRI_AREA, TRI_VOLUME = 89.249, 64.0813  # three atoms, triangle of side 3.0 Å

SURFACE_KEYS = {
    "name", "source", "index", "n_atoms", "area", "volume", "n_vertices", "n_triangles",
    "closed_manifold", "components", "cavities", "seconds", "mesh_file",
    "max_abs_distance", "min_angle_deg",
}
POINTS_KEYS = {
    "name", "source", "index", "area", "n_points", "iterations", "converged",
    "nn_distance_mean", "nn_distance_cv", "points", "normals", "atom_index", "seconds",
}


run = run_engine


def surface(engine, tmp_path, *args):
    # one JSON per test, replaced by each call (the output rule: --overwrite)
    return run_with_json(run, engine, "surface", *args, "--overwrite", out=tmp_path / "out.json")


def read_ply(path):
    """Header lines, vertices (n, 6) and faces (m, 3) of a binary PLY as write_ply makes it."""
    raw = Path(path).read_bytes()
    end = raw.index(b"end_header\n") + len(b"end_header\n")
    header = raw[:end].decode("ascii").splitlines()
    nv = int(next(h for h in header if h.startswith("element vertex")).split()[-1])
    nf = int(next(h for h in header if h.startswith("element face")).split()[-1])
    verts = np.frombuffer(raw, dtype="<f4", count=6 * nv, offset=end).reshape(nv, 6)
    face_dtype = np.dtype([("n", "u1"), ("v", "<i4", 3)])
    faces = np.frombuffer(raw, dtype=face_dtype, count=nf, offset=end + 24 * nv)
    assert len(raw) == end + 24 * nv + 13 * nf, "PLY size does not match its header"
    assert (faces["n"] == 3).all()
    return header, verts, faces["v"].astype(np.int64)


def mesh_area_volume(vertices, faces):
    a, b, c = (vertices[faces[:, k]].astype(np.float64) for k in range(3))
    cross = np.cross(b - a, c - a)
    return 0.5 * np.linalg.norm(cross, axis=1).sum(), np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6


# ---- version and usage -------------------------------------------------------------


def test_version_is_the_package_version(engine):
    proc = run(engine, "--version")
    assert proc.returncode == 0
    assert proc.stdout.split() == ["surfalign-engine", metadata.version("surfalign")]


@pytest.mark.parametrize("command", ["surface", "points"])
def test_help_shows_a_real_example(engine, command):
    proc = run(engine, command, "--help")
    assert proc.returncode == 0
    assert "example:" in proc.stdout
    assert f"surfalign-engine {command} ../shared/data/ses_reference/molecules/" in proc.stdout


@pytest.mark.parametrize("command", ["points", "align"])
def test_native_help_typed_the_preparation_defaults_by_hand(engine, command):
    """points' and align's help wrote 2.0, 1.4, 10 (and 50) as text beside the engine's
    PrepareOptions: a default moved in the engine would leave the help stating the old
    one. The help now prints the engine's own values."""
    import re
    from surfalign import _engine
    d = _engine.prepare_defaults()
    text = run(engine, command, "--help").stdout
    def stated(flag):
        # the option's own line of the options list: two spaces, the flag, its metavar
        line = re.search(rf"^  {flag} \S+ +.*\(default ([0-9.]+)", text, re.MULTILINE)
        return float(line.group(1))
    assert stated("--spacing") == d["spacing"]
    assert stated("--probe") == d["probe_radius"]
    assert stated("--density") == d["vertex_density"]
    if command == "points":
        assert stated("--max-iterations") == d["relaxation_iterations"]


@pytest.mark.parametrize("args", [
    [],
    ["align"],
    ["surface"],
    ["surface", DATA / "two_atoms_reentrant_torus.xyzr", "--no-such-option"],
    ["surface", DATA / "two_atoms_reentrant_torus.xyzr", "--probe", "wide"],
    ["surface", DATA / "two_atoms_reentrant_torus.xyzr", "--density"],
    ["points", DATA / "two_atoms_reentrant_torus.xyzr", "--spacing", "2", "--point-density", "0.3"],
])
def test_usage_errors_exit_2(engine, args):
    proc = run(engine, *args)
    assert proc.returncode == 2
    assert proc.stderr.strip()
    assert proc.stdout == ""


# ---- the surface record ------------------------------------------------------------


@pytest.mark.parametrize("command", ["surface", "points", "align"])
def test_python_cli_said_a_bad_threads_value_in_other_words_than_the_engine_s(engine,
                                                                               tmp_path,
                                                                               command):
    """Both command lines take --threads' range from the engine's thread_count, but the
    Python one said -1 as "argument --threads: must be 0 or more, got -1" and framed
    the engine's own words for 5000 in argparse's, where surfalign-engine says
    "--threads must be >= 0 (0: one per core)". It now says the engine's line."""
    from conftest import run_surfalign
    xyzr = DATA / "two_atoms_reentrant_torus.xyzr"
    inputs = [*([xyzr, xyzr] if command == "align" else [xyzr]), "--json",
              tmp_path / "out.json"]
    for threads in ("-1", "5000"):
        native = run(engine, command, *inputs, "--threads", threads)
        python = run_surfalign(command, *inputs, "--threads", threads)
        assert native.returncode == python.returncode == 2
        assert_one_line(native.stderr, f"surfalign-engine {command}: --threads")
        assert python.stderr == native.stderr.replace("surfalign-engine", "surfalign")


def test_threads_beyond_a_c_int_or_its_least_was_said_in_other_words_than_any_other(
        engine, tmp_path):
    """`--threads -2147483648` was "not a thread count" in the Python command line (the
    engine's "--threads must be >= 0" of any other negative) and -99999999999 "must be
    at least -2147483648": every negative is now the engine's line, and a number beyond
    a C int the engine's line of a number above its bound. surfalign-engine could not read
    a number beyond a C int at all ("expected an integer, got '-99999999999'"); it reads
    the thread count as the engine's thread_count takes it, a C long long (and one
    beyond even that as beyond any bound), so both say the engine's line of any number.
    The Python command line took '5 ', '1_0' and other scripts' digits, which the native
    one refuses: both read a whole number as C's strtoll does."""
    from conftest import run_surfalign
    xyzr = DATA / "two_atoms_reentrant_torus.xyzr"
    inputs = [xyzr, "--json", tmp_path / "out.json"]
    said = {}
    beyond = ("99999999999999999999", "9223372036854775808", "-9223372036854775809")
    for threads in ("-1", "-2147483648", "-99999999999", "5000", "99999999999", " +5000",
                    *beyond):
        native = run(engine, "surface", *inputs, "--threads", threads)
        python = run_surfalign("surface", *inputs, "--threads", threads)
        assert native.returncode == python.returncode == 2
        assert_one_line(python.stderr, "surfalign surface: --threads")
        said[threads] = python.stderr
        assert python.stderr == native.stderr.replace("surfalign-engine", "surfalign")
    assert said["-1"] == said["-2147483648"] == said["-99999999999"] == \
        said[beyond[2]] == "surfalign surface: --threads must be >= 0 (0: one per core)\n"
    assert said[" +5000"] == said["5000"]
    for big in ("99999999999", *beyond[:2]):
        assert said[big] == said["5000"].replace("5000", big)
    for text in ("5 ", "1_0", "\u0665", "0x10", ""):
        native = run(engine, "surface", *inputs, "--threads", text)
        python = run_surfalign("surface", *inputs, "--threads", text)
        assert native.returncode == python.returncode == 2, (text, python.stderr)
        assert f"got '{text}'" in native.stderr and f"got '{text}'" in python.stderr
    assert not (tmp_path / "out.json").exists()


def test_threads_given_with_a_sign_or_thousands_of_digits_was_said_otherwise_by_surfalign(
        engine, tmp_path):
    """A --threads number beyond a long long came back in the Python command line as
    Python wrote it ('+0099999999999999999999' as 99999999999999999999) where
    surfalign-engine puts back the text given, and one of more than 4,300 digits was
    "invalid any_whole_number value" (Python's limit on converting digits). Both now
    say the engine's line with the text given."""
    from conftest import run_surfalign
    xyzr = DATA / "two_atoms_reentrant_torus.xyzr"
    inputs = [xyzr, "--json", tmp_path / "out.json"]
    for threads in ("+99999999999999999999", "0099999999999999999999", "9" * 5000):
        native = run(engine, "surface", *inputs, "--threads", threads)
        python = run_surfalign("surface", *inputs, "--threads", threads)
        assert native.returncode == python.returncode == 2
        assert_one_line(python.stderr, f"surfalign surface: --threads {threads}: ")
        assert python.stderr == native.stderr.replace("surfalign-engine", "surfalign")
    assert not (tmp_path / "out.json").exists()


def test_a_whole_number_mistake_was_said_in_other_words_by_the_two_command_lines(engine,
                                                                                tmp_path):
    """A word for a whole number was "expected an integer" in surfalign-engine and
    "expected a whole number" in surfalign, and a number beyond a C int the native
    "expected an integer" where the Python line says its bound. Both now say the same
    after the option's name."""
    from conftest import run_surfalign
    xyzr = DATA / "two_atoms_reentrant_torus.xyzr"
    inputs = [xyzr, "--json", tmp_path / "out.json"]
    for value, said in (("many", "expected a whole number, got 'many'"),
                        ("2.5", "expected a whole number, got '2.5'"),
                        ("99999999999", "must be at most 2147483647, got 99999999999")):
        native = run(engine, "points", *inputs, "--max-iterations", value)
        python = run_surfalign("points", *inputs, "--max-iterations", value)
        assert native.returncode == python.returncode == 2
        assert_one_line(native.stderr, "surfalign-engine points: --max-iterations")
        assert f"--max-iterations: {said}\n" in native.stderr
        assert f"--max-iterations: {said} " in python.stderr, python.stderr
    assert not (tmp_path / "out.json").exists()


def test_an_option_below_its_least_was_said_with_not_by_surfalign_engine(engine, tmp_path):
    """surfalign-engine said "--max-atoms: must be at least 1, not 0" and "--top: must be
    at least 1" (no number) where surfalign says "must be at least 1, got 0"."""
    from conftest import run_surfalign
    xyzr = DATA / "two_atoms_reentrant_torus.xyzr"
    json_out = tmp_path / "out.json"
    for command, flag, value in (("points", "--max-atoms", "0"), ("points", "--max-atoms", "-3"),
                                 ("align", "--top", "0")):
        inputs = [xyzr] * (2 if command == "align" else 1) + ["--json", json_out]
        native = run(engine, command, *inputs, flag, value)
        python = run_surfalign(command, *inputs, flag, value)
        assert native.returncode == python.returncode == 2
        said = f"{flag}: must be at least 1, got {value}"
        assert_one_line(native.stderr, f"surfalign-engine {command}: {said}")
        assert f"{said} " in python.stderr, python.stderr
    assert not json_out.exists()


def test_surface_record_contract(engine, tmp_path):
    src = DATA / "two_atoms_reentrant_torus.xyzr"
    proc, doc = surface(engine, tmp_path, src)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert {"molecules", "errors", "parameters", "surfalign_version"} <= set(doc)
    assert doc["parameters"] == {"probe_radius": 1.4, "vertex_density": 20.0,
                                 "surface_hydrogens": True}
    assert doc["errors"] == []
    (rec,) = doc["molecules"]
    assert SURFACE_KEYS <= set(rec)
    assert rec["name"] == "two_atoms_reentrant_torus"
    assert rec["source"] == str(src)
    assert rec["index"] == 0
    assert rec["n_atoms"] == 2
    assert rec["mesh_file"] is None
    assert rec["closed_manifold"] is True
    assert rec["components"] == 1
    assert rec["cavities"] == 0
    assert isinstance(rec["area"], float) and isinstance(rec["volume"], float)
    assert isinstance(rec["n_vertices"], int) and isinstance(rec["n_triangles"], int)
    # A closed genus-0 triangle mesh: F = 2V - 4.
    assert rec["n_triangles"] == 2 * rec["n_vertices"] - 4
    assert rec["seconds"] >= 0
    assert 0 <= rec["max_abs_distance"] <= 0.01
    angles = rec["min_angle_deg"]
    assert set(angles) == {"min", "p01", "p05", "median"}
    assert 0 < angles["min"] <= angles["p01"] <= angles["p05"] <= angles["median"] <= 60


@pytest.mark.parametrize("fixture, area, volume", [
    ("one_atom_comments.xyzr", SPHERE_AREA, SPHERE_VOLUME),
    ("two_atoms_reentrant_torus.xyzr", TWO_D3_AREA, TWO_D3_VOLUME),
    ("three_atoms_concave.pqr", TRI_AREA, TRI_VOLUME),
    # Same geometry as two atoms 2.0 Å apart, read through the PDB columns.
    ("fused_columns.pqr", TWO_D2_AREA, TWO_D2_VOLUME),
])
def test_surface_matches_closed_forms(engine, tmp_path, fixture, area, volume):
    proc, doc = surface(engine, tmp_path, DATA / fixture)
    assert proc.returncode == 0, proc.stderr
    (rec,) = doc["molecules"]
    assert rec["area"] == pytest.approx(area, rel=5e-3)
    assert rec["volume"] == pytest.approx(volume, rel=5e-3)
    assert 15 <= rec["n_vertices"] / rec["area"] <= 30  # default 20 vertices per Å²


def test_density_option_changes_the_resolution(engine, tmp_path):
    src = DATA / "two_atoms_reentrant_torus.xyzr"
    _, coarse = surface(engine, tmp_path, src, "--density", "5")
    _, fine = surface(engine, tmp_path, src, "--density", "40")
    assert coarse["molecules"][0]["n_vertices"] * 4 < fine["molecules"][0]["n_vertices"]


def test_probe_option(engine, tmp_path):
    # A smaller probe fills less of the groove between two atoms 3.0 Å apart: the SES
    # area grows towards that of the union of the two spheres (each loses a cap of
    # height 1.7 - 1.5).
    union_area = 2 * (4 * math.pi * 1.7**2 - 2 * math.pi * 1.7 * 0.2)
    _, doc = surface(engine, tmp_path, DATA / "two_atoms_reentrant_torus.xyzr", "--probe", "0.3")
    assert TWO_D3_AREA < doc["molecules"][0]["area"] < union_area


def test_ply_header_and_area_match_the_record(engine, tmp_path):
    ply = tmp_path / "tri.ply"
    proc, doc = surface(engine, tmp_path, DATA / "three_atoms_concave.pqr", "--ply", ply)
    assert proc.returncode == 0, proc.stderr
    (rec,) = doc["molecules"]
    assert rec["mesh_file"] == str(ply)
    header, verts, faces = read_ply(ply)
    assert header[:2] == ["ply", "format binary_little_endian 1.0"]
    assert f"element vertex {rec['n_vertices']}" in header
    assert f"element face {rec['n_triangles']}" in header
    props = [h.split()[-1] for h in header if h.startswith("property float")]
    assert props == ["x", "y", "z", "nx", "ny", "nz"]
    assert "property list uchar int vertex_indices" in header
    assert faces.min() >= 0 and faces.max() < len(verts)
    area, volume = mesh_area_volume(verts[:, :3], faces)
    assert area == pytest.approx(rec["area"], rel=1e-5)  # float32 vertices in the file
    assert volume == pytest.approx(rec["volume"], rel=1e-5)
    assert np.linalg.norm(verts[:, 3:], axis=1) == pytest.approx(1.0, abs=1e-4)
    # Outward normals: they point away from the molecule's centre on this convex-ish shape.
    centre = verts[:, :3].mean(axis=0)
    assert (np.einsum("ij,ij->i", verts[:, :3] - centre, verts[:, 3:]) > 0).mean() > 0.9


def test_json_to_stdout_and_repeatable(engine):
    src = DATA / "two_atoms_reentrant_torus.xyzr"
    first, second = (run(engine, "surface", src, "--json", "-") for _ in range(2))
    assert first.returncode == second.returncode == 0
    a, b = strict_json(first.stdout), strict_json(second.stdout)
    for rec in (a["molecules"][0], b["molecules"][0]):
        rec.pop("seconds")
    assert a == b


def test_table_without_json(engine):
    proc = run(engine, "surface", DATA / "two_atoms_reentrant_torus.xyzr")
    assert proc.returncode == 0
    assert proc.stdout.startswith("two_atoms_reentrant_torus")
    assert "closed" in proc.stdout


# ---- bad input ---------------------------------------------------------------------


def test_bad_line_names_file_and_line(engine, tmp_path):
    src = DATA / "bad_line.xyzr"
    proc, doc = surface(engine, tmp_path, src)
    assert proc.returncode == 2  # no readable input
    assert_one_line(proc.stderr, f"{src}:2: expected 4 numbers")
    assert doc["molecules"] == []
    (err,) = doc["errors"]
    # The record failed at a line: index and name as the Python CLI gives them.
    assert err == {"source": str(src), "index": 0, "name": "bad_line",
                   "message": f"{src}:2: expected 4 numbers (x y z radius), found 3 fields"}


@pytest.mark.parametrize("fixture, message", [
    ("empty.xyzr", "no atoms"),
    ("does_not_exist.pqr", "cannot open"),
    ("two_atoms_reentrant_torus.sdf", "unknown format"),
])
def test_unreadable_input_exits_2(engine, tmp_path, fixture, message):
    proc, doc = surface(engine, tmp_path, DATA / fixture)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, fixture, message)
    assert doc["molecules"] == []
    (err,) = doc["errors"]
    assert err["index"] is None and err["name"] is None  # the file as a whole failed


def test_pqr_without_atoms(engine, tmp_path):
    src = tmp_path / "remarks_only.pqr"
    src.write_text("REMARK nothing here\nEND\n")
    proc, _ = surface(engine, tmp_path, src)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "remarks_only.pqr", "no ATOM or HETATM records")


def test_short_pqr_record(engine, tmp_path):
    src = tmp_path / "short.pqr"
    src.write_text("ATOM      1  C1  LIG A   1       0.000   0.000   0.000  1.7000\n")
    proc, _ = surface(engine, tmp_path, src)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, f"{src}:1: expected x y z charge radius")


def test_pqr_of_two_models_was_read_as_one_molecule_of_both(engine, tmp_path):
    """surfalign-engine read every ATOM record of a PQR with two MODELs as one molecule,
    the models on top of each other, where `surfalign` reads two molecules; it reads
    one molecule per file, so a second MODEL is refused, in one line naming it."""
    atom = "ATOM      1  C1  LIG A   1       0.000   0.000   0.000  0.0000 1.7000\n"
    two = tmp_path / "two_models.pqr"
    two.write_text(f"REMARK two models\nMODEL        1\n{atom}ENDMDL\nMODEL        2\n{atom}"
                   "ENDMDL\n")
    proc, doc = surface(engine, tmp_path, two)
    assert proc.returncode == 2 and doc["molecules"] == []
    assert_one_line(proc.stderr, f"{two}:5: a second MODEL")
    one = tmp_path / "one_model.pqr"
    one.write_text(f"MODEL        1\n{atom}ENDMDL\n")
    proc, doc = surface(engine, tmp_path, one)
    assert proc.returncode == 0, proc.stderr


def test_engine_refusal_is_a_failed_record(engine, tmp_path):
    src = DATA / "zero_radius.xyzr"
    proc, doc = surface(engine, tmp_path, src)
    assert proc.returncode == 1
    assert_one_line(proc.stderr, str(src))
    assert doc["molecules"] == []
    (err,) = doc["errors"]
    assert err["source"] == str(src)
    assert err["index"] == 0 and err["name"] == "zero_radius"


@pytest.mark.parametrize("line, code, said", [
    # a coordinate that is not finite: refused as the record is read, as the Python
    # reader refuses it (the only input unreadable: 2); a negative radius by the engine
    ("nan 0.0 0.0 1.7", 2, "bad_values.xyzr:2: NaN or infinite coordinates (atom 2)"),
    ("0.0 inf 0.0 1.7", 2, "bad_values.xyzr:2: NaN or infinite coordinates (atom 2)"),
    ("0.0 0.0 0.0 -1.0", 1, "bad_values.xyzr")])
def test_non_finite_or_negative_values_never_crash(engine, tmp_path, line, code, said):
    src = tmp_path / "bad_values.xyzr"
    src.write_text("3.0 0.0 0.0 1.7\n" + line + "\n")  # apart: only the line is bad
    proc, doc = surface(engine, tmp_path, src)
    assert proc.returncode == code, proc.stderr
    assert_one_line(proc.stderr, said)
    assert len(doc["errors"]) == 1


def test_mixed_inputs_keep_the_good_records(engine, tmp_path):
    good, bad = DATA / "two_atoms_reentrant_torus.xyzr", DATA / "bad_line.xyzr"
    mesh_dir = tmp_path / "meshes"
    proc, doc = surface(engine, tmp_path, good, bad, good, "--ply", mesh_dir)
    assert proc.returncode == 1
    assert_one_line(proc.stderr, "bad_line.xyzr:2")
    assert [m["name"] for m in doc["molecules"]] == ["two_atoms_reentrant_torus"] * 2
    files = [m["mesh_file"] for m in doc["molecules"]]
    assert len(set(files)) == 2  # unique file names for the same stem
    assert all(Path(f).parent == mesh_dir and Path(f).exists() for f in files)
    assert [e["source"] for e in doc["errors"]] == [str(bad)]


def test_unicode_and_quotes_in_file_names(engine, tmp_path):
    src = tmp_path / 'Zwei "Atome" ä.xyzr'
    shutil.copy(DATA / "two_atoms_reentrant_torus.xyzr", src)
    proc, doc = surface(engine, tmp_path, src)
    assert proc.returncode == 0, proc.stderr
    assert doc["molecules"][0]["name"] == 'Zwei "Atome" ä'
    assert doc["molecules"][0]["source"] == str(src)



ATOM_1 = "ATOM      1  C1  LIG A   1       0.000   0.000   0.000  0.0000 1.7000\n"
ATOM_2 = "ATOM      2  C2  LIG A   1       1.500   0.000   0.000  0.0000 1.7000\n"


@pytest.mark.parametrize("name, text", [
    # a form feed in a REMARK made two lines of one for Python: the short record after
    # it was "line 3" there and line 2 here
    ("remark_form_feed.pqr", "REMARK page\x0cbreak\n" + ATOM_1[:60] + "\n"),
    # a NEL (U+0085) inside the charge field: Python read the record cut at it
    ("charge_nel.pqr", ATOM_1 + ATOM_2.replace("0.0000", "0.00\x8500")),
    # a form feed between fields is whitespace to both: one line, three atoms
    ("fields_form_feed.xyzr", "0 0 0 1.7\n1.5 0 0\x0c1.7\n3 0 0 1.7\n"),
    ("remark_form_feed_ok.pqr", "REMARK page\x0cbreak\n" + ATOM_1 + ATOM_2),
])
def test_bug_line_with_a_form_feed_or_nel_was_two_lines_for_python_and_one_here(
        engine, tmp_path, name, text):
    """The Python reader split a PQR/XYZR file's text with str.splitlines, which also
    ends a line at a form feed, \\x85, \\u2028 ...; surfalign-engine ends one at LF,
    CR/LF or CR only. Both front ends now read the same lines: the same error naming
    the same line, or the same molecule."""
    python_cli = Path(engine).parent / "surfalign"
    if not python_cli.exists():
        pytest.skip("the Python command `surfalign` is not installed next to surfalign-engine")
    src = tmp_path / name
    src.write_bytes(text.encode("utf-8"))
    _, native = surface(engine, tmp_path, src)
    out = tmp_path / "python.json"
    proc = subprocess.run([str(python_cli), "surface", str(src), "--json", str(out)],
                          capture_output=True, text=True, timeout=300)
    py = strict_json(out.read_text()) if out.exists() else {"molecules": [], "errors": []}
    if not native["errors"]:
        assert proc.returncode == 0, proc.stderr
        (a,), (b,) = native["molecules"], py["molecules"]
        assert a["n_atoms"] == b["n_atoms"] and a["area"] == pytest.approx(b["area"])
        return
    (a,) = native["errors"]
    # "FILE:LINE: why" here, "line LINE: why" from Python
    line, why = a["message"][len(str(src)) + 1:].split(": ", 1)
    assert_one_line(proc.stderr.splitlines()[0], f"line {line}: {why}")


@pytest.mark.parametrize("command, flag", [("surface", "--json"), ("surface", "--ply"),
                                           ("points", "--json"), ("points", "--csv")])
def test_engine_overwrite_replaced_an_input_file_with_its_output(engine, tmp_path, command,
                                                                 flag):
    """`surfalign-engine surface a.xyzr --json a.xyzr --overwrite` wrote the JSON over the
    molecule it read; the Python command refuses an output that is an input ("it is an
    input of this run"), --overwrite or not, and so does the engine now."""
    src = tmp_path / "two_atoms.xyzr"
    text = "0.0 0.0 0.0 1.7\n1.5 0.0 0.0 1.5\n"
    src.write_text(text)
    proc = run_engine(engine, command, src, flag, src, "--overwrite")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, f"cannot write {src}: it is an input of this run")
    assert src.read_text() == text


def test_engine_align_pose_file_that_is_a_probe_was_replaced(engine, tmp_path):
    """--out-dir D --overwrite wrote probe D/x.xyzr's pose D/x_pose1.pqr over the probe
    of that name given in the same run."""
    d = tmp_path / "d"
    d.mkdir()
    atoms = "".join(f"ATOM  {i + 1:5d}  C{i + 1:<2d} LIG     1    {x:8.3f}{y:8.3f}{z:8.3f}"
                    f"  0.0000 1.7000\n" for i, (x, y, z) in enumerate(
                        [(0, 0, 0), (1.5, 0, 0), (0, 1.5, 0), (0, 0, 1.5), (1.5, 1.5, 0)]))
    for name in ("x.pqr", "x_pose1.pqr"):
        (d / name).write_text(atoms + "END\n")
    proc = run_engine(engine, "align", d / "x.pqr", d / "x.pqr", d / "x_pose1.pqr",
                      "--out-dir", d, "--overwrite")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, f"cannot write {d / 'x_pose1.pqr'}: it is an input")
    assert (d / "x_pose1.pqr").read_text() == atoms + "END\n"


def test_bug_engine_replaced_existing_json_and_ply_without_overwrite(engine, tmp_path):
    # surface and points wrote over an existing --json, --ply or --csv silently, and
    # align refused an existing pose PQR only after the work, probe by probe (exit 1);
    # every output that exists now stops the run before any work (exit 2) unless
    # --overwrite, as in the Python command
    src = DATA / "two_atoms_reentrant_torus.xyzr"
    for command, extra in (("surface", ["--ply", tmp_path / "m.ply"]),
                           ("points", ["--csv", tmp_path / "m.csv"])):
        for existing in (tmp_path / "out.json", extra[1]):
            for path in (tmp_path / "out.json", extra[1]):
                path.unlink(missing_ok=True)
            existing.write_text("mine\n")
            proc = run(engine, command, src, "--json", tmp_path / "out.json", *extra)
            assert proc.returncode == 2
            assert_one_line(proc.stderr, str(existing), "exists", "--overwrite")
            assert existing.read_text() == "mine\n" and proc.stdout == ""
            proc = run(engine, command, src, "--json", tmp_path / "out.json", *extra,
                       "--overwrite")
            assert proc.returncode == 0, proc.stderr
            assert existing.read_bytes() != b"mine\n"
    proc = run(engine, "surface", src, "--json", tmp_path / "no_such_dir" / "out.json")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "does not exist")

    # align: two probes of one name get a pose file each, an existing one is refused
    poses = tmp_path / "poses"
    (tmp_path / "b").mkdir()
    shutil.copy(src, tmp_path / "b" / src.name)
    args = ["align", src, src, tmp_path / "b" / src.name, "--top", "2", "--out-dir", poses]
    proc = run(engine, *args)
    assert proc.returncode == 0, proc.stderr
    stem = src.stem
    assert {f"{stem}_pose1.pqr", f"{stem}_2_pose1.pqr"} <= set(p.name for p in poses.iterdir())
    proc = run(engine, *args)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "_pose1.pqr: it exists (and 3 more)", "--overwrite")
    assert proc.stdout == ""            # refused before any work: no table
    assert run(engine, *args, "--overwrite").returncode == 0


def test_bug_engine_two_outputs_of_one_name_lost_the_first(engine, tmp_path):
    # --json x --ply x wrote the mesh, then the JSON over it (exit 0); align's --json
    # and --descriptors likewise
    src = DATA / "two_atoms_reentrant_torus.xyzr"
    same = tmp_path / "x.out"
    for args in (["surface", src, "--json", same, "--ply", tmp_path / "." / "x.out"],
                 ["points", src, "--json", same, "--csv", same],
                 ["align", src, src, "--json", same, "--descriptors", same]):
        proc = run(engine, *args)
        assert proc.returncode == 2
        assert_one_line(proc.stderr, "given for two outputs")
        assert not same.exists()


def test_bug_engine_ply_or_csv_dash_wrote_a_file_named_dash(engine, tmp_path):
    # '-' is standard output for the JSON; --ply - and --csv - created a file called
    # '-' in the working directory, past the output checks (which let '-' through)
    src = DATA / "two_atoms_reentrant_torus.xyzr"
    for args in (["surface", src, "--ply", "-"], ["points", src, "--csv", "-"],
                 ["align", src, src, "--out-dir", "-"]):
        proc = run(engine, *args, cwd=tmp_path)
        assert proc.returncode == 2
        assert_one_line(proc.stderr, "needs a file name, not '-'")
    assert list(tmp_path.iterdir()) == []

# ---- points ------------------------------------------------------------------------


def test_points_record_contract(engine, tmp_path):
    out, csv = tmp_path / "points.json", tmp_path / "points.csv"
    src = DATA / "three_atoms_concave.pqr"
    proc = run(engine, "points", src, "--spacing", "1.0", "--json", out, "--csv", csv)
    assert proc.returncode == 0, proc.stderr
    doc = strict_json(out.read_text())
    assert doc["errors"] == []
    (rec,) = doc["molecules"]
    assert POINTS_KEYS <= set(rec)
    assert rec["name"] == "three_atoms_concave" and rec["source"] == str(src)
    n = rec["n_points"]
    rho = 2 / (math.sqrt(3) * 1.0**2)
    assert n == round(rec["area"] * rho)
    assert len(rec["points"]) == len(rec["normals"]) == len(rec["atom_index"]) == n
    assert all(len(p) == 3 for p in rec["points"] + rec["normals"])
    assert set(rec["atom_index"]) <= {0, 1, 2}
    assert np.linalg.norm(rec["normals"], axis=1) == pytest.approx(1.0, abs=1e-6)
    assert rec["area"] == pytest.approx(TRI_AREA, rel=5e-3)
    assert 0 < rec["nn_distance_mean"] and 0 <= rec["nn_distance_cv"] < 0.5
    assert isinstance(rec["converged"], bool) and rec["iterations"] >= 0
    rows = csv.read_text().splitlines()
    # the columns of `surfalign points --points-out`
    assert rows[0].split(",") == ["x", "y", "z", "nx", "ny", "nz", "cell_area", "atom_index",
                                  "atom_element"]
    assert len(rows) == n + 1
    assert {r.split(",")[8] for r in rows[1:]} <= {"C", "N", "O", ""}
    assert sum(float(r.split(",")[6]) for r in rows[1:]) == pytest.approx(rec["area"], rel=1e-6)
    assert np.allclose([[float(v) for v in r.split(",")[:3]] for r in rows[1:]],
                       rec["points"], atol=1e-5)


def test_points_density_option(engine, tmp_path):
    out = tmp_path / "points.json"
    proc = run(engine, "points", DATA / "two_atoms_reentrant_torus.xyzr",
               "--point-density", "0.5", "--json", out)
    assert proc.returncode == 0, proc.stderr
    (rec,) = strict_json(out.read_text())["molecules"]
    assert rec["n_points"] == round(rec["area"] * 0.5)


def test_points_bad_input(engine, tmp_path):
    out = tmp_path / "points.json"
    proc = run(engine, "points", DATA / "bad_line.xyzr", "--json", out)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "bad_line.xyzr:2: expected 4 numbers")
    assert strict_json(out.read_text())["molecules"] == []


# ---- the same record as the Python command ------------------------------------------


@pytest.mark.parametrize("src, flags", [
    (DATA / "three_atoms_concave.pqr", []),
    # both front ends mesh the heavy atoms by the engine's one rule (surface_atom_indices)
    (DATA / "paracetamol_self_alignment.pqr", ["--no-surface-hydrogens"]),
    (DATA / "paracetamol_self_alignment.pqr", ["--surface-hydrogens"]),
])
def test_same_record_as_the_python_cli(engine, tmp_path, src, flags):
    python_cli = Path(engine).parent / "surfalign"
    if not python_cli.exists():
        pytest.skip("the Python command `surfalign` is not installed next to surfalign-engine")
    _, native = surface(engine, tmp_path, src, *flags)
    out = tmp_path / "python.json"
    proc = subprocess.run([str(python_cli), "surface", str(src), *flags, "--json", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    py = strict_json(out.read_text())
    (a,), (b,) = native["molecules"], py["molecules"]
    assert set(a) <= set(b), set(a) - set(b)
    for key in sorted(set(a) - {"seconds"}):
        if isinstance(a[key], float):
            assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key
        else:
            assert a[key] == b[key], key
    assert native["parameters"] == py["parameters"]


# ---- no partial output (issue 14) ----------------------------------------------------

SMALL = Path(__file__).parent / "data" / "hostile" / "small_molecule.xyzr"


def no_temporaries(directory):
    return [p.name for p in Path(directory).rglob("*") if ".tmp" in p.name]


def test_file_size_limit_leaves_no_truncated_ply(engine, tmp_path):
    # A PLY over RLIMIT_FSIZE was cut short (or the run killed by SIGXFSZ), and the
    # truncated file stayed under its final name.
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))

    ply, out = tmp_path / "mesh.ply", tmp_path / "out.json"
    proc = subprocess.run([engine, "surface", str(SMALL), "--ply", str(ply), "--json", str(out)],
                          capture_output=True, text=True, timeout=300, preexec_fn=limit)
    assert proc.returncode == 1, proc.stderr
    assert_one_line(proc.stderr, "small_molecule.xyzr", "error while writing", "mesh.ply")
    assert not ply.exists()
    assert not no_temporaries(tmp_path)
    (err,) = strict_json(out.read_text())["errors"]  # the JSON, small, is complete
    assert "mesh.ply" in err["message"]


def test_sigterm_leaves_only_complete_files(engine, tmp_path):
    # Killed at any moment, a run leaves complete meshes and no temporaries: each file
    # appears under its name only once written.
    import signal
    import time
    for k, delay in enumerate([0.05, 0.2, 0.4, 0.7, 1.0, 1.5]):
        out = tmp_path / f"run{k}"
        proc = subprocess.Popen([engine, "surface", *[str(SMALL)] * 60, "--density", "80",
                                 "--ply", str(out)], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=300)
        assert proc.returncode in (0, -signal.SIGTERM), stderr
        assert not no_temporaries(out)
        for ply in out.glob("*.ply"):
            read_ply(ply)  # asserts the size its header implies


def pqr_lines(xyz, names=None):
    """HETATM records of a PQR file, one per row of xyz (charge 0, radius 1.7)."""
    names = names or ["C"] * len(xyz)
    return "".join(f"HETATM{k + 1:5d} {name:<4s} LIG A   1    {x:8.3f}{y:8.3f}{z:8.3f}"
                   f"  0.0000 1.7000\n" for k, ((x, y, z), name) in enumerate(zip(xyz, names)))


def test_engine_took_coincident_atoms_the_python_reader_refuses(engine, tmp_path):
    # surfalign-engine read two atoms 0.02 Å apart as two atoms (a record given twice),
    # where the Python reader refuses atoms closer than 0.1 Å: both now ask the engine
    path = tmp_path / "doubled.pqr"
    path.write_text(pqr_lines([(0.0, 0.0, 0.0), (1.5, 0.0, 0.0), (1.52, 0.0, 0.0)],
                              ["C1", "O1", "O2"]))
    proc, doc = surface(engine, tmp_path, path)
    assert proc.returncode != 0 and doc["molecules"] == []
    message = "atoms 2 (O) and 3 (O) are on top of each other (0.020 Å apart, less than 0.1 Å)"
    assert_one_line(proc.stderr, f"{path}:3: {message}")
    (error,) = doc["errors"]
    assert error["index"] == 0 and error["name"] == "doubled"
    # the Python front end refuses the record with the same words
    from surfalign import RecordError, read_molecules
    (record,) = read_molecules(path)
    assert isinstance(record, RecordError) and record.message == message


def test_engine_named_coincident_atoms_or_the_size_before_a_nan_the_python_reader_names(
        engine, tmp_path):
    # the Python reader checks a record's atoms for NaN, then coincident atoms, then its
    # size; surfalign-engine skipped the NaN atom, named the other two faults first and
    # the NaN only when preparing: both now check in the engine's one order
    path = tmp_path / "nanco.xyzr"
    path.write_text("0 0 0 1.7\nnan 0 0 1.7\n3 0 0 1.7\n3.01 0 0 1.7\n")
    message = "NaN or infinite coordinates (atom 2)"
    for extra in ((), ("--max-atoms", "2")):
        proc, doc = surface(engine, tmp_path, path, *extra)
        assert proc.returncode != 0
        assert_one_line(proc.stderr, f"{path}:2: {message}")
    from surfalign import RecordError, read_molecules
    for limit in (None, 2):
        (record,) = read_molecules(path, max_atoms=limit)
        assert isinstance(record, RecordError) and record.message == message


def test_max_atoms_of_the_python_api_was_clamped_or_overflowed(tmp_path):
    # read_molecules took max_atoms = 0 or -1 (every record refused, "raise max_atoms"),
    # 2.5 as 2, and math.inf or 10**20 raised OverflowError / TypeError from the engine
    # call for the first record: checked once now, before any record
    import math
    from surfalign import Molecule, read_molecules
    path = tmp_path / "three.pqr"
    path.write_text(pqr_lines([(0.0, 0.0, 0.0), (1.5, 0.0, 0.0), (2.0, 1.4, 0.0)]))
    for bad, error in ((0, ValueError), (-1, ValueError), (2.5, TypeError), (math.inf, TypeError)):
        with pytest.raises(error, match="max_atoms must be"):
            list(read_molecules(path, max_atoms=bad))
    (record,) = read_molecules(path, max_atoms=10 ** 20)
    assert isinstance(record, Molecule)


def test_engine_took_200000_atoms_where_the_python_cli_stops_at_max_atoms(engine, tmp_path):
    # the Python front ends refuse a record of more than DEFAULT_MAX_ATOMS = 1000 atoms
    # (--max-atoms lifts it); surfalign-engine took up to the engine's 200,000
    grid = [(2.0 * i, 2.0 * j, 2.0 * k) for i in range(11) for j in range(11) for k in range(9)]
    big = tmp_path / "lump.pqr"
    big.write_text(pqr_lines(grid[:1001]))
    for command in ("surface", "points"):
        proc = run(engine, command, big, "--json", tmp_path / f"{command}.json", "--overwrite")
        assert proc.returncode != 0
        assert_one_line(proc.stderr, f"{big}:1001: 1001 atoms (hydrogens included), more than "
                        "--max-atoms 1000: surfalign is made for drug-sized molecules (a protein? "
                        "raise --max-atoms to take it anyway)")
    small = tmp_path / "three.pqr"
    small.write_text(pqr_lines([(0.0, 0.0, 0.0), (1.5, 0.0, 0.0), (2.0, 1.4, 0.0)]))
    proc, doc = surface(engine, tmp_path, small, "--max-atoms", "2")
    assert proc.returncode != 0 and "more than --max-atoms 2" in proc.stderr
    proc, doc = surface(engine, tmp_path, small, "--max-atoms", "3")
    assert proc.returncode == 0, proc.stderr
    proc = run(engine, "surface", small, "--max-atoms", "0")
    assert proc.returncode == 2 and "--max-atoms: must be at least 1" in proc.stderr
    proc = run(engine, "align", big, small)
    assert proc.returncode == 2 and "reference" in proc.stderr and "1001 atoms" in proc.stderr


def test_engine_wrote_plain_json_under_a_gz_name(engine, tmp_path):
    """`surfalign-engine align a.xyzr b.xyzr --json out.json.gz` wrote plain JSON under a
    gzip name (the Python front end already refused it): refused before any work, in
    the Python front end's words."""
    torus = DATA / "two_atoms_reentrant_torus.xyzr"
    for command in (["align", torus, torus, "--json", tmp_path / "a.json.gz"],
                    ["surface", torus, "--json", tmp_path / "s.json.GZ"],
                    ["points", torus, "--json", tmp_path / "p.json.gz"]):
        proc = run(engine, *command)
        assert proc.returncode == 2, proc.stderr
        assert_one_line(proc.stderr, "surfalign writes it uncompressed; give a name "
                                     "without .gz (and gzip it afterwards)")
    assert list(tmp_path.iterdir()) == []


def test_engine_align_printed_an_empty_table_before_its_error(engine, tmp_path):
    """`surfalign-engine align ref.pqr lib.sdf` printed the reference's line and a
    table header with no rows before the one line saying SDF is not its format; the
    Python `surfalign align` prints no table when no probe was read."""
    probe = tmp_path / "lib.sdf"
    probe.write_text("x\n")
    proc = run(engine, "align", DATA / "paracetamol_self_alignment.pqr", probe)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert_one_line(proc.stderr, "lib.sdf: unknown format")


# Five atoms with elements (C, O, N) by their PQR names: a small molecule with features.
FIVE_ATOMS = [("C1", 0.0, 0.0, 0.0, 0.0, 1.7), ("C2", 1.52, 0.0, 0.0, 0.1, 1.7),
              ("O1", 2.0, 1.35, 0.0, -0.5, 1.52), ("N1", -0.6, 1.3, 0.2, -0.4, 1.55),
              ("C3", 2.3, -1.2, 0.4, 0.0, 1.7)]


def five_atoms_pqr(path, residue="LIG A   1"):
    path.write_text("".join(f"ATOM  {i:5d}  {n:<3s} {residue}    {x:8.3f}{y:8.3f}{z:8.3f} "
                            f"{q:7.4f} {r:6.4f}\n"
                            for i, (n, x, y, z, q, r) in enumerate(FIVE_ATOMS, 1)))
    return path


def test_pqr_reference_and_xyzr_probe_counted_the_colour_as_0(engine, tmp_path):
    # The bug: an XYZR molecule (no elements, so every point class 0) against a PQR one
    # with features had its colour term counted as 0 in the mean: the same atoms
    # scored 0.75 against themselves. The term is left out when either molecule's
    # chemistry is unknown, in either order.
    pqr, xyzr = five_atoms_pqr(tmp_path / "m.pqr"), tmp_path / "m.xyzr"
    xyzr.write_text("".join(f"{x} {y} {z} {r}\n" for _, x, y, z, _, r in FIVE_ATOMS))
    for ref, probe in ((pqr, xyzr), (xyzr, pqr)):
        proc, doc = run_with_json(run, engine, "align", ref, probe, "--overwrite",
                                  out=tmp_path / "out.json")
        assert proc.returncode == 0, proc.stderr
        best = doc["results"][0]["alignments"][0]
        assert best["colour_similarity"] is None and best["colour_tversky"] is None
        assert best["similarity"] == pytest.approx(1.0, abs=1e-9)


def test_pose_pqr_dropped_the_residue_and_chain_it_was_read_with(engine, tmp_path):
    # The bug: --out-dir wrote every pose's atoms in residue "LIG 1" with no chain,
    # whatever the input's were, though --help said they were kept as read.
    ref = five_atoms_pqr(tmp_path / "ref.pqr")
    probe = five_atoms_pqr(tmp_path / "probe.pqr", residue="ABC B  17")
    poses = tmp_path / "poses"
    proc = run(engine, "align", ref, probe, "--out-dir", poses)
    assert proc.returncode == 0, proc.stderr
    lines = [l for l in (poses / "probe_pose1.pqr").read_text().splitlines()
             if l.startswith("ATOM")]
    assert len(lines) == len(FIVE_ATOMS)
    for line, (name, *_rest) in zip(lines, FIVE_ATOMS):
        fields = line.split()
        assert fields[2:6] == [name, "ABC", "B", "17"], line
        assert line[17:20] == "ABC" and line[21] == "B" and line[22:26] == "  17", line


def test_top_gave_fewer_poses_than_asked_without_a_note(engine, tmp_path):
    # The Python `surfalign align` says when a probe has fewer distinct poses than
    # --top asks for; the native command said nothing.
    ref = five_atoms_pqr(tmp_path / "ref.pqr")
    proc, doc = run_with_json(run, engine, "align", ref, ref, "--top", "50",
                              out=tmp_path / "out.json")
    assert proc.returncode == 0, proc.stderr
    assert len(doc["results"][0]["alignments"]) < 50
    assert_one_line(proc.stderr, "1 of 1 probe has fewer than 50 distinct poses")


def test_pose_pqr_of_a_column_layout_record_took_x_for_its_residue_number(engine, tmp_path):
    # A chain fused with a four-digit residue number ("A1000", the PDB columns) is one
    # whitespace field: the residue is read from the columns, not the field after it
    # (x). Found by review of the residue-keeping change.
    ref = five_atoms_pqr(tmp_path / "ref.pqr")
    probe = tmp_path / "probe.pqr"
    probe.write_text("".join(
        f"ATOM  {i:5d} {n:<4s} LIG A1000    {x:8.3f}{y:8.3f}{z:8.3f} {q:7.4f} {r:6.4f}\n"
        for i, (n, x, y, z, q, r) in enumerate(FIVE_ATOMS, 1)))
    poses = tmp_path / "poses"
    proc = run(engine, "align", ref, probe, "--out-dir", poses)
    assert proc.returncode == 0, proc.stderr
    for line in (poses / "probe_pose1.pqr").read_text().splitlines():
        if line.startswith("ATOM"):
            assert line[17:20] == "LIG" and line[21] == "A" and line[22:26] == "1000", line


def test_table_rows_of_two_probes_of_one_name_could_not_be_told_apart(engine, tmp_path):
    # Two directories' m.pqr are both named m (the file stem): the table's rows said
    # nothing more. A name more than one probe has is followed by its path as given.
    ref = five_atoms_pqr(tmp_path / "ref.pqr")
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        five_atoms_pqr(tmp_path / d / "m.pqr")
    proc = run(engine, "align", ref, "a/m.pqr", "b/m.pqr", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = [line for line in proc.stdout.splitlines() if line.startswith("m ")]
    assert len(rows) == 2, proc.stdout
    assert "(a/m.pqr)" in rows[0] and "(b/m.pqr)" in rows[1], proc.stdout
