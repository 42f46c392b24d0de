"""Pairwise alignment through the installed package: the Python API (prepare, align,
Alignment) on small molecules, the `surfalign align` command-line contract as a
subprocess, and a regression against stored scores.

The stored reference (tests/data/reference/align_regression.json) was made by
`python tests/test_align.py --make-reference` from a run that was checked by hand (the
poses put each ring onto the other's ring); it records the options it was made with and
the test passes them again, so it fails when the same options give other results, not
when the defaults move. Remake it when the results change on purpose, and say so in the
commit.
"""

import json
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest
from rdkit import Chem
from rdkit.Chem import AllChem, rdMolAlign
from rdkit.Geometry import Point3D

import surfalign
from surfalign import _engine

from conftest import DATA, random_rigid_motion, run_surfalign, strict_json

ALIGN = DATA / "align"
REFERENCE_JSON = DATA / "reference" / "align_regression.json"
REGRESSION_PAIRS = [("toluene", "phenol"), ("phenol", "benzoic_acid"),
                    ("aniline", "toluene")]

pytestmark = pytest.mark.skipif(not hasattr(_engine, "align_surfaces"),
                                reason="this build of the engine has no alignment stage")


def embedded(smiles, seed=11):
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    params = AllChem.ETKDGv3()
    params.randomSeed = seed
    assert AllChem.EmbedMolecule(mol, params) == 0
    return mol


def random_pose(mol, seed):
    """A copy of mol turned about its centroid and moved up to 5 Å per axis."""
    q, shift = random_rigid_motion(np.random.default_rng(seed), max_shift=5.0)
    out = Chem.Mol(mol)
    conf = out.GetConformer()
    xyz = conf.GetPositions()
    c = xyz.mean(axis=0)
    moved = (xyz - c) @ q.T + c + shift
    for i, p in enumerate(moved):
        conf.SetAtomPosition(i, Point3D(*map(float, p)))
    return out


def heavy_rmsd(a, b):
    return rdMolAlign.CalcRMS(Chem.RemoveHs(a), Chem.RemoveHs(b))


def read_sdf(path):
    return [m for m in Chem.SDMolSupplier(str(path), removeHs=False)]


# --------------------------------------------------------------------------- API

@pytest.mark.parametrize("smiles", ["CC(=O)Nc1ccc(O)cc1", "Cc1ccc(S(=O)(=O)NC2CC2)cc1Cl"])
def test_self_alignment_recovers_the_pose(smiles):
    mol = embedded(smiles)
    moved = random_pose(mol, seed=3)
    assert heavy_rmsd(moved, mol) > 2.0
    results = surfalign.align(mol, moved, top=1)
    assert len(results) == 1
    best = results[0]
    assert heavy_rmsd(best.aligned_mol(), mol) < 0.5
    assert best.score > 0.5 and best.n_matched >= 0.6 * min(
        best.reference.n_points, best.probe.n_points)


def test_moved_copy_written_to_a_file_lands_on_itself(tmp_path):
    # issue 11: a copy read back from a file is a new sampling of the same surface; the
    # last refinement on the reference's exact SES lands it on itself all the same
    mol = embedded("Cc1ccc(S(=O)(=O)NC2CC2)cc1Cl")
    path = tmp_path / "moved.sdf"
    with Chem.SDWriter(str(path)) as w:
        w.write(random_pose(mol, seed=5))
    moved = read_sdf(path)[0]
    best = surfalign.align(mol, moved, top=3)[0]
    assert heavy_rmsd(best.aligned_mol(), mol) < 0.05
    assert best.surface_rmsd < 0.05
    assert best.similarity > 0.9 and best.probe_coverage > 0.9
    d = best.probe.descriptor()
    assert d.ses_atoms.shape == (best.probe.molecule.n_atoms, 3)
    assert d.point_area.shape == (best.probe.n_points,)
    assert d.point_area.sum() == pytest.approx(best.probe.area)


def test_surface_rmsd_read_zero_when_no_point_was_fitted(tmp_path):
    """With no point on the reference's surface the engine's surface_rmsd was 0, which
    read as a perfect fit; it is NaN (null in JSON, empty in a CSV) then. A pose not
    fitted still has one: it is read at the pose, not taken from the fit."""
    import json
    mol = embedded("Cc1ccc(S(=O)(=O)NC2CC2)cc1Cl")
    moved = random_pose(mol, seed=5)
    fitted = surfalign.align(mol, moved, top=1)[0]
    assert 0.0 < fitted.surface_rmsd < 0.05
    unfitted = surfalign.align(mol, moved, top=1, surface_iterations=0)[0]
    assert 0.0 < unfitted.surface_rmsd < 0.5
    ref, probe = surfalign.prepare(mol), surfalign.prepare(moved)
    far = np.eye(4)
    far[:3, 3] = 50.0                     # nothing of the probe within reach
    untouched = surfalign._engine.surface_overlap(ref.descriptor(), probe.descriptor(), far)
    assert np.isnan(untouched["contact_rmsd"]) and untouched["shared_area"] == 0.0
    path = tmp_path / "a.json"
    surfalign.files.write_json(str(path), {"surface_rmsd": untouched["contact_rmsd"]})
    assert json.loads(path.read_text())["surface_rmsd"] is None


def test_climbed_pose_reported_the_surface_fit_of_the_pose_it_left():
    """A pose the volume ascent reached from a refined one carried that one's surface
    fit (its rounds, points and surface_rmsd), though the ascent had moved it: it
    reports no fit of its own, and the surface_rmsd read at its own pose."""
    mol = embedded("Cc1ccc(S(=O)(=O)NC2CC2)cc1Cl")
    moved = random_pose(embedded("Cc1ccc(S(=O)(=O)NC2CC2)cc1Cl", seed=3), seed=5)
    ref, probe = surfalign.prepare(mol), surfalign.prepare(moved)
    results = _engine.Aligner(ref.descriptor(), top_k=5).align(probe.descriptor())
    climbed = [r for r in results if r["volume_steps"] > 0]
    assert climbed
    for r in climbed:
        assert r["surface_iterations"] == 0 and r["surface_pairs"] == 0
    best = surfalign.align(ref, probe, top=1)[0]
    assert results[0]["volume_steps"] > 0 and 0.0 < best.surface_rmsd < 0.5
    at_pose = surfalign._engine.surface_overlap(ref.descriptor(), probe.descriptor(),
                                                np.asarray(results[0]["transform"]))
    assert best.surface_rmsd == at_pose["contact_rmsd"]


