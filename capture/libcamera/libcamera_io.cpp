#include "capture/libcamera/libcamera_io.h"

#include <sys/mman.h>

#include <cstdlib>
#include <libcamera/libcamera.h>
#include <mutex>

#include "core/error.h"

namespace hs::capture {

namespace lc = libcamera;

namespace {

std::optional<lc::PixelFormat> ToLibcamera(PixelFormat f) {
  switch (f) {
    case PixelFormat::kMono8: return lc::formats::R8;
    case PixelFormat::kBgr8: return lc::formats::RGB888;  // memory order B, G, R
    case PixelFormat::kBayerRG8: return lc::formats::SRGGB8;
    case PixelFormat::kBayerBG8: return lc::formats::SBGGR8;
    case PixelFormat::kBayerGB8: return lc::formats::SGBRG8;
    case PixelFormat::kBayerGR8: return lc::formats::SGRBG8;
    case PixelFormat::kMono16: return std::nullopt;
  }
  return std::nullopt;
}

std::optional<PixelFormat> FromLibcamera(const lc::PixelFormat& f) {
  for (PixelFormat p : {PixelFormat::kMono8, PixelFormat::kBgr8, PixelFormat::kBayerRG8, PixelFormat::kBayerBG8,
                        PixelFormat::kBayerGB8, PixelFormat::kBayerGR8})
    if (ToLibcamera(p) == f) return p;
  return std::nullopt;
}

class SystemDevice : public LibcameraDevice {
 public:
  explicit SystemDevice(std::shared_ptr<lc::Camera> camera) : camera_(std::move(camera)) {
    camera_->requestCompleted.connect(this, &SystemDevice::Completed);
  }
  ~SystemDevice() override { Release(); }

  std::optional<LibcameraStream> Configure(const LibcameraStream& wanted, std::string* why) override {
    config_ = camera_->generateConfiguration({lc::StreamRole::StillCapture});
    if (!config_ || config_->empty()) return Fail(why, "cannot generate a still-capture configuration");
    lc::StreamConfiguration& sc = config_->at(0);
    if (wanted.pixel_format) {
      const auto format = ToLibcamera(*wanted.pixel_format);
      if (!format) return Fail(why, Concat("pixel format ", ToString(*wanted.pixel_format), " has no libcamera equivalent"));
      sc.pixelFormat = *format;
    }
    if (wanted.width > 0) sc.size = lc::Size(wanted.width, wanted.height);
    sc.bufferCount = std::max(sc.bufferCount, wanted.buffer_count);
    if (config_->validate() == lc::CameraConfiguration::Invalid) return Fail(why, "configuration is invalid");
    if (camera_->configure(config_.get()) < 0) return Fail(why, "configure failed");
    LibcameraStream got;
    got.pixel_format = FromLibcamera(sc.pixelFormat);
    got.format_name = sc.pixelFormat.toString();
    got.width = static_cast<int>(sc.size.width);
    got.height = static_cast<int>(sc.size.height);
    got.stride = sc.stride;
    got.buffer_count = sc.bufferCount;
    return got;
  }

  int AllocateRequests() override {
    FreeRequests();
    lc::Stream* stream = config_ ? config_->at(0).stream() : nullptr;
    if (!stream) return -EINVAL;
    allocator_ = std::make_unique<lc::FrameBufferAllocator>(camera_);
    if (const int r = allocator_->allocate(stream); r < 0) return r;
    for (const auto& buffer : allocator_->buffers(stream)) {
      std::unique_ptr<lc::Request> request = camera_->createRequest(requests_.size());
      if (!request) return -ENOMEM;
      if (const int r = request->addBuffer(stream, buffer.get()); r < 0) return r;
      requests_.push_back(std::move(request));
    }
    return static_cast<int>(requests_.size());
  }

  void FreeRequests() override {
    requests_.clear();
    allocator_.reset();
  }

  void OnRequestCompleted(std::function<void(int)> handler) override {
    std::lock_guard lock(mutex_);
    handler_ = std::move(handler);
  }

  int Start() override { return camera_->start(); }
  void Stop() override { camera_->stop(); }

  int Queue(int request, const LibcameraControls& c) override {
    lc::Request& r = *requests_.at(request);
    r.reuse(lc::Request::ReuseBuffers);
    r.controls().set(lc::controls::AeEnable, false);
    r.controls().set(lc::controls::ExposureTime, c.exposure_us);
    r.controls().set(lc::controls::AnalogueGain, c.analogue_gain);
    r.controls().set(lc::controls::AwbEnable, c.auto_white_balance);
    return camera_->queueRequest(&r);
  }

