#pragma once
// The curator's model rebuild (the web station's rebuild job): the training scans'
// registered meshes (template topology, each in its scan's posture) are corrected to
// the template posture with the station's base model's template and skinning weights,
// aligned by Algorithm 1, and a PCA model is built, evaluated and written with its
// provenance (the opaque scan ids, never a patient identifier).
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "station/model_bundle.h"

namespace hs::station {

struct RebuildScan {
  std::string opaque_id;            // the catalogue's id of the scan
  std::filesystem::path registered; // template-topology mesh (register/registered.ply of its session)
  bool left = false;                // mirrored before correction (the model is of right hands)
};

// Writes into `out`: model.hsm (PCA, with the base's template and weights sections),
// evaluation.json, curves.csv, compactness.png, generalization.png, specificity.png
// (model/ssm_evaluation.h). Returns the model's parameters and figures. InputError naming
// the scan for a mesh that is missing or not in the template's topology, and for fewer
// than 2 scans.
nlohmann::json RebuildModel(const ModelBundle& base, const std::vector<RebuildScan>& scans, const std::filesystem::path& out,
                            const std::function<void(double, const std::string&)>& progress = {});

// The chirality a scan session's registration found (<session>/register/report.json), for
// a registered mesh at <session>/register/registered.ply; right when there is no report.
bool RegisteredLeft(const std::filesystem::path& registered_mesh);

}  // namespace hs::station
