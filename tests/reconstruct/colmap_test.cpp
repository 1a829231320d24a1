// COLMAP text model I/O against COLMAP's own model_converter, the subprocess
// runner, and known-pose triangulation of a textured sphere.
#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/file_util.h"
#include "reconstruct/colmap_model.h"
#include "reconstruct/colmap_runner.h"
#include "reconstruct/sparse_reconstruction.h"
#include "tests/reconstruct/synthetic_scene.h"

namespace hs::reconstruct {
namespace {
namespace fs = std::filesystem;

fs::path TempDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("hs_recon_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::vector<CalibratedCamera> Rig50() { return testing::RigCameras(HS_SOURCE_DIR "/config/rigs/sim-50.yaml"); }

std::vector<std::string> Names(const std::vector<CalibratedCamera>& cams) {
  std::vector<std::string> names;
  for (const auto& c : cams) names.push_back(c.id + ".png");
  return names;
}

void ExpectSameModel(const ColmapModel& a, const ColmapModel& b) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  ASSERT_EQ(a.images.size(), b.images.size());
  for (const auto& [id, ca] : a.cameras) {
    const auto& cb = b.cameras.at(id);
    EXPECT_EQ(ca.model, cb.model);
    EXPECT_EQ(ca.width, cb.width);
    ASSERT_EQ(ca.params.size(), cb.params.size());
    for (size_t k = 0; k < ca.params.size(); ++k) EXPECT_NEAR(ca.params[k], cb.params[k], 1e-9);
  }
  for (const auto& [id, ia] : a.images) {
    const auto& ib = b.images.at(id);
    EXPECT_EQ(ia.name, ib.name);
    EXPECT_EQ(ia.camera_id, ib.camera_id);
    EXPECT_LT(ia.cam_from_world.rotation.angularDistance(ib.cam_from_world.rotation), 1e-9);
    EXPECT_LT((ia.cam_from_world.translation - ib.cam_from_world.translation).norm(), 1e-9);
  }
}

TEST(ColmapModel, TextRoundTrip) {
  const auto cams = Rig50();
  ASSERT_EQ(cams.size(), 50u);
  const ColmapModel model = ColmapModelFromCameras(cams, Names(cams));
  const fs::path dir = TempDir("roundtrip");
  WriteColmapModelText(dir, model);
  ExpectSameModel(model, ReadColmapModelText(dir));
  const CameraIntrinsics k = FromColmapCamera(model.cameras.at(1), "cam1");
  EXPECT_DOUBLE_EQ(k.fx, cams[0].intrinsics.fx);
  EXPECT_DOUBLE_EQ(k.cx, cams[0].intrinsics.cx);
  EXPECT_DOUBLE_EQ(model.cameras.at(1).params[2], cams[0].intrinsics.cx + 0.5);  // COLMAP's pixel centres
  EXPECT_DOUBLE_EQ(k.dist[0], cams[0].intrinsics.dist[0]);
}

TEST(ColmapModel, ReadsBackThroughColmapsOwnConverter) {
  const ColmapRunner colmap;
  const auto cams = Rig50();
  const ColmapModel model = ColmapModelFromCameras(cams, Names(cams));
  const fs::path dir = TempDir("converter");
  WriteColmapModelText(dir / "ours", model);
  fs::create_directories(dir / "bin");
  fs::create_directories(dir / "txt");
  colmap.Run("model_converter", {{"input_path", (dir / "ours").string()}, {"output_path", (dir / "bin").string()},
                                 {"output_type", "BIN"}}, dir / "logs");
  EXPECT_TRUE(fs::exists(dir / "bin" / "cameras.bin"));
  colmap.Run("model_converter", {{"input_path", (dir / "bin").string()}, {"output_path", (dir / "txt").string()},
                                 {"output_type", "TXT"}}, dir / "logs");
  ExpectSameModel(model, ReadColmapModelText(dir / "txt"));
}

TEST(ColmapModel, MalformedFilesNameFileAndLine) {
  const auto cams = Rig50();
  const fs::path dir = TempDir("malformed");
  const auto expect_error = [&](const std::string& file, const std::string& text, const std::string& needle) {
    WriteColmapModelText(dir, ColmapModelFromCameras({cams[0]}, {"a.png"}));
    WriteTextAtomically(dir / file, text);
    try {
      ReadColmapModelText(dir);
      ADD_FAILURE() << "no error for " << text;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(file + ":"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expect_error("cameras.txt", "1 OPENCV 10 10 1 2 3\n", "takes 8 parameters");
  expect_error("cameras.txt", "1 OPENCV 10 10 1 2 3 4 5 6 7 x\n", "not a number");
  expect_error("images.txt", "1 2 0 0 0 0 0 0 1 a.png\n\n", "quaternion norm");
  expect_error("images.txt", "1 1 0 0 0 0 0 0 7 a.png\n\n", "CAMERA_ID 7");
  expect_error("points3D.txt", "1 0 0 0 1 2 3 0.5 9 0\n", "IMAGE_ID 9");
}

TEST(ColmapRunner, ReportsVersionAndFailures) {
  const ColmapRunner colmap;
  EXPECT_NE(colmap.version().find("COLMAP"), std::string::npos);
  EXPECT_FALSE(colmap.has_cuda()) << "Debian's colmap is built without CUDA: " << colmap.version();
  const fs::path dir = TempDir("runner");
  try {
    colmap.Run("model_converter", {{"input_path", (dir / "nothing").string()}, {"output_path", dir.string()},
                                   {"output_type", "TXT"}}, dir);
    FAIL() << "a converter run on a missing model must fail";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("model_converter"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("exit status"), std::string::npos);
  }
  EXPECT_THROW(ColmapRunner(ColmapRunnerOptions{"/nonexistent/colmap"}), InputError);
}

TEST(ColmapSparse, PairsFollowViewingDirections) {
  const auto cams = Rig50();
  const auto pairs = SelectImagePairs(cams, 4, 50);
  EXPECT_GE(pairs.size(), 100u);
  EXPECT_LE(pairs.size(), 200u);
  for (const auto& [i, j] : pairs) {
    EXPECT_LT(i, j);
    EXPECT_GT(cams[i].ViewDirection().dot(cams[j].ViewDirection()), std::cos(50 * M_PI / 180) - 1e-12);
  }
}

TEST(ColmapSparse, TriangulatesATexturedSphereWithKnownPoses) {
  const auto all = Rig50();
  // A camera and its 5 nearest neighbours by viewing direction.
  std::vector<std::pair<double, int>> order;
  for (size_t i = 0; i < all.size(); ++i) order.emplace_back(-all[20].ViewDirection().dot(all[i].ViewDirection()), i);
  std::sort(order.begin(), order.end());
  const fs::path dir = TempDir("sphere");
  fs::create_directories(dir / "images");
  testing::SphereScene scene;
  std::vector<RigImage> images;
  for (int k = 0; k < 6; ++k) {
    const auto& cam = all[order[k].second];
    cv::imwrite((dir / "images" / (cam.id + ".png")).string(), testing::RenderSphere(scene, cam, 1, k + 1));
    images.push_back({cam, cam.id + ".png"});
  }
  const ColmapRunner colmap;
  // Full-size images, and images we downscale (COLMAP's cameras scaled with
  // them; errors still in full-size pixels). The sphere's texture is finer than
  // the hand's: at the scan's 1100 px without doubling it gives few points.
  SparseOptions full;
  full.neighbours = 5;
  SparseOptions downscaled = full;
  downscaled.max_image_size = 1200;
  for (const SparseOptions& options : {full, downscaled}) {
    SCOPED_TRACE(Concat("max_image_size ", options.max_image_size, ", first_octave ", options.first_octave));
    const fs::path work = dir / Concat("work", options.max_image_size, "_", options.first_octave);
    const SparseResult sparse = TriangulateKnownRig(colmap, dir / "images", images, work, options);
    const cv::Mat written = cv::imread((work / "images" / images[0].file).string(), cv::IMREAD_UNCHANGED);
    EXPECT_EQ(std::max(written.cols, written.rows), std::min(options.max_image_size, std::max(all[0].width, all[0].height)));
    EXPECT_GT(sparse.points.NumPoints(), 500);
    double sum = 0;
    int near = 0;
    for (int i = 0; i < sparse.points.NumPoints(); ++i) {
      const double e = std::abs((sparse.points.positions.row(i).transpose() - scene.center).norm() - scene.radius);
      sum += e;
      near += e < 0.3;
    }
    const double mean = sum / sparse.points.NumPoints();
    EXPECT_LT(mean, 0.1) << "mean distance of COLMAP's points to the sphere, mm";
    EXPECT_GT(near, 0.95 * sparse.points.NumPoints());
    EXPECT_LT(sparse.mean_reprojection_error, 1.0);
    EXPECT_EQ(sparse.observations_per_image.size(), 6u);
    std::cout << "sparse at " << options.max_image_size << " px, first octave " << options.first_octave << ": " << sparse.points.NumPoints() << " points, mean |r - R| "
              << mean << " mm, reprojection " << sparse.mean_reprojection_error << " full-size px, " << sparse.seconds
              << " s\n";
    // Poses stay the known ones.
    for (const auto& im : images) {
      const ColmapImage* got = sparse.model.FindImage(im.file);
      ASSERT_NE(got, nullptr);
      EXPECT_LT((got->cam_from_world.translation - im.camera.cam_from_world.translation).norm(), 1e-6);
    }
  }
}

}  // namespace
}  // namespace hs::reconstruct
