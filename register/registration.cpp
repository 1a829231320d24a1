#include "register/registration.h"

#include <chrono>
#include <cmath>
#include <limits>
#include <optional>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "core/timing.h"
#include "model/hand_topology.h"

namespace hs::reg {

namespace {

using Clock = std::chrono::steady_clock;
Vertices FaceNormalsOf(const TriangleMesh& m) {
  Vertices N(m.NumFaces(), 3);
  for (int f = 0; f < m.NumFaces(); ++f) {
    const Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
    const Eigen::Vector3d n = (b - a).cross(c - a);
    N.row(f) = n.norm() > 0 ? Eigen::RowVector3d(n.normalized().transpose()) : Eigen::RowVector3d::Zero();
  }
  return N;
}


// The alignment implied by an initial template-topology map (from another method):
// the rigid fit of the template, or of its mirror image, whichever fits better.
InitialAlignment AlignmentFromMap(const model::HandTemplate& t, const Vertices& V_scan) {
  const Eigen::Matrix3d M = Eigen::Vector3d(-1, 1, 1).asDiagonal();
  InitialAlignment best;
  double best_rms = std::numeric_limits<double>::infinity(), other_rms = best_rms;
  for (int ch = 0; ch < 2; ++ch) {
    const Vertices model = ch == 1 ? MirrorX(t.mesh.V) : t.mesh.V;
    const Rigid3d s = FitRigid(model, V_scan);
    const double rms = std::sqrt((Transform(s, model) - V_scan).rowwise().squaredNorm().mean());
    if (rms < best_rms) {
      other_rms = best_rms;
      best_rms = rms;
      Sim3d sim;
      sim.rotation = s.rotation;
      sim.translation = s.translation;
      if (ch == 1) {
        sim.rotation = Eigen::Quaterniond(Eigen::Matrix3d(M * s.rotation.toRotationMatrix() * M)).normalized();
        sim.translation = M * s.translation;
      }
      best.hand_from_scan = sim.Inverse();
      best.chirality = ch == 1 ? Chirality::kLeft : Chirality::kRight;
      best.inlier_rmse = rms;
      best.fitness = 1.0;
    } else {
      other_rms = std::min(other_rms, rms);
    }
  }
  best.score = best_rms * best_rms;
  best.chirality_margin = other_rms * other_rms - best.score;
  best.num_candidates = 2;
  return best;
}

}  // namespace

const char* MethodName(RegistrationMethod m) {
  switch (m) {
    case RegistrationMethod::kNicp: return "nicp";
    case RegistrationMethod::kSpherical: return "spherical";
    case RegistrationMethod::kAuto: return "auto";
  }
  return "?";
}

RegistrationMethod ParseMethod(const std::string& name) {
  if (name == "nicp") return RegistrationMethod::kNicp;
  if (name == "spherical") return RegistrationMethod::kSpherical;
  if (name == "auto") return RegistrationMethod::kAuto;
  throw InputError(Concat("registration method '", name, "' is not one of nicp, spherical, auto"));
}

RegistrationOptions RegistrationOptionsForPreset(const std::string& preset) {
  RegistrationOptions o;
  if (preset == "wide") {
    o.pose.sweeps = 12;
    o.pose.start_distance_mm = 30.0;
    o.shape_prior_fit.first_pose.sweeps = 12;
    o.shape_prior_fit.first_pose.start_distance_mm = 30.0;
  } else if (preset != "standard") {
    throw InputError(Concat("registration preset '", preset, "' is not one of standard, wide"));
  }
  return o;
}

void RegistrationOptions::Check() const {
  preparation.Check();
  digits.Check();
  alignment.Check();
  check.Check();
  pose.Check();
  nicp.Check();
  shape_prior_fit.Check();
  HS_CHECK(min_fitness >= 0 && min_fitness <= 1, "min_fitness ", min_fitness);
  HS_CHECK(min_alignment_fitness >= 0 && min_alignment_fitness <= 1, "min_alignment_fitness ", min_alignment_fitness);
  HS_CHECK(unexplained_mm > 0 && bridge_mm > 0 && min_bridge_vertices >= 1, "fused finger parameters ",
           unexplained_mm, " ", bridge_mm, " ", min_bridge_vertices);
  HS_CHECK(min_part_coverage >= 0 && min_part_coverage <= 1, "min_part_coverage ", min_part_coverage);
  HS_CHECK(max_residual_p95_mm > 0, "max_residual_p95_mm ", max_residual_p95_mm);
  HS_CHECK(wrist_cut_reach_mm >= 0, "wrist_cut_reach_mm ", wrist_cut_reach_mm);
}

namespace {

// The digits' places (found in the scan's frame) in the hand frame of `alignment`.
ScanDigits DigitsInHandFrame(const InitialAlignment& alignment, ScanDigits digits) {
  TriangleMesh points;
  points.V.resize(11, 3);
  for (int d = 0; d < 5; ++d) {
    points.V.row(2 * d) = digits.digits[d].tip.transpose();
    points.V.row(2 * d + 1) = digits.digits[d].base.transpose();
  }
  points.V.row(10) = digits.wrist.transpose();
  const Vertices P = ToHandFrame(alignment, points).V;
  for (int d = 0; d < 5; ++d) {
    digits.digits[d].tip = P.row(2 * d).transpose();
    digits.digits[d].base = P.row(2 * d + 1).transpose();
  }
  digits.wrist = P.row(10).transpose();
  return digits;
}

// The template's wrist rim: vertices outside the cap with a face on it.
std::vector<int> WristRimVertices(const Faces& F, const std::vector<bool>& cap) {
  std::vector<bool> rim(cap.size(), false);
  for (int f = 0; f < F.rows(); ++f) {
    const bool on_cap = cap[F(f, 0)] || cap[F(f, 1)] || cap[F(f, 2)];
    if (on_cap)
      for (int k = 0; k < 3; ++k) rim[F(f, k)] = rim[F(f, k)] || !cap[F(f, k)];
  }
  std::vector<int> out;
  for (size_t i = 0; i < rim.size(); ++i)
    if (rim[i]) out.push_back(static_cast<int>(i));
  return out;
}

// Landmarks that put the template's wrist rim (posed as V) on the scan's wrist cut (its
// loop, hand frame): each rim vertex to the nearest point of the loop's polyline. None
// when the scan is not cut at the wrist or the posed ring is more than reach_mm from the
// cut along the hand (the cut of a forearm, proximal of the wrist). *offset_mm: the ring's
// distance distal of the cut, NaN without a cut.
std::vector<NicpLandmark> WristCutLandmarks(const model::HandTemplate& t, const std::vector<int>& rim,
                                            const Vertices& V, const TriangleMesh& scan_hand,
                                            const ScanDigits& digits, double reach_mm, double* offset_mm) {
  *offset_mm = std::numeric_limits<double>::quiet_NaN();
  if (!digits.found || !digits.wrist_is_cut || digits.wrist_loop.size() < 3) return {};
  auto centroid = [&](const std::vector<int>& rows, const Vertices& X) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const int v : rows) c += X.row(v).transpose();
    return Eigen::Vector3d(c / static_cast<double>(rows.size()));
  };
  const Eigen::Vector3d ring = centroid(t.joint_vertices[model::kWrist], V);
  const Eigen::Vector3d axis = (centroid(t.joint_vertices[model::kPalmCentre], V) - ring).normalized();
  const Eigen::Vector3d cut = centroid(digits.wrist_loop, scan_hand.V);
  *offset_mm = (ring - cut).dot(axis);
  if (std::abs(*offset_mm) > reach_mm) return {};
  const std::vector<int>& loop = digits.wrist_loop;
  std::vector<NicpLandmark> out;
  out.reserve(rim.size());
  for (const int v : rim) {
    const Eigen::Vector3d p = V.row(v).transpose();
    NicpLandmark best{v, scan_hand.V.row(loop[0]).transpose()};
    double best_d2 = std::numeric_limits<double>::infinity();
    for (size_t k = 0; k < loop.size(); ++k) {
      const Eigen::Vector3d a = scan_hand.V.row(loop[k]).transpose();
      const Eigen::Vector3d b = scan_hand.V.row(loop[(k + 1) % loop.size()]).transpose();
      const double s = std::clamp((p - a).dot(b - a) / std::max(1e-12, (b - a).squaredNorm()), 0.0, 1.0);
      const Eigen::Vector3d q = a + s * (b - a);
      if ((q - p).squaredNorm() < best_d2) {
        best_d2 = (q - p).squaredNorm();
        best.point = q;
      }
    }
    out.push_back(best);
  }
  return out;
}

