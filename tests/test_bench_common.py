"""The benchmark scripts' helpers exist once (scripts/bench_common.py), the tests' copy
of the rigid motion agrees with it, and no script keeps a radii table of its own."""

import ast
import importlib.util

import numpy as np
import pytest

from conftest import REPO, random_rigid_motion

SCRIPTS = REPO / "scripts"
SHARED = {"median", "versions", "random_motion", "machine", "roc_auc", "enrichment", "bedroc",
          "auc_difference", "parse_option", "say", "generated_or_left_out"}
# bench_align.py is being extended under issue 11, which folds its copies in.


def _bench_common():
    spec = importlib.util.spec_from_file_location("bench_common", SCRIPTS / "bench_common.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("script", sorted(p.name for p in SCRIPTS.glob("*.py")
                                          if p.name != "bench_common.py"))
def test_benchmark_helpers_written_once_in_bench_common(script):
    tree = ast.parse((SCRIPTS / script).read_text())
    own = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert not own & (SHARED - {"versions"}), own & SHARED
    assigned = {t.id for node in tree.body if isinstance(node, ast.Assign)
                for t in node.targets if isinstance(t, ast.Name)}
    assert not {"REPO", "RADII"} & assigned, assigned   # paths and radii have one home


def test_bench_surface_reads_radii_from_the_package():
    text = (SCRIPTS / "bench_surface.py").read_text()
    assert '"Fe"' not in text                         # a radius radii.py refuses


def test_random_motion_of_scripts_and_tests_agree_and_is_rigid():
    motion = _bench_common().random_motion
    for seed in range(5):
        r, t = motion(np.random.default_rng(seed), 7.0)
        r2, t2 = random_rigid_motion(np.random.default_rng(seed), 7.0)
        assert np.array_equal(r, r2) and np.array_equal(t, t2)
        assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
        assert np.all(np.abs(t) <= 7.0)


def test_parse_option_is_the_scripts_one_and_bench_screen_makes_cli_flags_of_it():
    """bench_align --option, bench_screen --prepare-option and bench_sampling --option
    each parsed NAME=VALUE themselves; one parser now, and bench_screen turns its
    values into `surfalign prepare` flags."""
    import argparse
    import sys
    parse = _bench_common().parse_option
    assert parse("surface-hydrogens=False") == ("surface_hydrogens", False)
    assert parse("refine_starts=6") == ("refine_starts", 6)
    assert parse("spacing=1.5") == ("spacing", 1.5)
    for bad in ("spacing", "spacing=wide"):
        with pytest.raises(argparse.ArgumentTypeError):
            parse(bad)
    sys.path.insert(0, str(SCRIPTS))
    try:
        import bench_screen
    finally:
        sys.path.remove(str(SCRIPTS))
    assert bench_screen.prepare_flags([parse("surface_hydrogens=false"),
                                       parse("spacing=1.5")]) == [
        "--no-surface-hydrogens", "--spacing", "1.5"]


def test_a_molecule_without_conformers_of_its_own_is_left_out_in_one_line(capsys):
    """bench_conformers and bench_screen each wrote the block that leaves out a molecule
    ETKDG builds no conformer for; bench_common.generated_or_left_out is now theirs."""
    import surfalign
    left_out = _bench_common().generated_or_left_out
    atoms = surfalign.Molecule.from_rdkit(surfalign.chem.Chem.MolFromSmiles("CCO"),
                                          "ethanol", embed=True)
    assert len(left_out(atoms, 2)) >= 1 and capsys.readouterr().out == ""
    bondless = next(surfalign.read_molecules(REPO / "tests" / "data" / "engine" /
                                             "three_atoms_concave.pqr"))
    assert left_out(bondless, 2) is None
    (line,) = capsys.readouterr().out.splitlines()
    assert line.startswith("left out: ") and "conformers need bonds" in line


def test_median_leaves_out_failed_runs():
    median = _bench_common().median
    assert median([3.0, None, float("nan"), 1.0, 2.0]) == 2.0
    assert median([None]) is None


def test_docs_cited_in_the_code_are_in_the_repository():
    """Comments once cited a DESIGN.md that is not in the repository; the method is in
    docs/method.md, and every docs/ file cited exists."""
    import re
    assert (REPO / "docs" / "method.md").exists()
    files = [REPO / "README.md", *REPO.glob("bindings/**/*.py"), *REPO.glob("scripts/*.py"),
             *REPO.glob("bindings/*.cpp"), *REPO.glob("engine/**/*.[ch]pp")]
    cited = set()
    for path in files:
        text = path.read_text(encoding="utf-8")
        cited |= set(re.findall(r"docs/[\w./-]+\.(?:md|png)", text))
        assert "DESIGN.md" not in text, path
    assert "docs/method.md" in cited
    for name in cited:
        assert (REPO / name).exists(), name


