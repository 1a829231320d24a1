// The sim backend's modelled hardware trigger line and the rig firing it:
// one edge per shot that every hardware-mode camera exposes from, so the
// exposure skew is the cameras' modelled delay and jitter whatever the threads'
// scheduling; software triggers keep working as before.
#include <gtest/gtest.h>

#include <cstdlib>

#include <algorithm>
#include <atomic>
#include <iostream>
#include <thread>

#include "capture/capture_set.h"
#include "capture/rig.h"
#include "capture/sim_camera.h"
#include "core/error.h"
#include "tests/capture/test_util.h"

namespace hs::capture {
namespace {

using std::chrono::milliseconds;
using testing::kRigs;

// A sim rig of `addresses` (camera ids c0, c1, ...) with the given trigger mode.
RigConfig LineRig(const std::vector<std::string>& addresses, const std::string& trigger) {
  std::string yaml = "id: line-rig\ncalibration_id: cal-1\ndefaults: {backend: sim, width: 64, height: 48, "
                     "exposure_us: 1000, trigger: " + trigger + "}\ncameras:\n";
  for (size_t i = 0; i < addresses.size(); ++i)
    yaml += "  - {id: c" + std::to_string(i) + ", address: \"" + addresses[i] + "\"}\n";
  return ParseRigConfig(yaml, "line.yaml");
}

std::vector<std::string> Names(int n, const std::string& query = "") {
  std::vector<std::string> names;
  for (int i = 0; i < n; ++i) names.push_back("cam" + std::to_string(i) + query);
  return names;
}

// A registry with its own sim backend, so a test sees that backend's line.
struct SimRegistry {
  BackendRegistry registry;
  SimRegistry() {
    registry.Register("sim", [] { return std::make_unique<SimBackend>(); });
  }
  SimTriggerLine& Line() { return *dynamic_cast<SimBackend&>(registry.Get("sim")).Line(); }
};

// Threads that spin on every core (twice over) while alive: the load under
// which the software trigger's spread grows.
class CpuHog {
 public:
  CpuHog() {
    const unsigned n = std::max(4u, 2 * std::thread::hardware_concurrency());
    for (unsigned i = 0; i < n; ++i)
      threads_.emplace_back([this] {
        volatile uint64_t x = 0;
        while (!stop_.load(std::memory_order_relaxed)) x = x * 6364136223846793005ULL + 1;
      });
  }
  ~CpuHog() {
    stop_ = true;
    for (auto& t : threads_) t.join();
  }