// Whether a rigid alignment keeps the thumbs together: the scan vertex nearest the centre of
// a template digit's middle part (the thumb's proximal phalanx) is on the scan's thumb for
// the template's thumb (or on no digit: the palm), and not for any finger. One finger over,
// or mirrored, it is not. The fingers' order is not asked for: the digit finder names fused
// fingers in another order (as the self-check, docs/REGISTRATION.md).
bool ThumbsAgree(const model::HandTemplate& t, const InitialAlignment& alignment, const TriangleMesh& scan,
                 const ScanDigits& digits) {
  const Vertices scan_hand = ToHandFrame(alignment, scan).V;
  for (int d = 0; d < 5; ++d) {
    const int part = 3 * d + 2;  // thumb_proximal, index_middle, ...
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    int count = 0;
    for (int i = 0; i < t.mesh.NumVertices(); ++i)
      if (t.mesh.labels[i] == part) {
        c += t.mesh.V.row(i).transpose();
        ++count;
      }
    int nearest = 0;
    (scan_hand.rowwise() - (c / std::max(1, count)).transpose()).rowwise().squaredNorm().minCoeff(&nearest);
    const int on = digits.digit_of_vertex[nearest];
    if (d == 0 ? on > 0 : on == 0) return false;
  }
  return true;
}

