// The preparation (prepare.hpp) and the properties rules (properties.hpp) on small
// synthetic molecules: what both front ends rely on.
#include "surfalign/alignment.hpp"
#include "surfalign/prepare.hpp"
#include "surfalign/properties.hpp"
#include "surfalign/surface.hpp"
#include "surfalign/validate.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace {

using surfalign::MoleculeAtoms;

// Ethanol-like: C C O with hydrogens, charges and logP contributions.
MoleculeAtoms small_molecule(double shift = 0.0) {
  MoleculeAtoms m;
  m.xyz = {{0, 0, 0}, {1.52, 0, 0}, {2.0, 1.35, 0}, {2.95, 1.35, 0.1}, {-0.4, 1.0, 0.2},
           {-0.4, -0.5, 0.9}, {-0.4, -0.5, -0.9}};
  for (auto& x : m.xyz) x.x() += shift;
  m.radii = {1.7, 1.7, 1.52, 1.1, 1.1, 1.1, 1.1};
  m.elements = {"C", "C", "O", "H", "H", "H", "H"};
  const auto c = surfalign::element_chemistry(m.elements, m.xyz);
  m.atom_class = c.atom_class;
  m.logp = c.logp;
  m.charges = {-0.1, 0.05, -0.4, 0.3, 0.05, 0.05, 0.05};
  return m;
}

TEST(Prepare, FillsEveryDescriptorField) {
  const auto p = surfalign::prepare(small_molecule());
  const auto& d = p.descriptor;
  const size_t n = d.points.size();
  ASSERT_GT(n, 10u);
  EXPECT_EQ(d.normals.size(), n);
  EXPECT_EQ(d.point_class.size(), n);
  EXPECT_EQ(d.potential.size(), n);
  EXPECT_EQ(d.lipophilicity.size(), n);
  EXPECT_EQ(d.shape_index.size(), n);
  EXPECT_EQ(d.point_area.size(), n);
  EXPECT_EQ(d.atom_xyz.size(), 3u);  // the heavy atoms
  EXPECT_EQ(d.atom_type.size(), 3u);
  EXPECT_EQ(d.ses_atoms.size(), 7u);
  EXPECT_EQ(d.ses_radii.size(), 7u);
  EXPECT_DOUBLE_EQ(d.probe_radius, 1.4);
  EXPECT_NE(d.fingerprint.find(SURFALIGN_VERSION), std::string::npos);
  double area = 0;
  for (double a : d.point_area) area += a;
  EXPECT_NEAR(area, p.area, 1e-6 * p.area);
  surfalign::validate(d, "the molecule");
}

TEST(Prepare, AligningDifferentFingerprintsIsAnError) {
  surfalign::PrepareOptions coarse, fine;
  fine.spacing = 1.5;
  const auto a = surfalign::prepare(small_molecule(), coarse);
  const auto b = surfalign::prepare(small_molecule(), fine);
  surfalign::Aligner aligner(a.descriptor);
  EXPECT_THROW(aligner.align(b.descriptor), std::invalid_argument);
  EXPECT_THROW(aligner.match(b.descriptor, Eigen::Matrix4d::Identity()), std::invalid_argument);
  EXPECT_NO_THROW(aligner.align(surfalign::prepare(small_molecule(2.0), coarse).descriptor));
  auto unmarked = b.descriptor;  // an empty fingerprint is not checked
  unmarked.fingerprint.clear();
  EXPECT_NO_THROW(aligner.match(unmarked, Eigen::Matrix4d::Identity()));
}

