#include "station/session_report.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <utility>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <vector>

#include "core/child_process.h"
#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "model/skeleton.h"
#include "sim/render_preview.h"
#include "station/scan_session.h"

namespace hs::station {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr double kDeviationScaleMm = 1.0;  // colour saturates here

// The hand frame's orientation on a template-topology mesh from its key points: the
// rotation taking `V` to the template's orientation (y distal, z out of the back).
Eigen::Matrix3d TemplateFromMesh(const model::HandTemplate& t, const Vertices& V) {
  auto frame = [&](const Vertices& X) {
    const model::KeyPoints k = model::EstimateKeyPoints(t, X);
    const Eigen::Vector3d y = (k.row(model::kMiddleMcp) - k.row(model::kWrist)).normalized();
    const Eigen::Vector3d across = k.row(model::kIndexMcp) - k.row(model::kLittleMcp);
    const Eigen::Vector3d z = across.cross(y).normalized();
    Eigen::Matrix3d R;
    R << z.cross(y), y, z;  // columns x, y, z
    return R;
  };
  return frame(t.mesh.V) * frame(V).transpose();
}

TriangleMesh Rotated(TriangleMesh m, const Eigen::Matrix3d& R) {
  m.V = (m.V * R.transpose()).eval();
  m.normals.resize(0, 3);
  return m;
}

std::vector<cv::Vec3b> DeviationColorsBgr(const Eigen::VectorXd& d) {
  std::vector<cv::Vec3b> c(d.size());
  for (int i = 0; i < d.size(); ++i) {
    const double t = std::clamp(d(i) / kDeviationScaleMm, -1.0, 1.0);
    const auto fade = static_cast<uchar>(255 * (1 - std::abs(t)));
    c[i] = t >= 0 ? cv::Vec3b(fade, fade, 255) : cv::Vec3b(255, fade, fade);
  }
  return c;
}

Eigen::VectorXd ReadDeviation(const fs::path& csv, int expected) {
  std::ifstream in(csv);
  if (!in) throw InputError(Concat(csv.string(), ": cannot read"));
  std::string line;
  std::getline(in, line);  // header
  Eigen::VectorXd d(expected);
  int n = 0;
  while (std::getline(in, line) && n < expected) {
    const auto comma = line.find(',');
    if (comma == std::string::npos) throw InputError(Concat(csv.string(), ": malformed line '", line, "'"));
    d(n++) = std::stod(line.substr(comma + 1));
  }
  if (n != expected) throw InputError(Concat(csv.string(), ": ", n, " values for ", expected, " vertices"));
  return d;
}

void WritePng(const fs::path& path, const cv::Mat& image) {
  std::vector<uchar> png;
  if (!cv::imencode(".png", image, png)) throw InputError(Concat("cannot encode ", path.string()));
  WriteFileAtomically(path, [&](std::ostream& o) { o.write(reinterpret_cast<const char*>(png.data()), png.size()); });
}

std::string Esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '&': o += "&amp;"; break;
      case '"': o += "&quot;"; break;
      default: o += c;
    }
  }
  return o;
}

std::string Num(double v, int digits = 2) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(digits) << v;
  return s.str();
}

json ReadIf(const fs::path& p) { return fs::is_regular_file(p) ? ReadJson(p) : json(); }

std::string Row(const std::string& a, const std::string& b) { return "<tr><th>" + Esc(a) + "</th><td>" + b + "</td></tr>\n"; }

