"""`surfalign-engine align`, run as a subprocess: a molecule aligned onto a rigidly moved
copy of itself gets the motion back, the JSON record is the one of `surfalign align
--json`, exit codes 0/1/2, one-line errors naming the file and line.

paracetamol_self_alignment.pqr was made once with RDKit (ETKDG seed 7, MMFF, Gasteiger
charges, Bondi radii; see its REMARK lines); the moved copy is written by the test."""

import subprocess
from pathlib import Path

import numpy as np
import pytest
import surfalign
from surfalign import _engine

from conftest import (assert_one_line, engine, run_engine, run_with_json,  # noqa: F401
                      strict_json)

DATA = Path(__file__).parent / "data" / "engine"
PARACETAMOL = DATA / "paracetamol_self_alignment.pqr"

REFERENCE_KEYS = {"name", "source", "index", "n_atoms", "n_points", "area", "seconds_prepare"}
RESULT_KEYS = {"name", "source", "index", "n_points", "alignments", "seconds_prepare",
               "seconds_align"}
ALIGNMENT_KEYS = {"rank", "score", "rmsd", "n_matched", "transform", "matched", "reference_name",
                  "reference_source", "reference_index", "probe_name", "probe_source",
                  "probe_index"}


run = run_engine


def align(engine, tmp_path, *args):
    # one JSON per test, replaced by each call (the output rule: --overwrite)
    return run_with_json(run, engine, "align", *args, "--overwrite", out=tmp_path / "align.json")


def pqr_xyz(path):
    return np.array([[float(line[30 + 8 * k:38 + 8 * k]) for k in range(3)]
                     for line in open(path) if line.startswith(("ATOM", "HETATM"))])


