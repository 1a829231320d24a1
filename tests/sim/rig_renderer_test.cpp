// Rig renderer: exact geometry, multi-view consistent texture, optics, sensor,
// tremor, determinism, thread safety, ground truth files. A small 5-camera rig
// (480x360, fx 560, OpenCV distortion like sim-50's) keeps the run short.
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <functional>
#include <random>
#include <unistd.h>

#include "capture/capture_set.h"
#include "capture/hand_coverage.h"
#include "capture/quality_gate.h"
#include "capture/rig.h"
#include "capture/sim_camera.h"
#include "core/error.h"
#include "core/mesh_measures.h"
#include "core/surface_distance.h"
#include "sim/hand_shape.h"
#include "sim/rig_renderer.h"
#include "sim/rig_truth.h"
#include "tests/input_error_message.h"

namespace hs::sim {
namespace {

namespace fs = std::filesystem;

CalibratedCamera TestCamera(const std::string& id, const Eigen::Vector3d& centre, const Eigen::Vector3d& up,
                            std::vector<double> dist = {-0.05, 0.02, 0.0, 0.0, 0.0}) {
  CalibratedCamera c;
  c.id = id;
  c.width = 480;
  c.height = 360;
  c.intrinsics.fx = c.intrinsics.fy = 560;
  c.intrinsics.cx = 239.5;
  c.intrinsics.cy = 179.5;
  c.intrinsics.dist = std::move(dist);
  c.cam_from_world = capture::LookAt(centre, Eigen::Vector3d::Zero(), up);
  return c;
}

// cam0 palmar, cam1 its neighbour 20 degrees away, cam2 radial, cam3 dorsal, cam4 oblique.
std::vector<CalibratedCamera> TestCameras() {
  return {TestCamera("cam0", {0, 0, 300}, {0, 1, 0}), TestCamera("cam1", {100, 20, 282}, {0, 1, 0}),
          TestCamera("cam2", {300, 0, 0}, {0, 0, 1}), TestCamera("cam3", {0, 0, -300}, {0, 1, 0}),
          TestCamera("cam4", {-190, 120, 190}, {0, 1, 0})};
}

capture::CameraSettings Settings(const CalibratedCamera& c, double exposure_us = 8000, double gain_db = 0,
                                 capture::PixelFormat format = capture::PixelFormat::kMono8) {
  capture::CameraSettings s;
  s.width = c.width;
  s.height = c.height;
  s.exposure_us = exposure_us;
  s.gain_db = gain_db;
  s.pixel_format = format;
  return s;
}

// The population-mean hand, fingers slightly flexed, tilted in the rig (0.8 mm grid: a quicker build).
RigScene MakeTestScene() {
  HandPosture posture;
  for (int d = 1; d <= 4; ++d) posture.pip_flexion[d] = 15;
  RigSceneOptions options;
  options.grid_spacing = 0.8;
  options.hand_rest.enabled = false;  // the hand alone (HandRestTest adds the rest to a copy)
  const Rigid3d tilt(Eigen::Quaterniond(Eigen::AngleAxisd(0.2, Eigen::Vector3d(1, 0.3, 0).normalized())),
                     Eigen::Vector3d::Zero());
  return MakeRigScene(HandPopulation().Mean(), posture, tilt, false, options);
}

const RigScene& SharedScene() {
  static const RigScene scene = MakeTestScene();
  return scene;
}

// The shared hand with a tremor (the mesh is the same: a quicker set-up).
RigScene TremblingScene(double amplitude_mm, double rotation_radius_mm) {
  RigScene scene = SharedScene();
  TremorOptions o;
  o.amplitude_mm = amplitude_mm;
  o.rotation_radius_mm = rotation_radius_mm;
  scene.options.tremor = o;
  scene.tremor = Tremor(o, scene.centre);
  return scene;
}

RigRenderOptions QuietOptions() {
  RigRenderOptions o;
  o.noise = false;
  o.speckle_grain_mm = 0.5;  // smaller patterns: a quicker renderer setup
  return o;
}

// The silhouette of the mesh projected with the exact (distorted) camera: pixel
// centres inside any projected face (faces span about a pixel, so their edges
// are straight to well under a hundredth of a pixel).
cv::Mat ReferenceMask(const TriangleMesh& mesh, const CalibratedCamera& cam) {
  cv::Mat mask = cv::Mat::zeros(cam.height, cam.width, CV_8UC1);
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    Eigen::Vector2d p[3];
    bool ok = true;
    for (int k = 0; k < 3; ++k) {
      const auto px = cam.Project(mesh.V.row(mesh.F(f, k)).transpose());
      if (px) p[k] = *px;
      else ok = false;
    }
    if (!ok) continue;
    const double area = (p[1] - p[0]).x() * (p[2] - p[0]).y() - (p[2] - p[0]).x() * (p[1] - p[0]).y();
    if (area == 0) continue;
    const int x0 = std::max(0, static_cast<int>(std::ceil(std::min({p[0].x(), p[1].x(), p[2].x()}))));
    const int x1 = std::min(cam.width - 1, static_cast<int>(std::floor(std::max({p[0].x(), p[1].x(), p[2].x()}))));
    const int y0 = std::max(0, static_cast<int>(std::ceil(std::min({p[0].y(), p[1].y(), p[2].y()}))));
    const int y1 = std::min(cam.height - 1, static_cast<int>(std::floor(std::max({p[0].y(), p[1].y(), p[2].y()}))));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        auto edge = [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
          return ((b.x() - a.x()) * (y - a.y()) - (b.y() - a.y()) * (x - a.x())) / area;
        };
        if (edge(p[0], p[1]) >= 0 && edge(p[1], p[2]) >= 0 && edge(p[2], p[0]) >= 0) mask.at<std::uint8_t>(y, x) = 255;
      }
  }
  return mask;
}

