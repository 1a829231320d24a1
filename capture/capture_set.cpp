#include "capture/capture_set.h"

#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <thread>
#include <opencv2/imgcodecs.hpp>

#include "core/durable.h"
#include "core/error.h"
#include "core/file_util.h"

namespace hs::capture {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kFormat = "handstation.capture_set/1";

std::string Hex64(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof(buf), "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

std::vector<unsigned char> ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(Concat("cannot open ", path));
  return std::vector<unsigned char>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

bool ValidName(const std::string& name) {
  return !name.empty() && name != "." && name != ".." && name.find('/') == std::string::npos &&
         name.find(".partial") == std::string::npos;
}

}  // namespace

uint64_t Fnv1a64(const unsigned char* data, size_t size) {
  uint64_t h = 1469598103934665603ULL;
  for (size_t i = 0; i < size; ++i) h = (h ^ data[i]) * 1099511628211ULL;
  return h;
}

void DiskFileSink::Write(const fs::path& path, const std::vector<unsigned char>& bytes) {
  WriteFileAtomically(path, [&](std::ostream& out) {
    out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  });
}

void CaptureSetWriteOptions::Check() const {
  if (png_compression < 0 || png_compression > 9)
    throw InputError(Concat("png_compression must be 0..9 (got ", png_compression, ")"));
  if (num_threads < 1 || num_threads > 64) throw InputError(Concat("num_threads must be 1..64 (got ", num_threads, ")"));
}

CaptureSetWriteResult WriteCaptureSet(const RigCaptureResult& capture, const fs::path& dir, const std::string& name,
                                      FileSink* sink, const CaptureSetWriteOptions& options) {
  options.Check();
  if (!ValidName(name)) throw InputError(Concat("capture set name '", name, "' is not a usable folder name"));
  DiskFileSink disk;
  if (sink == nullptr) sink = &disk;
  const fs::path final_dir = dir / name;
  const fs::path partial = dir / (name + ".partial");
  if (fs::exists(final_dir)) throw InputError(Concat("capture set ", final_dir, " already exists"));
  if (fs::exists(partial))
    throw InputError(Concat("an interrupted capture set ", partial, " is in the way; move or delete it first"));
  EnsureDirectory(partial);

  CaptureSetWriteResult result;
  result.path = partial;
  json meta = {{"format", kFormat},
               {"name", name},
               {"rig_id", capture.rig_id},
               {"calibration_id", capture.calibration_id},
               {"created_utc", UtcTimestamp()},
               {"sync_skew_ns", capture.sync_skew_ns},
               {"trigger_spread_ns", capture.trigger_spread_ns},
               {"trigger_line_edges_ns", capture.line_edges_ns},
               {"capture_seconds", capture.seconds},
               {"cameras", json::array()},
               {"missing", json::array()}};

  const std::vector<int> png_params = {cv::IMWRITE_PNG_COMPRESSION, options.png_compression};
  std::vector<const CameraCaptureResult*> frames;
  for (const auto& c : capture.cameras) {
    if (c.ok()) {
      frames.push_back(&c);
    } else {
      meta["missing"].push_back(
          {{"id", c.camera_id}, {"status", ToString(c.status)}, {"reason", c.reason}, {"attempts", c.attempts}});
    }
  }
  // Encode a chunk of frames in parallel, then write the chunk in camera
  // order, so a failing write stops at a well-defined camera.
  const size_t chunk = static_cast<size_t>(options.num_threads);
  for (size_t begin = 0; begin < frames.size(); begin += chunk) {
    const size_t end = std::min(frames.size(), begin + chunk);
    std::vector<std::vector<unsigned char>> encoded(end - begin);
    std::vector<std::string> encode_error(end - begin);
    auto encode = [&](size_t k) {
      try {
        if (!cv::imencode(".png", frames[begin + k]->frame.image, encoded[k], png_params))
          encode_error[k] = "PNG encoding failed";
      } catch (const std::exception& e) {
        encode_error[k] = Concat("PNG encoding failed: ", e.what());
      }
    };
    if (!result.reason.empty()) {
      // an earlier write failed: do not try more
    } else if (end - begin == 1) {
      encode(0);
    } else {
      std::vector<std::thread> threads;
      for (size_t k = 0; k < end - begin; ++k) threads.emplace_back(encode, k);
      for (auto& t : threads) t.join();
    }
    for (size_t k = 0; k < end - begin; ++k) {
      const CameraCaptureResult& c = *frames[begin + k];
      if (!result.reason.empty()) {
        result.not_written.push_back(c.camera_id);
        continue;
      }
      const Frame& f = c.frame;
      const std::string file = c.camera_id + ".png";
      const std::vector<unsigned char>& bytes = encoded[k];
      try {
        if (!encode_error[k].empty()) throw InputError(Concat("camera ", c.camera_id, ": ", encode_error[k]));
        sink->Write(partial / file, bytes);
        meta["cameras"].push_back({{"id", c.camera_id},
                                   {"serial", f.serial},
                                   {"file", file},
                                   {"width", f.image.cols},
                                   {"height", f.image.rows},
                                   {"pixel_format", ToString(f.pixel_format)},
                                   {"sequence", f.sequence},
                                   {"trigger_mode", ToString(c.trigger_mode)},
                                   {"trigger_line_fired_by_rig", c.line_fired_by_rig},
                                   {"trigger_time_ns", f.trigger_time_ns},
                                   {"exposure_start_ns", f.exposure_start_ns},
                                   {"device_timestamp_ns", f.device_timestamp_ns},
                                   {"trigger_to_exposure_ns", c.trigger_to_exposure_ns},
                                   {"exposure_us", f.exposure_us},
                                   {"gain_db", f.gain_db},
                                   {"attempts", c.attempts},
                                   {"bytes", bytes.size()},
                                   {"fnv1a64", Hex64(Fnv1a64(bytes.data(), bytes.size()))}});
        result.written.push_back(c.camera_id);
      } catch (const std::exception& e) {
        result.reason = Concat("writing image of camera ", c.camera_id, " failed: ", e.what());
        result.not_written.push_back(c.camera_id);
      }
    }
  }

  meta["complete"] = result.reason.empty();
  if (!result.reason.empty()) {
    meta["not_written"] = result.not_written;
    meta["error"] = result.reason;
  }
  const std::string text = meta.dump(2) + "\n";
  try {
    sink->Write(partial / "metadata.json", std::vector<unsigned char>(text.begin(), text.end()));
  } catch (const std::exception& e) {
    if (result.reason.empty()) result.reason = Concat("writing metadata.json failed: ", e.what());
    return result;  // the images written so far stay in the .partial folder
  }
  if (!result.reason.empty()) return result;

  try {
    RenameDurably(partial, final_dir);  // the images on disk before the set has its name
  } catch (const InputError& e) {
    result.reason = e.what();
    return result;
  }
  result.path = final_dir;
  result.complete = true;
  return result;
}

const CaptureSetCamera* CaptureSet::Find(const std::string& id) const {
  for (const auto& c : cameras)
    if (c.id == id) return &c;
  return nullptr;
}

cv::Mat CaptureSet::LoadImage(const CaptureSetCamera& camera) const {
  const fs::path file = path / camera.file;
  cv::Mat image = cv::imread(file.string(), cv::IMREAD_UNCHANGED);
  if (image.empty()) throw InputError(Concat(file, ": camera ", camera.id, ": image does not decode"));
  if (image.cols != camera.width || image.rows != camera.height || image.type() != CvTypeOf(camera.pixel_format))
    throw InputError(Concat(file, ": camera ", camera.id, ": image is ", image.cols, "x", image.rows, " type ",
                            image.type(), ", metadata says ", camera.width, "x", camera.height, " ",
                            ToString(camera.pixel_format)));
  return image;
}

CaptureSet ReadCaptureSet(const fs::path& dir) {
  const std::string where = dir.string();
  if (dir.filename().string().ends_with(".partial") ||
      (dir.filename().empty() && dir.parent_path().filename().string().ends_with(".partial")))
    throw InputError(Concat("capture set ", where, " is incomplete (a .partial folder from an interrupted capture)"));
  if (!fs::is_directory(dir)) throw InputError(Concat("capture set ", where, " is not a folder"));
  const fs::path meta_path = dir / "metadata.json";
  if (!fs::is_regular_file(meta_path)) throw InputError(Concat("capture set ", where, ": metadata.json is missing"));
  const json meta = ReadJson(meta_path);

  CaptureSet set;
  set.path = dir;
  try {
    if (meta.value("format", "") != kFormat)
      throw InputError(Concat("format is '", meta.value("format", ""), "', expected ", kFormat));
    if (!meta.value("complete", false)) throw InputError("metadata says the set is not complete");
    set.name = meta.at("name").get<std::string>();
    set.rig_id = meta.at("rig_id").get<std::string>();
    set.calibration_id = meta.at("calibration_id").get<std::string>();
    set.created_utc = meta.value("created_utc", "");
    set.sync_skew_ns = meta.at("sync_skew_ns").get<int64_t>();
    set.trigger_spread_ns = meta.value("trigger_spread_ns", int64_t{0});
    set.trigger_line_edges_ns = meta.value("trigger_line_edges_ns", std::vector<int64_t>{});
    for (const auto& m : meta.at("missing"))
      set.missing.push_back({m.at("id").get<std::string>(), m.at("status").get<std::string>(),
                             m.value("reason", ""), m.value("attempts", 0)});
  } catch (const json::exception& e) {
    throw InputError(Concat(meta_path, ": ", e.what()));
  } catch (const InputError& e) {
    throw InputError(Concat(meta_path, ": ", e.what()));
  }

  for (const auto& j : meta.at("cameras")) {
    CaptureSetCamera c;
    const std::string id = j.value("id", "?");
    const std::string who = Concat(meta_path.string(), ": camera '", id, "'");
    try {
      c.id = j.at("id").get<std::string>();
      c.serial = j.value("serial", "");
      c.file = j.at("file").get<std::string>();
      c.width = j.at("width").get<int>();
      c.height = j.at("height").get<int>();
      c.pixel_format = PixelFormatFromString(j.at("pixel_format").get<std::string>(), who + ": field 'pixel_format'");
      c.sequence = j.value("sequence", uint64_t{0});
      c.trigger_mode = j.value("trigger_mode", "");
      c.trigger_line_fired_by_rig = j.value("trigger_line_fired_by_rig", false);
      c.trigger_time_ns = j.at("trigger_time_ns").get<int64_t>();
      c.exposure_start_ns = j.at("exposure_start_ns").get<int64_t>();
      c.device_timestamp_ns = j.value("device_timestamp_ns", int64_t{0});
      c.trigger_to_exposure_ns = j.value("trigger_to_exposure_ns", int64_t{-1});
      c.exposure_us = j.at("exposure_us").get<double>();
      c.gain_db = j.at("gain_db").get<double>();
      c.attempts = j.value("attempts", 1);
      c.bytes = j.at("bytes").get<uint64_t>();
      c.fnv1a64 = j.at("fnv1a64").get<std::string>();
    } catch (const json::exception& e) {
      throw InputError(Concat(who, ": ", e.what()));
    }
    if (c.file.empty() || c.file.find('/') != std::string::npos || c.file.find("..") != std::string::npos)
      throw InputError(Concat(who, ": field 'file': '", c.file, "' is not a plain file name"));
    if (set.Find(c.id)) throw InputError(Concat(who, ": listed twice"));
    const fs::path file = dir / c.file;
    if (!fs::is_regular_file(file)) throw InputError(Concat(who, ": image ", file, " is missing"));
    const std::vector<unsigned char> bytes = ReadBytes(file);
    if (bytes.size() != c.bytes)
      throw InputError(Concat(who, ": image ", file, " has ", bytes.size(), " bytes, metadata says ", c.bytes));
    if (Hex64(Fnv1a64(bytes.data(), bytes.size())) != c.fnv1a64)
      throw InputError(Concat(who, ": image ", file, " checksum does not match (file changed or damaged)"));
    set.cameras.push_back(std::move(c));
  }
  return set;
}

}  // namespace hs::capture
