#pragma once
// What a FeatureMap and WarpedMaps hold (torch): internal to the fusion module and its tests, and
// read by the one other place that speaks torch to a user's module: the TorchScript methods'
// loader (pipeline/cooperative/torchscript_method.cpp), which hands it the warped maps.

#include <torch/torch.h>

#include "pipeline/fusion/intermediate.h"

namespace codiff::pipeline::fusion {

struct FeatureMap::Impl {
  torch::Tensor features;  ///< [C, head_ny, head_nx], no gradient; undefined for a latent message
  std::vector<torch::Tensor> scales;  ///< Encode()'s maps [C_i, ny_i, nx_i], block by block
  /// A latent message (LatentMessage) carries the TCM codec's latent E(F) [C / τ, head_ny,
  /// head_nx] instead of `features`: the ego warps it and decodes it in its own frame.
  torch::Tensor latent;
  /// [1, head_ny, head_nx]: 1 where the agent's sweep put a point within kObservedMargin cells
  /// (ObservedCells), 0 where it saw nothing (a shadow, beyond its range); undefined
  /// for a map that does not say. Sent beside the map (1 bit per cell) and warped like it.
  torch::Tensor observed;
  /// What the message carries: the latent or the neck's map.
  const torch::Tensor& carried() const { return latent.defined() ? latent : features; }
};

struct WarpedMaps::Impl {
  torch::Tensor ego;      ///< [1, C, ny, nx]: the ego's map (FeatureMap::Impl::features)
  torch::Tensor senders;  ///< [K, C, ny, nx]: the received maps warped, 0 outside their grids
  torch::Tensor masks;    ///< [K, 1, ny, nx] float: 1 where a sender's grid covers the cell
  torch::Tensor ages;     ///< [K] float32: each message's age in s (PlacedMap::delay_s)
};

}  // namespace codiff::pipeline::fusion
