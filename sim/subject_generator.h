#pragma once
// Synthetic subjects with exact ground truth, and populations of them.
//
// Per subject: the posed hand in the template topology, the same subject in the
// template's standard posture (template topology), the joints, a scan-like mesh
// with its own topology and artefacts, and every parameter as JSON.
#include <Eigen/Core>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "core/transform.h"
#include "model/hand_template.h"
#include "model/ssm.h"
#include "sim/correspondence.h"
#include "sim/hand_body.h"
#include "sim/scan_artefacts.h"

namespace hs::sim {

struct SubjectOptions {
  PosturePreset preset = PosturePreset::kStandard;
  ScanArtefactOptions artefacts;
  double left_hand_fraction = 0;     // left hands are mirrored right hands
  double max_rotation_degrees = 20;  // random placement of the hand in the rig
  double max_translation = 15;       // mm
  bool write_scan = true;
  PopulationOptions population;
  // Every subject scaled (all lengths and breadths) to this hand length, mm; 0: as sampled.
  double hand_length = 0;
  void Check() const;
};

using JointMatrix = Eigen::Matrix<double, 21, 3>;  // 16 joints then 5 fingertips, mm

struct Subject {
  std::string id;
  std::uint64_t seed = 0;
  bool left = false;
  HandShape shape;
  HandPosture posture;
  Rigid3d world_from_hand;
  TriangleMesh posed;     // template topology, world frame
  TriangleMesh standard;  // template topology, hand frame, template posture
  JointMatrix joints;             // the template's joints on `posed` (model::EstimateKeyPoints: its joint vertex sets)
  JointMatrix anatomical_joints;  // the simulator's kinematic joint centres, world frame
  JointMatrix standard_joints;    // the template's joints on `standard`, hand frame
  TriangleMesh scan;      // own topology, world frame
  ScanArtefactReport artefacts;
  nlohmann::json ToJson() const;  // everything but the meshes
};

class SubjectGenerator {
 public:
  SubjectGenerator(model::HandTemplate hand_template, SubjectOptions options);
  // Deterministic in (seed, index), independent of threads.
  Subject Generate(std::uint64_t seed, int index) const;
  const model::HandTemplate& hand_template() const { return template_; }

 private:
  model::HandTemplate template_;
  SubjectOptions options_;
  HandBody template_body_;
  TemplateCorrespondence correspondence_;
};

// "subject_007": the id of subject `index` (Subject::id, population folder names).
std::string SubjectId(int index);

// A PCA of `count` simulated hands in the template posture (Subject::standard, hand
// frame; subjects Generate(seed, 0 .. count - 1), no scans made): the registration's
// population shape prior in tests and benchmarks (register/shape_prior.h). Keep `seed`
// apart from the seeds of the subjects it is tested on. max_components 0: all (count - 1).
model::ShapeModel PopulationShapeModel(const model::HandTemplate& hand_template, int count, std::uint64_t seed,
                                       int max_components = 0, const PopulationOptions& population = {});

// Joints of a template-topology mesh by the template's vertex sets and weights (#21 x 3).
JointMatrix JointsFromVertexSets(const model::HandTemplate& hand_template, const Vertices& V);

// Writes subject.json, posed.ply, standard.ply and scan.ply into `folder`.
void WriteSubject(const std::filesystem::path& folder, const Subject& subject);

struct PopulationSummary {
  int count = 0;
  double seconds = 0;
  std::filesystem::path folder;
};
// Writes `count` subjects to out/subject_NNN/, the template to out/template/, and out/population.json.
PopulationSummary WritePopulation(const SubjectGenerator& generator, int count, std::uint64_t seed,
                                  const std::filesystem::path& out);

}  // namespace hs::sim
