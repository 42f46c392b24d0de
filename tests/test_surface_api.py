"""The Python API of the surface stage: ses_surface on a Molecule or on arrays, the
Surface it returns, its PLY, and the engine's errors as Python exceptions."""

import math

import numpy as np
import pytest

from conftest import DATA, mesh_area, read_ply
import surfalign
from surfalign import Surface, read_molecule, ses_signed_distance, ses_surface


def test_package_api():
    assert surfalign.__version__[0].isdigit()
    for name in ("read_molecules", "read_molecule", "Molecule", "Surface", "ses_surface",
                 "InputError", "RecordError"):
        assert hasattr(surfalign, name), name


def test_one_sphere_from_arrays():
    s = ses_surface(np.zeros((1, 3)), [1.7])
    assert isinstance(s, Surface)
    assert s.area == pytest.approx(4 * math.pi * 1.7 ** 2, rel=5e-3)
    assert s.closed_manifold and s.components == 1 and s.cavities == 0
    assert s.vertices.shape == (s.n_vertices, 3) and s.normals.shape == s.vertices.shape
    assert s.faces.shape == (s.n_triangles, 3) and s.faces.dtype == np.int32
    assert s.nearest_atom.shape == (s.n_vertices,) and set(s.nearest_atom.tolist()) == {0}
    assert s.min_angles.shape == (s.n_triangles,)
    assert s.area == pytest.approx(mesh_area(s.vertices, s.faces), rel=1e-9)
    # about 20 vertices per Å² by default
    assert 15 < s.n_vertices / s.area < 25
    d = ses_signed_distance(np.zeros((1, 3)), s.vertices, [1.7])
    assert np.abs(d).max() <= 0.01


def test_molecule_surface_nearest_atoms_and_ply(tmp_path):
    mol = read_molecule(DATA / "two_records.mol2")          # ethanol, with hydrogens
    s = ses_surface(mol, probe_radius=1.4, vertex_density=10.0)
    assert s.closed_manifold and s.probe_radius == 1.4 and s.vertex_density == 10.0
    assert 0 <= s.nearest_atom.min() and s.nearest_atom.max() < mol.n_atoms
    # every vertex lies on the vdW sphere of its nearest atom, or outside all of them
    gap = np.linalg.norm(s.vertices - mol.xyz[s.nearest_atom], axis=1) \
        - mol.radii[s.nearest_atom]
    assert gap.min() > -0.01
    path = tmp_path / "ethanol.ply"
    colors = np.full((s.n_vertices, 3), 200, dtype=np.uint8)
    s.write_ply(str(path), colors)
    header, v, faces = read_ply(path)
    assert "property uchar red" in header
    assert np.array_equal(faces, s.faces)
    assert np.allclose(v["x"], s.vertices[:, 0], atol=1e-4)
    assert set(v["red"].tolist()) == {200.0}
    stats = s.min_angle_stats()
    assert stats["min"] == pytest.approx(float(s.min_angles.min()))


def test_pose_invariance_of_the_area():
    mol = read_molecule(DATA / "two_records.mol2")
    a = ses_surface(mol, vertex_density=10.0)
    t = np.radians(40.0)
    r = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    b = ses_surface(mol.xyz @ r.T + [5.0, -3.0, 2.0], mol.radii, vertex_density=10.0)
    assert b.area == pytest.approx(a.area, rel=1e-3)
    assert b.volume == pytest.approx(a.volume, rel=1e-3)


@pytest.mark.parametrize("xyz, radii", [
    (np.zeros((0, 3)), []),                       # empty
    (np.array([[np.nan, 0.0, 0.0]]), [1.7]),      # not finite
    (np.zeros((1, 3)), [0.0]),                    # radius <= 0
])
def test_engine_refuses_bad_input_with_value_error(xyz, radii):
    with pytest.raises(ValueError):
        ses_surface(xyz, radii)


def test_probe_radius_out_of_range_is_refused_by_the_engine():
    with pytest.raises(ValueError):
        ses_surface(np.zeros((1, 3)), [1.7], probe_radius=-1.0)


def test_engine_errors_reach_python_through_one_translator():
    # bad input -> ValueError with the engine's sentence; nanobind's own argument
    # checks still raise TypeError (the translator passes them through)
    from surfalign import _engine
    with pytest.raises(ValueError, match=r"probe radius -1 Å: it must be a number in \(0, 10\] Å"):
        _engine.ses_mesh(np.zeros((1, 3)), np.array([1.5]), probe_radius=-1.0)
    with pytest.raises(TypeError, match="incompatible function arguments"):
        _engine.ses_mesh("not coordinates", np.array([1.5]))


def test_ses_surface_of_a_record_that_failed_to_read_complained_of_missing_radii(tmp_path):
    """read_molecules yields a RecordError for a bad record; ses_surface(that) said
    "ses_surface(xyz, radii): radii are needed with coordinates" instead of why the
    record failed, which prepare() says (InputError)."""
    from surfalign.chem import InputError
    empty = tmp_path / "empty.sdf"
    empty.write_text("")
    (record,) = surfalign.read_molecules(str(empty))
    for call in (lambda: ses_surface(record),
                 lambda: ses_signed_distance(record, np.zeros((1, 3)))):
        with pytest.raises(InputError, match="empty.sdf: empty file"):
            call()


