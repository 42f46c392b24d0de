"""`surfalign surface` run as a subprocess on the fixtures: the JSON contract, exit codes,
one stderr line per failed record, PLY files that read back, and the good records of a
run written even when others fail."""

import math
import os
import resource
import subprocess

import numpy as np
import pytest

from conftest import (BAD_INPUTS, DATA, mesh_area, protein_sized_xyzr, read_ply,
                      run_surfalign, run_with_json, shared_path, strict_json,
                      surfalign_command)

CONTRACT = {
    "name": str, "source": str, "index": int, "n_atoms": int, "area": float,
    "volume": float, "n_vertices": int, "n_triangles": int, "closed_manifold": bool,
    "components": int, "cavities": int, "seconds": float, "mesh_file": (str, type(None)),
}
SPHERE_AREA = 4 * math.pi * 1.7 ** 2
SPHERE_VOLUME = 4 / 3 * math.pi * 1.7 ** 3


def surface(tmp_path, *args):
    """Runs `surfalign surface` with a JSON file of its own: a JSON that exists is refused
    (each call of a test gets surface.json, surface_2.json, ...)."""
    out, k = tmp_path / "surface.json", 1
    while out.exists():
        k += 1
        out = tmp_path / f"surface_{k}.json"
    return run_with_json(run_surfalign, "surface", *args, out=out)


def stderr_lines(proc):
    return [l for l in proc.stderr.splitlines() if l.strip()]


def test_version():
    from surfalign import __version__
    proc = run_surfalign("--version")
    assert proc.returncode == 0 and proc.stdout.strip() == f"surfalign {__version__}"


def test_help_shows_an_example():
    proc = run_surfalign("surface", "--help")
    assert proc.returncode == 0
    assert "example:" in proc.stdout and "--mesh-out" in proc.stdout


def test_contract_and_ply_of_one_sphere(tmp_path):
    proc, doc = surface(tmp_path, DATA / "one_atom.xyzr", "--mesh-out", tmp_path / "m")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""                    # not a terminal: no progress, no notes
    assert doc["errors"] == []
    (rec,) = doc["molecules"]
    for key, kind in CONTRACT.items():
        assert isinstance(rec[key], kind), (key, rec[key])
    assert rec["name"] == "one_atom" and rec["index"] == 0 and rec["n_atoms"] == 1
    assert rec["source"] == str(DATA / "one_atom.xyzr")
    assert rec["closed_manifold"] is True and rec["components"] == 1 and rec["cavities"] == 0
    assert rec["area"] == pytest.approx(SPHERE_AREA, rel=5e-3)
    assert rec["volume"] == pytest.approx(SPHERE_VOLUME, rel=5e-3)
    stats = rec["min_angle_deg"]
    assert set(stats) == {"min", "p01", "p05", "median"}
    assert 0 < stats["min"] <= stats["p01"] <= stats["p05"] <= stats["median"] <= 60
    assert 0 <= rec["max_abs_distance"] <= 0.01
    # the PLY: its counts, its area and outward normals
    assert rec["mesh_file"] == str(tmp_path / "m" / "one_atom.ply")
    header, v, faces = read_ply(rec["mesh_file"])
    assert f"element vertex {rec['n_vertices']}" in header
    assert f"element face {rec['n_triangles']}" in header
    xyz = np.column_stack([v["x"], v["y"], v["z"]])
    normals = np.column_stack([v["nx"], v["ny"], v["nz"]])
    assert faces.min() == 0 and faces.max() == len(xyz) - 1
    assert mesh_area(xyz, faces) == pytest.approx(rec["area"], rel=1e-5)
    assert np.all(np.einsum("ij,ij->i", normals, xyz) > 0)      # outward on a sphere
    assert np.allclose(np.linalg.norm(xyz, axis=1), 1.7, atol=0.01)


