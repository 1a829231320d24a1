// Rig calibration commands (issue 5):
//   sim calibration-images --rig FILE --poses N --out DIR     board capture sets from the simulated rig
//   capture calibrate --rig FILE --sets DIR --board SPEC --out FILE
//   capture check-drift --calibration FILE --sets DIR        exit 1 when a camera moved
#include <CLI/CLI.hpp>
#include <chrono>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <memory>

#include "capture/calibration/board.h"
#include "capture/calibration/calibration_file.h"
#include "capture/calibration/detection.h"
#include "capture/calibration/drift_check.h"
#include "capture/calibration/rig_calibration.h"
#include "capture/capture_set.h"
#include "capture/rig.h"
#include "capture/sim_camera.h"
#include "core/error.h"
#include "core/file_util.h"
#include "sim/board_renderer.h"
#include "station/commands.h"

namespace hs::station {

namespace {

namespace fs = std::filesystem;
using namespace hs::capture;

constexpr const char* kDefaultBoard = "charuco:10x7:15:11:DICT_5X5_100";

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

struct ImagesArgs {
  std::string rig, out, board = kDefaultBoard;
  int poses = 60;
  uint64_t seed = 1;
  bool exact = false;
};

// The truth cameras as a calibration file (same reader as real calibrations).
void WriteCameras(const fs::path& path, const std::string& rig_id, const BoardSpec& board,
                  const std::vector<CalibratedCamera>& cameras) {
  RigCalibrationResult r;
  r.cameras = cameras;
  for (const auto& c : cameras) r.camera_stats.push_back({c.id});
  WriteCalibration(path, MakeRigCalibration(r, rig_id, board));
}

void CalibrationImages(const ImagesArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  const RigConfig config = LoadRigConfig(a.rig);
  const BoardSpec board = ParseBoardSpec(a.board);
  const std::vector<CalibratedCamera> nominal = NominalCameras(config);
  sim::CameraPerturbation perturbation;
  perturbation.seed = a.seed;
  const std::vector<CalibratedCamera> truth = a.exact ? nominal : sim::PerturbCameras(nominal, perturbation);
  sim::BoardPoseOptions pose_options;
  pose_options.num_poses = a.poses;
  pose_options.seed = a.seed;
  const sim::BoardPoseSet poses = sim::GenerateBoardPoses(truth, board, pose_options);

  EnsureDirectory(a.out);
  WriteCameras(fs::path(a.out) / "truth_cameras.json", config.id, board, truth);
  nlohmann::json pose_json = nlohmann::json::array();
  for (size_t p = 0; p < poses.world_from_board.size(); ++p) {
    const auto& t = poses.world_from_board[p];
    std::vector<std::string> seen;
    for (int c : poses.cameras_of_pose[p]) seen.push_back(truth[c].id);
    pose_json.push_back({{"set", Concat("pose", std::setw(3), std::setfill('0'), p)},
                         {"world_from_board",
                          {{"rotation_wxyz", {t.rotation.w(), t.rotation.x(), t.rotation.y(), t.rotation.z()}},
                           {"translation_mm", {t.translation.x(), t.translation.y(), t.translation.z()}}}},
                         {"cameras", seen}});
  }
  WriteJson(fs::path(a.out) / "board_poses.json", {{"board", board.ToString()}, {"poses", pose_json}});

  auto renderer = std::make_shared<const sim::BoardRenderer>(board);
  auto source = std::make_shared<sim::BoardFrameSource>(renderer, truth);
  BackendRegistry registry;
  registry.Register("sim", [source] {
    SimBackendOptions o;
    return std::make_unique<SimBackend>(o, source);
  });
  Rig rig(config, registry);
  for (const auto& [id, why] : rig.OpenFailures()) std::cerr << "warning: " << why << "\n";
  int complete = 0;
  for (size_t p = 0; p < poses.world_from_board.size(); ++p) {
    source->SetPose(poses.world_from_board[p], p);
    const RigCaptureResult shot = rig.Capture();
    if (!shot.Complete()) std::cerr << "pose " << p << ": " << shot.FailureSummary();
    const CaptureSetWriteResult w = WriteCaptureSet(shot, a.out, Concat("pose", std::setw(3), std::setfill('0'), p));
    if (!w.complete) throw InputError(Concat("capture set ", w.path.string(), " incomplete: ", w.reason));
    complete += 1;
  }
  int lo = 1 << 30, hi = 0;
  for (int v : poses.views_per_camera) lo = std::min(lo, v), hi = std::max(hi, v);
  std::cout << complete << " capture sets of " << truth.size() << " cameras (board " << board.ToString() << ") in "
            << std::fixed << std::setprecision(1) << SecondsSince(t0) << " s -> " << a.out << "\n"
            << "views per camera (board face seen, >= 60 % of corners): min " << lo << ", max " << hi << "\n"
            << "truth cameras: " << (fs::path(a.out) / "truth_cameras.json").string()
            << (a.exact ? " (the nominal rig)" : " (nominal rig perturbed)") << "\n";
}

struct CalibrateArgs {
  std::string rig, sets, board = kDefaultBoard, out, report, truth;
  bool no_nominal = false;
  int threads = 2;
};

std::vector<BoardDetection> DetectAll(const std::vector<fs::path>& sets, const BoardSpec& board, int threads,
                                      const std::string& rig_id) {
  BoardDetectionOptions options;
  options.marker_search_scale = 0.5;
  std::vector<BoardDetection> all;
  for (const fs::path& dir : sets) {
    const CaptureSet set = ReadCaptureSet(dir);
    if (!rig_id.empty() && set.rig_id != rig_id)
      std::cerr << "warning: " << dir.string() << " was taken with rig '" << set.rig_id << "', not '" << rig_id << "'\n";
    auto d = DetectBoardInCaptureSet(set, board, options, threads);
    all.insert(all.end(), d.begin(), d.end());
  }
  return all;
}

// Compares calibrated cameras with the simulator's truth (rigidly aligned centres).
void CompareWithTruth(const std::vector<CalibratedCamera>& cams, const RigCalibration& truth) {
  std::vector<const CalibratedCamera*> t;
  for (const auto& c : cams) t.push_back(truth.Find(c.id));
  Vertices est(cams.size(), 3), tru(cams.size(), 3);
  double worst_f = 0, sum_f = 0;
  for (size_t i = 0; i < cams.size(); ++i) {
    if (!t[i]) throw InputError(Concat("truth file has no camera '", cams[i].id, "'"));
    est.row(i) = cams[i].Center().transpose();
    tru.row(i) = t[i]->Center().transpose();
    const double e = std::max(std::abs(cams[i].intrinsics.fx / t[i]->intrinsics.fx - 1),
                              std::abs(cams[i].intrinsics.fy / t[i]->intrinsics.fy - 1));
    worst_f = std::max(worst_f, e);
    sum_f += e;
  }
  const Rigid3d truth_from_est = FitRigid(est, tru);
  double worst_c = 0, sum_c = 0;
  for (size_t i = 0; i < cams.size(); ++i) {
    const double e = (truth_from_est * Eigen::Vector3d(est.row(i).transpose()) - Eigen::Vector3d(tru.row(i).transpose())).norm();
    worst_c = std::max(worst_c, e);
    sum_c += e;
  }
  std::cout << std::setprecision(4) << "vs truth: focal error max " << 100 * worst_f << " % (mean "
            << 100 * sum_f / cams.size() << " %), centre error max " << worst_c << " mm (mean " << sum_c / cams.size()
            << " mm) after a rigid alignment of the centres\n";
}

void Calibrate(const CalibrateArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  const RigConfig config = LoadRigConfig(a.rig);
  const BoardSpec board = ParseBoardSpec(a.board);
  const std::vector<fs::path> sets = FindCaptureSets(a.sets);
  if (sets.empty()) throw InputError(Concat(a.sets, ": no capture sets in this folder"));
  const std::vector<BoardDetection> detections = DetectAll(sets, board, a.threads, config.id);
  const double detect_s = SecondsSince(t0);
  int found = 0;
  for (const auto& d : detections) found += d.Found();
  RigCalibrationOptions options;
  options.init_from_nominal_intrinsics = !a.no_nominal;
  options.num_threads = a.threads;
  const auto t1 = std::chrono::steady_clock::now();
  const RigCalibrationResult r = CalibrateRig(CalibrationCamerasFromRig(config), board, detections, options);
  const double solve_s = SecondsSince(t1);
  const RigCalibration cal = MakeRigCalibration(r, config.id, board);
  WriteCalibration(a.out, cal);
  if (!a.report.empty()) WriteJson(a.report, r.SummaryJson());

  std::cout << std::fixed << std::setprecision(3);
  std::cout << "camera  views  corners  rms_px  mean_px  max_px  fx        fy        cx       cy\n";
  for (size_t i = 0; i < r.cameras.size(); ++i) {
    const auto& s = r.camera_stats[i];
    const auto& k = r.cameras[i].intrinsics;
    std::cout << std::left << std::setw(8) << s.camera_id << std::right << std::setw(5) << s.num_views << std::setw(9)
              << s.num_points << std::setw(8) << s.rms_px << std::setw(9) << s.mean_px << std::setw(8) << s.max_px
              << "  " << std::setw(8) << k.fx << "  " << std::setw(8) << k.fy << "  " << std::setw(7) << k.cx << "  "
              << std::setw(7) << k.cy << "\n";
  }
  for (const auto& u : r.uncalibrated) std::cout << "not calibrated: " << u << "\n";
  std::cout << sets.size() << " capture sets, board found in " << found << "/" << detections.size() << " images; "
            << r.cameras.size() << " cameras, " << r.num_views << " board poses, " << r.num_observations
            << " corners; reprojection rms " << r.rms_px << " px, mean " << r.mean_px << " px (start "
            << r.initial_rms_px << " px); " << r.outlier_views.size() << " outlier views, " << r.num_outlier_corners
            << " outlier corners dropped\n"
            << "time: detection " << std::setprecision(1) << detect_s << " s, calibration " << solve_s
            << " s (bundle adjustment " << r.solve_seconds << " s, " << r.iterations << " iterations)\n";
  if (r.aligned_to_nominal)
    std::cout << "frame: nominal rig frame (rigid fit of the centres, rms " << std::setprecision(3)
              << r.alignment_rms_mm << " mm)\n";
  if (!a.truth.empty()) CompareWithTruth(r.cameras, ReadCalibration(a.truth));
  std::cout << "calibration " << cal.id << " -> " << a.out << "\n";
}

struct DriftArgs {
  std::string calibration, sets, json;
  int threads = 2;
  DriftCheckOptions options;
};

void CheckDrift(const DriftArgs& a) {
  const RigCalibration cal = ReadCalibration(a.calibration);
  std::vector<fs::path> sets = FindCaptureSets(a.sets);
  if (sets.empty() && fs::exists(fs::path(a.sets) / "metadata.json")) sets = {a.sets};
  if (sets.empty()) throw InputError(Concat(a.sets, ": no capture sets"));
  const auto detections = DetectAll(sets, cal.board, a.threads, cal.rig_id);
  const DriftReport r = CheckDriftWithBoard(cal.cameras, cal.board, detections, a.options);
  if (!a.json.empty()) WriteJson(a.json, r.ToJson());
  std::cout << std::fixed << std::setprecision(3);
  for (const auto& c : r.cameras)
    if (c.checked)
      std::cout << std::left << std::setw(8) << c.camera_id << std::right << " rms " << c.rms_px << " px over "
                << c.num_points << " corners in " << c.num_views << " views" << (c.moved ? "  MOVED" : "")
                << (c.note.empty() ? "" : "  (" + c.note + ")") << "\n";
  std::cout << "calibration " << cal.id << ": " << r.Summary();
  if (!r.Ok()) throw CLI::RuntimeError(1);
}

}  // namespace

void RegisterCalibrationCommands(CLI::App& app) {
  CLI::App* sim = app.get_subcommand("sim");
  auto ia = std::make_shared<ImagesArgs>();
  CLI::App* images = sim->add_subcommand(
      "calibration-images", "capture sets of a calibration board from the simulated rig (truth cameras written beside)");
  images->add_option("--rig", ia->rig, "rig file (config/rigs/*.yaml)")->required();
  images->add_option("--out", ia->out, "folder for the capture sets")->required();
  images->add_option("--poses", ia->poses, "board poses (one capture set each)")->capture_default_str()
      ->check(CLI::Range(1, 10000));
  images->add_option("--board", ia->board, "charuco:<sx>x<sy>:<square mm>:<marker mm>:<dict> or chessboard:<ix>x<iy>:<mm>")
      ->capture_default_str();
  images->add_option("--seed", ia->seed, "seed of the poses and of the rig's deviation from nominal")->capture_default_str();
  images->add_flag("--exact", ia->exact, "simulate the nominal rig itself (default: nominal perturbed)");
  images->callback([ia] { CalibrationImages(*ia); });

  CLI::App* capture = app.get_subcommand("capture");
  auto ca = std::make_shared<CalibrateArgs>();
  CLI::App* cal = capture->add_subcommand("calibrate", "calibrate the rig from capture sets of a board");
  cal->add_option("--rig", ca->rig, "rig file")->required();
  cal->add_option("--sets", ca->sets, "folder of capture sets, one per board pose")->required();
  cal->add_option("--board", ca->board, "board spec")->capture_default_str();
  cal->add_option("--out", ca->out, "calibration file to write (JSON)")->required();
  cal->add_option("--report", ca->report, "also write a JSON summary here");
  cal->add_option("--truth", ca->truth, "compare with these cameras (sim: truth_cameras.json)");
  cal->add_flag("--no-nominal", ca->no_nominal, "initialise intrinsics by cv::calibrateCamera, not the rig file");
  cal->add_option("--threads", ca->threads, "threads for detection and the solver")->capture_default_str()
      ->check(CLI::Range(1, 256));
  cal->callback([ca] { Calibrate(*ca); });

  auto da = std::make_shared<DriftArgs>();
  CLI::App* drift = capture->add_subcommand("check-drift", "board images against a stored calibration: which cameras moved");
  drift->add_option("--calibration", da->calibration, "calibration file")->required();
  drift->add_option("--sets", da->sets, "a capture set of the board, or a folder of them")->required();
  drift->add_option("--max-rms-px", da->options.max_rms_px, "a camera above this has moved")->capture_default_str();
  drift->add_option("--json", da->json, "also write the report as JSON here");
  drift->add_option("--threads", da->threads)->capture_default_str()->check(CLI::Range(1, 256));
  drift->callback([da] { CheckDrift(*da); });
}

}  // namespace hs::station
