#include "sim/board_renderer.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "core/error.h"

namespace hs::sim {

namespace {

uint64_t Mix(uint64_t h, uint64_t v) {
  h ^= v + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2);
  return h * 1099511628211ULL;
}

uint64_t HashString(const std::string& s) {
  uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ULL;
  return h;
}

}  // namespace

void BoardRenderOptions::Check() const {
  const auto fail = [](const char* field, double v, const char* rule) {
    throw InputError(Concat("board render options: ", field, " must be ", rule, " (got ", v, ")"));
  };
  if (texture_px_per_mm < 2) fail("texture_px_per_mm", texture_px_per_mm, ">= 2");
  if (supersampling < 1) fail("supersampling", supersampling, ">= 1");
  if (ray_grid_px < 1) fail("ray_grid_px", ray_grid_px, ">= 1");
  if (margin_mm < 0) fail("margin_mm", margin_mm, ">= 0");
  if (vignetting < 0 || vignetting > 1) fail("vignetting", vignetting, "in [0, 1]");
  if (light_incidence < 0 || light_incidence > 1) fail("light_incidence", light_incidence, "in [0, 1]");
  if (blur_sigma_px < 0) fail("blur_sigma_px", blur_sigma_px, ">= 0");
  if (noise_sigma_dn < 0) fail("noise_sigma_dn", noise_sigma_dn, ">= 0");
}

BoardRenderer::BoardRenderer(capture::BoardSpec board, BoardRenderOptions options)
    : board_(std::move(board)), options_(options) {
  options_.Check();
  board_.Check();
  cv::Mat img = capture::DrawBoard(board_, options_.texture_px_per_mm);
  img.convertTo(texture_, CV_32F, 1.0 / 255.0);
}

