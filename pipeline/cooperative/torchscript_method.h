#pragma once
// A user's cooperative method given as a TorchScript file (torch.jit.save of a scripted module),
// run by libtorch inside the runner: no Python at run time. A run's methods entry "NAME=FILE.pt"
// registers NAME (pipeline/cooperative/methods.h) the first time it is seen; docs/torchscript.md
// has the contract the file must meet:
//
//   codiff_signature = "points"   a str attribute of the module (set in __init__)
//   forward(self, ego_points: Tensor, sender_points: List[Tensor], ages: Tensor) -> Tensor
//
//   ego_points     [N, 4] float32: x, y, z, intensity of the ego's sweep in its LiDAR frame E
//   sender_points  K tensors [Mi, 4] float32: each placed sender's kept points, moved into E with
//                  the pose the ego believes (received or calibrated), in FusionInput's order
//   ages           [K] float32: each sender's message age in s, same order
//   returns        [B, 8] floating: x, y, z, l, w, h, yaw, score in E (z as E has it: the LiDAR
//                  frame, not the ground)
//
//   codiff_signature = "features"
//   forward(self, ego_map: Tensor, sender_maps: Tensor, masks: Tensor, ages: Tensor) -> Tensor
//
//   ego_map        [1, C, H, W] float32: the ego's BEV map from the run's detector's encoder, the
//                  map the built-in feature methods start from (in the ego's ground frame G)
//   sender_maps    [K, C, H, W] float32: each placed sender's map (encoded as the run's
//                  feature_frame says), warped into the ego's grid with the pose the ego
//                  believes as intermediate fusion warps it (fusion::WarpMaps); 0 outside its grid
//   masks          [K, 1, H, W] float32: 1 where the sender's grid covers the cell, else 0
//   ages           [K] float32: each sender's message age in s, same order
//   returns        [B, 8] boxes in E as above, or a fused map [1, C, H, W] that the run's heads
//                  decode as the built-in feature methods' (score threshold, NMS; told apart by
//                  rank). A map the fusion refuses (another shape, a non-finite value) is not
//                  among the K; with K = 0 the tensors have a 0 first dimension. Messages count
//                  the map's bits (fusion::MessageBits), as the built-in methods'.
//
// Torch is confined to torchscript_method.cpp; this header does not include it.

#include <string>
#include <vector>

namespace codiff::pipeline {

/// Each entry of a run's `methods` as the registry names it: "NAME=FILE" loads FILE as a
/// TorchScript method and registers NAME on first use (the same NAME with the same FILE again is
/// that method); any other entry is returned as it is, for CooperativeConfig::Validate to check.
/// @throws codiff::Error "<what>: 'NAME=FILE': FILE: <why>" for a file that is missing, not
/// TorchScript, has no forward, no or an unknown codiff_signature, or a forward whose schema is
/// not its signature's; for a NAME that is taken or not a word; and for a NAME registered from
/// another file.
std::vector<std::string> ResolveMethodFiles(const std::vector<std::string>& methods,
                                            const std::string& what);

/// The file the TorchScript method `name` was loaded from, or "" (not one).
std::string TorchScriptMethodFile(const std::string& name);

}  // namespace codiff::pipeline
