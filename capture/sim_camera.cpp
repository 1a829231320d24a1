#include "capture/sim_camera.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <thread>

#include "core/error.h"

namespace hs::capture {

namespace {

uint64_t Fnv1a(const std::string& s, uint64_t h = 1469598103934665603ULL) {
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ULL;
  return h;
}

void SleepUntilNs(int64_t t_ns) {
  const int64_t now = HostClockNs();
  if (t_ns > now) std::this_thread::sleep_for(std::chrono::nanoseconds(t_ns - now));
}

class SimCamera : public Camera {
 public:
  SimCamera(CameraInfo info, SimFaults faults, const SimBackendOptions& options, std::shared_ptr<FrameSource> source,
            std::shared_ptr<SimTriggerLine> line)
      : info_(std::move(info)), faults_(faults), options_(options), source_(std::move(source)), line_(std::move(line)) {
    settings_.width = options_.default_width;
    settings_.height = options_.default_height;
  }

  const CameraInfo& Info() const override { return info_; }

  void Configure(const CameraSettings& settings) override {
    if (!open_) throw InputError(Concat("camera ", Label(), ": configure on a closed camera"));
    if (started_) throw InputError(Concat("camera ", Label(), ": configure while streaming; call Stop() first"));
    settings.Check(Label());
    CameraSettings s = settings;
    if (s.width == 0) {
      s.width = settings_.width;
      s.height = settings_.height;
    }
    if (s.width > options_.sensor_width || s.height > options_.sensor_height)
      throw InputError(Concat("camera ", Label(), ": resolution ", s.width, "x", s.height, " exceeds the sensor (",
                              options_.sensor_width, "x", options_.sensor_height, ")"));
    settings_ = s;
  }

  CameraSettings Settings() const override { return settings_; }

  void Start() override {
    if (!open_) throw InputError(Concat("camera ", Label(), ": start on a closed camera"));
    started_ = true;
  }
  void Stop() override {
    started_ = false;
    pending_ = false;
  }

  // Software mode: the trigger itself. Hardware mode: arms the camera for the
  // line's next edge (the host time is only recorded).
  TriggerStamp Trigger() override {
    TriggerStamp t{HostClockNs()};
    last_trigger_ns_ = t.host_time_ns;
    armed_edge_ = line_->EdgeCount() + 1;
    pending_ = true;
    return t;
  }

  GrabResult Grab(std::chrono::milliseconds timeout) override {
    const int64_t start = HostClockNs();
    const int64_t deadline = start + std::chrono::duration_cast<std::chrono::nanoseconds>(timeout).count();
    const std::string who = "camera " + Label() + " (sim " + info_.id + ")";
    if (!started_) return GrabResult::Fail(GrabStatus::kError, who + ": grab before Start()");
    const bool free_run = settings_.trigger_mode == TriggerMode::kFreeRun;
    auto timed_out = [&](const std::string& why) {
      SleepUntilNs(deadline);
      return GrabResult::Fail(GrabStatus::kTimeout,
                              Concat(who, ": no frame within ", timeout.count(), " ms (", why, ")"));
    };
    if (!pending_ && !free_run)
      return timed_out(settings_.trigger_mode == TriggerMode::kHardware
                           ? "the camera was not armed for the trigger line: no Trigger() before the grab"
                           : "no trigger was sent");
    pending_ = false;
    ++grabs_;
    if (faults_.never_answer) return timed_out("camera does not answer");
    if (grabs_ <= faults_.fail_first) return timed_out("camera does not answer");

    int64_t trigger = free_run ? start : last_trigger_ns_;
    const double latency_ms = faults_.latency_ms + faults_.jitter_ms * Uniform("#");
    int64_t input_delay_ns = 0;  // hardware mode: the trigger input's delay after the edge
    if (settings_.trigger_mode == TriggerMode::kHardware) {
      // The frame comes from the first edge of the line after the camera was armed.
      if (faults_.miss_edge)
        return timed_out(Concat("no edge of the hardware trigger line reached the camera's trigger input; edge ",
                                armed_edge_, " was awaited"));
      const std::optional<int64_t> edge = line_->WaitForEdge(armed_edge_, deadline);
      if (!edge)
        return timed_out(Concat("hardware trigger: no edge of the trigger line came after the camera was armed "
                                "(awaited edge ", armed_edge_, ")"));
      trigger = *edge;
      input_delay_ns = std::llround((faults_.line_delay_us + faults_.line_jitter_us * Uniform("#line#")) * 1e3);
    }
    const int64_t exposure_start = trigger + static_cast<int64_t>(latency_ms * 1e6) + input_delay_ns;
    const int64_t exposure_end = exposure_start + static_cast<int64_t>(settings_.exposure_us * 1e3);
    if (exposure_end > deadline) return timed_out(Concat("frame would arrive ", (exposure_end - start) / 1e6, " ms after the grab started"));

    FrameRequest request{Label(), info_.id, settings_, sequence_, free_run ? -1 : trigger, exposure_start};
    cv::Mat image;
    std::error_code ec;
    if (!faults_.lens_cap.empty() && std::filesystem::exists(faults_.lens_cap, ec)) {
      image = cv::Mat::zeros(settings_.height, settings_.width, CvTypeOf(settings_.pixel_format));
    } else {
      try {
        image = source_->Render(request);
      } catch (const std::exception& e) {
        return GrabResult::Fail(GrabStatus::kError, who + ": frame source failed: " + e.what());
      }
    }
    SleepUntilNs(exposure_end);  // the frame cannot be read out before the exposure ends
    ++sequence_;

    // Transport: a corrupt transfer loses the tail of the payload, as GigE
    // Vision does with missing packets; the receiver sees a short frame.
    if (faults_.corrupt_first < 0 || static_cast<int64_t>(sequence_) <= faults_.corrupt_first)
      image = image.rowRange(0, image.rows / 2).clone();
    const std::string bad = ValidateImage(image, settings_);
    if (!bad.empty()) return GrabResult::Fail(GrabStatus::kCorrupt, who + ": corrupt frame: " + bad);

    Frame frame;
    frame.camera_id = Label();
    frame.serial = info_.serial;
    frame.image = std::move(image);
    frame.pixel_format = settings_.pixel_format;
    frame.sequence = request.sequence;
    frame.trigger_time_ns = request.trigger_time_ns;
    frame.exposure_start_ns = exposure_start;
    frame.device_timestamp_ns = exposure_start;  // the sim's camera clock is the host clock
    frame.exposure_us = settings_.exposure_us;
    frame.gain_db = settings_.gain_db;
    return GrabResult::Ok(std::move(frame));
  }