def test_ses_surface_of_an_rdkit_mol_asked_for_radii():
    """ses_surface(mol) of an RDKit Mol said radii were needed with coordinates, while
    prepare() takes the same Mol; it is read as prepare() reads it."""
    from rdkit import Chem
    from rdkit.Chem import AllChem
    mol = Chem.AddHs(Chem.MolFromSmiles("CCO"))
    AllChem.EmbedMolecule(mol, randomSeed=5)
    molecule = surfalign.Molecule.from_rdkit(mol)
    expected = surfalign.ses_surface(molecule)
    for given in (mol, surfalign.prepare(mol)):
        surface = surfalign.ses_surface(given)
        assert surface.area == expected.area and surface.n_vertices == expected.n_vertices
    point = molecule.xyz[:1] + [[10.0, 0.0, 0.0]]
    assert surfalign.ses_signed_distance(mol, point) == \
        surfalign.ses_signed_distance(molecule, point)


def test_a_misspelt_option_of_ses_surface_or_points_was_a_page_of_array_types():
    """nanobind's TypeError for an unknown keyword lists every argument's array type
    and names no option; the one-line error names it."""
    xyz, radii = np.zeros((1, 3)), np.array([1.7])
    with pytest.raises(TypeError, match=r"^ses_surface: unknown option\(s\) prob_radius "
                                        r"\(did you mean probe_radius\?\); the engine knows "
                                        r"max_offset, probe_radius,"):
        ses_surface(xyz, radii, prob_radius=1.2)
    surface = ses_surface(xyz, radii, vertex_density=5.0)
    for call in (lambda: surface.points(spacng=1.0),
                 lambda: surfalign.uniform_points(surface, spacing=2.0, max_iteration=3)):
        with pytest.raises(TypeError, match=r"^uniform_points: unknown option\(s\) "
                                            r"(spacng|max_iteration) \(did you mean "
                                            r"(spacing|max_iterations)\?\); the engine knows"):
            call()
    assert surface.points(spacing=2.0, max_iterations=3).n_points > 0


def test_engine_keywords_were_read_by_parsing_nanobind_s_signature_text():
    """ses_surface and uniform_points checked their options against names parsed out of
    the text nanobind writes for a signature (__nb_signature__), which a nanobind release
    may word otherwise. The binding exports each checked function's keywords with their
    defaults (surface_defaults, points_defaults, as prepare_defaults for prepare): each
    default given by name gives what no option gives, and every SurfaceOptions field
    surface_defaults lists is an option of ses_surface (max_offset was refused)."""
    from surfalign import _engine
    points, surface_options = _engine.points_defaults(), _engine.surface_defaults()
    assert set(points) == {"spacing", "point_density", "max_iterations", "seed",
                           "tolerance", "over_relaxation", "init"}
    prepare = surfalign.prepare_defaults()      # its points options are PointOptions'
    assert (points["spacing"], points["seed"], points["max_iterations"]) == \
        (prepare["spacing"], prepare["seed"], prepare["relaxation_iterations"])
    xyz, radii = np.array([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0]]), np.array([1.7, 1.5])
    plain = ses_surface(xyz, radii)
    given = ses_surface(xyz, radii, **surface_options)
    assert np.array_equal(plain.vertices, given.vertices)
    coarse = ses_surface(xyz, radii, vertex_density=5.0)
    explicit = {k: v for k, v in points.items() if k != "point_density"}
    assert np.array_equal(surfalign.uniform_points(coarse).positions,
                          surfalign.uniform_points(coarse, **explicit).positions)
    with pytest.raises(TypeError, match="the engine knows " + ", ".join(sorted(points))):
        surfalign.uniform_points(coarse, tolerence=0.1)


def test_surface_points_and_prepare_had_other_point_defaults_and_neither_said_so():
    """Surface.points / uniform_points start from METIS with the points stage's
    tolerance, prepare from farthest points with a tighter one: two stages with their
    own defaults on purpose (prepare.hpp), which no docstring said. Each says which it
    uses and points at the other, and the recipe given gives prepare's points."""
    from rdkit import Chem
    from rdkit.Chem import AllChem
    from surfalign import _engine
    from surfalign.align import prepare_defaults
    for doc in (surfalign.uniform_points.__doc__, Surface.points.__doc__):
        assert "METIS" in doc and "farthest-point" in doc and "prepare_defaults()" in doc
    assert "uniform_points" in prepare_defaults.__doc__
    stage, prep = _engine.points_defaults(), surfalign.prepare_defaults()
    assert (stage["init"], prep["init"]) == ("metis", "farthest_point")
    assert prep["tolerance"] < stage["tolerance"]
    mol = Chem.AddHs(Chem.MolFromSmiles("CC(=O)Nc1ccc(O)cc1"))
    assert AllChem.EmbedMolecule(mol, randomSeed=7) == 0
    surface = ses_surface(mol, vertex_density=prep["vertex_density"])
    points = surface.points(prep["spacing"], init=prep["init"], tolerance=prep["tolerance"],
                            over_relaxation=prep["over_relaxation"], seed=prep["seed"],
                            max_iterations=prep["relaxation_iterations"])
    assert np.array_equal(points.positions, surfalign.prepare(mol).points)