double IoU(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat inter, uni;
  cv::bitwise_and(a, b, inter);
  cv::bitwise_or(a, b, uni);
  return static_cast<double>(cv::countNonZero(inter)) / std::max(1, cv::countNonZero(uni));
}

cv::Mat CoverageMask(const RenderedView& v) {
  cv::Mat m;
  cv::compare(v.coverage, 0.5, m, cv::CMP_GE);
  return m;
}

// Pixels where the masks differ farther than 1 px from the reference's boundary,
// as a fraction of the reference's area.
double FractionOfDifferencesOffBoundary(const cv::Mat& mask, const cv::Mat& reference) {
  cv::Mat diff, dil, ero, band, off;
  cv::bitwise_xor(mask, reference, diff);
  const cv::Mat k = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 3));
  cv::dilate(reference, dil, k);
  cv::erode(reference, ero, k);
  cv::bitwise_xor(dil, ero, band);
  cv::bitwise_and(diff, ~band, off);
  return static_cast<double>(cv::countNonZero(off)) / std::max(1, cv::countNonZero(reference));
}

TEST(RigSceneTest, ClosedHandWithForearmLeavingTheRig) {
  const RigScene& s = SharedScene();
  EXPECT_TRUE(IsWatertight(s.mesh));
  EXPECT_GT(SignedVolume(s.mesh), 0);
  // The forearm reaches 120 mm beyond the wrist plane; the reference stops at it.
  const Vertices hand_frame = Transform(s.world_from_hand.Inverse(), s.mesh.V);
  EXPECT_NEAR(hand_frame.col(1).minCoeff(), -120.0, 1.0);
  const Vertices ref_frame = Transform(s.world_from_hand.Inverse(), s.hand.V);
  EXPECT_GE(ref_frame.col(1).minCoeff(), 0.0);
  EXPECT_GT(s.hand.NumFaces(), s.mesh.NumFaces() / 2);
  // Centred: the hand's box centre is the rig origin.
  Eigen::AlignedBox3d box;
  for (int v = 0; v < s.hand.NumVertices(); ++v) box.extend(s.hand.V.row(v).transpose());
  EXPECT_LT(box.center().norm(), 1.0);
}

TEST(RigRendererTest, SilhouetteMatchesTheExactDistortedProjection) {
  auto cams = TestCameras();
  // A strongly distorted lens as well, so that ignoring distortion would show.
  cams.push_back(TestCamera("wide", {0, 0, 300}, {0, 1, 0}, {-0.25, 0.08, 0.001, -0.001, 0.0}));
  const RigRenderer r(cams, SharedScene(), QuietOptions());
  for (int i : {0, 2, 4, 5}) {
    const RenderedView v = r.RenderView(i, Settings(cams[i]), 0, 0);
    const cv::Mat mask = CoverageMask(v);
    const cv::Mat ref = ReferenceMask(SharedScene().mesh, cams[i]);
    ASSERT_GT(cv::countNonZero(ref), 10000) << cams[i].id;
    const double iou = IoU(mask, ref);
    EXPECT_GT(iou, 0.98) << cams[i].id;
    EXPECT_LT(FractionOfDifferencesOffBoundary(mask, ref), 5e-4) << cams[i].id;
    // The same comparison against the pinhole (distortion ignored) fails clearly.
    if (cams[i].id == "wide") {
      CalibratedCamera pinhole = cams[i];
      pinhole.intrinsics.dist.clear();
      EXPECT_LT(IoU(mask, ReferenceMask(SharedScene().mesh, pinhole)), iou - 0.02);
    }
  }
}

TEST(RigRendererTest, DepthIsTheExactRayHitOnTheSurface) {
  const auto cams = TestCameras();
  const RigRenderer r(cams, SharedScene(), QuietOptions());
  const SurfaceQuery surface(SharedScene().mesh);
  for (int i : {0, 4}) {
    const RenderedView v = r.RenderView(i, Settings(cams[i]), 0, 0);
    double worst = 0;
    int n = 0;
    for (int y = 3; y < cams[i].height; y += 7)
      for (int x = 5; x < cams[i].width; x += 7) {
        // Pixels inside one continuous surface (an edge pixel's depth is the mean of two).
        float lo = 1e9f, hi = 0;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            if (y + dy >= cams[i].height || x + dx >= cams[i].width || v.coverage.at<float>(y + dy, x + dx) < 1) lo = 0;
            else lo = std::min(lo, v.depth.at<float>(y + dy, x + dx)), hi = std::max(hi, v.depth.at<float>(y + dy, x + dx));
          }
        if (lo == 0 || hi - lo > 2) continue;
        const Eigen::Vector2d nrm = cams[i].intrinsics.Normalize(Eigen::Vector2d(x, y));
        const Eigen::Vector3d p_cam = v.depth.at<float>(y, x) * Eigen::Vector3d(nrm.x(), nrm.y(), 1);
        const double dd = surface.Closest(cams[i].cam_from_world.Inverse() * p_cam).distance;
        worst = std::max(worst, dd);
        ++n;
      }
    EXPECT_GT(n, 500);
    EXPECT_LT(worst, 0.02) << cams[i].id;  // float depth at 300 mm: ~1e-5 relative
  }
}

