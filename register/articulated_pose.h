#pragma once
// Skeleton-driven initial pose of the template: articulated ICP over the skeleton's
// bones, so that flexed hands start close enough for non-rigid ICP.
//
// In hierarchy order (root first, then proximal to distal), each bone gets a rigid
// motion: the root a free rigid (or similarity) fit of the palm; every digit bone a
// rotation about its parent joint, fitted to the vertices of its part and of all parts
// below it (the whole rest of the finger), so a finger first swings as a whole at the
// MCP, then at the PIP, then at the DIP. Matches are template vertex -> closest scan
// point with compatible normals, under a threshold that shrinks over the sweeps. The
// skin follows by linear blend skinning with the template's weights.
#include <nlohmann/json.hpp>
#include <vector>

#include "core/mesh.h"
#include "core/surface_distance.h"
#include "core/transform.h"
#include "model/hand_template.h"
#include "model/skinning.h"

namespace hs::reg {

struct ArticulatedPoseOptions {
  int sweeps = 8;                        // passes over all bones
  int iterations_per_bone = 2;           // match-and-fit rounds per bone and sweep
  double start_distance_mm = 20.0;       // match threshold of the first sweep
  double end_distance_mm = 4.0;          // ... and of the last
  double max_normal_angle_deg = 60.0;
  bool root_scale = true;                // the root fit may scale the whole template
  int vertex_stride = 3;                 // every n-th vertex of a part is matched
  void Check() const;
};

struct ArticulatedPose {
  std::vector<Rigid3d> bone_transforms;  // kNumBones, posed_from_template (scale in root_scale)
  double root_scale = 1.0;               // applied about the template's origin before the bones
  Vertices V;                            // #V x 3: the posed template (hand frame)
  double inlier_rmse = 0.0;              // mm, last sweep's matches
  double fitness = 0.0;                  // fraction of matched samples in the last sweep
  double seconds = 0.0;
  nlohmann::json ToJson() const;
};

// scan_query, scan_face_normals: the scan in the hand frame (outward faces), #F x 3 normals.
// wrist_cap: WristCapVertices(template). Weights: the template's skinning weights.
ArticulatedPose FitArticulatedPose(const model::HandTemplate& hand_template, const model::SkinningWeights& weights,
                                   const SurfaceQuery& scan_query, const Vertices& scan_face_normals,
                                   const std::vector<bool>& wrist_cap, const ArticulatedPoseOptions& options = {});

}  // namespace hs::reg
