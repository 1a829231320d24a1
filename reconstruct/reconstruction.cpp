#include "reconstruct/reconstruction.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <opencv2/imgproc.hpp>

#include "capture/quality_gate.h"
#include "core/error.h"
#include "core/file_util.h"

namespace hs::reconstruct {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;

cv::Mat ToGrey(const cv::Mat& image) {
  cv::Mat grey;
  if (image.type() == CV_8UC1) return image;
  if (image.type() == CV_8UC3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  else if (image.type() == CV_16UC1) image.convertTo(grey, CV_8U, 1.0 / 256);
  else throw InputError(Concat("reconstruction: unsupported image type ", image.type()));
  return grey;
}

}  // namespace

SparseOptions ReconstructionOptions::DefaultSparse() {
  SparseOptions s;
  // Sparse points only check the calibration and bound the volume. SIFT from
  // the image's own pixels at 1100 px costs a third of SIFT on an 800 px image
  // doubled first (COLMAP's default), with keypoints from finer real detail.
  s.max_image_size = 1100;
  s.first_octave = 0;
  s.max_num_features = 2048;
  s.neighbours = 3;
  return s;
}

void ReconstructionOptions::Check() const {
  sparse.Check();
  drift.Check();
  colmap.Check();
  dense.Check();
  rest.Check();
  wrist.Check();
  meshing.Check();
  if (!(volume.radius > 0)) throw InputError("reconstruction: volume radius must be > 0");
  if (min_cameras < 2) throw InputError("reconstruction: min_cameras must be >= 2");
  if (!(drift_reprojection_px > 0)) throw InputError("reconstruction: drift_reprojection_px must be > 0");
}

nlohmann::json ReconstructionReport::ToJson() const {
  nlohmann::json j;
  j["capture_set"] = capture_set;
  int used = 0;
  for (const auto& c : cameras) {
    used += c.used;
    nlohmann::json cj = {{"id", c.id},
                         {"used", c.used},
                         {"sharpness", c.sharpness},
                         {"clipped_fraction", c.clipped_fraction},
                         {"keypoints", c.keypoints},
                         {"sparse_observations", c.sparse_observations},
                         {"dense_points", c.dense_points}};
    if (!c.reason.empty()) cj["reason"] = c.reason;
    j["cameras"].push_back(cj);
  }
  j["cameras_used"] = used;
  j["missing"] = missing;
  j["sparse"] = sparse;
  j["drift"] = drift;
  j["dense"] = dense;
  j["hand_rest"] = hand_rest;
  j["wrist"] = wrist;
  j["meshing"] = meshing;
  j["volume"] = {{"center", {volume.center.x(), volume.center.y(), volume.center.z()}}, {"radius", volume.radius}};
  j["poses_refined"] = poses_refined;
  double total = 0;
  for (const auto& [stage, s] : seconds) {
    j["seconds"][stage] = s;
    total += s;
  }
  j["seconds"]["total"] = total;
  j["warnings"] = warnings;
  return j;
}

std::vector<CalibratedCamera> CamerasForCaptureSet(const capture::CaptureSet& set,
                                                   const std::vector<CalibratedCamera>& calibration,
                                                   const std::string& source) {
  const auto find = [&](const std::string& id) -> const CalibratedCamera* {
    for (const auto& c : calibration)
      if (c.id == id) return &c;
    return nullptr;
  };
  std::vector<CalibratedCamera> out;
  for (const auto& sc : set.cameras) {
    const CalibratedCamera* c = find(sc.id);
    if (!c)
      throw InputError(Concat("capture set ", set.path.string(), ": camera '", sc.id, "' is not in the calibration ",
                              source, " (", calibration.size(), " cameras)"));
    out.push_back(*c);
  }
  for (const auto& m : set.missing)
    if (const CalibratedCamera* c = find(m.id)) out.push_back(*c);
  return out;
}

namespace {

// The drift check on the scan's own features (rig_drift.h): a camera that moved
// since calibration would put its depth maps in the wrong place, so it is left
// out of the dense stereo and named; the rig needs recalibrating.
void LeaveOutMovedCameras(const SparseResult& sparse, std::vector<StereoView>& views, const std::vector<RigImage>& rig_images,
                          const ReconstructionOptions& options, ReconstructionReport& report) {
  // views and rig_images are the same cameras in the same order; views carry the refined poses.
  std::vector<CalibratedCamera> cameras;
  std::vector<std::string> names;
  for (size_t i = 0; i < views.size(); ++i) {
    cameras.push_back(views[i].camera);
    names.push_back(rig_images[i].file);
  }
  const RigDriftReport drift = CheckRigDrift(sparse.model, sparse.verified_matches, cameras, names, options.drift);
  report.drift = drift.ToJson();
  if (drift.Ok()) return;
  const int keep = static_cast<int>(views.size() - drift.moved.size());
  if (keep < options.min_cameras)
    throw InputError(Concat("reconstruction refused: cameras moved since calibration: ", drift.Summary(), "; ", keep,
                            " cameras agree, at least ", options.min_cameras, " needed (recalibrate the rig)"));
  for (const std::string& id : drift.moved) {
    std::erase_if(views, [&](const StereoView& v) { return v.camera.id == id; });
    for (CameraUse& use : report.cameras)
      if (use.id == id) {
        use.used = false;
        use.reason = "moved since calibration";
      }
  }
  report.warnings.push_back(Concat("cameras moved since calibration, left out: ", drift.Summary(), " (recalibrate the rig)"));
}

}  // namespace

ReconstructionResult ReconstructCaptureSet(const capture::CaptureSet& set, const std::vector<CalibratedCamera>& cameras,
                                           const fs::path& workspace, const ReconstructionOptions& options) {
  options.Check();
  ReconstructionResult result;
  ReconstructionReport& report = result.report;
  report.capture_set = set.path.string();
  auto t = Clock::now();
  const auto lap = [&](const char* stage) {
    const auto now = Clock::now();
    report.seconds.emplace_back(stage, std::chrono::duration<double>(now - t).count());
    t = now;
  };

  // 1. Which cameras can be used.
  std::map<std::string, const CalibratedCamera*> calibration;
  for (const auto& c : cameras) calibration[c.id] = &c;
  for (const auto& c : cameras)
    if (!set.Find(c.id)) report.missing.push_back(c.id);
  for (const auto& m : set.missing) report.warnings.push_back(Concat("camera ", m.id, " gave no frame (", m.status, ": ", m.reason, ")"));
  std::vector<StereoView> views;
  std::vector<RigImage> rig_images;
  capture::QualityGateOptions gate;
  for (const auto& sc : set.cameras) {
    CameraUse use;
    use.id = sc.id;
    const auto it = calibration.find(sc.id);
    if (it == calibration.end()) {
      use.reason = "not in the calibration";
    } else {
      cv::Mat image;
      try {
        image = ToGrey(set.LoadImage(sc));
      } catch (const InputError& e) {
        use.reason = Concat("image unreadable: ", e.what());
      }
      if (!image.empty()) {
        const capture::ImageQuality q = capture::MeasureImage(image, capture::PixelFormat::kMono8, gate);
        use.sharpness = q.sharpness;
        use.clipped_fraction = q.clipped_high_fraction;
        if (image.cols != it->second->width || image.rows != it->second->height)
          use.reason = Concat("image is ", image.cols, "x", image.rows, ", calibration ", it->second->width, "x", it->second->height);
        else if (q.sharpness < options.min_sharpness)
          use.reason = Concat("blurred (sharpness ", q.sharpness, " < ", options.min_sharpness, ")");
        else if (q.clipped_high_fraction > options.max_clipped_fraction)
          use.reason = Concat("over-exposed (", 100 * q.clipped_high_fraction, " % saturated)");
        else {
          use.used = true;
          views.push_back({*it->second, image});
          rig_images.push_back({*it->second, sc.file, image});
        }
      }
    }
    if (!use.used) report.warnings.push_back(Concat("camera ", sc.id, " left out: ", use.reason));
    report.cameras.push_back(use);
  }
  lap("image_checks");
  if (static_cast<int>(views.size()) < options.min_cameras)
    throw InputError(Concat("reconstruction refused: ", views.size(), " usable cameras, at least ", options.min_cameras,
                            " needed (", set.missing.size(), " gave no frame, ",
                            report.cameras.size() - views.size(), " left out)"));
  const auto use_of = [&](const std::string& id) -> CameraUse& {
    for (auto& c : report.cameras)
      if (c.id == id) return c;
    HS_CHECK(false, "camera ", id);
    return report.cameras.front();
  };

  // 2. COLMAP: sparse points with the known poses; drift check.
  report.volume = options.volume;
  if (options.run_colmap) {
    const ColmapRunner colmap(options.colmap);
    SparseResult sparse = TriangulateKnownRig(colmap, set.path, rig_images, workspace / "colmap", options.sparse);
    if (sparse.mean_reprojection_error > options.drift_reprojection_px) {
      report.warnings.push_back(Concat("COLMAP reprojection error ", sparse.mean_reprojection_error,
                                       " px: the rig may have moved since calibration; refining the poses"));
      SparseOptions refine = options.sparse;
      refine.refine_poses = true;
      sparse = TriangulateKnownRig(colmap, set.path, rig_images, workspace / "colmap_refined", refine);
      for (auto& v : views)
        if (const ColmapImage* im = sparse.model.FindImage(set.Find(v.camera.id)->file)) v.camera.cam_from_world = im->cam_from_world;
      report.poses_refined = true;
    }
    std::map<std::string, std::string> camera_of_file;
    for (const auto& sc : set.cameras) camera_of_file[sc.file] = sc.id;
    for (const auto& [name, n] : sparse.keypoints_per_image) use_of(camera_of_file.at(name)).keypoints = n;
    for (const auto& [name, n] : sparse.observations_per_image) use_of(camera_of_file.at(name)).sparse_observations = n;
    LeaveOutMovedCameras(sparse, views, rig_images, options, report);
    report.sparse = sparse.ToJson();
    report.sparse["colmap"] = colmap.version();
    report.sparse["dense_patch_match"] = colmap.has_cuda() ? "available (CUDA)" : "not available (no CUDA): CPU dense stereo";
    // Working volume: a ball around the robust bulk of the sparse points.
    const int n = sparse.points.NumPoints();
    if (n >= 200) {
      std::vector<double> xs[3];
      for (int i = 0; i < n; ++i)
        for (int k = 0; k < 3; ++k) xs[k].push_back(sparse.points.positions(i, k));
      Eigen::Vector3d median;
      for (int k = 0; k < 3; ++k) {
        std::nth_element(xs[k].begin(), xs[k].begin() + n / 2, xs[k].end());
        median[k] = xs[k][n / 2];
      }
      std::vector<double> d(n);
      for (int i = 0; i < n; ++i) d[i] = (sparse.points.positions.row(i).transpose() - median).norm();
      std::nth_element(d.begin(), d.begin() + (98 * n) / 100, d.end());
      report.volume.center = median;
      report.volume.radius = std::min(options.volume.radius, d[(98 * n) / 100] + options.volume_margin_mm);
    } else {
      report.warnings.push_back(Concat("COLMAP triangulated only ", n, " points; using the default working volume"));
    }
    lap("colmap_sparse");
  }

  // 3. Dense stereo.
  const DenseResult dense = ComputeDenseCloud(views, report.volume, options.dense);
  for (const auto& [id, n] : dense.points_per_camera) use_of(id).dense_points = n;
  for (const auto& [id, n] : dense.points_per_camera)
    if (n < 1000) report.warnings.push_back(Concat("camera ", id, " contributed only ", n, " consistent points (moved, blurred or not seeing the hand?)"));
  report.dense = dense.ToJson();
  result.points = dense.points;
  lap("dense_stereo");
  if (dense.points.NumPoints() < options.min_dense_points)
    throw InputError(Concat("reconstruction refused: ", dense.points.NumPoints(), " consistent dense points, at least ",
                            options.min_dense_points, " needed (did the hand move during the capture?)"));

  // 4. The forearm rest's points go before anything measures the arm.
  RestRemovalReport rest;
  const PointCloud hand_points = RemoveHandRest(dense.points, options.rest, &rest);
  report.hand_rest = rest.ToJson();
  if (options.rest.method == RestRemovalMethod::kFit && !rest.found)
    report.warnings.push_back(Concat("no forearm rest found in the points (the best level plane: ", rest.best_plane_inliers,
                                     " points, ", rest.best_plane_width, " mm across, ",
                                     100 * rest.best_plane_fraction_above, " % of the points above it): nothing removed"));
  lap("rest_removal");

  // 5. Wrist and meshing.
  SurfaceMeshingOptions meshing = options.meshing;
  if (options.cut_wrist && !meshing.cut) {
    const auto wrist = EstimateWristCut(hand_points, options.wrist);
    if (wrist) {
      meshing.cut = wrist->plane;
      report.wrist = wrist->ToJson();
    } else {
      report.warnings.push_back("no wrist found along the arm direction: the forearm is left as reconstructed");
    }
  }
  SurfaceMeshingReport mesh_report;
  result.mesh = MeshPointCloud(hand_points, meshing, &mesh_report);
  report.meshing = mesh_report.ToJson();
  for (const auto& w : mesh_report.warnings) report.warnings.push_back(w);
  lap("meshing");
  return result;
}

}  // namespace hs::reconstruct
