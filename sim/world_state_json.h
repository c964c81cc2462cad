#pragma once
// WorldState <-> the JSON Lines record of `codiff traffic`:
//   {"t": s, "tick": n,
//    "actors": [{"id", "uid", "class", "center": [x,y,z], "size": [l,w,h], "yaw", "speed"}],
//    "agents": [{"id", "kind": "vehicle"|"rsu", "actor_id" (vehicles), "pose": [x,y,z,yaw]}]}
// World frame W (x east, y north, z up), metres, radians, m/s. Positions are rounded to 1 mm and
// angles to 1e-6 rad so that files stay small and compare byte for byte.

#include <string>

#include "sim/world_state.h"

namespace codiff::sim {

/// One line of JSON (no trailing newline).
std::string ToJsonLine(const WorldState& world);

}  // namespace codiff::sim
