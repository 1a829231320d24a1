#include "capture/calibration/rig_calibration.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <queue>
#include <set>

#include "core/error.h"
#include "core/transform.h"

namespace hs::capture {

namespace {

constexpr int kNumIntrinsics = 9;  // fx, fy, cx, cy, k1, k2, p1, p2, k3

using Pose6 = std::array<double, 6>;  // angle-axis, translation

Pose6 ToPose6(const Rigid3d& t) {
  const Eigen::AngleAxisd aa(t.rotation);
  const Eigen::Vector3d r = aa.axis() * aa.angle();
  return {r.x(), r.y(), r.z(), t.translation.x(), t.translation.y(), t.translation.z()};
}

Rigid3d FromPose6(const Pose6& p) {
  const Eigen::Vector3d r(p[0], p[1], p[2]);
  const double angle = r.norm();
  const Eigen::Quaterniond q = angle < 1e-15 ? Eigen::Quaterniond::Identity()
                                             : Eigen::Quaterniond(Eigen::AngleAxisd(angle, r / angle));
  return Rigid3d(q, Eigen::Vector3d(p[3], p[4], p[5]));
}

struct CornerResidual {
  CornerResidual(const Eigen::Vector2d& px, const Eigen::Vector3d& X, double aspect)
      : u(px.x()), v(px.y()), bx(X.x()), by(X.y()), aspect(aspect) {}

  // aspect > 0: fy = aspect * fx (fy itself is held constant then).
  template <typename T>
  bool operator()(const T* intr, const T* cam_from_world, const T* world_from_board, T* res) const {
    const T pb[3] = {T(bx), T(by), T(0)};
    T pw[3], pc[3];
    ceres::AngleAxisRotatePoint(world_from_board, pb, pw);
    for (int i = 0; i < 3; ++i) pw[i] += world_from_board[3 + i];
    ceres::AngleAxisRotatePoint(cam_from_world, pw, pc);
    for (int i = 0; i < 3; ++i) pc[i] += cam_from_world[3 + i];
    const T x = pc[0] / pc[2], y = pc[1] / pc[2];
    const T& k1 = intr[4];
    const T& k2 = intr[5];
    const T& p1 = intr[6];
    const T& p2 = intr[7];
    const T& k3 = intr[8];
    const T r2 = x * x + y * y;
    const T radial = T(1) + r2 * (k1 + r2 * (k2 + r2 * k3));
    const T xd = x * radial + T(2) * p1 * x * y + p2 * (r2 + T(2) * x * x);
    const T yd = y * radial + p1 * (r2 + T(2) * y * y) + T(2) * p2 * x * y;
    const T fy = aspect > 0 ? intr[0] * T(aspect) : intr[1];
    res[0] = intr[0] * xd + intr[2] - T(u);
    res[1] = fy * yd + intr[3] - T(v);
    return true;
  }

