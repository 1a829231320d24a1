#pragma once
// Sparse points of a calibrated rig with COLMAP: features and matches on CPU,
// triangulation with the known camera poses (no structure from motion needed:
// the rig is calibrated), optionally a bundle adjustment that refines the poses
// when the calibration drifted.
//
//   SparseResult sparse = TriangulateKnownRig(colmap, images, cameras, workspace, {});
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/camera_model.h"
#include "core/mesh.h"
#include "reconstruct/colmap_database.h"
#include "reconstruct/colmap_model.h"
#include "reconstruct/colmap_runner.h"

namespace hs::reconstruct {

struct RigImage {
  CalibratedCamera camera;
  std::string file;  // image file name inside the image folder
  cv::Mat image;     // optional: the image already decoded (else `file` is read)
};

struct SparseOptions {
  int max_image_size = 2000;      // SIFT on images downscaled (by us) to this longest side
  int first_octave = -1;          // SIFT's first octave: -1 (COLMAP's default) doubles the image first, 0 starts at its pixels
  int max_num_features = 8192;    // per image
  int neighbours = 6;             // each camera is matched with its nearest cameras by viewing direction...
  double max_pair_angle_degrees = 50;  // ...whose optical axes differ by at most this
  bool refine_poses = false;      // bundle adjustment of the poses after triangulation (drifted rig)
  int num_threads = -1;           // COLMAP threads, -1: all cores
  double max_reprojection_error = 2.0;  // full-size px, triangulation filter
  void Check() const;
};

struct SparseResult {
  ColmapModel model;            // the triangulated model (poses refined if asked)
  std::vector<ColmapStep> steps;
  PointCloud points;            // world frame, mm
  double mean_reprojection_error = 0;  // full-size px, over all points
  std::vector<std::pair<std::string, int>> keypoints_per_image;
  std::vector<std::pair<std::string, int>> observations_per_image;  // triangulated observations
  std::vector<VerifiedMatches> verified_matches;  // COLMAP's, by the model's image ids (the drift check's evidence)
  double downscale_seconds = 0;  // writing the downscaled images COLMAP reads
  double seconds = 0;
  nlohmann::json ToJson() const;
};

// The image pairs to match: for each camera its `neighbours` nearest cameras
// by optical-axis angle within the limit (indices into `cameras`, i < j, unique).
std::vector<std::pair<int, int>> SelectImagePairs(const std::vector<CalibratedCamera>& cameras, int neighbours,
                                                  double max_angle_degrees);

// Writes the images downscaled to max_image_size into `workspace`/images
// (COLMAP sees cameras of that size; pixel thresholds and the reported
// reprojection error stay in full-size pixels), then runs feature_extractor, the database camera edit, matches_importer,
// point_triangulator (and bundle_adjuster), model_converter in `workspace`.
// InputError (with COLMAP's log tail) when a step fails.
SparseResult TriangulateKnownRig(const ColmapRunner& colmap, const std::filesystem::path& image_dir,
                                 const std::vector<RigImage>& images, const std::filesystem::path& workspace,
                                 const SparseOptions& options = {});

}  // namespace hs::reconstruct