TEST(RigRendererTest, TextureIsConsistentAcrossViews) {
  const auto cams = TestCameras();
  RigRenderOptions o = QuietOptions();
  o.speckle_grain_mm = 1.0;  // blobs of several pixels at this small image scale
  o.lens_blur_px = 0;
  o.depth_of_field = false;
  o.supersampling = 3;
  o.supersample_interior = true;
  const RigRenderer r(cams, SharedScene(), o);
  const RenderedView a = r.RenderView(0, Settings(cams[0]), 0, 0);
  const RenderedView b = r.RenderView(1, Settings(cams[1]), 0, 0);
  // Surface points (mesh vertices) seen unoccluded by both cameras.
  const TriangleMesh& mesh = SharedScene().mesh;
  std::vector<double> va, vb;
  auto sample = [](const RenderedView& v, const CalibratedCamera& cam, const Eigen::Vector3d& p, double& value) {
    const auto px = cam.Project(p);
    if (!px || !cam.InImage(*px, 3)) return false;
    const int x = static_cast<int>(std::lround(px->x())), y = static_cast<int>(std::lround(px->y()));
    const double z = (cam.cam_from_world * p).z();
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx)
        if (v.coverage.at<float>(y + dy, x + dx) < 1 || std::abs(v.depth.at<float>(y + dy, x + dx) - z) > 1.5) return false;
    cv::Mat patch;
    cv::getRectSubPix(v.radiance, cv::Size(1, 1), cv::Point2f(static_cast<float>(px->x()), static_cast<float>(px->y())), patch);
    value = patch.at<float>(0, 0);
    return true;
  };
  for (int i = 0; i < mesh.NumVertices(); i += 13) {
    const Eigen::Vector3d p = mesh.V.row(i).transpose();
    const Eigen::Vector3d n = mesh.normals.row(i).transpose();
    // Facing both cameras at no more than 60 degrees (foreshortening changes the footprint).
    if (n.dot((cams[0].Center() - p).normalized()) < 0.5 || n.dot((cams[1].Center() - p).normalized()) < 0.5) continue;
    double x, y;
    if (sample(a, cams[0], p, x) && sample(b, cams[1], p, y)) va.push_back(x), vb.push_back(y);
  }
  ASSERT_GT(va.size(), 1000u);
  const Eigen::Map<Eigen::VectorXd> A(va.data(), va.size()), B(vb.data(), vb.size());
  const Eigen::VectorXd ca = A.array() - A.mean(), cb = B.array() - B.mean();
  const double ncc = ca.dot(cb) / (ca.norm() * cb.norm());
  EXPECT_GT(ncc, 0.9);
  EXPECT_NEAR(A.mean() / B.mean(), 1.0, 0.03);
  // The texture is strong (speckle), so the agreement is not just flat shading.
  EXPECT_GT(std::sqrt(ca.squaredNorm() / ca.size()) / A.mean(), 0.2);
}

double Sharpness(const RenderedView& v) {
  cv::Mat gx, gy;
  cv::Sobel(v.radiance, gx, CV_32F, 1, 0);
  cv::Sobel(v.radiance, gy, CV_32F, 0, 1);
  cv::Mat inside, eroded;
  cv::compare(v.coverage, 1.0, inside, cv::CMP_GE);
  cv::erode(inside, eroded, cv::Mat(), cv::Point(-1, -1), 4);
  cv::Mat g2 = gx.mul(gx) + gy.mul(gy);
  return cv::mean(g2, eroded)[0];
}

TEST(RigRendererTest, DepthOfFieldBlurGrowsAwayFromTheFocusDistance) {
  const auto cams = TestCameras();
  const double hand_distance = 295;  // cam0 to the palm surface
  std::vector<double> sharpness;
  for (double focus : {hand_distance, hand_distance - 60, hand_distance - 120}) {
    RigRenderOptions o = QuietOptions();
    o.f_number = 1.4;
    o.pixel_pitch_um = 10;  // a 5.6 mm lens: the small test image would hardly show the blur of the rig's 4.4 mm
    o.focus_distance_mm = focus;
    const RigRenderer r({cams[0]}, SharedScene(), o);
    sharpness.push_back(Sharpness(r.RenderView(0, Settings(cams[0]), 0, 0)));
  }
  EXPECT_GT(sharpness[0], 1.2 * sharpness[1]);
  EXPECT_GT(sharpness[1], 1.2 * sharpness[2]);
  // Without depth of field only the lens blur remains.
  RigRenderOptions o = QuietOptions();
  o.f_number = 1.4;
  o.pixel_pitch_um = 10;
  o.depth_of_field = false;
  const RigRenderer sharp({cams[0]}, SharedScene(), o);
  EXPECT_GT(Sharpness(sharp.RenderView(0, Settings(cams[0]), 0, 0)), sharpness[0]);
}

TEST(RigRendererTest, NoiseFollowsShotAndReadNoise) {
  const auto cams = TestCameras();
  for (double read_e : {4.0, 40.0}) {
    RigRenderOptions o = QuietOptions();
    o.noise = true;
    o.read_noise_electrons = read_e;
    const RigRenderer r({cams[0]}, SharedScene(), o);
    const double gain_db = 6.0;
    const RenderedView v = r.RenderView(0, Settings(cams[0], 4000, gain_db), 0, 0);
    const double gain = std::pow(10.0, gain_db / 20), dn_per_e = 255.0 / o.full_well_electrons * gain;
    // Residuals binned by the noise-free level.
    std::vector<double> sum(26, 0), sum2(26, 0), count(26, 0), level(26, 0);
    for (int y = 0; y < v.image.rows; ++y)
      for (int x = 0; x < v.image.cols; ++x) {
        const double mean = v.radiance.at<float>(y, x);
        if (mean < 5 || mean > 245) continue;
        const int b = static_cast<int>(mean / 10);
        const double d = v.image.at<std::uint8_t>(y, x) - mean;
        sum[b] += d, sum2[b] += d * d, count[b] += 1, level[b] += mean;
      }
    int bins = 0;
    for (int b = 0; b < 26; ++b) {
      if (count[b] < 2000) continue;
      const double mean_level = level[b] / count[b];
      const double predicted = dn_per_e * mean_level + std::pow(read_e * dn_per_e, 2) + 1.0 / 12;  // + quantisation
      const double measured = sum2[b] / count[b] - std::pow(sum[b] / count[b], 2);
      EXPECT_NEAR(measured / predicted, 1.0, 0.12) << "read " << read_e << " e, level " << mean_level;
      EXPECT_NEAR(sum[b] / count[b], 0.0, 0.1) << "level " << mean_level;
      ++bins;
    }
    EXPECT_GE(bins, 4);
  }
}

