// The engine's boundary (validate.hpp) on the hostile inputs of issue 14: each is
// refused before any work with a message naming the quantity and its range, or gets
// the right answer.
#include "surfalign/points.hpp"
#include "surfalign/ses.hpp"
#include "surfalign/surface.hpp"
#include "surfalign/validate.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

using namespace surfalign;
using Eigen::Vector3d;

namespace {

// The message of the std::invalid_argument that f throws ("" if none).
template <class F>
std::string refusal(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// Three atoms in a bent row, a small molecule whose surface takes milliseconds.
std::vector<Vector3d> three_atoms() { return {{0, 0, 0}, {1.5, 0, 0}, {2.3, 1.2, 0}}; }

}  // namespace

TEST(Validate, CoordinateOf1e308IsRefusedWithItsRange) {
  auto x = three_atoms();
  x[1].x() = 1e308;
  const std::string m = refusal([&] { ses_mesh(x, {1.7, 1.7, 1.7}); });
  EXPECT_TRUE(contains(m, "atom 2")) << m;
  EXPECT_TRUE(contains(m, "1e+308")) << m;
  EXPECT_TRUE(contains(m, "±1e+05 Å")) << m;
}

TEST(Validate, NanOrInfiniteRadiusIsNotCalledNegative) {
  for (double r : {std::nan(""), std::numeric_limits<double>::infinity()}) {
    const std::string m = refusal([&] { SesDistance(three_atoms(), {1.7, r, 1.7}, 1.4); });
    EXPECT_TRUE(contains(m, "atom 2 has a radius that is not a number")) << m;
    EXPECT_FALSE(contains(m, "<= 0")) << m;
  }
  const std::string m = refusal([&] { SesDistance(three_atoms(), {1.7, 1.7, -1}, 1.4); });
  EXPECT_TRUE(contains(m, "atom 3 has radius -1 Å")) << m;
}

TEST(Validate, SphereOfRadius100IsRefusedBeforeMeshing) {
  const std::string m = refusal([] { ses_mesh({Vector3d(0, 0, 0)}, {100.0}); });
  EXPECT_TRUE(contains(m, "radius 100 Å")) << m;
  EXPECT_TRUE(contains(m, "(0, 10] Å")) << m;
}

TEST(Validate, AllRadii001AreRefusedNotMeshedEmpty) {
  const std::string m = refusal([] { ses_mesh(three_atoms(), {0.01, 0.01, 0.01}); });
  EXPECT_TRUE(contains(m, "smaller than the mesh edge")) << m;
  // A small atom inside its neighbour is not on the surface and does not matter.
  const SurfaceMesh s = ses_mesh({Vector3d(0, 0, 0), Vector3d(0.5, 0, 0)}, {1.7, 0.01});
  EXPECT_TRUE(s.closed_manifold);
  EXPECT_NEAR(s.area, 4 * M_PI * 1.7 * 1.7, 0.01 * 4 * M_PI * 1.7 * 1.7);
}

TEST(Validate, ProbeBelowTheMeshEdgeIsRefused) {
  SurfaceOptions o;
  o.probe_radius = 0.05;
  const std::string m = refusal([&] { validate(o); });
  EXPECT_TRUE(contains(m, "probe radius 0.05 Å is below the mesh edge")) << m;
  EXPECT_THROW(ses_mesh(three_atoms(), {1.7, 1.7, 1.7}, o), std::invalid_argument);
  // The bound is the edge: a denser mesh takes the same probe.
  o.vertex_density = 20 * std::pow(mesh_edge_length(20) / 0.05, 2) * 1.01;
  EXPECT_NO_THROW(validate(o));
  o = {};
  o.probe_radius = std::nan("");
  EXPECT_TRUE(contains(refusal([&] { validate(o); }), "probe radius nan Å"));
}

TEST(Validate, AtomFarFromTheOthersIsRefusedWithTheGridSizeBeforeAllocating) {
  // A flat molecule 14 Å across and one atom 9e4 Å from it (as ritonavir with one
  // atom moved, which peaked at 9.6 GB): refused with the grid's size before any of it
  // is allocated.
  std::vector<Vector3d> x;
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) x.emplace_back(0.3 * ((i + j) % 2), 1.5 * i, 1.5 * j);
  x.emplace_back(9e4, 0, 0);
  const std::string m = refusal([&] { ses_mesh(x, std::vector<double>(x.size(), 1.7)); });
  EXPECT_TRUE(contains(m, "the molecule spans 9e+04 x")) << m;
  EXPECT_TRUE(contains(m, "more than the 1e+08 points allowed")) << m;
}

