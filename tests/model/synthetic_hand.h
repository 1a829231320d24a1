#pragma once
// A synthetic articulated "hand" for tests: the boundary of a union of voxels
// (palm block, four fingers and a thumb of three segments each), triangulated on
// a lattice, open at the wrist, labelled per part, with joint rings and
// fingertip patches. Posed by a smooth bend field (the rotation angle ramps
// across each joint; not linear blend skinning).
#include <array>
#include <vector>

#include "core/mesh.h"
#include "model/hand_template.h"

namespace hs::model::testing {

struct SyntheticHandOptions {
  double voxel_mm = 5.0;
  int subdivisions = 2;  // lattice steps per voxel edge
};

// The template: straight fingers (standard posture), id "synthetic-<subdivisions>".
HandTemplate MakeSyntheticHand(const SyntheticHandOptions& options = {});

// The default synthetic hand, built once per test process.
inline const HandTemplate& SharedSyntheticHand() {
  static const HandTemplate hand = MakeSyntheticHand();
  return hand;
}

// One joint of the pose: rotation by angle_deg about `axis` through the joint centre,
// ramping over +-ramp_mm around the joint ring along the digit.
struct SyntheticJointPose {
  int joint;              // hs::model::Joint (MCP, PIP, DIP, thumb MCP/IP) or -1 for thumb CMC
  Eigen::Vector3d axis;   // unit, world
  double angle_deg;
};

// Poses V (template topology, straight) by the given joints, distal joints first.
Vertices PoseSyntheticHand(const HandTemplate& hand, const Vertices& V, const std::vector<SyntheticJointPose>& pose,
                           const SyntheticHandOptions& options = {}, double ramp_mm = 3.0);

// A moderate pose: every finger flexed (PIP 40, DIP 25, MCP 30 deg with some abduction), thumb too.
std::vector<SyntheticJointPose> ModeratePose();

}  // namespace hs::model::testing