TEST(RigRendererTest, ExposureAndGainScaleBrightnessAndClip) {
  const auto cams = TestCameras();
  const RigRenderer r({cams[0]}, SharedScene(), QuietOptions());
  auto foreground_mean = [&](double exposure_us, double gain_db, double* clipped = nullptr, double* background = nullptr) {
    const RenderedView v = r.RenderView(0, Settings(cams[0], exposure_us, gain_db), 0, 0);
    cv::Mat fg, bg;
    cv::compare(v.coverage, 1.0, fg, cv::CMP_GE);
    cv::compare(v.coverage, 0.0, bg, cv::CMP_LE);
    if (clipped) {
      cv::Mat sat;
      cv::compare(v.image, 255, sat, cv::CMP_GE);
      cv::bitwise_and(sat, fg, sat);
      *clipped = static_cast<double>(cv::countNonZero(sat)) / cv::countNonZero(fg);
    }
    if (background) *background = cv::mean(v.image, bg)[0];
    return cv::mean(v.image, fg)[0];
  };
  double clipped = 0, background = 0;
  const double m4 = foreground_mean(2000, 0), m8 = foreground_mean(4000, 0, &clipped, &background);
  EXPECT_NEAR(m8 / m4, 2.0, 0.06);
  EXPECT_LT(clipped, 0.01);
  EXPECT_NEAR(foreground_mean(2000, 6.0206) / m4, 2.0, 0.06);
  // The hand is well exposed at the rig's 8 ms, the background dark but not black.
  const double m_rig = foreground_mean(8000, 0);
  EXPECT_GT(m_rig, 80);
  EXPECT_LT(m_rig, 200);
  EXPECT_GT(background, 3);
  EXPECT_LT(background, 30);
  // Over-exposure clips.
  foreground_mean(60000, 0, &clipped);
  EXPECT_GT(clipped, 0.5);
}

TEST(RigRendererTest, ColourCamerasSeeSkinTint) {
  const auto cams = TestCameras();
  const RigRenderer r({cams[0]}, SharedScene(), QuietOptions());
  const RenderedView bgr = r.RenderView(0, Settings(cams[0], 8000, 0, capture::PixelFormat::kBgr8), 0, 0);
  ASSERT_EQ(bgr.image.type(), CV_8UC3);
  cv::Mat fg;
  cv::compare(bgr.coverage, 1.0, fg, cv::CMP_GE);
  const cv::Scalar m = cv::mean(bgr.image, fg);
  EXPECT_GT(m[2], m[1] * 1.15);  // red > green > blue
  EXPECT_GT(m[1], m[0] * 1.05);
  const RenderedView bayer = r.RenderView(0, Settings(cams[0], 8000, 0, capture::PixelFormat::kBayerRG8), 0, 0);
  ASSERT_EQ(bayer.image.type(), CV_8UC1);
  double red = 0, blue = 0;
  int n = 0;
  for (int y = 0; y + 1 < bayer.image.rows; y += 2)
    for (int x = 0; x + 1 < bayer.image.cols; x += 2)
      if (bayer.coverage.at<float>(y, x) >= 1 && bayer.coverage.at<float>(y + 1, x + 1) >= 1) {
        red += bayer.image.at<std::uint8_t>(y, x), blue += bayer.image.at<std::uint8_t>(y + 1, x + 1), ++n;
      }
  ASSERT_GT(n, 1000);
  EXPECT_GT(red / n, 1.3 * blue / n);
}

TEST(TremorTest, MovesTheHandSmoothlyByTheConfiguredAmount) {
  TremorOptions o;
  o.amplitude_mm = 0.3;
  o.rotation_radius_mm = 0;
  const Eigen::Vector3d pivot(1, 2, 3);
  const Tremor tremor(o, pivot);
  double sum2 = 0, max_step = 0;
  const int n = 20000;
  Eigen::Vector3d last = tremor.WorldFromRest(0) * pivot;
  for (int i = 1; i <= n; ++i) {
    const Eigen::Vector3d p = tremor.WorldFromRest(i * 1e-3) * pivot;  // 20 s at 1 ms
    sum2 += (p - pivot).squaredNorm();
    max_step = std::max(max_step, (p - last).norm());
    last = p;
  }
  EXPECT_NEAR(std::sqrt(sum2 / n), 0.3, 0.05);
  // Smooth: in 1 ms it moves at most 2 pi f_max A sqrt(3 K) ms.
  EXPECT_LT(max_step, 2 * M_PI * 12 * 0.3 * 1e-3 * 3);
  EXPECT_GT(max_step, 0);
  EXPECT_TRUE(Tremor().Steady());
  EXPECT_EQ((Tremor().WorldFromRest(1.0) * pivot - pivot).norm(), 0.0);
}

TEST(TremorTest, CamerasExposingAtDifferentTimesSeeTheHandMoved) {
  const RigScene scene = TremblingScene(1.5, 0);
  const auto cams = TestCameras();
  RigRenderOptions o = QuietOptions();
  o.speckle_grain_mm = 1.0;
  RigRenderer r({cams[0]}, scene, o);
  // Two exposure times 20 ms apart, as a sync skew gives them.
  const double t1 = 0.0, t2 = 0.02;
  const Eigen::Vector3d c1 = scene.tremor.WorldFromRest(t1) * scene.centre, c2 = scene.tremor.WorldFromRest(t2) * scene.centre;
  ASSERT_GT((c2 - c1).norm(), 0.5);
  const Eigen::Vector2d predicted = *cams[0].Project(c2) - *cams[0].Project(c1);
  const RenderedView a = r.RenderView(0, Settings(cams[0]), t1, 0), b = r.RenderView(0, Settings(cams[0]), t2, 0);
  cv::Mat window;
  cv::createHanningWindow(window, a.radiance.size(), CV_32F);
  const cv::Point2d shift = cv::phaseCorrelate(a.radiance, b.radiance, window);
  EXPECT_NEAR(shift.x, predicted.x(), 0.25 + 0.15 * predicted.norm());
  EXPECT_NEAR(shift.y, predicted.y(), 0.25 + 0.15 * predicted.norm());
  // The request's exposure start relative to its trigger is the time rendered.
  capture::FrameRequest req{"cam0", "cam0", Settings(cams[0]), 0, 1'000'000'000, 1'000'000'000 + 20'000'000};
  EXPECT_NEAR(r.TimeOf(req), 0.02, 1e-12);
  const cv::Mat via_request = r.Render(req);
  EXPECT_EQ(cv::norm(via_request, r.RenderView(0, Settings(cams[0]), 0.02, 0).image, cv::NORM_INF), 0.0);
}

