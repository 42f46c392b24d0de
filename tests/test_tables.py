"""Results as pandas DataFrames (surfalign.to_pandas): the table holds what the files
hold (a screen's SCORES.csv, an alignment's JSON record, multi's molecules), a failed
molecule reads <NA>, not a score, and anything else is refused by name. Small
molecules embedded from SMILES."""

import csv

import numpy as np
import pytest
from rdkit import Chem

import surfalign
from surfalign.screen import CSV_COLUMNS

from test_screen import embedded, write_sdf

pandas = pytest.importorskip("pandas", reason="pandas is in the test extra (make test)")


@pytest.fixture(scope="module")
def screened(tmp_path_factory):
    """A screen of five small molecules onto toluene."""
    d = tmp_path_factory.mktemp("tables")
    query = write_sdf(d / "query.sdf", [embedded("Cc1ccccc1", "query_toluene", seed=3)])
    mols = [embedded(s, n) for n, s in (("toluene", "Cc1ccccc1"), ("phenol", "Oc1ccccc1"),
                                        ("ethanol", "CCO"), ("propane", "CCC"),
                                        ("acetamide", "CC(N)=O"))]
    library = write_sdf(d / "library.sdf", mols)
    result = surfalign.screen(str(query), str(library), threads=1)
    return d, query, library, result


def test_screen_table_is_its_scores_csv(screened, tmp_path):
    d, query, library, result = screened
    frame = result.to_pandas()
    assert list(frame.columns) == ["order", *CSV_COLUMNS]
    assert len(frame) == len(result.hits) == 5
    assert list(frame["name"]) == [h.name for h in result.hits]
    assert list(frame["rank"]) == [1, 2, 3, 4, 5]
    assert frame["similarity"].is_monotonic_decreasing
    scores = tmp_path / "scores.csv"
    from surfalign.cli import main
    assert main(["screen", str(query), str(library), "-o", str(tmp_path / "hits.sdf"),
                 "--scores", str(scores), "--threads", "1", "--quiet"]) == 0
    with open(scores, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["name"] for r in rows] == list(frame["name"])
    for row, (_, line) in zip(rows, frame.iterrows()):
        assert float(row["similarity"]) == pytest.approx(line["similarity"], abs=1e-6)
        assert int(row["conformer"]) == line["conformer"]
    assert surfalign.to_pandas(result.hits).equals(frame)


def test_screen_table_failed_molecule_is_na_not_zero():
    """A molecule that failed has no score: its rank and conformer are missing (<NA>),
    its scores NaN, which a sort or a mean leaves out, not zeros; no pose is an empty
    table."""
    hits = [surfalign.Hit(order=0, name="good", source="lib.sdf", index=0, n_conformers=1,
                          conformer=0, query_conformer=0, similarity=0.5, rank=1),
            surfalign.Hit(order=1, name="bad", source="lib.sdf", index=1,
                          error="no radius for element Xe")]
    frame = surfalign.to_pandas(hits)
    assert str(frame["rank"].dtype) == "Int64" and frame["rank"].isna().tolist() == [False, True]
    assert frame["similarity"].isna().tolist() == [False, True]
    assert frame["conformer"].isna().tolist() == [False, True]
    assert frame["similarity"].mean() == 0.5
    assert frame.loc[1, "error"] == "no radius for element Xe"
    assert surfalign.to_pandas([]).empty


def test_alignment_table_is_its_json_records():
    ref = embedded("c1ccc2ccccc2c1", "naphthalene", seed=1)
    probe = embedded("Cc1ccccc1", "toluene", seed=2)
    poses = surfalign.align(ref, probe, top=3)
    frame = surfalign.to_pandas(poses)
    assert len(frame) == len(poses) >= 1
    assert list(frame["rank"]) == [a.rank for a in poses]
    record = poses[0].to_dict(matched=False)
    assert "transform" not in frame.columns and "matched" not in frame.columns
    assert set(frame.columns) == set(record) - {"transform"}
    for key in ("similarity", "tversky", "score", "rmsd", "n_matched"):
        assert frame.loc[0, key] == pytest.approx(record[key])
    assert frame.loc[0, "probe_name"] == "toluene"


def test_multi_table_is_its_json_molecules():
    from test_multi import embedded_series
    from surfalign.cli.multi import document
    series = embedded_series()[:3]
    result = surfalign.multi(series, threads=1)
    frame = result.to_pandas()
    assert list(frame["name"]) == [m.name for m in result.molecules]
    assert frame["pivot"].tolist() == [k == result.pivot for k in range(3)]
    records = document(result, [], {})["molecules"]
    for record, (_, line) in zip(records, frame.iterrows()):
        assert record["name"] == line["name"] and record["index"] == line["index"]
        assert record["score_to_pivot"] == pytest.approx(line["score_to_pivot"], abs=1e-6)
        assert record["n_pair_scores"] == line["n_pair_scores"]
        assert np.asarray(record["transform"]).shape == (4, 4)


def test_to_pandas_refuses_what_it_cannot_tabulate():
    mol = Chem.MolFromSmiles("CCO")
    with pytest.raises(TypeError, match="not Mol"):
        surfalign.to_pandas([mol])
