#include "sim/base/config_io.h"

#include <gtest/gtest.h>

#include <map>
#include <string>

namespace codiff::config {
namespace {

struct Inner {
  double gain = 1.5;
  std::vector<double> offset{0, 0};
  template <class A>
  void Serialize(A* a) {
    a->Visit("gain", &gain);
    a->Visit("offset", &offset);
  }
};

struct Outer {
  std::string name;
  int count = 3;
  bool flag = false;
  Inner inner;
  std::vector<Inner> list;
  template <class A>
  void Serialize(A* a) {
    a->Visit("name", &name, Presence::kRequired);
    a->Visit("count", &count);
    a->Visit("flag", &flag);
    a->Visit("inner", &inner);
    a->Visit("list", &list);
  }
};

Outer Read(const std::string& text) {
  Outer out;
  YamlReader::ReadStruct(YAML::Load(text), "test.yaml", "", &out);
  return out;
}

std::string ErrorOf(const std::string& text) {
  try {
    Read(text);
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST(YamlReader, DefaultsStayWhenKeysAreAbsent) {
  const Outer o = Read("name: x");
  EXPECT_EQ(o.name, "x");
  EXPECT_EQ(o.count, 3);
  EXPECT_DOUBLE_EQ(o.inner.gain, 1.5);
}

TEST(YamlReader, ReadsNestedStructsAndLists) {
  const Outer o = Read("name: x\ncount: 7\nflag: true\ninner: {gain: 2}\nlist: [{gain: 3}, {}]");
  EXPECT_EQ(o.count, 7);
  EXPECT_TRUE(o.flag);
  EXPECT_DOUBLE_EQ(o.inner.gain, 2.0);
  ASSERT_EQ(o.list.size(), 2u);
  EXPECT_DOUBLE_EQ(o.list[0].gain, 3.0);
  EXPECT_DOUBLE_EQ(o.list[1].gain, 1.5);
}

TEST(YamlReader, ErrorsNameFileLineAndField) {
  EXPECT_EQ(ErrorOf("count: 2"), "test.yaml:1: missing required key 'name'");
  EXPECT_EQ(ErrorOf("name: x\ncuont: 2"),
            "test.yaml:2: unknown key 'cuont' (allowed here: name, count, flag, inner, list)");
  EXPECT_EQ(ErrorOf("name: x\ninner:\n  gian: 2"),
            "test.yaml:3: unknown key 'inner.gian' (allowed here: gain, offset)");
  EXPECT_EQ(ErrorOf("name: x\ncount: 2.5"), "test.yaml:2: 'count': expected an integer, got '2.5'");
  EXPECT_EQ(ErrorOf("name: x\nflag: maybe"),
            "test.yaml:2: 'flag': expected true or false, got 'maybe'");
  EXPECT_EQ(ErrorOf("name: x\ninner: {gain: abc}"),
            "test.yaml:2: 'inner.gain': expected a number, got 'abc'");
  EXPECT_EQ(ErrorOf("name: x\ninner: {gain: .nan}"),
            "test.yaml:2: 'inner.gain': expected a finite number, got '.nan'");
  EXPECT_EQ(ErrorOf("name: x\nlist: [{gain: 1}, {gain: []}]"),
            "test.yaml:2: 'list[1].gain': expected a number, got a non-scalar");
  EXPECT_EQ(ErrorOf("name: x\ninner: 3"), "test.yaml:2: 'inner': expected a mapping");
  EXPECT_EQ(ErrorOf("[1, 2]"), "test.yaml:1: '<top level>': expected a mapping of keys to values");
}

struct WithMap {
  std::map<std::string, double> gains;
  template <class A>
  void Serialize(A* a) {
    a->Visit("gains", &gains);
  }
};

std::string MapErrorOf(const std::string& text) {
  try {
    ReadConfigText<WithMap>(text, "map.yaml");
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

// Regression (found by tests/fuzz/scenario_fuzz): a list or mapping used as a key escaped as a
// yaml-cpp conversion exception instead of an error naming the file.
TEST(YamlReader, ListsAndMappingsAsKeysAreErrors) {
  EXPECT_EQ(ErrorOf("name: x\n? [a, b]\n: 1"),
            "test.yaml:2: '<top level>': keys must be names, got a list or mapping as a key");
  EXPECT_EQ(ErrorOf("name: x\ninner: {[1]: 2}"),
            "test.yaml:2: 'inner': keys must be names, got a list or mapping as a key");
  EXPECT_EQ(MapErrorOf("gains:\n  a: 1\n  {b: 2}: 3\n"),
            "map.yaml:3: 'gains': keys must be names, got a list or mapping as a key");
  EXPECT_EQ(ReadConfigText<WithMap>("gains: {a: 1, b: 2}", "map.yaml").gains.at("b"), 2.0);
}

// yaml-cpp keeps both entries and node[key] finds the first: the second was silently ignored.
TEST(YamlReader, RepeatedKeysAreErrorsNamingBothLines) {
  EXPECT_EQ(ErrorOf("name: x\ncount: 1\nname: y"),
            "test.yaml:3: duplicate key 'name' (first on line 1)");
  EXPECT_EQ(ErrorOf("name: x\ninner:\n  gain: 1\n  gain: 2"),
            "test.yaml:4: duplicate key 'inner.gain' (first on line 3)");
  EXPECT_EQ(ErrorOf("name: x\nlist: [{gain: 1, gain: 2}]"),
            "test.yaml:2: duplicate key 'list[0].gain' (first on line 2)");
  EXPECT_EQ(MapErrorOf("gains:\n  a: 1\n  a: 3\n"),
            "map.yaml:3: duplicate key 'gains.a' (first on line 2)");
}

TEST(YamlWriter, RoundTripsExactly) {
  Outer o;
  o.name = "needs: quoting";
  o.count = -4;
  o.flag = true;
  o.inner.gain = 0.1;
  o.inner.offset = {1.0 / 3.0, -2e-7};
  o.list = {o.inner};
  const std::string yaml = YamlWriter::WriteStruct(o);
  const Outer back = Read(yaml);
  EXPECT_EQ(back.name, o.name);
  EXPECT_EQ(back.count, o.count);
  EXPECT_EQ(back.flag, o.flag);
  EXPECT_EQ(back.inner.gain, o.inner.gain);  // exact, not approximate
  EXPECT_EQ(back.inner.offset, o.inner.offset);
  ASSERT_EQ(back.list.size(), 1u);
  EXPECT_EQ(YamlWriter::WriteStruct(back), yaml);
}

TEST(FormatDouble, ShortestExactForm) {
  EXPECT_EQ(FormatDouble(0.1), "0.1");
  EXPECT_EQ(FormatDouble(3.0), "3.0");
  EXPECT_EQ(FormatDouble(13.89), "13.89");
  EXPECT_EQ(std::stod(FormatDouble(1.0 / 3.0)), 1.0 / 3.0);
}

}  // namespace
}  // namespace codiff::config
