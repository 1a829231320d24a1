#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "capture/libcamera/libcamera_camera.h"
#include "capture/libcamera/libcamera_io.h"
#include "capture/rig.h"
#include "core/error.h"
#include "tests/input_error_message.h"

namespace hs::capture {
namespace {

using std::chrono::milliseconds;

// A libcamera camera at the system boundary, with libcamera's semantics: a
// queued request completes on another thread once its exposure is over; a
// request can only be queued once until it completes; stop() completes every
// request still queued as cancelled before it returns; the camera offers a
// fixed set of formats and sizes and validate() adjusts what it cannot do.
class FakeLibcameraDevice : public LibcameraDevice {
 public:
  struct State {
    std::vector<std::pair<PixelFormat, std::string>> formats = {{PixelFormat::kBgr8, "RGB888"},
                                                                {PixelFormat::kMono8, "R8"}};
    int max_width = 4056, max_height = 3040;  // the IMX477's full size
    unsigned row_padding = 32;
    int64_t latency_ns = 1'000'000;  // trigger to start of exposure
    std::atomic<bool> stalled{false};  // requests never complete (until stop)
    bool sensor_timestamps = true;
    std::set<uint32_t> damaged, short_frames;  // by sequence
    std::atomic<int> queued{0}, starts{0}, stops{0}, releases{0}, allocations{0};
    std::mutex mutex;
    LibcameraControls last_controls;
  };

  explicit FakeLibcameraDevice(std::shared_ptr<State> state) : s_(std::move(state)) {
    worker_ = std::thread([this] { Run(); });
  }
  ~FakeLibcameraDevice() override {
    {
      std::lock_guard lock(mutex_);
      quit_ = true;
    }
    cv_.notify_all();
    worker_.join();
  }

  // Pixel value the sensor writes at byte x of row y in frame `seq`.
  static uint8_t Pixel(int x, int y, uint32_t seq) { return static_cast<uint8_t>((3 * x + y + 11 * seq) & 0xff); }

  std::optional<LibcameraStream> Configure(const LibcameraStream& wanted, std::string* why) override {
    if (running_) {
      *why = "camera is running";
      return std::nullopt;
    }
    LibcameraStream got = wanted;
    auto it = std::find_if(s_->formats.begin(), s_->formats.end(), [&](const auto& f) { return f.first == wanted.pixel_format; });
    if (it == s_->formats.end()) it = s_->formats.begin();  // validate() adjusts to a format it has
    got.pixel_format = it->first;
    got.format_name = it->second;
    if (got.width <= 0) {
      got.width = 1920;
      got.height = 1080;
    }
    got.width = std::min(got.width, s_->max_width);
    got.height = std::min(got.height, s_->max_height);
    got.stride = static_cast<unsigned>(got.width * BytesPerPixel(*got.pixel_format)) + s_->row_padding;
    got.buffer_count = std::max(got.buffer_count, 4u);
    stream_ = got;
    return got;
  }

  int AllocateRequests() override {
    std::lock_guard lock(mutex_);
    requests_.assign(stream_.buffer_count, Request{});
    for (auto& r : requests_) r.plane.assign(static_cast<size_t>(stream_.stride) * stream_.height, 0);
    ++s_->allocations;
    return static_cast<int>(requests_.size());
  }
  void FreeRequests() override {
    std::lock_guard lock(mutex_);
    EXPECT_TRUE(pending_.empty()) << "buffers freed while requests are queued";
    requests_.clear();
  }
  void OnRequestCompleted(std::function<void(int)> handler) override {
    std::lock_guard lock(mutex_);
    handler_ = std::move(handler);
  }
  int Start() override {
    running_ = true;
    ++s_->starts;
    return 0;
  }
  void Stop() override {
    std::deque<int> cancelled;
    std::function<void(int)> handler;
    {
      std::unique_lock lock(mutex_);
      if (!running_) return;
      cv_.wait(lock, [&] { return !delivering_; });  // a completion in progress ends first
      running_ = false;
      ++s_->stops;
      for (const auto& p : pending_) {
        requests_[p.second].completion = LibcameraCompletion{};
        requests_[p.second].completion.cancelled = true;
        requests_[p.second].queued = false;
        cancelled.push_back(p.second);
      }
      pending_.clear();
      handler = handler_;
    }
    for (int r : cancelled)
      if (handler) handler(r);
  }
  int Queue(int request, const LibcameraControls& controls) override {
    std::lock_guard lock(mutex_);
    if (!running_) return -EACCES;
    if (request < 0 || request >= static_cast<int>(requests_.size()) || requests_[request].queued) return -EINVAL;
    requests_[request].queued = true;
    requests_[request].controls = controls;
    {
      std::lock_guard state_lock(s_->mutex);
      s_->last_controls = controls;
    }
    ++s_->queued;
    const int64_t due = HostClockNs() + s_->latency_ns + static_cast<int64_t>(controls.exposure_us) * 1000;
    pending_.emplace(due, request);
    cv_.notify_all();
    return 0;
  }
  LibcameraCompletion Completion(int request) override {
    std::lock_guard lock(mutex_);
    return requests_.at(request).completion;
  }
  bool ReadPlane(int request, const std::function<void(const uint8_t*, size_t)>& use) override {
    std::lock_guard lock(mutex_);
    const auto& plane = requests_.at(request).plane;
    use(plane.data(), plane.size());
    return true;
  }
  void Release() override {
    if (released_) return;
    Stop();
    released_ = true;
    ++s_->releases;
  }

