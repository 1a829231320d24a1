#include "sim/rig_renderer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <random>
#include <semaphore>
#include <thread>
#include <unordered_map>

#include "capture/rig.h"
#include "core/error.h"
#include "sim/isosurface.h"
#include "sim/subject_generator.h"

namespace hs::sim {

using nlohmann::json;

namespace {

constexpr double kPi = 3.14159265358979323846;

std::uint64_t SplitMix(std::uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

std::uint64_t HashString(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

// Value noise in [-1, 1] on an integer lattice with C2 (quintic) interpolation.
double LatticeValue(long x, long y, long z, std::uint64_t seed) {
  const std::uint64_t h = SplitMix(seed ^ SplitMix(static_cast<std::uint64_t>(x) * 0x8CB92BA72F3D8DD7ull ^
                                                   static_cast<std::uint64_t>(y) * 0x9E3779B97F4A7C15ull ^
                                                   static_cast<std::uint64_t>(z) * 0xD6E8FEB86659FD93ull));
  return static_cast<double>(h >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

double ValueNoise(const Eigen::Vector3d& p, std::uint64_t seed) {
  const double fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const long ix = static_cast<long>(fx), iy = static_cast<long>(fy), iz = static_cast<long>(fz);
  auto fade = [](double t) { return t * t * t * (t * (t * 6 - 15) + 10); };
  const double u = fade(p.x() - fx), v = fade(p.y() - fy), w = fade(p.z() - fz);
  double c[2][2][2];
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i) c[k][j][i] = LatticeValue(ix + i, iy + j, iz + k, seed);
  auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
  const double x00 = lerp(c[0][0][0], c[0][0][1], u), x10 = lerp(c[0][1][0], c[0][1][1], u);
  const double x01 = lerp(c[1][0][0], c[1][0][1], u), x11 = lerp(c[1][1][0], c[1][1][1], u);
  return lerp(lerp(x00, x10, v), lerp(x01, x11, v), w);
}

// Unit-variance, zero-mean noise from a counter (deterministic, independent of
// threads): the sum of four 16-bit uniforms (Irwin-Hall), Gaussian to within
// its +-3.46 sigma bounds, at a fraction of the cost of Box-Muller.
double CounterNormal(std::uint64_t key) {
  const std::uint64_t h = SplitMix(key);
  const double sum = static_cast<double>((h & 0xFFFF) + ((h >> 16) & 0xFFFF) + ((h >> 32) & 0xFFFF) + (h >> 48));
  return (sum / 65536.0 - 2.0) * 1.7320508075688772;
}

void FaceAndVertexNormals(TriangleMesh& mesh) {
  mesh.normals = Vertices::Zero(mesh.NumVertices(), 3);
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    const Eigen::Vector3d a = mesh.V.row(mesh.F(f, 0)), b = mesh.V.row(mesh.F(f, 1)), c = mesh.V.row(mesh.F(f, 2));
    const Eigen::RowVector3d n = (b - a).cross(c - a).transpose();  // area weighted
    for (int k = 0; k < 3; ++k) mesh.normals.row(mesh.F(f, k)) += n;
  }
  for (int v = 0; v < mesh.NumVertices(); ++v) {
    const double len = mesh.normals.row(v).norm();
    if (len > 0) mesh.normals.row(v) /= len;
    else mesh.normals.row(v) = Eigen::RowVector3d(0, 0, 1);
  }
}

// A pinhole raster of 1/z (0: empty), optionally with the nearest face per pixel.
struct Raster {
  int w = 0, h = 0;
  double fx = 1, fy = 1, cx = 0, cy = 0;
  std::vector<float> inv_z;
  std::vector<int> id;
};

// Per-vertex screen positions, kept between renders (fresh memory costs page faults).
struct VertexScratch {
  std::vector<float> su, sv, iz;
};

// Vertices from `static_vertex` on (faces from `static_face` on) are the static
// scene (the hand rest) and are mapped by cam_from_static, the others by cam_from_rest.
void RasteriseMesh(const std::vector<Eigen::Vector3d>& V, const Faces& F, const std::vector<Eigen::Vector3d>& face_normals,
                   const Rigid3d& cam_from_rest, const Rigid3d& cam_from_static, size_t static_vertex, int static_face,
                   bool with_ids, Raster& r, VertexScratch& scratch) {
  r.inv_z.assign(static_cast<size_t>(r.w) * r.h, 0.0f);
  if (with_ids) r.id.assign(static_cast<size_t>(r.w) * r.h, -1);
  const Eigen::Matrix3d R_rest = cam_from_rest.rotation.toRotationMatrix();
  const Eigen::Matrix3d R_static = cam_from_static.rotation.toRotationMatrix();
  const size_t nv = V.size();
  scratch.su.resize(nv);
  scratch.sv.resize(nv);
  scratch.iz.resize(nv);
  float* su = scratch.su.data();
  float* sv = scratch.sv.data();
  float* iz = scratch.iz.data();
  constexpr double kNear = 5.0;  // mm: nothing of the hand is this close to a camera
  for (size_t i = 0; i < nv; ++i) {
    const Eigen::Vector3d p = i < static_vertex ? Eigen::Vector3d(R_rest * V[i] + cam_from_rest.translation)
                                                : Eigen::Vector3d(R_static * V[i] + cam_from_static.translation);
    if (p.z() < kNear) {
      iz[i] = -1;
      continue;
    }
    su[i] = static_cast<float>(r.fx * p.x() / p.z() + r.cx);
    sv[i] = static_cast<float>(r.fy * p.y() / p.z() + r.cy);
    iz[i] = static_cast<float>(1.0 / p.z());
  }
  // The camera centre in the rest (static) frame, for back-face culling of the closed meshes.
  const Eigen::Vector3d centre_rest = -(R_rest.transpose() * cam_from_rest.translation);
  const Eigen::Vector3d centre_static = -(R_static.transpose() * cam_from_static.translation);
  for (int f = 0; f < F.rows(); ++f) {
    const int a = F(f, 0), b = F(f, 1), c = F(f, 2);
    if (iz[a] < 0 || iz[b] < 0 || iz[c] < 0) continue;
    if (face_normals[f].dot(V[a] - (f < static_face ? centre_rest : centre_static)) >= 0) continue;
    const float x0 = su[a], y0 = sv[a], x1 = su[b], y1 = sv[b], x2 = su[c], y2 = sv[c];
    const int i0 = std::max(0, static_cast<int>(std::ceil(std::min({x0, x1, x2}))));
    const int i1 = std::min(r.w - 1, static_cast<int>(std::floor(std::max({x0, x1, x2}))));
    const int j0 = std::max(0, static_cast<int>(std::ceil(std::min({y0, y1, y2}))));
    const int j1 = std::min(r.h - 1, static_cast<int>(std::floor(std::max({y0, y1, y2}))));
    if (i0 > i1 || j0 > j1) continue;
    const float area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
    if (std::abs(area) < 1e-12f) continue;
    const float inv_area = 1.0f / area;
    for (int j = j0; j <= j1; ++j) {
      for (int i = i0; i <= i1; ++i) {
        const float w0 = ((x1 - i) * (y2 - j) - (x2 - i) * (y1 - j)) * inv_area;
        const float w1 = ((x2 - i) * (y0 - j) - (x0 - i) * (y2 - j)) * inv_area;
        const float w2 = 1.0f - w0 - w1;
        constexpr float kEps = -1e-5f;
        if (w0 < kEps || w1 < kEps || w2 < kEps) continue;
        const float z = w0 * iz[a] + w1 * iz[b] + w2 * iz[c];
        const size_t idx = static_cast<size_t>(j) * r.w + i;
        if (z > r.inv_z[idx]) {
          r.inv_z[idx] = z;
          if (with_ids) r.id[idx] = f;
        }
      }
    }
  }
}

// Barycentrics (u, v) of the ray's crossing with the triangle's plane and its t.
bool RayPlaneBarycentric(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& a,
                         const Eigen::Vector3d& b, const Eigen::Vector3d& c, double& t, double& u, double& v) {
  const Eigen::Vector3d e1 = b - a, e2 = c - a;
  const Eigen::Vector3d p = d.cross(e2);
  const double det = e1.dot(p);
  if (std::abs(det) < 1e-14) return false;
  const double inv = 1.0 / det;
  const Eigen::Vector3d s = o - a;
  u = s.dot(p) * inv;
  const Eigen::Vector3d q = s.cross(e1);
  v = d.dot(q) * inv;
  t = e2.dot(q) * inv;
  return true;
}

// adjacency[3 f + k]: the face across the edge opposite corner k of face f (-1 on a border).
std::vector<int> FaceAdjacency(const Faces& F) {
  std::vector<std::pair<std::uint64_t, int>> edges;
  edges.reserve(static_cast<size_t>(F.rows()) * 3);
  for (int f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const std::uint64_t a = F(f, (k + 1) % 3), b = F(f, (k + 2) % 3);
      edges.emplace_back(std::min(a, b) << 32 | std::max(a, b), 3 * f + k);
    }
  std::sort(edges.begin(), edges.end());
  std::vector<int> adjacency(edges.size(), -1);
  for (size_t i = 0; i + 1 < edges.size(); ++i)
    if (edges[i].first == edges[i + 1].first && (i + 2 >= edges.size() || edges[i + 2].first != edges[i].first)) {
      adjacency[edges[i].second] = edges[i + 1].second / 3;
      adjacency[edges[i + 1].second] = edges[i].second / 3;
    }
  return adjacency;
}

// Six soft directional lights with unequal weights, so shading shows the shape.
const std::array<std::pair<Eigen::Vector3d, double>, 6>& DomeLights() {
  static const std::array<std::pair<Eigen::Vector3d, double>, 6> lights = {{{Eigen::Vector3d(0, 0, 1), 1.0},
                                                                            {Eigen::Vector3d(0, 0, -1), 0.6},
                                                                            {Eigen::Vector3d(1, 0, 0), 0.8},
                                                                            {Eigen::Vector3d(-1, 0, 0), 0.5},
                                                                            {Eigen::Vector3d(0, 1, 0), 0.7},
                                                                            {Eigen::Vector3d(0, -1, 0), 0.3}}};
  return lights;
}

}  // namespace

// ---------------------------------------------------------------------------
// Tremor

void TremorOptions::Check() const {
  if (!(amplitude_mm >= 0 && amplitude_mm <= 20))
    throw InputError(Concat("tremor.amplitude_mm must be in [0, 20] (got ", amplitude_mm, ")"));
  if (!(rotation_radius_mm >= 0)) throw InputError(Concat("tremor.rotation_radius_mm must be >= 0 (got ", rotation_radius_mm, ")"));
  if (!(min_frequency_hz > 0 && max_frequency_hz >= min_frequency_hz))
    throw InputError(Concat("tremor: need 0 < min_frequency_hz <= max_frequency_hz (got ", min_frequency_hz, ", ",
                            max_frequency_hz, ")"));
  if (components < 1 || components > 32) throw InputError(Concat("tremor.components must be in [1, 32] (got ", components, ")"));
}

json TremorOptions::ToJson() const {
  return {{"amplitude_mm", amplitude_mm},         {"rotation_radius_mm", rotation_radius_mm},
          {"min_frequency_hz", min_frequency_hz}, {"max_frequency_hz", max_frequency_hz},
          {"components", components},             {"seed", seed}};
}

Tremor::Tremor(const TremorOptions& options, const Eigen::Vector3d& pivot) : options_(options), pivot_(pivot) {
  options_.Check();
  if (options_.amplitude_mm == 0) return;
  std::mt19937_64 rng(SplitMix(options_.seed));
  std::uniform_real_distribution<double> freq(options_.min_frequency_hz, options_.max_frequency_hz);
  std::uniform_real_distribution<double> phase(0, 2 * kPi);
  // A sinusoid of amplitude A has RMS A / sqrt(2); K per axis over 3 axes give an
  // RMS length of A sqrt(3 K / 2).
  const int k = options_.components;
  const double a_trans = options_.amplitude_mm / std::sqrt(1.5 * k);
  const double a_rot = options_.rotation_radius_mm > 0 ? a_trans / options_.rotation_radius_mm : 0.0;
  for (int axis = 0; axis < 6; ++axis) {
    const double a = axis < 3 ? a_trans : a_rot;
    if (a == 0) continue;
    for (int c = 0; c < k; ++c) terms_.push_back({axis, a, 2 * kPi * freq(rng), phase(rng)});
  }
}

Rigid3d Tremor::WorldFromRest(double t) const {
  if (terms_.empty()) return Rigid3d();
  Eigen::Vector3d d = Eigen::Vector3d::Zero(), w = Eigen::Vector3d::Zero();
  for (const Term& term : terms_) {
    const double s = term.amplitude * std::sin(term.omega * t + term.phase);
    if (term.axis < 3) d(term.axis) += s;
    else w(term.axis - 3) += s;
  }
  const double angle = w.norm();
  const Eigen::Quaterniond q = angle > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(angle, w / angle))
                                         : Eigen::Quaterniond::Identity();
  // Rotation about the pivot, then the translation.
  return Rigid3d(q, pivot_ + d - (q * pivot_));
}

// ---------------------------------------------------------------------------
// Scene

void RigSceneOptions::Check() const {
  if (!(grid_spacing >= 0.2 && grid_spacing <= 2.0))
    throw InputError(Concat("rig scene: grid_spacing must be in [0.2, 2] mm (got ", grid_spacing, ")"));
  if (!(forearm_length >= 0 && forearm_length <= 400))
    throw InputError(Concat("rig scene: forearm_length must be in [0, 400] mm (got ", forearm_length, ")"));
  tremor.Check();
  hand_rest.Check();
}

json RigSceneOptions::ToJson() const {
  return {{"grid_spacing_mm", grid_spacing},
          {"forearm_length_mm", forearm_length},
          {"centre_hand", centre_hand},
          {"tremor", tremor.ToJson()},
          {"hand_rest", hand_rest.ToJson()}};
}

void HandRestOptions::Check() const {
  auto fail = [](const std::string& field, const std::string& want, double got) {
    throw InputError(Concat("rig scene: hand_rest.", field, " must be ", want, " (got ", got, ")"));
  };
  if (!enabled) return;
  if (!(distal_gap_mm >= 0 && distal_gap_mm <= 100)) fail("distal_gap_mm", "in [0, 100]", distal_gap_mm);
  if (!(length_mm >= 10 && length_mm <= 300)) fail("length_mm", "in [10, 300]", length_mm);
  if (!(width_mm >= 10 && width_mm <= 300)) fail("width_mm", "in [10, 300]", width_mm);
  if (!(height_mm >= 5 && height_mm <= 200)) fail("height_mm", "in [5, 200]", height_mm);
  const double smallest = std::min({length_mm, width_mm, height_mm});
  if (!(corner_radius_mm >= 0 && corner_radius_mm <= smallest / 2))
    fail("corner_radius_mm", Concat("in [0, ", smallest / 2, "] (half the smallest side)"), corner_radius_mm);
  if (!(compression_mm >= 0 && compression_mm <= 10)) fail("compression_mm", "in [0, 10]", compression_mm);
  if (!(grid_spacing_mm >= 0.2 && grid_spacing_mm <= 2)) fail("grid_spacing_mm", "in [0.2, 2]", grid_spacing_mm);
  if (!(albedo > 0 && albedo <= 1)) fail("albedo", "in (0, 1]", albedo);
}

json HandRestOptions::ToJson() const {
  return {{"enabled", enabled},           {"distal_gap_mm", distal_gap_mm},
          {"length_mm", length_mm},       {"width_mm", width_mm},
          {"height_mm", height_mm},       {"corner_radius_mm", corner_radius_mm},
          {"compression_mm", compression_mm}, {"grid_spacing_mm", grid_spacing_mm},
          {"albedo", albedo}};
}

double HandRest::SignedDistance(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d q = (p - centre).cwiseAbs() - half_extents + Eigen::Vector3d::Constant(corner_radius);
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0) - corner_radius;
}

json HandRest::ToJson() const {
  return {{"centre_mm", {centre.x(), centre.y(), centre.z()}},
          {"half_extents_mm", {half_extents.x(), half_extents.y(), half_extents.z()}},
          {"corner_radius_mm", corner_radius},
          {"albedo", albedo}};
}

void AddHandRest(RigScene& scene, const HandRestOptions& options) {
  options.Check();
  scene.options.hand_rest = options;
  scene.rest = HandRest{};
  if (!options.enabled) return;
  // The forearm between the rest's distal and proximal faces, in the world at rest.
  const Rigid3d hand_from_world = scene.world_from_hand.Inverse();
  const double y_distal = -options.distal_gap_mm, y_proximal = -options.distal_gap_mm - options.length_mm;
  std::vector<Eigen::Vector3d> forearm;
  double forearm_end = 0;  // hand-frame y of the forearm's proximal end
  for (int v = 0; v < scene.mesh.NumVertices(); ++v) {
    Eigen::Vector3d p = scene.mesh.V.row(v).transpose();
    Eigen::Vector3d q = p;
    if (scene.left) q.x() = -q.x();  // the mirror comes after world_from_hand
    const double y = (hand_from_world * q).y();
    forearm_end = std::min(forearm_end, y);
    if (y <= y_distal && y >= y_proximal) forearm.push_back(p);
  }
  // At least half the rest's length under the forearm.
  if (forearm.size() < 100 || forearm_end > y_distal - 0.5 * options.length_mm)
    throw InputError(Concat("rig scene: hand_rest: the forearm does not reach the rest (it ends ", -forearm_end,
                            " mm proximal of the wrist; the rest spans ", -y_distal, " to ", -y_proximal, " mm)"));
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : forearm) mean += p;
  mean /= static_cast<double>(forearm.size());
  HandRest& rest = scene.rest;
  rest.half_extents = 0.5 * Eigen::Vector3d(options.width_mm, options.length_mm, options.height_mm);
  rest.corner_radius = options.corner_radius_mm;
  rest.albedo = options.albedo;
  // Across and along the arm at the forearm's centre; the top (the face towards -z)
  // at the forearm's lowest point (largest z) over the rest's footprint, raised
  // into the arm by the compression of the padding.
  double lowest = -std::numeric_limits<double>::infinity();
  for (const auto& p : forearm)
    if (std::abs(p.x() - mean.x()) <= rest.half_extents.x()) lowest = std::max(lowest, p.z());
  rest.centre = Eigen::Vector3d(mean.x(), mean.y(), lowest - options.compression_mm + rest.half_extents.z());
  Eigen::AlignedBox3d box(rest.centre - rest.half_extents, rest.centre + rest.half_extents);
  box.min() -= Eigen::Vector3d::Constant(2 * options.grid_spacing_mm);
  box.max() += Eigen::Vector3d::Constant(2 * options.grid_spacing_mm);
  rest.mesh = ExtractIsosurface([&](const Eigen::Vector3d& p) { return rest.SignedDistance(p); },
                                IsoGrid::Uniform(box, options.grid_spacing_mm));
  HS_CHECK(rest.mesh.NumFaces() > 0, "empty hand rest isosurface");
  FaceAndVertexNormals(rest.mesh);
}