// One registration of a prepared scan; template_digits: the alignment starts from the digits
// (the scan's and these, the template's: InitialAlignmentOptions::use_digits); null: from the
// scan's principal axes, or `axes_alignment` when given (computed already).
RegistrationResult RegisterPrepared(const model::HandTemplate& t, const model::SkinningWeights& weights,
                                    const PreparedScan& prep, const ScanDigits& scan_digits,
                                    const RegistrationOptions& options, const InitialCorrespondence* initial,
                                    const ScanDigits* template_digits, const InitialAlignment* axes_alignment) {
  const auto start = Clock::now();
  const int nv = t.mesh.NumVertices();
  RegistrationResult r;
  r.method = initial ? Concat(initial->method, "+nicp") : std::string("nicp");
  r.scan_scale = options.preparation.scale;
  r.scan_components = prep.num_components;
  r.warnings = prep.warnings;
  r.scan_digits = scan_digits;
  auto t0 = Clock::now();
  t0 = Clock::now();
  const std::vector<bool> cap = WristCapVertices(t);
  Vertices V_init;
  if (initial) {
    r.alignment = AlignmentFromMap(t, options.preparation.scale * initial->V);
  } else if (axes_alignment && !template_digits) {
    r.alignment = *axes_alignment;
  } else {
    InitialAlignmentOptions alignment = options.alignment;
    alignment.use_digits = template_digits != nullptr;
    r.alignment = AlignTemplateToScan(t, prep.mesh, alignment, &r.scan_digits, template_digits);
  }
  r.chirality = r.alignment.chirality;
  // A shape that the rigid template barely touches is no hand: stop before the costly stages.
  if (!initial && r.alignment.fitness < options.min_alignment_fitness && !options.allow_low_confidence)
    throw InputError(Concat("scan does not look like a hand: the rigidly aligned template matched only ",
                            r.alignment.fitness, " of its samples (minimum ", options.min_alignment_fitness,
                            "; inlier rmse ", r.alignment.inlier_rmse, " mm)"));
  TriangleMesh scan_hand = ToHandFrame(r.alignment, prep.mesh);
  if (SignedVolume(scan_hand) < 0) scan_hand.F = FlipFaces(scan_hand.F);
  const TriangleTree query(scan_hand);
  const Vertices scan_normals = FaceNormalsOf(scan_hand);
  r.seconds.align = SecondsSince(t0);

  t0 = Clock::now();
  double fitness = r.alignment.fitness;
  if (initial) {
    TriangleMesh m;
    m.V = options.preparation.scale * initial->V;
    m.F = t.mesh.F;
    V_init = ToHandFrame(r.alignment, m).V;
  } else if (options.skeleton_pose && options.shape_prior) {
    r.shape_fit = FitShapePrior(t, weights, *options.shape_prior, query, scan_normals, scan_hand,
                                VertexNormals(scan_hand), cap, options.shape_prior_fit);
    r.pose = r.shape_fit.pose;
    V_init = r.pose.V;
    fitness = r.pose.fitness;
  } else if (options.skeleton_pose) {
    r.pose = FitArticulatedPose(t, weights, query, scan_normals, scan_hand.V, VertexNormals(scan_hand), cap,
                                options.pose);
    V_init = r.pose.V;
    fitness = r.pose.fitness;
  } else {
    V_init = t.mesh.V;
  }
  r.seconds.pose = SecondsSince(t0);
  if (fitness < options.min_fitness) {
    const std::string what = Concat("scan does not look like a hand: only ", fitness,
                                    " of the template matched it (minimum ", options.min_fitness,
                                    "; inlier rmse ", initial ? r.alignment.inlier_rmse : r.pose.inlier_rmse, " mm)");
    if (!options.allow_low_confidence) throw InputError(what);
    r.low_confidence = true;
    r.warnings.push_back(what);
  }

  t0 = Clock::now();
  NicpTemplateRegions regions;
  regions.excluded = cap;
  regions.wrist_ring = t.joint_vertices[model::kWrist];
  regions.palm_centre = t.joint_vertices[model::kPalmCentre];
  const std::vector<NicpLandmark> wrist_landmarks =
      options.wrist_cut_reach_mm > 0
          ? WristCutLandmarks(t, WristRimVertices(t.mesh.F, cap), V_init, scan_hand,
                              r.scan_digits, options.wrist_cut_reach_mm,
                              &r.wrist_offset_mm)
          : std::vector<NicpLandmark>{};
  r.wrist_pulled_to_cut = !wrist_landmarks.empty();
  if (r.shape_fit.bridge_faces > 0) {
    // NICP sees the scan without the tissue bridging fused fingers, as the prior fit did.
    const TriangleTree cut_query(r.shape_fit.scan);
    r.nicp = NonRigidIcp(V_init, t.mesh.F, r.shape_fit.scan, cut_query, options.nicp, regions, wrist_landmarks);
#pragma omp parallel for schedule(static)
    for (int i = 0; i < nv; ++i) r.nicp.residual(i) = query.Closest(r.nicp.V.row(i).transpose()).distance;
  } else {
    r.nicp = NonRigidIcp(V_init, t.mesh.F, scan_hand, query, options.nicp, regions, wrist_landmarks);
  }
  r.seconds.nicp = SecondsSince(t0);

  t0 = Clock::now();
  const double scale = r.alignment.hand_from_scan.scale;
  r.registered.V = FromHandFrame(r.alignment, r.nicp.V);
  r.registered.F = r.chirality == Chirality::kLeft ? FlipFaces(t.mesh.F) : t.mesh.F;
  r.registered.labels = t.mesh.labels;
  r.residual = r.nicp.residual / scale;
  r.confidence.resize(nv);
  std::vector<double> matched_residuals;
  for (int i = 0; i < nv; ++i) {
    r.confidence(i) = r.nicp.matched[i] ? 1.0 : 0.0;
    if (r.nicp.matched[i]) matched_residuals.push_back(r.residual(i));
  }
  r.residual_matched = Summarize(Eigen::Map<const Eigen::VectorXd>(matched_residuals.data(), matched_residuals.size()));
  r.residual_all = Summarize(r.residual);
  r.joints = model::EstimateKeyPoints(t, r.registered.V);

  // Coverage per part (the wrist cap never matches: left out).
  std::array<int, model::kNumParts> total{}, hit{};
  for (int i = 0; i < nv; ++i) {
    if (cap[i]) continue;
    ++total[t.mesh.labels[i]];
    if (r.nicp.matched[i]) ++hit[t.mesh.labels[i]];
  }
  for (int p = 0; p < model::kNumParts; ++p)
    if (total[p] > 0 && hit[p] < options.min_part_coverage * total[p]) {
      r.low_confidence_parts.emplace_back(model::kPartNames[p]);
      r.warnings.push_back(Concat("low confidence: part ", model::kPartNames[p], " has only ", hit[p], " of ",
                                  total[p], " vertices matched to the scan (holes or unexplained surface)"));
    }
  if (r.residual_matched.p95 > options.max_residual_p95_mm)
    r.warnings.push_back(Concat("large residuals: 95th percentile ", r.residual_matched.p95, " mm over matched vertices"));
  if (!initial && options.alignment.detect_chirality && r.alignment.chirality_margin < 1.0)
    r.warnings.push_back(Concat("left/right detection is uncertain (score margin ", r.alignment.chirality_margin,
                                " mm^2)"));

  // Fused fingers: scan surface the registered hand does not explain, close to two
  // neighbouring fingers at once (hand frame; the forearm, y < 0, is left out).
  {
    TriangleMesh reg;
    reg.V = r.nicp.V;
    reg.F = t.mesh.F;
    const TriangleTree reg_query(reg);
    std::array<std::optional<TriangleTree>, model::kNumDigits> digit_query;
    for (int d = 0; d < model::kNumDigits; ++d) {
      std::vector<int> faces;
      for (int f = 0; f < reg.NumFaces(); ++f) {
        bool all = true;
        for (int k = 0; k < 3; ++k) all = all && model::DigitOfPart(t.mesh.labels[reg.F(f, k)]) == d;
        if (all) faces.push_back(f);
      }
      if (faces.empty()) continue;
      TriangleMesh m;
      m.V = reg.V;
      m.F.resize(static_cast<int>(faces.size()), 3);
      for (size_t k = 0; k < faces.size(); ++k) m.F.row(static_cast<int>(k)) = reg.F.row(faces[k]);
      digit_query[d].emplace(m);
    }
    std::array<int, model::kNumDigits - 1> bridge{};
    const int ns = scan_hand.NumVertices();
#pragma omp parallel for schedule(static)
    for (int s = 0; s < ns; ++s) {
      const Eigen::Vector3d p = scan_hand.V.row(s).transpose();
      if (p.y() < 0) continue;
      if (reg_query.Within(p, options.unexplained_mm)) continue;
      for (int d = 0; d + 1 < model::kNumDigits; ++d) {
        if (!digit_query[d] || !digit_query[d + 1]) continue;
        if (digit_query[d]->Within(p, options.bridge_mm) && digit_query[d + 1]->Within(p, options.bridge_mm)) {
#pragma omp atomic
          ++bridge[d];
        }
      }
    }
    for (int d = 0; d + 1 < model::kNumDigits; ++d)
      if (bridge[d] >= options.min_bridge_vertices) {
        r.fused_pairs.emplace_back(d, d + 1);
        r.warnings.push_back(Concat("fingers fused suspected: ", d, "-", d + 1, " (", bridge[d],
                                    " scan vertices bridge them)"));
      }
  }
  r.check = CheckRegistration(t, r.nicp.V, scan_hand, query, scan_normals, DigitsInHandFrame(r.alignment, r.scan_digits),
                              options.check);
  r.seconds.report = SecondsSince(t0);
  r.seconds.total = SecondsSince(start);
  return r;
}

}  // namespace

