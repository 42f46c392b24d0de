"""The points stage (Baum & Hege 2006, §2.1) from Python: `surfalign points` as a
subprocess (JSON contract, CSV, PNG, exit codes, a bad record among good ones), the
`SurfacePoints` API (exactly N points, on the exact SES, even spacing, pose invariance,
the same output twice), and the engine's METIS partition against pymetis, the
independent reference, with the dual graph built here."""

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from conftest import (DATA, png_size, random_rigid_motion, run_surfalign, shared_path,
                      strict_json)
import surfalign
from surfalign import (Molecule, SurfacePoints, farthest_point_sample, read_molecule,
                       read_molecules, ses_signed_distance, ses_surface, uniform_points)

CONTRACT = {
    "name": str, "source": str, "index": int, "area": float, "n_points": int,
    "iterations": int, "converged": bool, "nn_distance_mean": float,
    "nn_distance_cv": float, "points": list, "normals": list, "atom_index": list,
    "seconds": float, "nn_distance_cv_initial": float, "step_seconds": dict,
}
CSV_HEADER = ["x", "y", "z", "nx", "ny", "nz", "cell_area", "atom_index", "atom_element"]
TIMES = ("seconds", "surface_seconds", "step_seconds")
# lidocaine: drug-sized, flexible, aromatic and aliphatic surface, embedded by ETKDG
LIDOCAINE = "CCN(CC)CC(=O)Nc1c(C)cccc1C lidocaine"


def rho(spacing):
    return 2.0 / (math.sqrt(3.0) * spacing ** 2)


def points_cli(tmp_path, *args, json_name="points.json"):
    out = tmp_path / json_name
    proc = run_surfalign("points", *args, "--json", out)
    doc = strict_json(out.read_text()) if out.exists() else None
    return proc, doc


def stderr_lines(proc):
    return [line for line in proc.stderr.splitlines() if line.strip()]


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def without_times(doc):
    doc = json.loads(json.dumps(doc))
    for m in doc["molecules"]:
        for key in TIMES:
            m.pop(key)
    return doc


@pytest.fixture(scope="module")
def lidocaine(tmp_path_factory):
    smi = tmp_path_factory.mktemp("smiles") / "lidocaine.smi"
    smi.write_text(LIDOCAINE + "\n")
    (mol,) = read_molecules(smi)
    assert isinstance(mol, Molecule) and mol.embedded
    return mol


@pytest.fixture(scope="module")
def lidocaine_surface(lidocaine):
    return ses_surface(lidocaine)


# ---- the command line ---------------------------------------------------------------

def test_help_shows_an_example():
    proc = run_surfalign("points", "--help")
    assert proc.returncode == 0
    assert "example:" in proc.stdout and "--points-out" in proc.stdout
    assert "points" in run_surfalign("--help").stdout


def test_contract_csv_and_png(tmp_path):
    mol2 = DATA / "two_records.mol2"
    proc, doc = points_cli(tmp_path, mol2, DATA / "one_atom.xyzr", "--points-out",
                           tmp_path / "csv", "--png", tmp_path / "png")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""                      # not a terminal: no progress, no notes
    assert doc["errors"] == []
    assert doc["parameters"]["spacing"] == 2.0
    assert doc["parameters"]["point_density"] == pytest.approx(rho(2.0))
    molecules = {m.name: m for p in (mol2, DATA / "one_atom.xyzr") for m in read_molecules(p)}
    assert [m["name"] for m in doc["molecules"]] == list(molecules)
    for rec in doc["molecules"]:
        for key, kind in CONTRACT.items():
            assert isinstance(rec[key], kind), (key, rec[key])
        mol = molecules[rec["name"]]
        n = rec["n_points"]
        assert n == round(rec["area"] * rho(2.0)) > 0
        assert len(rec["points"]) == len(rec["normals"]) == len(rec["atom_index"]) == n
        assert all(0 <= i < mol.n_atoms for i in rec["atom_index"])
        assert np.allclose(np.linalg.norm(rec["normals"], axis=1), 1.0, atol=1e-6)
        # the default farthest-point start is already about as even as the relaxed
        # points (on phenol's 34 points 0.070 before, 0.073 after; the relaxation
        # evens the cells' areas): evenness over sets is bench_points.py's to show
        assert rec["converged"] and 0 < rec["nn_distance_cv"] < 0.1
        assert set(rec["step_seconds"]) == {"setup", "partition", "projection", "relaxation"}
        # the CSV: the same points, normals and atoms, and the atoms' elements
        assert rec["points_file"] == str(tmp_path / "csv" / f"{rec['name']}.csv")
        header, rows = read_csv(rec["points_file"])
        assert header == CSV_HEADER and len(rows) == n
        table = np.array([[float(v) for v in r[:8]] for r in rows])
        assert np.allclose(table[:, :3], rec["points"], atol=2e-6)
        assert np.allclose(table[:, 3:6], rec["normals"], atol=2e-6)
        assert table[:, 7].astype(int).tolist() == rec["atom_index"]
        assert [r[8] for r in rows] == [mol.elements[i] for i in rec["atom_index"]]
        assert table[:, 6].sum() == pytest.approx(rec["area"], rel=1e-6)
        # the PNG: a real PNG of slide size, not blank
        assert rec["png_file"] == str(tmp_path / "png" / f"{rec['name']}.png")
        width, height = png_size(rec["png_file"])
        assert width == 1600 and 600 <= height <= 1200
        assert os.path.getsize(rec["png_file"]) > 50_000