def test_auc_difference_interval_holds_zero_for_one_score_and_not_for_a_better_one():
    bc = _bench_common()
    rng = np.random.default_rng(3)
    active = np.r_[np.ones(40, bool), np.zeros(400, bool)]
    noisy = rng.normal(size=440) + 0.5 * active
    diff, low, high = bc.auc_difference(noisy, noisy, active, repeats=200)
    assert diff == 0.0 and low == 0.0 and high == 0.0
    perfect = active.astype(float) + 0.01 * rng.normal(size=440)
    diff, low, high = bc.auc_difference(perfect, noisy, active, repeats=200)
    assert diff == pytest.approx(1.0 - bc.roc_auc(noisy, active))
    assert 0.0 < low <= diff <= high


def test_bench_align_option_spacing_reached_prepare_twice():
    """bench_align --option takes preparation options now, and --option spacing=1.5
    went to prepare() beside the script's own spacing=--spacing: a TypeError traceback
    after the data were read. The options the script sets itself are a usage error,
    before any work."""
    import subprocess
    import sys
    for option, advice in (("spacing=1.5", "give --spacing D"),
                           ("keep_surface=true", "always off here")):
        proc = subprocess.run([sys.executable, str(SCRIPTS / "bench_align.py"), "--option",
                               option, "--quick"], capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 2
        assert proc.stderr.strip().splitlines()[-1] == (
            f"bench_align.py: error: --option {option.split('=')[0]}: {advice}, not an "
            "--option")
        assert "Traceback" not in proc.stderr


def test_bench_screen_subset_of_a_library_prepared_otherwise_was_reused(tmp_path):
    """bench_screen's subset libraries (the speed-up's, the memory stage's) were reused
    whenever the file existed: a --work left by a run with other preparation options
    (--prepare-option surface_hydrogens=false) had its subsets screened as parts of a
    library prepared the other way. A subset of another fingerprint is made again."""
    import surfalign
    spec = importlib.util.spec_from_file_location("bench_screen", SCRIPTS / "bench_screen.py")
    bench_screen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench_screen)
    smi = tmp_path / "three.smi"
    smi.write_text("CCO ethanol\nCCN ethylamine\nCCC propane\n")
    everything, heavy = tmp_path / "all.surf", tmp_path / "heavy.surf"
    surfalign.prepare_library([str(smi)], str(everything), threads=1)
    surfalign.prepare_library([str(smi)], str(heavy), threads=1, surface_hydrogens=False)
    subset = tmp_path / "first2.surf"
    for source in (everything, heavy, heavy):
        assert bench_screen.subset_library(source, subset, 2) == subset
        with surfalign.Library(str(subset)) as made, surfalign.Library(str(source)) as lib:
            assert made.fingerprint == lib.fingerprint
            assert len(made) == 2


def test_bench_align_cache_reused_another_seeds_conformer(tmp_path):
    """bench_align --cache named a prepared surface by its case key alone, which is the
    same for every --seed: a run with another seed was given the surface of the first
    run's conformer (in the first run's random pose) and scored it against its own, so
    the conformer figures of seeds 1-3 run after the default seed counted failures that
    were not. The molecule's own mol block now names the file too."""
    import sys
    from rdkit import Chem
    from rdkit.Chem import AllChem
    sys.path.insert(0, str(SCRIPTS))
    try:
        import bench_align
    finally:
        sys.path.remove(str(SCRIPTS))
    mol = Chem.AddHs(Chem.MolFromSmiles("OCCc1ccccc1"))
    first, second = (Chem.Mol(mol) for _ in range(2))
    AllChem.EmbedMolecule(first, randomSeed=1)
    AllChem.EmbedMolecule(second, randomSeed=2)
    tool = bench_align.SurfalignTool({}, 2.0, tmp_path)
    a = tool._prepared("probe/conformers/X", first)
    b = tool._prepared("probe/conformers/X", second)
    again = tool._prepared("probe/conformers/X", first)
    assert len(list(tmp_path.glob("*.pkl"))) == 2
    assert not np.allclose(a.descriptor().atom_xyz, b.descriptor().atom_xyz)
    assert np.array_equal(a.descriptor().atom_xyz, again.descriptor().atom_xyz)


def test_bench_align_gave_surfalign_a_reference_open3dalign_had_mmff_sanitized():
    """bench_align's Open3DAlign run aligned onto the case's reference Mol itself, and
    RDKit's MMFF setup sanitizes it in place (its aromaticity by MMFF's model, flagged
    _MMFFSanitized): surfalign, run after the peers, was given that reference, so a run
    of every tool placed a few pairs otherwise than a run of surfalign alone. The peers
    now get copies of the reference, as of the probe."""
    import sys
    from types import SimpleNamespace
    from rdkit import Chem
    from rdkit.Chem import AllChem
    sys.path.insert(0, str(SCRIPTS))
    try:
        spec = importlib.util.spec_from_file_location("bench_align", SCRIPTS / "bench_align.py")
        bench_align = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(bench_align)
    finally:
        sys.path.remove(str(SCRIPTS))

    def state(mol):     # the flags RDKit's setup leaves too (a list of names is no str)
        props = mol.GetPropsAsDict(includePrivate=True, includeComputed=True)
        return ({k: v if isinstance(v, (bool, int, float, str)) else list(v)
                 for k, v in props.items()}, Chem.MolToMolBlock(mol))

    ref = Chem.AddHs(Chem.MolFromSmiles("c1ccc2[nH]ccc2c1C(=O)N"))
    assert AllChem.EmbedMolecule(ref, randomSeed=7) == 0
    case = SimpleNamespace(ref=ref)
    before = state(ref)
    aligned = bench_align.run_o3a(case, Chem.Mol(ref))[0]
    bench_align.run_shape(case, Chem.Mol(ref), colors=True)
    assert state(ref) == before
    # and its pose is given on the probe as read, whose RMSD to the truth matches atoms
    # as every tool's does (not on the copy MMFF sanitized)
    assert "_MMFFSanitized" not in aligned.GetPropsAsDict(includePrivate=True,
                                                          includeComputed=True)
    assert aligned.GetNumAtoms() == ref.GetNumAtoms()


