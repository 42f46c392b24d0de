"""The engine's SES against the shared references (skipped without ../shared/data):
area and volume of the 13 molecules of ses_reference within 0.5 % at the default
density, and closed 2-manifold meshes on a sample of the 486 CCDC crystal ligands."""

import csv

import numpy as np
import pytest

from conftest import SHARED, shared_path
from surfalign import Molecule, read_molecules, ses_surface

REFERENCE = SHARED / "ses_reference"
CCDC = SHARED / "ccdc_protein_ligand_complexes_2025_ligands" / "ligands"


def reference_rows():
    path = REFERENCE / "reference_values.csv"
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [(r["molecule"], float(r["AREA_REF"]), float(r["VOL_REF"]))
                for r in csv.DictReader(f)]


ROWS = reference_rows()


@pytest.mark.parametrize("name, area_ref, volume_ref", ROWS or
                         [pytest.param("-", 0, 0, marks=pytest.mark.skip(
                             reason="needs ../shared/data/ses_reference"))],
                         ids=[r[0] for r in ROWS] or None)
def test_area_and_volume_within_half_a_percent(name, area_ref, volume_ref):
    (mol,) = read_molecules(shared_path("ses_reference", "molecules", f"{name}.pqr"))
    assert isinstance(mol, Molecule), mol
    s = ses_surface(mol)                       # probe 1.4 Å, 20 vertices per Å²
    assert s.closed_manifold
    area_err = (s.area - area_ref) / area_ref
    volume_err = (s.volume - volume_ref) / volume_ref
    assert abs(area_err) <= 0.005, f"area {s.area:.3f} vs {area_ref} ({100 * area_err:+.3f} %)"
    assert abs(volume_err) <= 0.005, \
        f"volume {s.volume:.3f} vs {volume_ref} ({100 * volume_err:+.3f} %)"
    assert s.max_abs_distance <= 0.01


def ccdc_sample(step=25):
    return sorted(CCDC.glob("*.mol2"))[::step] if CCDC.exists() else []


SAMPLE = ccdc_sample()


@pytest.mark.parametrize("path", SAMPLE or [pytest.param(None, marks=pytest.mark.skip(
    reason="needs ../shared/data/ccdc_protein_ligand_complexes_2025_ligands"))],
    ids=[p.stem for p in SAMPLE] or None)
def test_ccdc_ligand_gives_a_closed_manifold(path):
    shared_path("ccdc_protein_ligand_complexes_2025_ligands", "ligands")
    (mol,) = read_molecules(path)
    assert isinstance(mol, Molecule), mol
    s = ses_surface(mol)
    assert s.closed_manifold, f"{path.name}: not a closed 2-manifold"
    assert s.components >= 1
    assert s.max_abs_distance <= 0.01
    # every edge in exactly two triangles, with opposite directions (orientation)
    f = s.faces.astype(np.int64)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    keys = directed[:, 0] * (s.n_vertices + 1) + directed[:, 1]
    reverse = directed[:, 1] * (s.n_vertices + 1) + directed[:, 0]
    assert len(np.unique(keys)) == len(keys), "a directed edge is used twice"
    assert np.isin(reverse, keys).all(), "an edge with only one triangle"