RigScene MakeRigScene(const HandShape& shape, const HandPosture& posture, const Rigid3d& world_from_hand, bool left,
                      const RigSceneOptions& options) {
  options.Check();
  BodyOptions body_options;
  body_options.forearm_stub = options.forearm_length;
  const HandBody body(shape, posture, body_options);
  TriangleMesh hand_frame = ExtractIsosurface([&](const Eigen::Vector3d& p) { return body.Field(p); },
                                              IsoGrid::Uniform(body.Bounds(), options.grid_spacing));
  HS_CHECK(hand_frame.NumFaces() > 0, "empty hand isosurface");

  RigScene scene;
  scene.left = left;
  scene.options = options;
  // Which faces lie distal of the wrist plane (hand frame y >= 0).
  std::vector<char> distal(hand_frame.NumFaces());
  for (int f = 0; f < hand_frame.NumFaces(); ++f) {
    bool all = true;
    for (int k = 0; k < 3; ++k) all = all && hand_frame.V(hand_frame.F(f, k), 1) >= 0;
    distal[f] = all;
  }

  Vertices V = Transform(world_from_hand, hand_frame.V);
  Rigid3d placed = world_from_hand;
  if (left) {
    V.col(0) *= -1;
    hand_frame.F.col(1).swap(hand_frame.F.col(2));
  }
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  if (options.centre_hand) {
    Eigen::AlignedBox3d box;
    for (int v = 0; v < V.rows(); ++v)
      if (hand_frame.V(v, 1) >= 0) box.extend(V.row(v).transpose());
    centre = box.center();
    V.rowwise() -= centre.transpose();
    // For a left hand the mirror comes after world_from_hand, so the shift before it is mirrored too.
    Eigen::Vector3d shift = centre;
    if (left) shift.x() = -shift.x();
    placed = Rigid3d(Eigen::Quaterniond::Identity(), -shift) * world_from_hand;
  }
  scene.world_from_hand = placed;
  scene.mesh.V = std::move(V);
  scene.mesh.F = hand_frame.F;
  FaceAndVertexNormals(scene.mesh);

  // The hand-only reference: the distal faces and the vertices they use.
  std::vector<int> remap(scene.mesh.NumVertices(), -1);
  std::vector<Eigen::Vector3i> faces;
  int count = 0;
  for (int f = 0; f < scene.mesh.NumFaces(); ++f) {
    if (!distal[f]) continue;
    Eigen::Vector3i face;
    for (int k = 0; k < 3; ++k) {
      int& m = remap[scene.mesh.F(f, k)];
      if (m < 0) m = count++;
      face(k) = m;
    }
    faces.push_back(face);
  }
  scene.hand.V.resize(count, 3);
  scene.hand.normals.resize(count, 3);
  for (int v = 0; v < scene.mesh.NumVertices(); ++v)
    if (remap[v] >= 0) {
      scene.hand.V.row(remap[v]) = scene.mesh.V.row(v);
      scene.hand.normals.row(remap[v]) = scene.mesh.normals.row(v);
    }
  scene.hand.F.resize(faces.size(), 3);
  for (size_t f = 0; f < faces.size(); ++f) scene.hand.F.row(f) = faces[f].transpose();

  scene.centre = Eigen::Vector3d::Zero();
  if (!options.centre_hand) {
    Eigen::AlignedBox3d box;
    for (int v = 0; v < scene.hand.NumVertices(); ++v) box.extend(scene.hand.V.row(v).transpose());
    scene.centre = box.center();
  }
  scene.tremor = Tremor(options.tremor, scene.centre);
  AddHandRest(scene, options.hand_rest);
  return scene;
}

