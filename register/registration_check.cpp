#include "register/registration_check.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "model/hand_topology.h"

namespace hs::reg {

namespace {

constexpr std::array<const char*, 5> kDigitNames = {"thumb", "index", "middle", "ring", "little"};


Eigen::Vector3d FaceNormal(const Vertices& V, const Faces& F, int f) {
  const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
  const Eigen::Vector3d n = (b - a).cross(c - a);
  return n.norm() > 0 ? Eigen::Vector3d(n.normalized()) : Eigen::Vector3d::Zero();
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

}  // namespace

const char* VerdictName(Verdict v) {
  switch (v) {
    case Verdict::kOk: return "ok";
    case Verdict::kReview: return "review";
    case Verdict::kFailed: return "failed";
  }
  return "?";
}

void RegistrationCheckOptions::Check() const {
  HS_CHECK(hand_region_mm >= 0, "hand_region_mm ", hand_region_mm);
  HS_CHECK(review_scan_p95_mm > 0 && failed_scan_p95_mm >= review_scan_p95_mm, "scan p95 limits");
  HS_CHECK(review_scan_p995_mm > 0 && failed_scan_p995_mm >= review_scan_p995_mm, "scan p99.5 limits");
  HS_CHECK(review_registered_p95_mm > 0 && failed_registered_p95_mm >= review_registered_p95_mm, "registered p95 limits");
  HS_CHECK(review_wrist_distal_of_cut_mm > 0, "review_wrist_distal_of_cut_mm ", review_wrist_distal_of_cut_mm);
  HS_CHECK(covered_mm > 0 && min_digit_share > 0 && min_digit_share <= 1, "digit coverage ", covered_mm, " ",
           min_digit_share);
  HS_CHECK(review_inverted_fraction > 0 && failed_inverted_fraction >= review_inverted_fraction, "inverted limits");
  HS_CHECK(review_part_stretch > 1 && failed_part_stretch >= review_part_stretch, "stretch limits");
}

RegistrationCheck CheckRegistration(const model::HandTemplate& t, const Vertices& X, const TriangleMesh& scan,
                                    const TriangleTree& scan_query, const Vertices& scan_face_normals,
                                    const ScanDigits& digits, const RegistrationCheckOptions& o) {
  o.Check();
  const int nv = t.mesh.NumVertices();
  HS_CHECK(X.rows() == nv, "registered vertices ", X.rows(), " template ", nv);
  HS_CHECK(!digits.found || static_cast<int>(digits.digit_of_vertex.size()) == scan.NumVertices(), "digit labels");
  RegistrationCheck c;
  Verdict& verdict = c.verdict;
  auto flag = [&](Verdict level, std::string reason) {
    verdict = std::max(verdict, level);
    c.reasons.push_back(std::move(reason));
  };

  // The hand region: distal of the registered wrist ring, along wrist -> palm centre.
  Eigen::Vector3d wrist = Eigen::Vector3d::Zero(), palm = Eigen::Vector3d::Zero();
  for (int v : t.joint_vertices[model::kWrist]) wrist += X.row(v).transpose();
  for (int v : t.joint_vertices[model::kPalmCentre]) palm += X.row(v).transpose();
  wrist /= std::max<size_t>(1, t.joint_vertices[model::kWrist].size());
  palm /= std::max<size_t>(1, t.joint_vertices[model::kPalmCentre].size());
  const Eigen::Vector3d axis = (palm - wrist).normalized();
  auto in_hand = [&](const Eigen::Vector3d& p) { return (p - wrist).dot(axis) > o.hand_region_mm; };
  const Vertices rest_normals = t.mesh.HasNormals() ? t.mesh.normals : VertexNormals(t.mesh);

  TriangleMesh reg;
  reg.V = X;
  reg.F = t.mesh.F;
  const TriangleTree reg_query(reg);
  const Faces& F = t.mesh.F;

  // Scan -> registered over the scan's hand region; per scan digit, which template digit covers it.
  const int ns = scan.NumVertices();
  Eigen::VectorXd scan_d = Eigen::VectorXd::Constant(ns, -1.0);
  std::vector<int> covering(ns, -2);  // template digit (-1 palm) of the closest registered point, -2 none
#pragma omp parallel for schedule(static)
  for (int s = 0; s < ns; ++s) {
    const Eigen::Vector3d p = scan.V.row(s).transpose();
    if (!in_hand(p)) continue;
    const TriangleTree::Hit h = reg_query.Closest(p);
    scan_d(s) = h.distance;
    if (h.face >= 0 && h.distance < o.covered_mm) {
      int corner;
      h.barycentric.maxCoeff(&corner);
      covering[s] = model::DigitOfPart(t.mesh.labels[F(h.face, corner)]);
    }
  }
  std::vector<double> scan_hand;
  for (int s = 0; s < ns; ++s)
    if (scan_d(s) >= 0) scan_hand.push_back(scan_d(s));
  c.scan_to_registered = Summarize(Eigen::Map<const Eigen::VectorXd>(scan_hand.data(), scan_hand.size()));
  c.scan_to_registered_p995_mm = scan_hand.empty() ? 0.0 : Quantile(scan_hand, 0.995);

  // Registered -> scan over the template's hand region (the wrist cap is inside the forearm).
  std::vector<double> reg_hand;
  std::vector<bool> vertex_in_hand(nv, false);
  for (int i = 0; i < nv; ++i) vertex_in_hand[i] = in_hand(X.row(i).transpose()) && t.mesh.V(i, 1) > 1.5;
  std::vector<double> reg_d(nv, -1.0);
#pragma omp parallel for schedule(static)
  for (int i = 0; i < nv; ++i)
    if (vertex_in_hand[i]) reg_d[i] = scan_query.Closest(X.row(i).transpose()).distance;
  for (int i = 0; i < nv; ++i)
    if (reg_d[i] >= 0) reg_hand.push_back(reg_d[i]);
  c.registered_to_scan = Summarize(Eigen::Map<const Eigen::VectorXd>(reg_hand.data(), reg_hand.size()));

  const double p95 = c.scan_to_registered.p95, p995 = c.scan_to_registered_p995_mm;
  if (p95 > o.failed_scan_p95_mm || p995 > o.failed_scan_p995_mm)
    flag(Verdict::kFailed, Concat("scan surface the registration does not explain: scan -> registered p95 ", p95,
                                  " mm, p99.5 ", p995, " mm (limits ", o.failed_scan_p95_mm, ", ",
                                  o.failed_scan_p995_mm, ")"));
  else if (p95 > o.review_scan_p95_mm || p995 > o.review_scan_p995_mm)
    flag(Verdict::kReview, Concat("scan surface far from the registration: scan -> registered p95 ", p95,
                                  " mm, p99.5 ", p995, " mm (limits ", o.review_scan_p95_mm, ", ",
                                  o.review_scan_p995_mm, ")"));
  if (c.registered_to_scan.p95 > o.failed_registered_p95_mm)
    flag(Verdict::kFailed, Concat("registered hand off the scan: registered -> scan p95 ", c.registered_to_scan.p95,
                                  " mm (limit ", o.failed_registered_p95_mm, ")"));
  else if (c.registered_to_scan.p95 > o.review_registered_p95_mm)
    flag(Verdict::kReview, Concat("registered hand off the scan: registered -> scan p95 ", c.registered_to_scan.p95,
                                  " mm (limit ", o.review_registered_p95_mm, ")"));

  // A scan cut at the wrist: the template's wrist ring belongs at the cut. Distal of it, the
  // template's proximal palm and wrist cap lie inside the scan's palm.
  if (digits.found && digits.wrist_is_cut) {
    c.wrist_distal_of_cut_mm = (wrist - digits.wrist).dot(axis);
    if (c.wrist_distal_of_cut_mm > o.review_wrist_distal_of_cut_mm)
      flag(Verdict::kReview, Concat("the template's wrist lies ", c.wrist_distal_of_cut_mm,
                                    " mm distal of the scan's wrist cut (limit ", o.review_wrist_distal_of_cut_mm,
                                    "): its palm is too short or slid along the hand"));
  }

  // Digit coverage: every scan digit covered by one template digit, each by another.
  if (digits.found) {
    c.digits_checked = true;
    std::array<std::array<int, 6>, 5> votes{};  // [scan digit][template digit + 1]
    std::array<int, 5> total{};
    for (int s = 0; s < ns; ++s) {
      const int sd = digits.digit_of_vertex[s];
      if (sd < 0 || covering[s] == -2) continue;
      ++votes[sd][covering[s] + 1];
      ++total[sd];
    }
    std::array<int, 5> covered_by_count{};
    for (int sd = 0; sd < 5; ++sd) {
      int best = -1, best_votes = 0;
      for (int td = 0; td < 5; ++td)
        if (votes[sd][td + 1] > best_votes) {
          best_votes = votes[sd][td + 1];
          best = td;
        }
      c.template_digit_on_scan_digit[sd] = best;
      c.digit_share[sd] = total[sd] > 0 ? static_cast<double>(best_votes) / total[sd] : 0.0;
      c.scan_tip_distance_mm[sd] = reg_query.Closest(digits.digits[sd].tip).distance;
      if (best >= 0) ++covered_by_count[best];
      if (best < 0 || c.digit_share[sd] < o.min_digit_share)
        flag(Verdict::kFailed, Concat("the scan's ", kDigitNames[sd], " is not covered by one template digit (",
                                      best < 0 ? std::string("none") : Concat(kDigitNames[best], " on ",
                                                                              static_cast<int>(100 * c.digit_share[sd]),
                                                                              " % of it"),
                                      "; its tip ", c.scan_tip_distance_mm[sd], " mm from the registration)"));
    }
    for (int td = 0; td < 5; ++td)
      if (covered_by_count[td] > 1)
        flag(Verdict::kFailed, Concat("the template's ", kDigitNames[td], " lies on ", covered_by_count[td],
                                      " scan digits"));
    // Names: with every scan digit covered once, the template's thumb must lie on the scan's
    // thumb (else the hand is turned over or mirrored); the finder can be wrong only where its
    // thumb was a close call. The fingers' order is the finder's weakest guess (fused
    // fingers move their webs): a mismatch there is a note.
    const bool thumb_sure = digits.thumb_margin_mm >= 8.0 || digits.thumb_thickest;
    bool bijective = true;
    for (int td = 0; td < 5; ++td) bijective = bijective && covered_by_count[td] == 1;
    if (bijective && c.template_digit_on_scan_digit[0] != 0) {
      flag(thumb_sure ? Verdict::kFailed : Verdict::kReview,
           Concat("the template's ", kDigitNames[c.template_digit_on_scan_digit[0]],
                  " lies on the scan's thumb (turned over or mirrored?)"));
    } else if (bijective) {
      bool named = true;
      for (int sd = 0; sd < 5; ++sd) named = named && c.template_digit_on_scan_digit[sd] == sd;
      if (!named) c.notes.push_back("the template's fingers lie on the scan's in another order than the scan's digit "
                                    "finding names them (fused fingers move their webs)");
    }
  } else {
    // Only a note: a finger fused by the reconstruction hides a digit from the finder on right
    // registrations too (a review there stopped the simulated chain), while touching fingers
    // can hide a digit shifted one over (docs/REGISTRATION.md, "Clinic postures and sizes").
    c.notes.push_back(Concat("digit coverage not checked: ", digits.reason));
  }

  // Inverted faces (against the scan surface they lie on) and folded ones (against their neighbours).
  std::vector<bool> face_in_hand(F.rows(), false);
  int hand_faces = 0;
  for (int f = 0; f < F.rows(); ++f) {
    face_in_hand[f] = vertex_in_hand[F(f, 0)] && vertex_in_hand[F(f, 1)] && vertex_in_hand[F(f, 2)];
    hand_faces += face_in_hand[f] ? 1 : 0;
  }
  Vertices N(F.rows(), 3), N0(F.rows(), 3);
  for (int f = 0; f < F.rows(); ++f) {
    N.row(f) = FaceNormal(X, F, f).transpose();
    N0.row(f) = FaceNormal(t.mesh.V, F, f).transpose();
  }
  std::vector<char> bad_face(F.rows(), 0);
#pragma omp parallel for schedule(static)
  for (int f = 0; f < F.rows(); ++f) {
    if (!face_in_hand[f]) continue;
    const Eigen::Vector3d centre = (X.row(F(f, 0)) + X.row(F(f, 1)) + X.row(F(f, 2))).transpose() / 3.0;
    const TriangleTree::Hit h = scan_query.Closest(centre, -1, o.covered_mm);
    if (h.face >= 0 && N.row(f).dot(scan_face_normals.row(h.face)) < -0.5) bad_face[f] = 1;
  }
  const int inverted = static_cast<int>(std::count(bad_face.begin(), bad_face.end(), 1));
  std::map<std::pair<int, int>, int> first_face;
  int folded = 0;
  for (int f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = std::min(F(f, k), F(f, (k + 1) % 3)), b = std::max(F(f, k), F(f, (k + 1) % 3));
      const auto [it, inserted] = first_face.try_emplace({a, b}, f);
      if (inserted) continue;
      const int g = it->second;
      if (!face_in_hand[f] || !face_in_hand[g]) continue;
      if (N.row(f).dot(N.row(g)) < -0.5 && N0.row(f).dot(N0.row(g)) > 0.0) {
        ++folded;
        bad_face[f] = bad_face[g] = 1;
      }
    }
  // The part holding most of them, for the reason.
  std::array<int, model::kNumParts> bad_per_part{};
  for (int f = 0; f < F.rows(); ++f)
    if (bad_face[f]) ++bad_per_part[t.mesh.labels[F(f, 0)]];
  const int worst_part =
      static_cast<int>(std::max_element(bad_per_part.begin(), bad_per_part.end()) - bad_per_part.begin());
  c.inverted_fraction = hand_faces > 0 ? static_cast<double>(inverted) / hand_faces : 0.0;
  c.folded_fraction = hand_faces > 0 ? static_cast<double>(folded) / hand_faces : 0.0;
  const double bad = std::max(c.inverted_fraction, c.folded_fraction);
  if (bad > o.review_inverted_fraction)
    flag(bad > o.failed_inverted_fraction ? Verdict::kFailed : Verdict::kReview,
         Concat("faces inverted against the scan (", 100 * c.inverted_fraction, " % of the hand's) or folded (",
                100 * c.folded_fraction, " %), most on part ", model::kPartNames[worst_part], " (",
                bad_per_part[worst_part], " faces)"));

  // Per-part stretch: a part's median edge ratio (registered / template) against the hand's.
  std::array<std::vector<double>, model::kNumParts> part_ratios;
  std::vector<double> all_ratios;
  for (int f = 0; f < F.rows(); ++f) {
    if (!face_in_hand[f]) continue;
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      if (a > b || t.mesh.labels[a] != t.mesh.labels[b]) continue;
      const double rest = (t.mesh.V.row(a) - t.mesh.V.row(b)).norm();
      if (rest <= 0) continue;
      const double ratio = (X.row(a) - X.row(b)).norm() / rest;
      part_ratios[t.mesh.labels[a]].push_back(ratio);
      all_ratios.push_back(ratio);
    }
  }
  const double hand_ratio = Median(all_ratios);
  for (int p = 0; p < model::kNumParts; ++p) {
    if (part_ratios[p].size() < 20 || hand_ratio <= 0) continue;
    c.part_stretch[p] = Median(part_ratios[p]) / hand_ratio;
    const double s = std::max(c.part_stretch[p], 1.0 / std::max(c.part_stretch[p], 1e-9));
    if (s > o.review_part_stretch)
      flag(s > o.failed_part_stretch ? Verdict::kFailed : Verdict::kReview,
           Concat("part ", model::kPartNames[p], " stretched ", c.part_stretch[p], " x against the hand"));
  }
  return c;
}

nlohmann::json RegistrationCheck::ToJson() const {
  nlohmann::json digits = nlohmann::json::array();
  for (int sd = 0; sd < 5; ++sd)
    digits.push_back({{"scan_digit", kDigitNames[sd]},
                      {"template_digit", template_digit_on_scan_digit[sd] < 0
                                             ? nlohmann::json(nullptr)
                                             : nlohmann::json(kDigitNames[template_digit_on_scan_digit[sd]])},
                      {"share", digit_share[sd]},
                      {"scan_tip_distance_mm", scan_tip_distance_mm[sd]}});
  nlohmann::json stretch = nlohmann::json::object();
  for (int p = 0; p < model::kNumParts; ++p)
    if (part_stretch[p] > 0) stretch[std::string(model::kPartNames[p])] = part_stretch[p];
  return {{"verdict", VerdictName()},
          {"reasons", reasons},
          {"notes", notes},
          {"scan_to_registered_mm", hs::ToJson(scan_to_registered)},
          {"scan_to_registered_p995_mm", scan_to_registered_p995_mm},
          {"registered_to_scan_mm", hs::ToJson(registered_to_scan)},
          {"digits_checked", digits_checked},
          {"wrist_distal_of_cut_mm", wrist_distal_of_cut_mm},
          {"digits", digits_checked ? digits : nlohmann::json(nullptr)},
          {"inverted_fraction", inverted_fraction},
          {"folded_fraction", folded_fraction},
          {"part_stretch", stretch}};
}

}  // namespace hs::reg
