#include "station/model_rebuild.h"

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "model/mean_shape.h"
#include "model/model_file.h"
#include "model/posture_correction.h"
#include "model/ssm.h"
#include "model/ssm_evaluation.h"

namespace hs::station {
namespace fs = std::filesystem;
using nlohmann::json;

bool RegisteredLeft(const fs::path& registered_mesh) {
  const fs::path report = registered_mesh.parent_path() / "report.json";
  return fs::is_regular_file(report) && ReadJson(report).value("chirality", "right") == "left";
}

json RebuildModel(const ModelBundle& base, const std::vector<RebuildScan>& scans, const fs::path& out,
                  const std::function<void(double, const std::string&)>& progress) {
  auto report = [&](double f, const std::string& m) {
    if (progress) progress(f, m);
  };
  if (scans.size() < 2) throw InputError(Concat("model rebuild: ", scans.size(), " training scan(s); at least 2 are needed"));
  const model::HandTemplate& t = base.hand_template;
  const model::PostureCorrector corrector(t, base.weights);
  std::vector<Vertices> corrected;
  std::vector<std::string> ids;
  for (size_t i = 0; i < scans.size(); ++i) {
    const RebuildScan& s = scans[i];
    if (!fs::is_regular_file(s.registered))
      throw InputError(Concat("scan ", s.opaque_id, ": no registered mesh at ", s.registered.string()));
    TriangleMesh m = ReadMesh(s.registered);
    if (m.NumVertices() != t.mesh.NumVertices())
      throw InputError(Concat("scan ", s.opaque_id, ": ", s.registered.string(), " has ", m.NumVertices(),
                              " vertices, the template ", t.mesh.NumVertices(), ": not in template topology"));
    if (s.left) m.V.col(0) *= -1;
    corrected.push_back(corrector.Correct(m.V).V);
    ids.push_back(s.opaque_id);
    report(0.6 * (i + 1) / scans.size(), Concat("posture corrected ", i + 1, "/", scans.size()));
  }
  const model::MeanShapeResult mean = model::ComputeMeanShape(corrected, t.mesh.V);
  Eigen::MatrixXd X(3 * t.mesh.NumVertices(), static_cast<Eigen::Index>(corrected.size()));
  for (size_t i = 0; i < corrected.size(); ++i) X.col(static_cast<Eigen::Index>(i)) = FlattenVertices(mean.aligned[i]);
  report(0.7, "building the PCA model");

  model::SsmOptions options;  // PCA
  model::ModelFile file;
  file.model = model::FitShapeModel(X, options);
  file.faces = t.mesh.F;
  file.template_id = t.id;
  file.provenance = model::MakeProvenance(ids, {{"ssm", model::SsmOptionsToJson(options)},
                                                {"posture_correction", "LBS + BBW to the template posture"},
                                                {"mean_shape", {{"iterations", mean.iterations}, {"converged", mean.converged}}},
                                                {"base_template", t.id}});
  for (const char* name : {"template_json", "template_ply", "skinning_weights"})
    if (const model::ModelSection* s = base.file.FindSection(name)) file.sections.push_back(*s);
  EnsureDirectory(out);
  model::WriteModelFile(out / "model.hsm", file);

  report(0.8, "evaluating: compactness, generalization, specificity");
  model::EvaluationOptions eo;
  eo.num_specificity_samples = 1000;
  const model::EvaluationReport evaluation =
      model::EvaluateModels(model::ComputeTrainingSpan(X), {model::MethodSpec{"pca", options}}, eo);
  model::WriteEvaluation(out, evaluation);
  const model::MethodEvaluation& e = evaluation.methods.at(0);
  auto vec = [](const Eigen::VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); };
  return {{"method", "pca"},
          {"num_scans", scans.size()},
          {"num_components", file.model.NumComponents()},
          {"components_for_90_percent", e.components_for_90},
          {"compactness", vec(e.compactness)},
          {"generalization_mm", vec(e.generalization_mean)},
          {"specificity_mm", vec(e.specificity_mean)},
          {"files", {"model.hsm", "evaluation.json", "curves.csv", "compactness.png", "generalization.png", "specificity.png"}}};
}

}  // namespace hs::station
