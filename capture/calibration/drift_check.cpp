#include "capture/calibration/drift_check.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/calib3d.hpp>
#include <set>
#include <sstream>

#include "core/error.h"

namespace hs::capture {

namespace {

// Board corner seen by a camera whose model is held fixed; the parameter is
// world_from_board (angle-axis, translation).
struct FixedCameraResidual {
  FixedCameraResidual(const CalibratedCamera& cam, const Eigen::Vector2d& px, const Eigen::Vector3d& X)
      : cam(cam), u(px.x()), v(px.y()), bx(X.x()), by(X.y()) {
    R = cam.cam_from_world.rotation.toRotationMatrix();
  }

  template <typename T>
  bool operator()(const T* world_from_board, T* res) const {
    const T pb[3] = {T(bx), T(by), T(0)};
    T pw[3];
    ceres::AngleAxisRotatePoint(world_from_board, pb, pw);
    for (int i = 0; i < 3; ++i) pw[i] += world_from_board[3 + i];
    T pc[3];
    for (int r = 0; r < 3; ++r)
      pc[r] = T(R(r, 0)) * pw[0] + T(R(r, 1)) * pw[1] + T(R(r, 2)) * pw[2] + T(cam.cam_from_world.translation[r]);
    const T x = pc[0] / pc[2], y = pc[1] / pc[2];
    const auto& d = cam.intrinsics.dist;
    const auto at = [&](size_t i) { return T(i < d.size() ? d[i] : 0.0); };
    const T r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
    const T radial = (T(1) + at(0) * r2 + at(1) * r4 + at(4) * r6) / (T(1) + at(5) * r2 + at(6) * r4 + at(7) * r6);
    const T xd = x * radial + T(2) * at(2) * x * y + at(3) * (r2 + T(2) * x * x);
    const T yd = y * radial + at(2) * (r2 + T(2) * y * y) + T(2) * at(3) * x * y;
    res[0] = T(cam.intrinsics.fx) * xd + T(cam.intrinsics.cx) - T(u);
    res[1] = T(cam.intrinsics.fy) * yd + T(cam.intrinsics.cy) - T(v);
    return true;
  }