TEST(TremorTest, MotionBlurAveragesThePosesOverTheExposure) {
  TremorOptions fast;
  fast.amplitude_mm = 3.0;  // ~1.5 mm of motion within an 8 ms exposure: a few pixels here
  fast.rotation_radius_mm = 0;
  RigScene scene = SharedScene();
  scene.tremor = Tremor(fast, scene.centre);
  const auto cams = TestCameras();
  RigRenderOptions o = QuietOptions();
  const RigRenderer still({cams[0]}, scene, o);
  o.motion_blur_samples = 6;
  const RigRenderer blurred({cams[0]}, scene, o);
  // The moment of fastest image motion of the hand centre within the first second.
  double t = 0, longest = 0;
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector2d a = *cams[0].Project(scene.tremor.WorldFromRest(i * 1e-3) * scene.centre);
    const Eigen::Vector2d b = *cams[0].Project(scene.tremor.WorldFromRest(i * 1e-3 + 0.008) * scene.centre);
    if ((b - a).norm() > longest) longest = (b - a).norm(), t = i * 1e-3;
  }
  ASSERT_GT(longest, 1.5);  // px over the exposure
  // The silhouette smears: more partly covered pixels. (The speckle hardly blurs: it
  // stays on the projectors' rays while the skin moves under it.)
  auto partial = [](const RenderedView& v) {
    cv::Mat lo, hi, both;
    cv::compare(v.coverage, 0.05, lo, cv::CMP_GT);
    cv::compare(v.coverage, 0.95, hi, cv::CMP_LT);
    cv::bitwise_and(lo, hi, both);
    return cv::countNonZero(both);
  };
  EXPECT_GT(partial(blurred.RenderView(0, Settings(cams[0]), t, 0)), 1.5 * partial(still.RenderView(0, Settings(cams[0]), t, 0)));
}

TEST(RigRendererTest, DeterministicPerCameraAndSequence) {
  const auto cams = TestCameras();
  RigRenderOptions o;
  o.speckle_grain_mm = 0.5;
  RigRenderer r(cams, SharedScene(), o);
  capture::FrameRequest req{"cam2", "cam2", Settings(cams[2]), 3, -1, -1};
  const cv::Mat a = r.Render(req), b = r.Render(req);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
  req.sequence = 4;
  req.settings.exposure_us = 8000;
  RigRenderer again(cams, SharedScene(), o);
  const cv::Mat c = again.Render(req);
  EXPECT_GT(cv::norm(a, c, cv::NORM_L1), 0.0);  // a new frame: new noise
  req.sequence = 3;
  EXPECT_EQ(cv::norm(a, again.Render(req), cv::NORM_INF), 0.0);  // a second renderer: same image
}

TEST(RigRendererTest, RigCapturesInParallelAsRenderedOneByOne) {
  const auto cams = TestCameras();
  RigRenderOptions o;
  o.max_parallel_renders = 3;
  o.speckle_grain_mm = 0.5;
  auto renderer = std::make_shared<RigRenderer>(cams, SharedScene(), o);
  capture::RigConfig config;
  config.id = "test-5";
  config.calibration_id = "nominal";
  for (const auto& c : cams) {
    capture::RigCameraConfig rc;
    rc.id = c.id;
    rc.backend = "sim";
    rc.address = c.id;
    rc.settings = Settings(c);
    config.cameras.push_back(rc);
  }
  capture::BackendRegistry registry;
  registry.Register("sim", [renderer] { return std::make_unique<capture::SimBackend>(capture::SimBackendOptions{}, renderer); });
  capture::Rig rig(config, registry);
  const capture::RigCaptureResult shot = rig.Capture();
  ASSERT_TRUE(shot.Complete()) << shot.FailureSummary();
  for (size_t i = 0; i < cams.size(); ++i) {
    const capture::Frame& f = shot.cameras[i].frame;
    const RenderedView serial = renderer->RenderView(static_cast<int>(i), Settings(cams[i]), 0, f.sequence);
    EXPECT_EQ(cv::norm(f.image, serial.image, cv::NORM_INF), 0.0) << cams[i].id;
  }
  EXPECT_EQ(renderer->RenderSeconds().size(), cams.size());
}

TEST(RigRendererTest, BadInputNamesWhatIsWrong) {
  const auto& message = hs::testing::InputErrorMessage;
  RigRenderOptions o;
  o.supersampling = 0;
  EXPECT_NE(message([&] { o.Check(); }).find("supersampling"), std::string::npos);
  o = RigRenderOptions{};
  o.f_number = 0.1;
  EXPECT_NE(message([&] { o.Check(); }).find("f_number"), std::string::npos);
  o = RigRenderOptions{};
  o.projectors[1].up = o.projectors[1].look_at_mm - o.projectors[1].center_mm;
  EXPECT_NE(message([&] { o.Check(); }).find("projectors[1].up"), std::string::npos);
  RigSceneOptions so;
  so.grid_spacing = 0.05;
  EXPECT_NE(message([&] { so.Check(); }).find("grid_spacing"), std::string::npos);
  TremorOptions to;
  to.amplitude_mm = -1;
  EXPECT_NE(message([&] { to.Check(); }).find("amplitude_mm"), std::string::npos);
  to = TremorOptions{};
  to.max_frequency_hz = 1;
  EXPECT_NE(message([&] { to.Check(); }).find("frequency"), std::string::npos);

  const auto cams = TestCameras();
  RigRenderer r({cams[0]}, SharedScene(), QuietOptions());
  capture::FrameRequest req{"cam9", "cam9", Settings(cams[0]), 0, -1, -1};
  EXPECT_NE(message([&] { r.Render(req); }).find("no calibrated camera 'cam9'"), std::string::npos);
  req.camera_id = "cam0";
  req.settings.width = 640;
  EXPECT_NE(message([&] { r.Render(req); }).find("camera cam0 is configured for 640x360"), std::string::npos);
  EXPECT_NE(message([&] { RigRenderer({cams[0], cams[0]}, SharedScene(), QuietOptions()); }).find("duplicate camera id"),
            std::string::npos);
}

