#pragma once
// A small analytic scene for reconstruction tests: a textured sphere imaged
// exactly (per-pixel rays through the distorted camera, supersampled) by
// cameras of a rig file. Independent of the hand renderer in sim/, so the
// stereo and COLMAP stages are tested against a surface known in closed form.
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/camera_model.h"

namespace hs::reconstruct::testing {

struct SphereScene {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 40.0;         // mm
  double texture_scale = 0.7;   // mm, size of the finest texture blobs
  double noise_sd = 1.0;        // grey levels of sensor noise
};

// Band-limited 3D gradient noise in [-1, 1] (deterministic).
double SolidNoise(const Eigen::Vector3d& p);

// Mono8 image of the scene in `camera` (background: dark, weakly textured far wall).
cv::Mat RenderSphere(const SphereScene& scene, const CalibratedCamera& camera, int supersampling = 2,
                     unsigned seed = 1);

// The cameras of config/rigs/<rig>.yaml whose ids are listed (all if empty).
std::vector<CalibratedCamera> RigCameras(const std::string& rig_file, const std::vector<std::string>& ids = {});

}  // namespace hs::reconstruct::testing
