// The method registry names every method the runner hosts once, and each feature method is one
// the intermediate fusion runs.
#include "pipeline/cooperative/methods.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "pipeline/fusion/intermediate.h"

namespace codiff::pipeline {
namespace {

TEST(CooperativeMethods, EachNameOnceAndEveryFeatureMethodIsRunnable) {
  std::set<std::string> names;
  const auto& intermediate = fusion::IntermediateMethods();
  for (const MethodInfo& m : CooperativeMethods()) {
    EXPECT_TRUE(names.insert(m.name).second) << m.name;
    EXPECT_EQ(FindCooperativeMethod(m.name), &m);
    const bool runnable =
        std::find(intermediate.begin(), intermediate.end(), m.name) != intermediate.end();
    EXPECT_EQ(m.message == MessageKind::kFeatures, runnable) << m.name;
  }
  EXPECT_EQ(FindCooperativeMethod("xfuse"), nullptr);
  EXPECT_EQ(CooperativeMethodNames(), "none | late | early | fcooper | attfuse | v2vnet");
}

}  // namespace
}  // namespace codiff::pipeline
