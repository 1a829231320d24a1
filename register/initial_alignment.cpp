#include "register/initial_alignment.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "core/surface_distance.h"
#include "register/triangle_tree.h"

namespace hs::reg {

namespace {

const Eigen::Matrix3d kMirror = Eigen::Vector3d(-1, 1, 1).asDiagonal();

struct Axes {
  Eigen::Vector3d mean;
  Eigen::Matrix3d axes;  // columns, by decreasing variance
};

Axes PrincipalAxes(const Vertices& V) {
  Axes a;
  a.mean = V.colwise().mean().transpose();
  const Vertices C = V.rowwise() - a.mean.transpose();
  const Eigen::Matrix3d cov = C.transpose() * C / std::max<double>(1.0, V.rows());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  for (int k = 0; k < 3; ++k) a.axes.col(k) = es.eigenvectors().col(2 - k);
  return a;
}

Vertices FaceNormals(const TriangleMesh& m) {
  Vertices N(m.NumFaces(), 3);
  for (int f = 0; f < m.NumFaces(); ++f) {
    const Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
    const Eigen::Vector3d n = (b - a).cross(c - a);
    const double len = n.norm();
    N.row(f) = len > 0 ? Eigen::RowVector3d((n / len).transpose()) : Eigen::RowVector3d::Zero();
  }
  return N;
}

// The template's samples (hand frame) with their normals, the wrist cap left out.
struct Samples {
  Vertices P, N;
};

Samples TemplateSamples(const model::HandTemplate& t, int count) {
  const std::vector<bool> cap = WristCapVertices(t);
  const Vertices normals = t.mesh.HasNormals() ? t.mesh.normals : VertexNormals(t.mesh);
  std::vector<int> keep;
  for (int i = 0; i < t.mesh.NumVertices(); ++i)
    if (!cap[i]) keep.push_back(i);
  const int n = std::min<int>(count, static_cast<int>(keep.size()));
  Samples s;
  s.P.resize(n, 3);
  s.N.resize(n, 3);
  for (int k = 0; k < n; ++k) {
    const int i = keep[static_cast<size_t>(static_cast<double>(k) * keep.size() / n)];
    s.P.row(k) = t.mesh.V.row(i);
    s.N.row(k) = normals.row(i);
  }
  return s;
}

struct Candidate {
  Sim3d scan_from_model;  // model = template samples (mirrored when left)
  double score = std::numeric_limits<double>::infinity();
  double fitness = 0, rmse = 0;
};

// Scan -> model matches: scan samples (P, N, scan frame) to the model's surface (hand
// frame, mirrored for a left candidate), the wrist cap's faces left out.
struct ReverseTerm {
  const TriangleTree* model_query = nullptr;
  Vertices model_face_normals;
  std::vector<bool> cap_face;
  Vertices P, N;
};

// Trimmed ICP of the samples (P, N) onto the scan, from scan_from_model; with `reverse`,
// the scan samples distal of the model's wrist plane pull the model too.
Candidate RunIcp(const TriangleTree& query, const Vertices& face_normals, const Vertices& P, const Vertices& N,
                 Sim3d scan_from_model, int iterations, bool estimate_scale, const InitialAlignmentOptions& o,
                 const ReverseTerm* reverse = nullptr) {
  const double cos_max = std::cos(o.max_normal_angle_deg * M_PI / 180.0);
  const double cap = 2.0 * o.inlier_distance_mm;
  const int n = static_cast<int>(P.rows());
  Vertices hits(n, 3);
  Eigen::VectorXd dist(n), weight(n);
  // Per sample, the face of its last closest point: the next iteration's search hint.
  std::vector<int> hint(n, -1), reverse_hint(reverse ? reverse->P.rows() : 0, -1);
  // The closest-point queries in spatial order (coherent queries, triangle_tree.h).
  const std::vector<int> order = SpatialOrder(P);
  const std::vector<int> reverse_order = reverse ? SpatialOrder(reverse->P) : std::vector<int>();
  Candidate c;
  for (int it = 0; it <= iterations; ++it) {
    const double threshold = std::max(o.inlier_distance_mm, 40.0 * std::pow(0.75, it));
    hits.conservativeResize(n, 3);
    weight.conservativeResize(n);
    const Eigen::Matrix3d R = scan_from_model.rotation.toRotationMatrix();
    for (const int k : order) {
      const Eigen::Vector3d p = scan_from_model * Eigen::Vector3d(P.row(k).transpose());
      // Farther than both the score's cap and the match threshold: the same as no match.
      const TriangleTree::Hit h = query.Closest(p, hint[k], std::max(threshold, cap));
      hits.row(k) = h.point.transpose();
      if (h.face >= 0) hint[k] = h.face;
      const bool compatible =
          h.face >= 0 && (R * N.row(k).transpose()).dot(face_normals.row(h.face).transpose()) >= cos_max;
      dist(k) = compatible ? h.distance : std::numeric_limits<double>::infinity();
      weight(k) = compatible && h.distance < threshold ? 1.0 : 0.0;
    }
    // Score the pose the matches were found for.
    double score = 0, sq = 0;
    int inliers = 0;
    for (int k = 0; k < n; ++k) {
      const double d = std::min(dist(k), cap);
      score += d * d;
      if (dist(k) < o.inlier_distance_mm) {
        ++inliers;
        sq += dist(k) * dist(k);
      }
    }
    c.scan_from_model = scan_from_model;
    c.score = score / std::max(1, n);
    c.fitness = static_cast<double>(inliers) / std::max(1, n);
    c.rmse = inliers > 0 ? std::sqrt(sq / inliers) : 0.0;
    if (it == iterations || weight.sum() < 3) break;
    Vertices model = P;
    if (reverse) {
      const int nr = static_cast<int>(reverse->P.rows());
      Vertices model_r = Vertices::Zero(nr, 3), scan_r = Vertices::Zero(nr, 3);  // unmatched rows: weight 0
      Eigen::VectorXd weight_r = Eigen::VectorXd::Zero(nr);
      const Sim3d model_from_scan = scan_from_model.Inverse();
      for (const int k : reverse_order) {
        const Eigen::Vector3d p = model_from_scan * Eigen::Vector3d(reverse->P.row(k).transpose());
        if (p.y() < 0) continue;
        const TriangleTree::Hit h = reverse->model_query->Closest(p, reverse_hint[k], threshold);
        if (h.face < 0) continue;
        reverse_hint[k] = h.face;
        if (h.distance >= threshold || reverse->cap_face[h.face]) continue;
        if ((R.transpose() * reverse->N.row(k).transpose()).dot(reverse->model_face_normals.row(h.face).transpose()) <
            cos_max)
          continue;
        model_r.row(k) = h.point.transpose();
        scan_r.row(k) = reverse->P.row(k);
        weight_r(k) = 1.0;
      }
      model.conservativeResize(n + nr, 3);
      model.bottomRows(nr) = model_r;
      hits.conservativeResize(n + nr, 3);
      hits.bottomRows(nr) = scan_r;
      weight.conservativeResize(n + nr);
      weight.tail(nr) = weight_r;
    }
    if (estimate_scale) {
      scan_from_model = FitSimilarity(model, hits, weight);
    } else {
      // The scale stays where it started (1, or the digits' estimate).
      const Rigid3d r = FitRigid(scan_from_model.scale * model, hits, weight);
      scan_from_model.rotation = r.rotation;
      scan_from_model.translation = r.translation;
    }
  }
  return c;
}

// The template (mirrored for a left candidate) onto the scan by its digits: webs, tips
// (a quarter weight: they move with the fingers) and the wrist (the cut's centre, or along
// the forearm at the template's distance). Scale 1 unless the hand is beyond the pose
// step's reach (the digits' estimate outside kFreeScale).
Sim3d DigitStart(const ScanDigits& model_digits, const ScanDigits& scan_digits, bool mirrored) {
  constexpr double kTipWeight = 0.25;
  constexpr double kFreeScale = 1.15;
  const Eigen::Vector3d m(mirrored ? -1.0 : 1.0, 1.0, 1.0);
  Vertices src(11, 3), dst(11, 3);
  Eigen::VectorXd w(11);
  Eigen::Vector3d src_bases = Eigen::Vector3d::Zero(), dst_bases = Eigen::Vector3d::Zero();
  for (int d = 0; d < 5; ++d) {
    src.row(d) = model_digits.digits[d].base.cwiseProduct(m).transpose();
    dst.row(d) = scan_digits.digits[d].base.transpose();
    src.row(5 + d) = model_digits.digits[d].tip.cwiseProduct(m).transpose();
    dst.row(5 + d) = scan_digits.digits[d].tip.transpose();
    w(d) = 1.0;
    w(5 + d) = kTipWeight;
    src_bases += src.row(d).transpose() / 5.0;
    dst_bases += dst.row(d).transpose() / 5.0;
  }
  double src_spread = 0, dst_spread = 0;
  for (int d = 0; d < 5; ++d) {
    src_spread += (src.row(d).transpose() - src_bases).norm();
    dst_spread += (dst.row(d).transpose() - dst_bases).norm();
  }
  const double spread_scale = dst_spread / std::max(src_spread, 1e-9);
  // The template's wrist is the hand frame's origin.
  src.row(10) = Eigen::RowVector3d::Zero();
  const double wrist_distance = src_bases.norm();
  const Eigen::Vector3d wrist = scan_digits.wrist_is_cut
                                    ? scan_digits.wrist
                                    : Eigen::Vector3d(dst_bases + spread_scale * wrist_distance *
                                                                      (scan_digits.wrist - dst_bases).normalized());
  dst.row(10) = wrist.transpose();
  w(10) = 1.0;
  Sim3d start = FitSimilarity(src, dst, w);
  if (start.scale > 1.0 / kFreeScale && start.scale < kFreeScale) {
    const Rigid3d r = FitRigid(src, dst, w);
    start.scale = 1.0;
    start.rotation = r.rotation;
    start.translation = r.translation;
  }
  return start;
}

}  // namespace

const char* ChiralityName(Chirality c) { return c == Chirality::kLeft ? "left" : "right"; }

void ScanPreparationOptions::Check() const {
  HS_CHECK(std::isfinite(scale) && scale > 0, "scale ", scale);
  HS_CHECK(min_diagonal_mm > 0 && max_diagonal_mm > min_diagonal_mm, "diagonal range ", min_diagonal_mm, " ",
           max_diagonal_mm);
  HS_CHECK(max_second_component_fraction > 0 && max_second_component_fraction <= 1, "max_second_component_fraction ",
           max_second_component_fraction);
}

void InitialAlignmentOptions::Check() const {
  HS_CHECK(num_samples >= 50 && candidate_samples >= 50, "samples ", num_samples, " ", candidate_samples);
  HS_CHECK(candidate_iterations >= 1 && refine_iterations >= 1, "iterations ", candidate_iterations, " ",
           refine_iterations);
  HS_CHECK(num_refined >= 1, "num_refined ", num_refined);
  HS_CHECK(reverse_samples >= 0, "reverse_samples ", reverse_samples);
  HS_CHECK(inlier_distance_mm > 0, "inlier_distance_mm ", inlier_distance_mm);
  HS_CHECK(max_normal_angle_deg > 0 && max_normal_angle_deg <= 180, "max_normal_angle_deg ", max_normal_angle_deg);
}

PreparedScan PrepareScan(const TriangleMesh& scan, const ScanPreparationOptions& options) {
  options.Check();
  if (scan.NumVertices() == 0 || scan.NumFaces() == 0)
    throw InputError(Concat("scan is empty (", scan.NumVertices(), " vertices, ", scan.NumFaces(),
                            " faces): registration needs a triangle mesh"));
  if (!scan.V.allFinite()) throw InputError("scan has non-finite vertex coordinates");
  if (scan.F.minCoeff() < 0 || scan.F.maxCoeff() >= scan.NumVertices())
    throw InputError(Concat("scan has face indices outside 0..", scan.NumVertices() - 1));

  PreparedScan out;
  int num_components = 0;
  const std::vector<int> component = FaceComponents(scan, &num_components);
  out.num_components = num_components;
  std::vector<int> faces_per_component(num_components, 0);
  for (int c : component) ++faces_per_component[c];
  // FaceComponents orders components by size, largest first.
  if (num_components > 1) {
    const double fraction = static_cast<double>(faces_per_component[1]) / faces_per_component[0];
    if (fraction >= options.max_second_component_fraction)
      throw InputError(Concat("scan has ", num_components, " components and the second has ", faces_per_component[1],
                              " faces, ", fraction, " of the largest (", faces_per_component[0],
                              "): more than one object? Registration takes one hand"));
  }
  std::vector<int> remap(scan.NumVertices(), -1);
  int nv = 0, nf = 0;
  for (int f = 0; f < scan.NumFaces(); ++f) {
    if (component[f] != 0) continue;
    ++nf;
    for (int k = 0; k < 3; ++k)
      if (remap[scan.F(f, k)] < 0) remap[scan.F(f, k)] = nv++;
  }
  out.mesh.V.resize(nv, 3);
  for (int i = 0; i < scan.NumVertices(); ++i)
    if (remap[i] >= 0) out.mesh.V.row(remap[i]) = options.scale * scan.V.row(i);
  out.mesh.F.resize(nf, 3);
  for (int f = 0, r = 0; f < scan.NumFaces(); ++f)
    if (component[f] == 0) {
      for (int k = 0; k < 3; ++k) out.mesh.F(r, k) = remap[scan.F(f, k)];
      ++r;
    }
  out.dropped_faces = scan.NumFaces() - nf;
  if (num_components > 1)
    out.warnings.push_back(Concat("scan has ", num_components, " components: kept the largest (", nf,
                                  " faces), dropped ", out.dropped_faces, " faces"));

  out.diagonal_mm = BoundingBox(out.mesh.V).diagonal().norm();
  const double d = out.diagonal_mm;
  if (!(d >= options.min_diagonal_mm) || d > options.max_diagonal_mm) {
    std::string hint;
    auto fits = [&](double factor) { return d * factor >= options.min_diagonal_mm && d * factor <= options.max_diagonal_mm; };
    if (fits(1000.0)) hint = " (it looks like metres: pass --scale 1000)";
    else if (fits(100.0)) hint = " (it looks like decimetres: pass --scale 100)";
    else if (fits(10.0)) hint = " (it looks like centimetres: pass --scale 10)";
    else if (fits(0.001)) hint = " (it looks like micrometres: pass --scale 0.001)";
    throw InputError(Concat("scan size ", d, " (bounding-box diagonal after scale ", options.scale,
                            ") is outside the ", options.min_diagonal_mm, "..", options.max_diagonal_mm,
                            " mm expected for a hand in millimetres", hint));
  }
  return out;
}

std::vector<bool> WristCapVertices(const model::HandTemplate& t) {
  const Vertices normals = t.mesh.HasNormals() ? t.mesh.normals : VertexNormals(t.mesh);
  std::vector<bool> cap(t.mesh.NumVertices(), false);
  for (int i = 0; i < t.mesh.NumVertices(); ++i)
    cap[i] = t.mesh.V(i, 1) < 1.5 && normals(i, 1) < -0.7;
  return cap;
}

InitialAlignment AlignTemplateToScan(const model::HandTemplate& hand_template, const TriangleMesh& scan,
                                     const InitialAlignmentOptions& options, const ScanDigits* scan_digits,
                                     const ScanDigits* template_digits) {
  options.Check();
  HS_CHECK(scan.NumFaces() > 0, "scan without faces");
  TriangleMesh oriented = scan;
  // Normal tests assume outward faces; a scan with holes still has a clear volume sign.
  if (SignedVolume(oriented) < 0) oriented.F = FlipFaces(oriented.F);
  const TriangleTree query(oriented);
  const Vertices face_normals = FaceNormals(oriented);
  const Axes scan_axes = PrincipalAxes(oriented.V);

  const Samples coarse = TemplateSamples(hand_template, options.candidate_samples);
  const Samples samples = TemplateSamples(hand_template, options.num_samples);
  const int num_chiralities = options.detect_chirality ? 2 : 1;
  struct Job {
    int chirality;
    Eigen::Matrix3d R;
  };
  std::vector<Job> jobs;
  std::array<Samples, 2> models, fine_models;
  for (int ch = 0; ch < num_chiralities; ++ch) {
    Samples m = coarse, fine = samples;
    if (ch == 1) {
      m.P = MirrorX(coarse.P);
      m.N = MirrorX(coarse.N);
      fine.P = MirrorX(samples.P);
      fine.N = MirrorX(samples.N);
    }
    fine_models[ch] = std::move(fine);
    const Axes model_axes = PrincipalAxes(m.P);
    for (const std::array<int, 3>& perm : {std::array<int, 3>{0, 1, 2}, std::array<int, 3>{0, 2, 1}})
      for (int signs = 0; signs < 8; ++signs) {
        Eigen::Matrix3d R = Eigen::Matrix3d::Zero();
        for (int k = 0; k < 3; ++k) {
          const double s = (signs >> k) & 1 ? -1.0 : 1.0;
          R += s * scan_axes.axes.col(perm[k]) * model_axes.axes.col(k).transpose();
        }
        if (R.determinant() > 0) jobs.push_back({ch, R});
      }
    models[ch] = std::move(m);
  }
  const bool from_digits = options.use_digits && scan_digits && template_digits && scan_digits->found &&
                           template_digits->found;
  // With the digits, the candidates are one per chirality, started from them: the
  // principal axes' candidates can put a template digit on its neighbour, and their scores
  // cannot tell (docs/REGISTRATION.md, "Digits on the scan"). Both are refined, without the
  // coarse iterations (from a start this close, their wide threshold only lets it slide).
  if (from_digits) {
    jobs.clear();
    for (int ch = 0; ch < num_chiralities; ++ch) jobs.push_back({ch, Eigen::Matrix3d::Identity()});
  }
  std::vector<Candidate> results(jobs.size());
#pragma omp parallel for schedule(dynamic)
  for (int j = 0; j < static_cast<int>(jobs.size()); ++j) {
    if (from_digits) {
      results[j].scan_from_model = DigitStart(*template_digits, *scan_digits, jobs[j].chirality == 1);
      continue;
    }
    // Centroids matched (the forearm stub shifts the scan's a little).
    const Samples& m = models[jobs[j].chirality];
    Sim3d start;
    start.rotation = Eigen::Quaterniond(jobs[j].R);
    start.translation = scan_axes.mean - jobs[j].R * Eigen::Vector3d(m.P.colwise().mean().transpose());
    results[j] = RunIcp(query, face_normals, m.P, m.N, start, options.candidate_iterations, false, options);
  }
  // The few best candidates are refined with all samples: a wrong candidate can score
  // well on few samples (e.g. palm and back swapped on a flat hand).
  std::vector<int> order(jobs.size());
  for (size_t j = 0; j < jobs.size(); ++j) order[j] = static_cast<int>(j);
  if (!from_digits)
    std::sort(order.begin(), order.end(), [&](int x, int y) { return results[x].score < results[y].score; });
  const int num_refined =
      from_digits ? static_cast<int>(jobs.size()) : std::min<int>(options.num_refined, static_cast<int>(order.size()));
  std::array<std::unique_ptr<TriangleTree>, 2> model_queries;
  std::array<ReverseTerm, 2> reverse;
  if (options.reverse_samples > 0) {
    const std::vector<bool> cap = WristCapVertices(hand_template);
    const Vertices scan_normals = VertexNormals(oriented);
    const int stride = std::max(1, oriented.NumVertices() / options.reverse_samples);
    const int count = (oriented.NumVertices() + stride - 1) / stride;
    for (int ch = 0; ch < num_chiralities; ++ch) {
      TriangleMesh model;
      model.V = ch == 1 ? MirrorX(hand_template.mesh.V) : hand_template.mesh.V;
      model.F = ch == 1 ? FlipFaces(hand_template.mesh.F) : hand_template.mesh.F;
      model_queries[ch] = std::make_unique<TriangleTree>(model);
      ReverseTerm& r = reverse[ch];
      r.model_query = model_queries[ch].get();
      r.model_face_normals = FaceNormals(model);
      r.cap_face.resize(model.NumFaces());
      for (int f = 0; f < model.NumFaces(); ++f) r.cap_face[f] = cap[model.F(f, 0)] || cap[model.F(f, 1)] || cap[model.F(f, 2)];
      r.P.resize(count, 3);
      r.N.resize(count, 3);
      for (int k = 0; k < count; ++k) {
        r.P.row(k) = oriented.V.row(k * stride);
        r.N.row(k) = scan_normals.row(k * stride);
      }
    }
  }
  std::vector<Candidate> refined_results(num_refined);
#pragma omp parallel for schedule(dynamic)
  for (int k = 0; k < num_refined; ++k) {
    const int j = order[k];
    const int ch = jobs[j].chirality;
    const Samples& m = fine_models[ch];
    refined_results[k] = RunIcp(query, face_normals, m.P, m.N, results[j].scan_from_model, options.refine_iterations,
                                options.estimate_scale, options, options.reverse_samples > 0 ? &reverse[ch] : nullptr);
  }
  std::array<double, 2> best_score = {std::numeric_limits<double>::infinity(),
                                      std::numeric_limits<double>::infinity()};
  int best_k = 0;
  for (int k = 0; k < num_refined; ++k) {
    const int ch_k = jobs[order[k]].chirality;
    best_score[ch_k] = std::min(best_score[ch_k], refined_results[k].score);
    if (refined_results[k].score < refined_results[best_k].score) best_k = k;
  }
  // A chirality none of whose candidates was refined: its best coarse score (an upper bound).
  std::array<double, 2> best_coarse = {std::numeric_limits<double>::infinity(),
                                       std::numeric_limits<double>::infinity()};
  for (size_t j = 0; j < jobs.size(); ++j)
    best_coarse[jobs[j].chirality] = std::min(best_coarse[jobs[j].chirality], results[j].score);
  for (int c = 0; c < 2; ++c)
    if (!std::isfinite(best_score[c])) best_score[c] = best_coarse[c];
  const int ch = jobs[order[best_k]].chirality;
  const Candidate refined = refined_results[best_k];

  InitialAlignment a;
  a.chirality = ch == 1 ? Chirality::kLeft : Chirality::kRight;
  a.num_candidates = static_cast<int>(jobs.size());
  a.from_digits = from_digits;
  a.fitness = refined.fitness;
  a.inlier_rmse = refined.rmse;
  a.score = refined.score;
  a.chirality_margin = options.detect_chirality ? best_score[1 - ch] - best_score[ch] : 0.0;
  // refined maps the (mirrored) model into the scan: p_scan = S * (M^ch p_hand). For a left
  // hand, the mirrored scan M p_scan = (M S M) p_hand, so hand_from_scan = (M S M)^-1.
  Sim3d s = refined.scan_from_model;
  if (ch == 1) {
    const Eigen::Matrix3d R = kMirror * s.rotation.toRotationMatrix() * kMirror;
    s.rotation = Eigen::Quaterniond(R).normalized();
    s.translation = kMirror * s.translation;
  }
  a.hand_from_scan = s.Inverse();
  return a;
}

nlohmann::json InitialAlignment::ToJson() const {
  const Eigen::Matrix4d m = hand_from_scan.ToMatrix();
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) rows.push_back({m(r, 0), m(r, 1), m(r, 2), m(r, 3)});
  return {{"chirality", ChiralityName(chirality)}, {"chirality_margin_mm2", chirality_margin},
          {"fitness", fitness}, {"inlier_rmse_mm", inlier_rmse}, {"score_mm2", score},
          {"num_candidates", num_candidates}, {"from_digits", from_digits}, {"scale", hand_from_scan.scale},
          {"hand_from_scan", rows}};
}

Vertices MirrorX(const Vertices& V) {
  Vertices out = V;
  out.col(0) = -out.col(0);
  return out;
}

Faces FlipFaces(const Faces& F) {
  Faces out = F;
  out.col(1) = F.col(2);
  out.col(2) = F.col(1);
  return out;
}

TriangleMesh ToHandFrame(const InitialAlignment& a, const TriangleMesh& scan) {
  TriangleMesh out;
  out.V = a.chirality == Chirality::kLeft ? MirrorX(scan.V) : scan.V;
  out.F = a.chirality == Chirality::kLeft ? FlipFaces(scan.F) : scan.F;
  out.V = Transform(a.hand_from_scan, out.V);
  return out;
}

Vertices FromHandFrame(const InitialAlignment& a, const Vertices& P_hand) {
  Vertices out = Transform(a.hand_from_scan.Inverse(), P_hand);
  return a.chirality == Chirality::kLeft ? MirrorX(out) : out;
}

}  // namespace hs::reg
