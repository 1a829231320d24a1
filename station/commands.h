#pragma once
// Subcommand groups of the handstation executable. Each Register* adds one
// group (COLMAP-style dispatch: handstation <group> <command> [options]).
// Callbacks throw hs::InputError for bad input; main() turns that into a
// message and exit code 2.
#include <CLI/CLI.hpp>

namespace hs::station {

void RegisterSimCommands(CLI::App& app);
void RegisterCaptureCommands(CLI::App& app);
// Calibration commands, added to the `sim` and `capture` groups (register those first).
void RegisterCalibrationCommands(CLI::App& app);
void RegisterMeshCommands(CLI::App& app);
void RegisterReconstructCommands(CLI::App& app);
// `scan`: one resumable scan session, the whole chain (station/scan_session.h).
void RegisterScanCommands(CLI::App& app);
// `serve` (web UI and API) and `account add`.
void RegisterServeCommands(CLI::App& app);
// The `model` group: skeleton, posture correction, shape models (added to `model_group`).
void RegisterModelPostureCommands(CLI::App& model_group);
void RegisterModelSsmCommands(CLI::App& model_group);
void RegisterModelChainCommands(CLI::App& model_group);
// `model register`: dense registration of the template to a scan (register/).
void RegisterModelRegisterCommands(CLI::App& model_group);

}  // namespace hs::station