def test_bench_align_self_ccdc_stopped_at_a_ligand_rdkit_cannot_kekulize(tmp_path):
    """bench_align --sets self_ccdc --ligands 486 stopped with a KekulizeException
    traceback: a CCDC ligand that RDKit cannot kekulize (read unsanitised, as surfalign
    reads it) could not be written to the moved copy's SDF. It is written with its
    aromatic bonds as read, and read back moved."""
    import sys
    from rdkit import Chem
    from rdkit.Geometry import Point3D
    sys.path.insert(0, str(SCRIPTS))
    try:
        import bench_align
    finally:
        sys.path.remove(str(SCRIPTS))
    mol = Chem.MolFromSmiles("c1ccnc1", sanitize=False)   # a pyrrole without its N-H
    mol.UpdatePropertyCache(strict=False)
    conf = Chem.Conformer(mol.GetNumAtoms())
    for i in range(mol.GetNumAtoms()):
        a = 2 * np.pi * i / mol.GetNumAtoms()
        conf.SetAtomPosition(i, Point3D(1.2 * np.cos(a), 1.2 * np.sin(a), 0.0))
    mol.AddConformer(conf)
    with pytest.raises(Chem.KekulizeException):
        Chem.Kekulize(Chem.Mol(mol))
    cases = bench_align.set_self_ccdc([("ring", mol)], np.random.default_rng(1), tmp_path)
    assert len(cases) == 1
    moved = cases[0].probe.GetConformer().GetPositions()
    assert moved.shape == (5, 3)
    assert not np.allclose(moved, mol.GetConformer().GetPositions(), atol=0.1)


def test_a_size_part_without_molecules_stopped_bench_ensembles_size_table():
    """bench_ensemble's size table took the actives of an empty part as a float array
    (np.array([]) is float), whose ~ is a TypeError: a query whose every library molecule
    is larger than 3/4 of it stopped the run. An empty part now counts no actives and no
    decoys, and the other part is measured."""
    import sys
    sys.path.insert(0, str(SCRIPTS))
    try:
        import bench_ensemble
    finally:
        sys.path.remove(str(SCRIPTS))
    terms = ("similarity", "surface_similarity", "volume_similarity", "colour_similarity",
             "rdshape_shape", "rdshape_colour")
    mols = {f"m{i}": {"heavy_atoms": np.array([30]),
                      **{t: np.array([0.1 * i, 0.05 * i]) for t in terms}} for i in range(4)}
    active = {"m0": False, "m1": False, "m2": True, "m3": True}
    out = bench_ensemble.size_table(mols, active, {"heavy_atoms": 20})
    assert out["smaller"] == {"heavy_atoms_cut": 15.0, "actives": 0, "decoys": 0}
    assert out["the rest"]["actives"] == 2 and out["the rest"]["decoys"] == 2
    assert out["the rest"]["similarity"]["auc_first"] == 1.0


def test_bench_multi_no_cost_lost_the_cost_stage(tmp_path, monkeypatch):
    """`bench_multi.py --no-cost --json R` wrote an empty cost stage over the record's:
    the time against N (the slow stage) is now kept, with the run it is from."""
    import json
    import sys
    monkeypatch.syspath_prepend(str(SCRIPTS))
    monkeypatch.delitem(sys.modules, "bench_multi", raising=False)
    import bench_multi
    record = tmp_path / "bench_multi.json"
    record.write_text(json.dumps({"date": "2026-12-18T16:39", "cost": [{"n": 10}]}))
    assert bench_multi.earlier_cost(str(record)) == {"cost": [{"n": 10}],
                                                     "cost_from": "2026-12-18T16:39"}
    # kept again by the next --no-cost run: still the run it was measured in
    record.write_text(json.dumps({"date": "2026-12-25", "cost": [{"n": 10}],
                                  "cost_from": "2026-12-18T16:39"}))
    assert bench_multi.earlier_cost(str(record))["cost_from"] == "2026-12-18T16:39"
    record.write_text(json.dumps({"date": "2026-12-25", "cost": []}))
    assert bench_multi.earlier_cost(str(record)) == {}
    assert bench_multi.earlier_cost(str(tmp_path / "none.json")) == {}