def test_fragment_lands_on_its_place_in_the_parent():
    parent, fragment = read_sdf(ALIGN / "parent_and_indole_fragment.sdf")
    moved = random_pose(fragment, seed=8)
    best = surfalign.align(parent, moved, top=3)[0]
    assert heavy_rmsd(best.aligned_mol(), fragment) < 1.0


def test_rank_by_tversky_orders_a_fragments_poses_by_tversky():
    # aniline on a fenamate: the pose best by tversky is not the one best by similarity
    # (the two forms weigh the three terms differently), so the option decides rank 1
    ref = surfalign.prepare(embedded("O=C(O)c1ccccc1Nc1cccc(C(F)(F)F)c1", seed=1))
    probe = surfalign.prepare(embedded("Nc1ccccc1", seed=3))
    default = surfalign.align(ref, probe, top=5)
    by_tversky = surfalign.align(ref, probe, top=5, rank_by_tversky=True)
    assert len(default) >= 2 and len(by_tversky) >= 2
    sims = [a.similarity for a in default]
    assert sims == sorted(sims, reverse=True)
    tversky = [a.tversky for a in by_tversky]
    assert tversky == sorted(tversky, reverse=True)
    assert [a.rank for a in by_tversky] == list(range(1, len(by_tversky) + 1))
    # both runs score the same candidates: each rank 1 is the best of all by its own form
    both = default + by_tversky
    assert by_tversky[0].tversky == max(a.tversky for a in both)
    assert default[0].similarity == max(a.similarity for a in both)
    # on this pair the two differ (tversky 0.791 against 0.788 at similarity's rank 1):
    # were the option ignored, both runs would give the same rank 1. Should a change of
    # the candidates make them agree here, choose another pair where they differ.
    assert by_tversky[0].tversky > default[0].tversky
    assert by_tversky[0].similarity < default[0].similarity
    # and a fragment still lands on its place in the parent ranked by tversky
    parent, fragment = read_sdf(ALIGN / "parent_and_indole_fragment.sdf")
    best = surfalign.align(parent, random_pose(fragment, seed=8), top=3,
                           rank_by_tversky=True)[0]
    assert heavy_rmsd(best.aligned_mol(), fragment) < 1.0


def cut_out(mol, smarts):
    """The atoms of mol matching smarts (one match) with their hydrogens, every cut bond
    capped by a hydrogen along it (X–H bond length), in mol's coordinates."""
    (match,) = mol.GetSubstructMatches(Chem.MolFromSmarts(smarts))
    keep = set(match) | {nb.GetIdx() for i in match for nb in mol.GetAtomWithIdx(i).GetNeighbors()
                         if nb.GetAtomicNum() == 1}
    rw = Chem.RWMol(mol)
    xyz = mol.GetConformer().GetPositions()
    for bond in mol.GetBonds():
        i, j = bond.GetBeginAtomIdx(), bond.GetEndAtomIdx()
        if (i in keep) != (j in keep):
            i, j = (i, j) if i in keep else (j, i)
            h = rw.AddAtom(Chem.Atom(1))
            rw.AddBond(i, h, Chem.BondType.SINGLE)
            d = xyz[j] - xyz[i]
            length = {"N": 1.01, "O": 0.96}.get(mol.GetAtomWithIdx(i).GetSymbol(), 1.09)
            rw.GetConformer().SetAtomPosition(h, Point3D(*(xyz[i] + length * d / np.linalg.norm(d))))
    for idx in sorted(set(range(mol.GetNumAtoms())) - keep, reverse=True):
        rw.RemoveAtom(idx)
    frag = rw.GetMol()
    Chem.SanitizeMol(frag)
    return frag


def test_fragment_near_tie_of_the_coarse_score_is_refined():
    # gefitinib's quinazoline fits several places of gefitinib about as well on 40
    # points; its own place came after the best 3 coarse poses, so only refining every
    # coarse pose within refine_fraction of the best puts it first (it was 2 Å off).
    # (Which fragment shows it moves with the sampling: an imatinib toluidine did before.)
    parent = embedded("COc1cc2ncnc(Nc3ccc(F)c(Cl)c3)c2cc1OCCCN1CCOCC1", seed=2)
    fragment = cut_out(parent, "c1cc2ncncc2cc1")
    assert fragment.GetNumHeavyAtoms() == 10
    moved = random_pose(fragment, seed=5)
    defaults = surfalign.align_defaults()
    assert defaults["refine_fraction"] < 1.0
    best = surfalign.align(parent, moved, top=1)[0]
    assert heavy_rmsd(best.aligned_mol(), fragment) < 1.0
    # only the best refine_starts refined: the near-tie is lost (this case's failure)
    only_best = surfalign.align(parent, moved, top=1, refine_fraction=1.0)[0]
    assert heavy_rmsd(only_best.aligned_mol(), fragment) > 2.0
    assert best.similarity > only_best.similarity


def test_like_sized_molecules_refine_only_the_best_starts():
    # between molecules of like size the coarse ranking holds: refine_fraction does not
    # apply (refine_size_ratio), so the result is the one of refine_starts alone
    ref = embedded("CC(=O)Nc1ccc(O)cc1")
    probe = random_pose(embedded("CC(=O)Nc1ccc(OC)cc1", seed=4), seed=2)
    a = surfalign.align(ref, probe, top=1)[0]
    b = surfalign.align(ref, probe, top=1, refine_fraction=1.0)[0]
    np.testing.assert_allclose(a.transform, b.transform, atol=1e-12)
    with pytest.raises(ValueError, match="refine_fraction"):
        surfalign.align(ref, probe, top=1, refine_fraction=1.5)


def test_second_conformer_fit_on_the_surface_does_not_slide_off():
    # two ETKDG conformers of verapamil (best rigid fit 2.5 Å apart): with a cut of 1 Å
    # the last fit pulled in points of the parts that differ and slid every pose off
    # (best of the top 5 2.1 Å beyond the rigid fit); at surface_cut 0.5 Å one stays.
    # (Which pair of conformers shows it moves with the sampling: ETKDG seed 1 did before.)
    mol = Chem.AddHs(Chem.MolFromSmiles("COc1ccc(CCN(C)CCCC(C#N)(C(C)C)c2ccc(OC)c(OC)c2)cc1OC"))
    params = AllChem.ETKDGv3()
    params.randomSeed = 10
    ids = list(AllChem.EmbedMultipleConfs(mol, 2, params))
    first, second = Chem.Mol(mol, confId=ids[0]), Chem.Mol(mol, confId=ids[1])
    best = rdMolAlign.GetBestRMS(Chem.RemoveHs(second), Chem.RemoveHs(first))
    assert best > 2.0
    moved = random_pose(second, seed=1)
    ref, probe = surfalign.prepare(first), surfalign.prepare(moved)

    def excess(**options):
        return min(heavy_rmsd(a.aligned_mol(), first) - best
                   for a in surfalign.align(ref, probe, top=5, **options))

    assert surfalign.align_defaults()["surface_cut"] == 0.5
    assert excess() < 0.5
    assert excess(surface_cut=1.0) > 1.0