cv::Mat BoardRenderer::Render(const CalibratedCamera& camera, const Rigid3d& world_from_board, uint64_t frame_key,
                              double gain) const {
  HS_CHECK(camera.width > 0 && camera.height > 0, "camera ", camera.id, " size ", camera.width, "x", camera.height);
  const int W = camera.width, H = camera.height;
  const BoardRenderOptions& o = options_;
  cv::Mat image(H, W, CV_32F);
  // Background: a soft vertical gradient.
  for (int y = 0; y < H; ++y) image.row(y).setTo(o.background_dn * (0.8 + 0.4 * y / H) * gain);

  const Rigid3d board_from_cam = (camera.cam_from_world * world_from_board).Inverse();
  const Eigen::Vector3d oc = board_from_cam.translation;  // camera centre, board frame
  const Eigen::Matrix3d R = board_from_cam.rotation.toRotationMatrix();
  const bool front = oc.z() < 0;
  // (xn, yn, 1) -> homogeneous board (x, y, w): the ray meets z = 0 at s = -oc.z / d.z.
  Eigen::Matrix3d M;
  M.row(0) = oc.x() * R.row(2) - oc.z() * R.row(0);
  M.row(1) = oc.y() * R.row(2) - oc.z() * R.row(1);
  M.row(2) = R.row(2);
  const double sign = oc.z() < 0 ? 1.0 : -1.0;  // s > 0 <=> sign * d.z > 0

  // Image region the card covers: its outline, densely projected.
  const double m = o.margin_mm, bw = board_.WidthMm(), bh = board_.HeightMm();
  double x0 = W, y0 = H, x1 = -1, y1 = -1;
  bool behind = false;
  const int steps = 64;
  for (int i = 0; i <= steps; ++i) {
    const double t = static_cast<double>(i) / steps;
    for (const Eigen::Vector3d& p :
         {Eigen::Vector3d(-m + t * (bw + 2 * m), -m, 0), Eigen::Vector3d(-m + t * (bw + 2 * m), bh + m, 0),
          Eigen::Vector3d(-m, -m + t * (bh + 2 * m), 0), Eigen::Vector3d(bw + m, -m + t * (bh + 2 * m), 0)}) {
      const auto px = camera.Project(world_from_board * p);
      if (!px) {
        behind = true;
        continue;
      }
      x0 = std::min(x0, px->x());
      y0 = std::min(y0, px->y());
      x1 = std::max(x1, px->x());
      y1 = std::max(y1, px->y());
    }
  }
  if (behind) x0 = 0, y0 = 0, x1 = W - 1, y1 = H - 1;
  const int bx0 = std::max(0, static_cast<int>(std::floor(x0)) - 2), by0 = std::max(0, static_cast<int>(std::floor(y0)) - 2);
  const int bx1 = std::min(W - 1, static_cast<int>(std::ceil(x1)) + 2), by1 = std::min(H - 1, static_cast<int>(std::ceil(y1)) + 2);

  if (bx0 <= bx1 && by0 <= by1) {
    // Exact undistortion on a grid with nodes at pixel-edge coordinates.
    const int g = o.ray_grid_px;
    const double gx0 = bx0 - 0.5, gy0 = by0 - 0.5;
    const int gw = (bx1 - bx0 + 1) / g + 2, gh = (by1 - by0 + 1) / g + 2;
    std::vector<Eigen::Vector2d> grid(static_cast<size_t>(gw) * gh);
    for (int j = 0; j < gh; ++j)
      for (int i = 0; i < gw; ++i) grid[j * gw + i] = camera.intrinsics.Normalize({gx0 + i * g, gy0 + j * g});
    const auto normalized = [&](double px, double py) {
      const double u = (px - gx0) / g, v = (py - gy0) / g;
      const int i = std::min(gw - 2, static_cast<int>(u)), j = std::min(gh - 2, static_cast<int>(v));
      const double a = u - i, b = v - j;
      return (1 - b) * ((1 - a) * grid[j * gw + i] + a * grid[j * gw + i + 1]) +
             b * ((1 - a) * grid[(j + 1) * gw + i] + a * grid[(j + 1) * gw + i + 1]);
    };
    const int S = o.supersampling;
    const double ppm = o.texture_px_per_mm;
    const int tw = texture_.cols, th = texture_.rows;
    const Eigen::Vector3d normal_cam = board_from_cam.rotation.conjugate() * Eigen::Vector3d::UnitZ();
    // Board coordinates of an image point; false where the ray misses the card.
    const auto board_point = [&](double px, double py, double* bx, double* by) {
      const Eigen::Vector2d n = normalized(px, py);
      const Eigen::Vector3d d(n.x(), n.y(), 1.0);
      const Eigen::Vector3d h = M * d;
      if (sign * R.row(2).dot(d) <= 0) return false;
      *bx = h.x() / h.z();
      *by = h.y() / h.z();
      return *bx >= -m && *by >= -m && *bx <= bw + m && *by <= bh + m;
    };
    const auto texel = [&](int i, int j) {
      if (i < 0 || j < 0 || i >= tw || j >= th) return 1.0;  // the white margin
      return static_cast<double>(texture_.at<float>(j, i));
    };
    // -1: off the card; else the texel value there (the texture is black or white).
    const auto texel_class = [&](double px, double py) {
      double bx, by;
      if (!board_point(px, py, &bx, &by)) return -1.0;
      if (!front) return 1.0;
      return texel(static_cast<int>(std::floor(bx * ppm)), static_cast<int>(std::floor(by * ppm)));
    };
    const int nx = bx1 - bx0 + 2;
    std::vector<double> top(nx), bottom(nx);
    for (int i = 0; i < nx; ++i) top[i] = texel_class(bx0 + i - 0.5, by0 - 0.5);
    for (int y = by0; y <= by1; ++y) {
      float* row = image.ptr<float>(y);
      for (int i = 0; i < nx; ++i) bottom[i] = texel_class(bx0 + i - 0.5, y + 0.5);
      for (int x = bx0; x <= bx1; ++x) {
        const int i = x - bx0;
        double acc = 0;
        int on_card = 0;
        const double c = top[i];
        if (c >= 0 && top[i + 1] == c && bottom[i] == c && bottom[i + 1] == c && texel_class(x, y) == c) {
          // Corners and centre agree: no edge crosses this pixel (the smallest
          // printed feature, a marker bit, spans several pixels).
          acc = c * S * S;
          on_card = S * S;
        } else if (c >= 0 || top[i + 1] >= 0 || bottom[i] >= 0 || bottom[i + 1] >= 0 || texel_class(x, y) >= 0) {
          // (all five off the card: at most a sliver of card edge, left out)
          for (int sy = 0; sy < S; ++sy) {
            for (int sx = 0; sx < S; ++sx) {
              double bx, by;
              if (!board_point(x - 0.5 + (sx + 0.5) / S, y - 0.5 + (sy + 0.5) / S, &bx, &by)) continue;
              ++on_card;
              if (!front) {
                acc += 1.0;
                continue;
              }
              // Bilinear texture sample; texel (i, j) centred at ((i + 0.5) / ppm, (j + 0.5) / ppm).
              const double u = bx * ppm - 0.5, v = by * ppm - 0.5;
              const int iu = static_cast<int>(std::floor(u)), iv = static_cast<int>(std::floor(v));
              const double a = u - iu, b = v - iv;
              acc += (1 - b) * ((1 - a) * texel(iu, iv) + a * texel(iu + 1, iv)) +
                     b * ((1 - a) * texel(iu, iv + 1) + a * texel(iu + 1, iv + 1));
            }
          }
        }
        if (on_card == 0) continue;
        const Eigen::Vector2d nc = normalized(x, y);
        const Eigen::Vector3d ray = Eigen::Vector3d(nc.x(), nc.y(), 1.0).normalized();
        const double cos_axis = ray.z();
        const double vignette = 1.0 - o.vignetting * (1.0 - std::pow(cos_axis, 4));
        const double incidence = std::abs(ray.dot(normal_cam));
        const double light = vignette * (1.0 - o.light_incidence + o.light_incidence * incidence) * gain;
        const double level = front ? o.black_dn + (o.white_dn - o.black_dn) * (acc / on_card) : o.back_dn;
        const double cover = static_cast<double>(on_card) / (S * S);
        row[x] = static_cast<float>(cover * level * light + (1 - cover) * row[x]);
      }
      std::swap(top, bottom);
    }
  }
  if (o.blur_sigma_px > 0) cv::GaussianBlur(image, image, cv::Size(0, 0), o.blur_sigma_px);
  if (o.noise_sigma_dn > 0) {
    cv::Mat noise(H, W, CV_32F);
    cv::RNG rng(Mix(Mix(o.seed, HashString(camera.id)), frame_key));
    rng.fill(noise, cv::RNG::NORMAL, 0.0, o.noise_sigma_dn);
    image += noise;
  }
  cv::Mat out;
  image.convertTo(out, CV_8U);  // rounds and saturates
  return out;
}

