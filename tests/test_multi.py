"""Multiple alignment (surfalign.multi and `surfalign multi`): a synthetic series with a
known common part (one quinoline core, different substituents, every molecule embedded
from SMILES and put in its own random pose), the JSON contract, bad records and the
output rule."""

import json
import os

import numpy as np
import pytest
from rdkit import Chem
from rdkit.Chem import AllChem
from rdkit.Geometry import Point3D

import surfalign
from conftest import random_rigid_motion, run_surfalign, strict_json

CORE = "c1ccc2ncccc2c1"           # quinoline: no symmetry, so its atoms map one way
SERIES = [("amide", "NC(=O)c1cccc2ncccc12"), ("methylamide", "CNC(=O)c1cccc2ncccc12"),
          ("ester", "CCOC(=O)c1cccc2ncccc12"), ("chloro", "Clc1cccc2ncccc12"),
          ("hydroxyethyl", "OCCc1cccc2ncccc12")]


def embedded_series(seed=11):
    """The series embedded (ETKDG, fixed seed), each in a random rigid pose."""
    rng = np.random.default_rng(seed)
    out = []
    for name, smiles in SERIES:
        mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
        assert AllChem.EmbedMolecule(mol, randomSeed=7) == 0
        rot, shift = random_rigid_motion(rng)
        conf = mol.GetConformer()
        xyz = conf.GetPositions() @ rot.T + shift
        for i, p in enumerate(xyz):
            conf.SetAtomPosition(i, Point3D(*map(float, p)))
        mol.SetProp("_Name", name)
        out.append(mol)
    return out


def core_atoms(mol):
    match = mol.GetSubstructMatch(Chem.MolFromSmarts(CORE))
    assert len(match) == 10
    return list(match)


@pytest.fixture(scope="module")
def series():
    return embedded_series()


@pytest.fixture(scope="module")
def result(series):
    return surfalign.multi(series, threads=1)


def test_multi_superposes_the_common_core(series, result):
    pivot = result.pivot_molecule
    ref = pivot.aligned_xyz()[core_atoms(series[result.pivot])]
    for mol, m in zip(series, result.molecules):
        core = m.aligned_xyz()[core_atoms(mol)]
        rmsd = float(np.sqrt(((core - ref) ** 2).sum(1).mean()))
        assert rmsd < 0.6, (m.name, rmsd)
    assert np.allclose(pivot.transform, np.eye(4))
    assert pivot.score_to_pivot == 1.0
    for m in result.molecules:
        assert 0.0 < m.score_to_consensus <= 1.0
        assert 0.0 < m.score_to_pivot <= 1.0
        r = m.transform[:3, :3]
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.linalg.det(r) > 0


def test_multi_common_region_covers_the_core(series, result):
    """Every molecule's core atoms (a heavy atom counted with its hydrogens) lie under
    the common regions, and its substituent's far end mostly does not."""
    for k, (mol, m) in enumerate(zip(series, result.molecules)):
        under = set()
        for region in result.regions:
            for member in region.members:
                if member.molecule == k:
                    under.update(int(a) for a in member.atoms)
        heavy_under = set()
        for a in under:
            atom = mol.GetAtomWithIdx(a)
            heavy_under.update([n.GetIdx() for n in atom.GetNeighbors()]
                               if atom.GetAtomicNum() == 1 else [a])
        core = set(core_atoms(mol))
        exposed = {a for a in core if a in heavy_under or any(
            n.GetAtomicNum() == 1 for n in mol.GetAtomWithIdx(a).GetNeighbors())}
        assert len(core & heavy_under) >= 0.8 * len(exposed), (m.name, core - heavy_under)
    # the regions are the pivot's points of enough support, with that support
    min_support = result.parameters["min_support"]
    for region in result.regions:
        assert np.all(region.point_support >= min_support - 1e-12)
        assert np.allclose(region.point_support, result.point_support[region.pivot_points])
        assert region.members[0].molecule == result.pivot
    assert result.point_support.max() == 1.0
    assert result.point_support.min() >= 1.0 / len(series) - 1e-12   # the pivot's own


def test_multi_does_not_depend_on_threads(series, result):
    again = surfalign.multi(series, threads=2)
    assert again.pivot == result.pivot
    for a, b in zip(again.molecules, result.molecules):
        assert np.allclose(a.transform, b.transform, atol=1e-9)


