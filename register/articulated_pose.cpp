#include "register/articulated_pose.h"

#include <Eigen/SVD>
#include <chrono>
#include <cmath>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "model/hand_topology.h"
#include "model/skeleton.h"

namespace hs::reg {

using model::kBones;
using model::kNumBones;

void ArticulatedPoseOptions::Check() const {
  HS_CHECK(sweeps >= 1 && iterations_per_bone >= 1, "sweeps ", sweeps, " iterations ", iterations_per_bone);
  HS_CHECK(start_distance_mm >= end_distance_mm && end_distance_mm > 0, "distances ", start_distance_mm, " ",
           end_distance_mm);
  HS_CHECK(max_normal_angle_deg > 0 && max_normal_angle_deg <= 180, "max_normal_angle_deg ", max_normal_angle_deg);
  HS_CHECK(vertex_stride >= 1, "vertex_stride ", vertex_stride);
}

nlohmann::json ArticulatedPose::ToJson() const {
  return {{"root_scale", root_scale}, {"inlier_rmse_mm", inlier_rmse}, {"fitness", fitness}, {"seconds", seconds}};
}

ArticulatedPose FitArticulatedPose(const model::HandTemplate& t, const model::SkinningWeights& weights,
                                   const SurfaceQuery& query, const Vertices& face_normals,
                                   const std::vector<bool>& wrist_cap, const ArticulatedPoseOptions& o) {
  o.Check();
  const auto start = std::chrono::steady_clock::now();
  const int nv = t.mesh.NumVertices();
  if (weights.NumVertices() != nv || weights.NumBones() != kNumBones)
    throw InputError(Concat("skinning weights have ", weights.NumVertices(), " vertices and ", weights.NumBones(),
                            " bones; the template has ", nv, " vertices and ", kNumBones, " bones"));
  HS_CHECK(t.mesh.HasLabels(), "template without part labels");
  HS_CHECK(static_cast<int>(wrist_cap.size()) == nv, "wrist cap mask size ", wrist_cap.size());
  const Vertices normals = t.mesh.HasNormals() ? t.mesh.normals : VertexNormals(t.mesh);
  const model::KeyPoints J0 = model::EstimateKeyPoints(t, t.mesh.V);

  // The bone that moves each part, and each bone's subtree (itself and its descendants).
  std::array<int, model::kNumParts> bone_of_part{};
  for (int b = 0; b < kNumBones; ++b)
    if (kBones[b].part != model::kPalm || b == 0) bone_of_part[kBones[b].part] = b;
  std::array<std::vector<int>, kNumBones> subtree;
  for (int b = 0; b < kNumBones; ++b)
    for (int c = 0; c < kNumBones; ++c)
      for (int a = c; a >= 0; a = kBones[a].parent_bone)
        if (a == b) {
          subtree[b].push_back(c);
          break;
        }
  // Samples per bone: vertices of the parts in its subtree (fitted bones only).
  std::array<std::vector<int>, kNumBones> samples;
  std::vector<int> bone_of_vertex(nv);
  for (int i = 0; i < nv; ++i) bone_of_vertex[i] = bone_of_part[t.mesh.labels[i]];
  for (int b = 0; b < kNumBones; ++b) {
    if (kBones[b].part == model::kPalm && b != 0) continue;
    std::vector<bool> in(kNumBones, false);
    for (int c : subtree[b]) in[c] = true;
    for (int i = 0, k = 0; i < nv; ++i) {
      if (wrist_cap[i] || !in[bone_of_vertex[i]]) continue;
      if (b == 0 && bone_of_vertex[i] != 0) continue;  // the root fits the palm alone
      if (k++ % o.vertex_stride == 0) samples[b].push_back(i);
    }
  }

  std::vector<Rigid3d> T(kNumBones);
  double scale = 1.0;
  const double cos_max = std::cos(o.max_normal_angle_deg * M_PI / 180.0);
  double last_sq = 0;
  int last_inliers = 0, last_total = 0;
  for (int sweep = 0; sweep < o.sweeps; ++sweep) {
    const double f = o.sweeps > 1 ? static_cast<double>(sweep) / (o.sweeps - 1) : 1.0;
    const double threshold = o.start_distance_mm * std::pow(o.end_distance_mm / o.start_distance_mm, f);
    last_sq = 0;
    last_inliers = last_total = 0;
    for (int b = 0; b < kNumBones; ++b) {
      if (samples[b].size() < 10) continue;
      const std::vector<int>& S = samples[b];
      const int n = static_cast<int>(S.size());
      for (int it = 0; it < o.iterations_per_bone; ++it) {
        Vertices X(n, 3), C(n, 3);
        Eigen::VectorXd w(n);
#pragma omp parallel for
        for (int k = 0; k < n; ++k) {
          const int i = S[k];
          const Rigid3d& Tb = T[bone_of_vertex[i]];
          const Eigen::Vector3d x = Tb * Eigen::Vector3d(scale * t.mesh.V.row(i).transpose());
          const SurfaceQuery::Hit h = query.Closest(x);
          const Eigen::Vector3d nx = Tb.rotation * Eigen::Vector3d(normals.row(i).transpose());
          X.row(k) = x.transpose();
          C.row(k) = h.point.transpose();
          w(k) = h.distance < threshold && nx.dot(face_normals.row(h.face).transpose()) >= cos_max ? 1.0 : 0.0;
        }
        const double inliers = w.sum();
        if (it == o.iterations_per_bone - 1) {
          last_inliers += static_cast<int>(inliers);
          last_total += n;
          for (int k = 0; k < n; ++k)
            if (w(k) > 0) last_sq += (X.row(k) - C.row(k)).squaredNorm();
        }
        if (inliers < 10) break;
        // The delta motion D (x -> D x) of this bone's subtree.
        Eigen::Matrix3d R;
        Eigen::Vector3d tr;
        double s = 1.0;
        if (b == 0) {
          if (o.root_scale) {
            const Sim3d d = FitSimilarity(X, C, w);
            s = d.scale;
            R = d.rotation.toRotationMatrix();
            tr = d.translation;
          } else {
            const Rigid3d d = FitRigid(X, C, w);
            R = d.rotation.toRotationMatrix();
            tr = d.translation;
          }
        } else {
          // Rotation about the pivot p: Kabsch on vectors from p.
          const int from = kBones[b].from;
          Eigen::Vector3d p0 = J0.row(from).transpose();
          if (b == 1 && t.thumb_cmc) p0 = *t.thumb_cmc;
          const Eigen::Vector3d p = T[kBones[b].parent_bone] * Eigen::Vector3d(scale * p0);
          Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
          for (int k = 0; k < n; ++k)
            if (w(k) > 0) H += (X.row(k).transpose() - p) * (C.row(k).transpose() - p).transpose();
          Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
          Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
          D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
          R = svd.matrixV() * D * svd.matrixU().transpose();
          tr = p - R * p;
        }
        // Applied to every bone of the subtree: x = R_c (scale v) + t_c becomes
        // s R (R_c scale v + t_c) + tr = (R R_c)(s scale v) + s R t_c + tr.
        for (int c : subtree[b]) {
          T[c] = Rigid3d(Eigen::Matrix3d(R * T[c].rotation.toRotationMatrix()), s * (R * T[c].translation) + tr);
        }
        scale *= s;
      }
    }
  }

  ArticulatedPose pose;
  pose.root_scale = scale;
  pose.bone_transforms = T;
  pose.V = model::LinearBlendSkinning(weights.W, T, scale * t.mesh.V);
  pose.fitness = last_total > 0 ? static_cast<double>(last_inliers) / last_total : 0.0;
  pose.inlier_rmse = last_inliers > 0 ? std::sqrt(last_sq / last_inliers) : 0.0;
  pose.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return pose;
}

}  // namespace hs::reg
