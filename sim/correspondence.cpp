#include "sim/correspondence.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "model/laplacian.h"

namespace hs::sim {

namespace {

// Palm width and thickness at normalised distal position t (0 wrist, 1 MCP line).
Eigen::Vector3d PalmScale(const HandShape& s, double t) {
  const double w = SmoothStep(t / 0.75);
  return {s.palm_length, (1 - w) * 0.62 * s.wrist_breadth + w * s.hand_thickness,
          (1 - w) * s.wrist_breadth + w * s.hand_breadth};
}

// Which segment a part is carried by.
int SegmentOfPart(int part) {
  using namespace hs::model;
  if (part == kPalm) return kSegPalm;
  if (part <= kThumbDistal) return kSegThumbMetacarpal + (part - kThumbMetacarpal);
  const int digit = 1 + (part - kIndexProximal) / 3;
  return FingerSegment(digit, (part - kIndexProximal) % 3);
}

// The segment proximal to `segment` (what it blends into at its proximal joint).
int ParentSegment(int segment) {
  if (segment == kSegThumbMetacarpal) return kSegPalm;
  if (segment == kSegThumbProximal || segment == kSegThumbDistal) return segment - 1;
  if (segment >= kSegFirstFinger) return (segment - kSegFirstFinger) % 3 == 0 ? kSegPalm : segment - 1;
  return -1;
}

}  // namespace

Eigen::Vector3d TemplateCorrespondence::Local(int segment, const Eigen::Vector3d& p, const HandBody& body) const {
  const SegmentFrame& f = body.segment(segment);
  Eigen::Vector3d q = f.axes.transpose() * (p - f.origin);
  if (segment == kSegPalm) return q.cwiseQuotient(PalmScale(body.shape(), q.x() / body.shape().palm_length));
  return q.cwiseQuotient(f.scale);
}

Eigen::Vector3d TemplateCorrespondence::Carry(int segment, const Eigen::Vector3d& local, const HandBody& body) const {
  const SegmentFrame& f = body.segment(segment);
  const Eigen::Vector3d scale = segment == kSegPalm ? PalmScale(body.shape(), local.x()) : f.scale;
  return f.origin + f.axes * local.cwiseProduct(scale);
}

TemplateCorrespondence::TemplateCorrespondence(const model::HandTemplate& hand_template, const HandBody& body) {
  const TriangleMesh& mesh = hand_template.mesh;
  HS_CHECK(mesh.HasLabels(), "template without labels");
  const int n = mesh.NumVertices();
  // Initial weights: the part's segment, with smooth ramps across the nearer joint.
  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(n, kNumSegments);
  for (int v = 0; v < n; ++v) {
    const Eigen::Vector3d p = mesh.V.row(v).transpose();
    const int primary = SegmentOfPart(mesh.labels[v]);
    std::array<int, 2> segment = {primary, primary};
    std::array<double, 2> weight = {1, 0};
    if (primary == kSegPalm) {
      // Near the wrist the skin follows the forearm rather than the (flexing) hand;
      // next to a digit's base it starts to follow the digit.
      const double w_forearm = 1 - SmoothStep((p.y() - 2.0) / 22.0);
      segment = {kSegPalm, kSegForearm};
      weight = {1 - w_forearm, w_forearm};
      for (int s : {int(kSegThumbMetacarpal), FingerSegment(1, 0), FingerSegment(2, 0), FingerSegment(3, 0),
                    FingerSegment(4, 0)}) {
        const SegmentFrame& f = body.segment(s);
        const double along = (p - f.origin).dot(f.axes.col(0));
        const double radial = (p - f.origin - along * f.axes.col(0)).norm();
        const double h = s == kSegThumbMetacarpal ? 10.0 : 0.8 * f.radius0;
        if (along > -h && along < h && radial < 1.6 * f.radius0 + (s == kSegThumbMetacarpal ? 8.0 : 0.0)) {
          const double w_digit = SmoothStep((along + h) / (2 * h));
          segment = {kSegPalm, s};
          weight = {1 - w_digit, w_digit};
          break;
        }
      }
    } else {
      const SegmentFrame& f = body.segment(primary);
      const double along = (p - f.origin).dot(f.axes.col(0));
      const double h = primary == kSegThumbMetacarpal ? 10.0 : 0.8 * f.radius0;
      const int parent = ParentSegment(primary);
      const bool has_child = primary != kSegThumbDistal &&
                             !(primary >= kSegFirstFinger && (primary - kSegFirstFinger) % 3 == 2);
      if (along < h && parent >= 0) {
        const double w_self = SmoothStep((along + h) / (2 * h));
        segment = {primary, parent};
        weight = {w_self, 1 - w_self};
      } else if (has_child && along > f.length - 0.8 * body.segment(primary + 1).radius0) {
        const double hc = 0.8 * body.segment(primary + 1).radius0;
        const double w_child = SmoothStep((along - f.length + hc) / (2 * hc));
        segment = {primary, primary + 1};
        weight = {1 - w_child, w_child};
      }
    }
    for (int k = 0; k < 2; ++k) W(v, segment[k]) += weight[k];
  }
  // Diffuse over the surface (Jacobi steps of the uniform Laplacian): about 8 mm of smoothing.
  const std::vector<std::vector<int>> neighbours = model::VertexNeighbours(n, mesh.F);
  for (int iteration = 0; iteration < 40; ++iteration) {
    Eigen::MatrixXd next(n, kNumSegments);
#pragma omp parallel for schedule(static)
    for (int v = 0; v < n; ++v) {
      Eigen::RowVectorXd mean = Eigen::RowVectorXd::Zero(kNumSegments);
      for (int u : neighbours[v]) mean += W.row(u);
      next.row(v) = 0.5 * W.row(v) + 0.5 * mean / std::max<size_t>(1, neighbours[v].size());
    }
    W.swap(next);
  }
  // Keep the three largest weights per vertex.
  attachments_.resize(n);
  for (int v = 0; v < n; ++v) {
    const Eigen::Vector3d p = mesh.V.row(v).transpose();
    Attachment& a = attachments_[v];
    Eigen::RowVectorXd w = W.row(v);
    double total = 0;
    for (int k = 0; k < 3; ++k) {
      Eigen::Index best;
      const double value = w.maxCoeff(&best);
      a.segment[k] = static_cast<int>(best);
      a.weight[k] = value > 1e-3 ? value : 0.0;
      total += a.weight[k];
      w(best) = -1;
    }
    for (int k = 0; k < 3; ++k) {
      a.weight[k] /= total;
      a.local[k] = Local(a.segment[k], p, body);
    }
  }
}

Vertices TemplateCorrespondence::MapTo(const HandBody& subject) const {
  Vertices V(attachments_.size(), 3);
#pragma omp parallel for schedule(static)
  for (long v = 0; v < static_cast<long>(attachments_.size()); ++v) {
    const Attachment& a = attachments_[v];
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k)
      if (a.weight[k] > 0) p += a.weight[k] * Carry(a.segment[k], a.local[k], subject);
    V.row(v) = subject.Project(p).transpose();
  }
  return V;
}

}  // namespace hs::sim
