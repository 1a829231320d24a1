#include "tests/register/external_hands.h"

#include <cstdlib>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "core/mesh_measures.h"
#include "core/mesh_remesh.h"
#include "model/hand_topology.h"
#include "model/laplacian.h"

namespace hs::reg::testing {

namespace fs = std::filesystem;

Eigen::Vector3d ExternalHand::Joint(int digit, int k) const {
  const std::string name = Concat("joint-r-finger-", digit, "-", k);
  const auto it = joints.find(name);
  if (it == joints.end()) throw InputError(Concat(this->name, ": no landmark ", name));
  return it->second;
}

Eigen::Vector3d ExternalHand::Wrist() const {
  const auto it = joints.find("joint-r-hand");
  if (it == joints.end()) throw InputError(Concat(name, ": no landmark joint-r-hand"));
  return it->second;
}

fs::path ExternalHandsFolder() {
  if (const char* dir = std::getenv("HS_EXTERNAL_HANDS")) return dir;
#ifdef HS_SOURCE_DIR
  return fs::path(HS_SOURCE_DIR).parent_path() / "shared" / "external-hands" / "makehuman";
#else
  return "../shared/external-hands/makehuman";
#endif
}

std::vector<ExternalHand> LoadExternalHands(const fs::path& folder) {
  const nlohmann::json index = ReadJson(folder / "index.json");
  std::vector<ExternalHand> hands;
  for (const auto& [name, entry] : index.items()) {
    ExternalHand h;
    h.name = name;
    h.mesh = ReadMesh(folder / entry.at("obj").get<std::string>());
    const fs::path joints_file = folder / (fs::path(entry.at("obj").get<std::string>()).stem().string() + ".joints.json");
    const nlohmann::json j = ReadJson(joints_file);
    if (j.value("units", "mm") != "mm") throw InputError(Concat(joints_file, ": units are not mm"));
    for (const auto& [joint, p] : j.at("joints_mm").items())
      h.joints[joint] = Eigen::Vector3d(p.at(0).get<double>(), p.at(1).get<double>(), p.at(2).get<double>());
    hands.push_back(std::move(h));
  }
  if (hands.empty()) throw InputError(Concat(folder / "index.json", ": no hands"));
  return hands;
}

const char* VariantName(Variant v) {
  switch (v) {
    case Variant::kAsGiven: return "as-given";
    case Variant::kMirrored: return "mirrored";
    case Variant::kTurned: return "turned";
    case Variant::kRemeshed: return "remeshed-1mm";
    case Variant::kRemeshedCoarse: return "remeshed-3mm";
  }
  return "?";
}

ExternalHand MakeVariant(const ExternalHand& hand, Variant variant) {
  ExternalHand out = hand;
  out.name = Concat(hand.name, "/", VariantName(variant));
  switch (variant) {
    case Variant::kAsGiven: break;
    case Variant::kMirrored:
      out.mesh.V.col(0) *= -1;
      out.mesh.F.col(1).swap(out.mesh.F.col(2));
      for (auto& [name, p] : out.joints) p.x() *= -1;
      break;
    case Variant::kTurned: {
      const Eigen::Matrix3d R = (Eigen::AngleAxisd(2.1, Eigen::Vector3d(0.3, -0.8, 0.52).normalized())).toRotationMatrix();
      const Eigen::Vector3d t(40, -120, 75);
      out.mesh.V = (out.mesh.V * R.transpose()).rowwise() + t.transpose();
      for (auto& [name, p] : out.joints) p = R * p + t;
      break;
    }
    case Variant::kRemeshed:
    case Variant::kRemeshedCoarse: {
      RemeshOptions o;
      o.target_edge_length = variant == Variant::kRemeshed ? 1.0 : 3.0;
      out.mesh = RemeshIsotropic(hand.mesh, o);
      break;
    }
  }
  out.mesh.normals.resize(0, 3);
  return out;
}

namespace {

// The faces of `mesh` whose corners all lie `distal_mm` or more distal of the wrist plane.
TriangleMesh HandOnly(const TriangleMesh& mesh, const Eigen::Vector3d& wrist, const Eigen::Vector3d& normal,
                      double distal_mm) {
  std::vector<int> kept;
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    bool all = true;
    for (int k = 0; k < 3; ++k) all = all && (mesh.V.row(mesh.F(f, k)).transpose() - wrist).dot(normal) > distal_mm;
    if (all) kept.push_back(f);
  }
  TriangleMesh out;
  out.V = mesh.V;
  out.F.resize(static_cast<int>(kept.size()), 3);
  for (size_t k = 0; k < kept.size(); ++k) out.F.row(static_cast<int>(k)) = mesh.F.row(kept[k]);
  return out;
}

// Distances from the used vertices of `from` to the surface `to`.
DistanceStats VertexToSurface(const TriangleMesh& from, const TriangleMesh& to) {
  std::vector<bool> used(from.NumVertices(), false);
  for (int f = 0; f < from.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) used[from.F(f, k)] = true;
  std::vector<int> rows;
  for (int i = 0; i < from.NumVertices(); ++i)
    if (used[i]) rows.push_back(i);
  Vertices P(static_cast<int>(rows.size()), 3);
  for (size_t k = 0; k < rows.size(); ++k) P.row(static_cast<int>(k)) = from.V.row(rows[k]);
  return Summarize(SurfaceQuery(to).Distances(P));
}

}  // namespace