RegistrationResult RegisterScan(const model::HandTemplate& t, const model::SkinningWeights& weights,
                                const TriangleMesh& scan, const RegistrationOptions& options,
                                const InitialCorrespondence* initial) {
  options.Check();
  const auto start = Clock::now();
  const int nv = t.mesh.NumVertices();
  HS_CHECK(t.mesh.HasLabels(), "template without part labels");
  if (weights.NumVertices() != nv)
    throw InputError(Concat("skinning weights have ", weights.NumVertices(), " vertices, the template ", nv));
  RegistrationMethod method = options.method;
  if (method == RegistrationMethod::kAuto)
    method = initial ? RegistrationMethod::kSpherical : RegistrationMethod::kNicp;
  if (method == RegistrationMethod::kSpherical && !initial)
    throw InputError("registration method 'spherical' needs the spherical map's initial correspondence "
                     "(template-topology vertices on the scan); none was given");
  if (initial) {
    if (initial->V.rows() != nv || !initial->V.allFinite())
      throw InputError(Concat("initial correspondence from ", initial->method, " has ", initial->V.rows(),
                              " rows (template: ", nv, ") or non-finite values"));
  }
  auto t0 = Clock::now();
  const PreparedScan prep = PrepareScan(scan, options.preparation);
  const double prepare_seconds = SecondsSince(t0);
  t0 = Clock::now();
  const ScanDigits digits = FindScanDigits(prep.mesh, options.digits);
  const double digit_seconds = SecondsSince(t0);
  auto finish = [&](RegistrationResult r) {
    r.seconds.prepare = prepare_seconds;
    r.seconds.digits = digit_seconds;
    r.seconds.total = SecondsSince(start);
    return r;
  };
  // Tries in order until the self-check passes one: the principal axes' alignment with the
  // shape prior (when given), then without it (the cheaper try, and a hand the prior cannot
  // explain is no worse off for it); then the same from the digits found on the scan. The
  // first try with the best verdict is kept; a warning lists the tries (docs/REGISTRATION.md,
  // "Stages").
  struct Try {
    bool by_digits, prior;
  };
  const bool release = !initial && options.shape_prior && options.release_shape_prior;
  const bool by_digits = !initial && options.alignment.use_digits && digits.found;
  std::vector<Try> tries = {{false, true}};
  if (release) tries.push_back({false, false});
  if (by_digits) tries.push_back({true, true});
  if (by_digits && release) tries.push_back({true, false});
  // The principal axes' alignment is cheap next to a try's pose and NICP: when it puts the
  // digits one over or mirrored, its tries cannot pass the check, so the digits' go first.
  std::optional<ScanDigits> template_digits;
  std::optional<InitialAlignment> axes_alignment;
  bool digits_first = false;
  double axes_seconds = 0;
  if (by_digits) {
    template_digits = FindScanDigits(t.mesh, options.digits);
    InitialAlignmentOptions axes = options.alignment;
    axes.use_digits = false;
    const auto t_axes = Clock::now();
    try {
      axes_alignment = AlignTemplateToScan(t, prep.mesh, axes);
    } catch (const InputError&) {  // the tries say why
    }
    digits_first = axes_alignment && !ThumbsAgree(t, *axes_alignment, prep.mesh, digits);
    if (digits_first) std::stable_partition(tries.begin(), tries.end(), [](const Try& a) { return a.by_digits; });
    axes_seconds = SecondsSince(t_axes);
  }
  auto describe = [&](const Try& attempt) {
    return Concat(attempt.by_digits ? "from the digits found on the scan" : "from the scan's principal axes",
                  options.shape_prior ? (attempt.prior ? " with the shape prior" : " without the shape prior") : "");
  };
  std::optional<RegistrationResult> best;
  std::optional<InputError> first_error;
  std::string history = digits_first ? "the principal axes laid the template's thumb off the scan's: the "
                                      "digits' tries first; "
                                    : "";
  double seconds = axes_seconds;
  int tries_run = 0;
  for (const Try& attempt : tries) {
    ++tries_run;
    RegistrationOptions o = options;
    if (!attempt.prior) o.shape_prior = nullptr;
    try {
      RegistrationResult r =
          RegisterPrepared(t, weights, prep, digits, o, initial, attempt.by_digits ? &*template_digits : nullptr,
                           axes_alignment ? &*axes_alignment : nullptr);
      seconds += r.seconds.total;
      const bool better = !best || r.check.verdict < best->check.verdict;
      history += Concat(tries_run == 1 ? "" : "; ", describe(attempt), ": ", r.check.VerdictName());
      for (const std::string& reason : r.check.reasons) history += Concat(", ", reason);
      if (better) best = std::move(r);
    } catch (const InputError& e) {
      if (!first_error) first_error = e;
      history += Concat(tries_run == 1 ? "" : "; ", describe(attempt), ": ", e.what());
    }
    if (best && best->check.verdict == Verdict::kOk) break;
  }
  if (!best) throw *first_error;
  if (tries_run > 1 || digits_first)
    best->warnings.push_back(Concat("registered ", best->alignment.from_digits ? "from the digits found on the scan"
                                                                              : "from the scan's principal axes",
                                    best->shape_fit.coefficients.size() > 0 || !options.shape_prior
                                        ? ""
                                        : " without the shape prior",
                                    tries_run > 1 ? " after several tries (" : " (", history, ")"));
  best->seconds.align += seconds - best->seconds.total;  // the other tries' time
  return finish(std::move(*best));
}