// The shared hand on the default forearm rest (optionally trembling), and a
// camera looking down at the rest's top beside the forearm (from -z, radial, distal).
RigScene SceneOnARest(double tremor_mm = 0) {
  RigScene scene = tremor_mm > 0 ? TremblingScene(tremor_mm, 100) : SharedScene();
  AddHandRest(scene, HandRestOptions{});
  return scene;
}

CalibratedCamera RestCamera(const RigScene& scene) {
  CalibratedCamera c = TestCamera("rest", {0, 0, 300}, {0, 1, 0});
  const Eigen::Vector3d target = scene.rest.centre - Eigen::Vector3d(0, 0, scene.rest.half_extents.z());
  c.cam_from_world = capture::LookAt(target + Eigen::Vector3d(170, 40, -230), target, {0, 1, 0});
  return c;
}

// Pixels fully on the rest with a 3x3 neighbourhood on the rest of continuous depth.
std::vector<cv::Point> InteriorRestPixels(const RenderedView& v) {
  std::vector<cv::Point> out;
  for (int y = 1; y + 1 < v.depth.rows; ++y)
    for (int x = 1; x + 1 < v.depth.cols; ++x) {
      float lo = 1e9f, hi = 0;
      bool all = true;
      for (int dy = -1; dy <= 1 && all; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          if (v.rest_coverage.at<float>(y + dy, x + dx) < 1) all = false;
          lo = std::min(lo, v.depth.at<float>(y + dy, x + dx)), hi = std::max(hi, v.depth.at<float>(y + dy, x + dx));
        }
      if (all && hi - lo < 2) out.emplace_back(x, y);
    }
  return out;
}

TEST(HandRestTest, TouchesTheForearmAndStaysOffTheHand) {
  const RigScene scene = SceneOnARest();
  const HandRest& rest = scene.rest;
  ASSERT_TRUE(rest.Present());
  EXPECT_TRUE(IsWatertight(rest.mesh));
  EXPECT_GT(SignedVolume(rest.mesh), 0);
  const HandRestOptions o;
  EXPECT_NEAR(2 * rest.half_extents.x(), o.width_mm, 1e-9);
  EXPECT_NEAR(SignedVolume(rest.mesh), o.width_mm * o.length_mm * o.height_mm, 0.02 * o.width_mm * o.length_mm * o.height_mm);
  // In contact: the forearm's lowest point sinks by the padding's compression, no deeper.
  double deepest = 0;
  for (int v = 0; v < scene.mesh.NumVertices(); ++v) deepest = std::min(deepest, rest.SignedDistance(scene.mesh.V.row(v).transpose()));
  EXPECT_LT(deepest, -0.5 * o.compression_mm);
  EXPECT_GT(deepest, -o.compression_mm - 0.05);
  // The hand itself (the reference, distal of the wrist) is clear of the rest; the reference stays the hand only.
  double nearest_hand = 1e9;
  for (int v = 0; v < scene.hand.NumVertices(); ++v)
    nearest_hand = std::min(nearest_hand, rest.SignedDistance(scene.hand.V.row(v).transpose()));
  EXPECT_GT(nearest_hand, 3.0);
  EXPECT_EQ(scene.hand.NumFaces(), SharedScene().hand.NumFaces());
  EXPECT_EQ(scene.mesh.NumFaces(), SharedScene().mesh.NumFaces());
  // The truth records it.
  const RigRenderer r({RestCamera(scene)}, scene, QuietOptions());
  const nlohmann::json truth = MakeRigTruth(r, {}).hand_rest;
  ASSERT_TRUE(truth.is_object());
  EXPECT_NEAR(truth["centre_mm"][2].get<double>(), rest.centre.z(), 1e-9);
}

TEST(HandRestTest, AppearsInTheImagesAtItsExactDepthLitByTheProjectors) {
  const RigScene scene = SceneOnARest();
  const CalibratedCamera cam = RestCamera(scene);
  const RigRenderer r({cam}, scene, QuietOptions());
  const RenderedView v = r.RenderView(0, Settings(cam), 0, 0);
  const std::vector<cv::Point> pixels = InteriorRestPixels(v);
  ASSERT_GT(pixels.size(), 5000u);
  const SurfaceQuery surface(scene.rest.mesh);
  double worst = 0;
  std::vector<double> radiance;
  for (size_t i = 0; i < pixels.size(); i += 5) {
    const cv::Point px = pixels[i];
    const Eigen::Vector2d nrm = cam.intrinsics.Normalize(Eigen::Vector2d(px.x, px.y));
    const Eigen::Vector3d p_cam = v.depth.at<float>(px) * Eigen::Vector3d(nrm.x(), nrm.y(), 1);
    worst = std::max(worst, surface.Closest(cam.cam_from_world.Inverse() * p_cam).distance);
    radiance.push_back(v.radiance.at<float>(px));
  }
  EXPECT_LT(worst, 0.02);
  // Lit and textured: well above the dark background, with speckle contrast.
  double mean = 0, var = 0;
  for (double x : radiance) mean += x / radiance.size();
  for (double x : radiance) var += (x - mean) * (x - mean) / radiance.size();
  std::cout << "rest: " << pixels.size() << " interior pixels, radiance " << mean << " +- " << std::sqrt(var) << " DN\n";
  EXPECT_GT(mean, 40);
  EXPECT_GT(std::sqrt(var) / mean, 0.1);
  // The hand is in the same image (the rest is under its forearm).
  cv::Mat hand;
  cv::compare(v.coverage - v.rest_coverage, 0.5, hand, cv::CMP_GT);
  EXPECT_GT(cv::countNonZero(hand), 5000);
}

