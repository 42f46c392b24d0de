"""`surfalign demo` on the bundled ligands, and the PNG pictures it draws."""

import os
import subprocess
import sys
import textwrap

import pytest
from rdkit import Chem

from conftest import assert_one_line, png_size, read_ply, run_surfalign, strict_json
from surfalign import read_molecules, ses_surface
from surfalign.cli.demo import example_path
from surfalign.pictures import write_surface_png


def test_bundled_ligands_share_a_core():
    ligand, core = read_molecules(example_path())
    assert (ligand.name, core.name) == ("gefitinib", "gefitinib_core")
    assert ligand.hydrogens_added == core.hydrogens_added == 0
    assert ligand.xyz[:, 2].std() > 0.5 and core.xyz[:, 2].std() > 0.5
    assert ligand.mol.HasSubstructMatch(Chem.RemoveHs(core.mol))


def test_demo_writes_meshes_pictures_and_json(tmp_path):
    out = tmp_path / "demo"
    proc = run_surfalign("demo", "--out", out)
    assert proc.returncode == 0, proc.stderr
    doc = strict_json((out / "surface.json").read_text())
    assert [m["name"] for m in doc["molecules"]] == ["gefitinib", "gefitinib_core"]
    assert doc["errors"] == []
    for m in doc["molecules"]:
        assert m["closed_manifold"]
        assert m["mesh_file"] == str(out / f"{m['name']}.ply")
        header, _, faces = read_ply(m["mesh_file"])
        assert len(faces) == m["n_triangles"]
        assert png_size(out / f"{m['name']}.png") == (1200, 900)
        assert m["name"] in proc.stdout
    assert str(out / "surface.json") in proc.stdout
    # a second run is refused before any work; with --overwrite (as `make demo` runs it)
    # it replaces the first one's files rather than piling up copies
    before = (out / "surface.json").read_bytes()
    proc = run_surfalign("demo", "--out", out, "--quiet")
    assert proc.returncode == 2 and "surface.json: it exists (and 9 more)" in proc.stderr
    assert (out / "surface.json").read_bytes() == before
    proc = run_surfalign("demo", "--out", out, "--quiet", "--overwrite")
    assert proc.returncode == 0
    assert sorted(os.listdir(out)) == ["aligned_core.sdf", "alignment.html", "alignment.png",
                                      "gefitinib.ply", "gefitinib.png", "gefitinib_core.ply",
                                      "gefitinib_core.png", "screen_hits.sdf",
                                      "screen_scores.csv", "surface.json"]