// METIS's random generator is process-wide: without the lock around it the points
// differed between one and two threads.
TEST(Prepare, ManyIsTheSameForAnyThreadCount) {
  std::vector<MoleculeAtoms> mols = {small_molecule(), small_molecule(1.0), small_molecule(-3.0)};
  mols[1].xyz[2].y() += 0.3;
  surfalign::PrepareOptions one, two;
  one.threads = 1;
  two.threads = 2;
  const auto a = surfalign::prepare_many(mols, one), b = surfalign::prepare_many(mols, two);
  for (size_t i = 0; i < mols.size(); ++i) {
    ASSERT_TRUE(a[i].error.empty()) << a[i].error;
    const auto &x = a[i].surface.descriptor, &y = b[i].surface.descriptor;
    ASSERT_EQ(x.points.size(), y.points.size());
    for (size_t k = 0; k < x.points.size(); ++k) {
      EXPECT_EQ(x.points[k], y.points[k]);
      EXPECT_EQ(x.shape_index[k], y.shape_index[k]);
      EXPECT_EQ(x.potential[k], y.potential[k]);
    }
  }
}

TEST(Prepare, ManyReportsABadMoleculeAndGoesOn) {
  std::vector<MoleculeAtoms> mols = {small_molecule(), small_molecule()};
  mols[0].radii[1] = -1.0;
  const auto r = surfalign::prepare_many(mols);
  EXPECT_TRUE(r[0].invalid_input);
  EXPECT_NE(r[0].error.find("atom 2"), std::string::npos);
  EXPECT_TRUE(r[1].error.empty());
}

TEST(Prepare, RefusesBadInputWithItsName) {
  auto m = small_molecule();
  m.charges.pop_back();
  EXPECT_THROW(surfalign::prepare(m), std::invalid_argument);
  surfalign::PrepareOptions o;
  o.atom_typing = "bogus";
  EXPECT_THROW(surfalign::prepare(small_molecule(), o), std::invalid_argument);
}

// prepare() had its own words for a bad position or radius ('has radius nan (must be >
// 0)'), the surface and points stages validate_atoms' ('has a radius that is not a
// number'): the same atom is now refused alike by every stage.
TEST(Prepare, WordedABadRadiusUnlikeTheSurfaceStages) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const double r : {nan, -1.0}) {
    auto m = small_molecule();
    m.radii[2] = r;
    std::string surface_stages, prepare_stage;
    try {
      surfalign::validate_atoms(m.xyz, m.radii, surfalign::PrepareOptions{}.probe_radius);
    } catch (const std::invalid_argument& e) {
      surface_stages = e.what();
    }
    try {
      surfalign::prepare(m);
    } catch (const std::invalid_argument& e) {
      prepare_stage = e.what();
    }
    EXPECT_FALSE(surface_stages.empty());
    EXPECT_EQ(prepare_stage, surface_stages);
  }
}

// surface_hydrogens = false -------------------------------------------------------------

// The atoms `order` of m, in that order: small_molecule() with H between the heavy
// atoms (so that an index of the subset is not an index of the input by chance), or a
// subset of it.
MoleculeAtoms reordered(const MoleculeAtoms& m, const std::vector<size_t>& order) {
  MoleculeAtoms r;
  for (size_t i : order) {
    r.xyz.push_back(m.xyz[i]);
    r.radii.push_back(m.radii[i]);
    r.elements.push_back(m.elements[i]);
    r.atom_class.push_back(m.atom_class[i]);
    r.charges.push_back(m.charges[i]);
    r.logp.push_back(m.logp[i]);
  }
  return r;
}

surfalign::PrepareOptions heavy_only() {
  surfalign::PrepareOptions o;
  o.surface_hydrogens = false;
  return o;
}