TEST(Validate, TwoAtoms1e5ApartGetTwoSpheres) {
  const SurfaceMesh s = ses_mesh({Vector3d(0, 0, 0), Vector3d(1e5, 0, 0)}, {1.7, 1.7});
  EXPECT_TRUE(s.closed_manifold);
  EXPECT_EQ(s.components, 2);
  EXPECT_NEAR(s.area, 2 * 4 * M_PI * 1.7 * 1.7, 0.005 * 2 * 4 * M_PI * 1.7 * 1.7);
}

TEST(Validate, FiveThousandIdenticalAtomsAreRefusedBeforeTheirNeighbourLists) {
  const std::vector<Vector3d> x(5000, Vector3d(1, 2, 3));
  const std::string m = refusal([&] { SesDistance(x, std::vector<double>(5000, 1.7), 1.4); });
  EXPECT_TRUE(contains(m, "4999 per atom")) << m;
  EXPECT_TRUE(contains(m, "on top of each other")) << m;
}

TEST(Validate, QueriesFarAwayOrNotFiniteDoNotOverflowTheCellKeys) {
  // UBSan: float-to-int overflow in the cache's cell index and the atom hash.
  const SesDistance f(three_atoms(), {1.7, 1.7, 1.7}, 1.4);
  for (double far : {1e7, -1e300}) {
    EXPECT_EQ(f.query_cached(Vector3d(far, 0, 0)).value, 1.4);
    EXPECT_EQ(f.query(Vector3d(0, far, 0)).value, 1.4);
  }
  EXPECT_EQ(f.nearest_atom_cached(Vector3d(1e7, 0, 0)), 2);
}

// The bug: a NaN query found no sphere, so query() read it as open solvent and
// nearest_atom() widened its search for ever. A point with a non-finite coordinate is
// none: every query answers so (ses.hpp).
TEST(Validate, NonFiniteQueryHungOrReadAsSolvent) {
  const SesDistance f(three_atoms(), {1.7, 1.7, 1.7}, 1.4);
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  for (const Vector3d& x : {Vector3d(nan, 0, 0), Vector3d(0, inf, 0), Vector3d(0, 0, -inf)}) {
    for (const surfalign::SesQuery& q : {f.query(x), f.query_cached(x), f.query_sparse(x)}) {
      EXPECT_TRUE(std::isnan(q.value));
      EXPECT_FALSE(q.has_probe);
      EXPECT_EQ(q.atom, -1);
    }
    EXPECT_EQ(f.nearest_atom(x), -1);
    EXPECT_EQ(f.nearest_atom_cached(x), -1);
    Vector3d on, normal;
    EXPECT_FALSE(f.project(x, &on, &normal));
  }
}

TEST(Validate, AtomHashOfAtomsFarApartStaysSmall) {
  // The hash over atoms 2e5 Å apart on three axes: 1e15 cells of 3 Å before the fix.
  const std::vector<Vector3d> x = {{-1e5, -1e5, -1e5}, {1e5, 1e5, 1e5}, {0, 0, 0}};
  const SesDistance f(x, {1.7, 1.7, 1.7}, 1.4);
  EXPECT_NEAR(f.signed_distance(Vector3d(1e5 + 1.7, 1e5, 1e5)), 0.0, 1e-9);
  EXPECT_EQ(f.nearest_atom(Vector3d(-1e5, -1e5, -1e5 + 3)), 0);
}

TEST(Validate, PointOptionsOutOfRange) {
  PointOptions o;
  o.spacing = std::nan("");
  EXPECT_TRUE(contains(refusal([&] { validate(o); }), "point spacing must be a number > 0 Å"));
  o = {};
  o.over_relaxation = 2.0;
  EXPECT_TRUE(contains(refusal([&] { validate(o); }), "over_relaxation must lie in (0, 2)"));
  o = {};
  o.point_density = 0.5;
  o.spacing = -1;  // ignored when the density is given
  EXPECT_NO_THROW(validate(o));
}