RigScene MakeRigScene(const Subject& subject, const RigSceneOptions& options) {
  RigScene scene = MakeRigScene(subject.shape, subject.posture, subject.world_from_hand, subject.left, options);
  scene.subject_id = subject.id;
  scene.subject_seed = subject.seed;
  return scene;
}

// ---------------------------------------------------------------------------
// Options

std::vector<SpeckleProjector> DefaultProjectors() {
  std::vector<SpeckleProjector> p;
  const double r = 420.0;
  for (const Eigen::Vector3d& dir : {Eigen::Vector3d(0, 0.3, 1), Eigen::Vector3d(0, 0.3, -1), Eigen::Vector3d(1, 0.3, 0),
                                    Eigen::Vector3d(-1, 0.3, 0)}) {
    SpeckleProjector s;
    s.center_mm = r * dir.normalized();
    p.push_back(s);
  }
  return p;
}

void RigRenderOptions::Check() const {
  auto fail = [](const std::string& field, const std::string& want, double got) {
    throw InputError(Concat("rig render options: ", field, " must be ", want, " (got ", got, ")"));
  };
  if (supersampling < 1 || supersampling > 4) fail("supersampling", "in 1..4", supersampling);
  for (size_t i = 0; i < projectors.size(); ++i) {
    const SpeckleProjector& p = projectors[i];
    const std::string name = Concat("projectors[", i, "]");
    if (!(p.half_fov_degrees > 1 && p.half_fov_degrees < 80)) fail(name + ".half_fov_degrees", "in (1, 80)", p.half_fov_degrees);
    if (!(p.irradiance >= 0)) fail(name + ".irradiance", ">= 0", p.irradiance);
    const Eigen::Vector3d dir = p.look_at_mm - p.center_mm;
    if (!(dir.norm() > 1)) fail(name + ".look_at_mm", "> 1 mm from center_mm", dir.norm());
    if (dir.normalized().cross(p.up.normalized()).norm() < 1e-6 || !(p.up.norm() > 0))
      fail(name + ".up", "not parallel to the view direction; |up x view|", dir.normalized().cross(p.up).norm());
    // The pattern resolution follows from the grain; keep it to a sane size.
    const double res = 2 * std::tan(p.half_fov_degrees * kPi / 180) * dir.norm() / std::max(speckle_grain_mm, 1e-9);
    if (res > 8192) fail(name + ": pattern resolution (2 tan(half_fov) distance / speckle_grain_mm)", "<= 8192", res);
  }
  if (!(speckle_grain_mm >= 0.02 && speckle_grain_mm <= 10)) fail("speckle_grain_mm", "in [0.02, 10]", speckle_grain_mm);
  if (!(speckle_contrast >= 0 && speckle_contrast <= 1)) fail("speckle_contrast", "in [0, 1]", speckle_contrast);
  if (!(ambient >= 0)) fail("ambient", ">= 0", ambient);
  if (!(diffuse_light >= 0)) fail("diffuse_light", ">= 0", diffuse_light);
  if (!(background >= 0 && background <= 1)) fail("background", "in [0, 1]", background);
  if (!(skin_albedo > 0 && skin_albedo <= 1)) fail("skin_albedo", "in (0, 1]", skin_albedo);
  if (!(albedo_variation >= 0 && albedo_variation < 1)) fail("albedo_variation", "in [0, 1)", albedo_variation);
  if (!(albedo_scale_mm > 0)) fail("albedo_scale_mm", "> 0", albedo_scale_mm);
  if (!(skin_rgb.minCoeff() > 0 && skin_rgb.maxCoeff() <= 1)) fail("skin_rgb", "in (0, 1] per channel; min", skin_rgb.minCoeff());
  if (!(f_number >= 0.7)) fail("f_number", ">= 0.7", f_number);
  if (!(focus_distance_mm == 0 || focus_distance_mm > 10)) fail("focus_distance_mm", "0 (auto) or > 10", focus_distance_mm);
  if (!(pixel_pitch_um > 0 && pixel_pitch_um < 100)) fail("pixel_pitch_um", "in (0, 100)", pixel_pitch_um);
  if (!(lens_blur_px >= 0 && lens_blur_px <= 10)) fail("lens_blur_px", "in [0, 10]", lens_blur_px);
  if (!(background_distance_mm > 10)) fail("background_distance_mm", "> 10", background_distance_mm);
  if (!(white_dn > 0)) fail("white_dn", "> 0", white_dn);
  if (!(full_well_electrons >= 100)) fail("full_well_electrons", ">= 100", full_well_electrons);
  if (!(read_noise_electrons >= 0)) fail("read_noise_electrons", ">= 0", read_noise_electrons);
  if (!(sequence_period_s >= 0)) fail("sequence_period_s", ">= 0", sequence_period_s);
  if (motion_blur_samples < 1 || motion_blur_samples > 16) fail("motion_blur_samples", "in 1..16", motion_blur_samples);
  if (max_parallel_renders < 0 || max_parallel_renders > 256) fail("max_parallel_renders", "in 0..256", max_parallel_renders);
}

