#pragma once
// The reconstruction stage: a capture set and its rig calibration in, the scan
// mesh registration needs out (watertight, genus zero, wrist cut, millimetres),
// with a report of what every step measured and what went wrong.
//
//   ReconstructionResult r = ReconstructCaptureSet(ReadCaptureSet(dir), cameras, workspace, {});
//   WriteMesh(out / "scan.ply", r.mesh);  WriteJson(out / "report.json", r.report.ToJson());
//
// Steps: image checks (missing, blurred, over-exposed cameras are left out and
// named) -> COLMAP sparse points with the known poses (drift check; pose
// refinement by bundle adjustment when the reprojection error says the rig
// moved; a camera that disagrees with the others is left out) -> working volume from the sparse points -> CPU dense stereo ->
// removal of the forearm rest's points (rest_removal.h) -> wrist estimate -> PCL cleaning and meshing.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "capture/capture_set.h"
#include "core/camera_model.h"
#include "core/mesh.h"
#include "reconstruct/colmap_runner.h"
#include "reconstruct/dense_stereo.h"
#include "reconstruct/rest_removal.h"
#include "reconstruct/rig_drift.h"
#include "reconstruct/sparse_reconstruction.h"
#include "reconstruct/surface_meshing.h"
#include "reconstruct/wrist_cut.h"

namespace hs::reconstruct {

struct ReconstructionOptions {
  bool run_colmap = true;            // sparse points (drift check, working volume); off: the default volume
  SparseOptions sparse = DefaultSparse();
  double drift_reprojection_px = 1.0;  // mean COLMAP reprojection error above this: refine the poses
  RigDriftOptions drift;             // per camera: cameras that moved are left out (rig_drift.h)
  ColmapRunnerOptions colmap;
  WorkingVolume volume;              // used when run_colmap is off or the sparse points are too few
  double volume_margin_mm = 15;      // added around the sparse points
  DenseStereoOptions dense;
  RestRemovalOptions rest;           // the rig's forearm rest: found from the points (default), given, or off
  bool cut_wrist = true;
  WristCutOptions wrist;
  SurfaceMeshingOptions meshing;
  int min_cameras = 20;              // usable cameras below this: refuse
  double min_sharpness = 15;         // variance of the Laplacian; below: blurred, left out
  double max_clipped_fraction = 0.05;  // saturated pixels above this fraction: over-exposed, left out
  int min_dense_points = 20000;      // fewer fused points: refuse
  void Check() const;

  static SparseOptions DefaultSparse();
};

struct CameraUse {
  std::string id;
  bool used = false;
  std::string reason;  // why it was left out
  double sharpness = 0, clipped_fraction = 0;
  int keypoints = 0, sparse_observations = 0, dense_points = 0;
};

struct ReconstructionReport {
  std::string capture_set;
  std::vector<CameraUse> cameras;
  std::vector<std::string> missing;     // in the calibration, not in the set
  nlohmann::json sparse, drift, dense, hand_rest, wrist, meshing;
  WorkingVolume volume;
  bool poses_refined = false;
  std::vector<std::pair<std::string, double>> seconds;
  std::vector<std::string> warnings;
  nlohmann::json ToJson() const;
};

struct ReconstructionResult {
  TriangleMesh mesh;
  PointCloud points;  // the fused dense points (the rest's points included; report.hand_rest says how many went)
  ReconstructionReport report;
};

// The calibrated cameras of `set` (capture calibrate's file, or a rig file's
// nominal cameras), matched by id: every camera with a frame in the set, then
// those of set.missing the calibration has (so the report can name them).
// InputError naming the first camera with a frame that `calibration` lacks;
// `source` (the file) is named in the message.
std::vector<CalibratedCamera> CamerasForCaptureSet(const capture::CaptureSet& set,
                                                   const std::vector<CalibratedCamera>& calibration,
                                                   const std::string& source);

// `cameras`: the calibration (every camera of the set should be in it; others
// are ignored and named in the report). InputError, with the reason, when the
// set cannot give a usable mesh (too few cameras, too few points, COLMAP fails).
ReconstructionResult ReconstructCaptureSet(const capture::CaptureSet& set, const std::vector<CalibratedCamera>& cameras,
                                           const std::filesystem::path& workspace,
                                           const ReconstructionOptions& options = {});

}  // namespace hs::reconstruct