def rotation(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def moved_copy(src, dst, rot, shift):
    """The PQR src with every atom moved x -> rot x + shift (names, charges, radii kept)."""
    lines = []
    for line in open(src):
        if line.startswith(("ATOM", "HETATM")):
            x = np.array([float(line[30 + 8 * k:38 + 8 * k]) for k in range(3)])
            y = rot @ x + shift
            line = line[:30] + "".join(f"{v:8.3f}" for v in y) + line[54:]
        lines.append(line)
    dst.write_text("".join(lines))
    return dst


def apply(transform, xyz):
    t = np.asarray(transform, dtype=float)
    return xyz @ t[:3, :3].T + t[:3, 3]


@pytest.fixture
def moved(tmp_path):
    return moved_copy(PARACETAMOL, tmp_path / "paracetamol_moved.pqr",
                      rotation([1, 2, 3], 2.0), np.array([5.0, -3.0, 7.5]))


# ---- self-alignment -------------------------------------------------------------------


@pytest.mark.parametrize("axis, angle, shift", [
    ([1, 2, 3], 2.0, [5.0, -3.0, 7.5]),
    ([0, 0, 1], np.pi, [0.0, 0.0, 0.0]),
    ([-2, 1, 0.5], 0.7, [-12.0, 4.0, 1.0]),
])
def test_self_alignment_recovers_the_motion(engine, tmp_path, axis, angle, shift):
    probe = moved_copy(PARACETAMOL, tmp_path / "moved.pqr", rotation(axis, angle),
                       np.array(shift))
    proc, doc = align(engine, tmp_path, PARACETAMOL, probe, "--spacing", "1.0")
    assert proc.returncode == 0, proc.stderr
    best = doc["results"][0]["alignments"][0]
    placed = apply(best["transform"], pqr_xyz(probe))
    rmsd = np.sqrt(((placed - pqr_xyz(PARACETAMOL)) ** 2).sum(axis=1).mean())
    assert rmsd < 0.5, (rmsd, best["score"])


def test_self_alignment_at_the_default_spacing(engine, tmp_path, moved):
    proc, doc = align(engine, tmp_path, PARACETAMOL, moved)
    assert proc.returncode == 0, proc.stderr
    best = doc["results"][0]["alignments"][0]
    placed = apply(best["transform"], pqr_xyz(moved))
    assert np.sqrt(((placed - pqr_xyz(PARACETAMOL)) ** 2).sum(axis=1).mean()) < 0.5


# ---- the record -----------------------------------------------------------------------


def test_record_contract(engine, tmp_path, moved):
    proc, doc = align(engine, tmp_path, PARACETAMOL, moved, "--top", "3")
    assert proc.returncode == 0, proc.stderr
    assert {"reference", "results", "errors", "parameters"} <= set(doc)
    ref = doc["reference"]
    assert REFERENCE_KEYS <= set(ref)
    assert ref["name"] == "paracetamol_self_alignment" and ref["index"] == 0
    assert ref["n_atoms"] == 20 and ref["n_points"] > 10 and ref["area"] > 100
    assert any("guessed from PQR atom names" in n for n in ref["notes"])
    (result,) = doc["results"]
    assert RESULT_KEYS <= set(result)
    assert result["name"] == "paracetamol_moved" and result["source"] == str(moved)
    assert isinstance(result["n_points"], int)
    assert isinstance(result["seconds_prepare"], float) and result["seconds_align"] >= 0
    alignments = result["alignments"]
    assert 1 <= len(alignments) <= 3
    assert [a["rank"] for a in alignments] == list(range(1, len(alignments) + 1))
    scores = [a["score"] for a in alignments]
    assert scores == sorted(scores, reverse=True)
    for a in alignments:
        assert ALIGNMENT_KEYS <= set(a)
        t = np.array(a["transform"])
        assert t.shape == (4, 4)
        assert np.allclose(t[3], [0, 0, 0, 1])
        assert np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-9)
        assert np.linalg.det(t[:3, :3]) == pytest.approx(1.0)
        assert isinstance(a["n_matched"], int) and a["n_matched"] == len(a["matched"]) >= 3
        pairs = np.array(a["matched"])
        assert pairs.shape == (a["n_matched"], 2)
        assert pairs[:, 0].max() < ref["n_points"] and pairs[:, 1].max() < result["n_points"]
        assert len(set(pairs[:, 0])) == len(pairs) == len(set(pairs[:, 1]))
        assert 0 < a["score"] <= 1 and a["rmsd"] >= 0
    assert doc["errors"] == []
    params = doc["parameters"]
    assert params["top"] == 3 and params["spacing"] == 2.0
    # the preparation's defaults (prepare.hpp), which the Python package reads too
    prep = _engine.prepare_defaults()
    assert params["probe_radius"] == prep["probe_radius"] == 1.4
    assert params["vertex_density"] == prep["vertex_density"]
    assert params["options"]["top_k"] == 3


def test_engine_options_by_name(engine, tmp_path, moved):
    proc, doc = align(engine, tmp_path, PARACETAMOL, moved, "--d-max", "1.5",
                      "--alpha", "2", "--no-match-classes", "--max-starts=4",
                      "--exact-matching")
    assert proc.returncode == 0, proc.stderr
    options = doc["parameters"]["options"]
    assert options["d_max"] == 1.5 and options["alpha"] == 2.0
    assert options["match_classes"] is False and options["exact_matching"] is True
    assert options["max_starts"] == 4
    # the rest are the engine's defaults, the same as the Python bindings report
    _, defaults = align(engine, tmp_path, PARACETAMOL, moved)
    assert set(options) == set(defaults["parameters"]["options"])
    surfalign = pytest.importorskip("surfalign")
    assert defaults["parameters"]["options"] == {**surfalign.align_defaults(), "top_k": 1}


def test_json_to_stdout_and_summary_table(engine, moved):
    proc = run(engine, "align", PARACETAMOL, moved, "--json", "-")
    assert proc.returncode == 0, proc.stderr
    doc = strict_json(proc.stdout)
    assert doc["results"][0]["alignments"]
    table = run(engine, "align", PARACETAMOL, moved)
    assert table.returncode == 0
    assert table.stdout.startswith("reference: paracetamol_self_alignment (")
    assert "paracetamol_moved" in table.stdout


