#pragma once
// Skeleton-driven initial pose of the template: articulated ICP over the skeleton's
// bones, so that flexed hands start close enough for non-rigid ICP.
//
// In hierarchy order (root first, then proximal to distal), each bone gets a motion:
// the root a free rigid (or similarity) fit of the palm; every digit bone a rotation
// (and, with bone_scale, a uniform scale) about its parent joint, fitted to the
// vertices of its part and of all parts below it (the whole rest of the finger), so a
// finger first swings as a whole at the MCP, then at the PIP, then at the DIP. The
// scale lets a finger longer or shorter than the template's reach the scan's tip.
// Matches both ways: template vertex -> closest scan point, and scan vertex (distal of
// the wrist plane) -> nearest template vertex, with compatible normals, under a
// threshold that shrinks over the sweeps. The skin follows by linear blend skinning
// with the template's weights (of the per-bone similarity transforms).
#include <nlohmann/json.hpp>
#include <vector>

#include "core/mesh.h"
#include "core/surface_distance.h"
#include "core/transform.h"
#include "model/hand_template.h"
#include "model/skinning.h"
#include "register/triangle_tree.h"

namespace hs::reg {

struct ArticulatedPoseOptions {
  int sweeps = 8;                        // passes over all bones
  int iterations_per_bone = 2;           // match-and-fit rounds per bone and sweep
  double start_distance_mm = 20.0;       // match threshold of the first sweep
  double end_distance_mm = 4.0;          // ... and of the last
  double max_normal_angle_deg = 60.0;
  bool root_scale = true;                // the root fit may scale the palm along each hand axis
  // true: the palm's scale along y (its length) is fitted like its breadth and thickness;
  // false: it is their mean (the forearm hides the palm's proximal end, but tying the
  // length to the breadth misplaces the MCP joints: 3.3 vs 2.3 mm mean error measured).
  bool root_length_scale = true;
  double root_proximal_band_mm = 0.0;    // palm vertices this close to the wrist plane are left out of the root fit
  // true: the root's rigid motion is fitted to the whole posed hand (palm and digits as
  // they are posed so far), not the palm alone: along the forearm a palm slides freely
  // (its proximal end goes on into the forearm), the fingertips pin it. Its per-axis
  // scale (root_scale) still comes from the palm alone.
  bool root_whole_hand = false;
  bool bone_scale = true;                // digit bones may scale their subtree about their joint
  double max_bone_scale = 1.25;          // bound on a bone's scale relative to its parent's (and the root's)
  // > 0: a digit bone may also move its joint off the pivot its parent carries, by at most
  // this (mm): the template's joint (the centroid of its skin ring) is not the anatomical
  // centre of rotation, so a flexed finger turned about it ends too long or too short.
  double joint_slack_mm = 0.0;
  // true: the interphalangeal joints (PIP, DIP, the thumb's IP) are hinges: those bones
  // turn only about their flexion axis (across the finger, in the palm's plane).
  bool hinge_interphalangeal = false;
  // false: a digit bone's rotation keeps no twist about its own axis (finger joints are
  // hinges and saddles; on a near-cylindrical phalanx the twist is unconstrained by the
  // surface and lets the skin turn about the finger).
  bool twist = true;
  // Scan -> template matches farther than this are left out even when the sweep's
  // threshold is larger (tissue bridging fused fingers pulls them together otherwise).
  double max_reverse_distance_mm = 1e9;
  int reverse_samples = 6000;            // scan vertices matched to the template per sweep (0: none)
  // true: right after the first sweep's palm fit, each finger's flexion and abduction come
  // from a grid search (articulated_pose.cpp, SearchFingerPostures) instead of from the
  // pose it starts in: the ICP alone does not bring a straight finger to a flexed one.
  bool search_finger_postures = true;
  int vertex_stride = 3;                 // every n-th vertex of a part is matched
  void Check() const;
};

struct ArticulatedPose {
  // kNumBones affine maps posed_from_template: rotation, the root's per-axis scale, the
  // digit bones' uniform scales.
  std::vector<Eigen::Affine3d> bone_transforms;
  Eigen::Vector3d root_axis_scale = Eigen::Vector3d::Ones();  // palm scale along x, y, z of the hand frame
  Vertices V;                            // #V x 3: the posed template (hand frame)
  double inlier_rmse = 0.0;              // mm, last sweep's matches
  double fitness = 0.0;                  // fraction of matched samples in the last sweep
  double seconds = 0.0;
  double finger_search_seconds = 0.0;    // of `seconds`: SearchFingerPostures (0 when off)
  nlohmann::json ToJson() const;
};

// scan_query, scan_face_normals: the scan in the hand frame (outward faces), #F x 3 normals
// (its closest-point tree, built once per scan);
// scan_vertices, scan_vertex_normals: its vertices and their normals (#V(scan) x 3).
// wrist_cap: WristCapVertices(template). Weights: the template's skinning weights.
// initial: kNumBones bone transforms to start from (rigid when root_scale or bone_scale
// is on: the scales restart from 1); null: the identity (the template as it lies).
ArticulatedPose FitArticulatedPose(const model::HandTemplate& hand_template, const model::SkinningWeights& weights,
                                   const TriangleTree& scan_query, const Vertices& scan_face_normals,
                                   const Vertices& scan_vertices, const Vertices& scan_vertex_normals,
                                   const std::vector<bool>& wrist_cap, const ArticulatedPoseOptions& options = {},
                                   const std::vector<Eigen::Affine3d>* initial = nullptr);

}  // namespace hs::reg