def test_final_score_is_the_weighted_mean_of_its_three_terms():
    mol = embedded("OC(=O)c1ccccc1N")
    ref = surfalign.prepare(mol)
    probe = surfalign.prepare(random_pose(embedded("OC(=O)c1ccccc1N", seed=5), seed=6))
    defaults = surfalign.align_defaults()
    w = [defaults[f"{t}_score_weight"] for t in ("surface", "volume", "colour")]
    results = surfalign.align(ref, probe, top=3)
    assert results
    for a in results:
        for form in ("similarity", "tversky"):
            terms = [getattr(a, f"{t}_{form}") for t in ("surface", "volume", "colour")]
            assert all(0.0 <= v <= 1.0 for v in terms)
            assert getattr(a, form) == pytest.approx(np.dot(w, terms) / sum(w), abs=1e-12)
        record = a.to_dict(matched=False)
        assert record["volume_similarity"] == a.volume_similarity
        assert record["colour_tversky"] == a.colour_tversky
    # the same molecule in another conformer overlays its volume well at rank 1
    assert results[0].volume_similarity > 0.7
    # one term alone ranks by itself: the weights are the engine's options
    only_volume = surfalign.align(ref, probe, top=3, surface_score_weight=0.0,
                                  colour_score_weight=0.0)
    assert all(a.similarity == pytest.approx(a.volume_similarity, abs=1e-12)
               for a in only_volume)
    with pytest.raises(ValueError, match="must not all be 0"):
        surfalign.align(ref, probe, surface_score_weight=0.0, volume_score_weight=0.0,
                        colour_score_weight=0.0)


def test_volume_overlap_of_a_moved_copy_is_its_self_overlap():
    mol = embedded("CC(=O)Nc1ccc(O)cc1")
    ref = surfalign.prepare(mol).descriptor()
    moved = surfalign.prepare(random_pose(mol, seed=9))
    # the moved copy put back by its own transform: prepared anew, yet the heavy atoms
    # sit where the reference's do, so the volume terms are exact
    xyz = np.array(moved.descriptor().atom_xyz)
    back = _engine.kabsch(np.array(ref.atom_xyz), xyz)
    v = _engine.volume_overlap(ref, moved.descriptor(), back)
    assert v["volume_overlap"] == pytest.approx(v["reference_volume"], rel=1e-5)
    assert v["volume_similarity"] == pytest.approx(1.0, abs=1e-5)
    assert v["colour_similarity"] > 0.9   # features from the points nearest each atom
    # and far apart nothing overlaps
    far = back.copy()
    far[:3, 3] += 100.0
    assert _engine.volume_overlap(ref, moved.descriptor(), far)["volume_similarity"] == 0.0


def test_gaussian_pair_overlap_is_the_term_the_volume_overlap_sums():
    # the engine's one definition of the atoms' Gaussians, for scripts that sum them
    # otherwise (scripts/rerank_typed_atoms.py): over every pair of heavy atoms it
    # gives the engine's self-overlap (whose sums run in single precision with a
    # polynomial exponential: ~2e-5; an atom pair left out moves it by per cent)
    ref = surfalign.prepare(embedded("CC(=O)Nc1ccc(O)cc1")).descriptor()
    xyz = np.array(ref.atom_xyz)
    d2 = ((xyz[:, None, :] - xyz[None, :, :]) ** 2).sum(-1)
    g = _engine.gaussian_pair_overlap(np.ascontiguousarray(d2.ravel()))
    v = _engine.volume_overlap(ref, ref, np.eye(4))
    assert g.sum() == pytest.approx(v["reference_volume"], rel=1e-4)
    far = _engine.gaussian_pair_overlap(np.array([0.0, 1.0, 4.0, 100.0]))
    assert far[0] > far[1] > far[2] > 0 and far[3] == 0.0


def test_alignment_fields_and_aligned_mol_leaves_the_input_alone():
    mol = embedded("OC(=O)c1ccccc1N")
    moved = random_pose(mol, seed=4)
    before = moved.GetConformer().GetPositions().copy()
    ref = surfalign.prepare(mol)
    results = surfalign.align(ref, moved, top=3)
    assert 1 <= len(results) <= 3
    assert [a.rank for a in results] == list(range(1, len(results) + 1))
    # ranked by the final score; the paper's stays a field
    assert all(results[i].similarity >= results[i + 1].similarity
               for i in range(len(results) - 1))
    assert all(0.0 <= a.similarity <= 1.0 and 0.0 <= a.tversky <= 1.0 for a in results)
    for a in results:
        R = a.transform[:3, :3]
        assert a.transform.shape == (4, 4)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0
        assert np.allclose(a.transform[3], [0, 0, 0, 1])
        assert a.matched.shape == (a.n_matched, 2) and a.matched.dtype == np.int32
        assert a.matched[:, 0].max() < a.reference.n_points
        assert a.matched[:, 1].max() < a.probe.n_points
        assert len(set(a.matched[:, 0])) == a.n_matched       # one partner per point
        assert len(set(a.matched[:, 1])) == a.n_matched
        # rmsd is that of the matched points under the transform
        d = ref.points[a.matched[:, 0]] - a.aligned_points()[a.matched[:, 1]]
        assert np.sqrt((d * d).sum(1).mean()) == pytest.approx(a.rmsd, abs=1e-6)
        out = a.aligned_mol()
        assert out is not moved and out.GetNumAtoms() == moved.GetNumAtoms()
    assert np.array_equal(moved.GetConformer().GetPositions(), before)


def test_options_come_from_the_engine():
    defaults = surfalign.align_defaults()
    for name in ("alpha", "d_max", "top_k"):
        assert name in defaults
    mol = embedded("c1ccccc1CCO")
    ref = surfalign.prepare(mol)
    with pytest.raises(TypeError, match="unknown alignment option"):
        surfalign.align(ref, ref, alphaa=1.0)
    tight = surfalign.align(ref, random_pose(mol, 1), top=1, d_max=0.3)
    loose = surfalign.align(ref, random_pose(mol, 1), top=1)
    assert tight[0].n_matched <= loose[0].n_matched
    with pytest.raises(ValueError):
        surfalign.align(ref, ref, d_max=-1.0)