 private:
  struct Request {
    std::vector<uint8_t> plane;
    bool queued = false;
    LibcameraControls controls;
    LibcameraCompletion completion;
  };

  // libcamera's thread: completes each queued request when its exposure has ended.
  void Run() {
    std::unique_lock lock(mutex_);
    for (;;) {
      if (quit_) return;
      if (pending_.empty() || s_->stalled) {
        cv_.wait_for(lock, milliseconds(2));
        continue;
      }
      const auto [due, index] = *pending_.begin();
      const int64_t now = HostClockNs();
      if (due > now) {
        cv_.wait_for(lock, std::chrono::nanoseconds(due - now));
        continue;
      }
      pending_.erase(pending_.begin());
      Request& r = requests_[index];
      const uint32_t seq = sequence_++;
      for (int y = 0; y < stream_.height; ++y)
        for (unsigned x = 0; x < stream_.stride; ++x) r.plane[y * stream_.stride + x] = Pixel(static_cast<int>(x), y, seq);
      const int64_t exposure_ns = static_cast<int64_t>(r.controls.exposure_us) * 1000;
      r.completion = LibcameraCompletion{};
      r.completion.frame_ok = !s_->damaged.count(seq);
      r.completion.sequence = seq;
      r.completion.timestamp_ns = static_cast<uint64_t>(now);
      r.completion.bytes_used = s_->short_frames.count(seq) ? r.plane.size() / 3 : r.plane.size();
      if (s_->sensor_timestamps) r.completion.sensor_timestamp_ns = now - exposure_ns;
      r.completion.exposure_us = r.controls.exposure_us;
      r.completion.analogue_gain = r.controls.analogue_gain;
      r.queued = false;
      auto handler = handler_;
      delivering_ = true;
      lock.unlock();
      if (handler) handler(index);
      lock.lock();
      delivering_ = false;
      cv_.notify_all();
    }
  }

  std::shared_ptr<State> s_;
  LibcameraStream stream_;
  std::vector<Request> requests_;
  std::multimap<int64_t, int> pending_;  // due time -> request
  std::function<void(int)> handler_;
  uint32_t sequence_ = 0;
  bool running_ = false, released_ = false, quit_ = false, delivering_ = false;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::thread worker_;
};

class FakeLibcamera : public LibcameraIo {
 public:
  std::vector<LibcameraCameraInfo> cameras = {{"/base/soc/i2c0mux/i2c@1/imx477@1a", "imx477"},
                                              {"\\_SB_.PCI0.XHC_.RHUB.HS05-5:1.0-0c45:6366", "USB Camera"}};
  std::shared_ptr<FakeLibcameraDevice::State> state = std::make_shared<FakeLibcameraDevice::State>();
  std::set<std::string> acquired;
  bool manager_fails = false;