std::string ReportHtml(const fs::path& session, const json& written) {
  const json s = ReadJson(session / "session.json");
  const json quality = ReadIf(session / "quality" / "report.json");
  const json recon = ReadIf(session / "reconstruct" / "report.json");
  const json reg = ReadIf(session / "register" / "report.json");
  const json fit = ReadIf(session / "fit" / "report.json");
  const json restore = ReadIf(session / "restore" / "report.json");
  const json measures = ReadIf(session / "measure" / "measurements.json");
  const json eval = ReadIf(session / "evaluate" / "evaluation.json");
  const json& config = s["config"];
  const bool imported = !config.value("scan_mesh", "").empty();
  std::ostringstream h;
  h << "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>Hand scan report: "
    << Esc(config.value("patient", "")) << "</title>\n<style>"
    << "body{font-family:system-ui,sans-serif;margin:2em;color:#222;max-width:60em}"
    << "h1{font-size:1.5em;margin-bottom:.2em}h2{font-size:1.15em;border-bottom:1px solid #ccc;margin-top:1.6em}"
    << "table{border-collapse:collapse;margin:.5em 0}th,td{text-align:left;padding:.2em .8em;border-bottom:1px solid #eee}"
    << "th{font-weight:600;color:#444}.pics{display:flex;flex-wrap:wrap;gap:1em}figure{margin:0}"
    << "figure img{width:14em;border:1px solid #ddd}figcaption{font-size:.85em;color:#555}"
    << ".accept{color:#16702e;font-weight:600}.retake{color:#a31515;font-weight:600}.warn{color:#8a5a00}"
    << "@media print{body{margin:1cm}}</style></head><body>\n";
  h << "<h1>Hand scan report</h1>\n<table>\n"
    << Row("Patient (pseudonym)", Esc(config.value("patient", "")))
    << Row("Session", Esc(session.filename().string()) + ", started " + Esc(s.value("created_utc", "")))
    << (imported ? Row("Source", "an existing scan mesh (imported, not captured on this rig)")
                 : Row("Rig", Esc(config.value("rig", "")) + (config.value("calibration", "").empty()
                                                                  ? " (nominal cameras)"
                                                                  : ", calibration " + Esc(config["calibration"]))))
    << Row("Model", Esc(config.value("model", "")) + ", " + std::to_string(config.value("components", 0)) + " components")
    << "</table>\n";

  h << "<h2>Capture quality</h2>\n";
  if (imported) h << "<p>No capture: the scan mesh was imported, so there were no images to check.</p>\n";
  if (!quality.is_null()) {
    const std::string verdict = quality.value("verdict", "");
    h << "<p>Verdict: <span class=\"" << Esc(verdict) << "\">" << Esc(verdict) << "</span></p>\n";
    if (quality.contains("reasons") && !quality["reasons"].empty()) {
      h << "<ul>";
      for (const auto& r : quality["reasons"]) h << "<li>" << Esc(r.get<std::string>()) << "</li>";
      h << "</ul>\n";
    }
  }

  h << "<h2>Pictures</h2>\n<div class=\"pics\">\n";
  for (const auto& [file, caption] : std::vector<std::pair<std::string, std::string>>{
           {"scan.png", "Scan (dorsal)"},
           {"fitted_standard.png", "Fitted model, standard posture"},
           {"deviation_dorsal.png", "Fit vs scan, dorsal (blue inside, red outside, +-1 mm)"},
           {"deviation_palmar.png", "Fit vs scan, palmar"}})
    h << "<figure><img src=\"" << file << "\" alt=\"" << Esc(caption) << "\"><figcaption>" << Esc(caption)
      << "</figcaption></figure>\n";
  h << "</div>\n";

  h << "<h2>Measurements</h2>\n";
  if (!measures.is_null()) {
    h << "<table>\n"
      << Row("Hand length", Num(measures["hand_length_mm"]) + " mm")
      << Row("Hand breadth (metacarpal)", Num(measures["hand_breadth_mm"]) + " mm")
      << Row("Wrist circumference", Num(measures["wrist_circumference_mm"]) + " mm") << "</table>\n<table>\n"
      << "<tr><th>Digit</th><th>Length</th><th>Circumference (proximal phalanx)</th></tr>\n";
    for (const char* d : {"thumb", "index", "middle", "ring", "little"})
      h << "<tr><td>" << d << "</td><td>" << Num(measures["digits"][d]["length_mm"]) << " mm</td><td>"
        << Num(measures["digits"][d]["circumference_mm"]) << " mm</td></tr>\n";
    h << "</table>\n<p style=\"font-size:.85em;color:#555\">Measured on the fitted model in the standard posture; "
      << "definitions in measurements.json.</p>\n";
  }

  h << "<h2>Reconstruction, registration, fit</h2>\n<table>\n";
  if (!recon.is_null() && recon.value("imported", false))
    h << Row("Scan", std::to_string(recon["meshing"].value("vertices", 0)) + " vertices, watertight " +
                         (recon["meshing"].value("watertight", false) ? "yes" : "no") + " (imported, not reconstructed)");
  else if (!recon.is_null())
    h << Row("Scan", std::to_string(recon["meshing"].value("vertices", 0)) + " vertices, watertight " +
                         (recon["meshing"].value("watertight", false) ? "yes" : "no") + ", " +
                         std::to_string(recon.value("cameras_used", 0)) + " cameras used");
  if (!reg.is_null())
    h << Row("Registration", Esc(reg.value("chirality", "")) + " hand, residual " +
                                 Num(reg["residual_matched_mm"].value("mean_mm", 0.0)) + " mm mean over matched vertices");
  if (!fit.is_null()) h << Row("Model fit", "RMSE " + Num(fit["rmse_mm"]) + " mm (standard posture)");
  if (!restore.is_null())
    h << Row("Fit vs scan", "mean " + Num(restore["deviation_mm"]["mean_mm"]) + " mm, 95th percentile " +
                                Num(restore["deviation_mm"]["p95_mm"]) + " mm");
  h << "</table>\n";
  std::vector<std::string> warnings;
  for (const json* j : {&recon, &reg})
    if (!j->is_null() && j->contains("warnings"))
      for (const auto& w : (*j)["warnings"]) warnings.push_back(w.get<std::string>());
  if (!warnings.empty()) {
    h << "<p class=\"warn\">Warnings:</p><ul>";
    for (const auto& w : warnings) h << "<li class=\"warn\">" << Esc(w) << "</li>";
    h << "</ul>\n";
  }

  if (!eval.is_null()) {
    const json& e = eval["summary"];
    h << "<h2>Against the simulator's ground truth</h2>\n<table>\n"
      << Row("Scan surface", Num(e["scan_mean_mm"], 3) + " mm mean, completeness " + Num(100 * e["completeness"].get<double>(), 1) + " %")
      << Row("Registration (per vertex)", Num(e["registration_mean_mm"]) + " mm mean, joints " + Num(e["joints_mean_mm"]) + " mm")
      << Row("Fitted model, scan posture", Num(e["fit_scan_posture_mean_mm"]) + " mm mean")
      << Row("Fitted model, standard posture", Num(e["fit_standard_posture_mean_mm"]) + " mm mean")
      << Row("Worst measurement error", Num(e["worst_measurement_error_mm"]) + " mm") << "</table>\n";
  }

  h << "<h2>Stages</h2>\n<table>\n<tr><th>Stage</th><th>State</th><th>Seconds</th></tr>\n";
  for (int i = 0; i < kNumSessionStages; ++i) {
    const std::string name = StageName(static_cast<SessionStage>(i));
    const json st = s["stages"].value(name, json::object());
    if (st.value("state", "") == "running") continue;  // this export
    h << "<tr><td>" << Esc(name) << "</td><td>" << Esc(st.value("state", "")) << "</td><td>"
      << (st.contains("seconds") ? Num(st["seconds"], 1) : std::string("")) << "</td></tr>\n";
  }
  h << "</table>\n<h2>Files</h2>\n<ul>\n";
  for (const auto& f : written["files"]) h << "<li><a href=\"" << Esc(f.get<std::string>()) << "\">" << Esc(f.get<std::string>()) << "</a></li>\n";
  h << "</ul>\n</body></html>\n";
  return h.str();
}

}  // namespace

