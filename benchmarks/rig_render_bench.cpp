// Rig renderer benchmarks (issue 5): the simulated 50-camera rig
// (config/rigs/sim-50.yaml, 1640x1232 Mono8) imaging the population-mean hand
// in a sampled posture through the real capture path. Run:
//   build/benchmarks/rig_render_bench --benchmark_min_time=1x
// The figure (subject + scene + 50 cameras + capture set on disk) is the
// CLI run in docs/SIM_RIG.md; these split it into its parts.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <random>

#include "capture/capture_set.h"
#include "capture/rig.h"
#include "capture/sim_camera.h"
#include "sim/hand_posture.h"
#include "sim/hand_shape.h"
#include "sim/rig_renderer.h"

namespace {

namespace fs = std::filesystem;
using namespace hs;

const fs::path kRig = fs::path(HS_SOURCE_DIR) / "config" / "rigs" / "sim-50.yaml";

sim::RigScene BenchScene() {
  std::mt19937_64 rng(3);
  const sim::HandPosture posture = sim::SamplePosture(sim::PosturePreset::kStandard, rng);
  return sim::MakeRigScene(sim::HandPopulation().Mean(), posture, Rigid3d(), false);
}

const sim::RigScene& SharedScene() {
  static const sim::RigScene scene = BenchScene();
  return scene;
}

// The hand + forearm mesh at 0.5 mm (isosurface extraction).
void BM_Scene(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(BenchScene());
  state.counters["faces"] = SharedScene().mesh.NumFaces();
}
BENCHMARK(BM_Scene)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

// Projector patterns, shadow maps and per-vertex shading factors.
void BM_RendererSetup(benchmark::State& state) {
  const auto cameras = capture::NominalCameras(capture::LoadRigConfig(kRig));
  for (auto _ : state) benchmark::DoNotOptimize(sim::RigRenderer(cameras, SharedScene()));
}
BENCHMARK(BM_RendererSetup)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

// One camera, one thread (cameras 0, 27, 49: fingertips side, palm side, forearm side).
void BM_RenderOneCamera(benchmark::State& state) {
  const capture::RigConfig config = capture::LoadRigConfig(kRig);
  const sim::RigRenderer renderer(capture::NominalCameras(config), SharedScene());
  const int index = static_cast<int>(state.range(0));
  renderer.RenderView(index, config.cameras[index].settings, 0.0, 0);  // first use: per-camera tables
  for (auto _ : state) benchmark::DoNotOptimize(renderer.RenderView(index, config.cameras[index].settings, 0.0, 0));
}
BENCHMARK(BM_RenderOneCamera)->Arg(0)->Arg(27)->Arg(49)->Unit(benchmark::kMillisecond)->UseRealTime();

// All 50 cameras through SimBackend + Rig::Capture, then the capture set written as PNG.
void BM_Sim50CaptureAndWrite(benchmark::State& state) {
  const capture::RigConfig config = capture::LoadRigConfig(kRig);
  auto renderer = std::make_shared<sim::RigRenderer>(capture::NominalCameras(config), SharedScene());
  capture::BackendRegistry registry;
  registry.Register("sim", [renderer] { return std::make_unique<capture::SimBackend>(capture::SimBackendOptions{}, renderer); });
  capture::Rig rig(config, registry);
  const fs::path dir = fs::temp_directory_path() / "hs_rig_render_bench";
  fs::remove_all(dir);
  fs::create_directories(dir);
  int n = 0;
  for (auto _ : state) {
    const capture::RigCaptureResult r = rig.Capture();
    if (!r.Complete()) state.SkipWithError(r.FailureSummary().c_str());
    const capture::CaptureSetWriteResult w = capture::WriteCaptureSet(r, dir, "set" + std::to_string(n++));
    if (!w.complete) state.SkipWithError(w.reason.c_str());
  }
  fs::remove_all(dir);
}
BENCHMARK(BM_Sim50CaptureAndWrite)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