 private:
  std::atomic<bool> stop_{false};
  std::vector<std::thread> threads_;
};

TEST(RigTriggerLine, AllCamerasOfOneShotShareTheEdge) {
  SimRegistry sim;
  Rig rig(LineRig(Names(50), "hardware"), sim.registry);
  ASSERT_TRUE(rig.OpenFailures().empty());
  for (int shot_index = 0; shot_index < 2; ++shot_index) {
    const RigCaptureResult shot = rig.Capture();
    ASSERT_TRUE(shot.Complete()) << shot.FailureSummary();
    ASSERT_EQ(shot.line_edges_ns.size(), 1u);  // one edge for the whole shot
    EXPECT_EQ(sim.Line().EdgeCount(), static_cast<uint64_t>(shot_index + 1));
    const int64_t edge = shot.line_edges_ns[0];
    for (const auto& c : shot.cameras) {
      EXPECT_EQ(c.frame.trigger_time_ns, edge) << c.camera_id;
      EXPECT_EQ(c.trigger_mode, TriggerMode::kHardware);
      EXPECT_TRUE(c.line_fired_by_rig);
      EXPECT_EQ(c.frame.sequence, static_cast<uint64_t>(shot_index));
      // The default trigger input: 15 us delay + [0, 1) us jitter.
      EXPECT_GE(c.trigger_to_exposure_ns, 15000) << c.camera_id;
      EXPECT_LT(c.trigger_to_exposure_ns, 16000) << c.camera_id;
    }
    EXPECT_EQ(shot.trigger_spread_ns, 0);
    EXPECT_LT(shot.sync_skew_ns, 1000);
  }
}

TEST(RigTriggerLine, SkewIsBoundedByTheModelledJitterUnderCpuLoad) {
  // 50 cameras with 0.5 ms of latency jitter on top of the input's 1 us, three
  // shots while twice as many spinning threads as cores compete with the
  // camera threads: every shot shares one edge and its skew stays within the
  // modelled jitter, and the per-camera offsets from the edge are those of an
  // identical rig captured without load (deterministic, seeded by camera and frame).
  const std::string query = "?latency_ms=2&jitter_ms=0.5";
  std::vector<std::vector<int64_t>> loaded, idle;
  std::vector<int64_t> software_skew;
  {
    SimRegistry sim;
    Rig rig(LineRig(Names(50, query), "hardware"), sim.registry);
    SimRegistry sim_sw;
    Rig software(LineRig(Names(50, query), "software"), sim_sw.registry);
    CpuHog hog;
    for (int s = 0; s < 3; ++s) {
      const RigCaptureResult shot = rig.Capture();
      ASSERT_TRUE(shot.Complete()) << shot.FailureSummary();
      ASSERT_EQ(shot.line_edges_ns.size(), 1u);
      EXPECT_EQ(shot.trigger_spread_ns, 0);
      EXPECT_LE(shot.sync_skew_ns, 500000 + 1000) << "shot " << s;
      std::vector<int64_t> offsets;
      for (const auto& c : shot.cameras) {
        EXPECT_EQ(c.frame.trigger_time_ns, shot.line_edges_ns[0]);
        EXPECT_GE(c.trigger_to_exposure_ns, 2000000 + 15000);
        EXPECT_LT(c.trigger_to_exposure_ns, 2000000 + 500000 + 16000);
        offsets.push_back(c.trigger_to_exposure_ns);
      }
      loaded.push_back(offsets);
      // Software triggers under the same load, for comparison only (scheduling: not asserted).
      const RigCaptureResult sw = software.Capture();
      ASSERT_TRUE(sw.Complete()) << sw.FailureSummary();
      software_skew.push_back(sw.sync_skew_ns);
    }
  }
  SimRegistry sim;
  Rig rig(LineRig(Names(50, query), "hardware"), sim.registry);
  for (int s = 0; s < 3; ++s) {
    const RigCaptureResult shot = rig.Capture();
    ASSERT_TRUE(shot.Complete()) << shot.FailureSummary();
    std::vector<int64_t> offsets;
    for (const auto& c : shot.cameras) offsets.push_back(c.trigger_to_exposure_ns);
    idle.push_back(offsets);
  }
  EXPECT_EQ(loaded, idle);
  std::cout << "software-trigger skew under the same load (ms):";
  for (int64_t s : software_skew) std::cout << " " << s * 1e-6;
  std::cout << "\n";
}

TEST(RigTriggerLine, CameraMissingTheEdgeTimesOutNamingTheCamera) {
  SimRegistry sim;
  Rig rig(LineRig({"a", "b?miss_edge=1", "c"}, "hardware"), sim.registry);
  RigCaptureOptions o;
  o.grab_timeout = milliseconds(40);
  o.max_attempts = 2;
  const RigCaptureResult shot = rig.Capture(o);
  EXPECT_EQ(shot.FailedIds(), std::vector<std::string>{"c1"});
  const auto& missed = shot.cameras[1];
  EXPECT_EQ(missed.status, GrabStatus::kTimeout);
  EXPECT_EQ(missed.attempts, 2);
  for (const char* part : {"camera c1", "no frame within 40 ms", "hardware trigger line", "trigger input"})
    EXPECT_NE(missed.reason.find(part), std::string::npos) << "'" << part << "' not in: " << missed.reason;
  // The retry fired the line again; the two others took the shot's edge.
  ASSERT_EQ(shot.line_edges_ns.size(), 2u);
  EXPECT_EQ(shot.cameras[0].frame.trigger_time_ns, shot.line_edges_ns[0]);
  EXPECT_EQ(shot.cameras[2].frame.trigger_time_ns, shot.line_edges_ns[0]);
  EXPECT_NE(shot.FailureSummary().find("c1: timeout"), std::string::npos);
}

TEST(RigTriggerLine, ACameraWaitsForAnEdgeAfterItWasArmed) {
  SimBackend backend;
  auto cam = backend.Open("lonely");
  cam->SetLabel("cam07");
  CameraSettings s;
  s.width = 64;
  s.height = 48;
  s.exposure_us = 1000;
  s.trigger_mode = TriggerMode::kHardware;
  cam->Configure(s);
  cam->Start();
  // Not armed: a clear timeout.
  GrabResult r = cam->Grab(milliseconds(20));
  EXPECT_EQ(r.status, GrabStatus::kTimeout);
  EXPECT_NE(r.reason.find("cam07"), std::string::npos);
  EXPECT_NE(r.reason.find("not armed"), std::string::npos) << r.reason;
  // An edge fired before arming does not count; nobody fires after: timeout naming the camera.
  backend.Line()->Fire();
  cam->Trigger();
  r = cam->Grab(milliseconds(30));
  EXPECT_EQ(r.status, GrabStatus::kTimeout);
  for (const char* part : {"camera cam07 (sim lonely)", "no frame within 30 ms", "no edge of the trigger line",
                           "armed", "edge 2"})
    EXPECT_NE(r.reason.find(part), std::string::npos) << "'" << part << "' not in: " << r.reason;
  // Armed, then an edge from another thread while the camera waits: exposed from that edge.
  cam->Trigger();
  int64_t edge = -1;
  std::thread fire([&] {
    std::this_thread::sleep_for(milliseconds(5));
    edge = backend.Line()->Fire();
  });
  r = cam->Grab(milliseconds(500));
  fire.join();
  ASSERT_TRUE(r.ok()) << r.reason;
  EXPECT_EQ(r.frame.trigger_time_ns, edge);
  EXPECT_GE(r.frame.TriggerToExposureNs(), 15000);
  EXPECT_LT(r.frame.TriggerToExposureNs(), 16000);
}

TEST(RigTriggerLine, RetryReArmsTheCameraAndFiresTheLineAgain) {
  SimRegistry sim;
  Rig rig(LineRig({"a", "t?fail_first=1", "c?line_delay_us=40&line_jitter_us=0"}, "hardware"), sim.registry);
  RigCaptureOptions o;
  o.grab_timeout = milliseconds(40);
  const RigCaptureResult shot = rig.Capture(o);
  ASSERT_TRUE(shot.Complete()) << shot.FailureSummary();
  ASSERT_EQ(shot.line_edges_ns.size(), 2u);
  EXPECT_EQ(shot.cameras[1].attempts, 2);
  EXPECT_EQ(shot.cameras[1].frame.trigger_time_ns, shot.line_edges_ns[1]);
  EXPECT_GT(shot.line_edges_ns[1], shot.line_edges_ns[0]);
  EXPECT_EQ(shot.cameras[0].frame.trigger_time_ns, shot.line_edges_ns[0]);
  EXPECT_EQ(shot.cameras[2].trigger_to_exposure_ns, 40000);  // the configured input delay, no jitter
}

TEST(RigTriggerLine, SoftwareModeIsUnchanged) {
  // Software triggers: each camera's own trigger time, its latency exactly (no
  // trigger-input delay), the line never fired. A rig mixing both modes fires
  // the line once for its hardware cameras only.
  SimRegistry sim;
  Rig rig(LineRig({"a?latency_ms=1", "b?latency_ms=3"}, "software"), sim.registry);
  const RigCaptureResult shot = rig.Capture();
  ASSERT_TRUE(shot.Complete()) << shot.FailureSummary();
  EXPECT_TRUE(shot.line_edges_ns.empty());
  EXPECT_EQ(sim.Line().EdgeCount(), 0u);
  EXPECT_EQ(shot.cameras[0].trigger_to_exposure_ns, 1000000);
  EXPECT_EQ(shot.cameras[1].trigger_to_exposure_ns, 3000000);
  for (const auto& c : shot.cameras) {
    EXPECT_EQ(c.trigger_mode, TriggerMode::kSoftware);
    EXPECT_FALSE(c.line_fired_by_rig);
  }
  // The exposures start 1 and 3 ms after their own triggers; on a loaded machine b's trigger
  // can come more than 2 ms before a's, so the spread is the difference's magnitude.
  EXPECT_EQ(shot.sync_skew_ns,
            std::llabs(2000000 + (shot.cameras[1].frame.trigger_time_ns - shot.cameras[0].frame.trigger_time_ns)));

  RigConfig mixed = LineRig({"h0", "s1", "h2"}, "hardware");
  mixed.cameras[1].settings.trigger_mode = TriggerMode::kSoftware;
  Rig both(mixed, sim.registry);
  const RigCaptureResult m = both.Capture();
  ASSERT_TRUE(m.Complete()) << m.FailureSummary();
  ASSERT_EQ(m.line_edges_ns.size(), 1u);
  EXPECT_EQ(m.cameras[0].frame.trigger_time_ns, m.line_edges_ns[0]);
  EXPECT_EQ(m.cameras[2].frame.trigger_time_ns, m.line_edges_ns[0]);
  EXPECT_FALSE(m.cameras[1].line_fired_by_rig);
  EXPECT_LE(m.cameras[1].frame.trigger_time_ns, m.line_edges_ns[0]);  // its own trigger, sent before the edge
  EXPECT_EQ(m.cameras[1].trigger_to_exposure_ns, 0);
}

TEST(RigTriggerLine, CaptureSetRecordsTheEdgeAsTheTriggerTime) {
  testing::TempDir tmp;
  SimRegistry sim;
  Rig rig(LineRig({"a", "b", "c"}, "hardware"), sim.registry);
  const RigCaptureResult shot = rig.Capture();
  ASSERT_TRUE(shot.Complete()) << shot.FailureSummary();
  const auto w = WriteCaptureSet(shot, tmp.path(), "hw");
  ASSERT_TRUE(w.complete) << w.reason;
  const CaptureSet set = ReadCaptureSet(w.path);
  ASSERT_EQ(set.trigger_line_edges_ns, shot.line_edges_ns);
  EXPECT_EQ(set.trigger_spread_ns, 0);
  for (const auto& c : set.cameras) {
    EXPECT_EQ(c.trigger_mode, "hardware");
    EXPECT_TRUE(c.trigger_line_fired_by_rig);
    EXPECT_EQ(c.trigger_time_ns, shot.line_edges_ns[0]);
    EXPECT_EQ(c.trigger_to_exposure_ns, c.exposure_start_ns - c.trigger_time_ns);
  }
}

TEST(RigTriggerLine, SimLineNumbersItsEdgesAndKeepsTheLatest) {
  SimTriggerLine line;
  EXPECT_FALSE(line.WaitForEdge(1, HostClockNs() + 1000000));  // none fired: gives up at the deadline
  std::vector<int64_t> fired;
  for (int i = 0; i < 300; ++i) fired.push_back(line.Fire());
  EXPECT_EQ(line.EdgeCount(), 300u);
  EXPECT_TRUE(std::is_sorted(fired.begin(), fired.end()));
  EXPECT_EQ(line.WaitForEdge(300, 0), fired[299]);
  EXPECT_EQ(line.WaitForEdge(300 - SimTriggerLine::kKeptEdges + 1, 0), fired[300 - SimTriggerLine::kKeptEdges]);
  EXPECT_EQ(line.WaitForEdge(1, 0), fired[300 - SimTriggerLine::kKeptEdges]);  // older than kept: the oldest kept
  EXPECT_FALSE(line.WaitForEdge(301, HostClockNs() + 1000000));
}

TEST(RigTriggerLine, SimAddressOptionsAreChecked) {
  const SimFaults f = SimFaults::Parse("line_delay_us=30&line_jitter_us=2&miss_edge=1", "x");
  EXPECT_EQ(f.line_delay_us, 30.0);
  EXPECT_EQ(f.line_jitter_us, 2.0);
  EXPECT_TRUE(f.miss_edge);
  for (const char* bad : {"line_delay_us=-1", "line_jitter_us=-0.5", "line_delay_us=abc"}) {
    try {
      SimFaults::Parse(bad, std::string("cam03?") + bad);
      ADD_FAILURE() << bad;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("cam03"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(std::string(bad).substr(0, 9)), std::string::npos) << e.what();
    }
  }
}

TEST(RigTriggerLine, SimulatedRigsUseTheHardwareLine) {
  for (const char* file : {"sim-50.yaml", "sim-5x3dmd.yaml"}) {
    const RigConfig rig = LoadRigConfig(kRigs / file);
    for (const auto& c : rig.cameras) EXPECT_EQ(c.settings.trigger_mode, TriggerMode::kHardware) << file << " " << c.id;
  }
}

}  // namespace
}  // namespace hs::capture
