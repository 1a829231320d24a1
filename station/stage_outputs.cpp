#include "station/stage_outputs.h"

#include <sstream>
#include <string>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "model/hand_topology.h"

namespace hs::station {
namespace fs = std::filesystem;
using nlohmann::json;

json WriteReconstructionOutputs(const fs::path& out, const reconstruct::ReconstructionResult& result, const json& extra) {
  EnsureDirectory(out);
  json report = result.report.ToJson();
  report.update(extra);
  WriteMesh(out / "scan.ply", result.mesh);
  WritePointCloud(out / "dense_points.ply", result.points);
  WriteJson(out / "report.json", report);
  return report;
}

json WriteRegistrationOutputs(const fs::path& out, const reg::RegistrationResult& r, const json& extra) {
  EnsureDirectory(out);
  WriteMesh(out / "registered.ply", r.registered);
  std::ostringstream csv;
  csv << "vertex,residual_mm,confidence\n";
  for (int i = 0; i < r.residual.size(); ++i) csv << i << ',' << r.residual(i) << ',' << r.confidence(i) << '\n';
  WriteTextAtomically(out / "residuals.csv", csv.str());
  json joints = json::object();
  for (int j = 0; j < model::kNumJoints; ++j)
    joints[std::string(model::kJointNames[j])] = {r.joints(j, 0), r.joints(j, 1), r.joints(j, 2)};
  for (int d = 0; d < model::kNumFingertips; ++d) {
    const int row = model::kNumJoints + d;
    joints[std::string(model::kFingertipNames[d])] = {r.joints(row, 0), r.joints(row, 1), r.joints(row, 2)};
  }
  WriteJson(out / "joints.json", {{"frame", "scan"}, {"units", "mm"}, {"chirality", reg::ChiralityName(r.chirality)},
                                  {"definition", "centroids of the template's joint vertex sets"}, {"joints", joints}});
  json report = r.ToJson();
  report.update(extra);
  WriteJson(out / "report.json", report);
  return report;
}

}  // namespace hs::station