std::optional<fs::path> FindChromium() {
  const char* path = std::getenv("PATH");
  if (!path) return std::nullopt;
  for (const char* name : {"chromium", "chromium-browser", "google-chrome"}) {
    std::stringstream dirs(path);
    std::string dir;
    while (std::getline(dirs, dir, ':')) {
      const fs::path candidate = fs::path(dir) / name;
      if (!dir.empty() && access(candidate.c_str(), X_OK) == 0) return candidate;
    }
  }
  return std::nullopt;
}

bool PrintToPdf(const fs::path& chromium, const fs::path& html, const fs::path& pdf, std::string* why) {
  const fs::path log = pdf.string() + ".log";
  // A throwaway profile keeps runs independent (two exports of a station's workers too);
  // --no-sandbox because stations run it as root.
  static std::atomic<int> runs{0};
  const fs::path profile = fs::temp_directory_path() / Concat("hs-chromium-", getpid(), "-", runs++);
  // A child that dies with the station (core/child_process.h), killed with its group after 120 s.
  ChildResult r;
  try {
    r = RunChild({chromium.string(), "--headless", "--no-sandbox", "--disable-gpu", "--no-pdf-header-footer",
                  "--user-data-dir=" + profile.string(), "--print-to-pdf=" + fs::absolute(pdf).string(),
                  "file://" + fs::absolute(html).string()},
                 {.log = log, .timeout_seconds = 120});
  } catch (const InputError& e) {  // it could not start
    if (why) *why = e.what();
    return false;
  }
  fs::remove_all(profile);
  const bool ok = r.exit_code == 0 && fs::is_regular_file(pdf) && fs::file_size(pdf) > 0;
  if (ok) {
    fs::remove(log);
  } else if (why) {
    *why = Concat("chromium ", r.timed_out ? "was killed after 120 s" : Concat("exited with status ", r.exit_code), " (log ",
                  log.string(), ")");
  }
  return ok;
}

