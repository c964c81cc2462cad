#include "pipeline/cooperative/methods.h"

#include <algorithm>
#include <cctype>
#include <utility>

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

// The registry: the built-in methods, then the registered ones (a deque, so that entries stay put
// as methods are added).
std::deque<MethodInfo>& Registry() {
  static std::deque<MethodInfo> methods{
      Method("none", MessageKind::kNothing, "ego-only: nothing received"),
      Method("late", MessageKind::kBoxes, "boxes placed with the believed poses, one rotated NMS"),
      Compensating(
          Method("late-mc", MessageKind::kBoxes,
                 "late with each delayed sender's boxes moved to now by their velocity between its "
                 "last two messages (box-level motion compensation, standing in for CoBEVFlow)")),
      Method("early", MessageKind::kPoints, "received sweeps merged, one detector pass"),
      Method("fcooper", MessageKind::kFeatures, "warped BEV maps, element-wise max (F-Cooper)"),
      Compensating(
          Method("fcooper-mc", MessageKind::kFeatures,
                 "fcooper with each delayed sender's moving objects moved to now on its map: the "
                 "cells of each box, by late-mc's velocities (feature-level motion compensation, "
                 "standing in for CoBEVFlow)",
                 /*learnt=*/false, /*weights_of=*/"fcooper")),
      Method("attfuse", MessageKind::kFeatures, "warped BEV maps, per-cell attention (AttFuse)"),
      Method("coalign", MessageKind::kFeatures,
             "warped maps of every backbone scale, element-wise max (CoAlign's fusion)"),
      Method("v2vnet", MessageKind::kFeatures,
             "warped BEV maps, message passing + ConvGRU (V2VNet)",
             /*learnt=*/true),
      Method("v2xvit", MessageKind::kFeatures,
             "warped BEV maps, agent-type and delay-aware attention + window attention (V2X-ViT)",
             /*learnt=*/true),
      Method("codiff", MessageKind::kFeatures,
             "warped BEV maps, AttFuse then latent conditional diffusion (CoDiff's TCM)",
             /*learnt=*/true),
      Method("codiff-latent", MessageKind::kFeatures,
             "codiff whose senders send the TCM codec's latent E(F) (C / tau channels) instead "
             "of their map; the ego warps the latent, decodes it in its frame and fuses as codiff",
             /*learnt=*/true, /*weights_of=*/"codiff"),
      Method("codiff-base", MessageKind::kFeatures,
             "codiff without diffusion: AttFuse through the latent codec", /*learnt=*/true,
             /*weights_of=*/"codiff"),
  };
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
  if (method.message != MessageKind::kBoxes && method.message != MessageKind::kPoints) {
    throw MakeError("method registry: '", method.name,
                    "' must fuse boxes or points (feature methods are built in)");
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
