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
  std::size_t ablations = 0;
  const auto& intermediate = fusion::IntermediateMethods();
  for (const MethodInfo& m : CooperativeMethods()) {
    EXPECT_TRUE(names.insert(m.name).second) << m.name;
    EXPECT_EQ(FindCooperativeMethod(m.name), &m);
    const bool runnable =
        std::find(intermediate.begin(), intermediate.end(), m.name) != intermediate.end();
    EXPECT_EQ(m.message == MessageKind::kFeatures, runnable) << m.name;
    // Weights can say they were trained for it when it sends features (or is early fusion).
    const auto& uses = TrainedForValues();
    const bool trainable = std::find(uses.begin(), uses.end(), m.trained_for()) != uses.end();
    EXPECT_EQ(m.message == MessageKind::kFeatures || m.name == "early", trainable) << m.name;
    // An ablation runs on the weights of a method with weights of its own.
    if (!m.weights_of.empty()) {
      ASSERT_NE(FindCooperativeMethod(m.weights_of), nullptr) << m.name;
      EXPECT_TRUE(FindCooperativeMethod(m.weights_of)->weights_of.empty()) << m.name;
      ablations += 1;
    }
  }
  // + single, early; less the ablations.
  EXPECT_EQ(TrainedForValues().size(), intermediate.size() + 2 - ablations);
  EXPECT_EQ(FindCooperativeMethod("xfuse"), nullptr);
  EXPECT_EQ(CooperativeMethodNames(),
            "none | late | late-mc | early | fcooper | fcooper-mc | attfuse | coalign | v2vnet | "
            "v2xvit | "
            "codiff | codiff-latent | codiff-base");
}

}  // namespace
}  // namespace codiff::pipeline