json RigRenderOptions::ToJson() const {
  json proj = json::array();
  for (const auto& p : projectors)
    proj.push_back({{"center_mm", {p.center_mm.x(), p.center_mm.y(), p.center_mm.z()}},
                    {"look_at_mm", {p.look_at_mm.x(), p.look_at_mm.y(), p.look_at_mm.z()}},
                    {"up", {p.up.x(), p.up.y(), p.up.z()}},
                    {"half_fov_degrees", p.half_fov_degrees},
                    {"irradiance", p.irradiance}});
  return {{"supersampling", supersampling},
          {"supersample_interior", supersample_interior},
          {"projectors", proj},
          {"speckle_grain_mm", speckle_grain_mm},
          {"speckle_contrast", speckle_contrast},
          {"speckle_seed", speckle_seed},
          {"ambient", ambient},
          {"diffuse_light", diffuse_light},
          {"background", background},
          {"skin_albedo", skin_albedo},
          {"albedo_variation", albedo_variation},
          {"albedo_scale_mm", albedo_scale_mm},
          {"skin_rgb", {skin_rgb.x(), skin_rgb.y(), skin_rgb.z()}},
          {"depth_of_field", depth_of_field},
          {"f_number", f_number},
          {"focus_distance_mm", focus_distance_mm},
          {"pixel_pitch_um", pixel_pitch_um},
          {"lens_blur_px", lens_blur_px},
          {"background_distance_mm", background_distance_mm},
          {"white_dn", white_dn},
          {"noise", noise},
          {"full_well_electrons", full_well_electrons},
          {"read_noise_electrons", read_noise_electrons},
          {"noise_seed", noise_seed},
          {"sequence_period_s", sequence_period_s},
          {"motion_blur_samples", motion_blur_samples}};
}

// ---------------------------------------------------------------------------
// Renderer

struct RigRenderer::Impl {
  struct Projector {
    Rigid3d proj_from_world;
    Eigen::Vector3d center;
    double irradiance = 0, reference_distance = 1;
    cv::Mat pattern;  // CV_32FC1, values in [0, 1]
    double fp = 1, cp = 0;
    Raster shadow;    // rest pose
  };

  // Per camera, made on first use: undistorted normalized coordinates on a grid
  // of pixel positions (exact there), and the undistorted pinhole raster that
  // covers the distorted image.
  struct CameraData {
    std::once_flag once;
    static constexpr int kStep = 8;
    static constexpr double kOrigin = -4.0;  // pixel coordinate of grid node 0
    int gw = 0, gh = 0;
    std::vector<Eigen::Vector2d> grid;
    std::vector<float> grid_background;  // background radiance (irradiance units) at the grid nodes
    Raster raster;                        // geometry only (buffers live per render)
    double focus_mm = 300;
    bool distorted = false;
  };

  const RigRenderer& owner;
  // The hand mesh followed by the static rest's mesh (separate closed components).
  std::vector<Eigen::Vector3d> V, N;        // rest positions (the rest's: world) and vertex normals
  Faces F;
  size_t static_vertex = 0;                 // first vertex of the rest (= V.size() without one)
  int static_face = 0;                      // first face of the rest
  std::vector<Eigen::Vector3d> face_normals;
  std::vector<int> adjacency;  // FaceAdjacency
  std::vector<float> shading;  // per vertex: 1 + #projectors factors (VertexShading)
  std::vector<Projector> projectors;
  std::vector<std::unique_ptr<CameraData>> cameras;
  std::unordered_map<std::string, int> by_id;
  std::unique_ptr<std::counting_semaphore<256>> slots;

  // Buffers of one render, pooled: at most max_parallel_renders are in use.
  struct Scratch {
    Raster raster;
    VertexScratch vertices;
    std::vector<std::uint8_t> cls;
    cv::Mat fg, fg_rest, bg, depth, coverage, rest_coverage, sigma, linear, blurred;
    std::vector<cv::Mat> layers, channels;
  };
  std::mutex pool_mutex;
  std::vector<double> render_seconds;
  std::vector<std::unique_ptr<Scratch>> pool;
  std::unique_ptr<Scratch> TakeScratch() {
    std::lock_guard lock(pool_mutex);
    if (pool.empty()) return std::make_unique<Scratch>();
    auto s = std::move(pool.back());
    pool.pop_back();
    return s;
  }
  void ReturnScratch(std::unique_ptr<Scratch> s) {
    std::lock_guard lock(pool_mutex);
    pool.push_back(std::move(s));
  }
  Eigen::Vector3d tint = Eigen::Vector3d::Ones();

  explicit Impl(const RigRenderer& o) : owner(o) {}

  const CameraData& Camera(int index) const {
    CameraData& c = *cameras[index];
    std::call_once(c.once, [&] { InitCamera(index, c); });
    return c;
  }

  void InitCamera(int index, CameraData& c) const {
    const CalibratedCamera& cam = owner.cameras_[index];
    c.gw = static_cast<int>(std::ceil((cam.width + 8.0) / CameraData::kStep)) + 2;
    c.gh = static_cast<int>(std::ceil((cam.height + 8.0) / CameraData::kStep)) + 2;
    c.grid.resize(static_cast<size_t>(c.gw) * c.gh);
    c.grid_background.resize(c.grid.size());
    c.distorted = cam.intrinsics.HasDistortion();
    Eigen::Vector2d lo(1e9, 1e9), hi(-1e9, -1e9);
    const Eigen::Matrix3d world_from_cam = cam.cam_from_world.rotation.conjugate().toRotationMatrix();
    const double bg = owner.options_.background;
    for (int j = 0; j < c.gh; ++j)
      for (int i = 0; i < c.gw; ++i) {
        const Eigen::Vector2d px(CameraData::kOrigin + i * CameraData::kStep, CameraData::kOrigin + j * CameraData::kStep);
        const Eigen::Vector2d n = cam.intrinsics.Normalize(px);
        c.grid[static_cast<size_t>(j) * c.gw + i] = n;
        lo = lo.cwiseMin(n);
        hi = hi.cwiseMax(n);
        // The rig's interior: dark with a faint low-frequency variation, fixed in the world.
        const Eigen::Vector3d dir = (world_from_cam * Eigen::Vector3d(n.x(), n.y(), 1)).normalized();
        c.grid_background[static_cast<size_t>(j) * c.gw + i] =
            static_cast<float>(bg * (1.0 + 0.15 * ValueNoise(6.0 * dir, 0xB6B6ull)));
      }
    Raster& r = c.raster;
    r.fx = cam.intrinsics.fx;
    r.fy = cam.intrinsics.fy;
    r.cx = -lo.x() * r.fx + 2;
    r.cy = -lo.y() * r.fy + 2;
    r.w = static_cast<int>(std::ceil((hi.x() - lo.x()) * r.fx)) + 5;
    r.h = static_cast<int>(std::ceil((hi.y() - lo.y()) * r.fy)) + 5;
    c.focus_mm = owner.options_.focus_distance_mm > 0 ? owner.options_.focus_distance_mm
                                                      : (cam.cam_from_world * Eigen::Vector3d::Zero()).z();
    if (c.focus_mm < 20) c.focus_mm = 300;
  }

