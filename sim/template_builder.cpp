#include "sim/template_builder.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/mesh_remesh.h"
#include "model/skeleton.h"
#include "sim/isosurface.h"

namespace hs::sim {

using namespace hs::model;

void TemplateOptions::Check() const {
  HS_CHECK(target_edge_length >= 0.5 && target_edge_length <= 10, "target_edge_length ", target_edge_length);
  HS_CHECK(grid_spacing > 0.2 && grid_spacing <= 5, "grid_spacing ", grid_spacing);
  HS_CHECK(remesh_iterations >= 1, "remesh_iterations ", remesh_iterations);
  HS_CHECK(joint_landmark_radii == 0 || (joint_landmark_radii >= 1.1 && joint_landmark_radii <= 4),
           "joint_landmark_radii ", joint_landmark_radii, " (0, or 1.1 to 4)");
  population.Check();
}

std::vector<int> LabelParts(const HandBody& body, const Vertices& V) {
  std::vector<int> labels(V.rows(), kPalm);
  const double T = body.shape().hand_thickness;
  for (Eigen::Index v = 0; v < V.rows(); ++v) {
    const Eigen::Vector3d p = V.row(v).transpose();
    double best = 1.45;  // radial distance / radius below which a point is on a digit
    int label = kPalm;
    // Fingers: straight in the standard posture, so one axis per finger.
    for (int d = 1; d <= 4; ++d) {
      const SegmentFrame& s0 = body.segment(FingerSegment(d, 0));
      const double along = (p - s0.origin).dot(s0.axes.col(0));
      if (along <= 0) continue;
      for (int k = 0; k < 3; ++k) {
        const SegmentFrame& s = body.segment(FingerSegment(d, k));
        const double a = (p - s.origin).dot(s.axes.col(0));
        if (a < 0) break;
        if (a > s.length && k < 2) continue;  // beyond this phalanx: try the next one
        if (a > s.length + 2.0) break;        // beyond the fingertip
        const double radius = s.radius0 + (s.radius1 - s.radius0) * std::clamp(a / s.length, 0.0, 1.0);
        const double radial = (p - s.origin - a * s.axes.col(0)).norm() / radius;
        if (radial < best) {
          best = radial;
          label = kIndexProximal + 3 * (d - 1) + k;
        }
        break;
      }
    }
    // Thumb phalanges, then the thumb's metacarpal region (the thenar body).
    for (int k = 1; k < 3; ++k) {
      const SegmentFrame& s = body.segment(kSegThumbMetacarpal + k);
      const double a = (p - s.origin).dot(s.axes.col(0));
      if (a < 0 || a > s.length + 2.0) continue;
      const double radius = s.radius0 + (s.radius1 - s.radius0) * std::clamp(a / s.length, 0.0, 1.0);
      const double radial = (p - s.origin - a * s.axes.col(0)).norm() / radius;
      if (radial < best) {
        best = radial;
        label = kThumbMetacarpal + k;
      }
    }
    if (label == kPalm) {
      const SegmentFrame& m = body.segment(kSegThumbMetacarpal);
      const double a = (p - m.origin).dot(m.axes.col(0));
      const double radial = (p - m.origin - a * m.axes.col(0)).norm();
      if (a > 0.2 * m.length && a <= m.length && radial < 0.7 * T) label = kThumbMetacarpal;
    }
    labels[v] = label;
  }
  return labels;
}

void CentreOfRotationWeights(const model::HandTemplate& t, int proximal, int distal, const Eigen::Vector3d& centre,
                             double radius_mm, std::vector<int>* vertices, std::vector<double>* weights) {
  vertices->clear();
  weights->clear();
  for (int part : {proximal, distal}) {
    const AffineLandmark side = MakeAffineLandmark(t, centre, part, radius_mm);
    for (size_t k = 0; k < side.vertices.size(); ++k) {
      vertices->push_back(side.vertices[k]);
      weights->push_back(0.5 * side.weights[k]);
    }
  }
}

model::HandTemplate BuildTemplate(const TemplateOptions& options) {
  options.Check();
  const HandShape shape = HandPopulation(options.population).Mean();
  const HandBody body(shape, HandPosture{});
  const TriangleMesh raw = ExtractIsosurface([&](const Eigen::Vector3d& p) { return body.Field(p); },
                                             IsoGrid::Uniform(body.Bounds(), options.grid_spacing));
  RemeshOptions remesh;
  remesh.target_edge_length = options.target_edge_length;
  remesh.iterations = options.remesh_iterations;
  TriangleMesh mesh = RemeshIsotropic(raw, remesh);
#pragma omp parallel for schedule(static)
  for (long v = 0; v < mesh.V.rows(); ++v) mesh.V.row(v) = body.Project(mesh.V.row(v).transpose()).transpose();
  mesh.labels = LabelParts(body, mesh.V);

  HandTemplate t;
  t.mesh = std::move(mesh);
  const TriangleMesh& m = t.mesh;
  for (int v = 0; v < m.NumVertices(); ++v) {
    if (m.V(v, 1) < 0.05) t.joint_vertices[kWrist].push_back(v);  // the wrist plane
    if (m.labels[v] == kPalm) t.joint_vertices[kPalmCentre].push_back(v);
  }
  // Digit joints sit on the ring between their two parts (the paper's segment boundaries).
  for (int j = 0; j < kNumJoints; ++j) {
    const auto parts = JointPartPair(j);
    if (parts[0] >= 0) t.joint_vertices[j] = PartBoundaryVertices(m.NumVertices(), m.F, m.labels, parts[0], parts[1]);
  }
  const auto J = body.AnatomicalJoints();
  if (options.joint_landmark_radii > 0) {
    // The digit bone that starts at joint j: its segment's proximal radius sizes the neighbourhood.
    for (int j = 0; j < kNumJoints; ++j) {
      const auto parts = JointPartPair(j);
      if (parts[0] < 0) continue;
      const int distal = parts[1];
      const int segment = distal <= kThumbDistal ? kSegThumbMetacarpal + (distal - kThumbMetacarpal)
                                                 : FingerSegment(1 + (distal - kIndexProximal) / 3,
                                                                 (distal - kIndexProximal) % 3);
      const double radius = options.joint_landmark_radii * body.segment(segment).radius0;
      CentreOfRotationWeights(t, parts[0], parts[1], J.row(j).transpose(), radius, &t.joint_vertices[j],
                              &t.joint_weights[j]);
    }
  }
  for (int d = 0; d < kNumFingertips; ++d) {
    const Eigen::Vector3d tip = J.row(kNumJoints + d).transpose();
    for (int v = 0; v < m.NumVertices(); ++v)
      if ((m.V.row(v).transpose() - tip).norm() < 2.5 * options.target_edge_length)
        t.fingertip_vertices[d].push_back(v);
  }
  for (int j = 0; j < kNumJoints; ++j)
    HS_CHECK(!t.joint_vertices[j].empty(), "joint ", kJointNames[j], " has no vertices");
  for (int d = 0; d < kNumFingertips; ++d)
    HS_CHECK(!t.fingertip_vertices[d].empty(), "fingertip ", kFingertipNames[d], " has no vertices");

  t.thumb_cmc = body.segment(kSegThumbMetacarpal).origin;
  t.id = TemplateId(m);
  nlohmann::json provenance;
  provenance["generator"] = "handstation sim template";
  provenance["version"] = "0.1.0";
  provenance["shape"] = shape.ToJson();
  provenance["options"] = {{"target_edge_length", options.target_edge_length},
                           {"grid_spacing", options.grid_spacing},
                           {"remesh_iterations", options.remesh_iterations},
                           {"joint_landmark_radii", options.joint_landmark_radii},
                           {"female_fraction", options.population.female_fraction}};
  t.provenance = provenance.dump();
  return t;
}

HandShape TemplateShape(const model::HandTemplate& hand_template) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(hand_template.provenance);
  } catch (const nlohmann::json::exception&) {
    throw InputError("template provenance is not JSON: it was not built by 'handstation sim template'");
  }
  if (!j.contains("shape")) throw InputError("template provenance has no 'shape': not a simulator template");
  return HandShape::FromJson(j["shape"]);
}

}  // namespace hs::sim