TEST(PrepareHeavyOnly, IsThePreparationOfTheHeavyAtomsGivenWithoutHydrogens) {
  const MoleculeAtoms with_h = reordered(small_molecule(), {3, 0, 4, 5, 1, 6, 2});
  const auto parent = surfalign::bonded_heavy_atoms(with_h.elements, with_h.xyz);
  // The same heavy atoms alone, each with its H's charge and logP added in input order.
  const std::vector<int32_t> heavy = {1, 4, 6};
  MoleculeAtoms alone = reordered(with_h, {1, 4, 6});
  for (int32_t i : heavy) ASSERT_NE(with_h.elements[static_cast<size_t>(i)], "H");
  for (size_t i = 0; i < with_h.xyz.size(); ++i) {
    if (parent[i] < 0) continue;
    const size_t k = static_cast<size_t>(
        std::find(heavy.begin(), heavy.end(), parent[i]) - heavy.begin());
    alone.charges[k] += with_h.charges[i];
    alone.logp[k] += with_h.logp[i];
  }
  const auto a = surfalign::prepare(with_h, heavy_only());
  const auto b = surfalign::prepare(alone);
  const auto &x = a.descriptor, &y = b.descriptor;
  ASSERT_GT(x.points.size(), 10u);
  EXPECT_EQ(x.points, y.points);  // bit for bit
  EXPECT_EQ(x.normals, y.normals);
  EXPECT_EQ(x.point_area, y.point_area);
  EXPECT_EQ(x.shape_index, y.shape_index);
  EXPECT_EQ(x.point_class, y.point_class);
  EXPECT_EQ(x.potential, y.potential);
  EXPECT_EQ(x.lipophilicity, y.lipophilicity);
  EXPECT_EQ(x.ses_atoms, y.ses_atoms);
  EXPECT_EQ(x.ses_radii, y.ses_radii);
  EXPECT_EQ(x.atom_xyz, y.atom_xyz);
  EXPECT_EQ(x.atom_type, y.atom_type);
  EXPECT_EQ(a.mesh.vertices, b.mesh.vertices);
  EXPECT_EQ(a.mesh.faces, b.mesh.faces);
  EXPECT_EQ(a.area, b.area);
  // the indices are the input's: the subset's index k is input atom heavy[k]
  ASSERT_EQ(a.nearest_atom.size(), b.nearest_atom.size());
  for (size_t i = 0; i < a.nearest_atom.size(); ++i)
    EXPECT_EQ(a.nearest_atom[i], heavy[static_cast<size_t>(b.nearest_atom[i])]);
  ASSERT_EQ(a.mesh_nearest_atom.size(), b.mesh_nearest_atom.size());
  for (size_t v = 0; v < a.mesh_nearest_atom.size(); ++v)
    EXPECT_EQ(a.mesh_nearest_atom[v], heavy[static_cast<size_t>(b.mesh_nearest_atom[v])]);
  EXPECT_EQ(a.surface_atoms, heavy);
  EXPECT_EQ(a.heavy_atoms, heavy);
  EXPECT_EQ(a.atom_class, with_h.atom_class);  // per input atom, H included
}

TEST(PrepareHeavyOnly, NearestAtomsAreInputAtomsAndAllHeavy) {
  const MoleculeAtoms m = reordered(small_molecule(), {3, 0, 4, 5, 1, 6, 2});
  const auto all = surfalign::prepare(m);
  const auto heavy = surfalign::prepare(m, heavy_only());
  auto is_h = [&m](int32_t a) { return m.elements.at(static_cast<size_t>(a)) == "H"; };
  EXPECT_TRUE(std::any_of(all.nearest_atom.begin(), all.nearest_atom.end(), is_h));
  EXPECT_EQ(all.surface_atoms.size(), m.xyz.size());
  // in canonical_atom_order, each named by its input index
  ASSERT_EQ(all.descriptor.ses_atoms.size(), m.xyz.size());
  for (size_t k = 0; k < m.xyz.size(); ++k)
    EXPECT_EQ(all.descriptor.ses_atoms[k], m.xyz[static_cast<size_t>(all.surface_atoms[k])]);
  EXPECT_EQ(all.surface_atoms, surfalign::canonical_atom_order(m.xyz, m.radii));
  for (const auto* v : {&heavy.nearest_atom, &heavy.mesh_nearest_atom}) {
    ASSERT_FALSE(v->empty());
    for (int32_t a : *v) {
      ASSERT_GE(a, 0);
      ASSERT_LT(static_cast<size_t>(a), m.xyz.size());
      EXPECT_FALSE(is_h(a));
    }
  }
  EXPECT_EQ(heavy.descriptor.ses_atoms.size(), 3u);
  EXPECT_EQ(heavy.heavy_atoms, all.heavy_atoms);  // the starts and the volume term's atoms
  EXPECT_EQ(heavy.descriptor.atom_xyz, all.descriptor.atom_xyz);
  EXPECT_EQ(heavy.descriptor.atom_type, all.descriptor.atom_type);
  EXPECT_LT(heavy.area, all.area);
}

