#pragma once
// The export stage of a scan session: files for the splint designer and the clinic,
// pictures, and the report (HTML, and PDF printed by headless Chromium when installed).
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "model/hand_template.h"

namespace hs::station {

// Reads the stages' outputs under `session_folder`, writes into `out`:
//   scan.{ply,stl}, fitted_standard.{ply,obj,stl}, fitted_restored.{ply,obj,stl},
//   deviation.ply (fitted_restored with vertex colours: blue inside the scan, red outside,
//   saturated at +-1 mm), scan.png, fitted_standard.png, deviation_dorsal.png,
//   deviation_palmar.png, report.html, report.pdf (when `pdf` and Chromium is found).
// Returns what was written, and why the PDF is missing when it is.
nlohmann::json ExportSession(const std::filesystem::path& session_folder, const model::HandTemplate& hand_template,
                             const std::filesystem::path& out, bool pdf);

// The first of chromium, chromium-browser, google-chrome on PATH.
std::optional<std::filesystem::path> FindChromium();

// Prints `html` to `pdf` with headless Chromium; false with the reason when it fails.
bool PrintToPdf(const std::filesystem::path& chromium, const std::filesystem::path& html, const std::filesystem::path& pdf,
                std::string* why);

}  // namespace hs::station
