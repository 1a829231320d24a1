#pragma once
// Scan preparation and hand-aware rigid alignment of the template to a scan in any
// orientation, without manual landmarks.
//
// Frames. The template lives in the hand frame (x radial, y distal, z palmar, wrist
// at the origin; right hand). A left-hand scan is mirrored (x -> -x in scan
// coordinates, faces flipped) into a right hand first; `hand_from_scan` then maps the
// mirrored scan into the hand frame. ToHandFrame / FromHandFrame apply the whole map.
//
// Method. Candidate rotations pair the principal axes of the scan with those of the
// template (every sign and the two orders of the minor axes), for the scan as it is
// and mirrored; each is scored by a few trimmed rigid ICP iterations (template
// samples to their closest scan points, normals compatible). The best candidate gives
// the chirality; the score gap to the best of the other chirality is the margin.
// Template vertices on the wrist cap are left out (the scan goes on into the
// forearm there), and scan points beyond the template's wrist plane (y < 0 in the hand
// frame) are the forearm.
#include <array>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "core/transform.h"
#include "model/hand_template.h"
#include "register/scan_digits.h"

namespace hs::reg {

enum class Chirality { kRight, kLeft };
const char* ChiralityName(Chirality c);

struct ScanPreparationOptions {
  // Every scan coordinate is multiplied by this first (1000 for a scan in metres).
  // Sizes are never guessed: a scan whose size is outside the limits below is an error.
  double scale = 1.0;
  // Accepted range of the scan's bounding-box diagonal after scaling (hand plus forearm
  // stub; an adult hand is about 190 mm long, 250 to 330 mm diagonal with the stub).
  double min_diagonal_mm = 80.0;
  double max_diagonal_mm = 700.0;
  // Only the largest connected component is kept; others are dropped with a warning.
  // A second component with at least this fraction of the largest's faces makes the
  // scan ambiguous (two hands, or a hand broken in two): InputError.
  double max_second_component_fraction = 0.2;
  void Check() const;
};

struct PreparedScan {
  TriangleMesh mesh;          // scaled, largest component only (vertices re-indexed)
  int num_components = 0;     // in the input
  int dropped_faces = 0;      // faces of the dropped components
  double diagonal_mm = 0.0;   // bounding-box diagonal of the kept part
  std::vector<std::string> warnings;
};

// Throws InputError for an empty scan, non-finite or out-of-range face data, a size
// outside the limits (naming the size and the --scale to use), or ambiguous components.
PreparedScan PrepareScan(const TriangleMesh& scan, const ScanPreparationOptions& options = {});

struct InitialAlignmentOptions {
  bool detect_chirality = true;         // false: the scan is taken as a right hand
  // true: when the digits were found on the scan and the template, the candidates are one per
  // chirality, started from them (webs, tips, wrist) instead of from the principal axes.
  // RegisterScan tries this when the principal axes' registration fails its self-check.
  bool use_digits = true;
  bool estimate_scale = false;          // true: a similarity (template size fitted to the scan)
  int candidate_samples = 400;          // template vertices used per candidate
  int num_samples = 1500;               // ... and to refine the best
  int candidate_iterations = 12;        // trimmed ICP iterations per candidate
  int refine_iterations = 30;           // for the best candidates, with all samples
  // How many of the best candidates are refined. 2 since the eighth session: the 10-subject
  // standard, wide and left-hand benchmarks came out identical with 4, 1.0 s per scan faster.
  int num_refined = 2;
  // Scan -> template matches in the refinement (scan vertices distal of the template's
  // wrist plane, about this many; 0: none): a template shorter or longer than the hand is
  // then pulled to its middle instead of sliding along the forearm.
  int reverse_samples = 1500;
  double inlier_distance_mm = 5.0;      // a match closer than this counts for fitness / rmse
  double max_normal_angle_deg = 60.0;   // between template and scan normals for a match
  void Check() const;
};

struct InitialAlignment {
  Chirality chirality = Chirality::kRight;
  Sim3d hand_from_scan;      // (mirrored if left) scan -> hand frame
  double fitness = 0.0;      // fraction of template samples with an inlier match
  double inlier_rmse = 0.0;  // mm, over those
  double score = 0.0;        // what candidates were ranked by (lower is better), mm^2
  double chirality_margin = 0.0;  // score of the best other-chirality candidate minus score
  int num_candidates = 0;
  bool from_digits = false;  // the digits found on the scan chose the candidates
  nlohmann::json ToJson() const;
};

// Template vertices on the wrist cap (hand frame: y near 0, normal along -y): they have
// no counterpart on a scan that continues into the forearm.
std::vector<bool> WristCapVertices(const model::HandTemplate& hand_template);

// scan: a prepared scan (PrepareScan), mm. scan_digits, template_digits: FindScanDigits of
// the scan and of the template's mesh (hand frame); either null or not found: the principal
// axes' candidates.
InitialAlignment AlignTemplateToScan(const model::HandTemplate& hand_template, const TriangleMesh& scan,
                                     const InitialAlignmentOptions& options = {},
                                     const ScanDigits* scan_digits = nullptr,
                                     const ScanDigits* template_digits = nullptr);

// The scan (vertices and faces) in the hand frame: mirrored if left (faces flipped to
// stay outward), then hand_from_scan applied.
TriangleMesh ToHandFrame(const InitialAlignment& alignment, const TriangleMesh& scan);
// Points of the hand frame back to scan coordinates (#P x 3).
Vertices FromHandFrame(const InitialAlignment& alignment, const Vertices& P_hand);
// x -> -x, for left hands.
Vertices MirrorX(const Vertices& V);
Faces FlipFaces(const Faces& F);

}  // namespace hs::reg