def test_engine_table_showed_the_paper_s_score_but_not_the_final_score_that_ranks(
        engine, tmp_path):
    """The summary table had the paper's score only, while the poses are ranked by the
    final score (similarity, tversky), which `surfalign align`'s table shows first."""
    probe = tmp_path / "fragment.pqr"          # paracetamol's first 8 atoms: a part of it
    atoms = [line for line in open(PARACETAMOL) if line.startswith(("ATOM", "HETATM"))]
    probe.write_text("".join(atoms[:8]) + "END\n")
    proc, doc = align(engine, tmp_path, PARACETAMOL, probe)
    assert proc.returncode == 0, proc.stderr
    header, row = proc.stdout.splitlines()[1:3]
    assert header.split() == ["probe", "points", "simil.", "tversky", "score", "rmsd/A",
                              "matched", "seconds"]
    best = doc["results"][0]["alignments"][0]
    assert row.split()[:5] == ["fragment", str(doc["results"][0]["n_points"]),
                               f"{best['similarity']:.3f}", f"{best['tversky']:.3f}",
                               f"{best['score']:.3f}"]
    assert best["similarity"] < best["tversky"]       # a part: the two differ


def test_engine_out_dir_that_is_a_file_was_a_raw_filesystem_error(engine, tmp_path, moved):
    """--out-dir naming a file said "filesystem error: cannot create directories: Not a
    directory [x]"; it now says what the Python command says, before any work."""
    taken = tmp_path / "poses"
    taken.write_text("a file\n")
    proc = run(engine, "align", PARACETAMOL, moved, "--out-dir", taken)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, f"surfalign-engine align: cannot write into {taken}: it is "
                    "a file, not a directory")
    assert proc.stdout == ""                       # no table: nothing was aligned


def test_xyzr_has_no_classes_and_says_so(engine, tmp_path):
    xyzr = tmp_path / "paracetamol.xyzr"
    radii = [line.split()[-1] for line in open(PARACETAMOL) if line.startswith("HETATM")]
    xyzr.write_text("".join(f"{x:.3f} {y:.3f} {z:.3f} {r}\n"
                            for (x, y, z), r in zip(pqr_xyz(PARACETAMOL), radii)))
    proc, doc = align(engine, tmp_path, xyzr, PARACETAMOL, "--spacing", "1.0")
    assert proc.returncode == 0, proc.stderr
    assert any("XYZR" in n and "radii" in n for n in doc["reference"]["notes"])
    best = doc["results"][0]["alignments"][0]
    # shape alone still finds the identity pose of the same atoms
    placed = apply(best["transform"], pqr_xyz(PARACETAMOL))
    assert np.sqrt(((placed - pqr_xyz(PARACETAMOL)) ** 2).sum(axis=1).mean()) < 0.5


def test_xyzr_self_alignment_scored_below_one_by_an_absent_colour(engine, tmp_path):
    # XYZR carries no chemistry: the colour term has nothing to compare and counted as 0
    # it held an exact self-overlay at similarity 0.75; left out, the copy scores ~1
    radii = [line.split()[-1] for line in open(PARACETAMOL) if line.startswith("HETATM")]
    xyz = pqr_xyz(PARACETAMOL)
    moved = xyz @ rotation([1, 2, 3], 2.0).T + np.array([5.0, -3.0, 7.5])
    paths = []
    for name, coords in (("reference", xyz), ("moved", moved)):
        paths.append(tmp_path / f"paracetamol_{name}.xyzr")
        paths[-1].write_text("".join(f"{x:.4f} {y:.4f} {z:.4f} {r}\n"
                                     for (x, y, z), r in zip(coords, radii)))
    proc, doc = align(engine, tmp_path, *paths)
    assert proc.returncode == 0, proc.stderr
    best = doc["results"][0]["alignments"][0]
    assert best["colour_similarity"] is None     # no chemistry in XYZR: left out, no 0
    assert best["similarity"] > 0.95, best