  const CalibratedCamera& cam;
  double u, v, bx, by;
  Eigen::Matrix3d R;
};

struct Member {
  int camera;
  const BoardDetection* detection;
};

// world_from_board from angle-axis (3) and translation (3).
Rigid3d PoseFromParameters(const double* pose) {
  const Eigen::Vector3d r(pose[0], pose[1], pose[2]);
  const Eigen::Quaterniond q =
      r.norm() < 1e-15 ? Eigen::Quaterniond::Identity() : Eigen::Quaterniond(Eigen::AngleAxisd(r.norm(), r.normalized()));
  return Rigid3d(q, Eigen::Vector3d(pose[3], pose[4], pose[5]));
}

// The board pose seen by `members`: PnP in the camera with the most corners,
// then all members' corners (Huber loss), then again without the corners
// farther than outlier_corner_px from that estimate.
std::optional<Rigid3d> EstimateBoardPose(const std::vector<CalibratedCamera>& cameras, const std::vector<Member>& members,
                                         const std::vector<Eigen::Vector3d>& X, double outlier_corner_px) {
  const Member& best = *std::max_element(members.begin(), members.end(), [](const Member& a, const Member& b) {
    return a.detection->corner_ids.size() < b.detection->corner_ids.size();
  });
  const CalibratedCamera& cam = cameras[best.camera];
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  for (size_t i = 0; i < best.detection->corner_ids.size(); ++i) {
    const Eigen::Vector3d& p = X[best.detection->corner_ids[i]];
    obj.emplace_back(p.x(), p.y(), p.z());
    img.emplace_back(best.detection->corners[i].x(), best.detection->corners[i].y());
  }
  const auto& k = cam.intrinsics;
  const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  cv::Mat rvec, tvec;
  try {
    if (!cv::solvePnP(obj, img, K, k.dist, rvec, tvec, false, cv::SOLVEPNP_IPPE)) return std::nullopt;
  } catch (const cv::Exception&) {
    return std::nullopt;
  }
  cv::Mat Rcv;
  cv::Rodrigues(rvec, Rcv);
  Eigen::Matrix3d R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R(r, c) = Rcv.at<double>(r, c);
  const Rigid3d cam_from_board(R, Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
  const Rigid3d world_from_board = cam.cam_from_world.Inverse() * cam_from_board;

  const Eigen::AngleAxisd aa(world_from_board.rotation);
  double pose[6];
  for (int i = 0; i < 3; ++i) {
    pose[i] = aa.axis()[i] * aa.angle();
    pose[3 + i] = world_from_board.translation[i];
  }
  const auto solve = [&](double max_residual_px) {
    ceres::Problem problem;
    int used = 0;
    for (const Member& m : members)
      for (size_t i = 0; i < m.detection->corner_ids.size(); ++i) {
        const Eigen::Vector3d& Xi = X[m.detection->corner_ids[i]];
        if (max_residual_px > 0) {
          const auto px = cameras[m.camera].Project(PoseFromParameters(pose) * Xi);
          if (!px || (*px - m.detection->corners[i]).norm() > max_residual_px) continue;
        }
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<FixedCameraResidual, 2, 6>(
                                     new FixedCameraResidual(cameras[m.camera], m.detection->corners[i], Xi)),
                                 new ceres::HuberLoss(1.0), pose);
        ++used;
      }
    if (used < 4) return;
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_QR;
    so.max_num_iterations = 50;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
  };
  solve(0);
  solve(outlier_corner_px);
  return PoseFromParameters(pose);
}

std::map<std::string, int> IndexCameras(const std::vector<CalibratedCamera>& cameras) {
  std::map<std::string, int> index;
  for (size_t i = 0; i < cameras.size(); ++i) index[cameras[i].id] = static_cast<int>(i);
  return index;
}

// One camera's corners in one view against the board pose from the others.
struct ViewError {
  double sum_sq = 0, max = 0;
  int points = 0;
  double Rms() const { return std::sqrt(sum_sq / points); }
};

// A camera's verdict from its views: views far above its median view are
// bad detections, left out; the rest must stay under max_rms_px.
CameraDrift JudgeCamera(const std::string& id, const std::vector<ViewError>& views, const DriftCheckOptions& options) {
  CameraDrift cd;
  cd.camera_id = id;
  if (views.empty()) {
    cd.note = "the board was not seen by this camera together with another one";
    return cd;
  }
  cd.checked = true;
  std::vector<double> rms;
  for (const ViewError& v : views) rms.push_back(v.Rms());
  std::sort(rms.begin(), rms.end());
  cd.median_view_rms_px = rms[(rms.size() - 1) / 2];  // the lower median: with two views, the better one
  const double limit = std::max(options.outlier_view_factor * cd.median_view_rms_px, options.max_rms_px);
  double sum_sq = 0;
  std::vector<double> left_out;
  for (const ViewError& v : views) {
    if (v.Rms() > limit) {
      ++cd.num_outlier_views;
      left_out.push_back(v.Rms());
      continue;
    }
    ++cd.num_views;
    cd.num_points += v.points;
    sum_sq += v.sum_sq;
    cd.max_px = std::max(cd.max_px, v.max);
  }
  cd.rms_px = std::sqrt(sum_sq / cd.num_points);  // the median view is always kept
  if (!left_out.empty()) {
    std::ostringstream note;
    note.setf(std::ios::fixed);
    note.precision(2);
    note << left_out.size() << " view(s) left out as bad detections (RMS";
    for (double r : left_out) note << " " << r;
    note << " px; median view " << cd.median_view_rms_px << " px)";
    cd.note = note.str();
  }
  return cd;
}

}  // namespace

void DriftCheckOptions::Check() const {
  if (!(max_rms_px > 0)) throw InputError(Concat("drift check options: max_rms_px must be > 0 (got ", max_rms_px, ")"));
  if (min_corners < 4) throw InputError(Concat("drift check options: min_corners must be >= 4 (got ", min_corners, ")"));
  if (!(outlier_corner_px > 0))
    throw InputError(Concat("drift check options: outlier_corner_px must be > 0 (got ", outlier_corner_px, ")"));
  if (!(outlier_view_factor > 1))
    throw InputError(Concat("drift check options: outlier_view_factor must be > 1 (got ", outlier_view_factor, ")"));
}

int DriftReport::NumChecked() const {
  return static_cast<int>(std::count_if(cameras.begin(), cameras.end(), [](const CameraDrift& c) { return c.checked; }));
}

std::string DriftReport::Summary() const {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(2);
  if (Ok()) {
    out << "no camera moved (" << NumChecked() << "/" << cameras.size() << " cameras checked)\n";
  } else {
    out << "cameras moved since calibration:";
    for (const std::string& id : moved)
      for (const auto& c : cameras)
        if (c.camera_id == id) out << " " << id << " (" << c.rms_px << " px)";
    out << "\n";
  }
  return out.str();
}

nlohmann::json DriftReport::ToJson() const {
  nlohmann::json cams = nlohmann::json::array();
  for (const auto& c : cameras)
    cams.push_back({{"id", c.camera_id}, {"checked", c.checked}, {"moved", c.moved}, {"views", c.num_views},
                    {"outlier_views", c.num_outlier_views}, {"points", c.num_points}, {"rms_px", c.rms_px},
                    {"median_view_rms_px", c.median_view_rms_px}, {"max_px", c.max_px}, {"note", c.note}});
  return {{"ok", Ok()}, {"moved", moved}, {"checked", NumChecked()}, {"cameras", cams}};
}

DriftReport CheckDriftWithBoard(const std::vector<CalibratedCamera>& cameras, const BoardSpec& board,
                                const std::vector<BoardDetection>& detections, const DriftCheckOptions& options) {
  options.Check();
  board.Check();
  const std::vector<Eigen::Vector3d> X = board.CornerPositions();
  const auto index = IndexCameras(cameras);
  std::map<std::string, std::vector<Member>> views;
  for (const BoardDetection& d : detections) {
    const auto it = index.find(d.camera_id);
    if (it == index.end())
      throw InputError(Concat("drift check: view '", d.view_id, "': camera '", d.camera_id, "' is not in the calibration"));
    for (int id : d.corner_ids)
      if (id < 0 || id >= board.NumCorners())
        throw InputError(Concat("drift check: camera '", d.camera_id, "': corner id ", id, " outside the board"));
    if (d.Found() && static_cast<int>(d.corner_ids.size()) >= options.min_corners) views[d.view_id].push_back({it->second, &d});
  }

  const int n = static_cast<int>(cameras.size());
  std::set<int> excluded;
  DriftReport report;
  while (true) {
    std::vector<std::vector<ViewError>> errors(n);  // per camera, one per usable view
    for (const auto& [view_id, members] : views) {
      for (const Member& m : members) {
        std::vector<Member> others;
        for (const Member& o : members)
          if (o.camera != m.camera && !excluded.count(o.camera)) others.push_back(o);
        if (others.empty()) continue;
        const auto world_from_board = EstimateBoardPose(cameras, others, X, options.outlier_corner_px);
        if (!world_from_board) continue;
        ViewError v;
        for (size_t i = 0; i < m.detection->corner_ids.size(); ++i) {
          const auto px = cameras[m.camera].Project(*world_from_board * X[m.detection->corner_ids[i]]);
          const double e = px ? (*px - m.detection->corners[i]).norm() : 1e6;
          v.sum_sq += e * e;
          v.max = std::max(v.max, e);
        }
        v.points = static_cast<int>(m.detection->corner_ids.size());
        errors[m.camera].push_back(v);
      }
    }
    report.cameras.clear();
    int worst = -1;
    double worst_rms = options.max_rms_px;
    for (int c = 0; c < n; ++c) {
      CameraDrift cd = JudgeCamera(cameras[c].id, errors[c], options);
      if (cd.checked) {
        cd.moved = excluded.count(c) > 0;
        if (!cd.moved && cd.rms_px > worst_rms) {
          worst_rms = cd.rms_px;
          worst = c;
        }
      }
      report.cameras.push_back(cd);
    }
    if (worst < 0) break;
    excluded.insert(worst);
    report.moved.push_back(cameras[worst].id);
  }
  for (auto& cd : report.cameras)
    if (std::find(report.moved.begin(), report.moved.end(), cd.camera_id) != report.moved.end()) cd.moved = true;
  return report;
}

DriftReport CheckDriftWithPoints(const std::vector<CalibratedCamera>& cameras,
                                 const std::vector<Eigen::Vector3d>& points_world,
                                 const std::vector<PointObservation>& observations, const DriftCheckOptions& options) {
  options.Check();
  const auto index = IndexCameras(cameras);
  const int n = static_cast<int>(cameras.size());
  std::vector<double> sum_sq(n, 0), max_e(n, 0);
  std::vector<int> points(n, 0);
  for (const PointObservation& o : observations) {
    const auto it = index.find(o.camera_id);
    if (it == index.end()) throw InputError(Concat("drift check: camera '", o.camera_id, "' is not in the calibration"));
    if (o.point < 0 || o.point >= static_cast<int>(points_world.size()))
      throw InputError(Concat("drift check: camera '", o.camera_id, "': point ", o.point, " of ", points_world.size()));
    const auto px = cameras[it->second].Project(points_world[o.point]);
    const double e = px ? (*px - o.pixel).norm() : 1e6;
    sum_sq[it->second] += e * e;
    max_e[it->second] = std::max(max_e[it->second], e);
    ++points[it->second];
  }
  DriftReport report;
  std::vector<std::pair<double, std::string>> moved;
  for (int c = 0; c < n; ++c) {
    CameraDrift cd;
    cd.camera_id = cameras[c].id;
    cd.num_points = points[c];
    cd.checked = points[c] > 0;
    if (cd.checked) {
      cd.num_views = 1;
      cd.rms_px = std::sqrt(sum_sq[c] / points[c]);
      cd.max_px = max_e[c];
      cd.moved = cd.rms_px > options.max_rms_px;
      if (cd.moved) moved.emplace_back(-cd.rms_px, cd.camera_id);
    } else {
      cd.note = "no known point observed";
    }
    report.cameras.push_back(cd);
  }
  std::sort(moved.begin(), moved.end());
  for (const auto& m : moved) report.moved.push_back(m.second);
  return report;
}

}  // namespace hs::capture