  std::vector<LibcameraCameraInfo> ListCameras(std::string* why) override {
    if (manager_fails) {
      if (why) *why = "libcamera CameraManager did not start (error -19)";
      return {};
    }
    return cameras;
  }
  std::unique_ptr<LibcameraDevice> Acquire(const std::string& id, std::string* why) override {
    if (!acquired.insert(id).second) {
      *why = "in use by another process";
      return nullptr;
    }
    return std::make_unique<FakeLibcameraDevice>(state);
  }
};

const std::string kImx477 = "/base/soc/i2c0mux/i2c@1/imx477@1a";

CameraSettings Bgr(int w = 96, int h = 64) {
  CameraSettings s;
  s.width = w;
  s.height = h;
  s.pixel_format = PixelFormat::kBgr8;
  s.exposure_us = 3000;
  s.gain_db = 6.0;
  return s;
}

using hs::testing::InputErrorMessage;

TEST(LibcameraBackend, EnumeratesAndOpensByIdWithErrorsNamingTheCamera) {
  auto fake = std::make_shared<FakeLibcamera>();
  LibcameraBackend backend(fake);
  const auto list = backend.Enumerate();
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[0].backend, "libcamera");
  EXPECT_EQ(list[0].address, kImx477);
  EXPECT_EQ(list[0].model, "imx477");
  const std::string unknown = InputErrorMessage([&] { backend.Open("/base/imx219@10"); });
  EXPECT_NE(unknown.find("imx219@10': not found"), std::string::npos) << unknown;
  EXPECT_NE(unknown.find(kImx477), std::string::npos) << unknown;  // lists what there is
  auto cam = backend.Open(kImx477);
  const std::string busy = InputErrorMessage([&] { backend.Open(kImx477); });
  EXPECT_NE(busy.find("in use by another process"), std::string::npos) << busy;
  fake->manager_fails = true;
  EXPECT_TRUE(backend.Enumerate().empty());
  const std::string down = InputErrorMessage([&] { backend.Open(kImx477); });
  EXPECT_NE(down.find("CameraManager did not start"), std::string::npos) << down;
}

TEST(LibcameraBackend, TriggeredRequestsDeliverFramesWithControlsAndTimestamps) {
  auto fake = std::make_shared<FakeLibcamera>();
  LibcameraBackend backend(fake);
  auto cam = backend.Open(kImx477);
  cam->SetLabel("cam07");
  cam->Configure(Bgr());
  EXPECT_EQ(cam->Settings().width, 96);
  cam->Start();
  uint64_t last = 0;
  for (int k = 0; k < 6; ++k) {  // more triggers than requests: each request is reused
    const TriggerStamp t = cam->Trigger();
    GrabResult r = cam->Grab(milliseconds(500));
    ASSERT_TRUE(r.ok()) << r.reason;
    const Frame& f = r.frame;
    EXPECT_EQ(f.camera_id, "cam07");
    ASSERT_EQ(f.image.type(), CV_8UC3);
    ASSERT_EQ(f.image.cols, 96);
    ASSERT_EQ(f.image.rows, 64);
    if (k > 0) {
      EXPECT_EQ(f.sequence, last + 1);
    }
    last = f.sequence;
    bool same = true;  // row padding skipped: the pixels are the sensor's
    for (int y = 0; y < 64; ++y)
      for (int x = 0; x < 96 * 3; ++x)
        same &= f.image.ptr<uint8_t>(y)[x] == FakeLibcameraDevice::Pixel(x, y, static_cast<uint32_t>(f.sequence));
    EXPECT_TRUE(same);
    EXPECT_EQ(f.trigger_time_ns, t.host_time_ns);
    EXPECT_GE(f.TriggerToExposureNs(), 1'000'000);  // the fake's latency, from its SensorTimestamp
    EXPECT_LT(f.TriggerToExposureNs(), 200'000'000);
    EXPECT_DOUBLE_EQ(f.exposure_us, 3000);
    EXPECT_NEAR(f.gain_db, 6.0, 1e-4);
  }
  {
    std::lock_guard lock(fake->state->mutex);
    EXPECT_EQ(fake->state->last_controls.exposure_us, 3000);
    EXPECT_NEAR(fake->state->last_controls.analogue_gain, 1.9953, 1e-3);  // 6 dB
    EXPECT_FALSE(fake->state->last_controls.auto_white_balance);
  }
  cam->Close();
  EXPECT_EQ(fake->state->releases.load(), 1);
  EXPECT_EQ(fake->state->stops.load(), 1);
  const std::string closed = InputErrorMessage([&] { cam->Trigger(); });
  EXPECT_NE(closed.find("camera cam07 (libcamera " + kImx477 + "): camera is closed"), std::string::npos) << closed;
}

TEST(LibcameraBackend, WithoutSensorTimestampTheBufferTimestampIsUsed) {
  auto fake = std::make_shared<FakeLibcamera>();
  fake->state->sensor_timestamps = false;
  LibcameraBackend backend(fake);
  auto cam = backend.Open(kImx477);
  cam->Configure(Bgr());
  cam->Start();
  cam->Trigger();
  GrabResult r = cam->Grab(milliseconds(500));
  ASSERT_TRUE(r.ok()) << r.reason;
  EXPECT_EQ(r.frame.exposure_start_ns, r.frame.device_timestamp_ns);
  EXPECT_GE(r.frame.TriggerToExposureNs(), 1'000'000 + 3'000'000);  // end of exposure: later than the start
}

TEST(LibcameraBackend, ConfigurationTheCameraAdjustsIsRefusedNamingBoth) {
  auto fake = std::make_shared<FakeLibcamera>();
  fake->state->formats = {{PixelFormat::kBgr8, "RGB888"}, {PixelFormat::kBayerRG8, "SRGGB8"}};
  fake->state->max_width = 64;
  LibcameraBackend backend(fake);
  auto cam = backend.Open(kImx477);
  CameraSettings mono = Bgr(32, 32);
  mono.pixel_format = PixelFormat::kMono8;
  const std::string format = InputErrorMessage([&] { cam->Configure(mono); });
  EXPECT_NE(format.find("asked for Mono8, camera offers RGB888"), std::string::npos) << format;
  CameraSettings deep = Bgr(32, 32);
  deep.pixel_format = PixelFormat::kMono16;
  const std::string mono16 = InputErrorMessage([&] { cam->Configure(deep); });
  EXPECT_NE(mono16.find("Mono16 is not supported"), std::string::npos) << mono16;
  const std::string size = InputErrorMessage([&] { cam->Configure(Bgr(96, 64)); });
  EXPECT_NE(size.find("asked for 96x64, camera offers 64x64"), std::string::npos) << size;
  const std::string start = InputErrorMessage([&] { cam->Start(); });
  EXPECT_NE(start.find("start before Configure()"), std::string::npos) << start;
  CameraSettings bayer = Bgr(64, 48);
  bayer.pixel_format = PixelFormat::kBayerRG8;
  cam->Configure(bayer);
  cam->Start();
  const std::string streaming = InputErrorMessage([&] { cam->Configure(bayer); });
  EXPECT_NE(streaming.find("configure while streaming"), std::string::npos) << streaming;
  cam->Trigger();
  GrabResult r = cam->Grab(milliseconds(500));
  ASSERT_TRUE(r.ok()) << r.reason;
  EXPECT_EQ(r.frame.image.type(), CV_8UC1);
  EXPECT_EQ(r.frame.pixel_format, PixelFormat::kBayerRG8);
}

TEST(LibcameraBackend, DamagedAndShortFramesAreCorruptAndStreamingGoesOn) {
  auto fake = std::make_shared<FakeLibcamera>();
  fake->state->damaged = {0};
  fake->state->short_frames = {1};
  LibcameraBackend backend(fake);
  auto cam = backend.Open(kImx477);
  cam->Configure(Bgr());
  cam->Start();
  cam->Trigger();
  GrabResult r = cam->Grab(milliseconds(500));
  EXPECT_EQ(r.status, GrabStatus::kCorrupt);
  EXPECT_NE(r.reason.find("frame 0 is damaged"), std::string::npos) << r.reason;
  cam->Trigger();
  r = cam->Grab(milliseconds(500));
  EXPECT_EQ(r.status, GrabStatus::kCorrupt);
  EXPECT_NE(r.reason.find("frame 1 is short"), std::string::npos) << r.reason;
  cam->Trigger();
  r = cam->Grab(milliseconds(500));
  ASSERT_TRUE(r.ok()) << r.reason;
  EXPECT_EQ(r.frame.sequence, 2u);
}

TEST(LibcameraBackend, ACameraThatStopsAnsweringTimesOutAndLateFramesAreNotMistakenForNewOnes) {
  auto fake = std::make_shared<FakeLibcamera>();
  LibcameraBackend backend(fake);
  auto cam = backend.Open(kImx477);
  cam->Configure(Bgr());
  cam->Start();
  fake->state->stalled = true;
  cam->Trigger();
  GrabResult r = cam->Grab(milliseconds(30));
  EXPECT_EQ(r.status, GrabStatus::kTimeout);
  EXPECT_NE(r.reason.find("no frame within 30 ms"), std::string::npos) << r.reason;
  // The stalled request completes late; the next trigger drops it as stale
  // and the frame returned is the new one.
  fake->state->stalled = false;
  std::this_thread::sleep_for(milliseconds(30));
  cam->Trigger();
  r = cam->Grab(milliseconds(500));
  ASSERT_TRUE(r.ok()) << r.reason;
  EXPECT_EQ(r.frame.sequence, 1u);
  // All requests in flight and none completing: a clear error, not a hang.
  fake->state->stalled = true;
  std::string full;
  for (int k = 0; k < 8 && full.empty(); ++k) {
    try {
      cam->Trigger();
    } catch (const InputError& e) {
      full = e.what();
    }
  }
  EXPECT_NE(full.find("all requests are in flight (camera not answering)"), std::string::npos) << full;
  // Stop cancels the requests still queued; the camera starts again cleanly.
  cam->Stop();
  EXPECT_EQ(fake->state->stops.load(), 1);
  fake->state->stalled = false;
  cam->Start();
  cam->Trigger();
  r = cam->Grab(milliseconds(500));
  ASSERT_TRUE(r.ok()) << r.reason;
  EXPECT_EQ(fake->state->allocations.load(), 2);
}

TEST(LibcameraBackend, ARigOfLibcameraCamerasCapturesOneSynchronisedSet) {
  auto fake = std::make_shared<FakeLibcamera>();
  BackendRegistry registry;
  registry.Register("libcamera", [fake] { return std::make_unique<LibcameraBackend>(fake); });
  const RigConfig config = ParseRigConfig(
      "id: pi-rig\ncalibration_id: cal-7\n"
      "defaults: {backend: libcamera, width: 64, height: 48, pixel_format: Mono8, exposure_us: 2000}\n"
      "cameras:\n"
      "  - {id: left, address: \"" + kImx477 + "\"}\n"
      // A UVC camera's id has backslashes: single quotes keep YAML from reading escapes.
      "  - {id: right, address: '" + fake->cameras[1].id + "'}\n"
      "  - {id: spare, address: /base/imx708@1a}\n",
      "pi-rig.yaml");
  Rig rig(config, registry);
  const auto failures = rig.OpenFailures();
  ASSERT_EQ(failures.size(), 1u) << failures[0].first << ": " << failures[0].second;
  EXPECT_EQ(failures[0].first, "spare");
  EXPECT_NE(failures[0].second.find("not found"), std::string::npos) << failures[0].second;
  const RigCaptureResult shot = rig.Capture();
  ASSERT_EQ(shot.NumOk(), 2) << shot.FailureSummary();
  EXPECT_EQ(shot.cameras[0].frame.camera_id, "left");
  EXPECT_EQ(shot.cameras[1].frame.image.cols, 64);
  EXPECT_GE(shot.cameras[0].trigger_to_exposure_ns, 1'000'000);
  EXPECT_GE(shot.sync_skew_ns, 0);
  EXPECT_LT(shot.sync_skew_ns, 100'000'000);
  EXPECT_EQ(shot.FailedIds(), std::vector<std::string>{"spare"});
}

// libcamera on this machine: without cameras the manager enumerates none and
// opening fails cleanly; with one, three frames are captured.
TEST(LibcameraBackend, SystemEnumerationWorksWithoutCameras) {
  LibcameraBackend backend;
  const auto cameras = backend.Enumerate();
  for (const auto& c : cameras) {
    EXPECT_EQ(c.backend, "libcamera");
    EXPECT_FALSE(c.id.empty());
  }
  if (!cameras.empty()) GTEST_SKIP() << cameras.size() << " real camera(s) present; the no-camera case is not testable here";
  const std::string message = InputErrorMessage([&] { backend.Open("/base/soc/i2c0mux/i2c@1/imx219@10"); });
  EXPECT_NE(message.find("imx219"), std::string::npos) << message;
  EXPECT_TRUE(backend.Enumerate().empty());  // a second call reuses the one CameraManager
}

TEST(LibcameraBackend, CapturesFromARealCameraWhenPresent) {
  LibcameraBackend backend;
  const auto cameras = backend.Enumerate();
  if (cameras.empty()) GTEST_SKIP() << "no libcamera camera on this machine";
  auto cam = backend.Open(cameras[0].address);
  CameraSettings s;
  s.pixel_format = PixelFormat::kBgr8;
  s.exposure_us = 10000;
  cam->Configure(s);
  cam->Start();
  for (int i = 0; i < 3; ++i) {
    cam->Trigger();
    GrabResult r = cam->Grab(std::chrono::milliseconds(2000));
    ASSERT_TRUE(r.ok()) << r.reason;
    EXPECT_EQ(r.frame.image.cols, cam->Settings().width);
    EXPECT_GT(r.frame.exposure_start_ns, 0);
  }
}

}  // namespace
}  // namespace hs::capture
