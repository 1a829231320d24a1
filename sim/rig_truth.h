#pragma once
// Ground truth of a simulated rig capture, written beside the capture set:
//
//   <folder>/truth.json   subject (id, seeds, side, preset), world_from_hand, cameras
//                         (id, width, height, fx, fy, cx, cy, dist, cam_from_world as
//                         quaternion wxyz + translation, centre), per-camera exposure
//                         (time, world_from_hand at the exposure, hand-centre offset),
//                         tremor and render options, the hand rest (null: none), file names; millimetres
//   <folder>/scene.ply    the rendered surface: closed hand + forearm, world frame at rest
//   <folder>/hand.ply     the reference for accuracy checks: the faces distal of the wrist plane
//
// The folder is written as "<folder>.partial" and renamed when complete.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/camera_model.h"
#include "core/mesh.h"
#include "core/transform.h"

namespace hs::sim {

class RigRenderer;

struct ExposureTruth {
  std::string camera_id;
  double time_s = 0;                 // when the renderer imaged the hand for this camera
  Rigid3d world_from_hand;           // the hand-frame pose at that time (tremor included)
  Eigen::Vector3d centre_offset_mm = Eigen::Vector3d::Zero();  // hand-centre displacement from rest
};

struct RigTruth {
  std::string subject_id;
  std::uint64_t generator_seed = 0;  // the seed and index given to SubjectGenerator::Generate
  int subject_index = 0;
  std::uint64_t subject_seed = 0;
  std::string preset;
  bool left = false;
  Rigid3d world_from_hand;           // at rest (see RigScene::world_from_hand for left hands)
  std::vector<CalibratedCamera> cameras;
  std::vector<ExposureTruth> exposures;  // one per captured camera
  nlohmann::json tremor, scene_options, render_options;
  nlohmann::json hand_rest;          // HandRest::ToJson of the static forearm rest; null: none
  TriangleMesh scene;                // scene.ply
  TriangleMesh hand;                 // hand.ply

  const ExposureTruth* FindExposure(const std::string& camera_id) const;
};

// Ground truth from a renderer and the times its cameras were imaged at.
// `exposures`: (camera id, time in s) for each captured camera.
RigTruth MakeRigTruth(const RigRenderer& renderer, const std::vector<std::pair<std::string, double>>& exposures);

// InputError naming the folder when it exists already or cannot be written.
void WriteRigTruth(const std::filesystem::path& folder, const RigTruth& truth);
// InputError naming the folder/file/field for a missing or malformed truth folder.
RigTruth ReadRigTruth(const std::filesystem::path& folder);

}  // namespace hs::sim