def test_prepared_molecule_pickles_and_aligns_the_same():
    mol = embedded("CC(=O)Nc1ccc(O)cc1")
    a = surfalign.prepare(mol)
    b = pickle.loads(pickle.dumps(a))
    assert b.n_points == a.n_points and np.array_equal(b.points, a.points)
    moved = random_pose(mol, 9)
    r1 = surfalign.align(a, moved, top=1)[0]
    r2 = surfalign.align(b, moved, top=1)[0]
    assert r1.score == pytest.approx(r2.score) and np.allclose(r1.transform, r2.transform)


def test_aligner_reuses_the_reference():
    mol = embedded("Cc1ccc(S(=O)(=O)NC2CC2)cc1Cl")
    aligner = surfalign.Aligner(mol, top=1)
    for seed in (1, 2):
        best = aligner.align(random_pose(mol, seed))[0]
        assert heavy_rmsd(best.aligned_mol(), mol) < 0.5


# --------------------------------------------------------------------------- CLI

def cli(tmp_path, *extra, probes="probes_moved_copy_bad_valence_analogue.sdf"):
    out, js = tmp_path / "aligned.sdf", tmp_path / "align.json"
    r = run_surfalign("align", ALIGN / "reference_hydroxybenzyl_acetamide.sdf",
                      ALIGN / probes, "-o", out, "--json", js, *extra)
    return r, out, js


def test_cli_contract_sdf_json_and_a_bad_record(tmp_path):
    r, out, js = cli(tmp_path, "--top", "2")
    assert r.returncode == 1, r.stderr                  # one record failed
    bad = [l for l in r.stderr.splitlines() if "pentavalent_carbon" in l]
    assert len(bad) == 1 and "record 2" in bad[0] and "Traceback" not in r.stderr
    doc = strict_json(js.read_text())
    assert set(doc) >= {"reference", "results", "errors", "parameters"}
    assert doc["reference"]["name"] == "hydroxybenzyl_acetamide"
    assert [e["index"] for e in doc["errors"]] == [1]
    names = [res["name"] for res in doc["results"]]
    assert names == ["hydroxybenzyl_acetamide_moved", "fluorobenzyl_acetamide"]
    for res in doc["results"]:
        assert set(res) >= {"name", "source", "index", "n_points", "alignments",
                            "seconds_prepare", "seconds_align"}
        assert 1 <= len(res["alignments"]) <= 2
        for rank, a in enumerate(res["alignments"], 1):
            assert set(a) >= {"rank", "score", "rmsd", "n_matched", "transform", "matched"}
            assert a["rank"] == rank
            assert np.array(a["transform"]).shape == (4, 4)
            assert len(a["matched"]) == a["n_matched"]
    assert doc["parameters"]["top"] == 2
    assert set(doc["parameters"]["options"]) >= {"alpha", "d_max"}
    poses = read_sdf(out)
    assert len(poses) == sum(len(res["alignments"]) for res in doc["results"])
    for mol in poses:
        for prop in ("surfalign_score", "surfalign_rmsd", "surfalign_matched",
                     "surfalign_rank"):
            assert mol.HasProp(prop)
    first = [m for m in poses if m.GetProp("_Name") == "hydroxybenzyl_acetamide_moved"]
    assert first[0].GetProp("surfalign_rank") == "1"
    assert float(first[0].GetProp("surfalign_score")) == pytest.approx(
        doc["results"][0]["alignments"][0]["score"], abs=1e-5)
    reference = read_sdf(ALIGN / "reference_hydroxybenzyl_acetamide.sdf")[0]
    # The moved copy is put back. It was written with 3 decimals, so its mesh and points
    # are not the reference's moved: the pose comes back to 0.4-0.5 Å (0.50 with the
    # meshes of 2026-12-17, whose alignment benchmark is as good or better: self 13/13
    # within 0.5 Å, PKA 0.50), not to zero.
    assert heavy_rmsd(first[0], reference) < 0.6


def test_cli_options_reach_the_engine(tmp_path):
    r, out, js = cli(tmp_path, "--alpha", "0.5", "--d-max", "1.2", "--spacing", "2.5",
                     probes="reference_hydroxybenzyl_acetamide.sdf")
    assert r.returncode == 0, r.stderr
    doc = strict_json(js.read_text())
    assert doc["parameters"]["options"]["alpha"] == 0.5
    assert doc["parameters"]["options"]["d_max"] == 1.2
    assert doc["parameters"]["spacing"] == 2.5
    a = doc["results"][0]["alignments"][0]
    assert np.allclose(np.array(a["transform"]), np.eye(4), atol=0.2)   # itself


def test_cli_exit_codes(tmp_path):
    r, _, _ = cli(tmp_path, probes="reference_hydroxybenzyl_acetamide.sdf")
    assert r.returncode == 0, r.stderr
    # unreadable reference
    r = run_surfalign("align", DATA / "empty.sdf", ALIGN / "regression_benzenes.sdf",
                      "--json", tmp_path / "x.json")
    assert r.returncode == 2 and "empty" in r.stderr and "Traceback" not in r.stderr
    # no readable probe
    r = run_surfalign("align", ALIGN / "reference_hydroxybenzyl_acetamide.sdf",
                      DATA / "not_a_molecule.sdf", "--json", tmp_path / "y.json")
    assert r.returncode == 2 and r.stdout == ""
    assert not (tmp_path / "y.json").exists()                # nothing written
    # usage errors
    r, _, _ = cli(tmp_path, "--top", "0")
    assert r.returncode == 2 and "--top" in r.stderr
    r, _, _ = cli(tmp_path, "--d-max", "-1")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    r = run_surfalign("align", ALIGN / "reference_hydroxybenzyl_acetamide.sdf",
                      ALIGN / "regression_benzenes.sdf", "-o",
                      tmp_path / "missing_dir" / "out.sdf")
    assert r.returncode == 2 and "does not exist" in r.stderr


def test_cli_help_shows_an_example_and_engine_defaults():
    r = run_surfalign("align", "--help")
    assert r.returncode == 0
    assert "example:" in r.stdout and "surfalign align" in r.stdout
    assert "--d-max" in r.stdout and "--alpha" in r.stdout
    assert "--rank-by-tversky" in r.stdout


# --------------------------------------------------------------------------- regression

def regression_results(options):
    mols = {m.GetProp("_Name"): m for m in read_sdf(ALIGN / "regression_benzenes.sdf")}
    prepared = {n: surfalign.prepare(m) for n, m in mols.items()}
    out = []
    for ref, probe in REGRESSION_PAIRS:
        best = surfalign.align(prepared[ref], prepared[probe], top=1, **options)[0]
        out.append({"reference": ref, "probe": probe, "score": best.score,
                    "rmsd": best.rmsd, "n_matched": best.n_matched,
                    "n_points": [prepared[ref].n_points, prepared[probe].n_points],
                    "aligned_heavy_xyz": np.round(
                        best.aligned_xyz()[[a.GetIdx() for a in mols[probe].GetAtoms()
                                            if a.GetAtomicNum() > 1]], 3).tolist()})
    return out


