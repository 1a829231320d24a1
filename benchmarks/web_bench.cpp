// Job queue throughput, API latency while jobs run, and the technician's live
// preview of the simulated 50-camera rig (grab + mosaic, and over HTTP).
//   build/benchmarks/web_bench
//   build/benchmarks/web_bench --benchmark_filter=Preview
// Eigen (via rig_preview.h) before httplib.h: httplib pulls in <resolv.h>, whose
// `_res` macro breaks Eigen's product kernels.
#include "capture/rig_preview.h"
#include <benchmark/benchmark.h>
#include <httplib.h>

#include <atomic>
#include <filesystem>
#include <unistd.h>

#include "capture/sim_camera.h"
#include "sim/template_builder.h"
#include "station/sim_preview.h"
#include "web/job_queue.h"
#include "web/server.h"

namespace {
namespace fs = std::filesystem;
using nlohmann::json;
using namespace std::chrono_literals;

// Trivial jobs through the bare queue (2 workers): the queue's own overhead.
void BM_JobQueueTrivialJobs(benchmark::State& state) {
  const int n = 20000;
  for (auto _ : state) {
    hs::web::JobQueue q({.num_workers = 2, .capacity = n});
    std::atomic<int> done = 0;
    for (int i = 0; i < n; ++i) q.TrySubmit([&] { done.fetch_add(1, std::memory_order_relaxed); });
    q.WaitIdle();
    benchmark::DoNotOptimize(done.load());
  }
  state.SetItemsProcessed(state.iterations() * n);
}
BENCHMARK(BM_JobQueueTrivialJobs)->UseRealTime()->Unit(benchmark::kMillisecond);

struct Station {
  fs::path dir;
  std::unique_ptr<hs::web::Server> server;
  int port = 0;
  std::string cookie, csrf;
  Station(hs::web::Stages stages, hs::web::JobQueueOptions jobs,
          std::chrono::milliseconds preview_interval = std::chrono::milliseconds(200)) {
    dir = fs::temp_directory_path() / ("hs_web_bench_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    hs::web::ServerOptions o;
    o.data_dir = dir;
    o.ui_dir = HS_WEB_STATIC_DIR;
    o.jobs = jobs;
    o.preview_interval = preview_interval;
    server = std::make_unique<hs::web::Server>(o, std::move(stages));
    server->catalogue().CreateAccount("tech", "tech-password", hs::catalogue::Role::kTechnician);
    port = server->Start();
    httplib::Client c("127.0.0.1", port);
    auto r = c.Post("/api/login", R"({"username":"tech","password":"tech-password"})", "application/json");
    cookie = r->get_header_value("Set-Cookie").substr(0, r->get_header_value("Set-Cookie").find(';'));
    csrf = json::parse(r->body)["csrf_token"];
  }
  ~Station() {
    server.reset();
    fs::remove_all(dir);
  }
};

// Capture jobs with a stage that does nothing, submitted over HTTP: each is a
// request, catalogue rows (subject, session, job, scan, stage states, audit) and
// the checksum of two tiny files. Jobs per second, end to end.
void BM_TrivialCaptureJobsThroughTheApi(benchmark::State& state) {
  const int n = 200;
  for (auto _ : state) {
    Station s(hs::web::TestStages(0ms, 1), {.num_workers = 2, .capacity = n});
    httplib::Client c("127.0.0.1", s.port);
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < n; ++i) {
      auto r = c.Post("/api/sessions", {{"Cookie", s.cookie}, {"X-CSRF-Token", s.csrf}},
                      json{{"pseudonym", "B-" + std::to_string(i)}}.dump(), "application/json");
      if (!r || r->status != 201) state.SkipWithError("session request failed");
    }
    s.server->WaitForJobs();
    state.SetIterationTime(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  state.SetItemsProcessed(state.iterations() * n);
}
BENCHMARK(BM_TrivialCaptureJobsThroughTheApi)->UseManualTime()->Iterations(3)->Unit(benchmark::kMillisecond);

// Latency of GET /api/jobs while both workers run long jobs and more wait.
void BM_StatusLatencyWhileJobsRun(benchmark::State& state) {
  Station s(hs::web::TestStages(50ms, 60), {.num_workers = 2, .capacity = 8});
  httplib::Client c("127.0.0.1", s.port);
  for (int i = 0; i < 6; ++i)
    c.Post("/api/sessions", {{"Cookie", s.cookie}, {"X-CSRF-Token", s.csrf}},
           json{{"pseudonym", "L-" + std::to_string(i)}}.dump(), "application/json");
  std::this_thread::sleep_for(200ms);
  int running = 0;
  for (auto _ : state) {
    auto r = c.Get("/api/jobs", {{"Cookie", s.cookie}});
    if (!r || r->status != 200) state.SkipWithError("status request failed");
    running = json::parse(r->body)["queue"]["running"];
  }
  state.counters["jobs_running"] = running;
  s.server->Stop();  // do not wait for the 10 s jobs beyond the current ones
}
BENCHMARK(BM_StatusLatencyWhileJobsRun)->Iterations(300)->Unit(benchmark::kMicrosecond);


// The preview of the sim-50 rig: 50 cameras asked for 320x240 frames (the sim
// backend's test pattern), shrunk to 128x96 tiles, one JPEG mosaic of 10x5 tiles.
hs::capture::RigConfig Sim50() { return hs::capture::LoadRigConfig(fs::path(HS_SOURCE_DIR) / "config/rigs/sim-50.yaml"); }

// Arg 0: the sim backend's test pattern; arg 1: the simulated hand (station/sim_preview.h,
// as `serve --model` shows it; its pictures are made before the timing starts).
void BM_PreviewGrabSim50(benchmark::State& state) {
  hs::capture::BackendRegistry hand_registry;
  hs::capture::BackendRegistry* registry = &hs::capture::Backends();
  if (state.range(0) == 1) {
    hs::station::SimCaptureSpec spec;
    spec.seed = 1000;
    spec.grid = 1.0;
    spec.supersampling = 1;
    auto hand = std::make_shared<hs::station::SimulatedHandPreview>(Sim50(), hs::capture::RigPreviewOptions{}, spec,
                                                                     hs::sim::BuildTemplate());
    state.counters["hand_ready_s"] = hand->WaitUntilReady();
    hand_registry.Register("sim", [hand] {
      return std::make_unique<hs::capture::SimBackend>(hs::capture::SimBackendOptions{}, hand);
    });
    registry = &hand_registry;
  }
  hs::capture::RigPreview preview(Sim50(), {}, *registry);
  size_t bytes = 0;
  double grab = 0, encode = 0;
  for (auto _ : state) {
    const hs::capture::RigPreviewFrame f = preview.Grab();
    bytes = f.jpeg.size();
    grab += f.grab_seconds;
    encode += f.encode_seconds;
  }
  state.counters["jpeg_kB"] = bytes / 1024.0;
  state.counters["grab_ms"] = 1e3 * grab / state.iterations();
  state.counters["mosaic_jpeg_ms"] = 1e3 * encode / state.iterations();
}
BENCHMARK(BM_PreviewGrabSim50)->Arg(0)->Arg(1)->Iterations(20)->UseRealTime()->Unit(benchmark::kMillisecond);

// GET /api/preview/mosaic.jpg over HTTP, request to the last byte. Arg 0: the
// server's 200 ms cache (what a refreshing page mostly gets); arg 1: a 1 ms
// interval, so nearly every request grabs the 50 cameras itself.
void BM_PreviewMosaicRequestSim50(benchmark::State& state) {
  auto preview = std::make_shared<hs::capture::RigPreview>(Sim50());
  hs::web::Stages stages = hs::web::TestStages();
  stages.preview.grab = [preview] {
    const auto f = preview->Grab();
    return hs::web::PreviewImage{std::string(f.jpeg.begin(), f.jpeg.end()),
                                 std::string(f.jpeg_small.begin(), f.jpeg_small.end()), json{{"cameras", f.cameras.size()}}};
  };
  stages.preview.release = [preview] { preview->Release(); };
  Station s(stages, {.num_workers = 1, .capacity = 4}, state.range(0) == 0 ? 200ms : 1ms);
  httplib::Client c("127.0.0.1", s.port);
  c.set_keep_alive(true);
  const httplib::Headers h{{"Cookie", s.cookie}};
  for (auto _ : state) {
    const auto r = c.Get("/api/preview/mosaic.jpg", h);
    if (!r || r->status != 200) state.SkipWithError("preview request failed");
    benchmark::DoNotOptimize(r->body.size());
  }
}
BENCHMARK(BM_PreviewMosaicRequestSim50)->Arg(0)->Arg(1)->Iterations(60)->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