json ExportSession(const fs::path& session, const model::HandTemplate& t, const fs::path& out, bool pdf) {
  EnsureDirectory(out);
  json files = json::array();
  auto write = [&](const std::string& name, const TriangleMesh& m) {
    WriteMesh(out / name, m);
    files.push_back(name);
  };
  const TriangleMesh scan = ReadMesh(session / "reconstruct" / "scan.ply");
  const TriangleMesh standard = ReadMesh(session / "fit" / "fitted_standard.ply");
  TriangleMesh restored = ReadMesh(session / "restore" / "fitted_restored.ply");
  for (const char* ext : {".ply", ".stl"}) write(std::string("scan") + ext, scan);
  for (const char* ext : {".ply", ".obj", ".stl"}) {
    write(std::string("fitted_standard") + ext, standard);
    write(std::string("fitted_restored") + ext, restored);
  }
  const Eigen::VectorXd deviation = ReadDeviation(session / "restore" / "deviation.csv", restored.NumVertices());
  const std::vector<cv::Vec3b> bgr = DeviationColorsBgr(deviation);
  TriangleMesh heat = restored;
  heat.colors.resize(heat.NumVertices(), 3);
  for (int i = 0; i < heat.NumVertices(); ++i) heat.colors.row(i) << bgr[i][2], bgr[i][1], bgr[i][0];
  write("deviation.ply", heat);

  // Pictures in the template's orientation (views as `sim render`: dorsal looks along +z).
  const Eigen::Matrix3d R = TemplateFromMesh(t, restored.V);
  sim::PreviewOptions dorsal, palmar;
  dorsal.width = palmar.width = 360;
  dorsal.height = palmar.height = 480;
  palmar.view_direction = Eigen::Vector3d(0, 0, -1);
  auto picture = [&](const std::string& name, const cv::Mat& image) {
    WritePng(out / name, image);
    files.push_back(name);
  };
  picture("scan.png", sim::RenderPreview(Rotated(scan, R), dorsal));
  picture("fitted_standard.png", sim::RenderPreview(Rotated(standard, TemplateFromMesh(t, standard.V)), dorsal));
  picture("deviation_dorsal.png", sim::RenderPreview(Rotated(restored, R), dorsal, bgr));
  picture("deviation_palmar.png", sim::RenderPreview(Rotated(restored, R), palmar, bgr));
  for (const auto& [stage, f] : {std::pair{"fit", "coefficients.json"}, std::pair{"measure", "measurements.json"}}) {
    fs::copy_file(session / stage / f, out / f, fs::copy_options::overwrite_existing);
    files.push_back(f);
  }

  json written = {{"files", files}};
  WriteTextAtomically(out / "report.html", ReportHtml(session, written));
  written["report_html"] = "report.html";
  if (pdf) {
    std::string why = "no chromium, chromium-browser or google-chrome on PATH";
    const std::optional<fs::path> chromium = FindChromium();
    if (chromium && PrintToPdf(*chromium, out / "report.html", out / "report.pdf", &why)) {
      written["report_pdf"] = "report.pdf";
    } else {
      written["report_pdf"] = nullptr;
      written["pdf_missing_because"] = why;
    }
  }
  WriteJson(out / "report.json", written);
  return written;
}

}  // namespace hs::station