def test_regression_against_stored_reference():
    # The options the reference was made with are passed explicitly, so that a change
    # of the engine's defaults does not fail this test; a change of what the same
    # options compute does.
    stored = json.loads(REFERENCE_JSON.read_text())
    tol = stored["tolerance"]
    known = surfalign.align_defaults()
    options = {k: v for k, v in stored["options"].items() if k in known and k != "top_k"}
    for want, got in zip(stored["pairs"], regression_results(options)):
        assert (got["reference"], got["probe"]) == (want["reference"], want["probe"])
        assert got["n_points"] == want["n_points"]
        assert got["score"] == pytest.approx(want["score"], abs=tol["score"])
        assert got["rmsd"] == pytest.approx(want["rmsd"], abs=tol["rmsd"])
        assert abs(got["n_matched"] - want["n_matched"]) <= tol["n_matched"]
        d = np.array(got["aligned_heavy_xyz"]) - np.array(want["aligned_heavy_xyz"])
        assert np.sqrt((d * d).sum(1).mean()) < tol["pose_rmsd"]


def make_reference():
    doc = {"made_by": "python tests/test_align.py --make-reference",
           "surfalign_version": surfalign.__version__,
           "options": surfalign.align_defaults(),
           "tolerance": {"score": 0.02, "rmsd": 0.05, "n_matched": 3, "pose_rmsd": 0.3},
           "pairs": regression_results({})}
    REFERENCE_JSON.parent.mkdir(parents=True, exist_ok=True)
    REFERENCE_JSON.write_text(json.dumps(doc, indent=1) + "\n")
    print("written", REFERENCE_JSON)


if __name__ == "__main__":
    if sys.argv[1:] == ["--make-reference"]:
        make_reference()
    else:
        print("usage: python tests/test_align.py --make-reference")


def test_bug_a_failed_record_given_to_align_was_a_type_error_without_its_reason():
    # `ref, probe = surfalign.read_molecules(...)` hands a RecordError over for a bad
    # record; align and prepare said only "not RecordError", not what was wrong
    (bad,) = surfalign.read_molecules(DATA / "flat_2d.sdf")
    assert isinstance(bad, surfalign.RecordError)
    (good,) = surfalign.read_molecules(DATA / "ethanol_no_hydrogens.sdf")
    for call in (lambda: surfalign.prepare(bad),
                 lambda: surfalign.align(surfalign.prepare(good), bad)):
        with pytest.raises(surfalign.InputError, match="aspirin_2d_drawing.*2D"):
            call()


def test_to_dict_of_a_pose_without_a_surface_fit_was_not_json():
    """json.dumps of to_dict() wrote NaN (no JSON parser reads it) where no point was
    fitted (now: where none touches the reference); to_dict() gives plain JSON values,
    as the CLI's JSON has them."""
    import dataclasses
    mol = embedded("CC(=O)Nc1ccc(O)cc1")
    (pose,) = surfalign.align(mol, random_pose(mol, seed=3))
    pose = dataclasses.replace(pose, surface_rmsd=float("nan"))
    record = json.loads(json.dumps(pose.to_dict(), allow_nan=False))
    assert record["surface_rmsd"] is None and record["rank"] == 1
    assert len(record["transform"]) == 4 and record["matched"]


def test_repr_of_the_results_was_a_wall_of_numbers(tmp_path):
    """A notebook shows the repr of what a cell returns: each result says in one short
    line what it is (names and scores), not its coordinate and point arrays."""
    from surfalign.screen import Screen
    reference, probe = embedded("CC(=O)Nc1ccc(O)cc1"), embedded("Oc1ccccc1", seed=3)
    reference.SetProp("_Name", "paracetamol")
    probe.SetProp("_Name", "phenol")
    prepared = surfalign.prepare(reference)
    (pose,) = surfalign.align(prepared, probe)
    result = Screen(prepared, [probe], threads=1)
    list(result.run())
    screened = result.result()
    multiple = surfalign.multi([reference, probe], threads=1)
    surface = prepared.surface
    writer = Chem.SDWriter(str(tmp_path / "lib.sdf"))
    writer.write(probe)
    writer.close()
    surfalign.prepare_library([tmp_path / "lib.sdf"], tmp_path / "lib.surf")
    with surfalign.Library(tmp_path / "lib.surf") as library:
        rows = library.rows()
        shown = [repr(library), repr(rows[0])]
    shown += [repr(x) for x in (prepared.molecule, prepared, pose, screened, screened.hits[0],
                                multiple, multiple.molecules[0], multiple.regions[0],
                                surface, surface.points())]
    for text in shown:
        assert "\n" not in text and len(text) < 160, text
    assert "'phenol' onto 'paracetamol'" in repr(pose) and "similarity=" in repr(pose)
    assert "'phenol'" in repr(screened) and "1 molecule ranked" in repr(screened)
    assert repr(prepared).startswith("PreparedMolecule('paracetamol', 20 atoms")


def test_prepare_of_a_prepared_molecule_ignored_the_options_asked():
    """prepare(prepared, spacing=3.0) returned the molecule prepared at 2 Å as if it
    were at 3 Å (and conf_id=3 as if it were that conformer); what it was not prepared
    with is a ValueError, what it was (and threads) returns it as it is."""
    mol = embedded("CC(=O)Nc1ccc(O)cc1")
    prepared = surfalign.prepare(mol)
    spacing = prepared.parameters["spacing"]
    assert surfalign.prepare(prepared, spacing=spacing, threads=1) is prepared
    with pytest.raises(ValueError, match=rf"prepared with spacing={spacing!r}, not 3.0"):
        surfalign.prepare(prepared, spacing=3.0)
    with pytest.raises(ValueError, match="conf_id 3 applies to the RDKit Mol"):
        surfalign.prepare(prepared, conf_id=3)
    with pytest.raises(TypeError, match="unknown preparation option.* spcing"):
        surfalign.prepare(prepared, spcing=2.0)


def test_top_of_two_and_a_half_was_rounded_down_quietly():
    mol = embedded("CC(=O)Nc1ccc(O)cc1")
    prepared = surfalign.prepare(mol)
    assert len(surfalign.align(prepared, mol, top=np.int64(2))) <= 2
    for top in (2.5, "3"):
        with pytest.raises(TypeError, match="top must be a whole number"):
            surfalign.align(prepared, mol, top=top)
        with pytest.raises(TypeError, match="top must be a whole number"):
            surfalign.Aligner(prepared, top=top)
    with pytest.raises(TypeError, match="conformers must be a whole number, not 2.5"):
        surfalign.screen(prepared, [mol], conformers=2.5)


