#include "station/sim_evaluation.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "core/surface_distance.h"
#include "core/transform.h"
#include "model/hand_measurements.h"
#include "model/skeleton.h"
#include "sim/hand_posture.h"

namespace hs::station {

SimulatedSubjectTruth RegenerateSubject(const sim::RigTruth& truth, const model::HandTemplate& hand_template) {
  sim::SubjectOptions options;
  options.preset = sim::ParsePosturePreset(truth.preset.empty() ? "standard" : truth.preset);
  options.write_scan = false;
  options.left_hand_fraction = truth.left ? 1.0 : 0.0;
  const sim::Subject s = sim::SubjectGenerator(hand_template, options).Generate(truth.generator_seed, truth.subject_index);
  // The rig scene is the subject's world-frame hand (mirrored for a left hand) shifted so
  // that the hand is centred: rig = world - centre, where truth.world_from_hand carries
  // the shift (mirrored in x for a left hand, see sim::MakeRigScene).
  Eigen::Vector3d centre = s.world_from_hand.translation - truth.world_from_hand.translation;
  if (s.left) centre.x() = -centre.x();
  SimulatedSubjectTruth t;
  t.left = s.left;
  t.posed = s.posed;
  t.posed.V.rowwise() -= centre.transpose();
  t.standard = s.standard;
  t.joints = s.joints;
  t.joints.rowwise() -= centre.transpose();
  t.consistency_mm = Summarize(SurfaceQuery(truth.hand).Distances(t.posed.V)).mean;
  if (t.consistency_mm > 1.0)
    throw InputError(Concat("simulator truth: subject ", truth.subject_id, " regenerated on template ", hand_template.id,
                            " lies ", t.consistency_mm, " mm from the rendered hand: another template or generator"));
  return t;
}

nlohmann::json EvaluateSessionAgainstTruth(const std::filesystem::path& session, const model::HandTemplate& t) {
  using nlohmann::json;
  const sim::RigTruth truth = sim::ReadRigTruth(session / "capture" / "set.truth");
  const SimulatedSubjectTruth subject = RegenerateSubject(truth, t);
  const reconstruct::ScanAccuracy scan = EvaluateScanAgainstTruth(ReadMesh(session / "reconstruct" / "scan.ply"), truth);

  const Vertices registered = ReadMesh(session / "register" / "registered.ply").V;
  const DistanceStats correspondence = Summarize(VertexErrors(registered, subject.posed.V));
  const model::KeyPoints joints = model::EstimateKeyPoints(t, registered);
  const double joint_error = (joints - subject.joints).rowwise().norm().mean();

  const DistanceStats restored = Summarize(VertexErrors(ReadMesh(session / "restore" / "fitted_restored.ply").V, subject.posed.V));
  // The standard posture: both in the template posture, compared after the best rigid fit
  // (the fitted model's frame is the corrected registration's, not the simulator's hand frame).
  const Vertices fitted_standard = ReadMesh(session / "fit" / "fitted_standard.ply").V;
  const Vertices aligned = Transform(FitRigid(fitted_standard, subject.standard.V), fitted_standard);
  const DistanceStats standard = Summarize(VertexErrors(aligned, subject.standard.V));

  const json measured = ReadJson(session / "measure" / "measurements.json");
  const json true_measures = model::MeasureHand(t, subject.standard.V).ToJson();
  json measures = json::object();
  double worst_measure = 0;
  auto compare = [&](const std::string& key, double fitted, double actual) {
    measures[key] = {{"fitted_mm", fitted}, {"true_mm", actual}, {"error_mm", fitted - actual}};
    worst_measure = std::max(worst_measure, std::abs(fitted - actual));
  };
  for (const char* key : {"hand_length_mm", "hand_breadth_mm", "wrist_circumference_mm"})
    compare(key, measured.at(key).get<double>(), true_measures.at(key).get<double>());
  for (const auto& [digit, m] : true_measures.at("digits").items())
    for (const char* key : {"length_mm", "circumference_mm"})
      compare(digit + "_" + key, measured.at("digits").at(digit).at(key).get<double>(), m.at(key).get<double>());

  const std::string line = Concat("vs truth: scan ", scan.scan_to_reference.mean, " mm, registration ", correspondence.mean,
                                  " mm (joints ", joint_error, " mm), fit in scan posture ", restored.mean,
                                  " mm, standard posture ", standard.mean, " mm, worst measurement ", worst_measure, " mm");
  return {{"truth", (session / "capture" / "set.truth").string()},
          {"subject", truth.subject_id},
          {"truth_consistency_mm", subject.consistency_mm},
          {"scan", scan.ToJson()},
          {"registration", {{"correspondence_mm", ToJson(correspondence)}, {"joints_mean_mm", joint_error},
                            {"note", "registered vertex i against the true position of template vertex i"}}},
          {"fit_scan_posture_mm", ToJson(restored)},
          {"fit_standard_posture_mm", ToJson(standard)},
          {"measurements", measures},
          {"summary", {{"scan_mean_mm", scan.scan_to_reference.mean},
                       {"completeness", scan.completeness},
                       {"registration_mean_mm", correspondence.mean},
                       {"joints_mean_mm", joint_error},
                       {"fit_scan_posture_mean_mm", restored.mean},
                       {"fit_standard_posture_mean_mm", standard.mean},
                       {"worst_measurement_error_mm", worst_measure},
                       {"line", line}}}};
}

reconstruct::ScanAccuracy EvaluateScanAgainstTruth(const TriangleMesh& scan, const sim::RigTruth& truth) {
  // The forearm side of the true wrist plane (hand frame y = 0, distal +y) is not the hand.
  const Eigen::Vector3d distal = truth.world_from_hand.rotation * Eigen::Vector3d::UnitY();
  reconstruct::ScanAccuracyOptions options;
  options.exclude = reconstruct::CutPlane{-distal, -distal.dot(truth.world_from_hand.translation)};
  return reconstruct::EvaluateScan(scan, truth.hand, options);
}

}  // namespace hs::station