def test_point_density_and_max_iterations(tmp_path):
    proc, doc = points_cli(tmp_path, DATA / "one_atom.xyzr", "--point-density", "0.5",
                           "--max-iterations", "0")
    assert proc.returncode == 0, proc.stderr
    (rec,) = doc["molecules"]
    assert rec["n_points"] == round(rec["area"] * 0.5) == 18
    assert rec["iterations"] == 0 and rec["nn_distance_cv"] == rec["nn_distance_cv_initial"]
    assert doc["parameters"]["point_density"] == 0.5 and doc["parameters"]["spacing"] is None


def test_bad_record_reported_on_one_line_and_the_rest_written(tmp_path):
    sdf = DATA / "middle_record_bad_valence.sdf"
    proc, doc = points_cli(tmp_path, sdf, "--points-out", tmp_path / "csv")
    assert proc.returncode == 1
    (line,) = stderr_lines(proc)
    assert line.startswith(f"surfalign: {sdf} record 2 (pentavalent_nitrogen): ")
    assert "Traceback" not in proc.stderr
    (error,) = doc["errors"]
    assert error["source"] == str(sdf) and error["index"] == 1 and error["message"] in line
    assert [(m["name"], m["index"]) for m in doc["molecules"]] == [("ethanol", 0),
                                                                   ("phenol", 2)]
    assert sorted(os.listdir(tmp_path / "csv")) == ["ethanol.csv", "phenol.csv"]


def test_a_surface_too_small_for_one_point_is_a_record_error(tmp_path):
    # 36 Å² at 0.01 points per Å² rounds to no point at all
    proc, doc = points_cli(tmp_path, DATA / "one_atom.xyzr", DATA / "two_records.mol2",
                           "--point-density", "0.01")
    assert proc.returncode == 1
    (error,) = doc["errors"]
    assert error["name"] == "one_atom"
    (line,) = stderr_lines(proc)
    assert line.startswith(f"surfalign: {DATA / 'one_atom.xyzr'} record 1 (one_atom): ")
    assert [m["name"] for m in doc["molecules"]] == ["ethanol", "phenol"]


@pytest.mark.parametrize("args", [
    ("--spacing", "2", "--point-density", "0.3"),
    ("--spacing", "0"),
    ("--spacing", "nan"),
    ("--max-iterations", "-1"),
])
def test_usage_errors_exit_2(tmp_path, args):
    proc, doc = points_cli(tmp_path, DATA / "one_atom.xyzr", *args)
    assert proc.returncode == 2 and doc is None
    (line,) = stderr_lines(proc)
    assert "error:" in line


def test_no_readable_input_and_unwritable_output_exit_2(tmp_path):
    proc, doc = points_cli(tmp_path, DATA / "empty.sdf")
    assert proc.returncode == 2 and doc is None               # nothing written
    assert stderr_lines(proc)[-1] == ("surfalign points: no readable input (1 error "
                                      "above): nothing written")
    proc = run_surfalign("points", DATA / "one_atom.xyzr", "--json",
                         tmp_path / "missing" / "points.json")
    assert proc.returncode == 2 and "does not exist" in proc.stderr
    (tmp_path / "a_file").write_text("")
    proc, doc = points_cli(tmp_path, DATA / "one_atom.xyzr", "--png", tmp_path / "a_file",
                           json_name="second.json")
    assert proc.returncode == 2 and doc is None and "not a directory" in proc.stderr


