#pragma once
// Low-poly prototype meshes per actor class, in a unit box: x (length) and y (width) in
// [-0.5, 0.5], z (height) in [-0.5, 0.5] around the box centre. An instance scaled by the actor's
// (l, w, h) therefore stays inside its ground-truth box and touches all six faces: the body spans
// length and width, the wheels reach the ground and the roof (or rider) the top.

#include "lidar/mesh.h"
#include "sim/world_state.h"

namespace codiff::lidar {

/// The prototype for a class (labels are set per instance at hit time, not in the mesh).
TriangleMesh ActorPrototype(sim::ActorClass cls);

}  // namespace codiff::lidar