def test_multi_pivot_by_name_and_refusals(series):
    chosen = surfalign.multi(series[:3], pivot="ester")
    assert chosen.pivot_molecule.name == "ester"
    with pytest.raises(ValueError, match="no molecule is named 'nitro'"):
        surfalign.multi(series[:3], pivot="nitro")
    with pytest.raises(ValueError, match="at least 2 molecules"):
        surfalign.multi(series[:1])
    with pytest.raises(ValueError, match="min_support"):
        surfalign.multi(series[:2], min_support=1.5)


@pytest.fixture(scope="module")
def series_sdf(tmp_path_factory, series):
    """The series as SDF with one unreadable record in the middle."""
    path = tmp_path_factory.mktemp("multi") / "series.sdf"
    blocks = [Chem.MolToMolBlock(m) + "$$$$\n" for m in series]
    bad = "broken\n  x\n\n  3  2  0  0  0  0  0  0  0  0999 V2000\nM  END\n$$$$\n"
    path.write_text("".join(blocks[:2]) + bad + "".join(blocks[2:]))
    return path


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory, series_sdf):
    out = tmp_path_factory.mktemp("multi_out")
    proc = run_surfalign("multi", series_sdf, "-o", out / "aligned.sdf", "--json",
                         out / "multi.json", "--html", out / "multi.html", "--png",
                         out / "multi.png", "--threads", "1")
    return proc, out


def test_cli_multi_json_contract(cli_run, series_sdf):
    proc, out = cli_run
    assert proc.returncode == 1, proc.stderr        # one bad record, the rest aligned
    doc = strict_json((out / "multi.json").read_text())
    assert list(doc) == ["pivot", "molecules", "regions", "errors", "parameters"]
    assert [m["name"] for m in doc["molecules"]] == [n for n, _ in SERIES]
    assert doc["pivot"] in [n for n, _ in SERIES]
    for m in doc["molecules"]:
        assert set(m) == {"name", "source", "index", "transform", "score_to_pivot",
                          "score_to_consensus", "mean_pair_score", "n_pair_scores"}
        assert m["source"] == str(series_sdf)
        assert np.asarray(m["transform"]).shape == (4, 4)
    assert [m["index"] for m in doc["molecules"]] == [0, 1, 3, 4, 5]
    assert doc["regions"]
    n_mols = len(doc["molecules"])
    for region in doc["regions"]:
        assert set(region) == {"pivot_points", "support", "members"}
        assert len(region["support"]) == len(region["pivot_points"])
        assert all(doc["parameters"]["min_support"] <= s <= 1 for s in region["support"])
        for member in region["members"]:
            assert 0 <= member["molecule"] < n_mols
            assert member["points"] and member["atoms"]
    assert doc["errors"] == [{"source": str(series_sdf), "index": 2, "name": "broken",
                              "message": doc["errors"][0]["message"]}]
    assert doc["parameters"]["pivot"] == "auto"


def test_cli_multi_sdf_holds_the_common_frame(cli_run, series_sdf):
    """The SDF's coordinates are the input's moved by the JSON's transforms, with the
    scores as SD properties."""
    _, out = cli_run
    doc = json.loads((out / "multi.json").read_text())
    placed = [m for m in Chem.SDMolSupplier(str(out / "aligned.sdf"), removeHs=False)]
    given = [m for m in Chem.SDMolSupplier(str(series_sdf), removeHs=False) if m is not None]
    assert len(placed) == len(given) == len(doc["molecules"])
    for mol, src, record in zip(placed, given, doc["molecules"]):
        t = np.asarray(record["transform"])
        expected = src.GetConformer().GetPositions() @ t[:3, :3].T + t[:3, 3]
        assert np.allclose(mol.GetConformer().GetPositions(), expected, atol=1e-3)
        assert mol.GetProp("surfalign_pivot") == doc["pivot"]
        assert float(mol.GetProp("surfalign_score_to_pivot")) == pytest.approx(
            record["score_to_pivot"], abs=1e-5)
        assert float(mol.GetProp("surfalign_score_to_consensus")) == pytest.approx(
            record["score_to_consensus"], abs=1e-5)
        assert mol.GetProp("surfalign_region_atoms")


