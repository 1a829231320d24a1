#pragma once
// The registration stage: every template vertex gets its place on a scan of its own
// topology, so the scan can enter the skeleton, posture correction and SSM stages.
//
//   prepare     scale (never guessed), the largest component, size sanity (PrepareScan)
//   align       hand-aware rigid alignment and left/right detection (AlignTemplateToScan)
//   pose        skeleton-driven articulated ICP of the template (FitArticulatedPose)
//   refine      optimal-step non-rigid ICP (NonRigidIcp)
//   report      residuals, confidence, joints, warnings (fused fingers, holes, residuals)
//
// Another method (the spherical map of Lee & Kazhdan 2019, register/spherical_*) plugs in
// through `initial`: template-topology vertex positions on the scan, which replace the
// align and pose steps and are refined by NICP.
#include <array>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "core/mesh.h"
#include "core/surface_distance.h"
#include "core/transform.h"
#include "model/hand_template.h"
#include "model/skeleton.h"
#include "model/skinning.h"
#include "register/articulated_pose.h"
#include "register/initial_alignment.h"
#include "register/nonrigid_icp.h"
#include "register/registration_check.h"
#include "register/scan_digits.h"
#include "register/shape_prior.h"

namespace hs::reg {

enum class RegistrationMethod {
  kNicp,       // align + skeleton pose + NICP
  kSpherical,  // NICP from an initial map given by the spherical method (needs `initial`)
  kAuto,       // kSpherical when an initial map is given, else kNicp
};
const char* MethodName(RegistrationMethod m);
// "nicp", "spherical", "auto"; InputError naming the value otherwise.
RegistrationMethod ParseMethod(const std::string& name);

struct RegistrationOptions {
  RegistrationMethod method = RegistrationMethod::kNicp;
  ScanPreparationOptions preparation;
  ScanDigitOptions digits;
  InitialAlignmentOptions alignment;
  bool skeleton_pose = true;  // false: NICP starts from the rigidly aligned template
  ArticulatedPoseOptions pose;
  // Optional population shape prior (register/shape_prior.h; not owned, must outlive the
  // call): replaces the pose step's free bone scales by a fit in the prior's shape space.
  const ShapePrior* shape_prior = nullptr;
  ShapePriorOptions shape_prior_fit;
  // true: when the registration with the prior does not pass its self-check, it is tried
  // without the prior too, and the better verdict kept (the prior must not make a hand
  // outside its span worse).
  bool release_shape_prior = true;
  NicpOptions nicp;
  // A scan cut open (ScanDigits::wrist_is_cut): when the posed template's wrist ring lies
  // within this distance of the cut (mm, along the hand), the cut is taken for the wrist and
  // NICP pulls the ring onto it (landmarks). Farther off it is a forearm's cut, left alone,
  // and the self-check asks for review beyond its own limit (the same 6 mm): a forearm stub
  // and a palm longer than the prior's span look alike there. 0: never.
  double wrist_cut_reach_mm = 6.0;
  // Below this fitness of the pose step (fraction of template samples matched within
  // its last threshold) the scan does not look like a hand: InputError, unless
  // allow_low_confidence (then the result carries a warning and low_confidence).
  double min_fitness = 0.6;
  double min_alignment_fitness = 0.3;  // the same test right after the rigid alignment
  bool allow_low_confidence = false;
  // Fused fingers: scan vertices farther than unexplained_mm from the registered surface
  // and within bridge_mm of both of two neighbouring fingers; at least
  // min_bridge_vertices of them suspect the pair.
  double unexplained_mm = 1.5;
  double bridge_mm = 6.0;
  int min_bridge_vertices = 15;
  // A part with less than this fraction of its vertices matched is a low-confidence region.
  double min_part_coverage = 0.7;
  // Warn when the 95th percentile of matched residuals exceeds this.
  double max_residual_p95_mm = 1.0;
  RegistrationCheckOptions check;
  void Check() const;
};

// "standard" (the scanning posture) or "wide" (flexed fingers: more articulated sweeps of
// the first pose from a wider match radius); InputError naming any other preset.
RegistrationOptions RegistrationOptionsForPreset(const std::string& preset);

struct InitialCorrespondence {
  Vertices V;               // #V(template) x 3, template vertex positions on the scan (scan frame, mm)
  std::string method = "spherical";
};

struct RegistrationTimings {
  double prepare = 0, digits = 0, align = 0, pose = 0, nicp = 0, report = 0, total = 0;  // seconds
};

struct RegistrationResult {
  std::string method;
  TriangleMesh registered;       // template topology, scan frame (faces flipped for a left hand: outward)
  Eigen::VectorXd residual;      // #V: distance to the scan surface, mm
  Eigen::VectorXd confidence;    // #V: 1 matched to the scan, 0 not (over a hole, wrist cap, rejected)
  model::KeyPoints joints;       // 21 x 3 (16 joints, 5 fingertips) by the template's vertex sets, scan frame
  Chirality chirality = Chirality::kRight;
  ScanDigits scan_digits;        // found on the prepared scan (scan frame)
  RegistrationCheck check;       // the self-check's verdict
  // A scan cut at the wrist: the posed template's wrist ring distal of the cut before NICP
  // (mm), and whether NICP pulled the ring onto the cut (RegistrationOptions::wrist_cut_reach_mm).
  double wrist_offset_mm = std::numeric_limits<double>::quiet_NaN();
  bool wrist_pulled_to_cut = false;
  InitialAlignment alignment;    // includes hand_from_scan (of the mirrored scan for a left hand)
  ArticulatedPose pose;          // empty bone transforms when not run
  ShapePriorFit shape_fit;       // empty coefficients when no shape prior was given
  NicpResult nicp;
  DistanceStats residual_matched;  // over matched vertices
  DistanceStats residual_all;
  double scan_scale = 1.0;
  int scan_components = 1;
  std::vector<std::pair<int, int>> fused_pairs;  // neighbouring digits (0 thumb .. 4 little) bridged
  std::vector<std::string> low_confidence_parts;
  bool low_confidence = false;
  std::vector<std::string> warnings;
  RegistrationTimings seconds;
  nlohmann::json ToJson() const;
};

// weights: the template's skinning weights (model::ComputeSkinningWeights). scan: any
// topology, mm (or options.preparation.scale). Throws InputError for bad scans (see
// PrepareScan) and for scans that do not look like a hand (see min_fitness).
RegistrationResult RegisterScan(const model::HandTemplate& hand_template, const model::SkinningWeights& weights,
                                const TriangleMesh& scan, const RegistrationOptions& options = {},
                                const InitialCorrespondence* initial = nullptr);

}  // namespace hs::reg