def test_failed_record_in_the_middle_one_line_and_the_rest_written(tmp_path):
    sdf = DATA / "middle_record_bad_valence.sdf"
    proc, doc = surface(tmp_path, sdf, "--mesh-out", tmp_path / "m")
    assert proc.returncode == 1
    assert stderr_lines(proc) == [
        f"surfalign: {sdf} record 2 (pentavalent_nitrogen): RDKit cannot sanitise it: "
        "Explicit valence for atom # 1 N, 5, is greater than permitted"]
    assert [(m["name"], m["index"]) for m in doc["molecules"]] == [("ethanol", 0),
                                                                   ("phenol", 2)]
    (error,) = doc["errors"]
    assert error["source"] == str(sdf) and error["index"] == 1 and "valence" in error["message"]
    for m in doc["molecules"]:
        assert m["closed_manifold"] and os.path.exists(m["mesh_file"])


@pytest.mark.parametrize("fixture, fragment", BAD_INPUTS)
def test_bad_input_one_line_and_good_file_of_the_same_run_written(tmp_path, fixture,
                                                                 fragment):
    bad, good = DATA / fixture, DATA / "one_atom.xyzr"
    proc, doc = surface(tmp_path, bad, good, "--mesh-out", tmp_path / "m")
    assert proc.returncode == 1, proc.stderr
    (line,) = stderr_lines(proc)
    assert line.startswith(f"surfalign: {bad}") and fragment in line, line
    assert "Traceback" not in proc.stderr
    (error,) = doc["errors"]
    assert error["source"] == str(bad) and error["message"] in line
    (rec,) = doc["molecules"]
    assert rec["name"] == "one_atom" and os.path.exists(rec["mesh_file"])


def test_no_readable_input_is_exit_2_and_nothing_written(tmp_path):
    proc, doc = surface(tmp_path, DATA / "empty.sdf", DATA / "flat_2d.sdf", "--mesh-out",
                        tmp_path / "m")
    assert proc.returncode == 2 and doc is None
    lines = stderr_lines(proc)
    assert len(lines) == 3 and "empty file" in lines[0] and "2D coordinates" in lines[1]
    assert lines[2] == "surfalign surface: no readable input (2 errors above): nothing written"
    assert os.listdir(tmp_path / "m") == []


def test_embed_option_builds_the_2d_record(tmp_path):
    proc, doc = surface(tmp_path, DATA / "flat_2d.sdf", "--embed", "--quiet")
    assert proc.returncode == 0 and proc.stderr == ""
    (rec,) = doc["molecules"]
    assert rec["embedded"] is True and rec["n_atoms"] == 21 and rec["closed_manifold"]


def test_hydrogens_added_said_once_per_file_and_no_add_hs(tmp_path):
    sdf = DATA / "ethanol_no_hydrogens.sdf"
    proc, doc = surface(tmp_path, sdf)
    assert proc.returncode == 0
    (line,) = stderr_lines(proc)
    assert line.startswith(f"surfalign: {sdf}: hydrogens added") and "--no-add-hs" in line
    assert doc["molecules"][0]["n_atoms"] == 9
    proc, doc = surface(tmp_path, sdf, "--no-add-hs")
    assert proc.returncode == 0 and proc.stderr == ""
    assert doc["molecules"][0]["n_atoms"] == 3


@pytest.mark.parametrize("args, fragment", [
    (["--probe", "0"], "must be a number > 0, got 0"),
    (["--probe", "-1.4"], "must be a number > 0, got -1.4"),
    (["--density", "0"], "must be a number > 0, got 0"),
    (["--density", "nan"], "must be a number > 0, got nan"),
    (["--probe", "water"], "expected a number, got 'water'"),
])
def test_parameters_out_of_range_are_usage_errors(tmp_path, args, fragment):
    proc, doc = surface(tmp_path, DATA / "one_atom.xyzr", *args)
    assert proc.returncode == 2 and doc is None
    (line,) = stderr_lines(proc)
    assert line.startswith(f"surfalign surface: error: argument {args[0]}")
    assert fragment in line