  double u, v, bx, by, aspect;
};

struct Observation {
  int camera = 0, view = 0;
  Eigen::Vector2d pixel;
  Eigen::Vector3d board_point;
};

struct Problem {
  std::vector<std::array<double, kNumIntrinsics>> intrinsics;
  std::vector<Pose6> cam_from_world;
  std::vector<Pose6> world_from_board;
  std::vector<double> aspect;  // per camera, > 0 when fixed
  std::vector<Observation> observations;
  int root_camera = 0;
};

CameraIntrinsics ToIntrinsics(const std::array<double, kNumIntrinsics>& p, double aspect) {
  CameraIntrinsics k;
  k.fx = p[0];
  k.fy = aspect > 0 ? aspect * p[0] : p[1];
  k.cx = p[2];
  k.cy = p[3];
  k.dist = {p[4], p[5], p[6], p[7], p[8]};
  return k;
}

std::array<double, kNumIntrinsics> FromIntrinsics(const CameraIntrinsics& k) {
  std::array<double, kNumIntrinsics> p{k.fx, k.fy, k.cx, k.cy, 0, 0, 0, 0, 0};
  for (size_t i = 0; i < std::min<size_t>(5, k.dist.size()); ++i) p[4 + i] = k.dist[i];
  return p;
}

double ResidualNorm(const Problem& P, const Observation& o) {
  const CornerResidual r(o.pixel, o.board_point, P.aspect[o.camera]);
  double res[2];
  r(P.intrinsics[o.camera].data(), P.cam_from_world[o.camera].data(), P.world_from_board[o.view].data(), res);
  return std::hypot(res[0], res[1]);
}

double Rms(const Problem& P) {
  double s = 0;
  for (const auto& o : P.observations) s += std::pow(ResidualNorm(P, o), 2);
  return P.observations.empty() ? 0 : std::sqrt(s / P.observations.size());
}

struct SolveOutcome {
  int iterations = 0;
  double seconds = 0;
  std::string report;
};

SolveOutcome Adjust(Problem& P, const RigCalibrationOptions& options) {
  ceres::Problem problem;
  std::set<int> used_cameras, used_views;
  for (const auto& o : P.observations) {
    auto* cost = new ceres::AutoDiffCostFunction<CornerResidual, 2, kNumIntrinsics, 6, 6>(
        new CornerResidual(o.pixel, o.board_point, P.aspect[o.camera]));
    problem.AddResidualBlock(cost, new ceres::HuberLoss(options.loss_scale_px), P.intrinsics[o.camera].data(),
                             P.cam_from_world[o.camera].data(), P.world_from_board[o.view].data());
    used_cameras.insert(o.camera);
    used_views.insert(o.view);
  }
  for (int c : used_cameras) {
    std::vector<int> fixed;
    if (P.aspect[c] > 0) fixed.push_back(1);
    if (options.fix_principal_point) fixed.insert(fixed.end(), {2, 3});
    if (options.zero_tangential) fixed.insert(fixed.end(), {6, 7});
    if (options.fix_k3) fixed.push_back(8);
    if (!fixed.empty()) problem.SetManifold(P.intrinsics[c].data(), new ceres::SubsetManifold(kNumIntrinsics, fixed));
  }
  // Gauge: the root camera's pose is held; the board fixes the scale.
  if (used_cameras.count(P.root_camera)) problem.SetParameterBlockConstant(P.cam_from_world[P.root_camera].data());

  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = options.max_iterations;
  so.num_threads = options.num_threads;
  so.function_tolerance = 1e-10;
  so.parameter_tolerance = 1e-10;
  so.gradient_tolerance = 1e-12;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  return {static_cast<int>(summary.iterations.size()), summary.total_time_in_seconds, summary.BriefReport()};
}

// Grid rows and columns the corners cover: a view on one line fixes no pose.
bool SpansTwoDimensions(const BoardDetection& d, const BoardSpec& board) {
  std::set<int> rows, cols;
  for (int id : d.corner_ids) {
    rows.insert(id / board.InnerCornersX());
    cols.insert(id % board.InnerCornersX());
  }
  return rows.size() >= 2 && cols.size() >= 2;
}

std::optional<Rigid3d> SolveBoardPose(const CameraIntrinsics& k, const BoardDetection& d,
                                      const std::vector<Eigen::Vector3d>& X, double* rms) {
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  for (size_t i = 0; i < d.corner_ids.size(); ++i) {
    const Eigen::Vector3d& p = X[d.corner_ids[i]];
    obj.emplace_back(p.x(), p.y(), p.z());
    img.emplace_back(d.corners[i].x(), d.corners[i].y());
  }
  const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  cv::Mat rvec, tvec;
  try {
    if (!cv::solvePnP(obj, img, K, k.dist, rvec, tvec, false, cv::SOLVEPNP_IPPE)) return std::nullopt;
    cv::solvePnPRefineLM(obj, img, K, k.dist, rvec, tvec);
  } catch (const cv::Exception&) {
    return std::nullopt;
  }
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  Eigen::Matrix3d Re;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Re(r, c) = R.at<double>(r, c);
  const Rigid3d cam_from_board(Re, Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
  double s = 0;
  for (size_t i = 0; i < obj.size(); ++i)
    s += (k.Project(cam_from_board * X[d.corner_ids[i]]) - d.corners[i]).squaredNorm();
  *rms = std::sqrt(s / obj.size());
  return cam_from_board;
}

std::optional<CameraIntrinsics> CalibrateOneCamera(const CalibrationCamera& cam,
                                                   const std::vector<const BoardDetection*>& views,
                                                   const std::vector<Eigen::Vector3d>& X,
                                                   const RigCalibrationOptions& options, std::string* why) {
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  for (const BoardDetection* d : views) {
    if (d->corner_ids.size() < 6) continue;  // calibrateCamera's homography start needs a few more than 4
    obj.emplace_back();
    img.emplace_back();
    for (size_t i = 0; i < d->corner_ids.size(); ++i) {
      const Eigen::Vector3d& p = X[d->corner_ids[i]];
      obj.back().emplace_back(p.x(), p.y(), 0.f);
      img.back().emplace_back(d->corners[i].x(), d->corners[i].y());
    }
  }
  if (static_cast<int>(obj.size()) < options.min_views_per_camera) {
    *why = Concat("only ", obj.size(), " usable view(s) and no nominal intrinsics; ", options.min_views_per_camera,
                  " needed");
    return std::nullopt;
  }
  int flags = 0;
  if (options.fix_aspect_ratio) flags |= cv::CALIB_FIX_ASPECT_RATIO;
  if (options.fix_principal_point) flags |= cv::CALIB_FIX_PRINCIPAL_POINT;
  if (options.zero_tangential) flags |= cv::CALIB_ZERO_TANGENT_DIST;
  if (options.fix_k3) flags |= cv::CALIB_FIX_K3;
  cv::Mat K = cv::Mat::eye(3, 3, CV_64F), dist;
  // CALIB_FIX_PRINCIPAL_POINT keeps the guess: the image centre.
  K.at<double>(0, 2) = (cam.width - 1) / 2.0;
  K.at<double>(1, 2) = (cam.height - 1) / 2.0;
  std::vector<cv::Mat> rvecs, tvecs;
  try {
    cv::calibrateCamera(obj, img, cv::Size(cam.width, cam.height), K, dist, rvecs, tvecs, flags);
  } catch (const cv::Exception& e) {
    *why = Concat("cv::calibrateCamera failed: ", e.what());
    return std::nullopt;
  }
  CameraIntrinsics k;
  k.fx = K.at<double>(0, 0);
  k.fy = K.at<double>(1, 1);
  k.cx = K.at<double>(0, 2);
  k.cy = K.at<double>(1, 2);
  for (int i = 0; i < 5; ++i) k.dist.push_back(dist.at<double>(i));
  return k;
}

}  // namespace

std::vector<CalibrationCamera> CalibrationCamerasFromRig(const RigConfig& rig) {
  std::vector<CalibrationCamera> out;
  for (const auto& c : rig.cameras) out.push_back({c.id, c.settings.width, c.settings.height, c.intrinsics, c.cam_from_rig});
  return out;
}

void RigCalibrationOptions::Check() const {
  const auto fail = [](const std::string& field, const auto& value, const char* rule) {
    throw InputError(Concat("rig calibration options: ", field, " must be ", rule, " (got ", value, ")"));
  };
  if (min_corners_per_view < 4) fail("min_corners_per_view", min_corners_per_view, ">= 4");
  if (min_views_per_camera < 1) fail("min_views_per_camera", min_views_per_camera, ">= 1");
  if (!(loss_scale_px > 0)) fail("loss_scale_px", loss_scale_px, "> 0");
  if (max_iterations < 1) fail("max_iterations", max_iterations, ">= 1");
  if (!(outlier_view_rms_px > 0)) fail("outlier_view_rms_px", outlier_view_rms_px, "> 0");
  if (!(outlier_corner_px > 0)) fail("outlier_corner_px", outlier_corner_px, "> 0");
  if (num_threads < 1) fail("num_threads", num_threads, ">= 1");
}

nlohmann::json CameraCalibrationStats::ToJson() const {
  return {{"views", num_views}, {"points", num_points}, {"rms_px", rms_px}, {"mean_px", mean_px}, {"max_px", max_px}};
}

const CalibratedCamera* RigCalibrationResult::Find(const std::string& id) const {
  for (const auto& c : cameras)
    if (c.id == id) return &c;
  return nullptr;
}

const CameraCalibrationStats* RigCalibrationResult::Stats(const std::string& id) const {
  for (const auto& s : camera_stats)
    if (s.camera_id == id) return &s;
  return nullptr;
}

nlohmann::json RigCalibrationResult::SummaryJson() const {
  nlohmann::json outliers = nlohmann::json::array();
  for (const auto& v : outlier_views)
    outliers.push_back({{"camera", v.camera_id}, {"view", v.view_id}, {"points", v.num_points}, {"rms_px", v.rms_px},
                        {"final_rms_px", v.final_rms_px}});
  return {{"cameras", cameras.size()},          {"uncalibrated", uncalibrated},
          {"views", num_views},                 {"observations", num_observations},
          {"initial_rms_px", initial_rms_px},   {"rms_px", rms_px},
          {"mean_px", mean_px},                 {"iterations", iterations},
          {"solve_seconds", solve_seconds},     {"solver", solver_report},     {"aligned_to_nominal", aligned_to_nominal},
          {"alignment_rms_mm", alignment_rms_mm}, {"outlier_views", outliers},
          {"outlier_corners", num_outlier_corners}};
}

RigCalibrationResult CalibrateRig(const std::vector<CalibrationCamera>& cameras, const BoardSpec& board,
                                  const std::vector<BoardDetection>& detections, const RigCalibrationOptions& options) {
  options.Check();
  board.Check();
  const std::vector<Eigen::Vector3d> X = board.CornerPositions();
  std::map<std::string, int> camera_index;
  for (size_t i = 0; i < cameras.size(); ++i) {
    if (!camera_index.emplace(cameras[i].id, static_cast<int>(i)).second)
      throw InputError(Concat("rig calibration: camera '", cameras[i].id, "' listed twice"));
  }

  // Usable detections per camera.
  const int num_cameras = static_cast<int>(cameras.size());
  std::vector<std::vector<const BoardDetection*>> by_camera(num_cameras);
  for (const BoardDetection& d : detections) {
    const auto it = camera_index.find(d.camera_id);
    if (it == camera_index.end())
      throw InputError(Concat("rig calibration: detection of view '", d.view_id, "' names unknown camera '",
                              d.camera_id, "'"));
    if (!d.Found() || static_cast<int>(d.corner_ids.size()) < options.min_corners_per_view) continue;
    for (int id : d.corner_ids)
      if (id < 0 || id >= board.NumCorners())
        throw InputError(Concat("rig calibration: camera '", d.camera_id, "' view '", d.view_id, "': corner id ", id,
                                " outside the board (", board.NumCorners(), " corners)"));
    if (!SpansTwoDimensions(d, board)) continue;
    by_camera[it->second].push_back(&d);
  }

  RigCalibrationResult result;
  // Initial intrinsics.
  std::vector<std::optional<CameraIntrinsics>> init(num_cameras);
  for (int c = 0; c < num_cameras; ++c) {
    const CalibrationCamera& cam = cameras[c];
    if (by_camera[c].empty()) {
      result.uncalibrated.push_back(cam.id + ": the board was not found in any of its images");
      continue;
    }
    if (options.init_from_nominal_intrinsics && cam.nominal_intrinsics) {
      init[c] = *cam.nominal_intrinsics;
    } else {
      std::string why;
      init[c] = CalibrateOneCamera(cam, by_camera[c], X, options, &why);
      if (!init[c]) result.uncalibrated.push_back(cam.id + ": " + why);
    }
  }

  // Board pose per detection, and the camera-view graph.
  std::map<std::string, int> view_index;
  std::vector<std::string> view_ids;
  struct Edge {
    int camera, view;
    const BoardDetection* detection;
    Rigid3d cam_from_board;
  };
  std::vector<Edge> edges;
  for (int c = 0; c < num_cameras; ++c) {
    if (!init[c]) continue;
    for (const BoardDetection* d : by_camera[c]) {
      double rms = 0;
      const auto pose = SolveBoardPose(*init[c], *d, X, &rms);
      if (!pose) continue;
      const auto [it, added] = view_index.emplace(d->view_id, static_cast<int>(view_ids.size()));
      if (added) view_ids.push_back(d->view_id);
      edges.push_back({c, it->second, d, *pose});
    }
  }
  if (edges.empty()) throw InputError("rig calibration: no usable board detection (board not found, or too few corners)");

  // Maximum spanning tree (Prim) from the camera with the most corners seen.
  const int num_views = static_cast<int>(view_ids.size());
  std::vector<std::vector<int>> node_edges(num_cameras + num_views);  // cameras first, then views
  std::vector<int> corners_seen(num_cameras, 0);
  for (size_t e = 0; e < edges.size(); ++e) {
    node_edges[edges[e].camera].push_back(static_cast<int>(e));
    node_edges[num_cameras + edges[e].view].push_back(static_cast<int>(e));
    corners_seen[edges[e].camera] += static_cast<int>(edges[e].detection->corner_ids.size());
  }
  const int root = static_cast<int>(std::max_element(corners_seen.begin(), corners_seen.end()) - corners_seen.begin());
  std::vector<std::optional<Rigid3d>> world_from_cam(num_cameras), world_from_board(num_views);
  world_from_cam[root] = cameras[root].nominal_cam_from_world && options.align_to_nominal
                             ? cameras[root].nominal_cam_from_world->Inverse()
                             : Rigid3d();
  std::priority_queue<std::pair<int, int>> queue;  // (corners, edge)
  const auto push_edges = [&](int node) {
    for (int e : node_edges[node]) queue.emplace(static_cast<int>(edges[e].detection->corner_ids.size()), e);
  };
  push_edges(root);
  while (!queue.empty()) {
    const Edge& e = edges[queue.top().second];
    queue.pop();
    if (world_from_cam[e.camera] && !world_from_board[e.view]) {
      world_from_board[e.view] = *world_from_cam[e.camera] * e.cam_from_board;
      push_edges(num_cameras + e.view);
    } else if (!world_from_cam[e.camera] && world_from_board[e.view]) {
      world_from_cam[e.camera] = *world_from_board[e.view] * e.cam_from_board.Inverse();
      push_edges(e.camera);
    }
  }

  Problem P;
  P.root_camera = root;
  P.intrinsics.resize(num_cameras);
  P.cam_from_world.resize(num_cameras);
  P.world_from_board.resize(num_views);
  P.aspect.assign(num_cameras, 0.0);
  for (int c = 0; c < num_cameras; ++c) {
    if (!world_from_cam[c]) {
      if (init[c]) result.uncalibrated.push_back(cameras[c].id + ": shares no board view with the rest of the rig");
      continue;
    }
    P.intrinsics[c] = FromIntrinsics(*init[c]);
    P.cam_from_world[c] = ToPose6(world_from_cam[c]->Inverse());
    if (options.fix_aspect_ratio) P.aspect[c] = init[c]->fy / init[c]->fx;
  }
  for (int v = 0; v < num_views; ++v)
    if (world_from_board[v]) P.world_from_board[v] = ToPose6(*world_from_board[v]);
  for (const Edge& e : edges) {
    if (!world_from_cam[e.camera] || !world_from_board[e.view]) continue;
    for (size_t i = 0; i < e.detection->corner_ids.size(); ++i)
      P.observations.push_back({e.camera, e.view, e.detection->corners[i], X[e.detection->corner_ids[i]]});
  }
  result.initial_rms_px = Rms(P);

  SolveOutcome outcome = Adjust(P, options);
  result.iterations = outcome.iterations;
  result.solve_seconds = outcome.seconds;
  result.solver_report = outcome.report;

  // Outlier views: reproject worse than the threshold after the first adjustment.
  std::map<std::pair<int, int>, std::pair<double, int>> per_view;  // (camera, view) -> (sum sq, n)
  for (const auto& o : P.observations) {
    auto& acc = per_view[{o.camera, o.view}];
    acc.first += std::pow(ResidualNorm(P, o), 2);
    acc.second += 1;
  }
  std::set<std::pair<int, int>> outliers;
  for (const auto& [key, acc] : per_view) {
    const double rms = std::sqrt(acc.first / acc.second);
    if (rms > options.outlier_view_rms_px) {
      outliers.insert(key);
      result.outlier_views.push_back({cameras[key.first].id, view_ids[key.second], acc.second, rms});
    }
  }
  std::vector<bool> bad_corner(P.observations.size(), false);
  for (size_t i = 0; i < P.observations.size(); ++i) {
    const Observation& o = P.observations[i];
    if (!outliers.count({o.camera, o.view}) && ResidualNorm(P, o) > options.outlier_corner_px) {
      bad_corner[i] = true;
      ++result.num_outlier_corners;
    }
  }
  if (options.drop_outliers && (!outliers.empty() || result.num_outlier_corners > 0)) {
    std::vector<Observation> kept;
    for (size_t i = 0; i < P.observations.size(); ++i)
      if (!bad_corner[i] && !outliers.count({P.observations[i].camera, P.observations[i].view}))
        kept.push_back(P.observations[i]);
    const std::vector<Observation> all = P.observations;
    P.observations = std::move(kept);
    outcome = Adjust(P, options);
    result.iterations += outcome.iterations;
    result.solve_seconds += outcome.seconds;
    result.solver_report += "; " + outcome.report;
    for (auto& v : result.outlier_views) {
      double ss = 0;
      int n = 0;
      for (const auto& o : all)
        if (cameras[o.camera].id == v.camera_id && view_ids[o.view] == v.view_id) ss += std::pow(ResidualNorm(P, o), 2), ++n;
      v.final_rms_px = n ? std::sqrt(ss / n) : 0;
    }
  }

  // Statistics.
  std::vector<std::vector<double>> errors(num_cameras);
  std::vector<std::set<int>> views_of(num_cameras);
  std::set<int> used_views;
  double sum_sq = 0, sum = 0;
  for (const auto& o : P.observations) {
    const double e = ResidualNorm(P, o);
    errors[o.camera].push_back(e);
    views_of[o.camera].insert(o.view);
    used_views.insert(o.view);
    sum_sq += e * e;
    sum += e;
  }
  result.num_observations = static_cast<int>(P.observations.size());
  result.num_views = static_cast<int>(used_views.size());
  if (result.num_observations > 0) {
    result.rms_px = std::sqrt(sum_sq / result.num_observations);
    result.mean_px = sum / result.num_observations;
  }

  // Gauge: a rigid fit of the centres onto the nominal ones.
  std::vector<int> calibrated;
  for (int c = 0; c < num_cameras; ++c) {
    if (!errors[c].empty())
      calibrated.push_back(c);
    else if (world_from_cam[c])
      result.uncalibrated.push_back(cameras[c].id + ": every view of it was an outlier");
  }
  if (calibrated.empty()) throw InputError("rig calibration: no camera could be calibrated");
  Rigid3d nominal_from_world;
  std::vector<int> with_nominal;
  for (int c : calibrated)
    if (cameras[c].nominal_cam_from_world) with_nominal.push_back(c);
  if (options.align_to_nominal && with_nominal.size() >= 3) {
    Vertices src(with_nominal.size(), 3), dst(with_nominal.size(), 3);
    for (size_t i = 0; i < with_nominal.size(); ++i) {
      src.row(i) = FromPose6(P.cam_from_world[with_nominal[i]]).Inverse().translation.transpose();
      dst.row(i) = cameras[with_nominal[i]].nominal_cam_from_world->Inverse().translation.transpose();
    }
    nominal_from_world = FitRigid(src, dst);
    double s = 0;
    for (size_t i = 0; i < with_nominal.size(); ++i)
      s += (nominal_from_world * Eigen::Vector3d(src.row(i).transpose()) - Eigen::Vector3d(dst.row(i).transpose()))
               .squaredNorm();
    result.aligned_to_nominal = true;
    result.alignment_rms_mm = std::sqrt(s / with_nominal.size());
  }
  const Rigid3d world_from_nominal = nominal_from_world.Inverse();
  for (int c : calibrated) {
    CalibratedCamera cam;
    cam.id = cameras[c].id;
    cam.width = cameras[c].width;
    cam.height = cameras[c].height;
    cam.intrinsics = ToIntrinsics(P.intrinsics[c], P.aspect[c]);
    cam.cam_from_world = FromPose6(P.cam_from_world[c]) * world_from_nominal;
    result.cameras.push_back(cam);
    CameraCalibrationStats st;
    st.camera_id = cam.id;
    st.num_views = static_cast<int>(views_of[c].size());
    st.num_points = static_cast<int>(errors[c].size());
    double ss = 0, s1 = 0, mx = 0;
    for (double e : errors[c]) {
      ss += e * e;
      s1 += e;
      mx = std::max(mx, e);
    }
    st.rms_px = std::sqrt(ss / errors[c].size());
    st.mean_px = s1 / errors[c].size();
    st.max_px = mx;
    result.camera_stats.push_back(st);
  }
  for (int v : used_views) result.world_from_board[view_ids[v]] = nominal_from_world * FromPose6(P.world_from_board[v]);
  return result;
}

}  // namespace hs::capture