  // Undistorted normalized coordinates of a pixel position: bilinear on the
  // grid, then one fixed-point step of the exact model (error ~1e-4 px).
  Eigen::Vector2d Ray(const CameraData& c, const CameraIntrinsics& k, double x, double y, bool exact) const {
    if (!c.distorted) return Eigen::Vector2d((x - k.cx) / k.fx, (y - k.cy) / k.fy);
    const double gx = (x - CameraData::kOrigin) / CameraData::kStep, gy = (y - CameraData::kOrigin) / CameraData::kStep;
    const int i = std::clamp(static_cast<int>(gx), 0, c.gw - 2), j = std::clamp(static_cast<int>(gy), 0, c.gh - 2);
    const double u = gx - i, v = gy - j;
    const size_t b = static_cast<size_t>(j) * c.gw + i;
    const Eigen::Vector2d n = (1 - v) * ((1 - u) * c.grid[b] + u * c.grid[b + 1]) +
                              v * ((1 - u) * c.grid[b + c.gw] + u * c.grid[b + c.gw + 1]);
    if (!exact) return n;
    const Eigen::Vector2d d((x - k.cx) / k.fx, (y - k.cy) / k.fy);
    return n - (k.Distort(n) - d);
  }

  float Background(const CameraData& c, double x, double y) const {
    const double gx = (x - CameraData::kOrigin) / CameraData::kStep, gy = (y - CameraData::kOrigin) / CameraData::kStep;
    const int i = std::clamp(static_cast<int>(gx), 0, c.gw - 2), j = std::clamp(static_cast<int>(gy), 0, c.gh - 2);
    const float u = static_cast<float>(gx - i), v = static_cast<float>(gy - j);
    const size_t b = static_cast<size_t>(j) * c.gw + i;
    const auto& g = c.grid_background;
    return (1 - v) * ((1 - u) * g[b] + u * g[b + 1]) + v * ((1 - u) * g[b + c.gw] + u * g[b + c.gw + 1]);
  }

  double Albedo(const Eigen::Vector3d& p_rest) const {
    const RigRenderOptions& o = owner.options_;
    const double s = o.albedo_scale_mm;
    const double n = 0.6 * ValueNoise(p_rest / s, 0xA1Bull) + 0.3 * ValueNoise(p_rest * (3.0 / s), 0xA2Bull) +
                     0.1 * ValueNoise(p_rest * (9.0 / s), 0xA3Bull);
    return o.skin_albedo * (1.0 + o.albedo_variation * n);
  }

  static float Bilinear(const cv::Mat& m, double u, double v) {
    const int i = static_cast<int>(std::floor(u)), j = static_cast<int>(std::floor(v));
    if (i < 0 || j < 0 || i + 1 >= m.cols || j + 1 >= m.rows) return 0.0f;
    const float a = static_cast<float>(u - i), b = static_cast<float>(v - j);
    const float* r0 = m.ptr<float>(j) + i;
    const float* r1 = m.ptr<float>(j + 1) + i;
    return (1 - b) * ((1 - a) * r0[0] + a * r0[1]) + b * ((1 - a) * r1[0] + a * r1[1]);
  }

  // The view-independent factors of a vertex's radiance, at rest: albedo times
  // (ambient + dome), and per projector albedo * irradiance * cos * falloff *
  // visibility, which the pattern value multiplies per sample. Interpolated over
  // a face (vertices ~0.3 mm apart, the albedo's finest octave ~1.3 mm), so
  // shadow edges get a penumbra of one face; the speckle itself is exact per sample.
  void VertexShading(int v, float* out) const {
    const RigRenderOptions& o = owner.options_;
    const Eigen::Vector3d& p = V[v];
    const Eigen::Vector3d& n = N[v];
    const double albedo = static_cast<size_t>(v) < static_vertex ? Albedo(p) : owner.scene_.rest.albedo;
    double dome = 0;
    for (const auto& [dir, weight] : DomeLights()) dome += weight * std::max(0.0, n.dot(dir));
    out[0] = static_cast<float>(albedo * (o.ambient + o.diffuse_light * dome));
    for (size_t j = 0; j < projectors.size(); ++j) {
      const Projector& pr = projectors[j];
      out[1 + j] = 0;
      const Eigen::Vector3d to_proj = pr.center - p;
      const double dist = to_proj.norm();
      const double cos_theta = n.dot(to_proj) / dist;
      if (cos_theta <= 0) continue;
      const Eigen::Vector3d q = pr.proj_from_world * p;
      if (q.z() <= 1) continue;
      const Raster& s = pr.shadow;
      const double su = s.fx * q.x() / q.z() + s.cx, sv = s.fy * q.y() / q.z() + s.cy;
      const int i = static_cast<int>(std::floor(su)), k = static_cast<int>(std::floor(sv));
      if (i < 0 || k < 0 || i + 1 >= s.w || k + 1 >= s.h) continue;
      // Lit unless all four texels see a surface well in front of the point: the
      // farthest texel decides, so a texel on the point's own surface clears it.
      double farthest = 0;
      for (int dk = 0; dk < 2; ++dk)
        for (int di = 0; di < 2; ++di) {
          const float z = s.inv_z[static_cast<size_t>(k + dk) * s.w + i + di];
          farthest = std::max(farthest, z > 0 ? 1.0 / z : std::numeric_limits<double>::infinity());
        }
      const double texel_mm = q.z() / s.fx;
      const double bias = 0.4 + 2.0 * texel_mm / std::max(cos_theta, 0.15);
      if (q.z() > farthest + bias) continue;
      const double falloff = (pr.reference_distance * pr.reference_distance) / (dist * dist);
      out[1 + j] = static_cast<float>(albedo * pr.irradiance * cos_theta * falloff);
    }
  }

  // Radiance (irradiance units) of a surface sample: face `f`, barycentrics (bu, bv),
  // world position p (the pattern stays on the projectors' rays).
  double SampleRadiance(int f, double bu, double bv, const Eigen::Vector3d& p_world) const {
    const int stride = static_cast<int>(projectors.size()) + 1;
    const float* s0 = &shading[static_cast<size_t>(F(f, 0)) * stride];
    const float* s1 = &shading[static_cast<size_t>(F(f, 1)) * stride];
    const float* s2 = &shading[static_cast<size_t>(F(f, 2)) * stride];
    const double b0 = 1 - bu - bv;
    double radiance = b0 * s0[0] + bu * s1[0] + bv * s2[0];
    for (size_t j = 0; j < projectors.size(); ++j) {
      const double w = b0 * s0[1 + j] + bu * s1[1 + j] + bv * s2[1 + j];
      if (w <= 0) continue;
      const Projector& pr = projectors[j];
      const Eigen::Vector3d q = pr.proj_from_world * p_world;
      if (q.z() <= 1) continue;
      const double iz = 1.0 / q.z();
      radiance += w * Bilinear(pr.pattern, pr.fp * q.x() * iz + pr.cp, pr.fp * q.y() * iz + pr.cp);
    }
    return radiance;
  }