def test_same_input_twice_same_output_and_no_file_replaced(tmp_path):
    args = (DATA / "two_records_same_name.sdf", "--points-out", tmp_path / "csv", "--png",
            tmp_path / "png")
    proc, first = points_cli(tmp_path, *args, json_name="first.json")
    assert proc.returncode == 0, proc.stderr
    names = [m["name"] for m in first["molecules"]]
    assert len(names) == 2 and names[0] == names[1]        # two records, one name
    files = [Path(m["points_file"]).name for m in first["molecules"]]
    assert files[0] != files[1]
    before = {p: p.read_bytes() for d in ("csv", "png") for p in (tmp_path / d).iterdir()}
    proc, second = points_cli(tmp_path, *args, json_name="second.json")
    assert proc.returncode == 2 and second is None          # the files exist: refused
    assert "it exists (and 1 more); give a new name or --overwrite" in proc.stderr
    proc, second = points_cli(tmp_path, *args, "--overwrite", json_name="second.json")
    assert proc.returncode == 0, proc.stderr
    # the same numbers and the same files, byte for byte
    assert without_times(first)["molecules"][0]["points"] == \
        without_times(second)["molecules"][0]["points"]
    for a, b in zip(first["molecules"], second["molecules"]):
        for key in set(a) - set(TIMES):
            assert a[key] == b[key], key
    for p, data in before.items():
        assert p.read_bytes() == data
    assert len(os.listdir(tmp_path / "csv")) == len(os.listdir(tmp_path / "png")) == 2


def _engine_executable():
    here = Path(sys.executable).parent / "surfalign-engine"
    return str(here) if here.exists() else shutil.which("surfalign-engine")


def test_surfalign_engine_points_gives_the_same_record(tmp_path):
    engine = _engine_executable()
    if engine is None:
        pytest.skip("surfalign-engine is not installed (make install puts it in .venv/bin)")
    pqr = DATA / "water_charges_radii.pqr"
    out = tmp_path / "engine.json"
    proc = subprocess.run([engine, "points", str(pqr), "--json", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    native = strict_json(out.read_text())["molecules"][0]
    _, doc = points_cli(tmp_path, pqr)
    python = doc["molecules"][0]
    for key in CONTRACT:
        if key == "step_seconds":
            continue
        assert key in native, key
        if key in ("points", "normals"):
            assert np.allclose(native[key], python[key], atol=1e-9), key
        elif key not in ("seconds", "source"):
            assert native[key] == pytest.approx(python[key], abs=1e-9), key


# ---- the Python API -----------------------------------------------------------------

def test_surface_points_are_cached_and_complete(lidocaine, lidocaine_surface):
    s = lidocaine_surface
    p = s.points(spacing=2.0)
    assert isinstance(p, SurfacePoints) and s.points(2.0) is p
    assert s.points(2.0, max_iterations=0) is not p
    n, nf = p.n_points, s.n_triangles
    assert n == round(s.area * rho(2.0))
    assert p.positions.shape == p.normals.shape == (n, 3)
    assert p.cell_area.shape == p.triangle.shape == p.nearest_atom.shape == (n,)
    assert p.patch.shape == p.cell.shape == (nf,)
    assert sorted(set(p.patch.tolist())) == list(range(n))
    assert p.cell.min() >= 0 and sorted(set(p.cell.tolist())) == list(range(n))
    assert p.cell_area.sum() == pytest.approx(s.area, rel=1e-9)
    assert 0 <= p.triangle.min() and p.triangle.max() < nf
    assert 0 <= p.nearest_atom.min() and p.nearest_atom.max() < lidocaine.n_atoms
    # each point lies on the exact SES, next to its triangle's plane (chord deviation)
    tri = s.vertices[s.faces[p.triangle]]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    assert np.abs(np.einsum("ij,ij->i", p.positions - tri[:, 0], normal)).max() < 0.1
    assert np.abs(ses_signed_distance(s.atom_xyz, np.ascontiguousarray(p.positions),
                                      s.atom_radii)).max() < 1e-9
    assert np.einsum("ij,ij->i", p.normals, normal).min() > 0.5


@pytest.mark.parametrize("spacing", [3.0, 2.0, 1.5, 1.0])
def test_exactly_n_points(lidocaine_surface, spacing):
    p = uniform_points(lidocaine_surface, spacing)
    assert p.n_points == round(lidocaine_surface.area * rho(spacing))
    assert len(np.unique(p.positions.round(9), axis=0)) == p.n_points


def test_points_on_the_exact_ses_even_and_better_than_farthest_point(lidocaine,
                                                                     lidocaine_surface):
    p = lidocaine_surface.points(2.0)
    assert np.abs(ses_signed_distance(lidocaine, p.positions)).max() <= 0.05
    assert p.converged and p.nn_distance_cv <= 0.07
    assert p.nn_distance_cv < p.nn_distance_cv_initial
    fps = farthest_point_sample(lidocaine_surface, p.n_points)
    assert p.nn_distance_cv < fps["nn_distance_cv"]
    # the initial points (the patches' barycentres, projected) are on the SES too
    initial = lidocaine_surface.points(2.0, max_iterations=0)
    assert initial.iterations == 0
    assert np.abs(ses_signed_distance(lidocaine, initial.positions)).max() <= 0.05
    assert initial.nn_distance_cv == pytest.approx(p.nn_distance_cv_initial)


@pytest.mark.parametrize("drug", ["imatinib", "tipranavir"])
def test_drugs_even_on_the_exact_ses(drug):
    mol = read_molecule(shared_path("ses_reference", "molecules", f"{drug}.sdf"))
    s = ses_surface(mol)
    p = s.points(2.0)
    assert p.n_points == round(s.area * rho(2.0))
    assert p.nn_distance_cv <= 0.07
    assert p.nn_distance_cv < farthest_point_sample(s, p.n_points)["nn_distance_cv"]
    assert np.abs(ses_signed_distance(mol, p.positions)).max() <= 0.05


def test_one_relaxation_step_on_a_sphere_evens_the_cells():
    s = ses_surface(np.zeros((1, 3)), [3.0])          # SES of one atom: r = 3 Å
    start = s.points(1.0, max_iterations=0)
    one = s.points(1.0, max_iterations=1)
    done = s.points(1.0)
    assert start.n_points == one.n_points == done.n_points == round(s.area * rho(1.0))
    for p in (start, one, done):          # projection and relaxation stay on the sphere
        assert np.allclose(np.linalg.norm(p.positions, axis=1), 3.0, atol=0.01)
        assert np.allclose(p.normals, p.positions / 3.0, atol=0.02)
    assert one.iterations == 1
    assert one.nn_distance_cv < start.nn_distance_cv
    # converged: equal cells of area A / N on a sphere, spacing as hexagonal packing says
    assert done.converged and done.iterations < 50
    assert done.nn_distance_cv <= 0.07
    assert np.std(done.cell_area) / np.mean(done.cell_area) < 0.1
    # the nearest of a point's ~6 neighbours: below the packing's d, as in any real tiling
    assert 0.8 < done.nn_distance_mean < 1.0


def matched_deviation(a, b):
    """Mean distance from each point of a to the nearest point of b."""
    d = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2))
    return float(d.min(axis=1).mean())


