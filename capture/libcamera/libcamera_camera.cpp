#include "capture/libcamera/libcamera_camera.h"

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <mutex>

#include "capture/libcamera/libcamera_io.h"
#include "core/error.h"

namespace hs::capture {

namespace {

// One Request per buffer: Trigger() takes a free request and queues it, the
// completion handler (libcamera's thread) moves it to done_, Grab() reads it
// and frees it again.
class LibcameraCamera : public Camera {
 public:
  LibcameraCamera(std::unique_ptr<LibcameraDevice> device, CameraInfo info) : device_(std::move(device)), info_(std::move(info)) {
    device_->OnRequestCompleted([this](int request) { OnRequestCompleted(request); });
  }
  ~LibcameraCamera() override { Close(); }

  const CameraInfo& Info() const override { return info_; }

  void Configure(const CameraSettings& requested) override {
    Require();
    if (started_) throw InputError(who() + ": configure while streaming; call Stop() first");
    requested.Check(Label() + " (libcamera " + info_.address + ")");
    if (requested.pixel_format == PixelFormat::kMono16)
      throw InputError(Concat(who(), ": pixel format ", ToString(requested.pixel_format), " is not supported by this backend"));
    LibcameraStream wanted;
    wanted.pixel_format = requested.pixel_format;
    wanted.width = requested.width;
    wanted.height = requested.height;
    wanted.buffer_count = 2;
    std::string why;
    const std::optional<LibcameraStream> got = device_->Configure(wanted, &why);
    if (!got) throw InputError(Concat(who(), ": ", why));
    if (got->pixel_format != requested.pixel_format)
      throw InputError(Concat(who(), ": asked for ", ToString(requested.pixel_format), ", camera offers ", got->format_name));
    if (requested.width > 0 && (got->width != requested.width || got->height != requested.height))
      throw InputError(Concat(who(), ": asked for ", requested.width, "x", requested.height, ", camera offers ", got->width,
                              "x", got->height));
    if (got->stride < static_cast<unsigned>(got->width * BytesPerPixel(requested.pixel_format)))
      throw InputError(Concat(who(), ": row stride ", got->stride, " is shorter than a row of ", got->width, " pixels"));
    settings_ = requested;
    settings_.width = got->width;
    settings_.height = got->height;
    stride_ = got->stride;
    configured_ = true;
  }

  CameraSettings Settings() const override { return settings_; }

  void Start() override {
    Require();
    if (started_) return;
    if (!configured_) throw InputError(who() + ": start before Configure()");
    const int n = device_->AllocateRequests();
    if (n <= 0) throw InputError(Concat(who(), ": cannot allocate frame buffers (error ", n, ")"));
    {
      std::lock_guard lock(mutex_);
      free_.clear();
      done_.clear();
      for (int i = 0; i < n; ++i) free_.push_back(i);
    }
    if (const int r = device_->Start(); r < 0) {
      device_->FreeRequests();
      throw InputError(Concat(who(), ": start failed (error ", r, ")"));
    }
    started_ = true;
  }

  void Stop() override {
    if (!started_) return;
    device_->Stop();  // completes the requests still in flight, as cancelled
    started_ = false;
    {
      std::lock_guard lock(mutex_);
      done_.clear();
      free_.clear();
    }
    device_->FreeRequests();
  }

  TriggerStamp Trigger() override {
    Require();
    if (!started_) throw InputError(who() + ": trigger before Start()");
    int request = -1;
    {
      std::lock_guard lock(mutex_);
      while (!done_.empty()) {  // frames of earlier, timed-out triggers are stale
        free_.push_back(done_.front());
        done_.pop_front();
      }
      if (free_.empty()) throw InputError(who() + ": all requests are in flight (camera not answering)");
      request = free_.front();
      free_.pop_front();
    }
    LibcameraControls controls;
    controls.exposure_us = static_cast<int32_t>(std::lround(settings_.exposure_us));
    controls.analogue_gain = static_cast<float>(std::pow(10.0, settings_.gain_db / 20.0));
    controls.auto_white_balance = settings_.white_balance.automatic;
    last_trigger_ns_ = HostClockNs();
    if (const int r = device_->Queue(request, controls); r < 0) {
      std::lock_guard lock(mutex_);
      free_.push_back(request);
      throw InputError(Concat(who(), ": queueRequest failed (error ", r, ")"));
    }
    return {last_trigger_ns_};
  }

  GrabResult Grab(std::chrono::milliseconds timeout) override {
    if (!started_) return GrabResult::Fail(GrabStatus::kError, who() + ": grab before Start()");
    int request = -1;
    {
      std::unique_lock lock(mutex_);
      if (!cv_.wait_for(lock, timeout, [&] { return !done_.empty(); }))
        return GrabResult::Fail(GrabStatus::kTimeout, Concat(who(), ": no frame within ", timeout.count(), " ms"));
      request = done_.front();
      done_.pop_front();
    }
    GrabResult r = Convert(request);
    std::lock_guard lock(mutex_);
    free_.push_back(request);
    return r;
  }

