// The one reading of PQR and XYZR lines (atom_files.hpp) that both front ends use: the
// record forms it takes, and the records it refuses with what is wrong.
#include "surfalign/atom_files.hpp"

#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

using namespace surfalign;

namespace {

std::string refusal(const std::string& line) {
  try {
    pqr_atom(line);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(AtomFiles, PqrLinesThatAreNoAtomRecordsGiveNothing) {
  EXPECT_FALSE(pqr_atom("REMARK   1 written by hand"));
  EXPECT_FALSE(pqr_atom("TER"));
  EXPECT_FALSE(pqr_atom(""));
}

TEST(AtomFiles, PqrFieldsColumnsAndFusedSerial) {
  const auto a = pqr_atom("ATOM      1  C1  LIG A   1       1.000   2.000   3.000 -0.1000 1.7000");
  ASSERT_TRUE(a);
  EXPECT_EQ(a->xyz, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(a->charge, -0.1);
  EXPECT_EQ(a->radius, 1.7);
  EXPECT_EQ(a->name, "C1");
  // coordinates that fill their columns and run together: the PDB columns
  const auto fused = pqr_atom("ATOM      2  Cl2 LIG A   1    -101.750-100.000   0.000 -0.1000 1.7500");
  ASSERT_TRUE(fused);
  EXPECT_EQ(fused->xyz, Eigen::Vector3d(-101.75, -100, 0));
  const auto serial = pqr_atom("HETATM12345 O1  LIG     1       0.500   0.000   0.000 -0.5 1.52");
  ASSERT_TRUE(serial);
  EXPECT_EQ(serial->name, "O1");
  EXPECT_EQ(serial->radius, 1.52);
}

// Chain "1" and no charge make ten fields, as a record without a chain has: read from
// the right they put the residue number in x; the PDB columns show a number is missing.
TEST(AtomFiles, PqrNumericChainIdWithoutChargeIsRefusedNotReadWithResidueNumberAsX) {
  EXPECT_EQ(refusal("ATOM      1  C1  LIG 1   5       1.000   2.000   3.000  1.7000"),
            "expected x y z charge radius at the end of the ATOM record (its fields give "
            "x y z = 5 1 2 but the PDB columns 31-54 hold 1 2 3: a number is missing)");
  EXPECT_EQ(refusal("ATOMXX    1  C1  LIG     1       1.000   2.000   3.000  0.0 1.7"),
            "record 'ATOMXX' is neither ATOM nor HETATM");
}

TEST(AtomFiles, XyzrCommentsNumbersAndRefusals) {
  EXPECT_FALSE(xyzr_atom("   # a comment"));
  const auto a = xyzr_atom("1 2 3 1.7  # carbon");
  ASSERT_TRUE(a);
  EXPECT_EQ(a->xyz, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(a->radius, 1.7);
  for (const std::string line : {"0 0 0 1_7", "0 0 0 0x1p0", "0 0 0 1e999", "0 0 0"})
    EXPECT_THROW(xyzr_atom(line), std::invalid_argument) << line;
}

// A record with the right number of fields and a word for a number was refused as
// "11 fields with a chain ID, found 11": the count was never the problem. The refusal
// now names the field that is no number.
TEST(AtomFiles, PqrFieldThatIsNoNumberWasSaidAsAWrongFieldCount) {
  EXPECT_EQ(refusal("ATOM 1 C1 LIG A 1 abc 2.0 3.0 -0.1 1.7"),
            "expected x y z charge radius at the end of the ATOM record (x is 'abc', not a number)");
  EXPECT_EQ(refusal("HETATM 1 C1 LIG 1 1.0 2.0 3.0 -0.1 big"),
            "expected x y z charge radius at the end of the HETATM record (radius is 'big', not a "
            "number)");
  EXPECT_NE(refusal("ATOM 1 C1 LIG A 1 1.0 2.0 3.0 -0.1").find("11 fields with a chain ID, found 10"),
            std::string::npos);
  // a byte that would end or break the message's line is quoted as \xNN
  EXPECT_EQ(refusal("ATOM 1 C1 LIG A 1 1.0 2.0 3.0 0.00\xc2\x85" "00 1.7"),
            "expected x y z charge radius at the end of the ATOM record (charge is "
            "'0.00\\xc2\\x8500', not a number)");
}
