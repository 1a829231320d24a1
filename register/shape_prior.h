#pragma once
// A population shape prior for the registration's initial pose: a linear shape space in
// template topology and template posture (mean + components, e.g. a PCA built by
// model/ssm.h), posed by the template's skeleton with linear blend skinning. Fitted to
// the scan before NICP, it gives the palm length and breadth and the digit proportions
// a population agrees with, instead of free per-bone scales (the palm's proximal end is
// hidden where the scan goes on into the forearm).
//
// Fit (FitShapePrior), alternating, after the rigid alignment:
//   pose    articulated ICP (FitArticulatedPose, no bone scales) of the current rest shape
//   shape   with the bone transforms fixed, the skinned vertex x_i = M_i (m_i + P_i b) + c_i + t
//           is linear in the coefficients b and a translation t: one small regularised
//           least-squares solve, E = sum |x_i - u_i|^2 / noise^2 + sum (b_k / sd_k)^2, over
//           template -> scan matches and scan -> template matches (scan vertices distal
//           of the wrist plane, so uncovered scan fingertips pull the hand distally)
//   repose  the bones re-pivoted on the new rest joints (forward kinematics), then a short
//           articulated ICP from there
//
// Bootstrap: for real scans the prior is the previous version of the hand model (built
// by `handstation model build` from registered, posture-corrected scans); in tests and
// benchmarks a PCA of simulated hands (seeds disjoint from the test seeds).
#include <nlohmann/json.hpp>
#include <vector>

#include "core/mesh.h"
#include "core/surface_distance.h"
#include "model/hand_template.h"
#include "model/skinning.h"
#include "model/ssm.h"
#include "register/articulated_pose.h"
#include "register/forearm_knee.h"