def test_pickling_dropped_the_sd_properties_of_the_rdkit_mol():
    """RDKit pickles a Mol without its properties: a pickled Molecule or
    PreparedMolecule (as a Dask worker receives a library's molecules) wrote its pose
    without the input's SD properties, which a local run keeps."""
    mol = embedded("CC(=O)Nc1ccc(O)cc1")
    mol.SetProp("_Name", "paracetamol")
    mol.SetProp("vendor_id", "ZINC000000001")
    molecule = pickle.loads(pickle.dumps(surfalign.Molecule.from_rdkit(mol)))
    assert molecule.mol.GetProp("vendor_id") == "ZINC000000001"
    assert molecule.mol.GetNumConformers() == 1
    prepared = pickle.loads(pickle.dumps(surfalign.prepare(mol)))
    for probe in (prepared, molecule):
        (pose,) = surfalign.align(prepared, probe)
        assert pose.aligned_mol().GetProp("vendor_id") == "ZINC000000001"
    from surfalign.screen import screen
    (hit,) = screen(prepared, [molecule], threads=1).hits
    assert hit.mol().GetProp("vendor_id") == "ZINC000000001"


def test_threads_of_a_string_was_nanobind_s_incompatible_function_arguments():
    mol = embedded("CCCO")
    for call in (lambda: surfalign.prepare_many([mol], threads="2"),
                 lambda: surfalign.screen(mol, [mol], threads=1.5),
                 lambda: surfalign.multi([mol, mol], threads="2")):
        with pytest.raises(TypeError, match="^threads must be a whole number, not"):
            call()
    assert [p.n_points for p in surfalign.prepare_many([mol], threads=1)] == \
        [surfalign.prepare(mol).n_points]


def test_threads_beyond_a_c_int_was_nanobind_s_incompatible_function_arguments():
    """threads=10**12 reached the engine's binding, which takes a C int, and came back
    as its "incompatible function arguments" TypeError from screen, prepare_many and
    multi: a ValueError in the engine's words now, of a number above its bound or of
    any negative."""
    mol = embedded("CCCO")
    for call in (lambda: surfalign.prepare_many([mol], threads=10**12),
                 lambda: surfalign.screen(mol, [mol], threads=10**12)):
        with pytest.raises(ValueError, match=r"^threads 1000000000000: at most \d+ \(0: one"):
            call()
    with pytest.raises(ValueError, match=r"^threads 1" + "0" * 30 + r": at most \d+ \(0: one"):
        surfalign.prepare_many([mol], threads=10**30)  # beyond the engine's C long long
    with pytest.raises(ValueError, match=r"^threads must be >= 0 \(0: one per core\)$"):
        surfalign.multi([mol, mol], threads=-10**12)


def test_a_whole_number_beyond_a_c_int_was_said_to_be_no_int_or_an_internal_error(
        tmp_path):
    """An option beyond the C int the engine takes (a top, a matching or preparation
    option of 10**11) was refused by the bindings as "must be an int, not 99999999999",
    and `surfalign align --top 99999999999` stopped with an internal error. The command
    line now bounds every whole number as surfalign-engine reads them, and the API says
    the bound."""
    from conftest import run_surfalign
    mol = embedded("CCCO")
    sdf = tmp_path / "one.sdf"
    writer = Chem.SDWriter(str(sdf))
    writer.write(mol)
    writer.close()
    big = 10**11
    for command, flag in ((["align", sdf, sdf, "-o", tmp_path / "a.sdf"], "--top"),
                          (["align", sdf, sdf, "-o", tmp_path / "a.sdf"], "--coarse-points"),
                          (["points", sdf, "--json", tmp_path / "p.json"], "--max-iterations")):
        proc = run_surfalign(*command, flag, big)
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and f"argument {flag}: must be at most 2147483647, got {big}" \
            in lines[0], proc.stderr
    assert not list(tmp_path.glob("[ap].*"))
    with pytest.raises(ValueError, match="^top must be at most 2147483647, not"):
        surfalign.align(mol, mol, top=big)
    with pytest.raises(ValueError, match="option 'coarse_points' must be at most 2147483647"):
        surfalign.align(mol, mol, coarse_points=big)
    with pytest.raises(ValueError, match="option .relaxation_iterations. must be at least "
                                         r"-2147483648, not -100000000000$"):
        surfalign.prepare(mol, relaxation_iterations=-big)


def test_a_large_negative_int_option_was_told_it_must_be_at_most_2147483647():
    """align(a, b, max_iterations=-99999999999) was refused as "must be at most
    2147483647 in size, not -99999999999": a negative is told the C int's lower bound."""
    mol = embedded("CO")
    with pytest.raises(ValueError, match="^alignment option 'max_iterations' must be at least "
                                         r"-2147483648, not -99999999999$"):
        surfalign.align(mol, mol, max_iterations=-99999999999)
    with pytest.raises(ValueError, match="^alignment option 'max_iterations' must be at most "
                                         r"2147483647, not 99999999999$"):
        surfalign.align(mol, mol, max_iterations=99999999999)


def test_alignment_to_dict_named_neither_molecule(tmp_path):
    """to_dict() gave a pose's scores and transform but not which probe was placed onto
    which reference, so a list of records (a DataFrame, a JSON lines file) could not be
    told apart; it names both, with the source and record index they were read from,
    and so does each alignment record of `surfalign align --json`."""
    ref, probe = embedded("CC(=O)Nc1ccc(O)cc1"), embedded("Cc1ccc(O)cc1")
    ref.SetProp("_Name", "paracetamol")
    probe.SetProp("_Name", "cresol")
    (pose,) = surfalign.align(ref, probe)
    record = pose.to_dict(matched=False)
    assert {k: record[k] for k in ("reference_name", "reference_source", "reference_index",
                                   "probe_name", "probe_source", "probe_index")} == {
        "reference_name": "paracetamol", "reference_source": "<rdkit>",
        "reference_index": 0, "probe_name": "cresol", "probe_source": "<rdkit>",
        "probe_index": 0}
    files = []
    for mol, name in ((ref, "ref.sdf"), (probe, "probes.sdf")):
        with Chem.SDWriter(str(tmp_path / name)) as w:
            w.write(mol)
            if name == "probes.sdf":
                w.write(ref)
        files.append(tmp_path / name)
    proc = run_surfalign("align", *files, "--json", tmp_path / "a.json")
    assert proc.returncode == 0, proc.stderr
    results = strict_json((tmp_path / "a.json").read_text())["results"]
    named = [(a["reference_name"], a["reference_index"], a["probe_name"], a["probe_index"],
              a["probe_source"] == str(files[1])) for r in results for a in r["alignments"]]
    assert named == [("paracetamol", 0, "cresol", 0, True),
                     ("paracetamol", 0, "paracetamol", 1, True)]


