// `handstation capture ...`: cameras, synchronised rig capture, quality gate.
//   capture list                              cameras of every backend
//   capture rig --rig FILE --out DIR [...]    one synchronised capture set
//   capture check DIR [--json FILE] [--calibration C.json | --rig R.yaml]
//                                             quality gate: accept / retake (with hand coverage
//                                             per camera when the cameras are known)
// Exit codes: 0 ok/accept, 1 retake or incomplete capture set, 2 bad input (main()).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <ctime>
#include <iomanip>
#include <iostream>
#include <memory>

#include "capture/backends.h"
#include "capture/calibration/calibration_file.h"
#include "capture/capture_set.h"
#include "capture/hand_coverage.h"
#include "capture/quality_gate.h"
#include "capture/rig.h"
#include "station/commands.h"
#include "core/error.h"
#include "core/file_util.h"

namespace hs::station {

namespace {

using namespace hs::capture;

std::string DefaultSetName(const std::string& rig_id) {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y%m%dT%H%M%SZ", &tm);
  return rig_id + "-" + buf;
}

void ListCameras(const std::string& only) {
  RegisterAvailableBackends();
  for (const std::string& name : Backends().Names()) {
    if (!only.empty() && name != only) continue;
    const auto cams = Backends().Get(name).Enumerate();
    std::cout << name << ": " << cams.size() << " camera(s)\n";
    for (const auto& c : cams)
      std::cout << "  " << std::left << std::setw(28) << c.address << " " << c.vendor << " " << c.model
                << (c.serial.empty() ? "" : " serial " + c.serial) << "\n";
  }
  for (const std::string& name : MissingBackends())
    if (only.empty() || name == only) std::cout << name << ": not built into this binary (SDK missing at build time)\n";
}

struct RigArgs {
  std::string rig, out, name;
  int timeout_ms = 1000, attempts = 3, png_compression = 1;
};

void CaptureRig(const RigArgs& a) {
  RegisterAvailableBackends();
  const RigConfig config = LoadRigConfig(a.rig);
  RigCaptureOptions options;
  options.grab_timeout = std::chrono::milliseconds(a.timeout_ms);
  options.max_attempts = a.attempts;
  options.Check();
  CaptureSetWriteOptions write_options;
  write_options.png_compression = a.png_compression;
  write_options.Check();

  Rig rig(config);
  for (const auto& [id, why] : rig.OpenFailures()) std::cerr << "warning: " << why << "\n";
  const RigCaptureResult shot = rig.Capture(options);
  std::cout << "rig " << shot.rig_id << ": " << shot.NumOk() << "/" << shot.cameras.size() << " cameras in "
            << std::fixed << std::setprecision(3) << shot.seconds << " s, exposure skew "
            << shot.sync_skew_ns * 1e-6 << " ms (trigger spread " << shot.trigger_spread_ns * 1e-6 << " ms)\n";
  if (!shot.Complete()) std::cout << shot.FailureSummary();
  const std::string name = a.name.empty() ? DefaultSetName(shot.rig_id) : a.name;
  const CaptureSetWriteResult w = WriteCaptureSet(shot, a.out, name, nullptr, write_options);
  if (!w.complete) {
    std::cerr << "handstation: capture set incomplete: " << w.reason << "\n  " << w.written.size()
              << " image(s) kept in " << w.path << "\n";
    throw CLI::RuntimeError(1);
  }
  std::cout << "capture set " << w.path.string() << " (" << w.written.size() << " images)\n";
}

struct CheckArgs {
  std::string dir, json, calibration, rig;
  QualityGateOptions gate;
};

void CheckSet(const CheckArgs& a) {
  const CaptureSet set = ReadCaptureSet(a.dir);
  QualityGateOptions gate = a.gate;
  if (!a.calibration.empty() || !a.rig.empty()) {
    const std::string source = a.calibration.empty() ? a.rig : a.calibration;
    const std::vector<CalibratedCamera> cameras =
        a.calibration.empty() ? NominalCameras(LoadRigConfig(a.rig)) : ReadCalibration(a.calibration).cameras;
    for (const auto& c : set.cameras)
      if (std::none_of(cameras.begin(), cameras.end(), [&](const CalibratedCamera& k) { return k.id == c.id; }))
        throw InputError(Concat(set.path.string(), ": camera '", c.id, "' has no camera model in ", source));
    gate.hand_coverage = MakeHandCoverage(cameras);
  }
  const QualityReport report = CheckCaptureSet(set, gate);
  if (!a.json.empty()) WriteJson(a.json, report.ToJson());
  std::cout << set.path.string() << ": " << ToString(report.verdict) << " (" << set.cameras.size() << " images, "
            << set.missing.size() << " missing, skew " << report.sync_skew_ms << " ms)\n";
  for (const auto& r : report.reasons) std::cout << "  " << r << "\n";
  if (report.verdict == Verdict::kRetake) throw CLI::RuntimeError(1);
}

}  // namespace

void RegisterCaptureCommands(CLI::App& app) {
  CLI::App* capture = app.add_subcommand("capture", "cameras, synchronised rig capture, capture quality gate");
  capture->require_subcommand(1);

  auto only = std::make_shared<std::string>();
  CLI::App* list = capture->add_subcommand("list", "enumerate the cameras of every backend");
  list->add_option("--backend", *only, "only this backend (sim, aravis, v4l2, libcamera)");
  list->callback([only] { ListCameras(*only); });

  auto rig_args = std::make_shared<RigArgs>();
  CLI::App* rig = capture->add_subcommand("rig", "capture one synchronised set from a rig and write it to disk");
  rig->add_option("--rig", rig_args->rig, "rig file (config/rigs/*.yaml)")->required();
  rig->add_option("--out", rig_args->out, "folder to write the capture set into")->required();
  rig->add_option("--name", rig_args->name, "capture set name (default: <rig id>-<UTC time>)");
  rig->add_option("--timeout-ms", rig_args->timeout_ms, "grab timeout per attempt")->capture_default_str();
  rig->add_option("--attempts", rig_args->attempts, "tries per camera")->capture_default_str();
  rig->add_option("--png-compression", rig_args->png_compression, "zlib level 0..9")->capture_default_str();
  rig->callback([rig_args] { CaptureRig(*rig_args); });

  auto check_args = std::make_shared<CheckArgs>();
  CLI::App* check = capture->add_subcommand("check", "quality gate of a capture set: accept or retake, with reasons");
  check->add_option("dir", check_args->dir, "capture set folder")->required();
  check->add_option("--json", check_args->json, "also write the report as JSON here");
  check->add_option("--min-sharpness", check_args->gate.min_sharpness, "variance of Laplacian")->capture_default_str();
  check->add_option("--max-clipped", check_args->gate.max_clipped_fraction, "fraction per side")->capture_default_str();
  check->add_option("--max-skew-ms", check_args->gate.max_sync_skew_ms, "exposure skew over the rig")->capture_default_str();
  check->add_option("--max-latency-ms", check_args->gate.max_trigger_latency_ms, "trigger-to-exposure: late above")
      ->capture_default_str();
  check->add_option("--max-missing", check_args->gate.max_missing, "cameras allowed missing")->capture_default_str();
  CLI::Option* calibration =
      check->add_option("--calibration", check_args->calibration, "calibration file (capture calibrate): checks hand coverage");
  check->add_option("--rig", check_args->rig, "rig file whose nominal cameras are used for the hand coverage")
      ->excludes(calibration);
  check->add_option("--min-hand-coverage", check_args->gate.min_hand_coverage,
                    "fraction of the expected hand region a camera must see")
      ->capture_default_str();
  check->callback([check_args] { CheckSet(*check_args); });
}

}  // namespace hs::station