def test_surface_without_json_was_refused(tmp_path):
    """`surfalign surface x.sdf` stopped with "the following arguments are required:
    --json" where a user wanted the table: it prints it and writes nothing."""
    proc = run_surfalign("surface", DATA / "one_atom.xyzr", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert "one_atom" in proc.stdout and "record" not in proc.stdout
    assert os.listdir(tmp_path) == []


def test_unwritable_output_reported_before_any_work(tmp_path):
    proc = run_surfalign("surface", DATA / "one_atom.xyzr", "--json",
                         tmp_path / "no_such_dir" / "out.json")
    assert proc.returncode == 2
    (line,) = stderr_lines(proc)
    assert "cannot write" in line and "does not exist" in line
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    proc, doc = surface(tmp_path, DATA / "one_atom.xyzr", "--mesh-out", blocker)
    assert proc.returncode == 2 and doc is None
    assert "it is a file, not a directory" in proc.stderr


def test_mesh_names_unique_and_earlier_files_never_replaced(tmp_path):
    meshes = tmp_path / "m"
    meshes.mkdir()
    (meshes / "ethanol_2.ply").write_text("an earlier result")
    proc, doc = surface(tmp_path, DATA / "two_records_same_name.sdf", "--mesh-out", meshes)
    assert proc.returncode == 2 and doc is None          # refused before any work
    (line,) = stderr_lines(proc)
    assert f"cannot write {meshes / 'ethanol_2.ply'}: it exists" in line and "--overwrite" in line
    assert os.listdir(meshes) == ["ethanol_2.ply"]
    assert (meshes / "ethanol_2.ply").read_text() == "an earlier result"
    proc, doc = surface(tmp_path, DATA / "two_records_same_name.sdf", "--mesh-out", meshes,
                        "--overwrite")
    assert [m["mesh_file"] for m in doc["molecules"]] == [str(meshes / "ethanol.ply"),
                                                          str(meshes / "ethanol_2.ply")]
    read_ply(meshes / "ethanol.ply")


def test_json_to_stdout_and_options_reach_the_engine(tmp_path):
    proc = run_surfalign("surface", DATA / "one_atom.xyzr", "--density", "5", "--probe",
                         "1.0", "--json", "-")
    assert proc.returncode == 0, proc.stderr
    doc = strict_json(proc.stdout)
    assert doc["parameters"] == {"probe_radius": 1.0, "vertex_density": 5.0,
                                 "surface_hydrogens": True}
    (rec,) = doc["molecules"]
    assert rec["mesh_file"] is None
    # about 5 vertices per Å² instead of 20
    assert 2.5 < rec["n_vertices"] / rec["area"] < 10


def test_python_dash_m_runs_the_same_command():
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, "-m", "surfalign", "--version"],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.startswith("surfalign ")