  void BuildProjectors() {
    const RigRenderOptions& o = owner.options_;
    projectors.resize(o.projectors.size());
    for (size_t i = 0; i < o.projectors.size(); ++i) {
      const SpeckleProjector& sp = o.projectors[i];
      Projector& pr = projectors[i];
      pr.center = sp.center_mm;
      pr.proj_from_world = capture::LookAt(sp.center_mm, sp.look_at_mm, sp.up);
      pr.irradiance = sp.irradiance;
      pr.reference_distance = (sp.look_at_mm - sp.center_mm).norm();
      const double half = std::tan(sp.half_fov_degrees * kPi / 180);
      // Pattern texels of speckle_grain_mm at the look-at distance, blurred by one
      // texel: band-limited (its spectrum is ~0.7 % at the texel Nyquist frequency).
      const int res = static_cast<int>(std::ceil(2 * half * pr.reference_distance / o.speckle_grain_mm)) + 2;
      pr.fp = (res / 2.0) / half;
      pr.cp = (res - 1) / 2.0;
      cv::Mat white(res, res, CV_32FC1);
      cv::RNG rng(SplitMix(o.speckle_seed * 0x9E37ull + i));
      rng.fill(white, cv::RNG::NORMAL, 0.0, 1.0);
      cv::Mat blurred;
      cv::GaussianBlur(white, blurred, cv::Size(0, 0), 1.0, 1.0, cv::BORDER_REFLECT);
      cv::Scalar mean, sd;
      cv::meanStdDev(blurred, mean, sd);
      pr.pattern.create(res, res, CV_32FC1);
      const float gain = static_cast<float>(1.5 / sd[0]);
      for (int r = 0; r < res; ++r) {
        const float* in = blurred.ptr<float>(r);
        float* out = pr.pattern.ptr<float>(r);
        for (int col = 0; col < res; ++col) {
          // Soft clipping (a rational tanh, |error| < 0.025): bright and dark blobs with smooth edges.
          const float x = std::clamp(gain * (in[col] - static_cast<float>(mean[0])), -3.0f, 3.0f);
          out[col] = 0.5f + 0.5f * static_cast<float>(o.speckle_contrast) * x * (27 + x * x) / (27 + 9 * x * x);
        }
      }
      pr.shadow.w = pr.shadow.h = 2048;
      pr.shadow.fx = pr.shadow.fy = (2048 / 2.0) / half;
      pr.shadow.cx = pr.shadow.cy = 2047 / 2.0;
    }
#pragma omp parallel for schedule(dynamic, 1)
    for (int i = 0; i < static_cast<int>(projectors.size()); ++i) {
      VertexScratch vs;
      RasteriseMesh(V, F, face_normals, projectors[i].proj_from_world, projectors[i].proj_from_world, V.size(),
                    static_cast<int>(F.rows()), false, projectors[i].shadow, vs);
    }
    const int stride = static_cast<int>(projectors.size()) + 1;
    shading.assign(V.size() * stride, 0.0f);
#pragma omp parallel for schedule(static)
    for (int v = 0; v < static_cast<int>(V.size()); ++v) VertexShading(v, &shading[static_cast<size_t>(v) * stride]);
    // The shadow maps are only needed for the vertex factors.
    for (Projector& pr : projectors) pr.shadow.inv_z = {};
  }
};

RigRenderer::RigRenderer(std::vector<CalibratedCamera> cameras, RigScene scene, RigRenderOptions options)
    : cameras_(std::move(cameras)), scene_(std::move(scene)), options_(std::move(options)), impl_(std::make_unique<Impl>(*this)) {
  options_.Check();
  if (cameras_.empty()) throw InputError("rig renderer: no cameras");
  if (scene_.mesh.NumFaces() == 0) throw InputError("rig renderer: the scene has no surface");
  for (size_t i = 0; i < cameras_.size(); ++i) {
    const CalibratedCamera& c = cameras_[i];
    c.intrinsics.Check(Concat("rig renderer: camera ", c.id));
    if (c.width <= 0 || c.height <= 0)
      throw InputError(Concat("rig renderer: camera ", c.id, ": size ", c.width, "x", c.height, " must be > 0"));
    if (!impl_->by_id.emplace(c.id, static_cast<int>(i)).second)
      throw InputError(Concat("rig renderer: duplicate camera id '", c.id, "'"));
    impl_->cameras.push_back(std::make_unique<Impl::CameraData>());
  }
  if (!scene_.mesh.HasNormals()) FaceAndVertexNormals(scene_.mesh);
  if (scene_.rest.Present() && !scene_.rest.mesh.HasNormals()) FaceAndVertexNormals(scene_.rest.mesh);
  // One vertex and face array: the hand, then the static rest.
  const TriangleMesh& m = scene_.mesh;
  const TriangleMesh& rm = scene_.rest.mesh;
  const int nv = m.NumVertices() + rm.NumVertices(), nf = m.NumFaces() + rm.NumFaces();
  impl_->static_vertex = static_cast<size_t>(m.NumVertices());
  impl_->static_face = m.NumFaces();
  impl_->V.resize(nv);
  impl_->N.resize(nv);
  for (int v = 0; v < m.NumVertices(); ++v) {
    impl_->V[v] = m.V.row(v).transpose();
    impl_->N[v] = m.normals.row(v).transpose();
  }
  for (int v = 0; v < rm.NumVertices(); ++v) {
    impl_->V[m.NumVertices() + v] = rm.V.row(v).transpose();
    impl_->N[m.NumVertices() + v] = rm.normals.row(v).transpose();
  }
  impl_->F.resize(nf, 3);
  impl_->F.topRows(m.NumFaces()) = m.F;
  if (rm.NumFaces() > 0) impl_->F.bottomRows(rm.NumFaces()) = rm.F.array() + m.NumVertices();
  const Faces& F = impl_->F;
  impl_->adjacency = FaceAdjacency(F);
  impl_->face_normals.resize(nf);
  for (int f = 0; f < nf; ++f) {
    const Eigen::Vector3d& a = impl_->V[F(f, 0)];
    impl_->face_normals[f] = (impl_->V[F(f, 1)] - a).cross(impl_->V[F(f, 2)] - a);
  }
  const Eigen::Vector3d lum(0.2126, 0.7152, 0.0722);
  impl_->tint = options_.skin_rgb / options_.skin_rgb.dot(lum);
  impl_->BuildProjectors();
  const int slots = options_.max_parallel_renders > 0 ? options_.max_parallel_renders
                                                      : std::max(1u, std::thread::hardware_concurrency());
  impl_->slots = std::make_unique<std::counting_semaphore<256>>(std::min(slots, 256));
}

RigRenderer::~RigRenderer() = default;

std::vector<double> RigRenderer::RenderSeconds() const {
  std::lock_guard lock(impl_->pool_mutex);
  return impl_->render_seconds;
}

int RigRenderer::CameraIndex(const std::string& id) const {
  const auto it = impl_->by_id.find(id);
  return it == impl_->by_id.end() ? -1 : it->second;
}

double RigRenderer::TimeOf(std::uint64_t sequence, std::int64_t trigger_time_ns, std::int64_t exposure_start_ns) const {
  double t = static_cast<double>(sequence) * options_.sequence_period_s;
  if (trigger_time_ns >= 0 && exposure_start_ns >= 0) t += static_cast<double>(exposure_start_ns - trigger_time_ns) * 1e-9;
  return t;
}

double RigRenderer::TimeOf(const capture::FrameRequest& request) const {
  return TimeOf(request.sequence, request.trigger_time_ns, request.exposure_start_ns);
}

cv::Mat RigRenderer::Render(const capture::FrameRequest& request) {
  int index = CameraIndex(request.camera_id);
  if (index < 0) index = CameraIndex(request.name);
  if (index < 0) {
    std::string known;
    for (size_t i = 0; i < cameras_.size() && i < 8; ++i) known += (i ? ", " : "") + cameras_[i].id;
    throw InputError(Concat("rig renderer: no calibrated camera '", request.camera_id, "' (known: ", known,
                            cameras_.size() > 8 ? ", ..." : "", ")"));
  }
  impl_->slots->acquire();
  struct Release {
    std::counting_semaphore<256>& s;
    ~Release() { s.release(); }
  } release{*impl_->slots};
  const auto start = std::chrono::steady_clock::now();
  cv::Mat image = RenderInternal(index, request.settings, TimeOf(request), request.sequence, false).image;
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::lock_guard lock(impl_->pool_mutex);
  impl_->render_seconds.push_back(seconds);
  return image;
}

RenderedView RigRenderer::RenderView(int camera_index, const capture::CameraSettings& settings, double time_s,
                                     std::uint64_t sequence) const {
  return RenderInternal(camera_index, settings, time_s, sequence, true);
}