namespace hs::reg {

// The shape space in the template's hand frame.
struct ShapePrior {
  Eigen::VectorXd mean;        // 3#V, FlattenVertices order (x0 y0 z0 x1 ...)
  Eigen::MatrixXd components;  // 3#V x K, orthonormal columns
  Eigen::VectorXd sd;          // K, standard deviation of each component's coefficient (mm)
  int NumVertices() const { return static_cast<int>(mean.size() / 3); }
  int NumComponents() const { return static_cast<int>(sd.size()); }
};

// From a linear shape model (PCA or ICA; the first max_components, 0: all) built on meshes
// of this template's topology, rigidly moved onto the template's hand frame (a model built
// on Procrustes-aligned shapes lives in its own frame). InputError when the model is not
// linear, has another vertex count or no components.
ShapePrior ShapePriorFromModel(const model::ShapeModel& model, const model::HandTemplate& hand_template,
                               int max_components = 0);

struct ShapePriorOptions {
  Eigen::VectorXd initial_coefficients;  // where the fit starts (empty: the prior's mean)
  // Shape + repose rounds after the first pose; each one slides the hand further to its
  // place along the long axis.
  int rounds = 5;
  // Match-and-solve iterations per shape step (at most): closest-point matches barely
  // constrain sliding along the near-cylindrical digits, so the hand creeps to its place;
  // with the tangential weight below 6 are enough (docs/REGISTRATION.md, "Figures").
  int shape_iterations = 6;
  // > 0: a shape step stops early once an iteration moves the posed hand's vertices by less
  // than this on average (mm); 0: always shape_iterations.
  double shape_tolerance_mm = 0.0;
  // > 0: the shape iterations of a round are Anderson-accelerated over this many past
  // residuals (0: plain fixed-point iteration; docs/REGISTRATION.md, "Figures").
  int anderson_depth = 5;
  double noise_mm = 1.0;            // expected misfit of a match; smaller trusts the data more
  // Weight of a match's misfit along the scan's surface relative to across it (1: point to
  // point; towards 0: point to plane). A small weight lets the hand slide along its digits
  // and forearm to where the fingertips, webs and wrist hold it, instead of creeping there:
  // benchmark population 0.580 -> 0.513 mm mean with 10 iterations (0.523 with 6), wide
  // preset 1.90 -> 1.30 mm (6); weight 0.03 gave 0.510, 0.3 0.558 mm (docs/REGISTRATION.md).
  double tangential_weight = 0.1;
  double max_distance_mm = 5.0;     // matches farther than this are left out
  double max_reverse_distance_mm = 5.0;  // ... scan -> template matches
  // Template vertices closer than this to the wrist plane (rest y), and scan vertices
  // this close distal of it, are not matched: the scan goes on into a forearm there.
  double proximal_band_mm = 0.0;
  double max_normal_angle_deg = 60.0;
  int vertex_stride = 3;            // every n-th template vertex is matched
  // Fused fingers: after the first round, scan vertices farther than bridge_unexplained_mm
  // from the fitted hand and within bridge_mm of two neighbouring digits are tissue
  // bridging them; their faces are cut out of the scan for the later rounds and NICP.
  bool remove_bridges = true;
  int bridge_round = 1;             // the round whose start tests for bridges (0: right after the first pose)
  double bridge_unexplained_mm = 2.0;
  double bridge_mm = 6.0;
  int reverse_samples = 6000;       // scan vertices matched to the template per shape step (0: none)
  // The wrist anchor (forearm_knee.h): each round's shape steps hold the template's wrist
  // ring distal of the scan's forearm knee, by wrist_knee_offset_mm + wrist_knee_offset_per_mm
  // * (forearm breadth - 50 mm), within wrist_anchor_sd_mm (0: no anchor). The offset is
  // the simulator's, fitted on 40 hands disjoint from the tests' (residual sd 0.32 mm; on
  // the test subjects 0.25 mm); a real population's has to be measured the same way.
  double wrist_anchor_sd_mm = 0.1;
  double wrist_knee_offset_mm = 2.77;
  double wrist_knee_offset_per_mm = -0.148;
  ForearmKneeOptions forearm_knee;
  // The pose of the prior's mean: bone scales off (the shape space sizes the bones),
  // joint slack 3 mm, hinged interphalangeal joints (measured on seeds 11..14: 0.1 to
  // 0.4 mm less mean correspondence error than without either).
  ArticulatedPoseOptions first_pose;
  ArticulatedPoseOptions repose;       // the short pose refits after each shape step
  ShapePriorOptions();
  void Check() const;
};

struct ShapePriorFit {
  Eigen::VectorXd coefficients;  // K
  Vertices rest;                 // #V x 3: the fitted shape in the template posture (hand frame)
  ArticulatedPose pose;          // of `rest`; pose.V is the posed, fitted hand (hand frame)
  TriangleMesh scan;             // the scan the last round saw (hand frame): bridges cut out
  int bridge_faces = 0;          // scan faces cut out as bridges between fingers
  std::optional<ForearmKnee> forearm_knee;  // the last round's (hand frame, from its wrist ring)
  std::vector<double> step_moves_mm;  // per shape iteration, the posed vertices' mean displacement
  double first_pose_seconds = 0.0;     // the first pose (of the prior's mean) ...
  double finger_search_seconds = 0.0;  // ... and its finger search
  // Of `seconds`: the rounds' closest-point matching and shape solves (timed in the
  // accelerated steps only: 0 with anderson_depth 0), and their pose refits.
  double match_seconds = 0.0;
  double solve_seconds = 0.0;
  double repose_seconds = 0.0;
  double seconds = 0.0;
  nlohmann::json ToJson() const;
};

// The template with its rest shape replaced (same topology, labels and joint vertex sets;
// normals recomputed; the thumb's CMC pivot moved with its surroundings).
model::HandTemplate WithRestShape(const model::HandTemplate& hand_template, const Vertices& rest);

// Arguments as for FitArticulatedPose (the scan in the hand frame); prior: ShapePriorFromModel.
ShapePriorFit FitShapePrior(const model::HandTemplate& hand_template, const model::SkinningWeights& weights,
                            const ShapePrior& prior, const TriangleTree& scan_query, const Vertices& scan_face_normals,
                            const TriangleMesh& scan, const Vertices& scan_vertex_normals,
                            const std::vector<bool>& wrist_cap, const ShapePriorOptions& options = {});

}  // namespace hs::reg
