// Rig calibration on the simulated sim-50 rig: board rendering, detection,
// bundle adjustment, and the whole chain for all 50 cameras (truth = the
// nominal rig perturbed; calibration starts from the nominal model).
//   build/benchmarks/calibration_bench --benchmark_filter='Render|Detect'
//   build/benchmarks/calibration_bench --benchmark_filter=FullRig   (minutes)
#include <benchmark/benchmark.h>

#include <atomic>
#include <filesystem>
#include <thread>

#include "capture/calibration/detection.h"
#include "capture/calibration/rig_calibration.h"
#include "capture/rig.h"
#include "core/transform.h"
#include "sim/board_renderer.h"

namespace {

using namespace hs;
using namespace hs::capture;

const BoardSpec& Board() {
  static const BoardSpec board = ParseBoardSpec("charuco:10x7:15:11:DICT_5X5_100");
  return board;
}

std::vector<CalibratedCamera> Nominal() {
  return NominalCameras(LoadRigConfig(std::filesystem::path(HS_SOURCE_DIR) / "config/rigs/sim-50.yaml"));
}

std::vector<BoardDetection> RenderAndDetect(const std::vector<CalibratedCamera>& truth, const sim::BoardRenderer& renderer,
                                            const std::vector<Rigid3d>& poses, int threads) {
  std::vector<BoardDetection> out(truth.size() * poses.size());
  std::atomic<size_t> next{0};
  BoardDetectionOptions options;
  options.marker_search_scale = 0.5;
  const auto work = [&] {
    for (size_t i; (i = next++) < out.size();) {
      const size_t p = i / truth.size(), c = i % truth.size();
      out[i] = DetectBoard(renderer.Render(truth[c], poses[p], p), renderer.board(), options);
      out[i].camera_id = truth[c].id;
      out[i].view_id = "pose" + std::to_string(p);
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  return out;
}

struct OneView {
  CalibratedCamera camera;
  Rigid3d pose;
};

OneView View() {
  const auto cams = Nominal();
  sim::BoardPoseOptions po;
  po.num_poses = 1;
  const auto poses = sim::GenerateBoardPoses(cams, Board(), po);
  return {cams[poses.cameras_of_pose[0][0]], poses.world_from_board[0]};
}

void BM_RenderBoard(benchmark::State& state) {
  const OneView v = View();
  const sim::BoardRenderer renderer(Board());
  for (auto _ : state) benchmark::DoNotOptimize(renderer.Render(v.camera, v.pose, 0));
}
BENCHMARK(BM_RenderBoard)->Unit(benchmark::kMillisecond);

// Arg: marker search scale in percent (100: full resolution, 50: half).
void BM_DetectBoard(benchmark::State& state) {
  const OneView v = View();
  const sim::BoardRenderer renderer(Board());
  const cv::Mat img = renderer.Render(v.camera, v.pose, 0);
  BoardDetectionOptions options;
  options.marker_search_scale = state.range(0) / 100.0;
  int corners = 0;
  for (auto _ : state) corners = static_cast<int>(DetectBoard(img, Board(), options).corner_ids.size());
  state.counters["corners"] = corners;
}
BENCHMARK(BM_DetectBoard)->Arg(100)->Arg(50)->Unit(benchmark::kMillisecond);

void BM_DetectEmptyImage(benchmark::State& state) {
  const cv::Mat img(1232, 1640, CV_8UC1, cv::Scalar(35));
  BoardDetectionOptions options;
  options.marker_search_scale = state.range(0) / 100.0;
  for (auto _ : state) benchmark::DoNotOptimize(DetectBoard(img, Board(), options));
}
BENCHMARK(BM_DetectEmptyImage)->Arg(100)->Arg(50)->Unit(benchmark::kMillisecond);

// The whole chain for the full rig. Arg: board poses.
void BM_FullRigCalibration(benchmark::State& state) {
  const auto nominal = Nominal();
  sim::CameraPerturbation perturbation;
  const auto truth = sim::PerturbCameras(nominal, perturbation);
  sim::BoardPoseOptions po;
  po.num_poses = static_cast<int>(state.range(0));
  const auto poses = sim::GenerateBoardPoses(truth, Board(), po);
  const sim::BoardRenderer renderer(Board());
  std::vector<CalibrationCamera> input;
  for (const auto& c : nominal) input.push_back({c.id, c.width, c.height, c.intrinsics, c.cam_from_world});
  RigCalibrationResult r;
  double detect_s = 0, solve_s = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto detections = RenderAndDetect(truth, renderer, poses.world_from_board, 2);
    const auto t1 = std::chrono::steady_clock::now();
    r = CalibrateRig(input, Board(), detections);
    solve_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
    detect_s = std::chrono::duration<double>(t1 - t0).count();
  }
  Vertices est(r.cameras.size(), 3), tru(r.cameras.size(), 3);
  double worst_f = 0;
  for (size_t i = 0; i < r.cameras.size(); ++i) {
    const CalibratedCamera* t = nullptr;
    for (const auto& c : truth)
      if (c.id == r.cameras[i].id) t = &c;
    est.row(i) = r.cameras[i].Center().transpose();
    tru.row(i) = t->Center().transpose();
    worst_f = std::max({worst_f, std::abs(r.cameras[i].intrinsics.fx / t->intrinsics.fx - 1),
                        std::abs(r.cameras[i].intrinsics.fy / t->intrinsics.fy - 1)});
  }
  const Rigid3d truth_from_est = FitRigid(est, tru);
  double worst_c = 0;
  for (size_t i = 0; i < r.cameras.size(); ++i)
    worst_c = std::max(worst_c, (truth_from_est * Eigen::Vector3d(est.row(i).transpose()) -
                                 Eigen::Vector3d(tru.row(i).transpose())).norm());
  state.counters["cameras"] = static_cast<double>(r.cameras.size());
  state.counters["min_views"] = poses.MinViewsPerCamera();
  state.counters["render_detect_s"] = detect_s;
  state.counters["calibrate_s"] = solve_s;
  state.counters["focal_err_max_pct"] = 100 * worst_f;
  state.counters["centre_err_max_mm"] = worst_c;
  state.counters["reproj_rms_px"] = r.rms_px;
  state.counters["reproj_mean_px"] = r.mean_px;
}
BENCHMARK(BM_FullRigCalibration)->Arg(60)->Iterations(1)->Unit(benchmark::kSecond);

}  // namespace

BENCHMARK_MAIN();