TEST(HandRestTest, DoesNotMoveWithTheTremor) {
  const RigScene scene = SceneOnARest(3.0);
  const CalibratedCamera cam = RestCamera(scene);
  const RigRenderer r({cam}, scene, QuietOptions());
  // Two times when the hand centre is more than 1 mm apart.
  double t2 = 0;
  for (int i = 1; i < 1000 && t2 == 0; ++i)
    if ((scene.tremor.WorldFromRest(i * 1e-3) * scene.centre - scene.tremor.WorldFromRest(0) * scene.centre).norm() > 1.0)
      t2 = i * 1e-3;
  ASSERT_GT(t2, 0);
  const RenderedView a = r.RenderView(0, Settings(cam), 0, 0), b = r.RenderView(0, Settings(cam), t2, 0);
  int rest_pixels = 0, rest_changed = 0, hand_pixels = 0;
  double rest_change = 0, hand_change = 0;
  for (const cv::Point& px : InteriorRestPixels(a)) {
    if (b.rest_coverage.at<float>(px) < 1) continue;  // the moving forearm may cover it now
    const double d = std::abs(a.depth.at<float>(px) - b.depth.at<float>(px));
    rest_change = std::max(rest_change, d);
    rest_changed += d > 1e-4;
    ++rest_pixels;
  }
  for (int y = 0; y < a.depth.rows; ++y)
    for (int x = 0; x < a.depth.cols; ++x)
      if (a.coverage.at<float>(y, x) == 1 && b.coverage.at<float>(y, x) == 1 && a.rest_coverage.at<float>(y, x) == 0 &&
          b.rest_coverage.at<float>(y, x) == 0) {
        hand_change += std::abs(a.depth.at<float>(y, x) - b.depth.at<float>(y, x));
        ++hand_pixels;
      }
  ASSERT_GT(rest_pixels, 5000);
  ASSERT_GT(hand_pixels, 5000);
  // The rest stays put: the same depth, except where a pixel beside the moving
  // forearm's edge is now supersampled (the mean depth of 2x2 samples on the
  // rest's surface instead of the centre's: hundredths of a millimetre).
  std::cout << "rest pixels " << rest_pixels << ", depth changed in " << rest_changed << ", at most " << rest_change
            << " mm; hand pixels " << hand_pixels << ", mean depth change " << hand_change / hand_pixels << " mm\n";
  EXPECT_LT(rest_changed, rest_pixels / 50);
  EXPECT_LT(rest_change, 0.05);
  EXPECT_GT(hand_change / hand_pixels, 0.1);  // mm: the hand moved
}

TEST(HandRestTest, BadOptionsNameTheField) {
  const auto message = [](const HandRestOptions& o) { return hs::testing::InputErrorMessage([&] { o.Check(); }); };
  HandRestOptions o;
  o.width_mm = -5;
  EXPECT_NE(message(o).find("hand_rest.width_mm"), std::string::npos) << message(o);
  o = HandRestOptions{};
  o.corner_radius_mm = 30;
  EXPECT_NE(message(o).find("hand_rest.corner_radius_mm"), std::string::npos) << message(o);
  o = HandRestOptions{};
  o.albedo = 0;
  EXPECT_NE(message(o).find("hand_rest.albedo"), std::string::npos) << message(o);
  o.enabled = false;
  EXPECT_EQ(message(o), "no error");  // a disabled rest is not checked
  RigSceneOptions so;
  so.hand_rest.grid_spacing_mm = 5;
  try {
    so.Check();
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("hand_rest.grid_spacing_mm"), std::string::npos) << e.what();
  }
  // A forearm too short to reach the rest.
  RigScene scene = SharedScene();
  HandRestOptions far;
  far.distal_gap_mm = 100;
  far.length_mm = 100;
  try {
    AddHandRest(scene, far);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("the forearm does not reach the rest"), std::string::npos) << e.what();
  }
}

TEST(RigTruthTest, RoundTripsAndRecordsTheHandPosePerExposure) {
  const RigScene scene = TremblingScene(0.5, 100);
  const auto cams = TestCameras();
  const RigRenderer r(cams, scene, QuietOptions());
  const RigTruth truth = MakeRigTruth(r, {{"cam0", 0.0}, {"cam1", 0.004}});
  const fs::path dir = fs::temp_directory_path() / "hs_rig_truth_test" / "set.truth";
  fs::remove_all(dir.parent_path());
  WriteRigTruth(dir, truth);
  EXPECT_THROW(WriteRigTruth(dir, truth), InputError);
  const RigTruth back = ReadRigTruth(dir);
  ASSERT_EQ(back.cameras.size(), cams.size());
  for (size_t i = 0; i < cams.size(); ++i) {
    EXPECT_EQ(back.cameras[i].id, cams[i].id);
    EXPECT_EQ(back.cameras[i].intrinsics.dist, cams[i].intrinsics.dist);
    EXPECT_LT((back.cameras[i].Center() - cams[i].Center()).norm(), 1e-9);
  }
  ASSERT_EQ(back.exposures.size(), 2u);
  const ExposureTruth* e = back.FindExposure("cam1");
  ASSERT_NE(e, nullptr);
  EXPECT_DOUBLE_EQ(e->time_s, 0.004);
  const Rigid3d expected = scene.WorldFromHandAt(0.004);
  EXPECT_LT((e->world_from_hand.translation - expected.translation).norm(), 1e-9);
  EXPECT_LT((e->centre_offset_mm - (expected * (scene.world_from_hand.Inverse() * scene.centre) - scene.centre)).norm(), 1e-9);
  EXPECT_GT(e->centre_offset_mm.norm(), 0);
  EXPECT_EQ(back.scene.NumFaces(), scene.mesh.NumFaces());
  EXPECT_EQ(back.hand.NumFaces(), scene.hand.NumFaces());
  EXPECT_NEAR(back.tremor.at("amplitude_mm").get<double>(), 0.5, 1e-12);
  fs::remove(dir / "truth.json");
  EXPECT_THROW(ReadRigTruth(dir), InputError);
  fs::remove_all(dir.parent_path());
}

