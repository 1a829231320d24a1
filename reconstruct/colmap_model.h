#pragma once
// COLMAP's text model format (cameras.txt, images.txt, points3D.txt), written
// from our calibrated rig and read back after COLMAP has triangulated.
// Reference: https://colmap.github.io/format.html. COLMAP poses are
// cam_from_world (quaternion w x y z, translation), OpenCV axes, like ours.
//
//   ColmapModel model = ColmapModelFromCameras(cameras, image_names);
//   WriteColmapModelText(dir, model);
//   ColmapModel triangulated = ReadColmapModelText(out_dir);
#include <Eigen/Core>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/camera_model.h"

namespace hs::reconstruct {

// COLMAP camera model names we read and write. OPENCV is k1 k2 p1 p2;
// FULL_OPENCV adds k3..k6 (used when k3 or the rational terms are non-zero).
struct ColmapCamera {
  int camera_id = 0;
  std::string model;  // "PINHOLE", "OPENCV", "FULL_OPENCV", ... as COLMAP names them
  int width = 0, height = 0;
  std::vector<double> params;  // in COLMAP's order for `model`
};

struct ColmapObservation {
  Eigen::Vector2d xy;
  long point3d_id = -1;  // -1: not triangulated
};

struct ColmapImage {
  int image_id = 0;
  int camera_id = 0;
  std::string name;
  Rigid3d cam_from_world;
  std::vector<ColmapObservation> points2d;
};

struct ColmapTrackElement {
  int image_id = 0;
  int point2d_idx = 0;
};

struct ColmapPoint {
  long point3d_id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  Eigen::Vector3i rgb = Eigen::Vector3i::Zero();
  double error = 0;  // mean reprojection error, px
  std::vector<ColmapTrackElement> track;
};

struct ColmapModel {
  std::map<int, ColmapCamera> cameras;  // by camera_id
  std::map<int, ColmapImage> images;    // by image_id
  std::map<long, ColmapPoint> points;   // by point3D_id

  const ColmapImage* FindImage(const std::string& name) const;
};

// COLMAP puts the top-left pixel's centre at (0.5, 0.5), OpenCV (our calibration) at (0, 0).
constexpr double kColmapPixelCentre = 0.5;

// Our camera model as a COLMAP camera (OPENCV, or FULL_OPENCV when needed) and back;
// the principal point moves by kColmapPixelCentre.
ColmapCamera ToColmapCamera(const CalibratedCamera& camera, int camera_id);
CameraIntrinsics FromColmapCamera(const ColmapCamera& camera, const std::string& where);

// One COLMAP camera and one image per rig camera; ids 1..N in order, image
// names from `image_names` (same length as `cameras`), no 2D points.
ColmapModel ColmapModelFromCameras(const std::vector<CalibratedCamera>& cameras,
                                   const std::vector<std::string>& image_names);

// Writes cameras.txt, images.txt, points3D.txt into `dir` (created), each atomically.
void WriteColmapModelText(const std::filesystem::path& dir, const ColmapModel& model);
// InputError naming the file and line for malformed content.
ColmapModel ReadColmapModelText(const std::filesystem::path& dir);

}  // namespace hs::reconstruct