// The bug: the sampling followed the atom order (the frame's axes took their signs
// from the first atom listed), so one molecule listed in two orders got other points
// and scored below 1 against itself.
TEST(Prepare, AtomOrderDidNotChangeThePoints) {
  const std::vector<size_t> order = {3, 0, 4, 5, 1, 6, 2};
  for (const bool hydrogens : {true, false}) {
    surfalign::PrepareOptions o;
    o.surface_hydrogens = hydrogens;
    const auto a = surfalign::prepare(small_molecule(), o);
    const auto b = surfalign::prepare(reordered(small_molecule(), order), o);
    EXPECT_EQ(a.descriptor.points, b.descriptor.points);  // to the bit
    EXPECT_EQ(a.descriptor.normals, b.descriptor.normals);
    EXPECT_EQ(a.descriptor.potential, b.descriptor.potential);
    EXPECT_EQ(a.descriptor.point_class, b.descriptor.point_class);
    EXPECT_EQ(a.descriptor.ses_atoms, b.descriptor.ses_atoms);
    ASSERT_EQ(a.nearest_atom.size(), b.nearest_atom.size());
    for (size_t i = 0; i < a.nearest_atom.size(); ++i)  // the same atom, by each input's index
      EXPECT_EQ(static_cast<int32_t>(order[static_cast<size_t>(b.nearest_atom[i])]), a.nearest_atom[i]);
    surfalign::Aligner aligner(a.descriptor);
    EXPECT_DOUBLE_EQ(aligner.refine(b.descriptor, Eigen::Matrix4d::Identity()).similarity, 1.0);
  }
}