TEST(Validate, CoincidentAtomsNameTheFirstPairInIndexOrder) {
  // two close pairs, (1, 4) and (2, 3): the one of the least first atom is named, as the
  // Python reader named it; a non-finite atom on top of another is left to validate_atoms
  const std::vector<Vector3d> xyz = {Vector3d(0, 0, 0), Vector3d(5, 0, 0), Vector3d(-3, 0, 0),
                                     Vector3d(-3, 0.05, 0), Vector3d(5, 0, 0.02),
                                     Vector3d(0, std::nan(""), 0)};
  const auto pair = coincident_atoms(xyz, {"C", "N", "X", "X", "O", "C"});
  ASSERT_TRUE(pair);
  EXPECT_EQ(pair->first, 1u);
  EXPECT_EQ(pair->second, 4u);
  EXPECT_EQ(pair->message, "atoms 2 (N) and 5 (O) are on top of each other (0.020 Å apart, "
                           "less than 0.1 Å)");
  EXPECT_FALSE(coincident_atoms({Vector3d(0, 0, 0), Vector3d(0.1, 0, 0)}));
  EXPECT_EQ(coincident_atoms({Vector3d(0, 0, 0), Vector3d(0, 0, 0)})->message,
            "atoms 1 and 2 are on top of each other (0.000 Å apart, less than 0.1 Å)");
}

TEST(Validate, TooManyAtomsSaysTheCallersOption) {
  EXPECT_EQ(too_many_atoms(1000, kDefaultMaxAtoms, "--max-atoms 1000", "--max-atoms"), "");
  EXPECT_EQ(too_many_atoms(1001, 1000, "max_atoms=1000", "max_atoms"),
            "1001 atoms (hydrogens included), more than max_atoms=1000: surfalign is made for "
            "drug-sized molecules (a protein? raise max_atoms to take it anyway)");
}

TEST(Validate, CoincidentAtomsOf200000IdenticalAtomsAreFoundAtOnceAndFarOnesLeftToValidateAtoms) {
  // every atom on one spot: the first pair at once, not after n² comparisons
  const auto same = coincident_atoms(std::vector<Vector3d>(200000, Vector3d(1, 2, 3)));
  ASSERT_TRUE(same);
  EXPECT_EQ(same->first, 0u);
  EXPECT_EQ(same->second, 1u);
  // atoms beyond any coordinate the engine takes are validate_atoms' to refuse
  EXPECT_FALSE(coincident_atoms({Vector3d(1e300, 0, 0), Vector3d(0, 0, 0), Vector3d(1e300, 0, 0.05)}));
}

TEST(Validate, CoincidentAtomsAreFoundOutToTheEdgeOfTheCoordinatesTaken) {
  // the cells reach ±kMaxCoordinate (they stopped at ±52,429 Å, and every atom beyond
  // shared one plane of cells, compared pair by pair: slow, not wrong, so this checks
  // the answers there): a chain out there, 1.5 Å apart, one atom doubled at its end,
  // and a pair at the corner of the range
  std::vector<Vector3d> chain;
  for (int k = 0; k < 20000; ++k) chain.emplace_back(60000.0 + 1.5 * k, 0.0, 0.0);
  EXPECT_FALSE(coincident_atoms(chain));
  chain.emplace_back(chain.back() + Vector3d(0.0, 0.05, 0.0));
  chain.emplace_back(-99999.9, 99999.9, -99999.9);
  chain.emplace_back(-99999.95, 99999.9, -99999.9);
  const auto found = coincident_atoms(chain);
  ASSERT_TRUE(found);
  EXPECT_EQ(found->first, 19999u);
  EXPECT_EQ(found->second, 20000u);
  chain.erase(chain.begin(), chain.begin() + 20001);
  const auto edge = coincident_atoms(chain);
  ASSERT_TRUE(edge);
  EXPECT_EQ(edge->first, 0u);
  EXPECT_EQ(edge->second, 1u);
}

// surfalign-engine read --threads as a C int and said "expected an integer" of
// 99999999999, where the Python front end said the engine's bound; the rule takes the
// widest count either front end reads, so both say it in the same words.
TEST(Validate, ThreadCountStatesItsBoundOfACountBeyondACInt) {
  const std::string said = refusal([] { thread_count(99999999999LL); });
  EXPECT_TRUE(contains(said, "threads 99999999999: at most " + std::to_string(kMaxThreads)))
      << said;
  EXPECT_EQ(refusal([] { thread_count(std::numeric_limits<long long>::min()); }),
            refusal([] { thread_count(-1); }));
  EXPECT_EQ(thread_count(static_cast<long long>(kMaxThreads)), kMaxThreads);
}
