// The preparation (prepare.hpp) and the properties rules (properties.hpp) on small
// synthetic molecules: what both front ends rely on.
#include "surfalign/prepare.hpp"
#include "surfalign/properties.hpp"

#include <gtest/gtest.h>

#include <cmath>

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
  const std::vector<Eigen::Vector3d> x = {{0, 0, 0}, {0.96, 0, 0}, {10, 0, 0}, {11.29, 0, 0},
                                          {20, 0, 0}, {21.09, 0, 0}};
  const auto c = surfalign::element_chemistry(e, x);
  EXPECT_EQ(c.atom_class[1], surfalign::point_polar_h);  // O-H
  EXPECT_EQ(c.atom_class[3], surfalign::point_polar_h);  // S-H within 1.3 Å
  EXPECT_EQ(c.atom_class[5], surfalign::point_apolar);   // C-H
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