def test_pose_invariance(lidocaine, lidocaine_surface):
    moved, q, shift = _rigidly_moved(lidocaine, seed=7)
    a = lidocaine_surface.points(2.0)
    b = ses_surface(moved).points(2.0)
    assert a.n_points == b.n_points
    back = (b.positions - shift) @ q
    assert matched_deviation(back, a.positions) <= 0.1
    assert matched_deviation(a.positions, back) <= 0.1


def _rigidly_moved(mol, seed=11):
    q, shift = random_rigid_motion(np.random.default_rng(seed))
    moved = Molecule(name=mol.name, source=mol.source, index=0,
                     xyz=np.ascontiguousarray(mol.xyz @ q.T + shift), radii=mol.radii,
                     elements=mol.elements)
    return moved, q, shift


def test_pose_invariance_ccdc_1UNL_RRC_remesh_ties():
    # The mesh of this ligand differs by a few triangles between poses (15118-15126),
    # and METIS then cuts a different partition: the points are as even but not the
    # same (0.7 Å mean deviation). Exactly invariant with the mesher before dc84e19 and
    # 97742b7 (remeshing next to creases and cusps).
    mol = read_molecule(shared_path("ccdc_protein_ligand_complexes_2025_ligands", "ligands",
                                    "1UNL_RRC_ligand.mol2"))
    moved, q, shift = _rigidly_moved(mol)
    a, b = ses_surface(mol).points(2.0), ses_surface(moved).points(2.0)
    assert a.n_points == b.n_points
    deviation = matched_deviation((b.positions - shift) @ q, a.positions)
    assert deviation <= 0.1


def test_points_on_the_ses_ccdc_3FRJ_A49_long_edges_at_a_crease():
    # With the mesher of 97742b7 its vertices were on the SES (<= 0.008 Å) but a 0.5 Å
    # triangle spanned a crease and a point inside it was 0.17 Å off the exact surface.
    mol = read_molecule(shared_path("ccdc_protein_ligand_complexes_2025_ligands", "ligands",
                                    "3FRJ_A49_ligand.mol2"))
    p = ses_surface(mol).points(2.0)
    worst = float(np.abs(ses_signed_distance(mol, p.positions)).max())
    assert worst <= 0.05