  void Close() override {
    Stop();
    open_ = false;
  }

 private:
  // A pseudo-random value in [0, 1) of this camera's current frame: a hash of
  // (name, salt, sequence), so timing never depends on threads or the clock.
  double Uniform(const char* salt) const {
    const uint64_t h = Fnv1a(info_.id + salt + std::to_string(sequence_));
    return static_cast<double>(h % 1000003) / 1000003.0;
  }

  CameraInfo info_;
  SimFaults faults_;
  SimBackendOptions options_;
  std::shared_ptr<FrameSource> source_;
  std::shared_ptr<SimTriggerLine> line_;
  CameraSettings settings_;
  bool open_ = true;
  bool started_ = false;
  bool pending_ = false;
  int64_t last_trigger_ns_ = -1;
  uint64_t armed_edge_ = 0;  // hardware mode: the line's edge the armed camera waits for
  uint64_t sequence_ = 0;
  int grabs_ = 0;
};

}  // namespace

cv::Mat TestPatternSource::Render(const FrameRequest& request) {
  const CameraSettings& s = request.settings;
  HS_CHECK(s.width > 0 && s.height > 0, "size ", s.width, "x", s.height);
  const int bw = (s.width + block_px_ - 1) / block_px_;
  const int bh = (s.height + block_px_ - 1) / block_px_;
  cv::Mat blocks(bh, bw, CV_8UC1);
  cv::RNG rng(Fnv1a(request.name) ^ (request.sequence * 0x9E3779B97F4A7C15ULL));
  rng.fill(blocks, cv::RNG::UNIFORM, 28, 229);  // mean 128
  cv::Mat mono;
  cv::resize(blocks, mono, cv::Size(bw * block_px_, bh * block_px_), 0, 0, cv::INTER_NEAREST);
  mono = mono(cv::Rect(0, 0, s.width, s.height));
  // A linear sensor: brightness scales with exposure time and gain (reference 10 ms, 0 dB).
  const double scale = (s.exposure_us / 10000.0) * std::pow(10.0, s.gain_db / 20.0);
  cv::Mat out;
  switch (s.pixel_format) {
    case PixelFormat::kMono16: mono.convertTo(out, CV_16UC1, 256.0 * scale); break;
    case PixelFormat::kBgr8: {
      cv::Mat scaled;
      mono.convertTo(scaled, CV_8UC1, scale);
      cv::Mat channels[3] = {scaled * s.white_balance.blue_gain, scaled, scaled * s.white_balance.red_gain};
      cv::merge(channels, 3, out);
      break;
    }
    default:
      if (scale == 1.0) out = mono.clone();
      else mono.convertTo(out, CV_8UC1, scale);
  }
  return out;
}

SimFaults SimFaults::Parse(const std::string& query, const std::string& address) {
  SimFaults f;
  std::stringstream ss(query);
  std::string item;
  while (std::getline(ss, item, '&')) {
    if (item.empty()) continue;
    const auto eq = item.find('=');
    const std::string key = item.substr(0, eq);
    const std::string value = eq == std::string::npos ? "1" : item.substr(eq + 1);
    auto number = [&]() {
      try {
        size_t used = 0;
        const double v = std::stod(value, &used);
        if (used != value.size() || !std::isfinite(v)) throw std::invalid_argument("x");
        return v;
      } catch (const std::exception&) {
        throw InputError(Concat("sim camera address '", address, "': ", key, "=", value, " is not a number"));
      }
    };
    if (key == "latency_ms") {
      f.latency_ms = number();
      if (f.latency_ms < 0) throw InputError(Concat("sim camera address '", address, "': latency_ms must be >= 0"));
    } else if (key == "jitter_ms") {
      f.jitter_ms = number();
      if (f.jitter_ms < 0) throw InputError(Concat("sim camera address '", address, "': jitter_ms must be >= 0"));
    } else if (key == "line_delay_us") {
      f.line_delay_us = number();
      if (f.line_delay_us < 0) throw InputError(Concat("sim camera address '", address, "': line_delay_us must be >= 0"));
    } else if (key == "line_jitter_us") {
      f.line_jitter_us = number();
      if (f.line_jitter_us < 0) throw InputError(Concat("sim camera address '", address, "': line_jitter_us must be >= 0"));
    } else if (key == "miss_edge") {
      f.miss_edge = number() != 0;
    } else if (key == "never_answer") {
      f.never_answer = number() != 0;
    } else if (key == "fail_first") {
      f.fail_first = static_cast<int>(number());
    } else if (key == "corrupt_first") {
      f.corrupt_first = static_cast<int>(number());
    } else if (key == "fail_open") {
      f.fail_open = number() != 0;
    } else if (key == "lens_cap") {
      if (eq == std::string::npos || value.empty())
        throw InputError(Concat("sim camera address '", address, "': lens_cap needs a file (lens_cap=<path>)"));
      f.lens_cap = value;
    } else {
      throw InputError(Concat("sim camera address '", address, "': unknown option '", key,
                              "' (known: latency_ms, jitter_ms, line_delay_us, line_jitter_us, never_answer, fail_first, "
                              "corrupt_first, miss_edge, fail_open, lens_cap)"));
    }
  }
  return f;
}

void SimBackendOptions::Check() const {
  HS_CHECK(num_listed_cameras >= 0, "num_listed_cameras ", num_listed_cameras);
  HS_CHECK(sensor_width > 0 && sensor_height > 0, "sensor ", sensor_width, "x", sensor_height);
  HS_CHECK(default_width > 0 && default_width <= sensor_width && default_height > 0 && default_height <= sensor_height,
           "default size ", default_width, "x", default_height);
}

SimBackend::SimBackend(SimBackendOptions options, std::shared_ptr<FrameSource> source)
    : options_(options), source_(std::move(source)) {
  options_.Check();
  HS_CHECK(source_ != nullptr);
}

std::vector<CameraInfo> SimBackend::Enumerate() {
  std::vector<CameraInfo> list;
  for (int i = 0; i < options_.num_listed_cameras; ++i) {
    const std::string name = "sim" + std::to_string(i);
    list.push_back({"sim", name, name, "HandStation", "SimCamera", "SIM-" + name});
  }
  return list;
}

std::unique_ptr<Camera> SimBackend::Open(const std::string& address) {
  const auto q = address.find('?');
  const std::string name = address.substr(0, q);
  if (name.empty()) throw InputError(Concat("sim camera address '", address, "': empty camera name"));
  const SimFaults faults = SimFaults::Parse(q == std::string::npos ? "" : address.substr(q + 1), address);
  if (faults.fail_open) throw InputError(Concat("sim camera '", name, "': not reachable (fail_open)"));
  std::shared_ptr<FrameSource> source;
  {
    std::lock_guard lock(mutex_);
    source = source_;
  }
  CameraInfo info{"sim", name, address, "HandStation", "SimCamera", "SIM-" + name};
  return std::make_unique<SimCamera>(std::move(info), faults, options_, std::move(source), line_);
}

int64_t SimTriggerLine::Fire() {
  int64_t edge = 0;
  {
    std::lock_guard lock(mutex_);
    edge = HostClockNs();
    edges_ns_.push_back(edge);
    if (edges_ns_.size() > kKeptEdges) edges_ns_.pop_front();
    ++count_;
  }
  fired_.notify_all();
  return edge;
}

uint64_t SimTriggerLine::EdgeCount() const {
  std::lock_guard lock(mutex_);
  return count_;
}

std::optional<int64_t> SimTriggerLine::WaitForEdge(uint64_t number, int64_t deadline_ns) const {
  HS_CHECK(number >= 1, "edge numbers start at 1");
  std::unique_lock lock(mutex_);
  // CLOCK_MONOTONIC is steady_clock's clock on Linux: wait on the same time line.
  const auto deadline = std::chrono::steady_clock::time_point(std::chrono::nanoseconds(deadline_ns));
  if (!fired_.wait_until(lock, deadline, [&] { return count_ >= number; })) return std::nullopt;
  const uint64_t first_kept = count_ - edges_ns_.size() + 1;
  return edges_ns_[number < first_kept ? 0 : number - first_kept];
}

void SimBackend::SetFrameSource(std::shared_ptr<FrameSource> source) {
  HS_CHECK(source != nullptr);
  std::lock_guard lock(mutex_);
  source_ = std::move(source);
}

}  // namespace hs::capture