def test_demo_aligns_the_core_back_onto_its_place(tmp_path):
    out = tmp_path / "demo"
    proc = run_surfalign("demo", "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    line = next(l for l in proc.stdout.splitlines() if l.startswith("gefitinib_core -> "))
    tversky, score, rmsd, matched, to_true_place, seconds = map(float, line.split()[3:])
    assert 0 < score <= 1 and matched >= 3 and to_true_place < 1.0
    assert 0 < tversky <= 1
    (mol,) = [m for m in Chem.SDMolSupplier(str(out / "aligned_core.sdf"), removeHs=False)]
    assert float(mol.GetProp("surfalign_score")) == pytest.approx(score, abs=1e-3)
    assert float(mol.GetProp("surfalign_tversky")) == pytest.approx(tversky, abs=1e-3)
    assert mol.GetProp("surfalign_reference") == "gefitinib"
    # the page and the picture of the matched regions, their paths said
    for name in ("alignment.html", "alignment.png"):
        assert str(out / name) in proc.stdout
    page = (out / "alignment.html").read_text(encoding="utf-8")
    assert "Plotly.newPlot" in page and "gefitinib_core" in page
    width, height = png_size(out / "alignment.png")
    assert width == 1800 and 400 < height < 900


def test_picture_is_deterministic(tmp_path):
    _, core = read_molecules(example_path())
    s = ses_surface(core, vertex_density=5.0)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    write_surface_png(str(a), s, core)
    write_surface_png(str(b), s, core)
    assert a.read_bytes() == b.read_bytes()
    assert png_size(a) == (1200, 900)
    assert os.path.getsize(a) > 20_000           # a drawn surface, not an empty canvas


def test_demo_screen_ranks_gefitinib_s_class_first(tmp_path):
    """The demo's screen of twelve drugs against gefitinib: its outputs are those of
    `surfalign screen`, and the 4-anilinoquinazolines (EGFR inhibitors of its class)
    lead the ranking (rank 1 and three of the first four: the fourth's margin over the
    fifth is a few hundredths, which another RDKit's conformers may move)."""
    import csv
    out = tmp_path / "demo"
    proc = run_surfalign("demo", "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    with open(out / "screen_scores.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12 and [int(r["rank"]) for r in rows] == list(range(1, 13))
    pattern = Chem.MolFromSmarts("c1ccc2ncnc(Nc3ccccc3)c2c1")
    poses = {m.GetProp("_Name"): m for m in Chem.SDMolSupplier(str(out / "screen_hits.sdf"))}
    assert set(poses) == {r["name"] for r in rows}
    in_class = [poses[r["name"]].HasSubstructMatch(pattern) for r in rows]
    assert sum(in_class) == 4 and in_class[0] and sum(in_class[:4]) >= 3
    line = next(l for l in proc.stdout.splitlines() if l.startswith("4-anilinoquinazolines"))
    ranks = [int(r["rank"]) for r, c in zip(rows, in_class) if c]
    assert line.endswith("at ranks " + ", ".join(map(str, ranks)))


def _demo_with_example(out, which: str, path):
    """`surfalign demo --out OUT --overwrite --quiet` in a subprocess, with the bundled
    example file demo.<which> (EXAMPLES, SCREEN_LIBRARY) replaced by path."""
    script = textwrap.dedent(f"""
        import sys
        from surfalign.cli import demo, main
        bundled = demo.example_path
        demo.example_path = lambda name=demo.EXAMPLES: (
            {str(path)!r} if name == demo.{which} else bundled(name))
        sys.exit(main(["demo", "--out", {str(out)!r}, "--overwrite", "--quiet"]))
        """)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)


def test_demo_said_nothing_of_a_screen_that_failed_and_kept_an_earlier_run_s_hits(tmp_path):
    """The demo's screen printed its errors but exited 0, and with no pose to write it
    named, and left, the HITS.sdf an earlier run had written into DIR (--overwrite)."""
    out = tmp_path / "demo"
    assert run_surfalign("demo", "--out", out, "--quiet").returncode == 0
    assert (out / "screen_hits.sdf").exists()

    def demo_with(library_text):
        smi = tmp_path / "library.smi"
        smi.write_text(library_text)
        return _demo_with_example(out, "SCREEN_LIBRARY", smi)
    proc = demo_with("CCO ethanol\nC1CC broken\n")
    assert proc.returncode == 1, proc.stderr
    assert_one_line(proc.stderr.strip().splitlines()[0], "record 2 (broken)")
    assert (out / "screen_hits.sdf").exists()
    proc = demo_with("C1CC broken\nnot_smiles bad\n")
    assert proc.returncode == 1
    assert not (out / "screen_hits.sdf").exists() and "screen_hits.sdf" not in proc.stdout
    assert (out / "screen_scores.csv").exists()


def test_demo_left_an_earlier_run_s_alignment_files_looking_current_when_a_ligand_failed(
        tmp_path):
    """With a bundled ligand that cannot be read (reachable only by editing the
    package), the demo left the pose, page and picture (and the failed ligand's mesh
    and picture) an earlier run had written into DIR (--overwrite), said nothing of the
    alignment it did not run, and screened against the core when gefitinib failed. Every
    file it names is now this run's or gone, and each step it cannot run says why."""
    out = tmp_path / "demo"
    assert run_surfalign("demo", "--out", out, "--quiet").returncode == 0
    assert (out / "aligned_core.sdf").exists() and (out / "screen_hits.sdf").exists()

    def demo_with(damaged: int):
        blocks = open(example_path()).read().split("$$$$\n")
        lines = blocks[damaged].split("\n")
        lines[4] = "       nan" + lines[4][10:]        # the first atom's x
        blocks[damaged] = "\n".join(lines)
        sdf = tmp_path / "ligands.sdf"
        sdf.write_text("$$$$\n".join(blocks))
        return _demo_with_example(out, "EXAMPLES", sdf)
    proc = demo_with(1)                                 # the core
    assert proc.returncode == 1, proc.stderr
    assert_one_line(proc.stderr, "record 2 (gefitinib_core): NaN or infinite coordinates")
    assert "alignment: not run: the core could not be read (1 error above)" in proc.stdout
    assert sorted(os.listdir(out)) == ["gefitinib.ply", "gefitinib.png", "screen_hits.sdf",
                                      "screen_scores.csv", "surface.json"]
    proc = demo_with(0)                                 # gefitinib, the screen's query
    assert proc.returncode == 1, proc.stderr
    assert_one_line(proc.stderr, "record 1 (gefitinib): NaN or infinite coordinates")
    assert "alignment: not run: gefitinib could not be read" in proc.stdout
    assert "screen: not run: its query, gefitinib, could not be read" in proc.stdout
    assert sorted(os.listdir(out)) == ["gefitinib_core.ply", "gefitinib_core.png",
                                      "surface.json"]


def test_demo_overwrite_with_a_directory_at_an_output_path_was_an_internal_error(tmp_path):
    """`surfalign demo --overwrite` with a directory where it writes alignment.png
    stopped with "internal error: IsADirectoryError" (removing the earlier run's files);
    it is refused before any work, as every other output at a directory is."""
    out = tmp_path / "dd"
    (out / "alignment.png").mkdir(parents=True)
    (out / "surface.json").write_text("{}\n")
    proc = run_surfalign("demo", "--out", out, "--quiet", "--overwrite")
    assert proc.returncode == 2, proc.stderr
    assert_one_line(proc.stderr, f"surfalign demo: cannot write {out / 'alignment.png'}: "
                                 "it is a directory")
    assert sorted(os.listdir(out)) == ["alignment.png", "surface.json"]


def test_readme_demo_output_was_stale(tmp_path):
    """The README showed the demo's output of an earlier version (tversky 0.903, the
    screen's scores a few hundredths off): its block is checked against a run, the
    scores to 0.01 and the matched pairs to 3 (another CPU's vector units may round
    otherwise), the names of the ranks it shows exactly (they lie 0.01 or more apart);
    the seconds are the machine's."""
    import re
    from conftest import REPO
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    block = readme[readme.index("alignment                    tversky"):]
    block = block[:block.index("```")]
    proc = run_surfalign("demo", "--out", tmp_path / "demo", "--quiet")
    assert proc.returncode == 0, proc.stderr

    def rows(text):
        out = {}
        for line in text.splitlines():
            if line.startswith("gefitinib_core -> "):
                out["core"] = [float(x) for x in line.split()[3:8]]
            m = re.match(r"\s+(\d+) (\S+)\s+([0-9.]+)\s+([0-9.]+)", line)
            if m:
                out[int(m.group(1))] = (m.group(2), float(m.group(3)), float(m.group(4)))
        return out
    shown, measured = rows(block), rows(proc.stdout)
    assert "core" in shown and len(shown) >= 7, block
    assert abs(shown["core"][3] - measured["core"][3]) <= 3          # matched pairs
    assert shown["core"][:3] == pytest.approx(measured["core"][:3], abs=0.01)
    assert shown["core"][4] == pytest.approx(measured["core"][4], abs=0.02)
    for rank, (name, similarity, tversky) in ((k, v) for k, v in shown.items()
                                              if k != "core"):
        assert measured[rank][0] == name, (rank, measured[rank], name)
        assert (similarity, tversky) == pytest.approx(measured[rank][1:], abs=0.01), rank