def test_points_on_the_ses_3FRJ_A49_crease_reduced_to_13_atoms():
    # 13 atoms of 3FRJ_A49 (5 C, 1 O, 7 H, Bondi radii): the fewest on which the mesher
    # of 97742b7 (built from git archive) still put a point 0.11 Å off the exact SES (a
    # long triangle across a crease; the whole ligand: 0.17 Å), found by removing atoms
    # while it did and this mesher did not.
    mol = read_molecule(DATA / "crease_points_3FRJ_A49_13_atoms.xyzr")
    assert mol.n_atoms == 13
    p = ses_surface(mol).points(2.0)
    assert float(np.abs(ses_signed_distance(mol, p.positions)).max()) <= 0.05


def test_same_input_twice_identical_points(lidocaine):
    a = ses_surface(lidocaine).points(2.0)
    b = ses_surface(lidocaine).points(2.0)
    for field in ("positions", "normals", "cell_area", "triangle", "nearest_atom", "patch",
                  "cell"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


def test_bad_options_are_value_errors(lidocaine_surface):
    with pytest.raises(ValueError):
        uniform_points(lidocaine_surface, 2.0, init="random")
    with pytest.raises(ValueError):
        uniform_points(lidocaine_surface, point_density=1e-6)     # no point at all
    assert surfalign.uniform_points is uniform_points



def test_bug_points_at_spacing_0_raised_zero_division_error(lidocaine_surface):
    # the spacing's hexagonal density was computed before the engine's range check
    with pytest.raises(ValueError, match="spacing"):
        lidocaine_surface.points(spacing=0)
    with pytest.raises(ValueError, match="spacing"):
        uniform_points(lidocaine_surface, 0.0)

# ---- the partition against pymetis --------------------------------------------------

def dual_graph(faces):
    """Per face the faces sharing an edge with it (built here, not by the package)."""
    owner = {}
    neighbours = [[] for _ in range(len(faces))]
    for f, (a, b, c) in enumerate(faces.tolist()):
        for u, v in ((a, b), (b, c), (c, a)):
            key = (min(u, v), max(u, v))
            if key in owner:
                neighbours[f].append(owner[key])
                neighbours[owner[key]].append(f)
            else:
                owner[key] = f
    return neighbours


def pieces_per_part(labels, neighbours):
    """Per part label the number of edge-connected pieces of its faces."""
    seen = np.zeros(len(labels), dtype=bool)
    pieces = {}
    for f0 in range(len(labels)):
        if seen[f0]:
            continue
        label = labels[f0]
        pieces[label] = pieces.get(label, 0) + 1
        seen[f0] = True
        queue = deque([f0])
        while queue:
            f = queue.popleft()
            for g in neighbours[f]:
                if not seen[g] and labels[g] == label:
                    seen[g] = True
                    queue.append(g)
    return pieces


def face_areas(surface):
    a, b, c = (surface.vertices[surface.faces[:, k]] for k in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def test_partition_against_pymetis(lidocaine_surface):
    pymetis = pytest.importorskip("pymetis", reason="pymetis is the reference partition "
                                                    "(pip install pymetis)")
    s = lidocaine_surface
    engine = s.points(2.0, max_iterations=0).patch.astype(np.int64)
    n = int(round(s.area * rho(2.0)))
    reference = np.asarray(pymetis.part_mesh(
        n, s.faces.tolist(), options=pymetis.Options(seed=1),
        gtype=pymetis.GType.DUAL, ncommon=2).element_part, dtype=np.int64)
    assert len(np.unique(engine)) == len(np.unique(reference)) == n
    neighbours = dual_graph(s.faces)
    assert all(len(x) == 3 for x in neighbours)          # closed mesh: 3 neighbours each
    pieces = pieces_per_part(engine, neighbours)
    assert len(pieces) == n and set(pieces.values()) == {1}      # every part connected
    # balance by area, the engine's aim (pymetis balances triangle counts)
    area = face_areas(s)
    engine_area = np.bincount(engine, weights=area, minlength=n)
    reference_area = np.bincount(reference, weights=area, minlength=n)
    engine_balance = engine_area.max() / engine_area.mean()
    reference_balance = reference_area.max() / reference_area.mean()
    assert engine_balance <= 1.2 * reference_balance, (engine_balance, reference_balance)
    assert engine_area.min() / engine_area.mean() >= 0.5