// capture/hand_coverage on the rendered hand (it lives in capture/, the images come from here).
TEST(HandCoverageTest, FractionOfTheExpectedHandRegionThatIsTexturedForeground) {
  using capture::HandCoverage, capture::HandCoverageOptions, capture::MakeHandCoverage;
  const auto cams = TestCameras();
  RigRenderOptions o;
  o.speckle_grain_mm = 0.5;
  const RigRenderer r(cams, SharedScene(), o);
  HandCoverageOptions hc;
  hc.working_volume = Eigen::AlignedBox3d(Eigen::Vector3d(-50, -90, -30), Eigen::Vector3d(50, 90, 30));
  const RenderedView v = r.RenderView(0, Settings(cams[0]), 0, 0);
  const double coverage = HandCoverage(cams[0], v.image, hc);
  // The hand fills much of the projected working volume, and only where it is.
  EXPECT_GT(coverage, 0.4);
  EXPECT_LT(coverage, 0.95);
  EXPECT_EQ(HandCoverage(cams[0], cv::Mat::zeros(v.image.size(), CV_8UC1), hc), 0.0);
  // A flat bright image is not textured.
  EXPECT_LT(HandCoverage(cams[0], cv::Mat(v.image.size(), CV_8UC1, cv::Scalar(150)), hc), 0.01);
  // The gate's hook finds the camera by id.
  capture::CaptureSetCamera entry;
  entry.id = "cam0";
  EXPECT_DOUBLE_EQ(MakeHandCoverage(cams, hc)(entry, v.image), coverage);
  entry.id = "nope";
  EXPECT_THROW(MakeHandCoverage(cams, hc)(entry, v.image), InputError);
  // A camera looking away from the working volume expects nothing.
  const CalibratedCamera away = TestCamera("away", {0, 0, 300}, {0, 1, 0});
  CalibratedCamera turned = away;
  turned.cam_from_world = capture::LookAt({0, 0, 300}, {0, 0, 600}, {0, 1, 0});
  EXPECT_EQ(HandCoverage(turned, v.image, hc), 0.0);
}

// A lens cap: the camera sees a flat dark grey.
class CoverOne : public capture::FrameSource {
 public:
  CoverOne(std::shared_ptr<capture::FrameSource> inner, std::string covered)
      : inner_(std::move(inner)), covered_(std::move(covered)) {}
  cv::Mat Render(const capture::FrameRequest& r) override {
    cv::Mat image = inner_->Render(r);
    if (r.camera_id == covered_) image.setTo(cv::Scalar(30));
    return image;
  }

 private:
  std::shared_ptr<capture::FrameSource> inner_;
  std::string covered_;
};

// The quality gate with hand coverage on a rendered capture set: a covered
// camera and one knocked to look away (its calibration still the old one) are
// named in the verdict's reasons, the others are not.
TEST(HandCoverageTest, QualityGateNamesCoveredAndTurnedCameras) {
  const auto calibrated = TestCameras();
  auto actual = calibrated;
  actual[3].cam_from_world = capture::LookAt(actual[3].Center(), {0, 0, -600}, {0, 1, 0});  // cam3 looks away
  RigRenderOptions o;
  o.speckle_grain_mm = 0.5;
  auto source = std::make_shared<CoverOne>(std::make_shared<RigRenderer>(actual, SharedScene(), o), "cam1");
  capture::RigConfig config;
  config.id = "test-5";
  config.calibration_id = "nominal";
  for (const auto& c : calibrated) {
    capture::RigCameraConfig rc;
    rc.id = rc.address = c.id;
    rc.backend = "sim";
    rc.settings = Settings(c);
    config.cameras.push_back(rc);
  }
  capture::BackendRegistry registry;
  registry.Register("sim", [source] { return std::make_unique<capture::SimBackend>(capture::SimBackendOptions{}, source); });
  capture::Rig rig(config, registry);
  const fs::path dir = fs::temp_directory_path() / ("hs_coverage_gate_" + std::to_string(::getpid()));
  const auto written = capture::WriteCaptureSet(rig.Capture(), dir, "set");
  ASSERT_TRUE(written.complete) << written.reason;
  capture::QualityGateOptions gate;
  gate.hand_coverage = capture::MakeHandCoverage(calibrated);
  const capture::QualityReport report = capture::CheckCaptureSet(capture::ReadCaptureSet(written.path), gate);
  fs::remove_all(dir);
  EXPECT_EQ(report.verdict, capture::Verdict::kRetake);
  const auto named = [&](const std::string& id) {
    for (const auto& r : report.reasons)
      if (r.find(id + ": sees") != std::string::npos) return true;
    return false;
  };
  for (const auto& c : report.cameras) std::cout << c.id << " hand coverage " << c.hand_coverage << "\n";
  EXPECT_TRUE(named("cam1")) << ::testing::PrintToString(report.reasons);
  EXPECT_TRUE(named("cam3")) << ::testing::PrintToString(report.reasons);
  for (const char* id : {"cam0", "cam2", "cam4"}) EXPECT_FALSE(named(id)) << ::testing::PrintToString(report.reasons);
}

}  // namespace
}  // namespace hs::sim