def test_engine_wrote_surface_rmsd_0_a_perfect_fit_for_a_pose_the_ascent_moved(engine, tmp_path):
    """The native JSON took surface_rmsd from the surface fit, which a pose the volume
    ascent moved after it does not have: 0, read as a perfect fit. It is read at the pose,
    the same number as the Python package's."""
    moved = moved_copy(PARACETAMOL, tmp_path / "turned.pqr", rotation([1, 2, 3], 0.7), [1.0, -2.0, 0.5])
    proc, doc = align(engine, tmp_path, PARACETAMOL, moved, "--top", "3")
    assert proc.returncode == 0, proc.stderr
    alignments = doc["results"][0]["alignments"]
    assert all(0.0 < a["surface_rmsd"] < 0.5 for a in alignments)
    reference, probe = (next(iter(surfalign.read_molecules(str(p)))) for p in (PARACETAMOL, moved))
    python = surfalign.align(reference, probe, top=3)
    assert [a["surface_rmsd"] for a in alignments] == pytest.approx([a.surface_rmsd for a in python])


def test_same_record_as_the_python_cli(engine, tmp_path, moved):
    python_cli = Path(engine).parent / "surfalign"
    if not python_cli.exists():
        pytest.skip("the Python command `surfalign` is not installed next to surfalign-engine")
    _, native = align(engine, tmp_path, PARACETAMOL, moved)
    out = tmp_path / "python.json"
    proc = subprocess.run([str(python_cli), "align", str(PARACETAMOL), str(moved),
                           "--json", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    py = strict_json(out.read_text())
    # "outputs" names the SDF, page, picture, meshes and CSV only the Python CLI writes
    assert set(py) - {"outputs"} <= set(native)
    # what RDKit did to the reference (hydrogens, embedding) and whether its file held more
    # records are the Python CLI's to say: the native one reads PQR/XYZR as they are
    python_only = {"hydrogens_added", "embedded", "only_first_record_used"}
    assert set(py["reference"]) - python_only <= set(native["reference"])
    assert set(py["results"][0]) <= set(native["results"][0])
    assert set(py["results"][0]["alignments"][0]) <= set(native["results"][0]["alignments"][0])
    for key in ("n_atoms", "n_points"):
        assert native["reference"][key] == py["reference"][key], key
    assert native["reference"]["area"] == pytest.approx(py["reference"]["area"], rel=1e-9)
    assert native["results"][0]["n_points"] == py["results"][0]["n_points"]
    assert native["parameters"] == py["parameters"]


# ---- exit codes and errors --------------------------------------------------------------


def test_help_shows_a_real_example(engine):
    proc = run(engine, "align", "--help")
    assert proc.returncode == 0
    assert "surfalign-engine align ../shared/data/ses_reference/molecules/" in proc.stdout
    assert "--d-max" in proc.stdout and "--[no-]match-classes" in proc.stdout


@pytest.mark.parametrize("args", [
    [PARACETAMOL],
    [PARACETAMOL, PARACETAMOL, "--no-such-option"],
    [PARACETAMOL, PARACETAMOL, "--alpha", "steep"],
    [PARACETAMOL, PARACETAMOL, "--top", "0"],
    [PARACETAMOL, PARACETAMOL, "--d-max", "-1"],
    [PARACETAMOL, PARACETAMOL, "--max-starts", "2.5"],
    [PARACETAMOL, PARACETAMOL, "--match-classes", "--no-match-classes"],
])
def test_usage_errors_exit_2(engine, args):
    proc = run(engine, "align", *args)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "surfalign-engine align:")
    assert proc.stdout == ""


def bad_pqr(tmp_path):
    lines = PARACETAMOL.read_text().splitlines(keepends=True)
    lines[5] = "HETATM    4 N1   LIG A   1      -1.379   0.153\n"   # line 6: numbers missing
    path = tmp_path / "truncated_record.pqr"
    path.write_text("".join(lines))
    return path


def test_bad_probe_is_a_failed_record(engine, tmp_path, moved):
    bad = bad_pqr(tmp_path)
    proc, doc = align(engine, tmp_path, PARACETAMOL, bad, moved)
    assert proc.returncode == 1
    assert_one_line(proc.stderr, f"{bad}:6:")
    (error,) = doc["errors"]
    assert error["source"] == str(bad) and f"{bad}:6:" in error["message"]
    assert [r["name"] for r in doc["results"]] == ["paracetamol_moved"]


def test_no_readable_probe_exits_2(engine, tmp_path):
    proc, doc = align(engine, tmp_path, PARACETAMOL, bad_pqr(tmp_path))
    assert proc.returncode == 2
    assert doc["results"] == [] and len(doc["errors"]) == 1


def test_bad_reference_exits_2_naming_it(engine, tmp_path, moved):
    bad = bad_pqr(tmp_path)
    proc, doc = align(engine, tmp_path, bad, moved)
    assert proc.returncode == 2 and doc is None
    assert_one_line(proc.stderr, "reference", f"{bad}:6:")
    missing = tmp_path / "missing.pqr"
    proc = run(engine, "align", missing, moved)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "reference", str(missing))


