#include "reconstruct/sparse_reconstruction.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "core/file_util.h"
#include "reconstruct/colmap_database.h"

namespace hs::reconstruct {
namespace fs = std::filesystem;
namespace {

// COLMAP's default pixel thresholds (matching's RANSAC, track merge and completion).
constexpr double kColmapDefaultMaxErrorPx = 4;

struct ScaledImage {
  int width = 0, height = 0;
};

// Writes every image with its longest side at most `max_size` into `dir` under
// its own name (PNG, fast compression), in parallel: COLMAP would decode the
// full-size files on its reader thread and downscale them itself, which was
// most of feature_extractor's time.
std::vector<ScaledImage> WriteDownscaledImages(const fs::path& image_dir, const std::vector<RigImage>& images,
                                               const fs::path& dir, int max_size) {
  for (const auto& im : images) EnsureDirectory((dir / im.file).parent_path());
  std::vector<ScaledImage> sizes(images.size());
  std::vector<std::string> errors(images.size());
  cv::parallel_for_(cv::Range(0, static_cast<int>(images.size())), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) {
      const RigImage& im = images[i];
      const cv::Mat image = im.image.empty() ? cv::imread((image_dir / im.file).string(), cv::IMREAD_UNCHANGED) : im.image;
      if (image.empty()) {
        errors[i] = Concat("sparse: camera ", im.camera.id, ": image ", (image_dir / im.file).string(), " does not decode");
        continue;
      }
      const double s = std::min(1.0, static_cast<double>(max_size) / std::max(image.cols, image.rows));
      cv::Mat small = image;
      if (s < 1) cv::resize(image, small, cv::Size(std::lround(image.cols * s), std::lround(image.rows * s)), 0, 0, cv::INTER_AREA);
      if (!cv::imwrite((dir / im.file).string(), small, {cv::IMWRITE_PNG_COMPRESSION, 1}))
        errors[i] = Concat("sparse: cannot write ", (dir / im.file).string());
      sizes[i] = {small.cols, small.rows};
    }
  });
  for (const auto& e : errors)
    if (!e.empty()) throw InputError(e);
  return sizes;
}

// `camera` (full size) for its image downscaled to width x height: in COLMAP's
// pixel coordinates (ToColmapCamera) a downscaled image's pixels scale by the
// plain ratio, as INTER_AREA's do. The distortion is in normalised coordinates and stays.
ColmapCamera ScaledColmapCamera(const CalibratedCamera& camera, int camera_id, int width, int height) {
  ColmapCamera c = ToColmapCamera(camera, camera_id);
  const double sx = static_cast<double>(width) / c.width, sy = static_cast<double>(height) / c.height;
  c.params[0] *= sx;
  c.params[1] *= sy;
  c.params[2] *= sx;
  c.params[3] *= sy;
  c.width = width;
  c.height = height;
  return c;
}

}  // namespace

void SparseOptions::Check() const {
  if (max_image_size < 100) throw InputError(Concat("sparse: max_image_size must be >= 100 (got ", max_image_size, ")"));
  if (first_octave < -1) throw InputError(Concat("sparse: first_octave must be >= -1 (got ", first_octave, ")"));
  if (max_num_features < 100) throw InputError(Concat("sparse: max_num_features must be >= 100 (got ", max_num_features, ")"));
  if (neighbours < 1) throw InputError(Concat("sparse: neighbours must be >= 1 (got ", neighbours, ")"));
  if (!(max_pair_angle_degrees > 0 && max_pair_angle_degrees <= 180))
    throw InputError(Concat("sparse: max_pair_angle_degrees must be in (0, 180] (got ", max_pair_angle_degrees, ")"));
  if (!(max_reprojection_error > 0)) throw InputError("sparse: max_reprojection_error must be > 0");
}

nlohmann::json SparseResult::ToJson() const {
  nlohmann::json j;
  j["points"] = points.NumPoints();
  j["mean_reprojection_error_px"] = mean_reprojection_error;
  j["downscale_seconds"] = downscale_seconds;
  j["seconds"] = seconds;
  for (const auto& s : steps) j["steps"].push_back({{"command", s.command}, {"seconds", s.seconds}, {"log", s.log.string()}});
  for (const auto& [name, n] : keypoints_per_image) j["keypoints"][name] = n;
  for (const auto& [name, n] : observations_per_image) j["observations"][name] = n;
  return j;
}