def test_aligner_many_probes_gives_every_result_to_the_bit():
    """many_probes=True sets up the reference's SES query cells once (a screen's query);
    every pose, score and matched pair must be what the plain Aligner gives, for probes
    larger and smaller than the reference, and the option is a keyword of its own, not
    an engine option."""
    ref = surfalign.prepare(embedded("Cc1ccc(S(=O)(=O)NC2CC2)cc1Cl"))
    probes = [surfalign.prepare(random_pose(embedded(s, seed=3), seed=5)).descriptor()
              for s in ("Cc1ccc(S(=O)(=O)NC2CC2)cc1Cl", "c1ccccc1S(N)(=O)=O",
                        "CC(C)Nc1ccc(S(=O)(=O)NC2CCCCC2)cc1Cl")]
    plain = _engine.Aligner(ref.descriptor(), top_k=5)
    cached = _engine.Aligner(ref.descriptor(), many_probes=True, top_k=5)
    for p in probes:
        a, b = plain.align(p), cached.align(p)
        assert len(a) == len(b) > 0
        for x, y in zip(a, b):
            assert x.keys() == y.keys()
            for key in x:
                if isinstance(x[key], np.ndarray):
                    assert np.array_equal(x[key], y[key]), key
                else:
                    assert x[key] == y[key] or (x[key] != x[key] and y[key] != y[key]), key
    with pytest.raises(TypeError):
        _engine.Aligner(ref.descriptor(), True)


def test_python_aligner_takes_many_probes_and_gives_the_same_poses():
    """surfalign.Aligner(..., many_probes=True) reaches the engine's choice (the SES
    cells of a screen's query) and changes no pose."""
    ref = embedded("Cc1ccc(S(=O)(=O)NC2CC2)cc1Cl")
    probe = surfalign.prepare(random_pose(embedded("c1ccccc1S(N)(=O)=O", seed=3), seed=5))
    plain = surfalign.Aligner(ref, top=3).align(probe)
    cached = surfalign.Aligner(ref, top=3, many_probes=True).align(probe)
    assert [a.similarity for a in plain] == [a.similarity for a in cached]
    assert all(np.array_equal(a.transform, b.transform) for a, b in zip(plain, cached))


def test_colour_only_weighting_tied_every_pose_at_0_when_only_one_molecule_had_features():
    """A colour-only weighting was refused only when neither molecule had a feature; with
    features on one side alone no pose overlaps any (hexane onto phenol), so every pose
    still scored 0 and ranked by nothing. Refused too, naming the options to set."""
    hexane, phenol = embedded("CCCCCC"), embedded("Oc1ccccc1")
    with pytest.raises(ValueError, match="no colour feature kind .* is on both molecules.*"
                                         "surface_score_weight or volume_score_weight > 0"):
        surfalign.align(phenol, hexane, surface_score_weight=0, volume_score_weight=0)
    # features of one kind on both: scored by the colour alone
    poses = surfalign.align(phenol, embedded("Cc1ccccc1"), surface_score_weight=0,
                            volume_score_weight=0, top=3)
    assert poses and poses[0].similarity > 0


def test_top_k_poses_the_final_score_never_saw_were_returned_with_a_score_of_0():
    """align(top=K) returned, after the poses it had scored, poses whose matching score
    was far below the best: the final score never saw them (no last refinement, no
    surface fit), and they came out with similarity, tversky and every term 0, as if
    they overlapped nothing. Up to K poses are now those the final score ranks."""
    pairs = [("CC(=O)Oc1ccccc1C(=O)O", "CC(=O)Nc1ccc(O)cc1"),     # aspirin, paracetamol
             ("CC(=O)Nc1ccc(O)cc1", "Oc1ccccc1"),                 # paracetamol, phenol
             ("CC(C)Cc1ccc(cc1)C(C)C(=O)O", "COc1ccc2cc(ccc2c1)C(C)C(=O)O")]
    for reference, probe in pairs:
        ref, prb = (surfalign.prepare(embedded(s, seed=7)) for s in (reference, probe))
        poses = surfalign.align(ref, prb, top=10)
        assert poses, (reference, probe)
        for pose in poses:
            assert pose.similarity > 0 and pose.tversky > 0, (reference, probe)
            assert pose.surface_similarity > 0 and pose.volume_similarity > 0
        ranked = [p.similarity for p in poses]
        assert ranked == sorted(ranked, reverse=True)


def test_top_k_given_beside_top_was_overwritten_by_it():
    """align(a, b, top_k=1) ran with top=1's default of the call (or the top given),
    the engine's top_k overwritten without a word, so a benchmark asking for one pose
    per pair measured five. The number of poses has one name in the API."""
    mol = surfalign.prepare(embedded("CCO"))
    for call in (lambda: surfalign.align(mol, mol, top_k=1),
                 lambda: surfalign.Aligner(mol, top=3, top_k=1)):
        with pytest.raises(TypeError, match=r"^the number of poses is top=K here, not the "
                                            r"engine's top_k$"):
            call()
    with pytest.raises(TypeError, match=r"^the number of poses is pose_top=K here"):
        surfalign.multi([mol, mol, mol], top_k=1)


def test_a_misspelt_keyword_listed_every_engine_option_but_not_the_one_meant():
    """align(ref, probe, topp=3) listed the engine's forty options, among which `top`
    (align's own argument) is not, and multi(pivott=...) did the same without `pivot`:
    the caller had to find the typo in the list. The name meant is now said first,
    from the engine's options and the API's own keywords; a name like none says none."""
    mol = embedded("CCO")
    for call, meant in ((lambda: surfalign.align(mol, mol, topp=3), "topp (did you mean top?)"),
                        (lambda: surfalign.prepare(mol, spaceing=1.0),
                         "spaceing (did you mean spacing?)"),
                        (lambda: surfalign.multi([mol, mol], pivott="auto"),
                         "pivott (did you mean pivot?)"),
                        (lambda: surfalign.align(mol, mol, rank_by_tverski=True),
                         "rank_by_tverski (did you mean rank_by_tversky?)")):
        with pytest.raises(TypeError) as caught:
            call()
        assert meant in str(caught.value) and "; the engine knows " in str(caught.value)
    with pytest.raises(TypeError, match=r"option\(s\) xyz; the engine knows"):
        surfalign.align(mol, mol, xyz=1)


