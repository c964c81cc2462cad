#include "pipeline/cooperative/methods.h"

namespace codiff::pipeline {

const std::vector<MethodInfo>& CooperativeMethods() {
  static const std::vector<MethodInfo> kMethods{
      {"none", MessageKind::kNothing, "ego-only: nothing received"},
      {"late", MessageKind::kBoxes, "boxes placed with the believed poses, one rotated NMS"},
      {"early", MessageKind::kPoints, "received sweeps merged, one detector pass"},
      {"fcooper", MessageKind::kFeatures, "warped BEV maps, element-wise max (F-Cooper)"},
      {"attfuse", MessageKind::kFeatures, "warped BEV maps, per-cell attention (AttFuse)"},
      {"coalign", MessageKind::kFeatures,
       "warped maps of every backbone scale, element-wise max (CoAlign's fusion)"},
      {"v2vnet", MessageKind::kFeatures, "warped BEV maps, message passing + ConvGRU (V2VNet)",
       /*learnt=*/true},
      {"v2xvit", MessageKind::kFeatures,
       "warped BEV maps, agent-type and delay-aware attention + window attention (V2X-ViT)",
       /*learnt=*/true},
  };
  return kMethods;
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

}  // namespace codiff::pipeline
