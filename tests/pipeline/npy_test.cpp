// The .npy reader on files built byte by byte as numpy.lib.format writes them, and on hostile
// ones: each refused with one line naming the file and what was expected.
#include "pipeline/npy.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "sim/base/error.h"
#include "tests/error_text.h"

namespace codiff::pipeline {
namespace {

// A .npy file: magic, version, header length (2 bytes for 1.0, 4 for 2.0 and 3.0), the header
// padded with spaces to a multiple of 64 and ended by '\n', then `data`.
std::string Npy(const std::string& dict, const std::string& data, int major = 1) {
  const std::size_t width = major == 1 ? 2 : 4;
  std::string header = dict;
  while ((6 + 2 + width + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::string out = std::string("\x93NUMPY", 6) + static_cast<char>(major) + '\0';
  for (std::size_t i = 0; i < width; ++i)
    out += static_cast<char>((header.size() >> (8 * i)) & 255);
  return out + header + data;
}

template <typename T>
std::string Bytes(const std::vector<T>& values) {
  std::string out(values.size() * sizeof(T), '\0');
  std::memcpy(out.data(), values.data(), out.size());
  return out;
}

std::string ErrorOf(const std::string& bytes) {
  return ErrorText([&] { ParseNpy(bytes, "f.npy"); }, "");
}

TEST(Npy, ReadsFloat32AndFloat64InEveryVersion) {
  const std::vector<float> f{1.5f, -2.0f, 3.25f, 0.0f, 7.0f, 8.0f};
  for (const int major : {1, 2, 3}) {
    const NpyArray a = ParseNpy(
        Npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }", Bytes(f), major),
        "f.npy");
    EXPECT_EQ(a.shape, (std::vector<std::size_t>{2, 3}));
    EXPECT_EQ(a.data, (std::vector<double>{1.5, -2.0, 3.25, 0.0, 7.0, 8.0}));
    EXPECT_EQ(a.ShapeText(), "(2, 3)");
  }
  const std::vector<double> d{0.1, 1e300};
  const NpyArray b =
      ParseNpy(Npy("{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }", Bytes(d)), "d.npy");
  EXPECT_EQ(b.data, d);
  EXPECT_EQ(b.ShapeText(), "(2,)");
  // An empty N x 8 x 3 file (no boxes) is valid.
  const NpyArray e =
      ParseNpy(Npy("{'descr': '<f4', 'fortran_order': False, 'shape': (0, 8, 3), }", ""), "e");
  EXPECT_TRUE(e.data.empty());
  EXPECT_NO_THROW(RequireShape(e, {-1, 8, 3}, "N x 8 x 3", "e"));
}

TEST(Npy, HostileFilesGiveOneLineNamingTheFileAndField) {
  const std::string ok = "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 2), }";
  const std::string data = Bytes(std::vector<float>{1, 2});
  EXPECT_EQ(ErrorOf("PK\x03\x04 zip"),
            "f.npy: not a .npy file (expected the magic \\x93NUMPY at its start)");
  std::string v4 = Npy(ok, data);
  v4[6] = 4;
  EXPECT_EQ(ErrorOf(v4), "f.npy: .npy version 4.0: expected 1.0, 2.0 or 3.0");
  const std::string whole = Npy(ok, data);
  EXPECT_EQ(ErrorOf(whole.substr(0, 40)).rfind("f.npy: .npy file truncated in its header", 0), 0u);
  EXPECT_EQ(ErrorOf(whole.substr(0, whole.size() - 1)),
            "f.npy: .npy data of 7 bytes: expected 8 (shape (1, 2) of <f4): the file is truncated");
  EXPECT_EQ(ErrorOf(whole + "x"), "f.npy: .npy data of 9 bytes: expected 8 (shape (1, 2) of <f4)");
  EXPECT_EQ(ErrorOf(Npy("{'descr': '<i8', 'fortran_order': False, 'shape': (1,), }", data)),
            "f.npy: .npy field 'descr': '<i8': expected '<f4' or '<f8' (little-endian float32 or "
            "float64)");
  EXPECT_EQ(ErrorOf(Npy("{'descr': '>f4', 'fortran_order': False, 'shape': (1, 2), }", data)),
            "f.npy: .npy field 'descr': '>f4': expected '<f4' or '<f8' (little-endian float32 or "
            "float64)");
  EXPECT_EQ(ErrorOf(Npy("{'descr': '<f4', 'fortran_order': True, 'shape': (1, 2), }", data)),
            "f.npy: .npy field 'fortran_order': True: expected False (C order)");
  EXPECT_EQ(ErrorOf(Npy("{'descr': '|O', 'fortran_order': False, 'shape': (1,), }", data)),
            "f.npy: .npy field 'descr': '|O': expected '<f4' or '<f8' (little-endian float32 or "
            "float64)");
  EXPECT_EQ(ErrorOf(Npy("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (1,), }", ""))
                .rfind("f.npy: .npy header: 'descr': expected a dtype string such as '<f4'", 0),
            0u);
  EXPECT_EQ(ErrorOf(Npy("{'descr': '<f4', 'shape': (1, 2), }", data)),
            "f.npy: .npy header: expected the keys descr, fortran_order and shape");
  EXPECT_EQ(ErrorOf(Npy("{'descr': '<f4', 'fortran_order': False, 'shape': (1, x), }", data))
                .rfind("f.npy: .npy header: 'shape': expected a tuple of whole numbers", 0),
            0u);
  EXPECT_EQ(ErrorOf(Npy("{'descr': '<f4', 'fortran_order': False, 'shape': (1, 2)", data))
                .rfind("f.npy: .npy header: the header: expected a dict closed by '}'", 0),
            0u);
  EXPECT_EQ(ErrorOf(Npy("{'descr': '<f4', 'fortran_order': False, 'shape': "
                        "(99999999999, 99999999999, 99999999999), }",
                        data)),
            "f.npy: .npy field 'shape': (99999999999, 99999999999, 99999999999) is too large");
}

TEST(Npy, ShapeAndFinitenessAreRequiredByName) {
  const NpyArray a = ParseNpy(Npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 8, 2), }",
                                  Bytes(std::vector<float>(32, 1.0f))),
                              "p.npy");
  try {
    RequireShape(a, {-1, 8, 3}, "N x 8 x 3 box corners", "p.npy");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "p.npy: shape (2, 8, 2): expected N x 8 x 3 box corners");
  }
  std::vector<float> values(48, 0.5f);
  values[1 * 24 + 5 * 3 + 1] = std::numeric_limits<float>::quiet_NaN();
  const NpyArray b = ParseNpy(
      Npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 8, 3), }", Bytes(values)), "q");
  EXPECT_NO_THROW(RequireShape(b, {-1, 8, 3}, "N x 8 x 3", "q"));
  try {
    RequireFinite(b, "q.npy");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "q.npy: element [1, 5, 1] is nan: expected finite numbers");
  }
  values[1 * 24 + 5 * 3 + 1] = 0.5f;
  values[47] = std::numeric_limits<float>::infinity();
  const NpyArray c = ParseNpy(
      Npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 8, 3), }", Bytes(values)), "r");
  EXPECT_THROW(RequireFinite(c, "r"), Error);
}

}  // namespace
}  // namespace codiff::pipeline