def test_score_scores_a_pose_where_it_lies_as_align_scores_its_poses():
    """surfalign.score (ROCS's -scoreonly): the probe where it lies, or moved by a
    transform, with no search and no fit. At align's best pose it gives align's scores
    to the bit; at the probe's own pose the probe is not moved; a copy of the reference
    scores 1."""
    reference = surfalign.prepare(embedded("CC(=O)Nc1ccc(O)cc1"))
    probe = surfalign.prepare(embedded("CC(=O)Nc1ccc(OC)cc1", seed=3))
    (best,) = surfalign.align(reference, probe)
    again = surfalign.score(reference, probe, best.transform)
    for field in ("similarity", "tversky", "surface_similarity", "volume_similarity",
                  "colour_similarity", "score", "rmsd", "n_matched"):
        assert getattr(again, field) == getattr(best, field), field
    here = surfalign.Aligner(reference).score(probe)
    assert np.array_equal(here.transform, np.eye(4)) and here.rank == 1
    assert np.allclose(here.aligned_mol().GetConformer().GetPositions(),
                       probe.source_mol.GetConformer().GetPositions())
    assert here.similarity < best.similarity
    assert surfalign.score(reference, reference).similarity == pytest.approx(1.0)
    with pytest.raises(ValueError, match="4x4"):
        surfalign.score(reference, probe, np.eye(3))


def test_score_took_a_scaling_a_shear_or_a_mirror_for_a_pose():
    """score(ref, probe, diag(2, 2, 2, 1)) scored a molecule of doubled bonds, and
    diag(-1, 1, 1, 1) the probe's mirror image (its enantiomer); a last row other than
    0 0 0 1 was ignored. Only a rigid motion is a pose."""
    reference = surfalign.prepare(embedded("CC(=O)Nc1ccc(O)cc1"))
    shear = np.eye(4)
    shear[0, 1] = 0.3
    tilted = np.eye(4)
    tilted[3, 0] = 1.0
    for t in (np.diag([2.0, 2, 2, 1]), np.diag([-1.0, 1, 1, 1]), shear, tilted):
        with pytest.raises(ValueError, match="not a rigid motion"):
            surfalign.score(reference, reference, t)
    turn = np.eye(4)
    turn[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    assert surfalign.score(reference, reference, turn).similarity < 1.0


def test_align_of_a_file_name_said_only_not_str():
    """surfalign.align(ref, "probes.sdf") said "expected a PreparedMolecule, Molecule or
    RDKit Mol, not str", where screen takes files: it now says how a file is read."""
    mol = embedded("CCO")
    with pytest.raises(TypeError, match=r"not str: a file is read with "
                                        r"surfalign.read_molecule\(path\)"):
        surfalign.align(mol, "probes.sdf")
    with pytest.raises(TypeError, match=r"not list$"):
        surfalign.align(mol, [mol])


def test_a_probe_met_a_prepared_reference_at_the_default_options_and_was_refused():
    """Aligner(surfalign.prepare(ref, spacing=1.0)).score(mol) and align(prepared, mol)
    prepared the probe with the defaults and refused the pair as "prepared with
    different options", though the caller had prepared no probe. A probe not yet
    prepared is prepared as the reference was, unless options are given."""
    reference = surfalign.prepare(embedded("CC(=O)Nc1ccc(O)cc1"), spacing=1.0)
    probe = embedded("CC(=O)Nc1ccc(OC)cc1", seed=3)
    for pose in (surfalign.Aligner(reference).score(probe),
                 surfalign.align(reference, probe)[0], surfalign.score(reference, probe)):
        assert pose.probe.parameters["spacing"] == 1.0
    with pytest.raises(ValueError, match="different options"):
        surfalign.align(reference, surfalign.prepare(probe))     # prepared otherwise


def test_atoms_listed_in_another_order_got_other_points_and_scored_below_1():
    # The bug: the sampling followed the atom order (the frame the mesh is built in took
    # its axes' signs from the first atom listed), so one molecule from two files that
    # list its atoms differently got other points and scored 0.94-1.00 against itself.
    # The surface is now built from the atoms in one canonical order.
    import random
    mol = embedded("CC(=O)Nc1ccc(O)cc1C(=O)OCC", seed=7)
    order = list(range(mol.GetNumAtoms()))
    random.Random(3).shuffle(order)
    shuffled = Chem.RenumberAtoms(mol, order)
    a, b = surfalign.prepare(mol), surfalign.prepare(shuffled)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.normals, b.normals)
    np.testing.assert_array_equal(a.descriptor().point_class, b.descriptor().point_class)
    assert a.area == b.area
    # the same atoms, each named by its own file's index
    np.testing.assert_array_equal(np.asarray(order)[b.nearest_atom], a.nearest_atom)
    # (the volume term sums the heavy atoms in each file's order: equal to rounding)
    assert surfalign.score(a, b).similarity == pytest.approx(1.0, abs=1e-12)
    # the same in the native prepare of coordinates and radii (ses_surface, points)
    sa, sb = surfalign.ses_surface(mol), surfalign.ses_surface(shuffled)
    np.testing.assert_array_equal(sa.vertices, sb.vertices)


@pytest.mark.parametrize("smiles", ["c1ccccc1", "c1ccc2ccccc2c1", "Cc1ccc(C)cc1",
                                    "ClC(Cl)(Cl)Cl"])
def test_symmetric_molecule_moved_got_other_points(smiles):
    # The bug (of the canonical atom order's first version): a molecule whose principal
    # axes are degenerate (benzene, CCl4) or whose skew is symmetric (naphthalene,
    # p-xylene) signed its frame by the first atom in the canonical order, which is by
    # coordinates and so moves with the pose: a rotated copy got a new draw of points.
    # The fallbacks take the atoms in the input's order, which a motion keeps.
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    AllChem.EmbedMolecule(mol, randomSeed=1)
    AllChem.MMFFOptimizeMolecule(mol)          # the symmetric geometry
    a = surfalign.prepare(mol)
    for seed in range(3):
        rot, shift = random_rigid_motion(np.random.default_rng(seed))
        moved = Chem.Mol(mol)
        conf = moved.GetConformer()
        for i, p in enumerate(mol.GetConformer().GetPositions() @ rot.T + shift):
            conf.SetAtomPosition(i, Point3D(*map(float, p)))
        b = surfalign.prepare(moved)
        assert b.n_points == a.n_points
        back = (np.asarray(b.points) - shift) @ rot    # into the unmoved frame
        gap = np.linalg.norm(back[:, None, :] - np.asarray(a.points)[None], axis=2).min(1)
        assert gap.max() < 1e-6, (smiles, seed, gap.max())
