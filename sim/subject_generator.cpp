#include "sim/subject_generator.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "model/skeleton.h"
#include "sim/template_builder.h"

namespace hs::sim {

namespace fs = std::filesystem;
using nlohmann::json;

void SubjectOptions::Check() const {
  artefacts.Check();
  population.Check();
  HS_CHECK(left_hand_fraction >= 0 && left_hand_fraction <= 1, "left_hand_fraction ", left_hand_fraction);
  HS_CHECK(max_rotation_degrees >= 0 && max_rotation_degrees <= 180, "max_rotation_degrees");
  HS_CHECK(max_translation >= 0, "max_translation");
  HS_CHECK(hand_length == 0 || (hand_length >= 100 && hand_length <= 260), "hand_length ", hand_length,
           " (100 to 260 mm, or 0)");
}

JointMatrix JointsFromVertexSets(const model::HandTemplate& t, const Vertices& V) {
  HS_CHECK(V.rows() == t.mesh.NumVertices(), "mesh has ", V.rows(), " vertices, template ", t.mesh.NumVertices());
  return model::EstimateKeyPoints(t, V);
}

SubjectGenerator::SubjectGenerator(model::HandTemplate hand_template, SubjectOptions options)
    : template_(std::move(hand_template)),
      options_(std::move(options)),
      template_body_(TemplateShape(template_), HandPosture{}),
      correspondence_(template_, template_body_) {
  options_.Check();
}

std::string SubjectId(int index) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "subject_%03d", index);
  return buffer;
}

namespace {

// For the presets with contact: the deepest press a posture may have
// (HandBody::ContactPress) per mm of hand length, about what soft tissue gives
// (3.5 mm on a 185 mm hand; the presses scale with the hand).
constexpr double kMaxContactPressPerLength = 3.5 / 185;

// Mirrors x (right hand to left hand) and flips face orientation to stay outward.
void MirrorX(TriangleMesh& mesh) {
  mesh.V.col(0) *= -1;
  mesh.F.col(1).swap(mesh.F.col(2));
}

Rigid3d RandomPlacement(double max_rotation_degrees, double max_translation, std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0, 1);
  std::uniform_real_distribution<double> unit(-1, 1);
  const Eigen::Vector3d axis = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
  const double angle = unit(rng) * max_rotation_degrees * M_PI / 180;
  const Eigen::Vector3d t(unit(rng) * max_translation, unit(rng) * max_translation, unit(rng) * max_translation);
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis)), t);
}

}  // namespace