RenderedView RigRenderer::RenderInternal(int camera_index, const capture::CameraSettings& settings, double time_s,
                                         std::uint64_t sequence, bool maps) const {
  HS_CHECK(camera_index >= 0 && camera_index < static_cast<int>(cameras_.size()), "camera index ", camera_index);
  const CalibratedCamera& cam = cameras_[camera_index];
  if (settings.width != cam.width || settings.height != cam.height)
    throw InputError(Concat("rig renderer: camera ", cam.id, " is configured for ", settings.width, "x", settings.height,
                            " but calibrated for ", cam.width, "x", cam.height));
  settings.Check(cam.id);
  const Impl& im = *impl_;
  const Impl::CameraData& cd = im.Camera(camera_index);
  const RigRenderOptions& o = options_;
  const CameraIntrinsics& k = cam.intrinsics;
  const int W = cam.width, H = cam.height;
  const Faces& F = im.F;
  const int static_face = im.static_face;

  struct ScratchLease {
    Impl& impl;
    std::unique_ptr<Impl::Scratch> s;
    ~ScratchLease() { impl.ReturnScratch(std::move(s)); }
  } lease{*impl_, impl_->TakeScratch()};
  Impl::Scratch& sc = *lease.s;
  for (cv::Mat* m : {&sc.fg, &sc.fg_rest, &sc.bg, &sc.depth, &sc.coverage, &sc.rest_coverage}) {
    m->create(H, W, CV_32FC1);
    m->setTo(0);
  }
  cv::Mat fg = sc.fg, fg_rest = sc.fg_rest, bg = sc.bg, depth = sc.depth, coverage = sc.coverage,
          rest_coverage = sc.rest_coverage;
  const Rigid3d& cam_from_static = cam.cam_from_world;  // the rest does not tremble
  const Eigen::Matrix3d static_from_cam = cam_from_static.rotation.conjugate().toRotationMatrix();
  const Eigen::Vector3d static_origin = -(static_from_cam * cam_from_static.translation);

  const int motion_samples = o.motion_blur_samples;
  const bool steady = scene_.tremor.Steady();
  const double exposure_s = settings.exposure_us * 1e-6;
  Raster& raster = sc.raster;
  raster.w = cd.raster.w, raster.h = cd.raster.h;
  raster.fx = cd.raster.fx, raster.fy = cd.raster.fy, raster.cx = cd.raster.cx, raster.cy = cd.raster.cy;
  std::vector<std::uint8_t>& cls = sc.cls;
  RenderedView view;
  view.time_s = time_s;
  view.world_from_rest = scene_.tremor.WorldFromRest(time_s);
  const int passes = steady ? 1 : motion_samples;
  const int ss = o.supersampling;
  for (int pass = 0; pass < passes; ++pass) {
    const double t = passes == 1 ? time_s : time_s + (pass + 0.5) / passes * exposure_s;
    const Rigid3d world_from_rest = scene_.tremor.WorldFromRest(t);
    const Rigid3d cam_from_rest = cam.cam_from_world * world_from_rest;
    RasteriseMesh(im.V, F, im.face_normals, cam_from_rest, cam_from_static, im.static_vertex, static_face, true, raster,
                  sc.vertices);
    // Raster pixel classes: 0 no surface within one pixel, 1 continuous surface,
    // 2 silhouette or occlusion edge (depth jump > 2 mm) within one pixel.
    const int rw = raster.w, rh = raster.h;
    cls.assign(static_cast<size_t>(rw) * rh, 0);
    for (int j = 0; j < rh; ++j)
      for (int i = 0; i < rw; ++i) {
        bool any_fg = false, any_bg = false;
        float zmin = 1e30f, zmax = 0;
        for (int dj = -1; dj <= 1; ++dj)
          for (int di = -1; di <= 1; ++di) {
            const int ii = i + di, jj = j + dj;
            if (ii < 0 || jj < 0 || ii >= rw || jj >= rh) {
              any_bg = true;
              continue;
            }
            const float iz = raster.inv_z[static_cast<size_t>(jj) * rw + ii];
            if (iz > 0) {
              any_fg = true;
              zmin = std::min(zmin, 1.0f / iz);
              zmax = std::max(zmax, 1.0f / iz);
            } else {
              any_bg = true;
            }
          }
        cls[static_cast<size_t>(j) * rw + i] = !any_fg ? 0 : (any_bg || zmax - zmin > 2.0f) ? 2 : 1;
      }

    const Eigen::Matrix3d rest_from_cam = cam_from_rest.rotation.conjugate().toRotationMatrix();
    const Eigen::Vector3d origin = -(rest_from_cam * cam_from_rest.translation);
    const Eigen::Matrix3d R_cam = cam_from_rest.rotation.toRotationMatrix();
    auto raster_index = [&](const Eigen::Vector2d& n, int& ri, int& rj) {
      ri = static_cast<int>(std::floor(raster.fx * n.x() + raster.cx + 0.5));
      rj = static_cast<int>(std::floor(raster.fy * n.y() + raster.cy + 0.5));
      return ri >= 0 && rj >= 0 && ri < rw && rj < rh;
    };
    // Walks from face f across the edge the ray passes beyond until the face
    // containing the ray's crossing (a few steps: faces are about a pixel);
    // stops at a back face (a silhouette) or a border. The ray is taken in the
    // frame of f's object (the trembling hand's rest frame, or the world for the
    // static rest); a walk never leaves its object, and t is the same in both.
    auto walk = [&](int f, const Eigen::Vector3d& dir_rest, const Eigen::Vector3d& dir_static, double& t, double& u,
                    double& v) {
      const bool is_static = f >= static_face;
      const Eigen::Vector3d& o = is_static ? static_origin : origin;
      const Eigen::Vector3d& dir = is_static ? dir_static : dir_rest;
      for (int step = 0; step < 8; ++step) {
        if (im.face_normals[f].dot(dir) >= 0) return -1;
        if (!RayPlaneBarycentric(o, dir, im.V[F(f, 0)], im.V[F(f, 1)], im.V[F(f, 2)], t, u, v)) return -1;
        const double w[3] = {1 - u - v, u, v};
        const int k = static_cast<int>(std::min_element(w, w + 3) - w);
        if (w[k] >= -1e-9) return t > 0 ? f : -1;
        f = im.adjacency[3 * f + k];
        if (f < 0) return -1;
      }
      return -1;
    };
    // The nearest exact hit among the faces the raster proposes around (ri, rj),
    // each the start of a walk to the face the ray crosses.
    auto find_hit = [&](const Eigen::Vector3d& dir, const Eigen::Vector3d& dir_static, int ri, int rj, bool edge, int& face,
                        double& t_hit, double& bu, double& bv) {
      const int c0 = raster.id[static_cast<size_t>(rj) * rw + ri];
      double t, u, v;
      if (!edge && c0 >= 0) {
        const int f = walk(c0, dir, dir_static, t, u, v);
        if (f >= 0) {
          face = f, t_hit = t, bu = u, bv = v;
          return true;
        }
      }
      int tested[9];
      int n_tested = 0;
      face = -1;
      t_hit = std::numeric_limits<double>::infinity();
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          const int ii = ri + di, jj = rj + dj;
          if (ii < 0 || jj < 0 || ii >= rw || jj >= rh) continue;
          const int start = raster.id[static_cast<size_t>(jj) * rw + ii];
          if (start < 0 || std::find(tested, tested + n_tested, start) != tested + n_tested) continue;
          tested[n_tested++] = start;
          const int f = walk(start, dir, dir_static, t, u, v);
          if (f >= 0 && t < t_hit) face = f, t_hit = t, bu = u, bv = v;
        }
      return face >= 0;
    };

    const float pass_weight = 1.0f / passes;
    for (int y = 0; y < H; ++y) {
      float* fg_row = fg.ptr<float>(y);
      float* bg_row = bg.ptr<float>(y);
      float* depth_row = depth.ptr<float>(y);
      float* cov_row = coverage.ptr<float>(y);
      float* rest_row = fg_rest.ptr<float>(y);
      float* rest_cov_row = rest_coverage.ptr<float>(y);
      for (int x = 0; x < W; ++x) {
        const Eigen::Vector2d n_approx = im.Ray(cd, k, x, y, false);
        int ri, rj;
        const int c = raster_index(n_approx, ri, rj) ? cls[static_cast<size_t>(rj) * rw + ri] : 0;
        if (c == 0) {
          bg_row[x] += pass_weight * im.Background(cd, x, y);
          continue;
        }
        const bool edge = c == 2;
        const int m = (edge || o.supersample_interior) ? ss : 1;
        double fg_sum = 0, rest_sum = 0, bg_sum = 0, z_sum = 0;
        int hits = 0, rest_hits = 0;
        for (int sy = 0; sy < m; ++sy)
          for (int sx = 0; sx < m; ++sx) {
            const double px = x + (m == 1 ? 0.0 : (sx + 0.5) / m - 0.5);
            const double py = y + (m == 1 ? 0.0 : (sy + 0.5) / m - 0.5);
            const Eigen::Vector2d n = im.Ray(cd, k, px, py, true);
            int si, sj;
            int face = -1;
            double t_hit = 0, bu = 0, bv = 0;
            const Eigen::Vector3d dir = rest_from_cam * Eigen::Vector3d(n.x(), n.y(), 1.0);
            const Eigen::Vector3d dir_static = static_from_cam * Eigen::Vector3d(n.x(), n.y(), 1.0);
            if (raster_index(n, si, sj) && cls[static_cast<size_t>(sj) * rw + si] != 0 &&
                find_hit(dir, dir_static, si, sj, edge || cls[static_cast<size_t>(sj) * rw + si] == 2, face, t_hit, bu,
                         bv)) {
              if (face < static_face) {
                const Eigen::Vector3d p = origin + t_hit * dir;
                fg_sum += im.SampleRadiance(face, bu, bv, world_from_rest * p);
                z_sum += (R_cam * p + cam_from_rest.translation).z();
              } else {
                const Eigen::Vector3d p = static_origin + t_hit * dir_static;
                rest_sum += im.SampleRadiance(face, bu, bv, p);
                z_sum += (cam_from_static * p).z();
                ++rest_hits;
              }
              ++hits;
            } else {
              bg_sum += im.Background(cd, px, py);
            }
          }
        const double inv = 1.0 / (m * m);
        fg_row[x] += static_cast<float>(pass_weight * fg_sum * inv);
        bg_row[x] += static_cast<float>(pass_weight * bg_sum * inv);
        cov_row[x] += static_cast<float>(pass_weight * hits * inv);
        rest_row[x] += static_cast<float>(pass_weight * rest_sum * inv);
        rest_cov_row[x] += static_cast<float>(pass_weight * rest_hits * inv);
        depth_row[x] += static_cast<float>(pass_weight * z_sum * inv);
      }
    }
  }
  // depth held the coverage-weighted sum: the mean depth of the samples that hit.
  for (int y = 0; y < H; ++y) {
    float* d = depth.ptr<float>(y);
    const float* c = coverage.ptr<float>(y);
    for (int x = 0; x < W; ++x) d[x] = c[x] > 0 ? d[x] / c[x] : 0.0f;
  }

  // Optics: thin-lens circle of confusion c = A f / (z_f - f) |z - z_f| / z
  // (A = f / N, all in mm; c / pitch in px), applied as a layered Gaussian blur
  // with sigma = sqrt(lens^2 + (c/4)^2) (a disc of diameter c has sigma c/4)
  // interpolated per pixel between the two nearest layers.
  const bool colour = settings.pixel_format == capture::PixelFormat::kBgr8 ||
                      (settings.pixel_format != capture::PixelFormat::kMono8 &&
                       settings.pixel_format != capture::PixelFormat::kMono16);
  std::vector<cv::Mat>& channels = sc.channels;
  channels.resize(colour ? 3 : 0);
  cv::add(fg_rest, bg, sc.linear);  // the rest is neutral grey: no skin tint
  for (int ch = 0; ch < static_cast<int>(channels.size()); ++ch)  // B, G, R
    cv::scaleAdd(fg, im.tint(2 - ch), sc.linear, channels[ch]);
  cv::add(fg, sc.linear, sc.linear);
  cv::Mat& sigma = sc.sigma;
  sigma.create(H, W, CV_32FC1);
  const double focal_mm = k.fx * o.pixel_pitch_um * 1e-3;
  const double zf = cd.focus_mm;
  const double coc_scale = (focal_mm / o.f_number) * k.fx / std::max(zf - focal_mm, 1.0);  // px per unit |z - zf| / z
  float sigma_max = static_cast<float>(o.lens_blur_px);
  for (int y = 0; y < H; ++y) {
    const float* d = depth.ptr<float>(y);
    const float* cov = coverage.ptr<float>(y);
    float* s = sigma.ptr<float>(y);
    for (int x = 0; x < W; ++x) {
      const double z = cov[x] >= 0.5f ? d[x] : o.background_distance_mm;
      const double c = o.depth_of_field ? coc_scale * std::abs(z - zf) / z : 0.0;
      s[x] = static_cast<float>(std::sqrt(o.lens_blur_px * o.lens_blur_px + 0.0625 * c * c));
      sigma_max = std::max(sigma_max, s[x]);
    }
  }
  constexpr float kLayerStep = 0.25f;  // px of sigma between layers
  std::vector<float> levels;
  for (float l = static_cast<float>(o.lens_blur_px); l < sigma_max + kLayerStep; l += kLayerStep) levels.push_back(l);
  if (levels.size() == 1) levels.push_back(levels[0] + kLayerStep);
  // Blurs src into out (both CV_32FC1): per pixel between the two layers around its sigma.
  auto blur_layers = [&](const cv::Mat& src, cv::Mat& out) {
    std::vector<cv::Mat>& layers = sc.layers;
    layers.resize(levels.size());
    for (size_t l = 0; l < levels.size(); ++l) {
      if (levels[l] <= 0.05f) src.copyTo(layers[l]);
      else cv::GaussianBlur(src, layers[l], cv::Size(0, 0), levels[l], levels[l], cv::BORDER_REFLECT);
    }
    out.create(H, W, CV_32FC1);
    const int top = static_cast<int>(levels.size()) - 1;
    for (int y = 0; y < H; ++y) {
      const float* s = sigma.ptr<float>(y);
      float* r = out.ptr<float>(y);
      for (int x = 0; x < W; ++x) {
        const float f = std::clamp((s[x] - levels[0]) / kLayerStep, 0.0f, static_cast<float>(top));
        const int l = std::min(static_cast<int>(f), top - 1);
        const float a = f - l;
        r[x] = (1 - a) * layers[l].ptr<float>(y)[x] + a * layers[l + 1].ptr<float>(y)[x];
      }
    }
  };

  // Sensor: a linear response in DN (8-bit scale) to exposure and gain.
  const double gain = std::pow(10.0, settings.gain_db / 20.0);
  const double scale = o.white_dn * (settings.exposure_us / 10000.0) * gain;
  const double dn_per_electron_0db = 255.0 / o.full_well_electrons;
  const std::uint64_t noise_key = SplitMix(o.noise_seed ^ HashString(cam.id) ^ SplitMix(sequence + 0x51ull));
  auto sense = [&](float radiance_dn, std::uint64_t counter) {
    double dn = radiance_dn;
    if (o.noise) {
      const double electrons = std::max(0.0, dn / gain / dn_per_electron_0db);
      const double sd_e = std::sqrt(electrons + o.read_noise_electrons * o.read_noise_electrons);
      dn += CounterNormal(noise_key + counter * 0x9E3779B97F4A7C15ull) * sd_e * dn_per_electron_0db * gain;
    }
    return dn;
  };

  blur_layers(sc.linear, sc.blurred);
  if (maps) {
    view.radiance = sc.blurred * scale;
    view.depth = depth.clone();
    view.coverage = coverage.clone();
    view.rest_coverage = rest_coverage.clone();
  }
  const auto format = settings.pixel_format;
  cv::Mat out(H, W, capture::CvTypeOf(format));
  if (!colour) {
    const bool mono16 = format == capture::PixelFormat::kMono16;
    for (int y = 0; y < H; ++y) {
      const float* r = sc.blurred.ptr<float>(y);
      for (int x = 0; x < W; ++x) {
        const double dn = sense(static_cast<float>(r[x] * scale), static_cast<std::uint64_t>(y) * W + x);
        if (mono16) out.ptr<std::uint16_t>(y)[x] = static_cast<std::uint16_t>(std::clamp(std::lround(dn * 257.0), 0L, 65535L));
        else out.ptr<std::uint8_t>(y)[x] = static_cast<std::uint8_t>(std::clamp(std::lround(dn), 0L, 255L));
      }
    }
  } else {
    // White balance gains act on red and blue (relative to green), as the camera applies them.
    const double wb[3] = {settings.white_balance.automatic ? 1.0 : settings.white_balance.blue_gain, 1.0,
                          settings.white_balance.automatic ? 1.0 : settings.white_balance.red_gain};
    std::vector<cv::Mat> blurred(3);
    for (int ch = 0; ch < 3; ++ch) {
      blur_layers(channels[ch], blurred[ch]);
      blurred[ch] *= scale * wb[ch];
    }
    // Bayer sites: which of B (0), G (1), R (2) each (row, column) parity carries.
    int site[2][2] = {{1, 1}, {1, 1}};
    switch (format) {
      case capture::PixelFormat::kBayerRG8: site[0][0] = 2, site[1][1] = 0; break;
      case capture::PixelFormat::kBayerBG8: site[0][0] = 0, site[1][1] = 2; break;
      case capture::PixelFormat::kBayerGB8: site[0][1] = 0, site[1][0] = 2; break;
      case capture::PixelFormat::kBayerGR8: site[0][1] = 2, site[1][0] = 0; break;
      default: break;
    }
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const std::uint64_t counter = (static_cast<std::uint64_t>(y) * W + x) * 3;
        if (format == capture::PixelFormat::kBgr8) {
          cv::Vec3b& px = out.at<cv::Vec3b>(y, x);
          for (int ch = 0; ch < 3; ++ch)
            px[ch] = static_cast<std::uint8_t>(std::clamp(std::lround(sense(blurred[ch].ptr<float>(y)[x], counter + ch)), 0L, 255L));
        } else {
          const int ch = site[y & 1][x & 1];
          out.ptr<std::uint8_t>(y)[x] =
              static_cast<std::uint8_t>(std::clamp(std::lround(sense(blurred[ch].ptr<float>(y)[x], counter)), 0L, 255L));
        }
      }
  }
  view.image = out;
  return view;
}

}  // namespace hs::sim