std::vector<int> VisibleCorners(const CalibratedCamera& camera, const capture::BoardSpec& board,
                                const Rigid3d& world_from_board, double margin_px, double max_view_angle_deg) {
  const Rigid3d board_from_cam = (camera.cam_from_world * world_from_board).Inverse();
  std::vector<int> ids;
  if (board_from_cam.translation.z() >= 0) return ids;  // behind the printed face
  const std::vector<Eigen::Vector3d> X = board.CornerPositions();
  const double cos_max = std::cos(max_view_angle_deg * M_PI / 180.0);
  for (size_t i = 0; i < X.size(); ++i) {
    const Eigen::Vector3d to_cam = (board_from_cam.translation - X[i]).normalized();
    if (-to_cam.z() < cos_max) continue;
    const auto px = camera.Project(world_from_board * X[i]);
    if (px && camera.InImage(*px, margin_px)) ids.push_back(static_cast<int>(i));
  }
  return ids;
}

void BoardPoseOptions::Check() const {
  const auto fail = [](const char* field, double v, const char* rule) {
    throw InputError(Concat("board pose options: ", field, " must be ", rule, " (got ", v, ")"));
  };
  if (num_poses < 1) fail("num_poses", num_poses, ">= 1");
  if (volume_radius_mm < 0) fail("volume_radius_mm", volume_radius_mm, ">= 0");
  if (max_tilt_deg < 0 || max_tilt_deg >= 89) fail("max_tilt_deg", max_tilt_deg, "in [0, 89)");
  if (max_view_angle_deg <= 0 || max_view_angle_deg >= 90) fail("max_view_angle_deg", max_view_angle_deg, "in (0, 90)");
  if (min_corner_fraction <= 0 || min_corner_fraction > 1) fail("min_corner_fraction", min_corner_fraction, "in (0, 1]");
  if (min_cameras_per_pose < 1) fail("min_cameras_per_pose", min_cameras_per_pose, ">= 1");
  if (max_attempts_per_pose < 1) fail("max_attempts_per_pose", max_attempts_per_pose, ">= 1");
}