Subject SubjectGenerator::Generate(std::uint64_t seed, int index) const {
  Subject s;
  s.id = SubjectId(index);
  // SplitMix-style seed per subject: independent streams, stable across runs and threads.
  std::uint64_t z = seed + 0x9E3779B97F4A7C15ull * static_cast<std::uint64_t>(index + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  s.seed = z ^ (z >> 31);
  std::mt19937_64 rng(s.seed);

  s.shape = HandPopulation(options_.population).Sample(rng);
  if (options_.hand_length > 0) s.shape = ScaledShape(s.shape, options_.hand_length / s.shape.hand_length);
  // Presets without contact resample postures where digits touch (or come within
  // 0.5 mm); the others resample only digits pressed implausibly deep.
  const bool contact = AllowsContact(options_.preset);
  for (int attempt = 0;; ++attempt) {
    s.posture = SamplePosture(options_.preset, rng);
    if (options_.preset == PosturePreset::kPinching) s.posture = ClosePinch(s.shape, s.posture);
    const HandBody body(s.shape, s.posture);
    if (contact ? body.ContactPress() < kMaxContactPressPerLength * s.shape.hand_length
                : body.DigitContactDepth() < -0.5)
      break;
    HS_CHECK(attempt < 200, "no ", contact ? "plausible" : "contact-free", " posture found for ", s.id);
  }
  s.world_from_hand = RandomPlacement(options_.max_rotation_degrees, options_.max_translation, rng);
  s.left = std::uniform_real_distribution<double>(0, 1)(rng) < options_.left_hand_fraction;

  const HandBody posed_body(s.shape, s.posture);
  const HandBody standard_body(s.shape, HandPosture{});
  s.posed.F = s.standard.F = template_.mesh.F;
  s.posed.labels = s.standard.labels = template_.mesh.labels;
  s.standard.V = correspondence_.MapTo(standard_body);
  s.posed.V = Transform(s.world_from_hand, correspondence_.MapTo(posed_body));
  s.joints = JointsFromVertexSets(template_, s.posed.V);
  s.standard_joints = JointsFromVertexSets(template_, s.standard.V);
  const auto anatomical = posed_body.AnatomicalJoints();
  for (int j = 0; j < anatomical.rows(); ++j) s.anatomical_joints.row(j) = (s.world_from_hand * anatomical.row(j).transpose()).transpose();
  if (options_.write_scan)
    s.scan = MakeScanMesh(s.shape, s.posture, s.world_from_hand, options_.artefacts, rng, &s.artefacts);
  if (s.left) {
    MirrorX(s.posed);
    if (options_.write_scan) MirrorX(s.scan);
    s.joints.col(0) *= -1;
    s.anatomical_joints.col(0) *= -1;
  }
  return s;
}

json Subject::ToJson() const {
  auto joints_json = [](const JointMatrix& J) {
    json j = json::object();
    for (int i = 0; i < model::kNumJoints; ++i) j[std::string(model::kJointNames[i])] = {J(i, 0), J(i, 1), J(i, 2)};
    for (int d = 0; d < model::kNumFingertips; ++d)
      j[std::string(model::kFingertipNames[d])] = {J(16 + d, 0), J(16 + d, 1), J(16 + d, 2)};
    return j;
  };
  json j;
  j["id"] = id;
  j["seed"] = seed;
  j["side"] = left ? "left" : "right";
  j["units"] = "mm";
  j["shape"] = shape.ToJson();
  j["posture"] = posture.ToJson();
  const Eigen::Matrix4d M = world_from_hand.ToMatrix();
  j["world_from_hand"] = {{M(0, 0), M(0, 1), M(0, 2), M(0, 3)},
                          {M(1, 0), M(1, 1), M(1, 2), M(1, 3)},
                          {M(2, 0), M(2, 1), M(2, 2), M(2, 3)},
                          {0, 0, 0, 1}};
  j["joints"] = joints_json(joints);
  j["anatomical_joints"] = joints_json(anatomical_joints);
  j["standard_joints"] = joints_json(standard_joints);
  j["artefacts"] = artefacts.ToJson();
  j["files"] = {{"posed", "posed.ply"}, {"standard", "standard.ply"}, {"scan", "scan.ply"}};
  j["notes"] = {{"posed", "template topology, world frame; part labels are the template's"},
                {"standard", "template topology, template posture, hand frame (wrist at origin, x radial, y distal, z palmar)"},
                {"scan", "own topology with scanner artefacts, world frame"}};
  return j;
}

void WriteSubject(const fs::path& folder, const Subject& s) {
  EnsureDirectory(folder);
  auto geometry = [](const TriangleMesh& m) {
    TriangleMesh g;
    g.V = m.V;
    g.F = m.F;
    return g;
  };
  WriteMesh(folder / "posed.ply", geometry(s.posed));
  WriteMesh(folder / "standard.ply", geometry(s.standard));
  if (s.scan.NumVertices() > 0) WriteMesh(folder / "scan.ply", s.scan);
  // Written last: a folder with subject.json is complete.
  WriteJson(folder / "subject.json", s.ToJson());
}

model::ShapeModel PopulationShapeModel(const model::HandTemplate& hand_template, int count, std::uint64_t seed,
                                       int max_components, const PopulationOptions& population) {
  if (count < 2) throw InputError(Concat("a shape model needs at least 2 hands, got ", count));
  SubjectOptions o;
  o.write_scan = false;
  o.population = population;
  const SubjectGenerator generator(hand_template, o);
  Eigen::MatrixXd X(3 * hand_template.mesh.NumVertices(), count);
#pragma omp parallel for schedule(dynamic, 1)
  for (int i = 0; i < count; ++i) X.col(i) = FlattenVertices(generator.Generate(seed, i).standard.V);
  model::SsmOptions so;
  so.max_components = max_components;
  return model::FitShapeModel(X, so);
}

PopulationSummary WritePopulation(const SubjectGenerator& generator, int count, std::uint64_t seed,
                                  const fs::path& out) {
  if (count < 1) throw InputError(Concat("population size must be at least 1, got ", count));
  const auto start = std::chrono::steady_clock::now();
  EnsureDirectory(out);
  model::WriteHandTemplate(out / "template", generator.hand_template());
  std::vector<std::string> ids(count);
  std::string first_error;
  std::atomic<bool> failed{false};
#pragma omp parallel for schedule(dynamic, 1)
  for (int i = 0; i < count; ++i) {
    if (failed) continue;
    try {
      const Subject s = generator.Generate(seed, i);
      WriteSubject(out / s.id, s);
      ids[i] = s.id;
    } catch (const std::exception& e) {
#pragma omp critical
      if (!failed.exchange(true)) first_error = e.what();
    }
  }
  if (failed) throw InputError(Concat("writing the population to ", out, " failed: ", first_error));
  json j;
  j["count"] = count;
  j["seed"] = seed;
  j["template_id"] = generator.hand_template().id;
  j["subjects"] = ids;
  j["units"] = "mm";
  WriteJson(out / "population.json", j);
  PopulationSummary summary;
  summary.count = count;
  summary.folder = out;
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace hs::sim