def test_grid_handle_3FRJ_A49_reduced_to_11_atoms(tmp_path):
    """11 atoms of the CCDC ligand 3FRJ_A49 (4 C, 1 F, 6 H, with their Bondi radii): the
    fewest of its atoms on which the mesher before 2292c01 still made a handle that the
    SES does not have (Euler characteristic 0; MSMS and a finer grid: genus 0). Found
    by removing atoms while that mesher kept the handle and this one did not."""
    proc, doc = surface(tmp_path, DATA / "handle_3FRJ_A49_11_atoms.xyzr", "--mesh-out",
                        tmp_path / "m")
    assert proc.returncode == 0, proc.stderr
    (rec,) = doc["molecules"]
    assert rec["closed_manifold"] and rec["components"] == 1
    assert rec["max_abs_distance"] <= 0.01
    _, vertices, faces = read_ply(rec["mesh_file"])
    edges = {tuple(sorted(e)) for f in faces for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
    assert len(vertices["x"]) - len(edges) + len(faces) == 2          # genus 0


def test_vertex_off_the_surface_7QF4_RBF_reduced_to_20_atoms(tmp_path):
    """20 atoms of 7QF4_RBF (12 heavy, 8 H): the fewest on which the mesher before
    97742b7 (built from git archive) still left a vertex 0.014 Å off the exact SES next
    to a crease (the whole ligand: 0.022 Å), found by removing atoms while it did and
    this mesher kept every vertex within 0.01 Å."""
    proc, doc = surface(tmp_path, DATA / "vertex_off_7QF4_RBF_20_atoms.xyzr")
    assert proc.returncode == 0, proc.stderr
    (rec,) = doc["molecules"]
    assert rec["n_atoms"] == 20 and rec["closed_manifold"]
    assert rec["max_abs_distance"] <= 0.01


def test_crease_split_runaway_2BM2_PM2_reduced_to_25_atoms(tmp_path):
    """25 atoms of 2BM2_PM2 (12 heavy, 13 H): the fewest on which the mesher before
    dc84e19 (built from git archive) still split an edge across a concave crease
    without end and ran out of a 1.5 GB address space, found by removing atoms while it
    did and this mesher gave a closed mesh. Run under a 3 GB limit so that a regression
    fails this test instead of the machine."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
    out = tmp_path / "out.json"
    proc = subprocess.run([*surfalign_command(), "surface",
                           str(DATA / "crease_runaway_2BM2_PM2_25_atoms.xyzr"), "--json",
                           str(out)], capture_output=True, text=True, timeout=300,
                          preexec_fn=limit)
    assert proc.returncode == 0, proc.stderr
    (rec,) = strict_json(out.read_text())["molecules"]
    assert rec["n_atoms"] == 25 and rec["closed_manifold"]
    assert rec["max_abs_distance"] <= 0.01


# CCDC ligands (../shared/data/ccdc_protein_ligand_complexes_2025_ligands) on which the
# mesh once failed: the first six split an edge across a concave crease without end and
# ran out of memory (1LRU_BB2 past 20 GB); 7QF4_RBF kept a vertex 0.022 A off the surface;
# 3FRJ_A49 came out with a handle (genus 1) that its SES does not have (MSMS: genus 0).
CREASE_LIGANDS = ["1LRU_BB2", "2BM2_PM2", "2ICA_2IC", "3FRJ_A49", "7QHG_T3B", "7ROU_66I",
                  "7QF4_RBF"]


def test_crease_split_runaway_and_vertex_off_surface(tmp_path):
    """Run under a 3 GB address-space limit (1.5 GB is plenty for ritonavir) so that a
    regression fails this test instead of the machine."""
    folder = shared_path("ccdc_protein_ligand_complexes_2025_ligands", "ligands")
    files = [next(folder.glob(f"*{name}*")) for name in CREASE_LIGANDS]

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
    out = tmp_path / "out.json"
    proc = subprocess.run([*surfalign_command(), "surface", *map(str, files), "--json", str(out),
                           "--mesh-out", str(tmp_path / "meshes")],
                          capture_output=True, text=True, timeout=900, preexec_fn=limit)
    doc = strict_json(out.read_text())
    assert proc.returncode == 0, proc.stderr
    assert len(doc["molecules"]) == len(CREASE_LIGANDS)
    for rec in doc["molecules"]:
        assert rec["closed_manifold"], rec["name"]
        assert rec["max_abs_distance"] <= 0.01, rec["name"]
        _, vertices, faces = read_ply(rec["mesh_file"])
        edges = {tuple(sorted(e)) for f in faces for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
        assert len(vertices["x"]) - len(edges) + len(faces) == 2, rec["name"]  # genus 0


def test_protein_sized_record_refused_above_max_atoms_and_taken_below(tmp_path):
    big = tmp_path / "lump.xyzr"
    protein_sized_xyzr(big, n=1200)
    proc, doc = surface(tmp_path, big, DATA / "one_atom.xyzr")
    assert proc.returncode == 1
    (line,) = stderr_lines(proc)
    assert "record 1 (lump): 1200 atoms (hydrogens included), more than --max-atoms 1000" \
        in line
    assert [m["name"] for m in doc["molecules"]] == ["one_atom"]
    proc, doc = surface(tmp_path, DATA / "one_atom.xyzr", "--max-atoms", "1")
    assert proc.returncode == 0 and doc["molecules"][0]["n_atoms"] == 1


def test_a_bug_in_one_record_is_one_line_and_its_traceback_only_with_debug(
        tmp_path, monkeypatch, capsys):
    # in-process, with the surface stage made to fail the way a bug would (not a
    # ValueError/RuntimeError of bad input)
    import surfalign.cli.surface as surface_cli
    from surfalign.cli import main

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")
    monkeypatch.setattr(surface_cli, "ses_surface", broken)
    args = ["surface", str(DATA / "one_atom.xyzr"), "--json", str(tmp_path / "s.json")]
    assert main(args) == 1                      # the record failed, the run did not
    (line,) = [l for l in capsys.readouterr().err.splitlines() if l.strip()]
    assert "internal error: ZeroDivisionError: a bug" in line and "--debug" in line
    with pytest.raises(ZeroDivisionError):
        main(args + ["--debug", "--overwrite"])
