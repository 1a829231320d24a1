#pragma once
// The few edits of a COLMAP database (SQLite) that a calibrated rig needs:
// after feature extraction, every image's camera gets the rig's calibrated
// intrinsics (and a prior flag so COLMAP trusts them), and the image ids are
// read back to write a known-pose model with matching ids.
// Schema: https://colmap.github.io/database.html
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "reconstruct/colmap_model.h"

namespace hs::reconstruct {

struct DatabaseImage {
  int image_id = 0;
  int camera_id = 0;
  std::string name;
  int num_keypoints = 0;
};

// Images with their ids and keypoint counts; InputError naming the file if it is not a COLMAP database.
std::vector<DatabaseImage> ReadDatabaseImages(const std::filesystem::path& database);

// The geometrically verified matches of one image pair (COLMAP's
// two_view_geometries): keypoint index in image 1, keypoint index in image 2.
struct VerifiedMatches {
  int image_id1 = 0, image_id2 = 0;
  std::vector<std::pair<int, int>> matches;
};

// Every pair with inlier matches; InputError naming the file for a malformed database.
std::vector<VerifiedMatches> ReadVerifiedMatches(const std::filesystem::path& database);

// Sets camera `camera.camera_id`'s model, size and parameters, prior_focal_length = 1.
void WriteDatabaseCamera(const std::filesystem::path& database, const ColmapCamera& camera);

// COLMAP's numeric id of a camera model name (colmap/base/camera_models.h).
int ColmapModelId(const std::string& model);

}  // namespace hs::reconstruct