TriangleMesh CutOpen(const TriangleMesh& mesh, const Eigen::Vector3d& point, const Eigen::Vector3d& normal) {
  std::vector<int> new_index(mesh.NumVertices(), -1);
  int nv = 0;
  for (int i = 0; i < mesh.NumVertices(); ++i)
    if ((mesh.V.row(i).transpose() - point).dot(normal) > 0) new_index[i] = nv++;
  std::vector<int> kept;
  for (int f = 0; f < mesh.NumFaces(); ++f)
    if (new_index[mesh.F(f, 0)] >= 0 && new_index[mesh.F(f, 1)] >= 0 && new_index[mesh.F(f, 2)] >= 0) kept.push_back(f);
  TriangleMesh out;
  out.V.resize(nv, 3);
  for (int i = 0; i < mesh.NumVertices(); ++i)
    if (new_index[i] >= 0) out.V.row(new_index[i]) = mesh.V.row(i);
  out.F.resize(static_cast<int>(kept.size()), 3);
  for (size_t k = 0; k < kept.size(); ++k)
    for (int c = 0; c < 3; ++c) out.F(static_cast<int>(k), c) = new_index[mesh.F(kept[k], c)];
  return out;
}

Plane WristCapPlane(const TriangleMesh& hand, const std::vector<bool>& cap) {
  HS_CHECK(static_cast<int>(cap.size()) == hand.NumVertices(), "wrist cap ", cap.size());
  const Vertices normals = VertexNormals(hand);
  Plane plane;
  plane.normal.setZero();
  int count = 0;
  for (int i = 0; i < hand.NumVertices(); ++i)
    if (cap[i]) {
      plane.point += hand.V.row(i).transpose();
      plane.normal -= normals.row(i).transpose();
      ++count;
    }
  HS_CHECK(count > 0, "no wrist cap");
  plane.point /= count;
  plane.normal.normalize();
  return plane;
}

ExternalFigures MeasureExternal(const TriangleMesh& registered, const std::vector<int>& labels,
                                const std::vector<bool>& wrist_cap, const ExternalHand& hand) {
  HS_CHECK(static_cast<int>(labels.size()) == registered.NumVertices(), "labels ", labels.size());
  HS_CHECK(static_cast<int>(wrist_cap.size()) == registered.NumVertices(), "wrist cap ", wrist_cap.size());
  ExternalFigures f;
  const Eigen::Vector3d wrist = hand.Wrist();
  Eigen::Vector3d mcp = Eigen::Vector3d::Zero();
  for (int d = 2; d <= 5; ++d) mcp += hand.Joint(d, 1) / 4.0;
  const Eigen::Vector3d normal = (mcp - wrist).normalized();
  constexpr double kDistalOfWrist = 8.0;  // mm
  const TriangleMesh scan_hand = HandOnly(hand.mesh, wrist, normal, kDistalOfWrist);
  const TriangleMesh reg_hand = HandOnly(registered, wrist, normal, kDistalOfWrist);
  f.scan_to_registered = VertexToSurface(scan_hand, reg_hand);
  f.registered_to_scan_with_cap = VertexToSurface(reg_hand, scan_hand);
  TriangleMesh reg_skin = reg_hand;
  std::vector<int> skin_faces;
  for (int k = 0; k < reg_hand.NumFaces(); ++k)
    if (!wrist_cap[reg_hand.F(k, 0)] && !wrist_cap[reg_hand.F(k, 1)] && !wrist_cap[reg_hand.F(k, 2)]) skin_faces.push_back(k);
  reg_skin.F.resize(static_cast<int>(skin_faces.size()), 3);
  for (size_t k = 0; k < skin_faces.size(); ++k) reg_skin.F.row(static_cast<int>(k)) = reg_hand.F.row(skin_faces[k]);
  f.registered_to_scan = VertexToSurface(reg_skin, scan_hand);

  // The scan digit's end: scan vertices within kTipReach along the surface of the vertex
  // nearest its tip landmark (in space, a neighbouring digit is as close).
  constexpr double kTipReach = 25.0;  // mm
  const std::vector<std::vector<int>> neighbours = model::VertexNeighbours(hand.mesh.NumVertices(), hand.mesh.F);
  for (int d = 0; d < 5; ++d) {
    const Eigen::Vector3d dip = hand.Joint(d + 1, 3), tip = hand.Joint(d + 1, 4);
    const Eigen::Vector3d u = (tip - dip).normalized();
    auto most_distal = [&](const Vertices& V, auto keep) {
      int best = -1;
      for (int i = 0; i < V.rows(); ++i)
        if (keep(i) && (best < 0 || (V.row(i).transpose() - dip).dot(u) > (V.row(best).transpose() - dip).dot(u)))
          best = i;
      return best;
    };
    int nearest = 0;
    (hand.mesh.V.rowwise() - tip.transpose()).rowwise().squaredNorm().minCoeff(&nearest);
    const Eigen::VectorXd along = model::EdgeDistances(hand.mesh.V, neighbours, {nearest});
    const int s = most_distal(hand.mesh.V, [&](int i) { return along(i) < kTipReach; });
    const int distal_part = 3 * d + 3;  // thumb_distal, index_distal, ...
    const int r = most_distal(registered.V, [&](int i) { return labels[i] == distal_part; });
    f.tip_mm[d] = s < 0 || r < 0 ? 1e9 : (hand.mesh.V.row(s) - registered.V.row(r)).norm();
    f.worst_tip_mm = std::max(f.worst_tip_mm, f.tip_mm[d]);
  }
  return f;
}

}  // namespace hs::reg::testing
