// handstation: one executable, one subcommand group per stage.
#include <CLI/CLI.hpp>
#include <iostream>

#include "core/error.h"
#include "station/commands.h"

int main(int argc, char** argv) {
  CLI::App app{"HandStation: multi-camera hand scanning, posture-invariant statistical shape model"};
  app.set_config("--config", "", "read options from a TOML/INI file (see config/defaults/)");
  app.require_subcommand(1);
  app.set_version_flag("--version", "handstation 0.1.0");
  hs::station::RegisterSimCommands(app);
  hs::station::RegisterCaptureCommands(app);
  hs::station::RegisterCalibrationCommands(app);
  hs::station::RegisterMeshCommands(app);
  hs::station::RegisterReconstructCommands(app);
  hs::station::RegisterScanCommands(app);
  hs::station::RegisterServeCommands(app);
  CLI::App* model = app.add_subcommand("model", "posture correction and statistical shape models on template-topology meshes");
  model->require_subcommand(1);
  hs::station::RegisterModelPostureCommands(*model);
  hs::station::RegisterModelSsmCommands(*model);
  hs::station::RegisterModelChainCommands(*model);
  hs::station::RegisterModelRegisterCommands(*model);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // CLI11 prints the message; its own codes (100 and up: a missing, malformed or
    // conflicting option) are bad input like any other (2); a command's chosen code stays.
    const int code = app.exit(e);
    return code >= static_cast<int>(CLI::ExitCodes::IncorrectConstruction) ? 2 : code;
  } catch (const hs::InputError& e) {
    std::cerr << "handstation: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "handstation: internal error: " << e.what() << "\n";
    return 3;
  }
  return 0;
}