nlohmann::json RegistrationResult::ToJson() const {
  nlohmann::json fused = nlohmann::json::array();
  for (const auto& [a, b] : fused_pairs) fused.push_back({a, b});
  int matched = 0;
  for (int i = 0; i < confidence.size(); ++i) matched += confidence(i) > 0 ? 1 : 0;
  return {{"stage", "registration"},
          {"method", method},
          {"chirality", ChiralityName(chirality)},
          {"num_vertices", registered.NumVertices()},
          {"matched_vertices", matched},
          {"scan_scale", scan_scale},
          {"scan_components", scan_components},
          {"verdict", check.VerdictName()},
          {"check", check.ToJson()},
          {"scan_digits", scan_digits.ToJson()},
          {"wrist_cut", std::isfinite(wrist_offset_mm)
                            ? nlohmann::json{{"ring_distal_of_cut_mm", wrist_offset_mm}, {"pulled", wrist_pulled_to_cut}}
                            : nlohmann::json(nullptr)},
          {"alignment", alignment.ToJson()},
          {"pose", pose.bone_transforms.empty() ? nlohmann::json(nullptr) : pose.ToJson()},
          {"shape_prior", shape_fit.coefficients.size() > 0 ? shape_fit.ToJson() : nlohmann::json(nullptr)},
          {"nicp", nicp.ToJson()},
          {"residual_matched_mm", hs::ToJson(residual_matched)},
          {"residual_all_mm", hs::ToJson(residual_all)},
          {"fused_pairs", fused},
          {"low_confidence_parts", low_confidence_parts},
          {"low_confidence", low_confidence},
          {"warnings", warnings},
          {"seconds", {{"prepare", seconds.prepare}, {"digits", seconds.digits}, {"align", seconds.align}, {"pose", seconds.pose},
                       {"nicp", seconds.nicp}, {"report", seconds.report}, {"total", seconds.total}}}};
}

}  // namespace hs::reg
