#pragma once
// The simulated camera backend ("sim"). A SimCamera behaves like a triggered
// industrial camera (trigger, latency, exposure, timeout, corrupt transfers)
// but its pixels come from a FrameSource. The rig renderer in sim/ plugs in
// as a FrameSource; until then TestPatternSource gives deterministic images.
//
// Address syntax: "<name>[?key=value&...]", e.g. "cam07?latency_ms=3&corrupt_first=1".
// Keys (all optional, see SimFaults): latency_ms, jitter_ms, line_delay_us, line_jitter_us,
// never_answer, fail_first, corrupt_first, miss_edge, fail_open, lens_cap.
//
// Triggers: in software mode a camera exposes at its own Trigger() time plus its
// latency; in hardware mode every camera of one SimBackend hangs on the backend's
// SimTriggerLine and exposes at the line's edge plus its input delay and latency,
// so the exposure skew of a rig is what the cameras model, not thread scheduling.
#include <atomic>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "capture/camera.h"

namespace hs::capture {

struct FrameRequest {
  std::string camera_id;  // Camera::Label(): the rig's id for the camera
  std::string name;       // the sim camera's name (address without the query)
  CameraSettings settings;
  uint64_t sequence = 0;
  int64_t trigger_time_ns = -1;
  int64_t exposure_start_ns = -1;
};

// Produces the pixels of one exposure. Called concurrently from one thread per
// camera, so implementations must be thread-safe. Returns an image of
// settings.width x settings.height with CvTypeOf(settings.pixel_format); throw
// to report a failure (the grab then fails with kError and the message).
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual cv::Mat Render(const FrameRequest& request) = 0;
};

// Deterministic test pattern: a block speckle (seeded by camera name and
// sequence) whose brightness follows exposure and gain like a linear sensor
// (reference: 10 ms at 0 dB gives mean ~128), so over-exposure clips.
class TestPatternSource : public FrameSource {
 public:
  explicit TestPatternSource(int block_px = 4) : block_px_(block_px) {}
  cv::Mat Render(const FrameRequest& request) override;

 private:
  int block_px_;
};

// Per-camera timing and fault injection. Every pseudo-random value is a hash of
// (camera name, frame sequence): deterministic, independent of threads and timing.
struct SimFaults {
  double latency_ms = 0.0;  // trigger-to-exposure latency (a latency beyond the grab timeout is a timeout)
  double jitter_ms = 0.0;   // plus a per-frame pseudo-random (deterministic) extra latency in [0, jitter_ms)
  // Hardware mode only: the opto-isolated trigger input's delay from the line's
  // edge to the start of exposure, plus a per-frame pseudo-random jitter in
  // [0, line_jitter_us). Model values of the order industrial cameras state
  // for their trigger inputs (tens of microseconds, about a microsecond).
  double line_delay_us = 15.0;
  double line_jitter_us = 1.0;
  bool never_answer = false;  // every grab times out
  int fail_first = 0;         // the first N grabs time out, later ones work (retry tests)
  int corrupt_first = 0;      // the first N frames arrive truncated (-1: every frame)
  bool miss_edge = false;     // hardware mode: the trigger input sees no edge (a loose trigger cable)
  bool fail_open = false;     // Open() fails as for an unreachable camera
  // A file: while it exists the lens is capped and every frame is black (well formed, so the
  // capture succeeds and the quality gate says retake). Kept outside the camera, the fault
  // outlives the re-opened cameras of a retake until it is cleared, by removing the file.
  std::string lens_cap;

  // Parses "key=value&key=value"; InputError naming `address` for unknown keys or bad values.
  static SimFaults Parse(const std::string& query, const std::string& address);
};

// The sim backend's modelled hardware trigger line: each Fire() is one edge,
// stamped with the host clock, that every camera armed on the line exposes from.
// Edges are numbered 1, 2, ...; a camera armed after edge n takes edge n + 1.
class SimTriggerLine : public TriggerLine {
 public:
  static constexpr size_t kKeptEdges = 256;  // the times of the latest edges (a preview fires 4 a second)

  int64_t Fire() override;
  // Edges fired so far.
  uint64_t EdgeCount() const;
  // Host time of edge `number` (1-based), waiting for it until `deadline_ns`
  // (host clock); nullopt if it did not come by then. An edge older than the
  // last kKeptEdges gives the oldest one kept (no rig arms a camera that early).
  std::optional<int64_t> WaitForEdge(uint64_t number, int64_t deadline_ns) const;

 private:
  mutable std::mutex mutex_;
  mutable std::condition_variable fired_;
  uint64_t count_ = 0;
  std::deque<int64_t> edges_ns_;  // the latest edges, edge count_ last
};

struct SimBackendOptions {
  int num_listed_cameras = 2;    // Enumerate() lists sim0..sim{N-1}; Open() accepts any name
  int sensor_width = 3280;       // full sensor (8 MP like the paper's modules)
  int sensor_height = 2464;
  int default_width = 1640;      // 2x2 binned mode used when Configure() leaves the size 0
  int default_height = 1232;
  void Check() const;
};

class SimBackend : public CameraBackend {
 public:
  explicit SimBackend(SimBackendOptions options = {},
                      std::shared_ptr<FrameSource> source = std::make_shared<TestPatternSource>());
  std::string Name() const override { return "sim"; }
  std::vector<CameraInfo> Enumerate() override;
  std::unique_ptr<Camera> Open(const std::string& address) override;
  // The one line every camera opened by this backend is wired to.
  std::shared_ptr<TriggerLine> HardwareTriggerLine() override { return line_; }
  const std::shared_ptr<SimTriggerLine>& Line() const { return line_; }

  // Replaces the pixel source for cameras opened afterwards (the renderer hooks in here).
  void SetFrameSource(std::shared_ptr<FrameSource> source);

 private:
  SimBackendOptions options_;
  std::mutex mutex_;
  std::shared_ptr<FrameSource> source_;
  std::shared_ptr<SimTriggerLine> line_ = std::make_shared<SimTriggerLine>();
};

}  // namespace hs::capture
