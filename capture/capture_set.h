#pragma once
// A capture set on disk: one lossless PNG per camera plus metadata.json.
//
//   <dir>/<name>.partial/   while writing (never looks complete)
//   <dir>/<name>/           after the last file is written: renamed atomically
//     cam00.png ... metadata.json
//
// metadata.json ("format": "handstation.capture_set/1"): name, rig_id,
// calibration_id, created_utc, sync_skew_ns, trigger_spread_ns,
// trigger_line_edges_ns (the edges of the hardware trigger lines the rig fired),
// cameras[] (id, serial, file, width, height, pixel_format, sequence,
// trigger_mode, trigger_line_fired_by_rig, trigger_time_ns (hardware mode on a
// line the rig fired: the line's edge), exposure_start_ns, device_timestamp_ns, trigger_to_exposure_ns,
// exposure_us, gain_db, attempts, bytes, fnv1a64) and missing[] (id, status,
// reason, attempts) for cameras that gave no frame.
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "capture/rig.h"

namespace hs::capture {

// Where encoded files go. Write() stores `bytes` at `path` completely or
// throws InputError naming the path (disk full, permissions): never a half file.
class FileSink {
 public:
  virtual ~FileSink() = default;
  virtual void Write(const std::filesystem::path& path, const std::vector<unsigned char>& bytes) = 0;
};

// Writes through hs::WriteFileAtomically (temporary name + rename).
class DiskFileSink : public FileSink {
 public:
  void Write(const std::filesystem::path& path, const std::vector<unsigned char>& bytes) override;
};

struct CaptureSetWriteOptions {
  int png_compression = 1;  // zlib level 0..9: 1 is much faster than 6 and only slightly larger
  int num_threads = 2;      // PNG encoders running at once (files are still written in camera order)
  void Check() const;
};

struct CaptureSetWriteResult {
  std::filesystem::path path;  // final folder when complete, else the .partial folder
  bool complete = false;
  std::vector<std::string> written;      // camera ids whose image is on disk
  std::vector<std::string> not_written;  // captured frames that could not be written
  std::string reason;                    // why it is not complete
};

// Writes every frame the capture got (failed cameras go to "missing" in the
// metadata). Images are written one by one into "<dir>/<name>.partial"; a
// write failure stops there, keeps what is written (and a metadata.json
// marked "complete": false when that still fits) and returns the reason. The
// folder is renamed to "<dir>/<name>" only when everything is written.
// InputError when "<dir>/<name>" already exists or the folder cannot be made.
CaptureSetWriteResult WriteCaptureSet(const RigCaptureResult& capture, const std::filesystem::path& dir,
                                      const std::string& name, FileSink* sink = nullptr,
                                      const CaptureSetWriteOptions& options = {});

struct CaptureSetCamera {
  std::string id;
  std::string serial;
  std::string file;  // relative to the set folder
  int width = 0, height = 0;
  PixelFormat pixel_format = PixelFormat::kMono8;
  uint64_t sequence = 0;
  std::string trigger_mode;                // "software", "hardware", "free_run" ("" in sets written before it)
  bool trigger_line_fired_by_rig = false;  // trigger_time_ns is the edge of a trigger line the rig fired
  int64_t trigger_time_ns = -1, exposure_start_ns = -1, device_timestamp_ns = 0, trigger_to_exposure_ns = -1;
  double exposure_us = 0, gain_db = 0;
  int attempts = 0;
  uint64_t bytes = 0;
  std::string fnv1a64;  // hex digest of the file
};

struct CaptureSetMissing {
  std::string id;
  std::string status;  // "timeout", "corrupt", "error"
  std::string reason;
  int attempts = 0;
};

struct CaptureSet {
  std::filesystem::path path;
  std::string name, rig_id, calibration_id, created_utc;
  int64_t sync_skew_ns = 0, trigger_spread_ns = 0;
  std::vector<int64_t> trigger_line_edges_ns;  // RigCaptureResult::line_edges_ns
  std::vector<CaptureSetCamera> cameras;
  std::vector<CaptureSetMissing> missing;

  const CaptureSetCamera* Find(const std::string& id) const;
  // Reads one image (IMREAD_UNCHANGED); InputError if it does not decode to the recorded size/format.
  cv::Mat LoadImage(const CaptureSetCamera& camera) const;
};

// Reads and validates a set: a final (not .partial) folder, well-formed
// metadata, every listed file present with the recorded size and checksum.
// InputError naming the folder/camera/field otherwise.
CaptureSet ReadCaptureSet(const std::filesystem::path& dir);

uint64_t Fnv1a64(const unsigned char* data, size_t size);

}  // namespace hs::capture