// An atom too small for the mesh is named by the input's number, whatever order the
// surface is built in and whichever atoms it leaves out.
TEST(Prepare, TooSmallAtomIsNamedByItsInputNumber) {
  MoleculeAtoms m = small_molecule();
  m.xyz[2] = {2.0, 3.0, 0};   // the O moved out, alone on the surface
  m.radii[2] = 0.05;
  for (const bool hydrogens : {true, false}) {
    surfalign::PrepareOptions o;
    o.surface_hydrogens = hydrogens;
    try {
      surfalign::prepare(m, o);
      ADD_FAILURE() << "accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()).rfind("atom 3 (radius 0.05", 0), 0u) << e.what();
    }
  }
}

TEST(PrepareHeavyOnly, FingerprintDiffersSoAligningAcrossIsAnError) {
  const auto all = surfalign::prepare(small_molecule());
  const auto heavy = surfalign::prepare(small_molecule(2.0), heavy_only());
  EXPECT_NE(all.descriptor.fingerprint, heavy.descriptor.fingerprint);
  EXPECT_NE(heavy.descriptor.fingerprint.find("surface_hydrogens=false"), std::string::npos);
  surfalign::Aligner aligner(all.descriptor);
  EXPECT_THROW(aligner.align(heavy.descriptor), std::invalid_argument);
}

// H2 has no heavy atom to fold into: its atoms stay, so it prepares as with hydrogens.
TEST(PrepareHeavyOnly, HydrogenBondedToNoHeavyAtomStays) {
  MoleculeAtoms h2;
  h2.xyz = {{0, 0, 0}, {0.74, 0, 0}};
  h2.radii = {1.1, 1.1};
  h2.elements = {"H", "H"};
  h2.charges = {0.1, -0.1};
  const auto a = surfalign::prepare(h2), b = surfalign::prepare(h2, heavy_only());
  EXPECT_EQ(a.descriptor.points, b.descriptor.points);
  EXPECT_EQ(a.descriptor.potential, b.descriptor.potential);
  EXPECT_EQ(b.surface_atoms, (std::vector<int32_t>{0, 1}));
  // a stray H 3 Å from the C keeps its place (and charge); the bonded one is folded
  MoleculeAtoms stray;
  stray.xyz = {{0, 0, 0}, {1.09, 0, 0}, {-3.0, 0, 0}};
  stray.radii = {1.7, 1.1, 1.1};
  stray.elements = {"C", "H", "H"};
  stray.charges = {-0.2, 0.1, 0.1};
  std::vector<int32_t> kept = surfalign::prepare(stray, heavy_only()).surface_atoms;
  std::sort(kept.begin(), kept.end());
  EXPECT_EQ(kept, (std::vector<int32_t>{0, 2}));
}

// The point of a heavy-atom methanol surface that lies where the O-H pointed belongs to
// the O, a donor (with hydrogens it is the H's, a polar H).
TEST(PrepareHeavyOnly, DonorClassWhereThePolarHydrogenWas) {
  MoleculeAtoms m;
  m.xyz = {{0, 0, 0}, {1.43, 0, 0}, {1.75, 0.91, 0}, {-0.36, 1.03, 0}, {-0.36, -0.51, 0.89},
           {-0.36, -0.51, -0.89}};
  m.radii = {1.7, 1.52, 1.1, 1.1, 1.1, 1.1};
  m.elements = {"C", "O", "H", "H", "H", "H"};
  const auto c = surfalign::element_chemistry(m.elements, m.xyz);
  m.atom_class = c.atom_class;
  m.logp = c.logp;
  const Eigen::Vector3d o = m.xyz[1], oh = (m.xyz[2] - m.xyz[1]).normalized();
  auto along_oh = [&](const surfalign::PreparedSurface& p) {
    size_t best = 0;
    for (size_t i = 0; i < p.descriptor.points.size(); ++i)
      if ((p.descriptor.points[i] - o).normalized().dot(oh) >
          (p.descriptor.points[best] - o).normalized().dot(oh))
        best = i;
    return best;
  };
  const auto heavy = surfalign::prepare(m, heavy_only());
  const size_t i = along_oh(heavy);
  EXPECT_EQ(heavy.nearest_atom[i], 1);
  EXPECT_TRUE(heavy.descriptor.point_class[i] & surfalign::point_donor);
  const auto all = surfalign::prepare(m);
  EXPECT_EQ(all.descriptor.point_class[along_oh(all)], surfalign::point_polar_h);
}

TEST(Properties, BondedHeavyAtomsIsTheNearestWithinTheCutoff) {
  const std::vector<std::string> e = {"H", "O", "C", "H", "H"};
  const std::vector<Eigen::Vector3d> x = {{0.96, 0, 0}, {0, 0, 0}, {2.5, 0, 0}, {3.59, 0, 0},
                                          {9, 0, 0}};
  EXPECT_EQ(surfalign::bonded_heavy_atoms(e, x), (std::vector<int32_t>{1, -1, -1, 2, -1}));
}

TEST(Prepare, SurfaceAtomIndicesAreThoseAHeavyOnlyPreparationMeshes) {
  const std::vector<std::string> e = {"H", "O", "C", "H", "H"};
  const std::vector<Eigen::Vector3d> x = {{0.96, 0, 0}, {0, 0, 0}, {2.5, 0, 0}, {3.59, 0, 0},
                                          {9, 0, 0}};
  // the H bonded to O and to C leave; the stray H stays
  EXPECT_EQ(surfalign::surface_atom_indices(e, x, false), (std::vector<int32_t>{1, 2, 4}));
  EXPECT_EQ(surfalign::surface_atom_indices(e, x, true), (std::vector<int32_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(surfalign::surface_atom_indices({}, x, false), (std::vector<int32_t>{0, 1, 2, 3, 4}));
  const MoleculeAtoms m = reordered(small_molecule(), {3, 0, 4, 5, 1, 6, 2});
  EXPECT_EQ(surfalign::prepare(m, heavy_only()).surface_atoms,
            surfalign::surface_atom_indices(m.elements, m.xyz, false));
}

TEST(Prepare, SurfaceAtomIndicesTookElementsOfAnotherLengthWithHydrogensOn) {
  // one element for three atoms: with the hydrogens on it returned all three, with them
  // off bonded_heavy_atoms' message, naming a function the caller did not call
  const std::vector<Eigen::Vector3d> x = {{0, 0, 0}, {0.96, 0, 0}, {3, 0, 0}};
  for (bool hydrogens : {true, false}) {
    try {
      surfalign::surface_atom_indices({"O"}, x, hydrogens);
      ADD_FAILURE() << "no error with surface_hydrogens " << hydrogens;
    } catch (const std::invalid_argument& e) {
      EXPECT_STREQ(e.what(),
                   "surface_atom_indices: 1 elements for 3 atoms (one per atom, or none)");
    }
  }
}

TEST(Properties, PqrNamesNaAndFeAreSodiumAndIronNotNitrogenAndFluorine) {
  using surfalign::element_from_atom_name;
  EXPECT_EQ(element_from_atom_name("NA"), "Na");
  EXPECT_EQ(element_from_atom_name("Na"), "Na");
  EXPECT_EQ(element_from_atom_name("FE"), "Fe");
  EXPECT_EQ(element_from_atom_name("Fe1"), "Fe");
  EXPECT_EQ(element_from_atom_name("N1"), "N");
  EXPECT_EQ(element_from_atom_name("CA"), "C");
  EXPECT_EQ(element_from_atom_name("1HB"), "H");
  EXPECT_EQ(element_from_atom_name("CL3"), "Cl");
  EXPECT_EQ(element_from_atom_name("42"), "X");
}

TEST(Properties, BondedHydrogenOnOneCutoff) {
  const std::vector<std::string> e = {"O", "H", "S", "H", "C", "H"};
  const std::vector<Eigen::Vector3d> x = {{0, 0, 0}, {0.96, 0, 0}, {10, 0, 0}, {11.34, 0, 0},
                                          {20, 0, 0}, {21.09, 0, 0}};
  const auto c = surfalign::element_chemistry(e, x);
  EXPECT_EQ(c.atom_class[1], surfalign::point_polar_h);  // O-H
  EXPECT_EQ(c.atom_class[3], surfalign::point_polar_h);  // S-H at its bond length
  EXPECT_EQ(c.atom_class[5], surfalign::point_apolar);   // C-H
}

TEST(Properties, BondedHeavyAtomsTookAThiolHAtItsBondLengthForAStrayH) {
  // S-H 1.34 Å (H2S, methanethiol; MMFF 1.341), P-H 1.42, Si-H 1.48: a 1.3 Å cutoff
  // bonded none of them, so a thiol's H stayed in a heavy-atom surface and was apolar
  const std::vector<std::string> e = {"S", "H", "P", "H", "Si", "H", "H"};
  const std::vector<Eigen::Vector3d> x = {{0, 0, 0},   {1.34, 0, 0}, {10, 0, 0}, {11.42, 0, 0},
                                          {20, 0, 0},  {21.48, 0, 0}, {30, 0, 0}};
  EXPECT_EQ(surfalign::bonded_heavy_atoms(e, x), (std::vector<int32_t>{-1, 0, -1, 2, -1, 4, -1}));
  EXPECT_EQ(surfalign::element_chemistry(e, x).atom_class[1], surfalign::point_polar_h);
}

TEST(Properties, ShapeIndexOfASphereIsACap) {
  std::vector<Eigen::Vector3d> x, n;
  for (int i = 0; i < 2000; ++i) {  // a Fibonacci sphere of radius 2
    const double z = 1 - (i + 0.5) / 1000.0, r = std::sqrt(1 - z * z), phi = i * 2.39996323;
    n.emplace_back(r * std::cos(phi), r * std::sin(phi), z);
    x.push_back(2.0 * n.back());
  }
  const auto s = surfalign::shape_index({x[10], x[700]}, {n[10], n[700]}, x, n, 1.5);
  EXPECT_GT(s[0], 0.99);
  EXPECT_GT(s[1], 0.99);
}

}  // namespace