  void Close() override {
    if (!device_) return;
    Stop();
    device_->OnRequestCompleted(nullptr);
    device_->Release();
    device_.reset();
  }

 private:
  void Require() const {
    if (!device_) throw InputError(who() + ": camera is closed");
  }

  void OnRequestCompleted(int request) {
    std::lock_guard lock(mutex_);
    done_.push_back(request);
    cv_.notify_all();
  }

  GrabResult Convert(int request) {
    const LibcameraCompletion c = device_->Completion(request);
    if (c.cancelled) return GrabResult::Fail(GrabStatus::kCorrupt, who() + ": request was cancelled");
    if (!c.frame_ok) return GrabResult::Fail(GrabStatus::kCorrupt, Concat(who(), ": frame ", c.sequence, " is damaged"));
    const size_t need = static_cast<size_t>(stride_) * settings_.height;
    if (c.bytes_used && *c.bytes_used < need)
      return GrabResult::Fail(GrabStatus::kCorrupt,
                              Concat(who(), ": frame ", c.sequence, " is short (", *c.bytes_used, " of ", need, " bytes)"));
    cv::Mat image;
    bool short_plane = false;
    const bool mapped = device_->ReadPlane(request, [&](const uint8_t* data, size_t length) {
      if (length < need) {
        short_plane = true;
        return;
      }
      image = cv::Mat(settings_.height, settings_.width, CvTypeOf(settings_.pixel_format), const_cast<uint8_t*>(data), stride_)
                  .clone();
    });
    if (!mapped) return GrabResult::Fail(GrabStatus::kError, who() + ": cannot map the frame buffer");
    if (short_plane) return GrabResult::Fail(GrabStatus::kCorrupt, Concat(who(), ": frame ", c.sequence, " has a short buffer"));

    Frame f;
    f.camera_id = Label();
    f.serial = info_.serial;
    f.image = std::move(image);
    f.pixel_format = settings_.pixel_format;
    f.sequence = c.sequence;
    f.trigger_time_ns = last_trigger_ns_;
    f.device_timestamp_ns = c.sensor_timestamp_ns.value_or(static_cast<int64_t>(c.timestamp_ns));
    f.exposure_start_ns = f.device_timestamp_ns;
    f.exposure_us = c.exposure_us ? *c.exposure_us : settings_.exposure_us;
    f.gain_db = c.analogue_gain && *c.analogue_gain > 0 ? 20.0 * std::log10(*c.analogue_gain) : settings_.gain_db;
    return GrabResult::Ok(std::move(f));
  }

  std::string who() const { return "camera " + Label() + " (libcamera " + info_.address + ")"; }

  std::unique_ptr<LibcameraDevice> device_;
  CameraInfo info_;
  std::deque<int> free_, done_;
  std::mutex mutex_;
  std::condition_variable cv_;
  CameraSettings settings_;
  unsigned stride_ = 0;
  bool configured_ = false, started_ = false;
  int64_t last_trigger_ns_ = -1;
};

CameraInfo InfoOf(const LibcameraCameraInfo& camera) {
  return CameraInfo{"libcamera", camera.id, camera.id, "", camera.model, ""};
}

}  // namespace

LibcameraBackend::LibcameraBackend(std::shared_ptr<LibcameraIo> io) : io_(io ? std::move(io) : SystemLibcameraIo()) {}

std::vector<CameraInfo> LibcameraBackend::Enumerate() {
  std::vector<CameraInfo> list;
  for (const auto& camera : io_->ListCameras(nullptr)) list.push_back(InfoOf(camera));
  return list;
}

std::unique_ptr<Camera> LibcameraBackend::Open(const std::string& address) {
  std::string why;
  const auto cameras = io_->ListCameras(&why);
  if (!why.empty()) throw InputError(Concat("libcamera camera '", address, "': ", why));
  const auto it = std::find_if(cameras.begin(), cameras.end(), [&](const auto& c) { return c.id == address; });
  if (it == cameras.end()) {
    std::string ids;
    for (const auto& c : cameras) ids += (ids.empty() ? "" : ", ") + c.id;
    throw InputError(Concat("libcamera camera '", address, "': not found (cameras: ", ids.empty() ? "none" : ids, ")"));
  }
  std::unique_ptr<LibcameraDevice> device = io_->Acquire(address, &why);
  if (!device) throw InputError(Concat("libcamera camera '", address, "': ", why));
  return std::make_unique<LibcameraCamera>(std::move(device), InfoOf(*it));
}

}  // namespace hs::capture