int BoardPoseSet::MinViewsPerCamera() const {
  return views_per_camera.empty() ? 0 : *std::min_element(views_per_camera.begin(), views_per_camera.end());
}

BoardPoseSet GenerateBoardPoses(const std::vector<CalibratedCamera>& cameras, const capture::BoardSpec& board,
                                const BoardPoseOptions& options) {
  options.Check();
  board.Check();
  HS_CHECK(!cameras.empty(), "no cameras");
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const auto random_unit = [&] {
    Eigen::Vector3d v(gauss(rng), gauss(rng), gauss(rng));
    return v.normalized();
  };
  std::vector<int> order(cameras.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  std::shuffle(order.begin(), order.end(), rng);

  const int needed_corners = static_cast<int>(std::ceil(options.min_corner_fraction * board.NumCorners()));
  BoardPoseSet set;
  set.views_per_camera.assign(cameras.size(), 0);
  const Eigen::Vector3d half(board.WidthMm() / 2, board.HeightMm() / 2, 0);
  for (int k = 0; k < options.num_poses; ++k) {
    const CalibratedCamera& aim = cameras[order[k % order.size()]];
    Rigid3d best_pose;
    std::vector<int> best_cams;
    for (int attempt = 0; attempt < options.max_attempts_per_pose; ++attempt) {
      // Centre uniformly in the ball.
      Eigen::Vector3d centre = options.volume_center + random_unit() * options.volume_radius_mm * std::cbrt(uni(rng));
      // Face towards the aimed camera, tilted by up to max_tilt in a random direction.
      const Eigen::Vector3d to_cam = (aim.Center() - centre).normalized();
      const double tilt = options.max_tilt_deg * M_PI / 180.0 * std::sqrt(uni(rng));
      Eigen::Vector3d axis = to_cam.cross(random_unit());
      if (axis.norm() < 1e-6) axis = to_cam.unitOrthogonal();
      const Eigen::Vector3d face = Eigen::AngleAxisd(tilt, axis.normalized()) * to_cam;
      // Board z points into the board, away from the viewer; x in-plane at a random angle.
      const Eigen::Vector3d z = -face;
      const Eigen::Vector3d e1 = z.unitOrthogonal(), e2 = z.cross(e1);
      const double phi = 2 * M_PI * uni(rng);
      const Eigen::Vector3d x = std::cos(phi) * e1 + std::sin(phi) * e2;
      Eigen::Matrix3d Rwb;
      Rwb.col(0) = x;
      Rwb.col(1) = z.cross(x);
      Rwb.col(2) = z;
      const Rigid3d pose(Rwb, centre - Rwb * half);
      std::vector<int> cams;
      for (size_t c = 0; c < cameras.size(); ++c)
        if (static_cast<int>(VisibleCorners(cameras[c], board, pose, 10.0, options.max_view_angle_deg).size()) >=
            needed_corners)
          cams.push_back(static_cast<int>(c));
      if (cams.size() > best_cams.size() || attempt == 0) {
        best_pose = pose;
        best_cams = cams;
      }
      if (static_cast<int>(cams.size()) >= options.min_cameras_per_pose) break;
      ++set.rejected_draws;
    }
    set.world_from_board.push_back(best_pose);
    for (int c : best_cams) ++set.views_per_camera[c];
    set.cameras_of_pose.push_back(best_cams);
  }
  return set;
}

std::vector<CalibratedCamera> PerturbCameras(const std::vector<CalibratedCamera>& nominal,
                                             const CameraPerturbation& p) {
  HS_CHECK(p.dist_centre.size() == 5 && p.dist_range.size() == 5, "5 distortion coefficients");
  std::mt19937_64 rng(p.seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<CalibratedCamera> truth = nominal;
  for (auto& c : truth) {
    auto& k = c.intrinsics;
    k.fx *= 1.0 + p.focal_fraction * u(rng);
    k.fy = k.fx * (1.0 + p.aspect_fraction * u(rng));
    k.cx += p.principal_px * u(rng);
    k.cy += p.principal_px * u(rng);
    k.dist.resize(5);
    for (int i = 0; i < 5; ++i) k.dist[i] = p.dist_centre[i] + p.dist_range[i] * u(rng);
    const Eigen::Vector3d centre = c.Center() + Eigen::Vector3d(u(rng), u(rng), u(rng)) * p.centre_mm;
    const Eigen::Vector3d axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    const Eigen::Quaterniond q =
        c.cam_from_world.rotation * Eigen::Quaterniond(Eigen::AngleAxisd(p.rotation_deg * M_PI / 180 * u(rng), axis));
    c.cam_from_world = Rigid3d(q, -(q * centre));
  }
  return truth;
}

BoardFrameSource::BoardFrameSource(std::shared_ptr<const BoardRenderer> renderer, std::vector<CalibratedCamera> truth)
    : renderer_(std::move(renderer)), truth_(std::move(truth)) {
  HS_CHECK(renderer_ != nullptr, "no renderer");
}

void BoardFrameSource::SetPose(const Rigid3d& world_from_board, uint64_t pose_key) {
  std::lock_guard<std::mutex> lock(mutex_);
  world_from_board_ = world_from_board;
  pose_key_ = pose_key;
}

cv::Mat BoardFrameSource::Render(const capture::FrameRequest& request) {
  const CalibratedCamera* cam = nullptr;
  for (const auto& c : truth_)
    if (c.id == request.camera_id) cam = &c;
  if (!cam) throw InputError(Concat("board frame source: no camera model for '", request.camera_id, "'"));
  if (request.settings.width != cam->width || request.settings.height != cam->height)
    throw InputError(Concat("board frame source: camera '", cam->id, "' configured ", request.settings.width, "x",
                            request.settings.height, " but its model is ", cam->width, "x", cam->height));
  Rigid3d pose;
  uint64_t key = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    pose = world_from_board_;
    key = pose_key_;
  }
  const double gain = request.settings.exposure_us / 8000.0 * std::pow(10.0, request.settings.gain_db / 20.0);
  cv::Mat img = renderer_->Render(*cam, pose, key, gain);
  switch (request.settings.pixel_format) {
    case capture::PixelFormat::kMono8:
      return img;
    case capture::PixelFormat::kMono16: {
      cv::Mat out;
      img.convertTo(out, CV_16U, 256.0);
      return out;
    }
    default:
      throw InputError(Concat("board frame source: camera '", cam->id, "': pixel format ",
                              capture::ToString(request.settings.pixel_format), " not simulated (Mono8, Mono16)"));
  }
}

}  // namespace hs::sim
