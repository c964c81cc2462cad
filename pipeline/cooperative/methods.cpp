#include "pipeline/cooperative/methods.h"

#include <algorithm>
#include <cctype>
#include <utility>

#include "pipeline/fusion/intermediate.h"
#include "sim/base/error.h"

namespace codiff::pipeline {

namespace {

MethodInfo Method(std::string name, MessageKind message, std::string summary, bool learnt = false,
                  std::string weights_of = "") {
  MethodInfo m;
  m.name = std::move(name), m.message = message, m.summary = std::move(summary);
  m.learnt = learnt, m.weights_of = std::move(weights_of);
  return m;
}

MethodInfo Compensating(MethodInfo m) {
  m.compensates_motion = true;
  return m;
}

// The built-in feature methods are fusion's table of them (fusion::FeatureMethods), made into
// entries here.
MethodInfo FeatureEntry(const fusion::FeatureMethodListing& f) {
  MethodInfo m = Method(f.name, MessageKind::kFeatures, f.summary, f.learnt, f.weights_of);
  m.compensates_motion = f.compensates_motion;
  return m;
}

// The registry: the built-in methods, then the registered ones (a deque, so that entries stay put
// as methods are added).
std::deque<MethodInfo>& Registry() {
  static std::deque<MethodInfo> methods = [] {
    std::deque<MethodInfo> built_in{
        Method("none", MessageKind::kNothing, "ego-only: nothing received"),
        Method("late", MessageKind::kBoxes,
               "boxes placed with the believed poses, one rotated NMS"),
        Compensating(Method(
            "late-mc", MessageKind::kBoxes,
            "late with each delayed sender's boxes moved to now by their velocity between its "
            "last two messages (box-level motion compensation, standing in for CoBEVFlow)")),
        Method("early", MessageKind::kPoints, "received sweeps merged, one detector pass"),
    };
    for (const fusion::FeatureMethodListing& f : fusion::FeatureMethodListings()) {
      built_in.push_back(FeatureEntry(f));
    }
    return built_in;
  }();
  return methods;
}

}  // namespace

const std::deque<MethodInfo>& CooperativeMethods() { return Registry(); }

void RegisterCooperativeMethod(MethodInfo method) {
  const bool word = !method.name.empty() &&
                    std::all_of(method.name.begin(), method.name.end(), [](unsigned char c) {
                      return std::isalnum(c) || c == '-' || c == '_' || c == '.';
                    });
  if (!word) {
    throw MakeError("method registry: a method's name is 1 or more of [A-Za-z0-9_.-], got '",
                    method.name, "'");
  }
  if (FindCooperativeMethod(method.name) != nullptr) {
    throw MakeError("method registry: '", method.name, "' is taken");
  }
  if (method.message == MessageKind::kNothing) {
    throw MakeError("method registry: '", method.name,
                    "' must fuse what its senders send: boxes, points or features");
  }
  if (!method.fuse) throw MakeError("method registry: '", method.name, "' has no fuse function");
  method.learnt = false, method.weights_of.clear(), method.compensates_motion = false;
  Registry().push_back(std::move(method));
}

std::string CooperativeMethodNames() {
  std::string names;
  for (const MethodInfo& m : CooperativeMethods()) names += (names.empty() ? "" : " | ") + m.name;
  return names;
}

const MethodInfo* FindCooperativeMethod(const std::string& name) {
  for (const MethodInfo& m : CooperativeMethods()) {
    if (m.name == name) return &m;
  }
  return nullptr;
}

bool IsEgoOnly(const std::string& name) {
  const MethodInfo* m = FindCooperativeMethod(name);
  return m != nullptr && m->message == MessageKind::kNothing;
}

}  // namespace codiff::pipeline
