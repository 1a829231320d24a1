#pragma once
// The registration's check of its own result, without ground truth (docs/REGISTRATION.md,
// "Self-check"): whether every scan digit got exactly one template digit, how far the scan's
// hand surface is from the registered one and back, whether faces are inverted or folded,
// and whether a part is stretched against the rest. A verdict of ok, review or failed with
// its reasons; the scan session stops on anything but ok unless a person accepts it.
//
// The hand region is distal of the registered template's wrist plane by hand_region_mm (the
// forearm stub of a scan is no part of the hand). Digit coverage needs the scan's own digits
// (register/scan_digits.h); without them the check says so and judges by the rest.
#include <array>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "core/surface_distance.h"
#include "model/hand_template.h"
#include "register/scan_digits.h"
#include "register/triangle_tree.h"

namespace hs::reg {

enum class Verdict { kOk, kReview, kFailed };
const char* VerdictName(Verdict v);

struct RegistrationCheckOptions {
  double hand_region_mm = 8.0;         // distal of the registered wrist plane
  // Scan -> registered distances over the scan's hand region (a scan finger no template
  // finger covers shows here, not the other way round): the 95th and the 99.5th percentile
  // (a fingertip left uncovered is more than 0.5 % of a hand's surface, a scanner's spike
  // much less).
  double review_scan_p95_mm = 1.5;
  double failed_scan_p95_mm = 4.0;
  double review_scan_p995_mm = 5.0;
  double failed_scan_p995_mm = 10.0;
  double review_registered_p95_mm = 1.5;  // registered -> scan, hand region
  // A scan cut at the wrist (no forearm): the registered wrist ring farther than this distal
  // of the cut.
  double review_wrist_distal_of_cut_mm = 6.0;
  double failed_registered_p95_mm = 4.0;
  double covered_mm = 3.0;             // a scan point this close to a template digit is covered by it
  double min_digit_share = 0.6;        // a scan digit's covered points, share of the template digit covering most
  // Faces of the registration facing against the scan surface they lie on (within
  // covered_mm), or against their neighbours (folded), as fractions of the hand's faces.
  // Right registrations with the shape prior show 0.2 to 0.45 % (the thenar crease).
  double review_inverted_fraction = 0.01;
  double failed_inverted_fraction = 0.03;
  // A part's median edge length against the whole hand's, as a factor of the template's ratio.
  double review_part_stretch = 1.5;
  double failed_part_stretch = 2.2;
  void Check() const;
};

struct RegistrationCheck {
  Verdict verdict = Verdict::kOk;
  std::vector<std::string> reasons;         // one per finding that set the verdict (empty when ok)
  std::vector<std::string> notes;           // what could not be checked
  DistanceStats scan_to_registered;         // mm, hand region
  double scan_to_registered_p995_mm = 0.0;  // its 99.5th percentile
  DistanceStats registered_to_scan;         // mm, hand region
  // Per scan digit (thumb .. little as the scan's own finder named them): the template digit
  // covering most of it (-1: none) and that digit's share of its covered points; the scan
  // tip's distance to the registered surface.
  std::array<int, 5> template_digit_on_scan_digit{-1, -1, -1, -1, -1};
  std::array<double, 5> digit_share{};
  std::array<double, 5> scan_tip_distance_mm{};
  bool digits_checked = false;
  double wrist_distal_of_cut_mm = 0.0;      // the registered wrist ring along the hand from the scan's cut (0: no cut)
  double inverted_fraction = 0.0;
  double folded_fraction = 0.0;
  std::array<double, 16> part_stretch{};    // per part, relative to the hand (1: as the template)
  const char* VerdictName() const { return reg::VerdictName(verdict); }
  nlohmann::json ToJson() const;
};

// registered: #V(template) x 3, the registration in the hand frame; scan: the scan in the
// same frame (outward faces) with its tree and face normals; digits: FindScanDigits of the
// same scan (vertex order as scan's), its places moved into the same frame.
RegistrationCheck CheckRegistration(const model::HandTemplate& hand_template, const Vertices& registered,
                                    const TriangleMesh& scan, const TriangleTree& scan_query,
                                    const Vertices& scan_face_normals, const ScanDigits& digits,
                                    const RegistrationCheckOptions& options = {});

}  // namespace hs::reg