def test_unusable_reference_exits_2(engine, tmp_path, moved):
    zero = tmp_path / "zero_radius.xyzr"
    zero.write_text("0 0 0 0\n")
    proc = run(engine, "align", zero, moved)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "reference", str(zero))


def test_colour_only_weighting_of_xyzr_input_tied_every_pose_at_similarity_0(engine, tmp_path):
    # surface_score_weight = volume_score_weight = 0 left the colour term alone, and XYZR
    # input has no chemistry, so the term was left out: every pose scored 0 and the
    # ranking meant nothing, silently. The pair is now refused, naming the options to set.
    xyz = np.array([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0], [2.0, 1.4, 0.0], [3.5, 1.4, 0.6],
                    [4.0, 2.8, 0.2]])
    paths = []
    for name, coords in (("chain", xyz), ("chain_moved", xyz @ rotation([1, 2, 3], 1.0).T + 4.0)):
        paths.append(tmp_path / f"{name}.xyzr")
        paths[-1].write_text("".join(f"{x:.4f} {y:.4f} {z:.4f} 1.7\n" for x, y, z in coords))
    proc, doc = align(engine, tmp_path, *paths, "--surface-score-weight", "0",
                      "--volume-score-weight", "0")
    assert proc.returncode == 1, proc.stderr      # the probe is a failed record
    assert_one_line(proc.stderr, "colour term alone", "chemistry is unknown",
                    "surface_score_weight or volume_score_weight > 0")
    (error,) = doc["errors"]
    assert "colour term alone" in error["message"] and doc["results"] == []
    # the same pair under a weighting with the volume in it is scored
    proc, doc = align(engine, tmp_path, *paths, "--surface-score-weight", "0")
    assert proc.returncode == 0, proc.stderr
    assert doc["results"][0]["alignments"][0]["similarity"] > 0.9
    # and the Python API says the same, as a ValueError
    surfalign = pytest.importorskip("surfalign")
    ref, probe = (surfalign.prepare(surfalign.read_molecule(p)) for p in paths)
    with pytest.raises(ValueError, match="colour term alone"):
        surfalign.align(ref, probe, surface_score_weight=0, volume_score_weight=0)


def test_score_only_scores_where_the_probe_lies_as_the_python_cli_does(engine, tmp_path,
                                                                       moved):
    """surfalign-engine align --score-only (as the Python `align --score-only`): the
    probe's one pose where it lies, the identity, with the Python CLI's scores; a copy
    of the reference scores 1, a moved copy less; --top beside it is refused."""
    proc, doc = align(engine, tmp_path, PARACETAMOL, PARACETAMOL, moved, "--score-only")
    assert proc.returncode == 0, proc.stderr
    same, off = (r["alignments"] for r in doc["results"])
    assert len(same) == len(off) == 1 and doc["parameters"]["score_only"] is True
    assert np.allclose(np.asarray(off[0]["transform"]).reshape(4, 4), np.eye(4))
    assert same[0]["similarity"] == pytest.approx(1.0) and off[0]["similarity"] < 0.5
    python_cli = Path(engine).parent / "surfalign"
    if python_cli.exists():
        out = tmp_path / "python.json"
        subprocess.run([str(python_cli), "align", str(PARACETAMOL), str(moved),
                        "--score-only", "--json", str(out)], check=True,
                       capture_output=True, timeout=300)
        py = strict_json(out.read_text())["results"][0]["alignments"][0]
        assert py["similarity"] == pytest.approx(off[0]["similarity"], abs=1e-9)
    proc = run(engine, "align", PARACETAMOL, moved, "--score-only", "--top", "2")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "--score-only scores the one pose")