std::vector<std::pair<int, int>> SelectImagePairs(const std::vector<CalibratedCamera>& cameras, int neighbours,
                                                  double max_angle_degrees) {
  const double cos_limit = std::cos(max_angle_degrees * M_PI / 180);
  std::set<std::pair<int, int>> pairs;
  const int n = static_cast<int>(cameras.size());
  for (int i = 0; i < n; ++i) {
    std::vector<std::pair<double, int>> by_angle;
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      const double c = cameras[i].ViewDirection().dot(cameras[j].ViewDirection());
      if (c >= cos_limit) by_angle.emplace_back(-c, j);
    }
    std::sort(by_angle.begin(), by_angle.end());
    for (int k = 0; k < std::min<int>(neighbours, by_angle.size()); ++k)
      pairs.insert({std::min(i, by_angle[k].second), std::max(i, by_angle[k].second)});
  }
  return {pairs.begin(), pairs.end()};
}

SparseResult TriangulateKnownRig(const ColmapRunner& colmap, const fs::path& image_dir,
                                 const std::vector<RigImage>& images, const fs::path& workspace,
                                 const SparseOptions& options) {
  options.Check();
  if (images.size() < 2) throw InputError(Concat("sparse: need at least 2 images, got ", images.size()));
  for (const auto& im : images)
    if (!fs::exists(image_dir / im.file))
      throw InputError(Concat("sparse: camera ", im.camera.id, ": image ", (image_dir / im.file).string(), " not found"));
  const auto start = std::chrono::steady_clock::now();
  EnsureDirectory(workspace);
  const fs::path db = workspace / "database.db";
  const fs::path logs = workspace / "logs";
  fs::remove(db);
  const std::string threads = std::to_string(options.num_threads);

  std::ostringstream list;
  for (const auto& im : images) list << im.file << "\n";
  WriteTextAtomically(workspace / "image_list.txt", list.str());

  SparseResult result;
  const fs::path scaled_dir = workspace / "images";
  const std::vector<ScaledImage> sizes = WriteDownscaledImages(image_dir, images, scaled_dir, options.max_image_size);
  result.downscale_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  // COLMAP measures in the downscaled images' pixels; thresholds and errors are kept in full-size ones.
  double pixel_scale = 0;
  for (size_t i = 0; i < images.size(); ++i) pixel_scale += static_cast<double>(sizes[i].width) / images[i].camera.width;
  pixel_scale /= images.size();
  const auto scaled_px = [&](double full_px) { return std::to_string(full_px * pixel_scale); };

  result.steps.push_back(colmap.Run("feature_extractor",
                                    {{"database_path", db.string()},
                                     {"image_path", scaled_dir.string()},
                                     {"image_list_path", (workspace / "image_list.txt").string()},
                                     {"ImageReader.camera_model", "OPENCV"},
                                     {"SiftExtraction.use_gpu", "0"},
                                     {"SiftExtraction.num_threads", threads},
                                     {"SiftExtraction.max_image_size", std::to_string(options.max_image_size)},
                                     {"SiftExtraction.first_octave", std::to_string(options.first_octave)},
                                     {"SiftExtraction.max_num_features", std::to_string(options.max_num_features)}},
                                    logs));

  // Our calibrated cameras into the database, and a known-pose model with its ids.
  std::map<std::string, size_t> by_name;
  for (size_t i = 0; i < images.size(); ++i) by_name[images[i].file] = i;
  ColmapModel known;
  for (const auto& row : ReadDatabaseImages(db)) {
    const auto it = by_name.find(row.name);
    if (it == by_name.end()) continue;
    const RigImage& rig_image = images[it->second];
    const ColmapCamera cam =
        ScaledColmapCamera(rig_image.camera, row.camera_id, sizes[it->second].width, sizes[it->second].height);
    WriteDatabaseCamera(db, cam);
    known.cameras[row.camera_id] = cam;
    ColmapImage image;
    image.image_id = row.image_id;
    image.camera_id = row.camera_id;
    image.name = row.name;
    image.cam_from_world = rig_image.camera.cam_from_world;
    known.images[row.image_id] = image;
    result.keypoints_per_image.emplace_back(row.name, row.num_keypoints);
  }
  if (known.images.size() != images.size())
    throw InputError(Concat("sparse: COLMAP extracted features from ", known.images.size(), " of ", images.size(),
                            " images (log ", (logs / "feature_extractor.log").string(), ")"));
  WriteColmapModelText(workspace / "known", known);

  std::vector<CalibratedCamera> cameras;
  for (const auto& im : images) cameras.push_back(im.camera);
  std::ostringstream pairs;
  for (const auto& [i, j] : SelectImagePairs(cameras, options.neighbours, options.max_pair_angle_degrees))
    pairs << images[i].file << " " << images[j].file << "\n";
  WriteTextAtomically(workspace / "pairs.txt", pairs.str());
  result.steps.push_back(colmap.Run("matches_importer",
                                    {{"database_path", db.string()},
                                     {"match_list_path", (workspace / "pairs.txt").string()},
                                     {"match_type", "pairs"},
                                     {"SiftMatching.max_error", scaled_px(kColmapDefaultMaxErrorPx)},
                                     {"SiftMatching.use_gpu", "0"},
                                     {"SiftMatching.num_threads", threads}},
                                    logs));

  const fs::path triangulated = workspace / "triangulated";
  EnsureDirectory(triangulated);
  result.steps.push_back(colmap.Run("point_triangulator",
                                    {{"database_path", db.string()},
                                     {"image_path", scaled_dir.string()},
                                     {"input_path", (workspace / "known").string()},
                                     {"output_path", triangulated.string()},
                                     {"Mapper.ba_refine_focal_length", "0"},
                                     {"Mapper.ba_refine_principal_point", "0"},
                                     {"Mapper.ba_refine_extra_params", "0"},
                                     {"Mapper.filter_max_reproj_error", scaled_px(options.max_reprojection_error)},
                                     {"Mapper.tri_merge_max_reproj_error", scaled_px(kColmapDefaultMaxErrorPx)},
                                     {"Mapper.tri_complete_max_reproj_error", scaled_px(kColmapDefaultMaxErrorPx)},
                                     {"Mapper.num_threads", threads}},
                                    logs));
  fs::path final_model = triangulated;
  if (options.refine_poses) {
    final_model = workspace / "refined";
    EnsureDirectory(final_model);
    result.steps.push_back(colmap.Run("bundle_adjuster",
                                      {{"input_path", triangulated.string()},
                                       {"output_path", final_model.string()},
                                       {"BundleAdjustment.refine_focal_length", "0"},
                                       {"BundleAdjustment.refine_principal_point", "0"},
                                       {"BundleAdjustment.refine_extra_params", "0"},
                                       {"BundleAdjustment.refine_extrinsics", "1"}},
                                      logs));
  }
  const fs::path text_model = workspace / "sparse_txt";
  EnsureDirectory(text_model);
  result.steps.push_back(colmap.Run("model_converter",
                                    {{"input_path", final_model.string()},
                                     {"output_path", text_model.string()},
                                     {"output_type", "TXT"}},
                                    logs));
  result.model = ReadColmapModelText(text_model);
  result.verified_matches = ReadVerifiedMatches(db);

  result.points.positions.resize(static_cast<Eigen::Index>(result.model.points.size()), 3);
  result.points.colors.resize(static_cast<Eigen::Index>(result.model.points.size()), 3);
  Eigen::Index row = 0;
  double err = 0;
  std::map<int, int> observations;
  for (const auto& [id, p] : result.model.points) {
    result.points.positions.row(row) = p.xyz.transpose();
    result.points.colors.row(row) = p.rgb.cwiseMax(0).cwiseMin(255).cast<std::uint8_t>().transpose();
    ++row;
    err += p.error;
    for (const auto& t : p.track) ++observations[t.image_id];
  }
  result.mean_reprojection_error = result.model.points.empty() ? 0 : err / result.model.points.size() / pixel_scale;
  for (const auto& [id, im] : result.model.images) result.observations_per_image.emplace_back(im.name, observations[id]);
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace hs::reconstruct