  LibcameraCompletion Completion(int request) override {
    lc::Request& r = *requests_.at(request);
    LibcameraCompletion c;
    c.cancelled = r.status() == lc::Request::RequestCancelled;
    const lc::FrameBuffer* buffer = r.buffers().begin()->second;
    const lc::FrameMetadata& md = buffer->metadata();
    c.frame_ok = md.status == lc::FrameMetadata::FrameSuccess && !buffer->planes().empty();
    c.sequence = md.sequence;
    c.timestamp_ns = md.timestamp;
    if (!md.planes().empty()) c.bytes_used = md.planes()[0].bytesused;
    if (auto v = r.metadata().get(lc::controls::SensorTimestamp)) c.sensor_timestamp_ns = *v;
    if (auto v = r.metadata().get(lc::controls::ExposureTime)) c.exposure_us = *v;
    if (auto v = r.metadata().get(lc::controls::AnalogueGain)) c.analogue_gain = *v;
    return c;
  }

  bool ReadPlane(int request, const std::function<void(const uint8_t*, size_t)>& use) override {
    const lc::FrameBuffer* buffer = requests_.at(request)->buffers().begin()->second;
    if (buffer->planes().empty()) return false;
    const lc::FrameBuffer::Plane& plane = buffer->planes()[0];
    void* map = mmap(nullptr, plane.offset + plane.length, PROT_READ, MAP_SHARED, plane.fd.get(), 0);
    if (map == MAP_FAILED) return false;
    use(static_cast<const uint8_t*>(map) + plane.offset, plane.length);
    munmap(map, plane.offset + plane.length);
    return true;
  }

  void Release() override {
    if (!camera_) return;
    camera_->stop();
    FreeRequests();
    camera_->requestCompleted.disconnect(this);
    camera_->release();
    camera_.reset();
  }

 private:
  static std::nullopt_t Fail(std::string* why, std::string message) {
    if (why) *why = std::move(message);
    return std::nullopt;
  }

  void Completed(lc::Request* request) {
    std::lock_guard lock(mutex_);
    if (handler_) handler_(static_cast<int>(request->cookie()));
  }

  std::shared_ptr<lc::Camera> camera_;
  std::unique_ptr<lc::CameraConfiguration> config_;
  std::unique_ptr<lc::FrameBufferAllocator> allocator_;
  std::vector<std::unique_ptr<lc::Request>> requests_;
  std::mutex mutex_;
  std::function<void(int)> handler_;
};

class SystemIo : public LibcameraIo {
 public:
  std::vector<LibcameraCameraInfo> ListCameras(std::string* why) override {
    std::vector<LibcameraCameraInfo> list;
    lc::CameraManager* manager = Manager(why);
    if (!manager) return list;
    for (const auto& camera : manager->cameras()) {
      LibcameraCameraInfo info{camera->id(), ""};
      if (auto model = camera->properties().get(lc::properties::Model)) info.model = *model;
      list.push_back(std::move(info));
    }
    return list;
  }

  std::unique_ptr<LibcameraDevice> Acquire(const std::string& id, std::string* why) override {
    lc::CameraManager* manager = Manager(why);
    if (!manager) return nullptr;
    std::shared_ptr<lc::Camera> camera = manager->get(id);
    if (!camera) {
      if (why) *why = "not found";
      return nullptr;
    }
    if (camera->acquire() < 0) {
      if (why) *why = "in use by another process";
      return nullptr;
    }
    return std::make_unique<SystemDevice>(std::move(camera));
  }

 private:
  // libcamera allows one CameraManager per process; it lives until exit.
  static lc::CameraManager* Manager(std::string* why) {
    static std::mutex mutex;
    static std::unique_ptr<lc::CameraManager> manager;
    static int status = 1;  // 1: not started yet
    std::lock_guard lock(mutex);
    if (status == 1) {
      // libcamera logs INFO/WARN lines to stderr by default; keep errors only
      // unless the user asked for more.
      setenv("LIBCAMERA_LOG_LEVELS", "*:ERROR", /*overwrite=*/0);
      manager = std::make_unique<lc::CameraManager>();
      status = manager->start();
      if (status != 0) manager.reset();
    }
    if (status != 0 && why) *why = Concat("libcamera CameraManager did not start (error ", status, ")");
    return manager.get();
  }
};

}  // namespace

std::shared_ptr<LibcameraIo> SystemLibcameraIo() {
  static const auto io = std::make_shared<SystemIo>();
  return io;
}

}  // namespace hs::capture
