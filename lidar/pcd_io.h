#pragma once
// PCD files (PCL's format, v0.7) for point clouds: fields x y z intensity, optionally ring, time
// and label; DATA ascii or binary. Header lines beyond the standard ones are not written.

#include <string>

#include "lidar/point_cloud.h"

namespace codiff::lidar {

enum class PcdEncoding { kAscii, kBinary };

struct PcdWriteOptions {
  PcdEncoding encoding = PcdEncoding::kBinary;
  bool ring = true;
  bool time = true;
  bool label = true;
};

/// The file's bytes.
std::string EncodePcd(const PointCloud& cloud, const PcdWriteOptions& options = {});

/// Writes atomically (temporary file + rename). @throws codiff::Error on I/O failure.
void WritePcd(const std::string& path, const PointCloud& cloud,
              const PcdWriteOptions& options = {});

/// Reads a PCD with at least x y z (F 4); intensity, ring, time and label when present (absent
/// ones are filled with 0). Without an intensity field, a packed "rgb" field's red byte / 255 is
/// the intensity (OPV2V's convention, Open3D's packing: 0x00RRGGBB). ASCII and binary; fields may
/// come in any order, unknown fields are skipped. @throws codiff::Error naming the file and the
/// problem (malformed header, header and body disagreeing, unsupported DATA or field types).
PointCloud ReadPcd(const std::string& path);

/// The same from bytes already in memory; `name` is used in messages.
PointCloud DecodePcd(const std::string& bytes, const std::string& name);

}  // namespace codiff::lidar
