#include "lidar/pcd_io.h"

#include <gtest/gtest.h>

#include <fstream>
#include <limits>

#include "sim/base/error.h"
#include "tests/error_text.h"

namespace codiff::lidar {
namespace {

PointCloud Sample() {
  PointCloud c;
  c.Add(1.5f, -2.25f, 0.125f, 0.5f, 3, 0.01f, 7);
  c.Add(-100.123456f, 55.5f, -1.9f, 0.0312f, 63, 0.0999f, -5);
  c.Add(1e-7f, 3.0e5f, 42.0f, 1.0f, 0, 0.0f, 0);
  return c;
}

void ExpectEqual(const PointCloud& a, const PointCloud& b) {
  EXPECT_EQ(a.x, b.x);
  EXPECT_EQ(a.y, b.y);
  EXPECT_EQ(a.z, b.z);
  EXPECT_EQ(a.intensity, b.intensity);
  EXPECT_EQ(a.ring, b.ring);
  EXPECT_EQ(a.time, b.time);
  EXPECT_EQ(a.label, b.label);
}

TEST(Pcd, BinaryAndAsciiRoundTripExactly) {
  for (const PcdEncoding encoding : {PcdEncoding::kBinary, PcdEncoding::kAscii}) {
    PcdWriteOptions options;
    options.encoding = encoding;
    const std::string path = testing::TempDir() + "/round_trip.pcd";
    WritePcd(path, Sample(), options);
    ExpectEqual(ReadPcd(path), Sample());
  }
}

TEST(Pcd, OptionalFieldsCanBeLeftOutAndReadBackAsZero) {
  PcdWriteOptions options;
  options.ring = options.time = options.label = false;
  const PointCloud back = DecodePcd(EncodePcd(Sample(), options), "mem");
  EXPECT_EQ(back.x, Sample().x);
  EXPECT_EQ(back.label, std::vector<std::int32_t>(3, 0));
  EXPECT_NE(EncodePcd(Sample(), options).find("FIELDS x y z intensity\n"), std::string::npos);
}

TEST(Pcd, ReadsForeignFieldOrderAndTypes) {
  const std::string text =
      "VERSION 0.7\nFIELDS intensity x extra y z\nSIZE 4 4 2 4 4\nTYPE F F U F F\n"
      "COUNT 1 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n"
      "0.5 1 9 2 3\n0.25 -1 9 -2 -3\n";
  const PointCloud c = DecodePcd(text, "foreign.pcd");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c.x[1], -1.0f);
  EXPECT_EQ(c.z[0], 3.0f);
  EXPECT_EQ(c.intensity[1], 0.25f);
}

std::string ErrorOf(const std::string& bytes) {
  return ErrorText([&] { DecodePcd(bytes, "bad.pcd"); });
}

TEST(Pcd, MalformedFilesNameTheProblem) {
  const std::string header =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n"
      "POINTS 2\n";
  EXPECT_EQ(ErrorOf(header + "DATA ascii\n1 2 3\n"),
            "bad.pcd: PCD body has 1 rows but POINTS is 2");
  EXPECT_EQ(ErrorOf(header + "DATA ascii\n1 2 3\n4 5 6\n7 8 9\n"),
            "bad.pcd: PCD body has more rows than POINTS 2");
  EXPECT_EQ(ErrorOf(header + "DATA ascii\n1 2 3\n4 five 6\n"),
            "bad.pcd: PCD row 2: expected 3 numbers");
  EXPECT_EQ(ErrorOf(header + "DATA binary\n" + std::string(20, '\0')),
            "bad.pcd: PCD body has 20 bytes but the header promises 2 points of 12 bytes");
  EXPECT_EQ(ErrorOf(header + "DATA binary_compressed\n"),
            "bad.pcd:9: PCD header: DATA 'binary_compressed' is not supported (ascii or binary)");
  EXPECT_EQ(
      ErrorOf(
          "VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nWIDTH 0\nHEIGHT 1\nPOINTS 0\nDATA ascii\n"),
      "bad.pcd:8: PCD header: needs fields x, y and z");
  EXPECT_EQ(ErrorOf("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nHEIGHT 1\nPOINTS "
                    "2\nDATA ascii\n"),
            "bad.pcd:8: PCD header: WIDTH x HEIGHT differs from POINTS");
  EXPECT_EQ(ErrorOf("VERSION 0.7\nFIELDS x y z\n"),
            "bad.pcd:2: PCD header: ends before its DATA line");
}

TEST(Pcd, AbsurdPointCountsAreErrorsNotAllocations) {
  const std::string header =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1000000000000\nHEIGHT 1\n"
      "POINTS 1000000000000\n";
  EXPECT_EQ(ErrorOf(header + "DATA ascii\n1 2 3\n"),
            "bad.pcd: PCD body has 1 rows but POINTS is 1000000000000");
  EXPECT_EQ(ErrorOf(header + "DATA binary\n" + std::string(12, '\0')),
            "bad.pcd: PCD body has 12 bytes but the header promises 1000000000000 points of 12 "
            "bytes");
  EXPECT_EQ(ErrorOf("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 4294967296\n"
                    "HEIGHT 4294967296\nPOINTS 0\nDATA ascii\n"),
            "bad.pcd:8: PCD header: WIDTH x HEIGHT differs from POINTS");
}

TEST(Pcd, UnsupportedFieldSizesAreNamed) {
  EXPECT_EQ(ErrorOf("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 3\nTYPE F F F\nWIDTH 0\nHEIGHT 1\n"
                    "POINTS 0\nDATA ascii\n"),
            "bad.pcd:8: PCD header: field 'z': TYPE F SIZE 3 is not supported (F 4|8, U or I "
            "1|2|4)");
}

TEST(Pcd, NonFiniteCoordinatesAreErrors) {
  const std::string header =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 2\n";
  EXPECT_EQ(ErrorOf(header + "DATA ascii\n1 2 3\n4 nan 6\n"),
            "bad.pcd: PCD point 2 has a non-finite coordinate (4, nan, 6); expected a dense cloud "
            "of finite x y z");
  PointCloud cloud;
  cloud.Add(1, 2, std::numeric_limits<float>::infinity(), 0, 0, 0, 0);
  EXPECT_NE(ErrorOf(EncodePcd(cloud)).find("PCD point 1 has a non-finite coordinate"),
            std::string::npos);
}

// Regression (found by tests/fuzz/pcd_fuzz): ring, label and a packed rgb were cast from the
// parsed double unchecked, undefined behaviour for NaN or values their integer type cannot hold.
TEST(Pcd, IntegerFieldsOutsideTheirTypeAreErrors) {
  const std::string rgb =
      "VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nWIDTH 1\nHEIGHT 1\nPOINTS 1\n"
      "DATA ascii\n";
  EXPECT_EQ(ErrorOf(rgb + "1 2 3 55555555555555555555555723723\n"),
            "bad.pcd: PCD point 1: 'rgb' is 5.55556e+28, outside the range of its integer type");
  EXPECT_EQ(ErrorOf(rgb + "1 2 3 -1\n"),
            "bad.pcd: PCD point 1: 'rgb' is -1, outside the range of its integer type");
  EXPECT_EQ(DecodePcd(rgb + "1 2 3 16711680\n", "ok.pcd").intensity[0], 1.0f);
  const std::string ascii =
      "VERSION 0.7\nFIELDS x y z ring label\nSIZE 4 4 4 4 4\nTYPE F F F U F\nWIDTH 1\n"
      "HEIGHT 1\nPOINTS 1\nDATA ascii\n";
  EXPECT_EQ(ErrorOf(ascii + "1 2 3 70000 0\n"),
            "bad.pcd: PCD point 1: 'ring' is 70000, outside the range of its integer type");
  EXPECT_EQ(ErrorOf(ascii + "1 2 3 7 nan\n"),
            "bad.pcd: PCD point 1: 'label' is nan, outside the range of its integer type");
  std::string binary =
      "VERSION 0.7\nFIELDS x y z ring\nSIZE 4 4 4 4\nTYPE F F F U\nWIDTH 1\nHEIGHT 1\n"
      "POINTS 1\nDATA binary\n";
  const float xyz[3] = {1, 2, 3};
  const std::uint32_t ring = 65536;
  binary.append(reinterpret_cast<const char*>(xyz), sizeof(xyz));
  binary.append(reinterpret_cast<const char*>(&ring), sizeof(ring));
  EXPECT_EQ(ErrorOf(binary),
            "bad.pcd: PCD point 1: 'ring' is 65536, outside the range of its integer type");
}

}  // namespace
}  // namespace codiff::lidar