def test_cli_multi_reports_the_bad_record_once(cli_run):
    proc, out = cli_run
    lines = [l for l in proc.stderr.splitlines() if "record 3 (broken)" in l]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    page = (out / "multi.html").read_text(encoding="utf-8")
    assert "surfalign multi: 5 molecules in the frame of" in page
    assert all(name in page for name, _ in SERIES) and "Plotly" in page
    assert (out / "multi.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "in the frame of" in proc.stdout


def test_cli_multi_output_rule(tmp_path, series_sdf):
    """An output that exists stops the run before any work (exit 2, the file untouched);
    --overwrite replaces it."""
    sdf, js = tmp_path / "aligned.sdf", tmp_path / "multi.json"
    sdf.write_text("mine\n")
    proc = run_surfalign("multi", series_sdf, "-o", sdf, "--json", js)
    assert proc.returncode == 2
    assert "exists" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert sdf.read_text() == "mine\n" and not js.exists()
    proc = run_surfalign("multi", series_sdf, "-o", sdf, "--json", js, "--overwrite",
                         "--quiet", "--threads", "1")
    assert proc.returncode == 1, proc.stderr
    assert sdf.read_text() != "mine\n" and js.exists()


def test_cli_multi_asked_for_a_json_record_it_did_not_need(tmp_path, series_sdf):
    """multi refused to run without --json, which align, screen and every other command
    leave optional: a chemist who wants the series in one SDF had to write a record too.
    --json is optional; when given, the summary lists it among the files written."""
    sdf = tmp_path / "aligned.sdf"
    proc = run_surfalign("multi", series_sdf, "-o", sdf, "--threads", "1")
    assert proc.returncode == 1, proc.stderr           # the series' bad record
    assert os.listdir(tmp_path) == ["aligned.sdf"]
    assert f"aligned:  {sdf}" in proc.stdout and "record:" not in proc.stdout
    js = tmp_path / "multi.json"
    proc = run_surfalign("multi", series_sdf, "-o", sdf, "--json", js, "--overwrite",
                         "--threads", "1")
    assert proc.returncode == 1 and js.exists()
    assert f"record:   {js}" in proc.stdout


def test_cli_multi_usage_errors(tmp_path, series_sdf):
    proc = run_surfalign("multi", series_sdf, "-o", tmp_path / "a.sdf", "--json",
                         tmp_path / "a.json", "--pivot", "nitro")
    assert proc.returncode == 2 and "--pivot nitro" in proc.stderr, proc.stderr
    assert not (tmp_path / "a.sdf").exists() and not (tmp_path / "a.json").exists()
    proc = run_surfalign("multi", series_sdf, "-o", tmp_path / "a.txt", "--json",
                         tmp_path / "a.json")
    assert proc.returncode == 2
    one = tmp_path / "one.sdf"
    one.write_text(series_sdf.read_text().split("$$$$\n")[0] + "$$$$\n")
    proc = run_surfalign("multi", one, "-o", tmp_path / "b.sdf", "--json", tmp_path / "b.json")
    assert proc.returncode == 2 and "at least 2 molecules" in proc.stderr, proc.stderr
    assert not (tmp_path / "b.sdf").exists()


def test_multi_page_called_the_score_to_consensus_a_final_score(result):
    """The page's note said both columns were the final score (similarity); the score to
    consensus is the mean of the shared-surface term against the other molecules. It
    also counted "1 common regions"."""
    from surfalign.html import multi_page
    page = multi_page(result)
    assert "scores are the final score" not in page
    assert "score to consensus: the mean of its shared-surface term" in page
    # the count written with the rule it tests passed whatever the page said; one
    # region, the case that was wrong, is shown for sure
    from dataclasses import replace
    one = multi_page(replace(result, regions=result.regions[:1]))
    assert "1 common region on " in one and "1 common regions" not in one
    if len(result.regions) > 1:
        assert f"{len(result.regions)} common regions on " in page


def test_multi_of_a_file_name_read_it_as_its_characters(tmp_path):
    """multi("series.sdf") took each character as a molecule and said that molecule 1,
    'a str', could not be prepared; a file name is a TypeError saying how to read it."""
    with pytest.raises(TypeError, match=r"multi takes molecules, not a file name "
                                        r"\('series.sdf'\)"):
        surfalign.multi("series.sdf")
    with pytest.raises(TypeError, match="not a file name"):
        surfalign.multi(tmp_path / "series.sdf")


def test_multi_pose_top_of_2_5_was_refused_in_words_naming_another_argument():
    """multi(pose_top=2.5) was told "pose_top must be at least 1" (2.5 is), a numpy
    integer was refused the same way, and the poses per pair reached the engine's check
    under the name `top`; every whole-number check names the argument the caller wrote,
    says whether it is not whole or too small, and takes a numpy integer."""
    two = [Chem.AddHs(Chem.MolFromSmiles(s)) for s in ("CCO", "CCN")]
    for mol in two:
        assert AllChem.EmbedMolecule(mol, randomSeed=7) == 0
    for name in ("pose_top", "all_pairs_max", "neighbours", "max_rounds", "seed"):
        with pytest.raises(TypeError, match=f"^{name} must be a whole number, not 2.5$"):
            surfalign.multi(two, **{name: 2.5})
    with pytest.raises(ValueError, match="^pose_top must be at least 1, not 0$"):
        surfalign.multi(two, pose_top=0)
    with pytest.raises(ValueError, match="^max_rounds must be 0 or more, not -1$"):
        surfalign.multi(two, max_rounds=-1)
    result = surfalign.multi(two, pose_top=np.int64(2), threads=1)
    assert result.parameters["pose_top"] == 2
    for call, name in ((lambda: surfalign.screen(two[0], two, top=-1), "top"),
                       (lambda: surfalign.screen(two[0], two, chunk=0), "chunk")):
        with pytest.raises(ValueError, match=f"^{name} must be "):
            call()


def _three_from_smiles(tmp_path):
    """Three small quinolines embedded from SMILES (fixed seed), as Mols and as an SDF."""
    mols = []
    for name, smiles in (("amide", "NC(=O)c1cccc2ncccc12"), ("chloro", "Clc1cccc2ncccc12"),
                         ("methyl", "Cc1cccc2ncccc12")):
        mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
        assert AllChem.EmbedMolecule(mol, randomSeed=7) == 0
        mol.SetProp("_Name", name)
        mols.append(mol)
    path = tmp_path / "three.sdf"
    path.write_text("".join(Chem.MolToMolBlock(m) + "$$$$\n" for m in mols))
    return mols, path


def test_multi_did_not_say_why_it_chose_its_pivot(tmp_path):
    """multi chose the pivot by each molecule's mean pairwise score and threw the means
    away: the summary said only "in the frame of X", the JSON "pivot": "auto". Each
    molecule keeps its mean and count (the result, the JSON, the SDF), and the summary
    names the pivot with its mean and the next highest; a given pivot is said to be
    given. result.pivot is an index whether a name, an index or "auto" was given."""
    mols, path = _three_from_smiles(tmp_path)
    result = surfalign.multi(mols, threads=1)
    means = [m.mean_pair_score for m in result.molecules]
    assert all(0 < s <= 1 for s in means)
    assert [m.n_pair_scores for m in result.molecules] == [2, 2, 2]     # every pair
    assert isinstance(result.pivot, int) and means[result.pivot] == max(means)
    runner_up = result.runner_up()
    assert runner_up.mean_pair_score == max(s for k, s in enumerate(means)
                                            if k != result.pivot)
    other = next(k for k in range(3) if k != result.pivot)
    given = surfalign.multi(mols, pivot=other, threads=1)
    assert given.pivot == other and given.pivot_molecule.name == mols[other].GetProp("_Name")
    assert [m.mean_pair_score for m in given.molecules] == means   # the same pairs

    js, sdf = tmp_path / "m.json", tmp_path / "m.sdf"
    proc = run_surfalign("multi", path, "-o", sdf, "--json", js, "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    doc = strict_json(js.read_text())
    by_name = {m["name"]: m for m in doc["molecules"]}
    pivot = by_name[doc["pivot"]]
    second = max((m for m in doc["molecules"] if m is not pivot),
                 key=lambda m: m["mean_pair_score"])
    assert all(m["n_pair_scores"] == 2 for m in doc["molecules"])
    assert (f"pivot {doc['pivot']}: the highest mean pairwise similarity "
            f"{pivot['mean_pair_score']:.3f} over 2 pairs (next: {second['name']}, "
            f"{second['mean_pair_score']:.3f})") in proc.stdout
    for mol in Chem.SDMolSupplier(str(sdf), removeHs=False):
        record = by_name[mol.GetProp("_Name")]
        assert float(mol.GetProp("surfalign_mean_pair_score")) == pytest.approx(
            record["mean_pair_score"], abs=1e-5)
        assert int(mol.GetProp("surfalign_n_pair_scores")) == 2

    name = second["name"]
    proc = run_surfalign("multi", path, "-o", sdf, "--overwrite", "--pivot", name,
                         "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    assert (f"pivot {name}: given by --pivot; its mean pairwise similarity "
            f"{second['mean_pair_score']:.3f} over 2 pairs (highest of the others: "
            f"{doc['pivot']}, {pivot['mean_pair_score']:.3f})") in proc.stdout
    proc = run_surfalign("multi", path, "-o", sdf, "--overwrite", "--json", "-",
                         "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    assert strict_json(proc.stdout)["pivot"] == doc["pivot"]    # the JSON alone


def test_multi_png_pivot_hidden_under_the_others(result):
    """The overlay drew every molecule's sticks in one depth order, so the grey pivot
    vanished under a series superposed on it: the pivot is now drawn over all of them
    (its own, highest layer) and the others are translucent."""
    from matplotlib.collections import LineCollection
    from surfalign.pictures import multi_figure
    from surfalign.style import REFERENCE_CARBON
    overlay = multi_figure(result, width=600).axes[1]
    layers = sorted((c for c in overlay.collections if isinstance(c, LineCollection)),
                    key=lambda c: c.get_zorder())
    grey = [bool(np.any(np.all(np.isclose(c.get_colors()[:, :3], REFERENCE_CARBON),
                               axis=1))) for c in layers]
    assert len(layers) == 2 and grey == [False, True], grey
    assert np.all(layers[0].get_colors()[:, 3] < 1.0)
    assert np.all(layers[1].get_colors()[:, 3] == 1.0)


def test_multi_pictures_did_not_tell_the_outliers_apart(result):
    """Every molecule but the pivot was drawn in one cyan, so a series' misplaced
    ligands could not be found in the overlay: those of the lowest scores to the
    consensus (by rank: at most three, and most of a small series left cyan) get
    magenta carbons and are named with their scores, in the PNG and on the page."""
    from matplotlib.collections import LineCollection
    from surfalign.html import multi_page
    from surfalign.pictures import multi_figure
    from surfalign.style import OUTLIER_CARBON
    least = result.least_consistent()
    others = [k for k in range(len(result.molecules)) if k != result.pivot]
    assert len(least) == 2                  # 4 others: two picked out, two left cyan
    scores = [result.molecules[k].score_to_consensus for k in others]
    assert [result.molecules[k].score_to_consensus for k in least] == sorted(scores)[:2]
    fig = multi_figure(result, width=600)
    below = min((c for c in fig.axes[1].collections if isinstance(c, LineCollection)),
                key=lambda c: c.get_zorder())
    assert np.any(np.all(np.isclose(below.get_colors()[:, :3], OUTLIER_CARBON), axis=1))
    caption = next(t.get_text() for t in fig.texts if "magenta carbons" in t.get_text())
    for k in least:
        m = result.molecules[k]
        assert f"{m.name} ({m.score_to_consensus:.2f})" in caption, caption
    page = multi_page(result)
    assert page.count("(magenta: among the lowest)") == len(least)
    two = surfalign.multi(embedded_series()[:2], threads=1)
    assert two.least_consistent() == []


def test_multi_aligned_mol_lacked_the_sd_properties_the_cli_writes(cli_run, series_sdf):
    """MultiMolecule.aligned_mol() gave a Mol without the surfalign_ scores of `surfalign
    multi -o`'s records (and with the pose's own onto the pivot, which the CLI drops):
    it now carries the molecule's, MultipleAlignment.aligned_mol(k) the regions' too,
    the very properties of the CLI's SDF, which is written from it."""
    _, out = cli_run
    records = [m for m in surfalign.read_molecules(series_sdf)
               if isinstance(m, surfalign.Molecule)]
    result = surfalign.multi(records, threads=1)
    written = list(Chem.SDMolSupplier(str(out / "aligned.sdf"), removeHs=False))
    assert len(written) == len(result.molecules)
    for k, (m, w) in enumerate(zip(result.molecules, written)):
        mol = m.aligned_mol()
        own = {n: mol.GetProp(n) for n in mol.GetPropNames() if n.startswith("surfalign_")}
        assert own["surfalign_pivot"] == result.pivot_molecule.name
        assert "surfalign_similarity" not in own       # the pairwise pose's, not the series'
        mol = result.aligned_mol(k)
        full = {n: mol.GetProp(n) for n in mol.GetPropNames() if n.startswith("surfalign_")}
        assert full == {n: w.GetProp(n) for n in w.GetPropNames()
                        if n.startswith("surfalign_")}
        assert set(full) - set(own) == {"surfalign_region_atoms", "surfalign_min_support"}
