#pragma once
// The files a stage leaves in its folder, written the same way by the single-stage
// commands (`reconstruct scan`, `model register`) and by scan sessions.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "reconstruct/reconstruction.h"
#include "register/registration.h"

namespace hs::station {

// scan.ply, dense_points.ply, report.json (the reconstruction report merged with `extra`).
// Returns the report written.
nlohmann::json WriteReconstructionOutputs(const std::filesystem::path& out, const reconstruct::ReconstructionResult& result,
                                          const nlohmann::json& extra);

// registered.ply, residuals.csv, joints.json, report.json (the registration report merged
// with `extra`). Returns the report written.
nlohmann::json WriteRegistrationOutputs(const std::filesystem::path& out, const reg::RegistrationResult& result,
                                        const nlohmann::json& extra);

}  // namespace hs::station
